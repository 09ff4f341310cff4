//! Step 3 of the fit loop: the self-intersection guard (Section II.B). A boundary target whose
//! search segment crosses the current mesh is skipped, so that a vertex is never pulled through
//! another part of the surface (shapes with holes stay free of self-intersections).

use glam::DVec3;
use rayon::prelude::*;

use super::GuardMode;
use crate::boundary::Hit;
use crate::intersect::TriangleBvh;

/// The self-intersection guard: for each vertex with a hit, whether the segment from
/// vᵢ + nᵢ t_sampling to vᵢ + nᵢ t_boundary (or to the hit, for [`GuardMode::ToBoundary`]) in the
/// searched direction crosses the current mesh (faces containing vᵢ excluded).
#[allow(clippy::too_many_arguments)]
pub(super) fn guard(
    bvh: &mut TriangleBvh,
    mode: GuardMode,
    faces: &[[u32; 3]],
    positions: &[DVec3],
    normals: &[DVec3],
    hits: &[Option<Hit>],
    t_sampling: f64,
    t_boundary: f64,
) -> Vec<bool> {
    if mode == GuardMode::Off {
        return vec![false; hits.len()];
    }
    bvh.refit(faces, positions);
    (0..hits.len())
        .into_par_iter()
        .map(|i| {
            let Some(h) = hits[i] else {
                return false;
            };
            let dir = normals[i] * h.t.signum();
            let end = match mode {
                GuardMode::ToBoundary => h.t.abs().max(t_sampling),
                _ => t_boundary,
            };
            bvh.segment_hits(
                faces,
                positions,
                positions[i] + dir * t_sampling,
                positions[i] + dir * end,
                i as u32,
            )
        })
        .collect()
}
