//! Mesh → label voxelisation: which voxel centres lie inside a closed triangle mesh.
//!
//! # Method
//! The mesh is mapped into voxel index space (the inverse of the volume's affine), so any affine —
//! oblique, anisotropic, with negative determinant — reduces to the unit grid. For every row
//! (j, k) a ray is cast along +i through the voxel centres (i, j, k), i = 0..nx. A triangle is
//! crossed by the ray when the row point (j, k) lies inside the triangle's projection onto the
//! (j, k) plane; the crossing contributes ±1 by the sign of the projected triangle (its winding)
//! at the i-coordinate where the ray meets the triangle's plane. A voxel centre is inside when the
//! sum of the signed crossings before it (its winding number) is non-zero, so overlapping closed
//! components and either face orientation work.
//!
//! # Robustness
//! The projected vertex coordinates are snapped once per vertex to a fixed-point grid
//! (2⁻ˢ voxels, s chosen so every coordinate fits in 50 bits; s ≥ 20 for meshes of normal size),
//! and every point-in-triangle test is then evaluated exactly in 128-bit integers. Because the
//! snapping is per vertex, the snapped mesh is still closed and its winding numbers are a
//! topological invariant. Rays through an edge or a vertex are resolved by *simulation of
//! simplicity*: the row point is perturbed to (j + ε, k + ε²), ε → 0⁺, which decides every zero
//! orientation by the sign of a partial derivative. Every ray therefore crosses a closed surface a
//! consistent number of times — an edge shared by two faces is counted exactly once. A crossing
//! counts for the voxel centres strictly after it (crossing i < centre i). Together the rules
//! classify every voxel centre exactly as the perturbed point (i − δ, j + δ², k + δ⁴), δ → 0⁺,
//! would be classified: a centre exactly on the surface is decided consistently, never twice.
//!
//! Rows are processed in parallel with rayon; the result does not depend on the thread count.

use glam::{DMat4, DVec3};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::image::{check_affine, Volume};
use crate::mesh::Mesh;

/// A regular voxel grid: size and voxel-centre → world (RAS mm) affine.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// Number of voxels along i, j, k.
    pub dims: [usize; 3],
    /// Voxel centre (i, j, k) → world RAS mm.
    pub affine: DMat4,
}

impl Grid {
    /// An all-zero volume on this grid.
    pub fn zeros<T: Clone + Default>(&self) -> Result<Volume<T>> {
        let n = self
            .dims
            .iter()
            .try_fold(1usize, |a, &d| a.checked_mul(d))
            .ok_or_else(|| Error::invalid_input(format!("grid {:?} overflows", self.dims)))?;
        Volume::new(self.dims, vec![T::default(); n], self.affine)
    }
}

/// An axis-aligned RAS grid of isotropic `spacing` (mm) covering the mesh's bounding box plus
/// `margin_mm` on every side. Voxel (0, 0, 0) is centred on the lower bounding-box corner minus
/// the margin; the grid extends at least to the upper corner plus the margin.
///
/// Errors ([`crate::ErrorKind::InvalidInput`]): non-positive or non-finite spacing, negative
/// margin, an empty mesh, or a grid of more than 2³¹ voxels.
pub fn grid_around(mesh: &Mesh, spacing: f64, margin_mm: f64) -> Result<Grid> {
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(Error::invalid_input(format!(
            "voxel spacing must be a positive number of mm, got {spacing}"
        )));
    }
    if !(margin_mm.is_finite() && margin_mm >= 0.0) {
        return Err(Error::invalid_input(format!(
            "grid margin must be a non-negative number of mm, got {margin_mm}"
        )));
    }
    let (lo, hi) = mesh
        .bounding_box()
        .ok_or_else(|| Error::invalid_input("cannot build a grid around an empty mesh"))?;
    let lo = lo - DVec3::splat(margin_mm);
    let hi = hi + DVec3::splat(margin_mm);
    let ext = (hi - lo) / spacing;
    let mut dims = [0usize; 3];
    for a in 0..3 {
        let n = ext[a].ceil() + 1.0;
        if !(n.is_finite() && n < 1e9) {
            return Err(Error::invalid_input(format!(
                "a grid of spacing {spacing} mm around this mesh would be too large"
            )));
        }
        dims[a] = n as usize;
    }
    let total = dims[0] as f64 * dims[1] as f64 * dims[2] as f64;
    if total > (1u64 << 31) as f64 {
        return Err(Error::invalid_input(format!(
            "a grid of spacing {spacing} mm around this mesh would have {total:.0} voxels; use a \
             coarser spacing"
        )));
    }
    let affine = DMat4::from_translation(lo) * DMat4::from_scale(DVec3::splat(spacing));
    Ok(Grid { dims, affine })
}

/// Voxelise `mesh` onto the grid of `like` (same dims and affine).
pub fn voxelize_like<T>(mesh: &Mesh, like: &Volume<T>) -> Result<Volume<u8>> {
    voxelize(mesh, like.dims(), like.affine())
}

/// A volume on grid (`dims`, `affine`) that is 1 where the voxel centre is inside the closed
/// `mesh` (non-zero winding number) and 0 elsewhere. See the module docs for the exact, robust
/// method. An open mesh gives a well-defined but not meaningful result.
///
/// Errors: [`crate::ErrorKind::InvalidImage`] for an invalid affine or overflowing dims;
/// [`crate::ErrorKind::InvalidInput`] when the mesh lies more than 2⁴⁰ voxels from the grid.
pub fn voxelize(mesh: &Mesh, dims: [usize; 3], affine: DMat4) -> Result<Volume<u8>> {
    check_affine(&affine)?;
    let grid = Grid { dims, affine };
    let mut out: Volume<u8> = grid
        .zeros()
        .map_err(|e| Error::invalid_image(e.message()))?;
    let Some(raster) = Raster::new(mesh, dims, affine)? else {
        return Ok(out);
    };
    let [nx, ny, _] = dims;
    out.data_mut()
        .par_chunks_mut(nx * ny)
        .enumerate()
        .for_each(|(k, slab)| raster.fill_slab(k, slab));
    Ok(out)
}

/// [`voxelize`] slab by slab without making the volume: `map(k, slab)` for every slab
/// k = 0..nz (`slab` holds nx·ny voxels, index i + nx·j, 1 inside), the results in k order.
/// Memory: one slab per thread instead of the whole grid.
///
/// Errors as [`voxelize`].
pub fn voxelize_map_slabs<T: Send>(
    mesh: &Mesh,
    dims: [usize; 3],
    affine: DMat4,
    map: impl Fn(usize, &[u8]) -> T + Sync,
) -> Result<Vec<T>> {
    check_affine(&affine)?;
    let [nx, ny, nz] = dims;
    let sl = nx
        .checked_mul(ny)
        .and_then(|sl| sl.checked_mul(nz).map(|_| sl))
        .ok_or_else(|| Error::invalid_image(format!("grid {dims:?} overflows")))?;
    let raster = Raster::new(mesh, dims, affine)?;
    Ok((0..nz)
        .into_par_iter()
        .map_init(
            || vec![0u8; sl],
            |slab, k| {
                slab.fill(0);
                if let Some(r) = &raster {
                    r.fill_slab(k, slab);
                }
                map(k, slab)
            },
        )
        .collect())
}

/// The mesh prepared for the row casts of [`voxelize`]: vertices in voxel index space, their
/// snapped (j, k) projections, and the faces binned by the slabs k they can touch.
struct Raster<'a> {
    faces: &'a [[u32; 3]],
    dims: [usize; 3],
    q: Vec<DVec3>,
    snap: Vec<[i64; 2]>,
    s: i32,
    bins: Vec<Vec<u32>>,
}

impl<'a> Raster<'a> {
    /// `None` when nothing can be inside (an empty grid or no faces).
    fn new(mesh: &'a Mesh, dims: [usize; 3], affine: DMat4) -> Result<Option<Raster<'a>>> {
        let [nx, ny, nz] = dims;
        if nx == 0 || ny == 0 || nz == 0 || mesh.n_faces() == 0 {
            return Ok(None);
        }
        let inv = affine.inverse();
        let q: Vec<DVec3> = mesh
            .positions()
            .iter()
            .map(|&p| inv.transform_point3(p))
            .collect();
        // Fixed-point snapping of the (j, k) projection: scale 2^s with max |coord|·2^s < 2^50.
        let max_abs = q
            .iter()
            .map(|p| p.y.abs().max(p.z.abs()))
            .fold(0.0f64, f64::max)
            .max(ny as f64)
            .max(nz as f64)
            .max(1.0);
        if max_abs > 2f64.powi(40) {
            return Err(Error::invalid_input(format!(
                "the mesh lies about {max_abs:.3e} voxels from the grid; check that mesh and image \
                 use the same units and frame"
            )));
        }
        let s = (50 - (max_abs.log2().ceil() as i32 + 1)).min(40);
        let scale = 2f64.powi(s);
        let snap: Vec<[i64; 2]> = q
            .iter()
            .map(|p| [(p.y * scale).round() as i64, (p.z * scale).round() as i64])
            .collect();

        // Bin faces by the rows k they can touch.
        let mut bins: Vec<Vec<u32>> = vec![Vec::new(); nz];
        for (fi, f) in mesh.faces().iter().enumerate() {
            let Some((k0, k1)) = index_range(f.map(|v| q[v as usize].z), nz) else {
                continue;
            };
            for bin in &mut bins[k0..=k1] {
                bin.push(fi as u32);
            }
        }
        Ok(Some(Raster {
            faces: mesh.faces(),
            dims,
            q,
            snap,
            s,
            bins,
        }))
    }

    /// Slab k (nx·ny voxels, all 0 on entry): 1 where the voxel centre is inside.
    fn fill_slab(&self, k: usize, slab: &mut [u8]) {
        let [nx, ny, _] = self.dims;
        let (q, snap, s, faces) = (&self.q, &self.snap, self.s, self.faces);
        let pk = (k as i64) << s;
        let mut rows: Vec<Vec<(f64, i32)>> = vec![Vec::new(); ny];
        for &fi in &self.bins[k] {
            let f = faces[fi as usize];
            let [a, b, c] = f.map(|v| snap[v as usize]);
            let area = orient(a, b, c);
            if area == 0 {
                continue;
            }
            let sign: i128 = if area > 0 { 1 } else { -1 };
            let Some((j0, j1)) = index_range(f.map(|v| q[v as usize].y), ny) else {
                continue;
            };
            for (j, row) in rows.iter_mut().enumerate().take(j1 + 1).skip(j0) {
                let p = [(j as i64) << s, pk];
                let w0 = orient(b, c, p);
                let w1 = orient(c, a, p);
                let w2 = orient(a, b, p);
                if sos_sign(w0, b, c) != sign
                    || sos_sign(w1, c, a) != sign
                    || sos_sign(w2, a, b) != sign
                {
                    continue;
                }
                // Barycentric interpolation of i at the row point.
                let (w0, w1, w2) = (w0 as f64, w1 as f64, w2 as f64);
                let x =
                    (w0 * q[f[0] as usize].x + w1 * q[f[1] as usize].x + w2 * q[f[2] as usize].x)
                        / area as f64;
                row.push((x, sign as i32));
            }
        }
        for (j, row) in rows.iter_mut().enumerate() {
            if row.is_empty() {
                continue;
            }
            row.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let line = &mut slab[j * nx..(j + 1) * nx];
            let mut wind = 0i32;
            let mut it = row.iter().peekable();
            for (i, v) in line.iter_mut().enumerate() {
                let xi = i as f64;
                while let Some(&&(x, sgn)) = it.peek() {
                    if x < xi {
                        wind += sgn;
                        it.next();
                    } else {
                        break;
                    }
                }
                *v = u8::from(wind != 0);
            }
        }
    }
}

/// The grid indices 0..n a triangle with coordinates `c` (voxel units along one axis) can touch:
/// from the floor of the smallest to the ceiling of the largest, clamped; `None` when outside.
fn index_range(c: [f64; 3], n: usize) -> Option<(usize, usize)> {
    let lo = c.iter().copied().fold(f64::INFINITY, f64::min).floor();
    let hi = c.iter().copied().fold(f64::NEG_INFINITY, f64::max).ceil();
    if hi < 0.0 || lo > (n - 1) as f64 {
        return None;
    }
    Some((lo.max(0.0) as usize, hi.min((n - 1) as f64) as usize))
}

/// Twice the signed area of (a, b, p) in exact integer arithmetic.
#[inline]
fn orient(a: [i64; 2], b: [i64; 2], p: [i64; 2]) -> i128 {
    let (ux, uy) = ((b[0] - a[0]) as i128, (b[1] - a[1]) as i128);
    let (vx, vy) = ((p[0] - a[0]) as i128, (p[1] - a[1]) as i128);
    ux * vy - uy * vx
}

/// The sign of orient(a, b, p + (ε, ε²)) for ε → 0⁺ given w = orient(a, b, p): w's sign, or when
/// w = 0 the sign of the first non-zero partial derivative, ∂/∂p₀ = −(b₁ − a₁), ∂/∂p₁ = b₀ − a₀.
#[inline]
fn sos_sign(w: i128, a: [i64; 2], b: [i64; 2]) -> i128 {
    if w != 0 {
        return w.signum();
    }
    let d0 = -((b[1] - a[1]) as i128);
    if d0 != 0 {
        return d0.signum();
    }
    ((b[0] - a[0]) as i128).signum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(lo: DVec3, hi: DVec3) -> Mesh {
        let p = |x: bool, y: bool, z: bool| {
            DVec3::new(
                if x { hi.x } else { lo.x },
                if y { hi.y } else { lo.y },
                if z { hi.z } else { lo.z },
            )
        };
        let pos: Vec<DVec3> = (0..8)
            .map(|b| p(b & 1 != 0, b & 2 != 0, b & 4 != 0))
            .collect();
        let faces = vec![
            [0, 2, 1],
            [1, 2, 3],
            [4, 5, 6],
            [5, 7, 6],
            [0, 1, 4],
            [1, 5, 4],
            [2, 6, 3],
            [3, 6, 7],
            [0, 4, 2],
            [2, 4, 6],
            [1, 3, 5],
            [3, 7, 5],
        ];
        Mesh::new(pos, faces).unwrap()
    }

    #[test]
    fn cube_with_corners_on_voxel_centres_counts_half_open() {
        // Cube [1,4]^3 on the unit grid: centres with coordinates 1..4 lie on the faces; with the
        // perturbation (i − ε, j + ε, k + ε²) exactly 3 of the 4 centre planes per axis are inside.
        let m = cube(DVec3::splat(1.0), DVec3::splat(4.0));
        let v = voxelize(&m, [6, 6, 6], DMat4::IDENTITY).unwrap();
        let n: usize = v.data().iter().map(|&x| x as usize).sum();
        assert_eq!(n, 27);
        assert_eq!(cube(DVec3::splat(1.0), DVec3::splat(4.0)).n_faces(), 12);
    }

    #[test]
    fn bad_spacing_is_rejected() {
        let m = cube(DVec3::ZERO, DVec3::ONE);
        assert!(grid_around(&m, 0.0, 1.0).is_err());
        assert!(grid_around(&m, f64::NAN, 1.0).is_err());
        let g = grid_around(&m, 0.5, 1.0).unwrap();
        assert_eq!(g.dims, [7, 7, 7]);
        let far = cube(DVec3::splat(1e14), DVec3::splat(1e14 + 1.0));
        let e = voxelize(&far, [4, 4, 4], DMat4::IDENTITY).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::InvalidInput);
    }
}
