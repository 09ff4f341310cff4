//! MetaImage (ITK) images: `.mha` (data after the header, `ElementDataFile = LOCAL`) and `.mhd`
//! (detached data file relative to the header), raw or zlib-compressed (`CompressedData = True`),
//! element types `MET_CHAR` … `MET_DOUBLE`, 3D scalar only.
//!
//! `HeaderSize` (bytes to skip, or -1: the data ends the file) applies to a detached data file,
//! as in ITK's MetaIO; attached (`LOCAL`) data starts right after the `ElementDataFile` line. A
//! `HeaderSize` beyond the end of the file it refers to is an error either way, and every
//! declared size is checked against the file length and [`ReadLimits`] before allocation.
//!
//! Geometry follows ITK's `MetaImageIO`: world (LPS) = D · diag(ElementSpacing) · ijk + Offset,
//! where `TransformMatrix` lists the direction matrix D column by column — element `3·i + j`
//! is D\[j\]\[i\], the j-th world component of voxel axis i. LPS is converted to RAS on read
//! (negate x and y) and back on write.

use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::path::Path;

use flate2::read::ZlibDecoder;
use flate2::write::ZlibEncoder;
use flate2::Compression;
use glam::{DMat3, DMat4, DVec3, DVec4};

use crate::error::{Error, ErrorKind, Result};
use crate::image::{check_affine, Volume};
use crate::io::files::{write_atomic, write_err};
use crate::io::header::{check_dims, check_file_holds, ImageHeader, RawImage};
use crate::io::samples::{
    skip as skip_bytes, write_samples, DataType, Encoding, SampleFormat, SampleStream, VoxelType,
};
use crate::io::text_header::{data_path, fmt_f64, read_text_header};
use crate::io::{ImageFormat, ReadLimits};

fn met_type(t: &str) -> Result<DataType> {
    Ok(match t.trim().to_ascii_uppercase().as_str() {
        "MET_CHAR" => DataType::I8,
        "MET_UCHAR" => DataType::U8,
        "MET_SHORT" => DataType::I16,
        "MET_USHORT" => DataType::U16,
        "MET_INT" | "MET_LONG" => DataType::I32,
        "MET_UINT" | "MET_ULONG" => DataType::U32,
        "MET_LONG_LONG" => DataType::I64,
        "MET_ULONG_LONG" => DataType::U64,
        "MET_FLOAT" => DataType::F32,
        "MET_DOUBLE" => DataType::F64,
        other => {
            return Err(Error::new(
                ErrorKind::UnsupportedFormat,
                format!(
                    "MetaImage ElementType '{other}' is not supported (use MET_UCHAR … MET_DOUBLE)"
                ),
            ))
        }
    })
}

fn met_name(dt: DataType) -> &'static str {
    match dt {
        DataType::I8 => "MET_CHAR",
        DataType::U8 => "MET_UCHAR",
        DataType::I16 => "MET_SHORT",
        DataType::U16 => "MET_USHORT",
        DataType::I32 => "MET_INT",
        DataType::U32 => "MET_UINT",
        DataType::I64 => "MET_LONG_LONG",
        DataType::U64 => "MET_ULONG_LONG",
        DataType::F32 => "MET_FLOAT",
        DataType::F64 => "MET_DOUBLE",
    }
}

fn key_of(line: &str) -> String {
    line.split('=')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase()
}

fn numbers(key: &str, v: &str, n: usize) -> Result<Vec<f64>> {
    let xs: Vec<f64> = v
        .split_whitespace()
        .map(|s| s.parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| Error::format(format!("MetaImage {key} = '{v}' is not a list of numbers")))?;
    if xs.len() != n || xs.iter().any(|x| !x.is_finite()) {
        return Err(Error::format(format!(
            "MetaImage {key} must hold {n} finite numbers, found '{v}'"
        )));
    }
    Ok(xs)
}

fn boolean(key: &str, v: &str) -> Result<bool> {
    match v.trim().to_ascii_lowercase().as_str() {
        "true" | "1" => Ok(true),
        "false" | "0" => Ok(false),
        _ => Err(Error::format(format!(
            "MetaImage {key} = '{v}' is not True or False"
        ))),
    }
}

/// Parse the header of `path` and position a stream at its first sample (crate-internal).
pub(crate) fn open(path: &Path, limits: &ReadLimits) -> Result<RawImage> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let mut r = BufReader::with_capacity(1 << 16, file);
    let (lines, offset) = read_text_header(
        &mut r,
        &|l: &str| key_of(l) == "elementdatafile",
        false,
        "MetaImage",
    )?;
    let mut fields: Vec<(String, String)> = Vec::new();
    for line in &lines {
        let t = line.trim();
        if t.is_empty() {
            continue;
        }
        let (k, v) = t.split_once('=').ok_or_else(|| {
            Error::format(format!(
                "not a MetaImage header: line '{}' is not 'Key = Value'",
                t.chars().take(60).collect::<String>()
            ))
        })?;
        fields.push((k.trim().to_string(), v.trim().to_string()));
    }
    let get = |names: &[&str]| {
        fields
            .iter()
            .find(|(f, _)| names.iter().any(|n| f.eq_ignore_ascii_case(n)))
            .map(|(_, v)| v.as_str())
    };
    let require =
        |k: &str| get(&[k]).ok_or_else(|| Error::format(format!("MetaImage header lacks '{k}'")));
    let ndims = require("NDims")?;
    if ndims.trim() != "3" {
        return Err(Error::new(
            ErrorKind::InvalidImage,
            format!("MetaImage NDims = {ndims}: only 3D images are supported"),
        ));
    }
    if let Some(c) = get(&["ElementNumberOfChannels"]) {
        if c.trim() != "1" {
            return Err(Error::new(
                ErrorKind::InvalidImage,
                format!(
                    "MetaImage ElementNumberOfChannels = {c}: only scalar images are supported"
                ),
            ));
        }
    }
    let dtype = met_type(require("ElementType")?)?;
    let sizes: Vec<i64> = require("DimSize")?
        .split_whitespace()
        .map(|s| s.parse::<i64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| Error::format("MetaImage DimSize is not a list of integers"))?;
    let (dims, n) = check_dims(&sizes, dtype, limits)?;
    let spacing = match get(&["ElementSpacing"]) {
        Some(v) => numbers("ElementSpacing", v, 3)?,
        None => vec![1.0; 3],
    };
    if spacing.iter().any(|s| s.is_nan() || *s <= 0.0) {
        return Err(Error::invalid_image(format!(
            "MetaImage ElementSpacing {spacing:?} must be positive"
        )));
    }
    let offset_w = match get(&["Offset", "Position", "Origin"]) {
        Some(v) => numbers("Offset", v, 3)?,
        None => vec![0.0; 3],
    };
    let tm = match get(&["TransformMatrix", "Rotation", "Orientation"]) {
        Some(v) => numbers("TransformMatrix", v, 9)?,
        None => vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
    };
    let big_endian = match get(&["BinaryDataByteOrderMSB", "ElementByteOrderMSB"]) {
        Some(v) => boolean("BinaryDataByteOrderMSB", v)?,
        None => false,
    };
    let compressed = match get(&["CompressedData"]) {
        Some(v) => boolean("CompressedData", v)?,
        None => false,
    };
    if let Some(v) = get(&["BinaryData"]) {
        if !boolean("BinaryData", v)? {
            return Err(Error::new(
                ErrorKind::UnsupportedFormat,
                "MetaImage with BinaryData = False (text samples) is not supported",
            ));
        }
    }
    // Affine: column i of D is tm[3i..3i+3]; LPS → RAS flips x and y.
    let flip = DVec3::new(-1.0, -1.0, 1.0);
    let col = |i: usize| DVec3::new(tm[3 * i], tm[3 * i + 1], tm[3 * i + 2]) * spacing[i] * flip;
    let affine = DMat4::from_cols(
        col(0).extend(0.0),
        col(1).extend(0.0),
        col(2).extend(0.0),
        (DVec3::from_slice(&offset_w) * flip).extend(1.0),
    );
    check_affine(&affine)
        .map_err(|e| Error::invalid_image(format!("MetaImage geometry: {}", e.message())))?;
    let data_name = require("ElementDataFile")?.trim().to_string();
    let header_size: Option<i64> = match get(&["HeaderSize"]) {
        Some(v) => Some(v.trim().parse().map_err(|_| {
            Error::format(format!("MetaImage HeaderSize = '{v}' is not an integer"))
        })?),
        None => None,
    };
    if let Some(hs) = header_size {
        if hs < -1 {
            return Err(Error::format(format!(
                "MetaImage HeaderSize = {hs} must be -1 (data at the end) or ≥ 0"
            )));
        }
    }
    let total = n as u64 * dtype.size() as u64;
    let (reader, data_len, data_offset): (Box<dyn Read>, u64, u64) = if data_name
        .eq_ignore_ascii_case("LOCAL")
    {
        // ITK's MetaIO applies HeaderSize to detached data files only; attached data starts
        // right after the ElementDataFile line. A HeaderSize that no part of this file could
        // satisfy still says the header is wrong, so it is refused rather than ignored.
        if let Some(hs) = header_size {
            if hs > 0 && hs as u64 > file_len {
                return Err(Error::format(format!(
                        "MetaImage HeaderSize = {hs} but the file holds only {file_len} bytes; the header is wrong or the file is truncated"
                    )));
            }
        }
        (Box::new(r), file_len, offset)
    } else {
        if data_name.starts_with("LIST") || data_name.split_whitespace().count() > 1 {
            return Err(Error::new(
                ErrorKind::UnsupportedFormat,
                "MetaImage data split over several files is not supported",
            ));
        }
        let dp = data_path(path, &data_name);
        let f = File::open(&dp).map_err(|e| {
            Error::new(
                ErrorKind::Io,
                format!("cannot open the MetaImage data file {}: {e}", dp.display()),
            )
        })?;
        let len = f.metadata().map_err(|e| Error::io(&dp, e))?.len();
        let mut br = BufReader::with_capacity(1 << 16, f);
        let skip = match header_size.unwrap_or(0) {
            -1 if compressed => return Err(Error::format(
                "MetaImage HeaderSize = -1 (data at the end) cannot be used with CompressedData",
            )),
            -1 => {
                check_file_holds(len, 0, n, dtype)?;
                len - total
            }
            h => {
                let h = h as u64;
                if h > len {
                    return Err(Error::format(format!(
                            "MetaImage HeaderSize = {h} but the data file {} holds only {len} bytes; the header is wrong or the data file is truncated",
                            dp.display()
                        )));
                }
                h
            }
        };
        skip_bytes(&mut br, skip, "MetaImage HeaderSize")?;
        (Box::new(br), len, skip)
    };
    let reader: Box<dyn Read> = if compressed {
        let limited: Box<dyn Read> = match get(&["CompressedDataSize"]) {
            Some(v) => {
                let size: u64 = v
                    .trim()
                    .parse()
                    .map_err(|_| Error::format("MetaImage CompressedDataSize is not an integer"))?;
                if data_offset.saturating_add(size) > data_len {
                    return Err(Error::format(format!(
                        "MetaImage CompressedDataSize = {size} but only {} bytes follow the header; the file is truncated",
                        data_len.saturating_sub(data_offset)
                    )));
                }
                Box::new(reader.take(size))
            }
            None => reader,
        };
        Box::new(ZlibDecoder::new(limited))
    } else {
        check_file_holds(data_len, data_offset, n, dtype)?;
        reader
    };
    Ok(RawImage {
        header: ImageHeader {
            format: ImageFormat::MetaImage,
            dims,
            affine,
            affine_source: "TransformMatrix, ElementSpacing, Offset (LPS)".to_string(),
            samples: SampleFormat {
                dtype,
                big_endian,
                scaling: None,
                encoding: Encoding::Binary,
            },
            fields,
        },
        stream: SampleStream { reader, compressed },
    })
}

/// The MetaImage header text (without `ElementDataFile`) for `vol`, in LPS.
fn header_text<T: VoxelType>(vol: &Volume<T>, compressed_size: Option<usize>) -> Result<String> {
    let a = vol.affine();
    check_affine(&a)?;
    let flip = DVec3::new(-1.0, -1.0, 1.0);
    let lin = DMat3::from_mat4(a);
    let cols = [lin.x_axis * flip, lin.y_axis * flip, lin.z_axis * flip];
    let sp: Vec<f64> = cols.iter().map(|c| c.length()).collect();
    let mut tm = Vec::with_capacity(9);
    for (c, s) in cols.iter().zip(&sp) {
        let u = *c / *s;
        tm.extend([u.x, u.y, u.z]);
    }
    let origin = DVec4::new(-1.0, -1.0, 1.0, 1.0) * a.w_axis;
    let join = |v: &[f64]| v.iter().map(|x| fmt_f64(*x)).collect::<Vec<_>>().join(" ");
    let d = vol.dims();
    let mut s = String::new();
    s.push_str(
        "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n",
    );
    match compressed_size {
        Some(n) => s.push_str(&format!(
            "CompressedData = True\nCompressedDataSize = {n}\n"
        )),
        None => s.push_str("CompressedData = False\n"),
    }
    s.push_str(&format!("TransformMatrix = {}\n", join(&tm)));
    s.push_str(&format!(
        "Offset = {}\n",
        join(&[origin.x, origin.y, origin.z])
    ));
    s.push_str("CenterOfRotation = 0 0 0\n");
    s.push_str(&format!("ElementSpacing = {}\n", join(&sp)));
    s.push_str(&format!("DimSize = {} {} {}\n", d[0], d[1], d[2]));
    s.push_str(&format!("ElementType = {}\n", met_name(T::DATATYPE)));
    Ok(s)
}

/// Write `vol` as MetaImage in LPS: attached for `.mha`, detached for `.mhd` (data in
/// `<name>.raw`, or `<name>.zraw` when compressed, next to the header). zlib-compressed if
/// `compressed`. Files are written atomically.
pub fn write_metaimage<T: VoxelType>(path: &Path, vol: &Volume<T>, compressed: bool) -> Result<()> {
    let payload: Option<Vec<u8>> = if compressed {
        let mut z = ZlibEncoder::new(Vec::new(), Compression::new(6));
        write_samples(&mut z, vol.data())?;
        Some(z.finish().map_err(write_err)?)
    } else {
        None
    };
    let header = header_text(vol, payload.as_ref().map(|p| p.len()))?;
    let put_data = |w: &mut dyn Write| -> Result<()> {
        match &payload {
            Some(p) => w.write_all(p).map_err(write_err),
            None => write_samples(w, vol.data()),
        }
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if name.to_ascii_lowercase().ends_with(".mhd") {
        let stem = &name[..name.len() - 4];
        let data_name = if compressed {
            format!("{stem}.zraw")
        } else {
            format!("{stem}.raw")
        };
        write_atomic(&data_path(path, &data_name), put_data)?;
        let text = format!("{header}ElementDataFile = {data_name}\n");
        write_atomic(path, |w| w.write_all(text.as_bytes()).map_err(write_err))
    } else {
        write_atomic(path, |w| {
            w.write_all(header.as_bytes()).map_err(write_err)?;
            w.write_all(b"ElementDataFile = LOCAL\n")
                .map_err(write_err)?;
            put_data(w)
        })
    }
}
