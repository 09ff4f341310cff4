//! The fold check of the fit loop ([`super::FitConfig::fold_check`]), after the solve of step 4:
//! a solution that adds self-intersecting face pairs is repaired by dropping the constraints
//! around the offending faces and solving again, then by holding a growing neighbourhood of
//! them at their previous positions, and at worst rejected (the previous mesh is kept). A stage
//! that ends on a rejected or mostly held step is not convergence ([`FORCED_HOLD_FRACTION`]).

use glam::DVec3;

use super::NormalSystem;
use crate::error::Result;
use crate::mesh::self_intersections::SelfIntersectionCache;
use crate::mesh::topology::Csr;

/// Sorted face pairs `[f, g]`, f < g.
type FacePairs = Vec<[u32; 2]>;

/// The self-intersecting face pairs of the mesh at `positions` (by the fit's incremental
/// `checker`, identical to [`crate::mesh::self_intersections::pairs_of`]), and those of them
/// that are not in `allowed` (all sorted as `pairs_of` returns them).
fn intersections(
    checker: &mut SelfIntersectionCache,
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
    /// The self-intersecting pairs of `next` (the allowed set of the next iteration); `None`
    /// when the step was rejected.
    pub pairs: Option<Vec<[u32; 2]>>,
    /// Vertices whose constraint the check dropped (their `s` is now 0).
    pub dropped: Vec<usize>,
    /// Vertices held at their previous positions.
    pub held: usize,
}

/// The fold check ([`FitConfig::fold_check`]) of the solution `next` of one iteration from
/// `positions`: while `next` has self-intersecting pairs not in `allowed`, drop the constraints
/// within r − 1 rings of the offending faces' vertices (round r ≤ `rounds`) and solve again;
/// then hold a growing neighbourhood of the offenders at `positions`, blended into the step over
/// [`BLEND_RINGS`] rings, for up to [`FREEZE_ROUNDS`] rings; else reject the step.
#[allow(clippy::too_many_arguments)]
pub(super) fn fold_check(
    sys: &mut NormalSystem,
    alpha: f64,
    targets: &[DVec3],
    ltl_vref: &[DVec3],
    topo: &Csr,
    faces: &[[u32; 3]],
    positions: &[DVec3],
    mut next: Vec<DVec3>,
    checker: &mut SelfIntersectionCache,
    allowed: &[[u32; 2]],
    rounds: usize,
    s: &mut [f64],
) -> Result<FoldOutcome> {
    let mut dropped = Vec::new();
    for round in 1..=rounds + 1 {
        let (all, new_pairs) = intersections(checker, &next, allowed)?;
        if new_pairs.is_empty() {
            return Ok(FoldOutcome {
                next,
                pairs: Some(all),
                dropped,
                held: 0,
            });
        }
        if round > rounds {
            return hold(
                topo, faces, positions, &next, checker, allowed, new_pairs, dropped,
            );
        }
        let seeds = pair_vertices(faces, &new_pairs);
        let dist = ring_distance(topo, &seeds, round - 1);
        for v in (0..s.len()).filter(|&v| dist[v].is_some()) {
            if s[v] != 0.0 {
                s[v] = 0.0;
                dropped.push(v);
            }
        }
        // The re-solve starts from the last solution, off only near the dropped constraints.
        next = sys.solve_from(alpha, s, targets, ltl_vref, positions, Some(&next))?;
    }
    unreachable!("the last round returns")
}

/// The hold stage of [`fold_check`]: dropping constraints did not remove the new intersections
/// `new_pairs` of `full`, so hold the offending vertices (and a neighbourhood growing by one ring
/// per round) at `positions`, blending to the full step over [`BLEND_RINGS`] rings, until the
/// mesh adds no intersection; at worst the step is rejected (the previous positions are kept,
/// E_deform = 0 then ends the stage).
#[allow(clippy::too_many_arguments)]
fn hold(
    topo: &Csr,
    faces: &[[u32; 3]],
    positions: &[DVec3],
    full: &[DVec3],
    checker: &mut SelfIntersectionCache,
    allowed: &[[u32; 2]],
    new_pairs: Vec<[u32; 2]>,
    dropped: Vec<usize>,
) -> Result<FoldOutcome> {
    let mut seeds = pair_vertices(faces, &new_pairs);
    for grow in 0..FREEZE_ROUNDS {
        let dist = ring_distance(topo, &seeds, grow + BLEND_RINGS);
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
        let (all, left) = intersections(checker, &partial, allowed)?;
        if left.is_empty() {
            return Ok(FoldOutcome {
                next: partial,
                pairs: Some(all),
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
        pairs: None,
        dropped,
        held: 0,
    })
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
