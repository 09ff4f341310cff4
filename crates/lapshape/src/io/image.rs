//! Image reading and writing dispatched by extension.
//!
//! Every format module parses its header into the format-neutral image header (the same fields
//! for every format) with a stream positioned at the first sample. The samples are then decoded
//! in fixed-size chunks straight into the output ([`read_image`] keeps `f32`, [`read_mask`] keeps
//! one byte per voxel), so a file is never held twice in memory and a compressed stream is never
//! inflated beyond the bytes its header declares. Declared sizes are checked against
//! [`ReadLimits`] (and, for uncompressed data, against the file length) before anything is
//! allocated.
//!
//! The top of the image modules: depends on the format modules ([`super::nifti`],
//! [`super::nrrd`], [`super::metaimage`]), the format-neutral header and the sample codec; none
//! of them imports it.

use std::path::Path;

use crate::error::{Result, ResultExt};
use crate::image::label::{LabelSelector, ValueTally};
use crate::image::Volume;
use crate::io::files::write_atomic;
use crate::io::header::RawImage;
use crate::io::{metaimage, nifti, nrrd, ImageFormat, ReadLimits};

pub use crate::io::header::ImageMeta;
pub use crate::io::samples::{DataType, VoxelType};

/// An image read from a file: the voxels as `f32` (intensity scaling applied) and its metadata.
#[derive(Debug, Clone)]
pub struct ImageFile {
    /// The voxels with their RAS affine.
    pub volume: Volume<f32>,
    /// What the header said.
    pub meta: ImageMeta,
}

/// Open `path` as the format its extension names and parse the header.
fn open(path: &Path, limits: &ReadLimits) -> Result<RawImage> {
    let format = ImageFormat::from_path(path)?;
    let raw = match format {
        ImageFormat::Nifti { .. } => nifti::open(path, limits),
        ImageFormat::Nrrd => nrrd::open(path, limits),
        ImageFormat::MetaImage => metaimage::open(path, limits),
    };
    raw.at(path)
}

/// Read an image with the default [`ReadLimits`].
pub fn read_image(path: &Path) -> Result<ImageFile> {
    read_image_with_limits(path, &ReadLimits::default())
}

/// Read an image (NIfTI-1/2, NRRD, MetaImage by extension), checking declared sizes against
/// `limits`. Values are returned as `f32` with the file's intensity scaling applied; the affine
/// maps voxel centres to world RAS mm. Errors carry `path`.
pub fn read_image_with_limits(path: &Path, limits: &ReadLimits) -> Result<ImageFile> {
    let mut raw = open(path, limits)?;
    let n = raw.header.voxel_count();
    // Uncompressed sizes were checked against the file; compressed data grows as it arrives.
    let cap = if raw.stream.compressed {
        n.min(1 << 22)
    } else {
        n
    };
    let mut data: Vec<f32> = Vec::with_capacity(cap);
    raw.decode(&mut |v| data.push(v as f32)).at(path)?;
    let header = raw.header;
    let volume = Volume::new(header.dims, data, header.affine).at(path)?;
    Ok(ImageFile {
        volume,
        meta: header.into_meta(),
    })
}

/// Read a label image straight into a 0/1 mask of the voxels that `selector` picks, without
/// keeping the image's values (one byte per voxel in memory). The comparison is the one of
/// [`crate::image::label::select`] (on the value rounded to `f32`). With
/// [`LabelSelector::Binary`] an image holding more than one non-zero value is refused
/// (InvalidInput, listing its values and voxel counts; [`ValueTally::require_binary`]).
pub fn read_mask(path: &Path, selector: &LabelSelector, limits: &ReadLimits) -> Result<Volume<u8>> {
    let mut raw = open(path, limits)?;
    let n = raw.header.voxel_count();
    let cap = if raw.stream.compressed {
        n.min(1 << 24)
    } else {
        n
    };
    let mut data: Vec<u8> = Vec::with_capacity(cap);
    if *selector == LabelSelector::Binary {
        let mut tally = ValueTally::default();
        raw.decode(&mut |v| {
            let v = v as f32;
            tally.add(v);
            data.push(selector.matches(v) as u8)
        })
        .at(path)?;
        tally.require_binary().at(path)?;
    } else {
        raw.decode(&mut |v| data.push(selector.matches(v as f32) as u8))
            .at(path)?;
    }
    Volume::new(raw.header.dims, data, raw.header.affine).at(path)
}

/// Write `vol` to `path` in the format its extension names (`.nii`, `.nii.gz`, `.nrrd`,
/// `.nhdr`, `.mha`, `.mhd`), atomically. NRRD is written gzip-compressed in LPS, MetaImage
/// zlib-compressed in LPS, NIfTI-1 with both sform and qform.
pub fn write_image<T: VoxelType>(path: &Path, vol: &Volume<T>) -> Result<()> {
    let format = ImageFormat::from_path(path)?;
    match format {
        ImageFormat::Nifti { gz } => write_atomic(path, |w| nifti::write_nifti(w, vol, gz)),
        ImageFormat::Nrrd => nrrd::write_nrrd(path, vol, nrrd::NrrdEncoding::Gzip),
        ImageFormat::MetaImage => metaimage::write_metaimage(path, vol, true),
    }
    .at(path)
}
