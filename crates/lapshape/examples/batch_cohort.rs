//! Write a synthetic cohort for `lapshape batch` and the Snakemake workflow:
//! `cargo run --release -p lapshape --example batch_cohort -- DIR [SUBJECTS] [VERTICES] [SPACING_MM]`
//! (defaults 3 subjects, 3000-vertex C2 phantom template, 0.5 mm). Writes DIR/template.vtk,
//! DIR/sub-XX.nii.gz and DIR/manifest.csv (see `lapshape::batch::synthetic`).

use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(dir) = args.first().map(PathBuf::from) else {
        eprintln!("usage: batch_cohort DIR [SUBJECTS] [VERTICES] [SPACING_MM]");
        return ExitCode::from(2);
    };
    let num = |i: usize, default: f64| -> Option<f64> {
        match args.get(i) {
            None => Some(default),
            Some(t) => t.parse().ok().filter(|v: &f64| v.is_finite() && *v > 0.0),
        }
    };
    let (Some(n), Some(v), Some(s)) = (num(1, 3.0), num(2, 3000.0), num(3, 0.5)) else {
        eprintln!("batch_cohort: SUBJECTS, VERTICES and SPACING_MM must be positive numbers");
        return ExitCode::from(2);
    };
    match lapshape::batch::synthetic::write_phantom_cohort(&dir, n as usize, v as usize, s) {
        Ok(c) => {
            println!("{}", c.manifest.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("batch_cohort: {e}");
            ExitCode::FAILURE
        }
    }
}
