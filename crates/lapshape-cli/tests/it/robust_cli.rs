//! Bad input at the command line: every case asserts the exit code (README table: 0 success,
//! 1 I/O, 2 bad input, 3 fit failed), a `lapshape: ` message naming the offending file, no panic,
//! and that the output folder holds nothing afterwards (no output, no temporary file). Also
//! determinism of `lapshape fit` across thread counts and repeated runs, and a fast rejection of
//! files that declare absurd sizes.
//!
//! Longer than the project's ~800-line guide on purpose: one case per bad input of every
//! subcommand, each a few lines, in one place so that a new subcommand's cases sit next to the
//! others'.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Instant;

use lapshape::glam::{DMat4, DVec3, DVec4};
use lapshape::io::image::write_image;
use lapshape::io::mesh::{write_mesh, PointData};
use lapshape::{Mesh, Volume};

fn lapshape(args: &[&str], threads: Option<&str>) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lapshape"));
    c.args(args);
    if let Some(t) = threads {
        c.env("RAYON_NUM_THREADS", t);
    }
    c.output().expect("the lapshape binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A test folder: `inp/` with the inputs, `out/` for outputs (must stay empty on failure).
struct Case {
    _dir: tempfile::TempDir,
    inp: PathBuf,
    out: PathBuf,
}

impl Case {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let inp = dir.path().join("inp");
        let out = dir.path().join("out");
        std::fs::create_dir(&inp).unwrap();
        std::fs::create_dir(&out).unwrap();
        Case {
            _dir: dir,
            inp,
            out,
        }
    }
    fn file(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let p = self.inp.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }
    fn mesh(&self, name: &str, m: &Mesh) -> PathBuf {
        let p = self.inp.join(name);
        write_mesh(&p, m, &PointData::default()).unwrap();
        p
    }
    fn image<T: lapshape::io::image::VoxelType>(&self, name: &str, v: &Volume<T>) -> PathBuf {
        let p = self.inp.join(name);
        write_image(&p, v).unwrap();
        p
    }
    fn out_files(&self) -> Vec<String> {
        std::fs::read_dir(&self.out)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect()
    }
    fn inp_files(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&self.inp)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
    /// Standard fixture: a sphere template and an ellipsoid target image (label 1).
    fn fixture(&self) -> (PathBuf, PathBuf) {
        (
            self.mesh("template.vtk", &template()),
            self.image("target.nii.gz", &target_mask(DVec3::ZERO)),
        )
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A 642-vertex sphere of radius 5 mm at the origin.
fn template() -> Mesh {
    lapshape::shapes::icosphere(3, 5.0, DVec3::ZERO)
}

/// An ellipsoid (semi-axes 6, 5, 4.5 mm) centred at `c`, voxelised at 1 mm, label 1.
fn target_mask(c: DVec3) -> Volume<u8> {
    let sph = lapshape::shapes::icosphere(4, 1.0, DVec3::ZERO);
    let ell = Mesh::new(
        sph.positions()
            .iter()
            .map(|p| c + *p * DVec3::new(6.0, 5.0, 4.5))
            .collect(),
        sph.faces().to_vec(),
    )
    .unwrap();
    let g = lapshape::voxelize::grid_around(&ell, 1.0, 3.0).unwrap();
    lapshape::voxelize::voxelize(&ell, g.dims, g.affine).unwrap()
}

/// Assert a failed run: `code`, a `lapshape: ` message naming `name`, no panic, empty `out/`,
/// inputs unchanged (same names).
fn assert_fails(case: &Case, o: &Output, code: i32, name: &str, inputs_before: &[String]) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(code), "exit code; stderr: {err}");
    assert!(err.starts_with("lapshape: "), "{err}");
    assert!(err.contains(name), "message should name {name}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        case.out_files().is_empty(),
        "no output or temp file: {:?}",
        case.out_files()
    );
    assert_eq!(case.inp_files(), inputs_before, "inputs folder unchanged");
}

fn fit_args<'a>(t: &'a Path, i: &'a Path, out: &'a Path) -> Vec<&'a str> {
    vec![
        "fit",
        "--template",
        s(t),
        "--image",
        s(i),
        "-o",
        s(out),
        "-q",
    ]
}

fn run_fit(case: &Case, t: &Path, i: &Path, extra: &[&str]) -> Output {
    let out = case.out.join("fit.vtk");
    let mut a = fit_args(t, i, &out);
    a.extend_from_slice(extra);
    lapshape(&a, None)
}

/// A NIfTI-1 (uint8) file with `dims` (dim[0] = dims.len()) and an optional sform.
fn nifti(dims: &[i16], sform: Option<[[f32; 4]; 3]>, data: &[u8]) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    for (i, d) in dims.iter().enumerate() {
        h[40 + 2 * i..42 + 2 * i].copy_from_slice(&d.to_le_bytes());
    }
    h[70..72].copy_from_slice(&2i16.to_le_bytes());
    h[72..74].copy_from_slice(&8i16.to_le_bytes());
    for i in 0..8 {
        h[76 + 4 * i..80 + 4 * i].copy_from_slice(&1f32.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    if let Some(rows) = sform {
        h[254..256].copy_from_slice(&2i16.to_le_bytes());
        for (r, row) in rows.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                let o = 280 + 16 * r + 4 * c;
                h[o..o + 4].copy_from_slice(&v.to_le_bytes());
            }
        }
    }
    h[344..348].copy_from_slice(b"n+1\0");
    h.extend_from_slice(data);
    h
}

// ----- lapshape info ---------------------------------------------------------------------------

fn info_fails(case: &Case, p: &Path, code: i32) {
    let before = case.inp_files();
    let o = lapshape(&["info", s(p)], None);
    assert_fails(
        case,
        &o,
        code,
        p.file_name().unwrap().to_str().unwrap(),
        &before,
    );
}

#[test]
fn info_truncated_nifti() {
    let c = Case::new();
    let good = c.image("full.nii", &target_mask(DVec3::ZERO));
    let b = std::fs::read(&good).unwrap();
    std::fs::remove_file(&good).unwrap();
    let p = c.file("cut.nii", &b[..b.len() - 10]);
    info_fails(&c, &p, 2);
}

#[test]
fn info_wrong_magic_nifti() {
    let c = Case::new();
    let mut b = nifti(&[3, 2, 2, 2], None, &[1; 8]);
    b[344..348].copy_from_slice(b"abc\0");
    let p = c.file("magic.nii", &b);
    info_fails(&c, &p, 2);
}

#[test]
fn info_random_bytes_ply() {
    let c = Case::new();
    let p = c.file("junk.ply", &[0x5a; 200]);
    info_fails(&c, &p, 2);
}

#[test]
fn info_missing_file_is_bad_input() {
    let c = Case::new();
    info_fails(&c, &c.inp.join("absent.vtk"), 2);
}

#[test]
fn info_unknown_extension() {
    let c = Case::new();
    let p = c.file("mesh.xyz", b"0 0 0\n");
    info_fails(&c, &p, 2);
}

#[test]
fn info_nan_vertex_obj() {
    let c = Case::new();
    let p = c.file("nan.obj", b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n");
    info_fails(&c, &p, 2);
}

#[test]
fn info_empty_vtk() {
    let c = Case::new();
    let p = c.file("empty.vtk", b"");
    info_fails(&c, &p, 2);
}

#[test]
fn info_corrupt_gzip_nrrd() {
    let c = Case::new();
    let mut b = b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 4 4\nencoding: gzip\n\n".to_vec();
    b.extend_from_slice(&[0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 3, 0xde, 0xad, 0xbe, 0xef]);
    let p = c.file("bad.nrrd", &b);
    info_fails(&c, &p, 2);
}

/// 100000³ voxels declared, a few bytes held: rejected at once (for every image format).
#[test]
fn info_huge_declared_dims_are_rejected_fast() {
    let c = Case::new();
    let nii = nifti(&[3, 32767, 32767, 32767], None, &[0; 16]);
    let gz = {
        use std::io::Write;
        let mut e = flate2_gz();
        e.write_all(&nii).unwrap();
        e.finish().unwrap()
    };
    let files = [
        c.file("huge.nii", &nii),
        c.file("huge.nii.gz", &gz),
        c.file(
            "huge.nrrd",
            b"NRRD0004\ntype: float\ndimension: 3\nsizes: 100000 100000 100000\nencoding: raw\n\n\0\0\0\0",
        ),
        c.file(
            "huge.mha",
            b"ObjectType = Image\nNDims = 3\nDimSize = 100000 100000 100000\nElementType = MET_FLOAT\nElementDataFile = LOCAL\n\0\0\0\0",
        ),
        c.file(
            "huge.vtk",
            b"# vtk DataFile Version 3.0\nt\nBINARY\nDATASET POLYDATA\nPOINTS 1000000000000 float\n\0\0\0\0",
        ),
        c.file(
            "huge.ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0",
        ),
    ];
    for p in &files {
        let t = Instant::now();
        info_fails(&c, p, 2);
        let dt = t.elapsed().as_secs_f64();
        assert!(dt < 1.0, "{}: {dt} s", p.display());
    }
}

/// A gzip encoder (flate2 is a dependency of the library; reach it through a tiny writer).
fn flate2_gz() -> GzWriter {
    GzWriter(Vec::new())
}

/// Minimal gzip writer: stored (uncompressed) deflate blocks with a correct CRC32 trailer.
struct GzWriter(Vec<u8>);

impl std::io::Write for GzWriter {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl GzWriter {
    fn finish(self) -> std::io::Result<Vec<u8>> {
        let data = self.0;
        let mut out = vec![0x1f, 0x8b, 8, 0, 0, 0, 0, 0, 0, 3];
        let chunks: Vec<&[u8]> = data.chunks(65535).collect();
        for (i, ch) in chunks.iter().enumerate() {
            out.push(if i + 1 == chunks.len() { 1 } else { 0 });
            let n = ch.len() as u16;
            out.extend_from_slice(&n.to_le_bytes());
            out.extend_from_slice(&(!n).to_le_bytes());
            out.extend_from_slice(ch);
        }
        if chunks.is_empty() {
            out.extend_from_slice(&[1, 0, 0, 0xff, 0xff]);
        }
        out.extend_from_slice(&crc32(&data).to_le_bytes());
        out.extend_from_slice(&(data.len() as u32).to_le_bytes());
        Ok(out)
    }
}

fn crc32(b: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &x in b {
        c ^= x as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                (c >> 1) ^ 0xedb8_8320
            } else {
                c >> 1
            };
        }
    }
    !c
}

// ----- lapshape fit: bad templates ------------------------------------------------------------

fn fit_bad_template(name: &str, mesh_bytes: Option<&[u8]>, mesh: Option<&Mesh>, code: i32) {
    let c = Case::new();
    let img = c.image("target.nii.gz", &target_mask(DVec3::ZERO));
    let t = match (mesh_bytes, mesh) {
        (Some(b), _) => c.file(name, b),
        (_, Some(m)) => c.mesh(name, m),
        _ => unreachable!(),
    };
    let before = c.inp_files();
    let o = run_fit(&c, &t, &img, &[]);
    assert_fails(&c, &o, code, name, &before);
}

#[test]
fn fit_open_template() {
    let m = template();
    let open = Mesh::new(m.positions().to_vec(), m.faces()[1..].to_vec()).unwrap();
    fit_bad_template("open.vtk", None, Some(&open), 2);
}

#[test]
fn fit_non_manifold_template() {
    // Two spheres sharing one edge's worth of faces: glue a second copy's face onto an edge.
    let m = template();
    let mut pos = m.positions().to_vec();
    let mut faces = m.faces().to_vec();
    let f0 = faces[0];
    let apex = pos.len() as u32;
    pos.push(DVec3::new(0.0, 0.0, 20.0));
    // A third and fourth face on edge (f0[0], f0[1]): the edge has four faces.
    faces.push([f0[0], f0[1], apex]);
    faces.push([f0[1], f0[0], apex]);
    let nm = Mesh::new(pos, faces).unwrap();
    fit_bad_template("nonmanifold.ply", None, Some(&nm), 2);
}

#[test]
fn fit_nan_vertex_template() {
    fit_bad_template(
        "nan.off",
        Some(
            &b"OFF\n4 4 0\n0 0 0\n1 0 0\n0 nan 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n"[..],
        ),
        None,
        2,
    );
}

#[test]
fn fit_zero_area_template() {
    // A closed tetrahedron connectivity on four collinear points: every face has zero area.
    let m = Mesh::new(
        vec![DVec3::ZERO, DVec3::X, DVec3::X * 2.0, DVec3::X * 3.0],
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    )
    .unwrap();
    fit_bad_template("flat.vtk", None, Some(&m), 2);
}

#[test]
fn fit_empty_template_file() {
    fit_bad_template("empty.stl", Some(&b""[..]), None, 2);
}

// ----- lapshape fit: bad images ---------------------------------------------------------------

fn fit_bad_image(name: &str, bytes: &[u8], extra: &[&str], code: i32) {
    let c = Case::new();
    let t = c.mesh("template.vtk", &template());
    let img = c.file(name, bytes);
    let before = c.inp_files();
    let o = run_fit(&c, &t, &img, extra);
    assert_fails(&c, &o, code, name, &before);
}

#[test]
fn fit_truncated_image() {
    let c = Case::new();
    let p = c.image("t.nii", &target_mask(DVec3::ZERO));
    let b = std::fs::read(p).unwrap();
    fit_bad_image("trunc.nii", &b[..b.len() / 2], &[], 2);
}

#[test]
fn fit_wrong_magic_image() {
    let mut b = nifti(&[3, 2, 2, 2], None, &[1; 8]);
    b[344..348].copy_from_slice(b"zz1\0");
    fit_bad_image("magic.nii", &b, &[], 2);
}

#[test]
fn fit_4d_image() {
    fit_bad_image(
        "fourd.nii",
        &nifti(&[4, 2, 2, 2, 2], None, &[1; 16]),
        &[],
        2,
    );
}

#[test]
fn fit_singular_affine_image() {
    let rows = [
        [1.0, 0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ];
    fit_bad_image(
        "singular.nii",
        &nifti(&[3, 2, 2, 2], Some(rows), &[1; 8]),
        &[],
        2,
    );
}

#[test]
fn fit_empty_label_image() {
    let c = Case::new();
    let v = Volume::new([8, 8, 8], vec![0u8; 512], DMat4::from_scale(DVec3::ONE)).unwrap();
    let p = c.image("zeros.nii", &v);
    let b = std::fs::read(p).unwrap();
    fit_bad_image("empty_label.nii", &b, &[], 2);
}

#[test]
fn fit_absent_label() {
    let c = Case::new();
    let p = c.image("t.nii", &target_mask(DVec3::ZERO));
    let b = std::fs::read(p).unwrap();
    fit_bad_image("absent.nii", &b, &["--label", "3"], 2);
}

#[test]
fn fit_missing_image_is_bad_input() {
    let c = Case::new();
    let t = c.mesh("template.vtk", &template());
    let before = c.inp_files();
    let o = run_fit(&c, &t, &c.inp.join("nowhere.nii.gz"), &[]);
    assert_fails(&c, &o, 2, "nowhere.nii.gz", &before);
}

#[test]
fn fit_bad_label_syntax() {
    let c = Case::new();
    let (t, img) = c.fixture();
    let before = c.inp_files();
    let o = run_fit(&c, &t, &img, &["--label", "seven"]);
    assert_fails(&c, &o, 2, "seven", &before);
}

// ----- lapshape fit: template vs image --------------------------------------------------------

/// With `--init none` a template 500 mm away from the object cannot fit: exit 3.
#[test]
fn fit_template_outside_image_with_init_none() {
    let c = Case::new();
    let far = lapshape::shapes::icosphere(3, 5.0, DVec3::new(500.0, 0.0, 0.0));
    let t = c.mesh("far.vtk", &far);
    let img = c.image("target.nii.gz", &target_mask(DVec3::ZERO));
    let cfg = c.file("none.toml", b"init = { mode = \"none\" }\n");
    let before = c.inp_files();
    let o = run_fit(&c, &t, &img, &["--config", s(&cfg)]);
    let err = stderr(&o);
    assert_fails(&c, &o, 3, "far.vtk", &before);
    assert!(err.contains("target.nii.gz"), "{err}");
}

/// A template inside the image bounds that does not overlap the object after `--init none`.
#[test]
fn fit_template_not_overlapping_with_init_none() {
    let c = Case::new();
    // The target ellipsoid sits at x = +20; its image spans about x ∈ [11, 29] … the template at
    // the origin lies outside both the object and the grid.
    let t = c.mesh("template.vtk", &template());
    let img = c.image("shifted.nii.gz", &target_mask(DVec3::new(20.0, 0.0, 0.0)));
    let cfg = c.file("none.toml", b"init = { mode = \"none\" }\n");
    let before = c.inp_files();
    let o = run_fit(&c, &t, &img, &["--config", s(&cfg)]);
    assert_fails(&c, &o, 3, "template.vtk", &before);
}

/// A weight so large that α² would overflow (α = 1e200, fixed) is outside alpha_max's range
/// and refused before any work (exit 2) with a message naming the key, the value and the range;
/// nothing written.
#[test]
fn fit_overflowing_alpha_is_refused_before_work() {
    let c = Case::new();
    let (t, img) = c.fixture();
    let cfg = c.file(
        "overflow.toml",
        b"alpha_max = 1e200\nalpha_min = 1e200\nmax_iterations = 2\n",
    );
    let before = c.inp_files();
    let o = run_fit(&c, &t, &img, &["--config", s(&cfg)]);
    let err = stderr(&o);
    assert_fails(&c, &o, 2, "overflow.toml", &before);
    assert!(
        err.contains("alpha_max = 1e200 is outside its valid range [0.001, 1000000]"),
        "names the key, the value and the range: {err}"
    );
}

/// The FitFailed cases also leave no report when one is asked for explicitly.
#[test]
fn fit_failed_writes_no_report_or_landmarks() {
    let c = Case::new();
    let far = lapshape::shapes::icosphere(3, 5.0, DVec3::new(500.0, 0.0, 0.0));
    let t = c.mesh("far.vtk", &far);
    let img = c.image("target.nii.gz", &target_mask(DVec3::ZERO));
    let cfg = c.file("none.toml", b"init = { mode = \"none\" }\n");
    let lm = c.file("lm.csv", b"name,index\ntip,0\n");
    let before = c.inp_files();
    let rep = c.out.join("r.json");
    let lmo = c.out.join("lm-out.csv");
    let o = run_fit(
        &c,
        &t,
        &img,
        &[
            "--config",
            s(&cfg),
            "--report",
            s(&rep),
            "--landmarks",
            s(&lm),
            "--landmarks-out",
            s(&lmo),
        ],
    );
    let err = stderr(&o);
    assert_fails(&c, &o, 3, "far.vtk", &before);
    assert!(err.contains("overlap"), "names the problem: {err}");
}

// ----- lapshape fit: bad configuration --------------------------------------------------------

fn fit_bad_config(text: &str, word: &str) {
    let c = Case::new();
    let (t, img) = c.fixture();
    let cfg = c.file("fit.toml", text.as_bytes());
    let before = c.inp_files();
    let o = run_fit(&c, &t, &img, &["--config", s(&cfg)]);
    assert_fails(&c, &o, 2, "fit.toml", &before);
    assert!(stderr(&o).contains(word), "{}", stderr(&o));
}

#[test]
fn fit_config_unknown_key() {
    fit_bad_config("alpha_maxx = 3\n", "alpha_maxx");
}

#[test]
fn fit_config_wrong_type() {
    fit_bad_config("kappa_max = \"eight\"\n", "kappa_max");
}

#[test]
fn fit_config_negative_epsilon() {
    fit_bad_config("epsilon = -0.5\n", "epsilon");
}

#[test]
fn fit_config_alpha_min_above_alpha_max() {
    fit_bad_config("alpha_min = 10.0\nalpha_max = 2.0\n", "alpha_min");
}

#[test]
fn fit_config_not_toml() {
    fit_bad_config("this is [not toml\n", "fit.toml");
}

// ----- lapshape fit: bad landmarks ------------------------------------------------------------

fn fit_bad_landmarks(text: &[u8], word: &str) {
    let c = Case::new();
    let (t, img) = c.fixture();
    let lm = c.file("lm.csv", text);
    let before = c.inp_files();
    let o = run_fit(&c, &t, &img, &["--landmarks", s(&lm)]);
    assert_fails(&c, &o, 2, "lm.csv", &before);
    assert!(stderr(&o).contains(word), "{}", stderr(&o));
}

#[test]
fn fit_landmarks_index_out_of_range() {
    fit_bad_landmarks(b"name,index\ntip,0\nfar,642\n", "642");
}

#[test]
fn fit_landmarks_malformed_line() {
    fit_bad_landmarks(b"tip,0\nbroken;1;2\n", "line 2");
}

#[test]
fn fit_landmarks_not_utf8() {
    fit_bad_landmarks(b"tip,0\n\xff\xfe,1\n", "UTF-8");
}

// ----- output safety --------------------------------------------------------------------------

#[test]
fn fit_output_equal_to_template_is_refused() {
    let c = Case::new();
    let (t, img) = c.fixture();
    let before_bytes = std::fs::read(&t).unwrap();
    let before = c.inp_files();
    let mut a = fit_args(&t, &img, &t);
    a.push("--force");
    let o = lapshape(&a, None);
    assert_fails(&c, &o, 2, "template.vtk", &before);
    assert_eq!(std::fs::read(&t).unwrap(), before_bytes, "input untouched");
}

#[test]
fn fit_report_equal_to_image_is_refused() {
    let c = Case::new();
    let (t, img) = c.fixture();
    let before_bytes = std::fs::read(&img).unwrap();
    let before = c.inp_files();
    let o = run_fit(&c, &t, &img, &["--report", s(&img), "--force"]);
    assert_fails(&c, &o, 2, "target.nii.gz", &before);
    assert_eq!(
        std::fs::read(&img).unwrap(),
        before_bytes,
        "input untouched"
    );
}

#[test]
fn fit_output_exists_without_force() {
    let c = Case::new();
    let (t, img) = c.fixture();
    let out = c.out.join("fit.vtk");
    std::fs::write(&out, b"keep me").unwrap();
    let o = run_fit(&c, &t, &img, &[]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("fit.vtk") && err.contains("--force"), "{err}");
    assert_eq!(std::fs::read(&out).unwrap(), b"keep me");
    assert_eq!(
        c.out_files(),
        vec!["fit.vtk".to_string()],
        "nothing else written"
    );
}

#[test]
fn fit_output_in_missing_folder_is_bad_input() {
    let c = Case::new();
    let (t, img) = c.fixture();
    let out = c.out.join("no/such/dir/fit.vtk");
    let before = c.inp_files();
    let o = lapshape(&fit_args(&t, &img, &out), None);
    assert_fails(&c, &o, 2, "fit.vtk", &before);
}

#[test]
fn fit_output_with_unknown_extension() {
    let c = Case::new();
    let (t, img) = c.fixture();
    let out = c.out.join("fit.xyz");
    let before = c.inp_files();
    let o = lapshape(&fit_args(&t, &img, &out), None);
    assert_fails(&c, &o, 2, "fit.xyz", &before);
}

// ----- lapshape phantom -----------------------------------------------------------------------

#[test]
fn phantom_output_exists_without_force() {
    let c = Case::new();
    let out = c.out.join("c2.vtk");
    std::fs::write(&out, b"old").unwrap();
    let o = lapshape(
        &["phantom", "sphere", "-o", s(&out), "--vertices", "500"],
        None,
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("c2.vtk"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&out).unwrap(), b"old");
    assert_eq!(c.out_files(), vec!["c2.vtk".to_string()]);
}

#[test]
fn phantom_unknown_extension() {
    let c = Case::new();
    let out = c.out.join("shape.xyz");
    let before = c.inp_files();
    let o = lapshape(
        &["phantom", "sphere", "-o", s(&out), "--vertices", "500"],
        None,
    );
    assert_fails(&c, &o, 2, "shape.xyz", &before);
}

#[test]
fn phantom_missing_folder_is_bad_input() {
    let c = Case::new();
    let out = c.out.join("missing/shape.ply");
    let before = c.inp_files();
    let o = lapshape(
        &["phantom", "snowman", "-o", s(&out), "--vertices", "500"],
        None,
    );
    assert_fails(&c, &o, 2, "shape.ply", &before);
}

#[test]
fn phantom_zero_vertices_is_bad_input_or_minimal() {
    let c = Case::new();
    let out = c.out.join("tiny.vtk");
    let o = lapshape(&["phantom", "c2", "-o", s(&out), "--vertices", "0"], None);
    let err = stderr(&o);
    assert!(!err.contains("panicked"), "{err}");
    match o.status.code() {
        Some(0) => {
            let m = lapshape::io::mesh::read_mesh(&out).unwrap();
            assert!(m.n_faces() > 0);
        }
        Some(2) => {
            assert!(err.contains("vertices"), "{err}");
            assert!(c.out_files().is_empty());
        }
        other => panic!("exit {other:?}: {err}"),
    }
}

#[test]
fn phantom_unknown_shape_is_usage_error() {
    let c = Case::new();
    let out = c.out.join("x.vtk");
    let o = lapshape(&["phantom", "cube", "-o", s(&out)], None);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("cube"));
    assert!(c.out_files().is_empty());
}

// ----- success, exit code 0, determinism ------------------------------------------------------

/// Remove every object key ending in `seconds` (timings), recursively.
fn strip_seconds(v: &mut serde_json::Value) {
    match v {
        serde_json::Value::Object(m) => {
            m.retain(|k, _| !k.ends_with("seconds"));
            for x in m.values_mut() {
                strip_seconds(x);
            }
        }
        serde_json::Value::Array(a) => a.iter_mut().for_each(strip_seconds),
        _ => {}
    }
}

#[test]
fn fit_is_deterministic_across_threads_and_runs() {
    let c = Case::new();
    let (t, img) = c.fixture();
    let run = |name: &str, threads: &str| {
        let out = c.out.join(format!("{name}.vtk"));
        let o = lapshape(&fit_args(&t, &img, &out), Some(threads));
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let mesh = std::fs::read(&out).unwrap();
        let mut rep: serde_json::Value = serde_json::from_slice(
            &std::fs::read(c.out.join(format!("{name}_report.json"))).unwrap(),
        )
        .unwrap();
        strip_seconds(&mut rep);
        (mesh, rep)
    };
    let (m1, r1) = run("t1", "1");
    let (m2, r2) = run("t2", "2");
    let (m3, r3) = run("t2b", "2");
    assert_eq!(m1, m2, "1 vs 2 threads: mesh bytes differ");
    assert_eq!(r1, r2, "1 vs 2 threads: reports differ");
    assert_eq!(m2, m3, "repeated run: mesh bytes differ");
    assert_eq!(r2, r3, "repeated run: reports differ");
    // The fit did its job: the fitted mesh is an ellipsoid close to the target's semi-axes.
    let m = lapshape::io::mesh::read_mesh(&c.out.join("t1.vtk")).unwrap();
    let (lo, hi) = m.bounding_box().unwrap();
    let size = hi - lo;
    for (got, want) in size.to_array().iter().zip([12.0, 10.0, 9.0]) {
        assert!((got - want).abs() < 1.5, "fitted size {size:?}");
    }
    let mut names = c.out_files();
    names.sort();
    assert_eq!(
        names,
        [
            "t1.vtk",
            "t1_report.json",
            "t2.vtk",
            "t2_report.json",
            "t2b.vtk",
            "t2b_report.json"
        ],
        "only the outputs, no temporary files"
    );
    let _ = DVec4::ZERO;
}
