//! `lapshape phantom-study -o DIR [--per-group N] [--vertices V] [--spacing MM] [--bump MM]
//! [--seed S]`: a generated two-group study of the C2 phantom with a known group difference,
//! ready for `lapshape batch` and `lapshape stats`.

use std::path::PathBuf;

use anyhow::{bail, Result};
use lapshape_stats::synthetic::{write_phantom_study, PhantomStudyOptions};

/// Arguments of `lapshape phantom-study`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output folder: template.vtk, manifest.csv, truth.vtk, one sub-XX.nii.gz per subject.
    #[arg(long, short)]
    pub output: PathBuf,
    /// Subjects per group (groups `a` and `b`, alternating).
    #[arg(long, default_value_t = 10)]
    pub per_group: usize,
    /// Approximate template vertex count.
    #[arg(long, default_value_t = 1500)]
    pub vertices: usize,
    /// Voxel spacing of the images, mm.
    #[arg(long, default_value_t = 0.5)]
    pub spacing: f64,
    /// Height of group b's planted bump along the outward normal, mm.
    #[arg(long, default_value_t = 1.5, allow_hyphen_values = true)]
    pub bump: f64,
    /// Seed of the subjects' variation and poses.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Replace existing files in the folder.
    #[arg(long)]
    pub force: bool,
}

/// Run `lapshape phantom-study`.
pub fn run(args: Args) -> Result<()> {
    if !(2..=500).contains(&args.per_group) {
        bail!(
            "--per-group {}: use 2 to 500 subjects per group",
            args.per_group
        );
    }
    if !(500..=50_000).contains(&args.vertices) {
        bail!("--vertices {}: use 500 to 50000", args.vertices);
    }
    if !(args.spacing >= 0.1 && args.spacing <= 2.0) {
        bail!("--spacing {}: use 0.1 to 2 mm", args.spacing);
    }
    if args.bump.is_nan() || args.bump.abs() > 3.0 {
        bail!("--bump {}: use at most 3 mm in size", args.bump);
    }
    let manifest = args.output.join("manifest.csv");
    if manifest.exists() && !args.force {
        return Err(lapshape::Error::new(
            lapshape::ErrorKind::OutputExists,
            format!(
                "{} exists (use --force to replace the study)",
                manifest.display()
            ),
        )
        .into());
    }
    let study = write_phantom_study(
        &args.output,
        &PhantomStudyOptions {
            per_group: args.per_group,
            template_vertices: args.vertices,
            spacing: args.spacing,
            bump_mm: args.bump,
            seed: args.seed,
            ..Default::default()
        },
    )?;
    eprintln!(
        "wrote a study of {} subjects in {} (template {}, manifest {}, truth {}: {} patch vertices)",
        2 * args.per_group,
        args.output.display(),
        study.template.display(),
        study.manifest.display(),
        study.truth.display(),
        study.patch.iter().filter(|p| **p).count()
    );
    Ok(())
}
