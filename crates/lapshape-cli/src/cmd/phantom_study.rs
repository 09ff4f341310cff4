//! `lapshape phantom-study -o DIR [--per-group N] [--vertices V] [--spacing MM] [--bump MM]
//! [--stretch S] [--seed S]`: a generated two-group study of the C2 phantom with a known group
//! difference, ready for `lapshape batch` and `lapshape stats`.

use std::path::PathBuf;

use anyhow::Result;
use lapshape_stats::synthetic::{
    write_phantom_study, PhantomStudyOptions, BUMP_RANGE, PER_GROUP_RANGE, STRETCH_RANGE,
    STUDY_SPACING_RANGE, STUDY_VERTICES_RANGE,
};

/// Arguments of `lapshape phantom-study`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output folder: template.vtk, manifest.csv, truth.vtk, one sub-XX.nii.gz per subject and
    /// its true surface truth/sub-XX.vtk (the template's vertex order).
    #[arg(long, short)]
    pub output: PathBuf,
    #[arg(
        long,
        default_value_t = 10,
        value_parser = crate::ranges::count::<usize>(PER_GROUP_RANGE, "--per-group"),
        help = crate::ranges::help("Subjects per group (groups `a` and `b`, alternating).", &PER_GROUP_RANGE)
    )]
    pub per_group: usize,
    #[arg(
        long,
        default_value_t = 1500,
        value_parser = crate::ranges::count::<usize>(STUDY_VERTICES_RANGE, "--vertices"),
        help = crate::ranges::help("Approximate template vertex count.", &STUDY_VERTICES_RANGE)
    )]
    pub vertices: usize,
    #[arg(
        long,
        default_value_t = 0.5,
        value_parser = crate::ranges::real(STUDY_SPACING_RANGE, "--spacing"),
        help = crate::ranges::help("Voxel spacing of the images.", &STUDY_SPACING_RANGE)
    )]
    pub spacing: f64,
    #[arg(
        long,
        default_value_t = 1.5,
        allow_hyphen_values = true,
        value_parser = crate::ranges::real(BUMP_RANGE, "--bump"),
        help = crate::ranges::help("Height of group b's planted bump along the outward normal.", &BUMP_RANGE)
    )]
    pub bump: f64,
    #[arg(
        long,
        default_value_t = 0.0,
        value_parser = crate::ranges::real(STRETCH_RANGE, "--stretch"),
        help = crate::ranges::help("Each subject's own stretch: every axis of three random orthogonal ones scaled by a factor in [1 − s, 1 + s] (0: none).", &STRETCH_RANGE)
    )]
    pub stretch: f64,
    /// Seed of the subjects' variation and poses.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Replace existing files in the folder.
    #[arg(long)]
    pub force: bool,
}

/// Run `lapshape phantom-study`.
pub fn run(args: Args) -> Result<()> {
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
            stretch: args.stretch,
            seed: args.seed,
            ..Default::default()
        },
    )?;
    eprintln!(
        "wrote a study of {} subjects in {} (template {}, manifest {}, truth {}: {} patch vertices; each subject's true surface in {})",
        2 * args.per_group,
        args.output.display(),
        study.template.display(),
        study.manifest.display(),
        study.truth.display(),
        study.patch.iter().filter(|p| **p).count(),
        study
            .subject_truths
            .first()
            .and_then(|p| p.parent())
            .unwrap_or(&args.output)
            .display()
    );
    Ok(())
}
