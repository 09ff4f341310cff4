//! Measurements behind the defaults in docs/fit.md (ignored by default; run with
//! `cargo test -p lapshape --test fit_experiments -- --ignored --nocapture`).

mod fit_support;

use fit_support::{coord_sd, implicit_mask};
use glam::DVec3;
use lapshape::align::InitMode;
use lapshape::fit::{fit, FitConfig, LaplacianReference, NoObserver};
use lapshape::fixtures::icosphere;

#[test]
#[ignore]
fn ellipsoid_without_scaling() {
    let center = DVec3::new(12.0, -30.0, 5.0);
    let ax = DVec3::new(14.0, 10.0, 7.0);
    let template = icosphere(4, 10.0, DVec3::ZERO);
    let mask = implicit_mask(center - ax, center + ax, 0.5, |p| {
        ((p - center) / ax).length_squared() <= 1.0
    });
    for init in [
        InitMode::Com,
        InitMode::Moments,
        InitMode::MomentsScale { isotropic: true },
    ] {
        for reference in [LaplacianReference::Current, LaplacianReference::Template] {
            let cfg = FitConfig {
                init,
                laplacian_reference: reference,
                ..FitConfig::default()
            };
            let r = fit(&template, &mask, &cfg, None, &mut NoObserver).unwrap();
            let rep = &r.report;
            let mut worst = 0.0f64;
            let mut mean = 0.0;
            for p in r.fitted.positions() {
                let q = (*p - center) / ax;
                let d = ((q.length() - 1.0) * ax.min_element()).abs();
                worst = worst.max(d);
                mean += d;
            }
            mean /= r.fitted.n_vertices() as f64;
            let rel = coord_sd(&r.fitted) / coord_sd(&template);
            let tot = |f: fn(&lapshape::fit::IterationRecord) -> f64| {
                rep.trace.iter().map(f).sum::<f64>()
            };
            eprintln!(
                "  search {:.3} guard {:.3} solve {:.3} pcg its {}",
                tot(|t| t.search_seconds),
                tot(|t| t.guard_seconds),
                tot(|t| t.solve_seconds),
                rep.solver.pcg_iterations
            );
            eprintln!(
                "{init:?} {reference:?}: it {} conv {} fact {} wall {:.3}s mean {mean:.3} worst {worst:.3} relSD {rel:.3?}",
                rep.iterations, rep.converged, rep.numeric_factorizations, rep.wall_seconds
            );
        }
    }
}

#[test]
#[ignore]
fn solver_timings() {
    use lapshape::fit::{NormalSystem, SolveStrategy};
    use lapshape::laplacian::Laplacian;
    use std::time::Instant;
    let mesh = icosphere(5, 10.0, DVec3::ZERO);
    let n = mesh.n_vertices();
    let lap = Laplacian::uniform(&mesh, 1);
    let t = Instant::now();
    let mut sys = NormalSystem::new(&lap, SolveStrategy::PerLevel).unwrap();
    eprintln!(
        "n {n} nnz {} symbolic {:.3}s",
        sys.nnz(),
        t.elapsed().as_secs_f64()
    );
    let v = mesh.positions().to_vec();
    let ltl = sys.ltl_apply(&v);
    let c: Vec<DVec3> = v.iter().map(|p| *p * 1.01).collect();
    let s1: Vec<f64> = (0..n)
        .map(|i| if i % 10 == 0 { 0.0 } else { 1.0 })
        .collect();
    let s2: Vec<f64> = (0..n)
        .map(|i| if i % 10 == 1 { 0.0 } else { 1.0 })
        .collect();
    let t = Instant::now();
    let x = sys.solve(20.0, &s1, &c, &ltl, &v).unwrap();
    eprintln!("factor+solve {:.4}s", t.elapsed().as_secs_f64());
    let t = Instant::now();
    let _ = sys.solve(20.0, &s1, &c, &ltl, &x).unwrap();
    eprintln!("solve only {:.4}s", t.elapsed().as_secs_f64());
    let t = Instant::now();
    let _ = sys.solve(20.0, &s2, &c, &ltl, &x).unwrap();
    eprintln!(
        "pcg {:.4}s stats {:?}",
        t.elapsed().as_secs_f64(),
        sys.stats()
    );
}
