//! Timing probe of the fold check on the benchmark's 20k no-affine fit (ignored).

use glam::DVec3;
use lapshape::fit::{fit, FitConfig, NoObserver};
use lapshape::fixtures::phantom::c2;
use lapshape::synth::{synthesize, SynthSpec};
use lapshape::{Mesh, Volume};

/// Table 1 case 6 of `template` at 0.2 mm (the library's synthetic-target construction).
fn case6(template: &Mesh) -> Volume<u8> {
    let spec = SynthSpec {
        scale: DVec3::new(0.5, 0.7, 0.9),
        rotate_deg: DVec3::new(10.0, 10.0, 0.0),
        warp: None,
        spacing_mm: 0.2,
    };
    synthesize(template, &spec).expect("case 6").mask
}

#[test]
#[ignore = "timing probe"]
fn fold_share_no_affine() {
    let n: usize = std::env::var("PROBE_N")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20000);
    let template = c2(n);
    let mask = case6(&template);
    let cfg = FitConfig {
        affine_refinement: 0,
        ..FitConfig::default()
    };
    let t = std::time::Instant::now();
    let r = fit(&template, &mask, &cfg, None, &mut NoObserver).expect("fit");
    let wall = t.elapsed().as_secs_f64();
    let fold: f64 = r.report.trace.iter().map(|t| t.fold_seconds).sum();
    let solve: f64 = r.report.trace.iter().map(|t| t.solve_seconds).sum();
    let held: usize = r.report.trace.iter().map(|t| t.held_by_fold_check).sum();
    let mut h: u64 = 0xcbf29ce484222325;
    for p in r.fitted.positions() {
        for c in p.to_array() {
            h = (h ^ c.to_bits()).wrapping_mul(0x100000001b3);
        }
    }
    println!(
        "{} vertices: wall {wall:.2} s, {} iterations, fold {fold:.2} s ({:.0} %), solve {solve:.2} s, held {held}, position hash {h:016x}",
        template.n_vertices(),
        r.report.iterations,
        100.0 * fold / wall
    );
}
