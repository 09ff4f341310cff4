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
        (&dir.path().join("missing.nii"), 1),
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
