//! The surface fit (`boundary_fit = "surface"`, module `boundary::midpoints`): every target of
//! Eq. (2) moved along its normal by the mean boundary residual at its edges' midpoints, so
//! the faces between the vertices lie on the boundary in the mean.
//!
//! Expectations that do not come from the fit itself:
//! - a ball: a mesh whose vertices lie on the sphere encloses the inscribed polyhedron's volume,
//!   short of the ball's by its chords' sag; fitted to the vertices the fit ends there, fitted
//!   to the surface it must close most of that gap;
//! - the C2 cohort and stretched, rotated and warped VerSe L1 copies (`support/cohorts.rs`, the
//!   benchmark's `warps` subjects and another shape): the labels are voxelised from known truth
//!   meshes, which reach Dice 1.000 against them, so the Dice of a fit is limited by the fit.
//!
//! Measured (release build): the ball's fitted volume 898.58 mm³ to the vertices (inscribed
//! polyhedron 896.99, ball 904.78) and 904.77 mm³ to the surface; C2 subjects 0–2 Dice
//! 0.9938 / 0.9930 / 0.9938 → 0.9968 / 0.9964 / 0.9965 with the correspondence error 0.107 /
//! 0.099 / 0.108 → 0.100 / 0.092 / 0.099 mm; VerSe L1 copies 0–2 Dice 0.9938 / 0.9943 / 0.9935
//! → 0.9970 / 0.9970 / 0.9966, error 0.142 / 0.139 / 0.149 → 0.120 / 0.124 / 0.134 mm. No fit
//! has a self-intersection.

use crate::support;

use glam::DVec3;
use lapshape::fit::{fit, BoundaryFit, FitConfig, NoObserver};
use lapshape::mesh::moments::signed_volume;
use lapshape::shapes::icosphere::icosphere;
use lapshape::shapes::phantom::c2;
use lapshape::Mesh;
use support::cohorts::{
    c2_subject, fit_measured, verse_subject, verse_template, Subject, VERSE_SEG,
};

fn config(b: BoundaryFit) -> FitConfig {
    FitConfig {
        boundary_fit: b,
        ..FitConfig::default()
    }
}

#[test]
fn the_surface_fit_closes_the_chord_deficit_of_a_ball() {
    let r = 6.0;
    let mask = support::implicit_mask(DVec3::splat(-r), DVec3::splat(r), 0.12, |p| p.length() <= r);
    let ball = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
    // The independent expectation: the same icosphere with its vertices on the sphere.
    let inscribed = signed_volume(&icosphere(3, r, DVec3::ZERO));
    let deficit = (ball - inscribed) / ball;
    assert!(
        deficit > 0.008 && deficit < 0.02,
        "inscribed deficit {deficit}"
    );
    let template = icosphere(3, 4.0, DVec3::new(0.3, -0.2, 0.1));
    let mut errors = Vec::new();
    for b in [BoundaryFit::Vertices, BoundaryFit::Surface] {
        let fitted = fit(&template, &mask, &config(b), None, &mut NoObserver).unwrap();
        let v = signed_volume(&fitted.fitted);
        eprintln!("{b:?}: volume {v:.2} mm³, ball {ball:.2}, inscribed {inscribed:.2}");
        assert_eq!(fitted.report.qc.self_intersecting_pairs, 0, "{b:?}");
        errors.push((v - ball) / ball);
    }
    // Fitted to the vertices, the fit is the inscribed polyhedron (to a quarter of its deficit).
    assert!(
        (errors[0] + deficit).abs() <= 0.25 * deficit,
        "vertices: {:.4} vs inscribed {:.4}",
        errors[0],
        -deficit
    );
    // Fitted to the surface, at most a fifth of that deficit is left.
    assert!(
        errors[1].abs() <= 0.2 * deficit,
        "surface: volume error {:.4} vs inscribed deficit {deficit:.4}",
        errors[1]
    );
}

/// (Dice, self-intersecting pairs, mean correspondence error mm) of `s` fitted with `b`.
fn fit_with(template: &Mesh, s: &Subject, b: BoundaryFit) -> (f64, usize, f64) {
    fit_measured(template, s, &config(b), &format!("{b:?}"))
}

/// Both fits of `s` free of self-intersections, the surface fit's Dice at least 0.002 higher
/// and its correspondence error no larger.
fn assert_surface_better(s: &Subject, vertices: (f64, usize, f64), surface: (f64, usize, f64)) {
    assert_eq!((vertices.1, surface.1), (0, 0), "{}", s.name);
    assert!(
        surface.0 >= vertices.0 + 0.002,
        "{}: Dice {} vs {}",
        s.name,
        surface.0,
        vertices.0
    );
    assert!(
        surface.2 <= vertices.2,
        "{}: correspondence {:.3} vs {:.3} mm",
        s.name,
        surface.2,
        vertices.2
    );
}

#[test]
fn the_surface_fit_raises_the_dice_of_warped_subjects() {
    let template = c2(3000);
    for seed in 0..3 {
        let s = c2_subject(&template, seed, 0.3);
        let vertices = fit_with(&template, &s, BoundaryFit::Vertices);
        let surface = fit_with(&template, &s, BoundaryFit::Surface);
        assert!(surface.0 >= 0.995, "{}: Dice {}", s.name, surface.0);
        assert_surface_better(&s, vertices, surface);
    }
}

#[test]
fn the_surface_fit_on_stretched_rotated_and_warped_vertebrae() {
    let image = lapshape::io::image::read_image(std::path::Path::new(VERSE_SEG))
        .unwrap()
        .volume;
    let template = verse_template(&image, 20, 3000);
    for seed in 0..3 {
        let s = verse_subject(&template, seed, 0.5);
        let vertices = fit_with(&template, &s, BoundaryFit::Vertices);
        let surface = fit_with(&template, &s, BoundaryFit::Surface);
        assert_surface_better(&s, vertices, surface);
    }
}
