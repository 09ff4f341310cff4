//! `lapshape synth --mesh M --out DIR [--scale sx,sy,sz] [--rotate x=10,y=10] [--warp A,SEED]
//! [--spacing 0.2]`: a synthetic target with a known map.

use std::path::PathBuf;

use anyhow::{bail, Result};
use lapshape::glam::DVec3;
use lapshape::io::{image as image_io, mesh as mesh_io, write_json};
use lapshape::synth::{
    self, SynthSpec, ROTATE_RANGE, SCALE_RANGE, SPACING_RANGE, WARP_AMPLITUDE_RANGE,
};

use crate::inputs::read_template;
use crate::outputs::{Kind, OutputPlan};

/// Arguments of `lapshape synth`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The closed mesh to transform.
    #[arg(long)]
    pub mesh: PathBuf,
    /// Output folder: `label.nii.gz`, `truth.vtk` (the mesh's vertex order), `transform.json`.
    #[arg(long, short)]
    pub out: PathBuf,
    #[arg(
        long,
        default_value = "1",
        allow_hyphen_values = true,
        help = crate::ranges::help("Scale factors about the centroid: `s` or `sx,sy,sz`.", &SCALE_RANGE)
    )]
    pub scale: String,
    #[arg(
        long,
        default_value = "",
        allow_hyphen_values = true,
        help = crate::ranges::help("Rotations in degrees about x, then y, then z: e.g. `x=10,y=10`.", &ROTATE_RANGE)
    )]
    pub rotate: String,
    #[arg(
        long,
        allow_hyphen_values = true,
        help = format!(
            "A smooth nonlinear warp: `AMPLITUDE_MM,SEED` (Gaussian RBF displacements). Valid \
             range: amplitude {WARP_AMPLITUDE_RANGE} and small enough to keep the map a \
             diffeomorphism of the shape (the error gives the largest), seed [0, {}].",
            u64::MAX
        )
    )]
    pub warp: Option<String>,
    #[arg(
        long,
        default_value_t = 0.2,
        allow_hyphen_values = true,
        value_parser = crate::ranges::real(SPACING_RANGE, "--spacing"),
        help = crate::ranges::help("Isotropic voxel spacing of the label image, mm.", &SPACING_RANGE)
    )]
    pub spacing: f64,
    /// Replace existing outputs in the folder.
    #[arg(long)]
    pub force: bool,
}

fn parse_scale(s: &str) -> Result<DVec3> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| {
            lapshape::Error::invalid_input(format!("--scale {s:?}: expected s or sx,sy,sz"))
        })?;
    for &x in &v {
        SCALE_RANGE.check("--scale", x)?;
    }
    match v.as_slice() {
        [a] => Ok(DVec3::splat(*a)),
        [a, b, c] => Ok(DVec3::new(*a, *b, *c)),
        _ => bail!(lapshape::Error::invalid_input(format!(
            "--scale {s:?}: expected one or three numbers"
        ))),
    }
}

fn parse_rotate(s: &str) -> Result<DVec3> {
    let mut r = DVec3::ZERO;
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (axis, deg) = part.split_once('=').ok_or_else(|| {
            lapshape::Error::invalid_input(format!("--rotate {part:?}: expected AXIS=DEGREES"))
        })?;
        let deg: f64 = deg
            .trim()
            .parse()
            .map_err(|_| lapshape::Error::invalid_input(format!("--rotate {part:?}: bad angle")))?;
        ROTATE_RANGE.check(&format!("--rotate {}", axis.trim()), deg)?;
        match axis.trim() {
            "x" => r.x = deg,
            "y" => r.y = deg,
            "z" => r.z = deg,
            other => bail!(lapshape::Error::invalid_input(format!(
                "--rotate: unknown axis {other:?}; use x, y or z"
            ))),
        }
    }
    Ok(r)
}

fn parse_warp(s: &str) -> Result<(f64, u64)> {
    let (a, seed) = s.split_once(',').ok_or_else(|| {
        lapshape::Error::invalid_input(format!("--warp {s:?}: expected AMPLITUDE_MM,SEED"))
    })?;
    let a: f64 = a
        .trim()
        .parse()
        .map_err(|_| lapshape::Error::invalid_input(format!("--warp {s:?}: bad amplitude")))?;
    WARP_AMPLITUDE_RANGE.check("--warp amplitude", a)?;
    let seed: u64 = seed
        .trim()
        .parse()
        .map_err(|_| lapshape::Error::invalid_input(format!("--warp {s:?}: bad seed")))?;
    Ok((a, seed))
}

/// Above this many voxels `synth` warns that the label image is large (128 M voxels: a femur at
/// the default 0.2 mm has 648 M).
const LARGE_IMAGE_VOXELS: usize = 1 << 27;

/// A refused synthesis of `args.mesh`, prefixed with the option it concerns: the warp's
/// amplitude (too large for the shape's diffeomorphism bound) or the spacing (a grid too large).
fn option_error(e: lapshape::Error, args: &Args) -> anyhow::Error {
    let option = match &args.warp {
        Some(w) if e.to_string().contains("warp") => format!("--warp {w}"),
        _ => format!("--spacing {}", args.spacing),
    };
    anyhow::Error::new(e.with_path(&args.mesh)).context(option)
}

/// Run `lapshape synth`.
pub fn run(args: Args) -> Result<()> {
    let spec = SynthSpec {
        scale: parse_scale(&args.scale)?,
        rotate_deg: parse_rotate(&args.rotate)?,
        warp: args.warp.as_deref().map(parse_warp).transpose()?,
        spacing_mm: args.spacing,
    };
    let label = args.out.join("label.nii.gz");
    let truth = args.out.join("truth.vtk");
    let transform = args.out.join("transform.json");
    let mut plan = OutputPlan::new(&[&args.mesh], args.force);
    plan.folder(&args.out)?;
    plan.file(&label, Kind::Image)?;
    plan.file(&truth, Kind::Mesh)?;
    plan.file(&transform, Kind::Json)?;
    let mesh = read_template(&args.mesh)?;
    let grid = synth::target_grid(&mesh, &spec).map_err(|e| option_error(e, &args))?;
    let voxels: usize = grid.dims.iter().product();
    if voxels > LARGE_IMAGE_VOXELS {
        eprintln!(
            "lapshape: warning: --spacing {} mm makes a {}×{}×{} label image ({:.0} M voxels, \
             {:.1} GiB in memory); fits on it are slow and memory-hungry: a coarser --spacing \
             (the voxel count falls with its cube) is usually enough",
            args.spacing,
            grid.dims[0],
            grid.dims[1],
            grid.dims[2],
            voxels as f64 / 1e6,
            voxels as f64 / (1u64 << 30) as f64
        );
    }
    let s = synth::synthesize(&mesh, &spec).map_err(|e| option_error(e, &args))?;
    let mut staging = plan.begin()?;
    staging.write(&label, |p| image_io::write_image(p, &s.mask))?;
    staging.write(&truth, |p| {
        mesh_io::write_mesh(p, &s.truth, &mesh_io::PointData::default())
    })?;
    let transform_json = serde_json::to_value(&s.transform)?;
    staging.write(&transform, |p| write_json(p, &transform_json))?;
    staging.commit()?;
    let [nx, ny, nz] = s.mask.dims();
    eprintln!(
        "wrote {}, {}, {} (image {nx}×{ny}×{nz} = {} voxels at {} mm, {} inside the object)",
        label.display(),
        truth.display(),
        transform.display(),
        nx * ny * nz,
        args.spacing,
        s.mask.data().iter().filter(|&&v| v > 0).count()
    );
    Ok(())
}
