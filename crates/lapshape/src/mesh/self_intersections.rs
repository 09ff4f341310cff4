//! Self-intersecting triangle pairs of a mesh.
//!
//! Narrow phase: the Guigue–Devillers triangle–triangle overlap test ("Fast and robust triangle–
//! triangle overlap test using orientation predicates", JGT 8(1), 2003), which decides everything
//! by signs of 3×3 (and, for coplanar triangles, 2×2) orientation determinants. Those signs are
//! computed exactly: a floating-point evaluation with Shewchuk's static error bound, and when that
//! cannot decide, an exact evaluation with floating-point expansions (error-free sums and
//! products). Triangles are closed sets, so touching counts as intersecting, and coplanar
//! overlapping triangles intersect.
//!
//! Broad phase: a median-split bounding-box tree over the faces, queried once per face in
//! parallel; the results are collected in face order, so the output is deterministic.
//!
//! Only faces that share no vertex index are tested (faces sharing a vertex always touch there).
//! Degenerate faces (exactly collinear corners, or a repeated index) are skipped: they have no
//! plane, and [`crate::mesh::checks::analyze`] reports them.

use glam::DVec3;
use rayon::prelude::*;

use super::Mesh;

// ---------------------------------------------------------------------------------------------
// Exact orientation predicates.

const EPS: f64 = f64::EPSILON * 0.5; // 2^-53, the unit roundoff
const O3D_ERRBOUND: f64 = (7.0 + 56.0 * EPS) * EPS;
const CCW_ERRBOUND: f64 = (3.0 + 16.0 * EPS) * EPS;

#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let x = a + b;
    let bv = x - a;
    let av = x - bv;
    (x, (a - av) + (b - bv))
}

#[inline]
fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let x = a * b;
    (x, a.mul_add(b, -x))
}

/// The sign (−1, 0, 1) of the exact sum of `terms`, by growing a non-overlapping expansion with
/// zero elimination (Shewchuk's Grow-Expansion); the sign is that of its largest component.
fn sign_of_exact_sum(terms: &[f64]) -> i8 {
    let mut e: Vec<f64> = Vec::with_capacity(terms.len());
    let mut h: Vec<f64> = Vec::with_capacity(terms.len());
    for &t in terms {
        h.clear();
        let mut q = t;
        for &ei in &e {
            let (s, err) = two_sum(q, ei);
            if err != 0.0 {
                h.push(err);
            }
            q = s;
        }
        if q != 0.0 {
            h.push(q);
        }
        std::mem::swap(&mut e, &mut h);
    }
    match e.last() {
        Some(&x) if x > 0.0 => 1,
        Some(&x) if x < 0.0 => -1,
        _ => 0,
    }
}

/// Sign of the determinant [a−d; b−d; c−d] = (a−d)·((b−d)×(c−d)), exact.
fn orient3d(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> i8 {
    let (ad, bd, cd) = (a - d, b - d, c - d);
    let bdxcdy = bd.x * cd.y;
    let cdxbdy = cd.x * bd.y;
    let cdxady = cd.x * ad.y;
    let adxcdy = ad.x * cd.y;
    let adxbdy = ad.x * bd.y;
    let bdxady = bd.x * ad.y;
    let det = ad.z * (bdxcdy - cdxbdy) + bd.z * (cdxady - adxcdy) + cd.z * (adxbdy - bdxady);
    let permanent = (bdxcdy.abs() + cdxbdy.abs()) * ad.z.abs()
        + (cdxady.abs() + adxcdy.abs()) * bd.z.abs()
        + (adxbdy.abs() + bdxady.abs()) * cd.z.abs();
    let bound = O3D_ERRBOUND * permanent;
    if det > bound {
        return 1;
    }
    if -det > bound {
        return -1;
    }
    if permanent == 0.0 {
        return 0;
    }
    orient3d_exact(a, b, c, d)
}

fn diff2(a: DVec3, b: DVec3) -> [[f64; 2]; 3] {
    let (x, y, z) = (two_sum(a.x, -b.x), two_sum(a.y, -b.y), two_sum(a.z, -b.z));
    [[x.0, x.1], [y.0, y.1], [z.0, z.1]]
}

fn orient3d_exact(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> i8 {
    let u = diff2(a, d);
    let v = diff2(b, d);
    let w = diff2(c, d);
    // det = Σ sign(σ) u_σ0 v_σ1 w_σ2 over the permutations σ of (x, y, z).
    const PERMS: [(usize, usize, usize, f64); 6] = [
        (0, 1, 2, 1.0),
        (1, 2, 0, 1.0),
        (2, 0, 1, 1.0),
        (0, 2, 1, -1.0),
        (1, 0, 2, -1.0),
        (2, 1, 0, -1.0),
    ];
    let mut terms = Vec::with_capacity(6 * 8 * 4);
    for &(i, j, k, s) in &PERMS {
        for &ui in &u[i] {
            for &vj in &v[j] {
                let (p, pe) = two_prod(ui, vj);
                for &wk in &w[k] {
                    let (x, xe) = two_prod(p, wk);
                    let (y, ye) = two_prod(pe, wk);
                    terms.extend_from_slice(&[s * x, s * xe, s * y, s * ye]);
                }
            }
        }
    }
    sign_of_exact_sum(&terms)
}

/// Sign of (a−c)×(b−c) in 2D (positive when a, b, c turn counter-clockwise), exact.
fn orient2d(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> i8 {
    let l = (a[0] - c[0]) * (b[1] - c[1]);
    let r = (a[1] - c[1]) * (b[0] - c[0]);
    let det = l - r;
    let bound = CCW_ERRBOUND * (l.abs() + r.abs());
    if det > bound {
        return 1;
    }
    if -det > bound {
        return -1;
    }
    if l == 0.0 && r == 0.0 {
        return 0;
    }
    let d = |p: f64, q: f64| {
        let (x, e) = two_sum(p, -q);
        [x, e]
    };
    let (acx, acy, bcx, bcy) = (d(a[0], c[0]), d(a[1], c[1]), d(b[0], c[0]), d(b[1], c[1]));
    let mut terms = Vec::with_capacity(16);
    for &p in &acx {
        for &q in &bcy {
            let (x, e) = two_prod(p, q);
            terms.extend_from_slice(&[x, e]);
        }
    }
    for &p in &acy {
        for &q in &bcx {
            let (x, e) = two_prod(p, q);
            terms.extend_from_slice(&[-x, -e]);
        }
    }
    sign_of_exact_sum(&terms)
}

/// Whether the corners of a triangle are exactly collinear (zero area).
pub fn is_degenerate_triangle(t: &[DVec3; 3]) -> bool {
    let proj = |p: DVec3, i: usize, j: usize| [p[i], p[j]];
    [(0, 1), (1, 2), (2, 0)]
        .iter()
        .all(|&(i, j)| orient2d(proj(t[0], i, j), proj(t[1], i, j), proj(t[2], i, j)) == 0)
}

// ---------------------------------------------------------------------------------------------
// Guigue–Devillers triangle–triangle test.

/// Whether two closed triangles intersect (share at least one point), decided exactly. Both
/// triangles must be non-degenerate ([`is_degenerate_triangle`] false); for a degenerate one the
/// answer is unspecified.
pub fn triangles_intersect(t1: &[DVec3; 3], t2: &[DVec3; 3]) -> bool {
    let [p1, q1, r1] = *t1;
    let [p2, q2, r2] = *t2;
    let dp1 = orient3d(p2, q2, p1, r2);
    let dq1 = orient3d(p2, q2, q1, r2);
    let dr1 = orient3d(p2, q2, r1, r2);
    if dp1 * dq1 > 0 && dp1 * dr1 > 0 {
        return false;
    }
    let dp2 = orient3d(p1, q1, p2, r1);
    let dq2 = orient3d(p1, q1, q2, r1);
    let dr2 = orient3d(p1, q1, r2, r1);
    if dp2 * dq2 > 0 && dp2 * dr2 > 0 {
        return false;
    }
    let g = |a: [DVec3; 3], b: [DVec3; 3], d: [i8; 3]| tri_tri_3d(a, b, d, t1, t2);
    if dp1 > 0 {
        if dq1 > 0 {
            g([r1, p1, q1], [p2, r2, q2], [dp2, dr2, dq2])
        } else if dr1 > 0 {
            g([q1, r1, p1], [p2, r2, q2], [dp2, dr2, dq2])
        } else {
            g([p1, q1, r1], [p2, q2, r2], [dp2, dq2, dr2])
        }
    } else if dp1 < 0 {
        if dq1 < 0 {
            g([r1, p1, q1], [p2, q2, r2], [dp2, dq2, dr2])
        } else if dr1 < 0 {
            g([q1, r1, p1], [p2, q2, r2], [dp2, dq2, dr2])
        } else {
            g([p1, q1, r1], [p2, r2, q2], [dp2, dr2, dq2])
        }
    } else if dq1 < 0 {
        if dr1 >= 0 {
            g([q1, r1, p1], [p2, r2, q2], [dp2, dr2, dq2])
        } else {
            g([p1, q1, r1], [p2, q2, r2], [dp2, dq2, dr2])
        }
    } else if dq1 > 0 {
        if dr1 > 0 {
            g([p1, q1, r1], [p2, r2, q2], [dp2, dr2, dq2])
        } else {
            g([q1, r1, p1], [p2, q2, r2], [dp2, dq2, dr2])
        }
    } else if dr1 > 0 {
        g([r1, p1, q1], [p2, q2, r2], [dp2, dq2, dr2])
    } else if dr1 < 0 {
        g([r1, p1, q1], [p2, r2, q2], [dp2, dr2, dq2])
    } else {
        coplanar_intersect(t1, t2)
    }
}

/// Second stage of Guigue–Devillers: `a[0]` is alone on its side of the plane of `b`; permute `b`
/// so that `b[0]` is alone on its side of the plane of `a`, then compare the intervals.
fn tri_tri_3d(a: [DVec3; 3], b: [DVec3; 3], d: [i8; 3], t1: &[DVec3; 3], t2: &[DVec3; 3]) -> bool {
    let [p1, q1, r1] = a;
    let [p2, q2, r2] = b;
    let [dp2, dq2, dr2] = d;
    let c = check_min_max;
    if dp2 > 0 {
        if dq2 > 0 {
            c([p1, r1, q1], [r2, p2, q2])
        } else if dr2 > 0 {
            c([p1, r1, q1], [q2, r2, p2])
        } else {
            c([p1, q1, r1], [p2, q2, r2])
        }
    } else if dp2 < 0 {
        if dq2 < 0 {
            c([p1, q1, r1], [r2, p2, q2])
        } else if dr2 < 0 {
            c([p1, q1, r1], [q2, r2, p2])
        } else {
            c([p1, r1, q1], [p2, q2, r2])
        }
    } else if dq2 < 0 {
        if dr2 >= 0 {
            c([p1, r1, q1], [q2, r2, p2])
        } else {
            c([p1, q1, r1], [p2, q2, r2])
        }
    } else if dq2 > 0 {
        if dr2 > 0 {
            c([p1, r1, q1], [p2, q2, r2])
        } else {
            c([p1, q1, r1], [q2, r2, p2])
        }
    } else if dr2 > 0 {
        c([p1, q1, r1], [r2, p2, q2])
    } else if dr2 < 0 {
        c([p1, r1, q1], [r2, p2, q2])
    } else {
        coplanar_intersect(t1, t2)
    }
}

/// The interval overlap test on the line of intersection of the two planes, by two orientations.
fn check_min_max(a: [DVec3; 3], b: [DVec3; 3]) -> bool {
    let [p1, q1, r1] = a;
    let [p2, q2, r2] = b;
    if orient3d(p2, p1, q2, q1) > 0 {
        return false;
    }
    orient3d(p2, r1, r2, p1) <= 0
}

/// Overlap of two coplanar triangles: project onto the coordinate plane most nearly parallel to
/// theirs (exact: it drops one coordinate) and test in 2D.
fn coplanar_intersect(t1: &[DVec3; 3], t2: &[DVec3; 3]) -> bool {
    let n = (t1[1] - t1[0]).cross(t1[2] - t1[0]).abs();
    let (i, j) = if n.x >= n.y && n.x >= n.z {
        (1, 2)
    } else if n.y >= n.z {
        (2, 0)
    } else {
        (0, 1)
    };
    let pr = |t: &[DVec3; 3]| t.map(|p| [p[i], p[j]]);
    triangles_intersect_2d(&pr(t1), &pr(t2))
}

fn on_segment_bbox(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> bool {
    a[0].min(b[0]) <= p[0]
        && p[0] <= a[0].max(b[0])
        && a[1].min(b[1]) <= p[1]
        && p[1] <= a[1].max(b[1])
}

/// Closed segments [a, b] and [c, d] share a point.
fn segments_intersect_2d(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    let d1 = orient2d(c, d, a);
    let d2 = orient2d(c, d, b);
    let d3 = orient2d(a, b, c);
    let d4 = orient2d(a, b, d);
    if d1 * d2 < 0 && d3 * d4 < 0 {
        return true;
    }
    (d1 == 0 && on_segment_bbox(c, d, a))
        || (d2 == 0 && on_segment_bbox(c, d, b))
        || (d3 == 0 && on_segment_bbox(a, b, c))
        || (d4 == 0 && on_segment_bbox(a, b, d))
}

/// `p` lies in the closed non-degenerate triangle `t`.
fn point_in_triangle_2d(t: &[[f64; 2]; 3], p: [f64; 2]) -> bool {
    let s0 = orient2d(t[0], t[1], p);
    let s1 = orient2d(t[1], t[2], p);
    let s2 = orient2d(t[2], t[0], p);
    (s0 >= 0 && s1 >= 0 && s2 >= 0) || (s0 <= 0 && s1 <= 0 && s2 <= 0)
}

fn triangles_intersect_2d(a: &[[f64; 2]; 3], b: &[[f64; 2]; 3]) -> bool {
    for i in 0..3 {
        for j in 0..3 {
            if segments_intersect_2d(a[i], a[(i + 1) % 3], b[j], b[(j + 1) % 3]) {
                return true;
            }
        }
    }
    point_in_triangle_2d(a, b[0]) || point_in_triangle_2d(b, a[0])
}

// ---------------------------------------------------------------------------------------------
// Broad phase: a median-split bounding-box tree.

const LEAF_SIZE: usize = 4;

#[derive(Debug, Clone, Copy)]
struct Aabb {
    lo: DVec3,
    hi: DVec3,
}

impl Aabb {
    fn of(t: &[DVec3; 3]) -> Self {
        Aabb {
            lo: t[0].min(t[1]).min(t[2]),
            hi: t[0].max(t[1]).max(t[2]),
        }
    }
    fn union(self, o: Aabb) -> Aabb {
        Aabb {
            lo: self.lo.min(o.lo),
            hi: self.hi.max(o.hi),
        }
    }
    /// Closed boxes overlap (touching counts).
    fn overlaps(&self, o: &Aabb) -> bool {
        self.lo.cmple(o.hi).all() && o.lo.cmple(self.hi).all()
    }
}

#[derive(Debug, Clone, Copy)]
enum Node {
    Leaf { bbox: Aabb, start: u32, end: u32 },
    Inner { bbox: Aabb, left: u32, right: u32 },
}

impl Node {
    fn bbox(&self) -> &Aabb {
        match self {
            Node::Leaf { bbox, .. } | Node::Inner { bbox, .. } => bbox,
        }
    }
}

struct Tree {
    nodes: Vec<Node>,
    /// Face indices, permuted so each leaf covers a contiguous range.
    order: Vec<u32>,
}

impl Tree {
    fn build(boxes: &[Aabb], items: Vec<u32>) -> Tree {
        let mut tree = Tree {
            nodes: Vec::new(),
            order: items,
        };
        if !tree.order.is_empty() {
            let n = tree.order.len();
            tree.build_range(boxes, 0, n);
        }
        tree
    }

    fn build_range(&mut self, boxes: &[Aabb], start: usize, end: usize) -> u32 {
        let slice = &mut self.order[start..end];
        let bbox = slice
            .iter()
            .map(|&f| boxes[f as usize])
            .reduce(Aabb::union)
            .expect("non-empty range");
        let id = self.nodes.len() as u32;
        if end - start <= LEAF_SIZE {
            self.nodes.push(Node::Leaf {
                bbox,
                start: start as u32,
                end: end as u32,
            });
            return id;
        }
        // Split at the median centroid along the widest axis of the centroids.
        let centre = |f: u32| boxes[f as usize].lo + boxes[f as usize].hi;
        let (clo, chi) = slice.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), &f| (lo.min(centre(f)), hi.max(centre(f))),
        );
        let ext = chi - clo;
        let axis = if ext.x >= ext.y && ext.x >= ext.z {
            0
        } else if ext.y >= ext.z {
            1
        } else {
            2
        };
        let mid = slice.len() / 2;
        slice.select_nth_unstable_by(mid, |&a, &b| {
            centre(a)[axis].total_cmp(&centre(b)[axis]).then(a.cmp(&b))
        });
        // Placeholder replaced once the children exist.
        self.nodes.push(Node::Leaf {
            bbox,
            start: 0,
            end: 0,
        });
        let left = self.build_range(boxes, start, start + mid);
        let right = self.build_range(boxes, start + mid, end);
        self.nodes[id as usize] = Node::Inner { bbox, left, right };
        id
    }

    /// Calls `visit` for every item whose box overlaps `q`.
    fn query(&self, boxes: &[Aabb], q: &Aabb, mut visit: impl FnMut(u32)) {
        if self.nodes.is_empty() {
            return;
        }
        let mut stack: Vec<u32> = vec![0];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            if !node.bbox().overlaps(q) {
                continue;
            }
            match *node {
                Node::Leaf { start, end, .. } => {
                    for &f in &self.order[start as usize..end as usize] {
                        if boxes[f as usize].overlaps(q) {
                            visit(f);
                        }
                    }
                }
                Node::Inner { left, right, .. } => {
                    stack.push(right);
                    stack.push(left);
                }
            }
        }
    }
}

fn share_vertex(a: &[u32; 3], b: &[u32; 3]) -> bool {
    a.iter().any(|v| b.contains(v))
}

/// Whether face `f` takes part in the test: no repeated index and not exactly collinear.
fn testable(mesh: &Mesh, f: usize) -> bool {
    let [a, b, c] = mesh.faces()[f];
    a != b && b != c && a != c && !is_degenerate_triangle(&mesh.triangle(f))
}

/// All pairs `[f, g]` (f < g, sorted lexicographically) of faces that share no vertex index and
/// intersect (touching counts), decided exactly. Degenerate faces are skipped (see the module
/// documentation).
pub fn self_intersecting_pairs(mesh: &Mesh) -> Vec<[u32; 2]> {
    pairs_of(mesh.faces(), mesh.positions())
}

/// [`self_intersecting_pairs`] of the triangles `faces` over `positions` (indices in range).
pub fn pairs_of(faces: &[[u32; 3]], positions: &[DVec3]) -> Vec<[u32; 2]> {
    let nf = faces.len();
    let tri = |f: usize| {
        let [a, b, c] = faces[f];
        [
            positions[a as usize],
            positions[b as usize],
            positions[c as usize],
        ]
    };
    let tris: Vec<[DVec3; 3]> = (0..nf).map(tri).collect();
    let boxes: Vec<Aabb> = tris.iter().map(Aabb::of).collect();
    let ok: Vec<bool> = (0..nf)
        .into_par_iter()
        .map(|f| {
            let [a, b, c] = faces[f];
            a != b && b != c && a != c && !is_degenerate_triangle(&tris[f])
        })
        .collect();
    let items: Vec<u32> = (0..nf as u32).filter(|&f| ok[f as usize]).collect();
    let tree = Tree::build(&boxes, items.clone());
    let per_face: Vec<Vec<u32>> = items
        .par_iter()
        .map(|&f| {
            let mut hits = Vec::new();
            let fi = f as usize;
            tree.query(&boxes, &boxes[fi], |g| {
                let gi = g as usize;
                if g > f
                    && !share_vertex(&faces[fi], &faces[gi])
                    && triangles_intersect(&tris[fi], &tris[gi])
                {
                    hits.push(g);
                }
            });
            hits.sort_unstable();
            hits
        })
        .collect();
    items
        .iter()
        .zip(per_face)
        .flat_map(|(&f, hits)| hits.into_iter().map(move |g| [f, g]))
        .collect()
}

/// Number of self-intersecting face pairs, `self_intersecting_pairs(mesh).len()`.
pub fn count_self_intersections(mesh: &Mesh) -> usize {
    self_intersecting_pairs(mesh).len()
}

/// The same pairs as [`self_intersecting_pairs`] by testing every face pair (O(F²)); a reference
/// for tests and tiny meshes.
pub fn self_intersecting_pairs_brute_force(mesh: &Mesh) -> Vec<[u32; 2]> {
    let nf = mesh.n_faces();
    let faces = mesh.faces();
    let ok: Vec<bool> = (0..nf).map(|f| testable(mesh, f)).collect();
    let mut out = Vec::new();
    for f in 0..nf {
        if !ok[f] {
            continue;
        }
        for g in f + 1..nf {
            if ok[g]
                && !share_vertex(&faces[f], &faces[g])
                && triangles_intersect(&mesh.triangle(f), &mesh.triangle(g))
            {
                out.push([f as u32, g as u32]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_orientation_decides_near_degenerate_cases() {
        // Points on integer multiples of 2^-30 offset by 10^6: exactly representable, but their
        // f64 determinants round, so the exact stage decides.
        let s = 2f64.powi(-30);
        let p = [
            DVec3::new(1.0, 2.0, 3.0) * s + DVec3::splat(1e6),
            DVec3::new(4.0, 5.0, 6.0) * s + DVec3::splat(1e6),
            DVec3::new(7.0, 8.0, 10.0) * s + DVec3::splat(1e6),
        ];
        // q = p1 + p2 − p0 is exactly coplanar with them.
        let q = DVec3::new(10.0, 11.0, 13.0) * s + DVec3::splat(1e6);
        assert_eq!(orient3d(p[0], p[1], p[2], q), 0);
        let q_up = q + DVec3::new(s, 0.0, 0.0); // the plane normal is (1, −1, 0)
        assert_ne!(orient3d(p[0], p[1], p[2], q_up), 0);
        assert_eq!(
            orient3d(p[0], p[1], p[2], q_up),
            -orient3d(p[1], p[0], p[2], q_up)
        );
        assert_eq!(orient2d([0.0, 0.0], [1.0, 0.0], [0.5, 1e-300]), 1);
        assert_eq!(orient2d([0.0, 0.0], [1.0, 0.0], [0.5, 0.0]), 0);
    }

    #[test]
    fn coplanar_and_touching_triangles() {
        let t = [DVec3::ZERO, DVec3::X, DVec3::Y];
        // Shares only a corner point (as a position, not an index).
        let u = [
            DVec3::X,
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(1.0, 1.0, 0.0),
        ];
        assert!(triangles_intersect(&t, &u));
        // Coplanar, disjoint.
        let v = [
            DVec3::new(2.0, 2.0, 0.0),
            DVec3::new(3.0, 2.0, 0.0),
            DVec3::new(2.0, 3.0, 0.0),
        ];
        assert!(!triangles_intersect(&t, &v));
        // Coplanar, one inside the other.
        let w = [
            DVec3::new(0.1, 0.1, 0.0),
            DVec3::new(0.2, 0.1, 0.0),
            DVec3::new(0.1, 0.2, 0.0),
        ];
        assert!(triangles_intersect(&t, &w) && triangles_intersect(&w, &t));
        // Piercing, and just missing.
        let pierce = [
            DVec3::new(0.2, 0.2, -1.0),
            DVec3::new(0.2, 0.2, 1.0),
            DVec3::new(5.0, 5.0, 0.5),
        ];
        assert!(triangles_intersect(&t, &pierce));
        let miss = pierce.map(|p| p + DVec3::new(0.7, 0.7, 0.0));
        assert!(!triangles_intersect(&t, &miss));
        // Vertex touching the interior from above.
        let touch = [
            DVec3::new(0.25, 0.25, 0.0),
            DVec3::new(0.25, 0.25, 1.0),
            DVec3::new(1.25, 0.25, 1.0),
        ];
        assert!(triangles_intersect(&t, &touch) && triangles_intersect(&touch, &t));
        assert!(is_degenerate_triangle(&[
            DVec3::ZERO,
            DVec3::X,
            DVec3::X * 3.0
        ]));
        assert!(!is_degenerate_triangle(&t));
    }
}
