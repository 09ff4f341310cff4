//! Rotation-aware differential coordinates: the template's δ⁰ᵢ (Eq. 1) turned by the local
//! rotation of each vertex's neighbourhood, so that the Laplacian term of Eq. (2) keeps the
//! template's local *shape* without also keeping its local *orientation*.
//!
//! With fixed template coordinates, a region the target turns (a bent process, a rotated
//! level, a smooth warp) pulls against its own δ⁰: the term is minimised by a mesh whose
//! neighbourhoods keep the template's directions, and the difference is taken up by sliding
//! vertices tangentially — correspondence error that no Dice measures. Laplacian surface
//! editing (Sorkine et al. 2004) and as-rigid-as-possible modelling (Sorkine & Alexa 2007)
//! estimate, for every vertex i, the rotation Rᵢ of its neighbourhood N(i) from the template
//! to the current mesh,
//!
//! Rᵢ = argmin over R ∈ SO(3) of Σ_{j∈N(i)} |(vⱼ − vᵢ) − R (v⁰ⱼ − v⁰ᵢ)|²,
//!
//! (the orthogonal Procrustes problem: Rᵢ is the proper polar factor of the covariance
//! Mᵢ = Σⱼ (vⱼ − vᵢ)(v⁰ⱼ − v⁰ᵢ)ᵀ) and preserve δᵢ' = Rᵢ δ⁰ᵢ. Each fit iteration takes its
//! rotations from the current mesh (the local step of ARAP) before its solve (the global step);
//! the system matrix of Eq. (3) does not change, only its right-hand side α² Lᵀ δ'.
//!
//! The neighbourhoods are the rows of the Laplacian itself (the 1-ring, or the N-ring of
//! `rings = N`), with the same uniform weights.

use glam::{DMat3, DVec3};
use rayon::prelude::*;

use super::Laplacian;
use crate::align::symmetric_eigen;

/// Relative size (to the largest) below which a singular value of a neighbourhood's
/// covariance counts as zero: a neighbourhood whose edges span a line or less has no defined
/// rotation, and keeps the identity.
const RANK_TOLERANCE: f64 = 1e-9;

/// The proper rotation R closest to `m` in the Frobenius norm (the rotation of the polar
/// decomposition m = R·P with P symmetric positive semi-definite, det R = +1): with
/// mᵀm = V Σ² Vᵀ (eigenvalues descending) and uₖ = m vₖ / σₖ, R = [u₁ u₂ u₁×u₂][v₁ v₂ v₁×v₂]ᵀ.
/// Taking the third columns as cross products makes R proper and handles a planar
/// neighbourhood (rank 2, σ₃ = 0) exactly; when σ₂ ≈ 0 (edges along one line or none) the
/// rotation is undetermined and the identity is returned.
pub fn nearest_rotation(m: DMat3) -> DMat3 {
    let (vals, vecs) = symmetric_eigen(m.transpose() * m);
    let s1 = vals.x.max(0.0).sqrt();
    let s2 = vals.y.max(0.0).sqrt();
    if !s1.is_finite() || s1 <= 0.0 || s2 <= RANK_TOLERANCE * s1 {
        return DMat3::IDENTITY;
    }
    let v1 = vecs.col(0);
    let v2 = (vecs.col(1) - v1 * v1.dot(vecs.col(1))).normalize();
    let v3 = v1.cross(v2);
    let u1 = (m * v1).normalize();
    let u2 = {
        let w = m * v2;
        (w - u1 * u1.dot(w)).normalize()
    };
    let u3 = u1.cross(u2);
    if !(u2.is_finite() && u1.is_finite()) {
        return DMat3::IDENTITY;
    }
    DMat3::from_cols(u1, u2, u3) * DMat3::from_cols(v1, v2, v3).transpose()
}

/// Rotation-aware reference coordinates of one iteration: δᵢ' = Rᵢ δ⁰ᵢ with Rᵢ the rotation of
/// row i's neighbourhood from `reference` (the placed template) to `current`
/// ([`nearest_rotation`] of Mᵢ = Σⱼ (vⱼ − vᵢ)(v⁰ⱼ − v⁰ᵢ)ᵀ over the row's neighbours), `delta0`
/// = L·`reference`. Per vertex, in parallel, deterministic.
pub fn rotated_coordinates(
    lap: &Laplacian,
    reference: &[DVec3],
    current: &[DVec3],
    delta0: &[DVec3],
) -> Vec<DVec3> {
    (0..lap.n())
        .into_par_iter()
        .map(|i| {
            let (cols, _) = lap.row(i);
            let (p0, p) = (reference[i], current[i]);
            let mut m = DMat3::ZERO;
            // The row's first entry is the diagonal.
            for &j in &cols[1..] {
                let j = j as usize;
                let e = current[j] - p;
                let e0 = reference[j] - p0;
                m += DMat3::from_cols(e * e0.x, e * e0.y, e * e0.z);
            }
            nearest_rotation(m) * delta0[i]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::{icosphere, torus};

    fn rot(axis: DVec3, deg: f64) -> DMat3 {
        DMat3::from_axis_angle(axis.normalize(), deg.to_radians())
    }

    #[test]
    fn the_nearest_rotation_of_a_rotation_times_a_stretch_is_that_rotation() {
        let r = rot(DVec3::new(1.0, -2.0, 0.5), 73.0);
        // m = R·P with P symmetric positive definite (and one with a zero eigenvalue: planar).
        let q = rot(DVec3::new(0.3, 1.0, 0.2), 25.0);
        for diag in [DVec3::new(3.0, 2.0, 0.5), DVec3::new(3.0, 2.0, 0.0)] {
            let p = q * DMat3::from_diagonal(diag) * q.transpose();
            let got = nearest_rotation(r * p);
            assert!(
                (got - r).abs().to_cols_array().iter().all(|d| *d < 1e-12),
                "{got:?} vs {r:?}"
            );
            assert!((got.determinant() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn a_reflection_gives_a_proper_rotation_and_a_line_gives_the_identity() {
        let m = DMat3::from_diagonal(DVec3::new(2.0, 1.0, -0.5));
        let r = nearest_rotation(m);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        // The closest proper rotation flips the axis of the smallest singular value: identity.
        assert!((r - DMat3::IDENTITY)
            .abs()
            .to_cols_array()
            .iter()
            .all(|d| *d < 1e-12));
        let e = DVec3::new(1.0, 2.0, 3.0);
        let line = DMat3::from_cols(e * 1.0, e * 2.0, e * 3.0);
        assert_eq!(nearest_rotation(line), DMat3::IDENTITY);
        assert_eq!(nearest_rotation(DMat3::ZERO), DMat3::IDENTITY);
    }

    #[test]
    fn a_rigidly_moved_mesh_rotates_every_coordinate_by_the_motion() {
        for mesh in [
            icosphere(2, 5.0, DVec3::ZERO),
            torus(3.0, 1.0, 24, 12, DVec3::ZERO),
        ] {
            let lap = Laplacian::uniform(&mesh, 1);
            let r = rot(DVec3::new(0.2, 0.7, -1.0), 140.0);
            let t = DVec3::new(4.0, -1.0, 9.0);
            let moved: Vec<DVec3> = mesh.positions().iter().map(|p| r * *p + t).collect();
            let d0 = lap.apply(mesh.positions());
            let got = rotated_coordinates(&lap, mesh.positions(), &moved, &d0);
            let want = lap.apply(&moved);
            for (g, w) in got.iter().zip(&want) {
                assert!((*g - *w).length() < 1e-10, "{g:?} vs {w:?}");
            }
            // Unmoved: the template's own coordinates.
            let same = rotated_coordinates(&lap, mesh.positions(), mesh.positions(), &d0);
            for (g, w) in same.iter().zip(&d0) {
                assert!((*g - *w).length() < 1e-12);
            }
        }
    }
}
