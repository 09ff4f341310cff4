//! `lapshape stats --meshes DIR|--manifest M.csv [--variables V.csv] -o DIR [--model F]
//! [--contrast C]... [--permutations N] [--seed S] [--tfce|--no-tfce] [--scale]`: shape
//! statistics on corresponded meshes (alignment, shape model, per-vertex permutation inference).

use std::path::PathBuf;
use std::sync::Mutex;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use lapshape_stats::cohort::Cohort;
use lapshape_stats::design::Variables;
use lapshape_stats::glm::Response;
use lapshape_stats::inference::InferenceOptions;
use lapshape_stats::run::{
    self as study, Event, StudySpec, CLUSTER_P_RANGE, MODES_RANGE, MODE_SD_RANGE,
    PERMUTATIONS_RANGE, SPECIFICITY_SAMPLES_RANGE, TFCE_EXPONENT_RANGE,
};
use lapshape_stats::tfce::TfceParams;

/// Arguments of `lapshape stats`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("input").required(true).args(["meshes", "manifest"])))]
pub struct Args {
    /// A `lapshape batch` output folder (its `ok` subjects; its summary's group and covariate
    /// columns are the default variables) or a folder of mesh files in one vertex order.
    #[arg(long)]
    pub meshes: Option<PathBuf>,
    /// A CSV manifest with columns `id,mesh` (paths relative to the manifest's folder).
    #[arg(long)]
    pub manifest: Option<PathBuf>,
    /// Per-subject variables: CSV with an `id` column (numbers = continuous, text = factor).
    #[arg(long)]
    pub variables: Option<PathBuf>,
    /// Output folder (written as a whole when the run completes).
    #[arg(long, short)]
    pub output: PathBuf,
    /// Model formula: terms joined by `+`, `a:b` interaction, `a*b` = a + b + a:b, `1` = the
    /// intercept alone (one-sample). Default: `group` when there is a group variable, else no
    /// inference (alignment and shape model only).
    #[arg(long)]
    pub model: Option<String>,
    /// A contrast (repeatable): a model term (`group`, `age`; F-test for several columns), a
    /// combination of design columns (`group[patient] - group[control]`), several separated by
    /// `;` (F-test), optionally named `NAME=SPEC`. Default: every term of the model.
    #[arg(long, allow_hyphen_values = true)]
    pub contrast: Vec<String>,
    /// Responses tested: `normal` (signed displacement along the mean's normal, t/F), `vector`
    /// (3-D displacement, Hotelling T²/Pillai F), or both.
    #[arg(long, value_delimiter = ',', default_value = "normal,vector")]
    pub response: Vec<String>,
    #[arg(
        long,
        default_value_t = 5000,
        value_parser = crate::ranges::count::<usize>(PERMUTATIONS_RANGE, "--permutations"),
        help = crate::ranges::help("Rearrangements per test, the identity included (all of them, exactly, when there are fewer distinct ones).", &PERMUTATIONS_RANGE)
    )]
    pub permutations: usize,
    /// Seed of the random permutations and of the specificity sampler.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Threshold-free cluster enhancement (on by default; `--no-tfce` turns it off).
    #[arg(long, overrides_with = "no_tfce")]
    pub tfce: bool,
    /// No TFCE.
    #[arg(long)]
    pub no_tfce: bool,
    #[arg(
        long,
        default_value_t = 1.0,
        value_parser = crate::ranges::real(TFCE_EXPONENT_RANGE, "--tfce-e"),
        help = crate::ranges::help("TFCE extent exponent E (1 for surfaces).", &TFCE_EXPONENT_RANGE)
    )]
    pub tfce_e: f64,
    #[arg(
        long,
        default_value_t = 2.0,
        value_parser = crate::ranges::real(TFCE_EXPONENT_RANGE, "--tfce-h"),
        help = crate::ranges::help("TFCE height exponent H.", &TFCE_EXPONENT_RANGE)
    )]
    pub tfce_h: f64,
    #[arg(
        long,
        default_value_t = 0.001,
        value_parser = crate::ranges::real(CLUSTER_P_RANGE, "--cluster-p"),
        help = crate::ranges::help("Cluster-forming threshold as an uncorrected p-value (`0` turns cluster inference off).", &CLUSTER_P_RANGE)
    )]
    pub cluster_p: f64,
    /// Similarity alignment (scale removed; centroid size is written per subject so it can
    /// enter the model as a covariate). Default: rigid.
    #[arg(long)]
    pub scale: bool,
    #[arg(
        long,
        default_value_t = 10,
        value_parser = crate::ranges::count::<usize>(MODES_RANGE, "--modes"),
        help = crate::ranges::help("Largest number of modes in the model measures and mode outputs.", &MODES_RANGE)
    )]
    pub modes: usize,
    #[arg(
        long,
        default_value_t = 1000,
        value_parser = crate::ranges::count::<usize>(SPECIFICITY_SAMPLES_RANGE, "--specificity-samples"),
        help = crate::ranges::help("Random model shapes for specificity.", &SPECIFICITY_SAMPLES_RANGE)
    )]
    pub specificity_samples: usize,
    #[arg(
        long,
        default_value_t = 2.0,
        value_parser = crate::ranges::real(MODE_SD_RANGE, "--mode-sd"),
        help = crate::ranges::help("Mode shapes at mean ± this many standard deviations.", &MODE_SD_RANGE)
    )]
    pub mode_sd: f64,
    /// No PNG/SVG figures.
    #[arg(long)]
    pub no_figures: bool,
    /// Replace an existing output folder.
    #[arg(long)]
    pub force: bool,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

/// Run `lapshape stats`.
pub fn run(args: Args) -> Result<()> {
    let cohort = match (&args.meshes, &args.manifest) {
        (Some(d), _) => Cohort::from_dir(d).with_context(|| format!("--meshes {}", d.display()))?,
        (None, Some(m)) => {
            Cohort::from_manifest(m).with_context(|| format!("--manifest {}", m.display()))?
        }
        _ => unreachable!("clap requires one input"),
    };
    let variables = args.variables.as_deref().map(Variables::read).transpose()?;
    let responses = args
        .response
        .iter()
        .map(|r| match r.trim() {
            "normal" => Ok(Response::Normal),
            "vector" => Ok(Response::Vector),
            other => Err(lapshape::Error::invalid_input(format!(
                "--response {other}: use normal, vector or normal,vector"
            ))),
        })
        .collect::<lapshape::Result<Vec<_>>>()?;
    if !args.quiet {
        eprintln!(
            "stats: {} subjects, {} vertices{}",
            cohort.len(),
            cohort.shapes[0].len(),
            if cohort.excluded.is_empty() {
                String::new()
            } else {
                format!(", {} excluded (failed in the batch)", cohort.excluded.len())
            }
        );
        for (id, why) in &cohort.excluded {
            eprintln!("  excluded {id}: {why}");
        }
    }
    let spec = StudySpec {
        cohort,
        variables,
        model: args.model.clone(),
        contrasts: args.contrast.clone(),
        responses,
        inference: InferenceOptions {
            permutations: args.permutations,
            seed: args.seed,
            tfce: (!args.no_tfce).then_some(TfceParams {
                e: args.tfce_e,
                h: args.tfce_h,
            }),
            cluster_p: (args.cluster_p != 0.0).then_some(args.cluster_p),
            scheme: None,
        },
        scale: args.scale,
        max_modes: args.modes,
        specificity_samples: args.specificity_samples,
        k_sigma: args.mode_sd,
        figures: !args.no_figures,
        out_dir: args.output.clone(),
        force: args.force,
    };
    let quiet = args.quiet;
    let bar: Mutex<Option<ProgressBar>> = Mutex::new(None);
    let events = |e: Event| {
        if quiet {
            return;
        }
        let mut guard = bar.lock().expect("progress lock");
        match e {
            Event::Step(s) => eprintln!("stats: {s}"),
            Event::Permutations(label) => {
                let b = ProgressBar::new(0);
                b.set_style(
                    ProgressStyle::with_template(&format!(
                        "{label} [{{elapsed_precise}}] {{bar:30}} {{pos}}/{{len}} permutations, ETA {{eta}}"
                    ))
                    .expect("valid template"),
                );
                *guard = Some(b);
            }
            Event::PermutationsDone(k, total) => {
                if let Some(b) = guard.as_ref() {
                    b.set_length(total as u64);
                    b.set_position(k as u64);
                }
            }
            Event::Tested(line) => {
                if let Some(b) = guard.take() {
                    b.finish_and_clear();
                }
                eprintln!("  {line}");
            }
        }
    };
    let outcome = study::run(&spec, &events).context("stats")?;
    if !quiet {
        eprintln!(
            "stats: {} tests on {} subjects in {:.1} s; results in {}",
            outcome.tests.len(),
            outcome.n_subjects,
            outcome.seconds,
            args.output.display()
        );
    }
    Ok(())
}
