//! `lapshape batch` end to end: SIGKILL midway and rerun, exit codes, `--summary-only`, and
//! byte-identical meshes from `lapshape fit` and `lapshape batch`.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

use lapshape::batch::synthetic::write_phantom_cohort;

const BIN: &str = env!("CARGO_BIN_EXE_lapshape");

fn files_under(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p);
            }
        }
    }
    out.sort();
    out
}

/// Every mesh reads and every JSON parses.
fn assert_outputs_intact(out: &Path) {
    for f in files_under(out) {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        if name.ends_with(".tmp") {
            continue;
        }
        if name.ends_with(".vtk") {
            lapshape::io::mesh::read_mesh(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        } else if name.ends_with(".json") {
            let t = std::fs::read_to_string(&f).unwrap();
            serde_json::from_str::<serde_json::Value>(&t)
                .unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        }
    }
}

#[test]
fn sigkill_midway_then_rerun_completes() {
    let dir = tempfile::tempdir().unwrap();
    let c = write_phantom_cohort(&dir.path().join("cohort"), 5, 2000, 0.5).unwrap();
    let out = dir.path().join("out");
    let args = |extra: &[&str]| {
        let mut cmd = Command::new(BIN);
        cmd.arg("batch")
            .arg("--manifest")
            .arg(&c.manifest)
            .arg("--template")
            .arg(&c.template)
            .arg("-o")
            .arg(&out)
            .args(extra);
        cmd
    };
    let mut child = args(&["--jobs", "2"])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = BufReader::new(child.stderr.take().unwrap());
    let mut first = None;
    for line in stderr.lines() {
        let line = line.unwrap();
        if line.starts_with("sub-") && line.contains(": ok, Dice") {
            first = Some(line);
            break;
        }
    }
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert!(!status.success());
    let first = first.expect("a subject finished before the kill");
    eprintln!("killed after: {first}");
    assert!(!out.join("summary.csv").exists(), "killed before the end");
    assert_outputs_intact(&out);

    let rerun = args(&["--jobs", "2"]).output().unwrap();
    let err = String::from_utf8_lossy(&rerun.stderr);
    eprintln!("{err}");
    assert_eq!(rerun.status.code(), Some(0), "{err}");
    assert_outputs_intact(&out);
    let leftovers: Vec<_> = files_under(&out)
        .into_iter()
        .filter(|p| p.to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let reused = summary["counts"]["reused"].as_u64().unwrap();
    let ok = summary["counts"]["ok"].as_u64().unwrap();
    assert!(reused >= 1, "the finished subject is kept");
    assert_eq!(ok, 5, "reused subjects count as ok");
    let rows = summary["subjects"].as_array().unwrap();
    assert_eq!(
        rows.iter().filter(|r| r["reused"] == true).count() as u64,
        reused
    );
    assert!(rows.iter().all(|r| r["status"] == "ok"));
    for k in 1..=5 {
        let d = out.join(format!("sub-{k:02}"));
        assert!(d.join("done.json").is_file());
        let m = lapshape::io::mesh::read_mesh(&d.join("fit.vtk")).unwrap();
        assert!(m.n_vertices() > 1000);
    }

    // `lapshape fit` on the same inputs writes the same mesh bytes.
    let single = dir.path().join("single.vtk");
    let fit = Command::new(BIN)
        .args(["fit", "--label", "1", "-q", "--template"])
        .arg(&c.template)
        .arg("--image")
        .arg(&c.images[4])
        .arg("-o")
        .arg(&single)
        .output()
        .unwrap();
    assert!(
        fit.status.success(),
        "{}",
        String::from_utf8_lossy(&fit.stderr)
    );
    assert_eq!(
        std::fs::read(&single).unwrap(),
        std::fs::read(out.join("sub-05").join("fit.vtk")).unwrap()
    );
}

#[test]
fn exit_codes_manifest_errors_and_summary_only() {
    let dir = tempfile::tempdir().unwrap();
    let c = write_phantom_cohort(&dir.path().join("cohort"), 1, 800, 0.7).unwrap();
    let run = |manifest: &Path, out: &Path, extra: &[&str]| {
        Command::new(BIN)
            .arg("batch")
            .arg("--manifest")
            .arg(manifest)
            .arg("--template")
            .arg(&c.template)
            .arg("-o")
            .arg(out)
            .args(extra)
            .output()
            .unwrap()
    };
    // One good subject and one missing image: partial failure, exit 4.
    let m = dir.path().join("cohort").join("with-missing.csv");
    std::fs::write(
        &m,
        "id,image,label\ngood,sub-01.nii.gz,1\ngone,nope.nii.gz,1\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let r = run(&m, &out, &["--jobs", "1"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(4), "{err}");
    assert!(err.contains("gone: FAILED (io)"), "{err}");
    assert!(err.contains("good: ok, Dice"), "{err}");
    let csv = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 3);
    assert!(lines[1].starts_with("good,ok,false,1,"), "{csv}");
    assert!(lines[2].starts_with("gone,failed,false,1,"), "{csv}");
    // --strict refuses to start.
    let r = run(&m, &dir.path().join("strict"), &["--strict"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("line 3: subject \"gone\""));
    assert!(!dir.path().join("strict").exists());

    // --summary-only rebuilds the same rows from the folder (status ok for fitted subjects).
    std::fs::remove_file(out.join("summary.csv")).unwrap();
    let r = Command::new(BIN)
        .args(["batch", "--summary-only", "--manifest"])
        .arg(&m)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(4));
    let again = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(
        again, csv,
        "same rows: the fitted subject ok, the failed one failed"
    );

    // A broken manifest: every problem at once, exit 2, nothing written.
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "id,image\na,x.nii\na,y.nii\n,z.nii\nb/c,w.nii\n").unwrap();
    let r = run(&bad, &dir.path().join("never"), &[]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(2), "{err}");
    for needle in [
        "bad.csv",
        "3 problems",
        "line 3: duplicate id \"a\"",
        "line 4: empty id",
        "line 5: id \"b/c\"",
    ] {
        assert!(err.contains(needle), "{needle:?} in {err}");
    }
    assert!(!dir.path().join("never").exists());
}
