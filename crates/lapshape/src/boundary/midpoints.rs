//! The surface between the vertices fitted to the boundary: edge-midpoint corrections of the
//! targets of Eq. (2).
//!
//! Eq. (2) pulls every constrained vertex vᵢ to its own boundary point bᵢ = vᵢ + tᵢ nᵢ. The
//! mesh is flat between its vertices, so where the boundary curves the triangles spanned by
//! boundary points are chords of it: inside the object where it is convex, outside where it is
//! concave. A fit whose vertices all lie on the boundary therefore still misses the boundary by
//! the chords' sag, and on a mostly convex organ its volume comes out small.
//!
//! Let the boundary over one face be g(x), a quadratic offset from the plane of its three
//! boundary points, and ℓ(x) the face's own linear interpolant of them. The mean of ℓ − g over
//! the face equals the mean of ℓ − g at the face's three edge midpoints, since the edge-midpoint
//! rule integrates every quadratic exactly over a triangle. So the residual at the edge
//! midpoints measures how far the face lies off the boundary on average, and moving the face's
//! vertices along their normals by it puts the face on the boundary in the mean.
//!
//! For every edge {a, b} of two constrained vertices the boundary is searched from the midpoint
//! mₑ = ½(b_a + b_b) of their boundary points along nₑ = (n_a + n_b)/‖n_a + n_b‖, within
//! one search step t_sampling on the side the field says (outward from inside the object,
//! inward from outside), for a crossing of the agreeing direction as in
//! [`super::search_vertex`], refined by the Illinois variant of regula falsi (the field is
//! smooth within a voxel, so a few steps reach the search's tolerance where bisection takes
//! about ten). The crossing found is rₑ, signed along nₑ. A vertex's correction is the mean of
//! rₑ over its edges that found one:
//!
//! ```text
//! dᵢ = tᵢ + (1/|Eᵢ|) Σ_{e ∈ Eᵢ} rₑ,    Cᵢ = vᵢ + β dᵢ nᵢ
//! ```
//!
//! This is exact where the residual is the same across the vertex's ring (a boundary curved
//! evenly there) and is one damped Jacobi step (ω = ½) from dᵢ = tᵢ of the least-squares fit
//! Σₑ (½(d_a + d_b) − (½(t_a + t_b) + rₑ))². It moves targets along the normal only, so the
//! tangential position of every vertex stays what the Laplacian term makes it. Edges whose
//! midpoint finds no crossing within t_sampling (the surface turns sharply there, or a thin
//! wall) add nothing; a vertex with none keeps the paper's target. Measured in
//! docs/correspondence.md ("Fitting the surface between the vertices").

use glam::DVec3;
use rayon::prelude::*;

use super::{Hit, MaskField, SearchParams};

/// The corrections dᵢ − tᵢ (mm, along nᵢ) of every vertex: the mean edge-midpoint residual
/// over its `edges` whose two ends are both constrained (`constrained`, with their boundary
/// `hits`), 0 where no such edge found a crossing. `positions` and `normals` are those the
/// search ran from; `params` are the search's (its step t_sampling bounds the residual, its
/// tolerance refines it). Deterministic: the edges are searched in parallel into their own
/// slots and summed in edge order.
pub fn midpoint_corrections(
    field: &MaskField<'_>,
    edges: &[[u32; 2]],
    positions: &[DVec3],
    normals: &[DVec3],
    hits: &[Option<Hit>],
    constrained: &[bool],
    params: &SearchParams,
) -> Vec<f64> {
    let n = positions.len();
    let residuals: Vec<Option<f64>> = edges
        .par_iter()
        .map(|&[a, b]| {
            let (a, b) = (a as usize, b as usize);
            if !(constrained[a] && constrained[b]) {
                return None;
            }
            let (ha, hb) = (hits[a]?, hits[b]?);
            let m = 0.5 * (positions[a] + ha.c + positions[b] + hb.c);
            let ne = (normals[a] + normals[b]).normalize_or_zero();
            crossing_near(field, m, ne, params.t_sampling, params.tolerance)
        })
        .collect();
    let mut sum = vec![0.0f64; n];
    let mut count = vec![0u32; n];
    for (&[a, b], r) in edges.iter().zip(&residuals) {
        if let Some(r) = *r {
            for v in [a as usize, b as usize] {
                sum[v] += r;
                count[v] += 1;
            }
        }
    }
    sum.iter()
        .zip(&count)
        .map(|(&s, &c)| if c > 0 { s / c as f64 } else { 0.0 })
        .collect()
}

/// Regula-falsi steps at most per crossing (the Illinois method reaches 10⁻³ voxel in 3–5).
const MAX_FALSI_STEPS: usize = 16;

/// The crossing of the 0.5 level of the agreeing direction (the field decreasing along +`n`)
/// within `reach` of `p` along ±`n`, as a signed distance along `n`; `None` when there is none
/// (or `n` is zero). Inside the object (f(p) > 0.5) it lies along +n, outside along −n.
fn crossing_near(
    field: &MaskField<'_>,
    p: DVec3,
    n: DVec3,
    reach: f64,
    tolerance: f64,
) -> Option<f64> {
    if n == DVec3::ZERO || reach.is_nan() || reach <= 0.0 {
        return None;
    }
    let q = field.to_voxel(p);
    let m = field.to_voxel_vector(n);
    let f = |t: f64| field.value_voxel(q + m * t) - 0.5;
    let f0 = f(0.0);
    // The bracket [ta, tb] with f(ta) > 0 ≥ f(tb).
    let (mut ta, mut fa, mut tb, mut fb) = if f0 > 0.0 {
        let f1 = f(reach);
        if f1 > 0.0 {
            return None;
        }
        (0.0, f0, reach, f1)
    } else {
        let f1 = f(-reach);
        if f1 <= 0.0 {
            return None;
        }
        (-reach, f1, 0.0, f0)
    };
    // Illinois: the secant of the bracket, halving the weight of an end kept twice in a row.
    let mut kept = 0i8;
    let mut t = ta;
    for _ in 0..MAX_FALSI_STEPS {
        let next = (fa * tb - fb * ta) / (fa - fb);
        let moved = (next - t).abs();
        t = next;
        if moved <= tolerance || tb - ta <= tolerance {
            break;
        }
        let ft = f(t);
        if ft > 0.0 {
            ta = t;
            fa = ft;
            if kept == 1 {
                fb *= 0.5;
            }
            kept = 1;
        } else {
            tb = t;
            fb = ft;
            if kept == -1 {
                fa *= 0.5;
            }
            kept = -1;
        }
    }
    Some(t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::boundary::{sampled_cube, search_vertex};
    use crate::image::Volume;

    /// The half-space x·n ≤ d sampled at spacing `h` on a 40³ grid about the origin.
    fn half_space(n: DVec3, d: f64, h: f64) -> Volume<u8> {
        sampled_cube(40, h, DVec3::ZERO, |p| p.dot(n) <= d)
    }

    #[test]
    fn regula_falsi_finds_the_crossing_bisection_finds() {
        // A second construction: the bisection of the vertex search, run to the same tolerance
        // over the same bracket, on oblique planes from inside and outside.
        let h = 0.3;
        let tol = 1e-3 * h;
        for (k, n) in [
            DVec3::X,
            DVec3::new(1.0, 2.0, -0.5).normalize(),
            DVec3::new(-0.3, 0.2, 1.0).normalize(),
        ]
        .into_iter()
        .enumerate()
        {
            let vol = half_space(n, 0.37, h);
            let field = MaskField::new(&vol);
            let params = SearchParams {
                t_sampling: 0.5 * h,
                t_boundary: 0.5 * h,
                tolerance: tol,
            };
            let mut found = 0;
            for s in [-0.12, -0.08, -0.05, 0.0, 0.04, 0.07, 0.11] {
                let p = DVec3::new(0.2, -0.4, 0.1);
                let p = p + n * (0.37 - p.dot(n) + s);
                let falsi = crossing_near(&field, p, n, 0.5 * h, tol);
                let bisect = search_vertex(&field, p, n, &params).map(|h| h.t);
                match (falsi, bisect) {
                    (Some(a), Some(b)) => {
                        assert!((a - b).abs() <= 2.0 * tol, "{k} {s}: {a} vs {b}");
                        assert!((field.value(p + n * a) - 0.5).abs() < 0.01, "{k} {s}");
                        found += 1;
                    }
                    (None, None) => {}
                    (a, b) => panic!("{k} {s}: regula falsi {a:?}, bisection {b:?}"),
                }
            }
            assert!(found >= 4, "{k}: {found} crossings within reach");
            // Nothing within reach, and nothing of the other direction (normal facing inward).
            let far = DVec3::new(0.2, -0.4, 0.1);
            let far = far + n * (0.37 - far.dot(n) + 0.4);
            assert_eq!(crossing_near(&field, far, n, 0.5 * h, tol), None, "{k}");
            let near = far - n * 0.35;
            assert_eq!(crossing_near(&field, near, -n, 0.5 * h, tol), None, "{k}");
            assert_eq!(
                crossing_near(&field, near, DVec3::ZERO, 0.5 * h, tol),
                None,
                "{k}"
            );
        }
    }

    #[test]
    fn corrections_are_the_sag_of_chords_on_a_ball() {
        // An icosphere with its vertices on a ball of radius R: each edge of length e is a chord
        // whose midpoint lies R − √(R² − e²/4) inside the sphere, the residual the midpoints must
        // find; a vertex's correction is the mean over its edges.
        let (r, h) = (6.0, 0.1);
        let mesh = crate::shapes::icosphere::icosphere(3, r, DVec3::ZERO);
        let k = ((2.0 * r + 2.0) / h).ceil() as usize;
        let vol = sampled_cube(k, h, DVec3::ZERO, |p| p.length() <= r);
        let field = MaskField::new(&vol);
        let positions = mesh.positions().to_vec();
        let normals: Vec<DVec3> = positions.iter().map(|p| p.normalize()).collect();
        let params = SearchParams {
            t_sampling: 0.5 * h,
            t_boundary: 4.0 * h,
            tolerance: 1e-3 * h,
        };
        let hits = crate::boundary::search_all(&field, &positions, &normals, &params);
        let edges = crate::mesh::topology::unique_edges(mesh.faces());
        let all = vec![true; positions.len()];
        let got = midpoint_corrections(&field, &edges, &positions, &normals, &hits, &all, &params);
        let mut expected = vec![(0.0, 0usize); positions.len()];
        for &[a, b] in &edges {
            let e = (positions[a as usize] - positions[b as usize]).length();
            let sag = r - (r * r - 0.25 * e * e).sqrt();
            for v in [a as usize, b as usize] {
                expected[v].0 += sag;
                expected[v].1 += 1;
            }
        }
        let expected: Vec<f64> = expected.iter().map(|&(s, c)| s / c as f64).collect();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        // The sag is about 0.017 mm here, a sixth of a voxel; the field's own error is of the same
        // order per point but averages out over the sphere.
        let (g, e) = (mean(&got), mean(&expected));
        assert!(e > 0.01 && e < 0.03, "expected sag {e}");
        assert!(
            (g - e).abs() <= 0.1 * e,
            "mean correction {g} mm vs chord sag {e} mm"
        );
        let worst = got
            .iter()
            .zip(&expected)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.25 * h, "largest deviation {worst} mm");
        // Unconstrained vertices, and edges that touch them, contribute nothing.
        let none = vec![false; positions.len()];
        let zero =
            midpoint_corrections(&field, &edges, &positions, &normals, &hits, &none, &params);
        assert!(zero.iter().all(|&c| c == 0.0));
    }
}
