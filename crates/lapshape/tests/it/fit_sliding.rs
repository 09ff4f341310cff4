//! The sliding data term (`tangential_weight`, module `fit::solver::sliding`): a constrained
//! vertex held on the tangent plane at its boundary point instead of at the point itself.
//!
//! On the first three subjects of the C2 cohort (`support/cohorts.rs`: order-swapping scales,
//! rotations up to 30°, a smooth 2 mm warp, 0.3 mm voxels, the same subjects as the benchmark's
//! `warps` group), `tangential_weight = 0` (γ₀ = 0, rising to 1 at α_min) against the paper's point-to-point term (γ₀ = 1):
//! each fit still reaches Dice ≥ 0.99 without self-intersections, and its mean correspondence
//! error against the known map is at most 0.9 × the paper's (measured 0.085–0.090 mm against
//! 0.099–0.108 mm).

use crate::support;

use lapshape::eval::correspondence_error;
use lapshape::fit::{fit, FitConfig, NoObserver};
use lapshape::shapes::phantom::c2;
use support::cohorts::{c2_subject, mean_edge};

#[test]
fn sliding_lowers_the_correspondence_error_of_warped_subjects() {
    let template = c2(3000);
    for seed in 0..3 {
        let s = c2_subject(&template, seed, 0.3);
        let mut errors = Vec::new();
        for gamma in [1.0, 0.0] {
            let cfg = FitConfig {
                tangential_weight: gamma,
                ..FitConfig::default()
            };
            let r = fit(&template, &s.mask, &cfg, None, &mut NoObserver).unwrap();
            let c = correspondence_error(&r.fitted, &s.truth, mean_edge(&template)).unwrap();
            eprintln!(
                "{} γ₀ = {gamma}: Dice {:.4}, self-int. {}, corr. mean {:.3} mm p95 {:.3} mm, {} \
                 iterations",
                s.name,
                r.report.qc.dice,
                r.report.qc.self_intersecting_pairs,
                c.mean_mm,
                c.p95_mm,
                r.report.iterations
            );
            assert!(r.report.qc.dice >= 0.99, "{} γ₀ = {gamma}", s.name);
            assert_eq!(
                r.report.qc.self_intersecting_pairs, 0,
                "{} γ₀ = {gamma}",
                s.name
            );
            errors.push(c.mean_mm);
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
