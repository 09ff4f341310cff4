//! The QC of the command line: multi-label images refused without `--label`, binary masks
//! accepted; mis-framed landmarks refused (exit 2) or, by option, flagged; the fit's summary
//! line names the raised flags and `lapshape batch` counts them; `fit`, `batch` and `eval`
//! report the same surface distances and flipped faces for the same mesh.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lapshape::glam::DVec3;

fn lapshape(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lapshape"))
        .args(args)
        .output()
        .expect("the lapshape binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A C2 phantom template (1200 vertices) and its scaled copy voxelised at 0.4 mm with label
/// `label`, plus a two-label image: the same object as label 3 and a box beside it as label 5.
fn fixture(dir: &Path, label: u8) -> (PathBuf, PathBuf, PathBuf) {
    let template = lapshape::shapes::phantom::c2(1200);
    let c = lapshape::mesh::moments::volume_moments(&template)
        .unwrap()
        .centroid;
    let sc = DVec3::new(1.2, 1.1, 0.9);
    let target = lapshape::Mesh::new(
        template
            .positions()
            .iter()
            .map(|p| c + (*p - c) * sc)
            .collect(),
        template.faces().to_vec(),
    )
    .unwrap();
    let grid = lapshape::voxelize::grid_around(&target, 0.4, 2.0).unwrap();
    let mask = lapshape::voxelize::voxelize(&target, grid.dims, grid.affine).unwrap();
    let mut binary = mask.clone();
    binary.data_mut().iter_mut().for_each(|v| *v *= label);
    let image = dir.join("target.nii.gz");
    lapshape::io::image::write_image(&image, &binary).unwrap();
    let mut multi = mask.clone();
    let [nx, ny, _] = multi.dims();
    multi.data_mut().iter_mut().for_each(|v| *v *= 3);
    for j in 0..3 {
        for i in 0..4 {
            multi.data_mut()[i + nx * j] = 5;
        }
    }
    assert!(ny >= 3);
    let multi_path = dir.join("multi.nii.gz");
    lapshape::io::image::write_image(&multi_path, &multi).unwrap();
    let tpath = dir.join("template.vtk");
    lapshape::io::mesh::write_mesh(&tpath, &template, &Default::default()).unwrap();
    (tpath, image, multi_path)
}

#[test]
fn a_multi_label_image_needs_a_label_and_a_binary_mask_does_not() {
    let dir = tempfile::tempdir().unwrap();
    let (t, binary, multi) = fixture(dir.path(), 7);
    let out = dir.path().join("out.vtk");
    let check_refusal = |o: &Output, what: &str| {
        let err = stderr(o);
        assert_eq!(o.status.code(), Some(2), "{what}: {err}");
        assert!(err.contains("multi.nii.gz"), "{what}: {err}");
        assert!(
            err.contains("3 (") && err.contains("5 (12 voxels)"),
            "{what}: {err}"
        );
        assert!(
            err.contains("--label N") && err.contains("--label nonzero"),
            "{what}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    };
    let o = lapshape(&[
        "fit",
        "--template",
        s(&t),
        "--image",
        s(&multi),
        "-o",
        s(&out),
        "-q",
    ]);
    check_refusal(&o, "fit");
    assert!(!out.exists());
    let o = lapshape(&["eval", "--mesh", s(&t), "--image", s(&multi)]);
    check_refusal(&o, "eval");
    let tout = dir.path().join("t.vtk");
    let o = lapshape(&["template", "--image", s(&multi), "-o", s(&tout), "-q"]);
    check_refusal(&o, "template");
    assert!(!tout.exists());
    // A batch row without a label value fails with the same message; the others run.
    let manifest = dir.path().join("m.csv");
    std::fs::write(&manifest, "id,image,label\nmulti,multi.nii.gz,\n").unwrap();
    let bout = dir.path().join("batch");
    let o = lapshape(&[
        "batch",
        "--manifest",
        s(&manifest),
        "--template",
        s(&t),
        "-o",
        s(&bout),
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    let csv = std::fs::read_to_string(bout.join("summary.csv")).unwrap();
    assert!(csv.contains("--label N"), "{csv}");

    // `--label nonzero` fuses the labels on purpose; a binary mask needs no label.
    let o = lapshape(&[
        "eval",
        "--mesh",
        s(&t),
        "--image",
        s(&multi),
        "--label",
        "nonzero",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = lapshape(&["eval", "--mesh", s(&t), "--image", s(&binary)]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn fit_batch_and_eval_agree_and_misframed_landmarks_are_refused_or_flagged() {
    let dir = tempfile::tempdir().unwrap();
    let (t, img, _) = fixture(dir.path(), 1);
    let template = lapshape::io::mesh::read_mesh(&t).unwrap();
    // A landmark exported in LPS and read as RAS: x and y negated, far off the template.
    let p = template.positions()[100];
    let lm = dir.path().join("lm.csv");
    std::fs::write(
        &lm,
        format!(
            "name,x,y,z\ndens,{},{},{}\ntip,5\n",
            -p.x - 300.0,
            -p.y - 300.0,
            p.z
        ),
    )
    .unwrap();
    let out = dir.path().join("fit.vtk");
    let o = lapshape(&[
        "fit",
        "--template",
        s(&t),
        "--image",
        s(&img),
        "--landmarks",
        s(&lm),
        "-o",
        s(&out),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("\"dens\"") && err.contains("LPS"), "{err}");
    assert!(err.contains("lm.csv") || err.contains("landmark"), "{err}");
    assert!(!out.exists());

    // `qc.landmark_snap = "flag"`: the fit runs, prints the snaps and names the flag.
    let cfg = dir.path().join("fit.toml");
    std::fs::write(&cfg, "max_iterations = 6\n[qc]\nlandmark_snap = \"flag\"\n").unwrap();
    let o = lapshape(&[
        "fit",
        "--template",
        s(&t),
        "--image",
        s(&img),
        "--landmarks",
        s(&lm),
        "--config",
        s(&cfg),
        "-o",
        s(&out),
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("landmarks snapped: dens → face"), "{err}");
    assert!(
        err.contains("flags: ") && err.contains("landmark_snap"),
        "{err}"
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("fit_report.json")).unwrap())
            .unwrap();
    assert_eq!(report["flags"]["landmark_snap"], true);
    assert!(report["landmark_snaps"][0]["distance_mm"].as_f64().unwrap() > 100.0);
    // The summary line prints the report's affine part of the deformation.
    let affine = &report["qc"]["affine_after_placement"];
    let num = |v: &serde_json::Value| v.as_f64().unwrap();
    let expected = format!(
        "affine part after placement: stretch {:.3}/{:.3}/{:.3}, volume ×{:.3}, rotation {:.1}°",
        num(&affine["stretch"][0]),
        num(&affine["stretch"][1]),
        num(&affine["stretch"][2]),
        num(&affine["determinant"]),
        num(&affine["rotation_deg"])
    );
    assert!(err.contains(&expected), "{expected} not in {err}");
    assert_eq!(report["stop_reason"], "max_iterations");
    assert_eq!(report["flags"]["not_converged"], true);

    // The same subject through `lapshape batch`: the same mesh, numbers and flags, and the
    // per-flag counts at the end.
    let manifest = dir.path().join("m.csv");
    std::fs::write(&manifest, "id,image\nsub,target.nii.gz\n").unwrap();
    let bout = dir.path().join("batch");
    let o = lapshape(&[
        "batch",
        "--manifest",
        s(&manifest),
        "--template",
        s(&t),
        "--landmarks",
        s(&lm),
        "--config",
        s(&cfg),
        "-o",
        s(&bout),
        "--jobs",
        "1",
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("flags: not_converged 1, landmark_snap 1"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(bout.join("sub/fit.vtk")).unwrap()
    );
    let mut rows = csv_rows(&bout.join("summary.csv"));
    let row = rows.remove(0);
    assert_eq!(row["flag_landmark_snap"], "true");
    assert_eq!(row["flag_not_converged"], "true");
    assert_eq!(row["flag_flipped_faces"], "false");
    assert_eq!(row["flags"], "not_converged;landmark_snap");
    assert_eq!(row["stop_reason"], "max_iterations");

    // `lapshape eval` on the fitted mesh: the same surface distances and flipped faces.
    let o = lapshape(&[
        "eval",
        "--mesh",
        s(&out),
        "--image",
        s(&img),
        "--template",
        s(&t),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let q = &report["qc"];
    assert_eq!(e["surface_distance"], q["surface_distance"]);
    assert_eq!(e["flipped_faces"], q["flipped_faces"]);
    assert_eq!(e["self_intersections"], q["self_intersecting_pairs"]);
    for (col, key) in [
        ("mean_surface_distance_mm", "mean"),
        ("p95_surface_distance_mm", "p95"),
        ("max_surface_distance_mm", "max"),
        ("mesh_to_mask_mean_mm", "mesh_to_mask_mean"),
        ("mask_to_mesh_mean_mm", "mask_to_mesh_mean"),
    ] {
        let v: f64 = row[col].parse().unwrap();
        assert_eq!(v, e["surface_distance"][key].as_f64().unwrap(), "{col}");
    }
    assert_eq!(row["flipped_faces"], e["flipped_faces"].to_string());
}

/// The rows of a CSV file without quoted fields (the summary of subjects that fitted).
fn csv_rows(path: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            assert!(!l.contains('"'), "{l}");
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}
