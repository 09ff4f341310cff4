//! Volume overlap: the similarity index (Dice coefficient) of Eq. 6.

use crate::error::{Error, Result};
use crate::image::Volume;
use crate::mesh::Mesh;
use crate::voxelize::voxelize_map_slabs;

/// Voxel counts behind a Dice coefficient.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Overlap {
    /// Voxels inside the mesh, n{A}.
    pub mesh_voxels: usize,
    /// Foreground voxels of the mask, n{B}.
    pub mask_voxels: usize,
    /// Voxels in both, n{A ∩ B}.
    pub both: usize,
}

impl Overlap {
    /// The counts of two masks' voxels in the same order (`a`: the mesh's, `b`: the mask's;
    /// foreground = value ≠ 0).
    fn count(a: &[u8], b: &[u8]) -> Overlap {
        let mut o = Overlap::default();
        for (&x, &y) in a.iter().zip(b) {
            let (x, y) = (x != 0, y != 0);
            o.mesh_voxels += x as usize;
            o.mask_voxels += y as usize;
            o.both += (x && y) as usize;
        }
        o
    }

    /// The counts of two disjoint parts together.
    fn add(self, o: Overlap) -> Overlap {
        Overlap {
            mesh_voxels: self.mesh_voxels + o.mesh_voxels,
            mask_voxels: self.mask_voxels + o.mask_voxels,
            both: self.both + o.both,
        }
    }

    /// SI = 2·n{A∩B} / (n{A} + n{B}) (Eq. 6).
    pub fn dice(&self) -> f64 {
        2.0 * self.both as f64 / (self.mesh_voxels + self.mask_voxels) as f64
    }
}

/// Voxel overlap of two masks on the same grid (foreground = value ≠ 0).
///
/// Errors: [`crate::ErrorKind::InvalidInput`] when the grids differ in size.
pub fn overlap_masks(a: &Volume<u8>, b: &Volume<u8>) -> Result<Overlap> {
    if a.dims() != b.dims() {
        return Err(Error::invalid_input(format!(
            "overlap needs masks on the same grid: {:?} vs {:?}",
            a.dims(),
            b.dims()
        )));
    }
    Ok(Overlap::count(a.data(), b.data()))
}

/// Voxel overlap of `mesh` (voxelised on the mask's own grid slab by slab by
/// [`crate::voxelize::voxelize_map_slabs`], exactly as [`crate::voxelize::voxelize_like`] would:
/// a voxel is inside when its centre is) with the foreground of `mask`.
///
/// Errors: [`crate::ErrorKind::InvalidInput`] when the mask has no foreground voxel.
pub fn overlap(mesh: &Mesh, mask: &Volume<u8>) -> Result<Overlap> {
    // Slab by slab: the voxelised mesh is never held whole (peak memory).
    let [nx, ny, _] = mask.dims();
    let sl = nx * ny;
    let parts = voxelize_map_slabs(mesh, mask.dims(), mask.affine(), |k, slab| {
        Overlap::count(slab, &mask.data()[k * sl..(k + 1) * sl])
    })?;
    let o = parts.into_iter().fold(Overlap::default(), Overlap::add);
    if o.mask_voxels == 0 {
        return Err(Error::invalid_input(
            "the Dice coefficient needs a mask with foreground voxels; this mask is empty (check \
             the label selection)",
        ));
    }
    Ok(o)
}

/// The similarity index of Eq. 6, SI = 2|A∩B|/(|A|+|B|), between the voxelised `mesh` (A, on
/// the mask's grid) and the foreground of `mask` (B). 1 for identical sets, 0 for disjoint ones.
///
/// Errors as [`overlap`].
pub fn dice(mesh: &Mesh, mask: &Volume<u8>) -> Result<f64> {
    Ok(overlap(mesh, mask)?.dice())
}

/// Dice (Eq. 6) of two masks on the same grid: 2|A∩B| / (|A| + |B|) by [`overlap_masks`]; 1 for
/// two empty masks (identical sets) and 0 for masks on different grids (they share no voxel).
pub fn dice_masks(a: &Volume<u8>, b: &Volume<u8>) -> f64 {
    match overlap_masks(a, b) {
        Ok(o) if o.mesh_voxels + o.mask_voxels == 0 => 1.0,
        Ok(o) => o.dice(),
        Err(_) => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat4;

    #[test]
    fn dice_of_masks_counts_overlap_and_answers_the_empty_cases() {
        let mut a = Volume::new([10, 10, 10], vec![0u8; 1000], DMat4::IDENTITY).unwrap();
        for k in 3..7 {
            for j in 3..7 {
                for i in 3..7 {
                    a.data_mut()[i + 10 * (j + 10 * k)] = 1;
                }
            }
        }
        let mut b = a.clone();
        // Remove one of 64 voxels and add one outside: |A∩B| = 63, |A| = 64, |B| = 64.
        b.data_mut()[3 + 10 * (3 + 10 * 3)] = 0;
        b.data_mut()[0] = 1;
        assert!((dice_masks(&a, &b) - 2.0 * 63.0 / 128.0).abs() < 1e-12);
        assert_eq!(dice_masks(&a, &a), 1.0);
        let empty = Volume::new([10, 10, 10], vec![0u8; 1000], DMat4::IDENTITY).unwrap();
        assert_eq!(dice_masks(&empty, &empty), 1.0);
        assert_eq!(dice_masks(&a, &empty), 0.0);
        let other = Volume::new([5, 5, 5], vec![1u8; 125], DMat4::IDENTITY).unwrap();
        assert_eq!(dice_masks(&a, &other), 0.0);
    }
}
