//! One iteration of the fit loop (steps 1–5 of [`super`]): vertex normals, boundary search along
//! ±nᵢ within t_boundary(α), the self-intersection guard, the solve of Eq. (3), the fold check,
//! and the divergence check; it returns the iteration's [`IterationRecord`]. [`FitStep`] owns
//! what the iterations share: the normal equations, the guard's and the fold checker's trees,
//! the current positions and the per-vertex constraint state.

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

use std::time::Instant;

use glam::DVec3;

use super::config::{BoundaryFit, LaplacianReference, ResolvedConfig};
use super::fold_check::{FoldCheck, Resolve};
use super::guard::Guard;
use super::inputs::TemplateTopology;
use super::report::{ConstraintState, IterationRecord};
use super::solver::{NormalSystem, SolverStats};
use crate::boundary::{midpoint_corrections, search_all, Hit, MaskField, SearchParams};
use crate::error::{Error, ErrorKind, Result};
use crate::image::Volume;
use crate::laplacian::affine::{affine_linear_part, map_rows};
use crate::laplacian::rotation::rotated_coordinates;
use crate::laplacian::Laplacian;
use crate::mesh::topology::{unique_edges, Csr};
use crate::mesh::vertex_normals_of;
use crate::schedule::e_deform;

/// The normal equations of the fit (Eq. 3) over the template's Laplacian, and the 1-ring
/// adjacency the fold check needs (when it is on).
pub(super) struct System {
    sys: NormalSystem,
    ring1: Option<Csr>,
    /// The Laplacian, kept for [`LaplacianReference::Rotated`] (its rows are the neighbourhoods
    /// whose rotations turn the template's coordinates).
    lap: Option<Laplacian>,
}

impl System {
    /// Assemble the system for `n` vertices of `topology` (`cfg.rings` rings). An "auto" solver
    /// becomes the strategy used (the report's config shows it), chosen by the system's size and
    /// the target's `voxels`. The template's own connectivity is freed before the system is
    /// factorized, and the Laplacian right after (peak memory).
    pub(super) fn new(
        topology: TemplateTopology<'_>,
        cfg: &mut ResolvedConfig,
        n: usize,
        voxels: usize,
    ) -> Result<System> {
        let lap = Laplacian::uniform_with(topology.get(), cfg.rings);
        let sliding = cfg.tangential_weight < 1.0;
        cfg.solver = cfg.solver.resolve_for(n, lap.nnz(), voxels, sliding);
        let ring1 = cfg
            .fold_check
            .then(|| topology.get().neighbor_rows().clone());
        drop(topology);
        let sys = NormalSystem::new(&lap, cfg.solver)?;
        let lap = (cfg.laplacian_reference == LaplacianReference::Rotated).then_some(lap);
        Ok(System { sys, ring1, lap })
    }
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

/// The reference of [`LaplacianReference::Rotated`]: δ⁰ = L·V⁰ of the placed positions V⁰,
/// turned per vertex by the rotation of its neighbourhood from V⁰ to the current mesh.
struct RotatedReference {
    lap: Laplacian,
    reference: Vec<DVec3>,
    delta0: Vec<DVec3>,
}

impl RotatedReference {
    /// Lᵀ δ' with δ'ᵢ = Rᵢ δ⁰ᵢ, the right-hand side's differential term (Eq. 3) at `current`.
    fn ltl_vref(&self, current: &[DVec3]) -> Vec<DVec3> {
        let turned = rotated_coordinates(&self.lap, &self.reference, current, &self.delta0);
        self.lap.apply_transpose(&turned)
    }
}

/// Constraint counts of one iteration's assignment.
struct Assigned {
    /// Constrained vertices m.
    m: usize,
    /// Boundaries dropped by the guard (this iteration or, with the sticky guard, earlier in
    /// the stage).
    by_guard: usize,
    /// Boundaries dropped by the fold check earlier in the stage.
    by_fold_check: usize,
}

/// The iteration step of one fit and the state its iterations share.
pub(super) struct FitStep<'a> {
    cfg: &'a ResolvedConfig,
    field: MaskField<'a>,
    /// The boundary search's tolerance (10⁻³ of the smallest voxel spacing), mm.
    tolerance: f64,
    domain: Domain,
    /// The template's faces serve the whole loop (peak memory: no copies).
    faces: &'a [[u32; 3]],
    /// With [`BoundaryFit::Surface`], the template's edges, whose midpoints correct the targets.
    edges: Option<Vec<[u32; 2]>>,
    guard: Guard,
    sys: NormalSystem,
    /// LᵀL times the placed positions, for [`LaplacianReference::Template`] and
    /// [`LaplacianReference::Affine`].
    template_ltl: Option<Vec<DVec3>>,
    /// For [`LaplacianReference::Affine`]: the placed positions and `template_ltl` mapped by
    /// the linear part of their affine map to the mesh at the start of the current α stage
    /// (fixed for the stage, so mapped once per stage).
    affine: Option<(Vec<DVec3>, Vec<DVec3>)>,
    /// For [`LaplacianReference::Rotated`]: the Laplacian, the placed positions and their
    /// differential coordinates δ⁰.
    rotated: Option<RotatedReference>,
    fold: Option<FoldCheck<'a>>,
    /// The current positions.
    positions: Vec<DVec3>,
    /// The constraint state of every vertex at the last iteration.
    constraints: Vec<ConstraintState>,
    /// The constraint weights sᵢ (0 or 1) and targets of the current iteration.
    s: Vec<f64>,
    targets: Vec<DVec3>,
    /// Vertices dropped for the rest of the current stage: by the guard (with
    /// `FitConfig::sticky_guard`) or by the fold check.
    stage_dropped: Vec<Option<ConstraintState>>,
}

/// What the loop leaves when it ends.
pub(super) struct StepEnd {
    /// The fitted positions.
    pub positions: Vec<DVec3>,
    /// The constraint state of every vertex at the last iteration.
    pub constraints: Vec<ConstraintState>,
    /// With the fold check on, the self-intersecting face pairs of the fitted positions (exactly
    /// the full test's count), which the QC reuses.
    pub known_pairs: Option<usize>,
    /// The solver's totals.
    pub stats: SolverStats,
}

impl<'a> FitStep<'a> {
    /// The step of a fit by `cfg` to `mask`, from the placed `positions` of a mesh with `faces`.
    pub(super) fn new(
        cfg: &'a ResolvedConfig,
        mask: &'a Volume<u8>,
        faces: &'a [[u32; 3]],
        guard: Guard,
        system: System,
        positions: Vec<DVec3>,
    ) -> Result<FitStep<'a>> {
        let System { sys, ring1, lap } = system;
        let n = positions.len();
        let template_ltl = match cfg.laplacian_reference {
            LaplacianReference::Template | LaplacianReference::Affine => {
                Some(sys.ltl_apply(&positions))
            }
            LaplacianReference::Current | LaplacianReference::Rotated => None,
        };
        let affine = match (&template_ltl, cfg.laplacian_reference) {
            (Some(t), LaplacianReference::Affine) => Some((positions.clone(), t.clone())),
            _ => None,
        };
        let rotated = lap.map(|lap| RotatedReference {
            delta0: lap.apply(&positions),
            reference: positions.clone(),
            lap,
        });
        let fold = match ring1 {
            Some(ring1) => Some(FoldCheck::new(
                faces,
                &positions,
                ring1,
                cfg.fold_repair_rounds,
            )?),
            None => None,
        };
        Ok(FitStep {
            cfg,
            field: MaskField::new(mask),
            tolerance: 1e-3 * mask.spacing().min_element(),
            domain: Domain::around(mask),
            faces,
            edges: (cfg.boundary_fit == BoundaryFit::Surface).then(|| unique_edges(faces)),
            guard,
            sys,
            template_ltl,
            affine,
            rotated,
            fold,
            positions,
            constraints: vec![ConstraintState::NoBoundary; n],
            s: vec![0.0; n],
            targets: vec![DVec3::ZERO; n],
            stage_dropped: vec![None; n],
        })
    }

    /// Vertices of the mesh.
    pub(super) fn n_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Iteration `iteration` (from 1) at rigidity `alpha` of stage `kappa`: search, guard,
    /// solve, fold check; the positions move to the accepted solution. Errors: a numerical
    /// failure of the solve (Numerical), a vertex beyond the image's diagonal outside the image
    /// (FitFailed: the fit diverged).
    pub(super) fn run(
        &mut self,
        alpha: f64,
        kappa: u32,
        iteration: usize,
    ) -> Result<IterationRecord> {
        let t_iter = Instant::now();
        let t_boundary = self.cfg.t_boundary(alpha);
        // 1–2. Normals and the boundary search.
        let params = SearchParams {
            t_sampling: self.cfg.t_sampling,
            t_boundary,
            tolerance: self.tolerance,
        };
        let normals = vertex_normals_of(self.faces, &self.positions);
        let hits = search_all(&self.field, &self.positions, &normals, &params);
        let search_seconds = t_iter.elapsed().as_secs_f64();
        // 3. The guard.
        let guard_hits =
            self.guard
                .crossed(self.faces, &self.positions, &normals, &hits, t_boundary);
        let guard_seconds = t_iter.elapsed().as_secs_f64() - search_seconds;
        // 4. The solve.
        let t_solve = Instant::now();
        let before = self.sys.stats();
        let mut assigned = self.assign(&hits, &guard_hits);
        if let Some(edges) = self.edges.take() {
            self.fit_surface(&edges, &normals, &hits, &params);
            self.edges = Some(edges);
        }
        // The sliding data term's weight at this α (1: the paper's point-to-point term); the
        // planes take the search's normals.
        self.sys
            .set_planes(self.cfg.tangential_weight_at(alpha), normals);
        // The search's results are in `s` and `targets` now (peak memory during the solve).
        drop((hits, guard_hits));
        let ltl_current;
        let ltl_vref: &[DVec3] = match (&self.affine, &self.template_ltl, &self.rotated) {
            // Lᵀ(δ⁰Aᵀ) = (LᵀL V⁰)Aᵀ: the fixed reference's rows mapped by the stage's A.
            (Some((_, mapped)), _, _) => mapped,
            (None, Some(t), _) => t,
            (None, None, Some(r)) => {
                ltl_current = r.ltl_vref(&self.positions);
                &ltl_current
            }
            (None, None, None) => {
                ltl_current = self.sys.ltl_apply(&self.positions);
                &ltl_current
            }
        };
        let mut next = self
            .sys
            .solve(alpha, &self.s, &self.targets, ltl_vref, &self.positions)?;
        // E_deform of the step the solver asked for, before the fold check held or rejected it.
        let e_solved = e_deform(&self.positions, &next);
        let solve_seconds = t_solve.elapsed().as_secs_f64();
        // 5. The fold check.
        let t_fold = Instant::now();
        let mut rejected = false;
        let mut held = 0usize;
        if let Some(fold) = self.fold.as_mut() {
            let solve = Resolve {
                sys: &mut self.sys,
                alpha,
                targets: &self.targets,
                ltl_vref,
            };
            let outcome = fold.check(solve, self.faces, &self.positions, next, &mut self.s)?;
            for &v in &outcome.dropped {
                self.constraints[v] = ConstraintState::DroppedByFoldCheck;
                self.stage_dropped[v] = Some(ConstraintState::DroppedByFoldCheck);
            }
            assigned.m -= outcome.dropped.len();
            assigned.by_fold_check += outcome.dropped.len();
            held = outcome.held;
            rejected = outcome.rejected;
            next = outcome.next;
        }
        let fold_seconds = t_fold.elapsed().as_secs_f64();
        let after = self.sys.stats();
        self.require_inside(&next, iteration)?;
        let e = e_deform(&self.positions, &next);
        self.positions = next;
        Ok(IterationRecord {
            iteration,
            alpha,
            kappa,
            e_deform: e,
            m: assigned.m,
            dropped_by_guard: assigned.by_guard,
            t_boundary,
            factorized: after.numeric_factorizations > before.numeric_factorizations,
            pcg_iterations: after.pcg_iterations - before.pcg_iterations,
            seconds: t_iter.elapsed().as_secs_f64(),
            search_seconds,
            guard_seconds,
            solve_seconds,
            dropped_by_fold_check: assigned.by_fold_check,
            step_rejected: rejected,
            held_by_fold_check: held,
            fold_seconds,
            e_deform_solved: e_solved,
        })
    }

    /// Set every vertex's constraint from its boundary hit, the guard's verdict and the stage's
    /// drops: sᵢ = 1 and target vᵢ + β cᵢ for a kept hit, sᵢ = 0 otherwise.
    fn assign(&mut self, hits: &[Option<Hit>], guard_hits: &[bool]) -> Assigned {
        let mut out = Assigned {
            m: 0,
            by_guard: 0,
            by_fold_check: 0,
        };
        for i in 0..self.positions.len() {
            if hits[i].is_some() && guard_hits[i] && self.cfg.sticky_guard {
                self.stage_dropped[i].get_or_insert(ConstraintState::DroppedByGuard);
            }
            match (hits[i], self.stage_dropped[i]) {
                (Some(_), Some(state)) => {
                    self.s[i] = 0.0;
                    self.constraints[i] = state;
                    if state == ConstraintState::DroppedByFoldCheck {
                        out.by_fold_check += 1;
                    } else {
                        out.by_guard += 1;
                    }
                }
                (Some(h), None) if !guard_hits[i] => {
                    self.s[i] = 1.0;
                    self.targets[i] = self.positions[i] + h.c * self.cfg.beta;
                    self.constraints[i] = ConstraintState::Constrained;
                    out.m += 1;
                }
                (Some(_), None) => {
                    self.s[i] = 0.0;
                    self.constraints[i] = ConstraintState::DroppedByGuard;
                    out.by_guard += 1;
                }
                (None, _) => {
                    self.s[i] = 0.0;
                    self.constraints[i] = ConstraintState::NoBoundary;
                }
            }
        }
        out
    }

    /// [`BoundaryFit::Surface`]: move every constrained vertex's target along its normal by the
    /// mean boundary residual at the midpoints of its edges between constrained vertices
    /// ([`midpoint_corrections`]), scaled by β like the rest of the pull.
    fn fit_surface(
        &mut self,
        edges: &[[u32; 2]],
        normals: &[DVec3],
        hits: &[Option<Hit>],
        params: &SearchParams,
    ) {
        let constrained: Vec<bool> = self.s.iter().map(|&s| s > 0.0).collect();
        let corrections = midpoint_corrections(
            &self.field,
            edges,
            &self.positions,
            normals,
            hits,
            &constrained,
            params,
        );
        for i in 0..self.positions.len() {
            if constrained[i] {
                self.targets[i] += normals[i] * (self.cfg.beta * corrections[i]);
            }
        }
    }

    /// The divergence check: every vertex of `next` within the image's bounding box grown by its
    /// diagonal.
    fn require_inside(&self, next: &[DVec3], iteration: usize) -> Result<()> {
        match next.iter().position(|p| !self.domain.contains(*p)) {
            Some(i) => Err(Error::new(
                ErrorKind::FitFailed,
                format!(
                    "the fit diverged at iteration {iteration}: vertex {i} moved to {:?} mm, more \
                     than the image's diagonal outside the image (are alpha and beta sensible?)",
                    next[i].to_array()
                ),
            )),
            None => Ok(()),
        }
    }

    /// A new stage begins: the factorization is redone for the new α, the stage's drops are
    /// forgotten and the affine reference takes the map of the mesh the last stage left.
    pub(super) fn next_stage(&mut self) {
        // [`LaplacianReference::Affine`]: the new stage's map, from the mesh the last one left.
        if let (Some((placed, mapped)), Some(t)) = (self.affine.as_mut(), &self.template_ltl) {
            *mapped = map_rows(affine_linear_part(placed, &self.positions), t);
        }
        self.sys.invalidate();
        self.stage_dropped.iter_mut().for_each(|d| *d = None);
    }

    /// End the loop: the fitted positions, the constraints, the fold checker's last pair count
    /// and the solver's totals. The solver, the trees and the loop's buffers are freed here,
    /// before the QC allocates its own (peak memory: the two phases never overlap).
    pub(super) fn finish(self) -> StepEnd {
        StepEnd {
            stats: self.sys.stats(),
            // With the fold check on, the checker's last pairs are those of the final positions
            // (exactly the full test's): the QC reuses their count.
            known_pairs: self.fold.as_ref().map(FoldCheck::pairs),
            positions: self.positions,
            constraints: self.constraints,
        }
    }
}
