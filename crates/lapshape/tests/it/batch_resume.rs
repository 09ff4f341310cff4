//! The batch runner on a small synthetic cohort (C2 phantom template, three transformed and
//! voxelised targets): byte-identical outputs for 1 and 2 jobs, resuming after an interrupted
//! subject (missing done.json, truncated mesh, stale temporary file), outputs altered after the
//! fact, reruns on a changed configuration or template, `force`, landmarks and the summary of
//! an output folder.

use std::path::Path;

use lapshape::batch::synthetic::write_phantom_cohort;
use lapshape::batch::{self, BatchSpec, DoneRecord, Manifest, NoBatchObserver, Status};
use lapshape::fit::FitConfig;
use lapshape::image::label::LabelSelector;
use lapshape::io::mesh::{read_mesh, write_mesh};

fn spec(manifest: &Path, template: &Path, out: &Path, jobs: usize) -> BatchSpec {
    BatchSpec {
        manifest: Manifest::read(manifest).unwrap(),
        template: template.to_path_buf(),
        out_dir: out.to_path_buf(),
        config: FitConfig::default(),
        landmarks: None,
        default_label: LabelSelector::NonZero,
        jobs,
        dice_threshold: None,
        force: false,
    }
}

fn mesh_bytes(out: &Path, id: &str) -> Vec<u8> {
    std::fs::read(out.join(id).join(batch::MESH_FILE)).unwrap()
}

fn statuses(s: &batch::BatchSummary) -> Vec<Status> {
    s.subjects.iter().map(|r| r.status).collect()
}

/// Which subjects' outputs were reused from an earlier run.
fn reused(s: &batch::BatchSummary) -> Vec<bool> {
    s.subjects.iter().map(|r| r.reused).collect()
}

#[test]
fn jobs_independent_resumable_and_input_sensitive() {
    let dir = tempfile::tempdir().unwrap();
    let cohort = write_phantom_cohort(&dir.path().join("cohort"), 3, 1500, 0.6).unwrap();
    let ids = ["sub-01", "sub-02", "sub-03"];
    let out1 = dir.path().join("out1");
    let out2 = dir.path().join("out2");
    let s1 = batch::run(
        &spec(&cohort.manifest, &cohort.template, &out1, 1),
        &NoBatchObserver,
    )
    .unwrap();
    let s2 = batch::run(
        &spec(&cohort.manifest, &cohort.template, &out2, 2),
        &NoBatchObserver,
    )
    .unwrap();
    assert_eq!(statuses(&s1), [Status::Ok; 3]);
    assert_eq!(statuses(&s2), [Status::Ok; 3]);
    assert_eq!(reused(&s1), [false; 3]);
    for (a, b) in s1.subjects.iter().zip(&s2.subjects) {
        let (qa, qb) = (a.qc.as_ref().unwrap(), b.qc.as_ref().unwrap());
        // A sanity bound: the coarse synthetic cohort's worst subject measures Dice 0.866.
        assert!(qa.dice > 0.85, "{}: Dice {}", a.id, qa.dice);
        assert_eq!(
            (qa.dice, qa.iterations, qa.p95_surface_distance),
            (qb.dice, qb.iterations, qb.p95_surface_distance)
        );
        assert_eq!(a.covariates["scale_x"], b.covariates["scale_x"]);
    }
    for id in ids {
        assert_eq!(
            mesh_bytes(&out1, id),
            mesh_bytes(&out2, id),
            "{id}: jobs 1 vs 2"
        );
    }
    assert_eq!(s1.subjects[1].group, "b");

    // An interrupted rerun of sub-02: no done.json, a truncated mesh, a stale temporary.
    let d2 = out1.join("sub-02");
    std::fs::remove_file(d2.join(batch::DONE_FILE)).unwrap();
    let m = mesh_bytes(&out1, "sub-02");
    std::fs::write(d2.join(batch::MESH_FILE), &m[..m.len() / 3]).unwrap();
    std::fs::write(d2.join(".fit.vtk.99999.tmp"), b"half").unwrap();
    // sub-03's report was altered after the fact (done.json still present).
    let d3 = out1.join("sub-03");
    std::fs::write(d3.join(batch::REPORT_FILE), b"{}").unwrap();
    let s = batch::run(
        &spec(&cohort.manifest, &cohort.template, &out1, 2),
        &NoBatchObserver,
    )
    .unwrap();
    // The kept subject is ok (a filter on status finds it) and marked reused.
    assert_eq!(statuses(&s), [Status::Ok; 3]);
    assert_eq!(reused(&s), [true, false, false]);
    assert_eq!(
        (s.counts["ok"], s.counts["reused"], s.counts["failed"]),
        (3, 1, 0)
    );
    assert!(!d2.join(".fit.vtk.99999.tmp").exists());
    for id in ids {
        assert_eq!(
            mesh_bytes(&out1, id),
            mesh_bytes(&out2, id),
            "{id} after resume"
        );
    }
    assert_eq!(
        s.subjects[0].qc, s1.subjects[0].qc,
        "a reused subject keeps its QC"
    );

    // A changed configuration reruns everything; so does force.
    let mut sp = spec(&cohort.manifest, &cohort.template, &out1, 2);
    sp.config.beta = 0.9;
    let s = batch::run(&sp, &NoBatchObserver).unwrap();
    assert_eq!(statuses(&s), [Status::Ok; 3]);
    assert_ne!(mesh_bytes(&out1, "sub-01"), mesh_bytes(&out2, "sub-01"));
    assert_eq!(reused(&s), [false; 3]);
    let s = batch::run(&sp, &NoBatchObserver).unwrap();
    assert_eq!(statuses(&s), [Status::Ok; 3]);
    assert_eq!(reused(&s), [true; 3]);
    sp.force = true;
    let s = batch::run(&sp, &NoBatchObserver).unwrap();
    assert_eq!(statuses(&s), [Status::Ok; 3]);
    assert_eq!(reused(&s), [false; 3]);

    // A changed template reruns everything.
    let t = read_mesh(&cohort.template).unwrap();
    let moved = lapshape::Mesh::new(
        t.positions()
            .iter()
            .map(|p| *p + lapshape::glam::DVec3::new(0.25, 0.0, 0.0))
            .collect(),
        t.faces().to_vec(),
    )
    .unwrap();
    write_mesh(&cohort.template, &moved, &Default::default()).unwrap();
    let s = batch::run(
        &spec(&cohort.manifest, &cohort.template, &out2, 2),
        &NoBatchObserver,
    )
    .unwrap();
    assert_eq!(statuses(&s), [Status::Ok; 3]);

    // The summary of a folder matches the run's QC (status ok).
    let m = Manifest::read(&cohort.manifest).unwrap();
    let sd = batch::summarize_dir(&m, &cohort.template, &out2, &LabelSelector::NonZero, None);
    for (a, b) in sd.subjects.iter().zip(&s.subjects) {
        assert_eq!(a.status, Status::Ok);
        assert_eq!(a.qc, b.qc);
    }
    // ... and reports subjects without outputs as failed.
    std::fs::remove_dir_all(out2.join("sub-03")).unwrap();
    let sd = batch::summarize_dir(&m, &cohort.template, &out2, &LabelSelector::NonZero, None);
    assert_eq!(sd.subjects[2].status, Status::Failed);
    assert_eq!(sd.subjects[2].error_kind.as_deref(), Some("missing"));
}

/// The fitted landmarks of `id`: (name, index, position) rows of landmarks.csv, each checked
/// to be bitwise the position of its vertex in fit.vtk.
fn landmarks_match_mesh(out: &Path, id: &str) -> Vec<(String, usize)> {
    let d = out.join(id);
    let mesh = read_mesh(&d.join(batch::MESH_FILE)).unwrap();
    let text = std::fs::read_to_string(d.join(batch::LANDMARKS_FILE)).unwrap();
    let mut rows = Vec::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let k: usize = f[1].parse().unwrap();
        let p: Vec<f64> = f[2..5].iter().map(|v| v.parse().unwrap()).collect();
        assert_eq!(
            p,
            mesh.positions()[k].to_array(),
            "{id}: landmark {} vs vertex {k} of fit.vtk",
            f[0]
        );
        rows.push((f[0].to_string(), k));
    }
    rows
}

#[test]
fn landmarks_are_written_and_hashed_and_bad_shared_inputs_abort() {
    let dir = tempfile::tempdir().unwrap();
    let cohort = write_phantom_cohort(&dir.path().join("c"), 1, 800, 0.7).unwrap();
    let lm = dir.path().join("lm.csv");
    std::fs::write(&lm, "name,index\ntip,5\nbase,100\n").unwrap();
    let out = dir.path().join("out");
    let mut sp = spec(&cohort.manifest, &cohort.template, &out, 1);
    sp.landmarks = Some(lm.clone());
    let s = batch::run(&sp, &NoBatchObserver).unwrap();
    assert_eq!(statuses(&s), [Status::Ok]);
    let d = out.join("sub-01");
    // The landmarks are the fitted mesh's vertices, bitwise, and the fit moved them.
    assert_eq!(
        landmarks_match_mesh(&out, "sub-01"),
        [("tip".to_string(), 5), ("base".to_string(), 100)]
    );
    let template = read_mesh(&cohort.template).unwrap();
    let fitted = read_mesh(&d.join(batch::MESH_FILE)).unwrap();
    assert_ne!(fitted.positions()[5], template.positions()[5]);
    let done = DoneRecord::read(&d.join(batch::DONE_FILE)).unwrap();
    assert!(done.outputs.contains_key(batch::LANDMARKS_FILE));
    // Changed landmarks rerun the subject; the file follows the new landmarks.
    std::fs::write(&lm, "name,index\ntip,6\n").unwrap();
    assert_eq!(
        statuses(&batch::run(&sp, &NoBatchObserver).unwrap()),
        [Status::Ok]
    );
    assert_eq!(
        landmarks_match_mesh(&out, "sub-01"),
        [("tip".to_string(), 6)]
    );
    assert_eq!(reused(&batch::run(&sp, &NoBatchObserver).unwrap()), [true]);
    // Without landmarks the subject reruns and the earlier landmarks.csv is gone (a stale
    // file would disagree with the next mesh as soon as anything else changes).
    sp.landmarks = None;
    sp.config.beta = 0.9;
    assert_eq!(
        statuses(&batch::run(&sp, &NoBatchObserver).unwrap()),
        [Status::Ok]
    );
    assert!(!d.join(batch::LANDMARKS_FILE).exists());
    let done = DoneRecord::read(&d.join(batch::DONE_FILE)).unwrap();
    assert!(!done.outputs.contains_key(batch::LANDMARKS_FILE));

    // A refit that fails leaves no earlier result behind: the folder (and a summary made
    // from it) says failed, not the old fit.
    let image = &cohort.images[0];
    let good = std::fs::read(image).unwrap();
    std::fs::write(image, &good[..good.len() / 2]).unwrap();
    let s = batch::run(&sp, &NoBatchObserver).unwrap();
    assert_eq!(statuses(&s), [Status::Failed]);
    for name in [batch::MESH_FILE, batch::REPORT_FILE, batch::DONE_FILE] {
        assert!(!d.join(name).exists(), "stale {name}");
    }
    assert!(d.join(batch::ERROR_FILE).is_file());
    let m = Manifest::read(&cohort.manifest).unwrap();
    let sd = batch::summarize_dir(&m, &cohort.template, &out, &LabelSelector::NonZero, None);
    assert_eq!(sd.subjects[0].status, Status::Failed);
    assert_eq!(sd.subjects[0].error, s.subjects[0].error);
    std::fs::write(image, &good).unwrap();

    // Shared inputs abort the batch: a template that is not closed, zero jobs.
    let t = read_mesh(&cohort.template).unwrap();
    let open = lapshape::Mesh::new(t.positions().to_vec(), t.faces()[1..].to_vec()).unwrap();
    let bad = dir.path().join("open.vtk");
    write_mesh(&bad, &open, &Default::default()).unwrap();
    let e = batch::run(&spec(&cohort.manifest, &bad, &out, 1), &NoBatchObserver).unwrap_err();
    assert_eq!(e.kind(), lapshape::ErrorKind::InvalidMesh);
    assert_eq!(e.path(), Some(bad.as_path()));
    let e = batch::run(
        &spec(&cohort.manifest, &cohort.template, &out, 0),
        &NoBatchObserver,
    )
    .unwrap_err();
    assert_eq!(e.kind(), lapshape::ErrorKind::InvalidInput);
    // An output that is an input is refused: the template stored as OUT/sub-01/fit.vtk.
    let clash_out = dir.path().join("clash");
    std::fs::create_dir_all(clash_out.join("sub-01")).unwrap();
    let clash_t = clash_out.join("sub-01").join(batch::MESH_FILE);
    std::fs::copy(&cohort.template, &clash_t).unwrap();
    let e = batch::run(
        &spec(&cohort.manifest, &clash_t, &clash_out, 1),
        &NoBatchObserver,
    )
    .unwrap_err();
    assert_eq!(e.kind(), lapshape::ErrorKind::OutputExists);
    assert_eq!(
        std::fs::read(&clash_t).unwrap(),
        std::fs::read(&cohort.template).unwrap()
    );
}
