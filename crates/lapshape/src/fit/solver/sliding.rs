//! The sliding data term ([`super::NormalSystem::set_planes`]): Eq. (2) with a constrained
//! vertex's residual split along and across its normal,
//!
//! ```text
//! E(X) = α² ‖L X − L V_ref‖² + Σᵢ sᵢ [ (nᵢ·(xᵢ − Cᵢ))² + γ ‖(I − nᵢnᵢᵀ)(xᵢ − Cᵢ)‖² ] + μ ‖X − V_cur‖²
//! ```
//!
//! γ = 1 is the paper's point-to-point term; below 1 the vertex is held on the tangent plane
//! through its boundary point Cᵢ (nᵢ the search direction) and slides on it where the
//! differential coordinates ask: the point-to-plane term of ICP (Chen & Medioni, *Object
//! modelling by registration of multiple range images*, IVC 1992), here inside the Laplacian
//! system. Each vertex's block nᵢnᵢᵀ couples the three coordinates, so the normal equations
//!
//! ```text
//! A X = α² LᵀL V_ref + Σᵢ sᵢ Dᵢ Cᵢ + μ V_cur,   A = α² LᵀL ⊗ I₃ + Σᵢ sᵢ Dᵢ + μI,
//! Dᵢ = γ I + (1 − γ) nᵢnᵢᵀ
//! ```
//!
//! are no longer three systems with one matrix. They are solved by preconditioned conjugate
//! gradients on the 3n unknowns, started at the point-to-point solution and preconditioned by
//! the point-to-point matrix P = α² LᵀL + S + μI, which the backend already factors (or
//! approximates, matrix-free): P − A = Σᵢ sᵢ (1 − γ)(I − nᵢnᵢᵀ) ⪰ 0, so the spectrum of P⁻¹A
//! lies in (0, 1] and the iteration only has to recover the tangential freedom. The update
//! direction uses the flexible (Polak–Ribière) β, robust to an inexact P⁻¹. Sums run in index
//! order: the result is the same for any thread count.

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

use glam::DVec3;

use super::strategy::TIKHONOV_MU;
use crate::error::Result;

/// The point-to-point system the sliding term is preconditioned by: P = α² LᵀL + S + μI of the
/// same iteration, as the backend solves it.
pub(super) trait PointToPoint {
    /// LᵀL·x.
    fn ltl_apply(&self, x: &[DVec3]) -> Vec<DVec3>;
    /// P⁻¹ r (the matrix-free backend to a relative residual of [`INNER_RELATIVE`]).
    fn solve(&mut self, r: Vec<DVec3>) -> Result<Vec<DVec3>>;
}

/// The tangent planes of one iteration's data term.
pub(super) struct Planes {
    /// γ in [0, 1).
    pub gamma: f64,
    /// The unit search direction nᵢ of each vertex.
    pub normals: Vec<DVec3>,
    /// Conjugate-gradient steps at most ([`SLIDING_MAX_ITERATIONS`]).
    pub max_iterations: usize,
    /// Residual reduction that also stops the iteration ([`SLIDING_RELATIVE`]).
    pub relative: f64,
}

/// Conjugate-gradient steps per solve at most.
pub const SLIDING_MAX_ITERATIONS: usize = 3;
/// The iteration also stops when the residual's norm has fallen to this fraction of its value
/// at the point-to-point solution.
pub const SLIDING_RELATIVE: f64 = 1e-3;
/// Relative residual of the matrix-free backend's inner solves of P.
pub const INNER_RELATIVE: f64 = 1e-3;

impl Planes {
    /// sᵢ Dᵢ x.
    #[inline]
    fn data(&self, i: usize, s: f64, x: DVec3) -> DVec3 {
        if s == 0.0 {
            return DVec3::ZERO;
        }
        let n = self.normals[i];
        (x * self.gamma + n * (n.dot(x) * (1.0 - self.gamma))) * s
    }
}

fn dot(a: &[DVec3], b: &[DVec3]) -> f64 {
    let mut acc = 0.0;
    for i in 0..a.len() {
        acc += a[i].dot(b[i]);
    }
    acc
}

/// Improve `x` (the point-to-point solution of the same iteration) towards the minimiser of
/// the sliding energy (module docs).
#[allow(clippy::too_many_arguments)]
pub(super) fn solve(
    p2p: &mut impl PointToPoint,
    planes: &Planes,
    alpha: f64,
    s: &[f64],
    c: &[DVec3],
    ltl_vref: &[DVec3],
    v_cur: &[DVec3],
    x: &mut [DVec3],
) -> Result<()> {
    let n = s.len();
    let a2 = alpha * alpha;
    // A·v.
    let apply = |l: Vec<DVec3>, v: &[DVec3]| -> Vec<DVec3> {
        (0..n)
            .map(|i| l[i] * a2 + planes.data(i, s[i], v[i]) + v[i] * TIKHONOV_MU)
            .collect()
    };
    let ax = apply(p2p.ltl_apply(x), x);
    let mut r: Vec<DVec3> = (0..n)
        .map(|i| ltl_vref[i] * a2 + planes.data(i, s[i], c[i]) + v_cur[i] * TIKHONOV_MU - ax[i])
        .collect();
    let r0 = dot(&r, &r);
    if r0.is_nan() || r0 <= 0.0 {
        return Ok(());
    }
    let limit = planes.relative * planes.relative * r0;
    let mut z = p2p.solve(r.clone())?;
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    for k in 0..planes.max_iterations {
        if rz.is_nan() || rz <= 0.0 {
            break;
        }
        let q = apply(p2p.ltl_apply(&p), &p);
        let pq = dot(&p, &q);
        if pq.is_nan() || pq <= 0.0 {
            break;
        }
        let step = rz / pq;
        for i in 0..n {
            x[i] += p[i] * step;
            r[i] -= q[i] * step;
        }
        // The last step needs no new direction: its preconditioned residual would go unused
        // (one solve of P fewer per sliding solve, the same result).
        if dot(&r, &r) <= limit || k + 1 == planes.max_iterations {
            break;
        }
        let z_new = p2p.solve(r.clone())?;
        let rz_new = dot(&r, &z_new);
        let beta = (rz_new - dot(&r, &z)) / rz;
        rz = rz_new;
        z = z_new;
        for i in 0..n {
            p[i] = z[i] + p[i] * beta;
        }
    }
    Ok(())
}
