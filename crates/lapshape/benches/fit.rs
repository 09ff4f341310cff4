//! Fit benchmark: the genus-3 C2 phantom (≈8k and ≈20k vertices) fitted to Table 1 case 6
//! (scale [0.5, 0.7, 0.9], rotation x 10°, y 10° about the centroid) voxelised at 0.2 mm.
//!
//! Prints, for each size, the wall seconds, iterations and numeric factorizations of the default
//! per-level strategy and of the naive strategy (a factorization every iteration) and their
//! ratio, then runs criterion on the default fit.
//!
//! `cargo bench -p lapshape --bench fit`

use std::hint::black_box;
use std::time::Instant;

use criterion::{criterion_group, criterion_main, Criterion};
use glam::{DMat3, DVec3};
use lapshape::fit::{fit, FitConfig, NoObserver, SolveStrategy};
use lapshape::fixtures::phantom::c2;
use lapshape::mesh::moments::volume_moments;
use lapshape::voxelize::{grid_around, voxelize};
use lapshape::{Mesh, Volume};

/// Case 6 of Table 1 applied to `template` about its centroid, voxelised at 0.2 mm.
fn case6(template: &Mesh) -> Volume<u8> {
    let c = volume_moments(template).expect("closed phantom").centroid;
    let a = DMat3::from_rotation_y(10f64.to_radians())
        * DMat3::from_rotation_x(10f64.to_radians())
        * DMat3::from_diagonal(DVec3::new(0.5, 0.7, 0.9));
    let target = Mesh::new(
        template
            .positions()
            .iter()
            .map(|&p| c + a * (p - c))
            .collect(),
        template.faces().to_vec(),
    )
    .expect("transformed phantom");
    let grid = grid_around(&target, 0.2, 2.0).expect("grid");
    voxelize(&target, grid.dims, grid.affine).expect("voxelise")
}

fn run(template: &Mesh, mask: &Volume<u8>, solver: SolveStrategy) -> (f64, usize, usize, bool) {
    let cfg = FitConfig {
        solver,
        ..FitConfig::default()
    };
    let t = Instant::now();
    let r = fit(template, mask, &cfg, None, &mut NoObserver).expect("fit");
    (
        t.elapsed().as_secs_f64(),
        r.report.iterations,
        r.report.numeric_factorizations,
        r.report.converged,
    )
}

fn bench(c: &mut Criterion) {
    let mut cases = Vec::new();
    for n in [8000usize, 20000] {
        let template = c2(n);
        let mask = case6(&template);
        let (tp, ip, fp, cp) = run(&template, &mask, SolveStrategy::PerLevel);
        let (tn, in_, fn_, cn) = run(&template, &mask, SolveStrategy::Refactor);
        println!(
            "c2 {} vertices, case 6 at 0.2 mm ({:?} voxels): per-level {tp:.3} s ({ip} iterations, \
             {fp} factorizations, converged {cp}); naive {tn:.3} s ({in_} iterations, {fn_} \
             factorizations, converged {cn}); naive/per-level = {:.2}",
            template.n_vertices(),
            mask.dims(),
            tn / tp
        );
        cases.push((n, template, mask));
    }
    let mut g = c.benchmark_group("fit_c2_case6");
    g.sample_size(10);
    for (n, template, mask) in &cases {
        g.bench_function(format!("{n}"), |b| {
            b.iter(|| {
                black_box(
                    fit(template, mask, &FitConfig::default(), None, &mut NoObserver).expect("fit"),
                )
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
