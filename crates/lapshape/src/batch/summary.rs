//! The cohort summary: one row per manifest subject with its status, QC and flags, written as
//! `summary.csv` and `summary.json`.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::batch::manifest::{Manifest, Subject};
use crate::batch::{ERROR_FILE, MESH_FILE, REPORT_FILE};
use crate::error::{Error, ErrorKind, Result};
use crate::fit::flags::FLAG_NAMES;
use crate::fit::{FitReport, QcFlags};
use crate::image::label::LabelSelector;

/// Whether a subject has a fit. A subject whose outputs of an earlier run with the same inputs
/// were kept is `Ok`, with [`SubjectSummary::reused`] set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Fitted (in this run, or reused from an earlier one).
    Ok,
    /// Failed (see the error).
    Failed,
}

impl Status {
    /// The name used in the summary.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Failed => "failed",
        }
    }
}

/// QC numbers of a fitted subject, from its report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubjectQc {
    /// Dice (Eq. 6).
    pub dice: f64,
    /// Symmetric surface distance (mean over both directions), mm.
    pub mean_surface_distance: f64,
    /// 95th percentile of the symmetric distances, mm.
    pub p95_surface_distance: f64,
    /// Largest symmetric distance (Hausdorff), mm.
    pub max_surface_distance: f64,
    /// Mean distance mesh → mask boundary, mm.
    pub mesh_to_mask_mean: f64,
    /// Mean distance mask boundary → mesh, mm.
    pub mask_to_mesh_mean: f64,
    /// Self-intersecting triangle pairs of the fitted mesh.
    pub self_intersecting_pairs: usize,
    /// Faces flipped against the template.
    pub flipped_faces: usize,
    /// Edges across which the fitted surface folds by more than 90°
    /// ([`crate::mesh::quality::folded_edges`]; 0 in summaries written before it existed).
    #[serde(default)]
    pub folded_edges: usize,
    /// Faces whose area changed strongly against the placed template.
    pub distorted_faces: usize,
    /// Faces of the mesh.
    pub n_faces: usize,
    /// Placement rotation angle, degrees.
    pub placement_rotation_deg: f64,
    /// Whether the fit converged.
    pub converged: bool,
    /// Why the fit stopped.
    pub stop_reason: String,
    /// Iterations run.
    pub iterations: usize,
    /// Wall time of the fit, s (from the report).
    pub seconds: f64,
}

/// One subject's row of the summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubjectSummary {
    /// Subject id.
    pub id: String,
    /// Ok or failed.
    pub status: Status,
    /// Whether the outputs are those of an earlier run with the same inputs, kept instead of
    /// refitting (false for a subject fitted in this run and for a failed one).
    pub reused: bool,
    /// The label selector used.
    pub label: String,
    /// The `group` column.
    pub group: String,
    /// The image as written in the manifest.
    pub image: String,
    /// QC, for fitted (ok) subjects.
    pub qc: Option<SubjectQc>,
    /// QC flags (those of the report; `low_dice` re-evaluated when the batch has its own Dice
    /// threshold).
    pub flags: QcFlags,
    /// Error kind ([`ErrorKind::as_str`]) of a failed subject.
    pub error_kind: Option<String>,
    /// Error message of a failed subject.
    pub error: Option<String>,
    /// Covariate columns of the manifest.
    pub covariates: BTreeMap<String, String>,
}

/// The error record of a failed subject (`error.json` in its folder).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ErrorRecord {
    /// Subject id.
    pub id: String,
    /// [`ErrorKind::as_str`] of the error (`panic` for an internal error).
    pub kind: String,
    /// The message, with the file it concerns.
    pub message: String,
}

impl SubjectSummary {
    fn base(subject: &Subject, label: &LabelSelector, status: Status) -> SubjectSummary {
        SubjectSummary {
            id: subject.id.clone(),
            status,
            reused: false,
            label: label.as_arg(),
            group: subject.group.clone(),
            image: subject.image_field.clone(),
            qc: None,
            flags: QcFlags::default(),
            error_kind: None,
            error: None,
            covariates: subject.covariates.iter().cloned().collect(),
        }
    }

    /// A fitted subject's row from its report: its QC numbers and its flags; with
    /// `dice_threshold`, `low_dice` is re-evaluated as Dice < threshold. `reused`: the outputs
    /// are an earlier run's.
    pub fn fitted(
        subject: &Subject,
        label: &LabelSelector,
        reused: bool,
        report: &FitReport,
        dice_threshold: Option<f64>,
    ) -> SubjectSummary {
        let mut s = Self::base(subject, label, Status::Ok);
        s.reused = reused;
        let q = &report.qc;
        s.qc = Some(SubjectQc {
            dice: q.dice,
            mean_surface_distance: q.surface_distance.mean,
            p95_surface_distance: q.surface_distance.p95,
            max_surface_distance: q.surface_distance.max,
            mesh_to_mask_mean: q.surface_distance.mesh_to_mask_mean,
            mask_to_mesh_mean: q.surface_distance.mask_to_mesh_mean,
            self_intersecting_pairs: q.self_intersecting_pairs,
            flipped_faces: q.flipped_faces,
            folded_edges: q.folded_edges,
            distorted_faces: q.distorted_faces,
            n_faces: q.n_faces,
            placement_rotation_deg: report.placement.rotation_angle_deg,
            converged: report.converged,
            stop_reason: report.stop_reason.as_str().to_string(),
            iterations: report.iterations,
            seconds: report.wall_seconds,
        });
        let mut v = report.flags.values();
        if let Some(t) = dice_threshold {
            v[5] = q.dice.is_nan() || q.dice < t;
        }
        s.flags = QcFlags::from_values(v);
        s
    }

    /// A failed subject's row.
    pub fn failed(subject: &Subject, label: &LabelSelector, kind: &str, message: &str) -> Self {
        let mut s = Self::base(subject, label, Status::Failed);
        s.error_kind = Some(kind.to_string());
        s.error = Some(message.to_string());
        s
    }

    /// The row of a subject from what its folder holds (used for reused subjects and by
    /// [`summarize_dir`]): a readable `report.json` next to `fit.vtk` → ok, with `reused`; else
    /// the `error.json` of a failed run; else failed with kind `missing`.
    pub fn from_dir(
        subject: &Subject,
        label: &LabelSelector,
        dir: &Path,
        reused: bool,
        dice_threshold: Option<f64>,
    ) -> SubjectSummary {
        let report = std::fs::read_to_string(dir.join(REPORT_FILE))
            .ok()
            .and_then(|t| serde_json::from_str::<FitReport>(&t).ok())
            .filter(|_| dir.join(MESH_FILE).is_file());
        if let Some(r) = report {
            return Self::fitted(subject, label, reused, &r, dice_threshold);
        }
        let err = std::fs::read_to_string(dir.join(ERROR_FILE))
            .ok()
            .and_then(|t| serde_json::from_str::<ErrorRecord>(&t).ok());
        match err {
            Some(e) => Self::failed(subject, label, &e.kind, &e.message),
            None => Self::failed(
                subject,
                label,
                "missing",
                &format!(
                    "{}: no readable {REPORT_FILE}: the subject has not been fitted yet, or its job failed",
                    dir.display()
                ),
            ),
        }
    }
}

/// The summary of a batch, in manifest order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchSummary {
    /// lapshape version.
    pub lapshape_version: String,
    /// The manifest.
    pub manifest: String,
    /// The template.
    pub template: String,
    /// The batch's Dice threshold of the `low_dice` flag, when it overrides the reports' own
    /// (`qc.min_dice` of the fit configuration).
    pub dice_threshold: Option<f64>,
    /// Subjects that raised each flag (every flag name, in column order).
    #[serde(default)]
    pub flag_counts: BTreeMap<String, usize>,
    /// Covariate column names, in manifest order.
    pub covariate_names: Vec<String>,
    /// Subjects `ok` and `failed`, and `reused`: the ok ones whose outputs of an earlier run
    /// were kept.
    pub counts: BTreeMap<String, usize>,
    /// One row per subject.
    pub subjects: Vec<SubjectSummary>,
}

/// Header of `summary.csv` before the flag columns.
pub const CSV_COLUMNS: [&str; 22] = [
    "id",
    "status",
    "reused",
    "label",
    "group",
    "image",
    "dice",
    "mean_surface_distance_mm",
    "p95_surface_distance_mm",
    "max_surface_distance_mm",
    "mesh_to_mask_mean_mm",
    "mask_to_mesh_mean_mm",
    "self_intersecting_pairs",
    "flipped_faces",
    "folded_edges",
    "distorted_faces",
    "n_faces",
    "placement_rotation_deg",
    "converged",
    "stop_reason",
    "iterations",
    "seconds",
];

/// The whole header of `summary.csv` before the covariate columns: [`CSV_COLUMNS`], one
/// `flag_<name>` column per flag ([`FLAG_NAMES`]), `flags` (the raised names joined by `;`),
/// `error_kind`, `error`.
pub fn csv_header() -> Vec<String> {
    CSV_COLUMNS
        .iter()
        .map(|s| s.to_string())
        .chain(FLAG_NAMES.iter().map(|n| format!("flag_{n}")))
        .chain(["flags", "error_kind", "error"].map(String::from))
        .collect()
}

impl BatchSummary {
    /// A summary of `subjects` (in manifest order).
    pub fn new(
        manifest: &Manifest,
        template: &Path,
        dice_threshold: Option<f64>,
        subjects: Vec<SubjectSummary>,
    ) -> BatchSummary {
        let mut flag_counts: BTreeMap<String, usize> =
            FLAG_NAMES.iter().map(|n| (n.to_string(), 0)).collect();
        for s in &subjects {
            for n in &s.flags.raised {
                *flag_counts.entry(n.clone()).or_default() += 1;
            }
        }
        let mut counts: BTreeMap<String, usize> = ["ok", "failed", "reused"]
            .iter()
            .map(|s| (s.to_string(), 0))
            .collect();
        for s in &subjects {
            *counts.entry(s.status.as_str().to_string()).or_default() += 1;
            if s.reused {
                *counts.entry("reused".to_string()).or_default() += 1;
            }
        }
        BatchSummary {
            lapshape_version: env!("CARGO_PKG_VERSION").to_string(),
            manifest: manifest.path.display().to_string(),
            template: template.display().to_string(),
            dice_threshold,
            flag_counts,
            covariate_names: manifest.covariate_names.clone(),
            counts,
            subjects,
        }
    }

    /// Number of subjects with this status.
    pub fn count(&self, status: Status) -> usize {
        self.subjects.iter().filter(|s| s.status == status).count()
    }

    /// Number of subjects whose outputs of an earlier run were kept.
    pub fn reused(&self) -> usize {
        self.subjects.iter().filter(|s| s.reused).count()
    }

    /// The CSV text: [`csv_header`] then the covariates; numbers with full precision, empty
    /// fields where a value does not apply, booleans as `true`/`false`.
    pub fn to_csv(&self) -> Result<String> {
        let mut w = csv::Writer::from_writer(Vec::new());
        let map = |e: csv::Error| Error::new(ErrorKind::Io, format!("cannot write CSV: {e}"));
        let header: Vec<String> = csv_header()
            .into_iter()
            .chain(self.covariate_names.iter().cloned())
            .collect();
        w.write_record(&header).map_err(map)?;
        for s in &self.subjects {
            let q = s.qc.as_ref();
            let num = |f: Option<f64>| f.map(|x| x.to_string()).unwrap_or_default();
            let mut row = vec![
                s.id.clone(),
                s.status.as_str().to_string(),
                s.reused.to_string(),
                s.label.clone(),
                s.group.clone(),
                s.image.clone(),
                num(q.map(|q| q.dice)),
                num(q.map(|q| q.mean_surface_distance)),
                num(q.map(|q| q.p95_surface_distance)),
                num(q.map(|q| q.max_surface_distance)),
                num(q.map(|q| q.mesh_to_mask_mean)),
                num(q.map(|q| q.mask_to_mesh_mean)),
                q.map(|q| q.self_intersecting_pairs.to_string())
                    .unwrap_or_default(),
                q.map(|q| q.flipped_faces.to_string()).unwrap_or_default(),
                q.map(|q| q.folded_edges.to_string()).unwrap_or_default(),
                q.map(|q| q.distorted_faces.to_string()).unwrap_or_default(),
                q.map(|q| q.n_faces.to_string()).unwrap_or_default(),
                num(q.map(|q| q.placement_rotation_deg)),
                q.map(|q| q.converged.to_string()).unwrap_or_default(),
                q.map(|q| q.stop_reason.clone()).unwrap_or_default(),
                q.map(|q| q.iterations.to_string()).unwrap_or_default(),
                num(q.map(|q| q.seconds)),
            ];
            // A failed subject has no flags: empty fields, like its QC numbers.
            row.extend(s.flags.values().iter().map(|v| {
                if q.is_some() {
                    v.to_string()
                } else {
                    String::new()
                }
            }));
            row.push(s.flags.joined());
            row.push(s.error_kind.clone().unwrap_or_default());
            row.push(s.error.clone().unwrap_or_default());
            for c in &self.covariate_names {
                row.push(s.covariates.get(c).cloned().unwrap_or_default());
            }
            w.write_record(&row).map_err(map)?;
        }
        let bytes = w
            .into_inner()
            .map_err(|e| Error::new(ErrorKind::Io, format!("cannot write CSV: {e}")))?;
        String::from_utf8(bytes).map_err(|e| Error::new(ErrorKind::Io, e.to_string()))
    }

    /// Write `summary.csv` and `summary.json` into `dir`, atomically.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let csv = self.to_csv()?;
        let p = dir.join(crate::batch::SUMMARY_CSV);
        crate::io::write_atomic(&p, |w| {
            w.write_all(csv.as_bytes()).map_err(crate::io::write_err)
        })?;
        crate::io::write_json(&dir.join(crate::batch::SUMMARY_JSON), self)
    }
}

/// Summarise an output folder for a manifest without fitting anything (`lapshape batch
/// --summary-only`, the last step of the Snakemake workflow): every subject's row is built by
/// [`SubjectSummary::from_dir`], none marked reused.
pub fn summarize_dir(
    manifest: &Manifest,
    template: &Path,
    out_dir: &Path,
    default_label: &LabelSelector,
    dice_threshold: Option<f64>,
) -> BatchSummary {
    let rows = manifest
        .subjects
        .iter()
        .map(|s| {
            let label = s.label.unwrap_or(*default_label);
            SubjectSummary::from_dir(s, &label, &out_dir.join(&s.id), false, dice_threshold)
        })
        .collect();
    BatchSummary::new(manifest, template, dice_threshold, rows)
}
