//! `lapshape template --manifest`: the group template of a small synthetic cohort (three tori
//! of different sizes and poses written as NIfTI label images), with refinement rounds, a JSON
//! report, landmarks and the mean image; and clear errors (exit code 2, the file named, nothing
//! written) for a bad manifest, a missing image, an empty label and an existing output.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lapshape::glam::{DMat3, DVec3};
use lapshape::shapes::torus;
use lapshape::Mesh;

fn lapshape(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lapshape"))
        .args(args)
        .output()
        .expect("the lapshape binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

const MAJOR: f64 = 10.0;
const MINOR: f64 = 4.0;

/// A torus of radii (MAJOR, MINOR)·`scale`, rotated by `rot` about its centre and moved to
/// `centre`, voxelised at 0.5 mm with voxel value `label`.
fn torus_image(path: &Path, scale: f64, rot: DMat3, centre: DVec3, label: u8) {
    let t = torus(MAJOR * scale, MINOR * scale, 96, 48, DVec3::ZERO);
    let m = Mesh::new(
        t.positions().iter().map(|p| centre + rot * *p).collect(),
        t.faces().to_vec(),
    )
    .unwrap();
    let grid = lapshape::voxelize::grid_around(&m, 0.5, 3.0).unwrap();
    let mut mask = lapshape::voxelize::voxelize(&m, grid.dims, grid.affine).unwrap();
    for v in mask.data_mut() {
        *v *= label;
    }
    lapshape::io::image::write_image(path, &mask).unwrap();
}

/// Three tori (scales 0.9, 1.0, 1.15; different rotations and positions; the third stored as
/// label 5 next to nothing else, selected by the manifest's label column) and their manifest.
fn cohort(dir: &Path) -> PathBuf {
    std::fs::create_dir_all(dir.join("img")).unwrap();
    torus_image(
        &dir.join("img/a.nii.gz"),
        0.9,
        DMat3::IDENTITY,
        DVec3::new(5.0, -3.0, 2.0),
        1,
    );
    torus_image(
        &dir.join("img/b.nii.gz"),
        1.0,
        DMat3::from_rotation_x(0.6) * DMat3::from_rotation_z(0.3),
        DVec3::new(-20.0, 10.0, 40.0),
        1,
    );
    torus_image(
        &dir.join("img/c.nii"),
        1.15,
        DMat3::from_rotation_y(-0.8),
        DVec3::new(0.0, 30.0, -10.0),
        5,
    );
    let manifest = dir.join("cohort.csv");
    std::fs::write(
        &manifest,
        "id,image,label\nsa,img/a.nii.gz,\nsb,img/b.nii.gz,\nsc,img/c.nii,5\n",
    )
    .unwrap();
    manifest
}

#[test]
fn manifest_gives_a_refined_genus_one_group_template() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = cohort(dir.path());
    let out = dir.path().join("group.vtk");
    let report = dir.path().join("group.json");
    let mean = dir.path().join("mean.nii.gz");
    // Landmark: the point of the reference torus' outer equator on its local +x axis (the
    // reference is torus b, the one of median volume); snapped onto the template.
    let rb = DMat3::from_rotation_x(0.6) * DMat3::from_rotation_z(0.3);
    let lm_point = DVec3::new(-20.0, 10.0, 40.0) + rb * DVec3::new(MAJOR + MINOR, 0.0, 0.0);
    let lm = dir.path().join("lm.csv");
    std::fs::write(
        &lm,
        format!(
            "name,x,y,z\nouter,{},{},{}\n",
            lm_point.x, lm_point.y, lm_point.z
        ),
    )
    .unwrap();
    let args = [
        "template",
        "--manifest",
        manifest.to_str().unwrap(),
        "--vertices",
        "600",
        "--genus",
        "1",
        "--rounds",
        "2",
        "--tolerance",
        "0",
        "--landmarks",
        lm.to_str().unwrap(),
        "--mean-image",
        mean.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ];
    let o = lapshape(&args);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    // The change per round is printed.
    assert!(err.contains("round 1: mean surface change"), "{err}");
    assert!(err.contains("round 2: mean surface change"), "{err}");

    let m = lapshape::io::mesh::read_mesh(&out).unwrap();
    let a = lapshape::mesh::checks::analyze(&m);
    assert!(a.closed && a.edge_manifold && a.vertex_manifold && a.outward);
    assert_eq!(a.genus, Some(1));
    assert!((570..=630).contains(&m.n_vertices()), "{}", m.n_vertices());
    assert_eq!(
        lapshape::mesh::self_intersections::count_self_intersections(&m),
        0
    );
    // Every subject is scaled to the reference (torus b, radii 10 and 4) before averaging, so
    // the mean is that torus: volume 2π²Rr², centred where b is.
    let vol = lapshape::mesh::moments::signed_volume(&m);
    let expected = 2.0 * std::f64::consts::PI.powi(2) * MAJOR * MINOR * MINOR;
    assert!(
        (vol / expected - 1.0).abs() < 0.06,
        "volume {vol} vs {expected}"
    );
    let c = lapshape::mesh::moments::volume_moments(&m)
        .unwrap()
        .centroid;
    assert!(
        (c - DVec3::new(-20.0, 10.0, 40.0)).length() < 0.5,
        "centre {c}"
    );

    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["reference_id"], "sb");
    assert_eq!(r["subjects"], serde_json::json!(["sa", "sb", "sc"]));
    let rounds = r["group"]["refine"].as_array().unwrap();
    assert_eq!(rounds.len(), 2);
    for round in rounds {
        assert_eq!(round["accepted"], true);
        let dice: Vec<f64> = round["fit_dice"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d.as_f64().unwrap())
            .collect();
        assert_eq!(dice.len(), 3);
        assert!(dice.iter().all(|&d| d > 0.9), "{dice:?}");
        assert!(round["surface_change_mm"].as_f64().unwrap() >= 0.0);
        assert!(round["rms_change_mm"].as_f64().unwrap().is_finite());
    }
    // Scales of the subjects relative to the reference.
    let scales: Vec<f64> = r["group"]["subjects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["scale"].as_f64().unwrap())
        .collect();
    for (s, want) in scales.iter().zip([0.9, 1.0, 1.15]) {
        assert!((s - want).abs() < 0.02, "scale {s} vs {want}");
    }
    assert_eq!(r["template"]["genus"], 1);

    // Landmarks: one row, snapped to a template vertex near the given point.
    let lm_out = dir.path().join("group_landmarks.csv");
    let lms = lapshape::io::landmarks::read_landmarks(&lm_out, &m).unwrap();
    assert_eq!(lms.len(), 1);
    assert_eq!(lms[0].name, "outer");
    let p = m.positions()[lms[0].vertex as usize];
    assert!((p - lm_point).length() < 1.5, "landmark at {p}");

    // The mean image: fractions in [0, 1], reads back.
    let mi = lapshape::io::image::read_image(&mean).unwrap().volume;
    assert!(mi.data().iter().all(|&v| (0.0..=1.0 + 1e-6).contains(&v)));
    assert!(mi.data().iter().any(|&v| v > 0.99));

    // Same inputs, same outputs (bitwise).
    let out2 = dir.path().join("again.vtk");
    let mut args2 = args.to_vec();
    let n = args2.len();
    args2[n - 1] = out2.to_str().unwrap();
    let rep2 = dir.path().join("again.json");
    let mean2 = dir.path().join("again_mean.nii.gz");
    let i = args2.iter().position(|a| *a == "--report").unwrap();
    args2[i + 1] = rep2.to_str().unwrap();
    let i = args2.iter().position(|a| *a == "--mean-image").unwrap();
    args2[i + 1] = mean2.to_str().unwrap();
    args2.push("-q");
    let o = lapshape(&args2);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&out2).unwrap());

    // Existing outputs are refused without --force and left untouched.
    let before = std::fs::read(&out).unwrap();
    let o = lapshape(&args);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&out).unwrap(), before);
}

#[test]
fn bad_manifests_fail_with_the_file_named_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = cohort(dir.path());
    let out = dir.path().join("t.vtk");
    let run = |m: &Path| {
        lapshape(&[
            "template",
            "--manifest",
            m.to_str().unwrap(),
            "--vertices",
            "300",
            "-q",
            "-o",
            out.to_str().unwrap(),
        ])
    };
    let cases: Vec<(&str, String, Vec<String>)> = vec![
        (
            "no_image_column.csv",
            "id,file\nsa,img/a.nii.gz\n".into(),
            vec!["no \"image\" column".into()],
        ),
        (
            "duplicate.csv",
            "id,image\nsa,img/a.nii.gz\nsa,img/b.nii.gz\n".into(),
            vec!["line 3: duplicate id \"sa\"".into()],
        ),
        (
            "missing_image.csv",
            "id,image\nsa,img/a.nii.gz\nsz,img/none.nii.gz\n".into(),
            vec![
                "line 3: subject \"sz\"".into(),
                "img/none.nii.gz\" not found".into(),
            ],
        ),
        (
            "empty_label.csv",
            "id,image,label\nsa,img/a.nii.gz,\nsc,img/c.nii,7\n".into(),
            vec!["line 3: subject \"sc\"".into(), "selects no voxel".into()],
        ),
        (
            "bad_label.csv",
            "id,image,label\nsa,img/a.nii.gz,seven\n".into(),
            vec!["line 2: label selector".into()],
        ),
        ("empty.csv", String::new(), vec!["empty".into()]),
    ];
    for (name, text, needles) in cases {
        let m = dir.path().join(name);
        std::fs::write(&m, text).unwrap();
        let o = run(&m);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.starts_with("lapshape: "), "{name}: {err}");
        assert!(err.contains(name), "{name}: the manifest is named: {err}");
        for n in needles {
            assert!(err.contains(&n), "{name}: missing {n:?} in {err}");
        }
        assert!(!err.contains("panicked"), "{err}");
        assert!(!out.exists(), "{name}: nothing written");
        assert!(!dir.path().join("t_report.json").exists());
    }
    // A manifest that does not exist: bad input (exit 2) naming it, the OS reason said once.
    let gone = dir.path().join("gone.csv");
    let o = run(&gone);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("gone.csv"));
    assert_eq!(
        stderr(&o).matches("No such file or directory").count(),
        1,
        "{}",
        stderr(&o)
    );
    assert!(!stderr(&o).contains("os error"), "{}", stderr(&o));
    // --image and --manifest together, or neither: usage errors.
    let o = lapshape(&[
        "template",
        "--manifest",
        manifest.to_str().unwrap(),
        "--image",
        "x.nii",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let o = lapshape(&["template", "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    // Neither: the message names both inputs.
    let err = stderr(&o);
    assert!(
        err.contains("--image") && err.contains("--manifest"),
        "{err}"
    );
    // Refinement options need a manifest.
    let o = lapshape(&[
        "template",
        "--image",
        "x.nii",
        "--rounds",
        "2",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(!out.exists());
}

/// `template --landmarks` applies the fit's landmark rule: a landmark given in the wrong frame
/// (x and y negated, as from an LPS export) or two landmarks on one vertex refuse the template
/// (exit 2, nothing written) unless `--landmark-snap flag`, which writes it, warns and marks
/// the landmarks suspect in the report; landmarks on the surface pass with their snap distance.
#[test]
fn template_landmarks_far_or_shared_are_refused_or_flagged() {
    let dir = tempfile::tempdir().unwrap();
    let centre = DVec3::new(5.0, -3.0, 2.0);
    let image = dir.path().join("t.nii.gz");
    torus_image(&image, 1.0, DMat3::IDENTITY, centre, 1);
    let outer = centre + DVec3::new(MAJOR + MINOR, 0.0, 0.0);
    let top = centre + DVec3::new(0.0, MAJOR, MINOR);
    let lps = DVec3::new(-outer.x, -outer.y, outer.z);
    let csv = |name: &str, pts: &[(&str, DVec3)]| {
        let p = dir.path().join(name);
        let mut s = String::from("name,x,y,z\n");
        for (n, q) in pts {
            s += &format!("{n},{},{},{}\n", q.x, q.y, q.z);
        }
        std::fs::write(&p, s).unwrap();
        p
    };
    let good = csv("good.csv", &[("outer", outer), ("top", top)]);
    let framed = csv("lps.csv", &[("outer", lps), ("top", top)]);
    let shared = csv(
        "shared.csv",
        &[("a", outer), ("b", outer + DVec3::splat(0.05))],
    );
    let run = |lm: &Path, out: &str, extra: &[&str]| {
        let out = dir.path().join(out);
        let mut args = vec![
            "template",
            "--image",
            image.to_str().unwrap(),
            "--vertices",
            "600",
            "--landmarks",
            lm.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        (lapshape(&args), out)
    };

    let (o, out) = run(&good, "good.vtk", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("good_report.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(r["landmarks"]["suspect"], false);
    let snaps = r["landmarks"]["snaps"].as_array().unwrap();
    assert_eq!(snaps.len(), 2);
    for s in snaps {
        // On the surface: attached to a face, well within one edge (600 vertices on this
        // torus: ~1.6 mm; the template's surface is within a voxel of the analytic torus).
        assert!(s["face"].as_u64().is_some(), "{s}");
        assert!(s["distance_edges"].as_f64().unwrap() < 1.0, "{s}");
    }
    assert!(out.exists());

    // Two points 0.09 mm apart that share their nearest vertex stay two surface points (only
    // two vertex landmarks on one vertex are one point): written, not refused.
    let (o, out) = run(&shared, "shared.vtk", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.exists());
    let m = lapshape::io::mesh::read_mesh(&out).unwrap();
    let rows =
        lapshape::io::landmarks::read_landmarks(&dir.path().join("shared_landmarks.csv"), &m)
            .unwrap();
    let (pa, pb) = (rows[0].position(&m).unwrap(), rows[1].position(&m).unwrap());
    assert!(rows.iter().all(|l| l.surface.is_some()));
    assert!((pa - pb).length() > 0.0 && (pa - pb).length() < 0.1);

    let (lm, name, needle) = (&framed, "lps", "landmark \"outer\" lies");
    let (o, out) = run(lm, &format!("{name}.vtk"), &[]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{name}: {err}");
    assert!(err.contains(needle), "{name}: {err}");
    assert!(err.contains("--landmark-snap flag"), "{name}: {err}");
    assert!(err.contains(lm.to_str().unwrap()), "{name}: {err}");
    assert!(!out.exists(), "{name}: a refused template is not written");
    assert!(!dir.path().join(format!("{name}_report.json")).exists());
    assert!(!dir.path().join(format!("{name}_landmarks.csv")).exists());

    let (o, out) = run(
        lm,
        &format!("{name}_flag.vtk"),
        &["--landmark-snap", "flag"],
    );
    let err = stderr(&o);
    assert!(o.status.success(), "{name}: {err}");
    assert!(
        err.contains("warning") && err.contains(needle),
        "{name}: {err}"
    );
    assert!(out.exists());
    let r: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join(format!("{name}_flag_report.json"))).unwrap(),
    )
    .unwrap();
    assert_eq!(r["landmarks"]["suspect"], true, "{name}");
}
