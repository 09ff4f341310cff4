//! Exact Euclidean distance transforms of binary masks with anisotropic voxel spacing.
//!
//! # Method
//! The separable lower-envelope algorithm of Felzenszwalb & Huttenlocher ("Distance Transforms
//! of Sampled Functions", Theory of Computing 8, 2012): the squared distance
//! D²(p) = min_q Σₐ hₐ²(pₐ − qₐ)² over the mask voxels q is computed by three passes of a 1D
//! transform d(x) = min_y (h²(x − y)² + f(y)) along i, j and k, each the lower envelope of
//! parabolas in O(n). Distances are accumulated in f64 and are exact up to rounding; lines are
//! processed in parallel with rayon (deterministic).
//!
//! # Spacing and oblique grids
//! The per-axis spacing hₐ is [`Volume::spacing`] (the lengths of the affine's columns). When the
//! columns are orthogonal (any rotation, reflection or anisotropic scaling of the axes) the world
//! distance between voxel centres is exactly Σ hₐ²Δₐ², so the transform is exact in mm. With
//! non-orthogonal (sheared) columns the cross terms are ignored and the result is an
//! approximation.

use rayon::prelude::*;

use crate::image::Volume;

/// Distance in mm from each voxel centre to the nearest voxel centre with `mask != 0`; 0 on the
/// mask, +∞ everywhere when the mask is empty.
pub fn edt(mask: &Volume<u8>) -> Volume<f32> {
    let sq = squared_edt(mask, |v| v != 0);
    Volume::new(
        mask.dims(),
        sq.into_iter().map(|d| d.sqrt() as f32).collect(),
        mask.affine(),
    )
    .expect("same grid as the valid input mask")
}

/// Signed distance in mm to the boundary between inside (`mask != 0`) and outside voxels:
/// negative inside, positive outside.
///
/// Convention: with D_in the distance to the nearest inside voxel centre, D_out the distance to
/// the nearest outside voxel centre and h = the smallest spacing,
/// value = D_in − h/2 at outside voxels and −(D_out − h/2) at inside voxels. For isotropic voxels
/// a voxel next to the boundary gets ±h/2, its distance to the shared voxel face; between two
/// axis neighbours on opposite sides the values are ±(hₐ − h/2), so the linearly interpolated
/// zero crossing lies exactly on the voxel face between them (always within half a voxel of the
/// boundary), and no voxel is 0. An empty mask gives +∞ everywhere, a full one −∞.
pub fn signed_edt(mask: &Volume<u8>) -> Volume<f32> {
    let din = squared_edt(mask, |v| v != 0);
    let dout = squared_edt(mask, |v| v == 0);
    let s = mask.spacing();
    let half = 0.5 * s.x.min(s.y).min(s.z);
    let data = mask
        .data()
        .par_iter()
        .zip(din.par_iter().zip(dout.par_iter()))
        .map(|(&m, (&a, &b))| {
            if m != 0 {
                -(b.sqrt() - half) as f32
            } else {
                (a.sqrt() - half) as f32
            }
        })
        .collect();
    Volume::new(mask.dims(), data, mask.affine()).expect("same grid as the valid input mask")
}

/// Mask voxels (`!= 0`) with at least one of their 6 face neighbours outside the mask (a
/// neighbour beyond the grid counts as outside), as [i, j, k] in storage order.
pub fn boundary_voxels(mask: &Volume<u8>) -> Vec<[usize; 3]> {
    let [nx, ny, nz] = mask.dims();
    let d = mask.data();
    let at = |i: usize, j: usize, k: usize| d[i + nx * (j + ny * k)] != 0;
    (0..nz)
        .into_par_iter()
        .flat_map_iter(|k| {
            let mut out = Vec::new();
            for j in 0..ny {
                for i in 0..nx {
                    if !at(i, j, k) {
                        continue;
                    }
                    let edge = i == 0
                        || j == 0
                        || k == 0
                        || i + 1 == nx
                        || j + 1 == ny
                        || k + 1 == nz
                        || !at(i - 1, j, k)
                        || !at(i + 1, j, k)
                        || !at(i, j - 1, k)
                        || !at(i, j + 1, k)
                        || !at(i, j, k - 1)
                        || !at(i, j, k + 1);
                    if edge {
                        out.push([i, j, k]);
                    }
                }
            }
            out
        })
        .collect()
}

/// Squared distance (mm²) to the nearest voxel centre where `feature` holds; +∞ if none.
fn squared_edt(mask: &Volume<u8>, feature: impl Fn(u8) -> bool + Sync) -> Vec<f64> {
    let [nx, ny, nz] = mask.dims();
    let s = mask.spacing();
    let mut f: Vec<f64> = mask
        .data()
        .par_iter()
        .map(|&v| if feature(v) { 0.0 } else { f64::INFINITY })
        .collect();
    if f.is_empty() {
        return f;
    }
    // Axis i: contiguous lines.
    f.par_chunks_mut(nx).for_each(|line| {
        let mut buf = Buffers::new(nx);
        buf.transform(line, s.x);
    });
    // Axis j: lines within each k slab.
    f.par_chunks_mut(nx * ny).for_each(|slab| {
        let mut buf = Buffers::new(ny);
        let mut line = vec![0.0; ny];
        for i in 0..nx {
            for j in 0..ny {
                line[j] = slab[i + nx * j];
            }
            buf.transform(&mut line, s.y);
            for j in 0..ny {
                slab[i + nx * j] = line[j];
            }
        }
    });
    // Axis k: gather each (i, j) column in parallel, then scatter.
    if nz > 1 {
        let cols: Vec<Vec<f64>> = (0..nx * ny)
            .into_par_iter()
            .map_init(
                || Buffers::new(nz),
                |buf, c| {
                    let mut line: Vec<f64> = (0..nz).map(|k| f[c + nx * ny * k]).collect();
                    buf.transform(&mut line, s.z);
                    line
                },
            )
            .collect();
        for (c, col) in cols.into_iter().enumerate() {
            for (k, v) in col.into_iter().enumerate() {
                f[c + nx * ny * k] = v;
            }
        }
    }
    f
}

/// Scratch space of the 1D lower-envelope transform.
struct Buffers {
    v: Vec<usize>,
    z: Vec<f64>,
    out: Vec<f64>,
}

impl Buffers {
    fn new(n: usize) -> Self {
        Buffers {
            v: vec![0; n],
            z: vec![0.0; n + 1],
            out: vec![0.0; n],
        }
    }

    /// In place: f(x) ← min_y (h²(x − y)² + f(y)); infinite samples are not parabolas.
    fn transform(&mut self, f: &mut [f64], h: f64) {
        let n = f.len();
        let h2 = h * h;
        // Positions in mm; parabola y: h2-scaled, i.e. (x·h − y·h)² + f(y).
        let mut k: isize = -1;
        for q in 0..n {
            if !f[q].is_finite() {
                continue;
            }
            let xq = q as f64;
            loop {
                if k < 0 {
                    k = 0;
                    self.v[0] = q;
                    self.z[0] = f64::NEG_INFINITY;
                    self.z[1] = f64::INFINITY;
                    break;
                }
                let p = self.v[k as usize];
                let xp = p as f64;
                // Intersection of parabolas p and q (in index units).
                let s = ((f[q] + h2 * xq * xq) - (f[p] + h2 * xp * xp)) / (2.0 * h2 * (xq - xp));
                if s <= self.z[k as usize] {
                    k -= 1;
                    continue;
                }
                k += 1;
                self.v[k as usize] = q;
                self.z[k as usize] = s;
                self.z[k as usize + 1] = f64::INFINITY;
                break;
            }
        }
        if k < 0 {
            return; // no finite sample: all stay +∞
        }
        let mut j = 0usize;
        for x in 0..n {
            let xf = x as f64;
            while self.z[j + 1] < xf {
                j += 1;
            }
            let p = self.v[j];
            let d = xf - p as f64;
            self.out[x] = h2 * d * d + f[p];
        }
        f.copy_from_slice(&self.out[..n]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{DMat4, DVec3};

    #[test]
    fn single_point_gives_anisotropic_distances() {
        let aff = DMat4::from_scale(DVec3::new(1.0, 2.0, 3.0));
        let mut data = vec![0u8; 5 * 4 * 3];
        data[2 + 5 * (1 + 4)] = 1; // voxel (2, 1, 1)
        let m = Volume::new([5, 4, 3], data, aff).unwrap();
        let d = edt(&m);
        assert_eq!(*d.get(2, 1, 1), 0.0);
        assert_eq!(*d.get(4, 1, 1), 2.0);
        assert_eq!(*d.get(2, 3, 1), 4.0);
        assert_eq!(*d.get(2, 1, 0), 3.0);
        assert!((*d.get(0, 0, 0) - (4.0f32 + 4.0 + 9.0).sqrt()).abs() < 1e-6);
        assert_eq!(boundary_voxels(&m), vec![[2, 1, 1]]);
    }

    #[test]
    fn empty_mask_is_infinitely_far() {
        let m = Volume::new([3, 2, 2], vec![0u8; 12], DMat4::IDENTITY).unwrap();
        assert!(edt(&m).data().iter().all(|v| v.is_infinite()));
        assert!(signed_edt(&m).data().iter().all(|&v| v == f32::INFINITY));
    }
}
