//! End-to-end tests of the `lapshape` binary: output, exit codes, error messages, no partial
//! outputs. Library behaviour is tested in crates/lapshape/tests; here only what the CLI adds.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn lapshape(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lapshape"))
        .args(args)
        .output()
        .expect("the lapshape binary runs")
}

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(rel)
}

/// An icosphere (`level`, `radius` mm, at the origin) written as `DIR/s.vtk`.
fn sphere_file(dir: &Path, level: u32, radius: f64) -> PathBuf {
    let path = dir.join("s.vtk");
    let m = lapshape::shapes::icosphere(level, radius, lapshape::glam::DVec3::ZERO);
    lapshape::io::mesh::write_mesh(&path, &m, &Default::default()).unwrap();
    path
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn json(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "failed: {}", stderr(o));
    serde_json::from_slice(&o.stdout).expect("valid JSON on stdout")
}

#[test]
fn info_reads_the_verse_mask_in_physical_space() {
    let p = data("verse004-thoracolumbar/sub-verse004_seg-vert_msk.nii.gz");
    let v = json(&lapshape(&["info", p.to_str().unwrap(), "--json"]));
    assert_eq!(v["dims"], serde_json::json!([161, 338, 61]));
    assert_eq!(v["orientation"], "PIR");
    assert_eq!(v["datatype"], "float64");
    let labels = v["labels"].as_array().unwrap();
    let counts: Vec<u64> = labels
        .iter()
        .map(|l| l["voxels"].as_u64().unwrap())
        .collect();
    assert_eq!(
        counts,
        [14110, 15732, 18134, 20660, 19136, 26865, 29006, 29982, 29117]
    );
    let sz = v["spacing_mm"][2].as_f64().unwrap();
    assert!((sz - 2.0003).abs() < 1e-3);
    // Physical volume = voxels × voxel volume.
    let l16 = &labels[0];
    assert!((l16["volume_mm3"].as_f64().unwrap() - 14110.0 * sz).abs() < 1e-3 * 14110.0);
}

#[test]
fn info_describes_the_femur_mesh() {
    let p = data("statismo-femur/VSD001_femur.vtk");
    let v = json(&lapshape(&["info", p.to_str().unwrap(), "--json"]));
    let t = &v["topology"];
    assert_eq!(t["n_vertices"], 18934);
    assert_eq!(t["n_faces"], 37864);
    assert_eq!(t["closed"], true);
    assert_eq!(t["edge_manifold"], true);
    assert_eq!(t["genus"], 0);
    let p2 = data("statismo-femur/VSD002_femur.vtk");
    let v2 = json(&lapshape(&["info", p2.to_str().unwrap(), "--json"]));
    assert_eq!(v2["topology"]["degenerate_faces"], 4);
}

#[test]
fn text_info_is_readable() {
    let p = data("statismo-femur/VSD001_femur.vtk");
    let o = lapshape(&["info", p.to_str().unwrap()]);
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("genus: 0"), "{s}");
    assert!(s.contains("n_vertices: 18934"), "{s}");
}

#[test]
fn phantom_is_genus_three_and_outputs_are_not_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c2.ply");
    let o = lapshape(&[
        "phantom",
        "c2",
        "-o",
        out.to_str().unwrap(),
        "--vertices",
        "2000",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&lapshape(&["info", out.to_str().unwrap(), "--json"]));
    assert_eq!(v["topology"]["genus"], 3);
    assert_eq!(v["topology"]["closed"], true);
    let n = v["topology"]["n_vertices"].as_u64().unwrap();
    assert!((1800..=2200).contains(&n), "{n}");

    let before = std::fs::read(&out).unwrap();
    let o = lapshape(&["phantom", "sphere", "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&out).unwrap(), before, "output untouched");
    let o = lapshape(&["phantom", "sphere", "-o", out.to_str().unwrap(), "--force"]);
    assert!(o.status.success());
    assert_ne!(std::fs::read(&out).unwrap(), before);
}

/// Bad input: a clear message naming the file, exit code 2 (1 for a missing file), no panic.
#[test]
fn bad_input_gives_clear_errors_and_exit_codes() {
    let dir = tempfile::tempdir().unwrap();
    let femur = std::fs::read(data("statismo-femur/VSD001_femur.vtk")).unwrap();
    let truncated = dir.path().join("truncated.vtk");
    std::fs::write(&truncated, &femur[..femur.len() / 3]).unwrap();
    let nii = std::fs::read(data(
        "verse004-thoracolumbar/sub-verse004_seg-vert_msk.nii.gz",
    ))
    .unwrap();
    let bad_gz = dir.path().join("cut.nii.gz");
    std::fs::write(&bad_gz, &nii[..nii.len() / 2]).unwrap();
    let bad_magic = dir.path().join("magic.ply");
    std::fs::write(&bad_magic, b"plx\nformat ascii 1.0\nend_header\n").unwrap();
    let unknown = dir.path().join("mesh.xyz");
    std::fs::write(&unknown, b"1 2 3\n").unwrap();
    let bad_index = dir.path().join("index.obj");
    std::fs::write(&bad_index, b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n").unwrap();

    for (file, code) in [
        (&truncated, 2),
        (&bad_gz, 2),
        (&bad_magic, 2),
        (&unknown, 2),
        (&bad_index, 2),
        (&dir.path().join("missing.nii"), 2),
    ] {
        let o = lapshape(&["info", file.to_str().unwrap()]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(code), "{}: {err}", file.display());
        let name = file.file_name().unwrap().to_str().unwrap();
        assert!(err.contains(name), "message names the file: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(err.starts_with("lapshape: "), "{err}");
    }
}

/// A scaled phantom voxelised into a NIfTI label image (label 7), and its template.
fn fit_fixture(dir: &Path) -> (PathBuf, PathBuf) {
    use lapshape::glam::DVec3;
    let template = lapshape::shapes::phantom::c2(1500);
    let c = lapshape::mesh::moments::volume_moments(&template)
        .unwrap()
        .centroid;
    let s = DVec3::new(1.2, 1.1, 0.9);
    let target = lapshape::Mesh::new(
        template
            .positions()
            .iter()
            .map(|p| c + (*p - c) * s)
            .collect(),
        template.faces().to_vec(),
    )
    .unwrap();
    let grid = lapshape::voxelize::grid_around(&target, 0.4, 2.0).unwrap();
    let mut mask = lapshape::voxelize::voxelize(&target, grid.dims, grid.affine).unwrap();
    for v in mask.data_mut() {
        *v *= 7;
    }
    let image = dir.join("target.nii.gz");
    lapshape::io::image::write_image(&image, &mask).unwrap();
    let tpath = dir.join("template.vtk");
    lapshape::io::mesh::write_mesh(&tpath, &template, &lapshape::io::mesh::PointData::default())
        .unwrap();
    (tpath, image)
}

#[test]
fn fit_writes_mesh_report_and_landmarks_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let (t, img) = fit_fixture(dir.path());
    let lm = dir.path().join("lm.csv");
    std::fs::write(&lm, "name,index\ndens,0\narch,700\n").unwrap();
    let run = |out: &Path| {
        lapshape(&[
            "fit",
            "--template",
            t.to_str().unwrap(),
            "--image",
            img.to_str().unwrap(),
            "--label",
            "7",
            "--landmarks",
            lm.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "-q",
        ])
    };
    let out1 = dir.path().join("a.vtk");
    let o = run(&out1);
    assert!(o.status.success(), "{}", stderr(&o));
    let out2 = dir.path().join("b.vtk");
    assert!(run(&out2).status.success());
    assert_eq!(
        std::fs::read(&out1).unwrap(),
        std::fs::read(&out2).unwrap(),
        "same inputs and config give the same mesh bytes"
    );
    let fitted = lapshape::io::mesh::read_mesh(&out1).unwrap();
    let template = lapshape::io::mesh::read_mesh(&t).unwrap();
    assert_eq!(
        fitted.faces(),
        template.faces(),
        "template connectivity kept"
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("a_report.json")).unwrap()).unwrap();
    assert_eq!(report["converged"], true);
    assert!(
        report["qc"]["dice"].as_f64().unwrap() > 0.97,
        "{}",
        report["qc"]
    );
    assert_eq!(report["qc"]["self_intersecting_pairs"], 0);
    assert!(!report["trace"].as_array().unwrap().is_empty());
    assert_eq!(report["inputs"]["label"], "label 7");
    let lms = std::fs::read_to_string(dir.path().join("a_landmarks.csv")).unwrap();
    assert!(lms.contains("dens") && lms.contains("arch"), "{lms}");
    // Relative SD of the result follows the applied scale (Eq. 7).
    let rsd = lapshape::mesh::quality::relative_sd(&fitted, &template);
    for (got, want) in rsd.to_array().iter().zip([1.2, 1.1, 0.9]) {
        assert!((got - want).abs() < 0.03, "relative SD {rsd:?}");
    }
}

#[test]
fn fit_print_config_round_trips_and_bad_inputs_fail_cleanly() {
    let o = lapshape(&["fit", "--print-config"]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    let parsed = lapshape::fit::FitConfig::from_toml_str(&text).unwrap();
    assert_eq!(parsed, lapshape::fit::FitConfig::default());

    let dir = tempfile::tempdir().unwrap();
    let (t, img) = fit_fixture(dir.path());
    let out = dir.path().join("out.vtk");
    // An absent label.
    let o = lapshape(&[
        "fit",
        "--template",
        t.to_str().unwrap(),
        "--image",
        img.to_str().unwrap(),
        "--label",
        "3",
        "-o",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("target.nii.gz"), "{}", stderr(&o));
    // An open template.
    let sphere = lapshape::shapes::icosphere(2, 5.0, Default::default());
    let open =
        lapshape::Mesh::new(sphere.positions().to_vec(), sphere.faces()[1..].to_vec()).unwrap();
    let open_path = dir.path().join("open.ply");
    lapshape::io::mesh::write_mesh(&open_path, &open, &Default::default()).unwrap();
    let o = lapshape(&[
        "fit",
        "--template",
        open_path.to_str().unwrap(),
        "--image",
        img.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("open"), "{}", stderr(&o));
    // A config with an unknown key.
    let cfg = dir.path().join("fit.toml");
    std::fs::write(&cfg, "alpha_maxx = 3\n").unwrap();
    let o = lapshape(&[
        "fit",
        "--template",
        t.to_str().unwrap(),
        "--image",
        img.to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("fit.toml"), "{}", stderr(&o));
    // Output equal to an input is refused and the input is untouched.
    let before = std::fs::read(&t).unwrap();
    let o = lapshape(&[
        "fit",
        "--template",
        t.to_str().unwrap(),
        "--image",
        img.to_str().unwrap(),
        "-o",
        t.to_str().unwrap(),
        "--force",
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(std::fs::read(&t).unwrap(), before);
    assert!(!out.exists(), "no output after failures");
}

#[test]
fn template_from_a_verse_label_is_a_closed_genus_one_surface() {
    let dir = tempfile::tempdir().unwrap();
    let img = data("verse004-thoracolumbar/sub-verse004_seg-vert_msk.nii.gz");
    let out = dir.path().join("t17.vtk");
    let o = lapshape(&[
        "template",
        "--image",
        img.to_str().unwrap(),
        "--label",
        "17",
        "--vertices",
        "1500",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v = json(&lapshape(&["info", out.to_str().unwrap(), "--json"]));
    assert_eq!(v["topology"]["closed"], true);
    assert_eq!(v["topology"]["genus"], 1);
    let n = v["topology"]["n_vertices"].as_u64().unwrap();
    assert!((1425..=1575).contains(&n), "{n}");
    assert!(v["edge_length_mm"]["cv"].as_f64().unwrap() <= 0.25);
    assert!(dir.path().join("t17_report.json").is_file());
    // An absent label is bad input and writes nothing.
    let out2 = dir.path().join("t99.vtk");
    let o = lapshape(&[
        "template",
        "--image",
        img.to_str().unwrap(),
        "--label",
        "99",
        "-o",
        out2.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!out2.exists());
}

/// `synth` warns before it builds a large label image (over 128 M voxels), naming its size and
/// the fix, and its closing line states the image's dimensions and voxel count rather than only
/// the voxels inside the object.
#[test]
fn synth_warns_about_a_large_image_and_states_its_size() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = sphere_file(dir.path(), 3, 20.0);
    // 40 mm + 2 × (3 voxels + 1 mm) margins: 532³ = 150.6 M voxels at 0.08 mm; 49³ at 1 mm.
    for (spacing, n, warned) in [("0.08", 532usize, true), ("1", 49, false)] {
        let out = dir.path().join(format!("t{spacing}"));
        let o = lapshape(&[
            "synth",
            "--mesh",
            mesh.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--spacing",
            spacing,
        ]);
        let err = stderr(&o);
        assert!(o.status.success(), "{err}");
        assert_eq!(err.contains("warning"), warned, "{err}");
        if warned {
            assert!(
                err.contains("532×532×532 label image (151 M voxels"),
                "{err}"
            );
            assert!(err.contains("a coarser --spacing"), "{err}");
        }
        let dims = lapshape::io::image::read_image(&out.join("label.nii.gz"))
            .unwrap()
            .volume
            .dims();
        assert_eq!(dims, [n, n, n]);
        assert!(
            err.contains(&format!("(image {n}×{n}×{n} = {} voxels", n * n * n)),
            "{err}"
        );
    }
}

/// A closed pipe on stdout (`lapshape info … | head -1`) ends the command quietly: no panic.
#[test]
fn a_closed_stdout_pipe_is_no_panic() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("c2.vtk");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_lapshape"))
        .args([
            "phantom",
            "c2",
            "-o",
            mesh.to_str().unwrap(),
            "--vertices",
            "600",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_lapshape"))
        .args(["info", mesh.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader goes away before the command writes
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// A warp too large for the shape names `--warp` (not `--spacing`), the mesh and the largest
/// amplitude that keeps the map a diffeomorphism; nothing is written.
#[test]
fn synth_refuses_a_too_large_warp_naming_the_option() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = sphere_file(dir.path(), 2, 10.0);
    let out = dir.path().join("t");
    let o = lapshape(&[
        "synth",
        "--mesh",
        mesh.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--warp",
        "50,1",
        "--spacing",
        "1",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.starts_with("lapshape: --warp 50,1: "), "{err}");
    assert!(
        err.contains("s.vtk") && err.contains("use at most"),
        "{err}"
    );
    assert!(!out.exists(), "nothing written: {err}");
}
