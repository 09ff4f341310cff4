//! Points on a mesh's surface as a face and barycentric weights: the form in which a point of
//! the template (a landmark) is carried to every mesh of the same connectivity.
//!
//! A point p on face f = (a, b, c) is p = w₀·a + w₁·b + w₂·c with w ≥ 0 and Σw = 1. The same
//! weights on the same face of a fitted mesh (vertex i of every fit corresponds to vertex i of
//! the template) give the corresponding point there — exact where a nearest-vertex landmark
//! carries the distance from the point to its vertex (up to half an edge) into every transfer.
//!
//! The closest surface point of a query is found with parry3d's BVH over the mesh's triangles
//! (`TriMesh::project_local_point_and_get_location`, which returns the triangle and the
//! barycentric location of the projection).

use glam::DVec3;
use parry3d_f64::query::PointQueryWithLocation;
use parry3d_f64::shape::TriMesh;
use serde::{Deserialize, Serialize};

use super::Mesh;
use crate::error::{Error, Result};

/// A point on face `face` of a mesh with barycentric `weights` of its three corners (in the
/// face's corner order).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SurfacePoint {
    /// The face index.
    pub face: u32,
    /// The barycentric weights of the face's corners (non-negative, summing to 1).
    pub weights: [f64; 3],
}

impl SurfacePoint {
    /// The point's position on `mesh` (Σ wₖ·corner_k of its face); errors (InvalidInput) for a
    /// face index outside the mesh.
    pub fn position(&self, mesh: &Mesh) -> Result<DVec3> {
        let f = mesh.faces().get(self.face as usize).ok_or_else(|| {
            Error::invalid_input(format!(
                "a surface point refers to face {}, but the mesh has {} faces",
                self.face,
                mesh.n_faces()
            ))
        })?;
        let p = mesh.positions();
        Ok(f.iter()
            .zip(self.weights)
            .map(|(&v, w)| p[v as usize] * w)
            .fold(DVec3::ZERO, |s, x| s + x))
    }

    /// Checked weights: each finite and ≥ −1e-9, their sum within 1e-6 of 1; returned
    /// normalised to sum 1 (negative rounding clamped to 0). `None` otherwise.
    pub fn checked_weights(w: [f64; 3]) -> Option<[f64; 3]> {
        if w.iter().any(|x| !x.is_finite() || *x < -1e-9) {
            return None;
        }
        let w = w.map(|x| x.max(0.0));
        let s: f64 = w.iter().sum();
        ((s - 1.0).abs() <= 1e-6).then(|| w.map(|x| x / s))
    }
}

/// A parry3d BVH over `mesh`'s triangles for closest-point queries (triangle `i` is face `i`):
/// the surface the remeshing projects onto, the group template's surface change and
/// [`closest_surface_points`].
pub(crate) fn projection_surface(mesh: &Mesh) -> Result<TriMesh> {
    TriMesh::new(mesh.positions().to_vec(), mesh.faces().to_vec()).map_err(|e| {
        Error::invalid_mesh(format!(
            "cannot build the closest-point surface of the mesh: {e}"
        ))
    })
}

/// The closest point of `mesh`'s surface to each of `points`, with its distance, mm.
///
/// Errors: [`crate::ErrorKind::InvalidMesh`] for a mesh without faces (or one parry3d cannot
/// index); [`crate::ErrorKind::InvalidInput`] for a non-finite point.
pub fn closest_surface_points(mesh: &Mesh, points: &[DVec3]) -> Result<Vec<(SurfacePoint, f64)>> {
    if points.is_empty() {
        return Ok(Vec::new());
    }
    if mesh.n_faces() == 0 {
        return Err(Error::invalid_mesh(
            "the mesh has no face to attach surface points to",
        ));
    }
    if let Some(p) = points.iter().find(|p| !p.is_finite()) {
        return Err(Error::invalid_input(format!(
            "a surface point query has a non-finite coordinate ({}, {}, {})",
            p.x, p.y, p.z
        )));
    }
    let tri = projection_surface(mesh)?;
    Ok(points
        .iter()
        .map(|&p| {
            let (proj, (face, loc)) = tri.project_local_point_and_get_location(p, false);
            // A non-solid query always has barycentric coordinates; a point of a degenerate
            // face falls back to its first corner.
            let weights = loc
                .barycentric_coordinates()
                .and_then(SurfacePoint::checked_weights)
                .unwrap_or([1.0, 0.0, 0.0]);
            let sp = SurfacePoint { face, weights };
            let at = sp.position(mesh).unwrap_or(proj.point);
            (sp, (at - p).length())
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::icosphere;

    #[test]
    fn closest_points_of_a_sphere_lie_on_it_along_the_ray_from_the_centre() {
        let m = icosphere(3, 10.0, DVec3::ZERO);
        let qs = [
            DVec3::new(13.0, 2.0, -1.0),
            DVec3::new(-1.0, 3.0, 4.0),
            m.positions()[17],
        ];
        let found = closest_surface_points(&m, &qs).unwrap();
        for (q, (sp, d)) in qs.iter().zip(&found) {
            let p = sp.position(&m).unwrap();
            // On the face's plane, inside the face, and on the ray through the query (a fine
            // icosphere is within 0.1 mm of the sphere of radius 10).
            assert!(sp.weights.iter().all(|w| *w >= 0.0));
            assert!((sp.weights.iter().sum::<f64>() - 1.0).abs() < 1e-12);
            assert!((p.length() - 10.0).abs() < 0.1, "{}", p.length());
            assert!(p.normalize().dot(q.normalize()) > 0.999);
            assert!((d - (*q - p).length()).abs() < 1e-12);
            // No vertex is closer than the surface point.
            let nearest_vertex = m
                .positions()
                .iter()
                .map(|v| (*v - *q).length())
                .fold(f64::INFINITY, f64::min);
            assert!(*d <= nearest_vertex + 1e-12);
        }
        // A vertex queried is its own closest point.
        assert!(found[2].1 < 1e-12);
        // The same weights follow the face when the mesh moves (an affine map here).
        let moved = Mesh::new(
            m.positions()
                .iter()
                .map(|p| DVec3::new(2.0 * p.x, p.y, p.z) + DVec3::X)
                .collect(),
            m.faces().to_vec(),
        )
        .unwrap();
        let p = found[0].0.position(&m).unwrap();
        let q = found[0].0.position(&moved).unwrap();
        assert!((q - (DVec3::new(2.0 * p.x, p.y, p.z) + DVec3::X)).length() < 1e-12);
    }

    #[test]
    fn closest_points_on_a_genus_three_phantom_beat_every_sampled_surface_point() {
        // A non-convex surface with holes: points scattered within ±2 mm of it. No sample of any
        // face (corners, edge midpoints, centroid) is closer than the returned point, and an
        // interior point's offset is along its face's normal (a second, brute-force check).
        let m = crate::shapes::phantom::c2(800);
        let p = m.positions();
        let normals = m.face_area_vectors();
        let qs: Vec<DVec3> = (0..40)
            .map(|k| {
                let f = m.faces()[(k * 37) % m.n_faces()];
                let c = f.iter().map(|&v| p[v as usize]).sum::<DVec3>() / 3.0;
                let n = normals[(k * 37) % m.n_faces()].normalize();
                c + n * (((k % 9) as f64 - 4.0) * 0.5) + DVec3::new(0.3, -0.2, 0.1) * (k % 3) as f64
            })
            .collect();
        let found = closest_surface_points(&m, &qs).unwrap();
        for (q, (sp, d)) in qs.iter().zip(&found) {
            for f in m.faces() {
                let [a, b, c] = f.map(|v| p[v as usize]);
                for s in [
                    a,
                    b,
                    c,
                    (a + b) / 2.0,
                    (b + c) / 2.0,
                    (c + a) / 2.0,
                    (a + b + c) / 3.0,
                ] {
                    assert!(*d <= (s - *q).length() + 1e-9, "{q}: {d} > a sample at {s}");
                }
            }
            if sp.weights.iter().all(|w| *w > 1e-6) {
                let n = normals[sp.face as usize].normalize();
                let off = *q - sp.position(&m).unwrap();
                assert!(
                    off.cross(n).length() <= 1e-9 * (1.0 + off.length()),
                    "{off} vs {n}"
                );
            }
        }
    }

    #[test]
    fn bad_queries_and_weights_are_refused() {
        let m = icosphere(1, 1.0, DVec3::ZERO);
        assert!(closest_surface_points(&m, &[DVec3::NAN]).is_err());
        let empty = Mesh::new(vec![], vec![]).unwrap();
        assert!(closest_surface_points(&empty, &[DVec3::ZERO]).is_err());
        assert!(closest_surface_points(&empty, &[]).unwrap().is_empty());
        let sp = SurfacePoint {
            face: m.n_faces() as u32,
            weights: [1.0, 0.0, 0.0],
        };
        assert!(sp.position(&m).is_err());
        assert_eq!(
            SurfacePoint::checked_weights([0.5, 0.25, 0.25]),
            Some([0.5, 0.25, 0.25])
        );
        assert_eq!(SurfacePoint::checked_weights([0.5, 0.5, 0.5]), None);
        assert_eq!(SurfacePoint::checked_weights([1.5, -0.5, 0.0]), None);
        assert_eq!(SurfacePoint::checked_weights([f64::NAN, 0.5, 0.5]), None);
    }
}
