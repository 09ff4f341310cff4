//! `lapshape batch --manifest M --template T -o DIR [--jobs N] [--config C] [--landmarks L]
//! [--label N] [--dice-threshold 0.9] [--force] [--strict]`: fit a template to every subject
//! of a manifest (see `lapshape::batch`), and `lapshape batch --summary-only --manifest M -o DIR`:
//! write DIR/summary.csv and summary.json from the outputs already in DIR (the last step of the
//! Snakemake workflow).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use lapshape::batch::{
    self, BatchObserver, BatchSpec, BatchSummary, Manifest, Status, SubjectSummary,
};

use crate::exit;
use crate::inputs::{parse_selector, read_config};

/// Arguments of `lapshape batch`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Manifest CSV with a header: `id,image` required; `label`, `group` and covariate columns
    /// optional; relative paths resolve against the manifest's folder.
    #[arg(long)]
    pub manifest: PathBuf,
    /// Template mesh (closed, manifold, any genus).
    #[arg(long, required_unless_present = "summary_only")]
    pub template: Option<PathBuf>,
    /// Output folder: DIR/<id>/{fit.vtk, report.json, landmarks.csv, done.json},
    /// DIR/summary.csv, DIR/summary.json.
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(
        long,
        short,
        allow_hyphen_values = true,
        value_parser = crate::ranges::count::<usize>(batch::JOBS_RANGE, "--jobs"),
        help = crate::ranges::help("Subjects fitted in parallel, each on one core (default: the number of cores).", &batch::JOBS_RANGE)
    )]
    pub jobs: Option<usize>,
    /// Fit parameters (TOML), the same for every subject; see `lapshape fit --print-config`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Template landmarks (CSV: `name,index` or `name,x,y,z`), written per subject at their
    /// fitted positions.
    #[arg(long)]
    pub landmarks: Option<PathBuf>,
    /// Label selector for rows without a `label` value: a label (`16`), `binary` (default: an
    /// image with one non-zero value; a multi-label image fails with its label list), `nonzero`
    /// (fuse every label) or `>=0.5`.
    #[arg(long, default_value = "binary")]
    pub label: String,
    #[arg(
        long,
        allow_hyphen_values = true,
        value_parser = crate::ranges::real(batch::DICE_THRESHOLD_RANGE, "--dice-threshold"),
        help = crate::ranges::help("Flag fits whose Dice is below this in the summary (default: qc.min_dice of the fit configuration, 0.9).", &batch::DICE_THRESHOLD_RANGE)
    )]
    pub dice_threshold: Option<f64>,
    /// Refit every subject, even those already done with the same inputs.
    #[arg(long)]
    pub force: bool,
    /// Abort before any work if an image of the manifest is missing (default: record those
    /// subjects as failed and fit the others).
    #[arg(long)]
    pub strict: bool,
    /// Only write the summary from the outputs already in DIR (fits nothing).
    #[arg(long)]
    pub summary_only: bool,
    /// Also write the HTML cohort report (`lapshape report`) into this folder.
    #[arg(long, value_name = "DIR")]
    pub html: Option<PathBuf>,
    /// No progress bar and no per-subject lines.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The progress bar and the per-subject lines.
struct Progress {
    bar: ProgressBar,
    quiet: bool,
}

impl Progress {
    fn line(&self, text: String) {
        crate::progress::bar_line(&self.bar, self.quiet, text);
    }
}

/// The line printed for a finished subject.
fn subject_line(s: &SubjectSummary, seconds: f64) -> String {
    match &s.qc {
        Some(q) => {
            let flags = s.flags.joined();
            format!(
                "{}: {}, Dice {:.4}, {} after {} iterations, {:.1} s{}",
                s.id,
                s.status.as_str(),
                q.dice,
                if q.converged {
                    "converged"
                } else {
                    "NOT converged"
                },
                q.iterations,
                seconds,
                if flags.is_empty() {
                    String::new()
                } else {
                    format!(" [flags: {flags}]")
                }
            )
        }
        None => format!(
            "{}: FAILED ({}) after {:.1} s: {}",
            s.id,
            s.error_kind.as_deref().unwrap_or("error"),
            seconds,
            s.error.as_deref().unwrap_or("")
        ),
    }
}

impl BatchObserver for Progress {
    fn planned(&self, total: usize, to_run: usize) {
        self.bar.set_length(to_run as u64);
        if total > to_run {
            self.line(format!(
                "{} of {total} subjects already done with the same inputs: their outputs are reused",
                total - to_run
            ));
        }
        self.bar.reset_eta();
    }

    fn warning(&self, message: &str) {
        self.line(format!("lapshape: warning: {message}"));
    }

    fn finished(&self, s: &SubjectSummary, seconds: f64) {
        self.line(subject_line(s, seconds));
        self.bar.inc(1);
    }
}

fn print_totals(summary: &BatchSummary, out: &std::path::Path, quiet: bool, seconds: f64) {
    if quiet {
        return;
    }
    let flagged = summary.subjects.iter().filter(|s| s.flags.any()).count();
    eprintln!(
        "batch: {} ok ({} reused), {} failed, {flagged} flagged, {:.1} s; summary in {}",
        summary.count(Status::Ok),
        summary.reused(),
        summary.count(Status::Failed),
        seconds,
        out.join(batch::SUMMARY_CSV).display()
    );
    let counts: Vec<String> = lapshape::fit::flags::FLAG_NAMES
        .iter()
        .filter_map(|name| {
            let n = summary.flag_counts.get(*name).copied().unwrap_or(0);
            (n > 0).then(|| format!("{name} {n}"))
        })
        .collect();
    eprintln!(
        "flags: {}",
        if counts.is_empty() {
            "none raised".to_string()
        } else {
            counts.join(", ")
        }
    );
}

/// Run `lapshape batch`. Exits with code 4 (partial failure) when some subjects failed.
pub fn run(args: Args) -> Result<()> {
    let t0 = Instant::now();
    crate::outputs::check_folder(&args.output)?;
    let manifest = Manifest::read(&args.manifest)?;
    let default_label = parse_selector(&args.label)?;
    if args.summary_only {
        std::fs::create_dir_all(&args.output).map_err(|e| lapshape::Error::io(&args.output, e))?;
        let template = args.template.clone().unwrap_or_default();
        let summary = batch::summarize_dir(
            &manifest,
            &template,
            &args.output,
            &default_label,
            args.dice_threshold,
        );
        summary.write(&args.output)?;
        for s in summary
            .subjects
            .iter()
            .filter(|s| s.status == Status::Failed)
        {
            if !args.quiet {
                eprintln!("{}", subject_line(s, 0.0));
            }
        }
        print_totals(
            &summary,
            &args.output,
            args.quiet,
            t0.elapsed().as_secs_f64(),
        );
        if summary.count(Status::Failed) > 0 {
            std::process::exit(exit::PARTIAL);
        }
        return Ok(());
    }
    if args.strict {
        manifest.require_images()?;
    } else if !args.quiet {
        for (_, msg) in manifest.missing_images() {
            eprintln!(
                "lapshape: warning: {}: {msg}; this subject will be recorded as failed",
                args.manifest.display()
            );
        }
    }
    let jobs = match args.jobs {
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(1, |n| n.get()),
    };
    let spec = BatchSpec {
        manifest,
        template: args.template.clone().expect("clap requires --template"),
        out_dir: args.output.clone(),
        config: read_config(args.config.as_deref())?,
        landmarks: args.landmarks.clone(),
        default_label,
        jobs,
        dice_threshold: args.dice_threshold,
        force: args.force,
    };
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(spec.manifest.subjects.len() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "batch [{elapsed_precise}] {bar:30} {pos}/{len} subjects, ETA {eta}",
        )
        .expect("valid template"),
    );
    let progress = Progress {
        bar,
        quiet: args.quiet,
    };
    let summary = batch::run(&spec, &progress)
        .with_context(|| format!("batch of {}", args.manifest.display()))?;
    progress.bar.finish_and_clear();
    print_totals(
        &summary,
        &args.output,
        args.quiet,
        t0.elapsed().as_secs_f64(),
    );
    if let Some(dir) = &args.html {
        let opts = lapshape_report::Options {
            template: args.template.clone(),
            ..Default::default()
        };
        crate::cmd::report::write(&args.output, dir, &opts, args.quiet)?;
    }
    if summary.count(Status::Failed) > 0 {
        std::process::exit(exit::PARTIAL);
    }
    Ok(())
}
