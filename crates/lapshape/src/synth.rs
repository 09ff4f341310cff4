//! Synthetic targets with a known ground truth (Section III, Table 1): transform a template mesh
//! by a known map, voxelise the result into a label volume, and keep the transformed mesh — in
//! the template's vertex order — as the ground truth of every vertex's correspondence.
//!
//! # The map
//! With c the volume centroid of the template (its solid's centre of mass),
//!
//! x ↦ w(c + R·S·(x − c)),
//!
//! - S = diag(scale) (scale factors along the world x, y, z axes);
//! - R = R_z(γ)·R_y(β)·R_x(α) with (α, β, γ) = `rotate_deg`: the rotation about x is applied
//!   first, then about y, then about z (right-handed, counter-clockwise looking down each axis);
//! - w(y) = y + Σₖ aₖ·exp(−|y − pₖ|² / (2σ²)) an optional smooth warp: a sum of K = 4 Gaussian
//!   radial-basis displacements with centres pₖ uniform in the bounding box of the affinely
//!   transformed mesh, displacement vectors aₖ of length `amplitude_mm` in uniformly random
//!   directions (deterministic from the seed), and width σ = ¼ of that box's diagonal.
//!
//! # Why the warp is a diffeomorphism
//! The displacement d = w − id has |∇ exp(−r²/2σ²)| ≤ e^{−1/2}/σ, so its Lipschitz constant is
//! L ≤ K·A·e^{−1/2}/σ. When L < 1, w is injective (|w(x) − w(y)| ≥ (1 − L)|x − y|) and its
//! Jacobian I + ∇d has no zero eigenvalue along the homotopy t·d, so det > 0 everywhere:
//! w is a diffeomorphism. [`synthesize`] refuses amplitudes with L ≥ 0.5 and also reports the
//! smallest Jacobian determinant over the vertices, evaluated analytically.
//!
//! The label volume is an axis-aligned RAS grid of isotropic `spacing_mm` around the truth mesh
//! ([`crate::voxelize::grid_around`], margin 3 voxels + 1 mm), set to 1 where a voxel centre lies
//! inside the truth mesh.

use glam::{DMat3, DMat4, DVec3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::image::Volume;
use crate::mesh::moments::volume_moments;
use crate::mesh::Mesh;
use crate::params::Range;
use crate::voxelize::{grid_around, voxelize, Grid};

/// Number of Gaussian RBFs in the warp.
pub const WARP_CENTRES: usize = 4;
/// Largest accepted Lipschitz bound of the warp displacement (see the module docs).
pub const WARP_MAX_LIPSCHITZ: f64 = 0.5;

/// Valid voxel spacing of a synthetic label image (`lapshape synth|experiment|demo --spacing`).
/// The grid around the mesh is also refused beyond 2³¹ voxels
/// ([`crate::voxelize::grid_around`]) before it is allocated.
pub const SPACING_RANGE: Range = Range::closed(0.01, 100.0).unit("mm");

/// Valid scale factors (`--scale`).
pub const SCALE_RANGE: Range = Range::closed(0.01, 100.0);

/// Valid rotation angles (`--rotate`).
pub const ROTATE_RANGE: Range = Range::closed(-360.0, 360.0).unit("degrees");

/// Valid warp amplitudes (`--warp`); the diffeomorphism bound ([`WARP_MAX_LIPSCHITZ`]) limits
/// them further for a given shape.
pub const WARP_AMPLITUDE_RANGE: Range = Range::closed(0.0, 1000.0).unit("mm");

/// What to synthesise: an affine map about the template's centroid, an optional smooth warp, and
/// the voxel spacing of the label volume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SynthSpec {
    /// Scale factors along x, y, z (all > 0).
    pub scale: DVec3,
    /// Rotations about x, y, z in degrees, applied in that order after the scale.
    pub rotate_deg: DVec3,
    /// Optional warp: (amplitude in mm of each RBF displacement, seed).
    pub warp: Option<(f64, u64)>,
    /// Isotropic voxel spacing of the label volume, mm.
    pub spacing_mm: f64,
}

/// Table 1 of the paper: the six synthetic cases as (scale along x, y, z; rotation about x, y, z
/// in degrees, x first): uniform scales (cases 1–2), non-uniform scales (3–4), and cases 3–4
/// rotated by 10° about x and then 10° about y (5–6). The one definition the experiments, tests,
/// examples and benches use ([`table1_case`]).
pub const TABLE1_CASES: [([f64; 3], [f64; 3]); 6] = [
    ([1.3, 1.3, 1.3], [0.0; 3]),
    ([0.7, 0.7, 0.7], [0.0; 3]),
    ([1.5, 1.3, 1.1], [0.0; 3]),
    ([0.5, 0.7, 0.9], [0.0; 3]),
    ([1.5, 1.3, 1.1], [10.0, 10.0, 0.0]),
    ([0.5, 0.7, 0.9], [10.0, 10.0, 0.0]),
];

/// Case `case` (1–6) of Table 1 ([`TABLE1_CASES`]) as a synthetic target at `spacing_mm`
/// (no warp). Panics on a case outside 1–6.
pub fn table1_case(case: usize, spacing_mm: f64) -> SynthSpec {
    assert!(
        (1..=6).contains(&case),
        "Table 1 has cases 1 to 6, not {case}"
    );
    let (scale, rotate) = TABLE1_CASES[case - 1];
    SynthSpec {
        scale: DVec3::from_array(scale),
        rotate_deg: DVec3::from_array(rotate),
        warp: None,
        spacing_mm,
    }
}

impl SynthSpec {
    /// A pure scale about the centroid.
    pub fn scale(scale: DVec3, spacing_mm: f64) -> Self {
        SynthSpec {
            scale,
            rotate_deg: DVec3::ZERO,
            warp: None,
            spacing_mm,
        }
    }
}

/// The warp's parameters (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WarpParams {
    /// Requested amplitude, mm.
    pub amplitude_mm: f64,
    /// Seed of the deterministic generator.
    pub seed: u64,
    /// RBF width σ, mm.
    pub sigma_mm: f64,
    /// RBF centres pₖ, mm.
    pub centres: Vec<[f64; 3]>,
    /// RBF displacement vectors aₖ, mm.
    pub vectors: Vec<[f64; 3]>,
    /// Upper bound on the Lipschitz constant of the displacement, K·A·e^{−1/2}/σ.
    pub lipschitz_bound: f64,
    /// Smallest Jacobian determinant of the warp over the (affinely mapped) vertices.
    pub min_jacobian_det: f64,
}

impl WarpParams {
    /// The warp displacement d(y).
    pub fn displacement(&self, y: DVec3) -> DVec3 {
        let s2 = 2.0 * self.sigma_mm * self.sigma_mm;
        self.centres
            .iter()
            .zip(&self.vectors)
            .map(|(p, a)| {
                DVec3::from_array(*a) * (-(y - DVec3::from_array(*p)).length_squared() / s2).exp()
            })
            .sum()
    }

    /// The Jacobian of the warp w(y) = y + d(y).
    pub fn jacobian(&self, y: DVec3) -> DMat3 {
        let s2 = self.sigma_mm * self.sigma_mm;
        let mut j = DMat3::IDENTITY;
        for (p, a) in self.centres.iter().zip(&self.vectors) {
            let r = y - DVec3::from_array(*p);
            let g = (-r.length_squared() / (2.0 * s2)).exp();
            // ∂/∂y [a g] = a ⊗ ∇g, ∇g = −g r/σ²
            let grad = r * (-g / s2);
            j += crate::mesh::moments::outer(DVec3::from_array(*a), grad);
        }
        j
    }
}

/// The complete known map, serialisable to JSON next to the synthetic volume.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SynthTransform {
    /// Centre of the affine map (the template's volume centroid), mm.
    pub centre: [f64; 3],
    /// Scale factors along x, y, z.
    pub scale: [f64; 3],
    /// Rotations about x, y, z in degrees (applied x, then y, then z).
    pub rotate_deg: [f64; 3],
    /// The affine part as a row-major 4×4 matrix acting on column vectors (x' = M·[x, 1]).
    pub matrix: [[f64; 4]; 4],
    /// The warp applied after the affine part, if any.
    pub warp: Option<WarpParams>,
    /// Voxel spacing of the label volume, mm.
    pub spacing_mm: f64,
}

impl SynthTransform {
    /// The affine part as a matrix.
    pub fn affine(&self) -> DMat4 {
        DMat4::from_cols_array_2d(&self.matrix).transpose()
    }

    /// Map a template point to the target.
    pub fn apply(&self, x: DVec3) -> DVec3 {
        let y = self.affine().transform_point3(x);
        match &self.warp {
            Some(w) => y + w.displacement(y),
            None => y,
        }
    }
}

/// A synthetic target: label volume, ground-truth mesh (template vertex order) and the map.
#[derive(Debug, Clone)]
pub struct Synth {
    /// Label volume: 1 inside the truth mesh, 0 outside.
    pub mask: Volume<u8>,
    /// The template mapped by `transform`, same vertex order and faces.
    pub truth: Mesh,
    /// The map.
    pub transform: SynthTransform,
}

/// R = R_z·R_y·R_x for angles in degrees (x applied first).
pub fn rotation_xyz_deg(deg: DVec3) -> DMat3 {
    let r = deg * (std::f64::consts::PI / 180.0);
    DMat3::from_rotation_z(r.z) * DMat3::from_rotation_y(r.y) * DMat3::from_rotation_x(r.x)
}

/// SplitMix64: a small deterministic generator for the warp parameters.
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn check_spec(spec: &SynthSpec) -> Result<()> {
    for (a, name) in ["x", "y", "z"].iter().enumerate() {
        SCALE_RANGE.check(&format!("scale {name}"), spec.scale[a])?;
        ROTATE_RANGE.check(&format!("rotation about {name}"), spec.rotate_deg[a])?;
    }
    SPACING_RANGE.check("voxel spacing", spec.spacing_mm)?;
    if let Some((a, _)) = spec.warp {
        WARP_AMPLITUDE_RANGE.check("warp amplitude", a)?;
    }
    Ok(())
}

/// Build the map of `spec` for `template` (no voxelisation): the affine part about the
/// template's volume centroid, then the warp.
///
/// Errors: [`crate::ErrorKind::InvalidInput`] for a bad spec or a warp amplitude too large for a
/// diffeomorphism (the message gives the largest accepted amplitude);
/// [`crate::ErrorKind::InvalidMesh`] when the template encloses no volume (open or degenerate).
pub fn transform_for(template: &Mesh, spec: &SynthSpec) -> Result<SynthTransform> {
    check_spec(spec)?;
    let moments = volume_moments(template).ok_or_else(|| {
        Error::invalid_mesh(
            "the template encloses no volume (is it closed and outward oriented?); its centroid \
             is undefined",
        )
    })?;
    let c = moments.centroid;
    let lin = rotation_xyz_deg(spec.rotate_deg) * DMat3::from_diagonal(spec.scale);
    let affine = DMat4::from_translation(c) * DMat4::from_mat3(lin) * DMat4::from_translation(-c);
    let mapped: Vec<DVec3> = template
        .positions()
        .iter()
        .map(|&p| affine.transform_point3(p))
        .collect();
    let warp = match spec.warp {
        None => None,
        Some((amplitude, seed)) => {
            let (lo, hi) = bbox(&mapped)
                .ok_or_else(|| Error::invalid_mesh("cannot warp an empty template"))?;
            let sigma = 0.25 * (hi - lo).length();
            let lipschitz = WARP_CENTRES as f64 * amplitude * (-0.5f64).exp() / sigma;
            if lipschitz >= WARP_MAX_LIPSCHITZ {
                let max_a = WARP_MAX_LIPSCHITZ * sigma / (WARP_CENTRES as f64 * (-0.5f64).exp());
                return Err(Error::invalid_input(format!(
                    "warp amplitude {amplitude} mm is too large to keep the map a \
                     diffeomorphism for this shape (RBF width {sigma:.3} mm); use at most \
                     {max_a:.3} mm"
                )));
            }
            let mut rng = SplitMix(seed);
            let mut centres = Vec::with_capacity(WARP_CENTRES);
            let mut vectors = Vec::with_capacity(WARP_CENTRES);
            for _ in 0..WARP_CENTRES {
                let p = lo + (hi - lo) * DVec3::new(rng.unit(), rng.unit(), rng.unit());
                // Uniform direction on the sphere: z uniform in [−1, 1], azimuth uniform.
                let z = 2.0 * rng.unit() - 1.0;
                let phi = 2.0 * std::f64::consts::PI * rng.unit();
                let r = (1.0 - z * z).max(0.0).sqrt();
                let dir = DVec3::new(r * phi.cos(), r * phi.sin(), z);
                centres.push(p.to_array());
                vectors.push((dir * amplitude).to_array());
            }
            let mut w = WarpParams {
                amplitude_mm: amplitude,
                seed,
                sigma_mm: sigma,
                centres,
                vectors,
                lipschitz_bound: lipschitz,
                min_jacobian_det: f64::INFINITY,
            };
            w.min_jacobian_det = mapped
                .iter()
                .map(|&y| w.jacobian(y).determinant())
                .fold(f64::INFINITY, f64::min);
            if w.min_jacobian_det.is_nan() || w.min_jacobian_det <= 0.0 {
                return Err(Error::new(
                    crate::ErrorKind::Numerical,
                    format!(
                        "the warp's Jacobian determinant is {} at some vertex; reduce the \
                         amplitude",
                        w.min_jacobian_det
                    ),
                ));
            }
            Some(w)
        }
    };
    let m = affine.transpose().to_cols_array_2d();
    Ok(SynthTransform {
        centre: c.to_array(),
        scale: spec.scale.to_array(),
        rotate_deg: spec.rotate_deg.to_array(),
        matrix: m,
        warp,
        spacing_mm: spec.spacing_mm,
    })
}

fn bbox(p: &[DVec3]) -> Option<(DVec3, DVec3)> {
    let first = *p.first()?;
    Some(
        p.iter()
            .fold((first, first), |(lo, hi), &q| (lo.min(q), hi.max(q))),
    )
}

/// The map of `spec` and the truth mesh it makes of `template`.
fn truth_of(template: &Mesh, spec: &SynthSpec) -> Result<(SynthTransform, Mesh)> {
    let transform = transform_for(template, spec)?;
    let positions: Vec<DVec3> = template
        .positions()
        .iter()
        .map(|&p| transform.apply(p))
        .collect();
    Ok((transform, Mesh::new(positions, template.faces().to_vec())?))
}

/// The label grid around a truth mesh: spacing `spec.spacing_mm`, margin 3 voxels + 1 mm.
fn grid_of(truth: &Mesh, spec: &SynthSpec) -> Result<Grid> {
    grid_around(truth, spec.spacing_mm, 3.0 * spec.spacing_mm + 1.0)
}

/// The grid (dims and affine) of the label image [`synthesize`] would make, without making it:
/// for a size warning before the work (a femur at 0.2 mm is a 648 M-voxel image).
pub fn target_grid(template: &Mesh, spec: &SynthSpec) -> Result<Grid> {
    let (_, truth) = truth_of(template, spec)?;
    grid_of(&truth, spec)
}

/// Synthesise a target from `template` by `spec`: the truth mesh (template vertex order), its
/// label volume and the map (see the module docs).
///
/// Errors: as [`transform_for`]; [`crate::ErrorKind::InvalidInput`] when the grid would be too
/// large for the spacing.
pub fn synthesize(template: &Mesh, spec: &SynthSpec) -> Result<Synth> {
    let (transform, truth) = truth_of(template, spec)?;
    let grid = grid_of(&truth, spec)?;
    let mask = voxelize(&truth, grid.dims, grid.affine)?;
    Ok(Synth {
        mask,
        truth,
        transform,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::icosphere;

    #[test]
    fn target_grid_is_the_grid_of_the_synthesised_image() {
        let t = icosphere(2, 5.0, DVec3::new(1.0, 2.0, 3.0));
        let spec = SynthSpec {
            scale: DVec3::new(1.4, 1.0, 0.6),
            rotate_deg: DVec3::new(20.0, 0.0, 35.0),
            warp: None,
            spacing_mm: 0.5,
        };
        let g = target_grid(&t, &spec).unwrap();
        let s = synthesize(&t, &spec).unwrap();
        assert_eq!(g.dims, s.mask.dims());
        assert_eq!(g.affine, s.mask.affine());
    }

    #[test]
    fn rotation_order_is_x_then_y_then_z() {
        let r = rotation_xyz_deg(DVec3::new(90.0, 90.0, 0.0));
        // x-rotation sends y → z; then y-rotation sends z → x.
        let v = r * DVec3::Y;
        assert!((v - DVec3::X).length() < 1e-12, "{v}");
    }

    #[test]
    fn warp_is_deterministic_bounded_and_jacobian_matches_finite_differences() {
        let m = icosphere(2, 10.0, DVec3::new(1.0, 2.0, 3.0));
        let spec = SynthSpec {
            scale: DVec3::ONE,
            rotate_deg: DVec3::ZERO,
            warp: Some((1.5, 7)),
            spacing_mm: 1.0,
        };
        let a = transform_for(&m, &spec).unwrap();
        let b = transform_for(&m, &spec).unwrap();
        assert_eq!(a, b);
        let w = a.warp.as_ref().unwrap();
        assert!(w.lipschitz_bound < WARP_MAX_LIPSCHITZ && w.min_jacobian_det > 0.0);
        let y = DVec3::new(3.0, -4.0, 5.0);
        let h = 1e-5;
        let j = w.jacobian(y);
        for (k, e) in [DVec3::X, DVec3::Y, DVec3::Z].into_iter().enumerate() {
            let fd = ((y + e * h + w.displacement(y + e * h))
                - (y - e * h + w.displacement(y - e * h)))
                / (2.0 * h);
            assert!((fd - j.col(k)).length() < 1e-7, "column {k}");
        }
        // The largest displacement does not exceed K·A.
        let big = SynthSpec {
            warp: Some((100.0, 7)),
            ..spec
        };
        let e = transform_for(&m, &big).unwrap_err();
        assert_eq!(e.kind(), crate::ErrorKind::InvalidInput);
        let json = serde_json::to_string(&a).unwrap();
        let back: SynthTransform = serde_json::from_str(&json).unwrap();
        for &p in m.positions() {
            assert!((back.apply(p) - a.apply(p)).length() < 1e-12);
        }
    }
}
