//! `lapshape experiment paper|rigidity|snowman`: the paper's experiments, end to end.

use std::path::PathBuf;

use anyhow::{Context, Result};
use lapshape::experiment::{paper, rigidity, snowman};
use lapshape::fixtures::phantom;
use lapshape::synth::SPACING_RANGE;

use crate::cmd::fit::read_template;
use crate::outputs::create_dir;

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

/// Run the paper experiment and return the Table 2 Markdown (also used by `demo`).
pub fn run_paper(
    template: Option<PathBuf>,
    vertices: usize,
    spacing: f64,
    output: &std::path::Path,
) -> Result<String> {
    let mesh = match &template {
        Some(p) => read_template(p)?,
        None => phantom::c2(vertices),
    };
    create_dir(output)?;
    let mut progress = say;
    let results = paper::run_paper(&mesh, spacing, output, &mut progress)?;
    let table = std::fs::read_to_string(output.join("table2.md"))
        .map_err(|e| lapshape::Error::io(output.join("table2.md"), e))?;
    eprintln!(
        "experiment paper: {} cases + Fig. 4 in {:.1} s; outputs in {}",
        results.cases.len(),
        results.seconds,
        output.display()
    );
    Ok(table)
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
            let table = run_paper(template, vertices, spacing, &output)?;
            println!("{table}");
            if let Ok(fig4) = std::fs::read_to_string(output.join("fig4.md")) {
                println!("{fig4}");
            }
        }
        Which::Rigidity { output } => {
            create_dir(&output)?;
            let mut progress = say;
            rigidity::run_rigidity(&rigidity::RigidityConfig::default(), &output, &mut progress)?;
            if let Ok(t) = std::fs::read_to_string(output.join("rigidity.md")) {
                println!("{t}");
            }
        }
        Which::Snowman {
            output,
            vertices,
            spacing,
        } => {
            create_dir(&output)?;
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
                &output,
                &mut progress,
            )?;
            if let Ok(t) = std::fs::read_to_string(output.join("snowman.md")) {
                println!("{t}");
            }
        }
    }
    Ok(())
}
