//! 3D images on a regular voxel grid with a voxel→world affine.
//!
//! # World frame
//! All geometry in lapshape lives in one world frame: **RAS millimetres** (x grows from the patient's left to
//! right, y from posterior to anterior, z from inferior to superior), the frame of NIfTI's
//! sform/qform. Readers of LPS formats (NRRD, MetaImage, DICOM-derived) negate x and y on
//! the way in and writers negate them on the way out.
//!
//! # Voxel order
//! `data[i + nx * (j + ny * k)]` holds voxel (i, j, k) — the first index varies fastest, as NIfTI,
//! NRRD and MetaImage store it. The affine maps the *centre* of voxel (i, j, k) to world.

pub mod distance;
pub mod label;
pub mod orientation;

use glam::{DMat3, DMat4, DVec3, DVec4};

use crate::error::{Error, Result};

/// A 3D image of voxels of type `T` with its voxel→world (RAS mm) affine.
#[derive(Debug, Clone, PartialEq)]
pub struct Volume<T> {
    dims: [usize; 3],
    data: Vec<T>,
    affine: DMat4,
}

impl<T> Volume<T> {
    /// Build a volume, checking that `data` holds `dims[0]·dims[1]·dims[2]` voxels and that the
    /// affine is finite, affine (last row 0 0 0 1) and invertible.
    pub fn new(dims: [usize; 3], data: Vec<T>, affine: DMat4) -> Result<Self> {
        let n = dims
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .ok_or_else(|| Error::invalid_image(format!("dimensions {dims:?} overflow")))?;
        if n != data.len() {
            return Err(Error::invalid_image(format!(
                "dimensions {dims:?} need {n} voxels but {} were given",
                data.len()
            )));
        }
        check_affine(&affine)?;
        Ok(Volume { dims, data, affine })
    }

    /// Grid size (nx, ny, nz).
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether the volume has no voxels.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Voxel values in storage order (see the module docs).
    pub fn data(&self) -> &[T] {
        &self.data
    }

    /// Mutable voxel values.
    pub fn data_mut(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Consume into the voxel values.
    pub fn into_data(self) -> Vec<T> {
        self.data
    }

    /// Voxel (centre) → world RAS mm.
    pub fn affine(&self) -> DMat4 {
        self.affine
    }

    /// Replace the affine (checked as in [`Volume::new`]).
    pub fn set_affine(&mut self, affine: DMat4) -> Result<()> {
        check_affine(&affine)?;
        self.affine = affine;
        Ok(())
    }

    /// The linear part of the affine: its columns are the world steps of one voxel along i, j, k.
    pub fn linear(&self) -> DMat3 {
        DMat3::from_mat4(self.affine)
    }

    /// Voxel spacing in mm: the lengths of the affine's columns.
    pub fn spacing(&self) -> DVec3 {
        let m = self.linear();
        DVec3::new(m.x_axis.length(), m.y_axis.length(), m.z_axis.length())
    }

    /// Volume of one voxel in mm³ (|det| of the linear part).
    pub fn voxel_volume(&self) -> f64 {
        self.linear().determinant().abs()
    }

    /// Linear index of voxel (i, j, k).
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Voxel coordinates (i, j, k) of the linear index `idx` (the inverse of [`Volume::index`]).
    #[inline]
    pub fn ijk_of(&self, idx: usize) -> DVec3 {
        let [nx, ny, _] = self.dims;
        DVec3::new(
            (idx % nx) as f64,
            ((idx / nx) % ny) as f64,
            (idx / (nx * ny)) as f64,
        )
    }

    /// The value at voxel (i, j, k).
    #[inline]
    pub fn get(&self, i: usize, j: usize, k: usize) -> &T {
        &self.data[self.index(i, j, k)]
    }

    /// World position of (possibly fractional) voxel coordinates.
    #[inline]
    pub fn voxel_to_world(&self, ijk: DVec3) -> DVec3 {
        self.affine.transform_point3(ijk)
    }

    /// The world → voxel affine (inverse of [`Volume::affine`]).
    pub fn world_to_voxel_affine(&self) -> DMat4 {
        self.affine.inverse()
    }

    /// Map the voxel values, keeping grid and affine.
    pub fn map<U>(&self, f: impl Fn(&T) -> U) -> Volume<U> {
        Volume {
            dims: self.dims,
            data: self.data.iter().map(f).collect(),
            affine: self.affine,
        }
    }
}

/// Check that `affine` is finite, has last row (0, 0, 0, 1) and an invertible linear part.
pub fn check_affine(affine: &DMat4) -> Result<()> {
    let cols = affine.to_cols_array();
    if cols.iter().any(|v| !v.is_finite()) {
        return Err(Error::invalid_image(
            "the voxel-to-world affine has a non-finite entry",
        ));
    }
    if affine.row(3) != DVec4::new(0.0, 0.0, 0.0, 1.0) {
        return Err(Error::invalid_image(
            "the voxel-to-world matrix is not affine (last row must be 0 0 0 1)",
        ));
    }
    let lin = DMat3::from_mat4(*affine);
    let scale = lin.x_axis.length() * lin.y_axis.length() * lin.z_axis.length();
    let det = lin.determinant();
    if scale == 0.0 || det.is_nan() || det.abs() <= 1e-12 * scale {
        return Err(Error::invalid_image(
            "the voxel-to-world affine is singular (zero spacing or collinear axes)",
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spacing_and_index_follow_the_affine() {
        let aff = DMat4::from_cols(
            DVec4::new(0.0, -1.0, 0.0, 0.0),
            DVec4::new(0.0, 0.0, -1.0, 0.0),
            DVec4::new(2.0, 0.0, 0.0, 0.0),
            DVec4::new(10.0, 20.0, 30.0, 1.0),
        );
        let v = Volume::new([2, 3, 4], vec![0u8; 24], aff).unwrap();
        // ijk_of inverts index over the whole grid.
        for k in 0..4 {
            for j in 0..3 {
                for i in 0..2 {
                    let want = DVec3::new(i as f64, j as f64, k as f64);
                    assert_eq!(v.ijk_of(v.index(i, j, k)), want);
                }
            }
        }
        assert_eq!(v.spacing(), DVec3::new(1.0, 1.0, 2.0));
        assert_eq!(v.voxel_volume(), 2.0);
        assert_eq!(v.index(1, 2, 3), 1 + 2 * (2 + 3 * 3));
        assert_eq!(
            v.voxel_to_world(DVec3::new(1.0, 1.0, 1.0)),
            DVec3::new(12.0, 19.0, 29.0)
        );
    }

    #[test]
    fn singular_and_mismatched_volumes_are_rejected() {
        let mut aff = DMat4::IDENTITY;
        aff.z_axis = DVec4::ZERO;
        let e = Volume::new([1, 1, 1], vec![0u8], aff).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::InvalidImage);
        let e = Volume::new([2, 2, 2], vec![0u8; 7], DMat4::IDENTITY).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::InvalidImage);
    }
}
