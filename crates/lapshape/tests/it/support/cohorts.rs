//! Seeded cohorts with a known correspondence for the placement tests and the
//! `placement_cohorts` probe (examples/placement_cohorts.rs includes this file).
//!
//! Every subject is `lapshape::synth::synthesize` of the template (optionally bumped first)
//! with a known affine map and RBF warp, so `truth` is the template's vertices mapped by it.
#![allow(dead_code)]

use glam::{DMat3, DVec3};
use lapshape::align::symmetric_eigen;
use lapshape::image::label::LabelSelector;
use lapshape::mesh::moments::volume_moments;
use lapshape::synth::{synthesize, SynthSpec};
use lapshape::template::{build_template, TemplateOptions};
use lapshape::{Mesh, Volume};

/// The VerSe verse004 vertebra label image shipped with the repository.
pub const VERSE_SEG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../data/verse004-thoracolumbar/sub-verse004_seg-vert_msk.nii.gz"
);

/// SplitMix64.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    /// Uniform direction on the unit sphere.
    pub fn direction(&mut self) -> DVec3 {
        let z = 2.0 * self.unit() - 1.0;
        let phi = 2.0 * std::f64::consts::PI * self.unit();
        let r = (1.0 - z * z).max(0.0).sqrt();
        DVec3::new(r * phi.cos(), r * phi.sin(), z)
    }
}

/// One subject: its mask, the template mapped by the known map (template vertex order) and the
/// angle of the map's rotation.
pub struct Subject {
    pub name: String,
    pub mask: Volume<u8>,
    pub truth: Mesh,
    pub true_angle_deg: f64,
}

/// Euler angles (x, y, z applied in that order, degrees) of a rotation, as `SynthSpec` takes
/// them: R = R_z(γ) R_y(β) R_x(α).
pub fn euler_xyz_deg(r: DMat3) -> DVec3 {
    let e = |i: usize, j: usize| r.col(j)[i];
    let beta = (-e(2, 0)).clamp(-1.0, 1.0).asin();
    let alpha = e(2, 1).atan2(e(2, 2));
    let gamma = e(1, 0).atan2(e(0, 0));
    DVec3::new(alpha, beta, gamma) * (180.0 / std::f64::consts::PI)
}

/// A rotation by an angle uniform in [0, `max_deg`] about a uniformly random axis, as
/// (Euler angles for `SynthSpec`, angle in degrees).
pub fn random_rotation(rng: &mut Rng, max_deg: f64) -> (DVec3, f64) {
    let axis = rng.direction();
    let angle = rng.range(0.0, max_deg);
    let r = DMat3::from_axis_angle(axis, angle.to_radians());
    (euler_xyz_deg(r), angle)
}

/// Per-world-axis scale factors in [lo, hi] under which the descending order of the template's
/// world-axis variances changes, with scaled variances at least 10 % apart (so the subject's
/// own principal axes are well defined).
pub fn order_swapping_scale(template: &Mesh, rng: &mut Rng, lo: f64, hi: f64) -> DVec3 {
    let cov = volume_moments(template)
        .expect("closed template")
        .covariance;
    let var = DVec3::new(cov.x_axis.x, cov.y_axis.y, cov.z_axis.z);
    let order = |v: DVec3| {
        let mut idx = [0usize, 1, 2];
        idx.sort_by(|&a, &b| v[b].total_cmp(&v[a]));
        idx
    };
    loop {
        let s = DVec3::new(rng.range(lo, hi), rng.range(lo, hi), rng.range(lo, hi));
        let v = var * s * s;
        let o = order(v);
        let gaps_ok = (v[o[0]] - v[o[1]]) / v[o[0]] >= 0.1 && (v[o[1]] - v[o[2]]) / v[o[1]] >= 0.1;
        if o != order(var) && gaps_ok {
            return s;
        }
    }
}

fn subject_from(name: String, template: &Mesh, spec: &SynthSpec, angle: f64) -> Subject {
    let s = synthesize(template, spec).expect("synthesize");
    Subject {
        name,
        mask: s.mask,
        truth: s.truth,
        true_angle_deg: angle,
    }
}

/// C2 phantom subject `seed`: order-swapping scale in [0.7, 1.4], rotation ≤ 30°, warp 2 mm.
pub fn c2_subject(template: &Mesh, seed: u64, spacing: f64) -> Subject {
    let mut rng = Rng(0xC2C2_0000 + seed);
    let scale = order_swapping_scale(template, &mut rng, 0.7, 1.4);
    let (rotate_deg, angle) = random_rotation(&mut rng, 30.0);
    let spec = SynthSpec {
        scale,
        rotate_deg,
        warp: Some((2.0, rng.next_u64())),
        spacing_mm: spacing,
    };
    let name = format!(
        "c2-{seed:02} s=({:.2},{:.2},{:.2})",
        scale.x, scale.y, scale.z
    );
    subject_from(name, template, &spec, angle)
}

/// VerSe template subject `seed`: order-swapping scale in [0.75, 1.35], rotation ≤ 30°, warp
/// 2 mm.
pub fn verse_subject(template: &Mesh, seed: u64, spacing: f64) -> Subject {
    let mut rng = Rng(0x5E85_0000 + seed);
    let scale = order_swapping_scale(template, &mut rng, 0.75, 1.35);
    let (rotate_deg, angle) = random_rotation(&mut rng, 30.0);
    let spec = SynthSpec {
        scale,
        rotate_deg,
        warp: Some((2.0, rng.next_u64())),
        spacing_mm: spacing,
    };
    let name = format!(
        "verse-{seed:02} s=({:.2},{:.2},{:.2})",
        scale.x, scale.y, scale.z
    );
    subject_from(name, template, &spec, angle)
}

/// An ellipsoid (icosphere of level 4, 2562 vertices) with semi-axes `axes`, centred at 0.
pub fn ellipsoid(axes: DVec3) -> Mesh {
    let s = lapshape::shapes::icosphere(4, 1.0, DVec3::ZERO);
    Mesh::new(
        s.positions().iter().map(|&p| p * axes).collect(),
        s.faces().to_vec(),
    )
    .unwrap()
}

/// The template with a smooth bump on its +z cap: each vertex scaled radially by
/// 1 + `height`·exp(−|d̂ − ẑ|²/(2·0.4²)), d̂ its direction from the centroid.
pub fn bumped(template: &Mesh, height: f64) -> Mesh {
    let c = volume_moments(template).expect("closed").centroid;
    Mesh::new(
        template
            .positions()
            .iter()
            .map(|&p| {
                let d = (p - c).normalize();
                let w = (-(d - DVec3::Z).length_squared() / (2.0 * 0.16)).exp();
                c + (p - c) * (1.0 + height * w)
            })
            .collect(),
        template.faces().to_vec(),
    )
    .unwrap()
}

/// Near-symmetric subject `seed` of `template`: for odd seeds a 15 % bump on the +z cap, then
/// a pose within 10° and a smooth RBF warp of 3 mm (shape noise).
pub fn symmetric_subject(template: &Mesh, seed: u64, spacing: f64) -> Subject {
    let mut rng = Rng(0x5A5A_0000 + seed);
    let bump = seed % 2 == 1;
    let base = if bump {
        bumped(template, 0.15)
    } else {
        template.clone()
    };
    let (rotate_deg, angle) = random_rotation(&mut rng, 10.0);
    let spec = SynthSpec {
        scale: DVec3::ONE,
        rotate_deg,
        warp: Some((3.0, rng.next_u64())),
        spacing_mm: spacing,
    };
    let name = format!("sym-{seed:02}{}", if bump { " bump" } else { "" });
    subject_from(name, &base, &spec, angle)
}

/// `mesh` stretched about its centroid by `s` along its principal axes (descending variance).
pub fn stretch_along_principal_axes(mesh: &Mesh, s: DVec3) -> Mesh {
    let m = volume_moments(mesh).expect("closed");
    let (_, u) = symmetric_eigen(m.covariance);
    let a = u * DMat3::from_diagonal(s) * u.transpose();
    Mesh::new(
        mesh.positions()
            .iter()
            .map(|&p| m.centroid + a * (p - m.centroid))
            .collect(),
        mesh.faces().to_vec(),
    )
    .unwrap()
}

/// The template of VerSe label `label` as `lapshape template --label L --vertices N` makes it.
pub fn verse_template(image: &Volume<f32>, label: u32, vertices: usize) -> Mesh {
    let opts = TemplateOptions {
        target_vertices: vertices,
        expected_genus: Some(1),
        ..TemplateOptions::default()
    };
    build_template(image, &LabelSelector::Label(label as f64), &opts)
        .expect("VerSe template")
        .mesh
}

/// Mean edge length, mm.
pub fn mean_edge(m: &Mesh) -> f64 {
    let e = m.edge_lengths();
    e.iter().sum::<f64>() / e.len() as f64
}

/// RMS distance of the vertices from their centroid, mm.
pub fn rms_radius(m: &Mesh) -> f64 {
    let n = m.n_vertices() as f64;
    let c = m.positions().iter().copied().sum::<DVec3>() / n;
    (m.positions()
        .iter()
        .map(|p| (*p - c).length_squared())
        .sum::<f64>()
        / n)
        .sqrt()
}

/// Faces of `a` whose normal points opposite (angle > 90°) to the same face of `b`.
pub fn flipped_against(a: &Mesh, b: &Mesh) -> usize {
    a.face_normals()
        .iter()
        .zip(b.face_normals())
        .filter(|(x, y)| x.dot(*y) < 0.0)
        .count()
}

/// (Dice, self-intersecting pairs, mean correspondence error mm) of `s` fitted with `cfg`,
/// printed with `what` (the configuration's name).
pub fn fit_measured(
    template: &Mesh,
    s: &Subject,
    cfg: &lapshape::fit::FitConfig,
    what: &str,
) -> (f64, usize, f64) {
    use lapshape::fit::{fit, NoObserver};
    let r = fit(template, &s.mask, cfg, None, &mut NoObserver).unwrap();
    let c = lapshape::eval::correspondence_error(&r.fitted, &s.truth, mean_edge(template)).unwrap();
    eprintln!(
        "{} {what}: Dice {:.4}, self-int. {}, corr. mean {:.3} mm p95 {:.3} mm",
        s.name, r.report.qc.dice, r.report.qc.self_intersecting_pairs, c.mean_mm, c.p95_mm
    );
    (
        r.report.qc.dice,
        r.report.qc.self_intersecting_pairs,
        c.mean_mm,
    )
}
