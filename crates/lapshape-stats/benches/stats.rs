//! Benchmark of the per-vertex permutation inference at study scale: 100 subjects × 10,242
//! vertices (an icosphere) × 5,000 permutations with TFCE and cluster mass, for the normal
//! response (t) and the 3-D response (T²), on all cores; plus the alignment and shape model of
//! the same cohort, and the peak heap of the test at 1,000 and 5,000 permutations (a counting
//! global allocator), which shows that memory does not grow with the number of permutations.
//!
//! Run with `cargo bench -p lapshape-stats --bench stats`; it writes
//! `docs/results/bench_stats.md`, which docs/stats.md quotes.

use std::sync::atomic::Ordering;
use std::time::Instant;

#[path = "../../lapshape/tests/it/support/results.rs"]
mod results;

use faer::Mat;
use glam::DVec3;
use lapshape::shapes::icosphere;
use lapshape_stats::design::{Design, Variables};
use lapshape_stats::glm::Response;
use lapshape_stats::gpa::{gpa, GpaOptions};
use lapshape_stats::inference::{infer, InferenceOptions, Responses};
use lapshape_stats::model_measures::{model_measures, MeasureOptions};
use lapshape_stats::pca::pca;
use lapshape_stats::surface::Surface;
use lapshape_stats::synthetic::{responses, SmoothKernel};

#[path = "../../lapshape/benches/support/counting.rs"]
mod counting;
use counting::{LIVE, PEAK};

#[global_allocator]
static GLOBAL: counting::Counting = counting::Counting;

fn load_average() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(f64::NAN)
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return;
    }
    let n = 100;
    let mesh = icosphere(5, 20.0, DVec3::ZERO);
    let pos = mesh.positions().to_vec();
    let nv = pos.len();
    let surface = Surface::new(&pos, mesh.faces()).unwrap();
    let kernel = SmoothKernel::new(&pos, 6.0);
    let mut csv = String::from("id,group,age\n");
    for i in 0..n {
        csv.push_str(&format!(
            "s{i},{},{}\n",
            if i % 2 == 0 { "a" } else { "b" },
            40 + (i * 7) % 40
        ));
    }
    let vars = Variables::parse(csv.as_bytes()).unwrap();
    let design = Design::new("group + age", &vars).unwrap();
    let contrast = design.contrast("group").unwrap();
    let vector = responses(&kernel, n, 3, 0.5, 1, |i, v, c| {
        if i % 2 == 1 && pos[v].z > 16.0 && c == 2 {
            0.4
        } else {
            0.0
        }
    });
    let normal = Mat::from_fn(n, nv, |i, v| {
        let u = pos[v].normalize();
        (0..3).map(|c| vector[(i, 3 * v + c)] * u[c]).sum()
    });
    let threads = rayon::current_num_threads();
    // Warm-up: the first call allocates the thread pool's and the matrix kernels' buffers once.
    {
        let r = Responses {
            response: Response::Normal,
            data: normal.clone(),
        };
        let opts = InferenceOptions {
            permutations: 8,
            ..Default::default()
        };
        infer(&r, &design, &contrast, &surface, &opts, &|_, _| {}).unwrap();
    }
    let mut rows = Vec::new();
    let mut peaks = Vec::new();
    for (response, data) in [
        (Response::Normal, normal),
        (Response::Vector, vector.clone()),
    ] {
        let r = Responses { response, data };
        for perms in [1000, 5000] {
            let opts = InferenceOptions {
                permutations: perms,
                seed: 1,
                ..Default::default()
            };
            let before = LIVE.load(Ordering::Relaxed);
            PEAK.store(before, Ordering::Relaxed);
            let load0 = load_average();
            let t = Instant::now();
            let res = infer(&r, &design, &contrast, &surface, &opts, &|_, _| {}).unwrap();
            let secs = t.elapsed().as_secs_f64();
            let peak = PEAK.load(Ordering::Relaxed) - before;
            eprintln!(
                "{} {perms} permutations: {secs:.1} s, peak heap {:.1} MB, load {load0:.2} → {:.2}, min TFCE FWE p {:.4}",
                response.as_str(),
                peak as f64 / 1e6,
                load_average(),
                res.p_tfce_fwe.as_ref().unwrap().iter().cloned().fold(1.0, f64::min)
            );
            peaks.push((response, perms, peak));
            if perms == 5000 {
                rows.push(vec![
                    format!("{} ({})", response.as_str(), res.statistic.as_str()),
                    format!("{secs:.1} s"),
                    format!("{:.1} ms", 1e3 * secs / perms as f64),
                ]);
            }
        }
    }
    // Alignment and shape model of the same cohort's shapes.
    let shapes: Vec<Vec<DVec3>> = (0..n)
        .map(|i| {
            let rot = glam::DMat3::from_rotation_z(0.1 * i as f64);
            (0..nv)
                .map(|v| {
                    rot * (pos[v]
                        + DVec3::new(
                            vector[(i, 3 * v)],
                            vector[(i, 3 * v + 1)],
                            vector[(i, 3 * v + 2)],
                        ))
                        + DVec3::splat(i as f64)
                })
                .collect()
        })
        .collect();
    let t = Instant::now();
    let g = gpa(&shapes, &GpaOptions::default()).unwrap();
    let t_gpa = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let _ = pca(&g.aligned).unwrap();
    let t_pca = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let _ = model_measures(&g.aligned, &MeasureOptions::default()).unwrap();
    let t_mm = t.elapsed().as_secs_f64();
    rows.push(vec![
        "GPA (rigid)".into(),
        format!("{t_gpa:.1} s"),
        "—".into(),
    ]);
    rows.push(vec!["PCA".into(), format!("{t_pca:.1} s"), "—".into()]);
    rows.push(vec![
        "model measures (10 modes, 1,000 specificity samples)".into(),
        format!("{t_mm:.1} s"),
        "—".into(),
    ]);
    let mem: Vec<Vec<String>> = peaks
        .iter()
        .map(|(r, p, b)| {
            vec![
                r.as_str().to_string(),
                p.to_string(),
                format!("{:.1} MB", *b as f64 / 1e6),
            ]
        })
        .collect();
    results::record(
        "bench_stats",
        "cargo bench -p lapshape-stats --bench stats",
        &format!(
            "{}\n{} subjects × {nv} vertices, model `group + age`, contrast `group`, 5,000 \
             permutations with TFCE (E = 1, H = 2) and cluster mass (p < 0.001), {threads} threads \
             (load average {:.2} at the end).\n\n{}",
            results::table(&["step", "wall", "per permutation"], &rows).trim_end(),
            n,
            load_average(),
            results::table(&["response", "permutations", "peak heap of the test"], &mem).trim_end()
        ),
        results::Mode::Write,
    );
}
