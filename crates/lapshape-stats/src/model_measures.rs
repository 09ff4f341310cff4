//! Quality measures of a statistical shape model as functions of the number of modes M
//! (Davies et al. 2002; Styner et al. 2003), each with its standard error.
//!
//! With the model of the N training shapes (already aligned), λ_m its variances and
//! `d(a, b) = (1/V) Σ_v |a_v − b_v|` the mean vertex distance between corresponded shapes:
//!
//! ```text
//! compactness     C(M) = Σ_{m≤M} λ_m,                       SE_C(M) = Σ_{m≤M} √(2/N) λ_m
//! generalization  G(M) = (1/N) Σ_i d(x_i, x̂_i^{(−i)}(M)),     SE_G(M) = σ_G / √(N − 1)
//! specificity     S(M) = (1/K) Σ_j min_i d(y_j(M), x_i),       SE_S(M) = σ_S / √K
//! ```
//!
//! - `C(M)` is also given as a fraction of the total variance (ShapeWorks' convention).
//! - `x̂_i^{(−i)}(M)` is the reconstruction of `x_i` with M modes of the model built from the other
//!   N − 1 shapes (leave one out); σ_G is the sample standard deviation of the N errors. The
//!   N − 1 models have at most N − 2 modes; for larger M they use all of theirs.
//! - `y_j(M) = x̄ + Σ_{m≤M} b_jm w_m` are K random shapes from the model with coefficients
//!   `b_jm ~ N(0, λ_m)`, `λ_m = s_m²/(N − 1)` (not the singular values `s_m`); σ_S is the sample
//!   standard deviation of the K nearest-shape distances. Sample `j` takes its coefficients from
//!   its own random stream (ChaCha8 seeded with `seed`, stream `j`), and `y_j(M)` uses the first M
//!   of the same coefficients for every M, so the curve is smooth in M and every result is the
//!   same for any thread count.
//!
//! Leave-one-out and the samples run in parallel (rayon); the per-item results are summed in
//! order afterwards.
//!
//! References: Davies R.H., Twining C.J., Cootes T.F., Waterton J.C., Taylor C.J. (2002), A
//! minimum description length approach to statistical shape modeling, IEEE TMI 21(5):525–537.
//! Styner M.A., Rajamani K.T., Nolte L.-P., Zsemlye G., Székely G., Taylor C.J., Davies R.H.
//! (2003), Evaluation of 3D correspondence methods for model building, IPMI, LNCS 2732:63–75.

use glam::DVec3;
use lapshape::error::{Error, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::pca::{pca, Pca};

/// The model measures at one number of modes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelMeasure {
    /// Number of modes M.
    pub modes: usize,
    /// Compactness `C(M) = Σ_{m≤M} λ_m` (units²).
    pub compactness: f64,
    /// `C(M)` over the total variance (0..1).
    pub compactness_fraction: f64,
    /// Standard error of `C(M)`: `Σ_{m≤M} √(2/N) λ_m`.
    pub compactness_se: f64,
    /// Generalization `G(M)`: mean leave-one-out reconstruction error (mean vertex distance,
    /// units).
    pub generalization: f64,
    /// Standard error of `G(M)`: `σ / √(N − 1)`.
    pub generalization_se: f64,
    /// Specificity `S(M)`: mean distance of model samples to the nearest training shape (units).
    pub specificity: f64,
    /// Standard error of `S(M)`: `σ / √K`, K samples.
    pub specificity_se: f64,
}

/// Options of [`model_measures`].
#[derive(Debug, Clone, PartialEq)]
pub struct MeasureOptions {
    /// Largest number of modes M evaluated (clamped to the model's modes). Default 10.
    pub max_modes: usize,
    /// Number K of random model shapes for specificity. Default 1000.
    pub specificity_samples: usize,
    /// Seed of the specificity sampler. Default 0.
    pub seed: u64,
}

impl Default for MeasureOptions {
    fn default() -> Self {
        MeasureOptions {
            max_modes: 10,
            specificity_samples: 1000,
            seed: 0,
        }
    }
}

/// Compactness, generalization and specificity with their standard errors for M = 1 ..= max
/// modes (see the [module documentation](self)), `shapes` already aligned.
///
/// Errors (`InvalidInput`): fewer than 3 shapes (leave-one-out needs models of at least 2),
/// shapes that do not vary, `max_modes` 0, fewer than 2 specificity samples, and the input errors
/// of [`pca`].
pub fn model_measures(
    shapes: &[Vec<DVec3>],
    options: &MeasureOptions,
) -> Result<Vec<ModelMeasure>> {
    if shapes.len() < 3 {
        return Err(Error::invalid_input(format!(
            "model measures need at least 3 shapes (leave-one-out models of 2 or more); the \
             cohort has {}",
            shapes.len()
        )));
    }
    if options.max_modes == 0 {
        return Err(Error::invalid_input(
            "model measures: max_modes must be at least 1",
        ));
    }
    if options.specificity_samples < 2 {
        return Err(Error::invalid_input(format!(
            "model measures: specificity needs at least 2 samples for its standard error, got {}",
            options.specificity_samples
        )));
    }
    let model = pca(shapes)?;
    if model.n_modes() == 0 {
        return Err(Error::invalid_input(
            "model measures: the shapes do not vary (all identical after alignment); there is no \
             mode to evaluate",
        ));
    }
    let n = shapes.len();
    let m_max = options.max_modes.min(model.n_modes());

    // Leave one out: errors[i][M-1].
    let loo: Vec<Result<Vec<f64>>> = (0..n)
        .into_par_iter()
        .map(|i| {
            let others: Vec<Vec<DVec3>> = shapes
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(_, s)| s.clone())
                .collect();
            let sub = pca(&others)?;
            let b = sub.project(&shapes[i]);
            let mut y = sub.mean.clone();
            let mut errors = Vec::with_capacity(m_max);
            for m in 0..m_max {
                if let (Some(bm), Some(w)) = (b.get(m), sub.modes.get(m)) {
                    for (yv, &wv) in y.iter_mut().zip(w) {
                        *yv += *bm * wv;
                    }
                }
                errors.push(mean_vertex_distance(&y, &shapes[i]));
            }
            Ok(errors)
        })
        .collect();
    let loo: Vec<Vec<f64>> = loo.into_iter().collect::<Result<_>>()?;

    // Specificity: distances[j][M-1].
    let coefficients =
        specificity_coefficients(&model, m_max, options.specificity_samples, options.seed);
    let spec: Vec<Vec<f64>> = coefficients
        .par_iter()
        .map(|b| {
            let mut y = model.mean.clone();
            let mut d = Vec::with_capacity(m_max);
            for (bm, w) in b.iter().zip(&model.modes) {
                for (yv, &wv) in y.iter_mut().zip(w) {
                    *yv += *bm * wv;
                }
                let nearest = shapes
                    .iter()
                    .map(|x| mean_vertex_distance(&y, x))
                    .fold(f64::INFINITY, f64::min);
                d.push(nearest);
            }
            d
        })
        .collect();

    let root = (2.0 / n as f64).sqrt();
    let mut out = Vec::with_capacity(m_max);
    let mut compactness = 0.0;
    for m in 0..m_max {
        compactness += model.variances[m];
        let (g, g_sd) = mean_sd(loo.iter().map(|e| e[m]));
        let (s, s_sd) = mean_sd(spec.iter().map(|d| d[m]));
        out.push(ModelMeasure {
            modes: m + 1,
            compactness,
            compactness_fraction: compactness / model.total_variance,
            compactness_se: root * compactness,
            generalization: g,
            generalization_se: g_sd / ((n - 1) as f64).sqrt(),
            specificity: s,
            specificity_se: s_sd / (spec.len() as f64).sqrt(),
        });
    }
    Ok(out)
}

/// The specificity sampler: `samples` coefficient vectors of the first `n_modes` modes (clamped
/// to the model's), `b_jm = √λ_m z_jm` with `z_jm` standard normal from ChaCha8 seeded with `seed`,
/// stream `j` (so each row is independent of the thread count and of the number of samples).
/// Indexed `[sample][mode]`.
pub fn specificity_coefficients(
    pca: &Pca,
    n_modes: usize,
    samples: usize,
    seed: u64,
) -> Vec<Vec<f64>> {
    let m = n_modes.min(pca.n_modes());
    let sd: Vec<f64> = pca.variances[..m].iter().map(|v| v.sqrt()).collect();
    (0..samples)
        .into_par_iter()
        .map(|j| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(j as u64);
            sd.iter()
                .map(|s| {
                    let z: f64 = StandardNormal.sample(&mut rng);
                    s * z
                })
                .collect()
        })
        .collect()
}

/// Mean vertex distance `(1/V) Σ_v |a_v − b_v|` between corresponded shapes.
///
/// # Panics
/// If the shapes have different vertex counts.
pub fn mean_vertex_distance(a: &[DVec3], b: &[DVec3]) -> f64 {
    assert_eq!(a.len(), b.len(), "shapes of different vertex counts");
    a.iter().zip(b).map(|(p, q)| p.distance(*q)).sum::<f64>() / a.len() as f64
}

/// Mean and sample standard deviation (N − 1 denominator).
fn mean_sd(values: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let k = values.clone().count() as f64;
    let mean = values.clone().sum::<f64>() / k;
    let var = values.map(|x| (x - mean) * (x - mean)).sum::<f64>() / (k - 1.0);
    (mean, var.sqrt())
}
