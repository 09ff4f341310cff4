//! Fit benchmark: the genus-3 C2 phantom (≈8k and ≈20k vertices) fitted to Table 1 case 6
//! (scale [0.5, 0.7, 0.9], rotation x 10°, y 10° about the centroid) voxelised at 0.2 mm.
//!
//! Prints, for each size and each solver strategy (auto = the default, which picks matrix_free
//! or low_rank by the image's size; low_rank, adaptive, per_level, matrix_free, refactor = the
//! naive factorization every iteration), the wall seconds,
//! iterations, numeric factorizations (and per α level), the ratio of each wall time to the
//! naive one, and the peak heap the fit allocates above what was in use when it started (a
//! counting global allocator), plus the mask and template bytes, against the budget
//! 4 × voxels + mesh bytes; then runs criterion on the default fit. Set `FIT_BENCH_QUICK=1` to
//! skip criterion. faer's thread-local dense-kernel buffer (≈ 17 MB) is allocated by the first
//! direct factorization in the process and then stays, so only the first row (8k, low_rank)
//! counts it.
//!
//! `cargo bench -p lapshape --bench fit`
//!
//! The table (with the machine's load before and after) is written to
//! `docs/results/bench_fit.md`, which docs/fit.md quotes.

use std::hint::black_box;
use std::sync::atomic::Ordering;
use std::time::Instant;

#[path = "../tests/it/support/results.rs"]
mod results;

use criterion::{criterion_group, criterion_main, Criterion};
use lapshape::fit::{fit, FitConfig, NoObserver, SolveStrategy};
use lapshape::shapes::phantom::c2;
use lapshape::synth::{synthesize, table1_case};
use lapshape::{Mesh, Volume};

#[path = "support/counting.rs"]
mod counting;
use counting::{LIVE, PEAK};

#[global_allocator]
static GLOBAL: counting::Counting = counting::Counting;

/// Case 6 of Table 1 (`synth::table1_case`) of `template`, voxelised at 0.2 mm.
fn case6(template: &Mesh) -> Volume<u8> {
    synthesize(template, &table1_case(6, 0.2))
        .expect("case 6")
        .mask
}

struct Run {
    wall: f64,
    iterations: usize,
    factorizations: usize,
    levels: usize,
    converged: bool,
    /// Peak heap during the fit above the heap in use when it started, bytes.
    peak: usize,
}

fn run(template: &Mesh, mask: &Volume<u8>, solver: SolveStrategy, affine: bool) -> Run {
    let cfg = FitConfig {
        solver,
        affine_refinement: if affine {
            FitConfig::default().affine_refinement
        } else {
            0
        },
        ..FitConfig::default()
    };
    let before = LIVE.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let t = Instant::now();
    let r = fit(template, mask, &cfg, None, &mut NoObserver).expect("fit");
    let wall = t.elapsed().as_secs_f64();
    let peak = PEAK.load(Ordering::Relaxed) - before;
    let mut levels = 0;
    let mut last = f64::NAN;
    for rec in &r.report.trace {
        if rec.alpha != last {
            levels += 1;
            last = rec.alpha;
        }
    }
    Run {
        wall,
        iterations: r.report.iterations,
        factorizations: r.report.solver.numeric_factorizations,
        levels,
        converged: r.report.converged,
        peak,
    }
}

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

fn bench(c: &mut Criterion) {
    let mut cases = Vec::new();
    let mut rows = Vec::new();
    let mut notes = Vec::new();
    for n in [8000usize, 20000] {
        let template = c2(n);
        let mask = case6(&template);
        let [nx, ny, nz] = mask.dims();
        let voxels = nx * ny * nz;
        let mesh_bytes = template.n_vertices() * 24 + template.n_faces() * 12;
        let budget = 4 * voxels + mesh_bytes;
        // Inputs live before the fit: the mask (1 byte per voxel) and the template.
        let inputs = LIVE.load(Ordering::Relaxed);
        println!(
            "c2 {} vertices, case 6 at 0.2 mm ({nx}×{ny}×{nz} = {voxels} voxels), load {}: \
             budget 4×voxels + mesh = {:.1} MB (heap before the fit {:.1} MB)",
            template.n_vertices(),
            load(),
            budget as f64 / 1e6,
            inputs as f64 / 1e6
        );
        // The last two: the paper's placement (no affine refinement), so the deformation has to
        // remove the tangential error of the moment placement: many more iterations.
        let variants = [
            ("low_rank", SolveStrategy::LowRank, true),
            ("auto (default)", SolveStrategy::Auto, true),
            ("adaptive", SolveStrategy::Adaptive, true),
            ("per_level", SolveStrategy::PerLevel, true),
            ("matrix_free", SolveStrategy::MatrixFree, true),
            ("low_rank, no affine", SolveStrategy::LowRank, false),
            ("matrix_free, no aff.", SolveStrategy::MatrixFree, false),
            ("refactor, no affine", SolveStrategy::Refactor, false),
            ("refactor (naive)", SolveStrategy::Refactor, true),
        ];
        let load_before = load();
        let runs: Vec<(&str, Run)> = variants
            .iter()
            .map(|&(name, s, affine)| (name, run(&template, &mask, s, affine)))
            .collect();
        let naive = runs.last().expect("refactor run").1.wall;
        for (name, r) in &runs {
            let own = r.peak + voxels + mesh_bytes;
            rows.push(vec![
                template.n_vertices().to_string(),
                name.to_string(),
                format!("{:.3} s", r.wall),
                format!("{:.2}", r.wall / naive),
                r.iterations.to_string(),
                format!(
                    "{} ({:.1} per α level)",
                    r.factorizations,
                    r.factorizations as f64 / r.levels.max(1) as f64
                ),
                r.converged.to_string(),
                format!(
                    "{:.1} MB ({:.2}×)",
                    own as f64 / 1e6,
                    own as f64 / budget as f64
                ),
            ]);
            println!(
                "  {name:20} {:7.3} s  {:3} iterations  {:3} factorizations ({:.1} per α level, \
                 {} levels)  converged {}  wall/naive {:.2}  peak heap above the fit's start \
                 {:.1} MB; with the mask and template {:.1} MB = {:.2} × budget",
                r.wall,
                r.iterations,
                r.factorizations,
                r.factorizations as f64 / r.levels.max(1) as f64,
                r.levels,
                r.converged,
                r.wall / naive,
                r.peak as f64 / 1e6,
                own as f64 / 1e6,
                own as f64 / budget as f64
            );
        }
        println!("  load after: {}", load());
        notes.push(format!(
            "{} vertices: {nx}×{ny}×{nz} voxels, budget {:.1} MB, load average {load_before} \
             before the runs, {} after.",
            template.n_vertices(),
            budget as f64 / 1e6,
            load()
        ));
        cases.push((n, template, mask));
    }
    results::record(
        "bench_fit",
        "cargo bench -p lapshape --bench fit",
        &format!(
            "{}\n{}",
            results::table(
                &[
                    "vertices",
                    "solver",
                    "wall",
                    "wall / naive",
                    "iterations",
                    "factorizations",
                    "converged",
                    "peak heap with mask and template (× budget)",
                ],
                &rows,
            )
            .trim_end(),
            notes.join(" ")
        ),
        results::Mode::Write,
    );
    if std::env::var_os("FIT_BENCH_QUICK").is_some() {
        return;
    }
    let mut g = c.benchmark_group("fit_c2_case6");
    g.sample_size(10);
    for (n, template, mask) in &cases {
        g.bench_function(format!("{n}"), |b| {
            b.iter(|| {
                black_box(
                    fit(template, mask, &FitConfig::default(), None, &mut NoObserver).expect("fit"),
                )
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
