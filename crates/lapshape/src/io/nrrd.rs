//! NRRD images: `.nrrd` (attached data) and `.nhdr` (detached, `data file:` relative to the
//! header), encodings raw, gzip and (read only) ascii, all scalar types of [`DataType`].
//!
//! World frame: `space: left-posterior-superior` (LPS, ITK/Slicer's frame) is converted to
//! lapshape's RAS by negating world x and y; `right-anterior-superior` is taken as is and
//! `left-anterior-superior` negates x. A header without `space` is taken as LPS with axis-aligned
//! `spacings`, as ITK does. `space directions` are the world steps of one voxel along each axis
//! and `space origin` is the centre of the first voxel. Writing always produces 3D LPS.

use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::path::Path;

use flate2::read::MultiGzDecoder;
use flate2::write::GzEncoder;
use flate2::Compression;
use glam::{DMat4, DVec3, DVec4};

use crate::error::{Error, ErrorKind, Result};
use crate::image::{check_affine, Volume};
use crate::io::files::{write_atomic, write_err};
use crate::io::header::{check_dims, check_file_holds, ImageHeader, RawImage};
use crate::io::samples::{
    skip, write_samples, DataType, Encoding, SampleFormat, SampleStream, VoxelType,
};
use crate::io::text_header::{data_path, fmt_f64, read_text_header};
use crate::io::{ImageFormat, ReadLimits};

fn nrrd_type(t: &str) -> Result<DataType> {
    let t = t.trim().to_ascii_lowercase();
    Ok(match t.as_str() {
        "signed char" | "int8" | "int8_t" => DataType::I8,
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => DataType::U8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => {
            DataType::I16
        }
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => DataType::U16,
        "int" | "signed int" | "int32" | "int32_t" => DataType::I32,
        "uint" | "unsigned int" | "uint32" | "uint32_t" => DataType::U32,
        "longlong"
        | "long long"
        | "long long int"
        | "signed long long"
        | "signed long long int"
        | "int64"
        | "int64_t" => DataType::I64,
        "ulonglong" | "unsigned long long" | "unsigned long long int" | "uint64" | "uint64_t" => {
            DataType::U64
        }
        "float" => DataType::F32,
        "double" => DataType::F64,
        other => {
            return Err(Error::new(
                ErrorKind::UnsupportedFormat,
                format!(
                "NRRD type '{other}' is not supported (use a scalar integer, float or double type)"
            ),
            ))
        }
    })
}

fn type_name(dt: DataType) -> &'static str {
    match dt {
        DataType::I8 => "int8",
        DataType::U8 => "uint8",
        DataType::I16 => "int16",
        DataType::U16 => "uint16",
        DataType::I32 => "int32",
        DataType::U32 => "uint32",
        DataType::I64 => "int64",
        DataType::U64 => "uint64",
        DataType::F32 => "float",
        DataType::F64 => "double",
    }
}

/// Parse a vector "(x,y,z)"; returns the 3 components.
fn parse_vector(s: &str) -> Result<DVec3> {
    let s = s.trim();
    let inner = s
        .strip_prefix('(')
        .and_then(|r| r.strip_suffix(')'))
        .ok_or_else(|| Error::format(format!("'{s}' is not a NRRD vector like (1,0,0)")))?;
    let v: Vec<f64> = inner
        .split(',')
        .map(|c| c.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| Error::format(format!("'{s}' is not a vector of numbers")))?;
    if v.len() != 3 || v.iter().any(|x| !x.is_finite()) {
        return Err(Error::format(format!(
            "'{s}' must have 3 finite components (only 3D space is supported)"
        )));
    }
    Ok(DVec3::new(v[0], v[1], v[2]))
}

fn parse_directions(s: &str) -> Result<Vec<DVec3>> {
    let mut out = Vec::new();
    let mut rest = s.trim();
    while !rest.is_empty() {
        if rest.starts_with("none") {
            return Err(Error::new(
                ErrorKind::InvalidImage,
                "NRRD space directions contain 'none' (a non-spatial axis); only scalar 3D images are supported",
            ));
        }
        let end = rest.find(')').ok_or_else(|| {
            Error::format(format!("unterminated vector in space directions '{s}'"))
        })?;
        out.push(parse_vector(&rest[..=end])?);
        rest = rest[end + 1..].trim_start();
    }
    Ok(out)
}

/// Parse the header of `path` and position a stream at its first sample (crate-internal).
pub(crate) fn open(path: &Path, limits: &ReadLimits) -> Result<RawImage> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let mut r = BufReader::with_capacity(1 << 16, file);
    let (lines, offset) = read_text_header(&mut r, &|l: &str| l.trim().is_empty(), true, "NRRD")?;
    let magic = lines.first().map(|s| s.trim()).unwrap_or("");
    if !(magic.starts_with("NRRD000") && magic.len() == 8) {
        return Err(Error::format(format!(
            "not a NRRD file: the first line is '{}' (expected NRRD0001 … NRRD0005)",
            &magic.chars().take(40).collect::<String>()
        )));
    }
    let mut fields: Vec<(String, String)> = Vec::new();
    for line in &lines[1..] {
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') || t.contains(":=") {
            continue;
        }
        let (k, v) = t
            .split_once(": ")
            .or_else(|| t.split_once(':'))
            .ok_or_else(|| {
                Error::format(format!("NRRD header line '{t}' is not 'field: value'"))
            })?;
        fields.push((k.trim().to_ascii_lowercase(), v.trim().to_string()));
    }
    let get = |k: &str| fields.iter().find(|(f, _)| f == k).map(|(_, v)| v.as_str());
    let require = |k: &str| {
        get(k).ok_or_else(|| Error::format(format!("NRRD header lacks the required field '{k}'")))
    };
    let dtype = nrrd_type(require("type")?)?;
    let dim: i64 = require("dimension")?
        .parse()
        .map_err(|_| Error::format("NRRD 'dimension' is not an integer"))?;
    if dim != 3 {
        return Err(Error::new(
            ErrorKind::InvalidImage,
            format!("NRRD dimension {dim}: only 3D scalar images are supported"),
        ));
    }
    let sizes: Vec<i64> = require("sizes")?
        .split_whitespace()
        .map(|s| s.parse::<i64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| Error::format("NRRD 'sizes' are not integers"))?;
    let (dims, n) = check_dims(&sizes, dtype, limits)?;
    let encoding = require("encoding")?.to_ascii_lowercase();
    let (enc, gz) = match encoding.as_str() {
        "raw" => (Encoding::Binary, false),
        "gzip" | "gz" => (Encoding::Binary, true),
        "ascii" | "text" | "txt" => (Encoding::Ascii, false),
        other => {
            return Err(Error::new(
                ErrorKind::UnsupportedFormat,
                format!("NRRD encoding '{other}' is not supported (use raw, gzip or ascii)"),
            ))
        }
    };
    let big_endian = match get("endian").map(|s| s.to_ascii_lowercase()) {
        Some(e) if e == "big" => true,
        Some(e) if e == "little" => false,
        Some(e) => {
            return Err(Error::format(format!(
                "NRRD endian '{e}' is not little or big"
            )))
        }
        None => false,
    };
    // Frame and affine.
    let space = get("space").map(|s| s.to_ascii_lowercase());
    let flip = match space.as_deref() {
        Some("left-posterior-superior") | Some("lps") | None => DVec3::new(-1.0, -1.0, 1.0),
        Some("right-anterior-superior") | Some("ras") => DVec3::ONE,
        Some("left-anterior-superior") | Some("las") => DVec3::new(-1.0, 1.0, 1.0),
        Some(other) => {
            return Err(Error::new(
                ErrorKind::UnsupportedFormat,
                format!("NRRD space '{other}' is not supported (use left-posterior-superior or right-anterior-superior)"),
            ))
        }
    };
    let dirs = match get("space directions") {
        Some(s) => {
            let d = parse_directions(s)?;
            if d.len() != 3 {
                return Err(Error::format(format!(
                    "NRRD space directions give {} vectors for 3 axes",
                    d.len()
                )));
            }
            d
        }
        None => {
            let sp: Vec<f64> = match get("spacings") {
                Some(s) => s
                    .split_whitespace()
                    .map(|v| v.parse::<f64>())
                    .collect::<std::result::Result<_, _>>()
                    .map_err(|_| Error::format("NRRD 'spacings' are not numbers"))?,
                None => vec![1.0; 3],
            };
            if sp.len() != 3 || sp.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(Error::invalid_image(format!(
                    "NRRD spacings {sp:?} must be 3 finite positive numbers"
                )));
            }
            vec![
                DVec3::new(sp[0], 0.0, 0.0),
                DVec3::new(0.0, sp[1], 0.0),
                DVec3::new(0.0, 0.0, sp[2]),
            ]
        }
    };
    let origin = match get("space origin") {
        Some(s) => parse_vector(s)?,
        None => DVec3::ZERO,
    };
    let affine = DMat4::from_cols(
        (dirs[0] * flip).extend(0.0),
        (dirs[1] * flip).extend(0.0),
        (dirs[2] * flip).extend(0.0),
        (origin * flip).extend(1.0),
    );
    check_affine(&affine)
        .map_err(|e| Error::invalid_image(format!("NRRD space directions: {}", e.message())))?;
    if let Some(ls) = get("line skip") {
        if ls.trim() != "0" {
            return Err(Error::new(
                ErrorKind::UnsupportedFormat,
                "NRRD 'line skip' is not supported",
            ));
        }
    }
    let byte_skip: i64 = match get("byte skip") {
        Some(s) => s
            .trim()
            .parse()
            .map_err(|_| Error::format("NRRD 'byte skip' is not an integer"))?,
        None => 0,
    };
    if byte_skip < -1 {
        return Err(Error::format("NRRD 'byte skip' must be -1 or ≥ 0"));
    }
    let data_file = get("data file").or_else(|| get("datafile"));
    let (mut reader, data_len, data_offset): (Box<dyn Read>, u64, u64) = match data_file {
        Some(name) => {
            if name.starts_with("LIST") || name.split_whitespace().count() > 1 {
                return Err(Error::new(
                    ErrorKind::UnsupportedFormat,
                    "NRRD data split over several files is not supported",
                ));
            }
            let dp = data_path(path, name);
            let f = File::open(&dp).map_err(|e| {
                Error::new(
                    ErrorKind::Io,
                    format!("cannot open the NRRD data file {}: {e}", dp.display()),
                )
            })?;
            let len = f.metadata().map_err(|e| Error::io(&dp, e))?.len();
            (Box::new(BufReader::with_capacity(1 << 16, f)), len, 0)
        }
        None => {
            if path
                .extension()
                .map(|e| e.eq_ignore_ascii_case("nhdr"))
                .unwrap_or(false)
            {
                return Err(Error::format(
                    "detached NRRD header (.nhdr) without a 'data file' field",
                ));
            }
            (Box::new(r), file_len, offset)
        }
    };
    let total = n as u64 * dtype.size() as u64;
    let mut skip_bytes = byte_skip.max(0) as u64;
    if !gz && matches!(enc, Encoding::Binary) {
        if byte_skip == -1 {
            if data_len < data_offset + total {
                check_file_holds(data_len, data_offset, n, dtype)?;
            }
            skip_bytes = data_len - data_offset - total;
        }
        check_file_holds(data_len, data_offset + skip_bytes, n, dtype)?;
    } else if byte_skip == -1 {
        return Err(Error::format(
            "NRRD 'byte skip: -1' is only allowed with raw encoding",
        ));
    } else if skip_bytes > limits.max_bytes {
        // Compressed or text data: the length cannot be checked up front, so bound the bytes
        // the decoder would inflate just to skip them.
        return Err(Error::new(
            ErrorKind::TooLarge,
            format!(
                "NRRD 'byte skip: {skip_bytes}' exceeds the memory cap of {} bytes",
                limits.max_bytes
            ),
        ));
    }
    if gz {
        reader = Box::new(MultiGzDecoder::new(reader));
    }
    skip(reader.as_mut(), skip_bytes, "NRRD byte skip")?;
    Ok(RawImage {
        header: ImageHeader {
            format: ImageFormat::Nrrd,
            dims,
            affine,
            affine_source: format!(
                "space directions ({})",
                space.as_deref().unwrap_or("none: LPS assumed")
            ),
            samples: SampleFormat {
                dtype,
                big_endian,
                scaling: None,
                encoding: enc,
            },
            fields,
        },
        stream: SampleStream {
            reader,
            compressed: gz || matches!(enc, Encoding::Ascii),
        },
    })
}

/// How NRRD samples are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NrrdEncoding {
    /// Uncompressed little-endian samples.
    Raw,
    /// gzip-compressed samples (the default).
    #[default]
    Gzip,
}

/// The NRRD header text for `vol` (LPS), ending with the blank line; `data_file` for `.nhdr`.
fn header_text<T: VoxelType>(
    vol: &Volume<T>,
    enc: NrrdEncoding,
    data_file: Option<&str>,
) -> String {
    let a = vol.affine();
    let flip = DVec4::new(-1.0, -1.0, 1.0, 1.0);
    let col = |v: DVec4| {
        let v = v * flip;
        format!("({},{},{})", fmt_f64(v.x), fmt_f64(v.y), fmt_f64(v.z))
    };
    let d = vol.dims();
    let mut s = String::new();
    s.push_str("NRRD0004\n# written by lapshape\n");
    s.push_str(&format!("type: {}\n", type_name(T::DATATYPE)));
    s.push_str("dimension: 3\nspace: left-posterior-superior\n");
    s.push_str(&format!("sizes: {} {} {}\n", d[0], d[1], d[2]));
    s.push_str(&format!(
        "space directions: {} {} {}\n",
        col(a.x_axis),
        col(a.y_axis),
        col(a.z_axis)
    ));
    s.push_str("kinds: domain domain domain\n");
    s.push_str("endian: little\n");
    s.push_str(match enc {
        NrrdEncoding::Raw => "encoding: raw\n",
        NrrdEncoding::Gzip => "encoding: gzip\n",
    });
    s.push_str(&format!("space origin: {}\n", col(a.w_axis)));
    if let Some(f) = data_file {
        s.push_str(&format!("data file: {f}\n"));
    }
    s.push('\n');
    s
}

fn write_data<T: VoxelType>(w: &mut dyn Write, vol: &Volume<T>, enc: NrrdEncoding) -> Result<()> {
    match enc {
        NrrdEncoding::Raw => write_samples(w, vol.data()),
        NrrdEncoding::Gzip => {
            let mut g = GzEncoder::new(w, Compression::new(6));
            write_samples(&mut g, vol.data())?;
            g.finish().map_err(write_err)?;
            Ok(())
        }
    }
}

/// Write `vol` as NRRD in LPS: attached for `.nrrd`, detached for `.nhdr` (the data goes to
/// `<name>.raw` or `<name>.raw.gz` next to the header). Both files are written atomically.
pub fn write_nrrd<T: VoxelType>(path: &Path, vol: &Volume<T>, enc: NrrdEncoding) -> Result<()> {
    check_affine(&vol.affine())?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if name.to_ascii_lowercase().ends_with(".nhdr") {
        let stem = &name[..name.len() - 5];
        let data_name = match enc {
            NrrdEncoding::Raw => format!("{stem}.raw"),
            NrrdEncoding::Gzip => format!("{stem}.raw.gz"),
        };
        let dp = data_path(path, &data_name);
        write_atomic(&dp, |w| write_data(w, vol, enc))?;
        let text = header_text(vol, enc, Some(&data_name));
        write_atomic(path, |w| w.write_all(text.as_bytes()).map_err(write_err))
    } else {
        let text = header_text(vol, enc, None);
        write_atomic(path, |w| {
            w.write_all(text.as_bytes()).map_err(write_err)?;
            write_data(w, vol, enc)
        })
    }
}
