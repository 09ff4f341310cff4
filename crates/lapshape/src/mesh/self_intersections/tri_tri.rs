//! The Guigue–Devillers triangle–triangle overlap test ("Fast and robust triangle–triangle
//! overlap test using orientation predicates", JGT 8(1), 2003), decided by the exact predicates
//! of `predicates.rs`. Triangles are closed sets: touching counts as intersecting, and coplanar
//! overlapping triangles intersect.

use glam::DVec3;

use super::predicates::{orient2d, orient3d};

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
pub(super) fn tri_tri_3d(
    a: [DVec3; 3],
    b: [DVec3; 3],
    d: [i8; 3],
    t1: &[DVec3; 3],
    t2: &[DVec3; 3],
) -> bool {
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
pub(super) fn check_min_max(a: [DVec3; 3], b: [DVec3; 3]) -> bool {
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
pub(super) fn coplanar_intersect(t1: &[DVec3; 3], t2: &[DVec3; 3]) -> bool {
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

pub(super) fn on_segment_bbox(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> bool {
    a[0].min(b[0]) <= p[0]
        && p[0] <= a[0].max(b[0])
        && a[1].min(b[1]) <= p[1]
        && p[1] <= a[1].max(b[1])
}

/// Closed segments [a, b] and [c, d] share a point.
pub(super) fn segments_intersect_2d(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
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
pub(super) fn point_in_triangle_2d(t: &[[f64; 2]; 3], p: [f64; 2]) -> bool {
    let s0 = orient2d(t[0], t[1], p);
    let s1 = orient2d(t[1], t[2], p);
    let s2 = orient2d(t[2], t[0], p);
    (s0 >= 0 && s1 >= 0 && s2 >= 0) || (s0 <= 0 && s1 <= 0 && s2 <= 0)
}

pub(super) fn triangles_intersect_2d(a: &[[f64; 2]; 3], b: &[[f64; 2]; 3]) -> bool {
    for i in 0..3 {
        for j in 0..3 {
            if segments_intersect_2d(a[i], a[(i + 1) % 3], b[j], b[(j + 1) % 3]) {
                return true;
            }
        }
    }
    point_in_triangle_2d(a, b[0]) || point_in_triangle_2d(b, a[0])
}
