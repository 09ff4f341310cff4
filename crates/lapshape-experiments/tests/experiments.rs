//! Acceptance tests of the experiment runners (Figs. 1, 2, 4 and Table 2) on small inputs. The
//! full-size run with variants is the example `paper_run`.

use lapshape::shapes::phantom;
use lapshape::voxelize::{grid_around, voxelize};
use lapshape_experiments::paper::{run_paper_with, PaperConfig};
use lapshape_experiments::rigidity::{run_rigidity, RigidityConfig};
use lapshape_experiments::snowman::{run_snowman, SnowmanConfig};

fn log(s: &str) {
    eprintln!("{s}");
}

#[test]
fn rigidity_larger_alpha_spreads_the_pull_over_more_vertices() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = RigidityConfig {
        level: 3,
        ..RigidityConfig::default()
    };
    let r = run_rigidity(&cfg, dir.path(), &mut log).unwrap();
    assert_eq!(r.rows.len(), 3);
    for w in r.rows.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        assert!(b.alpha > a.alpha);
        // The paper's claim: a larger α moves more vertices together, with a lower peak.
        assert!(b.moved > a.moved, "moved {} !> {}", b.moved, a.moved);
        assert!(b.peak_mm < a.peak_mm, "peak {} !< {}", b.peak_mm, a.peak_mm);
        assert!(b.spread_mm > a.spread_mm);
    }
    // The pull never overshoots and always moves the driven vertex toward the reference.
    assert!(r
        .rows
        .iter()
        .all(|x| x.peak_mm > 0.0 && x.peak_mm < cfg.pull_mm));
    for f in [
        "fig1_rigidity.svg",
        "fig1_rigidity.png",
        "rigidity.csv",
        "rigidity_alpha5.vtk",
    ] {
        assert!(dir.path().join(f).is_file(), "{f} missing");
    }
}

#[test]
fn snowman_periods_follow_the_progressive_schedule() {
    let dir = tempfile::tempdir().unwrap();
    let target_mesh = phantom::snowman(3000);
    let grid = grid_around(&target_mesh, 0.5, 2.0).unwrap();
    let target = voxelize(&target_mesh, grid.dims, grid.affine).unwrap();
    let template = phantom::sphere(1000);
    let r = run_snowman(
        &template,
        &target,
        &SnowmanConfig::default(),
        dir.path(),
        &mut log,
    )
    .unwrap();
    assert_eq!(r.periods.len(), 6);
    assert_eq!(r.periods[0].alpha, 50.0);
    assert_eq!(r.periods.last().unwrap().alpha, 1.0);
    for w in r.periods.windows(2) {
        assert!(w[1].alpha < w[0].alpha);
        assert_eq!(w[1].first_iteration, w[0].first_iteration + w[0].iterations);
    }
    assert_eq!(
        r.trace.len(),
        r.periods.iter().map(|p| p.iterations).sum::<usize>()
    );
    assert!(r.eval.dice > 0.9, "Dice {}", r.eval.dice);
    for f in [
        "fig2_snowman.svg",
        "fig2_snowman.png",
        "snowman_period6.vtk",
        "snowman.csv",
    ] {
        assert!(dir.path().join(f).is_file(), "{f} missing");
    }
}

#[test]
fn paper_experiment_on_a_small_template_has_table2_rows_and_plausible_values() {
    let dir = tempfile::tempdir().unwrap();
    let template = phantom::c2(1500);
    // The engine's defaults: the α = 20 stage of cases 2 and 6 once settled into a cycle here
    // (guard drops alternating) and ran to the iteration cap; the sticky guard ends that, so
    // every case must converge.
    let cfg = PaperConfig::new(0.4);
    let r = run_paper_with(&template, &cfg, dir.path(), &mut log).unwrap();
    assert_eq!(r.cases.len(), 6);
    assert_eq!(r.fig4.len(), 3);
    for c in &r.cases {
        assert!(c.converged, "{} did not converge", c.name);
        assert!(c.eval.dice >= 0.95, "{}: Dice {}", c.name, c.eval.dice);
        let rel = c.eval.relative_sd.unwrap();
        // Relative SD (Eq. 7) follows the applied scale: on the same side of 1, and within 0.25
        // (the paper's own Table 2 deviates by up to 0.17; a coarse 1500-vertex template on a
        // 0.4 mm grid shrinks less along its thin z axis).
        for a in 0..3 {
            assert!(
                (rel[a] - 1.0) * (c.scale[a] - 1.0) > 0.0,
                "{}: {rel:?}",
                c.name
            );
            assert!((rel[a] - c.scale[a]).abs() < 0.25, "{}: {rel:?}", c.name);
        }
        let v = c.eval.volume_mm3 / c.target_volume_mm3;
        assert!((v - 1.0).abs() < 0.1, "{}: volume ratio {v}", c.name);
    }
    let table = std::fs::read_to_string(dir.path().join("table2.csv")).unwrap();
    let first: Vec<&str> = table
        .lines()
        .map(|l| l.trim_start_matches('"').split(',').next().unwrap())
        .collect();
    for row in [
        "Result volume (mm³)",
        "Volume overlap (Dice",
        "Avg. of edge length (mm)",
        "SD of edge length (mm)",
        "Max. of edge length (mm)",
        "Min. of edge length (mm)",
        "SD of x coordinate (mm)",
        "Relative SD of z (Eq. 7)",
        "Correspondence error mean (mm)",
        "Surface distance p95 (mm)",
    ] {
        assert!(
            first.iter().any(|l| l.starts_with(row)),
            "row {row} missing"
        );
    }
    assert_eq!(table.lines().next().unwrap().split(',').count(), 8);
    for f in [
        "fig4.md",
        "fig4.csv",
        "landmarks.csv",
        "case6_fitted.vtk",
        "table2.md",
    ] {
        assert!(dir.path().join(f).is_file(), "{f} missing");
    }
}
