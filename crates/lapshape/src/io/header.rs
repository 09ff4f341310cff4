//! The format-neutral image header: what every image reader (NIfTI, NRRD, MetaImage) fills from
//! its file, in the same terms — grid, RAS affine and where it came from, how the samples are
//! stored ([`SampleFormat`]: type, byte order, scaling, encoding) and the format's own fields as
//! text — and the checks of declared sizes that every reader makes before it allocates.
//!
//! Depends on [`super::samples`] and the format names and limits of [`crate::io`]; the format
//! modules build on it and [`super::image`] turns it into an [`ImageMeta`].

use glam::DMat4;

use crate::error::{Error, ErrorKind, Result};
use crate::io::samples::{self, DataType, SampleFormat, SampleStream};
use crate::io::{ImageFormat, ReadLimits};

/// What a reader learned about a file besides the voxels, for `info`-style reports; the same
/// fields for every format.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageMeta {
    /// The file format.
    pub format: ImageFormat,
    /// The stored sample type as in the file, e.g. "float64".
    pub datatype: String,
    /// Whether the samples are stored big-endian.
    pub big_endian: bool,
    /// Where the affine came from, e.g. "sform", "qform", "pixdim", "space directions (LPS)".
    pub affine_source: String,
    /// Format-specific header fields (in header order), e.g. `("sform_code", "1")`. A format's
    /// full typed header stays with its module (e.g. [`crate::io::nifti::read_header`]).
    pub header: Vec<(String, String)>,
}

/// What an image header declares, in the same terms for every format (crate-internal).
pub(crate) struct ImageHeader {
    /// The file format.
    pub format: ImageFormat,
    /// Voxels along i, j, k.
    pub dims: [usize; 3],
    /// Voxel centres to world RAS mm.
    pub affine: DMat4,
    /// Where the affine came from, e.g. "sform".
    pub affine_source: String,
    /// How the samples are stored.
    pub samples: SampleFormat,
    /// The format's own header fields (in header order), for reports.
    pub fields: Vec<(String, String)>,
}

impl ImageHeader {
    /// Voxels the header declares.
    pub fn voxel_count(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// The reported metadata.
    pub fn into_meta(self) -> ImageMeta {
        ImageMeta {
            format: self.format,
            datatype: self.samples.dtype.name().to_string(),
            big_endian: self.samples.big_endian,
            affine_source: self.affine_source,
            header: self.fields,
        }
    }
}

/// A parsed header with a stream positioned at its first sample (crate-internal).
pub(crate) struct RawImage {
    /// What the header declares.
    pub header: ImageHeader,
    /// The samples.
    pub stream: SampleStream,
}

impl RawImage {
    /// Decode the declared samples into `sink`, in order (see [`samples::decode`]).
    pub fn decode(&mut self, sink: &mut dyn FnMut(f64)) -> Result<()> {
        let n = self.header.voxel_count();
        samples::decode(&self.header.samples, n, &mut self.stream, sink)
    }
}

/// Validate spatial dimensions declared by a header and return the voxel count, checked
/// against `limits` for `bytes_per_voxel` bytes of output per voxel.
pub(crate) fn check_dims(
    dims: &[i64],
    dtype: DataType,
    limits: &ReadLimits,
) -> Result<([usize; 3], usize)> {
    if dims.len() != 3 {
        return Err(Error::format(format!(
            "expected 3 spatial dimensions, found {}",
            dims.len()
        )));
    }
    let mut out = [0usize; 3];
    for (o, &d) in out.iter_mut().zip(dims) {
        if d <= 0 {
            return Err(Error::format(format!(
                "image dimensions {dims:?} must all be positive"
            )));
        }
        *o = usize::try_from(d)
            .map_err(|_| Error::new(ErrorKind::TooLarge, format!("dimension {d} is too large")))?;
    }
    let n = (out[0] as u64)
        .checked_mul(out[1] as u64)
        .and_then(|v| v.checked_mul(out[2] as u64))
        .ok_or_else(|| {
            Error::new(
                ErrorKind::TooLarge,
                format!("image dimensions {dims:?} overflow"),
            )
        })?;
    let per = dtype.size().max(4) as u64;
    limits.check(
        n,
        per,
        &format!("image of {}×{}×{} voxels", out[0], out[1], out[2]),
    )?;
    let n = usize::try_from(n)
        .map_err(|_| Error::new(ErrorKind::TooLarge, "image too large for this machine"))?;
    Ok((out, n))
}

/// Check that an uncompressed file of `file_len` bytes holds `n` samples of `dtype` from
/// `offset` on.
pub(crate) fn check_file_holds(
    file_len: u64,
    offset: u64,
    n: usize,
    dtype: DataType,
) -> Result<()> {
    let need = (n as u64)
        .checked_mul(dtype.size() as u64)
        .and_then(|b| b.checked_add(offset))
        .ok_or_else(|| Error::new(ErrorKind::TooLarge, "declared data size overflows"))?;
    if need > file_len {
        return Err(Error::format(format!(
            "the header declares {n} voxels of {} ({} bytes from offset {offset}) but the file holds only {file_len} bytes; the file is truncated or the header is wrong",
            dtype.name(),
            n as u64 * dtype.size() as u64
        )));
    }
    Ok(())
}
