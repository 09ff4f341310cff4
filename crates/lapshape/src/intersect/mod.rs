//! Segment–mesh intersection guard (Section II.B): before the external reference cᵢ is applied,
//! the segment from vᵢ + nᵢ t_sampling to vᵢ + nᵢ t_boundary (in the direction the boundary was
//! found) is tested against the current mesh; if it crosses the mesh, cᵢ is dropped for this
//! iteration. This stops vertices from being pulled across a hole or a thin gap to the opposite
//! side of the object, which would make the surface self-intersect.
//!
//! [`TriangleBvh`] is a compact bounding-volume hierarchy over the faces. Its tree is built once
//! from the template (median splits on face centroids); when the vertices move only the boxes are
//! recomputed bottom-up ([`TriangleBvh::refit`]), which keeps queries exact because every box
//! contains its faces at the current positions (single-precision bounds rounded outward).

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

use glam::DVec3;

use crate::mesh::self_intersections::{f32_down_of, f32_up_of};

/// A node in 32 bytes: its box in single precision rounded outward (so it contains the exact
/// box of its faces and the slab test stays conservative), and either a leaf's face range or an
/// inner node's right child (the left child is always the next node).
#[derive(Debug, Clone, Copy)]
struct Node {
    lo: [f32; 3],
    hi: [f32; 3],
    /// A leaf: the first of its faces in `order`; an inner node: the index of its right child.
    start_or_right: u32,
    /// A leaf: its face count (> 0); an inner node: 0.
    count: u32,
}

impl Node {
    fn lo(&self) -> DVec3 {
        DVec3::new(self.lo[0] as f64, self.lo[1] as f64, self.lo[2] as f64)
    }
    fn hi(&self) -> DVec3 {
        DVec3::new(self.hi[0] as f64, self.hi[1] as f64, self.hi[2] as f64)
    }
}

/// Faces per leaf at most. Eight keeps the tree (#F / 3 nodes of 32 bytes) small at the cost of
/// a few more triangle tests per visited leaf.
const LEAF_SIZE: usize = 8;

/// A refittable BVH over the triangles of a mesh. It holds only the tree (≈ 11 bytes per face);
/// the faces and positions are passed to each call and must be those it was built for (same
/// faces, positions of the last [`TriangleBvh::refit`]).
#[derive(Debug, Clone)]
pub struct TriangleBvh {
    nodes: Vec<Node>,
    /// Face indices in leaf order.
    order: Vec<u32>,
    n_vertices: usize,
}

/// The number of nodes [`build`] makes for `count` faces.
fn node_count(count: usize) -> usize {
    if count <= LEAF_SIZE {
        1
    } else {
        1 + node_count(count / 2) + node_count(count - count / 2)
    }
}

impl TriangleBvh {
    /// Build the tree over `faces` at `positions`.
    pub fn new(faces: &[[u32; 3]], positions: &[DVec3]) -> TriangleBvh {
        let centroids: Vec<DVec3> = faces
            .iter()
            .map(|f| {
                (positions[f[0] as usize] + positions[f[1] as usize] + positions[f[2] as usize])
                    / 3.0
            })
            .collect();
        let mut order: Vec<u32> = (0..faces.len() as u32).collect();
        let mut nodes = Vec::new();
        if !faces.is_empty() {
            nodes.reserve_exact(node_count(faces.len()));
            build(&mut nodes, &mut order, &centroids, 0, faces.len());
        }
        let mut bvh = TriangleBvh {
            nodes,
            order,
            n_vertices: positions.len(),
        };
        bvh.refit(faces, positions);
        bvh
    }

    /// Refit every box to the vertices at `positions` (same faces and vertex count as at build).
    pub fn refit(&mut self, faces: &[[u32; 3]], positions: &[DVec3]) {
        assert_eq!(
            positions.len(),
            self.n_vertices,
            "refit with a different vertex count"
        );
        assert_eq!(faces.len(), self.order.len(), "refit with other faces");
        // Children are always created after their parent, so a reverse sweep is bottom-up.
        for ni in (0..self.nodes.len()).rev() {
            let nd = self.nodes[ni];
            let (lo, hi) = if nd.count > 0 {
                let mut lo = DVec3::splat(f64::INFINITY);
                let mut hi = DVec3::splat(f64::NEG_INFINITY);
                let range = nd.start_or_right as usize..(nd.start_or_right + nd.count) as usize;
                for &f in &self.order[range] {
                    for &v in &faces[f as usize] {
                        let p = positions[v as usize];
                        lo = lo.min(p);
                        hi = hi.max(p);
                    }
                }
                (lo.to_array().map(f32_down_of), hi.to_array().map(f32_up_of))
            } else {
                let (l, r) = (self.nodes[ni + 1], self.nodes[nd.start_or_right as usize]);
                (
                    std::array::from_fn(|k| l.lo[k].min(r.lo[k])),
                    std::array::from_fn(|k| l.hi[k].max(r.hi[k])),
                )
            };
            self.nodes[ni].lo = lo;
            self.nodes[ni].hi = hi;
        }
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
        if self.nodes.is_empty() {
            return false;
        }
        let d = b - a;
        let inv = DVec3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
        let hits_box = |ni: u32| {
            let nd = &self.nodes[ni as usize];
            segment_box(a, inv, nd.lo(), nd.hi())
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
                let range = nd.start_or_right as usize..(nd.start_or_right + nd.count) as usize;
                for &f in &self.order[range] {
                    let tri = faces[f as usize];
                    if tri.contains(&skip) {
                        continue;
                    }
                    let [p, q, r] = tri.map(|v| positions[v as usize]);
                    if segment_triangle(a, d, p, q, r) {
                        return true;
                    }
                }
            } else {
                let (left, right) = (ni + 1, nd.start_or_right);
                match (hits_box(left), hits_box(right)) {
                    (true, true) => {
                        stack[top] = right;
                        top += 1;
                        ni = left;
                        continue;
                    }
                    (true, false) => {
                        ni = left;
                        continue;
                    }
                    (false, true) => {
                        ni = right;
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
        lo: [0.0; 3],
        hi: [0.0; 3],
        start_or_right: start as u32,
        count: 0,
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
    debug_assert_eq!(l, idx + 1, "the left child follows its parent");
    let r = build(nodes, order, cent, start + mid, end);
    nodes[idx as usize].start_or_right = r;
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
    use crate::mesh::Mesh;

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
    fn node_count_matches_the_built_tree() {
        for nf in [1usize, 7, 8, 9, 17, 100, 1000, 4097] {
            let mesh = torus(10.0, 3.0, nf.max(3), 3, DVec3::ZERO);
            let bvh = TriangleBvh::new(&mesh.faces()[..nf.min(mesh.n_faces())], mesh.positions());
            assert_eq!(bvh.nodes.len(), node_count(nf.min(mesh.n_faces())));
            assert_eq!(bvh.nodes.capacity(), bvh.nodes.len());
        }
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
