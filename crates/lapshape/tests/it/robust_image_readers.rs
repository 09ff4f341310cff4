//! Robustness of the image readers (NIfTI `.nii`/`.nii.gz`, NRRD, MetaImage): small valid files
//! written by the library are truncated, bit-flipped, overwritten and replaced by random bytes;
//! every variant must give `Ok` or a typed error that names the file — never a panic, a hang or
//! an allocation beyond the declared (and checked) size. Named tests cover hand-made headers:
//! huge dimensions, zero/negative/NaN spacing, singular or non-finite affines, 4D images, wrong
//! compressed streams.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use glam::{DMat4, DVec3};
use lapshape::image::label::LabelSelector;
use lapshape::io::image::{read_image_with_limits, read_mask, write_image};
use lapshape::io::metaimage::write_metaimage;
use lapshape::io::nrrd::{write_nrrd, NrrdEncoding};
use lapshape::io::ReadLimits;
use lapshape::{ErrorKind, Volume};
use proptest::prelude::*;

/// A 64 MiB cap: far above every sample here, far below what a corrupt header might declare.
const LIMITS: ReadLimits = ReadLimits {
    max_bytes: 64 << 20,
};

/// A small label volume with a non-trivial (rotated, anisotropic) affine.
fn volume() -> Volume<i16> {
    let dims = [5, 4, 3];
    let data: Vec<i16> = (0..60).map(|i| (i % 7) as i16 - 1).collect();
    let a = DMat4::from_cols(
        glam::DVec4::new(0.0, 1.5, 0.0, 0.0),
        glam::DVec4::new(-0.8, 0.0, 0.0, 0.0),
        glam::DVec4::new(0.0, 0.0, 2.0, 0.0),
        glam::DVec4::new(10.0, -4.0, 3.0, 1.0),
    );
    Volume::new(dims, data, a).unwrap()
}

/// Valid sample files: (file name, bytes).
fn samples() -> &'static [(&'static str, Vec<u8>)] {
    static S: OnceLock<Vec<(&'static str, Vec<u8>)>> = OnceLock::new();
    S.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let vol = volume();
        let mut out = Vec::new();
        for name in ["a.nii", "b.nii.gz", "c.nrrd", "e.mha"] {
            let p = dir.path().join(name);
            write_image(&p, &vol).unwrap();
            out.push((name, std::fs::read(&p).unwrap()));
        }
        let p = dir.path().join("d.nrrd");
        write_nrrd(&p, &vol, NrrdEncoding::Raw).unwrap();
        out.push(("d.nrrd", std::fs::read(&p).unwrap()));
        let p = dir.path().join("f.mha");
        write_metaimage(&p, &vol, false).unwrap();
        out.push(("f.mha", std::fs::read(&p).unwrap()));
        // ASCII NRRD, hand-written (the writer does not produce it).
        let mut t = String::from(
            "NRRD0004\ntype: short\ndimension: 3\nsizes: 5 4 3\nencoding: ascii\nspacings: 1 1 2\n\n",
        );
        for v in vol.data() {
            t.push_str(&format!("{v} "));
        }
        t.push('\n');
        out.push(("g.nrrd", t.into_bytes()));
        out
    })
}

/// Write `bytes` as `name` in a fresh folder and read it both ways; check the outcome is `Ok`
/// (with consistent sizes) or a typed error that names the file. Returns whether it was `Ok`.
fn check_read(name: &str, bytes: &[u8]) -> bool {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join(name);
    std::fs::write(&p, bytes).unwrap();
    let r = read_image_with_limits(&p, &LIMITS);
    let m = read_mask(&p, &LabelSelector::NonZero, &LIMITS);
    match (&r, &m) {
        (Ok(img), Ok(mask)) => {
            let d = img.volume.dims();
            assert_eq!(img.volume.data().len(), d[0] * d[1] * d[2]);
            assert_eq!(mask.dims(), d);
            assert!((d[0] * d[1] * d[2]) as u64 * 4 <= LIMITS.max_bytes);
        }
        (Err(e), _) | (_, Err(e)) => {
            assert_eq!(e.path(), Some(p.as_path()), "error names the file: {e}");
            assert!(!e.message().is_empty());
            assert!(e.to_string().contains(name), "{e}");
        }
    }
    // Both entry points must agree on whether the file is readable.
    assert_eq!(
        r.is_ok(),
        m.is_ok(),
        "{:?} vs {:?}",
        r.as_ref().err(),
        m.as_ref().err()
    );
    r.is_ok()
}

fn sample_strategy() -> impl Strategy<Value = usize> {
    0..samples().len()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 800, failure_persistence: None, ..ProptestConfig::default() })]

    /// Every strict prefix of a valid file is rejected (the data is incomplete).
    #[test]
    fn truncation_is_an_error(s in sample_strategy(), cut in 0.0f64..1.0) {
        let (name, bytes) = &samples()[s];
        let n = ((bytes.len() as f64) * cut) as usize;
        // ASCII data may end in whitespace that carries no value.
        prop_assume!(!(name.starts_with('g') && n >= bytes.len() - 2));
        prop_assert!(!check_read(name, &bytes[..n]), "{} cut at {} of {}", name, n, bytes.len());
    }

    /// Flipping one to four bits anywhere gives Ok or a typed error.
    #[test]
    fn bit_flips_are_handled(s in sample_strategy(), flips in prop::collection::vec((any::<prop::sample::Index>(), 0u8..8), 1..5)) {
        let (name, bytes) = &samples()[s];
        let mut b = bytes.clone();
        for (i, bit) in flips {
            let k = i.index(b.len());
            b[k] ^= 1 << bit;
        }
        check_read(name, &b);
    }

    /// Overwriting a short run with random bytes (headers, counts, streams) is handled.
    #[test]
    fn overwrites_are_handled(s in sample_strategy(), at in any::<prop::sample::Index>(), junk in prop::collection::vec(any::<u8>(), 1..12)) {
        let (name, bytes) = &samples()[s];
        let mut b = bytes.clone();
        let k = at.index(b.len());
        for (j, v) in junk.into_iter().enumerate() {
            if k + j < b.len() { b[k + j] = v; }
        }
        check_read(name, &b);
    }

    /// Random bytes under every image extension are rejected without panicking.
    #[test]
    fn random_bytes_are_rejected(ext in prop::sample::select(vec!["nii", "nii.gz", "nrrd", "mha"]), junk in prop::collection::vec(any::<u8>(), 0..600)) {
        let name = format!("r.{}", ext);
        prop_assert!(!check_read(&name, &junk));
    }

    /// A valid text header followed by random bytes in place of the data is handled.
    #[test]
    fn random_payload_after_valid_header(s in 2usize..7, junk in prop::collection::vec(any::<u8>(), 0..200)) {
        let (name, bytes) = &samples()[s];
        let head = header_len(bytes);
        let mut b = bytes[..head].to_vec();
        b.extend_from_slice(&junk);
        check_read(name, &b);
    }
}

/// Length of a text header (NRRD: up to the blank line; MetaImage: the ElementDataFile line).
fn header_len(b: &[u8]) -> usize {
    if let Some(i) = b.windows(2).position(|w| w == b"\n\n") {
        return i + 2;
    }
    let s = String::from_utf8_lossy(b);
    if let Some(i) = s.find("ElementDataFile") {
        return i + s[i..].find('\n').map(|j| j + 1).unwrap_or(0);
    }
    b.len()
}

// ---------------------------------------------------------------------------------------------
// Hand-made headers.

/// A NIfTI-1 header (348 bytes + 4 extension bytes) for `dims` of `datatype` with `pixdim`.
fn nifti1(dims: &[i16], datatype: i16, bitpix: i16, pixdim: [f32; 4]) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    for (i, d) in dims.iter().enumerate() {
        h[40 + 2 * i..42 + 2 * i].copy_from_slice(&d.to_le_bytes());
    }
    h[70..72].copy_from_slice(&datatype.to_le_bytes());
    h[72..74].copy_from_slice(&bitpix.to_le_bytes());
    h[76..80].copy_from_slice(&1f32.to_le_bytes()); // qfac
    for (i, p) in pixdim.iter().enumerate().skip(1) {
        h[76 + 4 * i..80 + 4 * i].copy_from_slice(&p.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[344..348].copy_from_slice(b"n+1\0");
    h
}

/// Set the sform (code 2) rows of a NIfTI-1 header.
fn set_sform(h: &mut [u8], rows: [[f32; 4]; 3]) {
    h[254..256].copy_from_slice(&2i16.to_le_bytes());
    for (r, row) in rows.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            let o = 280 + 16 * r + 4 * c;
            h[o..o + 4].copy_from_slice(&v.to_le_bytes());
        }
    }
}

fn gzip(b: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(b).unwrap();
    e.finish().unwrap()
}

fn zlib(b: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(b).unwrap();
    e.finish().unwrap()
}

/// Read `bytes` as `name`; return the error (panics if it was read).
fn read_err(name: &str, bytes: &[u8]) -> (lapshape::Error, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join(name);
    std::fs::write(&p, bytes).unwrap();
    let e = read_image_with_limits(&p, &LIMITS).expect_err("the file must be rejected");
    assert_eq!(e.path(), Some(p.as_path()), "{e}");
    let path = p.clone();
    drop(dir);
    (e, path)
}

fn assert_kind(e: &lapshape::Error, kinds: &[ErrorKind], words: &[&str]) {
    assert!(kinds.contains(&e.kind()), "kind {:?}: {e}", e.kind());
    let m = e.message().to_lowercase();
    assert!(
        words.iter().any(|w| m.contains(&w.to_lowercase())),
        "message should mention one of {words:?}: {e}"
    );
}

fn nrrd_header(fields: &str) -> Vec<u8> {
    format!("NRRD0004\ntype: unsigned char\ndimension: 3\nencoding: raw\n{fields}\n").into_bytes()
}

fn mha_header(fields: &str, data: &[u8]) -> Vec<u8> {
    let mut b = format!(
        "ObjectType = Image\nNDims = 3\nElementType = MET_UCHAR\n{fields}ElementDataFile = LOCAL\n"
    )
    .into_bytes();
    b.extend_from_slice(data);
    b
}

#[test]
fn huge_declared_nifti_dims_are_too_large() {
    let mut h = nifti1(&[3, 32767, 32767, 32767], 2, 8, [1.0; 4]);
    h.extend_from_slice(&[0u8; 16]);
    let (e, _) = read_err("big.nii", &h);
    assert_kind(&e, &[ErrorKind::TooLarge], &["cap", "exceeds"]);
    let (e, _) = read_err("big.nii.gz", &gzip(&h));
    assert_kind(&e, &[ErrorKind::TooLarge], &["cap", "exceeds"]);
}

#[test]
fn nifti_declaring_more_than_the_file_holds_is_truncated() {
    // 40³ u8 = 64000 bytes, within the cap, but the file holds 16.
    let mut h = nifti1(&[3, 40, 40, 40], 2, 8, [1.0; 4]);
    h.extend_from_slice(&[1u8; 16]);
    let (e, _) = read_err("short.nii", &h);
    assert_kind(&e, &[ErrorKind::Format], &["truncated"]);
    let (e, _) = read_err("short.nii.gz", &gzip(&h));
    assert_kind(&e, &[ErrorKind::Format], &["truncated"]);
}

#[test]
fn nifti_zero_and_negative_dims_are_rejected() {
    for dims in [[3, 0, 2, 2], [3, -4, 2, 2], [3, 2, 2, 0]] {
        let mut h = nifti1(&dims, 2, 8, [1.0; 4]);
        h.extend_from_slice(&[1u8; 16]);
        let (e, _) = read_err("zero.nii", &h);
        assert_kind(&e, &[ErrorKind::Format, ErrorKind::InvalidImage], &["dim"]);
    }
}

#[test]
fn nifti_4d_is_rejected() {
    let mut h = nifti1(&[4, 2, 2, 2, 3], 2, 8, [1.0; 4]);
    h.extend_from_slice(&[1u8; 24]);
    let (e, _) = read_err("fourd.nii", &h);
    assert_kind(
        &e,
        &[
            ErrorKind::InvalidImage,
            ErrorKind::Format,
            ErrorKind::UnsupportedFormat,
        ],
        &["4", "dimension", "3d"],
    );
}

#[test]
fn nifti_zero_negative_and_nan_spacing_are_rejected() {
    for sp in [0.0f32, -1.0, f32::NAN, f32::INFINITY] {
        let mut h = nifti1(&[3, 2, 2, 2], 2, 8, [1.0, 1.0, sp, 1.0]);
        h.extend_from_slice(&[1u8; 8]);
        let (e, _) = read_err("spacing.nii", &h);
        assert_kind(
            &e,
            &[ErrorKind::InvalidImage, ErrorKind::Format],
            &["spacing", "pixdim", "singular", "finite", "affine"],
        );
    }
}

#[test]
fn nifti_singular_and_non_finite_sforms_are_rejected() {
    let singular = [
        [1.0, 0.0, 0.0, 0.0],
        [2.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ];
    let nan = [
        [1.0, 0.0, 0.0, f32::NAN],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ];
    let inf = [
        [f32::INFINITY, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ];
    for rows in [singular, nan, inf] {
        let mut h = nifti1(&[3, 2, 2, 2], 2, 8, [1.0; 4]);
        set_sform(&mut h, rows);
        h.extend_from_slice(&[1u8; 8]);
        let (e, _) = read_err("sform.nii", &h);
        assert_kind(
            &e,
            &[ErrorKind::InvalidImage, ErrorKind::Format],
            &["singular", "finite", "affine", "sform"],
        );
    }
}

#[test]
fn nifti_unknown_datatype_and_bad_magic_are_format_errors() {
    let mut h = nifti1(&[3, 2, 2, 2], 1234, 8, [1.0; 4]);
    h.extend_from_slice(&[1u8; 8]);
    let (e, _) = read_err("dtype.nii", &h);
    assert_kind(
        &e,
        &[ErrorKind::Format, ErrorKind::UnsupportedFormat],
        &["datatype", "type"],
    );
    let mut h = nifti1(&[3, 2, 2, 2], 2, 8, [1.0; 4]);
    h[344..348].copy_from_slice(b"xyz\0");
    h.extend_from_slice(&[1u8; 8]);
    let (e, _) = read_err("magic.nii", &h);
    assert_kind(&e, &[ErrorKind::Format], &["magic", "nifti"]);
}

#[test]
fn nifti_vox_offset_beyond_the_file_or_inside_the_header() {
    for off in [1e12f32, 100.0, -5.0, f32::NAN] {
        let mut h = nifti1(&[3, 2, 2, 2], 2, 8, [1.0; 4]);
        h[108..112].copy_from_slice(&off.to_le_bytes());
        h.extend_from_slice(&[1u8; 8]);
        let (e, _) = read_err("off.nii", &h);
        assert_kind(
            &e,
            &[ErrorKind::Format, ErrorKind::TooLarge],
            &["offset", "truncated", "holds"],
        );
        let (e, _) = read_err("off.nii.gz", &gzip(&h));
        assert_kind(
            &e,
            &[ErrorKind::Format, ErrorKind::TooLarge],
            &["offset", "truncated", "stream ends", "cap"],
        );
    }
}

#[test]
fn wrong_gzip_streams_are_format_errors() {
    let vol = volume();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.nii.gz");
    write_image(&p, &vol).unwrap();
    let good = std::fs::read(&p).unwrap();
    // Corrupt CRC32 in the gzip trailer.
    let mut b = good.clone();
    let n = b.len();
    b[n - 8] ^= 0xff;
    let (e, _) = read_err("crc.nii.gz", &b);
    assert_kind(&e, &[ErrorKind::Format], &["corrupt", "truncated"]);
    // Gzip magic followed by garbage.
    let mut b = vec![0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 3];
    b.extend_from_slice(&[0xffu8; 400]);
    let (e, _) = read_err("garbage.nii.gz", &b);
    assert_kind(&e, &[ErrorKind::Format], &["corrupt", "truncated", "short"]);
    // A zlib stream where gzip is expected (NRRD encoding: gzip).
    let mut b = b"NRRD0004\ntype: short\ndimension: 3\nsizes: 5 4 3\nencoding: gzip\n\n".to_vec();
    let raw: Vec<u8> = vol.data().iter().flat_map(|v| v.to_le_bytes()).collect();
    b.extend_from_slice(&zlib(&raw));
    let (e, _) = read_err("zlib.nrrd", &b);
    assert_kind(&e, &[ErrorKind::Format], &["corrupt", "truncated"]);
    // A gzip stream where MetaImage expects zlib.
    let b = mha_header(
        "DimSize = 5 4 3\nElementType = MET_SHORT\nCompressedData = True\n",
        &gzip(&raw),
    );
    let (e, _) = read_err("gz.mha", &b);
    assert_kind(&e, &[ErrorKind::Format], &["corrupt", "truncated"]);
}

#[test]
fn nrrd_bad_headers_are_rejected() {
    let cases: &[(&str, &[ErrorKind], &[&str])] = &[
        (
            "sizes: 100000 100000 100000\n",
            &[ErrorKind::TooLarge],
            &["cap"],
        ),
        (
            "sizes: 40 40 40\n",
            &[ErrorKind::Format],
            &["truncated", "holds"],
        ),
        (
            "sizes: 2 2 -2\n",
            &[ErrorKind::Format, ErrorKind::InvalidImage],
            &["positive", "integer"],
        ),
        (
            "sizes: 2 2\n",
            &[ErrorKind::Format, ErrorKind::InvalidImage],
            &["dimension"],
        ),
        (
            "sizes: 2 2 2\nspacings: 1 0 1\n",
            &[ErrorKind::InvalidImage],
            &["spacing"],
        ),
        (
            "sizes: 2 2 2\nspacings: 1 -1 1\n",
            &[ErrorKind::InvalidImage],
            &["spacing"],
        ),
        (
            "sizes: 2 2 2\nspacings: 1 nan 1\n",
            &[ErrorKind::InvalidImage, ErrorKind::Format],
            &["spacing"],
        ),
        (
            "sizes: 2 2 2\nspace: left-posterior-superior\nspace directions: (1,0,0) (2,0,0) (0,0,1)\n",
            &[ErrorKind::InvalidImage],
            &["singular", "direction"],
        ),
        (
            "sizes: 2 2 2\nspace: left-posterior-superior\nspace directions: (1,0,0) (0,inf,0) (0,0,1)\n",
            &[ErrorKind::InvalidImage, ErrorKind::Format],
            &["finite", "direction", "number"],
        ),
        (
            "sizes: 2 2 2\nspace: left-posterior-superior\nspace origin: (nan,0,0)\n",
            &[ErrorKind::InvalidImage, ErrorKind::Format],
            &["finite", "origin", "number"],
        ),
        (
            "sizes: 2 2 2\nbyte skip: 99999999999\n",
            &[ErrorKind::Format, ErrorKind::TooLarge],
            &["skip", "holds", "truncated"],
        ),
    ];
    for (fields, kinds, words) in cases {
        let mut b = nrrd_header(fields);
        b.extend_from_slice(&[1u8; 8]);
        let (e, _) = read_err("h.nrrd", &b);
        assert_kind(&e, kinds, words);
    }
    // 4D.
    let b =
        b"NRRD0004\ntype: uchar\ndimension: 4\nsizes: 2 2 2 2\nencoding: raw\n\n\x01\x01".to_vec();
    let (e, _) = read_err("fourd.nrrd", &b);
    assert_kind(&e, &[ErrorKind::InvalidImage], &["dimension"]);
}

#[test]
fn metaimage_bad_headers_are_rejected() {
    let cases: &[(&str, &[ErrorKind], &[&str])] = &[
        (
            "DimSize = 100000 100000 100000\n",
            &[ErrorKind::TooLarge],
            &["cap"],
        ),
        (
            "DimSize = 40 40 40\n",
            &[ErrorKind::Format],
            &["truncated", "holds"],
        ),
        (
            "DimSize = 2 0 2\n",
            &[ErrorKind::Format, ErrorKind::InvalidImage],
            &["positive", "dim"],
        ),
        (
            "DimSize = 2 2 2\nElementSpacing = 1 0 1\n",
            &[ErrorKind::InvalidImage, ErrorKind::Format],
            &["spacing", "singular"],
        ),
        (
            "DimSize = 2 2 2\nElementSpacing = 1 -2 1\n",
            &[ErrorKind::InvalidImage, ErrorKind::Format],
            &["spacing", "singular"],
        ),
        (
            "DimSize = 2 2 2\nTransformMatrix = 1 0 0 1 0 0 0 0 1\n",
            &[ErrorKind::InvalidImage, ErrorKind::Format],
            &["singular", "transform", "direction"],
        ),
        (
            "DimSize = 2 2 2\nOffset = 0 nan 0\n",
            &[ErrorKind::InvalidImage, ErrorKind::Format],
            &["finite", "offset", "number", "affine"],
        ),
        (
            "DimSize = 2 2 2\nCompressedData = True\n",
            &[ErrorKind::Format],
            &["corrupt", "truncated"],
        ),
        (
            "DimSize = 2 2 2\nCompressedData = True\nCompressedDataSize = 99999999999\n",
            &[ErrorKind::Format, ErrorKind::TooLarge],
            &["compressed", "holds", "truncated", "size"],
        ),
    ];
    for (fields, kinds, words) in cases {
        let b = mha_header(fields, &[1u8; 8]);
        let (e, _) = read_err("h.mha", &b);
        assert_kind(&e, kinds, words);
    }
    let b = b"ObjectType = Image\nNDims = 4\nDimSize = 2 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n\x01\x01".to_vec();
    let (e, _) = read_err("fourd.mha", &b);
    assert_kind(&e, &[ErrorKind::InvalidImage], &["ndims", "3d"]);
}

/// Checks that a directory holds nothing but `keep` (used after failed reads: no temp files).
fn only(dir: &Path, keep: &[&str]) {
    let names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    for n in &names {
        assert!(keep.contains(&n.as_str()), "unexpected file {n}");
    }
}

#[test]
fn valid_samples_read_back_exactly() {
    let vol = volume();
    for (name, bytes) in samples() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        let img = read_image_with_limits(&p, &LIMITS).unwrap();
        assert_eq!(img.volume.dims(), [5, 4, 3], "{name}");
        let got: Vec<i16> = img.volume.data().iter().map(|v| *v as i16).collect();
        assert_eq!(got, vol.data(), "{name}");
        if !name.starts_with('g') {
            let (a, b) = (
                img.volume.affine().to_cols_array(),
                vol.affine().to_cols_array(),
            );
            assert!(
                a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-5),
                "{name}: {:?}",
                img.volume.affine()
            );
        }
        only(dir.path(), &[name]);
    }
    let _ = DVec3::ZERO;
}

/// metaimage.rs accepted `HeaderSize = 99999999999` (far beyond the file's 100 bytes) in an
/// attached `.mha` and read the voxels from right after the header instead.
#[test]
fn regression_metaimage_header_size_beyond_file() {
    let b = mha_header("DimSize = 2 2 2\nHeaderSize = 99999999999\n", &[1u8; 8]);
    let (e, _) = read_err("h.mha", &b);
    assert_kind(
        &e,
        &[ErrorKind::Format, ErrorKind::TooLarge],
        &["header", "holds", "truncated"],
    );
}

/// HeaderSize values that cannot hold in an attached `.mha`: not an integer, below -1.
#[test]
fn metaimage_malformed_header_size_is_rejected() {
    for (hs, words) in [("abc", &["integer"][..]), ("-5", &["-1", "≥ 0"][..])] {
        let b = mha_header(&format!("DimSize = 2 2 2\nHeaderSize = {hs}\n"), &[1u8; 8]);
        let (e, _) = read_err("hs.mha", &b);
        assert_kind(&e, &[ErrorKind::Format], words);
        assert!(e.message().contains("HeaderSize"), "{e}");
    }
    // A HeaderSize within the file is ignored for attached data (as ITK does): the voxels
    // are the 8 bytes after the header.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("ok.mha");
    let data = [0u8, 1, 2, 3, 4, 5, 6, 7];
    std::fs::write(&p, mha_header("DimSize = 2 2 2\nHeaderSize = 10\n", &data)).unwrap();
    let img = read_image_with_limits(&p, &LIMITS).unwrap();
    assert_eq!(img.volume.data(), &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]);
}

/// A detached `.mhd` whose HeaderSize lies beyond the end of its data file (raw and
/// zlib-compressed) is refused with a message naming the data file; the HeaderSize bytes
/// before the data are skipped when they are there.
#[test]
fn metaimage_detached_header_size_beyond_data_file() {
    let dir = tempfile::tempdir().unwrap();
    let hdr = |fields: &str, data: &str| {
        format!(
            "ObjectType = Image\nNDims = 3\nElementType = MET_UCHAR\nDimSize = 2 2 2\n{fields}ElementDataFile = {data}\n"
        )
    };
    std::fs::write(dir.path().join("d.raw"), [9u8; 8]).unwrap();
    std::fs::write(dir.path().join("d.zraw"), zlib(&[9u8; 8])).unwrap();
    for (fields, data) in [
        ("HeaderSize = 4096\n", "d.raw"),
        ("CompressedData = True\nHeaderSize = 4096\n", "d.zraw"),
    ] {
        let p = dir.path().join("d.mhd");
        std::fs::write(&p, hdr(fields, data)).unwrap();
        let e = read_image_with_limits(&p, &LIMITS).expect_err("must be rejected");
        assert_kind(&e, &[ErrorKind::Format], &["HeaderSize"]);
        assert!(e.to_string().contains(data), "names the data file: {e}");
        assert!(e.to_string().contains("d.mhd"), "names the header: {e}");
    }
    // Four leading bytes skipped, then the eight voxels.
    std::fs::write(
        dir.path().join("s.raw"),
        [0xffu8, 0xff, 0xff, 0xff, 1, 2, 3, 4, 5, 6, 7, 8],
    )
    .unwrap();
    let p = dir.path().join("s.mhd");
    std::fs::write(&p, hdr("HeaderSize = 4\n", "s.raw")).unwrap();
    let img = read_image_with_limits(&p, &LIMITS).unwrap();
    assert_eq!(img.volume.data(), &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
}

/// A gzip-encoded NRRD declaring a byte skip beyond the memory cap is refused before the
/// decoder inflates anything (its length cannot be checked against the file).
#[test]
fn nrrd_gzip_byte_skip_beyond_the_cap_is_too_large() {
    let mut b = b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: gzip\nbyte skip: 99999999999\n\n".to_vec();
    b.extend_from_slice(&gzip(&[1u8; 8]));
    let (e, _) = read_err("skip.nrrd", &b);
    assert_kind(&e, &[ErrorKind::TooLarge], &["byte skip", "cap"]);
}
