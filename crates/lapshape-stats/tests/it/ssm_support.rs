//! Synthetic cohorts for the alignment and shape-model tests: an asymmetric base shape on an
//! icosphere, random similarity transforms, and a cohort with planted modes of known variance.

use glam::{DMat3, DQuat, DVec3};
use lapshape::shapes::icosphere;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

pub fn normal(rng: &mut ChaCha8Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// Unit directions of an icosphere of `level` (level 2: 162 vertices, level 3: 642).
pub fn directions(level: u32) -> Vec<DVec3> {
    icosphere(level, 1.0, DVec3::ZERO)
        .positions()
        .iter()
        .map(|p| p.normalize())
        .collect()
}

/// An asymmetric blob (mm): an ellipsoid of semi-axes 30, 22, 16 with a bump towards +x+y+z and
/// a dent at −y, centred near the origin. Asymmetric so that its only self-alignment is the
/// identity.
pub fn base_shape(level: u32) -> Vec<DVec3> {
    let bump = DVec3::new(1.0, 1.0, 1.0).normalize();
    directions(level)
        .into_iter()
        .map(|u| {
            let r = 1.0 + 0.25 * (-(u - bump).length_squared() / 0.3).exp()
                - 0.15 * (-(u + DVec3::Y).length_squared() / 0.2).exp();
            DVec3::new(30.0 * u.x, 22.0 * u.y, 16.0 * u.z) * r
        })
        .collect()
}

/// A uniformly random rotation (normalised Gaussian quaternion).
pub fn random_rotation(rng: &mut ChaCha8Rng) -> DMat3 {
    let q = DQuat::from_xyzw(normal(rng), normal(rng), normal(rng), normal(rng)).normalize();
    DMat3::from_quat(q)
}

/// A random similarity: rotation, scale in [0.7, 1.4] (1 when `!scale`), translation in ±50 mm.
pub fn random_similarity(rng: &mut ChaCha8Rng, scale: bool) -> (DMat3, f64, DVec3) {
    let r = random_rotation(rng);
    let s = if scale {
        rng.random_range(0.7..1.4)
    } else {
        1.0
    };
    let t = DVec3::new(
        rng.random_range(-50.0..50.0),
        rng.random_range(-50.0..50.0),
        rng.random_range(-50.0..50.0),
    );
    (r, s, t)
}

pub fn transform(shape: &[DVec3], (r, s, t): (DMat3, f64, DVec3)) -> Vec<DVec3> {
    shape.iter().map(|&x| s * (r * x) + t).collect()
}

/// `shape` plus iid Gaussian noise of `sd` per coordinate.
pub fn with_noise(shape: &[DVec3], sd: f64, rng: &mut ChaCha8Rng) -> Vec<DVec3> {
    shape
        .iter()
        .map(|&x| x + sd * DVec3::new(normal(rng), normal(rng), normal(rng)))
        .collect()
}

/// Max over subjects and vertices of |a − b|.
pub fn max_diff(a: &[Vec<DVec3>], b: &[Vec<DVec3>]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| p.distance(*q)))
        .fold(0.0, f64::max)
}

pub fn max_diff1(a: &[DVec3], b: &[DVec3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| p.distance(*q))
        .fold(0.0, f64::max)
}

pub fn centroid_size(s: &[DVec3]) -> f64 {
    let c = s.iter().copied().sum::<DVec3>() / s.len() as f64;
    s.iter()
        .map(|&x| (x - c).length_squared())
        .sum::<f64>()
        .sqrt()
}

/// A cohort with planted modes: the base shape plus, for each planted mode k, a smooth normal
/// deformation field `e_k` (unit norm in R^{3V}; degree-2 spherical-harmonic patterns, made
/// exactly orthonormal by Gram–Schmidt) times `sd_k √V z_ik`, `z_ik` standard normal, plus iid
/// noise of `noise_sd` per coordinate. The RMS vertex displacement of mode k at one standard
/// deviation is `sd_k` (mm); its variance in R^{3V} is `λ_k = sd_k² V` (+ `noise_sd²`).
pub struct Planted {
    pub shapes: Vec<Vec<DVec3>>,
    /// The planted fields `e_k` flattened to R^{3V}.
    pub fields: Vec<Vec<f64>>,
    /// Planted variances `sd_k² V + noise_sd²` along `e_k`.
    pub variances: Vec<f64>,
}

pub fn planted_cohort(level: u32, n: usize, sds: &[f64], noise_sd: f64, seed: u64) -> Planted {
    let base = base_shape(level);
    let dirs = directions(level);
    let nv = base.len();
    let patterns: [fn(DVec3) -> f64; 5] = [
        |u| 3.0 * u.z * u.z - 1.0,
        |u| u.x * u.x - u.y * u.y,
        |u| u.x * u.y,
        |u| u.y * u.z,
        |u| u.x * u.z,
    ];
    let mut fields: Vec<Vec<f64>> = Vec::new();
    for p in patterns.iter().take(sds.len()) {
        let mut f: Vec<f64> = dirs.iter().flat_map(|&u| (p(u) * u).to_array()).collect();
        for g in &fields {
            let d: f64 = f.iter().zip(g).map(|(a, b)| a * b).sum();
            f.iter_mut().zip(g).for_each(|(a, b)| *a -= d * b);
        }
        let norm = f.iter().map(|a| a * a).sum::<f64>().sqrt();
        f.iter_mut().for_each(|a| *a /= norm);
        fields.push(f);
    }
    let mut rng = rng(seed);
    let root_v = (nv as f64).sqrt();
    let shapes = (0..n)
        .map(|_| {
            let mut s = base.clone();
            for (f, &sd) in fields.iter().zip(sds) {
                let c = sd * root_v * normal(&mut rng);
                for (v, x) in s.iter_mut().enumerate() {
                    *x += c * DVec3::new(f[3 * v], f[3 * v + 1], f[3 * v + 2]);
                }
            }
            with_noise(&s, noise_sd, &mut rng)
        })
        .collect();
    let variances = sds
        .iter()
        .map(|sd| sd * sd * nv as f64 + noise_sd * noise_sd)
        .collect();
    Planted {
        shapes,
        fields,
        variances,
    }
}

pub fn flatten(s: &[DVec3]) -> Vec<f64> {
    s.iter().flat_map(|x| x.to_array()).collect()
}
