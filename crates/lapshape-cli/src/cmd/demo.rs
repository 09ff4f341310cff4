//! `lapshape demo [-o DIR]`: the built-in demonstration on generated data.
//!
//! Builds the genus-3 C2-like phantom, runs the paper experiment on it (Table 1's six synthetic
//! cases at 0.2 mm, each fitted with the progressive weighting scheme, and Fig. 4's fixed-α
//! comparison) and prints Table 2. Everything is written under DIR.

use std::path::PathBuf;

use anyhow::Result;
use lapshape::io::mesh as mesh_io;

use crate::cmd::{experiment, info, phantom};

/// Arguments of `lapshape demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Folder for the demo's outputs (its own files in it are replaced on every run).
    #[arg(short, long, default_value = "out/demo")]
    pub output: PathBuf,
    #[arg(
        long,
        default_value_t = 8000,
        allow_hyphen_values = true,
        value_parser = crate::ranges::count::<usize>(lapshape::fixtures::phantom::VERTEX_RANGE, "--vertices"),
        help = crate::ranges::help("Vertices of the phantom template.", &lapshape::fixtures::phantom::VERTEX_RANGE)
    )]
    pub vertices: usize,
    #[arg(
        long,
        default_value_t = 0.2,
        allow_hyphen_values = true,
        value_parser = crate::ranges::real(lapshape::synth::SPACING_RANGE, "--spacing"),
        help = crate::ranges::help("Voxel spacing of the synthetic targets, mm (the paper: 0.2).", &lapshape::synth::SPACING_RANGE)
    )]
    pub spacing: f64,
}

/// Run `lapshape demo`.
pub fn run(args: Args) -> Result<()> {
    let (staging, work) = experiment::stage_folder(&args.output)?;
    let mesh = phantom::build(phantom::Shape::C2, args.vertices);
    let mesh_path = args.output.join("c2_phantom.vtk");
    mesh_io::write_mesh(
        &work.join("c2_phantom.vtk"),
        &mesh,
        &mesh_io::PointData::default(),
    )?;
    let v = info::mesh_value(&mesh_path, &mesh);
    eprintln!(
        "template {}: {} vertices, genus {}, closed {}",
        mesh_path.display(),
        mesh.n_vertices(),
        v["topology"]["genus"],
        v["topology"]["closed"]
    );
    let text = experiment::run_paper_in(
        &mesh,
        args.spacing,
        &work.join("paper"),
        &args.output.join("paper"),
    )?;
    staging.commit()?;
    println!("{text}");
    Ok(())
}
