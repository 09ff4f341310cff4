//! `lapshape template --image I [--label N] [--smooth SIGMA_MM] [--vertices K] -o T.vtk`:
//! a template surface from one segmentation (marching cubes, decimation, isotropic remeshing),
//! and `lapshape template --manifest M.csv [--rounds R] ... -o T.vtk`: the group template of a
//! cohort (moment alignment to a reference, mean shape image, its surface; optional
//! fit-and-average refinement rounds).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use lapshape::batch::Manifest;
use lapshape::fit::flags::{self, QcThresholds};
use lapshape::image::label::{require_selected, select_checked, LabelSelector};
use lapshape::io::{image as image_io, landmarks, mesh as mesh_io, write_json, MeshFormat};
use lapshape::template as tpl;
use lapshape::template::{
    build_template_from_mask_with, group_template_with, GroupObserver, GroupOptions,
    ReferenceChoice, RefineRound, SubjectAlignment, TemplateObserver, TemplateOptions,
    TemplateResult,
};
use lapshape::{Error, Volume};

use crate::inputs::{parse_selector, read_config};
use crate::outputs::{sibling, Kind, OutputPlan};

/// Arguments of `lapshape template`.
#[derive(Debug, clap::Args)]
// Exactly one input: a missing one is reported as `<--image <IMAGE>|--manifest <MANIFEST>>`.
#[command(group(clap::ArgGroup::new("input").required(true).args(["image", "manifest"])))]
pub struct Args {
    /// Segmented image (NIfTI, NRRD or MetaImage): a template from this one image.
    #[arg(long)]
    pub image: Option<PathBuf>,
    /// Manifest CSV (`id,image` required, optional `label` column; relative paths resolve
    /// against the manifest's folder): the group template of all its subjects.
    #[arg(long)]
    pub manifest: Option<PathBuf>,
    /// Which voxels form the object (`16`, `binary` = the default, refusing a multi-label image,
    /// `nonzero`, `>=0.5`); with --manifest, for rows
    /// without a `label` value.
    #[arg(long, default_value = "binary")]
    pub label: String,
    #[arg(
        long,
        allow_hyphen_values = true,
        value_parser = crate::ranges::real(tpl::SMOOTH_RANGE, "--smooth"),
        help = crate::ranges::help(
            "Gaussian smoothing of the label (or of the mean shape image) before extraction, σ in \
             mm (removes voxel-bridge handles). Default 1.5.",
            &tpl::SMOOTH_RANGE
        )
    )]
    pub smooth: Option<f64>,
    #[arg(
        long,
        allow_hyphen_values = true,
        value_parser = crate::ranges::count::<usize>(tpl::VERTICES_RANGE, "--vertices"),
        help = crate::ranges::help("Requested number of vertices. Default 3000.", &tpl::VERTICES_RANGE)
    )]
    pub vertices: Option<usize>,
    #[arg(
        long,
        allow_hyphen_values = true,
        value_parser = crate::ranges::count::<u32>(tpl::GENUS_RANGE, "--genus"),
        help = crate::ranges::help("Required genus: σ is raised stepwise until the surface has it.", &tpl::GENUS_RANGE)
    )]
    pub genus: Option<u32>,
    #[arg(
        long,
        allow_hyphen_values = true,
        value_parser = crate::ranges::count::<usize>(tpl::ROUNDS_RANGE, "--rounds"),
        help = crate::ranges::help(
            "Group template: fit-and-average refinement rounds (fit the template to every \
             subject, Procrustes-align the fitted meshes, average). Default 0.",
            &tpl::ROUNDS_RANGE
        )
    )]
    pub rounds: Option<usize>,
    #[arg(
        long,
        allow_hyphen_values = true,
        value_parser = crate::ranges::real(tpl::TOLERANCE_RANGE, "--tolerance"),
        help = crate::ranges::help(
            "Group template: stop refining when the mean surface moves less than this, mm.",
            &tpl::TOLERANCE_RANGE
        )
    )]
    pub tolerance: Option<f64>,
    /// Group template: the reference subject, `closest` (volume closest to the mean, default)
    /// or `first`.
    #[arg(long)]
    pub reference: Option<String>,
    /// Group template: fit parameters (TOML) of the refinement fits; see
    /// `lapshape fit --print-config`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Group template: also write the mean shape image (fraction of subjects inside, reference
    /// frame) to this image file.
    #[arg(long)]
    pub mean_image: Option<PathBuf>,
    /// Landmarks (CSV `name,x,y,z`) snapped to the template's nearest vertices and written next
    /// to it as `name,index,x,y,z`.
    #[arg(long)]
    pub landmarks: Option<PathBuf>,
    /// What to do when a landmark lies farther than 3 mean edge lengths from its nearest
    /// template vertex (with --config, its `qc.landmark_max_snap_edges`) or two landmarks snap
    /// to one vertex: `refuse` (exit 2, nothing written; the default) or `flag` (write the
    /// template, warn, and mark the landmarks in the report).
    #[arg(long, value_enum, default_value = "refuse")]
    pub landmark_snap: SnapArg,
    /// Output template mesh.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Construction report, JSON (default: OUT with `_report.json`).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Replace existing outputs.
    #[arg(long)]
    pub force: bool,
    /// No progress bar and no per-round lines.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `--landmark-snap`: the landmark rule of the fit configuration (`qc.landmark_snap`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SnapArg {
    /// Refuse the template (exit 2), nothing written.
    Refuse,
    /// Write the template, warn and mark the landmarks in the report.
    Flag,
}

/// Read the landmarks of `path`, snap them to `mesh` and apply the landmark rule (the fit's:
/// at most `limit_edges` mean edge lengths from the vertex, no two on one vertex). Returns the
/// landmarks and their snap records (for the report); nothing without `path`.
fn snap_landmarks(
    path: Option<&Path>,
    mesh: &lapshape::Mesh,
    policy: SnapArg,
    limit_edges: f64,
    quiet: bool,
) -> Result<(Option<Vec<landmarks::Landmark>>, Option<serde_json::Value>)> {
    let Some(path) = path else {
        return Ok((None, None));
    };
    let lms = landmarks::read_landmarks(path, mesh)?;
    let snaps = flags::landmark_snaps(&lms, mesh).map_err(|e| e.with_path(path))?;
    let problems = flags::snap_problems(&snaps, mesh, limit_edges);
    if !problems.is_empty() {
        let joined = problems.join("; ");
        if policy == SnapArg::Refuse {
            return Err(Error::invalid_input(format!(
                "{joined}; the landmarks are probably not in the image's frame (RAS mm): points \
                 exported in LPS have x and y negated — convert them, or pass --landmark-snap \
                 flag to write the template anyway"
            ))
            .with_path(path)
            .into());
        }
        if !quiet {
            eprintln!("warning: {}: {joined}", path.display());
        }
    }
    let report = serde_json::json!({
        "file": path,
        "suspect": !problems.is_empty(),
        "limit_edges": limit_edges,
        "snaps": snaps,
    });
    Ok((Some(lms), Some(report)))
}

/// Output paths, checked before any work.
struct Outputs {
    report: PathBuf,
    landmarks: Option<PathBuf>,
    plan: OutputPlan,
}

fn plan_outputs(args: &Args, inputs: &[&Path]) -> Result<Outputs> {
    let report = args
        .report
        .clone()
        .unwrap_or_else(|| sibling(&args.output, "_report.json"));
    let lm_out = args
        .landmarks
        .as_ref()
        .map(|_| sibling(&args.output, "_landmarks.csv"));
    let mut plan = OutputPlan::new(inputs, args.force);
    plan.file(&args.output, Kind::Mesh)?;
    plan.file(&report, Kind::Json)?;
    if let Some(p) = &lm_out {
        plan.file(p, Kind::Csv)?;
    }
    if let Some(p) = &args.mean_image {
        plan.file(p, Kind::Image)?;
    }
    Ok(Outputs {
        report,
        landmarks: lm_out,
        plan,
    })
}

/// Warn that landmark indices written next to an STL template refer to a vertex order the STL
/// file does not keep.
fn warn_stl_landmarks(out: &Path, landmarks: &Path) {
    if matches!(MeshFormat::from_path(out), Ok(MeshFormat::Stl)) {
        eprintln!(
            "lapshape: warning: {}: STL stores no shared vertices, so the vertex indices in {} \
             do not match the template read back from it; write .vtk, .ply, .obj or .off to keep \
             the vertex order",
            out.display(),
            landmarks.display()
        );
    }
}

/// Above this many requested vertices the remeshing takes long enough to be announced.
const LONG_REMESH_VERTICES: usize = 20_000;

/// Announce a long remeshing: about 2 ms per requested vertex, measured on a vertebra (VerSe
/// L1, `--vertices 200000`: 411 s of remeshing from a 33 000-vertex extracted surface).
fn announce_long_remesh(opts: &TemplateOptions, quiet: bool) {
    if !quiet && opts.target_vertices > LONG_REMESH_VERTICES {
        eprintln!(
            "template: remeshing to {} vertices takes a while (about {:.0} s at 2 ms per vertex)",
            opts.target_vertices,
            opts.target_vertices as f64 * 2e-3
        );
    }
}

/// The live progress of a single-image template: the stage, then the remeshing iterations
/// (pass, iteration and vertex count); shown for requests above [`LONG_REMESH_VERTICES`].
struct RemeshBar {
    bar: ProgressBar,
}

impl RemeshBar {
    fn new(opts: &TemplateOptions, quiet: bool) -> RemeshBar {
        let ro = tpl::RemeshOptions::default();
        let total = (opts.remesh_iterations * ro.max_passes) as u64;
        let bar = if quiet || opts.target_vertices <= LONG_REMESH_VERTICES {
            ProgressBar::hidden()
        } else {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template(
                    "{spinner} {elapsed_precise} [{bar:30}] {pos}/{len} remeshing iterations {msg}",
                )
                .expect("a valid progress template")
                .progress_chars("=> "),
            );
            b.enable_steady_tick(std::time::Duration::from_millis(250));
            b
        };
        RemeshBar { bar }
    }
}

impl TemplateObserver for RemeshBar {
    fn stage(&mut self, stage: &str) {
        self.bar.set_message(stage.to_string());
    }
    fn remesh(&mut self, p: &tpl::RemeshProgress) {
        self.bar
            .set_position((p.pass * p.iterations + p.iteration + 1) as u64);
        self.bar.set_message(format!(
            "(pass {} of at most {}: {} vertices, target {})",
            p.pass + 1,
            p.max_passes,
            p.vertices,
            p.target_vertices
        ));
    }
}

fn template_options(args: &Args) -> TemplateOptions {
    let mut opts = TemplateOptions::default();
    if let Some(s) = args.smooth {
        opts.smoothing_sigma_mm = s;
    }
    if let Some(k) = args.vertices {
        opts.target_vertices = k;
    }
    opts.expected_genus = args.genus;
    opts
}

/// Run `lapshape template`.
pub fn run(args: Args) -> Result<()> {
    match args.manifest.clone() {
        Some(m) => run_group(&args, &m),
        None => run_single(&args),
    }
}

fn run_single(args: &Args) -> Result<()> {
    let image = args.image.as_deref().expect("clap requires --image");
    for (given, flag) in [
        (args.rounds.is_some(), "--rounds"),
        (args.tolerance.is_some(), "--tolerance"),
        (args.reference.is_some(), "--reference"),
        (args.config.is_some(), "--config"),
        (args.mean_image.is_some(), "--mean-image"),
    ] {
        if given {
            return Err(Error::invalid_input(format!(
                "{flag} applies to a group template only: use it with --manifest"
            ))
            .into());
        }
    }
    let selector = parse_selector(&args.label)?;
    let mut inputs = vec![image];
    inputs.extend(args.landmarks.as_deref());
    let out = plan_outputs(args, &inputs)?;
    let opts = template_options(args);
    opts.check()?;
    let img = image_io::read_image(image)?;
    announce_long_remesh(&opts, args.quiet);
    let mask = select_checked(&img.volume, &selector).map_err(|e| e.with_path(image))?;
    require_selected(&mask, &selector, image)?;
    let mut progress = RemeshBar::new(&opts, args.quiet);
    let result = build_template_from_mask_with(&mask, &opts, &mut progress)
        .map_err(|e| e.with_path(image))?;
    progress.bar.finish_and_clear();
    // Landmarks are read (and validated) before anything is written.
    let limit = QcThresholds::default().landmark_max_snap_edges;
    let (lms, lm_report) = snap_landmarks(
        args.landmarks.as_deref(),
        &result.mesh,
        args.landmark_snap,
        limit,
        args.quiet,
    )?;
    let mut report = serde_json::to_value(&result.report)?;
    if let (Some(r), Some(obj)) = (lm_report, report.as_object_mut()) {
        obj.insert("landmarks".into(), r);
    }
    let mut staging = out.plan.begin()?;
    staging.write(&args.output, |p| {
        mesh_io::write_mesh(p, &result.mesh, &mesh_io::PointData::default())
    })?;
    staging.write(&out.report, |p| write_json(p, &report))?;
    if let (Some(lms), Some(dst)) = (&lms, &out.landmarks) {
        warn_stl_landmarks(&args.output, dst);
        staging.write(dst, |p| landmarks::write_landmarks(p, lms, &result.mesh))?;
    }
    staging.commit()?;
    if !args.quiet {
        eprintln!(
            "wrote {} ({} vertices, {} faces, genus {}); report {}",
            args.output.display(),
            result.mesh.n_vertices(),
            result.mesh.n_faces(),
            result.report.genus,
            out.report.display()
        );
    }
    Ok(())
}

/// The progress bar over the per-subject work and the per-round lines.
struct Progress {
    bar: ProgressBar,
    quiet: bool,
    ids: Vec<String>,
}

impl Progress {
    fn line(&self, text: String) {
        crate::progress::bar_line(&self.bar, self.quiet, text);
    }
}

impl GroupObserver for Progress {
    fn planned(&self, subjects: usize, rounds: usize) {
        self.bar.set_length((subjects * (1 + rounds)) as u64);
        self.bar.set_message("aligning");
        self.bar.reset_eta();
    }

    fn aligned(&self, subject: usize, a: &SubjectAlignment) {
        self.line(format!(
            "{}: aligned, Dice with the reference {:.3}, scale {:.3}",
            self.ids[subject], a.dice, a.scale
        ));
        self.bar.inc(1);
    }

    fn surface(&self, t: &TemplateResult) {
        self.line(format!(
            "mean shape surface: {} vertices, genus {} (σ {} mm; unsmoothed mean image genus {})",
            t.mesh.n_vertices(),
            t.report.genus,
            t.report.sigma_used_mm,
            t.report
                .genus_unsmoothed
                .map_or_else(|| "-".to_string(), |g| g.to_string())
        ));
        self.bar.set_message("refining");
    }

    fn fitted(&self, round: usize, subject: usize, dice: f64, converged: bool) {
        self.line(format!(
            "round {}: {}: fit Dice {dice:.4}{}",
            round + 1,
            self.ids[subject],
            if converged { "" } else { ", NOT converged" }
        ));
        self.bar.inc(1);
    }

    fn round(&self, round: usize, r: &RefineRound) {
        self.line(format!(
            "round {}: mean surface change {:.4} mm (max {:.3}), vertex RMS change {:.4} mm \
             (max {:.3}), {} of {} fits averaged{}, {:.1} s",
            round + 1,
            r.surface_change_mm,
            r.max_surface_change_mm,
            r.rms_change_mm,
            r.max_change_mm,
            r.fit_dice.len() - r.excluded.len(),
            r.fit_dice.len(),
            if r.accepted { "" } else { ", REJECTED" },
            r.ms / 1e3
        ));
    }
}

/// Read every subject's mask; each distinct image file is read once.
fn read_subjects(manifest: &Manifest, default_label: &LabelSelector) -> Result<Vec<Volume<u8>>> {
    let mut images: BTreeMap<PathBuf, Volume<f32>> = BTreeMap::new();
    let mut masks = Vec::with_capacity(manifest.subjects.len());
    for s in &manifest.subjects {
        if !images.contains_key(&s.image) {
            let img = image_io::read_image(&s.image).with_context(|| {
                format!(
                    "{}: line {}: subject \"{}\"",
                    manifest.path.display(),
                    s.line,
                    s.id
                )
            })?;
            images.insert(s.image.clone(), img.volume);
        }
        let sel = s.label.unwrap_or(*default_label);
        let mask = select_checked(&images[&s.image], &sel)
            .map_err(|e| e.with_path(&s.image))
            .with_context(|| {
                format!(
                    "{}: line {}: subject \"{}\"",
                    manifest.path.display(),
                    s.line,
                    s.id
                )
            })?;
        require_selected(&mask, &sel, &s.image).with_context(|| {
            format!(
                "{}: line {}: subject \"{}\"",
                manifest.path.display(),
                s.line,
                s.id
            )
        })?;
        masks.push(mask);
    }
    Ok(masks)
}

fn run_group(args: &Args, manifest_path: &Path) -> Result<()> {
    let default_label = parse_selector(&args.label)?;
    let reference = match args.reference.as_deref().unwrap_or("closest") {
        "closest" => ReferenceChoice::ClosestToMeanVolume,
        "first" => ReferenceChoice::First,
        other => {
            return Err(Error::invalid_input(format!(
                "--reference must be `closest` or `first`, got `{other}`"
            ))
            .into())
        }
    };
    let manifest = Manifest::read(manifest_path)?;
    manifest.require_images()?;
    let mut inputs: Vec<&Path> = vec![manifest_path];
    inputs.extend(manifest.subjects.iter().map(|s| s.image.as_path()));
    inputs.extend(args.landmarks.as_deref());
    inputs.extend(args.config.as_deref());
    let out = plan_outputs(args, &inputs)?;
    let mut opts = GroupOptions {
        template: template_options(args),
        reference,
        refine_rounds: args.rounds.unwrap_or(0),
        fit: read_config(args.config.as_deref())?,
        ..GroupOptions::default()
    };
    if let Some(t) = args.tolerance {
        opts.refine_tolerance_mm = t;
    }
    opts.template.check()?;
    let masks = read_subjects(&manifest, &default_label)?;
    announce_long_remesh(&opts.template, args.quiet);
    let ids: Vec<String> = manifest.subjects.iter().map(|s| s.id.clone()).collect();
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(masks.len() as u64)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "template [{elapsed_precise}] {bar:30} {pos}/{len} {msg}, ETA {eta}",
        )
        .expect("valid template"),
    );
    let progress = Progress {
        bar,
        quiet: args.quiet,
        ids: ids.clone(),
    };
    let result = group_template_with(&masks, &opts, &progress)
        .map_err(|e| e.with_path(manifest_path))
        .with_context(|| format!("group template of {}", manifest_path.display()))?;
    progress.bar.finish_and_clear();
    let mesh = &result.template.mesh;
    // Landmarks are read (and validated) before anything is written.
    let limit = opts.fit.qc.landmark_max_snap_edges;
    let (lms, lm_report) = snap_landmarks(
        args.landmarks.as_deref(),
        mesh,
        args.landmark_snap,
        limit,
        args.quiet,
    )?;
    let mut staging = out.plan.begin()?;
    staging.write(&args.output, |p| {
        mesh_io::write_mesh(p, mesh, &mesh_io::PointData::default())
    })?;
    if let Some(dst) = &args.mean_image {
        staging.write(dst, |p| image_io::write_image(p, &result.mean_image))?;
    }
    let report = serde_json::json!({
        "manifest": manifest_path,
        "subjects": ids,
        "reference_id": ids[result.report.reference],
        "group": result.report,
        "template": result.template.report,
        "landmarks": lm_report,
    });
    staging.write(&out.report, |p| write_json(p, &report))?;
    if let (Some(lms), Some(dst)) = (&lms, &out.landmarks) {
        warn_stl_landmarks(&args.output, dst);
        staging.write(dst, |p| landmarks::write_landmarks(p, lms, mesh))?;
    }
    staging.commit()?;
    if !args.quiet {
        eprintln!(
            "wrote {} ({} vertices, {} faces, genus {}) from {} subjects (reference {}, {} \
             refinement round{}); report {}",
            args.output.display(),
            mesh.n_vertices(),
            mesh.n_faces(),
            result.template.report.genus,
            masks.len(),
            ids[result.report.reference],
            result.report.refine.len(),
            if result.report.refine.len() == 1 {
                ""
            } else {
                "s"
            },
            out.report.display()
        );
    }
    Ok(())
}
