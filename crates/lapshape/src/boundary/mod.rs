//! Boundary search along vertex normals: the external reference cᵢ of Eq. (2).
//!
//! The mask is read as a continuous field f(x) by trilinear interpolation of its 0/1 voxel values
//! (world → voxel by the inverse affine; outside the grid f = 0). The object's boundary is the
//! level set f = 0.5. For each vertex vᵢ with unit normal nᵢ the search samples
//! f(vᵢ + t nᵢ) for t = ±t_sampling, ±2 t_sampling, … up to ±t_boundary (and t = 0), finds the
//! sign changes of f − 0.5 between consecutive samples and refines each by bisection on the
//! interpolant to a small fraction of a voxel. Among the crossings it takes the one closest to
//! the vertex whose direction agrees with the normal — f decreasing along +n, i.e. leaving the
//! object outward, which is how the template's surface is oriented — and returns
//! cᵢ = (vᵢ + t nᵢ) − vᵢ. Crossings of the other direction (the far side of a thin wall, the
//! opposite side of a hole) are never used. A vertex with no agreeing crossing in range is
//! unconstrained.

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

mod midpoints;

pub use midpoints::midpoint_corrections;

use glam::{DMat4, DVec3};
use rayon::prelude::*;

use crate::image::Volume;

/// Trilinear sampler of a binary mask in world coordinates.
#[derive(Debug, Clone)]
pub struct MaskField<'a> {
    dims: [usize; 3],
    data: &'a [u8],
    world_to_voxel: DMat4,
}

impl<'a> MaskField<'a> {
    /// A sampler of `mask` (voxel > 0 is inside).
    pub fn new(mask: &'a Volume<u8>) -> MaskField<'a> {
        MaskField {
            dims: mask.dims(),
            data: mask.data(),
            world_to_voxel: mask.world_to_voxel_affine(),
        }
    }

    #[inline]
    fn voxel(&self, i: isize, j: isize, k: isize) -> f64 {
        let [nx, ny, nz] = self.dims;
        if i < 0 || j < 0 || k < 0 || i as usize >= nx || j as usize >= ny || k as usize >= nz {
            return 0.0;
        }
        let idx = i as usize + nx * (j as usize + ny * k as usize);
        if self.data[idx] > 0 {
            1.0
        } else {
            0.0
        }
    }

    /// The interpolated mask value in [0, 1] at world point `p` (0 outside the grid).
    #[inline]
    pub fn value(&self, p: DVec3) -> f64 {
        self.value_voxel(self.world_to_voxel.transform_point3(p))
    }

    /// World point → continuous voxel coordinates.
    #[inline]
    pub fn to_voxel(&self, p: DVec3) -> DVec3 {
        self.world_to_voxel.transform_point3(p)
    }

    /// World direction → voxel-space direction.
    #[inline]
    pub fn to_voxel_vector(&self, v: DVec3) -> DVec3 {
        self.world_to_voxel.transform_vector3(v)
    }

    /// The interpolated mask value at continuous voxel coordinates `q`.
    #[inline]
    pub fn value_voxel(&self, q: DVec3) -> f64 {
        if !q.is_finite() {
            return 0.0;
        }
        let f = q.floor();
        let (i, j, k) = (f.x as isize, f.y as isize, f.z as isize);
        let d = q - f;
        let [nx, ny, nz] = self.dims;
        if i >= 0
            && j >= 0
            && k >= 0
            && (i as usize) + 1 < nx
            && (j as usize) + 1 < ny
            && (k as usize) + 1 < nz
        {
            // All eight corners inside the grid: index directly. Same products in the same
            // order as below (a zero weight or an unset corner adds +0), so bitwise the same.
            let base = i as usize + nx * (j as usize + ny * k as usize);
            let (sy, sz) = (nx, nx * ny);
            let at = |o: usize| -> f64 { (self.data[base + o] > 0) as u8 as f64 };
            let (wx, wy, wz) = ([1.0 - d.x, d.x], [1.0 - d.y, d.y], [1.0 - d.z, d.z]);
            let mut acc = 0.0;
            for dk in 0..2 {
                for dj in 0..2 {
                    for di in 0..2 {
                        acc += wx[di] * wy[dj] * wz[dk] * at(di + sy * dj + sz * dk);
                    }
                }
            }
            return acc;
        }
        let mut acc = 0.0;
        for (dk, wk) in [(0, 1.0 - d.z), (1, d.z)] {
            if wk == 0.0 {
                continue;
            }
            for (dj, wj) in [(0, 1.0 - d.y), (1, d.y)] {
                if wj == 0.0 {
                    continue;
                }
                for (di, wi) in [(0, 1.0 - d.x), (1, d.x)] {
                    if wi == 0.0 {
                        continue;
                    }
                    acc += wi * wj * wk * self.voxel(i + di, j + dj, k + dk);
                }
            }
        }
        acc
    }

    /// Whether the interpolated value at `p` is above the 0.5 level (inside the object).
    #[inline]
    pub fn inside(&self, p: DVec3) -> bool {
        self.value(p) > 0.5
    }
}

/// Parameters of one boundary search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchParams {
    /// Step between samples along the normal, mm (> 0).
    pub t_sampling: f64,
    /// Largest distance searched along ±n, mm.
    pub t_boundary: f64,
    /// Refinement stops when the bracketing interval is shorter than this, mm.
    pub tolerance: f64,
}

/// The boundary found for one vertex.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Signed distance along the normal to the crossing (positive: along +n), mm.
    pub t: f64,
    /// The vector cᵢ from the vertex to the crossing.
    pub c: DVec3,
}

/// Search one vertex: the closest 0.5 crossing along ±`normal` within `t_boundary` whose
/// direction agrees with the normal (f decreasing along +n). `None` if none is in range or the
/// normal is zero.
pub fn search_vertex(
    field: &MaskField<'_>,
    p: DVec3,
    normal: DVec3,
    params: &SearchParams,
) -> Option<Hit> {
    if normal == DVec3::ZERO
        || params.t_sampling.is_nan()
        || params.t_sampling <= 0.0
        || params.t_boundary.is_nan()
        || params.t_boundary <= 0.0
    {
        return None;
    }
    let steps = (params.t_boundary / params.t_sampling).ceil().max(1.0) as usize;
    // Sample in voxel space: the affine maps the line p + t n to q + t m.
    let q = field.to_voxel(p);
    let m = field.to_voxel_vector(normal);
    let f0 = field.value_voxel(q) - 0.5;
    // Walk outwards in both directions at once, so the search stops at the first step that
    // brackets an agreeing crossing (the closest one) instead of exhausting one direction first.
    // Along +n an agreeing crossing has f − 0.5 going from > 0 to ≤ 0 as t grows; along −n
    // (t decreasing) from ≤ 0 at the larger t to > 0 at the smaller, i.e. again f decreasing in t.
    let mut prev = [(0.0f64, f0), (0.0f64, f0)];
    let mut best: Option<f64> = None;
    for step in 1..=steps {
        let d = (step as f64 * params.t_sampling).min(params.t_boundary);
        for (k, dir) in [1.0f64, -1.0].into_iter().enumerate() {
            let t = dir * d;
            let f = field.value_voxel(q + m * t) - 0.5;
            let (t_prev, f_prev) = prev[k];
            let (ta, fa, tb, fb) = if dir > 0.0 {
                (t_prev, f_prev, t, f)
            } else {
                (t, f, t_prev, f_prev)
            };
            if fa > 0.0 && fb <= 0.0 {
                let tc = refine(field, q, m, ta, tb, params.tolerance);
                if best.is_none_or(|b| tc.abs() < b.abs()) {
                    best = Some(tc);
                }
            }
            prev[k] = (t, f);
        }
        if best.is_some() {
            break;
        }
    }
    best.map(|t| Hit { t, c: normal * t })
}

/// Bisection on f − 0.5 along the voxel-space line q + t m between `ta` (f > 0.5) and `tb`
/// (f ≤ 0.5).
fn refine(field: &MaskField<'_>, q: DVec3, m: DVec3, mut ta: f64, mut tb: f64, tol: f64) -> f64 {
    for _ in 0..60 {
        if (tb - ta).abs() <= tol {
            break;
        }
        let tm = 0.5 * (ta + tb);
        if field.value_voxel(q + m * tm) > 0.5 {
            ta = tm;
        } else {
            tb = tm;
        }
    }
    0.5 * (ta + tb)
}

/// Search every vertex in parallel; results in vertex order (deterministic for any thread count).
pub fn search_all(
    field: &MaskField<'_>,
    positions: &[DVec3],
    normals: &[DVec3],
    params: &SearchParams,
) -> Vec<Option<Hit>> {
    positions
        .par_iter()
        .zip(normals.par_iter())
        .map(|(&p, &n)| search_vertex(field, p, n, params))
        .collect()
}

/// A cube of k³ voxels of spacing `h` centred at `centre`, a voxel in the foreground when its
/// centre is `inside` (the analytic masks of the boundary tests).
#[cfg(test)]
pub(crate) fn sampled_cube(
    k: usize,
    h: f64,
    centre: DVec3,
    inside: impl Fn(DVec3) -> bool,
) -> Volume<u8> {
    use glam::DVec4;
    let origin = centre - DVec3::splat(0.5 * (k as f64 - 1.0) * h);
    let aff = DMat4::from_cols(
        DVec4::new(h, 0.0, 0.0, 0.0),
        DVec4::new(0.0, h, 0.0, 0.0),
        DVec4::new(0.0, 0.0, h, 0.0),
        origin.extend(1.0),
    );
    let mut data = vec![0u8; k * k * k];
    for z in 0..k {
        for y in 0..k {
            for x in 0..k {
                let p = aff.transform_point3(DVec3::new(x as f64, y as f64, z as f64));
                data[x + k * (y + k * z)] = inside(p) as u8;
            }
        }
    }
    Volume::new([k, k, k], data, aff).unwrap()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ball of radius `r` about `c` sampled on a grid of spacing `h` (voxel centre inside).
    fn ball(r: f64, c: DVec3, h: f64) -> Volume<u8> {
        let n = ((2.0 * r + 4.0) / h).ceil() as usize;
        sampled_cube(n, h, c, |p| (p - c).length() <= r)
    }

    #[test]
    fn finds_sphere_boundary_from_inside_and_outside() {
        let c = DVec3::new(10.0, -4.0, 2.0);
        let h = 0.25;
        let vol = ball(5.0, c, h);
        let field = MaskField::new(&vol);
        let params = SearchParams {
            t_sampling: 0.1,
            t_boundary: 3.0,
            tolerance: 1e-4,
        };
        for (k, dir) in [DVec3::X, DVec3::new(1.0, 2.0, -0.5).normalize(), -DVec3::Z]
            .into_iter()
            .enumerate()
        {
            for r0 in [3.5, 4.4, 5.6, 7.0] {
                let p = c + dir * r0;
                let hit =
                    search_vertex(&field, p, dir, &params).unwrap_or_else(|| panic!("{k} {r0}"));
                let q = p + hit.c;
                // The 0.5 level of a voxelised ball lies within half a voxel of the radius.
                assert!(
                    ((q - c).length() - 5.0).abs() < 0.6 * h,
                    "{k} {r0}: {}",
                    (q - c).length()
                );
                assert!((hit.t - (5.0 - r0)).abs() < 0.6 * h);
                assert!((field.value(q) - 0.5).abs() < 0.05);
            }
        }
        // Out of range: nothing.
        assert!(search_vertex(&field, c + DVec3::X * 9.0, DVec3::X, &params).is_none());
    }

    #[test]
    fn wrong_direction_crossings_are_ignored() {
        // A vertex outside the ball whose normal points toward it (inward-facing): the first
        // crossing along +n enters the object (f increasing): not agreeing. The agreeing one, on
        // the far side, is out of range here.
        let c = DVec3::ZERO;
        let vol = ball(3.0, c, 0.25);
        let field = MaskField::new(&vol);
        let params = SearchParams {
            t_sampling: 0.1,
            t_boundary: 2.0,
            tolerance: 1e-4,
        };
        let p = DVec3::new(-4.0, 0.0, 0.0);
        assert!(search_vertex(&field, p, DVec3::X, &params).is_none());
        // Flipped normal agrees: found at distance 1 behind.
        let hit = search_vertex(&field, p, -DVec3::X, &params).unwrap();
        assert!((hit.t + 1.0).abs() < 0.2);
    }

    #[test]
    fn field_is_zero_outside_and_interpolates_inside() {
        let vol = ball(2.0, DVec3::ZERO, 0.5);
        let field = MaskField::new(&vol);
        assert_eq!(field.value(DVec3::splat(100.0)), 0.0);
        assert_eq!(field.value(DVec3::ZERO), 1.0);
        assert!(field.inside(DVec3::new(1.0, 0.0, 0.0)));
        assert!(!field.inside(DVec3::new(2.5, 0.0, 0.0)));
    }
}
