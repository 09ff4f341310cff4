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

use faer::Mat;

use crate::linalg::{dot, eigen_descending};
use crate::pca::{centred_rows, gram, pca, rank, squared_norm, Pca};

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
    let loo = leave_one_out_errors(shapes, m_max)?;

    // Specificity: distances[j][M-1].
    let coefficients =
        specificity_coefficients(&model, m_max, options.specificity_samples, options.seed);
    let training: Vec<Planar> = shapes.iter().map(|s| Planar::new(s)).collect();
    let modes: Vec<Planar> = model.modes.iter().map(|w| Planar::new(w)).collect();
    let spec: Vec<Vec<f64>> = coefficients
        .par_iter()
        .map(|b| {
            let mut y = Planar::new(&model.mean);
            let mut d = Vec::with_capacity(m_max);
            let mut first = 0;
            for (&bm, w) in b.iter().zip(&modes) {
                y.add_scaled(bm, w);
                let (nearest, which) = y.nearest(&training, first);
                first = which;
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

/// Leave-one-out reconstruction errors `[i][M − 1]`, M = 1 ..= `m_max`: the model of the shapes
/// other than `i` reconstructs shape `i` with M modes (all of its modes when it has fewer).
///
/// Each of the N − 1 models is the one [`pca`] builds from the other shapes, obtained without
/// recomputing inner products: with `z_j = x_j − x̄` and `K_jl = z_j · z_l` (once, N × N), the
/// others' mean is `μ = (1/m) Σ_{j≠i} z_j` (m = N − 1) and their centred Gram matrix is
/// `G_jl = K_jl − a_j − a_l + c` with `a_j = (1/m) Σ_{l≠i} K_jl`, `c = (1/m) Σ_{j≠i} a_j`.
/// With `G = U Λ Uᵀ` and `q_j = (z_i − μ) · (z_j − μ)` (from K as well), the projection of
/// `z_i − μ` on the first M modes is `Σ_j γ_j (z_j − μ)`, `γ_j = Σ_{k≤M} U_jk (U_k · q) / Λ_k`, so the
/// residual is `z_i − Σ_{j≠i} (γ_j + (1 − Σγ)/m) z_j`: one pass over the data per M.
fn leave_one_out_errors(shapes: &[Vec<DVec3>], m_max: usize) -> Result<Vec<Vec<f64>>> {
    let n = shapes.len();
    let (_, z) = centred_rows(shapes);
    let k = gram(&z);
    let norms: Vec<f64> = shapes
        .iter()
        .map(|s| squared_norm(std::slice::from_ref(s)))
        .collect();
    let dim = z[0].len();
    (0..n)
        .into_par_iter()
        .map(|i| {
            let others: Vec<usize> = (0..n).filter(|&j| j != i).collect();
            let m = others.len();
            let mf = m as f64;
            let a: Vec<f64> = (0..n)
                .map(|j| others.iter().map(|&l| k[(j, l)]).sum::<f64>() / mf)
                .collect();
            let c = others.iter().map(|&j| a[j]).sum::<f64>() / mf;
            let g = Mat::from_fn(m, m, |p, q| {
                let (j, l) = (others[p], others[q]);
                k[(j, l)] - a[j] - a[l] + c
            });
            let (lambda, u) =
                eigen_descending(&g, "eigen-decomposition of a leave-one-out Gram matrix")?;
            let keep = rank(&lambda, m, others.iter().map(|&j| norms[j]).sum()).min(m_max);
            let q: Vec<f64> = others
                .iter()
                .map(|&j| k[(i, j)] - a[i] - a[j] + c)
                .collect();
            let mut gamma = vec![0.0; m];
            let mut residual = vec![0.0; dim];
            let mut errors = Vec::with_capacity(m_max);
            for mode in 0..m_max {
                if mode < keep {
                    let t = dot(&u[mode], &q) / lambda[mode];
                    for (gj, &ujk) in gamma.iter_mut().zip(&u[mode]) {
                        *gj += ujk * t;
                    }
                } else if mode > 0 {
                    // No further mode: the reconstruction stays that of all the model's modes.
                    errors.push(errors[mode - 1]);
                    continue;
                }
                let rest = (1.0 - gamma.iter().sum::<f64>()) / mf;
                residual.copy_from_slice(&z[i]);
                for (&j, &gj) in others.iter().zip(&gamma) {
                    let alpha = gj + rest;
                    for (r, &x) in residual.iter_mut().zip(&z[j]) {
                        *r -= alpha * x;
                    }
                }
                let d = residual
                    .chunks_exact(3)
                    .map(|r| (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt())
                    .sum::<f64>()
                    / (dim / 3) as f64;
                errors.push(d);
            }
            Ok(errors)
        })
        .collect()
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

/// A shape as three coordinate arrays, for fast (vectorisable) distance sums.
struct Planar([Vec<f64>; 3]);

/// Vertices summed per block before the early exit of [`Planar::nearest`] is checked.
const BLOCK: usize = 256;

impl Planar {
    fn new(s: &[DVec3]) -> Self {
        Planar([
            s.iter().map(|p| p.x).collect(),
            s.iter().map(|p| p.y).collect(),
            s.iter().map(|p| p.z).collect(),
        ])
    }

    fn add_scaled(&mut self, c: f64, w: &Planar) {
        for (a, b) in self.0.iter_mut().zip(&w.0) {
            for (x, &y) in a.iter_mut().zip(b) {
                *x += c * y;
            }
        }
    }

    /// `Σ_v |a_v − b_v|` in blocks of [`BLOCK`] vertices, or `None` as soon as a partial sum
    /// reaches `bound`.
    fn distance_sum(&self, other: &Planar, bound: f64) -> Option<f64> {
        let [ax, ay, az] = &self.0;
        let [bx, by, bz] = &other.0;
        let mut total = 0.0;
        let nv = ax.len();
        let mut start = 0;
        while start < nv {
            let end = (start + BLOCK).min(nv);
            let mut block = 0.0;
            for v in start..end {
                let (dx, dy, dz) = (ax[v] - bx[v], ay[v] - by[v], az[v] - bz[v]);
                block += (dx * dx + dy * dy + dz * dz).sqrt();
            }
            total += block;
            if total >= bound {
                return None;
            }
            start = end;
        }
        Some(total)
    }

    /// The smallest mean vertex distance to `shapes` and its index, trying `first` first (the
    /// nearest of the previous number of modes, a good bound for the early exit). Every sum is
    /// computed in the same order whatever is skipped, so the result is the exact minimum.
    fn nearest(&self, shapes: &[Planar], first: usize) -> (f64, usize) {
        let mut best = f64::INFINITY;
        let mut which = first;
        let order = std::iter::once(first).chain((0..shapes.len()).filter(|&i| i != first));
        for i in order {
            if let Some(d) = self.distance_sum(&shapes[i], best) {
                if d < best {
                    best = d;
                    which = i;
                }
            }
        }
        (best / self.0[0].len() as f64, which)
    }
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
