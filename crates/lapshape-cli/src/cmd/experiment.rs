//! `lapshape experiment paper|rigidity|snowman`: the paper's experiments, end to end.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use lapshape::shapes::phantom;
use lapshape::synth::SPACING_RANGE;
use lapshape_experiments::{paper, rigidity, snowman};

use crate::inputs::read_template;
use crate::outputs::{OutputPlan, Staging};

/// Arguments of `lapshape experiment`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub which: Which,
}

/// Which experiment.
#[derive(Debug, clap::Subcommand)]
pub enum Which {
    /// Table 1's six synthetic cases, Table 2, and Fig. 4 (fixed α = 1, 20 vs progressive 20 → 1).
    Paper {
        /// Template mesh (default: the built-in genus-3 C2-like phantom).
        #[arg(long)]
        template: Option<PathBuf>,
        #[arg(
            long,
            default_value_t = 8000,
            allow_hyphen_values = true,
            value_parser = crate::ranges::count::<usize>(phantom::VERTEX_RANGE, "--vertices"),
            help = crate::ranges::help("Vertices of the built-in phantom when no template is given.", &phantom::VERTEX_RANGE)
        )]
        vertices: usize,
        #[arg(
            long,
            default_value_t = 0.2,
            allow_hyphen_values = true,
            value_parser = crate::ranges::real(SPACING_RANGE, "--spacing"),
            help = crate::ranges::help("Voxel spacing of the synthetic label images, mm (the paper: 0.2).", &SPACING_RANGE)
        )]
        spacing: f64,
        /// Output folder.
        #[arg(short, long, default_value = "out/experiment-paper")]
        output: PathBuf,
    },
    /// Fig. 1: the spread of a single-vertex pull on a sphere for α = 1, 5, 10.
    Rigidity {
        /// Output folder.
        #[arg(short, long, default_value = "out/experiment-rigidity")]
        output: PathBuf,
    },
    /// Fig. 2: a sphere fitted to a snowman with progressive weighting from α = 50.
    Snowman {
        /// Output folder.
        #[arg(short, long, default_value = "out/experiment-snowman")]
        output: PathBuf,
        #[arg(
            long,
            default_value_t = 2562,
            allow_hyphen_values = true,
            value_parser = crate::ranges::count::<usize>(phantom::SPHERE_VERTEX_RANGE, "--vertices"),
            help = crate::ranges::help("Vertices of the sphere template (the nearest icosphere level).", &phantom::SPHERE_VERTEX_RANGE)
        )]
        vertices: usize,
        #[arg(
            long,
            default_value_t = 0.5,
            allow_hyphen_values = true,
            value_parser = crate::ranges::real(SPACING_RANGE, "--spacing"),
            help = crate::ranges::help("Voxel spacing of the snowman target, mm.", &SPACING_RANGE)
        )]
        spacing: f64,
    },
}

fn say(line: &str) {
    eprintln!("{line}");
}

/// A staging folder whose contents replace those of `output` when the experiment succeeds;
/// `output` is checked (a folder, or one that can be created) before any work.
pub fn stage_folder(output: &Path) -> Result<(Staging, PathBuf)> {
    let mut plan = OutputPlan::new(&[], true);
    plan.folder(output)?;
    let mut staging = plan.begin()?;
    let dir = staging.folder(output)?;
    Ok((staging, dir))
}

/// Run the paper experiment, writing into `work` (a staging folder of `output`), and return
/// the Table 2 Markdown followed by Fig. 4's (also used by `demo`).
pub fn run_paper_in(
    mesh: &lapshape::Mesh,
    spacing: f64,
    work: &Path,
    output: &Path,
) -> Result<String> {
    let mut progress = say;
    let results = paper::run_paper(mesh, spacing, work, &mut progress)?;
    let mut text = std::fs::read_to_string(work.join("table2.md"))
        .map_err(|e| lapshape::Error::io(output.join("table2.md"), e))?;
    if let Ok(fig4) = std::fs::read_to_string(work.join("fig4.md")) {
        text.push('\n');
        text.push_str(&fig4);
    }
    eprintln!(
        "experiment paper: {} cases + Fig. 4 in {:.1} s; outputs in {}",
        results.cases.len(),
        results.seconds,
        output.display()
    );
    Ok(text)
}

fn print_file(work: &Path, name: &str) {
    if let Ok(t) = std::fs::read_to_string(work.join(name)) {
        println!("{t}");
    }
}

/// Run `lapshape experiment`.
pub fn run(args: Args) -> Result<()> {
    match args.which {
        Which::Paper {
            template,
            vertices,
            spacing,
            output,
        } => {
            let (staging, work) = stage_folder(&output)?;
            let mesh = match &template {
                Some(p) => read_template(p)?,
                None => phantom::c2(vertices),
            };
            let text = run_paper_in(&mesh, spacing, &work, &output)?;
            staging.commit()?;
            println!("{text}");
        }
        Which::Rigidity { output } => {
            let (staging, work) = stage_folder(&output)?;
            let mut progress = say;
            rigidity::run_rigidity(&rigidity::RigidityConfig::default(), &work, &mut progress)?;
            print_file(&work, "rigidity.md");
            staging.commit()?;
        }
        Which::Snowman {
            output,
            vertices,
            spacing,
        } => {
            let (staging, work) = stage_folder(&output)?;
            let template = phantom::sphere(vertices);
            let target_mesh = phantom::snowman(20_000);
            let grid = lapshape::voxelize::grid_around(&target_mesh, spacing, 2.0)
                .with_context(|| format!("--spacing {spacing}"))?;
            let target = lapshape::voxelize::voxelize(&target_mesh, grid.dims, grid.affine)?;
            let mut progress = say;
            snowman::run_snowman(
                &template,
                &target,
                &snowman::SnowmanConfig::default(),
                &work,
                &mut progress,
            )?;
            print_file(&work, "snowman.md");
            staging.commit()?;
        }
    }
    Ok(())
}
