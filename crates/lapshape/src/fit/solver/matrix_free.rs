//! Matrix-free conjugate gradients for the normal equations of Eq. (3)
//! ([`super::SolveStrategy::MatrixFree`]).
//!
//! M = α² LᵀL + S + μI is never assembled: M·x is two passes over the uniform Laplacian of
//! Eq. (1), t = L·x and then α²·Lᵀt + (S + μ)x. For the uniform weights Lᵢᵢ = 1 and Lᵢⱼ = −wᵢ
//! (wᵢ = 1/dᵢ) over a symmetric neighbour relation (j ∈ N(i) ⇔ i ∈ N(j), true for N-rings of a
//! mesh), column j of L holds the same neighbours as row j, so
//!
//! ```text
//! (Lᵀt)ⱼ = Lⱼⱼ tⱼ − Σ_{i ∈ N(j)} wᵢ tᵢ
//! ```
//!
//! is a gather over row j as well: both passes write one output slot per vertex, so they run in
//! parallel with results independent of the thread count. The operator's storage is the
//! neighbour lists (u32) and two numbers per vertex, about 50 bytes per vertex for the 1-ring.
//!
//! The preconditioner is a zero-fill incomplete Cholesky factor of M on the pattern of LᵀL
//! (module `ic0`, ≈ 120 bytes per vertex in single precision, refactored whenever α or the constrained set changes),
//! with Jacobi, diag(M)ⱼ = α²(Lⱼⱼ² + Σ_{i∈N(j)} wᵢ²) + sⱼ + μ, where IC(0) fails. Measured on the
//! C2 phantom fit without affine refinement (8k vertices, 64 iterations, docs/fit.md): 2943 CG
//! iterations in all with IC(0) against 19420 with Jacobi (3.1× less wall time). A two-level
//! Jacobi with a Galerkin coarse correction on 64-vertex aggregates saved only 5 % of Jacobi's
//! iterations (piecewise-constant aggregates miss the smooth modes of the biharmonic LᵀL) and
//! was not kept.
//!
//! The iteration is the solver's one CG loop (module `cg`); its dot products are summed over
//! fixed chunks in index order, so every solve is bitwise reproducible.

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

use glam::DVec3;

use crate::error::{Error, ErrorKind, Result};
use crate::laplacian::{ltl_diagonal, Laplacian, UniformRows};

use super::cg::{self, each_chunk, Jacobi, Outcome, Stop, Sums, CHUNK};
use super::ic0::Ic0;
use super::strategy::{SolverStats, TIKHONOV_MU};

/// Below this many vertices every pass runs on the calling thread: a CG iteration of a small
/// mesh is tens of microseconds, and handing its six passes to the thread pool cost more than
/// the work (two context switches each; measured 0.75 ms per iteration at 3000 vertices). The
/// chunks and the reductions' order are the same either way, so the results are bitwise equal.
const PARALLEL_FROM: usize = 16_384;

/// The neighbour lists (`offsets`, `cols`) and weights of a [`MatrixFree`] as the rows of a
/// uniform Laplacian (borrowing its fields, not `self`, so the factor can be refreshed while it
/// is held).
struct Rows<'a> {
    offsets: &'a [u32],
    cols: &'a [u32],
    diag: &'a [f64],
    w: &'a [f64],
}

impl UniformRows for Rows<'_> {
    fn n(&self) -> usize {
        self.diag.len()
    }
    fn diag(&self, i: usize) -> f64 {
        self.diag[i]
    }
    fn weight(&self, i: usize) -> f64 {
        self.w[i]
    }
    fn neighbors(&self, i: usize) -> &[u32] {
        &self.cols[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }
}

/// The uniform Laplacian as neighbour lists and per-vertex weights, and the preconditioner.
pub(super) struct MatrixFree {
    n: usize,
    /// Row i's neighbours are `cols[offsets[i]..offsets[i + 1]]`.
    offsets: Vec<u32>,
    cols: Vec<u32>,
    /// Lᵢᵢ: 1, or 0 for a vertex without neighbours (an all-zero row).
    diag: Vec<f64>,
    /// wᵢ = −Lᵢⱼ for j ∈ N(i).
    w: Vec<f64>,
    /// Per-vertex Σ-part of diag(LᵀL): Lⱼⱼ² + Σ_{i∈N(j)} wᵢ².
    ltl_diag: Vec<f64>,
    /// The IC(0) preconditioner (`None`: Jacobi).
    ic: Option<Ic0>,
    /// Whether the passes run on the thread pool (n ≥ [`PARALLEL_FROM`]).
    par: bool,
    stats: SolverStats,
}

/// The preconditioner of the matrix-free solver.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum PreconditionerKind {
    /// diag(M)⁻¹ (kept for the comparison in the tests and docs/fit.md).
    #[cfg_attr(not(test), allow(dead_code))]
    Jacobi,
    /// Zero-fill incomplete Cholesky of M on LᵀL's pattern (module `ic0`), Jacobi where it
    /// fails.
    Ic0,
}

/// M = α² LᵀL + S + μI applied by the matrix-free passes.
struct Normal<'a> {
    mf: &'a MatrixFree,
    a2: f64,
    s: &'a [f64],
}

impl cg::Operator for Normal<'_> {
    fn apply(&self, x: &[DVec3], scratch: &mut [DVec3], y: &mut [DVec3]) {
        self.mf.matvec(self.a2, self.s, x, scratch, y);
    }
}

impl cg::Preconditioner for &Ic0 {
    fn apply(&mut self, r: &[DVec3], z: &mut [DVec3]) {
        Ic0::apply(self, r, z);
    }
}

impl MatrixFree {
    /// Take the neighbour structure of `lap`. Errors (Numerical) if `lap` is not a uniform
    /// Laplacian over a symmetric neighbour relation.
    pub fn new(lap: &Laplacian, pre: PreconditionerKind) -> Result<MatrixFree> {
        let n = lap.n();
        let mut offsets = Vec::with_capacity(n + 1);
        let mut cols = Vec::with_capacity(lap.nnz().saturating_sub(n));
        let mut diag = Vec::with_capacity(n);
        let mut w = Vec::with_capacity(n);
        offsets.push(0u32);
        let bad = |i: usize| {
            Error::new(
                ErrorKind::Numerical,
                format!(
                    "row {i} of the Laplacian is not a uniform Laplacian row; the matrix-free \
                     solver needs uniform weights over a symmetric neighbour relation"
                ),
            )
        };
        for i in 0..n {
            let (c, v) = lap.row(i);
            if c.first() != Some(&(i as u32)) {
                return Err(bad(i));
            }
            let d = v[0];
            let nb = &c[1..];
            let wi = if nb.is_empty() { 0.0 } else { -v[1] };
            if v[1..].iter().any(|&x| x != -wi) || (d != 0.0 && d != 1.0) {
                return Err(bad(i));
            }
            diag.push(d);
            w.push(wi);
            cols.extend_from_slice(nb);
            offsets.push(u32::try_from(cols.len()).map_err(|_| bad(i))?);
        }
        let mut mf = MatrixFree {
            n,
            offsets,
            cols,
            diag,
            w,
            ltl_diag: Vec::new(),
            ic: None,
            par: n >= PARALLEL_FROM,
            stats: SolverStats::default(),
        };
        for i in 0..n {
            for &j in mf.neighbors(i) {
                if mf.neighbors(j as usize).binary_search(&(i as u32)).is_err() {
                    return Err(bad(i));
                }
            }
        }
        mf.ltl_diag = ltl_diagonal(&mf.rows());
        if pre == PreconditionerKind::Ic0 {
            mf.ic = Some(Ic0::new(&mf.rows()));
        }
        Ok(mf)
    }

    /// Run the passes on the thread pool or on the calling thread, whatever the size (the
    /// results are bitwise the same; tests compare the two).
    #[cfg(test)]
    pub fn set_parallel(&mut self, on: bool) {
        self.par = on;
    }

    fn neighbors(&self, i: usize) -> &[u32] {
        &self.cols[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }

    /// The Laplacian's rows (borrowing the fields).
    fn rows(&self) -> Rows<'_> {
        Rows {
            offsets: &self.offsets,
            cols: &self.cols,
            diag: &self.diag,
            w: &self.w,
        }
    }

    /// Number of unknown vertices.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Work counters so far (CG solves, iterations, solves stopped by the cap).
    pub fn stats(&self) -> SolverStats {
        self.stats
    }

    /// One solve of the fit: [`MatrixFree::solve`] from the current positions `v_cur` (started at
    /// `guess` when that is closer), counted in [`MatrixFree::stats`].
    pub fn solve_system(
        &mut self,
        alpha: f64,
        s: &[f64],
        b: Vec<DVec3>,
        v_cur: &[DVec3],
        guess: Option<&[DVec3]>,
        stop: Stop,
    ) -> Vec<DVec3> {
        let out = self.solve(alpha, s, b, v_cur, guess, stop);
        self.stats.pcg_solves += 1;
        self.stats.pcg_iterations += out.iterations;
        self.stats.cg_unconverged += usize::from(!out.converged);
        out.x
    }

    /// t = L·x.
    fn apply_l(&self, x: &[DVec3], t: &mut [DVec3]) {
        each_chunk(t, self.par, |c, out| {
            let base = c * CHUNK;
            for (k, o) in out.iter_mut().enumerate() {
                let i = base + k;
                let sum = self
                    .neighbors(i)
                    .iter()
                    .fold(DVec3::ZERO, |a, &j| a + x[j as usize]);
                *o = x[i] * self.diag[i] - sum * self.w[i];
            }
        });
    }

    /// Lᵀ·t (gather over the symmetric neighbour relation).
    fn lt_at(&self, t: &[DVec3], j: usize) -> DVec3 {
        let sum = self
            .neighbors(j)
            .iter()
            .fold(DVec3::ZERO, |a, &i| a + t[i as usize] * self.w[i as usize]);
        t[j] * self.diag[j] - sum
    }

    /// LᵀL·x for one vector per vertex.
    pub fn ltl_apply(&self, x: &[DVec3]) -> Vec<DVec3> {
        let mut t = vec![DVec3::ZERO; self.n];
        self.apply_l(x, &mut t);
        let mut y = vec![DVec3::ZERO; self.n];
        each_chunk(&mut y, self.par, |c, out| {
            for (k, o) in out.iter_mut().enumerate() {
                *o = self.lt_at(&t, c * CHUNK + k);
            }
        });
        y
    }

    /// y = M·x with M = α²LᵀL + S + μI; `t` is scratch.
    fn matvec(&self, a2: f64, s: &[f64], x: &[DVec3], t: &mut [DVec3], y: &mut [DVec3]) {
        self.apply_l(x, t);
        let t = &*t;
        each_chunk(y, self.par, |c, out| {
            let base = c * CHUNK;
            for (k, o) in out.iter_mut().enumerate() {
                let j = base + k;
                *o = self.lt_at(t, j) * a2 + x[j] * (s[j] + TIKHONOV_MU);
            }
        });
    }

    /// Solve M X = B by the preconditioned CG of module `cg` on the three columns, until the
    /// RMS residual of every column is at most the stop's (mm) or its relative fraction of the
    /// residual at `x0` (the current positions), or the cap is reached. CG starts at `guess`
    /// when its residual is smaller than at `x0`, else at `x0`. The preconditioner is IC(0)
    /// (refreshed for α and `s`), or Jacobi without it or where it fails.
    pub fn solve(
        &mut self,
        alpha: f64,
        s: &[f64],
        b: Vec<DVec3>,
        x0: &[DVec3],
        guess: Option<&[DVec3]>,
        stop: Stop,
    ) -> Outcome {
        let a2 = alpha * alpha;
        let op = Rows {
            offsets: &self.offsets,
            cols: &self.cols,
            diag: &self.diag,
            w: &self.w,
        };
        let ic = self.ic.as_mut().is_some_and(|f| f.refresh(&op, alpha, s));
        let par = self.par;
        let mut jacobi = Jacobi {
            a2,
            ltl_diag: &self.ltl_diag,
            s,
            par,
        };
        let mut ic0 = self.ic.as_ref().filter(|_| ic);
        let pre: &mut dyn cg::Preconditioner = match &mut ic0 {
            Some(f) => f,
            None => &mut jacobi,
        };
        let m = Normal { mf: self, a2, s };
        cg::solve(&m, pre, b, x0, guess, stop, Sums::Chunked { parallel: par })
    }
}
