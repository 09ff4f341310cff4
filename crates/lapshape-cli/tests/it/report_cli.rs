//! `lapshape report` and `--html` end to end: a fit's report (from the report JSON, the mesh and
//! `fit --html`), a batch's cohort report with one page and one thumbnail per subject, a stats
//! report with every map of the contrast; a folder without lapshape output fails with exit
//! code 2, names the folder and writes nothing.

use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_lapshape");

fn ok(dir: &Path, args: &[&str]) -> String {
    let out = Command::new(BIN)
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "lapshape {args:?} failed: {err}");
    err
}

/// The page's data block (JSON).
fn data(page: &Path) -> serde_json::Value {
    let html = std::fs::read_to_string(page).unwrap();
    let tag = "<script type=\"application/json\" id=\"lapshape-data\">";
    let a = html.find(tag).unwrap() + tag.len();
    let b = a + html[a..].find("</script>").unwrap();
    serde_json::from_str(&html[a..b]).unwrap()
}

#[test]
fn fit_batch_and_stats_reports_are_written_and_bad_input_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(
        d,
        &[
            "phantom",
            "sphere",
            "-o",
            "template.vtk",
            "--vertices",
            "642",
        ],
    );
    ok(
        d,
        &[
            "synth",
            "--mesh",
            "template.vtk",
            "-o",
            "target",
            "--scale",
            "1.1,1,0.9",
            "--spacing",
            "0.7",
        ],
    );
    ok(
        d,
        &[
            "fit",
            "--template",
            "template.vtk",
            "--image",
            "target/label.nii.gz",
            "-o",
            "fit.vtk",
            "--html",
            "direct",
            "--quiet",
        ],
    );
    let err = ok(d, &["report", "fit_report.json", "-o", "from-json"]);
    assert!(err.contains("fit report: from-json/index.html"), "{err}");
    // The QC table shows the deformation's affine part of the report: the sphere placed by its
    // moments with a per-axis scale leaves little to stretch.
    let rep: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("fit_report.json")).unwrap()).unwrap();
    let aff = &rep["qc"]["affine_after_placement"];
    let stretch: Vec<f64> = (0..3)
        .map(|k| aff["stretch"][k].as_f64().unwrap())
        .collect();
    assert!(stretch.iter().all(|s| (s - 1.0).abs() < 0.1), "{aff}");
    let html = std::fs::read_to_string(d.join("direct/index.html")).unwrap();
    let row = format!(
        "<td>{:.3} / {:.3} / {:.3}, {:.3}, ",
        stretch[0],
        stretch[1],
        stretch[2],
        aff["determinant"].as_f64().unwrap()
    );
    assert!(html.contains("affine part: stretch, volume, rotation") && html.contains(&row));
    ok(d, &["report", "fit.vtk", "-o", "from-mesh", "--quiet"]);
    // The three ways give the same page.
    let a = std::fs::read(d.join("direct/index.html")).unwrap();
    assert_eq!(a, std::fs::read(d.join("from-json/index.html")).unwrap());
    assert_eq!(a, std::fs::read(d.join("from-mesh/index.html")).unwrap());
    let block = data(&d.join("direct/index.html"));
    let keys: Vec<&str> = block["layers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["key"].as_str().unwrap())
        .collect();
    assert_eq!(keys, ["template", "placed", "fitted", "target"]);
    let maps: Vec<&str> = block["maps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["key"].as_str().unwrap())
        .collect();
    assert_eq!(maps, ["displacement", "distance", "constraint", "area"]);
    // --no-target leaves the target (and its distance map) out.
    ok(
        d,
        &[
            "report",
            "fit_report.json",
            "-o",
            "no-target",
            "--no-target",
            "--quiet",
        ],
    );
    assert_eq!(
        data(&d.join("no-target/index.html"))["layers"]
            .as_array()
            .unwrap()
            .len(),
        3
    );

    // Batch and stats of a small study.
    ok(d, &["phantom-study", "-o", "study", "--per-group", "3"]);
    ok(
        d,
        &[
            "batch",
            "--manifest",
            "study/manifest.csv",
            "--template",
            "study/template.vtk",
            "-o",
            "fits",
            "--quiet",
            "--html",
            "cohort",
        ],
    );
    for i in 1..=6 {
        assert!(d.join(format!("cohort/subjects/sub-0{i}.html")).is_file());
        assert!(d.join(format!("cohort/thumbs/sub-0{i}.png")).is_file());
    }
    let index = std::fs::read_to_string(d.join("cohort/index.html")).unwrap();
    assert_eq!(
        index.matches("href=\"subjects/sub-").count(),
        12,
        "id and thumbnail link per subject"
    );
    ok(
        d,
        &[
            "stats",
            "--meshes",
            "fits",
            "-o",
            "stats",
            "--quiet",
            "--no-figures",
        ],
    );
    ok(d, &["report", "stats", "-o", "stats-report", "--quiet"]);
    let block = data(&d.join("stats-report/index.html"));
    assert_eq!(block["defaultMap"], "group/normal/mlog10p_tfce_fwe");
    assert!(block["modes"].as_array().unwrap().len() >= 2);
    let t = block["maps"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["key"] == "group/normal/t")
        .unwrap();
    assert_eq!(t["kind"], "diverging");

    // Not a lapshape output.
    let out = Command::new(BIN)
        .current_dir(d)
        .args(["report", "study", "-o", "bad"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("study") && err.contains("summary.json"),
        "{err}"
    );
    assert!(!d.join("bad").exists());
}
