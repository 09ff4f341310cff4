//! The statistical shape model: planted modes recovered, the Gram-matrix and direct-SVD
//! constructions agree, analytic two-shape case, mode shapes and reconstruction.

use faer::Mat;
use glam::DVec3;
use lapshape::error::ErrorKind;
use lapshape_stats::pca::{pca, pca_direct, Pca};

use crate::ssm_support::*;

/// 40 subjects on a level-3 icosphere (642 vertices), planted modes of RMS 3, 2, 1 mm and noise
/// 0.15 mm per coordinate. (The noise tilts the recovered subspace by about
/// `√(3V σ² / (λ_3 (N − 1)))` ≈ 2.4° here; 0.3 mm would give 4.8°.)
pub fn planted() -> Planted {
    planted_cohort(3, 40, &[3.0, 2.0, 1.0], 0.15, 11)
}

pub fn mode_flat(p: &Pca, k: usize) -> Vec<f64> {
    flatten(&p.modes[k])
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Largest principal angle (degrees) between span(a) and span(b), both orthonormal sets.
pub fn subspace_angle(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    let m = Mat::from_fn(a.len(), b.len(), |i, j| dot(&a[i], &b[j]));
    let s = m.singular_values().unwrap();
    s.iter()
        .fold(1.0f64, |x, &y| x.min(y))
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

#[test]
fn planted_modes_are_recovered() {
    let c = planted();
    let p = pca(&c.shapes).unwrap();
    let n = c.shapes.len() as f64;
    assert_eq!(p.n_modes(), 39);
    for k in 0..3 {
        let (got, want) = (p.variances[k], c.variances[k]);
        let se = want * (2.0 / (n - 1.0)).sqrt();
        eprintln!(
            "mode {k}: λ = {got:.1}, planted {want:.1}, SE {se:.1}, z = {:.2}",
            (got - want) / se
        );
        assert!(
            (got - want).abs() < 3.0 * se,
            "mode {k}: {got} vs {want} ± {se}"
        );
    }
    let recovered: Vec<Vec<f64>> = (0..3).map(|k| mode_flat(&p, k)).collect();
    let angle = subspace_angle(&c.fields, &recovered);
    eprintln!("largest principal angle planted/recovered: {angle:.3}°");
    assert!(angle < 5.0, "subspace angle {angle}°");
    // A noise mode is far below the planted ones: λ_4 ≈ 3V σ² / (N − 1) scale, not mm²·V.
    assert!(p.variances[3] < 0.01 * p.variances[2]);
    // The variances are the scores' sample variances, the modes orthonormal.
    for k in 0..p.n_modes() {
        let var = p.scores.iter().map(|s| s[k] * s[k]).sum::<f64>() / (n - 1.0);
        assert!((var - p.variances[k]).abs() < 1e-9 * p.variances[0]);
        for l in 0..=k {
            let d = dot(&mode_flat(&p, k), &mode_flat(&p, l));
            let e = if k == l { 1.0 } else { 0.0 };
            assert!((d - e).abs() < 1e-10, "⟨w_{k}, w_{l}⟩ = {d}");
        }
    }
    let sum: f64 = p.variances.iter().sum();
    assert!((sum - p.total_variance).abs() < 1e-9 * p.total_variance);
}

#[test]
fn gram_matrix_and_direct_svd_agree() {
    let c = planted();
    let (g, d) = (pca(&c.shapes).unwrap(), pca_direct(&c.shapes).unwrap());
    assert_eq!(g.n_modes(), d.n_modes());
    assert!(max_diff1(&g.mean, &d.mean) < 1e-12);
    let (l1, s1) = (g.variances[0], g.variances[0].sqrt());
    let mut worst = [0.0f64; 3];
    for k in 0..g.n_modes() {
        worst[0] = worst[0].max((g.variances[k] - d.variances[k]).abs() / l1);
        let (wg, wd) = (mode_flat(&g, k), mode_flat(&d, k));
        let sign = dot(&wg, &wd).signum();
        let dm = wg
            .iter()
            .zip(&wd)
            .map(|(a, b)| (a - sign * b).abs())
            .fold(0.0, f64::max);
        worst[1] = worst[1].max(dm);
        for (sg, sd) in g.scores.iter().zip(&d.scores) {
            worst[2] = worst[2].max((sg[k] - sign * sd[k]).abs() / s1);
        }
    }
    eprintln!(
        "Gram vs direct: variances {:.1e} (of λ_1), modes {:.1e}, scores {:.1e} (of √λ_1)",
        worst[0], worst[1], worst[2]
    );
    assert!(worst.iter().all(|&w| w < 1e-10), "{worst:?}");
}

#[test]
fn two_shapes_have_one_mode_of_half_the_squared_distance() {
    let a = base_shape(1);
    let mut rng = rng(12);
    let b = with_noise(&a, 1.0, &mut rng);
    let p = pca(&[a.clone(), b.clone()]).unwrap();
    assert_eq!(p.n_modes(), 1);
    let diff: Vec<f64> = flatten(&a)
        .iter()
        .zip(flatten(&b))
        .map(|(x, y)| x - y)
        .collect();
    let dist2 = dot(&diff, &diff);
    // x̄ = (a + b)/2, rows ±(a − b)/2: s² = |a − b|²/2, λ = s²/(N − 1).
    assert!((p.variances[0] - dist2 / 2.0).abs() < 1e-10 * dist2);
    let w = mode_flat(&p, 0);
    let cos = dot(&w, &diff).abs() / dist2.sqrt();
    assert!((cos - 1.0).abs() < 1e-12);
    let half = dist2.sqrt() / 2.0;
    assert!((p.scores[0][0].abs() - half).abs() < 1e-10 * half);
    assert!((p.scores[0][0] + p.scores[1][0]).abs() < 1e-10 * half);
}

#[test]
fn mode_shapes_and_reconstruction() {
    let c = planted();
    let p = pca(&c.shapes).unwrap();
    // shape_at: x̄ + k √λ w, so its scores are k √λ on that mode and 0 elsewhere.
    for (mode, k) in [(0, 2.0), (1, -3.0), (2, 1.0)] {
        let b = p.project(&p.shape_at(mode, k));
        for (j, bj) in b.iter().enumerate() {
            let want = if j == mode {
                k * p.variances[mode].sqrt()
            } else {
                0.0
            };
            assert!(
                (bj - want).abs() < 1e-9,
                "mode {mode}, score {j}: {bj} vs {want}"
            );
        }
    }
    // All modes reconstruct a training shape exactly; 3 modes leave the noise (0.15 mm per
    // coordinate: RMS vertex error ≈ 0.15·√3 ≈ 0.26 mm).
    let shape = &c.shapes[5];
    let full = p.reconstruct(shape, 1000);
    assert!(max_diff1(&full, shape) < 1e-9);
    let three = p.reconstruct(shape, 3);
    let rms = (three
        .iter()
        .zip(shape)
        .map(|(a, b)| (*a - *b).length_squared())
        .sum::<f64>()
        / shape.len() as f64)
        .sqrt();
    assert!(rms > 0.2 && rms < 0.3, "3-mode RMS error {rms}");
    let zero = p.reconstruct(shape, 0);
    assert_eq!(zero, p.mean);
}

#[test]
fn fewer_coordinates_than_subjects_uses_the_direct_svd() {
    // 4 vertices (12 coordinates), 20 subjects: the covariance side; full rank 12.
    let mut rng = rng(13);
    let base = vec![
        DVec3::new(0.0, 0.0, 0.0),
        DVec3::new(10.0, 0.0, 0.0),
        DVec3::new(0.0, 7.0, 0.0),
        DVec3::new(0.0, 0.0, 5.0),
    ];
    let shapes: Vec<Vec<DVec3>> = (0..20).map(|_| with_noise(&base, 1.0, &mut rng)).collect();
    let p = pca(&shapes).unwrap();
    assert_eq!(p.n_modes(), 12);
    assert_eq!(p, pca_direct(&shapes).unwrap());
}

#[test]
fn bad_input_is_an_error() {
    let a = base_shape(1);
    assert_eq!(
        pca(std::slice::from_ref(&a)).unwrap_err().kind(),
        ErrorKind::InvalidInput
    );
    assert_eq!(pca(&[]).unwrap_err().kind(), ErrorKind::InvalidInput);
    let short = a[..5].to_vec();
    assert_eq!(
        pca_direct(&[a.clone(), short]).unwrap_err().kind(),
        ErrorKind::InvalidInput
    );
    // Identical shapes: a model without modes, not an error.
    let p = pca(&[a.clone(), a.clone(), a]).unwrap();
    assert_eq!(p.n_modes(), 0);
}
