//! The `lapshape` command-line tool: a thin layer over the `lapshape` library.
//!
//! Arguments are parsed here (clap) and turned into library calls in `cmd/`; library code never
//! sees clap types. Errors are printed as `lapshape: <file>: <problem>` with an exit code that
//! tells the kind of failure (see [`exit`]).

mod cmd;
mod exit;
mod inputs;
#[cfg(test)]
mod message_tests;
mod outputs;
mod progress;
mod ranges;

use clap::{Parser, Subcommand};

/// Template mesh fitting to segmented organs for surface-based morphometry (Laplacian deformation
/// with progressive weighting, Kim & Park 2012).
#[derive(Debug, Parser)]
#[command(name = "lapshape", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Describe a mesh or an image: counts, topology, quality, geometry, labels.
    Info(cmd::info::Args),
    /// Fit a template mesh to a segmented image (Laplacian deformation, progressive weighting).
    Fit(cmd::fit::Args),
    /// Evaluate a mesh against a segmented image: Dice, surface distance, relative SD, QC.
    Eval(cmd::eval::Args),
    /// Make a synthetic target with a known map from a mesh.
    Synth(cmd::synth::Args),
    /// Run one of the paper's experiments.
    Experiment(cmd::experiment::Args),
    /// Fit a template to every subject of a manifest, in parallel and resumably.
    Batch(cmd::batch::Args),
    /// Build a template surface from a segmentation (marching cubes, decimation, remeshing).
    Template(cmd::template::Args),
    /// Write a generated shape (C2-like genus-3 phantom, sphere, snowman).
    Phantom(cmd::phantom::Args),
    /// Write a generated two-group study of the C2 phantom with a known group difference.
    PhantomStudy(cmd::phantom_study::Args),
    /// Shape statistics on corresponded meshes: alignment, shape model, per-vertex tests.
    Stats(cmd::stats::Args),
    /// Write an HTML report (WebGL viewer, tables, plots) of a fit, a batch or a stats output.
    Report(cmd::report::Args),
    /// Run the built-in demonstration on generated data.
    Demo(cmd::demo::Args),
}

fn main() {
    restore_sigpipe();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Info(a) => cmd::info::run(a),
        Command::Fit(a) => cmd::fit::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::Synth(a) => cmd::synth::run(a),
        Command::Experiment(a) => cmd::experiment::run(a),
        Command::Batch(a) => cmd::batch::run(a),
        Command::Template(a) => cmd::template::run(a),
        Command::Phantom(a) => cmd::phantom::run(a),
        Command::PhantomStudy(a) => cmd::phantom_study::run(a),
        Command::Stats(a) => cmd::stats::run(a),
        Command::Report(a) => cmd::report::run(a),
        Command::Demo(a) => cmd::demo::run(a),
    };
    if let Err(err) = result {
        eprintln!("lapshape: {err:#}");
        std::process::exit(exit::code_for(&err));
    }
}

/// Rust ignores SIGPIPE, so printing into a closed pipe (`lapshape info M.vtk | head -1`) would
/// fail inside `println!` and panic. With the signal's default action restored, the process ends
/// quietly when its reader is gone, as command-line tools do.
#[cfg(unix)]
fn restore_sigpipe() {
    // SAFETY: called once at the start of main, before any thread exists; SIG_DFL is a valid
    // disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(not(unix))]
fn restore_sigpipe() {}
