//! Early acceptance tests of the fit on analytic targets: a sphere template on an ellipsoid, a
//! torus template on a scaled torus.

use crate::support;

use glam::DVec3;
use lapshape::fit::{fit, FitConfig, NoObserver};
use lapshape::shapes::{icosphere, torus};
use support::{coord_sd, implicit_mask, mean_edge};

#[test]
fn icosphere_fits_an_ellipsoid() {
    let center = DVec3::new(12.0, -30.0, 5.0);
    let ax = DVec3::new(14.0, 10.0, 7.0);
    let template = icosphere(4, 10.0, DVec3::ZERO);
    let mask = implicit_mask(center - ax, center + ax, 0.5, |p| {
        ((p - center) / ax).length_squared() <= 1.0
    });
    let r = fit(
        &template,
        &mask,
        &FitConfig::default(),
        None,
        &mut NoObserver,
    )
    .unwrap();
    let rep = &r.report;
    eprintln!(
        "iterations {} converged {} factorizations {} pcg {:?} wall {:.3}s",
        rep.iterations,
        rep.converged,
        rep.solver.numeric_factorizations,
        rep.solver,
        rep.wall_seconds
    );
    for t in rep.trace.iter().step_by(5) {
        eprintln!("{t:?}");
    }
    assert!(rep.converged);
    // The default solver ("auto") on an image of 0.3M voxels: the direct solver's 17 MB work
    // space alone exceeds two bytes per voxel, but the default data term slides
    // (tangential_weight 0 at α_max), so the exact low-rank solver ran, and the report says so.
    assert!(mask.data().len() < 1_000_000);
    assert_eq!(rep.config.solver, lapshape::fit::SolveStrategy::LowRank);
    // With the paper's point-to-point term it is the hybrid one (matrix-free until a level runs
    // long).
    let paper = fit(&template, &mask, &FitConfig::paper(), None, &mut NoObserver).unwrap();
    assert_eq!(
        paper.report.config.solver,
        lapshape::fit::SolveStrategy::Hybrid
    );
    // Every vertex on the ellipsoid: |q/ax| = 1 within about half a voxel.
    let mut worst = 0.0f64;
    for p in r.fitted.positions() {
        let q = (*p - center) / ax;
        let d = (q.length() - 1.0) * ax.min_element();
        worst = worst.max(d.abs());
    }
    eprintln!("worst radial deviation {worst:.3} mm");
    assert!(worst < 0.5, "{worst}");
    let rel = coord_sd(&r.fitted) / coord_sd(&template);
    let want = ax / 10.0;
    eprintln!("relative SD {rel:?} want {want:?}");
    assert!((rel - want).abs().max_element() < 0.03, "{rel:?}");
    // The fitted mesh keeps the template's connectivity.
    assert_eq!(r.fitted.faces(), template.faces());
    eprintln!("edge {} -> {}", mean_edge(&template), mean_edge(&r.fitted));
}

#[test]
fn torus_fits_a_scaled_torus() {
    let (big, small) = (12.0, 4.0);
    let template = torus(10.0, 3.0, 48, 16, DVec3::ZERO);
    let s = DVec3::new(1.2, 1.2, 1.3);
    let c = DVec3::new(-3.0, 4.0, 20.0);
    let lo = c - DVec3::new(big + small, big + small, small);
    let hi = c + DVec3::new(big + small, big + small, small);
    let _ = s;
    let mask = implicit_mask(lo, hi, 0.5, |p| {
        let q = p - c;
        let rho = (q.x * q.x + q.y * q.y).sqrt() - big;
        rho * rho + q.z * q.z <= small * small
    });
    let r = fit(
        &template,
        &mask,
        &FitConfig::default(),
        None,
        &mut NoObserver,
    )
    .unwrap();
    let rep = &r.report;
    eprintln!(
        "iterations {} converged {} factorizations {} wall {:.3}s placement {:?}",
        rep.iterations,
        rep.converged,
        rep.solver.numeric_factorizations,
        rep.wall_seconds,
        rep.placement
    );
    assert!(rep.converged);
    let mut worst = 0.0f64;
    for p in r.fitted.positions() {
        let q = *p - c;
        let rho = (q.x * q.x + q.y * q.y).sqrt() - big;
        let d = (rho * rho + q.z * q.z).sqrt() - small;
        worst = worst.max(d.abs());
    }
    eprintln!("worst tube deviation {worst:.3} mm");
    assert!(worst < 0.5, "{worst}");
}

/// The QC's self-intersection count (taken from the fold check's incremental checker when that
/// is on) equals the full test on the fitted mesh, also for a template that intersects itself
/// from the start: two interpenetrating spheres in one mesh, fitted to their union.
#[test]
fn qc_self_intersections_match_the_full_test() {
    use lapshape::mesh::self_intersections::count_self_intersections;
    use lapshape::Mesh;
    let (c1, c2) = (DVec3::new(-4.0, 0.0, 0.0), DVec3::new(4.0, 0.0, 0.0));
    let (a, b) = (icosphere(3, 7.0, c1), icosphere(3, 7.0, c2));
    let mut positions = a.positions().to_vec();
    positions.extend_from_slice(b.positions());
    let off = a.n_vertices() as u32;
    let mut faces = a.faces().to_vec();
    faces.extend(b.faces().iter().map(|f| f.map(|v| v + off)));
    let template = Mesh::new(positions, faces).unwrap();
    assert!(count_self_intersections(&template) > 0);
    let mask = implicit_mask(
        DVec3::new(-13.0, -9.0, -9.0),
        DVec3::new(13.0, 9.0, 9.0),
        0.5,
        |p| (p - c1).length() <= 8.0 || (p - c2).length() <= 8.0,
    );
    for fold_check in [true, false] {
        let cfg = FitConfig {
            fold_check,
            max_iterations: 30,
            ..FitConfig::default()
        };
        let r = fit(&template, &mask, &cfg, None, &mut NoObserver).unwrap();
        let full = count_self_intersections(&r.fitted);
        assert!(full > 0, "the spheres still interpenetrate");
        assert_eq!(
            r.report.qc.self_intersecting_pairs, full,
            "fold_check {fold_check}"
        );
    }
}
