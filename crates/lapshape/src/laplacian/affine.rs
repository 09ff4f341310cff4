//! Affine-aware differential coordinates: the template's δ⁰ (Eq. 1) mapped by the affine map
//! that best carries the placed template onto the current mesh.
//!
//! The uniform Laplacian's rows sum to zero, so it commutes with every affine map x ↦ A x + t:
//!
//!   L (A V + t) = A (L V),
//!
//! the differential coordinates of an affinely moved mesh are the moved coordinates A δ. Fixed
//! template coordinates δ⁰ = L V⁰ therefore resist a global rotation, shear or stretch that the
//! placement left: the Laplacian term of Eq. (2) is zero only for meshes that differ from the
//! template by a translation, and a residual rotation is paid for by vertices sliding
//! tangentially. Preserving δ' = A δ⁰ instead, with A the linear part of the least-squares
//! affine map from the placed positions V⁰ to the current positions V,
//!
//!   (A, t) = argmin Σᵢ |vᵢ − (A v⁰ᵢ + t)|²,  A = (Σᵢ ṽᵢ ṽ⁰ᵢᵀ)(Σᵢ ṽ⁰ᵢ ṽ⁰ᵢᵀ)⁻¹
//!
//! (ṽ: positions less their centroid), makes the term blind to the mesh's global affine
//! motion and keeps what it is for: the template's local shape. Because Lᵀ acts on the vertex
//! index and A on the coordinates, the right-hand side of Eq. (3) is
//! α² Lᵀ(δ⁰Aᵀ) = α² (LᵀL V⁰) Aᵀ — row i is A times the fixed reference's row i — and the
//! system matrix does not change. Unlike the per-neighbourhood rotations of
//! [`super::rotation`], the map is one for the whole mesh, so a local fold cannot turn its own
//! reference.
//!
//! The fit (`fit/step.rs`) estimates A at the start of every α stage (Eq. 5) from the mesh the
//! previous stage left (the first stage: the identity, the paper's reference) and keeps it for
//! the stage, so each stage solves the paper's fixed-reference problem and converges as it
//! does. A map re-estimated every iteration would follow the mesh within the stage: with the
//! sliding data term (point to plane at α_max) a tangential affine motion then costs nothing in
//! either term, and a 3,000-vertex vertebra template placed 23° off drifted for 600 iterations
//! (Dice 0.87) where the stage-wise map converges in 46 (Dice 0.98).

use glam::{DMat3, DVec3};

/// Relative size (to the largest eigenvalue) below which the placed positions' covariance counts
/// as singular (points on a plane or a line): the map is then undetermined and the identity is
/// returned.
const SINGULAR_TOLERANCE: f64 = 1e-12;

/// The linear part A of the least-squares affine map `from` → `to` (equal lengths; see the
/// module docs). The identity when there are fewer than four points, the lengths differ, or
/// `from` spans less than three dimensions.
pub fn affine_linear_part(from: &[DVec3], to: &[DVec3]) -> DMat3 {
    if from.len() != to.len() || from.len() < 4 {
        return DMat3::IDENTITY;
    }
    let n = from.len() as f64;
    let c0 = from.iter().copied().sum::<DVec3>() / n;
    let c1 = to.iter().copied().sum::<DVec3>() / n;
    let mut cross = DMat3::ZERO;
    let mut cov = DMat3::ZERO;
    for (p, q) in from.iter().zip(to) {
        let (a, b) = (*p - c0, *q - c1);
        // Outer products b aᵀ and a aᵀ, column by column.
        cross += DMat3::from_cols(b * a.x, b * a.y, b * a.z);
        cov += DMat3::from_cols(a * a.x, a * a.y, a * a.z);
    }
    let (vals, _) = crate::align::symmetric_eigen(cov);
    let largest = vals.max_element();
    if !(largest > 0.0 && largest.is_finite()) || vals.min_element() <= SINGULAR_TOLERANCE * largest
    {
        return DMat3::IDENTITY;
    }
    let a = cross * cov.inverse();
    if a.is_finite() {
        a
    } else {
        DMat3::IDENTITY
    }
}

/// The polar decomposition A = R S of a linear map (R a rotation, S symmetric positive
/// definite) summarised: the singular values of A (the eigenvalues of S, largest first: the
/// stretch along its principal directions), det A (the volume ratio) and R's rotation angle in
/// degrees. S = V diag(σ) Vᵀ from the eigen-decomposition of AᵀA, R = A V diag(1/σ) Vᵀ, and the
/// angle θ = acos((tr R − 1)/2). For det A < 0 the orthogonal factor is a reflection and its
/// angle is that of −R's rotation; a singular A (σ₃ = 0) gives angle NaN.
pub fn polar_summary(a: DMat3) -> (DVec3, f64, f64) {
    let (vals, v) = crate::align::symmetric_eigen(a.transpose() * a);
    let sigma = vals.max(DVec3::ZERO).to_array().map(f64::sqrt);
    let det = a.determinant();
    if sigma[2] <= 0.0 || !det.is_finite() {
        return (DVec3::from_array(sigma), det, f64::NAN);
    }
    let inv = DMat3::from_diagonal(DVec3::from_array(sigma.map(|x| 1.0 / x)));
    let mut r = a * v * inv * v.transpose();
    if det < 0.0 {
        r = -r;
    }
    let c = ((r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0) / 2.0).clamp(-1.0, 1.0);
    (DVec3::from_array(sigma), det, c.acos().to_degrees())
}

/// Each row of `reference` (a per-vertex field such as LᵀL V⁰) mapped by `a`.
pub fn map_rows(a: DMat3, reference: &[DVec3]) -> Vec<DVec3> {
    reference.iter().map(|&r| a * r).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laplacian::Laplacian;
    use crate::shapes::icosphere::icosphere;

    fn mat_close(a: DMat3, b: DMat3, tol: f64) -> bool {
        (0..3).all(|c| (a.col(c) - b.col(c)).abs().max_element() <= tol)
    }

    fn some_affine() -> (DMat3, DVec3) {
        let a = DMat3::from_cols(
            DVec3::new(1.3, 0.2, -0.1),
            DVec3::new(-0.4, 0.8, 0.3),
            DVec3::new(0.05, -0.2, 1.1),
        );
        (a, DVec3::new(4.0, -7.5, 2.25))
    }

    #[test]
    fn polar_summary_gives_a_known_stretch_rotation_and_volume() {
        // A = R(30° about (1, 1, 0)/√2) · S with S = Q diag(1.3, 1.0, 0.8) Qᵀ, Q another rotation.
        let r = DMat3::from_axis_angle(DVec3::new(1.0, 1.0, 0.0).normalize(), 30f64.to_radians());
        let q = DMat3::from_axis_angle(DVec3::new(0.2, -0.5, 1.0).normalize(), 0.7);
        let s = q * DMat3::from_diagonal(DVec3::new(0.8, 1.3, 1.0)) * q.transpose();
        let (sigma, det, angle) = polar_summary(r * s);
        assert!(
            (sigma - DVec3::new(1.3, 1.0, 0.8)).abs().max_element() < 1e-12,
            "{sigma}"
        );
        assert!((det - 1.3 * 0.8).abs() < 1e-12);
        assert!((angle - 30.0).abs() < 1e-9, "{angle}");
        // The identity: no stretch, volume 1, no rotation; a pure scale has no rotation.
        let (sigma, det, angle) = polar_summary(DMat3::IDENTITY);
        assert_eq!((sigma, det, angle), (DVec3::ONE, 1.0, 0.0));
        let (sigma, _, angle) = polar_summary(DMat3::from_diagonal(DVec3::new(2.0, 0.5, 1.0)));
        assert_eq!(sigma, DVec3::new(2.0, 1.0, 0.5));
        assert!(angle.abs() < 1e-12);
        // A mirror: negative determinant; a flattening map: no rotation angle.
        let (_, det, _) = polar_summary(DMat3::from_diagonal(DVec3::new(-1.0, 1.0, 1.0)));
        assert_eq!(det, -1.0);
        let (sigma, _, angle) = polar_summary(DMat3::from_diagonal(DVec3::new(1.0, 1.0, 0.0)));
        assert_eq!(sigma.z, 0.0);
        assert!(angle.is_nan());
    }

    #[test]
    fn recovers_a_known_affine_map_exactly() {
        let mesh = icosphere(2, 5.0, DVec3::new(1.0, 2.0, 3.0));
        let (a, t) = some_affine();
        let moved: Vec<DVec3> = mesh.positions().iter().map(|&p| a * p + t).collect();
        assert!(mat_close(
            affine_linear_part(mesh.positions(), &moved),
            a,
            1e-12
        ));
        // A pure translation has the identity for its linear part.
        let shifted: Vec<DVec3> = mesh.positions().iter().map(|&p| p + t).collect();
        assert!(mat_close(
            affine_linear_part(mesh.positions(), &shifted),
            DMat3::IDENTITY,
            1e-12
        ));
    }

    #[test]
    fn is_the_least_squares_map_under_noise() {
        // Perturbing the targets by a field orthogonal (over the points) to the affine fields
        // leaves the least-squares map unchanged: ±e alternating on an antipodal-symmetric set
        // with the same sign on both members of each pair cancels in Σ ṽ⁰ eᵀ.
        let mesh = icosphere(2, 5.0, DVec3::ZERO);
        let (a, t) = some_affine();
        let p = mesh.positions();
        let mut from = Vec::new();
        let mut to = Vec::new();
        for (k, &x) in p.iter().enumerate() {
            let e = DVec3::new(0.3, -0.2, 0.1) * if k % 2 == 0 { 1.0 } else { -1.0 };
            for s in [1.0, -1.0] {
                from.push(x * s);
                to.push(a * (x * s) + t + e);
            }
        }
        // The perturbations sum to zero pair by pair and are uncorrelated with ṽ⁰.
        assert!(mat_close(affine_linear_part(&from, &to), a, 1e-12));
    }

    #[test]
    fn degenerate_point_sets_give_the_identity() {
        let plane: Vec<DVec3> = (0..20)
            .map(|k| DVec3::new(k as f64, (k * k) as f64, 0.0))
            .collect();
        let moved: Vec<DVec3> = plane.iter().map(|&p| p * 2.0).collect();
        assert_eq!(affine_linear_part(&plane, &moved), DMat3::IDENTITY);
        assert_eq!(
            affine_linear_part(&plane[..3], &moved[..3]),
            DMat3::IDENTITY
        );
        assert_eq!(affine_linear_part(&plane, &moved[..5]), DMat3::IDENTITY);
    }

    #[test]
    fn the_laplacian_commutes_with_affine_maps() {
        // L(AV + t) = A(LV): the identity the affine reference rests on, for the 1- and 2-ring.
        let mesh = icosphere(2, 5.0, DVec3::new(1.0, -2.0, 0.5));
        let (a, t) = some_affine();
        let moved: Vec<DVec3> = mesh.positions().iter().map(|&p| a * p + t).collect();
        for rings in [1, 2] {
            let lap = Laplacian::uniform(&mesh, rings);
            let d0 = map_rows(a, &lap.apply(mesh.positions()));
            let d1 = lap.apply(&moved);
            for (x, y) in d0.iter().zip(&d1) {
                assert!((*x - *y).length() < 1e-12, "{x} {y}");
            }
        }
    }
}
