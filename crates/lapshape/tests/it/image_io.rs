//! Image IO acceptance tests: NIfTI / NRRD / MetaImage round trips, the shipped VerSe mask,
//! hand-written headers with independently known geometry, and bad input.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use glam::{DMat3, DMat4, DQuat, DVec3, DVec4};
use lapshape::image::label::{label_stats, mask_moments, select, LabelSelector};
use lapshape::image::orientation::axcodes;
use lapshape::io::image::{read_image, read_image_with_limits, read_mask, write_image};
use lapshape::io::nifti::read_header;
use lapshape::io::ReadLimits;
use lapshape::{ErrorKind, Volume};

const VERSE_MSK: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../data/verse004-thoracolumbar/sub-verse004_seg-vert_msk.nii.gz"
);
const VERSE_CTD: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../data/verse004-thoracolumbar/sub-verse004_seg-subreg_ctd.json"
);

/// An oblique, anisotropic affine with negative determinant, its entries rounded to `f32`
/// (NIfTI stores the sform in `f32`, so such an affine survives a round trip exactly).
fn oblique_affine() -> DMat4 {
    let rot = DMat3::from_axis_angle(DVec3::new(0.3, -0.5, 0.8).normalize(), 0.7);
    let lin = DMat3::from_cols(
        rot.x_axis * 0.8,
        rot.y_axis * 1.3,
        rot.z_axis * -2.5, // flip: negative determinant
    );
    let r = |v: f64| v as f32 as f64;
    let c = |v: DVec3| DVec4::new(r(v.x), r(v.y), r(v.z), 0.0);
    DMat4::from_cols(
        c(lin.x_axis),
        c(lin.y_axis),
        c(lin.z_axis),
        DVec4::new(r(-40.5), r(22.25), r(13.125), 1.0),
    )
}

fn test_volume() -> Volume<f32> {
    let dims = [7, 5, 4];
    let data: Vec<f32> = (0..140)
        .map(|n| {
            let (i, j, k) = (n % 7, (n / 7) % 5, n / 35);
            (i * 3 + j * 7 + k * 11) as f32 * 0.5 - 10.25
        })
        .collect();
    Volume::new(dims, data, oblique_affine()).unwrap()
}

/// Largest distance between the world positions of every voxel under two affines.
fn world_gap(dims: [usize; 3], a: &DMat4, b: &DMat4) -> f64 {
    let mut worst = 0.0f64;
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let p = DVec3::new(i as f64, j as f64, k as f64);
                worst = worst.max((a.transform_point3(p) - b.transform_point3(p)).length());
            }
        }
    }
    worst
}

fn max_entry_gap(a: &DMat4, b: &DMat4) -> f64 {
    a.to_cols_array()
        .iter()
        .zip(b.to_cols_array().iter())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn le_f32(b: &[u8], o: usize) -> f64 {
    f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]) as f64
}

fn le_i16(b: &[u8], o: usize) -> i16 {
    i16::from_le_bytes([b[o], b[o + 1]])
}

/// The qform affine computed from raw header bytes with glam's quaternion (independent of the
/// library's quaternion code).
fn qform_from_bytes(h: &[u8]) -> DMat4 {
    let (b, c, d) = (le_f32(h, 256), le_f32(h, 260), le_f32(h, 264));
    let a = (1.0 - b * b - c * c - d * d).max(0.0).sqrt();
    let rot = DMat3::from_quat(DQuat::from_xyzw(b, c, d, a));
    let qfac = if le_f32(h, 76) < 0.0 { -1.0 } else { 1.0 };
    let (dx, dy, dz) = (le_f32(h, 80), le_f32(h, 84), le_f32(h, 88));
    DMat4::from_cols(
        (rot.x_axis * dx).extend(0.0),
        (rot.y_axis * dy).extend(0.0),
        (rot.z_axis * dz * qfac).extend(0.0),
        DVec4::new(le_f32(h, 268), le_f32(h, 272), le_f32(h, 276), 1.0),
    )
}

fn gunzip(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(bytes)
        .read_to_end(&mut out)
        .unwrap();
    out
}

#[test]
fn nifti_round_trip_oblique_negative_determinant() {
    let dir = tempfile::tempdir().unwrap();
    let vol = test_volume();
    assert!(vol.linear().determinant() < 0.0);
    for name in ["v.nii.gz", "v.nii"] {
        let p = dir.path().join(name);
        write_image(&p, &vol).unwrap();
        let back = read_image(&p).unwrap();
        assert_eq!(back.volume.dims(), vol.dims());
        assert_eq!(back.volume.data(), vol.data());
        assert_eq!(back.meta.datatype, "float32");
        assert_eq!(back.meta.affine_source, "sform");
        let gap = world_gap(vol.dims(), &vol.affine(), &back.volume.affine());
        assert!(gap < 1e-6, "{name}: world gap {gap}");

        // Both forms are written; the qform alone reproduces the affine.
        let raw = std::fs::read(&p).unwrap();
        let bytes = if name.ends_with(".gz") {
            gunzip(&raw)
        } else {
            raw
        };
        assert_eq!(bytes.len(), 352 + 140 * 4);
        assert!(le_i16(&bytes, 252) > 0, "qform_code");
        assert!(le_i16(&bytes, 254) > 0, "sform_code");
        assert_eq!(le_f32(&bytes, 76), -1.0, "qfac for a negative determinant");
        let q = qform_from_bytes(&bytes);
        let e = max_entry_gap(&q, &vol.affine());
        assert!(e < 1e-5, "{name}: qform differs by {e}");
        let h = read_header(&p).unwrap();
        assert!(max_entry_gap(&h.qform_affine().unwrap(), &vol.affine()) < 1e-5);
        assert_eq!(h.sform_affine().unwrap(), vol.affine());
    }
}

#[test]
fn nifti_integer_types_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let aff = oblique_affine();
    let u = Volume::new([3, 2, 2], (0u8..12).map(|v| v * 20).collect(), aff).unwrap();
    let p = dir.path().join("u8.nii");
    write_image(&p, &u).unwrap();
    let b = read_image(&p).unwrap();
    assert_eq!(b.meta.datatype, "uint8");
    assert_eq!(b.volume.data(), u.map(|&v| v as f32).data());
    let s = Volume::new([3, 2, 2], (0i16..12).map(|v| v * -1000).collect(), aff).unwrap();
    let p = dir.path().join("i16.nii.gz");
    write_image(&p, &s).unwrap();
    let b = read_image(&p).unwrap();
    assert_eq!(b.meta.datatype, "int16");
    assert_eq!(b.volume.data(), s.map(|&v| v as f32).data());
}

/// An independent NIfTI-1 header builder (either byte order) for hand-made test files.
struct Hdr1 {
    dim: [i16; 8],
    datatype: i16,
    bitpix: i16,
    pixdim: [f32; 8],
    vox_offset: f32,
    slope: f32,
    inter: f32,
    qform_code: i16,
    sform_code: i16,
    quatern: [f32; 6],
    srow: [[f32; 4]; 3],
    magic: [u8; 4],
}

impl Hdr1 {
    fn new(dims: [i16; 3], datatype: i16, bitpix: i16) -> Self {
        Hdr1 {
            dim: [3, dims[0], dims[1], dims[2], 1, 1, 1, 1],
            datatype,
            bitpix,
            pixdim: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
            vox_offset: 352.0,
            slope: 0.0,
            inter: 0.0,
            qform_code: 0,
            sform_code: 0,
            quatern: [0.0; 6],
            srow: [[0.0; 4]; 3],
            magic: *b"n+1\0",
        }
    }

    fn bytes(&self, big: bool) -> Vec<u8> {
        let mut h = vec![0u8; 352];
        let mut put = |o: usize, le: &[u8]| {
            let mut v = le.to_vec();
            if big {
                v.reverse();
            }
            h[o..o + v.len()].copy_from_slice(&v);
        };
        put(0, &348i32.to_le_bytes());
        for i in 0..8 {
            put(40 + 2 * i, &self.dim[i].to_le_bytes());
            put(76 + 4 * i, &self.pixdim[i].to_le_bytes());
        }
        put(70, &self.datatype.to_le_bytes());
        put(72, &self.bitpix.to_le_bytes());
        put(108, &self.vox_offset.to_le_bytes());
        put(112, &self.slope.to_le_bytes());
        put(116, &self.inter.to_le_bytes());
        put(252, &self.qform_code.to_le_bytes());
        put(254, &self.sform_code.to_le_bytes());
        for i in 0..6 {
            put(256 + 4 * i, &self.quatern[i].to_le_bytes());
        }
        for r in 0..3 {
            for c in 0..4 {
                put(280 + 16 * r + 4 * c, &self.srow[r][c].to_le_bytes());
            }
        }
        h[344..348].copy_from_slice(&self.magic);
        h
    }
}

fn write_file(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn nifti_big_endian_scaling_qform_and_pixdim_paths() {
    let dir = tempfile::tempdir().unwrap();
    // Big-endian int16 with scl_slope 2, scl_inter −1 and a qform: 90° about z, qfac −1.
    let mut h = Hdr1::new([2, 2, 1], 4, 16);
    h.slope = 2.0;
    h.inter = -1.0;
    h.qform_code = 1;
    let s = std::f32::consts::FRAC_1_SQRT_2;
    h.quatern = [0.0, 0.0, s, 5.0, 6.0, 7.0];
    h.pixdim = [-1.0, 2.0, 3.0, 4.0, 1.0, 1.0, 1.0, 1.0];
    let mut bytes = h.bytes(true);
    for v in [1i16, -2, 300, 4] {
        bytes.extend_from_slice(&v.to_be_bytes());
    }
    let p = write_file(dir.path(), "be.nii", &bytes);
    let img = read_image(&p).unwrap();
    assert!(img.meta.big_endian);
    assert_eq!(img.meta.affine_source, "qform");
    assert_eq!(img.volume.data(), &[1.0, -5.0, 599.0, 7.0]);
    // Rotation by 90° about z maps i → +y, j → −x; qfac −1 flips k.
    let want = DMat4::from_cols(
        DVec4::new(0.0, 2.0, 0.0, 0.0),
        DVec4::new(-3.0, 0.0, 0.0, 0.0),
        DVec4::new(0.0, 0.0, -4.0, 0.0),
        DVec4::new(5.0, 6.0, 7.0, 1.0),
    );
    assert!(max_entry_gap(&img.volume.affine(), &want) < 1e-6);

    // No sform/qform: pixdim scaling; pixdim[0] = 0 is accepted as qfac 1.
    let mut h = Hdr1::new([2, 1, 1], 2, 8);
    h.pixdim = [0.0, 0.5, 0.25, 3.0, 1.0, 1.0, 1.0, 1.0];
    let mut plain = h.bytes(false);
    plain.extend_from_slice(&[7, 9]);
    let p = write_file(dir.path(), "pixdim.nii", &plain);
    let img = read_image(&p).unwrap();
    assert_eq!(img.meta.affine_source, "pixdim");
    assert_eq!(
        img.volume.affine(),
        DMat4::from_scale(DVec3::new(0.5, 0.25, 3.0))
    );
    // Odd pixdim[0] (neither 1 nor −1) with a qform counts as qfac = +1.
    for odd in [2.0f32, -2.0, 0.0] {
        let mut h = Hdr1::new([1, 1, 1], 2, 8);
        h.qform_code = 2;
        h.pixdim[0] = odd;
        let mut bytes = h.bytes(false);
        bytes.push(1);
        let p = write_file(dir.path(), "odd.nii", &bytes);
        assert_eq!(
            read_image(&p).unwrap().volume.affine(),
            DMat4::IDENTITY,
            "pixdim[0] {odd}"
        );
    }
    // Compression is detected from the content: a plain file named .nii.gz still reads.
    let p = write_file(dir.path(), "plain.nii.gz", &plain);
    let img = read_image(&p).unwrap();
    assert_eq!(img.volume.data(), &[7.0, 9.0]);
    assert_eq!(img.meta.affine_source, "pixdim");
    assert!(img
        .meta
        .header
        .contains(&("sform_code".to_string(), "0".to_string())));
    assert_eq!(read_header(&p).unwrap().sform_code, 0);
    // dim[4] == 1 is accepted as 3D.
    let mut h = Hdr1::new([1, 1, 1], 2, 8);
    h.dim[0] = 4;
    let mut bytes = h.bytes(false);
    bytes.push(3);
    let p = write_file(dir.path(), "d4.nii", &bytes);
    assert_eq!(read_image(&p).unwrap().volume.data(), &[3.0]);
}

#[test]
fn nifti2_is_read() {
    let dir = tempfile::tempdir().unwrap();
    let mut h = vec![0u8; 544];
    h[0..4].copy_from_slice(&540i32.to_le_bytes());
    h[4..12].copy_from_slice(b"n+2\0\r\n\x1a\n");
    h[12..14].copy_from_slice(&64i16.to_le_bytes()); // float64
    h[14..16].copy_from_slice(&64i16.to_le_bytes());
    for (i, d) in [3i64, 2, 1, 1, 1, 1, 1, 1].iter().enumerate() {
        h[16 + 8 * i..24 + 8 * i].copy_from_slice(&d.to_le_bytes());
    }
    for i in 0..8 {
        h[104 + 8 * i..112 + 8 * i].copy_from_slice(&1f64.to_le_bytes());
    }
    h[168..176].copy_from_slice(&544i64.to_le_bytes());
    h[348..352].copy_from_slice(&1i32.to_le_bytes()); // sform_code
    let srow = [
        [0.1, 0.0, 0.0, 1.0],
        [0.0, 0.0, 0.2, 2.0],
        [0.0, -0.3, 0.0, 3.0],
    ];
    for (r, row) in srow.iter().enumerate() {
        for (c, v) in row.iter().enumerate() {
            let o = 400 + 32 * r + 8 * c;
            h[o..o + 8].copy_from_slice(&f64::to_le_bytes(*v));
        }
    }
    h.extend_from_slice(&1.5f64.to_le_bytes());
    h.extend_from_slice(&(-2.25f64).to_le_bytes());
    let p = write_file(dir.path(), "n2.nii", &h);
    let img = read_image(&p).unwrap();
    assert_eq!(img.volume.data(), &[1.5, -2.25]);
    assert_eq!(img.meta.datatype, "float64");
    let a = img.volume.affine();
    assert_eq!(a.col(1).truncate(), DVec3::new(0.0, 0.0, -0.3));
    assert_eq!(a.col(2).truncate(), DVec3::new(0.0, 0.2, 0.0));
    assert_eq!(a.col(3), DVec4::new(1.0, 2.0, 3.0, 1.0));
    assert_eq!(axcodes(&a), "RIA");
}

#[test]
fn verse_mask_reads_with_known_geometry_and_labels() {
    let img = read_image(Path::new(VERSE_MSK)).unwrap();
    let vol = &img.volume;
    assert_eq!(vol.dims(), [161, 338, 61]);
    let sp = vol.spacing();
    assert!(
        (sp - DVec3::new(1.0, 1.0, 2.0003)).abs().max_element() < 1e-4,
        "{sp}"
    );
    assert_eq!(axcodes(&vol.affine()), "PIR");
    assert_eq!(img.meta.datatype, "float64");
    let stats = label_stats(vol);
    assert!(!stats.continuous);
    let got: Vec<(f64, usize)> = stats.labels.iter().map(|l| (l.value, l.voxels)).collect();
    let want: Vec<(f64, usize)> = (16..=24)
        .map(|l| l as f64)
        .zip([
            14110, 15732, 18134, 20660, 19136, 26865, 29006, 29982, 29117,
        ])
        .collect();
    assert_eq!(got, want);

    // Centroids (voxel coordinates) land inside their labels after voxel → world → voxel.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(VERSE_CTD).unwrap()).unwrap();
    let entries = json.as_array().unwrap();
    assert_eq!(entries[0]["direction"], serde_json::json!(["P", "I", "R"]));
    let inv = vol.world_to_voxel_affine();
    let [nx, ny, nz] = vol.dims();
    let mut checked = 0;
    let mut last_z = f64::INFINITY;
    for e in &entries[1..] {
        let label = e["label"].as_f64().unwrap();
        let ijk = DVec3::new(
            e["X"].as_f64().unwrap(),
            e["Y"].as_f64().unwrap(),
            e["Z"].as_f64().unwrap(),
        );
        let world = vol.voxel_to_world(ijk);
        let v = inv.transform_point3(world).round();
        let mut found = false;
        for dk in -1i64..=1 {
            for dj in -1i64..=1 {
                for di in -1i64..=1 {
                    let (i, j, k) = (v.x as i64 + di, v.y as i64 + dj, v.z as i64 + dk);
                    if i >= 0
                        && j >= 0
                        && k >= 0
                        && (i as usize) < nx
                        && (j as usize) < ny
                        && (k as usize) < nz
                    {
                        found |= *vol.get(i as usize, j as usize, k as usize) as f64 == label;
                    }
                }
            }
        }
        assert!(
            found,
            "centroid of label {label} at {ijk} is not within one voxel of that label"
        );
        // The label's physical centroid lies close to the published one.
        let mask = select(vol, &LabelSelector::Label(label));
        let m = mask_moments(&mask).unwrap();
        let d = (m.centroid - world).length();
        // The published centroids are of the vertebral bodies, 9–15 mm anterior of the centroid
        // of the whole vertebra (which includes the posterior arch).
        assert!(
            d < 20.0,
            "label {label}: centroid {d} mm from the published one"
        );
        assert!(
            m.centroid.y < world.y,
            "label {label}: whole-vertebra centroid not posterior"
        );
        // Labels run head to foot: each vertebra lies below the previous one.
        assert!(
            m.centroid.z < last_z,
            "label {label} is not inferior to the previous one"
        );
        last_z = m.centroid.z;
        checked += 1;
    }
    assert_eq!(checked, 9);

    // The lean mask reader agrees with selecting from the full image.
    let sel = LabelSelector::Label(20.0);
    let lean = read_mask(Path::new(VERSE_MSK), &sel, &ReadLimits::default()).unwrap();
    assert_eq!(lean, select(vol, &sel));
    assert_eq!(lean.data().iter().filter(|&&v| v == 1).count(), 19136);
}

#[test]
fn nrrd_and_metaimage_round_trips_agree_with_nifti() {
    let dir = tempfile::tempdir().unwrap();
    let vol = test_volume();
    let nii = dir.path().join("ref.nii.gz");
    write_image(&nii, &vol).unwrap();
    let reference = read_image(&nii).unwrap().volume;
    for name in ["a.nrrd", "b.nhdr", "c.mha", "d.mhd"] {
        let p = dir.path().join(name);
        write_image(&p, &vol).unwrap();
        let back = read_image(&p).unwrap();
        assert_eq!(back.volume.dims(), vol.dims(), "{name}");
        assert_eq!(back.volume.data(), vol.data(), "{name}");
        let gap = world_gap(vol.dims(), &reference.affine(), &back.volume.affine());
        assert!(gap < 1e-6, "{name}: world gap to NIfTI {gap}");
        // And the unrounded geometry survives exactly (text formats keep full precision).
        assert_eq!(back.volume.affine(), vol.affine(), "{name}");
    }
    // Uncompressed variants and u8 data.
    let u = vol.map(|&v| (v + 20.0) as u8);
    let p = dir.path().join("raw.nrrd");
    lapshape::io::nrrd::write_nrrd(&p, &u, lapshape::io::nrrd::NrrdEncoding::Raw).unwrap();
    let text = std::fs::read(&p).unwrap();
    assert!(String::from_utf8_lossy(&text[..200]).contains("space: left-posterior-superior"));
    assert_eq!(
        read_image(&p).unwrap().volume.data(),
        u.map(|&v| v as f32).data()
    );
    let p = dir.path().join("raw.mhd");
    lapshape::io::metaimage::write_metaimage(&p, &u, false).unwrap();
    assert!(dir.path().join("raw.raw").exists());
    let back = read_image(&p).unwrap();
    assert_eq!(back.meta.datatype, "uint8");
    assert_eq!(back.volume.data(), u.map(|&v| v as f32).data());
}

/// RAS affine expected for the hand-written LPS headers below: LPS steps i → (0, 1.5, 0),
/// j → (−2, 0, 0), k → (0, 0, 3), origin (10, −20, 5); RAS negates x and y.
fn expected_handwritten() -> DMat4 {
    DMat4::from_cols(
        DVec4::new(0.0, -1.5, 0.0, 0.0),
        DVec4::new(2.0, 0.0, 0.0, 0.0),
        DVec4::new(0.0, 0.0, 3.0, 0.0),
        DVec4::new(-10.0, 20.0, 5.0, 1.0),
    )
}

#[test]
fn handwritten_lps_nrrd_and_mha_give_the_expected_ras_affine() {
    let dir = tempfile::tempdir().unwrap();
    let values: Vec<i16> = (0..12).map(|v| v * 100 - 300).collect();
    let want_vals: Vec<f32> = values.iter().map(|&v| v as f32).collect();
    let head = "NRRD0004\n# hand-written\ntype: short\ndimension: 3\nspace: left-posterior-superior\nsizes: 2 3 2\nspace directions: (0,1.5,0) (-2, 0, 0) (0,0,3)\nkinds: domain domain domain\n";
    // raw big-endian
    let mut bytes =
        format!("{head}endian: big\nencoding: raw\nspace origin: (10,-20,5)\n\n").into_bytes();
    for v in &values {
        bytes.extend_from_slice(&v.to_be_bytes());
    }
    let p = write_file(dir.path(), "h.nrrd", &bytes);
    let img = read_image(&p).unwrap();
    assert_eq!(img.volume.affine(), expected_handwritten());
    assert_eq!(img.volume.data(), &want_vals[..]);
    assert_eq!(axcodes(&img.volume.affine()), "PRS");
    // ascii
    let text: Vec<String> = values.iter().map(|v| v.to_string()).collect();
    let bytes = format!(
        "{head}encoding: ascii\nspace origin: (10,-20,5)\n\n{}\n",
        text.join(" ")
    );
    let p = write_file(dir.path(), "a.nrrd", bytes.as_bytes());
    assert_eq!(read_image(&p).unwrap().volume.data(), &want_vals[..]);
    // detached gzip
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    for v in &values {
        gz.write_all(&v.to_le_bytes()).unwrap();
    }
    write_file(dir.path(), "d.raw.gz", &gz.finish().unwrap());
    let bytes = format!(
        "{head}endian: little\nencoding: gzip\nspace origin: (10,-20,5)\ndata file: d.raw.gz\n"
    );
    let p = write_file(dir.path(), "d.nhdr", bytes.as_bytes());
    let img = read_image(&p).unwrap();
    assert_eq!(img.volume.affine(), expected_handwritten());
    assert_eq!(img.volume.data(), &want_vals[..]);

    // The same geometry stated in RAS needs no flip.
    let mut bytes = "NRRD0005\ntype: uint8\ndimension: 3\nspace: right-anterior-superior\nsizes: 2 3 2\nspace directions: (0,-1.5,0) (2,0,0) (0,0,3)\nencoding: raw\nspace origin: (-10,20,5)\n\n".as_bytes().to_vec();
    bytes.extend(0u8..12);
    let p = write_file(dir.path(), "ras.nrrd", &bytes);
    assert_eq!(
        read_image(&p).unwrap().volume.affine(),
        expected_handwritten()
    );

    // MetaImage: TransformMatrix lists the direction columns (0 1 0), (−1 0 0), (0 0 1).
    let mut bytes = b"ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\nCompressedData = False\nTransformMatrix = 0 1 0 -1 0 0 0 0 1\nOffset = 10 -20 5\nElementSpacing = 1.5 2 3\nDimSize = 2 3 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n".to_vec();
    bytes.extend(0u8..12);
    let p = write_file(dir.path(), "h.mha", &bytes);
    let img = read_image(&p).unwrap();
    assert_eq!(img.volume.affine(), expected_handwritten());
    assert_eq!(
        img.volume.data(),
        (0..12).map(|v| v as f32).collect::<Vec<_>>()
    );
}

fn err_of(p: &Path) -> lapshape::Error {
    match read_image_with_limits(p, &ReadLimits::default()) {
        Ok(_) => panic!("{} should not read", p.display()),
        Err(e) => {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            assert!(
                e.to_string().contains(&name),
                "message lacks the file name: {e}"
            );
            e
        }
    }
}

#[test]
fn bad_input_gives_typed_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let vol = test_volume();
    let good = d.join("good.nii");
    write_image(&good, &vol).unwrap();
    let bytes = std::fs::read(&good).unwrap();

    // Truncated header and truncated data.
    let p = write_file(d, "trunc_hdr.nii", &bytes[..200]);
    assert_eq!(err_of(&p).kind(), ErrorKind::Format);
    let p = write_file(d, "trunc_data.nii", &bytes[..bytes.len() - 3]);
    assert_eq!(err_of(&p).kind(), ErrorKind::Format);
    // Wrong magic and wrong sizeof_hdr.
    let mut b = bytes.clone();
    b[344..348].copy_from_slice(b"xyz\0");
    assert_eq!(
        err_of(&write_file(d, "magic.nii", &b)).kind(),
        ErrorKind::Format
    );
    let mut b = bytes.clone();
    b[0..4].copy_from_slice(&349i32.to_le_bytes());
    let e = err_of(&write_file(d, "sizeof.nii", &b));
    assert_eq!(e.kind(), ErrorKind::Format);
    assert!(e.message().contains("sizeof_hdr"));
    // Dims whose data would exceed the file (within the memory cap), raw and gzip.
    let mut h = Hdr1::new([100, 100, 100], 16, 32);
    h.pixdim[0] = 1.0;
    let mut b = h.bytes(false);
    b.extend_from_slice(&[0u8; 64]);
    assert_eq!(
        err_of(&write_file(d, "short.nii", &b)).kind(),
        ErrorKind::Format
    );
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(&b).unwrap();
    let p = write_file(d, "short.nii.gz", &gz.finish().unwrap());
    assert_eq!(err_of(&p).kind(), ErrorKind::Format);
    // Dims exceeding the memory cap are rejected before allocating (fast).
    let t0 = std::time::Instant::now();
    let h = Hdr1::new([30000, 30000, 30000], 64, 64);
    let mut b = h.bytes(false);
    b.extend_from_slice(&[0u8; 16]);
    assert_eq!(
        err_of(&write_file(d, "huge.nii", &b)).kind(),
        ErrorKind::TooLarge
    );
    let huge_nrrd = "NRRD0004\ntype: float\ndimension: 3\nsizes: 100000 100000 100000\nendian: little\nencoding: raw\n\nabcd";
    assert_eq!(
        err_of(&write_file(d, "huge.nrrd", huge_nrrd.as_bytes())).kind(),
        ErrorKind::TooLarge
    );
    let huge_mha = "NDims = 3\nDimSize = 100000 100000 100000\nElementType = MET_FLOAT\nElementDataFile = LOCAL\nabcd";
    assert_eq!(
        err_of(&write_file(d, "huge.mha", huge_mha.as_bytes())).kind(),
        ErrorKind::TooLarge
    );
    assert!(t0.elapsed().as_secs_f64() < 1.0);
    // A small cap rejects an otherwise valid file.
    let e = read_image_with_limits(&good, &ReadLimits { max_bytes: 100 }).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::TooLarge);
    assert!(e.to_string().contains("good.nii"));
    // Unknown extension.
    let p = write_file(d, "image.xyz", b"whatever");
    assert_eq!(err_of(&p).kind(), ErrorKind::UnsupportedFormat);
    // Corrupt gzip: bad magic, and flipped bytes inside the deflate stream.
    let gzp = d.join("good.nii.gz");
    write_image(&gzp, &vol).unwrap();
    let gzb = std::fs::read(&gzp).unwrap();
    let mut b = gzb.clone();
    b[0] = 0;
    assert_eq!(
        err_of(&write_file(d, "badgz.nii.gz", &b)).kind(),
        ErrorKind::Format
    );
    let mut b = gzb.clone();
    let mid = b.len() / 2;
    for x in &mut b[mid..mid + 8] {
        *x ^= 0x5a;
    }
    assert_eq!(
        err_of(&write_file(d, "flipgz.nii.gz", &b)).kind(),
        ErrorKind::Format
    );
    // Zero, negative and NaN pixdim on the pixdim / qform paths; singular sform.
    for (i, (name, pd, qcode)) in [
        ("zero_pixdim.nii", 0.0f32, 0i16),
        ("neg_pixdim.nii", -1.0, 1),
        ("nan_pixdim.nii", f32::NAN, 1),
    ]
    .into_iter()
    .enumerate()
    {
        let mut h = Hdr1::new([1, 1, 1], 2, 8);
        h.pixdim[1 + i] = pd;
        h.qform_code = qcode;
        let mut b = h.bytes(false);
        b.push(0);
        let e = err_of(&write_file(d, name, &b));
        assert_eq!(e.kind(), ErrorKind::InvalidImage, "{name}: {e}");
    }
    let mut h = Hdr1::new([1, 1, 1], 2, 8);
    h.sform_code = 1;
    h.srow = [
        [1.0, 0.0, 0.0, 0.0],
        [2.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ];
    let mut b = h.bytes(false);
    b.push(0);
    let e = err_of(&write_file(d, "singular.nii", &b));
    assert_eq!(e.kind(), ErrorKind::InvalidImage);
    assert!(e.message().contains("singular"));
    // 4D and non-positive dims; complex data.
    let mut h = Hdr1::new([1, 1, 1], 2, 8);
    h.dim[0] = 4;
    h.dim[4] = 3;
    let mut b = h.bytes(false);
    b.extend_from_slice(&[0; 3]);
    assert_eq!(
        err_of(&write_file(d, "4d.nii", &b)).kind(),
        ErrorKind::InvalidImage
    );
    let h = Hdr1::new([1, 0, 1], 2, 8);
    assert_eq!(
        err_of(&write_file(d, "zerodim.nii", &h.bytes(false))).kind(),
        ErrorKind::Format
    );
    let h = Hdr1::new([1, 1, 1], 32, 64);
    let mut b = h.bytes(false);
    b.extend_from_slice(&[0; 8]);
    let e = err_of(&write_file(d, "complex.nii", &b));
    assert_eq!(e.kind(), ErrorKind::UnsupportedFormat);
    assert!(e.message().contains("complex"));
    // Singular NRRD directions; MHA with zero spacing; missing detached data file.
    let nrrd = "NRRD0004\ntype: uchar\ndimension: 3\nspace: RAS\nsizes: 1 1 1\nspace directions: (1,0,0) (2,0,0) (0,0,1)\nencoding: raw\n\nA";
    assert_eq!(
        err_of(&write_file(d, "sing.nrrd", nrrd.as_bytes())).kind(),
        ErrorKind::InvalidImage
    );
    let mha = "NDims = 3\nDimSize = 1 1 1\nElementSpacing = 1 0 1\nElementType = MET_UCHAR\nElementDataFile = LOCAL\nA";
    assert_eq!(
        err_of(&write_file(d, "zero.mha", mha.as_bytes())).kind(),
        ErrorKind::InvalidImage
    );
    let nhdr = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 1 1 1\nencoding: raw\ndata file: missing.raw\n";
    assert_eq!(
        err_of(&write_file(d, "missing.nhdr", nhdr.as_bytes())).kind(),
        ErrorKind::Io
    );
    // The lean mask reader reports the same errors with the path.
    let e = read_mask(
        &d.join("short.nii"),
        &LabelSelector::NonZero,
        &ReadLimits::default(),
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Format);
    assert!(e.to_string().contains("short.nii"));
}

mod fuzz {
    use super::*;
    use proptest::prelude::*;

    fn samples() -> Vec<(&'static str, Vec<u8>)> {
        let dir = tempfile::tempdir().unwrap();
        let vol = Volume::new(
            [3, 2, 2],
            (0..12).map(|v| v as f32 * 1.5).collect(),
            oblique_affine(),
        )
        .unwrap();
        ["s.nii", "s.nii.gz", "s.nrrd", "s.mha"]
            .into_iter()
            .map(|n| {
                let p = dir.path().join(n);
                write_image(&p, &vol).unwrap();
                (n, std::fs::read(&p).unwrap())
            })
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]
        #[test]
        fn mutated_files_never_panic(
            which in 0usize..4,
            cut in 0.0f64..1.2,
            flips in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 0..4),
        ) {
            thread_local! {
                static SAMPLES: Vec<(&'static str, Vec<u8>)> = samples();
                static DIR: tempfile::TempDir = tempfile::tempdir().unwrap();
            }
            let (name, mut bytes) = SAMPLES.with(|s| s[which].clone());
            for (pos, val) in flips {
                let i = ((pos * bytes.len() as f64) as usize).min(bytes.len() - 1);
                bytes[i] = val;
            }
            if cut < 1.0 {
                bytes.truncate((cut * bytes.len() as f64) as usize);
            }
            let p = DIR.with(|d| d.path().join(name));
            std::fs::write(&p, &bytes).unwrap();
            let limits = ReadLimits { max_bytes: 1 << 20 };
            let _ = read_image_with_limits(&p, &limits);
            let _ = read_mask(&p, &LabelSelector::NonZero, &limits);
        }
    }
}

#[test]
fn threshold_mask_of_a_probability_map() {
    let dir = tempfile::tempdir().unwrap();
    let data: Vec<f32> = (0..60).map(|v| v as f32 / 59.0).collect();
    let vol = Volume::new([5, 4, 3], data.clone(), oblique_affine()).unwrap();
    let p = dir.path().join("prob.nrrd");
    write_image(&p, &vol).unwrap();
    let sel: LabelSelector = ">=0.5".parse().unwrap();
    let mask = read_mask(&p, &sel, &ReadLimits::default()).unwrap();
    let want: Vec<u8> = data.iter().map(|&v| (v >= 0.5) as u8).collect();
    assert_eq!(mask.data(), &want[..]);
    assert_eq!(mask.affine(), vol.affine());
    let stats = label_stats(&read_image(&p).unwrap().volume);
    assert!(stats.continuous);
    assert_eq!(stats.nonzero_voxels, 59);
}
