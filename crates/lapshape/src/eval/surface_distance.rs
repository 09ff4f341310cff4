//! Symmetric surface distance between a mesh and a label mask, in mm.
//!
//! # Definition
//! The mask's boundary surface *B* is the set of square voxel faces that separate a foreground
//! voxel (value ≠ 0) from a background voxel or from the outside of the grid — the exact surface
//! of the union of foreground voxels, mapped to world mm through the volume's affine (so oblique
//! and anisotropic grids are handled). The mesh surface *M* is the union of its triangles.
//!
//! - **mesh → mask**: for every mesh vertex and every face centroid, the distance to the closest
//!   point of *B* (point-to-square, exact).
//! - **mask → mesh**: for every face of *B*, the distance from its centre to the closest point of
//!   *M* (point-to-triangle, exact).
//!
//! Both sample sets are pooled: `mean` is the average symmetric surface distance (ASSD), `p95`
//! the 95th percentile of the pooled distances (linear interpolation between order statistics)
//! and `max` the symmetric Hausdorff distance over the samples: these three are the headline.
//! Each direction is reported too (mean, 95th percentile, maximum), named `mesh_to_mask_*` and
//! `mask_to_mesh_*`. This is the one surface distance of the crate: `lapshape eval`, the fit's
//! QC ([`crate::fit::qc`]) and the batch summary all report these numbers. Because *B* is a staircase, a perfect surface still has a distance to *B* of up to half a
//! voxel diagonal; values below that are at voxel precision.
//!
//! Closest points use parry3d's BVH point projection on a `TriMesh` (each voxel face is two
//! triangles); queries run in parallel and are reduced in index order (deterministic).

use glam::DVec3;
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::TriMesh;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::image::Volume;
use crate::mesh::Mesh;

/// Symmetric surface distance statistics (mm); see the module docs for the definition.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurfaceDistance {
    /// Average symmetric surface distance over both pooled sample sets.
    pub mean: f64,
    /// 95th percentile of the pooled distances.
    pub p95: f64,
    /// Largest distance (symmetric Hausdorff distance over the samples).
    pub max: f64,
    /// Mean distance of the mesh samples (vertices and face centroids) to the mask boundary.
    pub mesh_to_mask_mean: f64,
    /// Mean distance of the mask boundary face centres to the mesh.
    pub mask_to_mesh_mean: f64,
    /// 95th percentile of the mesh samples' distances to the mask boundary.
    #[serde(default)]
    pub mesh_to_mask_p95: f64,
    /// Largest distance of a mesh sample to the mask boundary.
    #[serde(default)]
    pub mesh_to_mask_max: f64,
    /// 95th percentile of the mask boundary face centres' distances to the mesh.
    #[serde(default)]
    pub mask_to_mesh_p95: f64,
    /// Largest distance of a mask boundary face centre to the mesh.
    #[serde(default)]
    pub mask_to_mesh_max: f64,
    /// Number of mask boundary voxel faces.
    pub boundary_faces: usize,
}

/// The boundary of the foreground of `mask` as voxel faces: for each face, its four world-space
/// corners (counter-clockwise seen from outside) and its world-space centre.
pub fn mask_boundary_faces(mask: &Volume<u8>) -> Vec<([DVec3; 4], DVec3)> {
    let [nx, ny, nz] = mask.dims();
    let data = mask.data();
    let fg = |i: isize, j: isize, k: isize| -> bool {
        if i < 0 || j < 0 || k < 0 || i >= nx as isize || j >= ny as isize || k >= nz as isize {
            return false;
        }
        data[i as usize + nx * (j as usize + ny * k as usize)] != 0
    };
    let mut out = Vec::new();
    // Axis a, direction s: the neighbour across the face; (u, w) span the face.
    const AX: [(usize, usize, usize); 3] = [(0, 1, 2), (1, 2, 0), (2, 0, 1)];
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if data[i + nx * (j + ny * k)] == 0 {
                    continue;
                }
                let c = [i as f64, j as f64, k as f64];
                let ci = [i as isize, j as isize, k as isize];
                for &(a, u, w) in &AX {
                    for s in [-1isize, 1] {
                        let mut n = ci;
                        n[a] += s;
                        if fg(n[0], n[1], n[2]) {
                            continue;
                        }
                        let mut centre = c;
                        centre[a] += 0.5 * s as f64;
                        let corner = |du: f64, dw: f64| {
                            let mut p = centre;
                            p[u] += du;
                            p[w] += dw;
                            mask.voxel_to_world(DVec3::from_array(p))
                        };
                        let q = [
                            corner(-0.5, -0.5),
                            corner(0.5, -0.5),
                            corner(0.5, 0.5),
                            corner(-0.5, 0.5),
                        ];
                        let q = if s > 0 { q } else { [q[0], q[3], q[2], q[1]] };
                        out.push((q, mask.voxel_to_world(DVec3::from_array(centre))));
                    }
                }
            }
        }
    }
    out
}

fn trimesh_of(vertices: Vec<DVec3>, faces: Vec<[u32; 3]>, what: &str) -> Result<TriMesh> {
    TriMesh::new(vertices, faces).map_err(|e| {
        Error::invalid_mesh(format!(
            "cannot build a distance query structure for the {what}: {e:?}"
        ))
    })
}

/// Linear-interpolation percentile (`q` in 0..=1) of already sorted values; NaN when empty.
pub(crate) fn percentile_sorted(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let t = pos - lo as f64;
    sorted[lo] * (1.0 - t) + sorted[hi] * t
}

/// Symmetric surface distance between `mesh` and the foreground (≠ 0) of `mask`; see the module
/// docs.
///
/// Errors: [`crate::ErrorKind::InvalidInput`] when the mask has no foreground voxel or the mesh
/// has no face.
pub fn surface_distance(mesh: &Mesh, mask: &Volume<u8>) -> Result<SurfaceDistance> {
    if mesh.n_faces() == 0 {
        return Err(Error::invalid_input(
            "surface distance needs a mesh with faces; this one has none",
        ));
    }
    let boundary = mask_boundary_faces(mask);
    if boundary.is_empty() {
        return Err(Error::invalid_input(
            "surface distance needs a mask with foreground voxels; this mask is empty (check \
             the label selection)",
        ));
    }
    let mut bv = Vec::with_capacity(boundary.len() * 4);
    let mut bf = Vec::with_capacity(boundary.len() * 2);
    for (q, _) in &boundary {
        let b = bv.len() as u32;
        bv.extend_from_slice(q);
        bf.push([b, b + 1, b + 2]);
        bf.push([b, b + 2, b + 3]);
    }
    let btree = trimesh_of(bv, bf, "mask boundary")?;
    let mtree = trimesh_of(mesh.positions().to_vec(), mesh.faces().to_vec(), "mesh")?;

    let mut samples: Vec<DVec3> = mesh.positions().to_vec();
    samples.extend((0..mesh.n_faces()).map(|f| {
        let [a, b, c] = mesh.triangle(f);
        (a + b + c) / 3.0
    }));
    let d_mesh: Vec<f64> = samples
        .par_iter()
        .map(|&p| btree.distance_to_local_point(p, false))
        .collect();
    let d_mask: Vec<f64> = boundary
        .par_iter()
        .map(|(_, c)| mtree.distance_to_local_point(*c, false))
        .collect();

    let n_boundary = boundary.len();
    drop(boundary);
    drop((btree, mtree));
    let mean_of = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let mesh_to_mask_mean = mean_of(&d_mesh);
    let mask_to_mesh_mean = mean_of(&d_mask);
    let mut all: Vec<f64> = d_mesh.iter().chain(d_mask.iter()).copied().collect();
    all.sort_by(f64::total_cmp);
    let mut d_mesh = d_mesh;
    let mut d_mask = d_mask;
    d_mesh.sort_by(f64::total_cmp);
    d_mask.sort_by(f64::total_cmp);
    Ok(SurfaceDistance {
        mean: mean_of(&all),
        p95: percentile_sorted(&all, 0.95),
        max: *all.last().unwrap_or(&f64::NAN),
        mesh_to_mask_mean,
        mask_to_mesh_mean,
        mesh_to_mask_p95: percentile_sorted(&d_mesh, 0.95),
        mesh_to_mask_max: *d_mesh.last().unwrap_or(&f64::NAN),
        mask_to_mesh_p95: percentile_sorted(&d_mask, 0.95),
        mask_to_mesh_max: *d_mask.last().unwrap_or(&f64::NAN),
        boundary_faces: n_boundary,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat4;

    #[test]
    fn a_single_voxel_has_six_outward_faces_of_unit_area() {
        let aff = DMat4::from_scale(DVec3::new(1.0, 2.0, 3.0));
        let mut data = vec![0u8; 27];
        data[13] = 1;
        let m = Volume::new([3, 3, 3], data, aff).unwrap();
        let faces = mask_boundary_faces(&m);
        assert_eq!(faces.len(), 6);
        let centre = DVec3::new(1.0, 2.0, 3.0);
        let mut area = 0.0;
        for (q, c) in &faces {
            let n = (q[1] - q[0]).cross(q[2] - q[0]);
            // outward: normal points away from the voxel centre
            assert!(n.dot(*c - centre) > 0.0);
            area += n.length();
        }
        // surface of a 1×2×3 box
        assert!((area - 2.0 * (2.0 + 3.0 + 6.0)).abs() < 1e-12);
    }

    #[test]
    fn percentile_interpolates() {
        let v = [0.0, 1.0, 2.0, 3.0, 4.0];
        assert_eq!(percentile_sorted(&v, 0.5), 2.0);
        assert!((percentile_sorted(&v, 0.95) - 3.8).abs() < 1e-12);
        assert_eq!(percentile_sorted(&v, 1.0), 4.0);
    }

    #[test]
    fn a_box_mesh_on_its_own_voxel_boundary_has_zero_distance() {
        // Foreground voxels i,j,k in 1..=3 of a 5³ unit grid: boundary = cube [0.5, 3.5]³.
        let mut data = vec![0u8; 125];
        for k in 1..4 {
            for j in 1..4 {
                for i in 1..4 {
                    data[i + 5 * (j + 5 * k)] = 1;
                }
            }
        }
        let m = Volume::new([5, 5, 5], data, DMat4::IDENTITY).unwrap();
        let mesh = crate::shapes::cuboid(3.0, 3.0, 3.0, DVec3::splat(0.5));
        let d = surface_distance(&mesh, &m).unwrap();
        assert_eq!(d.boundary_faces, 54);
        assert!(d.max < 1e-12, "{d:?}");
        // Shift the mesh by 0.25 along x: the +x/−x walls are 0.25 away; the max is 0.25.
        let shifted = crate::shapes::cuboid(3.0, 3.0, 3.0, DVec3::new(0.75, 0.5, 0.5));
        let d = surface_distance(&shifted, &m).unwrap();
        assert!((d.max - 0.25).abs() < 1e-12, "{d:?}");
    }
}
