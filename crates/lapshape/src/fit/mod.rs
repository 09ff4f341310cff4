//! The fit loop (Section II, Eq. 2–5): [`fit`] runs these stages, each in its own file.
//!
//! 0. inputs (`inputs.rs`): the configuration, a closed-manifold template, the landmarks' snaps
//!    ([`flags::check_landmarks`]), a non-empty target mask;
//! 1. placement (II.A, `placement.rs`): [`crate::align::place_with`], the "auto" parameters
//!    resolved by the placed template's sizes ([`config`]), then the affine refinement on the
//!    guarded boundary hits;
//! 2. the normal equations of Eq. (3) over the template's Laplacian ([`solver`], `step.rs`);
//!
//! then the stages of the progressive weighting (Eq. 5, `stages.rs` over [`crate::schedule`]),
//! each iteration (`step.rs`, returning its [`IterationRecord`]) being
//!
//! 3. vertex normals of the current mesh;
//! 4. boundary search along ±nᵢ within t_boundary(α) ([`crate::boundary`]) → cᵢ;
//! 5. self-intersection guard (`guard.rs`, over [`crate::intersect`]): drop cᵢ whose search
//!    segment crosses the current mesh;
//! 6. solve the normal equations ([`solver`]) for V';
//! 7. fold check (`fold_check.rs`): a solution that adds self-intersections is repaired (drop
//!    constraints and re-solve, hold the offending region) or rejected;
//! 8. divergence check (a vertex beyond the image's diagonal outside the image fails the fit),
//!    then E_deform (Eq. 4) of the step, which ends the stage below ε;
//!
//! until the α_min stage converges or the iteration cap is reached (a stage ended by the fold
//! check is not convergence: [`StopReason::StepsRejected`]); then, with `crease_relaxation`,
//!
//! 8b. the crease relaxation (`crease.rs`): the folded edges' regions relaxed; then
//!
//! 9. the QC ([`qc`]) and its flags ([`flags`]), in the [`FitReport`] ([`report`]; what a fit
//!    writes is in [`outputs`]).
//!
//! The fitted mesh keeps the template's vertex order and faces, so results are in vertex
//! correspondence.
//!
//! Module order: each file imports only the ones before it, none imports this one —
//! `solver`, `config`, `report`, `qc`, `flags`, `guard`, `fold_check`, `inputs`, `placement`,
//! `step`, `stages`; `outputs` builds on [`FitResult`].
//!
//! Determinism: every per-vertex step writes its own output slot (parallel maps collected in
//! index order) and every reduction runs sequentially in index order, so results are bitwise
//! identical for any number of rayon threads.

pub mod config;
mod crease;
pub mod flags;
mod fold_check;
mod guard;
mod inputs;
pub mod outputs;
mod placement;
pub mod qc;
pub mod report;
pub mod solver;
mod stages;
mod step;

use std::time::Instant;

pub use config::{
    BoundaryFit, FitConfig, GuardMode, LaplacianReference, Length, Method, ResolvedConfig,
};
pub use crease::{CreaseRelaxation, CREASE_MAX_SWEEPS};
pub use flags::{QcFlags, QcThresholds, SnapPolicy};
pub use fold_check::FORCED_HOLD_FRACTION;
pub use report::{
    AffineSummary, ConstraintCounts, ConstraintState, EdgeSummary, FitQc, FitReport,
    IterationRecord, LandmarkSnap, StopReason,
};
pub use solver::{NormalSystem, SolveStrategy, SolverStats};
pub use stages::{FitObserver, NoObserver};

use report::{constraint_counts, fitted_landmarks};
use step::{FitStep, System};

use crate::align::Placement;
use crate::error::Result;
use crate::image::Volume;
use crate::io::landmarks::Landmark;
use crate::mesh::Mesh;

/// Everything a fit produces.
#[derive(Debug, Clone)]
pub struct FitResult {
    /// The template after placement (II.A), before deformation.
    pub placed: Mesh,
    /// The fitted mesh: template vertex order and faces.
    pub fitted: Mesh,
    /// The constraint state of every vertex at the last iteration.
    pub constraints: Vec<ConstraintState>,
    /// Placement details.
    pub placement: Placement,
    /// The report (parameters, trace, QC).
    pub report: FitReport,
}

/// Fit `template` to the object of the binary `mask` (voxels > 0) by `config`. `landmarks`
/// (template vertices) are reported at their fitted positions, with their snap distances
/// ([`flags::check_landmarks`]: a far snap or two vertex landmarks on one vertex is refused unless
/// `qc.landmark_snap = "flag"`). The report carries the QC flags ([`flags`]) and warnings about
/// the template ([`flags::template_warnings`]). Errors: template not a closed manifold
/// (InvalidMesh), empty mask (InvalidImage), template not overlapping the image after
/// placement (FitFailed), a numerical failure (Numerical); never a partial result.
pub fn fit(
    template: &Mesh,
    mask: &Volume<u8>,
    config: &FitConfig,
    landmarks: Option<&[Landmark]>,
    observer: &mut dyn FitObserver,
) -> Result<FitResult> {
    let t_start = Instant::now();
    let inputs = inputs::check(template, mask, config, landmarks)?;
    let placed = placement::place(template, inputs.topology.get(), mask, config)?;
    let (placement, guard, mut cfg) = (placed.placement, placed.guard, placed.cfg);
    let n = placed.mesh.n_vertices();
    let system = System::new(inputs.topology, &mut cfg, n, mask.data().len())?;
    // The loop keeps the placed positions and the current ones; the meshes are made after it.
    let placed_positions = placed.mesh.into_positions();
    let faces = template.faces();
    let mut step = FitStep::new(&cfg, mask, faces, guard, system, placed_positions.clone())?;
    let run = stages::run(&mut step, cfg.schedule, observer)?;
    let mut end = step.finish();
    let crease = if cfg.crease_relaxation > 0 {
        let (o, pairs) = crease::relax(
            &mut end.positions,
            faces,
            cfg.crease_relaxation,
            end.known_pairs,
        )?;
        end.known_pairs = pairs;
        Some(o)
    } else {
        None
    };
    let placed = Mesh::new(placed_positions, faces.to_vec())?;
    let fitted = Mesh::new(end.positions, faces.to_vec())?;
    let qc = qc::quality(
        template,
        &placed,
        &fitted,
        mask,
        end.known_pairs,
        cfg.qc.distortion_ratio,
    )?;
    let stop_reason = run.stop_reason();
    let thresholds = cfg.qc;
    let mut report = FitReport {
        config: cfg,
        placement: placement.clone(),
        iterations: run.iterations,
        converged: stop_reason == StopReason::Converged,
        stop_reason,
        stages_ended_by_rejection: run.ended_by_rejection,
        solver: end.stats,
        final_constraints: constraint_counts(&end.constraints),
        trace: run.trace,
        qc,
        crease_relaxation: crease,
        landmarks: fitted_landmarks(landmarks.unwrap_or(&[]), &fitted),
        landmark_snaps: inputs.landmark_snaps,
        flags: QcFlags::default(),
        warnings: inputs.warnings,
        wall_seconds: t_start.elapsed().as_secs_f64(),
    };
    report.flags = QcFlags::evaluate(&report, &thresholds);
    Ok(FitResult {
        placed,
        fitted,
        constraints: end.constraints,
        placement,
        report,
    })
}
