//! Image reading and writing dispatched by extension, and the sample codec shared by the NIfTI,
//! NRRD and MetaImage readers.
//!
//! Every reader parses its header into a [`RawImage`]: grid, sample type, byte order, RAS affine,
//! intensity scaling and a stream positioned at the first sample. The samples are then decoded in
//! fixed-size chunks straight into the output ([`read_image`] keeps `f32`, [`read_mask`] keeps one
//! byte per voxel), so a file is never held twice in memory and a compressed stream is never
//! inflated beyond the bytes its header declares. Declared sizes are checked against
//! [`ReadLimits`] (and, for uncompressed data, against the file length) before anything is
//! allocated.

use std::io::{Read, Write};
use std::path::Path;

use glam::DMat4;

use crate::error::{Error, ErrorKind, Result, ResultExt};
use crate::image::label::{LabelSelector, ValueTally};
use crate::image::Volume;
use crate::io::{write_atomic, ImageFormat, ReadLimits};

/// Sample types the readers understand (complex, RGB and 128-bit floats are rejected).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DataType {
    /// Unsigned 8-bit integer.
    U8,
    /// Signed 8-bit integer.
    I8,
    /// Signed 16-bit integer.
    I16,
    /// Unsigned 16-bit integer.
    U16,
    /// Signed 32-bit integer.
    I32,
    /// Unsigned 32-bit integer.
    U32,
    /// Signed 64-bit integer.
    I64,
    /// Unsigned 64-bit integer.
    U64,
    /// IEEE 32-bit float.
    F32,
    /// IEEE 64-bit float.
    F64,
}

impl DataType {
    /// Bytes per sample.
    pub fn size(self) -> usize {
        match self {
            DataType::U8 | DataType::I8 => 1,
            DataType::I16 | DataType::U16 => 2,
            DataType::I32 | DataType::U32 | DataType::F32 => 4,
            DataType::I64 | DataType::U64 | DataType::F64 => 8,
        }
    }

    /// The name used in reports ("uint8", "int16", "float32", "float64", ...).
    pub fn name(self) -> &'static str {
        match self {
            DataType::U8 => "uint8",
            DataType::I8 => "int8",
            DataType::I16 => "int16",
            DataType::U16 => "uint16",
            DataType::I32 => "int32",
            DataType::U32 => "uint32",
            DataType::I64 => "int64",
            DataType::U64 => "uint64",
            DataType::F32 => "float32",
            DataType::F64 => "float64",
        }
    }
}

/// Voxel types that the writers can store (each maps to one [`DataType`]).
pub trait VoxelType: Copy + Send + Sync + 'static {
    /// The stored sample type.
    const DATATYPE: DataType;
    /// Append the little-endian bytes of `self` to `out`.
    fn push_le(self, out: &mut Vec<u8>);
}

macro_rules! voxel_type {
    ($t:ty, $d:ident) => {
        impl VoxelType for $t {
            const DATATYPE: DataType = DataType::$d;
            #[inline]
            fn push_le(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
        }
    };
}
voxel_type!(u8, U8);
voxel_type!(i8, I8);
voxel_type!(i16, I16);
voxel_type!(u16, U16);
voxel_type!(i32, I32);
voxel_type!(u32, U32);
voxel_type!(f32, F32);
voxel_type!(f64, F64);

/// What a reader learned about a file besides the voxels, for `info`-style reports.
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
    /// Format-specific header fields (in header order), e.g. `("sform_code", "1")`.
    pub header: Vec<(String, String)>,
    /// The full NIfTI header (sform/qform codes and matrices, pixdim, scaling), for NIfTI files.
    pub nifti: Option<crate::io::nifti::NiftiHeader>,
}

/// An image read from a file: the voxels as `f32` (intensity scaling applied) and its metadata.
#[derive(Debug, Clone)]
pub struct ImageFile {
    /// The voxels with their RAS affine.
    pub volume: Volume<f32>,
    /// What the header said.
    pub meta: ImageMeta,
}

/// How the sample bytes are encoded in the data stream.
#[derive(Clone, Copy)]
pub(crate) enum Encoding {
    /// Binary samples (possibly behind a decompressor).
    Binary,
    /// Whitespace-separated decimal text (NRRD `encoding: ascii`).
    Ascii,
}

/// A parsed header with a stream positioned at its first sample (crate-internal).
pub(crate) struct RawImage {
    pub dims: [usize; 3],
    pub dtype: DataType,
    pub big_endian: bool,
    pub affine: DMat4,
    /// `(slope, intercept)` applied as `v·slope + intercept`, or `None`.
    pub scaling: Option<(f64, f64)>,
    pub encoding: Encoding,
    pub reader: Box<dyn Read>,
    /// Whether the stream is compressed (its length could not be checked up front).
    pub compressed: bool,
    pub meta: ImageMeta,
}

impl RawImage {
    pub fn voxel_count(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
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

/// Map an I/O error met while reading sample data: decoder failures are format errors.
pub(crate) fn read_err(e: std::io::Error, what: &str) -> Error {
    use std::io::ErrorKind as K;
    let kind = match e.kind() {
        K::InvalidData | K::InvalidInput | K::UnexpectedEof => ErrorKind::Format,
        _ => ErrorKind::Io,
    };
    if kind == ErrorKind::Format {
        Error::new(
            kind,
            format!("{what}: corrupt or truncated data stream ({e})"),
        )
    } else {
        Error::from_io(e).prefixed(what)
    }
}

/// Read into `buf` until it is full or the stream ends; returns the bytes read.
pub(crate) fn fill(r: &mut dyn Read, buf: &mut [u8], what: &str) -> Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(k) => got += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(read_err(e, what)),
        }
    }
    Ok(got)
}

/// Discard exactly `n` bytes of the stream (e.g. up to NIfTI's vox_offset).
pub(crate) fn skip(r: &mut dyn Read, n: u64, what: &str) -> Result<()> {
    let copied =
        std::io::copy(&mut r.take(n), &mut std::io::sink()).map_err(|e| read_err(e, what))?;
    if copied != n {
        return Err(Error::format(format!(
            "{what}: the stream ends {} bytes before the data starts",
            n - copied
        )));
    }
    Ok(())
}

#[inline]
fn arr<const N: usize>(c: &[u8]) -> [u8; N] {
    let mut a = [0u8; N];
    a.copy_from_slice(&c[..N]);
    a
}

/// Convert a chunk of whole samples, calling `sink` with each (scaled) value.
fn convert_chunk(
    chunk: &[u8],
    dt: DataType,
    big: bool,
    scaling: Option<(f64, f64)>,
    sink: &mut dyn FnMut(f64),
) {
    macro_rules! run {
        ($t:ty, $n:literal) => {{
            for c in chunk.chunks_exact($n) {
                let v = if big {
                    <$t>::from_be_bytes(arr::<$n>(c))
                } else {
                    <$t>::from_le_bytes(arr::<$n>(c))
                } as f64;
                match scaling {
                    Some((s, i)) => sink(v * s + i),
                    None => sink(v),
                }
            }
        }};
    }
    match dt {
        DataType::U8 => run!(u8, 1),
        DataType::I8 => run!(i8, 1),
        DataType::I16 => run!(i16, 2),
        DataType::U16 => run!(u16, 2),
        DataType::I32 => run!(i32, 4),
        DataType::U32 => run!(u32, 4),
        DataType::I64 => run!(i64, 8),
        DataType::U64 => run!(u64, 8),
        DataType::F32 => run!(f32, 4),
        DataType::F64 => run!(f64, 8),
    }
}

/// Decode the `n` samples of `raw` into `sink`, in order. Reads at most the declared bytes.
pub(crate) fn decode(raw: &mut RawImage, sink: &mut dyn FnMut(f64)) -> Result<()> {
    let n = raw.voxel_count();
    match raw.encoding {
        Encoding::Binary => {
            let size = raw.dtype.size();
            let total = n as u64 * size as u64;
            let mut buf = vec![0u8; (1usize << 16).min(total as usize).max(size)];
            let mut done: u64 = 0;
            while done < total {
                let want = ((total - done) as usize).min(buf.len());
                let got = fill(raw.reader.as_mut(), &mut buf[..want], "image data")?;
                if got < want {
                    return Err(Error::format(format!(
                        "image data is truncated: the header declares {total} bytes of {} samples but the data ends after {} bytes",
                        raw.dtype.name(),
                        done + got as u64
                    )));
                }
                convert_chunk(&buf[..want], raw.dtype, raw.big_endian, raw.scaling, sink);
                done += want as u64;
            }
            if raw.compressed {
                // Read on a little so that the decoder reaches the stream's end and checks its
                // checksum (a corrupt stream can inflate to wrong bytes without a deflate error).
                let mut rest = vec![0u8; 1 << 12];
                let mut budget = 1usize << 16;
                while budget > 0 {
                    let got = fill(raw.reader.as_mut(), &mut rest, "image data")?;
                    if got < rest.len() {
                        break;
                    }
                    budget = budget.saturating_sub(got);
                }
            }
            Ok(())
        }
        Encoding::Ascii => decode_ascii(raw, n, sink),
    }
}

fn decode_ascii(raw: &mut RawImage, n: usize, sink: &mut dyn FnMut(f64)) -> Result<()> {
    let mut buf = vec![0u8; 1 << 16];
    let mut token: Vec<u8> = Vec::new();
    let mut count = 0usize;
    let mut emit = |token: &mut Vec<u8>, count: &mut usize| -> Result<bool> {
        if token.is_empty() {
            return Ok(true);
        }
        if *count == n {
            return Ok(false);
        }
        let s = std::str::from_utf8(token)
            .ok()
            .and_then(|s| s.parse::<f64>().ok())
            .ok_or_else(|| {
                Error::format(format!(
                    "ascii data: '{}' is not a number",
                    String::from_utf8_lossy(&token[..token.len().min(40)])
                ))
            })?;
        sink(s);
        *count += 1;
        token.clear();
        Ok(true)
    };
    loop {
        let got = fill(raw.reader.as_mut(), &mut buf, "ascii image data")?;
        if got == 0 {
            break;
        }
        for &b in &buf[..got] {
            if b.is_ascii_whitespace() || b == b',' {
                if !emit(&mut token, &mut count)? {
                    return Ok(());
                }
            } else {
                if token.len() > 64 {
                    return Err(Error::format(
                        "ascii data: a value is longer than 64 characters",
                    ));
                }
                token.push(b);
            }
        }
        if count == n {
            return Ok(());
        }
    }
    emit(&mut token, &mut count)?;
    if count < n {
        return Err(Error::format(format!(
            "ascii data is truncated: the header declares {n} values but the data holds {count}"
        )));
    }
    Ok(())
}

/// Open `path` as the format its extension names and parse the header.
fn open(path: &Path, limits: &ReadLimits) -> Result<RawImage> {
    let format = ImageFormat::from_path(path)?;
    let raw = match format {
        ImageFormat::Nifti { .. } => crate::io::nifti::open(path, limits),
        ImageFormat::Nrrd => crate::io::nrrd::open(path, limits),
        ImageFormat::MetaImage => crate::io::metaimage::open(path, limits),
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
    let n = raw.voxel_count();
    // Uncompressed sizes were checked against the file; compressed data grows as it arrives.
    let mut data: Vec<f32> = Vec::with_capacity(if raw.compressed { n.min(1 << 22) } else { n });
    decode(&mut raw, &mut |v| data.push(v as f32)).at(path)?;
    let volume = Volume::new(raw.dims, data, raw.affine).at(path)?;
    Ok(ImageFile {
        volume,
        meta: raw.meta,
    })
}

/// Read a label image straight into a 0/1 mask of the voxels that `selector` picks, without
/// keeping the image's values (one byte per voxel in memory). The comparison is the one of
/// [`crate::image::label::select`] (on the value rounded to `f32`). With
/// [`LabelSelector::Binary`] an image holding more than one non-zero value is refused
/// (InvalidInput, listing its values and voxel counts; [`ValueTally::require_binary`]).
pub fn read_mask(path: &Path, selector: &LabelSelector, limits: &ReadLimits) -> Result<Volume<u8>> {
    let mut raw = open(path, limits)?;
    let n = raw.voxel_count();
    let mut data: Vec<u8> = Vec::with_capacity(if raw.compressed { n.min(1 << 24) } else { n });
    if *selector == LabelSelector::Binary {
        let mut tally = ValueTally::default();
        decode(&mut raw, &mut |v| {
            let v = v as f32;
            tally.add(v);
            data.push(selector.matches(v) as u8)
        })
        .at(path)?;
        tally.require_binary().at(path)?;
    } else {
        decode(&mut raw, &mut |v| {
            data.push(selector.matches(v as f32) as u8)
        })
        .at(path)?;
    }
    Volume::new(raw.dims, data, raw.affine).at(path)
}

/// Write `vol` to `path` in the format its extension names (`.nii`, `.nii.gz`, `.nrrd`,
/// `.nhdr`, `.mha`, `.mhd`), atomically. NRRD is written gzip-compressed in LPS, MetaImage
/// zlib-compressed in LPS, NIfTI-1 with both sform and qform.
pub fn write_image<T: VoxelType>(path: &Path, vol: &Volume<T>) -> Result<()> {
    let format = ImageFormat::from_path(path)?;
    match format {
        ImageFormat::Nifti { gz } => {
            write_atomic(path, |w| crate::io::nifti::write_nifti(w, vol, gz))
        }
        ImageFormat::Nrrd => {
            crate::io::nrrd::write_nrrd(path, vol, crate::io::nrrd::NrrdEncoding::Gzip)
        }
        ImageFormat::MetaImage => crate::io::metaimage::write_metaimage(path, vol, true),
    }
    .at(path)
}

/// Write the samples of `data` little-endian to `w` in chunks.
pub(crate) fn write_samples<T: VoxelType>(w: &mut dyn Write, data: &[T]) -> Result<()> {
    let mut buf = Vec::with_capacity(1 << 16);
    for chunk in data.chunks((1 << 16) / T::DATATYPE.size()) {
        buf.clear();
        for &v in chunk {
            v.push_le(&mut buf);
        }
        w.write_all(&buf).map_err(crate::io::write_err)?;
    }
    Ok(())
}

/// Format a float so that it parses back to the same `f64` (shortest round-trip form).
pub(crate) fn fmt_f64(v: f64) -> String {
    let v = if v == 0.0 { 0.0 } else { v };
    format!("{v:?}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chunks_decode_both_byte_orders_and_scale() {
        let mut got = Vec::new();
        let bytes = [0x01u8, 0x02, 0xff, 0xfe];
        convert_chunk(&bytes, DataType::I16, true, None, &mut |v| got.push(v));
        assert_eq!(got, vec![258.0, -2.0]);
        got.clear();
        convert_chunk(&bytes, DataType::U16, false, Some((2.0, 1.0)), &mut |v| {
            got.push(v)
        });
        assert_eq!(got, vec![2.0 * 513.0 + 1.0, 2.0 * 65279.0 + 1.0]);
    }

    #[test]
    fn float_formatting_round_trips() {
        for v in [0.1, -1.0 / 3.0, 1e-300, 12345.678, -0.0] {
            assert_eq!(
                fmt_f64(v).parse::<f64>().unwrap(),
                if v == 0.0 { 0.0 } else { v }
            );
        }
    }
}
