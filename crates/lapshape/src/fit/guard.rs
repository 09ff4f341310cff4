//! Step 3 of the fit loop: the self-intersection guard (Section II.B). A boundary target whose
//! search segment crosses the current mesh is skipped, so that a vertex is never pulled through
//! another part of the surface (shapes with holes stay free of self-intersections).

use glam::DVec3;
use rayon::prelude::*;

use super::config::GuardMode;
use crate::boundary::Hit;
use crate::intersect::TriangleBvh;

/// The self-intersection guard of one fit: the mode, the near end of every search segment
/// (t_sampling) and the bounding-volume tree of the current mesh, refitted on every use.
pub(super) struct Guard {
    bvh: TriangleBvh,
    mode: GuardMode,
    t_sampling: f64,
}

impl Guard {
    /// The guard of a mesh with `faces` at `positions`.
    pub(super) fn new(
        faces: &[[u32; 3]],
        positions: &[DVec3],
        mode: GuardMode,
        t_sampling: f64,
    ) -> Guard {
        Guard {
            bvh: TriangleBvh::new(faces, positions),
            mode,
            t_sampling,
        }
    }

    /// For each vertex with a hit, whether the segment from vᵢ + nᵢ t_sampling to
    /// vᵢ + nᵢ `t_boundary` (or to the hit, for [`GuardMode::ToBoundary`]) in the searched
    /// direction crosses the mesh at `positions` (faces containing vᵢ excluded).
    pub(super) fn crossed(
        &mut self,
        faces: &[[u32; 3]],
        positions: &[DVec3],
        normals: &[DVec3],
        hits: &[Option<Hit>],
        t_boundary: f64,
    ) -> Vec<bool> {
        let (mode, t_sampling) = (self.mode, self.t_sampling);
        if mode == GuardMode::Off {
            return vec![false; hits.len()];
        }
        self.bvh.refit(faces, positions);
        let bvh = &self.bvh;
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
}
