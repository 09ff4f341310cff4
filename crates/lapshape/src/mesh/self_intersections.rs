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

use std::sync::atomic::{AtomicU8, Ordering};

use glam::DVec3;
use rayon::prelude::*;

use super::Mesh;
use crate::error::{Error, ErrorKind, Result};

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

/// Overlap of two coplanar triangles: project onto a coordinate plane (exact: it drops one
/// coordinate) in which `t1` is not degenerate — by the exact orientation, trying first the plane
/// most nearly parallel to theirs by the floating-point normal — and test in 2D. (The rounded
/// normal alone can pick a plane the triangles' plane is perpendicular to when `t1` is nearly
/// collinear, where both project to segments on one line and the 2D test says they overlap.)
/// The projection is then injective on their common plane, so the 2D answer is the 3D one.
fn coplanar_intersect(t1: &[DVec3; 3], t2: &[DVec3; 3]) -> bool {
    let n = (t1[1] - t1[0]).cross(t1[2] - t1[0]).abs();
    let first = if n.x >= n.y && n.x >= n.z {
        0
    } else if n.y >= n.z {
        1
    } else {
        2
    };
    const PLANES: [(usize, usize); 3] = [(1, 2), (2, 0), (0, 1)];
    for k in 0..3 {
        let (i, j) = PLANES[(first + k) % 3];
        let pr = |t: &[DVec3; 3]| t.map(|p| [p[i], p[j]]);
        let a = pr(t1);
        if orient2d(a[0], a[1], a[2]) != 0 {
            return triangles_intersect_2d(&a, &pr(t2));
        }
    }
    // `t1` is degenerate: the answer is unspecified (see `triangles_intersect`).
    false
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

#[derive(Debug, Clone)]
struct Tree {
    nodes: Vec<Node>,
    /// Face indices, permuted so each leaf covers a contiguous range.
    order: Vec<u32>,
}

impl Tree {
    fn build(boxes: &[Aabb], items: Vec<u32>) -> Tree {
        let mut tree = Tree {
            nodes: Vec::with_capacity(2 * items.len() / LEAF_SIZE + 1),
            order: items,
        };
        if !tree.order.is_empty() {
            // Twice the box centres (the split key), once per item.
            let centres: Vec<DVec3> = boxes.iter().map(|b| b.lo + b.hi).collect();
            let n = tree.order.len();
            tree.build_range(boxes, &centres, 0, n);
        }
        tree
    }

    fn build_range(&mut self, boxes: &[Aabb], centres: &[DVec3], start: usize, end: usize) -> u32 {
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
        let centre = |f: u32| centres[f as usize];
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
        let left = self.build_range(boxes, centres, start, start + mid);
        let right = self.build_range(boxes, centres, start + mid, end);
        self.nodes[id as usize] = Node::Inner { bbox, left, right };
        id
    }

    /// Recomputes every node's box from the items' `boxes` (same structure): the tree stays
    /// exact for queries, only looser when the boxes moved a lot.
    fn refit(&mut self, box_of: impl Fn(u32) -> Aabb) {
        // Children come after their parent in `nodes`.
        for n in (0..self.nodes.len()).rev() {
            let bbox = match self.nodes[n] {
                Node::Leaf { start, end, .. } => self.order[start as usize..end as usize]
                    .iter()
                    .map(|&f| box_of(f))
                    .reduce(Aabb::union),
                Node::Inner { left, right, .. } => Some(
                    self.nodes[left as usize]
                        .bbox()
                        .union(*self.nodes[right as usize].bbox()),
                ),
            };
            if let Some(b) = bbox {
                match &mut self.nodes[n] {
                    Node::Leaf { bbox, .. } | Node::Inner { bbox, .. } => *bbox = b,
                }
            }
        }
    }

    /// Calls `visit` for every item whose box overlaps `q`.
    fn query(&self, box_of: impl Fn(u32) -> Aabb, q: &Aabb, mut visit: impl FnMut(u32)) {
        if self.nodes.is_empty() || !self.nodes[0].bbox().overlaps(q) {
            return;
        }
        // Median splits halve every range, so the depth is at most 33 for u32 items; a node is
        // pushed only when its box overlaps `q`.
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            match self.nodes[stack[sp] as usize] {
                Node::Leaf { start, end, .. } => {
                    for &f in &self.order[start as usize..end as usize] {
                        if box_of(f).overlaps(q) {
                            visit(f);
                        }
                    }
                }
                Node::Inner { left, right, .. } => {
                    for child in [right, left] {
                        if self.nodes[child as usize].bbox().overlaps(q) {
                            stack[sp] = child;
                            sp += 1;
                        }
                    }
                }
            }
        }
    }
}

fn share_vertex(a: &[u32; 3], b: &[u32; 3]) -> bool {
    a.iter().any(|v| b.contains(v))
}

/// Whether `face` has three distinct vertex indices (else it is never tested).
fn distinct(face: [u32; 3]) -> bool {
    let [a, b, c] = face;
    a != b && b != c && a != c
}

/// Whether `face`, with corners `tri`, takes part in the test: no repeated index and not exactly
/// collinear.
fn testable(face: [u32; 3], tri: &[DVec3; 3]) -> bool {
    distinct(face) && !is_degenerate_triangle(tri)
}

/// The corners of face `f` of `faces` at `positions`.
fn triangle_of(faces: &[[u32; 3]], positions: &[DVec3], f: usize) -> [DVec3; 3] {
    faces[f].map(|v| positions[v as usize])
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
    let tris: Vec<[DVec3; 3]> = (0..nf).map(|f| triangle_of(faces, positions, f)).collect();
    let boxes: Vec<Aabb> = tris.iter().map(Aabb::of).collect();
    let ok: Vec<bool> = (0..nf)
        .into_par_iter()
        .map(|f| testable(faces[f], &tris[f]))
        .collect();
    let items: Vec<u32> = (0..nf as u32).filter(|&f| ok[f as usize]).collect();
    let tree = Tree::build(&boxes, items.clone());
    let per_face: Vec<Vec<u32>> = items
        .par_iter()
        .map(|&f| {
            let mut hits = Vec::new();
            let fi = f as usize;
            tree.query(
                |g| boxes[g as usize],
                &boxes[fi],
                |g| {
                    let gi = g as usize;
                    if g > f
                        && !share_vertex(&faces[fi], &faces[gi])
                        && triangles_intersect(&tris[fi], &tris[gi])
                    {
                        hits.push(g);
                    }
                },
            );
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
    let ok: Vec<bool> = (0..nf)
        .map(|f| testable(faces[f], &mesh.triangle(f)))
        .collect();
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

// ---------------------------------------------------------------------------------------------
// Incremental checker: a Verlet (skin) candidate list, updated where vertices leave their boxes.

/// Faces per parallel work item of the checker.
const CHUNK: usize = 256;

/// Counters of a [`SelfIntersectionCache`] since it was created.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CacheStats {
    /// Calls of [`SelfIntersectionCache::pairs`].
    pub calls: usize,
    /// Calls that rebuilt the whole candidate list (the first call always does).
    pub rebuilds: usize,
    /// Calls that updated the candidates of the faces of the vertices that left their boxes.
    pub updates: usize,
    /// Faces whose candidates were recomputed by those updates, in total.
    pub updated_faces: usize,
    /// Calls answered by the full recomputation [`pairs_of`] (non-finite positions).
    pub fallbacks: usize,
    /// Candidate pairs in the list now.
    pub candidates: usize,
    /// Exact triangle–triangle tests run, over all calls.
    pub narrow_tests: usize,
}

/// The candidate list of a [`SelfIntersectionCache`].
///
/// Invariant, for the vertex boxes B_v = [`lo`, `hi`] and the face boxes G_f (the union of the
/// boxes of f's vertices, computed when needed): every pair of faces sharing no vertex, both with three
/// distinct indices, whose boxes G overlap is in `rows` (`rows` may hold more). While every
/// vertex is inside its box, a face's current box (the min/max of its corners, exact) lies
/// inside G_f, so every pair of faces whose current boxes overlap — every pair that can
/// intersect — is in `rows`.
#[derive(Debug, Clone)]
struct Skin {
    /// Per vertex: its box `[lo, hi]`, its position at the last rebuild or update ± `margin`
    /// (contains that position: rounding is monotone, `p − m ≤ p ≤ p + m`).
    lo: Vec<DVec3>,
    hi: Vec<DVec3>,
    /// A tree over the boxes G_f of the faces with distinct indices, refitted after updates.
    tree: Tree,
    /// Per face f: its candidate partners g > f, ascending.
    rows: Vec<Vec<u32>>,
    margin: f64,
    /// Faces updated since the tree was built (a refitted tree loosens; rebuild after F).
    updated_since_build: usize,
}

/// An exact self-intersection test for a mesh whose faces are fixed and whose vertices move a
/// little between calls (the fit's fold check), returning for every call exactly the pairs of
/// [`pairs_of`] on the same positions.
///
/// It keeps a Verlet-style candidate list: every vertex has a box (its position when the box was
/// made, grown by a margin m = `skin` × mean edge length at the last rebuild), every face the
/// union of its vertices' boxes, and the list holds all pairs of faces sharing no vertex whose
/// such boxes overlap. At a call, a vertex outside its box (compared exactly) gets a new box
/// around its new position and the candidates of its faces are recomputed against the refitted
/// tree of face boxes (the whole list is rebuilt when more than a quarter of the vertices left
/// their boxes, or when the updates since the last rebuild touched more faces than the mesh has).
/// Then every vertex is in its box, so every pair whose current boxes overlap is a candidate, and
/// only candidates get [`pairs_of`]'s box test, degeneracy test and exact triangle test. A
/// candidate whose six corners are bitwise those of the previous call keeps its previous answer
/// (the fit's hold stage changes only the positions near the offending faces). Only the speed
/// depends on the state: the result is that of the full search for every call, so position sets
/// may be tested and discarded in any order.
#[derive(Debug, Clone)]
pub struct SelfIntersectionCache {
    faces: Vec<[u32; 3]>,
    n_vertices: usize,
    /// Per vertex, in CSR form: the faces using it.
    vf_start: Vec<u32>,
    vf: Vec<u32>,
    skin: f64,
    list: Option<Skin>,
    /// The positions of the last call and its pairs: a pair of faces whose six corners are
    /// bitwise the same has the same answer.
    last: Option<(Vec<DVec3>, Vec<[u32; 2]>)>,
    stats: CacheStats,
}

impl SelfIntersectionCache {
    /// The default margin, in mean edge lengths.
    pub const DEFAULT_SKIN: f64 = 0.25;

    /// A checker for the triangles `faces` over `n_vertices` vertices, with the default margin.
    /// Errors (InvalidMesh) when a face index is out of range.
    pub fn new(faces: &[[u32; 3]], n_vertices: usize) -> Result<Self> {
        Self::with_skin(faces, n_vertices, Self::DEFAULT_SKIN)
    }

    /// [`SelfIntersectionCache::new`] with the margin `skin` in mean edge lengths (finite, ≥ 0;
    /// 0 updates whenever a vertex moves). The margin changes only the speed, never the result.
    pub fn with_skin(faces: &[[u32; 3]], n_vertices: usize, skin: f64) -> Result<Self> {
        if !(skin.is_finite() && skin >= 0.0) {
            return Err(Error::new(
                ErrorKind::InvalidInput,
                format!("the self-intersection skin must be finite and ≥ 0, got {skin}"),
            ));
        }
        if let Some((f, face)) = faces
            .iter()
            .enumerate()
            .find(|(_, face)| face.iter().any(|&v| v as usize >= n_vertices))
        {
            return Err(Error::new(
                ErrorKind::InvalidMesh,
                format!(
                    "face {f} {face:?} indexes a vertex outside the {n_vertices} vertices of the \
                     mesh"
                ),
            ));
        }
        if faces.len() >= u32::MAX as usize / 3 {
            return Err(Error::new(
                ErrorKind::TooLarge,
                format!(
                    "{} faces are too many for the self-intersection checker",
                    faces.len()
                ),
            ));
        }
        let mut vf_start = vec![0u32; n_vertices + 1];
        for face in faces {
            for &v in face {
                vf_start[v as usize + 1] += 1;
            }
        }
        for v in 0..n_vertices {
            vf_start[v + 1] += vf_start[v];
        }
        let mut fill = vf_start.clone();
        let mut vf = vec![0u32; 3 * faces.len()];
        for (f, face) in faces.iter().enumerate() {
            for &v in face {
                vf[fill[v as usize] as usize] = f as u32;
                fill[v as usize] += 1;
            }
        }
        Ok(SelfIntersectionCache {
            faces: faces.to_vec(),
            n_vertices,
            vf_start,
            vf,
            skin,
            list: None,
            last: None,
            stats: CacheStats::default(),
        })
    }

    /// The counters so far.
    pub fn stats(&self) -> CacheStats {
        self.stats
    }

    /// Exactly [`pairs_of`]`(faces, positions)`: the self-intersecting pairs `[f, g]`, f < g,
    /// sorted. Errors (InvalidInput) when `positions` does not have one entry per vertex.
    pub fn pairs(&mut self, positions: &[DVec3]) -> Result<Vec<[u32; 2]>> {
        if positions.len() != self.n_vertices {
            return Err(Error::new(
                ErrorKind::InvalidInput,
                format!(
                    "the self-intersection checker was made for {} vertices, got {} positions",
                    self.n_vertices,
                    positions.len()
                ),
            ));
        }
        self.stats.calls += 1;
        if !positions.iter().all(|p| p.is_finite()) {
            // No margin is meaningful; the full test decides.
            self.stats.fallbacks += 1;
            self.list = None;
            self.last = None;
            self.stats.candidates = 0;
            return Ok(pairs_of(&self.faces, positions));
        }
        let out: Vec<u32> = match &self.list {
            None => Vec::new(),
            Some(l) => (0..self.n_vertices as u32)
                .into_par_iter()
                .filter(|&v| {
                    let (p, i) = (positions[v as usize], v as usize);
                    !(p.cmpge(l.lo[i]).all() && p.cmple(l.hi[i]).all())
                })
                .collect(),
        };
        let rebuild = match &self.list {
            None => true,
            Some(l) => 4 * out.len() > self.n_vertices || l.updated_since_build > self.faces.len(),
        };
        if rebuild {
            self.rebuild(positions);
        } else if !out.is_empty() {
            self.update(positions, &out);
        }
        Ok(self.query(positions))
    }

    /// The triangle of face `f` at `positions`.
    fn tri(&self, positions: &[DVec3], f: usize) -> [DVec3; 3] {
        triangle_of(&self.faces, positions, f)
    }

    /// Whether face `f` has three distinct indices (else it is never tested).
    fn distinct(&self, f: usize) -> bool {
        distinct(self.faces[f])
    }

    /// The union of the boxes of face `f`'s vertices.
    fn grown_box(&self, lo: &[DVec3], hi: &[DVec3], f: usize) -> Aabb {
        let [a, b, c] = self.faces[f].map(|v| v as usize);
        Aabb {
            lo: lo[a].min(lo[b]).min(lo[c]),
            hi: hi[a].max(hi[b]).max(hi[c]),
        }
    }

    /// The candidates `(min, max)` of face `f` (with distinct indices) in the tree of `list`:
    /// partners with distinct indices sharing no vertex whose grown boxes overlap `f`'s, all of
    /// them (`all_partners`) or only those with a larger index.
    fn candidates_of(&self, list: &Skin, f: u32, all_partners: bool, out: &mut Vec<(u32, u32)>) {
        let fi = f as usize;
        let q = self.grown_box(&list.lo, &list.hi, fi);
        let box_of = |g: u32| self.grown_box(&list.lo, &list.hi, g as usize);
        list.tree.query(box_of, &q, |g| {
            if g != f
                && (all_partners || g > f)
                && !share_vertex(&self.faces[fi], &self.faces[g as usize])
            {
                out.push((f.min(g), f.max(g)));
            }
        });
    }

    /// Rebuilds the whole list at `positions` (the new anchor).
    fn rebuild(&mut self, positions: &[DVec3]) {
        self.stats.rebuilds += 1;
        self.list = None;
        let nf = self.faces.len();
        let margin = self.skin * mean_edge_length(&self.faces, positions);
        let margin = if margin.is_finite() { margin } else { 0.0 };
        let lo: Vec<DVec3> = positions.iter().map(|&p| p - margin).collect();
        let hi: Vec<DVec3> = positions.iter().map(|&p| p + margin).collect();
        let grown: Vec<Aabb> = (0..nf).map(|f| self.grown_box(&lo, &hi, f)).collect();
        let items: Vec<u32> = (0..nf as u32)
            .filter(|&f| self.distinct(f as usize))
            .collect();
        let tree = Tree::build(&grown, items);
        drop(grown);
        let mut list = Skin {
            lo,
            hi,
            tree,
            rows: Vec::new(),
            margin,
            updated_since_build: 0,
        };
        let mut rows: Vec<Vec<u32>> = (0..nf as u32)
            .into_par_iter()
            .map_init(Vec::new, |found, f| {
                if !self.distinct(f as usize) {
                    return Vec::new();
                }
                found.clear();
                self.candidates_of(&list, f, false, found);
                let mut row: Vec<u32> = found.iter().map(|&(_, g)| g).collect();
                row.sort_unstable();
                row
            })
            .collect();
        rows.shrink_to_fit();
        self.stats.candidates = rows.iter().map(Vec::len).sum();
        list.rows = rows;
        self.list = Some(list);
    }

    /// Moves the vertices `out` (outside their boxes) to `positions`: new anchors and boxes, and
    /// the candidates of every face using one of them.
    fn update(&mut self, positions: &[DVec3], out: &[u32]) {
        self.stats.updates += 1;
        let Some(mut list) = self.list.take() else {
            return;
        };
        let m = list.margin;
        for &v in out {
            let v = v as usize;
            list.lo[v] = positions[v] - m;
            list.hi[v] = positions[v] + m;
        }
        let mut touched: Vec<u32> = out
            .iter()
            .flat_map(|&v| {
                let v = v as usize;
                self.vf[self.vf_start[v] as usize..self.vf_start[v + 1] as usize]
                    .iter()
                    .copied()
            })
            .filter(|&f| self.distinct(f as usize))
            .collect();
        touched.sort_unstable();
        touched.dedup();
        list.tree
            .refit(|f| self.grown_box(&list.lo, &list.hi, f as usize));
        list.updated_since_build += touched.len();
        self.stats.updated_faces += touched.len();
        // The new rows of the touched faces (all partners g > f), and the pairs (g, f) with an
        // untouched g < f, which belong in g's row.
        let is_touched = |g: u32| touched.binary_search(&g).is_ok();
        type Part = (Vec<(u32, Vec<u32>)>, Vec<(u32, u32)>);
        let parts: Vec<Part> = touched
            .par_chunks(CHUNK)
            .map(|chunk| {
                let (mut rows, mut inserts) = (Vec::with_capacity(chunk.len()), Vec::new());
                let mut found = Vec::new();
                for &f in chunk {
                    found.clear();
                    self.candidates_of(&list, f, true, &mut found);
                    let mut row: Vec<u32> = found
                        .iter()
                        .filter(|&&(lo, _)| lo == f)
                        .map(|&(_, hi)| hi)
                        .collect();
                    row.sort_unstable();
                    inserts.extend(
                        found
                            .iter()
                            .filter(|&&(lo, _)| lo != f && !is_touched(lo))
                            .copied(),
                    );
                    rows.push((f, row));
                }
                (rows, inserts)
            })
            .collect();
        // Touched rows are replaced, untouched ones only get insertions: the result does not
        // depend on the order.
        for (rows, inserts) in parts {
            for (f, row) in rows {
                self.stats.candidates -= list.rows[f as usize].len();
                self.stats.candidates += row.len();
                list.rows[f as usize] = row;
            }
            for (g, f) in inserts {
                let row = &mut list.rows[g as usize];
                if let Err(k) = row.binary_search(&f) {
                    row.insert(k, f);
                    self.stats.candidates += 1;
                }
            }
        }
        self.list = Some(list);
    }

    /// The pairs at `positions`, every vertex inside its box.
    fn query(&mut self, positions: &[DVec3]) -> Vec<[u32; 2]> {
        let Some(list) = self.list.as_ref() else {
            return Vec::new();
        };
        let faces = &self.faces;
        let nf = faces.len();
        let boxes: Vec<Aabb> = (0..nf)
            .into_par_iter()
            .map(|f| Aabb::of(&self.tri(positions, f)))
            .collect();
        // Faces with a corner that moved (bitwise) since the last call; a pair of unmoved faces
        // keeps its answer.
        let changed: Vec<bool> = match &self.last {
            None => vec![true; nf],
            Some((prev, _)) => {
                let moved: Vec<bool> = positions
                    .par_iter()
                    .zip(prev)
                    .map(|(p, q)| p.to_array().map(f64::to_bits) != q.to_array().map(f64::to_bits))
                    .collect();
                faces
                    .par_iter()
                    .map(|f| f.iter().any(|&v| moved[v as usize]))
                    .collect()
            }
        };
        // Whether a face is tested, as in `pairs_of`; computed when first needed.
        // 0: not known yet, 1: tested, 2: not (racing threads store the same value).
        let ok: Vec<AtomicU8> = (0..nf).map(|_| AtomicU8::new(0)).collect();
        let is_ok = |f: usize| match ok[f].load(Ordering::Relaxed) {
            0 => {
                let t = testable(self.faces[f], &self.tri(positions, f));
                ok[f].store(if t { 1 } else { 2 }, Ordering::Relaxed);
                t
            }
            k => k == 1,
        };
        let parts: Vec<(Vec<[u32; 2]>, usize)> = list
            .rows
            .par_chunks(CHUNK)
            .enumerate()
            .map(|(c, rows)| {
                let (mut hits, mut narrow) = (Vec::new(), 0usize);
                for (k, row) in rows.iter().enumerate() {
                    let fi = c * CHUNK + k;
                    let cf = changed[fi];
                    for &g in row {
                        let gi = g as usize;
                        if (cf || changed[gi])
                            && boxes[fi].overlaps(&boxes[gi])
                            && is_ok(fi)
                            && is_ok(gi)
                        {
                            narrow += 1;
                            let (t1, t2) = (self.tri(positions, fi), self.tri(positions, gi));
                            if triangles_intersect(&t1, &t2) {
                                hits.push([fi as u32, g]);
                            }
                        }
                    }
                }
                (hits, narrow)
            })
            .collect();
        let mut hits = Vec::new();
        for (h, narrow) in parts {
            hits.extend_from_slice(&h);
            self.stats.narrow_tests += narrow;
        }
        if let Some((_, prev_hits)) = &self.last {
            let kept = prev_hits
                .iter()
                .filter(|[f, g]| !changed[*f as usize] && !changed[*g as usize]);
            if kept.clone().next().is_some() {
                hits.extend(kept);
                hits.sort_unstable();
            }
        }
        self.last = Some((positions.to_vec(), hits.clone()));
        hits
    }
}

/// The mean length of the faces' edges (each interior edge counted once per face); 0 without
/// faces.
fn mean_edge_length(faces: &[[u32; 3]], positions: &[DVec3]) -> f64 {
    if faces.is_empty() {
        return 0.0;
    }
    let sum: f64 = faces
        .iter()
        .map(|&[a, b, c]| {
            let (a, b, c) = (
                positions[a as usize],
                positions[b as usize],
                positions[c as usize],
            );
            a.distance(b) + b.distance(c) + c.distance(a)
        })
        .sum();
    sum / (3 * faces.len()) as f64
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
        // Coplanar (z equal), disjoint (x ranges apart), the first nearly but not exactly
        // collinear: its rounded normal once picked the (y, z) plane, where both are segments.
        let nearly = [
            DVec3::new(
                -1.0906707959404045,
                -2.9813415918808084,
                -0.45626831837616166,
            ),
            DVec3::new(
                0.021865840811918613,
                -4.093878228633131,
                -0.45626831837616166,
            ),
            DVec3::new(
                -0.25626831837616215,
                -3.8157440694450506,
                -0.45626831837616166,
            ),
        ];
        let apart = [
            DVec3::new(
                1.1344024775642416,
                -2.9813415918808084,
                -0.45626831837616166,
            ),
            DVec3::new(0.8562683183761609, -1.868804955128485, -0.45626831837616166),
            DVec3::new(
                2.2469391143165645,
                -2.9813415918808084,
                -0.45626831837616166,
            ),
        ];
        assert!(!is_degenerate_triangle(&nearly));
        assert!(!triangles_intersect(&nearly, &apart));
        assert!(!triangles_intersect(&apart, &nearly));
        assert!(is_degenerate_triangle(&[
            DVec3::ZERO,
            DVec3::X,
            DVec3::X * 3.0
        ]));
        assert!(!is_degenerate_triangle(&t));
    }
    /// Where the time of [`pairs_of`] goes at 20k vertices, and the checker's costs on a smooth
    /// random motion (`cargo test -p lapshape --lib profile_pairs_of -- --ignored --nocapture`).
    #[test]
    #[ignore = "timing probe"]
    fn profile_pairs_of() {
        use std::time::Instant;
        let mesh = crate::fixtures::phantom::c2(20000);
        let (faces, positions) = (mesh.faces(), mesh.positions());
        let nf = faces.len();
        for _ in 0..3 {
            let t = Instant::now();
            let tris: Vec<[DVec3; 3]> = (0..nf).map(|f| mesh.triangle(f)).collect();
            let boxes: Vec<Aabb> = tris.iter().map(Aabb::of).collect();
            let ok: Vec<bool> = (0..nf).map(|f| testable(faces[f], &tris[f])).collect();
            let t_geom = t.elapsed().as_secs_f64();
            let items: Vec<u32> = (0..nf as u32).filter(|&f| ok[f as usize]).collect();
            let t = Instant::now();
            let tree = Tree::build(&boxes, items.clone());
            let t_build = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let mut cand = Vec::new();
            for &f in &items {
                tree.query(
                    |g| boxes[g as usize],
                    &boxes[f as usize],
                    |g| {
                        if g > f && !share_vertex(&faces[f as usize], &faces[g as usize]) {
                            cand.push([f, g]);
                        }
                    },
                );
            }
            let t_query = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let hits = cand
                .iter()
                .filter(|[f, g]| triangles_intersect(&tris[*f as usize], &tris[*g as usize]))
                .count();
            let t_narrow = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let all = pairs_of(faces, positions);
            let t_all = t.elapsed().as_secs_f64();
            println!(
                "{nf} faces: geometry {:.1} ms, build {:.1} ms, queries {:.1} ms ({} candidates), \
                 narrow {:.1} ms ({hits} hits); pairs_of (parallel) {:.1} ms ({} pairs)",
                t_geom * 1e3,
                t_build * 1e3,
                t_query * 1e3,
                cand.len(),
                t_narrow * 1e3,
                t_all * 1e3,
                all.len()
            );
        }
        let e = mean_edge_length(faces, positions);
        // Local moves: every k-th vertex by 0.6 edges.
        for k in [20usize, 200] {
            let mut cache = SelfIntersectionCache::new(faces, positions.len()).unwrap();
            let t = Instant::now();
            cache.pairs(positions).unwrap();
            let t_build = t.elapsed().as_secs_f64();
            let q: Vec<DVec3> = positions
                .iter()
                .enumerate()
                .map(|(i, &p)| {
                    if i % k == 0 {
                        p + DVec3::new(0.6, -0.3, 0.2) * e
                    } else {
                        p
                    }
                })
                .collect();
            let t = Instant::now();
            let a = cache.pairs(&q).unwrap();
            let t_update = t.elapsed().as_secs_f64();
            let t = Instant::now();
            cache.pairs(&q).unwrap();
            let t_query = t.elapsed().as_secs_f64();
            assert_eq!(a, pairs_of(faces, &q));
            println!(
                "every {k}th vertex: build {:.1} ms, update + query {:.1} ms, query {:.1} ms; {:?}",
                t_build * 1e3,
                t_update * 1e3,
                t_query * 1e3,
                cache.stats()
            );
        }
        // A smooth motion: every vertex moves along a fixed random-ish field, step by step.
        for skin in [0.25, 0.5, 1.0] {
            let mut cache = SelfIntersectionCache::with_skin(faces, positions.len(), skin).unwrap();
            let (mut t_cache, mut t_full, mut t_rebuild) = (0.0, 0.0, 0.0);
            for step in 0..20 {
                let amp = e * 0.05 * step as f64;
                let q: Vec<DVec3> = positions
                    .iter()
                    .map(|&p| {
                        p + DVec3::new(
                            (p.y * 0.7).sin(),
                            (p.z * 0.5 + 1.0).sin(),
                            (p.x * 0.6 + 2.0).cos(),
                        ) * amp
                    })
                    .collect();
                let t = Instant::now();
                let r0 = cache.stats().rebuilds;
                let a = cache.pairs(&q).unwrap();
                let dt = t.elapsed().as_secs_f64();
                t_cache += dt;
                if cache.stats().rebuilds > r0 {
                    t_rebuild += dt;
                }
                let t = Instant::now();
                let b = pairs_of(faces, &q);
                t_full += t.elapsed().as_secs_f64();
                assert_eq!(a, b);
            }
            println!(
                "skin {skin}: cache {:.1} ms (rebuilds {:.1} ms), full {:.1} ms over 20 calls; {:?}",
                t_cache * 1e3,
                t_rebuild * 1e3,
                t_full * 1e3,
                cache.stats()
            );
        }
    }
}
