//! Quality control of a fitted mesh against its mask.
//!
//! - Dice / similarity index (Eq. 6) between the fitted mesh voxelised on the mask's grid
//!   ([`crate::eval::overlap`], slab by slab) and the mask.
//! - The symmetric surface distance between the fitted mesh and the mask boundary, with each
//!   direction named ([`crate::eval::surface_distance()`]: the same code and numbers as
//!   `lapshape eval`).
//! - Self-intersecting triangle pairs ([`crate::mesh::self_intersections`]), faces flipped
//!   against the template as given ([`crate::mesh::quality::flipped_faces`], the definition
//!   `lapshape eval --template` uses), faces whose area changed strongly against the placed
//!   template ([`distorted_faces`]), edges across which the fitted surface folds by more than
//!   90° ([`crate::mesh::quality::folded_edges`]), edge-length statistics and the relative SD of Eq. (7)
//!   against the template.

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

use crate::error::Result;
use crate::fit::report::{EdgeSummary, FitQc};
use crate::image::Volume;
use crate::mesh::quality::{edge_stats_of, flipped_faces, folded_edges, relative_sd};
use crate::mesh::self_intersections::count_self_intersections;
use crate::mesh::topology::{edge_lengths_of, unique_edges};
use crate::mesh::Mesh;

/// Edge-length statistics of `mesh` over its unique `edges`.
fn summary(mesh: &Mesh, edges: &[[u32; 2]]) -> EdgeSummary {
    let e = edge_stats_of(&edge_lengths_of(edges, mesh.positions()));
    EdgeSummary {
        mean: e.mean,
        sd: e.sd,
        min: e.min,
        max: e.max,
    }
}

/// Faces of `mesh` whose normalised area ratio to the same face of `reference`,
/// r_f = (A_f / Ā_f) / (Σ A / Σ Ā), lies outside [1/k, k] (`k` > 1); a face of zero area in
/// either mesh (but not both) counts as distorted. A uniform scale of the whole mesh changes
/// no r_f. Both meshes must have the same faces.
pub fn distorted_faces(mesh: &Mesh, reference: &Mesh, k: f64) -> usize {
    let a = mesh.face_areas();
    let b = reference.face_areas();
    let (sa, sb) = (a.iter().sum::<f64>(), b.iter().sum::<f64>());
    if !(sa > 0.0 && sb > 0.0) {
        return 0;
    }
    let global = sa / sb;
    a.iter()
        .zip(&b)
        .filter(|&(&x, &y)| {
            if x == 0.0 && y == 0.0 {
                return false;
            }
            // r = (x / y) / global outside [1/k, k], compared without dividing by a zero area.
            let (num, den) = (x, y * global);
            num * k < den || num > den * k
        })
        .count()
}

/// All QC measures of `fitted` (placed from `template` as `placed`; all three with the same
/// faces) against `mask`; `distortion_ratio` is k of [`distorted_faces`].
/// `self_intersecting_pairs` is the count when the caller knows it (the fit's incremental
/// checker, exactly the full test's), else the full test runs.
pub fn quality(
    template: &Mesh,
    placed: &Mesh,
    fitted: &Mesh,
    mask: &Volume<u8>,
    self_intersecting_pairs: Option<usize>,
    distortion_ratio: f64,
) -> Result<FitQc> {
    // One measure at a time, each freeing its work space before the next (peak memory).
    let dice = crate::eval::overlap(fitted, mask)?.dice();
    let sd = crate::eval::surface_distance(fitted, mask)?;
    // The edges once for both meshes, without the rest of the connectivity (peak memory).
    let edges = unique_edges(fitted.faces());
    Ok(FitQc {
        dice,
        surface_distance: sd,
        self_intersecting_pairs: self_intersecting_pairs
            .unwrap_or_else(|| count_self_intersections(fitted)),
        flipped_faces: flipped_faces(fitted, template)?,
        folded_edges: folded_edges(fitted),
        n_faces: fitted.n_faces(),
        distorted_faces: distorted_faces(fitted, placed, distortion_ratio),
        edges_placed: summary(placed, &edges),
        edges_fitted: summary(fitted, &edges),
        relative_sd: relative_sd(fitted, template).to_array(),
        affine_after_placement: Some(super::report::AffineSummary::between(
            placed.positions(),
            fitted.positions(),
        )),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distortion_ignores_a_uniform_scale_and_counts_stretched_faces() {
        let a = crate::shapes::icosphere(2, 1.0, glam::DVec3::ZERO);
        let mut b = a.clone();
        for p in b.positions_mut() {
            *p *= 3.0;
        }
        assert_eq!(distorted_faces(&b, &a, 4.0), 0);
        // Collapse one vertex onto a neighbour: its faces lose area (two reach zero).
        let f = a.faces()[0];
        let q = b.positions()[f[1] as usize];
        b.positions_mut()[f[0] as usize] = q;
        let n = distorted_faces(&b, &a, 4.0);
        assert!((2..=6).contains(&n), "{n}");
    }
}
