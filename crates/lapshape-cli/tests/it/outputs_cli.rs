//! Outputs of every command: checked before any work (a bad output path is refused while the
//! inputs are not even read), written all or none; and the messages about outputs, STL, the
//! vertex order and an empty label selection.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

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

/// Every path under `dir` (files and folders, hidden ones too).
fn tree(dir: &Path) -> BTreeSet<PathBuf> {
    let mut out = BTreeSet::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(tree(&p));
        }
        out.insert(p);
    }
    out
}

/// Run a command that must be refused with exit 2, a message naming `path` and containing
/// `problem`, and no file created or changed under `dir`.
fn refused(dir: &Path, args: &[&str], path: &Path, problem: &str) {
    let before = tree(dir);
    let o = lapshape(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(
        err.contains(&format!("lapshape: {}: ", path.display())),
        "{args:?}: the message names {}: {err}",
        path.display()
    );
    assert!(
        err.contains(problem),
        "{args:?}: expected {problem:?}: {err}"
    );
    assert_eq!(tree(dir), before, "{args:?} wrote something");
}

/// A 642-vertex sphere template, a label image of it scaled by 1.1 (1 mm voxels) and a
/// manifest of that one image.
fn fixture(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let t = dir.join("t.vtk");
    let o = lapshape(&["phantom", "sphere", "--vertices", "642", "-o", s(&t)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let synth = dir.join("synth");
    let o = lapshape(&[
        "synth",
        "--mesh",
        s(&t),
        "--out",
        s(&synth),
        "--scale",
        "1.1",
        "--spacing",
        "1",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m = dir.join("m.csv");
    std::fs::write(&m, "id,image\na,synth/label.nii.gz\n").unwrap();
    (t, synth.join("label.nii.gz"), m)
}

#[test]
fn bad_outputs_are_refused_before_any_work_and_leave_nothing() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (t, img, manifest) = fixture(dir);
    // Inputs that do not exist: a command that read its inputs before checking its outputs
    // would fail on them instead of on the output.
    let gone = dir.join("no-such-template.vtk");
    let gone_img = dir.join("no-such-image.nii.gz");
    let nodir = dir.join("nodir");
    let existing = dir.join("existing.vtk");
    std::fs::write(&existing, "keep").unwrap();
    let existing_json = dir.join("existing.json");
    std::fs::write(&existing_json, "keep").unwrap();
    let missing_folder = "does not exist; create it first";
    let exists = "output exists; pass --force to replace it";
    let is_input = "output path equals an input path";

    // fit: the mesh, the report and the landmarks output.
    let fit = |out: &Path, extra: &[&str]| {
        let mut a = vec![
            "fit",
            "--template",
            s(&gone),
            "--image",
            s(&gone_img),
            "-o",
            s(out),
            "-q",
        ];
        a.extend_from_slice(extra);
        a.iter().map(|x| x.to_string()).collect::<Vec<_>>()
    };
    let run = |args: Vec<String>, path: &Path, problem: &str| {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        refused(dir, &a, path, problem);
    };
    let b = dir.join("b.vtk");
    run(
        fit(&nodir.join("b.vtk"), &[]),
        &nodir.join("b.vtk"),
        missing_folder,
    );
    run(
        fit(&dir.join("b.txt"), &[]),
        &dir.join("b.txt"),
        "unknown mesh extension; use .vtk, .ply, .obj, .stl or .off",
    );
    run(fit(&gone, &[]), &gone, is_input);
    run(fit(&existing, &[]), &existing, exists);
    let r = nodir.join("r.json");
    run(fit(&b, &["--report", s(&r)]), &r, missing_folder);
    let r = dir.join("r.txt");
    run(
        fit(&b, &["--report", s(&r)]),
        &r,
        "unknown extension for a JSON output; use .json",
    );
    run(
        fit(&b, &["--report", s(&existing_json)]),
        &existing_json,
        exists,
    );
    let lm = dir.join("lm.csv");
    std::fs::write(&lm, "name,index\na,0\n").unwrap();
    let lo = dir.join("lm_out.txt");
    run(
        fit(&b, &["--landmarks", s(&lm), "--landmarks-out", s(&lo)]),
        &lo,
        "unknown extension for a CSV output; use .csv",
    );
    run(
        fit(&b, &["--landmarks", s(&lm), "--landmarks-out", s(&lm)]),
        &lm,
        is_input,
    );

    // eval --json.
    let ev = |json: &Path| {
        vec![
            "eval".to_string(),
            "--mesh".into(),
            s(&gone).into(),
            "--image".into(),
            s(&gone_img).into(),
            "--json".into(),
            s(json).into(),
        ]
    };
    run(
        ev(&nodir.join("e.json")),
        &nodir.join("e.json"),
        missing_folder,
    );
    run(ev(&dir.join("e.csv")), &dir.join("e.csv"), "use .json");
    run(ev(&gone_img), &gone_img, "unknown extension");
    run(ev(&existing_json), &existing_json, exists);

    // synth: its folder and the files in it.
    let sy = |out: &Path, mesh: &Path, extra: &[&str]| {
        let mut a = vec!["synth", "--mesh", s(mesh), "--out", s(out)];
        a.extend_from_slice(extra);
        a.iter().map(|x| x.to_string()).collect::<Vec<_>>()
    };
    run(
        sy(&existing, &gone, &[]),
        &existing,
        "the output must be a folder, but this path is a file",
    );
    let synth = dir.join("synth");
    run(sy(&synth, &gone, &[]), &synth.join("label.nii.gz"), exists);
    let truth = synth.join("truth.vtk");
    run(sy(&synth, &truth, &["--force"]), &truth, is_input);

    // template: mesh, report, mean image.
    let tp = |out: &Path, extra: &[&str]| {
        let mut a = vec!["template", "--image", s(&gone_img), "-o", s(out)];
        a.extend_from_slice(extra);
        a.iter().map(|x| x.to_string()).collect::<Vec<_>>()
    };
    run(
        tp(&nodir.join("t.vtk"), &[]),
        &nodir.join("t.vtk"),
        missing_folder,
    );
    run(
        tp(&dir.join("t.nii.gz"), &[]),
        &dir.join("t.nii.gz"),
        "unknown mesh extension",
    );
    run(tp(&existing, &[]), &existing, exists);
    run(
        tp(&b, &["--report", s(&existing_json)]),
        &existing_json,
        exists,
    );
    let group = |extra: &[&str]| {
        let mut a = vec!["template", "--manifest", s(&manifest), "-o", s(&b)];
        a.extend_from_slice(extra);
        a.iter().map(|x| x.to_string()).collect::<Vec<_>>()
    };
    let mean = dir.join("mean.vtk");
    run(
        group(&["--mean-image", s(&mean)]),
        &mean,
        "unknown image extension; use .nii, .nii.gz, .nrrd, .nhdr, .mha or .mhd",
    );
    run(group(&["--mean-image", s(&img)]), &img, is_input);
    run(
        group(&["--mean-image", s(&nodir.join("m.nii"))]),
        &nodir.join("m.nii"),
        missing_folder,
    );

    // phantom.
    let ph = |out: &Path| {
        vec![
            "phantom".to_string(),
            "c2".into(),
            "-o".into(),
            s(out).into(),
        ]
    };
    run(
        ph(&nodir.join("p.vtk")),
        &nodir.join("p.vtk"),
        missing_folder,
    );
    run(
        ph(&dir.join("p.png")),
        &dir.join("p.png"),
        "unknown mesh extension",
    );
    run(ph(&existing), &existing, exists);
    let folder_vtk = dir.join("folder.vtk");
    std::fs::create_dir(&folder_vtk).unwrap();
    run(
        ph(&folder_vtk),
        &folder_vtk,
        "the output is an existing folder",
    );

    // demo, experiment and batch write folders.
    let folder = "the output must be a folder, but this path is a file";
    run(
        vec!["demo".into(), "-o".into(), s(&existing).into()],
        &existing,
        folder,
    );
    for which in ["paper", "rigidity", "snowman"] {
        run(
            vec![
                "experiment".into(),
                which.into(),
                "-o".into(),
                s(&existing.join("sub")).into(),
            ],
            &existing.join("sub"),
            "on its path is a file",
        );
    }
    run(
        vec![
            "batch".into(),
            "--manifest".into(),
            s(&dir.join("no-such.csv")).into(),
            "--template".into(),
            s(&t).into(),
            "-o".into(),
            s(&existing).into(),
        ],
        &existing,
        folder,
    );
    assert_eq!(std::fs::read_to_string(&existing).unwrap(), "keep");

    // An experiment that fails after creating its output folder removes it again: no half
    // folder is left to look like a result.
    let fresh = dir.join("fresh/paper");
    let before = tree(dir);
    let o = lapshape(&[
        "experiment",
        "paper",
        "--template",
        s(&gone),
        "-o",
        s(&fresh),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains(s(&gone)), "{}", stderr(&o));
    assert_eq!(tree(dir), before);
}

#[test]
fn a_refused_fit_leaves_nothing_and_the_rerun_succeeds_and_stl_warns_once() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (t, img, _) = fixture(dir);
    let out = dir.join("fit.stl");
    let bad_report = dir.join("nodir/r.json");
    let args = |report: &Path| {
        vec![
            "fit".to_string(),
            "--template".into(),
            s(&t).into(),
            "--image".into(),
            s(&img).into(),
            "-o".into(),
            s(&out).into(),
            "--report".into(),
            s(report).into(),
            "-q".into(),
        ]
    };
    let a = args(&bad_report);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    refused(dir, &a, &bad_report, "does not exist");
    assert!(!out.exists(), "no mesh without its report");
    // The rerun with a good report path is not refused by a mesh left behind.
    let report = dir.join("r.json");
    let a = args(&report);
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    let before = tree(dir);
    let o = lapshape(&a);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(out.is_file() && report.is_file());
    let created: Vec<_> = tree(dir).difference(&before).cloned().collect();
    assert_eq!(
        created,
        [out.clone(), report.clone()],
        "only the two outputs"
    );
    // Writing a fitted mesh as STL warns once that the vertex order is lost.
    assert_eq!(
        err.matches("STL stores no shared vertices, so the vertex order")
            .count(),
        1,
        "{err}"
    );
    assert!(err.contains(".vtk, .ply, .obj or .off"), "{err}");

    // eval against the template: the STL lost the vertex order, and eval says so.
    let o = lapshape(&[
        "eval",
        "--mesh",
        s(&out),
        "--image",
        s(&img),
        "--template",
        s(&t),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("as many faces as the template (1280) but a different connectivity")
            && err.contains("does not keep the template's vertex order")
            && err.contains("STL"),
        "{err}"
    );
    assert!(!err.contains("1280 vs 1280"), "{err}");
    assert_eq!(
        err.matches("STL carries no vertex order").count(),
        1,
        "{err}"
    );
}

#[test]
fn an_empty_label_selection_has_one_message_in_every_command() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path();
    let (t, img, _) = fixture(dir);
    let want = format!(
        "{}: the label selection `7` selects no voxel of this image; list the labels present \
         with `lapshape info {}`",
        img.display(),
        img.display()
    );
    let o7 = |name: &str| s(&dir.join(name)).to_string();
    let m7 = dir.join("m7.csv");
    std::fs::write(&m7, "id,image,label\na,synth/label.nii.gz,7\n").unwrap();
    for args in [
        vec![
            "fit",
            "--template",
            s(&t),
            "--image",
            s(&img),
            "--label",
            "7",
            "-o",
            &o7("f.vtk"),
        ],
        vec!["eval", "--mesh", s(&t), "--image", s(&img), "--label", "7"],
        vec![
            "template",
            "--image",
            s(&img),
            "--label",
            "7",
            "-o",
            &o7("t7.vtk"),
        ],
        vec!["template", "--manifest", s(&m7), "-o", &o7("g7.vtk")],
    ] {
        let o = lapshape(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(&want), "{args:?}: {err}");
    }
    let out = dir.join("batch");
    let o = lapshape(&[
        "batch",
        "--manifest",
        s(&m7),
        "--template",
        s(&t),
        "-o",
        s(&out),
        "-q",
    ]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let e = summary["subjects"][0]["error"].as_str().unwrap();
    assert!(e.contains(&want), "{e}");
}
