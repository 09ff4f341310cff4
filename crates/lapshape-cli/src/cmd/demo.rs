//! `lapshape demo [-o DIR]`: the built-in demonstration on generated data.
//!
//! Builds the genus-3 C2-like phantom, voxelises it at 0.2 mm into a NIfTI label image, extracts
//! the label's surface again by marching cubes, and prints the description of each.

use std::path::PathBuf;

use anyhow::Result;
use lapshape::extract::marching_cubes;
use lapshape::io::{image as image_io, mesh as mesh_io};
use lapshape::voxelize;

use crate::cmd::{info, phantom};
use crate::outputs::create_dir;

/// Arguments of `lapshape demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Folder for the demo's outputs (its own files in it are replaced on every run).
    #[arg(short, long, default_value = "out/demo")]
    pub output: PathBuf,
    /// Vertices of the phantom template.
    #[arg(long, default_value_t = 8000)]
    pub vertices: usize,
}

/// Run `lapshape demo`.
pub fn run(args: Args) -> Result<()> {
    create_dir(&args.output)?;
    let mesh = phantom::build(phantom::Shape::C2, args.vertices);
    let mesh_path = args.output.join("c2_phantom.vtk");
    mesh_io::write_mesh(&mesh_path, &mesh, &mesh_io::PointData::default())?;

    let grid = voxelize::grid_around(&mesh, 0.2, 2.0)?;
    let mask = voxelize::voxelize(&mesh, grid.dims, grid.affine)?;
    let image_path = args.output.join("c2_phantom_label.nii.gz");
    image_io::write_image(&image_path, &mask)?;

    let surface = marching_cubes::extract_mask(&mask)?;
    let surface_path = args.output.join("c2_phantom_label_surface.vtk");
    mesh_io::write_mesh(&surface_path, &surface, &mesh_io::PointData::default())?;

    for p in [&mesh_path, &image_path, &surface_path] {
        println!("== {}", p.display());
        let v = info::describe(p)?;
        println!("{}", serde_json::to_string_pretty(&v)?);
    }
    Ok(())
}
