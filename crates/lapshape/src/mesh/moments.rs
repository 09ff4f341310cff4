//! Exact volume moments of the solid a closed, outward-oriented triangle mesh bounds.
//!
//! By the divergence theorem the solid decomposes into signed tetrahedra (r, a, b, c) over the faces
//! with an arbitrary apex r; for a tetrahedron with one corner at the origin and corners a, b, c,
//! with d = a·(b×c):
//!
//! - volume ∫1 dV = d/6,
//! - first moment ∫x dV = d/24 · (a+b+c),
//! - second moment ∫x xᵀ dV = d/120 · (a aᵀ + b bᵀ + c cᵀ + s sᵀ), s = a+b+c.
//!
//! The apex is the bounding-box centre so the sums stay well conditioned far from the origin.

use glam::{DMat3, DVec3};

use super::Mesh;

/// Volume moments of a closed mesh: volume (mm³), centroid (mm) and the covariance of the solid
/// (mm², the second central moment divided by the volume).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VolumeMoments {
    /// Signed enclosed volume in mm³; positive for an outward-oriented mesh.
    pub volume: f64,
    /// Centre of mass of the solid.
    pub centroid: DVec3,
    /// Covariance of the uniform solid: (1/V)∫(x−c)(x−c)ᵀ dV. Symmetric positive definite for a
    /// non-degenerate solid.
    pub covariance: DMat3,
}

/// Signed enclosed volume in mm³ (positive when the faces wind outward).
pub fn signed_volume(mesh: &Mesh) -> f64 {
    let r = reference(mesh);
    (0..mesh.n_faces())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            (a - r).dot((b - r).cross(c - r))
        })
        .sum::<f64>()
        / 6.0
}

/// Volume, centroid and covariance of the solid. Meaningful only for a closed mesh; returns `None`
/// when the enclosed volume is zero or not finite.
pub fn volume_moments(mesh: &Mesh) -> Option<VolumeMoments> {
    let r = reference(mesh);
    let mut m0 = 0.0;
    let mut m1 = DVec3::ZERO;
    let mut m2 = DMat3::ZERO;
    for f in 0..mesh.n_faces() {
        let [a, b, c] = mesh.triangle(f);
        let (a, b, c) = (a - r, b - r, c - r);
        let d = a.dot(b.cross(c));
        let s = a + b + c;
        m0 += d / 6.0;
        m1 += s * (d / 24.0);
        m2 += (outer(a, a) + outer(b, b) + outer(c, c) + outer(s, s)) * (d / 120.0);
    }
    if m0 == 0.0 || !m0.is_finite() {
        return None;
    }
    let c_local = m1 / m0;
    let cov = m2 * (1.0 / m0) - outer(c_local, c_local);
    Some(VolumeMoments {
        volume: m0,
        centroid: c_local + r,
        covariance: cov,
    })
}

/// Outer product a bᵀ.
pub(crate) fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

fn reference(mesh: &Mesh) -> DVec3 {
    mesh.bounding_box()
        .map(|(lo, hi)| 0.5 * (lo + hi))
        .unwrap_or(DVec3::ZERO)
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::shapes::cuboid;

    #[test]
    fn cuboid_moments_are_analytic() {
        let o = DVec3::new(100.0, -50.0, 7.0);
        let m = cuboid(2.0, 3.0, 5.0, o);
        let mm = volume_moments(&m).unwrap();
        assert!((mm.volume - 30.0).abs() < 1e-9);
        assert!((signed_volume(&m) - 30.0).abs() < 1e-9);
        assert!((mm.centroid - (o + DVec3::new(1.0, 1.5, 2.5))).length() < 1e-9);
        // Uniform box: variance a²/12 per axis, no covariance.
        let want = DMat3::from_diagonal(DVec3::new(4.0, 9.0, 25.0) / 12.0);
        for i in 0..3 {
            assert!((mm.covariance.col(i) - want.col(i)).length() < 1e-9);
        }
    }

    #[test]
    fn reversed_winding_gives_negative_volume() {
        let m = cuboid(1.0, 1.0, 1.0, DVec3::ZERO);
        let flipped: Vec<[u32; 3]> = m.faces().iter().map(|&[a, b, c]| [a, c, b]).collect();
        let f = Mesh::new(m.positions().to_vec(), flipped).unwrap();
        assert!((signed_volume(&f) + 1.0).abs() < 1e-12);
    }
}
