//! The statistical shape model: principal component analysis of aligned corresponded shapes
//! (the point distribution model of Cootes et al. 1995).
//!
//! Every shape `x_i` (V vertices) is a vector in R^{3V} (`[x_0, y_0, z_0, x_1, …]`). With the mean
//! `x̄ = (1/N) Σ_i x_i` and the centred N × 3V data matrix `X` (rows `x_i − x̄`), the thin SVD
//! `X = U S Wᵀ` gives
//!
//! ```text
//! modes      w_k (columns of W, orthonormal in R^{3V}),
//! variances  λ_k = s_k² / (N − 1)   (descending; the eigenvalues of the sample covariance),
//! scores     b_ik = (x_i − x̄) · w_k = U_ik s_k.
//! ```
//!
//! Two constructions are offered: [`pca`] works on the N × N Gram matrix `G = X Xᵀ = U S² Uᵀ`
//! when the coordinates outnumber the subjects (3V > N; then `w_k = Xᵀ u_k / s_k`), else on the
//! direct SVD; [`pca_direct`] always takes the thin SVD of `X`. Both keep the modes with
//! `λ_k > 10⁻¹² λ_1` and `s_k² > 10⁻²⁰ Σ_i |x_i|²` (above the round-off of centring), at most N − 1 (centring removes one dimension), and sign each mode so that
//! its largest-magnitude coordinate is positive. All linear algebra runs sequentially (faer,
//! `Par::Seq`), so results do not depend on the thread count.
//!
//! Reference: Cootes T.F., Taylor C.J., Cooper D.H., Graham J. (1995), Active shape models —
//! their training and application, Computer Vision and Image Understanding 61(1):38–59.

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::svd::{svd, svd_scratch, ComputeSvdVectors};
use faer::{Mat, Par};
use glam::DVec3;
use lapshape::error::{Error, ErrorKind, Result};
use rayon::prelude::*;

use crate::gpa::check_shapes;
use crate::linalg::dot;

/// Modes below this fraction of the first variance are dropped (numerically zero).
const RELATIVE_RANK_TOLERANCE: f64 = 1e-12;
/// Modes whose squared singular value is below this fraction of the shapes' squared norm
/// `Σ_i |x_i|²` are dropped: the round-off of centring (identical shapes give no mode).
const ABSOLUTE_RANK_TOLERANCE: f64 = 1e-20;

/// A statistical shape model (see the [module documentation](self)).
#[derive(Debug, Clone, PartialEq)]
pub struct Pca {
    /// Mean shape `x̄`.
    pub mean: Vec<DVec3>,
    /// Variances `λ_k = s_k² / (N − 1)` of the modes, descending (units²: mm²).
    pub variances: Vec<f64>,
    /// Modes `w_k`, orthonormal in R^{3V}, as per-vertex displacement directions.
    pub modes: Vec<Vec<DVec3>>,
    /// Scores `b_ik = (x_i − x̄) · w_k`, indexed `[subject][mode]`.
    pub scores: Vec<Vec<f64>>,
    /// Total variance `Σ_i |x_i − x̄|² / (N − 1)` (the trace of the sample covariance, including
    /// the numerically zero modes that were dropped).
    pub total_variance: f64,
    /// Number of training shapes N.
    pub n_subjects: usize,
}

impl Pca {
    /// Number of modes kept.
    pub fn n_modes(&self) -> usize {
        self.modes.len()
    }

    /// The shape at `k_sigma` standard deviations along `mode`: `x̄ + k √λ_mode w_mode`.
    ///
    /// # Panics
    /// If `mode >= self.n_modes()`.
    pub fn shape_at(&self, mode: usize, k_sigma: f64) -> Vec<DVec3> {
        let a = k_sigma * self.variances[mode].sqrt();
        self.mean
            .iter()
            .zip(&self.modes[mode])
            .map(|(&m, &w)| m + a * w)
            .collect()
    }

    /// Scores of any shape in correspondence with the model: `b_k = (x − x̄) · w_k`, all modes.
    ///
    /// # Panics
    /// If `shape` does not have the model's vertex count.
    pub fn project(&self, shape: &[DVec3]) -> Vec<f64> {
        assert_eq!(
            shape.len(),
            self.mean.len(),
            "shape and model vertex counts differ"
        );
        self.modes
            .iter()
            .map(|w| {
                shape
                    .iter()
                    .zip(&self.mean)
                    .zip(w)
                    .map(|((&x, &m), &wv)| (x - m).dot(wv))
                    .sum()
            })
            .collect()
    }

    /// The model's reconstruction of `shape` with its first `n_modes` modes (all modes when
    /// `n_modes` exceeds them): `x̄ + Σ_{k<M} ((x − x̄) · w_k) w_k`.
    ///
    /// # Panics
    /// If `shape` does not have the model's vertex count.
    pub fn reconstruct(&self, shape: &[DVec3], n_modes: usize) -> Vec<DVec3> {
        let b = self.project(shape);
        self.synthesize(&b[..n_modes.min(b.len())])
    }

    /// The shape `x̄ + Σ_k b_k w_k` for coefficients `b` of the first `b.len()` modes.
    ///
    /// # Panics
    /// If `b` has more entries than the model has modes.
    pub fn synthesize(&self, b: &[f64]) -> Vec<DVec3> {
        let mut y = self.mean.clone();
        for (bk, w) in b.iter().zip(&self.modes[..b.len()]) {
            for (yv, &wv) in y.iter_mut().zip(w) {
                *yv += *bk * wv;
            }
        }
        y
    }
}

/// The shape model of `shapes` (aligned, e.g. by [`crate::gpa::gpa`]): eigen-decomposition of the
/// N × N Gram matrix `X Xᵀ` when 3V > N, else the thin SVD of `X` ([`pca_direct`]).
///
/// Errors (`InvalidInput`): fewer than 2 shapes, fewer than 3 vertices, different vertex counts,
/// non-finite coordinates; `Numerical`: the decomposition failed.
pub fn pca(shapes: &[Vec<DVec3>]) -> Result<Pca> {
    let (n, nv) = check_model_input(shapes)?;
    if 3 * nv <= n {
        return pca_direct(shapes);
    }
    let (mean, x) = centred_rows(shapes);
    let total_ss: f64 = x.iter().map(|r| dot(r, r)).sum();
    let g = gram(&x);
    let (s2, ucols) =
        crate::linalg::eigen_descending(&g, "eigen-decomposition of the Gram matrix")?;
    let keep = rank(&s2, n, squared_norm(shapes));
    let dim = 3 * nv;
    // Each mode is one sequential sum (the same for any thread count).
    let flipped: Vec<(Vec<f64>, f64)> = (0..keep)
        .into_par_iter()
        .map(|k| {
            let sk = s2[k].sqrt();
            let mut w = combine(&x, &ucols[k], 1.0 / sk, dim);
            let sign = if flip(&w) { -1.0 } else { 1.0 };
            if sign < 0.0 {
                w.iter_mut().for_each(|v| *v = -*v);
            }
            (w, sign)
        })
        .collect();
    let mut modes = Vec::with_capacity(keep);
    let mut scores = vec![Vec::with_capacity(keep); n];
    for (k, (w, sign)) in flipped.into_iter().enumerate() {
        let sk = s2[k].sqrt();
        for (i, si) in scores.iter_mut().enumerate() {
            si.push(sign * ucols[k][i] * sk);
        }
        modes.push(w);
    }
    Ok(assemble(mean, &s2[..keep], modes, scores, total_ss, n))
}

/// The shape model of `shapes` by the thin SVD of the centred N × 3V data matrix (the second
/// construction; see [`pca`]).
///
/// Errors as [`pca`].
pub fn pca_direct(shapes: &[Vec<DVec3>]) -> Result<Pca> {
    let (n, nv) = check_model_input(shapes)?;
    let (mean, x) = centred_rows(shapes);
    let total_ss: f64 = x.iter().map(|r| dot(r, r)).sum();
    let dim = 3 * nv;
    let xm = Mat::from_fn(n, dim, |i, d| x[i][d]);
    let size = n.min(dim);
    let mut s = Diag::<f64>::zeros(size);
    let mut u = Mat::<f64>::zeros(n, size);
    let mut v = Mat::<f64>::zeros(dim, size);
    let mut buf = MemBuffer::new(svd_scratch::<f64>(
        n,
        dim,
        ComputeSvdVectors::Thin,
        ComputeSvdVectors::Thin,
        Par::Seq,
        Default::default(),
    ));
    svd(
        xm.as_ref(),
        s.as_mut(),
        Some(u.as_mut()),
        Some(v.as_mut()),
        Par::Seq,
        MemStack::new(&mut buf),
        Default::default(),
    )
    .map_err(|e| numerical("SVD of the data matrix", e))?;
    let s2: Vec<f64> = (0..size).map(|k| s[k] * s[k]).collect();
    let keep = rank(&s2, n, squared_norm(shapes));
    let mut modes = Vec::with_capacity(keep);
    let mut scores = vec![Vec::with_capacity(keep); n];
    for k in 0..keep {
        let mut w: Vec<f64> = (0..dim).map(|d| v[(d, k)]).collect();
        let sign = if flip(&w) { -1.0 } else { 1.0 };
        if sign < 0.0 {
            w.iter_mut().for_each(|x| *x = -*x);
        }
        for (i, si) in scores.iter_mut().enumerate() {
            si.push(sign * u[(i, k)] * s[k]);
        }
        modes.push(w);
    }
    Ok(assemble(mean, &s2[..keep], modes, scores, total_ss, n))
}

fn check_model_input(shapes: &[Vec<DVec3>]) -> Result<(usize, usize)> {
    let (n, nv) = check_shapes(shapes, "the shape model (PCA)")?;
    if n < 2 {
        return Err(Error::invalid_input(
            "the shape model (PCA) needs at least 2 shapes; the cohort has 1",
        ));
    }
    Ok((n, nv))
}

fn numerical(what: &str, e: impl std::fmt::Debug) -> Error {
    Error::new(
        ErrorKind::Numerical,
        format!("{what} failed ({e:?}); check the shapes for extreme coordinates"),
    )
}

/// `Σ_i |x_i|²` over the shapes' (uncentred) coordinates.
pub(crate) fn squared_norm(shapes: &[Vec<DVec3>]) -> f64 {
    shapes
        .iter()
        .flat_map(|s| s.iter().map(|x| x.length_squared()))
        .sum()
}

/// Number of modes kept: `s_k² > 10⁻¹² s_1²` and `s_k² > 10⁻²⁰ Σ_i |x_i|²` (`scale`), at most
/// N − 1.
pub(crate) fn rank(s2: &[f64], n: usize, scale: f64) -> usize {
    let first = s2.first().copied().unwrap_or(0.0);
    let floor = (RELATIVE_RANK_TOLERANCE * first).max(ABSOLUTE_RANK_TOLERANCE * scale);
    s2.iter().take(n - 1).take_while(|&&v| v > floor).count()
}

/// Sign convention: the largest-magnitude coordinate (first of equals) positive.
fn flip(w: &[f64]) -> bool {
    let mut best = 0.0f64;
    let mut val = 0.0;
    for &x in w {
        if x.abs() > best {
            best = x.abs();
            val = x;
        }
    }
    val < 0.0
}

fn assemble(
    mean: Vec<DVec3>,
    s2: &[f64],
    modes: Vec<Vec<f64>>,
    scores: Vec<Vec<f64>>,
    total_ss: f64,
    n: usize,
) -> Pca {
    let dof = (n - 1) as f64;
    Pca {
        mean,
        variances: s2.iter().map(|v| v / dof).collect(),
        modes: modes
            .into_iter()
            .map(|w| {
                w.chunks_exact(3)
                    .map(|c| DVec3::new(c[0], c[1], c[2]))
                    .collect()
            })
            .collect(),
        scores,
        total_variance: total_ss / dof,
        n_subjects: n,
    }
}

/// The Gram matrix `G_ij = x_i · x_j` of rows (entries computed in parallel, each sequentially).
pub(crate) fn gram(x: &[Vec<f64>]) -> Mat<f64> {
    let n = x.len();
    let rows: Vec<Vec<f64>> = (0..n)
        .into_par_iter()
        .map(|i| (0..=i).map(|j| dot(&x[i], &x[j])).collect())
        .collect();
    let mut g = Mat::<f64>::zeros(n, n);
    for (i, row) in rows.iter().enumerate() {
        for (j, &d) in row.iter().enumerate() {
            g[(i, j)] = d;
            g[(j, i)] = d;
        }
    }
    g
}

/// `c Σ_i a_i x_i` over rows `x_i` of length `dim`.
pub(crate) fn combine(x: &[Vec<f64>], a: &[f64], c: f64, dim: usize) -> Vec<f64> {
    let mut w = vec![0.0; dim];
    for (xi, &ai) in x.iter().zip(a) {
        let f = c * ai;
        for (wd, &xd) in w.iter_mut().zip(xi) {
            *wd += f * xd;
        }
    }
    w
}

/// The mean shape and the centred rows `x_i − x̄` flattened to R^{3V}.
pub(crate) fn centred_rows(shapes: &[Vec<DVec3>]) -> (Vec<DVec3>, Vec<Vec<f64>>) {
    let mean = crate::gpa::mean_shape(shapes);
    let rows = shapes
        .iter()
        .map(|s| {
            s.iter()
                .zip(&mean)
                .flat_map(|(&x, &m)| (x - m).to_array())
                .collect()
        })
        .collect();
    (mean, rows)
}
