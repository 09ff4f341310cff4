//! NIfTI-1 (`.nii`, `.nii.gz`: read and write) and NIfTI-2 (read) single-file images.
//!
//! Hand-written so that every declared size is checked before anything is allocated: the
//! 348-byte (NIfTI-1) or 540-byte (NIfTI-2) header is parsed, the byte order detected from
//! `sizeof_hdr`, the grid checked against [`ReadLimits`] and, for uncompressed files, against
//! the file length; gzip data is inflated as a stream, never beyond the declared size.
//!
//! The affine follows the NIfTI standard: the sform when `sform_code > 0`, else the qform
//! (quaternion; `qfac` = −1 when `pixdim[0]` is −1, any other value, odd ones such as 0 or 2
//! included, counting as +1)
//! when `qform_code > 0`, else the `pixdim` scaling. It maps voxel centres to world RAS mm,
//! which is NIfTI's own convention, so no flip is needed. `scl_slope`/`scl_inter` are applied
//! when the slope is non-zero and finite.
//!
//! Writing produces NIfTI-1 with an exact sform and a qform derived from the affine's rotation
//! by polar decomposition (`qfac = −1` for a negative determinant); both codes are 1 (scanner).
//! NIfTI stores these in `f32`, so the affine survives a round trip to `f32` precision.

use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::path::Path;

use flate2::read::MultiGzDecoder;
use flate2::write::GzEncoder;
use flate2::Compression;
use glam::{DMat3, DMat4, DVec3, DVec4};

use crate::error::{Error, ErrorKind, Result, ResultExt};
use crate::image::{check_affine, Volume};
use crate::io::files::write_err;
use crate::io::header::{check_dims, check_file_holds, ImageHeader, RawImage};
use crate::io::samples::{
    fill, skip, write_samples, DataType, Encoding, SampleFormat, SampleStream, VoxelType,
};
use crate::io::{ImageFormat, ReadLimits};

/// The fields of a NIfTI-1 or NIfTI-2 header that lapshape uses (NIfTI-2 fields widened).
#[derive(Debug, Clone, PartialEq)]
pub struct NiftiHeader {
    /// 1 or 2.
    pub version: u8,
    /// Whether the header (and data) are big-endian.
    pub big_endian: bool,
    /// `dim[0..8]`.
    pub dim: [i64; 8],
    /// The NIfTI datatype code.
    pub datatype: i16,
    /// Bits per voxel as declared.
    pub bitpix: i16,
    /// `pixdim[0..8]` (`pixdim[0]` is qfac).
    pub pixdim: [f64; 8],
    /// Byte offset of the data in the file.
    pub vox_offset: f64,
    /// Intensity slope (0 = none).
    pub scl_slope: f64,
    /// Intensity intercept.
    pub scl_inter: f64,
    /// Units code.
    pub xyzt_units: i32,
    /// Intent code.
    pub intent_code: i32,
    /// The description string.
    pub descrip: String,
    /// qform code (0 = no qform).
    pub qform_code: i32,
    /// sform code (0 = no sform).
    pub sform_code: i32,
    /// `quatern_b, quatern_c, quatern_d`.
    pub quatern: [f64; 3],
    /// `qoffset_x, qoffset_y, qoffset_z`.
    pub qoffset: [f64; 3],
    /// `srow_x, srow_y, srow_z`.
    pub srow: [[f64; 4]; 3],
}

impl NiftiHeader {
    /// Parse a header from its bytes (348 for NIfTI-1, 540 for NIfTI-2).
    pub fn parse(b: &[u8]) -> Result<Self> {
        if b.len() < 4 {
            return Err(Error::format("file too short for a NIfTI header"));
        }
        let first = [b[0], b[1], b[2], b[3]];
        let (version, big) = match (i32::from_le_bytes(first), i32::from_be_bytes(first)) {
            (348, _) => (1u8, false),
            (_, 348) => (1, true),
            (540, _) => (2, false),
            (_, 540) => (2, true),
            (v, _) => {
                return Err(Error::format(format!(
                "not a NIfTI file: sizeof_hdr is {v} (expected 348 for NIfTI-1 or 540 for NIfTI-2)"
            )))
            }
        };
        let need = if version == 1 { 348 } else { 540 };
        if b.len() < need {
            return Err(Error::format(format!(
                "NIfTI-{version} header truncated: {} of {need} bytes",
                b.len()
            )));
        }
        let r = Rd { b, big };
        let h = if version == 1 {
            let magic = &b[344..348];
            if magic == b"ni1\0" {
                return Err(Error::new(
                    ErrorKind::UnsupportedFormat,
                    "this is the header of a .hdr/.img pair (magic 'ni1'); only single-file .nii is supported — convert it to .nii",
                ));
            }
            if magic != b"n+1\0" {
                return Err(Error::format(format!(
                    "bad NIfTI-1 magic {:?} (expected \"n+1\")",
                    String::from_utf8_lossy(magic)
                )));
            }
            let mut dim = [0i64; 8];
            let mut pixdim = [0f64; 8];
            for i in 0..8 {
                dim[i] = r.i16(40 + 2 * i) as i64;
                pixdim[i] = r.f32(76 + 4 * i);
            }
            let mut srow = [[0.0; 4]; 3];
            for (row, s) in srow.iter_mut().enumerate() {
                for (c, v) in s.iter_mut().enumerate() {
                    *v = r.f32(280 + 16 * row + 4 * c);
                }
            }
            NiftiHeader {
                version,
                big_endian: big,
                dim,
                datatype: r.i16(70),
                bitpix: r.i16(72),
                pixdim,
                vox_offset: r.f32(108),
                scl_slope: r.f32(112),
                scl_inter: r.f32(116),
                xyzt_units: b[123] as i32,
                intent_code: r.i16(68) as i32,
                descrip: cstr(&b[148..228]),
                qform_code: r.i16(252) as i32,
                sform_code: r.i16(254) as i32,
                quatern: [r.f32(256), r.f32(260), r.f32(264)],
                qoffset: [r.f32(268), r.f32(272), r.f32(276)],
                srow,
            }
        } else {
            let magic = &b[4..12];
            if &magic[..4] != b"n+2\0" {
                return Err(Error::new(
                    if &magic[..4] == b"ni2\0" {
                        ErrorKind::UnsupportedFormat
                    } else {
                        ErrorKind::Format
                    },
                    format!(
                        "bad NIfTI-2 magic {:?} (expected \"n+2\"; .hdr/.img pairs are not supported)",
                        String::from_utf8_lossy(&magic[..4])
                    ),
                ));
            }
            let mut dim = [0i64; 8];
            let mut pixdim = [0f64; 8];
            for i in 0..8 {
                dim[i] = r.i64(16 + 8 * i);
                pixdim[i] = r.f64(104 + 8 * i);
            }
            let mut srow = [[0.0; 4]; 3];
            for (row, s) in srow.iter_mut().enumerate() {
                for (c, v) in s.iter_mut().enumerate() {
                    *v = r.f64(400 + 32 * row + 8 * c);
                }
            }
            NiftiHeader {
                version,
                big_endian: big,
                dim,
                datatype: r.i16(12),
                bitpix: r.i16(14),
                pixdim,
                vox_offset: r.i64(168) as f64,
                scl_slope: r.f64(176),
                scl_inter: r.f64(184),
                xyzt_units: r.i32(500),
                intent_code: r.i32(504),
                descrip: cstr(&b[240..320]),
                qform_code: r.i32(344),
                sform_code: r.i32(348),
                quatern: [r.f64(352), r.f64(360), r.f64(368)],
                qoffset: [r.f64(376), r.f64(384), r.f64(392)],
                srow,
            }
        };
        Ok(h)
    }

    /// Header size in bytes (348 or 540).
    pub fn size(&self) -> u64 {
        if self.version == 1 {
            348
        } else {
            540
        }
    }

    /// The sample type, or an error for complex, RGB, binary or unknown codes.
    pub fn data_type(&self) -> Result<DataType> {
        Ok(match self.datatype {
            2 => DataType::U8,
            4 => DataType::I16,
            8 => DataType::I32,
            16 => DataType::F32,
            64 => DataType::F64,
            256 => DataType::I8,
            512 => DataType::U16,
            768 => DataType::U32,
            1024 => DataType::I64,
            1280 => DataType::U64,
            code => {
                let name = match code {
                    1 => "binary (1 bit)",
                    32 => "complex64",
                    128 => "rgb24",
                    1536 => "float128",
                    1792 => "complex128",
                    2048 => "complex256",
                    2304 => "rgba32",
                    _ => "unknown",
                };
                return Err(Error::new(
                    ErrorKind::UnsupportedFormat,
                    format!(
                        "NIfTI datatype {code} ({name}) is not supported; convert the image to a real scalar type (uint8 … float64)"
                    ),
                ));
            }
        })
    }

    /// The three spatial dimensions (dims 4–7 must be 1; fewer than 3 dims pad with 1).
    pub fn spatial_dims(&self) -> Result<[i64; 3]> {
        let nd = self.dim[0];
        if !(1..=7).contains(&nd) {
            return Err(Error::format(format!(
                "dim[0] = {nd} is not a valid number of dimensions (1–7)"
            )));
        }
        let nd = nd as usize;
        for i in 1..=nd {
            if self.dim[i] <= 0 {
                return Err(Error::format(format!(
                    "dim[{i}] = {} must be positive",
                    self.dim[i]
                )));
            }
        }
        for i in 4..=nd {
            if self.dim[i] > 1 {
                return Err(Error::new(
                    ErrorKind::InvalidImage,
                    format!(
                        "the image has {} samples along dimension {i}; only 3D images are supported (extract one volume first)",
                        self.dim[i]
                    ),
                ));
            }
        }
        let d = |i: usize| if i <= nd { self.dim[i] } else { 1 };
        Ok([d(1), d(2), d(3)])
    }

    /// `qfac`: −1 if `pixdim[0]` is −1, else +1 (the standard allows only ±1; other values,
    /// which some writers leave, are read as +1).
    pub fn qfac(&self) -> f64 {
        if self.pixdim[0] == -1.0 {
            -1.0
        } else {
            1.0
        }
    }

    fn spacing(&self) -> Result<[f64; 3]> {
        let s = [self.pixdim[1], self.pixdim[2], self.pixdim[3]];
        if s.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(Error::invalid_image(format!(
                "pixdim[1..3] = {s:?} must be finite and positive (zero, negative or NaN voxel size)"
            )));
        }
        Ok(s)
    }

    /// The affine of the qform (quaternion, qfac, pixdim and qoffset).
    pub fn qform_affine(&self) -> Result<DMat4> {
        let [b, c, d] = self.quatern;
        if !(b.is_finite() && c.is_finite() && d.is_finite()) {
            return Err(Error::invalid_image("the qform quaternion is not finite"));
        }
        let r = quatern_to_rotation(b, c, d);
        let [dx, dy, dz] = self.spacing()?;
        let lin = DMat3::from_cols(r.x_axis * dx, r.y_axis * dy, r.z_axis * (dz * self.qfac()));
        let off = DVec3::from_array(self.qoffset);
        let m = affine_from(lin, off);
        check_affine(&m).map_err(|e| Error::invalid_image(format!("qform: {}", e.message())))?;
        Ok(m)
    }

    /// The affine of the sform rows.
    pub fn sform_affine(&self) -> Result<DMat4> {
        let s = self.srow;
        let m = DMat4::from_cols(
            DVec4::new(s[0][0], s[1][0], s[2][0], 0.0),
            DVec4::new(s[0][1], s[1][1], s[2][1], 0.0),
            DVec4::new(s[0][2], s[1][2], s[2][2], 0.0),
            DVec4::new(s[0][3], s[1][3], s[2][3], 1.0),
        );
        check_affine(&m).map_err(|e| Error::invalid_image(format!("sform: {}", e.message())))?;
        Ok(m)
    }

    /// The affine lapshape uses (sform, else qform, else pixdim) and its source name.
    pub fn affine(&self) -> Result<(DMat4, &'static str)> {
        if self.sform_code > 0 {
            Ok((self.sform_affine()?, "sform"))
        } else if self.qform_code > 0 {
            Ok((self.qform_affine()?, "qform"))
        } else {
            let [dx, dy, dz] = self.spacing()?;
            let m = affine_from(DMat3::from_diagonal(DVec3::new(dx, dy, dz)), DVec3::ZERO);
            Ok((m, "pixdim"))
        }
    }
}

struct Rd<'a> {
    b: &'a [u8],
    big: bool,
}

macro_rules! rd {
    ($name:ident, $t:ty, $n:literal) => {
        fn $name(&self, o: usize) -> $t {
            let mut a = [0u8; $n];
            a.copy_from_slice(&self.b[o..o + $n]);
            if self.big {
                <$t>::from_be_bytes(a)
            } else {
                <$t>::from_le_bytes(a)
            }
        }
    };
}

impl Rd<'_> {
    rd!(i16, i16, 2);
    rd!(i32, i32, 4);
    rd!(i64, i64, 8);
    rd!(f64, f64, 8);
    fn f32(&self, o: usize) -> f64 {
        let mut a = [0u8; 4];
        a.copy_from_slice(&self.b[o..o + 4]);
        (if self.big {
            f32::from_be_bytes(a)
        } else {
            f32::from_le_bytes(a)
        }) as f64
    }
}

fn cstr(b: &[u8]) -> String {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

fn affine_from(lin: DMat3, off: DVec3) -> DMat4 {
    DMat4::from_cols(
        lin.x_axis.extend(0.0),
        lin.y_axis.extend(0.0),
        lin.z_axis.extend(0.0),
        off.extend(1.0),
    )
}

/// The rotation of the unit quaternion (a, b, c, d) with a = √(1 − b² − c² − d²) (NIfTI-1).
pub fn quatern_to_rotation(b: f64, c: f64, d: f64) -> DMat3 {
    let (mut a, mut b, mut c, mut d) = (1.0 - (b * b + c * c + d * d), b, c, d);
    if a < 1e-7 {
        let n = (b * b + c * c + d * d).sqrt();
        if n > 0.0 {
            b /= n;
            c /= n;
            d /= n;
        }
        a = 0.0;
    } else {
        a = a.sqrt();
    }
    // Rows of R as in nifti1_io's quatern_to_mat44; DMat3::from_cols takes columns.
    let r = [
        [
            a * a + b * b - c * c - d * d,
            2.0 * (b * c - a * d),
            2.0 * (b * d + a * c),
        ],
        [
            2.0 * (b * c + a * d),
            a * a + c * c - b * b - d * d,
            2.0 * (c * d - a * b),
        ],
        [
            2.0 * (b * d - a * c),
            2.0 * (c * d + a * b),
            a * a + d * d - c * c - b * b,
        ],
    ];
    DMat3::from_cols(
        DVec3::new(r[0][0], r[1][0], r[2][0]),
        DVec3::new(r[0][1], r[1][1], r[2][1]),
        DVec3::new(r[0][2], r[1][2], r[2][2]),
    )
}

/// The closest orthogonal matrix to `m` (polar decomposition by Newton iteration).
fn polar_orthogonal(m: DMat3) -> DMat3 {
    let mut x = m;
    for _ in 0..100 {
        let next = (x + x.inverse().transpose()) * 0.5;
        let diff = (next - x)
            .to_cols_array()
            .iter()
            .map(|v| v.abs())
            .fold(0.0, f64::max);
        x = next;
        if diff < 1e-15 {
            break;
        }
    }
    x
}

/// The qform of an affine: `(quatern_b, c, d, qfac, pixdim[1..3])`, following nifti1_io's
/// `mat44_to_quatern` (column lengths as spacing, polar decomposition for the rotation, qfac = −1
/// and the third column negated when the determinant is negative).
pub fn affine_to_quatern(affine: &DMat4) -> Result<([f64; 3], f64, [f64; 3])> {
    check_affine(affine)?;
    let lin = DMat3::from_mat4(*affine);
    let sp = [
        lin.x_axis.length(),
        lin.y_axis.length(),
        lin.z_axis.length(),
    ];
    let n = DMat3::from_cols(lin.x_axis / sp[0], lin.y_axis / sp[1], lin.z_axis / sp[2]);
    let mut p = polar_orthogonal(n);
    let qfac = if p.determinant() < 0.0 {
        p.z_axis = -p.z_axis;
        -1.0
    } else {
        1.0
    };
    // r[row][col]
    let r = |i: usize, j: usize| p.col(j)[i];
    let (r11, r12, r13) = (r(0, 0), r(0, 1), r(0, 2));
    let (r21, r22, r23) = (r(1, 0), r(1, 1), r(1, 2));
    let (r31, r32, r33) = (r(2, 0), r(2, 1), r(2, 2));
    let mut a = r11 + r22 + r33 + 1.0;
    let (b, c, d);
    if a > 0.5 {
        a = 0.5 * a.sqrt();
        b = 0.25 * (r32 - r23) / a;
        c = 0.25 * (r13 - r31) / a;
        d = 0.25 * (r21 - r12) / a;
    } else {
        let xd = 1.0 + r11 - (r22 + r33);
        let yd = 1.0 + r22 - (r11 + r33);
        let zd = 1.0 + r33 - (r11 + r22);
        let (mut bb, mut cc, mut dd);
        if xd > 1.0 {
            bb = 0.5 * xd.sqrt();
            cc = 0.25 * (r12 + r21) / bb;
            dd = 0.25 * (r13 + r31) / bb;
            a = 0.25 * (r32 - r23) / bb;
        } else if yd > 1.0 {
            cc = 0.5 * yd.sqrt();
            bb = 0.25 * (r12 + r21) / cc;
            dd = 0.25 * (r23 + r32) / cc;
            a = 0.25 * (r13 - r31) / cc;
        } else {
            dd = 0.5 * zd.sqrt();
            bb = 0.25 * (r13 + r31) / dd;
            cc = 0.25 * (r23 + r32) / dd;
            a = 0.25 * (r21 - r12) / dd;
        }
        if a < 0.0 {
            bb = -bb;
            cc = -cc;
            dd = -dd;
        }
        b = bb;
        c = cc;
        d = dd;
    }
    Ok(([b, c, d], qfac, sp))
}

/// Read only the header of a `.nii` / `.nii.gz` file (gzip by extension).
pub fn read_header(path: &Path) -> Result<NiftiHeader> {
    let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
    let gz = is_gzip(&mut file).map_err(|e| Error::io(path, e))?;
    let mut r = reader(file, gz);
    read_header_from(r.as_mut()).at(path)
}

/// Whether the file starts with the gzip magic bytes (the stream is rewound).
fn is_gzip(file: &mut File) -> std::io::Result<bool> {
    use std::io::{Seek, SeekFrom};
    let mut m = [0u8; 2];
    let mut got = 0;
    while got < 2 {
        match file.read(&mut m[got..])? {
            0 => break,
            k => got += k,
        }
    }
    file.seek(SeekFrom::Start(0))?;
    Ok(got == 2 && m == [0x1f, 0x8b])
}

fn reader(file: File, gz: bool) -> Box<dyn Read> {
    let buf = BufReader::with_capacity(1 << 16, file);
    if gz {
        Box::new(MultiGzDecoder::new(buf))
    } else {
        Box::new(buf)
    }
}

fn read_header_from(r: &mut dyn Read) -> Result<NiftiHeader> {
    let mut b = vec![0u8; 540];
    let got = fill(r, &mut b[..4], "NIfTI header")?;
    if got < 4 {
        return Err(Error::format(format!(
            "file too short for a NIfTI header ({got} bytes)"
        )));
    }
    let first = [b[0], b[1], b[2], b[3]];
    let size = if i32::from_le_bytes(first) == 540 || i32::from_be_bytes(first) == 540 {
        540
    } else {
        348
    };
    let got = 4 + fill(r, &mut b[4..size], "NIfTI header")?;
    NiftiHeader::parse(&b[..got])
}

/// Parse the header of `path` and position a stream at its first sample (crate-internal).
/// Whether the data is gzip-compressed is decided by the file's first bytes, not its name, so a
/// plain file named `.nii.gz` (or a compressed one named `.nii`) is still read.
pub(crate) fn open(path: &Path, limits: &ReadLimits) -> Result<RawImage> {
    let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
    let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let gz = is_gzip(&mut file).map_err(|e| Error::io(path, e))?;
    let mut r = reader(file, gz);
    let h = read_header_from(r.as_mut())?;
    let dtype = h.data_type()?;
    let (dims, n) = check_dims(&h.spatial_dims()?, dtype, limits)?;
    let (affine, source) = h.affine()?;
    if !(h.vox_offset.is_finite() && h.vox_offset >= 0.0) {
        return Err(Error::format(format!(
            "vox_offset {} is not a valid byte offset",
            h.vox_offset
        )));
    }
    let mut offset = h.vox_offset as u64;
    if offset == 0 {
        offset = h.size() + 4;
    }
    if offset < h.size() {
        return Err(Error::format(format!(
            "vox_offset {offset} lies inside the {}-byte header",
            h.size()
        )));
    }
    if gz {
        if offset > limits.max_bytes {
            return Err(Error::new(
                ErrorKind::TooLarge,
                format!("vox_offset {offset} exceeds the memory cap"),
            ));
        }
    } else {
        check_file_holds(file_len, offset, n, dtype)?;
    }
    skip(r.as_mut(), offset - h.size(), "NIfTI extensions")?;
    let scaling = if h.scl_slope != 0.0 && h.scl_slope.is_finite() {
        let inter = if h.scl_inter.is_finite() {
            h.scl_inter
        } else {
            0.0
        };
        if h.scl_slope == 1.0 && inter == 0.0 {
            None
        } else {
            Some((h.scl_slope, inter))
        }
    } else {
        None
    };
    let header = vec![
        ("version".to_string(), format!("NIfTI-{}", h.version)),
        ("sform_code".to_string(), h.sform_code.to_string()),
        ("qform_code".to_string(), h.qform_code.to_string()),
        ("pixdim".to_string(), format!("{:?}", &h.pixdim[..4])),
        ("scl_slope".to_string(), h.scl_slope.to_string()),
        ("scl_inter".to_string(), h.scl_inter.to_string()),
        ("xyzt_units".to_string(), h.xyzt_units.to_string()),
        ("intent_code".to_string(), h.intent_code.to_string()),
        ("descrip".to_string(), h.descrip.clone()),
    ];
    Ok(RawImage {
        header: ImageHeader {
            format: ImageFormat::Nifti { gz },
            dims,
            affine,
            affine_source: source.to_string(),
            samples: SampleFormat {
                dtype,
                big_endian: h.big_endian,
                scaling,
                encoding: Encoding::Binary,
            },
            fields: header,
        },
        stream: SampleStream {
            reader: r,
            compressed: gz,
        },
    })
}

fn nifti_code(dt: DataType) -> (i16, i16) {
    let code = match dt {
        DataType::U8 => 2,
        DataType::I16 => 4,
        DataType::I32 => 8,
        DataType::F32 => 16,
        DataType::F64 => 64,
        DataType::I8 => 256,
        DataType::U16 => 512,
        DataType::U32 => 768,
        DataType::I64 => 1024,
        DataType::U64 => 1280,
    };
    (code, 8 * dt.size() as i16)
}

/// Build the 352 bytes (header and empty extension flag) of a NIfTI-1 file for `vol`.
pub fn nifti1_header<T: VoxelType>(vol: &Volume<T>) -> Result<Vec<u8>> {
    let affine = vol.affine();
    let (quat, qfac, sp) = affine_to_quatern(&affine)?;
    let mut h = vec![0u8; 352];
    let put =
        |h: &mut Vec<u8>, o: usize, bytes: &[u8]| h[o..o + bytes.len()].copy_from_slice(bytes);
    put(&mut h, 0, &348i32.to_le_bytes());
    let dims = vol.dims();
    let mut dim = [3i16, 1, 1, 1, 1, 1, 1, 1];
    for i in 0..3 {
        dim[i + 1] = i16::try_from(dims[i]).map_err(|_| {
            Error::invalid_input(format!(
                "dimension {} exceeds NIfTI-1's limit of 32767 voxels per axis",
                dims[i]
            ))
        })?;
    }
    for (i, d) in dim.iter().enumerate() {
        put(&mut h, 40 + 2 * i, &d.to_le_bytes());
    }
    let (code, bitpix) = nifti_code(T::DATATYPE);
    put(&mut h, 70, &code.to_le_bytes());
    put(&mut h, 72, &bitpix.to_le_bytes());
    let pixdim = [qfac, sp[0], sp[1], sp[2], 1.0, 1.0, 1.0, 1.0];
    for (i, p) in pixdim.iter().enumerate() {
        put(&mut h, 76 + 4 * i, &(*p as f32).to_le_bytes());
    }
    put(&mut h, 108, &352f32.to_le_bytes());
    put(&mut h, 112, &1f32.to_le_bytes());
    put(&mut h, 116, &0f32.to_le_bytes());
    h[123] = 2; // millimetres
    let desc = b"lapshape";
    put(&mut h, 148, desc);
    put(&mut h, 252, &1i16.to_le_bytes());
    put(&mut h, 254, &1i16.to_le_bytes());
    for (i, q) in quat.iter().enumerate() {
        put(&mut h, 256 + 4 * i, &(*q as f32).to_le_bytes());
    }
    let t = affine.w_axis;
    for (i, v) in [t.x, t.y, t.z].iter().enumerate() {
        put(&mut h, 268 + 4 * i, &(*v as f32).to_le_bytes());
    }
    for row in 0..3 {
        let r = affine.row(row);
        for (c, v) in r.to_array().iter().enumerate() {
            put(&mut h, 280 + 16 * row + 4 * c, &(*v as f32).to_le_bytes());
        }
    }
    put(&mut h, 344, b"n+1\0");
    Ok(h)
}

/// Write `vol` as NIfTI-1 to `w`, gzip-compressed if `gz`.
pub fn write_nifti<T: VoxelType>(w: &mut dyn Write, vol: &Volume<T>, gz: bool) -> Result<()> {
    let header = nifti1_header(vol)?;
    if gz {
        let mut enc = GzEncoder::new(w, Compression::new(6));
        enc.write_all(&header).map_err(write_err)?;
        write_samples(&mut enc, vol.data())?;
        enc.finish().map_err(write_err)?;
    } else {
        w.write_all(&header).map_err(write_err)?;
        write_samples(w, vol.data())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_round_trips_rotations_with_flip() {
        let rot = DMat3::from_axis_angle(DVec3::new(1.0, 2.0, -0.5).normalize(), 2.5);
        for flip in [1.0, -1.0] {
            let lin = DMat3::from_cols(rot.x_axis * 0.7, rot.y_axis * 1.3, rot.z_axis * 2.1 * flip);
            let aff = affine_from(lin, DVec3::new(1.0, 2.0, 3.0));
            let (q, qfac, sp) = affine_to_quatern(&aff).unwrap();
            assert_eq!(qfac, flip);
            let r = quatern_to_rotation(q[0], q[1], q[2]);
            let back =
                DMat3::from_cols(r.x_axis * sp[0], r.y_axis * sp[1], r.z_axis * sp[2] * qfac);
            assert!((back - lin).to_cols_array().iter().all(|v| v.abs() < 1e-12));
        }
    }

    #[test]
    fn complex_datatype_is_rejected() {
        let vol = Volume::new([1, 1, 1], vec![0u8], DMat4::IDENTITY).unwrap();
        let mut h = nifti1_header(&vol).unwrap();
        h[70..72].copy_from_slice(&32i16.to_le_bytes());
        let e = NiftiHeader::parse(&h).unwrap().data_type().unwrap_err();
        assert!(e.message().contains("complex64"));
    }
}
