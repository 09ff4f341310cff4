//! Reading and writing images, meshes and landmark files.
//!
//! The format always follows the file extension ([`ImageFormat::from_path`],
//! [`MeshFormat::from_path`]). Every writer goes through [`write_atomic`]: the bytes are written to
//! a temporary file in the destination folder and renamed into place, so an interrupted run never
//! leaves a half-written output.
//!
//! Readers check every size a file declares against the bytes it really holds and against
//! [`ReadLimits`] before allocating.
//!
//! Modules, in dependency order (each imports only modules above it; this file holds the format
//! names and [`ReadLimits`] and imports only `files` and `json`, to re-export them):
//!
//! | module | what it holds |
//! |---|---|
//! | `files` | whole-file reads, [`write_atomic`] |
//! | `json` | [`write_json`], the one JSON writer |
//! | `samples` | sample types, byte order, scaling, decoding a (compressed) sample stream, writing samples |
//! | `header` | the format-neutral image header every image reader fills, declared-size checks |
//! | `text_header` | the text headers of NRRD and MetaImage (lines, detached data file, exact numbers) |
//! | [`nifti`], [`nrrd`], [`metaimage`] | one image format each (NIfTI's full typed header stays in `nifti`) |
//! | [`image`] | image reading and writing dispatched by extension |
//! | `parse` | the parsing helpers every mesh reader uses |
//! | `mesh_data` | [`mesh::MeshFile`] and its point data |
//! | [`vtk`], [`ply`], [`obj`], [`stl`], [`off`] | one mesh format each |
//! | [`mesh`] | mesh reading and writing dispatched by extension |
//! | [`landmarks`] | landmark files |

mod files;
mod header;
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
mod samples;
pub mod stl;
mod text_header;
pub mod vtk;

pub(crate) use files::write_err;
pub use files::{read_file, write_atomic};
pub use json::write_json;

use std::path::Path;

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
}
