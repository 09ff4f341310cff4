//! The full-size paper run with its variants, a measurement probe:
//! `LAPSHAPE_PAPER_OUT=DIR cargo run --release -p lapshape-experiments --example paper_run`.
//!
//! Environment: `LAPSHAPE_PAPER_VERTICES` (8000), `LAPSHAPE_PAPER_SPACING` (0.2 mm),
//! `LAPSHAPE_PAPER_INIT` (com, moments, moments_scale), `LAPSHAPE_PAPER_TBOUND` (mm),
//! `LAPSHAPE_PAPER_ONLY` (skip Figs. 1 and 2). Prints Table 2 and Fig. 4.

use std::path::PathBuf;

use lapshape::align::InitMode;
use lapshape::shapes::phantom;
use lapshape::voxelize::{grid_around, voxelize};
use lapshape_experiments::paper::{run_paper_with, PaperConfig};
use lapshape_experiments::rigidity::{run_rigidity, RigidityConfig};
use lapshape_experiments::snowman::{run_snowman, SnowmanConfig};

fn log(s: &str) {
    eprintln!("{s}");
}

fn main() {
    let out = std::env::var("LAPSHAPE_PAPER_OUT")
        .map(PathBuf::from)
        .unwrap_or_else(|_| std::env::temp_dir().join("lapshape-paper"));
    let n: usize = std::env::var("LAPSHAPE_PAPER_VERTICES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(8000);
    let spacing: f64 = std::env::var("LAPSHAPE_PAPER_SPACING")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.2);
    let mut cfg = PaperConfig::new(spacing);
    match std::env::var("LAPSHAPE_PAPER_INIT").as_deref() {
        Ok("com") => cfg.fit.init = InitMode::Com,
        Ok("moments") => cfg.fit.init = InitMode::Moments,
        Ok("moments_scale") => cfg.fit.init = InitMode::MomentsScale { isotropic: false },
        Ok(other) => panic!("unknown LAPSHAPE_PAPER_INIT {other}"),
        Err(_) => {}
    }
    if let Some(t) = std::env::var("LAPSHAPE_PAPER_TBOUND")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        cfg.fit.t_boundary_max = lapshape::fit::Length::Mm(t);
    }
    let template = phantom::c2(n);
    let r = run_paper_with(&template, &cfg, &out, &mut log).unwrap();
    eprintln!(
        "{}",
        std::fs::read_to_string(out.join("table2.md")).unwrap()
    );
    eprintln!("{}", std::fs::read_to_string(out.join("fig4.md")).unwrap());
    eprintln!("total {:.1} s", r.seconds);
    if std::env::var("LAPSHAPE_PAPER_ONLY").is_ok() {
        return;
    }
    run_rigidity(&RigidityConfig::default(), &out.join("rigidity"), &mut log).unwrap();
    let snow = phantom::snowman(6000);
    let grid = grid_around(&snow, 0.3, 2.0).unwrap();
    let target = voxelize(&snow, grid.dims, grid.affine).unwrap();
    run_snowman(
        &phantom::sphere(2500),
        &target,
        &SnowmanConfig::default(),
        &out.join("snowman"),
        &mut log,
    )
    .unwrap();
}
