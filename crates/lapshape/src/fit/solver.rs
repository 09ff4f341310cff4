//! The linear system of Eq. (2)–(3) and its sparse Cholesky solver.
//!
//! Eq. (3) stacks A = [αL; I_m] and B = [αL·V_ref; C] with Cᵢ = vᵢ + β cᵢ for the m constrained
//! vertices. Its least-squares solution satisfies the normal equations (AᵀA)V' = AᵀB:
//!
//! ```text
//! (α² LᵀL + S + μI) V' = α² LᵀL V_ref + S C + μ V_current
//! ```
//!
//! with S the n×n diagonal that is 1 on constrained vertices and 0 elsewhere, and three right-hand
//! side columns (x, y, z). The term μI (μ = [`TIKHONOV_MU`], always present) pulls towards the
//! current positions: it keeps the matrix positive definite when no vertex (or no vertex of some
//! connected component) is constrained, where LᵀL alone is singular (constants are in the null
//! space of L); with any constraint its effect on the solution is of relative order μ.
//!
//! The sparsity pattern — that of LᵀL, which contains the diagonal — never changes, so the
//! symbolic analysis (fill-reducing ordering, elimination tree) runs once per fit. The numeric
//! matrix changes with α and, within an α level, only on the diagonal (the constrained set).
//! The default, [`SolveStrategy::Auto`], runs [`SolveStrategy::LowRank`] where its memory fits
//! the image's budget and [`SolveStrategy::MatrixFree`] elsewhere. `LowRank` factors at the first
//! iteration of a level and answers the following iterations exactly by a Woodbury correction for
//! the flipped diagonal entries (module `lowrank`), refactoring when the correction would cost
//! more than a factorization; `MatrixFree` assembles nothing and runs conjugate gradients
//! preconditioned by IC(0). The other strategies are kept for comparison (docs/fit.md):
//! [`SolveStrategy::PerLevel`] and [`SolveStrategy::Adaptive`] use conjugate gradients
//! preconditioned with the level's factor instead (exact up to a tight residual);
//! [`SolveStrategy::Refactor`] factors every iteration. Measurements: docs/fit.md.
//!
//! This file holds the system and its dispatch; each backend has its own file: `direct` (the
//! assembled strategies), `lowrank` (its Woodbury correction), `matrix_free` (conjugate gradients
//! on the operator, preconditioned by `ic0`). Both backends' conjugate gradients are the one loop
//! of `cg`, behind a preconditioner (the level's factor, IC(0) or Jacobi). `sliding` holds the
//! data term with a tangential weight below 1 ([`NormalSystem::set_planes`]), which couples the
//! three columns and is solved on top of the backend's point-to-point solve.

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

mod cg;
mod direct;
mod ic0;
mod lowrank;
mod matrix_free;
mod sliding;
mod strategy;

use direct::Direct;
pub use strategy::{
    SolveStrategy, SolverStats, HYBRID_MAX_BYTES, HYBRID_SWITCH_SOLVES, TIKHONOV_MU,
};

use glam::DVec3;

use crate::error::{Error, ErrorKind, Result};
use crate::laplacian::Laplacian;

/// The normal equations of Eq. (3) for one mesh, solved by the configured [`SolveStrategy`].
pub struct NormalSystem {
    backend: Backend,
    /// [`SolveStrategy::MatrixFree`]: CG stops when the RMS residual of every coordinate column
    /// is at most this (mm; default [`MATRIX_FREE_TOLERANCE`]).
    pub cg_tolerance: f64,
    /// [`SolveStrategy::MatrixFree`]: CG also stops when the RMS residual of every column has
    /// fallen to this fraction of its initial value (the initial residual is the imbalance of the
    /// current positions, i.e. of the step to take; default [`MATRIX_FREE_RELATIVE`]).
    pub cg_relative: f64,
    /// [`SolveStrategy::MatrixFree`]: CG iteration cap per solve.
    pub cg_max_iterations: usize,
    /// The data term's tangent planes ([`NormalSystem::set_planes`]), when its tangential weight
    /// is below 1.
    planes: Option<sliding::Planes>,
}

enum Backend {
    Direct(Box<Direct>),
    MatrixFree(Box<matrix_free::MatrixFree>),
    Hybrid(Box<Hybrid>),
}

/// [`SolveStrategy::Hybrid`]: the matrix-free solver until an α level runs past
/// [`HYBRID_SWITCH_SOLVES`] solves, then the low-rank direct solver for the rest of the fit.
struct Hybrid {
    /// The matrix-free solver (it also applies LᵀL after the switch).
    mf: matrix_free::MatrixFree,
    phase: HybridPhase,
    /// Solves of the current α level so far (the fold check's re-solves included).
    level_solves: usize,
}

/// Before the switch the hybrid keeps the Laplacian to assemble the direct solver from; after
/// it, the direct solver alone.
enum HybridPhase {
    MatrixFree(Laplacian),
    Direct(Box<Direct>),
}

impl Hybrid {
    fn stats(&self) -> SolverStats {
        match &self.phase {
            HybridPhase::MatrixFree(_) => self.mf.stats(),
            HybridPhase::Direct(d) => self.mf.stats() + d.stats(),
        }
    }

    /// Count one solve of the level and switch to the direct solver past
    /// [`HYBRID_SWITCH_SOLVES`].
    fn count(&mut self) -> Result<()> {
        self.level_solves += 1;
        if let HybridPhase::MatrixFree(lap) = &self.phase {
            if self.level_solves > HYBRID_SWITCH_SOLVES {
                self.phase =
                    HybridPhase::Direct(Box::new(Direct::new(lap, SolveStrategy::LowRank)?));
            }
        }
        Ok(())
    }
}

/// The point-to-point system of one solve, as the sliding term's preconditioner.
struct PointToPoint<'a> {
    sys: &'a mut NormalSystem,
    alpha: f64,
    s: &'a [f64],
    stop: cg::Stop,
    zeros: Vec<DVec3>,
}

impl sliding::PointToPoint for PointToPoint<'_> {
    fn ltl_apply(&self, x: &[DVec3]) -> Vec<DVec3> {
        self.sys.ltl_apply(x)
    }

    fn solve(&mut self, r: Vec<DVec3>) -> Result<Vec<DVec3>> {
        self.sys
            .solve_rhs(self.alpha, self.s, r, &self.zeros, None, self.stop, false)
    }
}

/// Default residual tolerance of the matrix-free solver (RMS per coordinate, mm).
pub const MATRIX_FREE_TOLERANCE: f64 = 1e-7;
/// Default relative residual reduction of the matrix-free solver. Measured on the C2 phantom
/// fitted to Table 1 case 6 without affine refinement (64 iterations, 8k vertices): the fitted
/// vertices differ from the exact (low-rank) solver's by 1.1e-5 mm on average and 1.3e-4 mm at
/// most at 1e-4, against 9.6e-4 / 1.6e-2 mm at 1e-3, and 1e-5 costs 20 % more CG iterations for
/// no further gain (docs/fit.md).
pub const MATRIX_FREE_RELATIVE: f64 = 1e-4;

impl NormalSystem {
    /// Prepare the system of `lap` for `strategy`: LᵀL and its symbolic Cholesky analysis, or
    /// the matrix-free operator. [`SolveStrategy::Auto`] without an image to budget by is
    /// [`SolveStrategy::LowRank`] (resolve it first with [`SolveStrategy::resolve`]).
    pub fn new(lap: &Laplacian, strategy: SolveStrategy) -> Result<NormalSystem> {
        let strategy = strategy.resolve(lap.n(), lap.nnz(), usize::MAX);
        let backend = match strategy {
            SolveStrategy::MatrixFree => Backend::MatrixFree(Box::new(
                matrix_free::MatrixFree::new(lap, matrix_free::PreconditionerKind::Ic0)?,
            )),
            SolveStrategy::Hybrid => Backend::Hybrid(Box::new(Hybrid {
                mf: matrix_free::MatrixFree::new(lap, matrix_free::PreconditionerKind::Ic0)?,
                phase: HybridPhase::MatrixFree(lap.clone()),
                level_solves: 0,
            })),
            _ => Backend::Direct(Box::new(Direct::new(lap, strategy)?)),
        };
        Ok(NormalSystem {
            backend,
            cg_tolerance: MATRIX_FREE_TOLERANCE,
            cg_relative: MATRIX_FREE_RELATIVE,
            cg_max_iterations: 5000,
            planes: None,
        })
    }

    /// The data term of the following solves: with `tangential_weight` γ < 1, a constrained
    /// vertex's residual xᵢ − Cᵢ counts fully along `normals[i]` (unit) and γ-weighted across
    /// it (module `sliding`); γ = 1 is the paper's point-to-point term (the planes are dropped,
    /// as by [`NormalSystem::clear_planes`]).
    pub fn set_planes(&mut self, tangential_weight: f64, normals: Vec<DVec3>) {
        self.planes = (tangential_weight < 1.0).then_some(sliding::Planes {
            gamma: tangential_weight,
            normals,
            max_iterations: sliding::SLIDING_MAX_ITERATIONS,
            relative: sliding::SLIDING_RELATIVE,
        });
    }

    /// The paper's point-to-point data term for the following solves.
    pub fn clear_planes(&mut self) {
        self.planes = None;
    }

    /// The assembled backend (tests tune its thresholds).
    #[cfg(test)]
    fn direct_mut(&mut self) -> &mut Direct {
        match &mut self.backend {
            Backend::Direct(d) => d,
            _ => panic!("not an assembled strategy"),
        }
    }

    /// The matrix-free backend (tests switch its passes between the pool and the caller).
    #[cfg(test)]
    fn matrix_free_mut(&mut self) -> &mut matrix_free::MatrixFree {
        match &mut self.backend {
            Backend::MatrixFree(m) => m,
            _ => panic!("not the matrix-free strategy"),
        }
    }

    /// Number of unknown vertices.
    pub fn n(&self) -> usize {
        match &self.backend {
            Backend::Direct(d) => d.n(),
            Backend::MatrixFree(m) => m.n(),
            Backend::Hybrid(h) => h.mf.n(),
        }
    }

    /// Stored entries of the assembled (full, symmetric) LᵀL pattern; 0 for
    /// [`SolveStrategy::MatrixFree`], which assembles nothing.
    pub fn nnz(&self) -> usize {
        match &self.backend {
            Backend::Direct(d) => d.row_idx.len(),
            Backend::MatrixFree(_) => 0,
            Backend::Hybrid(h) => match &h.phase {
                HybridPhase::MatrixFree(_) => 0,
                HybridPhase::Direct(d) => d.row_idx.len(),
            },
        }
    }

    /// Work counters so far.
    pub fn stats(&self) -> SolverStats {
        match &self.backend {
            Backend::Direct(d) => d.stats(),
            Backend::MatrixFree(m) => m.stats(),
            Backend::Hybrid(h) => h.stats(),
        }
    }

    /// Forget the current factorization, so the next solve factors (e.g. at a new α level).
    pub fn invalidate(&mut self) {
        match &mut self.backend {
            Backend::Direct(d) => d.invalidate(),
            // Nothing is factored.
            Backend::MatrixFree(_) => {}
            Backend::Hybrid(h) => {
                h.level_solves = 0;
                if let HybridPhase::Direct(d) = &mut h.phase {
                    d.invalidate();
                }
            }
        }
    }

    /// LᵀL·X for one vector per vertex.
    pub fn ltl_apply(&self, x: &[DVec3]) -> Vec<DVec3> {
        match &self.backend {
            Backend::Direct(d) => d.ltl_apply(x),
            Backend::MatrixFree(m) => m.ltl_apply(x),
            // The matrix-free passes throughout, so LᵀL·X does not change with the switch.
            Backend::Hybrid(h) => h.mf.ltl_apply(x),
        }
    }

    /// Solve (α² LᵀL + S + μI) X = α² LᵀL V_ref + S C + μ V_cur, given `ltl_vref` = LᵀL·V_ref,
    /// the diagonal `s` (1 for a constrained vertex, 0 otherwise), the targets `c` (read only where
    /// `s` is non-zero) and the current positions `v_cur` (also the CG start).
    pub fn solve(
        &mut self,
        alpha: f64,
        s: &[f64],
        c: &[DVec3],
        ltl_vref: &[DVec3],
        v_cur: &[DVec3],
    ) -> Result<Vec<DVec3>> {
        self.solve_from(alpha, s, c, ltl_vref, v_cur, None)
    }

    /// [`NormalSystem::solve`] given a solution `guess` of a nearby system (the previous solve
    /// from the same `v_cur`, with a few constraints dropped): the matrix-free solver starts
    /// there when its residual is smaller than at `v_cur`; the direct ones ignore it.
    pub fn solve_from(
        &mut self,
        alpha: f64,
        s: &[f64],
        c: &[DVec3],
        ltl_vref: &[DVec3],
        v_cur: &[DVec3],
        guess: Option<&[DVec3]>,
    ) -> Result<Vec<DVec3>> {
        let a2 = alpha * alpha;
        if !a2.is_finite() {
            // Both backends would fail on it, each in its own way; one message for both.
            return Err(Error::new(
                ErrorKind::Numerical,
                format!(
                    "the normal-equation matrix is not positive definite: α² overflows (α = \
                     {alpha:e}); use a smaller rigidity weight"
                ),
            ));
        }
        let b: Vec<DVec3> = (0..s.len())
            .map(|i| ltl_vref[i] * a2 + c[i] * s[i] + v_cur[i] * TIKHONOV_MU)
            .collect();
        let stop = cg::Stop::rms(
            self.cg_tolerance,
            self.cg_relative,
            self.cg_max_iterations,
            s.len(),
        );
        let mut x = self.solve_rhs(alpha, s, b, v_cur, guess, stop, true)?;
        if let Some(planes) = self.planes.take() {
            // The point-to-point solution starts the sliding term's iteration.
            let stop = cg::Stop {
                squares: 0.0,
                relative: sliding::INNER_RELATIVE,
                max_iterations: self.cg_max_iterations,
            };
            let mut p2p = PointToPoint {
                zeros: vec![DVec3::ZERO; s.len()],
                sys: self,
                alpha,
                s,
                stop,
            };
            let r = sliding::solve(&mut p2p, &planes, alpha, s, c, ltl_vref, v_cur, &mut x);
            self.planes = Some(planes);
            r?;
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(Error::new(
                ErrorKind::Numerical,
                "the Laplacian system produced non-finite vertex positions",
            ));
        }
        Ok(x)
    }

    /// (α² LᵀL + S + μI) X = `b` by the backend, starting at `x0` (or `guess`, matrix-free);
    /// `count` says whether the solve counts towards the hybrid's switch (the sliding term's
    /// inner solves do not: they are one solve of the fit loop).
    #[allow(clippy::too_many_arguments)]
    fn solve_rhs(
        &mut self,
        alpha: f64,
        s: &[f64],
        b: Vec<DVec3>,
        x0: &[DVec3],
        guess: Option<&[DVec3]>,
        stop: cg::Stop,
        count: bool,
    ) -> Result<Vec<DVec3>> {
        Ok(match &mut self.backend {
            Backend::Direct(d) => d.solve(alpha, s, &b, x0)?,
            Backend::MatrixFree(m) => m.solve_system(alpha, s, b, x0, guess, stop),
            Backend::Hybrid(h) => {
                if count {
                    h.count()?;
                }
                match &mut h.phase {
                    HybridPhase::Direct(d) => d.solve(alpha, s, &b, x0)?,
                    HybridPhase::MatrixFree(_) => h.mf.solve_system(alpha, s, b, x0, guess, stop),
                }
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::shapes::{icosphere, torus};

    /// The largest distance between corresponding vectors.
    fn max_dist(a: &[DVec3], b: &[DVec3]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(a, b)| (*a - *b).length())
            .fold(0.0, f64::max)
    }

    #[test]
    fn auto_takes_the_direct_solver_only_where_the_image_leaves_room() {
        // 1-ring Laplacian rows (7 entries): the estimate is 17 MB + 2 KB per vertex up to
        // 20k vertices, growing as √n beyond.
        let (n8, n20, n80) = (8000, 20_000, 80_000);
        assert_eq!(
            SolveStrategy::direct_bytes(n8, 7 * n8),
            17e6 + 2048.0 * 8000.0
        );
        assert_eq!(
            SolveStrategy::direct_bytes(n20, 7 * n20),
            17e6 + 2048.0 * 20_000.0
        );
        let big = SolveStrategy::direct_bytes(n80, 7 * n80);
        assert!(
            (big - (17e6 + 2048.0 * 80_000.0 * 2.0)).abs() < 1.0,
            "{big}"
        );
        // A 2-ring Laplacian (about 19 entries per row) costs more than 7× as much beyond 17 MB.
        assert!(SolveStrategy::direct_bytes(n8, 19 * n8) - 17e6 > 7.0 * 2048.0 * 8000.0);
        // The C2 benchmark image (3.95M voxels at 0.2 mm) leaves 7.9 MB: hybrid (the direct
        // solver's estimate is under 128 MB); a 512×512×300 CT (78.6M voxels) leaves 157 MB:
        // the direct solver; beyond 128 MB (about 39k vertices) on a small image: matrix-free.
        let auto = SolveStrategy::Auto;
        assert_eq!(auto.resolve(n8, 7 * n8, 3_950_144), SolveStrategy::Hybrid);
        assert_eq!(auto.resolve(n20, 7 * n20, 3_950_144), SolveStrategy::Hybrid);
        assert!(SolveStrategy::direct_bytes(38_000, 7 * 38_000) < HYBRID_MAX_BYTES);
        assert!(SolveStrategy::direct_bytes(40_000, 7 * 40_000) > HYBRID_MAX_BYTES);
        assert_eq!(
            auto.resolve(n80, 7 * n80, 3_950_144),
            SolveStrategy::MatrixFree
        );
        assert_eq!(
            auto.resolve(n20, 7 * n20, 512 * 512 * 300),
            SolveStrategy::LowRank
        );
        // The boundary: exactly two bytes per voxel of the estimate.
        let edge = (SolveStrategy::direct_bytes(n8, 7 * n8) / 2.0).ceil() as usize;
        assert_eq!(auto.resolve(n8, 7 * n8, edge), SolveStrategy::LowRank);
        assert_eq!(auto.resolve(n8, 7 * n8, edge - 1), SolveStrategy::Hybrid);
        // With the sliding data term the low-rank solver replaces the hybrid one wherever the
        // estimate is within HYBRID_MAX_BYTES, whatever the image; beyond it, matrix-free.
        for (n, voxels, want) in [
            (n8, edge - 1, SolveStrategy::LowRank),
            (n20, 3_950_144, SolveStrategy::LowRank),
            (n8, 10, SolveStrategy::LowRank),
            (n80, 3_950_144, SolveStrategy::MatrixFree),
        ] {
            assert_eq!(
                auto.resolve_for(n, 7 * n, voxels, true),
                want,
                "{n} {voxels}"
            );
        }
        assert_eq!(
            auto.resolve_for(n80, 7 * n80, 3_950_144, false),
            auto.resolve(n80, 7 * n80, 3_950_144)
        );
        for s in [SolveStrategy::Hybrid, SolveStrategy::MatrixFree] {
            assert_eq!(s.resolve_for(n8, 7 * n8, 10, true), s);
        }
        // Explicit strategies are kept whatever the image.
        for s in [
            SolveStrategy::LowRank,
            SolveStrategy::MatrixFree,
            SolveStrategy::PerLevel,
        ] {
            assert_eq!(s.resolve(n20, 7 * n20, 10), s);
            assert_eq!(s.resolve(n20, 7 * n20, usize::MAX), s);
        }
    }

    /// LᵀL as a dense matrix, from the Laplacian's rows.
    fn dense_ltl(lap: &Laplacian) -> Vec<Vec<f64>> {
        let n = lap.n();
        let mut l = vec![vec![0.0; n]; n];
        for i in 0..n {
            let (cc, v) = lap.row(i);
            for (&j, &w) in cc.iter().zip(v) {
                l[i][j as usize] = w;
            }
        }
        let mut m = vec![vec![0.0; n]; n];
        for j in 0..n {
            for k in 0..n {
                for i in 0..n {
                    m[j][k] += l[i][j] * l[i][k];
                }
            }
        }
        m
    }

    /// Dense reference: assemble AᵀA and AᵀB of Eq. (3) explicitly and solve by Gaussian
    /// elimination.
    fn dense_solve(
        lap: &Laplacian,
        alpha: f64,
        s: &[f64],
        c: &[DVec3],
        vref: &[DVec3],
        vcur: &[DVec3],
    ) -> Vec<DVec3> {
        let n = lap.n();
        let mut m = dense_ltl(lap);
        for j in 0..n {
            for k in 0..n {
                m[j][k] *= alpha * alpha;
            }
            m[j][j] += s[j] + TIKHONOV_MU;
        }
        let lv = lap.apply(vref);
        let ltlv = lap.apply_transpose(&lv);
        let mut out = vec![DVec3::ZERO; n];
        for comp in 0..3 {
            let b: Vec<f64> = (0..n)
                .map(|i| {
                    alpha * alpha * ltlv[i][comp] + s[i] * c[i][comp] + TIKHONOV_MU * vcur[i][comp]
                })
                .collect();
            for (o, x) in out.iter_mut().zip(gauss(m.clone(), b)) {
                o[comp] = x;
            }
        }
        out
    }

    /// A small torus problem: its `rings`-ring Laplacian, V_ref (the torus), V_cur, S (every
    /// third vertex constrained) and C.
    #[allow(clippy::type_complexity)]
    fn torus_problem(rings: usize) -> (Laplacian, Vec<DVec3>, Vec<DVec3>, Vec<f64>, Vec<DVec3>) {
        let mesh = torus(6.0, 2.0, 10, 6, DVec3::new(1.0, -2.0, 0.5));
        let n = mesh.n_vertices();
        let lap = Laplacian::uniform(&mesh, rings);
        let vref: Vec<DVec3> = mesh.positions().to_vec();
        let vcur: Vec<DVec3> = vref.iter().map(|p| *p * 1.1).collect();
        let s: Vec<f64> = (0..n).map(|i| if i % 3 == 0 { 1.0 } else { 0.0 }).collect();
        let c: Vec<DVec3> = vref.iter().map(|p| *p * 1.3 + DVec3::X).collect();
        (lap, vref, vcur, s, c)
    }

    /// A one-thread and a two-thread rayon pool.
    fn pools() -> (rayon::ThreadPool, rayon::ThreadPool) {
        let pool = |k| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(k)
                .build()
                .unwrap()
        };
        (pool(1), pool(2))
    }

    /// Gaussian elimination with partial pivoting.
    fn gauss(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
        let n = b.len();
        for p in 0..n {
            let piv = (p..n)
                .max_by(|&x, &y| a[x][p].abs().total_cmp(&a[y][p].abs()))
                .unwrap();
            a.swap(p, piv);
            b.swap(p, piv);
            for r in p + 1..n {
                let f = a[r][p] / a[p][p];
                for k in p..n {
                    a[r][k] -= f * a[p][k];
                }
                b[r] -= f * b[p];
            }
        }
        let mut x = vec![0.0; n];
        for p in (0..n).rev() {
            let mut acc = b[p];
            for k in p + 1..n {
                acc -= a[p][k] * x[k];
            }
            x[p] = acc / a[p][p];
        }
        x
    }

    /// Dense reference of the sliding term (module `sliding`): the 3n×3n normal equations
    /// α² (LᵀL ⊗ I₃) + Σ sᵢ Dᵢ + μI, Dᵢ = γI + (1 − γ) nᵢnᵢᵀ, assembled entry by entry.
    #[allow(clippy::too_many_arguments)]
    fn dense_sliding_solve(
        lap: &Laplacian,
        alpha: f64,
        gamma: f64,
        normals: &[DVec3],
        s: &[f64],
        c: &[DVec3],
        vref: &[DVec3],
        vcur: &[DVec3],
    ) -> Vec<DVec3> {
        let n = lap.n();
        let ltl = dense_ltl(lap);
        let mut a = vec![vec![0.0; 3 * n]; 3 * n];
        for j in 0..n {
            for k in 0..n {
                for d in 0..3 {
                    a[3 * j + d][3 * k + d] = alpha * alpha * ltl[j][k];
                }
            }
        }
        let lv = lap.apply(vref);
        let ltlv = lap.apply_transpose(&lv);
        let mut b = vec![0.0; 3 * n];
        for i in 0..n {
            let nn = normals[i].to_array();
            for d in 0..3 {
                a[3 * i + d][3 * i + d] += TIKHONOV_MU;
                b[3 * i + d] = alpha * alpha * ltlv[i][d] + TIKHONOV_MU * vcur[i][d];
                for e in 0..3 {
                    let dij =
                        s[i] * ((d == e) as u8 as f64 * gamma + (1.0 - gamma) * nn[d] * nn[e]);
                    a[3 * i + d][3 * i + e] += dij;
                    b[3 * i + d] += dij * c[i][e];
                }
            }
        }
        let x = gauss(a, b);
        (0..n)
            .map(|i| DVec3::new(x[3 * i], x[3 * i + 1], x[3 * i + 2]))
            .collect()
    }

    #[test]
    fn sliding_solution_matches_the_dense_point_to_plane_equations() {
        let (lap, vref, vcur, s, c) = torus_problem(1);
        let centre = DVec3::new(1.0, -2.0, 0.5);
        let normals: Vec<DVec3> = vcur
            .iter()
            .map(|p| (*p - centre + DVec3::new(0.3, 0.1, 0.7)).normalize())
            .collect();
        for strat in [
            SolveStrategy::LowRank,
            SolveStrategy::MatrixFree,
            SolveStrategy::Hybrid,
        ] {
            for gamma in [0.0, 0.4] {
                let mut sys = NormalSystem::new(&lap, strat).unwrap();
                sys.cg_tolerance = 0.0;
                sys.cg_relative = 1e-13;
                let ltlv = sys.ltl_apply(&vref);
                let p2p = sys.solve(3.0, &s, &c, &ltlv, &vcur).unwrap();
                sys.set_planes(gamma, normals.clone());
                if let Some(p) = sys.planes.as_mut() {
                    p.max_iterations = 500;
                    p.relative = 1e-13;
                }
                let x = sys.solve(3.0, &s, &c, &ltlv, &vcur).unwrap();
                let want = dense_sliding_solve(&lap, 3.0, gamma, &normals, &s, &c, &vref, &vcur);
                let err = max_dist(&x, &want);
                assert!(err < 1e-6, "{strat:?} γ = {gamma}: {err:e}");
                // The point-to-point solution is another system's: far from this one.
                assert!(max_dist(&p2p, &want) > 1e-2, "{strat:?} γ = {gamma}");
                // γ = 1 drops the planes: the point-to-point solution again.
                sys.set_planes(1.0, normals.clone());
                let back = sys.solve(3.0, &s, &c, &ltlv, &vcur).unwrap();
                assert!(max_dist(&back, &p2p) < 1e-9, "{strat:?}");
            }
        }
    }

    #[test]
    fn sliding_steps_lower_the_point_to_plane_energy_from_the_point_to_point_solution() {
        let (lap, vref, vcur, s, c) = torus_problem(1);
        let normals: Vec<DVec3> = vcur.iter().map(|p| p.normalize()).collect();
        let gamma = 0.1;
        let mut sys = NormalSystem::new(&lap, SolveStrategy::LowRank).unwrap();
        let ltlv = sys.ltl_apply(&vref);
        let alpha: f64 = 2.0;
        // The sliding energy of the module docs.
        let energy = |x: &[DVec3]| -> f64 {
            let d: Vec<DVec3> = x.iter().zip(&vref).map(|(a, b)| *a - *b).collect();
            let ld = lap.apply(&d);
            let mut e = alpha * alpha * ld.iter().map(|v| v.length_squared()).sum::<f64>();
            for i in 0..x.len() {
                let r = x[i] - c[i];
                let rn = normals[i].dot(r);
                e += s[i] * (rn * rn + gamma * (r - normals[i] * rn).length_squared());
                e += TIKHONOV_MU * (x[i] - vcur[i]).length_squared();
            }
            e
        };
        let p2p = sys.solve(alpha, &s, &c, &ltlv, &vcur).unwrap();
        sys.set_planes(gamma, normals.clone());
        let few = sys.solve(alpha, &s, &c, &ltlv, &vcur).unwrap();
        let want = dense_sliding_solve(&lap, alpha, gamma, &normals, &s, &c, &vref, &vcur);
        let (e_p2p, e_few, e_min) = (energy(&p2p), energy(&few), energy(&want));
        // Each conjugate-gradient step lowers the energy: the default few steps recover most
        // of the gap between the point-to-point solution and the minimiser.
        assert!(e_min <= e_few && e_few < e_p2p, "{e_min} {e_few} {e_p2p}");
        assert!(
            e_few - e_min < 0.5 * (e_p2p - e_min),
            "{e_min} {e_few} {e_p2p}"
        );
    }

    #[test]
    fn sparse_solution_matches_dense_normal_equations() {
        let (lap, vref, vcur, s, c) = torus_problem(1);
        let n = lap.n();
        for strat in [
            SolveStrategy::Refactor,
            SolveStrategy::PerLevel,
            SolveStrategy::Adaptive,
            SolveStrategy::LowRank,
        ] {
            let mut sys = NormalSystem::new(&lap, strat).unwrap();
            // Exercise the correction however many columns it needs on this tiny mesh.
            sys.direct_mut().max_new_column_work = f64::INFINITY;
            let ltlv = sys.ltl_apply(&vref);
            let x = sys.solve(3.0, &s, &c, &ltlv, &vcur).unwrap();
            let want = dense_solve(&lap, 3.0, &s, &c, &vref, &vcur);
            for (a, b) in x.iter().zip(&want) {
                assert!((*a - *b).length() < 1e-8, "{a:?} vs {b:?}");
            }
            // A different constrained set at the same α: PerLevel answers by PCG.
            let s2: Vec<f64> = (0..n).map(|i| if i % 4 == 1 { 1.0 } else { 0.0 }).collect();
            let x2 = sys.solve(3.0, &s2, &c, &ltlv, &x).unwrap();
            let want2 = dense_solve(&lap, 3.0, &s2, &c, &vref, &x);
            // Woodbury is exact up to round-off; CG up to its residual tolerance.
            let tol = if strat == SolveStrategy::LowRank {
                1e-9
            } else {
                1e-7
            };
            for (a, b) in x2.iter().zip(&want2) {
                assert!((*a - *b).length() < tol, "{strat:?}: {a:?} vs {b:?}");
            }
            // A third constrained set: the cached columns are reused, still exact.
            if strat == SolveStrategy::LowRank {
                let s3: Vec<f64> = (0..n)
                    .map(|i| if i % 4 == 2 { 1.0 } else { s[i] })
                    .collect();
                let x3 = sys.solve(3.0, &s3, &c, &ltlv, &x2).unwrap();
                let want3 = dense_solve(&lap, 3.0, &s3, &c, &vref, &x2);
                for (a, b) in x3.iter().zip(&want3) {
                    assert!((*a - *b).length() < 1e-9, "{a:?} vs {b:?}");
                }
                assert_eq!(sys.stats().numeric_factorizations, 1);
                assert_eq!(sys.stats().lowrank_solves, 2);
                continue;
            }
            let st = sys.stats();
            match strat {
                SolveStrategy::LowRank => {
                    assert_eq!(st.numeric_factorizations, 1);
                    assert_eq!(st.lowrank_solves, 1);
                }
                SolveStrategy::Refactor => assert_eq!(st.numeric_factorizations, 2),
                SolveStrategy::PerLevel | SolveStrategy::Adaptive => {
                    assert_eq!(st.numeric_factorizations, 1);
                    assert_eq!(st.pcg_solves, 1);
                }
                SolveStrategy::MatrixFree | SolveStrategy::Hybrid | SolveStrategy::Auto => {
                    unreachable!("not in this test's list")
                }
            }
        }
    }

    #[test]
    fn low_rank_solves_do_not_depend_on_threads_or_on_the_flip_sets_before() {
        // Many flips at once (the new columns are computed in parallel) and a cache warmed by
        // other flip sets (whose inner products were computed in another order): the answer for
        // one flip set is the same bits on 1 and 2 threads and with a fresh or a warmed cache,
        // and exact against the dense normal equations.
        let (lap, vref, vcur, s, c) = torus_problem(1);
        let n = lap.n();
        let set = |k: usize| -> Vec<f64> {
            (0..n)
                .map(|i| if i % 5 == k || i % 7 == 0 { 1.0 } else { s[i] })
                .collect()
        };
        let (s1, s2, s3) = (set(1), set(2), set(3));
        let solve_with = |warm: &[&[f64]]| -> (Vec<DVec3>, SolverStats) {
            let mut sys = NormalSystem::new(&lap, SolveStrategy::LowRank).unwrap();
            sys.direct_mut().max_new_column_work = f64::INFINITY;
            let ltlv = sys.ltl_apply(&vref);
            sys.solve(3.0, &s, &c, &ltlv, &vcur).unwrap();
            for w in warm {
                sys.solve(3.0, w, &c, &ltlv, &vcur).unwrap();
            }
            let x = sys.solve(3.0, &s3, &c, &ltlv, &vcur).unwrap();
            (x, sys.stats())
        };
        let (p1, p2) = pools();
        let (fresh1, st) = p1.install(|| solve_with(&[]));
        let (fresh2, _) = p2.install(|| solve_with(&[]));
        let (warm2, wst) = p2.install(|| solve_with(&[&s1, &s2]));
        let (warm1, _) = p1.install(|| solve_with(&[&s2, &s1]));
        assert_eq!(st.numeric_factorizations, 1);
        assert_eq!(st.lowrank_solves, 1);
        assert!(st.lowrank_columns > 8, "{st:?}");
        assert_eq!((wst.numeric_factorizations, wst.lowrank_solves), (1, 3));
        assert!(wst.lowrank_columns > st.lowrank_columns, "{wst:?}");
        assert_eq!(fresh1, fresh2);
        assert_eq!(fresh1, warm2);
        assert_eq!(fresh1, warm1);
        let want = dense_solve(&lap, 3.0, &s3, &c, &vref, &vcur);
        for (a, b) in fresh1.iter().zip(&want) {
            assert!((*a - *b).length() < 1e-9, "{a:?} vs {b:?}");
        }
    }

    #[test]
    fn hybrid_is_matrix_free_in_a_short_level_and_low_rank_after() {
        let (lap, vref, vcur, s, c) = torus_problem(1);
        let mut hy = NormalSystem::new(&lap, SolveStrategy::Hybrid).unwrap();
        let mut mf = NormalSystem::new(&lap, SolveStrategy::MatrixFree).unwrap();
        let ltlv = hy.ltl_apply(&vref);
        assert_eq!(ltlv, mf.ltl_apply(&vref));
        // The level's solves up to the switch — an iteration's and a fold-check re-solve (with a
        // guess) alike — are the matrix-free solver's, bit for bit.
        assert_eq!(HYBRID_SWITCH_SOLVES, 2);
        let x = hy.solve(3.0, &s, &c, &ltlv, &vcur).unwrap();
        assert_eq!(x, mf.solve(3.0, &s, &c, &ltlv, &vcur).unwrap());
        let g = hy.solve_from(3.0, &s, &c, &ltlv, &vcur, Some(&x)).unwrap();
        assert_eq!(
            g,
            mf.solve_from(3.0, &s, &c, &ltlv, &vcur, Some(&x)).unwrap()
        );
        assert_eq!(hy.stats().numeric_factorizations, 0);
        assert_eq!(hy.stats(), mf.stats());
        // The next one is the low-rank solver's: exact, bit for bit a fresh low-rank system's.
        let mut lr = NormalSystem::new(&lap, SolveStrategy::LowRank).unwrap();
        let x = hy.solve(3.0, &s, &c, &ltlv, &vcur).unwrap();
        assert_eq!(x, lr.solve(3.0, &s, &c, &ltlv, &vcur).unwrap());
        let want = dense_solve(&lap, 3.0, &s, &c, &vref, &vcur);
        assert!(max_dist(&x, &want) < 1e-8);
        assert_eq!(hy.stats().numeric_factorizations, 1);
        assert_eq!(hy.stats().pcg_solves, mf.stats().pcg_solves);
        // A new level starts on the direct solver (the switch is for the rest of the fit).
        hy.invalidate();
        lr.invalidate();
        let x = hy.solve(1.0, &s, &c, &ltlv, &vcur).unwrap();
        assert_eq!(x, lr.solve(1.0, &s, &c, &ltlv, &vcur).unwrap());
        assert_eq!(hy.stats().numeric_factorizations, 2);
        assert!(hy.nnz() > 0);
        // Short levels never switch: the count starts again at every level.
        let mut hy = NormalSystem::new(&lap, SolveStrategy::Hybrid).unwrap();
        for alpha in [20.0, 10.0, 5.0, 1.0] {
            hy.invalidate();
            for _ in 0..HYBRID_SWITCH_SOLVES {
                hy.solve(alpha, &s, &c, &ltlv, &vcur).unwrap();
            }
        }
        assert_eq!(hy.stats().numeric_factorizations, 0);
        assert_eq!(hy.nnz(), 0);
    }

    #[test]
    fn matrix_free_matches_dense_normal_equations() {
        let (lap, vref, vcur, s, c) = torus_problem(2);
        let n = lap.n();
        let mut sys = NormalSystem::new(&lap, SolveStrategy::MatrixFree).unwrap();
        // LᵀL by the gather form equals the explicit product (2-ring: a wider symmetric relation).
        let want_ltl = lap.apply_transpose(&lap.apply(&vref));
        for (a, b) in sys.ltl_apply(&vref).iter().zip(&want_ltl) {
            assert!((*a - *b).length() < 1e-10);
        }
        let ltlv = sys.ltl_apply(&vref);
        for alpha in [20.0, 3.0, 1.0] {
            let want = dense_solve(&lap, alpha, &s, &c, &vref, &vcur);
            // Tight tolerance: CG converges to the exact solution.
            sys.cg_tolerance = 1e-13;
            sys.cg_relative = 0.0;
            let x = sys.solve(alpha, &s, &c, &ltlv, &vcur).unwrap();
            let err = max_dist(&x, &want);
            assert!(err < 1e-8, "alpha {alpha}: max error {err:e}");
            // Default tolerances: the error is small against the step (≈ 0.6 of the size here).
            sys.cg_tolerance = MATRIX_FREE_TOLERANCE;
            sys.cg_relative = MATRIX_FREE_RELATIVE;
            let x = sys.solve(alpha, &s, &c, &ltlv, &vcur).unwrap();
            let err = max_dist(&x, &want);
            assert!(
                err < 1e-3,
                "alpha {alpha}: max error {err:e} at default tolerances"
            );
        }
        let st = sys.stats();
        assert_eq!(st.numeric_factorizations, 0);
        assert_eq!(st.pcg_solves, 6);
        assert_eq!(st.cg_unconverged, 0);
        assert!(st.pcg_iterations > 6);
        // A cap of one iteration is reported as unconverged, and its iterate still returned.
        sys.cg_max_iterations = 1;
        sys.cg_relative = 0.0;
        let x = sys.solve(3.0, &s, &c, &ltlv, &vcur).unwrap();
        assert_eq!(x.len(), n);
        assert_eq!(sys.stats().cg_unconverged, 1);
    }

    #[test]
    fn incomplete_cholesky_needs_fewer_cg_iterations_than_jacobi() {
        let mesh = torus(8.0, 3.0, 60, 24, DVec3::ZERO);
        let n = mesh.n_vertices();
        let lap = Laplacian::uniform(&mesh, 1);
        let v = mesh.positions().to_vec();
        let normals = mesh.vertex_normals();
        // Targets off the surface by a wave along the normals: not an affine image of it.
        let c: Vec<DVec3> = v
            .iter()
            .zip(&normals)
            .map(|(p, nrm)| *p + *nrm * (0.4 * (p.x * 0.5).sin() * (p.y * 0.3).cos()))
            .collect();
        // Half the vertices unconstrained, as early in a fit: the hard case for Jacobi.
        let s: Vec<f64> = (0..n).map(|i| if i % 2 == 0 { 1.0 } else { 0.0 }).collect();
        let alpha = 20.0;
        // The exact solution by the sparse Cholesky factor (checked against the dense normal
        // equations above).
        let mut direct = NormalSystem::new(&lap, SolveStrategy::Refactor).unwrap();
        let ltl_direct = direct.ltl_apply(&v);
        let want = direct.solve(alpha, &s, &c, &ltl_direct, &v).unwrap();
        let stop = cg::Stop::rms(1e-11, 0.0, 20_000, n);
        let mut its = Vec::new();
        for pre in [
            matrix_free::PreconditionerKind::Jacobi,
            matrix_free::PreconditionerKind::Ic0,
        ] {
            let mut mf = matrix_free::MatrixFree::new(&lap, pre).unwrap();
            let ltlv = mf.ltl_apply(&v);
            let b: Vec<DVec3> = (0..n)
                .map(|i| ltlv[i] * alpha * alpha + c[i] * s[i] + v[i] * TIKHONOV_MU)
                .collect();
            let out = mf.solve(alpha, &s, b.clone(), &v, None, stop);
            assert!(out.converged, "{pre:?}");
            let err = max_dist(&out.x, &want);
            assert!(err < 1e-6, "{pre:?}: max error {err:e}");
            its.push(out.iterations);
        }
        assert!(
            its[1] * 3 < its[0],
            "IC(0) {} vs Jacobi {} iterations",
            its[1],
            its[0]
        );
    }

    #[test]
    fn matrix_free_is_bitwise_identical_on_one_and_two_threads() {
        // More vertices than one parallel chunk, so the passes really split; the passes are
        // forced onto the pool (this mesh is below the size where they go there by themselves)
        // and compared with the calling thread's.
        let mesh = icosphere(5, 10.0, DVec3::new(1.0, 2.0, 3.0));
        assert!(mesh.n_vertices() > 4 * 2048);
        let lap = Laplacian::uniform(&mesh, 1);
        let n = mesh.n_vertices();
        let v = mesh.positions().to_vec();
        let c: Vec<DVec3> = v
            .iter()
            .map(|p| *p * (1.0 + 0.05 * (p.x * 0.7).sin()))
            .collect();
        let s: Vec<f64> = (0..n).map(|i| if i % 5 != 0 { 1.0 } else { 0.0 }).collect();
        let run = |par: bool| {
            let mut sys = NormalSystem::new(&lap, SolveStrategy::MatrixFree).unwrap();
            sys.matrix_free_mut().set_parallel(par);
            let ltlv = sys.ltl_apply(&v);
            let x = sys.solve(10.0, &s, &c, &ltlv, &v).unwrap();
            (x, sys.stats())
        };
        let (one, two) = pools();
        let (a, sa) = one.install(|| run(true));
        let (b, sb) = two.install(|| run(true));
        let (seq, sseq) = two.install(|| run(false));
        assert_eq!(a, b);
        assert_eq!(sa, sb);
        assert_eq!(a, seq);
        assert_eq!(sa, sseq);
        assert!(sa.pcg_iterations > 10);
    }

    #[test]
    fn ltl_pattern_and_values_match_explicit_product() {
        let mesh = icosphere(1, 3.0, DVec3::ZERO);
        let lap = Laplacian::uniform(&mesh, 1);
        let sys = NormalSystem::new(&lap, SolveStrategy::PerLevel).unwrap();
        let x: Vec<DVec3> = (0..mesh.n_vertices())
            .map(|i| DVec3::new(i as f64, (i * i) as f64 * 0.01, (i as f64).cos()))
            .collect();
        let want = lap.apply_transpose(&lap.apply(&x));
        let got = sys.ltl_apply(&x);
        for (a, b) in got.iter().zip(&want) {
            assert!((*a - *b).length() < 1e-10);
        }
    }

    #[test]
    fn unconstrained_system_stays_at_current_positions() {
        // No constraint: with V_ref = V_cur the Tikhonov term keeps the solution there.
        let mesh = icosphere(2, 4.0, DVec3::new(3.0, 0.0, 0.0));
        let lap = Laplacian::uniform(&mesh, 1);
        let mut sys = NormalSystem::new(&lap, SolveStrategy::PerLevel).unwrap();
        let v = mesh.positions().to_vec();
        let ltlv = sys.ltl_apply(&v);
        let s = vec![0.0; v.len()];
        let x = sys.solve(10.0, &s, &v, &ltlv, &v).unwrap();
        for (a, b) in x.iter().zip(&v) {
            assert!((*a - *b).length() < 1e-6);
        }
    }
}
