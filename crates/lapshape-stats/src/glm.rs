//! The general linear model at every vertex, Y = Xβ + ε, and its test statistics.
//!
//! A contrast C (q × p) is tested by partitioning the design (Winkler et al. 2014, appendix A):
//! with D = (XᵀX)⁻¹, the columns G = X D Cᵀ span the effect of interest and are orthogonal to
//! the reduced model X·null(C), whose orthonormal basis is Q_z; Q_x is an orthonormal basis of
//! span(G). For any response y (n values at one vertex):
//! - the extra sum of squares of the hypothesis is |Q_xᵀ y|², the residual sum of squares
//!   RSS = |y|² − |Q_zᵀ y|² − |Q_xᵀ y|², with ν = n − p degrees of freedom;
//! - q = 1: t = q_xᵀy / √(RSS/ν), with q_x = g/|g| so that the estimate is cᵀβ̂ = |g| q_xᵀ y and t
//!   has its sign; q > 1: F = (|Q_xᵀy|²/q) / (RSS/ν).
//!
//! For a 3-vector response Y (n × 3 at a vertex), with B_x = Q_xᵀY (q × 3), the residual SSCP
//! E = YᵀY − Y ᵀQ_zQ_zᵀY − B_xᵀB_x and the hypothesis SSCP H = B_xᵀB_x:
//! - q = 1: Hotelling's T² = ν b_xᵀ E⁻¹ b_x, and (ν − 2)/(3ν) T² ~ F(3, ν − 2);
//! - q > 1: Pillai's trace V = tr(H (H + E)⁻¹) with its F approximation (Pillai 1955; the
//!   F of Muller & Peterson 1984): s = min(3, q), m = (|3 − q| − 1)/2, k = (ν − 4)/2,
//!   F = (2k + s + 1)/(2m + s + 1) · V/(s − V) on s(2m + s + 1), s(2k + s + 1) degrees of freedom.

use glam::{DMat3, DVec3};
use lapshape::error::{Error, ErrorKind, Result};
use statrs::distribution::{ContinuousCDF, FisherSnedecor, StudentsT};

use crate::design::{Contrast, Design};
use crate::linalg::{dot, orthonormal_basis};

/// A contrast's partition of the design.
#[derive(Debug, Clone)]
pub struct Partition {
    /// Orthonormal basis of the reduced (nuisance) model, p − q vectors of length n.
    pub qz: Vec<Vec<f64>>,
    /// Orthonormal basis of the effect of interest, q vectors of length n.
    pub qx: Vec<Vec<f64>>,
    /// Residual degrees of freedom ν = n − p.
    pub nu: usize,
    /// For q = 1: |g|, so that cᵀβ̂ = |g| q_xᵀ y.
    pub effect_scale: f64,
}

impl Partition {
    /// Partition `design` for `contrast`.
    pub fn new(design: &Design, contrast: &Contrast) -> Result<Self> {
        let (n, p) = (design.n, design.p());
        if contrast.rows.iter().any(|r| r.len() != p) {
            return Err(Error::invalid_input(format!(
                "contrast `{}` has rows of the wrong length for the {p} design columns",
                contrast.name
            )));
        }
        let d = inverse_gram(design)?;
        // G = X D Cᵀ: one n-vector per contrast row.
        let g: Vec<Vec<f64>> = contrast
            .rows
            .iter()
            .map(|c| {
                let dc: Vec<f64> = (0..p)
                    .map(|a| (0..p).map(|b| d[a * p + b] * c[b]).sum())
                    .collect();
                (0..n)
                    .map(|i| (0..p).map(|j| design.x[i * p + j] * dc[j]).sum())
                    .collect()
            })
            .collect();
        let qx = orthonormal_basis(&g, &[]);
        if qx.len() != contrast.rank() {
            return Err(Error::invalid_input(format!(
                "contrast `{}` is not estimable: its rows are dependent in this design",
                contrast.name
            )));
        }
        let cols: Vec<Vec<f64>> = (0..p).map(|j| design.column(j)).collect();
        let qz = orthonormal_basis(&cols, &qx);
        if qz.len() + qx.len() != p {
            return Err(Error::new(
                ErrorKind::Numerical,
                format!(
                    "the partition of the design for contrast `{}` lost rank ({} + {} of {p} columns)",
                    contrast.name,
                    qz.len(),
                    qx.len()
                ),
            ));
        }
        let effect_scale = if contrast.rank() == 1 {
            dot(&g[0], &g[0]).sqrt()
        } else {
            f64::NAN
        };
        Ok(Partition {
            qz,
            qx,
            nu: n - p,
            effect_scale,
        })
    }

    /// Numerator degrees of freedom q.
    pub fn q(&self) -> usize {
        self.qx.len()
    }
}

/// (XᵀX)⁻¹, p × p row-major, by Gauss–Jordan elimination with partial pivoting.
fn inverse_gram(design: &Design) -> Result<Vec<f64>> {
    let (n, p) = (design.n, design.p());
    let mut a = vec![0.0; p * p];
    for i in 0..n {
        let row = &design.x[i * p..(i + 1) * p];
        for j in 0..p {
            for k in 0..p {
                a[j * p + k] += row[j] * row[k];
            }
        }
    }
    let mut inv = vec![0.0; p * p];
    for j in 0..p {
        inv[j * p + j] = 1.0;
    }
    let scale = (0..p).map(|j| a[j * p + j]).fold(0.0f64, f64::max);
    for col in 0..p {
        let piv = (col..p)
            .max_by(|&r, &s| a[r * p + col].abs().total_cmp(&a[s * p + col].abs()))
            .expect("non-empty range");
        if a[piv * p + col].abs() <= 1e-12 * scale {
            return Err(Error::invalid_input(format!(
                "the design of \"{}\" is singular",
                design.formula
            )));
        }
        for k in 0..p {
            a.swap(col * p + k, piv * p + k);
            inv.swap(col * p + k, piv * p + k);
        }
        let d = a[col * p + col];
        for k in 0..p {
            a[col * p + k] /= d;
            inv[col * p + k] /= d;
        }
        for r in 0..p {
            if r != col {
                let f = a[r * p + col];
                if f != 0.0 {
                    for k in 0..p {
                        a[r * p + k] -= f * a[col * p + k];
                        inv[r * p + k] -= f * inv[col * p + k];
                    }
                }
            }
        }
    }
    Ok(inv)
}

/// What is measured at each vertex.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Response {
    /// The signed displacement along the mean shape's outward normal (mm): t or F.
    Normal,
    /// The 3-D displacement vector (mm): Hotelling's T² or Pillai's F.
    Vector,
}

impl Response {
    /// Values per vertex.
    pub fn dim(self) -> usize {
        match self {
            Response::Normal => 1,
            Response::Vector => 3,
        }
    }

    /// Short name used in output names.
    pub fn as_str(self) -> &'static str {
        match self {
            Response::Normal => "normal",
            Response::Vector => "vector",
        }
    }
}

/// The statistic a (response, contrast rank) pair gives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Statistic {
    /// Student's t (ν), two-sided.
    T,
    /// F (q, ν).
    F,
    /// Hotelling's T²; (ν − 2)/(3ν) T² ~ F(3, ν − 2).
    T2,
    /// Pillai's trace as its F approximation.
    PillaiF,
}

impl Statistic {
    /// The statistic of `response` for a contrast of rank `q`.
    pub fn of(response: Response, q: usize) -> Self {
        match (response, q) {
            (Response::Normal, 1) => Statistic::T,
            (Response::Normal, _) => Statistic::F,
            (Response::Vector, 1) => Statistic::T2,
            (Response::Vector, _) => Statistic::PillaiF,
        }
    }

    /// Short name used in output array names.
    pub fn as_str(self) -> &'static str {
        match self {
            Statistic::T => "t",
            Statistic::F => "F",
            Statistic::T2 => "T2",
            Statistic::PillaiF => "pillai_F",
        }
    }

    /// Whether the statistic is signed (and tested two-sided by its absolute value).
    pub fn signed(self) -> bool {
        self == Statistic::T
    }

    /// The F degrees of freedom of the statistic's parametric distribution (t: (1, ν) of t²).
    fn f_dofs(self, q: usize, nu: usize) -> (f64, f64) {
        let (q, nu) = (q as f64, nu as f64);
        match self {
            Statistic::T => (1.0, nu),
            Statistic::F => (q, nu),
            Statistic::T2 => (3.0, nu - 2.0),
            Statistic::PillaiF => {
                let s = q.min(3.0);
                let m = ((3.0 - q).abs() - 1.0) / 2.0;
                let k = (nu - 4.0) / 2.0;
                (s * (2.0 * m + s + 1.0), s * (2.0 * k + s + 1.0))
            }
        }
    }

    /// The statistic's value as an F value of [`Self::f_dofs`].
    fn as_f(self, x: f64, nu: usize) -> f64 {
        match self {
            Statistic::T => x * x,
            Statistic::T2 => x * (nu as f64 - 2.0) / (3.0 * nu as f64),
            _ => x,
        }
    }

    /// The parametric p-value of `x` (two-sided for t).
    pub fn p_value(self, x: f64, q: usize, nu: usize) -> f64 {
        if !x.is_finite() {
            return if x.is_nan() { 1.0 } else { 0.0 };
        }
        if self == Statistic::T {
            let dist = StudentsT::new(0.0, 1.0, nu as f64).expect("ν > 0");
            return (2.0 * dist.sf(x.abs())).min(1.0);
        }
        let (d1, d2) = self.f_dofs(q, nu);
        if d2 <= 0.0 {
            return f64::NAN;
        }
        let dist = FisherSnedecor::new(d1, d2).expect("positive degrees of freedom");
        dist.sf(self.as_f(x, nu).max(0.0))
    }

    /// The value whose parametric p-value is `p` (the cluster-forming threshold), as |t| for t.
    pub fn threshold(self, p: f64, q: usize, nu: usize) -> f64 {
        if self == Statistic::T {
            let dist = StudentsT::new(0.0, 1.0, nu as f64).expect("ν > 0");
            return dist.inverse_cdf(1.0 - p / 2.0);
        }
        let (d1, d2) = self.f_dofs(q, nu);
        let dist = FisherSnedecor::new(d1, d2.max(1.0)).expect("positive degrees of freedom");
        let f = dist.inverse_cdf(1.0 - p);
        match self {
            Statistic::T2 => f * 3.0 * nu as f64 / (nu as f64 - 2.0),
            _ => f,
        }
    }
}

/// The statistic at one vertex from the projections of its (permuted) residuals.
///
/// `bz`/`bx` are Q_zᵀy*/Q_xᵀy* (one row per basis vector, `dim` values each), `yty` the sum of
/// squares (`dim` = 1) or the SSCP matrix (`dim` = 3, row-major) of the residuals. Returns the
/// statistic and, for the vector response, 0 when the residual SSCP is singular.
#[inline]
pub fn vertex_statistic(
    stat: Statistic,
    bz: &[f64],
    bx: &[f64],
    yty: &[f64],
    q: usize,
    nu: usize,
) -> f64 {
    let nu_f = nu as f64;
    match stat {
        Statistic::T | Statistic::F => {
            let hyp: f64 = bx.iter().map(|b| b * b).sum();
            let rss = yty[0] - bz.iter().map(|b| b * b).sum::<f64>() - hyp;
            if rss <= 0.0 {
                return 0.0;
            }
            if stat == Statistic::T {
                bx[0] / (rss / nu_f).sqrt()
            } else {
                (hyp / q as f64) / (rss / nu_f)
            }
        }
        Statistic::T2 | Statistic::PillaiF => {
            let mut e = DMat3::from_cols_array(&[
                yty[0], yty[1], yty[2], yty[3], yty[4], yty[5], yty[6], yty[7], yty[8],
            ]);
            let mut h = DMat3::ZERO;
            for b in bz.chunks_exact(3) {
                let v = DVec3::new(b[0], b[1], b[2]);
                e -= outer(v, v);
            }
            for b in bx.chunks_exact(3) {
                let v = DVec3::new(b[0], b[1], b[2]);
                let o = outer(v, v);
                e -= o;
                h += o;
            }
            let tr = e.x_axis.x + e.y_axis.y + e.z_axis.z;
            let det = e.determinant();
            if det.is_nan() || det <= 1e-12 * tr * tr * tr {
                return 0.0;
            }
            if stat == Statistic::T2 {
                let b = DVec3::new(bx[0], bx[1], bx[2]);
                nu_f * b.dot(e.inverse() * b)
            } else {
                let t = h + e;
                let v = (h * t.inverse()).to_cols_array();
                let pillai = v[0] + v[4] + v[8];
                let qf = q as f64;
                let s = qf.min(3.0);
                let m = ((3.0 - qf).abs() - 1.0) / 2.0;
                let k = (nu_f - 4.0) / 2.0;
                if pillai >= s {
                    return f64::INFINITY;
                }
                (2.0 * k + s + 1.0) / (2.0 * m + s + 1.0) * pillai / (s - pillai)
            }
        }
    }
}

#[inline]
fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}
