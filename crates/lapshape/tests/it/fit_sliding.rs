//! The sliding data term (`tangential_weight`, module `fit::solver::sliding`): a constrained
//! vertex held on the tangent plane at its boundary point instead of at the point itself.
//!
//! On the first three subjects of the C2 cohort (`support/cohorts.rs`: order-swapping scales,
//! rotations up to 30°, a smooth 2 mm warp, 0.3 mm voxels, the same subjects as the benchmark's
//! `warps` group), `tangential_weight = 0` (γ₀ = 0, rising to 1 at α_min) against the paper's
//! point-to-point term (γ₀ = 1): each fit still reaches Dice ≥ 0.99 without self-intersections,
//! and its mean correspondence error against the known map is at most 0.9 × the paper's
//! (measured 0.084, 0.082, 0.087 mm against 0.107, 0.099, 0.108 mm).
//!
//! The same on subjects of another shape: the first three stretched, rotated and warped copies
//! of a 3,000-vertex genus-1 VerSe L1 template (`verse_subject`, 0.5 mm voxels). Each fit
//! reaches Dice ≥ 0.99 without self-intersections with either term, and the sliding term's
//! error is at most 0.95 × the paper's (measured 0.127, 0.114, 0.117 mm against 0.142, 0.139,
//! 0.149 mm).

use crate::support;

use lapshape::fit::FitConfig;
use lapshape::shapes::phantom::c2;
use lapshape::Mesh;
use support::cohorts::{
    c2_subject, fit_measured, verse_subject, verse_template, Subject, VERSE_SEG,
};

#[test]
fn sliding_lowers_the_correspondence_error_of_warped_subjects() {
    let template = c2(3000);
    for seed in 0..3 {
        let s = c2_subject(&template, seed, 0.3);
        let mut errors = Vec::new();
        for gamma in [1.0, 0.0] {
            let (dice, pairs, error) = fit_with(&template, &s, gamma);
            assert!(dice >= 0.99, "{} γ₀ = {gamma}", s.name);
            assert_eq!(pairs, 0, "{} γ₀ = {gamma}", s.name);
            errors.push(error);
        }
        assert!(
            errors[1] <= 0.9 * errors[0],
            "{}: sliding {:.3} mm vs point to point {:.3} mm",
            s.name,
            errors[1],
            errors[0]
        );
    }
}

/// (Dice, self-intersecting pairs, mean correspondence error mm) of `s` fitted with `gamma`.
fn fit_with(template: &Mesh, s: &Subject, gamma: f64) -> (f64, usize, f64) {
    let cfg = FitConfig {
        tangential_weight: gamma,
        ..FitConfig::default()
    };
    fit_measured(template, s, &cfg, &format!("γ₀ = {gamma}"))
}

#[test]
fn sliding_on_stretched_rotated_and_warped_vertebrae() {
    let image = lapshape::io::image::read_image(std::path::Path::new(VERSE_SEG))
        .unwrap()
        .volume;
    let template = verse_template(&image, 20, 3000);
    for seed in 0..3 {
        let s = verse_subject(&template, seed, 0.5);
        let paper = fit_with(&template, &s, 1.0);
        let sliding = fit_with(&template, &s, 0.0);
        for (name, (dice, pairs, _)) in [("paper", paper), ("sliding", sliding)] {
            assert!(dice >= 0.99, "{} {name}: Dice {dice}", s.name);
            assert_eq!(pairs, 0, "{} {name}", s.name);
        }
        assert!(
            sliding.2 <= 0.95 * paper.2,
            "{}: sliding {:.3} mm vs point to point {:.3} mm",
            s.name,
            sliding.2,
            paper.2
        );
    }
}
