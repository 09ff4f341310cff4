//! Placement on every subject of a study (seeded cohorts with a known map, see
//! `support/cohorts.rs`; the same generators drive `examples/placement_cohorts.rs`, which
//! prints the numbers of docs/fit.md):
//!
//! - 20 subjects of the genus-3 C2 phantom, each scaled per world axis so that the order of
//!   its principal variances differs from the template's, rotated by up to 30° and smoothly
//!   warped: every fit reaches Dice ≥ 0.99 and a mean correspondence error ≤ 0.5 mm against
//!   the known map;
//! - the same for stretched, rotated and warped copies of a VerSe vertebra template, and a
//!   VerSe template stretched so that its principal-axis order changes, fitted to the real
//!   labels of the scan, is not flipped (rotation < 60°, Dice ≥ 0.9);
//! - near-symmetric subjects of a sphere and an ellipsoid template (smooth shape noise, poses
//!   within 10°, half with a bump on one cap): mean correspondence error ≤ 0.15 × the
//!   template's RMS radius (keeping the frame leaves at most the pose's 10° arc).
//!
//! Each fit is deterministic; the cohorts are the probe's (the first 20 C2 and near-symmetric
//! subjects of each template, the first 4 VerSe copies).

use crate::support;

use glam::DVec3;
use lapshape::eval::correspondence_error;
use lapshape::fit::{fit, FitConfig, NoObserver};
use lapshape::Mesh;
use support::cohorts::*;

/// (name, Dice, mean correspondence error mm, placement rotation °, true rotation °).
type Outcome = (String, f64, f64, f64, f64);

fn fit_known(template: &Mesh, s: &Subject) -> Outcome {
    let r = fit(
        template,
        &s.mask,
        &FitConfig::default(),
        None,
        &mut NoObserver,
    )
    .unwrap();
    let c = correspondence_error(&r.fitted, &s.truth, mean_edge(template)).unwrap();
    let o = (
        s.name.clone(),
        r.report.qc.dice,
        c.mean_mm,
        r.report.placement.rotation_angle_deg,
        s.true_angle_deg,
    );
    eprintln!(
        "{}: Dice {:.4} corr. mean {:.3} mm p95 {:.3} mm placement {:.1}° (true {:.1}°) flipped \
         vs truth {}",
        o.0,
        o.1,
        o.2,
        c.p95_mm,
        o.3,
        o.4,
        flipped_against(&r.fitted, &s.truth)
    );
    o
}

#[test]
fn c2_phantom_subjects_with_swapped_principal_axes_are_placed_right() {
    let template = lapshape::shapes::phantom::c2(3000);
    let bad: Vec<Outcome> = (0..20)
        .map(|i| fit_known(&template, &c2_subject(&template, i, 0.3)))
        .filter(|o| !(o.1 >= 0.99 && o.2 <= 0.5))
        .collect();
    assert!(
        bad.is_empty(),
        "subjects failing Dice ≥ 0.99 or mean correspondence ≤ 0.5 mm: {bad:?}"
    );
}

#[test]
fn verse_template_copies_and_a_stretched_template_are_placed_right() {
    let image = lapshape::io::image::read_image(std::path::Path::new(VERSE_SEG))
        .unwrap()
        .volume;
    let template = verse_template(&image, 20, 3000);
    let mut bad: Vec<Outcome> = (0..4)
        .map(|i| fit_known(&template, &verse_subject(&template, i, 0.5)))
        .filter(|o| !(o.1 >= 0.99 && o.2 <= 0.5))
        .collect();
    // The stretched template on real labels of the same scan: the same anatomical frame.
    let stretched = stretch_along_principal_axes(&template, DVec3::new(0.8, 1.0, 1.4));
    for label in [16u32, 19, 22, 24] {
        let mask = lapshape::image::label::select(
            &image,
            &lapshape::image::label::LabelSelector::Label(label as f64),
        );
        let r = fit(
            &stretched,
            &mask,
            &FitConfig::default(),
            None,
            &mut NoObserver,
        )
        .unwrap();
        let p = &r.report.placement;
        eprintln!(
            "label {label}, stretched template: Dice {:.4} placement {:.1}°",
            r.report.qc.dice, p.rotation_angle_deg
        );
        if !(r.report.qc.dice >= 0.9 && p.rotation_angle_deg < 60.0) {
            bad.push((
                format!("label {label}"),
                r.report.qc.dice,
                f64::NAN,
                p.rotation_angle_deg,
                f64::NAN,
            ));
        }
    }
    assert!(bad.is_empty(), "failing: {bad:?}");
}

fn near_symmetric_cohort(template: &Mesh, n: u64) {
    let radius = rms_radius(template);
    let bad: Vec<Outcome> = (0..n)
        .map(|i| fit_known(template, &symmetric_subject(template, i, 1.0)))
        .filter(|o| o.2 > 0.15 * radius)
        .collect();
    assert!(
        bad.is_empty(),
        "subjects with mean correspondence error > 0.15 × RMS radius ({:.3} mm): {bad:?}",
        0.15 * radius
    );
}

#[test]
fn near_symmetric_sphere_subjects_keep_their_correspondence() {
    near_symmetric_cohort(&ellipsoid(DVec3::splat(20.0)), 20);
}

#[test]
fn near_symmetric_ellipsoid_subjects_keep_their_correspondence() {
    near_symmetric_cohort(&ellipsoid(DVec3::new(24.0, 20.0, 16.0)), 20);
}
