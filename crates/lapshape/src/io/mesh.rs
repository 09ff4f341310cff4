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

use std::io::Write;
use std::path::Path;

use glam::DVec3;

use crate::error::{Error, ErrorKind, Result, ResultExt};
use crate::io::{read_file, write_atomic, write_err, MeshFormat, ReadLimits};
use crate::mesh::Mesh;

use super::{obj, off, ply, stl, vtk};

/// A mesh read from a file, with what the reader noticed on the way.
#[derive(Debug, Clone)]
pub struct MeshFile {
    /// The mesh, vertices in file order.
    pub mesh: Mesh,
    /// Non-fatal remarks (STL vertex merge, fan-triangulated polygons, skipped sections).
    pub warnings: Vec<String>,
    /// Per-vertex data found in the file (VTK `POINT_DATA` scalars/vectors, PLY extra vertex
    /// properties); empty for formats without point data.
    pub point_data: PointData,
}

/// Per-vertex data to write along with a mesh (VTK `POINT_DATA`, PLY extra vertex properties).
///
/// Every array must have exactly #V entries and every name must be non-empty ASCII without
/// whitespace and unique; [`write_mesh`] checks this and fails with [`ErrorKind::InvalidInput`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointData {
    /// Named scalar arrays, one value per vertex.
    pub scalars: Vec<(String, Vec<f64>)>,
    /// Named 3-vector arrays, one vector per vertex.
    pub vectors: Vec<(String, Vec<DVec3>)>,
}

impl PointData {
    /// Add a scalar array (builder style).
    pub fn with_scalars(mut self, name: impl Into<String>, values: Vec<f64>) -> Self {
        self.scalars.push((name.into(), values));
        self
    }

    /// Add a vector array (builder style).
    pub fn with_vectors(mut self, name: impl Into<String>, values: Vec<DVec3>) -> Self {
        self.vectors.push((name.into(), values));
        self
    }

    /// Whether there is no array at all.
    pub fn is_empty(&self) -> bool {
        self.scalars.is_empty() && self.vectors.is_empty()
    }

    /// The scalar array called `name`, if any.
    pub fn scalar(&self, name: &str) -> Option<&[f64]> {
        self.scalars
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }

    /// The vector array called `name`, if any.
    pub fn vector(&self, name: &str) -> Option<&[DVec3]> {
        self.vectors
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }

    /// Check lengths against `n_vertices` and the names (non-empty ASCII, no whitespace, unique).
    pub fn check(&self, n_vertices: usize) -> Result<()> {
        let mut names: Vec<&str> = Vec::new();
        let lens = self
            .scalars
            .iter()
            .map(|(n, v)| (n.as_str(), v.len()))
            .chain(self.vectors.iter().map(|(n, v)| (n.as_str(), v.len())));
        for (name, len) in lens {
            if name.is_empty()
                || !name.is_ascii()
                || name
                    .bytes()
                    .any(|b| b.is_ascii_whitespace() || b.is_ascii_control())
            {
                return Err(Error::invalid_input(format!(
                    "point data name {name:?} must be non-empty ASCII without whitespace"
                )));
            }
            if names.contains(&name) {
                return Err(Error::invalid_input(format!(
                    "point data name {name:?} is used twice"
                )));
            }
            names.push(name);
            if len != n_vertices {
                return Err(Error::invalid_input(format!(
                    "point data {name:?} has {len} entries but the mesh has {n_vertices} vertices"
                )));
            }
        }
        Ok(())
    }
}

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

// ----- helpers shared by the format modules -------------------------------------------------

/// A cursor over file bytes that never panics.
pub(crate) struct Cursor<'a> {
    pub data: &'a [u8],
    pub pos: usize,
}

impl<'a> Cursor<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Cursor { data, pos: 0 }
    }

    /// Bytes not yet consumed.
    pub fn rest(&self) -> &'a [u8] {
        self.data.get(self.pos..).unwrap_or(&[])
    }

    pub fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }

    /// The next line without its `\n` (and a trailing `\r`), or `None` at the end.
    pub fn line(&mut self) -> Option<&'a [u8]> {
        let rest = self.rest();
        if rest.is_empty() {
            return None;
        }
        let (mut line, used) = match rest.iter().position(|&b| b == b'\n') {
            Some(i) => (&rest[..i], i + 1),
            None => (rest, rest.len()),
        };
        if let [head @ .., b'\r'] = line {
            line = head;
        }
        self.pos += used;
        Some(line)
    }

    /// The next line as UTF-8 text; non-UTF-8 bytes are a format error naming `what`.
    pub fn text_line(&mut self, what: &str) -> Result<Option<&'a str>> {
        match self.line() {
            None => Ok(None),
            Some(l) => std::str::from_utf8(l)
                .map(Some)
                .map_err(|_| Error::format(format!("{what} is not valid UTF-8 text"))),
        }
    }

    pub fn skip_ws(&mut self) {
        while let Some(b) = self.data.get(self.pos) {
            if b.is_ascii_whitespace() {
                self.pos += 1;
            } else {
                break;
            }
        }
    }

    /// The next whitespace-separated token, or `None` at the end.
    pub fn token(&mut self) -> Option<&'a [u8]> {
        self.skip_ws();
        let rest = self.rest();
        if rest.is_empty() {
            return None;
        }
        let n = rest
            .iter()
            .position(|b| b.is_ascii_whitespace())
            .unwrap_or(rest.len());
        self.pos += n;
        Some(&rest[..n])
    }

    /// The next token, or a truncation error naming `what`.
    pub fn need_token(&mut self, what: &str) -> Result<&'a [u8]> {
        self.token()
            .ok_or_else(|| Error::format(format!("file ends before {what} (truncated)")))
    }

    /// The next `n` bytes, or a truncation error naming `what`.
    pub fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        let rest = self.rest();
        if rest.len() < n {
            return Err(Error::format(format!(
                "file ends inside {what}: {n} bytes needed, {} left (truncated)",
                rest.len()
            )));
        }
        self.pos += n;
        Ok(&rest[..n])
    }
}

/// Check that `count` records of at least `min_bytes` each fit in `available` bytes and under
/// `limits` (`alloc_bytes` per record is what the reader will allocate).
pub(crate) fn check_count(
    count: u64,
    min_bytes: u64,
    alloc_bytes: u64,
    available: usize,
    limits: &ReadLimits,
    what: &str,
) -> Result<()> {
    limits.check(count, alloc_bytes, what)?;
    let need = count.checked_mul(min_bytes).ok_or_else(|| {
        Error::new(
            ErrorKind::TooLarge,
            format!("{what}: declared size overflows"),
        )
    })?;
    if need > available as u64 {
        return Err(Error::new(
            ErrorKind::TooLarge,
            format!(
                "{what}: {count} declared, needing at least {need} bytes, but only {available} \
                 bytes are left in the file (truncated file or wrong count)"
            ),
        ));
    }
    Ok(())
}

/// Parse a text number; `what` names it in the error.
pub(crate) fn parse_f64(tok: &[u8], what: &str) -> Result<f64> {
    std::str::from_utf8(tok)
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .ok_or_else(|| {
            Error::format(format!(
                "{what}: {:?} is not a number",
                String::from_utf8_lossy(tok)
            ))
        })
}

/// Parse a text integer; `what` names it in the error.
pub(crate) fn parse_i64(tok: &[u8], what: &str) -> Result<i64> {
    std::str::from_utf8(tok)
        .ok()
        .and_then(|s| s.parse::<i64>().ok())
        .ok_or_else(|| {
            Error::format(format!(
                "{what}: {:?} is not an integer",
                String::from_utf8_lossy(tok)
            ))
        })
}

/// Parse a text count (non-negative integer).
pub(crate) fn parse_count(tok: &[u8], what: &str) -> Result<u64> {
    std::str::from_utf8(tok)
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .ok_or_else(|| {
            Error::format(format!(
                "{what}: {:?} is not a non-negative integer",
                String::from_utf8_lossy(tok)
            ))
        })
}

/// A finite position or an error naming vertex `i`.
pub(crate) fn finite_point(p: DVec3, i: usize) -> Result<DVec3> {
    if p.is_finite() {
        Ok(p)
    } else {
        Err(Error::invalid_mesh(format!(
            "vertex {i} has a non-finite coordinate ({}, {}, {})",
            p.x, p.y, p.z
        )))
    }
}

/// A 0-based vertex index checked against `n` vertices; `face` names the polygon.
pub(crate) fn vertex_index(v: i64, n: usize, face: usize) -> Result<u32> {
    if v < 0 || v as u64 >= n as u64 {
        return Err(Error::invalid_mesh(format!(
            "face {face} refers to vertex {v}, but the file has only {n} vertices (0..{})",
            n.saturating_sub(1)
        )));
    }
    Ok(v as u32)
}

/// Appends triangles of polygon `poly` (fan from its first corner) to `out`; returns whether
/// the polygon had more than three corners. Fewer than three corners is an error.
pub(crate) fn fan(poly: &[u32], face: usize, out: &mut Vec<[u32; 3]>) -> Result<bool> {
    if poly.len() < 3 {
        return Err(Error::invalid_mesh(format!(
            "face {face} has {} corners; a polygon needs at least 3",
            poly.len()
        )));
    }
    for k in 1..poly.len() - 1 {
        out.push([poly[0], poly[k], poly[k + 1]]);
    }
    Ok(poly.len() > 3)
}

/// The warning for `n` fan-triangulated polygons.
pub(crate) fn fan_warning(n: usize) -> Option<String> {
    (n > 0).then(|| {
        format!(
            "{n} polygon(s) with more than 3 corners were split into triangle fans \
             (correct for convex polygons only)"
        )
    })
}

/// Write text, mapping the I/O error.
pub(crate) fn put(w: &mut dyn Write, bytes: &[u8]) -> Result<()> {
    w.write_all(bytes).map_err(write_err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cursor_lines_and_tokens() {
        let mut c = Cursor::new(b"ab\r\n c  d\n\nlast");
        assert_eq!(c.line(), Some(&b"ab"[..]));
        assert_eq!(c.token(), Some(&b"c"[..]));
        assert_eq!(c.token(), Some(&b"d"[..]));
        assert_eq!(c.token(), Some(&b"last"[..]));
        assert_eq!(c.token(), None);
        assert!(c.take(1, "x").is_err());
    }

    #[test]
    fn fan_splits_and_rejects() {
        let mut out = Vec::new();
        assert!(fan(&[0, 1, 2, 3, 4], 7, &mut out).unwrap());
        assert_eq!(out, vec![[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
        let e = fan(&[0, 1], 7, &mut out).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidMesh);
        assert!(e.message().contains("face 7"));
    }

    #[test]
    fn point_data_checks() {
        let d = PointData::default().with_scalars("a", vec![1.0, 2.0]);
        assert!(d.check(2).is_ok());
        assert_eq!(d.check(3).unwrap_err().kind(), ErrorKind::InvalidInput);
        let d = d.with_vectors("a", vec![DVec3::ZERO; 2]);
        assert_eq!(d.check(2).unwrap_err().kind(), ErrorKind::InvalidInput);
        let d = PointData::default().with_scalars("a b", vec![1.0]);
        assert_eq!(d.check(1).unwrap_err().kind(), ErrorKind::InvalidInput);
    }
}
