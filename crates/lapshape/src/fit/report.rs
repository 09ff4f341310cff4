//! What a fit reports: per-iteration records, per-vertex constraint states and the serialisable
//! [`FitReport`].

use serde::{Deserialize, Serialize};

use crate::align::Placement;
use crate::fit::config::ResolvedConfig;
use crate::fit::solver::SolverStats;

/// One iteration of the fit loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IterationRecord {
    /// Iteration number, from 1.
    pub iteration: usize,
    /// Rigidity α used (Eq. 2, 5).
    pub alpha: f64,
    /// Stage κ (Eq. 5).
    pub kappa: u32,
    /// Mean vertex displacement of this iteration (Eq. 4), mm.
    pub e_deform: f64,
    /// Constrained vertices m (boundary found and not dropped by the guard).
    pub m: usize,
    /// Boundaries found but dropped by the self-intersection guard.
    pub dropped_by_guard: usize,
    /// Search distance t_boundary used, mm.
    pub t_boundary: f64,
    /// Whether this iteration's solve ran a numeric factorization.
    pub factorized: bool,
    /// Preconditioned CG iterations of this iteration's solve (0 for a direct solve).
    pub pcg_iterations: usize,
    /// Wall time of this iteration, s.
    pub seconds: f64,
    /// Of which: boundary search, s.
    pub search_seconds: f64,
    /// Of which: self-intersection guard, s.
    pub guard_seconds: f64,
    /// Of which: assembling and solving the normal equations, s.
    pub solve_seconds: f64,
    /// Vertices whose cᵢ the fold check dropped (this iteration or earlier in the stage).
    #[serde(default)]
    pub dropped_by_fold_check: usize,
    /// Whether the step was rejected (the mesh kept) because the fold check could not remove a
    /// new self-intersection by dropping constraints.
    #[serde(default)]
    pub step_rejected: bool,
    /// Vertices the fold check held at their previous positions (the step was taken elsewhere)
    /// because dropping constraints did not remove a new self-intersection.
    #[serde(default)]
    pub held_by_fold_check: usize,
    /// Of which: the fold check (self-intersection test and re-solves), s.
    #[serde(default)]
    pub fold_seconds: f64,
}

/// The state of one vertex's external reference after the last iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConstraintState {
    /// A boundary was found and used as cᵢ.
    Constrained,
    /// A boundary was found but the guard dropped it (the segment crossed the mesh).
    DroppedByGuard,
    /// No boundary within t_boundary along ±n.
    NoBoundary,
    /// A boundary was found and passed the guard, but using it made the mesh intersect itself
    /// (the fold check, [`crate::fit::FitConfig::fold_check`]).
    DroppedByFoldCheck,
}

/// Edge-length statistics, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EdgeSummary {
    /// Mean edge length.
    pub mean: f64,
    /// Standard deviation.
    pub sd: f64,
    /// Shortest edge.
    pub min: f64,
    /// Longest edge.
    pub max: f64,
}

/// Quality control of the fitted mesh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitQc {
    /// Dice / similarity index (Eq. 6) between the voxelised fitted mesh and the mask.
    pub dice: f64,
    /// Mean distance from a fitted vertex to the mask boundary, mm.
    pub mean_surface_distance: f64,
    /// 95th percentile of that distance, mm.
    pub p95_surface_distance: f64,
    /// Maximum of that distance, mm.
    pub max_surface_distance: f64,
    /// Pairs of non-adjacent triangles of the fitted mesh that intersect.
    pub self_intersecting_pairs: usize,
    /// Faces whose normal turned by more than 90° relative to the placed template.
    pub flipped_faces: usize,
    /// Edge lengths of the placed template.
    pub edges_placed: EdgeSummary,
    /// Edge lengths of the fitted mesh.
    pub edges_fitted: EdgeSummary,
    /// Relative SD of the vertex coordinates along x, y, z (Eq. 7): fitted vs. template.
    pub relative_sd: [f64; 3],
}

/// The serialisable report of a fit (all numbers but timings are deterministic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// The parameters actually used.
    pub config: ResolvedConfig,
    /// How the template was placed.
    pub placement: Placement,
    /// Iterations run.
    pub iterations: usize,
    /// Whether the α_min stage converged before the iteration cap.
    pub converged: bool,
    /// Numeric Cholesky factorizations.
    pub numeric_factorizations: usize,
    /// Solver work counters.
    pub solver: SolverStats,
    /// Vertices constrained / dropped by the guard / without boundary at the last iteration.
    pub final_constraints: [usize; 3],
    /// Per-iteration trace.
    pub trace: Vec<IterationRecord>,
    /// Quality control of the result.
    pub qc: FitQc,
    /// Fitted landmark positions (name, vertex, x, y, z), if landmarks were given.
    pub landmarks: Vec<(String, u32, [f64; 3])>,
    /// Total wall time, s.
    pub wall_seconds: f64,
}
