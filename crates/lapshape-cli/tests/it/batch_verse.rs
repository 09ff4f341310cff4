//! Acceptance test of `lapshape batch` on real data, through the binary: the nine VerSe
//! vertebrae of verse004 (labels 16–24 of one segmentation, one manifest row per label) plus a
//! missing image and a corrupt .nii.gz, fitted with a ≈3000-vertex template made from label 20.
//!
//! - exit code 4 (partial failure); nine fits succeed, two subjects fail with their errors
//!   recorded (stderr, summary and error.json), each naming its file;
//! - every written mesh reads back with the template's vertex count and faces, every JSON
//!   parses, summary.csv has one row per manifest row in manifest order;
//! - a second run with nothing changed skips every fitted subject, takes < 10 % of the first and
//!   exits 4 again (the failures are retried and fail again);
//! - changing one subject's label reruns that subject only.

use crate::lib_support as fit_support;

use std::path::Path;
use std::process::{Command, Output};
use std::time::Instant;

use lapshape::batch::{self, BatchSummary, ErrorRecord, Status};
use lapshape::fit::FitReport;
use lapshape::io::image::read_image;
use lapshape::io::mesh::{read_mesh, write_mesh};

use fit_support::{verse_template, VERSE_SEG as SEG};

const BIN: &str = env!("CARGO_BIN_EXE_lapshape");

fn run_batch(manifest: &Path, template: &Path, out: &Path) -> (Output, f64) {
    let t = Instant::now();
    let o = Command::new(BIN)
        .arg("batch")
        .arg("--manifest")
        .arg(manifest)
        .arg("--template")
        .arg(template)
        .arg("-o")
        .arg(out)
        .args(["--jobs", "2"])
        .output()
        .expect("the lapshape binary runs");
    (o, t.elapsed().as_secs_f64())
}

fn summary(out: &Path) -> BatchSummary {
    serde_json::from_str(&std::fs::read_to_string(out.join(batch::SUMMARY_JSON)).unwrap()).unwrap()
}

#[test]
fn nine_vertebrae_two_broken_entries_resume_and_rerun() {
    let dir = tempfile::tempdir().unwrap();
    let image = read_image(Path::new(SEG)).unwrap().volume;
    let template = verse_template(&image);
    let template_path = dir.path().join("template.vtk");
    write_mesh(&template_path, &template, &Default::default()).unwrap();
    // A corrupt image: the first half of the real file (a truncated gzip stream).
    let bytes = std::fs::read(SEG).unwrap();
    std::fs::write(dir.path().join("corrupt.nii.gz"), &bytes[..bytes.len() / 2]).unwrap();
    let mut text = String::from("id,image,label,group,level\n");
    for l in 16..=24 {
        text.push_str(&format!("v{l},\"{SEG}\",{l},verse004,{}\n", l - 7));
    }
    text.push_str("missing,no-such-file.nii.gz,16,broken,0\n");
    text.push_str("corrupt,corrupt.nii.gz,16,broken,0\n");
    let manifest = dir.path().join("manifest.csv");
    std::fs::write(&manifest, &text).unwrap();
    let out = dir.path().join("out");

    let (o, first) = run_batch(&manifest, &template_path, &out);
    let err = String::from_utf8_lossy(&o.stderr);
    eprintln!(
        "first run: {first:.1} s, template {} vertices\n{err}",
        template.n_vertices()
    );
    assert_eq!(o.status.code(), Some(4), "partial failure: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.lines()
            .any(|l| l.starts_with("missing: FAILED (io)") && l.contains("no-such-file.nii.gz")),
        "{err}"
    );
    assert!(
        err.lines()
            .any(|l| l.starts_with("corrupt: FAILED (") && l.contains("corrupt.nii.gz")),
        "{err}"
    );
    let s1 = summary(&out);
    let ids: Vec<&str> = s1.subjects.iter().map(|s| s.id.as_str()).collect();
    assert_eq!(
        ids,
        ["v16", "v17", "v18", "v19", "v20", "v21", "v22", "v23", "v24", "missing", "corrupt"]
    );
    assert_eq!(s1.count(Status::Ok), 9);
    assert_eq!(s1.count(Status::Failed), 2);
    for s in &s1.subjects[..9] {
        let q = s.qc.as_ref().unwrap();
        eprintln!(
            "{}: Dice {:.4} mean {:.3} p95 {:.3} it {} {:.1} s",
            s.id, q.dice, q.mean_surface_distance, q.p95_surface_distance, q.iterations, q.seconds
        );
        assert!(err.contains(&format!("{}: ok, Dice", s.id)), "{err}");
        // Dice is reported, not required (v18 reached 0.67 in the run of 2026-12-13); the
        // flag must agree with the threshold.
        assert!(q.dice > 0.0 && q.dice <= 1.0, "{}: Dice {}", s.id, q.dice);
        assert_eq!(s.flags.low_dice, q.dice < 0.9);
        assert_eq!(s.flags.not_converged, !q.converged);
        let d = out.join(&s.id);
        let m = read_mesh(&d.join(batch::MESH_FILE)).unwrap();
        assert_eq!(m.n_vertices(), template.n_vertices());
        assert_eq!(m.faces(), template.faces());
        let r: FitReport =
            serde_json::from_str(&std::fs::read_to_string(d.join(batch::REPORT_FILE)).unwrap())
                .unwrap();
        assert_eq!(r.qc.dice, q.dice);
        assert!(d.join(batch::DONE_FILE).is_file());
        assert!(!d.join(batch::ERROR_FILE).exists());
    }
    let missing = &s1.subjects[9];
    assert_eq!(missing.error_kind.as_deref(), Some("io"));
    let msg = missing.error.as_deref().unwrap();
    assert!(
        msg.contains("no-such-file.nii.gz") && msg.contains("no such file"),
        "{msg}"
    );
    let corrupt = &s1.subjects[10];
    assert_eq!(corrupt.status, Status::Failed);
    assert_eq!(corrupt.error_kind.as_deref(), Some("format"));
    assert!(corrupt.error.as_deref().unwrap().contains("corrupt.nii.gz"));
    for id in ["missing", "corrupt"] {
        let d = out.join(id);
        let rec: ErrorRecord =
            serde_json::from_str(&std::fs::read_to_string(d.join(batch::ERROR_FILE)).unwrap())
                .unwrap();
        let row = s1.subjects.iter().find(|s| s.id == id).unwrap();
        assert_eq!(Some(rec.message.as_str()), row.error.as_deref());
        for name in [batch::DONE_FILE, batch::MESH_FILE, batch::REPORT_FILE] {
            assert!(!d.join(name).exists(), "{id}: no {name}");
        }
    }

    // summary.csv: header + 11 rows in manifest order, covariate last.
    let csv = std::fs::read_to_string(out.join(batch::SUMMARY_CSV)).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 12, "{csv}");
    assert!(lines[0].starts_with("id,status,reused,") && lines[0].ends_with(",level"));
    assert!(lines[1].starts_with("v16,ok,false,") && lines[1].ends_with(",9"));
    assert!(lines[10].starts_with("missing,failed,"));
    assert!(lines[11].starts_with("corrupt,failed,"));

    // Nothing changed: every fitted subject's outputs are reused (status ok, reused true),
    // much faster; the failures fail again.
    let meshes: Vec<Vec<u8>> = (16..=24)
        .map(|l| std::fs::read(out.join(format!("v{l}")).join(batch::MESH_FILE)).unwrap())
        .collect();
    let (o, second) = run_batch(&manifest, &template_path, &out);
    eprintln!(
        "second run: {second:.2} s = {:.1} % of the first",
        100.0 * second / first
    );
    assert_eq!(o.status.code(), Some(4));
    assert!(second < 0.1 * first, "{second} s vs {first} s");
    let s2 = summary(&out);
    assert_eq!(s2.count(Status::Ok), 9);
    assert_eq!(s2.reused(), 9);
    assert_eq!(s2.count(Status::Failed), 2);
    for (a, b) in s1.subjects[..9].iter().zip(&s2.subjects[..9]) {
        assert!(b.reused && !a.reused);
        assert_eq!(a.qc, b.qc, "reused subjects keep their QC");
    }
    assert!(s2.subjects[9..].iter().all(|s| !s.reused));
    for (l, m) in (16..=24).zip(&meshes) {
        assert_eq!(
            &std::fs::read(out.join(format!("v{l}")).join(batch::MESH_FILE)).unwrap(),
            m
        );
    }

    // One changed input (v24 now fitted to label 23) reruns that subject only.
    let text = text.replace(&format!("v24,\"{SEG}\",24,"), &format!("v24,\"{SEG}\",23,"));
    std::fs::write(&manifest, &text).unwrap();
    let (o, _) = run_batch(&manifest, &template_path, &out);
    assert_eq!(o.status.code(), Some(4));
    let s3 = summary(&out);
    assert_eq!(s3.reused(), 8);
    assert_eq!(s3.subjects[8].status, Status::Ok);
    assert!(!s3.subjects[8].reused);
    assert_eq!(s3.subjects[8].label, "23");
    assert_eq!(
        std::fs::read(out.join("v23").join(batch::MESH_FILE)).unwrap(),
        std::fs::read(out.join("v24").join(batch::MESH_FILE)).unwrap(),
        "the same template, image, label and config give the same bytes"
    );
}
