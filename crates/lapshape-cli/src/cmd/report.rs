//! `lapshape report INPUT -o DIR [--template T] [--image I] [--mesh M] [--no-target]`: write
//! the HTML report of a fit, a batch output folder or a stats output folder (see
//! docs/report.md and the `lapshape_report` crate).

use std::path::PathBuf;

use anyhow::Result;

/// Arguments of `lapshape report`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A fit (its report JSON `NAME_report.json`, its mesh `NAME.vtk`, or a folder with
    /// report.json and fit.vtk), a `lapshape batch` output folder or a `lapshape stats` output
    /// folder.
    pub input: PathBuf,
    /// Output folder; the main page is DIR/index.html.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Template mesh, when the path recorded in the report(s) does not resolve.
    #[arg(long)]
    pub template: Option<PathBuf>,
    /// Label image of a fit, when the path recorded in the report does not resolve.
    #[arg(long)]
    pub image: Option<PathBuf>,
    /// Fitted mesh of a fit report, when it is not next to the report.
    #[arg(long)]
    pub mesh: Option<PathBuf>,
    /// Leave out the target surface (no image is read).
    #[arg(long)]
    pub no_target: bool,
    /// Print nothing on success.
    #[arg(long)]
    pub quiet: bool,
}

/// The report options of `args`.
pub fn options(args: &Args) -> lapshape_report::Options {
    lapshape_report::Options {
        mesh: args.mesh.clone(),
        template: args.template.clone(),
        image: args.image.clone(),
        no_target: args.no_target,
        ..Default::default()
    }
}

/// Write a report and say where (shared with `fit --html` and `batch --html`).
pub fn write(
    input: &std::path::Path,
    out: &std::path::Path,
    opts: &lapshape_report::Options,
    quiet: bool,
) -> Result<()> {
    let w = lapshape_report::write_report(input, out, opts)?;
    for n in &w.notes {
        eprintln!("lapshape: note: {n}");
    }
    if !quiet {
        eprintln!(
            "lapshape: {} report: {} ({} files)",
            w.kind,
            w.index.display(),
            w.files.len()
        );
    }
    Ok(())
}

/// Run `lapshape report`.
pub fn run(args: Args) -> Result<()> {
    write(&args.input, &args.output, &options(&args), args.quiet)
}
