//! The reference differential coordinates of Eq. (2) (`laplacian_reference`): the template's
//! fixed coordinates against the rotation-aware ones (`rotated`, each neighbourhood's local
//! rotation from the template to the current mesh, `laplacian::rotation`) and the affine-aware
//! ones (`affine`, the mesh's global affine motion, `laplacian::affine`).
//!
//! With the paper's placement (moments only, no affine refinement), a stretched, rotated and
//! smoothly warped C2 phantom leaves the deformation a residual rotation to take up: fixed
//! coordinates resist it and slide vertices tangentially, rotated and affine ones follow it. All
//! three reach
//! the surface (Dice ≥ 0.99) without self-intersections; the rotated reference's mean
//! correspondence error against the known map is at most 0.85 × the fixed one's (measured
//! 0.22 mm against 0.32 mm), and the affine reference's at most 0.7 × (measured 0.18 mm, 0.56 ×).

use glam::DVec3;
use lapshape::eval::correspondence_error;
use lapshape::fit::{fit, FitConfig, LaplacianReference, NoObserver};
use lapshape::shapes::phantom::c2;
use lapshape::synth::{synthesize, SynthSpec};

/// Bound on the affine reference's mean correspondence error relative to the fixed one's.
const AFFINE_RATIO: f64 = 0.7;

#[test]
fn rotated_coordinates_follow_a_residual_rotation_that_fixed_ones_resist() {
    let template = c2(3000);
    let spec = SynthSpec {
        scale: DVec3::new(1.1, 0.9, 1.0),
        rotate_deg: DVec3::new(15.0, 10.0, 0.0),
        warp: Some((3.0, 2)),
        spacing_mm: 0.3,
    };
    let target = synthesize(&template, &spec).unwrap();
    let mut errors = Vec::new();
    for reference in [
        LaplacianReference::Template,
        LaplacianReference::Rotated,
        LaplacianReference::Affine,
    ] {
        let cfg = FitConfig {
            affine_refinement: 0,
            laplacian_reference: reference,
            ..FitConfig::default()
        };
        let r = fit(&template, &target.mask, &cfg, None, &mut NoObserver).unwrap();
        let c = correspondence_error(&r.fitted, &target.truth, 1.0).unwrap();
        eprintln!(
            "{reference:?}: Dice {:.4}, self-int. {}, corr. mean {:.3} mm p95 {:.3} mm, {} iterations",
            r.report.qc.dice,
            r.report.qc.self_intersecting_pairs,
            c.mean_mm,
            c.p95_mm,
            r.report.iterations
        );
        assert!(
            r.report.qc.dice >= 0.99,
            "{reference:?}: Dice {}",
            r.report.qc.dice
        );
        assert_eq!(r.report.qc.self_intersecting_pairs, 0, "{reference:?}");
        errors.push(c.mean_mm);
    }
    assert!(
        errors[1] <= 0.85 * errors[0],
        "rotated {:.3} mm vs template {:.3} mm",
        errors[1],
        errors[0]
    );
    assert!(
        errors[2] <= AFFINE_RATIO * errors[0],
        "affine {:.3} mm vs template {:.3} mm",
        errors[2],
        errors[0]
    );
}

/// The report's `affine_after_placement` against known maps: placed by the centre of mass alone,
/// a stretched target and a rotated one leave their stretch and their rotation to the
/// deformation, and the least-squares affine map placed → fitted recovers them.
#[test]
fn the_affine_part_of_the_deformation_is_reported_for_known_maps() {
    let template = c2(1500);
    let cfg = FitConfig::from_toml_str("affine_refinement = 0\n[init]\nmode = \"com\"\n").unwrap();
    let cases = [
        (
            DVec3::new(1.15, 0.9, 1.0),
            DVec3::ZERO,
            [1.15, 1.0, 0.9],
            0.0,
        ),
        (
            DVec3::ONE,
            DVec3::new(0.0, 0.0, 12.0),
            [1.0, 1.0, 1.0],
            12.0,
        ),
    ];
    for (scale, rotate_deg, stretch, angle) in cases {
        let spec = SynthSpec {
            scale,
            rotate_deg,
            warp: None,
            spacing_mm: 0.4,
        };
        let target = synthesize(&template, &spec).unwrap();
        let r = fit(&template, &target.mask, &cfg, None, &mut NoObserver).unwrap();
        let a = r.report.qc.affine_after_placement.unwrap();
        eprintln!(
            "scale {scale} rotate {rotate_deg}: {a:?}, Dice {:.4}",
            r.report.qc.dice
        );
        assert!(r.report.qc.dice > 0.98, "{}", r.report.qc.dice);
        for (got, want) in a.stretch.iter().zip(stretch) {
            assert!((got - want).abs() < 0.01, "{a:?}");
        }
        let volume: f64 = stretch.iter().product();
        assert!((a.determinant - volume).abs() < 0.01, "{a:?}");
        assert!((a.rotation_deg.unwrap() - angle).abs() < 0.5, "{a:?}");
    }
}
