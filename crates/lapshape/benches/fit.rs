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
//! Then a real case: a 7000-vertex template of one VerSe vertebra (verse004, label 20, built as
//! `lapshape template --label 20 --vertices 7000` builds it) fitted to the other eight labels of
//! the scan with the default configuration. With `FIT_BENCH_BASELINE` set to a `lapshape` binary
//! built from another commit (e.g. main's), every label is also fitted by that binary (`lapshape
//! fit`, same template file and image), alternating with this build's fits in one run so that the
//! machine's load affects both alike; the table gives both fits' seconds (the report's
//! `wall_seconds`: the fit alone, no file reading), their ratio, iterations, Dice, self-intersecting
//! pairs and the per-stage seconds summed over the trace (search, guard, solve, fold check with
//! its re-solves). `FIT_BENCH_REPS` (default 2) repeats each fit and keeps the fastest.
//!
//! `cargo bench -p lapshape --bench fit`
//!
//! The tables (with the machine's load before and after) are written to
//! `docs/results/bench_fit.md`, which docs/fit.md quotes.

use std::hint::black_box;
use std::sync::atomic::Ordering;
use std::time::Instant;

#[path = "../tests/it/support/results.rs"]
mod results;

use criterion::{criterion_group, criterion_main, Criterion};
use lapshape::fit::{fit, FitConfig, FitReport, NoObserver, SolveStrategy};
use lapshape::image::label::{select, LabelSelector};
use lapshape::io::image::read_image;
use lapshape::io::mesh::{read_mesh, write_mesh, PointData};
use lapshape::shapes::phantom::c2;
use lapshape::synth::{synthesize, table1_case};
use lapshape::template::{build_template, TemplateOptions};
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

/// The shipped VerSe segmentation (verse004, labels 16–24).
const VERSE_SEG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../data/verse004-thoracolumbar/sub-verse004_seg-vert_msk.nii.gz"
);

/// One VerSe fit as the table reports it.
struct VerseFit {
    wall: f64,
    iterations: usize,
    dice: f64,
    pairs: usize,
    /// Search, guard, solve and fold-check seconds summed over the trace.
    stages: [f64; 4],
}

impl VerseFit {
    fn of_report(r: &FitReport) -> VerseFit {
        let sum = |f: fn(&lapshape::fit::IterationRecord) -> f64| r.trace.iter().map(f).sum();
        VerseFit {
            wall: r.wall_seconds,
            iterations: r.iterations,
            dice: r.qc.dice,
            pairs: r.qc.self_intersecting_pairs,
            stages: [
                sum(|t| t.search_seconds),
                sum(|t| t.guard_seconds),
                sum(|t| t.solve_seconds),
                sum(|t| t.fold_seconds),
            ],
        }
    }

    /// The same from a report JSON written by `lapshape fit`.
    fn of_json(v: &serde_json::Value) -> VerseFit {
        let f = |x: &serde_json::Value| x.as_f64().expect("a number");
        let sum = |key: &str| -> f64 {
            v["trace"]
                .as_array()
                .expect("a trace")
                .iter()
                .map(|t| f(&t[key]))
                .sum()
        };
        VerseFit {
            wall: f(&v["wall_seconds"]),
            iterations: v["iterations"].as_u64().expect("iterations") as usize,
            dice: f(&v["qc"]["dice"]),
            pairs: v["qc"]["self_intersecting_pairs"].as_u64().expect("pairs") as usize,
            stages: [
                sum("search_seconds"),
                sum("guard_seconds"),
                sum("solve_seconds"),
                sum("fold_seconds"),
            ],
        }
    }

    fn stages(&self) -> String {
        let [a, b, c, d] = self.stages;
        format!("{a:.2} / {b:.2} / {c:.2} / {d:.2}")
    }
}

/// The VerSe case (see the module docs): the table and its note.
fn verse() -> (String, String) {
    let labels = [16u32, 17, 18, 19, 21, 22, 23, 24];
    let reps: usize = std::env::var("FIT_BENCH_REPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2)
        .max(1);
    let baseline = std::env::var_os("FIT_BENCH_BASELINE").map(std::path::PathBuf::from);
    let image = read_image(std::path::Path::new(VERSE_SEG))
        .expect("the VerSe image")
        .volume;
    let opts = TemplateOptions {
        target_vertices: 7000,
        ..TemplateOptions::default()
    };
    let built = build_template(&image, &LabelSelector::Label(20.0), &opts)
        .expect("the VerSe template")
        .mesh;
    // Both builds fit the template as read back from one file.
    let dir = std::env::temp_dir().join(format!("lapshape-bench-fit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a work folder");
    let template_path = dir.join("template.vtk");
    write_mesh(&template_path, &built, &PointData::default()).expect("the template file");
    let template = read_mesh(&template_path).expect("the template, read back");
    println!(
        "VerSe: template of label 20, {} vertices; {reps} repetitions; baseline {:?}; load {}",
        template.n_vertices(),
        baseline,
        load()
    );
    let load_before = load();
    let cfg = FitConfig::default();
    // Each label's mask once (the fit's own time excludes it, but the repetitions need not
    // rebuild it).
    let masks: Vec<Volume<u8>> = labels
        .iter()
        .map(|&l| select(&image, &LabelSelector::Label(f64::from(l))))
        .collect();
    let mut best: Vec<[Option<VerseFit>; 2]> = labels.iter().map(|_| [None, None]).collect();
    let mut solver = String::new();
    let keep = |slot: &mut Option<VerseFit>, run: VerseFit| {
        if slot.as_ref().is_none_or(|b| run.wall < b.wall) {
            *slot = Some(run);
        }
    };
    for rep in 0..reps {
        for (k, &label) in labels.iter().enumerate() {
            // Alternate which build goes first.
            for side in [rep % 2, 1 - rep % 2] {
                if side == 0 {
                    let Some(bin) = &baseline else { continue };
                    let out = dir.join(format!("baseline{label}.vtk"));
                    let status = std::process::Command::new(bin)
                        .args(["fit", "--template"])
                        .arg(&template_path)
                        .arg("--image")
                        .arg(VERSE_SEG)
                        .args(["--label", &label.to_string(), "-q", "--force", "-o"])
                        .arg(&out)
                        .status()
                        .expect("the baseline binary runs");
                    assert!(status.success(), "baseline fit of label {label} failed");
                    let text =
                        std::fs::read_to_string(dir.join(format!("baseline{label}_report.json")))
                            .expect("the baseline report");
                    let v: serde_json::Value = serde_json::from_str(&text).expect("report JSON");
                    keep(&mut best[k][0], VerseFit::of_json(&v));
                } else {
                    let r = fit(&template, &masks[k], &cfg, None, &mut NoObserver).expect("fit");
                    solver = format!("{:?}", r.report.config.solver);
                    keep(&mut best[k][1], VerseFit::of_report(&r.report));
                }
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    let mut rows = Vec::new();
    let (mut total_before, mut total_after) = (0.0, 0.0);
    for (label, [before, after]) in labels.iter().zip(&best) {
        let after = after.as_ref().expect("this build's fit");
        total_after += after.wall;
        let pair = |b: Option<String>, a: String| match b {
            Some(b) => format!("{b} → {a}"),
            None => a,
        };
        if let Some(b) = before {
            total_before += b.wall;
        }
        let row = vec![
            label.to_string(),
            pair(
                before.as_ref().map(|b| format!("{:.2}", b.wall)),
                format!("{:.2}", after.wall),
            ),
            before
                .as_ref()
                .map_or("-".into(), |b| format!("{:.2}", after.wall / b.wall)),
            pair(
                before.as_ref().map(|b| b.iterations.to_string()),
                after.iterations.to_string(),
            ),
            pair(
                before.as_ref().map(|b| format!("{:.4}", b.dice)),
                format!("{:.4}", after.dice),
            ),
            pair(
                before.as_ref().map(|b| b.pairs.to_string()),
                after.pairs.to_string(),
            ),
            before.as_ref().map_or("-".into(), VerseFit::stages),
            after.stages(),
        ];
        println!("  {}", row.join(" | "));
        rows.push(row);
    }
    if baseline.is_some() {
        rows.push(vec![
            "all".into(),
            format!("{total_before:.2} → {total_after:.2}"),
            format!("{:.2}", total_after / total_before),
            "".into(),
            "".into(),
            "".into(),
            "".into(),
            "".into(),
        ]);
    }
    let table = results::table(
        &[
            "label",
            "fit seconds, baseline → this build",
            "ratio",
            "iterations",
            "Dice",
            "self-int. pairs",
            "search / guard / solve / fold s, baseline",
            "search / guard / solve / fold s, this build",
        ],
        &rows,
    );
    let note = format!(
        "VerSe verse004: template of label 20 with {} vertices fitted to labels 16–19, 21–24 \
         (default configuration: solver `auto`, here {}), fastest of {reps} runs each, the builds \
         alternating; baseline: {}; load average {load_before} before the runs, {} after.",
        template.n_vertices(),
        solver,
        baseline.map_or("none".into(), |b| format!("`{}`", b.display())),
        load()
    );
    (table.trim_end().to_string(), note)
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
    let (verse_table, verse_note) = verse();
    results::record(
        "bench_fit",
        "FIT_BENCH_BASELINE=lapshape-main FIT_BENCH_QUICK=1 cargo bench -p lapshape --bench fit",
        &format!(
            "{}\n{}\n\n{verse_table}\n{verse_note}",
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
