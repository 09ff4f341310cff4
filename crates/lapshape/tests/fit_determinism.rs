//! The same fit twice gives bitwise identical positions and reports (timings aside), and so
//! does a fit on 1 and on 2 rayon threads.

mod fit_support;

use fit_support::implicit_mask;
use glam::DVec3;
use lapshape::fit::{fit, FitConfig, FitReport, FitResult, NoObserver};
use lapshape::fixtures::torus;

fn strip_timings(mut r: FitReport) -> FitReport {
    r.wall_seconds = 0.0;
    for t in &mut r.trace {
        t.seconds = 0.0;
        t.search_seconds = 0.0;
        t.guard_seconds = 0.0;
        t.solve_seconds = 0.0;
        t.fold_seconds = 0.0;
    }
    r
}

fn run() -> FitResult {
    let template = torus(10.0, 3.5, 40, 14, DVec3::ZERO);
    let c = DVec3::new(2.0, -1.0, 3.0);
    let (big, small) = (12.0, 4.0);
    let ext = DVec3::new(big + small, (big + small) * 0.8, small);
    let mask = implicit_mask(c - ext, c + ext, 0.4, |p| {
        let q = p - c;
        let q = DVec3::new(q.x, q.y / 0.8, q.z);
        let rho = (q.x * q.x + q.y * q.y).sqrt() - big;
        rho * rho + q.z * q.z <= small * small
    });
    fit(
        &template,
        &mask,
        &FitConfig::default(),
        None,
        &mut NoObserver,
    )
    .unwrap()
}

fn same(a: &FitResult, b: &FitResult) {
    assert_eq!(a.fitted.positions(), b.fitted.positions());
    assert_eq!(a.placed.positions(), b.placed.positions());
    assert_eq!(a.constraints, b.constraints);
    let (ra, rb) = (
        strip_timings(a.report.clone()),
        strip_timings(b.report.clone()),
    );
    assert_eq!(ra, rb);
    assert_eq!(
        serde_json::to_string(&ra).unwrap(),
        serde_json::to_string(&rb).unwrap()
    );
}

#[test]
fn repeated_fits_are_identical() {
    let a = run();
    let b = run();
    assert!(a.report.converged && a.report.iterations > 3);
    same(&a, &b);
}

#[test]
fn one_and_two_threads_give_identical_fits() {
    let p1 = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let p2 = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let a = p1.install(run);
    let b = p2.install(run);
    same(&a, &b);
}
