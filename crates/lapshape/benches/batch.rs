//! Batch throughput: subjects per minute for a ≈10k-vertex C2 phantom template fitted to six
//! synthetic targets (the phantom under known anisotropic scalings and small rotations,
//! voxelised at 0.5 mm, see `lapshape::batch::synthetic`), with 1 job and with 2 jobs, in one
//! run. Also checks that both runs wrote byte-identical meshes.
//!
//! `cargo bench -p lapshape --bench batch` (options: `-- SUBJECTS VERTICES SPACING_MM`)

use std::time::Instant;

use lapshape::batch::synthetic::write_phantom_cohort;
use lapshape::batch::{self, BatchSpec, Manifest, NoBatchObserver, Status};
use lapshape::fit::FitConfig;
use lapshape::image::label::LabelSelector;

fn main() {
    // cargo bench passes `--bench`; take the numeric arguments only.
    let nums: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let subjects = nums.first().map_or(6, |&v| v as usize);
    let vertices = nums.get(1).map_or(10_000, |&v| v as usize);
    let spacing = nums.get(2).copied().unwrap_or(0.5);
    let dir = tempfile::tempdir().expect("temporary folder");
    let t = Instant::now();
    let cohort = write_phantom_cohort(&dir.path().join("cohort"), subjects, vertices, spacing)
        .expect("synthetic cohort");
    let template = lapshape::io::mesh::read_mesh(&cohort.template).expect("template");
    println!(
        "cohort: {subjects} subjects, template {} vertices, {spacing} mm voxels ({:.1} s to generate)",
        template.n_vertices(),
        t.elapsed().as_secs_f64()
    );
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut meshes: Vec<Vec<Vec<u8>>> = Vec::new();
    for jobs in [1usize, 2] {
        let out = dir.path().join(format!("out-{jobs}"));
        let spec = BatchSpec {
            manifest: Manifest::read(&cohort.manifest).expect("manifest"),
            template: cohort.template.clone(),
            out_dir: out.clone(),
            config: FitConfig::default(),
            landmarks: None,
            default_label: LabelSelector::NonZero,
            jobs,
            dice_threshold: 0.9,
            force: true,
        };
        let t = Instant::now();
        let s = batch::run(&spec, &NoBatchObserver).expect("batch");
        let secs = t.elapsed().as_secs_f64();
        assert_eq!(s.count(Status::Ok), subjects, "every subject fits");
        let fit_secs: f64 = s
            .subjects
            .iter()
            .map(|r| r.qc.as_ref().unwrap().seconds)
            .sum();
        let dice_min = s
            .subjects
            .iter()
            .map(|r| r.qc.as_ref().unwrap().dice)
            .fold(f64::INFINITY, f64::min);
        println!(
            "jobs {jobs} ({cores} cores): {secs:.1} s wall, {:.2} subjects/min, mean fit {:.1} s, min Dice {dice_min:.4}",
            subjects as f64 * 60.0 / secs,
            fit_secs / subjects as f64
        );
        meshes.push(
            s.subjects
                .iter()
                .map(|r| std::fs::read(out.join(&r.id).join(batch::MESH_FILE)).expect("mesh"))
                .collect(),
        );
    }
    assert_eq!(meshes[0], meshes[1], "jobs 1 and 2 write the same bytes");
    println!("jobs 1 and jobs 2 meshes byte-identical");
}
