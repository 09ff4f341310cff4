//! The long calibration (ignored; run with `cargo test --release -p lapshape-stats --test it
//! calibration -- --ignored`): family-wise error rates on null cohorts, power and spatial
//! specificity on a planted bump, and the tangential shift, each over many seeded cohorts. It
//! writes `docs/results/stats_calibration.md`, which docs/stats.md quotes.

use crate::results;

use faer::Mat;
use glam::DVec3;
use lapshape_stats::glm::Response;
use lapshape_stats::inference::InferenceOptions;
use lapshape_stats::synthetic::{responses as synth, SmoothKernel};

use crate::support::{design, dice, sphere, test_group, two_groups};

fn geodesic(a: DVec3, b: DVec3) -> f64 {
    20.0 * a.normalize().dot(b.normalize()).clamp(-1.0, 1.0).acos()
}

fn rate(k: usize, n: usize) -> String {
    let p = k as f64 / n as f64;
    format!("{:.3} ± {:.3}", p, (p * (1.0 - p) / n as f64).sqrt())
}

#[test]
#[ignore = "long: 500 null cohorts × 1,000 permutations and 100-run power studies (several minutes)"]
fn calibration() {
    let (pos, _, surface) = sphere(3);
    let fwhm = 6.0;
    let kernel = SmoothKernel::new(&pos, fwhm);
    let d = design("group", &[("group", two_groups(20, 20))]);
    let opts = |seed: u64| InferenceOptions {
        permutations: 1000,
        seed,
        ..Default::default()
    };
    let project = |vec: &Mat<f64>| {
        Mat::from_fn(40, pos.len(), |i, v| {
            let n = pos[v].normalize();
            (0..3).map(|c| vec[(i, 3 * v + c)] * n[c]).sum()
        })
    };

    // Null cohorts.
    let cohorts = 500;
    let mut hits = [0usize; 7];
    for k in 0..cohorts {
        let vec = synth(&kernel, 40, 3, 1.0, 10_000 + k as u64, |_, _, _| 0.0);
        let normal = project(&vec);
        let rn = test_group(Response::Normal, normal, &d, &surface, &opts(k as u64));
        let rv = test_group(Response::Vector, vec, &d, &surface, &opts(k as u64));
        let any = |p: &[f64]| p.iter().any(|&p| p < 0.05);
        let flags = [
            any(&rn.p_fwe),
            any(rn.p_tfce_fwe.as_ref().unwrap()),
            rn.clusters.iter().any(|c| c.p_fwe < 0.05),
            any(&rn.q_fdr),
            any(&rv.p_fwe),
            any(rv.p_tfce_fwe.as_ref().unwrap()),
            rv.clusters.iter().any(|c| c.p_fwe < 0.05),
        ];
        for (h, f) in hits.iter_mut().zip(flags) {
            *h += usize::from(f);
        }
    }
    let names = [
        "max-t (normal)",
        "TFCE (normal t)",
        "cluster mass (normal t, p < 0.001)",
        "BH-FDR q < 0.05 (normal t)",
        "max-T² (vector)",
        "TFCE (vector T²)",
        "cluster mass (vector T², p < 0.001)",
    ];
    let null_rows: Vec<Vec<String>> = names
        .iter()
        .zip(hits)
        .map(|(n, h)| {
            let r = h as f64 / cohorts as f64;
            let within = if n.starts_with("BH") {
                r <= 0.069
            } else {
                (0.031..=0.069).contains(&r)
            };
            vec![
                n.to_string(),
                rate(h, cohorts),
                if within { "yes".into() } else { "NO".into() },
            ]
        })
        .collect();

    // Planted bump: power and spatial specificity, at two heights.
    let centre = DVec3::new(0.0, 0.0, 20.0);
    let patch: Vec<bool> = pos.iter().map(|p| geodesic(*p, centre) <= 4.0).collect();
    let runs = 100;
    let mut power_rows = Vec::new();
    for height in [1.5, 2.0] {
        let (mut recall, mut dsum, mut clean, mut sign_ok) = (0.0, 0.0, 0, 0);
        for run in 0..runs {
            let data = synth(&kernel, 40, 1, 1.0, 50_000 + run, |i, v, _| {
                if i >= 20 && patch[v] {
                    height
                } else {
                    0.0
                }
            });
            let r = test_group(Response::Normal, data, &d, &surface, &opts(run));
            let det: Vec<bool> = r
                .p_tfce_fwe
                .as_ref()
                .unwrap()
                .iter()
                .map(|&p| p < 0.05)
                .collect();
            let hit = (0..pos.len()).filter(|&v| patch[v] && det[v]).count() as f64;
            recall += hit / patch.iter().filter(|x| **x).count() as f64;
            dsum += dice(&det, &patch);
            if (0..pos.len()).filter(|&v| det[v]).all(|v| r.stat[v] > 0.0) {
                sign_ok += 1;
            }
            let far = (0..pos.len()).any(|v| {
                det[v]
                    && pos
                        .iter()
                        .zip(&patch)
                        .filter(|(_, p)| **p)
                        .all(|(q, _)| geodesic(pos[v], *q) > fwhm)
            });
            if !far {
                clean += 1;
            }
        }
        power_rows.push(vec![
            format!("{height} SD"),
            format!("{:.3}", recall / runs as f64),
            format!("{:.3}", dsum / runs as f64),
            rate(sign_ok, runs as usize),
            rate(clean, runs as usize),
        ]);
    }
    // Tangential shift.
    let tcentre = DVec3::new(20.0, 0.0, 0.0);
    let tpatch: Vec<bool> = pos.iter().map(|p| geodesic(*p, tcentre) <= 5.0).collect();
    let (mut t2_hits, mut t_hits) = (0, 0);
    for run in 0..runs {
        let vec = synth(&kernel, 40, 3, 1.0, 90_000 + run, |i, v, c| {
            if i >= 20 && tpatch[v] {
                let n = pos[v].normalize();
                2.0 * (DVec3::Z - n * n.z).normalize()[c]
            } else {
                0.0
            }
        });
        let normal = project(&vec);
        let rv = test_group(Response::Vector, vec, &d, &surface, &opts(run));
        let rn = test_group(Response::Normal, normal, &d, &surface, &opts(run));
        if rv.p_fwe.iter().zip(&tpatch).any(|(p, t)| *t && *p < 0.05) {
            t2_hits += 1;
        }
        if rn.p_fwe.iter().any(|p| *p < 0.05) {
            t_hits += 1;
        }
    }
    let body = format!(
        "Null cohorts: {cohorts} × (20 + 20 subjects, icosphere of 642 vertices, radius 20 mm, smooth \
         noise FWHM 6 mm), 1,000 permutations each; the rate of cohorts with any family-wise \
         p < 0.05 (± binomial SE), target [0.031, 0.069] (BH: at most 0.069).\n\n{}\n\n\
         Planted bump (a plateau on a cap of geodesic radius 4 mm, 10 % of the diameter, in units of the noise SD; {runs} cohorts each, TFCE-FWE p < 0.05):\n\n{}\n\n\
         Tangential shift (2 SD along the surface on a cap of radius 5 mm, {runs} cohorts, max-statistic FWE p < 0.05):\n\n{}",
        results::table(&["test", "family-wise rejection rate", "within target"], &null_rows).trim_end(),
        results::table(
            &["bump height", "mean recall of the patch (≥ 0.8)", "mean Dice with the patch (≥ 0.7)", "runs with every detection positive", "runs with nothing detected > 1 FWHM away (≥ 0.95)"],
            &power_rows
        )
        .trim_end(),
        results::table(
            &["response", "runs detecting", "expected"],
            &[
                vec!["vector (T²), on the patch".into(), rate(t2_hits, runs as usize), "most".into()],
                vec!["normal (t), anywhere".into(), rate(t_hits, runs as usize), "≤ 0.05 (nominal)".into()],
            ]
        )
        .trim_end()
    );
    eprintln!("{body}");
    results::record(
        "stats_calibration",
        "cargo test --release -p lapshape-stats --test it calibration -- --ignored",
        &body,
        results::Mode::Write,
    );
}
