//! Quality control of a fitted mesh against its mask.
//!
//! - Dice / similarity index (Eq. 6) between the fitted mesh voxelised on the mask's grid
//!   ([`crate::eval::overlap`], slab by slab) and the mask.
//! - Surface distance from every fitted vertex to the mask boundary, computed directly: the
//!   boundary is the surface of the voxelised solid, i.e. the voxel faces (parallelograms in
//!   world space) between a set and an unset voxel, whose centres lie on the 0.5 level of the
//!   trilinear field the boundary search uses; the distance is the exact point-to-face distance
//!   to the nearest such face, found through a uniform hash grid. Mean, 95th percentile and
//!   maximum are reported.
//! - Self-intersecting triangle pairs ([`crate::mesh::self_intersections`]), faces flipped
//!   relative to the placed template and edge-length statistics ([`crate::mesh::quality`]), and
//!   the relative SD of Eq. (7) against the (unplaced) template.

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

use glam::DVec3;
use rayon::prelude::*;

use crate::error::Result;
use crate::eval::overlap_masks;
use crate::fit::report::{EdgeSummary, FitQc};
use crate::image::Volume;
use crate::mesh::quality::{edge_stats_of, flipped_faces, relative_sd};
use crate::mesh::self_intersections::count_self_intersections;
use crate::mesh::topology::{edge_lengths_of, unique_edges};
use crate::mesh::Mesh;

/// Dice (Eq. 6) of two masks on the same grid: 2|A∩B| / (|A| + |B|); 1 for two empty masks.
/// The counting is [`crate::eval::overlap_masks`]'s (the evaluation's single source of Dice).
pub fn dice(a: &Volume<u8>, b: &Volume<u8>) -> f64 {
    match overlap_masks(a, b) {
        Ok(o) if o.mesh_voxels + o.mask_voxels == 0 => 1.0,
        Ok(o) => o.dice(),
        // Different grids share no voxel.
        Err(_) => 0.0,
    }
}

/// The voxel-face boundary of a mask with a hash grid for nearest-face queries.
pub struct MaskBoundary {
    /// Face centres, world mm.
    centres: Vec<DVec3>,
    /// The two world edge vectors spanning each face (by the face's normal axis).
    spans: [[DVec3; 2]; 3],
    axis: Vec<u8>,
    cell: f64,
    origin: DVec3,
    dims: [usize; 3],
    /// Cell → range of `order`.
    cell_start: Vec<u32>,
    order: Vec<u32>,
}

impl MaskBoundary {
    /// Collect the faces between set and unset voxels (the grid's outside counts as unset).
    pub fn new(mask: &Volume<u8>) -> MaskBoundary {
        let [nx, ny, nz] = mask.dims();
        let d = mask.data();
        let at = |i: isize, j: isize, k: isize| -> bool {
            if i < 0 || j < 0 || k < 0 || i >= nx as isize || j >= ny as isize || k >= nz as isize {
                false
            } else {
                d[i as usize + nx * (j as usize + ny * k as usize)] > 0
            }
        };
        let mut centres = Vec::new();
        let mut axis = Vec::new();
        for k in -1..nz as isize {
            for j in -1..ny as isize {
                for i in -1..nx as isize {
                    let here = at(i, j, k);
                    for (a, (di, dj, dk)) in
                        [(1, 0, 0), (0, 1, 0), (0, 0, 1)].into_iter().enumerate()
                    {
                        if here != at(i + di, j + dj, k + dk) {
                            let q = DVec3::new(
                                i as f64 + 0.5 * di as f64,
                                j as f64 + 0.5 * dj as f64,
                                k as f64 + 0.5 * dk as f64,
                            );
                            centres.push(mask.voxel_to_world(q));
                            axis.push(a as u8);
                        }
                    }
                }
            }
        }
        let m = mask.linear();
        let (ex, ey, ez) = (m.x_axis, m.y_axis, m.z_axis);
        let spans = [[ey, ez], [ex, ez], [ex, ey]];
        let cell = 2.0 * mask.spacing().max_element();
        let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
        for c in &centres {
            lo = lo.min(*c);
            hi = hi.max(*c);
        }
        if centres.is_empty() {
            lo = DVec3::ZERO;
            hi = DVec3::ZERO;
        }
        let ext = ((hi - lo) / cell).floor();
        let dims = [ext.x as usize + 1, ext.y as usize + 1, ext.z as usize + 1];
        let ncell = dims[0] * dims[1] * dims[2];
        let cell_of = |p: DVec3| -> usize {
            let q = ((p - lo) / cell).floor();
            let i = (q.x.max(0.0) as usize).min(dims[0] - 1);
            let j = (q.y.max(0.0) as usize).min(dims[1] - 1);
            let k = (q.z.max(0.0) as usize).min(dims[2] - 1);
            i + dims[0] * (j + dims[1] * k)
        };
        let mut count = vec![0u32; ncell + 1];
        let cells: Vec<usize> = centres.iter().map(|&c| cell_of(c)).collect();
        for &c in &cells {
            count[c + 1] += 1;
        }
        for i in 0..ncell {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut order = vec![0u32; centres.len()];
        for (f, &c) in cells.iter().enumerate() {
            order[fill[c] as usize] = f as u32;
            fill[c] += 1;
        }
        MaskBoundary {
            centres,
            spans,
            axis,
            cell,
            origin: lo,
            dims,
            cell_start: count,
            order,
        }
    }

    /// Number of boundary faces.
    pub fn n_faces(&self) -> usize {
        self.centres.len()
    }

    fn face_distance(&self, f: usize, p: DVec3) -> f64 {
        let c = self.centres[f];
        let [a, b] = self.spans[self.axis[f] as usize];
        // Closest point of the parallelogram c + u a + v b, |u|, |v| ≤ 1/2: solve the 2×2
        // normal equations of the plane projection, then clamp (exact for rectangular faces).
        let r = p - c;
        let (aa, ab, bb) = (a.dot(a), a.dot(b), b.dot(b));
        let (ra, rb) = (r.dot(a), r.dot(b));
        let det = aa * bb - ab * ab;
        let (mut u, mut v) = if det.abs() > 0.0 {
            ((ra * bb - rb * ab) / det, (rb * aa - ra * ab) / det)
        } else {
            (0.0, 0.0)
        };
        u = u.clamp(-0.5, 0.5);
        v = v.clamp(-0.5, 0.5);
        (r - a * u - b * v).length()
    }

    /// Distance from `p` to the nearest boundary face, mm (infinite if there is none).
    pub fn distance(&self, p: DVec3) -> f64 {
        if self.centres.is_empty() {
            return f64::INFINITY;
        }
        let q = (p - self.origin) / self.cell;
        let ci = [q.x.floor() as i64, q.y.floor() as i64, q.z.floor() as i64];
        let mut best = f64::INFINITY;
        let maxr = self.dims.iter().copied().max().unwrap_or(1) as i64
            + 2
            + ci.iter()
                .zip(self.dims)
                .map(|(&c, d)| (c.max(0) - (d as i64 - 1)).max(-c).max(0))
                .max()
                .unwrap_or(0);
        for r in 0..=maxr {
            // The nearest point of any cell in ring r is at least (r − 1)·cell away.
            if best.is_finite() && ((r - 1) as f64) * self.cell > best {
                break;
            }
            for dk in -r..=r {
                for dj in -r..=r {
                    for di in -r..=r {
                        if di.abs().max(dj.abs()).max(dk.abs()) != r {
                            continue;
                        }
                        let (i, j, k) = (ci[0] + di, ci[1] + dj, ci[2] + dk);
                        if i < 0
                            || j < 0
                            || k < 0
                            || i >= self.dims[0] as i64
                            || j >= self.dims[1] as i64
                            || k >= self.dims[2] as i64
                        {
                            continue;
                        }
                        let c =
                            i as usize + self.dims[0] * (j as usize + self.dims[1] * k as usize);
                        let range = self.cell_start[c] as usize..self.cell_start[c + 1] as usize;
                        for &f in &self.order[range] {
                            best = best.min(self.face_distance(f as usize, p));
                        }
                    }
                }
            }
        }
        best
    }
}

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

/// All QC measures of `fitted` (placed from `template` as `placed`; all three with the same
/// faces) against `mask`. `self_intersecting_pairs` is the count when the caller knows it (the
/// fit's incremental checker, exactly the full test's), else the full test runs.
pub fn quality(
    template: &Mesh,
    placed: &Mesh,
    fitted: &Mesh,
    mask: &Volume<u8>,
    self_intersecting_pairs: Option<usize>,
) -> Result<FitQc> {
    // One measure at a time, each freeing its work space before the next (peak memory).
    let dice = crate::eval::overlap(fitted, mask)?.dice();
    let mut dist: Vec<f64> = {
        let boundary = MaskBoundary::new(mask);
        fitted
            .positions()
            .par_iter()
            .map(|&p| boundary.distance(p))
            .collect()
    };
    let n = dist.len().max(1) as f64;
    let mean = dist.iter().sum::<f64>() / n;
    // The edges once for both meshes, without the rest of the connectivity (peak memory).
    let edges = unique_edges(fitted.faces());
    dist.sort_by(f64::total_cmp);
    let pct = |q: f64| -> f64 {
        if dist.is_empty() {
            return 0.0;
        }
        let k = ((q * dist.len() as f64).ceil() as usize).clamp(1, dist.len()) - 1;
        dist[k]
    };
    Ok(FitQc {
        dice,
        mean_surface_distance: mean,
        p95_surface_distance: pct(0.95),
        max_surface_distance: dist.last().copied().unwrap_or(0.0),
        self_intersecting_pairs: self_intersecting_pairs
            .unwrap_or_else(|| count_self_intersections(fitted)),
        flipped_faces: flipped_faces(fitted, placed)?,
        edges_placed: summary(placed, &edges),
        edges_fitted: summary(fitted, &edges),
        relative_sd: relative_sd(fitted, template).to_array(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DMat4, DVec4};

    fn cube_mask() -> Volume<u8> {
        // 10×10×10 grid of 0.5 mm, voxels 3..=6 set in each axis: the solid [1.25, 3.25]³ mm.
        let aff = DMat4::from_cols(
            DVec4::new(0.5, 0.0, 0.0, 0.0),
            DVec4::new(0.0, 0.5, 0.0, 0.0),
            DVec4::new(0.0, 0.0, 0.5, 0.0),
            DVec4::new(0.0, 0.0, 0.0, 1.0),
        );
        let mut d = vec![0u8; 1000];
        for k in 3..7 {
            for j in 3..7 {
                for i in 3..7 {
                    d[i + 10 * (j + 10 * k)] = 1;
                }
            }
        }
        Volume::new([10, 10, 10], d, aff).unwrap()
    }

    #[test]
    fn boundary_distance_to_a_voxel_cube_is_exact() {
        let m = cube_mask();
        let b = MaskBoundary::new(&m);
        assert_eq!(b.n_faces(), 6 * 16);
        // Box [1.25, 3.25]³.
        let cases = [
            (DVec3::new(2.25, 2.25, 2.25), 1.0),
            (DVec3::new(2.0, 2.25, 5.25), 2.0),
            (DVec3::new(4.25, 4.25, 2.0), 2f64.sqrt()),
            (DVec3::new(1.25, 2.0, 2.0), 0.0),
            (DVec3::new(-3.0, 2.0, 2.0), 4.25),
        ];
        for (p, want) in cases {
            let got = b.distance(p);
            assert!((got - want).abs() < 1e-9, "{p:?}: {got} vs {want}");
        }
    }

    #[test]
    fn dice_counts_overlap() {
        let a = cube_mask();
        let mut b = a.clone();
        // Remove one of 64 voxels and add one outside: |A∩B| = 63, |A| = 64, |B| = 64.
        b.data_mut()[3 + 10 * (3 + 10 * 3)] = 0;
        b.data_mut()[0] = 1;
        assert!((dice(&a, &b) - 2.0 * 63.0 / 128.0).abs() < 1e-12);
        assert_eq!(dice(&a, &a), 1.0);
    }
}
