//! What a fit reports: per-iteration records, per-vertex constraint states and the serialisable
//! [`FitReport`].

use serde::{Deserialize, Serialize};

use crate::align::Placement;
use crate::eval::SurfaceDistance;
use crate::fit::config::ResolvedConfig;
use crate::fit::solver::SolverStats;
use crate::io::landmarks::Landmark;
use crate::mesh::Mesh;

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
    /// E_deform (Eq. 4) of the solver's step before the fold check held or rejected parts of
    /// it; equals `e_deform` when the fold check left the step whole.
    #[serde(default)]
    pub e_deform_solved: f64,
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
    /// The surface distance ([`crate::eval::surface_distance()`], the same numbers as
    /// `lapshape eval`): symmetric headline and each direction (mesh → mask boundary, mask
    /// boundary → mesh).
    pub surface_distance: SurfaceDistance,
    /// Pairs of non-adjacent triangles of the fitted mesh that intersect.
    pub self_intersecting_pairs: usize,
    /// Faces whose normal points against the same face's normal in the template as given
    /// (dot product < 0; [`crate::mesh::quality::flipped_faces`], as `lapshape eval
    /// --template`). A placement's symmetric positive-definite scale never flips a normal,
    /// so only rotation and deformation do: a fit turned upside down shows about half its
    /// faces flipped.
    pub flipped_faces: usize,
    /// Edges of the fitted mesh across which the surface turns by more than 90° (the two faces'
    /// normals point against each other; [`crate::mesh::quality::folded_edges`], as `lapshape
    /// eval`): local folds, which need not intersect. Absent (0) in reports written before
    /// the measure existed.
    #[serde(default)]
    pub folded_edges: usize,
    /// Number of faces of the mesh (the denominator of the flag fractions).
    pub n_faces: usize,
    /// Faces whose normalised area ratio to the placed template is outside [1/k, k],
    /// k = `qc.distortion_ratio` ([`crate::fit::flags`]).
    pub distorted_faces: usize,
    /// Edge lengths of the placed template.
    pub edges_placed: EdgeSummary,
    /// Edge lengths of the fitted mesh.
    pub edges_fitted: EdgeSummary,
    /// Relative SD of the vertex coordinates along x, y, z (Eq. 7): fitted vs. template.
    pub relative_sd: [f64; 3],
    /// The global affine part of the deformation: the least-squares affine map from the placed
    /// template to the fitted mesh ([`crate::laplacian::affine`]), summarised. Absent in
    /// reports written before the measure existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub affine_after_placement: Option<AffineSummary>,
}

/// How much global stretch, volume change and rotation a fit made after its placement: the
/// least-squares affine map A from the placed template to the fitted mesh by its polar
/// decomposition A = R S ([`crate::laplacian::affine::polar_summary`]). A placement that got
/// the subject's size and axes right leaves stretch ≈ (1, 1, 1), determinant ≈ 1 and a small
/// angle; the deformation absorbed what it did not.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AffineSummary {
    /// Singular values of A, largest first (1 = no stretch along that principal direction).
    pub stretch: [f64; 3],
    /// det A: the volume ratio the affine part accounts for (negative: a mirrored fit).
    pub determinant: f64,
    /// The rotation angle of R, degrees (absent for a singular map).
    pub rotation_deg: Option<f64>,
}

impl AffineSummary {
    /// The summary of the affine map `placed` → `fitted` (equal vertex counts).
    pub fn between(placed: &[glam::DVec3], fitted: &[glam::DVec3]) -> AffineSummary {
        let a = crate::laplacian::affine::affine_linear_part(placed, fitted);
        let (stretch, determinant, rotation_deg) = crate::laplacian::affine::polar_summary(a);
        AffineSummary {
            stretch: stretch.to_array(),
            determinant,
            rotation_deg: rotation_deg.is_finite().then_some(rotation_deg),
        }
    }
}

/// Why the fit loop stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// Every α stage ended with E_deform < ε on an accepted step, the last one α_min (Eq. 4–5).
    #[default]
    Converged,
    /// The iteration cap `max_iterations` was reached.
    MaxIterations,
    /// At least one stage ended because the fold check rejected the step, or held at least
    /// [`crate::fit::FORCED_HOLD_FRACTION`] of the vertices at their previous positions, so that
    /// E_deform fell under ε although the solver's own step (`e_deform_solved`) did not: the
    /// stage was stopped, not converged.
    StepsRejected,
}

impl StopReason {
    /// The name used in reports and summaries.
    pub fn as_str(self) -> &'static str {
        match self {
            StopReason::Converged => "converged",
            StopReason::MaxIterations => "max_iterations",
            StopReason::StepsRejected => "steps_rejected",
        }
    }
}

/// Where a landmark was attached on the template.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LandmarkSnap {
    /// The landmark's name.
    pub name: String,
    /// The template vertex it is attached to (for a surface point: the nearest vertex).
    pub vertex: u32,
    /// For a surface point: the template face it lies on (its weights are in the landmark
    /// file); absent for a vertex landmark.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub face: Option<u32>,
    /// Distance from the given point to where it was attached (the vertex, or the surface
    /// point), mm (0 for a landmark given by index or by face and weights).
    pub distance_mm: f64,
    /// The same in mean edge lengths of the template.
    pub distance_edges: f64,
    /// The name of an earlier vertex landmark attached to the same vertex, if any (surface
    /// points are distinct points even when they share a nearest vertex).
    pub shares_vertex_with: Option<String>,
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
    /// Whether the fit converged: `stop_reason` is `converged`.
    pub converged: bool,
    /// Why the fit loop stopped.
    #[serde(default)]
    pub stop_reason: StopReason,
    /// Stages that ended because the fold check rejected or mostly held a step whose solved
    /// E_deform was at least ε ([`StopReason::StepsRejected`]).
    #[serde(default)]
    pub stages_ended_by_rejection: usize,
    /// Solver work counters.
    pub solver: SolverStats,
    /// Vertices per constraint state at the last iteration (every state, the fold check's
    /// included; they sum to the vertex count).
    pub final_constraints: ConstraintCounts,
    /// Per-iteration trace.
    pub trace: Vec<IterationRecord>,
    /// Quality control of the result.
    pub qc: FitQc,
    /// What the crease relaxation did (with `crease_relaxation` > 0; absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crease_relaxation: Option<super::crease::CreaseRelaxation>,
    /// Fitted landmark positions (name, vertex, x, y, z), if landmarks were given.
    pub landmarks: Vec<(String, u32, [f64; 3])>,
    /// How each landmark was attached to the template (snap distances), if landmarks were given.
    #[serde(default)]
    pub landmark_snaps: Vec<LandmarkSnap>,
    /// QC flags ([`crate::fit::flags`]) under the configuration's `qc` thresholds.
    #[serde(default)]
    pub flags: QcFlags,
    /// Warnings about the inputs (e.g. a template with slivers), also printed by the CLI.
    #[serde(default)]
    pub warnings: Vec<String>,
    /// Total wall time, s.
    pub wall_seconds: f64,
}

/// The QC flags of one fit: one bool per flag and the names of the raised ones.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct QcFlags {
    /// Too many faces flipped against the template.
    pub flipped_faces: bool,
    /// The placement rotated the template by more than the threshold.
    pub large_rotation: bool,
    /// The fitted mesh intersects itself.
    pub self_intersections: bool,
    /// The symmetric p95 surface distance is high for the voxel size.
    pub high_surface_distance: bool,
    /// Too many faces changed their area strongly against the placed template.
    pub distortion: bool,
    /// Dice below the threshold.
    pub low_dice: bool,
    /// The fit did not converge (see [`StopReason`]).
    pub not_converged: bool,
    /// Two principal variances were nearly equal (the placement's rotation is ill-defined).
    pub placement_ambiguous: bool,
    /// A landmark snapped far from its point, or two landmarks snapped onto one vertex.
    pub landmark_snap: bool,
    /// The names of the raised flags, in the order above.
    pub raised: Vec<String>,
}

/// Every flag name, in the order of [`QcFlags`]'s fields (and of the summary's columns).
pub const FLAG_NAMES: [&str; 9] = [
    "flipped_faces",
    "large_rotation",
    "self_intersections",
    "high_surface_distance",
    "distortion",
    "low_dice",
    "not_converged",
    "placement_ambiguous",
    "landmark_snap",
];

/// Vertices per constraint state ([`FitReport::final_constraints`]; the codes of the
/// `constraint_state` point array: 0, 1, 2, 3).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConstraintCounts {
    /// Pulled to a boundary point (0).
    pub constrained: usize,
    /// Boundary dropped by the self-intersection guard (1).
    pub dropped_by_guard: usize,
    /// No boundary within the search distance (2).
    pub no_boundary: usize,
    /// Boundary dropped by the fold check (3). Reports written before this count existed
    /// read as 0.
    #[serde(default)]
    pub dropped_by_fold_check: usize,
}

/// Vertices per final constraint state ([`FitReport::final_constraints`]).
pub(super) fn constraint_counts(constraints: &[ConstraintState]) -> ConstraintCounts {
    let count = |state| constraints.iter().filter(|c| **c == state).count();
    ConstraintCounts {
        constrained: count(ConstraintState::Constrained),
        dropped_by_guard: count(ConstraintState::DroppedByGuard),
        no_boundary: count(ConstraintState::NoBoundary),
        dropped_by_fold_check: count(ConstraintState::DroppedByFoldCheck),
    }
}

/// Every landmark's name, template vertex and position on `fitted` ([`FitReport::landmarks`]:
/// its surface point, or its vertex). The landmarks were checked against the template, whose
/// connectivity `fitted` has.
pub(super) fn fitted_landmarks(
    landmarks: &[Landmark],
    fitted: &Mesh,
) -> Vec<(String, u32, [f64; 3])> {
    landmarks
        .iter()
        .map(|l| {
            let p = l
                .position(fitted)
                .unwrap_or_else(|_| fitted.positions()[l.vertex as usize]);
            (l.name.clone(), l.vertex, p.to_array())
        })
        .collect()
}

#[cfg(test)]
mod constraint_count_tests {
    use super::*;

    #[test]
    fn every_state_is_counted_and_old_reports_still_read() {
        use ConstraintState::*;
        let c = constraint_counts(&[Constrained, DroppedByFoldCheck, NoBoundary, Constrained]);
        assert_eq!(
            c,
            ConstraintCounts {
                constrained: 2,
                dropped_by_guard: 0,
                no_boundary: 1,
                dropped_by_fold_check: 1
            }
        );
        // A report written with three counts (no fold-check count) reads with 0 for it.
        let old: ConstraintCounts = serde_json::from_str("[5, 1, 2]").unwrap();
        assert_eq!(
            (old.constrained, old.dropped_by_guard, old.no_boundary),
            (5, 1, 2)
        );
        assert_eq!(old.dropped_by_fold_check, 0);
        let new: ConstraintCounts =
            serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
        assert_eq!(new, c);
    }
}
