//! Segment–mesh intersection guard (Section II.B): before the external reference cᵢ is applied,
//! the segment from vᵢ + nᵢ t_sampling to vᵢ + nᵢ t_boundary (in the direction the boundary was
//! found) is tested against the current mesh; if it crosses the mesh, cᵢ is dropped for this
//! iteration. This stops vertices from being pulled across a hole or a thin gap to the opposite
//! side of the object, which would make the surface self-intersect.
//!
//! [`TriangleBvh`] is the mesh's bounding-volume tree (`mesh::bvh`) over the faces, eight per
//! leaf. Its tree is built once from the template; when the vertices move only the boxes are
//! recomputed bottom-up ([`TriangleBvh::refit`]), which keeps queries exact because every box
//! contains its faces at the current positions (single-precision bounds rounded outward).

use glam::DVec3;

use crate::mesh::bvh::{Box32, Bvh};

/// Faces per leaf at most. Eight keeps the tree (#F / 3 nodes of 32 bytes) small at the cost of
/// a few more triangle tests per visited leaf.
const LEAF_SIZE: usize = 8;

/// A refittable BVH over the triangles of a mesh. It holds only the tree (≈ 11 bytes per face);
/// the faces and positions are passed to each call and must be those it was built for (same
/// faces, positions of the last [`TriangleBvh::refit`]).
#[derive(Debug, Clone)]
pub struct TriangleBvh {
    tree: Bvh,
    n_vertices: usize,
}

/// The box of face `f` of `faces` at `positions`.
fn face_box(faces: &[[u32; 3]], positions: &[DVec3], f: u32) -> Box32 {
    Box32::around(&faces[f as usize].map(|v| positions[v as usize]))
}

impl TriangleBvh {
    /// Build the tree over `faces` at `positions`.
    pub fn new(faces: &[[u32; 3]], positions: &[DVec3]) -> TriangleBvh {
        let tree = Bvh::build(
            |f| face_box(faces, positions, f),
            (0..faces.len() as u32).collect(),
            LEAF_SIZE,
        );
        TriangleBvh {
            tree,
            n_vertices: positions.len(),
        }
    }

    /// Refit every box to the vertices at `positions` (same faces and vertex count as at build).
    pub fn refit(&mut self, faces: &[[u32; 3]], positions: &[DVec3]) {
        assert_eq!(
            positions.len(),
            self.n_vertices,
            "refit with a different vertex count"
        );
        assert_eq!(faces.len(), self.tree.n_items(), "refit with other faces");
        self.tree.refit(|f| face_box(faces, positions, f));
    }

    /// Whether the closed segment `a`–`b` crosses any of `faces` (at `positions`) that does not
    /// contain vertex `skip` (pass `u32::MAX` to test all faces).
    pub fn segment_hits(
        &self,
        faces: &[[u32; 3]],
        positions: &[DVec3],
        a: DVec3,
        b: DVec3,
        skip: u32,
    ) -> bool {
        let d = b - a;
        self.tree.segment_query(a, b, |f| {
            let tri = faces[f as usize];
            if tri.contains(&skip) {
                return false;
            }
            let [p, q, r] = tri.map(|v| positions[v as usize]);
            segment_triangle(a, d, p, q, r)
        })
    }
}

/// Möller–Trumbore: does a + s·d, s ∈ [0, 1], meet triangle (p, q, r)?
#[inline]
fn segment_triangle(a: DVec3, d: DVec3, p: DVec3, q: DVec3, r: DVec3) -> bool {
    let e1 = q - p;
    let e2 = r - p;
    let h = d.cross(e2);
    let det = e1.dot(h);
    let scale = e1.length() * e2.length() * d.length();
    if det.abs() <= 1e-14 * scale {
        return false;
    }
    let f = 1.0 / det;
    let s = a - p;
    // A small tolerance on the barycentric coordinates so that a segment through a shared edge
    // or vertex is not missed by rounding on every adjacent face.
    const TOL: f64 = 1e-9;
    let u = f * s.dot(h);
    if !(-TOL..=1.0 + TOL).contains(&u) {
        return false;
    }
    let qv = s.cross(e1);
    let v = f * d.dot(qv);
    if v < -TOL || u + v > 1.0 + TOL {
        return false;
    }
    let t = f * e2.dot(qv);
    (0.0..=1.0).contains(&t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Mesh;
    use crate::shapes::{icosphere, torus};

    /// Brute force over all faces.
    fn brute(mesh: &Mesh, a: DVec3, b: DVec3, skip: u32) -> bool {
        (0..mesh.n_faces()).any(|f| {
            let tri = mesh.faces()[f];
            if tri.contains(&skip) {
                return false;
            }
            let [p, q, r] = mesh.triangle(f);
            segment_triangle(a, b - a, p, q, r)
        })
    }

    #[test]
    fn bvh_agrees_with_brute_force_before_and_after_refit() {
        let mut mesh = torus(10.0, 3.0, 24, 12, DVec3::new(1.0, 2.0, 3.0));
        let mut bvh = TriangleBvh::new(mesh.faces(), mesh.positions());
        let segs: Vec<(DVec3, DVec3)> = (0..400)
            .map(|i| {
                let t = i as f64;
                let a = DVec3::new(
                    (t * 0.37).sin() * 15.0,
                    (t * 0.71).cos() * 15.0,
                    (t * 0.13).sin() * 5.0,
                );
                let b = a + DVec3::new((t * 1.3).cos(), (t * 0.9).sin(), (t * 2.1).cos()) * 6.0;
                (a, b)
            })
            .collect();
        let mut hits = 0;
        for &(a, b) in &segs {
            let want = brute(&mesh, a, b, u32::MAX);
            hits += want as usize;
            assert_eq!(
                bvh.segment_hits(mesh.faces(), mesh.positions(), a, b, u32::MAX),
                want
            );
        }
        assert!(hits > 20 && hits < 380, "{hits}");
        // Deform (non-rigidly) and refit.
        let moved: Vec<DVec3> = mesh
            .positions()
            .iter()
            .map(|p| DVec3::new(p.x * 1.4, p.y * 0.8, p.z * 2.0 + 0.1 * p.x))
            .collect();
        mesh.set_positions(moved.clone()).unwrap();
        bvh.refit(mesh.faces(), &moved);
        for &(a, b) in &segs {
            assert_eq!(
                bvh.segment_hits(mesh.faces(), &moved, a, b, u32::MAX),
                brute(&mesh, a, b, u32::MAX)
            );
        }
    }

    #[test]
    fn normal_segments_of_a_sphere_miss_and_cross_the_hole_of_a_torus() {
        let s = icosphere(3, 5.0, DVec3::ZERO);
        let bvh = TriangleBvh::new(s.faces(), s.positions());
        let n = s.vertex_normals();
        let hits = |a, b, i| bvh.segment_hits(s.faces(), s.positions(), a, b, i);
        for (i, (p, nn)) in s.positions().iter().zip(&n).enumerate() {
            // Outward segments never cross a convex surface; inward ones reach the far side.
            assert!(!hits(*p + *nn * 0.1, *p + *nn * 4.0, i as u32));
            assert!(hits(*p - *nn * 0.1, *p - *nn * 11.0, i as u32));
        }
        // Torus: an outward normal on the inner equator points across the hole.
        let t = torus(10.0, 3.0, 32, 16, DVec3::ZERO);
        let bvh = TriangleBvh::new(t.faces(), t.positions());
        let hits = |a, b, i| bvh.segment_hits(t.faces(), t.positions(), a, b, i);
        let tn = t.vertex_normals();
        let inner = (0..t.n_vertices())
            .min_by(|&a, &b| {
                t.positions()[a]
                    .truncate()
                    .length()
                    .total_cmp(&t.positions()[b].truncate().length())
            })
            .unwrap();
        let (p, nn) = (t.positions()[inner], tn[inner]);
        assert!(!hits(p + nn * 0.1, p + nn * 5.0, inner as u32));
        assert!(hits(p + nn * 0.1, p + nn * 15.0, inner as u32));
    }
}
