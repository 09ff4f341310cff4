//! The fit loop (Section II, Eq. 2–5). Each stage has its own file:
//!
//! 0. placement (II.A): [`crate::align::place_with`], then the affine refinement on the guarded
//!    boundary hits (`placement.rs`); the placed template's sizes resolve the "auto" parameters
//!    ([`config`]);
//!
//! then iterate
//!
//! 1. vertex normals of the current mesh;
//! 2. boundary search along ±nᵢ within t_boundary(α) ([`crate::boundary`]) → cᵢ;
//! 3. self-intersection guard (`guard.rs`, over [`crate::intersect`]): drop cᵢ whose search
//!    segment crosses the current mesh;
//! 4. solve the normal equations of Eq. (3) ([`solver`]) for V';
//! 5. fold check (`fold_check.rs`): a solution that adds self-intersections is repaired (drop
//!    constraints and re-solve, hold the offending region) or rejected;
//! 6. E_deform (Eq. 4) and the progressive weighting schedule (Eq. 5, [`crate::schedule`]);
//!
//! until the α_min stage converges or the iteration cap is reached (a stage ended by the fold
//! check is not convergence: [`StopReason::StepsRejected`]); then the QC ([`qc`]) and its flags
//! ([`flags`]). The fitted mesh keeps the template's vertex order and faces, so results are in
//! vertex correspondence.
//!
//! Determinism: every per-vertex step writes its own output slot (parallel maps collected in
//! index order) and every reduction runs sequentially in index order, so results are bitwise
//! identical for any number of rayon threads.

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod config;
pub mod flags;
mod fold_check;
mod guard;
pub mod outputs;
mod placement;
pub mod qc;
pub mod report;
pub mod solver;

use std::time::Instant;

use glam::DVec3;

pub use config::{FitConfig, GuardMode, LaplacianReference, Length, ResolvedConfig};
pub use flags::{QcFlags, QcThresholds, SnapPolicy};
pub use fold_check::FORCED_HOLD_FRACTION;
pub use report::{
    ConstraintState, EdgeSummary, FitQc, FitReport, IterationRecord, LandmarkSnap, StopReason,
};
pub use solver::{NormalSystem, SolveStrategy, SolverStats};

use fold_check::{FoldCheck, Resolve};
use guard::Guard;
use placement::{mean_edge_and_size, refine_placement};

use crate::align::{place_with, Placement, VolumeOverlap};
use crate::boundary::{search_all, MaskField, SearchParams};
use crate::error::{Error, ErrorKind, Result};
use crate::image::Volume;
use crate::io::landmarks::Landmark;
use crate::laplacian::Laplacian;
use crate::mesh::checks::require_closed_manifold_with;
use crate::mesh::moments::volume_moments;
use crate::mesh::topology::Topology;
use crate::mesh::{vertex_normals_of, Mesh};
use crate::schedule::{e_deform, ScheduleState, Step};
use flags::{check_landmarks, template_warnings};

/// Receives the fit's progress (e.g. for a progress bar).
pub trait FitObserver {
    /// Called after every iteration with its record.
    fn iteration(&mut self, record: &IterationRecord);
}

/// An observer that ignores everything.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoObserver;

impl FitObserver for NoObserver {
    fn iteration(&mut self, _record: &IterationRecord) {}
}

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

/// The image's bounding box grown by its diagonal on every side: a vertex outside it has left
/// the image for good (the fit diverged).
struct Domain {
    lo: DVec3,
    hi: DVec3,
}

impl Domain {
    fn around(mask: &Volume<u8>) -> Domain {
        let d = mask.dims();
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for c in 0..8 {
            let ijk = DVec3::new(
                if c & 1 == 0 { -0.5 } else { d[0] as f64 - 0.5 },
                if c & 2 == 0 { -0.5 } else { d[1] as f64 - 0.5 },
                if c & 4 == 0 { -0.5 } else { d[2] as f64 - 0.5 },
            );
            let p = mask.voxel_to_world(ijk);
            lo = lo.min(p);
            hi = hi.max(p);
        }
        let diag = (hi - lo).length();
        Domain {
            lo: lo - DVec3::splat(diag),
            hi: hi + DVec3::splat(diag),
        }
    }

    fn contains(&self, p: DVec3) -> bool {
        p.cmpge(self.lo).all() && p.cmple(self.hi).all()
    }
}

/// Fit `template` to the object of the binary `mask` (voxels > 0) by `config`. `landmarks`
/// (template vertices) are reported at their fitted positions, with their snap distances
/// ([`flags::check_landmarks`]: a far snap or two landmarks on one vertex is refused unless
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
    config.check()?;
    // The template's connectivity: its cached one, or one made here and freed before the loop,
    // which keeps only the 1-ring neighbours (peak memory; the template's cache stays empty).
    let own_topology = template
        .topology_if_built()
        .is_none()
        .then(|| Topology::new(template.n_vertices(), template.faces()));
    let topology = own_topology.as_ref().unwrap_or_else(|| template.topology());
    require_closed_manifold_with(template, topology, "template")?;
    let landmark_snaps = match landmarks {
        Some(lms) => check_landmarks(lms, template, &config.qc)?,
        None => Vec::new(),
    };
    let warnings = template_warnings(template);
    if !mask.data().iter().any(|&v| v > 0) {
        return Err(Error::invalid_image(
            "the target mask is empty: no voxel is set (wrong label?), nothing to fit",
        ));
    }
    let min_spacing = mask.spacing().min_element();
    let overlap = match volume_moments(template) {
        Some(m) if m.volume > 0.0 => Some(VolumeOverlap::new(template, m.volume, mask)?),
        _ => None,
    };
    let (placed, placement) = place_with(
        template,
        mask,
        config.init,
        &config.placement_rule(),
        overlap.as_ref(),
    )?;
    let (mean_edge, size) = mean_edge_and_size(&placed, topology);
    let mut cfg = config.resolve(min_spacing, mean_edge, size)?;
    let field = MaskField::new(mask);
    let domain = Domain::around(mask);
    if !placed.positions().iter().any(|&p| field.value(p) > 0.0) {
        return Err(Error::new(
            ErrorKind::FitFailed,
            "after placement no template vertex lies on or near the target object; the \
             template and the image do not overlap (check the world frames or the init mode)",
        ));
    }

    let mut placed = placed;
    let mut placement = placement;
    let mut guard = Guard::new(
        placed.faces(),
        placed.positions(),
        cfg.guard,
        cfg.t_sampling,
    );
    if cfg.affine_refinement > 0 {
        refine_placement(
            &mut placed,
            &mut placement,
            &field,
            overlap.as_ref(),
            &mut guard,
            &cfg,
            min_spacing,
        );
    }
    // The placement's samples are not needed any more (peak memory).
    drop(overlap);
    let n = placed.n_vertices();
    // The template's faces serve the whole loop (peak memory: no copies).
    let faces = template.faces();
    let lap = Laplacian::uniform_with(topology, cfg.rings);
    // "auto" becomes the strategy used (the report's config shows it).
    cfg.solver = cfg.solver.resolve(n, lap.nnz(), mask.data().len());
    let ring1 = cfg.fold_check.then(|| topology.neighbor_rows().clone());
    drop(own_topology);
    let mut sys = NormalSystem::new(&lap, cfg.solver)?;
    drop(lap);
    let template_ltl = match cfg.laplacian_reference {
        LaplacianReference::Template => Some(sys.ltl_apply(placed.positions())),
        LaplacianReference::Current => None,
    };
    // The loop keeps the placed positions and the current ones; the meshes are made after it.
    let placed_positions = placed.into_positions();
    let mut positions = placed_positions.clone();
    let mut state = ScheduleState::new(cfg.schedule);
    let mut trace = Vec::new();
    let mut constraints = vec![ConstraintState::NoBoundary; n];
    let mut capped = false;
    let mut stages_ended_by_rejection = 0usize;
    let mut s = vec![0.0f64; n];
    let mut targets = vec![DVec3::ZERO; n];
    // Vertices dropped for the rest of the current stage: by the guard (with
    // `FitConfig::sticky_guard`) or by the fold check.
    let mut stage_dropped: Vec<Option<ConstraintState>> = vec![None; n];
    let mut fold = match ring1 {
        Some(ring1) => Some(FoldCheck::new(
            faces,
            &positions,
            ring1,
            cfg.fold_repair_rounds,
        )?),
        None => None,
    };
    loop {
        let t_iter = Instant::now();
        let alpha = state.alpha();
        let kappa = state.kappa();
        let t_boundary = cfg.t_boundary(alpha);
        let params = SearchParams {
            t_sampling: cfg.t_sampling,
            t_boundary,
            tolerance: 1e-3 * min_spacing,
        };
        let normals = vertex_normals_of(faces, &positions);
        let hits = search_all(&field, &positions, &normals, &params);
        let search_seconds = t_iter.elapsed().as_secs_f64();
        let guard_hits = guard.crossed(faces, &positions, &normals, &hits, t_boundary);
        let guard_seconds = t_iter.elapsed().as_secs_f64() - search_seconds;
        let t_solve = Instant::now();
        let before = sys.stats();
        let mut m = 0usize;
        let mut dropped = 0usize;
        let mut fold_dropped = 0usize;
        for i in 0..n {
            if hits[i].is_some() && guard_hits[i] && cfg.sticky_guard {
                stage_dropped[i].get_or_insert(ConstraintState::DroppedByGuard);
            }
            match (hits[i], stage_dropped[i]) {
                (Some(_), Some(state)) => {
                    s[i] = 0.0;
                    constraints[i] = state;
                    if state == ConstraintState::DroppedByFoldCheck {
                        fold_dropped += 1;
                    } else {
                        dropped += 1;
                    }
                }
                (Some(h), None) if !guard_hits[i] => {
                    s[i] = 1.0;
                    targets[i] = positions[i] + h.c * cfg.beta;
                    constraints[i] = ConstraintState::Constrained;
                    m += 1;
                }
                (Some(_), None) => {
                    s[i] = 0.0;
                    constraints[i] = ConstraintState::DroppedByGuard;
                    dropped += 1;
                }
                (None, _) => {
                    s[i] = 0.0;
                    constraints[i] = ConstraintState::NoBoundary;
                }
            }
        }
        // The search's results are in `s` and `targets` now (peak memory during the solve).
        drop((hits, guard_hits, normals));
        let ltl_current;
        let ltl_vref: &[DVec3] = match &template_ltl {
            Some(t) => t,
            None => {
                ltl_current = sys.ltl_apply(&positions);
                &ltl_current
            }
        };
        let mut next = sys.solve(alpha, &s, &targets, ltl_vref, &positions)?;
        // E_deform of the step the solver asked for, before the fold check held or rejected it.
        let e_solved = e_deform(&positions, &next);
        let solve_seconds = t_solve.elapsed().as_secs_f64();
        let t_fold = Instant::now();
        let mut rejected = false;
        let mut held = 0usize;
        if let Some(fold) = fold.as_mut() {
            let solve = Resolve {
                sys: &mut sys,
                alpha,
                targets: &targets,
                ltl_vref,
            };
            let outcome = fold.check(solve, faces, &positions, next, &mut s)?;
            for &v in &outcome.dropped {
                constraints[v] = ConstraintState::DroppedByFoldCheck;
                stage_dropped[v] = Some(ConstraintState::DroppedByFoldCheck);
            }
            m -= outcome.dropped.len();
            fold_dropped += outcome.dropped.len();
            held = outcome.held;
            rejected = outcome.rejected;
            next = outcome.next;
        }
        let fold_seconds = t_fold.elapsed().as_secs_f64();
        let after = sys.stats();
        if let Some(i) = next.iter().position(|p| !domain.contains(*p)) {
            return Err(Error::new(
                ErrorKind::FitFailed,
                format!(
                    "the fit diverged at iteration {}: vertex {i} moved to {:?} mm, more than the \
                     image's diagonal outside the image (are alpha and beta sensible?)",
                    state.iterations() + 1,
                    next[i].to_array()
                ),
            ));
        }
        let e = e_deform(&positions, &next);
        positions = next;
        let record = IterationRecord {
            iteration: state.iterations() + 1,
            alpha,
            kappa,
            e_deform: e,
            m,
            dropped_by_guard: dropped,
            t_boundary,
            factorized: after.numeric_factorizations > before.numeric_factorizations,
            pcg_iterations: after.pcg_iterations - before.pcg_iterations,
            seconds: t_iter.elapsed().as_secs_f64(),
            search_seconds,
            guard_seconds,
            solve_seconds,
            dropped_by_fold_check: fold_dropped,
            step_rejected: rejected,
            held_by_fold_check: held,
            fold_seconds,
            e_deform_solved: e_solved,
        };
        // The stage ends below when E_deform < ε; when the solver's own step was not small and
        // the fold check rejected it or held a large part of the mesh, that end was forced, not
        // converged (a few held vertices are a local repair: the rest of the mesh converged).
        let forced = (rejected || held as f64 >= FORCED_HOLD_FRACTION * n as f64)
            && e_solved >= cfg.schedule.epsilon;
        observer.iteration(&record);
        trace.push(record);
        match state.record(e) {
            Step::Continue => {}
            Step::NextStage { .. } => {
                // A rejected (or mostly held) step leaves E_deform < ε: the stage stopped, it
                // did not converge.
                stages_ended_by_rejection += forced as usize;
                sys.invalidate();
                stage_dropped.iter_mut().for_each(|d| *d = None);
            }
            Step::Converged => {
                stages_ended_by_rejection += forced as usize;
                break;
            }
            Step::IterationCap => {
                capped = true;
                break;
            }
        }
    }
    let stats = sys.stats();
    // With the fold check on, the checker's last pairs are those of the final positions
    // (exactly the full test's): the QC reuses their count.
    let known_pairs = fold.as_ref().map(FoldCheck::pairs);
    // Free the solver, the guard's tree and the loop's buffers before the QC allocates its own
    // (peak memory: the two phases never overlap).
    drop((sys, guard, template_ltl, s, targets, stage_dropped, fold));
    let placed = Mesh::new(placed_positions, faces.to_vec())?;
    let mesh = Mesh::new(positions, faces.to_vec())?;
    let final_constraints = [
        constraints
            .iter()
            .filter(|c| **c == ConstraintState::Constrained)
            .count(),
        constraints
            .iter()
            .filter(|c| **c == ConstraintState::DroppedByGuard)
            .count(),
        constraints
            .iter()
            .filter(|c| **c == ConstraintState::NoBoundary)
            .count(),
    ];
    let qc = qc::quality(
        template,
        &placed,
        &mesh,
        mask,
        known_pairs,
        cfg.qc.distortion_ratio,
    )?;
    let stop_reason = if capped {
        StopReason::MaxIterations
    } else if stages_ended_by_rejection > 0 {
        StopReason::StepsRejected
    } else {
        StopReason::Converged
    };
    let landmarks_out = landmarks
        .unwrap_or(&[])
        .iter()
        .map(|l| {
            (
                l.name.clone(),
                l.vertex,
                mesh.positions()[l.vertex as usize].to_array(),
            )
        })
        .collect();
    let thresholds = cfg.qc;
    let mut report = FitReport {
        config: cfg,
        placement: placement.clone(),
        iterations: state.iterations(),
        converged: stop_reason == StopReason::Converged,
        stop_reason,
        stages_ended_by_rejection,
        numeric_factorizations: stats.numeric_factorizations,
        solver: stats,
        final_constraints,
        trace,
        qc,
        landmarks: landmarks_out,
        landmark_snaps,
        flags: QcFlags::default(),
        warnings,
        wall_seconds: t_start.elapsed().as_secs_f64(),
    };
    report.flags = QcFlags::evaluate(&report, &thresholds);
    Ok(FitResult {
        placed,
        fitted: mesh,
        constraints,
        placement,
        report,
    })
}
