//! Mesh reading and writing, dispatched by file extension ([`MeshFormat::from_path`]).
//!
//! Every reader keeps the vertex order of the file (STL, which has no shared vertices, is merged
//! by exact position in order of first occurrence and says so in a warning), checks every
//! declared count against the bytes present and [`ReadLimits`] before allocating, and rejects
//! out-of-range or negative face indices, non-finite coordinates, truncated data and non-UTF-8
//! text headers with a typed error naming the file. Polygons with more than three corners are
//! split into a fan of triangles (correct for convex polygons) and reported in
//! [`MeshFile::warnings`].
//!
//! Error kinds: a declared size over the memory cap, or larger than the bytes left in the file, is
//! [`ErrorKind::TooLarge`]; a file whose bytes do not follow the format (bad magic, data ending
//! mid-record, unparsable numbers) is [`ErrorKind::Format`]; bad face indices and non-finite
//! coordinates are [`ErrorKind::InvalidMesh`].

use std::path::Path;

use glam::DVec3;

use crate::error::{Error, ErrorKind, Result, ResultExt};
use crate::io::files::{read_file, write_atomic};
use crate::io::{MeshFormat, ReadLimits};
use crate::mesh::Mesh;

use super::{obj, off, ply, stl, vtk};

pub use super::mesh_data::{MeshFile, PointData};

/// How to encode formats that have both a text and a binary variant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MeshWriteOptions {
    /// Encoding of `.vtk` files (default binary, big-endian as the format requires).
    pub vtk: vtk::VtkEncoding,
    /// Encoding of `.ply` files (default binary little-endian).
    pub ply: ply::PlyEncoding,
}

/// Read the mesh at `path` (format by extension) with default [`ReadLimits`].
pub fn read_mesh(path: &Path) -> Result<Mesh> {
    read_mesh_with(path, &ReadLimits::default()).map(|f| f.mesh)
}

/// Read the mesh at `path` (format by extension), with warnings and point data.
pub fn read_mesh_with(path: &Path, limits: &ReadLimits) -> Result<MeshFile> {
    let format = MeshFormat::from_path(path)?;
    if let Ok(meta) = std::fs::metadata(path) {
        if meta.len() > limits.max_bytes {
            return Err(Error::new(
                ErrorKind::TooLarge,
                format!(
                    "file of {} bytes exceeds the memory cap of {} bytes",
                    meta.len(),
                    limits.max_bytes
                ),
            )
            .with_path(path));
        }
    }
    let bytes = read_file(path)?;
    read_mesh_bytes(&bytes, format, limits).at(path)
}

/// Parse mesh file contents already in memory (errors carry no path).
///
/// A file whose header declares `SPACE=LPS` (as 3D Slicer writes models since 4.11) is converted
/// to RAS, lapshape's world frame: x and y change sign (a rotation by 180° about z, so the winding
/// is kept), for the positions and for the vector point data; a warning says so.
pub fn read_mesh_bytes(bytes: &[u8], format: MeshFormat, limits: &ReadLimits) -> Result<MeshFile> {
    let mut file = match format {
        MeshFormat::Vtk => vtk::read(bytes, limits),
        MeshFormat::Ply => ply::read(bytes, limits),
        MeshFormat::Obj => obj::read(bytes, limits),
        MeshFormat::Stl => stl::read(bytes, limits),
        MeshFormat::Off => off::read(bytes, limits),
    }?;
    if declared_space(bytes, format) == Some(Space::Lps) {
        let lps = |p: DVec3| DVec3::new(-p.x, -p.y, p.z);
        let pos = file.mesh.positions().iter().map(|&p| lps(p)).collect();
        file.mesh = Mesh::new(pos, file.mesh.faces().to_vec())?;
        for (_, v) in &mut file.point_data.vectors {
            for d in v.iter_mut() {
                *d = lps(*d);
            }
        }
        file.warnings.push(
            "the file declares SPACE=LPS: converted to RAS (x and y negated), lapshape's world \
             frame"
                .into(),
        );
    }
    Ok(file)
}

/// The anatomical frame a mesh file declares for its coordinates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Space {
    /// +x Right, +y Anterior, +z Superior (NIfTI; lapshape's world frame).
    Ras,
    /// +x Left, +y Posterior, +z Superior (DICOM, ITK).
    Lps,
}

/// The frame declared by a `SPACE=RAS` or `SPACE=LPS` token where 3D Slicer writes and reads
/// it: the VTK title line, PLY `comment` lines, OBJ and OFF `#` comment lines before the data,
/// the STL header (80 bytes of binary STL, the `solid` line of ASCII STL). `None` when the file
/// declares nothing (lapshape then takes the coordinates as RAS, as it writes them).
pub fn declared_space(bytes: &[u8], format: MeshFormat) -> Option<Space> {
    let head = &bytes[..bytes.len().min(64 * 1024)];
    let lines = || head.split(|&b| b == b'\n');
    let region: Vec<&[u8]> = match format {
        MeshFormat::Vtk => lines().nth(1).into_iter().collect(),
        MeshFormat::Ply => lines()
            .take_while(|l| !l.starts_with(b"end_header"))
            .filter(|l| l.starts_with(b"comment"))
            .collect(),
        MeshFormat::Obj | MeshFormat::Off => lines()
            .map(|l| l.trim_ascii_start())
            .take_while(|l| l.is_empty() || l.starts_with(b"#") || l.starts_with(b"OFF"))
            .filter(|l| l.starts_with(b"#"))
            .collect(),
        MeshFormat::Stl => {
            if head.trim_ascii_start().starts_with(b"solid") {
                lines().next().into_iter().collect()
            } else {
                vec![&head[..head.len().min(80)]]
            }
        }
    };
    let has = |tok: &[u8]| {
        region
            .iter()
            .any(|l| l.windows(tok.len()).any(|w| w == tok))
    };
    if has(b"SPACE=LPS") {
        Some(Space::Lps)
    } else if has(b"SPACE=RAS") {
        Some(Space::Ras)
    } else {
        None
    }
}

/// Write `mesh` (and `data` for VTK and PLY; other formats ignore it) to `path`, format by
/// extension, default encodings (VTK binary, PLY binary little-endian), atomically.
pub fn write_mesh(path: &Path, mesh: &Mesh, data: &PointData) -> Result<()> {
    write_mesh_with(path, mesh, data, &MeshWriteOptions::default())
}

/// [`write_mesh`] with explicit encodings.
pub fn write_mesh_with(
    path: &Path,
    mesh: &Mesh,
    data: &PointData,
    options: &MeshWriteOptions,
) -> Result<()> {
    let format = MeshFormat::from_path(path)?;
    data.check(mesh.n_vertices()).at(path)?;
    write_atomic(path, |w| match format {
        MeshFormat::Vtk => vtk::write(w, mesh, data, options.vtk),
        MeshFormat::Ply => ply::write(w, mesh, data, options.ply),
        MeshFormat::Obj => obj::write(w, mesh),
        MeshFormat::Stl => stl::write(w, mesh),
        MeshFormat::Off => off::write(w, mesh),
    })
}
