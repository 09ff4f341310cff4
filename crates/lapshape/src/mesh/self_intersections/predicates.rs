//! Exact orientation predicates: the signs of 3×3 and 2×2 orientation determinants, from a
//! floating-point evaluation with Shewchuk's static error bound and, when that cannot decide, an
//! exact evaluation with floating-point expansions (error-free sums and products).

use glam::DVec3;

pub(super) const EPS: f64 = f64::EPSILON * 0.5; // 2^-53, the unit roundoff
pub(super) const O3D_ERRBOUND: f64 = (7.0 + 56.0 * EPS) * EPS;
pub(super) const CCW_ERRBOUND: f64 = (3.0 + 16.0 * EPS) * EPS;

#[inline]
pub(super) fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let x = a + b;
    let bv = x - a;
    let av = x - bv;
    (x, (a - av) + (b - bv))
}

#[inline]
pub(super) fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let x = a * b;
    (x, a.mul_add(b, -x))
}

/// The sign (−1, 0, 1) of the exact sum of `terms`, by growing a non-overlapping expansion with
/// zero elimination (Shewchuk's Grow-Expansion); the sign is that of its largest component.
pub(super) fn sign_of_exact_sum(terms: &[f64]) -> i8 {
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
pub(super) fn orient3d(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> i8 {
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

pub(super) fn diff2(a: DVec3, b: DVec3) -> [[f64; 2]; 3] {
    let (x, y, z) = (two_sum(a.x, -b.x), two_sum(a.y, -b.y), two_sum(a.z, -b.z));
    [[x.0, x.1], [y.0, y.1], [z.0, z.1]]
}

pub(super) fn orient3d_exact(a: DVec3, b: DVec3, c: DVec3, d: DVec3) -> i8 {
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
pub(super) fn orient2d(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> i8 {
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
