//! Cropping and separable Gaussian smoothing of a binary label before surface extraction.
//!
//! The blur of a 0/1 mask with a Gaussian of standard deviation σ (mm) turns the staircase of the
//! voxel boundary into a smooth field whose ½ level lies on the voxel-face boundary for flat
//! regions and removes single-voxel bridges and tunnels (spurious handles) that would otherwise
//! raise the genus. The kernel is applied along each voxel axis with σ_axis = σ / spacing_axis
//! (voxels), so anisotropic grids are smoothed isotropically in mm; it is truncated at 3σ and
//! renormalised, and samples outside the grid count as 0.

use glam::{DMat4, DVec3};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::image::Volume;

/// The sub-volume of `mask` holding its non-zero voxels plus `pad` voxels on every side along
/// each axis (clipped at the grid; padding outside the grid is added as zeros so the blur and the
/// extraction see background there). The affine is shifted so world positions are unchanged.
/// Returns `None` for an empty mask.
pub fn crop_to_mask(mask: &Volume<u8>, pad: [usize; 3]) -> Option<Volume<f32>> {
    let [nx, ny, nz] = mask.dims();
    let (lo, hi) = mask_bounds(mask)?;
    // Output covers lo - pad ..= hi + pad (may extend beyond the grid: zeros there).
    let start: [i64; 3] = std::array::from_fn(|a| lo[a] as i64 - pad[a] as i64);
    let dims: [usize; 3] = std::array::from_fn(|a| hi[a] - lo[a] + 1 + 2 * pad[a]);
    let mut data = vec![0f32; dims[0] * dims[1] * dims[2]];
    for k in 0..dims[2] {
        let sk = start[2] + k as i64;
        if sk < 0 || sk >= nz as i64 {
            continue;
        }
        for j in 0..dims[1] {
            let sj = start[1] + j as i64;
            if sj < 0 || sj >= ny as i64 {
                continue;
            }
            for i in 0..dims[0] {
                let si = start[0] + i as i64;
                if si < 0 || si >= nx as i64 {
                    continue;
                }
                let v = *mask.get(si as usize, sj as usize, sk as usize);
                data[i + dims[0] * (j + dims[1] * k)] = (v != 0) as u8 as f32;
            }
        }
    }
    let shift = DVec3::new(start[0] as f64, start[1] as f64, start[2] as f64);
    let affine = mask.affine() * DMat4::from_translation(shift);
    Volume::new(dims, data, affine).ok()
}

/// The smallest and largest voxel index along each axis of the non-zero voxels of `mask`
/// (inclusive), or `None` for an empty mask.
pub fn mask_bounds(mask: &Volume<u8>) -> Option<([usize; 3], [usize; 3])> {
    let [nx, ny, nz] = mask.dims();
    let mut lo = [usize::MAX; 3];
    let mut hi = [0usize; 3];
    let mut any = false;
    for k in 0..nz {
        for j in 0..ny {
            let row = &mask.data()[nx * (j + ny * k)..nx * (j + ny * k) + nx];
            if let Some(i0) = row.iter().position(|&v| v != 0) {
                let i1 = row.iter().rposition(|&v| v != 0).unwrap_or(i0);
                any = true;
                lo[0] = lo[0].min(i0);
                hi[0] = hi[0].max(i1);
                lo[1] = lo[1].min(j);
                hi[1] = hi[1].max(j);
                lo[2] = lo[2].min(k);
                hi[2] = hi[2].max(k);
            }
        }
    }
    any.then_some((lo, hi))
}

/// Kernel radius in voxels for σ (voxels): ⌈3σ⌉.
pub fn kernel_radius(sigma_vox: f64) -> usize {
    (3.0 * sigma_vox).ceil().max(0.0) as usize
}

/// Separable Gaussian blur of `field` with standard deviation `sigma_mm` (mm, converted per axis
/// by the voxel spacing). σ = 0 returns the field unchanged.
///
/// Errors: [`crate::ErrorKind::InvalidInput`] for a negative or non-finite σ.
pub fn gaussian_smooth(field: &Volume<f32>, sigma_mm: f64) -> Result<Volume<f32>> {
    if !(sigma_mm.is_finite() && sigma_mm >= 0.0) {
        return Err(Error::invalid_input(format!(
            "the smoothing sigma must be a non-negative number of mm, got {sigma_mm}"
        )));
    }
    let mut out = field.clone();
    if sigma_mm == 0.0 {
        return Ok(out);
    }
    let dims = field.dims();
    let sp = field.spacing();
    for axis in 0..3 {
        let s = sigma_mm / sp[axis];
        let r = kernel_radius(s) as isize;
        if r == 0 {
            continue;
        }
        let w: Vec<f64> = (-r..=r)
            .map(|d| (-((d * d) as f64) / (2.0 * s * s)).exp())
            .collect();
        let total: f64 = w.iter().sum();
        let w: Vec<f32> = w.iter().map(|x| (x / total) as f32).collect();
        let stride = [1usize, dims[0], dims[0] * dims[1]][axis];
        let n = dims[axis] as isize;
        let src = out.data().to_vec();
        out.data_mut()
            .par_iter_mut()
            .enumerate()
            .for_each(|(idx, o)| {
                let c = [
                    idx % dims[0],
                    (idx / dims[0]) % dims[1],
                    idx / (dims[0] * dims[1]),
                ][axis] as isize;
                let mut acc = 0f32;
                for (t, wt) in w.iter().enumerate() {
                    let cc = c + t as isize - r;
                    if cc >= 0 && cc < n {
                        acc +=
                            wt * src[(idx as isize + (t as isize - r) * stride as isize) as usize];
                    }
                }
                *o = acc;
            });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blur_preserves_mass_and_is_isotropic_in_mm() {
        // A single voxel in an anisotropic grid (1 × 1 × 2 mm): the blurred field's second
        // moments along each axis, in mm², equal σ² (within truncation/discretisation).
        let dims = [41, 41, 21];
        let mut data = vec![0f32; 41 * 41 * 21];
        data[20 + 41 * (20 + 41 * 10)] = 1.0;
        let aff = DMat4::from_scale(DVec3::new(1.0, 1.0, 2.0));
        let v = Volume::new(dims, data, aff).unwrap();
        let b = gaussian_smooth(&v, 3.0).unwrap();
        let total: f64 = b.data().iter().map(|&x| x as f64).sum();
        assert!((total - 1.0).abs() < 1e-4, "mass {total}");
        let mut m2 = DVec3::ZERO;
        for k in 0..21 {
            for j in 0..41 {
                for i in 0..41 {
                    let w = *b.get(i, j, k) as f64;
                    let d = DVec3::new(i as f64 - 20.0, j as f64 - 20.0, 2.0 * (k as f64 - 10.0));
                    m2 += d * d * w;
                }
            }
        }
        for a in 0..3 {
            assert!((m2[a] / 9.0 - 1.0).abs() < 0.05, "axis {a}: {}", m2[a]);
        }
        assert!(gaussian_smooth(&v, -1.0).is_err());
    }

    #[test]
    fn crop_keeps_world_positions() {
        let aff = DMat4::from_translation(DVec3::new(5.0, -3.0, 2.0))
            * DMat4::from_scale(DVec3::new(1.0, 2.0, 3.0));
        let mut data = vec![0u8; 10 * 10 * 10];
        data[4 + 10 * (6 + 10 * 7)] = 1;
        let m = Volume::new([10, 10, 10], data, aff).unwrap();
        let c = crop_to_mask(&m, [2, 2, 5]).unwrap();
        assert_eq!(c.dims(), [5, 5, 11]);
        assert_eq!(*c.get(2, 2, 5), 1.0);
        let w0 = m.voxel_to_world(DVec3::new(4.0, 6.0, 7.0));
        let w1 = c.voxel_to_world(DVec3::new(2.0, 2.0, 5.0));
        assert!((w0 - w1).length() < 1e-12);
        assert_eq!(c.data().iter().filter(|&&x| x > 0.0).count(), 1);
    }
}
