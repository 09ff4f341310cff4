//! `lapshape fit --template T --image I [--label N] -o OUT [--config C] [--landmarks L]
//! [--report R]`: fit a template to one segmented image.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use lapshape::fit::{self, FitObserver, FitResult, IterationRecord};
use lapshape::image::label::LabelSelector;
use lapshape::io::{landmarks, mesh as mesh_io, write_json, MeshFormat};

use crate::inputs::{parse_selector, read_config, read_target, read_template};
use crate::outputs::{sibling, Kind, OutputPlan};

/// Arguments of `lapshape fit`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Template mesh (closed, manifold, any genus).
    #[arg(long, required_unless_present = "print_config")]
    pub template: Option<PathBuf>,
    /// Segmented image (NIfTI, NRRD or MetaImage).
    #[arg(long, required_unless_present = "print_config")]
    pub image: Option<PathBuf>,
    /// Which voxels form the object: a label value (`16`), `binary` (default: the non-zero voxels
    /// of an image with one non-zero value; a multi-label image is refused with its label list),
    /// `nonzero` (fuse every label) or a threshold of a probability map (`>=0.5`).
    #[arg(long, default_value = "binary")]
    pub label: String,
    /// Output mesh (format by extension; VTK carries point data).
    #[arg(short, long, required_unless_present = "print_config")]
    pub output: Option<PathBuf>,
    /// Fit parameters (TOML); see `--print-config`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Template landmarks (CSV: `name,index` or `name,x,y,z`), written at their fitted positions.
    #[arg(long)]
    pub landmarks: Option<PathBuf>,
    /// Where to write the fitted landmarks (default: OUT with `_landmarks.csv`).
    #[arg(long)]
    pub landmarks_out: Option<PathBuf>,
    /// JSON report: parameters, per-iteration trace, QC (default: OUT with `_report.json`).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Also write the HTML report of this fit (`lapshape report`) into this folder.
    #[arg(long, value_name = "DIR")]
    pub html: Option<PathBuf>,
    /// Print the configuration (defaults, or `--config` merged over them) as TOML and exit; each
    /// key is preceded by a comment with its meaning, its default and its valid range.
    #[arg(long)]
    pub print_config: bool,
    /// Replace existing outputs.
    #[arg(long)]
    pub force: bool,
    /// No progress bar and no summary line.
    #[arg(long, short)]
    pub quiet: bool,
}

/// A progress bar over the α stages of the progressive scheme.
pub struct Progress {
    bar: ProgressBar,
}

impl Progress {
    /// A bar for a fit with `stages` α levels; hidden when stderr is not a terminal or `quiet`.
    pub fn new(stages: u64, label: &str, quiet: bool) -> Self {
        let bar = if quiet {
            ProgressBar::hidden()
        } else {
            ProgressBar::new(stages)
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{prefix} [{elapsed_precise}] {bar:30} stage {pos}/{len} {msg}",
            )
            .expect("valid template"),
        );
        bar.set_prefix(label.to_string());
        Progress { bar }
    }

    /// Finish and clear the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl FitObserver for Progress {
    fn iteration(&mut self, r: &IterationRecord) {
        self.bar.set_position(r.kappa as u64);
        self.bar.set_message(format!(
            "it {} α={:.2} E={:.4} mm m={} guard={}",
            r.iteration, r.alpha, r.e_deform, r.m, r.dropped_by_guard
        ));
    }
}

/// The point data written with a fitted mesh (shared with `lapshape batch`, so both write the
/// same bytes): displacement from the placed template and the last constraint state (0
/// constrained, 1 dropped by the guard, 2 no boundary, 3 dropped by the fold check).
pub fn point_data(result: &FitResult) -> mesh_io::PointData {
    lapshape::fit::outputs::point_data(result)
}

/// The report JSON with the inputs recorded (shared with `lapshape batch`).
pub fn report_json(
    result: &FitResult,
    template: &Path,
    image: &Path,
    label: &LabelSelector,
) -> Result<serde_json::Value> {
    Ok(lapshape::fit::outputs::report_json(
        result, template, image, label,
    )?)
}

/// Warn (once) that a mesh in correspondence with its template loses its vertex order when
/// written as STL.
pub fn warn_if_stl(out: &Path) {
    if matches!(MeshFormat::from_path(out), Ok(MeshFormat::Stl)) {
        eprintln!(
            "lapshape: warning: {}: STL stores no shared vertices, so the vertex order (the \
             correspondence with the template) is lost when the file is read back; write \
             .vtk, .ply, .obj or .off to keep it",
            out.display()
        );
    }
}

/// The fit's summary line: stop reason, Dice, symmetric surface distance, self-intersections,
/// flipped faces, folded edges, the placement's rotation, the affine part of the deformation
/// (stretch, volume ratio and rotation of the least-squares affine map placed → fitted) and the
/// raised QC flags.
pub fn summary_line(out: &Path, r: &lapshape::fit::FitReport) -> String {
    format!(
        "{}: {} after {} iterations ({} factorizations), Dice {:.4}, surface distance (symmetric) mean {:.3} mm / p95 {:.3} mm / max {:.3} mm, {} self-intersecting pairs, {} flipped faces, {} folded edges, placement rotation {:.1}°{}, {:.2} s; flags: {}",
        out.display(),
        match r.stop_reason {
            lapshape::fit::StopReason::Converged => "converged",
            lapshape::fit::StopReason::MaxIterations => "NOT converged (iteration cap)",
            lapshape::fit::StopReason::StepsRejected => "NOT converged (steps rejected)",
        },
        r.iterations,
        r.solver.numeric_factorizations,
        r.qc.dice,
        r.qc.surface_distance.mean,
        r.qc.surface_distance.p95,
        r.qc.surface_distance.max,
        r.qc.self_intersecting_pairs,
        r.qc.flipped_faces,
        r.qc.folded_edges,
        r.placement.rotation_angle_deg,
        affine_part(r.qc.affine_after_placement.as_ref()),
        r.wall_seconds,
        if r.flags.raised.is_empty() {
            "none".to_string()
        } else {
            r.flags.raised.join(", ")
        }
    )
}

/// ", affine part after placement: stretch a/b/c, volume ×d, rotation e°" for the summary line
/// (empty for a report without the measure; "rotation –" for a singular map).
fn affine_part(a: Option<&lapshape::fit::AffineSummary>) -> String {
    match a {
        None => String::new(),
        Some(a) => format!(
            ", affine part after placement: stretch {:.3}/{:.3}/{:.3}, volume ×{:.3}, rotation {}",
            a.stretch[0],
            a.stretch[1],
            a.stretch[2],
            a.determinant,
            match a.rotation_deg {
                Some(d) => format!("{d:.1}°"),
                None => "–".to_string(),
            }
        ),
    }
}

/// One line with every landmark's snap distance.
pub fn snap_line(r: &lapshape::fit::FitReport) -> String {
    let items: Vec<String> = r
        .landmark_snaps
        .iter()
        .map(|s| {
            format!(
                "{} → {} at {:.3} mm ({:.2} edges){}",
                s.name,
                match s.face {
                    Some(f) => format!("face {f} (nearest vertex {})", s.vertex),
                    None => format!("vertex {}", s.vertex),
                },
                s.distance_mm,
                s.distance_edges,
                s.shares_vertex_with
                    .as_ref()
                    .map(|o| format!(", shared with {o}"))
                    .unwrap_or_default()
            )
        })
        .collect();
    format!("landmarks snapped: {}", items.join("; "))
}

/// Run `lapshape fit`.
pub fn run(args: Args) -> Result<()> {
    let config = read_config(args.config.as_deref())?;
    if args.print_config {
        print!("{}", config.to_documented_toml());
        return Ok(());
    }
    let (template_path, image_path, out) = match (&args.template, &args.image, &args.output) {
        (Some(t), Some(i), Some(o)) => (t.clone(), i.clone(), o.clone()),
        _ => unreachable!("clap requires --template, --image and -o without --print-config"),
    };
    let selector = parse_selector(&args.label)?;
    let report_path = args
        .report
        .clone()
        .unwrap_or_else(|| sibling(&out, "_report.json"));
    let lm_out = args.landmarks.as_ref().map(|_| {
        args.landmarks_out
            .clone()
            .unwrap_or_else(|| sibling(&out, "_landmarks.csv"))
    });
    let mut inputs: Vec<&Path> = vec![&template_path, &image_path];
    if let Some(c) = &args.config {
        inputs.push(c);
    }
    if let Some(l) = &args.landmarks {
        inputs.push(l);
    }
    let mut plan = OutputPlan::new(&inputs, args.force);
    plan.file(&out, Kind::Mesh)?;
    plan.file(&report_path, Kind::Json)?;
    if let Some(p) = &lm_out {
        plan.file(p, Kind::Csv)?;
    }

    let template = read_template(&template_path)?;
    let mask = read_target(&image_path, &selector)?;
    let lms = match &args.landmarks {
        Some(p) => Some(landmarks::read_landmarks(p, &template)?),
        None => None,
    };

    let mut progress = Progress::new(
        config.kappa_max as u64,
        &out.file_name().unwrap_or_default().to_string_lossy(),
        args.quiet,
    );
    let result =
        fit::fit(&template, &mask, &config, lms.as_deref(), &mut progress).with_context(|| {
            format!(
                "fitting {} to {}",
                template_path.display(),
                image_path.display()
            )
        })?;
    progress.finish();

    let mut staging = plan.begin()?;
    warn_if_stl(&out);
    staging.write(&out, |p| {
        mesh_io::write_mesh(p, &result.fitted, &point_data(&result))
    })?;
    let report = report_json(&result, &template_path, &image_path, &selector)?;
    staging.write(&report_path, |p| write_json(p, &report))?;
    if let (Some(lms), Some(p)) = (&lms, &lm_out) {
        staging.write(p, |t| landmarks::write_landmarks(t, lms, &result.fitted))?;
    }
    staging.commit()?;
    let r = &result.report;
    for w in &r.warnings {
        eprintln!("lapshape: warning: {}: {w}", template_path.display());
    }
    if !args.quiet {
        eprintln!("{}", summary_line(&out, r));
        if !r.landmark_snaps.is_empty() {
            eprintln!("{}", snap_line(r));
        }
    }
    if !r.converged {
        eprintln!(
            "lapshape: warning: {}: the fit did not converge: {}",
            out.display(),
            match r.stop_reason {
                lapshape::fit::StopReason::MaxIterations =>
                    "it reached the iteration cap before the α_min stage converged",
                _ => "the fold check rejected or mostly held the step that ended a stage (see the trace's step_rejected, held_by_fold_check and e_deform_solved)",
            }
        );
    }
    if r.flags.any() {
        eprintln!(
            "lapshape: warning: {}: QC flags raised: {} (see the report's qc and docs/fit.md)",
            out.display(),
            r.flags.raised.join(", ")
        );
    }
    if let Some(dir) = &args.html {
        let opts = lapshape_report::Options {
            mesh: Some(out.clone()),
            template: Some(template_path.clone()),
            image: Some(image_path.clone()),
            ..Default::default()
        };
        crate::cmd::report::write(&report_path, dir, &opts, args.quiet)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::affine_part;
    use lapshape::fit::AffineSummary;

    #[test]
    fn the_affine_part_prints_every_number_and_marks_what_is_missing() {
        let a = AffineSummary {
            stretch: [1.15, 0.9984, 0.8994],
            determinant: 1.0321,
            rotation_deg: Some(11.951),
        };
        assert_eq!(
            affine_part(Some(&a)),
            ", affine part after placement: stretch 1.150/0.998/0.899, volume ×1.032, rotation 12.0°"
        );
        // A singular map has no rotation angle; a report written before the measure has none.
        let singular = AffineSummary {
            stretch: [1.0, 1.0, 0.0],
            determinant: 0.0,
            rotation_deg: None,
        };
        assert!(affine_part(Some(&singular)).ends_with("volume ×0.000, rotation –"));
        assert_eq!(affine_part(None), "");
    }
}
