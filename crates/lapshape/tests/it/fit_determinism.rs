//! The same fit twice gives bitwise identical positions and reports (timings aside), and so
//! does a fit on 1 and on 2 rayon threads, with the default and with the matrix-free solver; and
//! the matrix-free solver's fit agrees with the exact one.

use crate::support;

use glam::DVec3;
use lapshape::fit::{fit, FitConfig, FitReport, FitResult, NoObserver, SolveStrategy};
use lapshape::shapes::torus;
use support::implicit_mask;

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
    run_with(40, 14, SolveStrategy::default())
}

/// The torus template with `u`×`v` vertices fitted to an elliptic torus by `solver`.
fn run_with(u: usize, v: usize, solver: SolveStrategy) -> FitResult {
    let template = torus(10.0, 3.5, u, v, DVec3::ZERO);
    let c = DVec3::new(2.0, -1.0, 3.0);
    let (big, small) = (12.0, 4.0);
    let ext = DVec3::new(big + small, (big + small) * 0.8, small);
    let mask = implicit_mask(c - ext, c + ext, 0.4, |p| {
        let q = p - c;
        let q = DVec3::new(q.x, q.y / 0.8, q.z);
        let rho = (q.x * q.x + q.y * q.y).sqrt() - big;
        rho * rho + q.z * q.z <= small * small
    });
    let cfg = FitConfig {
        solver,
        ..FitConfig::default()
    };
    fit(&template, &mask, &cfg, None, &mut NoObserver).unwrap()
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

/// A one-thread and a two-thread rayon pool.
fn pools() -> (rayon::ThreadPool, rayon::ThreadPool) {
    let pool = |k| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(k)
            .build()
            .unwrap()
    };
    (pool(1), pool(2))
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
    let (p1, p2) = pools();
    let a = p1.install(run);
    let b = p2.install(run);
    same(&a, &b);
}

#[test]
fn matrix_free_fits_are_identical_on_one_and_two_threads_and_agree_with_low_rank() {
    // 4800 vertices: more than one parallel chunk of the matrix-free passes.
    let mf = || run_with(120, 40, SolveStrategy::MatrixFree);
    let (p1, p2) = pools();
    let a = p1.install(mf);
    let b = p2.install(mf);
    same(&a, &b);
    assert!(a.report.converged);
    assert_eq!(a.report.solver.numeric_factorizations, 0);
    assert_eq!(a.report.solver.cg_unconverged, 0);
    // The exact solver on the same problem.
    let exact = run_with(120, 40, SolveStrategy::LowRank);
    assert!(exact.report.converged);
    let d: Vec<f64> = a
        .fitted
        .positions()
        .iter()
        .zip(exact.fitted.positions())
        .map(|(p, q)| (*p - *q).length())
        .collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let max = d.iter().cloned().fold(0.0, f64::max);
    // ε is 0.05 × 0.4 mm = 0.02 mm: the solvers agree far below it.
    assert!(mean < 1e-3 && max < 1e-2, "mean {mean:e} max {max:e} mm");
    assert!((a.report.qc.dice - exact.report.qc.dice).abs() < 1e-3);
}
