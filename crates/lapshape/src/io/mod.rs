//! Reading and writing images, meshes and landmark files.
//!
//! The format always follows the file extension ([`ImageFormat::from_path`],
//! [`MeshFormat::from_path`]). Every writer goes through [`write_atomic`]: the bytes are written to
//! a temporary file in the destination folder and renamed into place, so an interrupted run never
//! leaves a half-written output.
//!
//! Readers check every size a file declares against the bytes it really holds and against
//! [`ReadLimits`] before allocating.

pub mod image;
mod json;
pub mod landmarks;
pub mod mesh;
mod mesh_data;
pub mod metaimage;
pub mod nifti;
pub mod nrrd;
pub mod obj;
pub mod off;
mod parse;
pub mod ply;
pub mod stl;
mod text_header;
pub mod vtk;

pub use json::write_json;

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, ErrorKind, Result};

/// Caps that a reader checks declared sizes against before it allocates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadLimits {
    /// Most bytes a reader may allocate for one file's decoded payload. Default 8 GiB.
    pub max_bytes: u64,
}

impl Default for ReadLimits {
    fn default() -> Self {
        ReadLimits { max_bytes: 8 << 30 }
    }
}

impl ReadLimits {
    /// Check that `count` elements of `elem_size` bytes fit under the cap; the error names what.
    pub fn check(&self, count: u64, elem_size: u64, what: &str) -> Result<()> {
        let bytes = count.checked_mul(elem_size).ok_or_else(|| {
            Error::new(
                ErrorKind::TooLarge,
                format!("{what}: declared size overflows"),
            )
        })?;
        if bytes > self.max_bytes {
            return Err(Error::new(
                ErrorKind::TooLarge,
                format!(
                    "{what}: declared size {bytes} bytes exceeds the memory cap of {} bytes",
                    self.max_bytes
                ),
            ));
        }
        Ok(())
    }
}

/// Image file formats, chosen by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// NIfTI-1 (or NIfTI-2 on read), `.nii` or `.nii.gz`.
    Nifti {
        /// Whether the file is gzip-compressed (`.nii.gz`).
        gz: bool,
    },
    /// NRRD, `.nrrd` (attached) or `.nhdr` (detached header).
    Nrrd,
    /// MetaImage, `.mha` (attached) or `.mhd` (detached header).
    MetaImage,
}

impl ImageFormat {
    /// The format of `path` by its extension, or an [`ErrorKind::UnsupportedFormat`] error.
    pub fn from_path(path: &Path) -> Result<Self> {
        let name = lower_name(path);
        let f = if name.ends_with(".nii.gz") {
            ImageFormat::Nifti { gz: true }
        } else if name.ends_with(".nii") {
            ImageFormat::Nifti { gz: false }
        } else if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
            ImageFormat::Nrrd
        } else if name.ends_with(".mha") || name.ends_with(".mhd") {
            ImageFormat::MetaImage
        } else {
            return Err(Error::new(
                ErrorKind::UnsupportedFormat,
                "unknown image extension; use .nii, .nii.gz, .nrrd, .nhdr, .mha or .mhd",
            )
            .with_path(path));
        };
        Ok(f)
    }

    /// The format's name as a user reads it: `NIfTI (gzip)`, `NIfTI`, `NRRD`, `MetaImage`.
    pub fn name(self) -> &'static str {
        match self {
            ImageFormat::Nifti { gz: true } => "NIfTI (gzip)",
            ImageFormat::Nifti { gz: false } => "NIfTI",
            ImageFormat::Nrrd => "NRRD",
            ImageFormat::MetaImage => "MetaImage",
        }
    }
}

/// Mesh file formats, chosen by extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshFormat {
    /// Legacy VTK POLYDATA, `.vtk`.
    Vtk,
    /// Stanford PLY, `.ply`.
    Ply,
    /// Wavefront OBJ, `.obj`.
    Obj,
    /// STL, `.stl` (carries no vertex order).
    Stl,
    /// Object File Format, `.off`.
    Off,
}

impl MeshFormat {
    /// The format of `path` by its extension, or an [`ErrorKind::UnsupportedFormat`] error.
    pub fn from_path(path: &Path) -> Result<Self> {
        let name = lower_name(path);
        let ext = name.rsplit('.').next().unwrap_or("");
        Ok(match ext {
            "vtk" => MeshFormat::Vtk,
            "ply" => MeshFormat::Ply,
            "obj" => MeshFormat::Obj,
            "stl" => MeshFormat::Stl,
            "off" => MeshFormat::Off,
            _ => {
                return Err(Error::new(
                    ErrorKind::UnsupportedFormat,
                    "unknown mesh extension; use .vtk, .ply, .obj, .stl or .off",
                )
                .with_path(path))
            }
        })
    }
}

/// Whether `path` names an image (by extension) rather than a mesh.
pub fn is_image_path(path: &Path) -> bool {
    ImageFormat::from_path(path).is_ok()
}

fn lower_name(path: &Path) -> String {
    path.file_name()
        .map(|s| s.to_string_lossy().to_lowercase())
        .unwrap_or_default()
}

/// Read a whole file, mapping failure to an [`ErrorKind::Io`] error naming it.
pub fn read_file(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// Write `path` atomically: `fill` writes into a temporary file in the same folder, which is
/// flushed, synced and renamed over `path` only if `fill` succeeds. On any error the temporary
/// file is removed and `path` is untouched.
pub fn write_atomic(path: &Path, fill: impl FnOnce(&mut dyn Write) -> Result<()>) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| Error::invalid_input("output path has no file name").with_path(path))?;
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| -> Result<()> {
        let file = std::fs::File::create(&tmp).map_err(|e| Error::io(path, e))?;
        let mut w = std::io::BufWriter::new(file);
        fill(&mut w).map_err(|e| e.with_path(path))?;
        let file = w
            .into_inner()
            .map_err(|e| Error::io(path, e.into_error()))?;
        file.sync_all().map_err(|e| Error::io(path, e))?;
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Map an `std::io::Error` from writing into a temporary buffer to the library error.
pub(crate) fn write_err(e: std::io::Error) -> Error {
    Error::from_io(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_follow_extension() {
        assert_eq!(
            ImageFormat::from_path(Path::new("a/B.NII.GZ")).unwrap(),
            ImageFormat::Nifti { gz: true }
        );
        assert_eq!(
            MeshFormat::from_path(Path::new("x.Ply")).unwrap(),
            MeshFormat::Ply
        );
        let e = MeshFormat::from_path(Path::new("mesh.xyz")).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::UnsupportedFormat);
        assert!(e.to_string().contains("mesh.xyz"));
    }

    #[test]
    fn failed_atomic_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.vtk");
        let r = write_atomic(&p, |w| {
            w.write_all(b"partial").map_err(write_err)?;
            Err(Error::format("boom"))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        write_atomic(&p, |w| w.write_all(b"ok").map_err(write_err)).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"ok");
    }
}
