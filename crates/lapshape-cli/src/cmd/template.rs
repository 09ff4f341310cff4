//! `lapshape template --image I [--label N] [--smooth SIGMA_MM] [--vertices K] -o T.vtk`:
//! a template surface from one segmentation (marching cubes, decimation, isotropic remeshing).

use std::path::PathBuf;

use anyhow::Result;
use lapshape::io::{image as image_io, landmarks, mesh as mesh_io};
use lapshape::template::{build_template, TemplateOptions};

use crate::cmd::fit::{parse_selector, sibling, write_json};
use crate::outputs::check_output;

/// Arguments of `lapshape template`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Segmented image (NIfTI, NRRD or MetaImage).
    #[arg(long)]
    pub image: PathBuf,
    /// Which voxels form the object (`16`, `nonzero`, `>=0.5`).
    #[arg(long, default_value = "nonzero")]
    pub label: String,
    /// Gaussian smoothing of the label before extraction, σ in mm (removes voxel-bridge handles).
    #[arg(long)]
    pub smooth: Option<f64>,
    /// Requested number of vertices.
    #[arg(long)]
    pub vertices: Option<usize>,
    /// Required genus: σ is raised stepwise until the surface has it.
    #[arg(long)]
    pub genus: Option<u32>,
    /// Landmarks (CSV `name,x,y,z`) snapped to the template's nearest vertices and written next
    /// to it as `name,index,x,y,z`.
    #[arg(long)]
    pub landmarks: Option<PathBuf>,
    /// Output template mesh.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Construction report (default: OUT with `_report.json`).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Replace existing outputs.
    #[arg(long)]
    pub force: bool,
}

/// Run `lapshape template`.
pub fn run(args: Args) -> Result<()> {
    let selector = parse_selector(&args.label)?;
    let report_path = args
        .report
        .clone()
        .unwrap_or_else(|| sibling(&args.output, "_report.json"));
    let lm_out = args
        .landmarks
        .as_ref()
        .map(|_| sibling(&args.output, "_landmarks.csv"));
    let mut inputs = vec![args.image.as_path()];
    inputs.extend(args.landmarks.as_deref());
    for o in [Some(&args.output), Some(&report_path), lm_out.as_ref()]
        .into_iter()
        .flatten()
    {
        check_output(o, &inputs, args.force)?;
    }
    let mut opts = TemplateOptions::default();
    if let Some(s) = args.smooth {
        opts.smoothing_sigma_mm = s;
    }
    if let Some(k) = args.vertices {
        opts.target_vertices = k;
    }
    opts.expected_genus = args.genus;
    let image = image_io::read_image(&args.image)?;
    let result =
        build_template(&image.volume, &selector, &opts).map_err(|e| e.with_path(&args.image))?;
    mesh_io::write_mesh(&args.output, &result.mesh, &mesh_io::PointData::default())?;
    write_json(&report_path, &serde_json::to_value(&result.report)?)?;
    if let (Some(src), Some(dst)) = (&args.landmarks, &lm_out) {
        let lms = landmarks::read_landmarks(src, &result.mesh)?;
        landmarks::write_landmarks(dst, &lms, &result.mesh)?;
    }
    eprintln!(
        "wrote {} ({} vertices, {} faces); report {}",
        args.output.display(),
        result.mesh.n_vertices(),
        result.mesh.n_faces(),
        report_path.display()
    );
    Ok(())
}
