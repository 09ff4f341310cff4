//! Model measures: generalization plateaus after the planted modes, compactness, the specificity
//! sampler's variances, a brute-force second construction, determinism over seeds and threads.

use glam::DVec3;
use lapshape::error::ErrorKind;
use lapshape_stats::model_measures::{
    mean_vertex_distance, model_measures, specificity_coefficients, MeasureOptions, ModelMeasure,
};
use lapshape_stats::pca::{pca, pca_direct};

use crate::pca::planted;
use crate::ssm_support::*;

fn opts(max_modes: usize, samples: usize, seed: u64) -> MeasureOptions {
    MeasureOptions {
        max_modes,
        specificity_samples: samples,
        seed,
    }
}

#[test]
fn generalization_stops_improving_after_the_planted_modes() {
    let c = planted();
    let m = model_measures(&c.shapes, &opts(8, 200, 1)).unwrap();
    assert_eq!(m.len(), 8);
    for x in &m {
        eprintln!(
            "M={}: C={:.1} ({:.4}) ± {:.1}, G={:.4} ± {:.4} mm, S={:.4} ± {:.4} mm",
            x.modes,
            x.compactness,
            x.compactness_fraction,
            x.compactness_se,
            x.generalization,
            x.generalization_se,
            x.specificity,
            x.specificity_se
        );
    }
    let g = |k: usize| m[k - 1].generalization;
    let se = |k: usize| m[k - 1].generalization_se;
    // 1 → 2 → 3: large steps (many standard errors).
    assert!(g(1) - g(2) > 10.0 * se(2), "1→2: {} → {}", g(1), g(2));
    assert!(g(2) - g(3) > 10.0 * se(3), "2→3: {} → {}", g(2), g(3));
    // 3 → 4..8: within the noise of G(3), and at the noise level: the left-out shape's noise
    // (0.15 mm per coordinate) is not in the model, mean |noise| = 0.15·2√(2/π) ≈ 0.24 mm.
    for k in 4..=8 {
        assert!(
            (g(3) - g(k)).abs() < 2.0 * se(3),
            "3→{k}: {} → {}",
            g(3),
            g(k)
        );
    }
    assert!((g(3) - 0.239).abs() < 0.02, "G(3) = {}", g(3));
}

#[test]
fn compactness_is_monotone_and_reaches_one() {
    let c = planted_cohort(2, 30, &[3.0, 2.0, 1.0], 0.3, 21);
    let m = model_measures(&c.shapes, &opts(100, 20, 2)).unwrap();
    let p = pca(&c.shapes).unwrap();
    assert_eq!(m.len(), 29, "max_modes clamps to the N − 1 modes");
    let mut partial = 0.0;
    for (k, x) in m.iter().enumerate() {
        partial += p.variances[k];
        assert_eq!(x.modes, k + 1);
        assert!((x.compactness - partial).abs() < 1e-9 * partial);
        assert!((x.compactness_se - (2.0f64 / 30.0).sqrt() * partial).abs() < 1e-9 * partial);
        if k > 0 {
            assert!(x.compactness >= m[k - 1].compactness);
            assert!(x.compactness_fraction >= m[k - 1].compactness_fraction);
        }
    }
    assert!((m[28].compactness_fraction - 1.0).abs() < 1e-12);
    assert!(m[2].compactness_fraction > 0.9 && m[0].compactness_fraction < 0.9);
}

#[test]
fn specificity_sampler_draws_the_model_variances() {
    let c = planted();
    let p = pca(&c.shapes).unwrap();
    let k = 50_000;
    let b = specificity_coefficients(&p, 5, k, 7);
    assert_eq!((b.len(), b[0].len()), (k, 5));
    for m in 0..5 {
        let mean = b.iter().map(|r| r[m]).sum::<f64>() / k as f64;
        let var = b.iter().map(|r| (r[m] - mean) * (r[m] - mean)).sum::<f64>() / (k - 1) as f64;
        // λ_m = s_m²/(N − 1) from the model's own scores.
        let s2: f64 = p.scores.iter().map(|s| s[m] * s[m]).sum();
        let lambda = s2 / 39.0;
        eprintln!(
            "mode {m}: sampled variance / (s²/(N−1)) = {:.4}",
            var / lambda
        );
        assert!(
            (var / lambda - 1.0).abs() < 0.03,
            "mode {m}: {var} vs {lambda}"
        );
        assert!(mean.abs() < 4.0 * (lambda / k as f64).sqrt());
    }
    // Independent modes: the sample correlation of modes 0 and 1 is within noise.
    let corr = b.iter().map(|r| r[0] * r[1]).sum::<f64>()
        / (k as f64 * (p.variances[0] * p.variances[1]).sqrt());
    assert!(corr.abs() < 4.0 / (k as f64).sqrt());
    // Seeded: the same seed gives the same draws, prefixes for fewer modes or samples; another
    // seed gives others.
    assert_eq!(b, specificity_coefficients(&p, 5, k, 7));
    let fewer = specificity_coefficients(&p, 3, 100, 7);
    for (r, f) in b.iter().zip(&fewer) {
        assert_eq!(&r[..3], &f[..]);
    }
    assert_ne!(b[0], specificity_coefficients(&p, 5, 1, 8)[0]);
}

#[test]
fn measures_agree_with_a_brute_force_construction() {
    let c = planted_cohort(1, 9, &[3.0, 2.0], 0.5, 31);
    let (max_modes, samples, seed) = (6, 50, 3);
    let m = model_measures(&c.shapes, &opts(max_modes, samples, seed)).unwrap();
    let n = c.shapes.len();
    assert_eq!(m.len(), 6);
    // Generalization: leave-one-out by the direct SVD, mean vertex distance.
    let mut errors = vec![vec![0.0; max_modes]; n];
    for (i, row) in errors.iter_mut().enumerate() {
        let others: Vec<Vec<DVec3>> = (0..n)
            .filter(|&j| j != i)
            .map(|j| c.shapes[j].clone())
            .collect();
        let model = pca_direct(&others).unwrap();
        for (k, e) in row.iter_mut().enumerate() {
            let rec = model.reconstruct(&c.shapes[i], k + 1);
            let d: f64 = rec
                .iter()
                .zip(&c.shapes[i])
                .map(|(a, b)| a.distance(*b))
                .sum::<f64>()
                / rec.len() as f64;
            *e = d;
        }
    }
    // Specificity: the sampler's coefficients, nearest training shape.
    let full = pca_direct(&c.shapes).unwrap();
    let coef = specificity_coefficients(&full, max_modes, samples, seed);
    for k in 0..max_modes {
        let e: Vec<f64> = errors.iter().map(|r| r[k]).collect();
        let (g, g_sd) = mean_sd(&e);
        let d: Vec<f64> = coef
            .iter()
            .map(|b| {
                let y = full.synthesize(&b[..k + 1]);
                c.shapes
                    .iter()
                    .map(|x| mean_vertex_distance(&y, x))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect();
        let (s, s_sd) = mean_sd(&d);
        let x = &m[k];
        let close = |a: f64, b: f64| (a - b).abs() < 1e-9 * b.abs().max(1e-3);
        assert!(
            close(x.generalization, g),
            "G({}) {} vs {g}",
            k + 1,
            x.generalization
        );
        assert!(close(x.generalization_se, g_sd / ((n - 1) as f64).sqrt()));
        assert!(
            close(x.specificity, s),
            "S({}) {} vs {s}",
            k + 1,
            x.specificity
        );
        assert!(close(x.specificity_se, s_sd / (samples as f64).sqrt()));
    }
}

fn mean_sd(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

#[test]
fn shapes_on_a_planted_subspace_generalize_exactly() {
    // No noise: every shape is x̄ + a combination of 2 fields, so the leave-one-out models (8
    // shapes) span the same plane and reconstruct the left-out shape exactly with 2 modes.
    let c = planted_cohort(2, 9, &[3.0, 2.0], 0.0, 41);
    let m = model_measures(&c.shapes, &opts(2, 20, 4)).unwrap();
    assert_eq!(m.len(), 2, "two modes only");
    assert!(m[0].generalization > 0.1, "G(1) = {}", m[0].generalization);
    assert!(m[1].generalization < 1e-9, "G(2) = {}", m[1].generalization);
    assert!((m[1].compactness_fraction - 1.0).abs() < 1e-12);
}

#[test]
fn measures_are_seeded_and_thread_count_independent() {
    let c = planted_cohort(2, 20, &[3.0, 2.0, 1.0], 0.3, 51);
    let o = opts(5, 300, 9);
    let run = |threads: usize| -> Vec<ModelMeasure> {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| model_measures(&c.shapes, &o).unwrap())
    };
    let one = run(1);
    assert_eq!(one, run(2));
    assert_eq!(one, run(3));
    assert_eq!(one, model_measures(&c.shapes, &o).unwrap());
    let other = model_measures(&c.shapes, &opts(5, 300, 10)).unwrap();
    assert_ne!(one[0].specificity, other[0].specificity);
    // Generalization and compactness do not depend on the seed.
    assert_eq!(one[0].generalization, other[0].generalization);
    assert_eq!(one[4].compactness, other[4].compactness);
}

#[test]
fn bad_input_is_an_error() {
    let c = planted_cohort(1, 4, &[3.0], 0.5, 61);
    let kind =
        |shapes: &[Vec<DVec3>], o: &MeasureOptions| model_measures(shapes, o).unwrap_err().kind();
    let o = MeasureOptions::default();
    assert_eq!(kind(&c.shapes[..2], &o), ErrorKind::InvalidInput);
    assert_eq!(kind(&c.shapes, &opts(0, 100, 0)), ErrorKind::InvalidInput);
    assert_eq!(kind(&c.shapes, &opts(3, 1, 0)), ErrorKind::InvalidInput);
    let same = vec![c.shapes[0].clone(); 4];
    assert_eq!(kind(&same, &o), ErrorKind::InvalidInput);
    assert!(model_measures(&c.shapes, &o).is_ok());
}

use crate::results;

/// The shape model of the planted cohort, as docs/stats.md quotes it
/// (`docs/results/stats_ssm.md`; re-record with `LAPSHAPE_RECORD_RESULTS=1`).
#[test]
fn planted_cohort_model_is_recorded() {
    let c = planted();
    let p = pca(&c.shapes).unwrap();
    let n = c.shapes.len() as f64;
    let modes: Vec<Vec<String>> = (0..3)
        .map(|k| {
            let (got, want) = (p.variances[k], c.variances[k]);
            let se = want * (2.0 / (n - 1.0)).sqrt();
            vec![
                (k + 1).to_string(),
                format!("{want:.0}"),
                format!("{got:.0}"),
                format!("{:+.2}", (got - want) / se),
            ]
        })
        .collect();
    let recovered: Vec<Vec<f64>> = (0..3).map(|k| crate::pca::mode_flat(&p, k)).collect();
    let angle = crate::pca::subspace_angle(&c.fields, &recovered);
    let m = model_measures(&c.shapes, &opts(6, 200, 1)).unwrap();
    let rows: Vec<Vec<String>> = m
        .iter()
        .map(|x| {
            vec![
                x.modes.to_string(),
                format!(
                    "{:.0} ({:.3}) ± {:.0}",
                    x.compactness, x.compactness_fraction, x.compactness_se
                ),
                format!("{:.4} ± {:.4}", x.generalization, x.generalization_se),
                format!("{:.3} ± {:.3}", x.specificity, x.specificity_se),
            ]
        })
        .collect();
    let body = format!(
        "40 subjects, icosphere of 642 vertices, three planted modes (RMS displacement 3, 2, 1 mm) \
         plus 0.15 mm noise per coordinate.\n\n{}\n\nLargest principal angle between the planted \
         and recovered 3-mode subspaces: {angle:.2}°.\n\n{}",
        results::table(&["mode", "planted λ (mm²)", "recovered λ", "z (SE = λ√(2/(N−1)))"], &modes).trim_end(),
        results::table(&["modes M", "compactness C(M) mm² (fraction) ± SE", "generalization G(M) mm", "specificity S(M) mm (200 samples)"], &rows).trim_end()
    );
    results::record(
        "stats_ssm",
        "cargo test --release -p lapshape-stats --test it model_measures",
        &body,
        results::Mode::Check,
    );
}
