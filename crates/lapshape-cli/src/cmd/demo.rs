//! `lapshape demo [-o DIR]`: the built-in demonstration on generated data.
//!
//! Builds the genus-3 C2-like phantom, runs the paper experiment on it (Table 1's six synthetic
//! cases at 0.2 mm, each fitted with the progressive weighting scheme, and Fig. 4's fixed-α
//! comparison), prints Table 2 and Fig. 4 and writes them, with the command, the template and the
//! fit configuration, to `DIR/demo.md` (docs/measured-demo.md is that file of a release run).
//! Everything is written under DIR: `c2_phantom.vtk`, `demo.md` and the experiment's outputs in
//! `DIR/paper/`.

use std::path::{Path, PathBuf};
use std::time::Instant;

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
        value_parser = crate::ranges::count::<usize>(lapshape::shapes::phantom::VERTEX_RANGE, "--vertices"),
        help = crate::ranges::help("Vertices of the phantom template.", &lapshape::shapes::phantom::VERTEX_RANGE)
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
    let t0 = Instant::now();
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
    write_record(&args, &mesh, &v, &text, &work, t0)?;
    staging.commit()?;
    println!("{text}");
    Ok(())
}

/// Write the demo's record `dir/demo.md`: the command with its effective options, the template,
/// the fit configuration (the keys that differ from `lapshape fit --print-config`) and
/// `tables` (Table 2, then Fig. 4). The only timings in it are the `Seconds` rows of the tables
/// and the `Run time` line.
fn write_record(
    args: &Args,
    mesh: &lapshape::Mesh,
    info: &serde_json::Value,
    tables: &str,
    dir: &Path,
    t0: Instant,
) -> lapshape::Result<()> {
    let cfg = lapshape_experiments::paper::PaperConfig::new(args.spacing);
    let changed = changed_keys(
        &serde_json::to_value(&cfg.fit).unwrap_or_default(),
        &serde_json::to_value(lapshape::fit::FitConfig::paper()).unwrap_or_default(),
        "",
    );
    let changed = if changed.is_empty() {
        "none".to_string()
    } else {
        changed.join(", ")
    };
    let md = format!(
        "# `lapshape demo`\n\n\
         Command: `lapshape demo --vertices {} --spacing {}`: the paper experiment (`lapshape \
         experiment paper`) on the built-in C2 phantom.\n\n\
         Template: `c2_phantom.vtk`, {} vertices, genus {}, closed {}.\n\n\
         Fit configuration: the paper's method, `method = \"paper\"` in `lapshape fit \
         --print-config` (the placement by moments alone and Eq. 2–3 with the template's fixed \
         differential coordinates and point-to-point targets), changed: {changed}; Fig. 4 \
         repeats its case with α fixed.\n\n\
         Outputs: this file, `c2_phantom.vtk`, and the experiment's tables, figures and meshes \
         in `paper/` (docs/experiments.md lists them).\n\n\
         Run time: {:.1} s (the `Seconds` rows and this line are timings; they differ \
         from run to run).\n\n\
         {}\n",
        args.vertices,
        args.spacing,
        mesh.n_vertices(),
        info["topology"]["genus"],
        info["topology"]["closed"],
        t0.elapsed().as_secs_f64(),
        tables.trim_end()
    );
    let path = dir.join("demo.md");
    lapshape::io::write_atomic(&path, |w| {
        w.write_all(md.as_bytes())
            .map_err(|e| lapshape::Error::io(&path, e))
    })?;
    eprintln!("demo: wrote {}", args.output.join("demo.md").display());
    Ok(())
}

/// `key = value` for every leaf of `a` that differs from `b` (TOML paths: `init.mode`).
fn changed_keys(a: &serde_json::Value, b: &serde_json::Value, prefix: &str) -> Vec<String> {
    match (a, b) {
        (serde_json::Value::Object(ma), serde_json::Value::Object(mb)) => ma
            .iter()
            .flat_map(|(k, va)| {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                match mb.get(k) {
                    Some(vb) => changed_keys(va, vb, &key),
                    None => vec![format!("`{key} = {va}`")],
                }
            })
            .collect(),
        _ if a != b => vec![format!("`{prefix} = {a}`")],
        _ => Vec::new(),
    }
}
