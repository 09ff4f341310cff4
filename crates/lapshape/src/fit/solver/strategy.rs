//! The solver's vocabulary, shared by the dispatch (`fit/solver.rs`) and every backend: the
//! strategies, the work counters and the Tikhonov weight. A leaf module: it imports no other
//! part of the solver.

use serde::{Deserialize, Serialize};

/// The Tikhonov weight μ toward the current positions (see the module documentation).
pub const TIKHONOV_MU: f64 = 1e-6;

/// [`SolveStrategy::Hybrid`]: an α level's solves after this many (the fold check's re-solves
/// included) run on the direct solver. Measured on the VerSe cross-level fits (docs/fit.md): a
/// 7000-vertex matrix-free solve costs 45–90 ms, a factorization about the same and a Woodbury
/// correction a few; the phantom's fits with the default placement take at most two iterations
/// per level without a fold repair and never switch.
pub const HYBRID_SWITCH_SOLVES: usize = 2;

/// [`SolveStrategy::Auto`] runs [`SolveStrategy::Hybrid`] only where the direct solver's
/// estimated memory ([`SolveStrategy::direct_bytes`]) is at most this (128 MB: about 39 000
/// vertices of a 1-ring Laplacian), whatever the image.
pub const HYBRID_MAX_BYTES: f64 = 128e6;

/// How the normal equations are solved across iterations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SolveStrategy {
    /// Factor when α changes, or when the constrained set differs from the factored one
    /// in more than `refactor_flips` (64) vertices, or when CG stalls; otherwise
    /// preconditioned conjugate gradients with the current factor (a few iterations when only a
    /// few constraints changed). See docs/fit.md for the measurements behind the threshold.
    Adaptive,
    /// One numeric factorization per α level (or when CG stalls); other iterations by
    /// preconditioned conjugate gradients with that factor.
    PerLevel,
    /// A fresh numeric factorization at every iteration (the naive cost, kept for comparison).
    Refactor,
    /// Factor when α changes or when more than `max_rank` (256) constraints flipped
    /// since the factorization; otherwise an exact Woodbury correction of the factor for the
    /// flipped diagonal entries (`lowrank` module: one pair of triangular solves plus sparse
    /// columns cached per factor). Measured fastest (docs/fit.md), and exact.
    LowRank,
    /// No matrix is assembled and no complete factor is made: conjugate gradients on M·x
    /// computed from the Laplacian's neighbour lists, preconditioned by a zero-fill incomplete
    /// Cholesky factor on LᵀL's pattern (modules `matrix_free`, `ic0`). Needs about 170 bytes per
    /// vertex instead of the assembled LᵀL, its Cholesky factor and faer's work space (≈ 2 KB per
    /// vertex at 20k vertices, plus a 17 MB buffer); exact up to [`super::NormalSystem::cg_tolerance`]
    /// and [`super::NormalSystem::cg_relative`]. For memory-bound runs; measurements in docs/fit.md.
    MatrixFree,
    /// [`SolveStrategy::MatrixFree`] while an α level is short, [`SolveStrategy::LowRank`] from
    /// the iteration after the [`HYBRID_SWITCH_SOLVES`]-th of a level on (for the rest of the
    /// fit): a factorization pays for itself only over several iterations, a long level then
    /// costs a Woodbury correction per iteration instead of a conjugate-gradient solve. What
    /// [`SolveStrategy::Auto`] runs where the direct solver's memory exceeds the image's two
    /// bytes per voxel but not [`HYBRID_MAX_BYTES`].
    Hybrid,
    /// Default: [`SolveStrategy::LowRank`] when its estimated memory
    /// ([`SolveStrategy::direct_bytes`]) fits in two bytes per voxel of the target image, else
    /// [`SolveStrategy::MatrixFree`] — so the whole fit stays within 4 bytes per voxel plus the
    /// mesh (the mask takes one byte per voxel, the rest of the fit less than one) and uses the
    /// faster direct solver where the image leaves room (clinical CT volumes); else
    /// [`SolveStrategy::Hybrid`] when the estimate is at most [`HYBRID_MAX_BYTES`] (the fit then
    /// stays within the image's budget unless an α level runs long), else `MatrixFree`. See
    /// [`SolveStrategy::resolve`].
    #[default]
    Auto,
}

impl SolveStrategy {
    /// The direct solver's estimated peak memory (bytes) for `n` vertices whose Laplacian has
    /// `lap_nnz` stored entries: faer's dense work space (17 MB, allocated by the first
    /// factorization of a process and kept) plus 2 KB per vertex growing as √(n / 20 000) (the
    /// Cholesky factor's fill), times the square of the Laplacian's row length over the
    /// 1-ring's (7; LᵀL's rows grow with the square). Measured with the fit benchmark on the C2
    /// phantom (docs/fit.md): 13.6 MB at 8k and 40 MB at 20k vertices above the matrix-free
    /// fit's, against 16.4 and 41 MB estimated without the work space.
    pub fn direct_bytes(n: usize, lap_nnz: usize) -> f64 {
        let n_f = n as f64;
        let row = (lap_nnz as f64 / n_f.max(1.0) / 7.0).max(1.0);
        17e6 + 2048.0 * n_f * (n_f / 20_000.0).sqrt().max(1.0) * row * row
    }

    /// The strategy to run for a fit of `n` vertices (Laplacian with `lap_nnz` entries) to an
    /// image of `voxels` voxels with the point-to-point data term: itself, or for
    /// [`SolveStrategy::Auto`] `LowRank` when [`SolveStrategy::direct_bytes`] ≤ 2 × `voxels`,
    /// else `Hybrid` when it is at most [`HYBRID_MAX_BYTES`], else `MatrixFree`.
    pub fn resolve(self, n: usize, lap_nnz: usize, voxels: usize) -> SolveStrategy {
        self.resolve_for(n, lap_nnz, voxels, false)
    }

    /// [`SolveStrategy::resolve`] for a fit whose data term slides (`sliding`: tangential
    /// weight below 1 at α_max): there [`SolveStrategy::Auto`] takes `LowRank` whenever the
    /// estimate is at most [`HYBRID_MAX_BYTES`]. Each solve of the sliding term runs up to
    /// `SLIDING_MAX_ITERATIONS` (module `sliding`) conjugate-gradient steps, each with a solve
    /// of the point-to-point matrix, so the hybrid's matrix-free phase costs several
    /// matrix-free solves per iteration; measured on the eight VerSe cross-level fits
    /// (docs/correspondence.md) the exact low-rank solver took 0.70× the hybrid's time, with
    /// the same peak memory (the hybrid switches to it on the long levels anyway).
    pub fn resolve_for(
        self,
        n: usize,
        lap_nnz: usize,
        voxels: usize,
        sliding: bool,
    ) -> SolveStrategy {
        let direct = Self::direct_bytes(n, lap_nnz);
        match self {
            SolveStrategy::Auto if direct <= 2.0 * voxels as f64 => SolveStrategy::LowRank,
            SolveStrategy::Auto if sliding && direct <= HYBRID_MAX_BYTES => SolveStrategy::LowRank,
            SolveStrategy::Auto if direct <= HYBRID_MAX_BYTES => SolveStrategy::Hybrid,
            SolveStrategy::Auto => SolveStrategy::MatrixFree,
            s => s,
        }
    }
}

/// Counters of the work the solver did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct SolverStats {
    /// Numeric Cholesky factorizations.
    pub numeric_factorizations: usize,
    /// Solves answered directly by a factorization of the current matrix.
    pub direct_solves: usize,
    /// Solves answered by preconditioned conjugate gradients.
    pub pcg_solves: usize,
    /// Total preconditioned CG iterations (over all solves, counting the three columns together).
    pub pcg_iterations: usize,
    /// Solves answered by a low-rank (Woodbury) correction of the factor.
    #[serde(default)]
    pub lowrank_solves: usize,
    /// Sparse columns L⁻¹eᵢ computed for low-rank corrections.
    #[serde(default)]
    pub lowrank_columns: usize,
    /// Matrix-free CG solves that stopped at the iteration cap before reaching the tolerance
    /// (their iterate is used).
    #[serde(default)]
    pub cg_unconverged: usize,
}

/// The counters of two solvers' work together (the hybrid strategy runs two).
impl std::ops::Add for SolverStats {
    type Output = SolverStats;

    fn add(self, o: SolverStats) -> SolverStats {
        SolverStats {
            numeric_factorizations: self.numeric_factorizations + o.numeric_factorizations,
            direct_solves: self.direct_solves + o.direct_solves,
            pcg_solves: self.pcg_solves + o.pcg_solves,
            pcg_iterations: self.pcg_iterations + o.pcg_iterations,
            lowrank_solves: self.lowrank_solves + o.lowrank_solves,
            lowrank_columns: self.lowrank_columns + o.lowrank_columns,
            cg_unconverged: self.cg_unconverged + o.cg_unconverged,
        }
    }
}
