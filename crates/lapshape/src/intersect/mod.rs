//! Segment–mesh intersection guard (Section II.B): before the external reference cᵢ is applied,
//! the segment from vᵢ + nᵢ t_sampling to vᵢ + nᵢ t_boundary (in the direction the boundary was
//! found) is tested against the current mesh; if it crosses the mesh, cᵢ is dropped for this
//! iteration. This stops vertices from being pulled across a hole or a thin gap to the opposite
//! side of the object, which would make the surface self-intersect.
//!
//! [`TriangleBvh`] is a compact bounding-volume hierarchy over the faces. Its tree is built once
//! from the template (median splits on face centroids); when the vertices move only the boxes are
//! recomputed bottom-up ([`TriangleBvh::refit`]), which keeps queries exact because every box is
//! the true bound of its faces at the current positions.

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

use glam::DVec3;
use rayon::prelude::*;

use crate::mesh::Mesh;

#[derive(Debug, Clone, Copy)]
struct Node {
    lo: DVec3,
    hi: DVec3,
    /// A leaf (count > 0) holds faces `order[start..start+count]`; an inner node (count == 0)
    /// has children `left` and `right`.
    start: u32,
    count: u32,
    left: u32,
    right: u32,
}

const LEAF_SIZE: usize = 4;

/// A refittable BVH over the triangles of a mesh.
#[derive(Debug, Clone)]
pub struct TriangleBvh {
    nodes: Vec<Node>,
    /// Face indices in leaf order.
    order: Vec<u32>,
    faces: Vec<[u32; 3]>,
    positions: Vec<DVec3>,
}

impl TriangleBvh {
    /// Build the tree over `mesh`'s faces at its current positions.
    pub fn new(mesh: &Mesh) -> TriangleBvh {
        let faces = mesh.faces().to_vec();
        let positions = mesh.positions().to_vec();
        let centroids: Vec<DVec3> = faces
            .iter()
            .map(|f| {
                (positions[f[0] as usize] + positions[f[1] as usize] + positions[f[2] as usize])
                    / 3.0
            })
            .collect();
        let mut order: Vec<u32> = (0..faces.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * faces.len() / LEAF_SIZE + 1);
        if !faces.is_empty() {
            build(&mut nodes, &mut order, &centroids, 0, faces.len());
        }
        let mut bvh = TriangleBvh {
            nodes,
            order,
            faces,
            positions,
        };
        bvh.refit_boxes();
        bvh
    }

    /// Move the vertices to `positions` (same count and faces as at build) and refit every box.
    pub fn refit(&mut self, positions: &[DVec3]) {
        assert_eq!(
            positions.len(),
            self.positions.len(),
            "refit with a different vertex count"
        );
        self.positions.copy_from_slice(positions);
        self.refit_boxes();
    }

    fn refit_boxes(&mut self) {
        // Children are always created after their parent, so a reverse sweep is bottom-up.
        for ni in (0..self.nodes.len()).rev() {
            let nd = self.nodes[ni];
            let (lo, hi) = if nd.count > 0 {
                let mut lo = DVec3::splat(f64::INFINITY);
                let mut hi = DVec3::splat(f64::NEG_INFINITY);
                for &f in &self.order[nd.start as usize..(nd.start + nd.count) as usize] {
                    for &v in &self.faces[f as usize] {
                        let p = self.positions[v as usize];
                        lo = lo.min(p);
                        hi = hi.max(p);
                    }
                }
                (lo, hi)
            } else {
                let (l, r) = (self.nodes[nd.left as usize], self.nodes[nd.right as usize]);
                (l.lo.min(r.lo), l.hi.max(r.hi))
            };
            self.nodes[ni].lo = lo;
            self.nodes[ni].hi = hi;
        }
    }

    /// Whether the closed segment `a`–`b` crosses any face that does not contain vertex `skip`
    /// (pass `u32::MAX` to test all faces).
    pub fn segment_hits(&self, a: DVec3, b: DVec3, skip: u32) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        let d = b - a;
        let inv = DVec3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
        let hits_box = |ni: u32| {
            let nd = &self.nodes[ni as usize];
            segment_box(a, inv, nd.lo, nd.hi)
        };
        if !hits_box(0) {
            return false;
        }
        // Depth-first, testing both children's boxes before descending, so only nodes whose box
        // the segment meets are visited. The tree is balanced (median splits halve the face
        // count), so its depth is at most log2(#F) + 1 and a fixed stack of 64 always suffices.
        let mut stack = [0u32; 64];
        let mut top = 0usize;
        let mut ni = 0u32;
        loop {
            let nd = &self.nodes[ni as usize];
            if nd.count > 0 {
                for &f in &self.order[nd.start as usize..(nd.start + nd.count) as usize] {
                    let tri = self.faces[f as usize];
                    if tri.contains(&skip) {
                        continue;
                    }
                    let [p, q, r] = tri.map(|v| self.positions[v as usize]);
                    if segment_triangle(a, d, p, q, r) {
                        return true;
                    }
                }
            } else {
                match (hits_box(nd.left), hits_box(nd.right)) {
                    (true, true) => {
                        stack[top] = nd.right;
                        top += 1;
                        ni = nd.left;
                        continue;
                    }
                    (true, false) => {
                        ni = nd.left;
                        continue;
                    }
                    (false, true) => {
                        ni = nd.right;
                        continue;
                    }
                    (false, false) => {}
                }
            }
            if top == 0 {
                return false;
            }
            top -= 1;
            ni = stack[top];
        }
    }

    /// Test many segments in parallel; results in input order.
    pub fn segments_hit(&self, segments: &[(DVec3, DVec3, u32)]) -> Vec<bool> {
        segments
            .par_iter()
            .map(|&(a, b, s)| self.segment_hits(a, b, s))
            .collect()
    }
}

fn build(
    nodes: &mut Vec<Node>,
    order: &mut [u32],
    cent: &[DVec3],
    start: usize,
    end: usize,
) -> u32 {
    let idx = nodes.len() as u32;
    nodes.push(Node {
        lo: DVec3::ZERO,
        hi: DVec3::ZERO,
        start: start as u32,
        count: 0,
        left: 0,
        right: 0,
    });
    let count = end - start;
    if count <= LEAF_SIZE {
        nodes[idx as usize].count = count as u32;
        return idx;
    }
    let slice = &mut order[start..end];
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for &f in slice.iter() {
        lo = lo.min(cent[f as usize]);
        hi = hi.max(cent[f as usize]);
    }
    let ext = hi - lo;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = count / 2;
    slice.select_nth_unstable_by(mid, |&x, &y| {
        cent[x as usize][axis]
            .total_cmp(&cent[y as usize][axis])
            .then(x.cmp(&y))
    });
    let l = build(nodes, order, cent, start, start + mid);
    let r = build(nodes, order, cent, start + mid, end);
    nodes[idx as usize].left = l;
    nodes[idx as usize].right = r;
    idx
}

/// Slab test of the segment a + s·d, s ∈ [0, 1], against a box.
#[inline]
fn segment_box(a: DVec3, inv: DVec3, lo: DVec3, hi: DVec3) -> bool {
    let mut t0 = 0.0f64;
    let mut t1 = 1.0f64;
    for k in 0..3 {
        let (o, i) = (a[k], inv[k]);
        if i.is_infinite() {
            if o < lo[k] || o > hi[k] {
                return false;
            }
            continue;
        }
        let (mut ta, mut tb) = ((lo[k] - o) * i, (hi[k] - o) * i);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        t0 = t0.max(ta);
        t1 = t1.min(tb);
        if t0 > t1 {
            return false;
        }
    }
    true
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
    use crate::fixtures::{icosphere, torus};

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
        let mut bvh = TriangleBvh::new(&mesh);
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
            assert_eq!(bvh.segment_hits(a, b, u32::MAX), want);
        }
        assert!(hits > 20 && hits < 380, "{hits}");
        // Deform (non-rigidly) and refit.
        let moved: Vec<DVec3> = mesh
            .positions()
            .iter()
            .map(|p| DVec3::new(p.x * 1.4, p.y * 0.8, p.z * 2.0 + 0.1 * p.x))
            .collect();
        mesh.set_positions(moved.clone()).unwrap();
        bvh.refit(&moved);
        for &(a, b) in &segs {
            assert_eq!(
                bvh.segment_hits(a, b, u32::MAX),
                brute(&mesh, a, b, u32::MAX)
            );
        }
    }

    #[test]
    fn normal_segments_of_a_sphere_miss_and_cross_the_hole_of_a_torus() {
        let s = icosphere(3, 5.0, DVec3::ZERO);
        let bvh = TriangleBvh::new(&s);
        let n = s.vertex_normals();
        for (i, (p, nn)) in s.positions().iter().zip(&n).enumerate() {
            // Outward segments never cross a convex surface; inward ones reach the far side.
            assert!(!bvh.segment_hits(*p + *nn * 0.1, *p + *nn * 4.0, i as u32));
            assert!(bvh.segment_hits(*p - *nn * 0.1, *p - *nn * 11.0, i as u32));
        }
        // Torus: an outward normal on the inner equator points across the hole.
        let t = torus(10.0, 3.0, 32, 16, DVec3::ZERO);
        let bvh = TriangleBvh::new(&t);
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
        assert!(!bvh.segment_hits(p + nn * 0.1, p + nn * 5.0, inner as u32));
        assert!(bvh.segment_hits(p + nn * 0.1, p + nn * 15.0, inner as u32));
    }
}
