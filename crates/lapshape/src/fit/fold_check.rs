//! The fold check of the fit loop ([`super::FitConfig::fold_check`]), after the solve of step 4:
//! a solution that adds self-intersecting face pairs is repaired by dropping the constraints
//! around the offending faces and solving again, then by holding a growing neighbourhood of
//! them at their previous positions, and at worst rejected (the previous mesh is kept). A stage
//! that ends on a rejected or mostly held step is not convergence ([`FORCED_HOLD_FRACTION`]).

use glam::DVec3;

use super::solver::NormalSystem;
use crate::error::Result;
use crate::mesh::self_intersections::IncrementalChecker;
use crate::mesh::topology::Csr;

/// Sorted face pairs `[f, g]`, f < g.
type FacePairs = Vec<[u32; 2]>;

/// The self-intersecting face pairs of the mesh at `positions` (by the fit's incremental
/// `checker`, identical to [`crate::mesh::self_intersections::pairs_of`]), and those of them
/// that are not in `allowed` (all sorted as `pairs_of` returns them).
fn intersections(
    checker: &mut IncrementalChecker,
    positions: &[DVec3],
    allowed: &[[u32; 2]],
) -> Result<(FacePairs, FacePairs)> {
    let all = checker.pairs(positions)?;
    let new = all
        .iter()
        .copied()
        .filter(|p| allowed.binary_search(p).is_err())
        .collect();
    Ok((all, new))
}

/// What the fold check decided for one iteration's solution.
pub(super) struct FoldOutcome {
    /// The positions to take: the solution, a re-solve, a partly held step, or the previous
    /// positions when the step was rejected.
    pub next: Vec<DVec3>,
    /// Whether the step was rejected (`next` is the previous positions).
    pub rejected: bool,
    /// Vertices whose constraint the check dropped (their `s` is now 0).
    pub dropped: Vec<usize>,
    /// Vertices held at their previous positions.
    pub held: usize,
}

/// The solve of one iteration, which the fold check repeats with fewer constraints (Eq. 3).
pub(super) struct Resolve<'a> {
    /// The normal equations.
    pub sys: &'a mut NormalSystem,
    /// The iteration's rigidity α.
    pub alpha: f64,
    /// The boundary targets cᵢ.
    pub targets: &'a [DVec3],
    /// LᵀL times the reference positions (the differential coordinates' right-hand side).
    pub ltl_vref: &'a [DVec3],
}

/// The fold check of one fit ([`super::FitConfig::fold_check`]): the incremental
/// self-intersection checker (its results are exactly those of the full test), the
/// self-intersecting face pairs the current mesh already has (none for a clean template; only
/// new ones are rejected), the 1-ring adjacency and the re-solve budget.
pub(super) struct FoldCheck<'f> {
    checker: IncrementalChecker<'f>,
    allowed: FacePairs,
    ring1: Csr,
    rounds: usize,
}

impl<'f> FoldCheck<'f> {
    /// The fold check of a mesh with `faces` at `positions` (1-ring adjacency `ring1`), with
    /// `rounds` re-solves per iteration ([`super::FitConfig::fold_repair_rounds`]).
    pub(super) fn new(
        faces: &'f [[u32; 3]],
        positions: &[DVec3],
        ring1: Csr,
        rounds: usize,
    ) -> Result<FoldCheck<'f>> {
        let mut checker = IncrementalChecker::new(faces, positions.len())?;
        let allowed = checker.pairs(positions)?;
        Ok(FoldCheck {
            checker,
            allowed,
            ring1,
            rounds,
        })
    }

    /// Self-intersecting face pairs of the last accepted positions (after the last iteration:
    /// of the fitted mesh, exactly the full test's count).
    pub(super) fn pairs(&self) -> usize {
        self.allowed.len()
    }

    /// The check of the solution `next` of one iteration from `positions`: while `next` has
    /// self-intersecting pairs not in the allowed set, drop the constraints within r − 1 rings of
    /// the offending faces' vertices (round r ≤ `rounds`; their `s` set to 0) and solve again
    /// (a re-solve that removed none of them jumps to the last round's rings: the rings between
    /// rarely help then, measured on the VerSe fits in docs/fit.md); then hold a growing
    /// neighbourhood of the offenders at `positions`, blended into the step over [`BLEND_RINGS`]
    /// rings, for up to [`FREEZE_ROUNDS`] rings; else reject the step. An
    /// accepted step's pairs become the allowed set.
    pub(super) fn check(
        &mut self,
        solve: Resolve<'_>,
        faces: &[[u32; 3]],
        positions: &[DVec3],
        mut next: Vec<DVec3>,
        s: &mut [f64],
    ) -> Result<FoldOutcome> {
        let mut dropped = Vec::new();
        // New pairs left after the previous round's solve.
        let mut last_count = usize::MAX;
        let mut round = 0;
        while round <= self.rounds {
            round += 1;
            let (all, new_pairs) = intersections(&mut self.checker, &next, &self.allowed)?;
            if new_pairs.is_empty() {
                self.allowed = all;
                return Ok(FoldOutcome {
                    next,
                    rejected: false,
                    dropped,
                    held: 0,
                });
            }
            if round > self.rounds {
                return self.hold(faces, positions, &next, new_pairs, dropped);
            }
            // A re-solve that removed none of the new pairs: the rings in between rarely do
            // either, so go straight to the widest drop (its re-solve, then the hold if needed).
            if new_pairs.len() >= last_count && round < self.rounds {
                round = self.rounds;
            }
            last_count = new_pairs.len();
            let seeds = pair_vertices(faces, &new_pairs);
            let dist = ring_distance(&self.ring1, &seeds, round - 1);
            for v in (0..s.len()).filter(|&v| dist[v].is_some()) {
                if s[v] != 0.0 {
                    s[v] = 0.0;
                    dropped.push(v);
                }
            }
            // The re-solve starts from the last solution, off only near the dropped constraints
            // (matrix-free; the direct solvers solve exactly). It uses the point-to-point term,
            // so an iteration that needs a repair takes a point-to-point step.
            solve.sys.clear_planes();
            next = solve.sys.solve_from(
                solve.alpha,
                s,
                solve.targets,
                solve.ltl_vref,
                positions,
                Some(&next),
            )?;
        }
        unreachable!("the last round returns")
    }

    /// The hold stage of [`FoldCheck::check`]: dropping constraints did not remove the new
    /// intersections `new_pairs` of `full`, so hold the offending vertices (and a neighbourhood
    /// growing by one ring per round) at `positions`, blending to the full step over
    /// [`BLEND_RINGS`] rings, until the mesh adds no intersection; at worst the step is rejected
    /// (the previous positions are kept, E_deform = 0 then ends the stage).
    fn hold(
        &mut self,
        faces: &[[u32; 3]],
        positions: &[DVec3],
        full: &[DVec3],
        new_pairs: Vec<[u32; 2]>,
        dropped: Vec<usize>,
    ) -> Result<FoldOutcome> {
        let mut seeds = pair_vertices(faces, &new_pairs);
        for grow in 0..FREEZE_ROUNDS {
            let dist = ring_distance(&self.ring1, &seeds, grow + BLEND_RINGS);
            let partial: Vec<DVec3> = positions
                .iter()
                .zip(full)
                .zip(&dist)
                .map(|((&p, &q), d)| {
                    let lambda = match *d {
                        Some(d) if d <= grow => 0.0,
                        Some(d) => (d - grow) as f64 / (BLEND_RINGS + 1) as f64,
                        None => 1.0,
                    };
                    p + (q - p) * lambda
                })
                .collect();
            let (all, left) = intersections(&mut self.checker, &partial, &self.allowed)?;
            if left.is_empty() {
                self.allowed = all;
                return Ok(FoldOutcome {
                    next: partial,
                    rejected: false,
                    dropped,
                    held: dist.iter().filter(|d| d.is_some_and(|d| d <= grow)).count(),
                });
            }
            seeds.extend(pair_vertices(faces, &left));
            seeds.sort_unstable();
            seeds.dedup();
        }
        Ok(FoldOutcome {
            next: positions.to_vec(),
            rejected: true,
            dropped,
            held: 0,
        })
    }
}

/// Rings over which the fold check blends a held region into the full step.
const BLEND_RINGS: usize = 2;
/// A stage that ends (E_deform < ε) on a step of which the fold check held at least this
/// fraction of the vertices, while the solver's own step had E_deform ≥ ε, was stopped by the
/// fold check, not converged ([`StopReason::StepsRejected`]); so does a rejected step.
pub const FORCED_HOLD_FRACTION: f64 = 0.05;
/// How many times the fold check grows a held region (by one ring) before rejecting the step.
const FREEZE_ROUNDS: usize = 8;

/// The vertices of the faces of `pairs`, sorted and without repeats.
fn pair_vertices(faces: &[[u32; 3]], pairs: &[[u32; 2]]) -> Vec<usize> {
    let mut v: Vec<usize> = pairs
        .iter()
        .flat_map(|&[f, g]| faces[f as usize].into_iter().chain(faces[g as usize]))
        .map(|v| v as usize)
        .collect();
    v.sort_unstable();
    v.dedup();
    v
}

/// For every vertex, its distance in edges from `seeds` if at most `max`, else `None`.
fn ring_distance(topo: &Csr, seeds: &[usize], max: usize) -> Vec<Option<usize>> {
    let mut dist = vec![None; topo.n_rows()];
    let mut frontier = seeds.to_vec();
    for &v in seeds {
        dist[v] = Some(0);
    }
    for d in 1..=max {
        let mut next = Vec::new();
        for &v in &frontier {
            for &u in topo.row(v) {
                if dist[u as usize].is_none() {
                    dist[u as usize] = Some(d);
                    next.push(u as usize);
                }
            }
        }
        frontier = next;
    }
    dist
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::fit::solver::SolveStrategy;
    use crate::laplacian::Laplacian;
    use crate::mesh::topology::Topology;
    use crate::shapes::icosphere;

    #[test]
    fn a_re_solve_that_clears_nothing_jumps_to_the_widest_drop_then_holds() {
        // A sphere whose solution pushes vertex 0 through the far side: every constraint and the
        // differential coordinates ask for the fold, so no drop clears it and only a hold can.
        let mesh = icosphere(3, 10.0, DVec3::ZERO);
        let faces = mesh.faces().to_vec();
        let positions = mesh.positions().to_vec();
        let n = positions.len();
        let mut folded = positions.clone();
        folded[0] = -1.3 * positions[0];
        let topo = Topology::new(n, &faces);
        let ring1 = topo.neighbor_rows().clone();
        let lap = Laplacian::uniform(&mesh, 1);
        let mut sys = NormalSystem::new(&lap, SolveStrategy::LowRank).unwrap();
        let ltl_vref = sys.ltl_apply(&folded);
        let mut s = vec![1.0; n];
        let rounds = 4;
        let mut fold = FoldCheck::new(&faces, &positions, ring1.clone(), rounds).unwrap();
        assert_eq!(fold.pairs(), 0);
        let next = sys.solve(1.0, &s, &folded, &ltl_vref, &positions).unwrap();
        let solves = sys.stats();
        let solve = Resolve {
            sys: &mut sys,
            alpha: 1.0,
            targets: &folded,
            ltl_vref: &ltl_vref,
        };
        let out = fold.check(solve, &faces, &positions, next, &mut s).unwrap();
        // Two re-solves: round 1's (the offenders' own constraints dropped), which cleared none
        // of the new pairs, then round 4's (within 3 rings of them); not four.
        let after = sys.stats();
        let re_solves = (after.direct_solves + after.lowrank_solves + after.pcg_solves)
            - (solves.direct_solves + solves.lowrank_solves + solves.pcg_solves);
        assert_eq!(re_solves, 2);
        // Dropped: the offending faces' vertices and everything within 3 rings of them, by a
        // breadth-first search of its own from the vertices of the faces that cross.
        let crossing = crate::mesh::self_intersections::pairs_of(&faces, &folded);
        assert!(!crossing.is_empty());
        let mut want: Vec<usize> = pair_vertices(&faces, &crossing);
        for _ in 0..rounds - 1 {
            let mut grown = want.clone();
            for &v in &want {
                grown.extend(ring1.row(v).iter().map(|&u| u as usize));
            }
            grown.sort_unstable();
            grown.dedup();
            want = grown;
        }
        let mut dropped = out.dropped.clone();
        dropped.sort_unstable();
        assert!(dropped.len() > 7, "{}", dropped.len());
        for v in &dropped {
            assert_eq!(s[*v], 0.0);
        }
        // The solves keep the fold as asked, so the offenders are the folded mesh's.
        assert_eq!(dropped, want);
        // The hold then keeps the mesh clean, vertex 0 at its place.
        assert!(!out.rejected);
        assert!(out.held > 0);
        assert_eq!(out.next[0], positions[0]);
        assert_eq!(fold.pairs(), 0);
        assert!(crate::mesh::self_intersections::pairs_of(&faces, &out.next).is_empty());
    }
}
