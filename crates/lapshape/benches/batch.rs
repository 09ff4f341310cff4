//! Batch throughput: subjects per minute for a ≈10k-vertex C2 phantom template fitted to six
//! synthetic targets (the phantom under known anisotropic scalings and small rotations,
//! voxelised at 0.5 mm, see `lapshape::batch::synthetic`), with 1 job and with 2 jobs, in one
//! run. Checks that every run wrote byte-identical meshes.
//!
//! On a shared machine other processes take cores too, so the two settings are run in
//! alternation (1, 2, 1, 2, ...) `REPEATS` times and each pair gives one speed-up ratio; the
//! report has every run's wall time, the load average around it and the process CPU time per
//! subject (which contention changes much less than wall time), then the medians.
//!
//! `cargo bench -p lapshape --bench batch` (options: `-- SUBJECTS VERTICES SPACING_MM REPEATS`,
//! defaults 6 10000 0.5 3)
//!
//! The medians are written to `docs/results/bench_batch.md`, which docs/batch.md quotes.

use std::time::Instant;

#[path = "../tests/it/support/results.rs"]
mod results;

use lapshape::batch::synthetic::write_phantom_cohort;
use lapshape::batch::{self, BatchSpec, Manifest, NoBatchObserver, Status};
use lapshape::fit::FitConfig;
use lapshape::image::label::LabelSelector;

/// The 1-minute load average (Linux), or NaN where /proc is absent.
fn load_average() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|t| t.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(f64::NAN)
}

/// CPU seconds (user + system, all threads) of this process so far (Linux, assuming the usual
/// 100 clock ticks per second), or NaN where /proc is absent.
fn cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|t| {
            // Fields after the parenthesised command name; utime and stime are fields 14, 15.
            let rest = &t[t.rfind(')')? + 2..];
            let f: Vec<&str> = rest.split_whitespace().collect();
            let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
            Some(ticks / 100.0)
        })
        .unwrap_or(f64::NAN)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn main() {
    // cargo bench passes `--bench`; take the numeric arguments only.
    let nums: Vec<f64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let subjects = nums.first().map_or(6, |&v| v as usize);
    let vertices = nums.get(1).map_or(10_000, |&v| v as usize);
    let spacing = nums.get(2).copied().unwrap_or(0.5);
    let repeats = nums.get(3).map_or(3, |&v| (v as usize).max(1));
    let dir = tempfile::tempdir().expect("temporary folder");
    let t = Instant::now();
    let cohort = write_phantom_cohort(&dir.path().join("cohort"), subjects, vertices, spacing)
        .expect("synthetic cohort");
    let template = lapshape::io::mesh::read_mesh(&cohort.template).expect("template");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "cohort: {subjects} subjects, template {} vertices, {spacing} mm voxels ({:.1} s to generate); {cores} cores, {repeats} alternating repeats",
        template.n_vertices(),
        t.elapsed().as_secs_f64()
    );
    let mut reference: Option<Vec<Vec<u8>>> = None;
    // walls[jobs - 1], cpus[jobs - 1]: one entry per repeat.
    let mut walls = [Vec::new(), Vec::new()];
    let mut cpus = [Vec::new(), Vec::new()];
    for rep in 0..repeats {
        for jobs in [1usize, 2] {
            let out = dir.path().join(format!("out-{rep}-{jobs}"));
            let spec = BatchSpec {
                manifest: Manifest::read(&cohort.manifest).expect("manifest"),
                template: cohort.template.clone(),
                out_dir: out.clone(),
                config: FitConfig::default(),
                landmarks: None,
                default_label: LabelSelector::NonZero,
                jobs,
                dice_threshold: None,
                force: true,
            };
            let load_before = load_average();
            let cpu0 = cpu_seconds();
            let t = Instant::now();
            let s = batch::run(&spec, &NoBatchObserver).expect("batch");
            let secs = t.elapsed().as_secs_f64();
            let cpu = cpu_seconds() - cpu0;
            assert_eq!(s.count(Status::Ok), subjects, "every subject fits");
            let dice_min = s
                .subjects
                .iter()
                .map(|r| r.qc.as_ref().unwrap().dice)
                .fold(f64::INFINITY, f64::min);
            println!(
                "repeat {rep} jobs {jobs}: {secs:.1} s wall, {:.2} subjects/min, {:.2} CPU s/subject, min Dice {dice_min:.4}, load average {load_before:.2} → {:.2}",
                subjects as f64 * 60.0 / secs,
                cpu / subjects as f64,
                load_average()
            );
            walls[jobs - 1].push(secs);
            cpus[jobs - 1].push(cpu / subjects as f64);
            let meshes: Vec<Vec<u8>> = s
                .subjects
                .iter()
                .map(|r| std::fs::read(out.join(&r.id).join(batch::MESH_FILE)).expect("mesh"))
                .collect();
            match &reference {
                None => reference = Some(meshes),
                Some(r) => assert_eq!(r, &meshes, "every run writes the same bytes"),
            }
            std::fs::remove_dir_all(&out).expect("clean up");
        }
    }
    let ratios: Vec<f64> = walls[0].iter().zip(&walls[1]).map(|(a, b)| a / b).collect();
    let mut rows = Vec::new();
    for jobs in [1usize, 2] {
        let w = median(walls[jobs - 1].clone());
        rows.push(vec![
            jobs.to_string(),
            format!("{w:.1} s"),
            format!("{:.1}", subjects as f64 * 60.0 / w),
            format!("{:.2}", median(cpus[jobs - 1].clone())),
        ]);
        println!(
            "median jobs {jobs}: {w:.1} s wall = {:.2} subjects/min, {:.2} CPU s/subject",
            subjects as f64 * 60.0 / w,
            median(cpus[jobs - 1].clone())
        );
    }
    println!(
        "speed-up of 2 jobs over 1 (per repeat): {} → median {:.2}× (ideal 2× on 2 idle cores)",
        ratios
            .iter()
            .map(|r| format!("{r:.2}"))
            .collect::<Vec<_>>()
            .join(", "),
        median(ratios.clone())
    );
    println!("all runs wrote byte-identical meshes");
    let head = format!(
        "median wall ({subjects} subjects, {} vertices, {spacing} mm)",
        template.n_vertices()
    );
    results::record(
        "bench_batch",
        "cargo bench -p lapshape --bench batch",
        &format!(
            "{}\nSpeed-up of 2 jobs over 1: median {:.2}× over {repeats} alternating repeats on \
             {cores} cores (load average {:.2} at the end); every run wrote byte-identical meshes.",
            results::table(&["jobs", &head, "subjects/min", "CPU s/subject"], &rows).trim_end(),
            median(ratios),
            load_average()
        ),
        results::Mode::Write,
    );
}
