//! Sample bytes, shared by the NIfTI, NRRD and MetaImage readers and writers: the sample types
//! ([`DataType`], [`VoxelType`]), how a file stores them ([`SampleFormat`]: type, byte order,
//! intensity scaling, binary or text encoding), decoding a possibly compressed stream of them in
//! fixed-size chunks, and writing them little-endian.
//!
//! Depends on nothing else in `io` but [`super::files`]; every image module builds on it.

use std::io::{Read, Write};

use crate::error::{Error, ErrorKind, Result};
use crate::io::files::write_err;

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

/// How the sample bytes are encoded in the data stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Encoding {
    /// Binary samples (possibly behind a decompressor).
    Binary,
    /// Whitespace-separated decimal text (NRRD `encoding: ascii`).
    Ascii,
}

/// How a file stores its samples: type, byte order, intensity scaling and encoding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SampleFormat {
    /// The stored sample type.
    pub dtype: DataType,
    /// Whether the samples are stored big-endian.
    pub big_endian: bool,
    /// `(slope, intercept)` applied as `v·slope + intercept`, or `None`.
    pub scaling: Option<(f64, f64)>,
    /// Binary or text samples.
    pub encoding: Encoding,
}

/// A stream positioned at the first sample.
pub(crate) struct SampleStream {
    /// The (possibly decompressing) reader.
    pub reader: Box<dyn Read>,
    /// Whether the stream is compressed (its length could not be checked up front).
    pub compressed: bool,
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

/// Decode `n` samples stored as `format` from `stream` into `sink`, in order. Reads at most the
/// declared bytes.
pub(crate) fn decode(
    format: &SampleFormat,
    n: usize,
    stream: &mut SampleStream,
    sink: &mut dyn FnMut(f64),
) -> Result<()> {
    match format.encoding {
        Encoding::Binary => {
            let size = format.dtype.size();
            let total = n as u64 * size as u64;
            let mut buf = vec![0u8; (1usize << 16).min(total as usize).max(size)];
            let mut done: u64 = 0;
            while done < total {
                let want = ((total - done) as usize).min(buf.len());
                let got = fill(stream.reader.as_mut(), &mut buf[..want], "image data")?;
                if got < want {
                    return Err(Error::format(format!(
                        "image data is truncated: the header declares {total} bytes of {} samples but the data ends after {} bytes",
                        format.dtype.name(),
                        done + got as u64
                    )));
                }
                convert_chunk(
                    &buf[..want],
                    format.dtype,
                    format.big_endian,
                    format.scaling,
                    sink,
                );
                done += want as u64;
            }
            if stream.compressed {
                // Read on a little so that the decoder reaches the stream's end and checks its
                // checksum (a corrupt stream can inflate to wrong bytes without a deflate error).
                let mut rest = vec![0u8; 1 << 12];
                let mut budget = 1usize << 16;
                while budget > 0 {
                    let got = fill(stream.reader.as_mut(), &mut rest, "image data")?;
                    if got < rest.len() {
                        break;
                    }
                    budget = budget.saturating_sub(got);
                }
            }
            Ok(())
        }
        Encoding::Ascii => decode_ascii(stream, n, sink),
    }
}

fn decode_ascii(stream: &mut SampleStream, n: usize, sink: &mut dyn FnMut(f64)) -> Result<()> {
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
        let got = fill(stream.reader.as_mut(), &mut buf, "ascii image data")?;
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

/// Write the samples of `data` little-endian to `w` in chunks.
pub(crate) fn write_samples<T: VoxelType>(w: &mut dyn Write, data: &[T]) -> Result<()> {
    let mut buf = Vec::with_capacity(1 << 16);
    for chunk in data.chunks((1 << 16) / T::DATATYPE.size()) {
        buf.clear();
        for &v in chunk {
            v.push_le(&mut buf);
        }
        w.write_all(&buf).map_err(write_err)?;
    }
    Ok(())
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
}
