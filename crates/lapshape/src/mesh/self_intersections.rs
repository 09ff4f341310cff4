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
// Broad phase: a median-split bounding-box tree with single-precision boxes.

/// Most items in a leaf of the tree (a range is split while it has more). 4, 8 and 16 query at
/// the same speed at 20k vertices; 16 has the fewest nodes (at most F / 4).
const LEAF_SIZE: usize = 16;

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
    /// Closed boxes overlap (touching counts).
    fn overlaps(&self, o: &Aabb) -> bool {
        self.lo.cmple(o.hi).all() && o.lo.cmple(self.hi).all()
    }
}

/// The next `f32` above `x` (`x` itself for +∞ and NaN); `f32::next_up` needs Rust 1.86.
fn f32_up(x: f32) -> f32 {
    if x.is_nan() || x == f32::INFINITY {
        x
    } else if x == 0.0 {
        f32::from_bits(1)
    } else if x > 0.0 {
        f32::from_bits(x.to_bits() + 1)
    } else {
        f32::from_bits(x.to_bits() - 1)
    }
}

/// The largest `f32` ≤ `x` (−∞ for NaN: a bound that excludes nothing).
pub(crate) fn f32_down_of(x: f64) -> f32 {
    if x.is_nan() {
        return f32::NEG_INFINITY;
    }
    let y = x as f32;
    if f64::from(y) > x {
        -f32_up(-y)
    } else {
        y
    }
}

/// The smallest `f32` ≥ `x` (+∞ for NaN).
pub(crate) fn f32_up_of(x: f64) -> f32 {
    -f32_down_of(-x)
}

/// A closed box with single-precision bounds; built from double-precision ones by rounding
/// outward, so it contains them (overlap tests on such boxes are conservative).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Box32 {
    lo: [f32; 3],
    hi: [f32; 3],
}

impl Box32 {
    /// The smallest box with `f32` bounds containing `[lo, hi]` (a NaN bound becomes infinite).
    fn outward(lo: DVec3, hi: DVec3) -> Box32 {
        Box32 {
            lo: lo.to_array().map(f32_down_of),
            hi: hi.to_array().map(f32_up_of),
        }
    }
    fn union(self, o: Box32) -> Box32 {
        Box32 {
            lo: [0, 1, 2].map(|k| self.lo[k].min(o.lo[k])),
            hi: [0, 1, 2].map(|k| self.hi[k].max(o.hi[k])),
        }
    }
    /// Closed boxes overlap (touching counts), compared exactly.
    #[inline]
    fn overlaps(&self, o: &Box32) -> bool {
        (self.lo[0] <= o.hi[0])
            & (o.lo[0] <= self.hi[0])
            & (self.lo[1] <= o.hi[1])
            & (o.lo[1] <= self.hi[1])
            & (self.lo[2] <= o.hi[2])
            & (o.lo[2] <= self.hi[2])
    }
    /// `p` lies in the closed box, compared exactly (in double precision).
    fn contains(&self, p: DVec3) -> bool {
        (0..3).all(|k| f64::from(self.lo[k]) <= p[k] && p[k] <= f64::from(self.hi[k]))
    }
    /// Twice the centre (a split key; may overflow to ±∞ or be NaN, compared by `total_cmp`).
    fn centre2(&self) -> [f32; 3] {
        [0, 1, 2].map(|k| self.lo[k] + self.hi[k])
    }
}

/// Marks a leaf in [`Node::a`].
const LEAF: u32 = 1 << 31;

/// A node of the tree (32 bytes): a leaf (`a` = [`LEAF`] | start, `b` = end: the items
/// `order[start..end]`) or an inner node (its left child is the next node, `a` its right child).
#[derive(Debug, Clone, Copy)]
struct Node {
    bbox: Box32,
    a: u32,
    b: u32,
}

#[derive(Debug, Clone)]
struct Tree {
    /// In pre-order: children come after their parent.
    nodes: Vec<Node>,
    /// The items, permuted so each leaf covers a contiguous range.
    order: Vec<u32>,
}

/// The number of nodes of a tree over `n` > 0 items (the splits depend only on the sizes).
fn node_count(n: usize) -> usize {
    if n <= LEAF_SIZE {
        1
    } else {
        1 + node_count(n / 2) + node_count(n - n / 2)
    }
}

impl Tree {
    /// The tree over `items` (< 2^31 of them), whose boxes are `box_of(item)`.
    fn build(box_of: impl Fn(u32) -> Box32, items: Vec<u32>) -> Tree {
        let n = items.len();
        let mut tree = Tree {
            nodes: Vec::with_capacity(if n == 0 { 0 } else { node_count(n) }),
            order: items,
        };
        if n > 0 {
            // The split key of every item, indexed by item.
            let top = tree.order.iter().max().map_or(0, |&m| m as usize + 1);
            let mut centres = vec![[0f32; 3]; top];
            for &f in &tree.order {
                centres[f as usize] = box_of(f).centre2();
            }
            tree.build_range(&box_of, &centres, 0, n);
            debug_assert_eq!(tree.nodes.len(), tree.nodes.capacity());
        }
        tree
    }

    fn build_range(
        &mut self,
        box_of: &impl Fn(u32) -> Box32,
        centres: &[[f32; 3]],
        start: usize,
        end: usize,
    ) -> u32 {
        let id = self.nodes.len() as u32;
        let slice = &mut self.order[start..end];
        if end - start <= LEAF_SIZE {
            let bbox = slice
                .iter()
                .map(|&f| box_of(f))
                .reduce(Box32::union)
                .expect("non-empty range");
            self.nodes.push(Node {
                bbox,
                a: LEAF | start as u32,
                b: end as u32,
            });
            return id;
        }
        // Split at the median centroid along the widest axis of the centroids.
        let centre = |f: u32| centres[f as usize];
        let (clo, chi) = slice.iter().fold(
            ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]),
            |(lo, hi), &f| {
                let c = centre(f);
                (
                    [0, 1, 2].map(|k| lo[k].min(c[k])),
                    [0, 1, 2].map(|k| hi[k].max(c[k])),
                )
            },
        );
        let ext = [0, 1, 2].map(|k| chi[k] - clo[k]);
        let axis = if ext[0] >= ext[1] && ext[0] >= ext[2] {
            0
        } else if ext[1] >= ext[2] {
            1
        } else {
            2
        };
        let mid = slice.len() / 2;
        slice.select_nth_unstable_by(mid, |&a, &b| {
            centre(a)[axis].total_cmp(&centre(b)[axis]).then(a.cmp(&b))
        });
        // Placeholder replaced once the children exist.
        self.nodes.push(Node {
            bbox: Box32 {
                lo: [0.0; 3],
                hi: [0.0; 3],
            },
            a: 0,
            b: 0,
        });
        let left = self.build_range(box_of, centres, start, start + mid);
        debug_assert_eq!(left, id + 1);
        let right = self.build_range(box_of, centres, start + mid, end);
        let bbox = self.nodes[left as usize]
            .bbox
            .union(self.nodes[right as usize].bbox);
        self.nodes[id as usize] = Node {
            bbox,
            a: right,
            b: 0,
        };
        id
    }

    /// Recomputes every node's box from the items' boxes `box_of` (same structure): the tree
    /// stays exact for queries, only looser when the boxes moved a lot.
    fn refit(&mut self, box_of: impl Fn(u32) -> Box32) {
        for n in (0..self.nodes.len()).rev() {
            let Node { a, b, .. } = self.nodes[n];
            let bbox = if a & LEAF != 0 {
                self.order[(a & !LEAF) as usize..b as usize]
                    .iter()
                    .map(|&f| box_of(f))
                    .reduce(Box32::union)
                    .expect("non-empty leaf")
            } else {
                self.nodes[n + 1].bbox.union(self.nodes[a as usize].bbox)
            };
            self.nodes[n].bbox = bbox;
        }
    }

    /// Calls `visit` for every item of every leaf whose box overlaps `q` (a superset of the
    /// items whose boxes overlap `q`: the caller tests each).
    fn query(&self, q: &Box32, mut visit: impl FnMut(u32)) {
        if self.nodes.is_empty() || !self.nodes[0].bbox.overlaps(q) {
            return;
        }
        // Median splits halve every range, so the depth is at most 33 for u32 items; a node is
        // pushed only when its box overlaps `q`.
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let id = stack[sp] as usize;
            let Node { a, b, .. } = self.nodes[id];
            if a & LEAF != 0 {
                for &f in &self.order[(a & !LEAF) as usize..b as usize] {
                    visit(f);
                }
            } else {
                for child in [a, id as u32 + 1] {
                    if self.nodes[child as usize].bbox.overlaps(q) {
                        stack[sp] = child;
                        sp += 1;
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
    let box32 = |f: usize| Box32::outward(boxes[f].lo, boxes[f].hi);
    let tree = Tree::build(|f| box32(f as usize), items.clone());
    let per_face: Vec<Vec<u32>> = items
        .par_iter()
        .map(|&f| {
            let mut hits = Vec::new();
            let fi = f as usize;
            tree.query(&box32(fi), |g| {
                let gi = g as usize;
                if g > f
                    && boxes[gi].overlaps(&boxes[fi])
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

/// Per face f, its candidate partners g > f, ascending: `items[start[f]..start[f + 1]]` (one
/// allocation each, instead of a vector per face).
#[derive(Debug, Clone, Default)]
struct Rows {
    start: Vec<u32>,
    items: Vec<u32>,
}

impl Rows {
    fn row(&self, f: usize) -> &[u32] {
        &self.items[self.start[f] as usize..self.start[f + 1] as usize]
    }

    fn len(&self) -> usize {
        self.items.len()
    }

    /// Replaces the rows of the faces `touched` (ascending) by `new` (theirs, in that order:
    /// `new.row(k)` is that of `touched[k]`) and merges the partners `inserts` ((g, f), sorted,
    /// no duplicates, g not touched) into the other rows, in place: one sweep over the rows
    /// writes each at its new offset, and the old items about to be overwritten before they
    /// are read wait in a queue (as long as the list grew by then). The new length, at most
    /// `len + new.len() + inserts.len()`, must fit in u32.
    fn splice(&mut self, touched: &[u32], new: &Rows, inserts: &[(u32, u32)]) {
        let nf = self.start.len() - 1;
        let old_len = self.items.len();
        let upper = old_len + new.len() + inserts.len();
        if upper > self.items.capacity() {
            // Room for later growth too, so that the (copying) reallocation is rare.
            self.items
                .reserve_exact(upper - old_len + self.items.capacity() / 16);
        }
        self.items.resize(upper, 0);
        let mut queue: std::collections::VecDeque<u32> = std::collections::VecDeque::new();
        let (mut row, mut merged) = (Vec::new(), Vec::new());
        // Old items before `read` were read (those of rows not swept yet wait in `queue`).
        let (mut read, mut write, mut old_lo) = (0usize, 0usize, 0usize);
        let (mut ti, mut ii) = (0usize, 0usize);
        for f in 0..nf {
            let old_hi = self.start[f + 1] as usize;
            // Row f's old items: the first ones from the queue, the rest in place.
            row.clear();
            if read > old_lo {
                let k = read.min(old_hi) - old_lo;
                row.extend(queue.drain(..k));
            }
            if old_hi > read {
                row.extend_from_slice(&self.items[read.max(old_lo)..old_hi]);
                read = old_hi;
            }
            let out: &[u32] = if touched.get(ti) == Some(&(f as u32)) {
                ti += 1;
                new.row(ti - 1)
            } else if inserts.get(ii).is_some_and(|&(g, _)| g as usize == f) {
                let n = inserts[ii..].partition_point(|&(g, _)| g as usize == f);
                let add = inserts[ii..ii + n].iter().map(|&(_, h)| h);
                ii += n;
                merged.clear();
                merged.extend(row.iter().copied().chain(add));
                merged.sort_unstable();
                merged.dedup();
                &merged
            } else {
                &row
            };
            let end = write + out.len();
            let keep = end.min(old_len);
            if keep > read {
                queue.extend(&self.items[read..keep]);
                read = keep;
            }
            self.items[write..end].copy_from_slice(out);
            write = end;
            self.start[f + 1] = write as u32;
            old_lo = old_hi;
        }
        debug_assert!(queue.is_empty() && ti == touched.len() && ii == inserts.len());
        self.items.truncate(write);
    }
}

/// The candidate list of a [`SelfIntersectionCache`].
///
/// Invariant, for the vertex boxes B_v (`boxes`, single-precision bounds, the values compared
/// exactly) and the face boxes G_f (the union of the boxes of f's vertices, computed when
/// needed: exact, unions of `f32` bounds are `f32` bounds): every pair of faces sharing no
/// vertex, both with three distinct indices, whose boxes G overlap is in `rows` (`rows` may hold
/// more). While every vertex is inside its box, a face's current box (the min/max of its
/// corners, exact) lies inside G_f, so every pair of faces whose current boxes overlap — every
/// pair that can intersect — is in `rows`.
#[derive(Debug, Clone)]
struct Skin {
    /// Per vertex: its box, its position at the last rebuild or update ± `margin` rounded
    /// outward to `f32` (contains that position: rounding is monotone, `p − m ≤ p ≤ p + m`).
    boxes: Vec<Box32>,
    /// A tree over the boxes G_f of the faces with distinct indices, refitted after updates.
    tree: Tree,
    rows: Rows,
    margin: f64,
    /// Faces updated since the tree was built (a refitted tree loosens; rebuild after F).
    updated_since_build: usize,
}

/// The box of a vertex at `p` with margin `m` ≥ 0 (contains `p`).
fn vertex_box(p: DVec3, m: f64) -> Box32 {
    Box32::outward(p - m, p + m)
}

/// The box G of `face`: the union of its vertices' `boxes`.
fn grown_box(boxes: &[Box32], face: [u32; 3]) -> Box32 {
    let [a, b, c] = face.map(|v| boxes[v as usize]);
    a.union(b).union(c)
}

/// Faces (with distinct indices) per sequential batch of an update: bounds the memory of the
/// new rows held before they are spliced in.
const UPDATE_BATCH: usize = 16 * CHUNK;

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
///
/// Memory: it borrows the faces; the boxes (vertex boxes and the tree's) have single-precision
/// bounds rounded outward, the candidates are one array with offsets, and a call allocates
/// O(faces) bytes and flags, no per-face boxes.
#[derive(Debug, Clone)]
pub struct SelfIntersectionCache<'a> {
    faces: &'a [[u32; 3]],
    n_vertices: usize,
    skin: f64,
    list: Option<Skin>,
    /// The positions of the last call and its pairs: a pair of faces whose six corners are
    /// bitwise the same has the same answer.
    last: Option<(Vec<DVec3>, Vec<[u32; 2]>)>,
    stats: CacheStats,
}

impl<'a> SelfIntersectionCache<'a> {
    /// The default margin, in mean edge lengths.
    pub const DEFAULT_SKIN: f64 = 0.25;

    /// A checker for the triangles `faces` over `n_vertices` vertices, with the default margin.
    /// Errors (InvalidMesh) when a face index is out of range.
    pub fn new(faces: &'a [[u32; 3]], n_vertices: usize) -> Result<Self> {
        Self::with_skin(faces, n_vertices, Self::DEFAULT_SKIN)
    }

    /// [`SelfIntersectionCache::new`] with the margin `skin` in mean edge lengths (finite, ≥ 0;
    /// 0 updates whenever a vertex moves). The margin changes only the speed, never the result.
    pub fn with_skin(faces: &'a [[u32; 3]], n_vertices: usize, skin: f64) -> Result<Self> {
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
        Ok(SelfIntersectionCache {
            faces,
            n_vertices,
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
        if positions.iter().all(|p| p.is_finite()) {
            let out: Vec<u32> = match &self.list {
                None => Vec::new(),
                Some(l) => (0..self.n_vertices as u32)
                    .into_par_iter()
                    .filter(|&v| !l.boxes[v as usize].contains(positions[v as usize]))
                    .collect(),
            };
            let rebuild = match &self.list {
                None => true,
                Some(l) => {
                    4 * out.len() > self.n_vertices || l.updated_since_build > self.faces.len()
                }
            };
            if rebuild {
                self.rebuild(positions);
            } else if !out.is_empty() {
                self.update(positions, &out);
            }
        } else {
            // No margin is meaningful.
            self.list = None;
        }
        if self.list.is_none() {
            // Non-finite positions, or more candidates than u32 offsets hold: the full test
            // decides.
            self.stats.fallbacks += 1;
            self.last = None;
            self.stats.candidates = 0;
            return Ok(pairs_of(self.faces, positions));
        }
        Ok(self.query(positions))
    }

    /// The triangle of face `f` at `positions`.
    fn tri(&self, positions: &[DVec3], f: usize) -> [DVec3; 3] {
        triangle_of(self.faces, positions, f)
    }

    /// Whether face `f` has three distinct indices (else it is never tested).
    fn distinct(&self, f: usize) -> bool {
        distinct(self.faces[f])
    }

    /// Calls `visit(g)` for the candidates g of face `f` (with distinct indices) in the tree
    /// of `list`: partners with distinct indices sharing no vertex whose grown boxes overlap
    /// `f`'s, all of them (`all_partners`) or only those with a larger index.
    fn candidates_of(&self, list: &Skin, f: u32, all_partners: bool, mut visit: impl FnMut(u32)) {
        let face = self.faces[f as usize];
        let q = grown_box(&list.boxes, face);
        list.tree.query(&q, |g| {
            let other = self.faces[g as usize];
            if g != f
                && (all_partners || g > f)
                && grown_box(&list.boxes, other).overlaps(&q)
                && !share_vertex(&face, &other)
            {
                visit(g);
            }
        });
    }

    /// Rebuilds the whole list at `positions` (the new anchor); leaves no list when the
    /// candidates are more than u32 offsets hold.
    fn rebuild(&mut self, positions: &[DVec3]) {
        self.stats.rebuilds += 1;
        self.list = None;
        let nf = self.faces.len();
        let margin = self.skin * mean_edge_length(self.faces, positions);
        let margin = if margin.is_finite() { margin } else { 0.0 };
        let boxes: Vec<Box32> = positions.iter().map(|&p| vertex_box(p, margin)).collect();
        let items: Vec<u32> = (0..nf as u32)
            .filter(|&f| self.distinct(f as usize))
            .collect();
        let tree = Tree::build(|f| grown_box(&boxes, self.faces[f as usize]), items);
        let mut list = Skin {
            boxes,
            tree,
            rows: Rows::default(),
            margin,
            updated_since_build: 0,
        };
        // Two passes: count the candidates of every face, then write them into one array of
        // exactly that size (no per-face vectors, no concatenation).
        let mut start = vec![0u32; nf + 1];
        start[1..].par_iter_mut().enumerate().for_each(|(f, s)| {
            if self.distinct(f) {
                let mut k = 0u32;
                self.candidates_of(&list, f as u32, false, |_| k += 1);
                *s = k;
            }
        });
        let mut total = 0u64;
        for s in &mut start[1..] {
            total += u64::from(*s);
            if total > u64::from(u32::MAX) {
                return;
            }
            *s = total as u32;
        }
        // With room for the growth of later updates (a reallocation copies the whole list).
        let total = total as usize;
        let mut items = Vec::with_capacity(total + total / 16);
        items.resize(total, 0u32);
        // Disjoint slices of `items`, one per chunk of faces.
        let mut slices: Vec<(usize, &mut [u32])> = Vec::with_capacity(nf.div_ceil(CHUNK));
        let mut rest = items.as_mut_slice();
        for c in 0..nf.div_ceil(CHUNK) {
            let (lo, hi) = (c * CHUNK, ((c + 1) * CHUNK).min(nf));
            let (head, tail) = rest.split_at_mut((start[hi] - start[lo]) as usize);
            slices.push((lo, head));
            rest = tail;
        }
        slices.into_par_iter().for_each(|(lo, slice)| {
            let mut at = 0;
            for f in lo..(lo + CHUNK).min(nf) {
                let row_len = (start[f + 1] - start[f]) as usize;
                if row_len == 0 {
                    continue;
                }
                let row = &mut slice[at..at + row_len];
                let mut k = 0;
                self.candidates_of(&list, f as u32, false, |g| {
                    row[k] = g;
                    k += 1;
                });
                row.sort_unstable();
                at += row_len;
            }
        });
        self.stats.candidates = items.len();
        list.rows = Rows { start, items };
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
        let mut is_out = vec![false; self.n_vertices];
        for &v in out {
            let v = v as usize;
            list.boxes[v] = vertex_box(positions[v], m);
            is_out[v] = true;
        }
        let touched: Vec<u32> = (0..self.faces.len() as u32)
            .filter(|&f| {
                let face = self.faces[f as usize];
                distinct(face) && face.iter().any(|&v| is_out[v as usize])
            })
            .collect();
        drop(is_out);
        list.tree
            .refit(|f| grown_box(&list.boxes, self.faces[f as usize]));
        list.updated_since_build += touched.len();
        self.stats.updated_faces += touched.len();
        // In batches: the new rows of the touched faces (all partners g > f), and the pairs
        // (g, f) with an untouched g < f, which belong in g's row. Touched rows are replaced,
        // untouched ones only get insertions: the result does not depend on the batches.
        let is_touched = |g: u32| touched.binary_search(&g).is_ok();
        for batch in touched.chunks(UPDATE_BATCH) {
            type Part = (Vec<u32>, Vec<u32>, Vec<(u32, u32)>);
            let parts: Vec<Part> = batch
                .par_chunks(CHUNK)
                .map(|chunk| {
                    let (mut lens, mut items, mut inserts) =
                        (Vec::with_capacity(chunk.len()), Vec::new(), Vec::new());
                    for &f in chunk {
                        let at = items.len();
                        self.candidates_of(&list, f, true, |g| {
                            if g > f {
                                items.push(g);
                            } else if !is_touched(g) {
                                inserts.push((g, f));
                            }
                        });
                        items[at..].sort_unstable();
                        lens.push((items.len() - at) as u32);
                    }
                    (lens, items, inserts)
                })
                .collect();
            let n_items: usize = parts.iter().map(|p| p.1.len()).sum();
            let n_inserts: usize = parts.iter().map(|p| p.2.len()).sum();
            if list.rows.len() + n_items + n_inserts > u32::MAX as usize {
                // The offsets would overflow: no list, the full test decides.
                return;
            }
            let mut new = Rows {
                start: Vec::with_capacity(batch.len() + 1),
                items: Vec::with_capacity(n_items),
            };
            new.start.push(0);
            let mut inserts = Vec::with_capacity(n_inserts);
            for (lens, items, ins) in parts {
                for l in lens {
                    new.start.push(new.start.last().copied().unwrap_or(0) + l);
                }
                new.items.extend_from_slice(&items);
                inserts.extend_from_slice(&ins);
            }
            inserts.sort_unstable();
            inserts.dedup();
            list.rows.splice(batch, &new, &inserts);
        }
        self.stats.candidates = list.rows.len();
        self.list = Some(list);
    }

    /// The pairs at `positions`, every vertex inside its box.
    fn query(&mut self, positions: &[DVec3]) -> Vec<[u32; 2]> {
        let Some(list) = self.list.as_ref() else {
            return Vec::new();
        };
        let faces = self.faces;
        let nf = faces.len();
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
        // The positions rounded to nearest `f32` (12 bytes a vertex, not a box a face): rounding
        // is monotone, so boxes that overlap still do once their bounds are rounded, and the
        // rounded boxes are a conservative filter before the exact one.
        let p32: Vec<[f32; 3]> = positions
            .par_iter()
            .map(|p| p.to_array().map(|x| x as f32))
            .collect();
        let rounded_box = |f: usize| {
            let [a, b, c] = faces[f].map(|v| p32[v as usize]);
            Box32 {
                lo: [0, 1, 2].map(|k| a[k].min(b[k]).min(c[k])),
                hi: [0, 1, 2].map(|k| a[k].max(b[k]).max(c[k])),
            }
        };
        // Whether a face is tested, as in `pairs_of`; computed when first needed.
        // 0: not known yet, 1: tested, 2: not (racing threads store the same value).
        let ok: Vec<AtomicU8> = (0..nf).map(|_| AtomicU8::new(0)).collect();
        let is_ok = |f: usize| match ok[f].load(Ordering::Relaxed) {
            0 => {
                let t = testable(faces[f], &self.tri(positions, f));
                ok[f].store(if t { 1 } else { 2 }, Ordering::Relaxed);
                t
            }
            k => k == 1,
        };
        let parts: Vec<(Vec<[u32; 2]>, usize)> = (0..nf.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let (mut hits, mut narrow) = (Vec::new(), 0usize);
                for fi in c * CHUNK..((c + 1) * CHUNK).min(nf) {
                    let cf = changed[fi];
                    // Face fi's rounded box, when first needed.
                    let mut this: Option<Box32> = None;
                    for &g in list.rows.row(fi) {
                        let gi = g as usize;
                        if !(cf || changed[gi]) {
                            continue;
                        }
                        let b1 = *this.get_or_insert_with(|| rounded_box(fi));
                        if !b1.overlaps(&rounded_box(gi)) {
                            continue;
                        }
                        let (t1, t2) = (self.tri(positions, fi), self.tri(positions, gi));
                        if Aabb::of(&t1).overlaps(&Aabb::of(&t2)) && is_ok(fi) && is_ok(gi) {
                            narrow += 1;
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
        // The buffers of the last call are reused (no second copy of the positions).
        match &mut self.last {
            Some((prev, prev_hits)) => {
                prev.copy_from_slice(positions);
                prev_hits.clone_from(&hits);
            }
            None => self.last = Some((positions.to_vec(), hits.clone())),
        }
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
    #[test]
    fn outward_f32_bounds_contain_the_f64_ones() {
        let xs = [
            0.1,
            -0.1,
            1.0 / 3.0,
            16_777_217.0, // 2^24 + 1
            1e300,
            -1e300,
            1e-50,
            -1e-50,
            0.0,
            -0.0,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1.5,
        ];
        for x in xs {
            let (lo, hi) = (f32_down_of(x), f32_up_of(x));
            assert!(
                f64::from(lo) <= x && x <= f64::from(hi),
                "{x}: [{lo}, {hi}]"
            );
            // The tightest such bounds.
            if x.is_finite() {
                assert!(f64::from(f32_up(lo)) > x || f64::from(lo) == x, "{x}");
                assert!(f64::from(-f32_up(-hi)) < x || f64::from(hi) == x, "{x}");
            }
            if f64::from(x as f32) == x {
                assert!(lo == hi && f64::from(lo) == x, "{x} is representable");
            }
        }
        assert_eq!(f32_down_of(f64::NAN), f32::NEG_INFINITY);
        assert_eq!(f32_up_of(f64::NAN), f32::INFINITY);
        let p = DVec3::new(0.1, -1.0 / 3.0, 16_777_217.0);
        let b = Box32::outward(p, p);
        assert!(b.contains(p) && vertex_box(p, 0.0).contains(p));
        assert!(b.lo.iter().zip(&b.hi).all(|(l, h)| l < h));
        // Boxes that touch exactly at an unrepresentable coordinate still overlap.
        let third = 1.0 / 3.0;
        let a = Box32::outward(DVec3::ZERO, DVec3::splat(third));
        let c = Box32::outward(DVec3::splat(third), DVec3::ONE);
        assert!(a.overlaps(&c) && c.overlaps(&a));
    }

    #[test]
    fn faces_touching_at_an_unrepresentable_coordinate_are_found() {
        // Face 1 touches face 0 only at the point (1/3, 1/3, 0) (a corner of each, as
        // positions, not indices): their boxes meet in a plane x = 1/3 that no f32 holds.
        let c = 1.0 / 3.0;
        let positions = vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(c, c, 0.0),
            DVec3::new(0.0, c, 0.0),
            DVec3::new(c, c, 0.0),
            DVec3::new(c + 1.0, c + 1.0, 1.0),
            DVec3::new(c + 1.0, c + 0.5, -1.0),
        ];
        let faces = vec![[0, 1, 2], [3, 4, 5]];
        let mesh = Mesh::new(positions.clone(), faces.clone()).unwrap();
        assert_eq!(self_intersecting_pairs_brute_force(&mesh), vec![[0, 1]]);
        assert_eq!(pairs_of(&faces, &positions), vec![[0, 1]]);
        for skin in [0.0, 0.25] {
            let mut cache = SelfIntersectionCache::with_skin(&faces, 6, skin).unwrap();
            assert_eq!(cache.pairs(&positions).unwrap(), vec![[0, 1]]);
            // Moving face 1 away by one f64 step separates them.
            let mut q = positions.clone();
            for p in &mut q[3..] {
                p.x = p.x.next_up();
            }
            assert_eq!(cache.pairs(&q).unwrap(), pairs_of(&faces, &q));
            assert!(cache.pairs(&q).unwrap().is_empty());
            assert_eq!(cache.pairs(&positions).unwrap(), vec![[0, 1]]);
        }
    }

    #[test]
    fn splicing_rows_in_place_equals_rebuilding_them() {
        let mut seed = 12345u64;
        let mut rnd = |n: u32| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 33) % u64::from(n)) as u32
        };
        for case in 0..300 {
            let nf = 1 + rnd(40) as usize;
            let max_len = [0, 2, 8][case % 3] + 1;
            let mut rows: Vec<Vec<u32>> = (0..nf)
                .map(|_| {
                    let mut r: Vec<u32> = (0..rnd(max_len)).map(|_| rnd(100)).collect();
                    r.sort_unstable();
                    r.dedup();
                    r
                })
                .collect();
            let mut csr = Rows {
                start: std::iter::once(0)
                    .chain(rows.iter().scan(0u32, |s, r| {
                        *s += r.len() as u32;
                        Some(*s)
                    }))
                    .collect(),
                items: rows.concat(),
            };
            let touched: Vec<u32> = (0..nf as u32).filter(|_| rnd(3) == 0).collect();
            let new_rows: Vec<Vec<u32>> = touched
                .iter()
                .map(|_| {
                    let mut r: Vec<u32> = (0..rnd(3 * max_len)).map(|_| rnd(100)).collect();
                    r.sort_unstable();
                    r.dedup();
                    r
                })
                .collect();
            let new = Rows {
                start: std::iter::once(0)
                    .chain(new_rows.iter().scan(0u32, |s, r| {
                        *s += r.len() as u32;
                        Some(*s)
                    }))
                    .collect(),
                items: new_rows.concat(),
            };
            let mut inserts: Vec<(u32, u32)> = (0..rnd(30))
                .map(|_| (rnd(nf as u32), rnd(100)))
                .filter(|(g, _)| touched.binary_search(g).is_err())
                .collect();
            inserts.sort_unstable();
            inserts.dedup();
            csr.splice(&touched, &new, &inserts);
            for (k, &f) in touched.iter().enumerate() {
                rows[f as usize] = new_rows[k].clone();
            }
            for &(g, f) in &inserts {
                let r = &mut rows[g as usize];
                if let Err(k) = r.binary_search(&f) {
                    r.insert(k, f);
                }
            }
            for (f, r) in rows.iter().enumerate() {
                assert_eq!(csr.row(f), &r[..], "case {case}, row {f}");
            }
            assert_eq!(csr.len(), rows.iter().map(Vec::len).sum::<usize>());
        }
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
            let box32 = |f: usize| Box32::outward(boxes[f].lo, boxes[f].hi);
            let tree = Tree::build(|f| box32(f as usize), items.clone());
            let t_build = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let mut cand = Vec::new();
            for &f in &items {
                let fi = f as usize;
                tree.query(&box32(fi), |g| {
                    let gi = g as usize;
                    if g > f
                        && boxes[gi].overlaps(&boxes[fi])
                        && !share_vertex(&faces[fi], &faces[gi])
                    {
                        cand.push([f, g]);
                    }
                });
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
