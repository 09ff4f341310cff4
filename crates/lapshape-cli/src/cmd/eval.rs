//! `lapshape eval --mesh M --image I [--label N] [--template T] [--truth GT] [--json OUT]`.

use std::path::PathBuf;

use anyhow::Result;
use lapshape::eval;
use lapshape::io::write_json;

use crate::inputs::{parse_selector, read_target, read_template};
use crate::outputs::{Kind, OutputPlan};

/// Arguments of `lapshape eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The mesh to evaluate.
    #[arg(long)]
    pub mesh: PathBuf,
    /// The segmented image it should match.
    #[arg(long)]
    pub image: PathBuf,
    /// Which voxels form the object (`16`, `binary` = the default, refusing a multi-label image,
    /// `nonzero`, `>=0.5`).
    #[arg(long, default_value = "binary")]
    pub label: String,
    /// The template the mesh was fitted from: adds relative SD (Eq. 7) and flipped faces.
    #[arg(long)]
    pub template: Option<PathBuf>,
    /// A ground-truth mesh in the template's vertex order: adds the correspondence error.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Write the measures as JSON here (otherwise printed).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Replace the JSON output if it exists.
    #[arg(long)]
    pub force: bool,
}

/// Run `lapshape eval`.
pub fn run(args: Args) -> Result<()> {
    let mut inputs = vec![args.mesh.as_path(), args.image.as_path()];
    inputs.extend(args.template.as_deref());
    inputs.extend(args.truth.as_deref());
    let mut plan = OutputPlan::new(&inputs, args.force);
    if let Some(out) = &args.json {
        plan.file(out, Kind::Json)?;
    }
    let selector = parse_selector(&args.label)?;
    let mesh = read_template(&args.mesh)?;
    let mask = read_target(&args.image, &selector)?;
    let template = args.template.as_deref().map(read_template).transpose()?;
    let truth = args.truth.as_deref().map(read_template).transpose()?;
    let report = eval::evaluate(&mesh, &mask, template.as_ref(), truth.as_ref())
        .map_err(|e| e.with_path(&args.mesh))?;
    let value = serde_json::to_value(&report)?;
    match &args.json {
        Some(out) => {
            let mut staging = plan.begin()?;
            staging.write(out, |p| write_json(p, &value))?;
            staging.commit()?;
        }
        None => println!("{}", serde_json::to_string_pretty(&value)?),
    }
    Ok(())
}
