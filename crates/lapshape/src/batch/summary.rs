//! The cohort summary: one row per manifest subject with its status, QC and flags, written as
//! `summary.csv` and `summary.json`.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::batch::manifest::{Manifest, Subject};
use crate::batch::{ERROR_FILE, MESH_FILE, REPORT_FILE};
use crate::error::{Error, ErrorKind, Result};
use crate::fit::FitReport;
use crate::image::label::LabelSelector;

/// What happened to a subject in this run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Fitted in this run.
    Ok,
    /// Failed (see the error).
    Failed,
    /// Outputs of an earlier run with the same inputs were kept.
    Skipped,
}

impl Status {
    /// The name used in the summary.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Ok => "ok",
            Status::Failed => "failed",
            Status::Skipped => "skipped",
        }
    }
}

/// QC flags of a fitted subject.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Flags {
    /// Dice (Eq. 6) below the batch threshold.
    pub low_dice: bool,
    /// The fit reached the iteration cap before the α_min stage converged.
    pub not_converged: bool,
    /// Two principal variances were nearly equal, so the moment placement (II.A) had to break
    /// a tie between candidate rotations.
    pub placement_ambiguous: bool,
}

impl Flags {
    /// The raised flags' names joined by `;` ("" when none).
    pub fn joined(&self) -> String {
        [
            (self.low_dice, "low_dice"),
            (self.not_converged, "not_converged"),
            (self.placement_ambiguous, "placement_ambiguous"),
        ]
        .iter()
        .filter(|(on, _)| *on)
        .map(|(_, n)| *n)
        .collect::<Vec<_>>()
        .join(";")
    }

    /// Whether any flag is raised.
    pub fn any(&self) -> bool {
        self.low_dice || self.not_converged || self.placement_ambiguous
    }
}

/// QC numbers of a fitted subject, from its report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SubjectQc {
    /// Dice (Eq. 6).
    pub dice: f64,
    /// Mean vertex-to-boundary distance, mm.
    pub mean_surface_distance: f64,
    /// 95th percentile of that distance, mm.
    pub p95_surface_distance: f64,
    /// Self-intersecting triangle pairs of the fitted mesh.
    pub self_intersecting_pairs: usize,
    /// Whether the α_min stage converged.
    pub converged: bool,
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
    /// Status in this run.
    pub status: Status,
    /// The label selector used.
    pub label: String,
    /// The `group` column.
    pub group: String,
    /// The image as written in the manifest.
    pub image: String,
    /// QC, for fitted (ok or skipped) subjects.
    pub qc: Option<SubjectQc>,
    /// QC flags.
    pub flags: Flags,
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
            label: label.to_string(),
            group: subject.group.clone(),
            image: subject.image_field.clone(),
            qc: None,
            flags: Flags::default(),
            error_kind: None,
            error: None,
            covariates: subject.covariates.iter().cloned().collect(),
        }
    }

    /// A fitted subject's row from its report.
    pub fn fitted(
        subject: &Subject,
        label: &LabelSelector,
        status: Status,
        report: &FitReport,
        dice_threshold: f64,
    ) -> SubjectSummary {
        let mut s = Self::base(subject, label, status);
        s.qc = Some(SubjectQc {
            dice: report.qc.dice,
            mean_surface_distance: report.qc.mean_surface_distance,
            p95_surface_distance: report.qc.p95_surface_distance,
            self_intersecting_pairs: report.qc.self_intersecting_pairs,
            converged: report.converged,
            iterations: report.iterations,
            seconds: report.wall_seconds,
        });
        s.flags = Flags {
            low_dice: report.qc.dice.is_nan() || report.qc.dice < dice_threshold,
            not_converged: !report.converged,
            placement_ambiguous: report.placement.ambiguous,
        };
        s
    }

    /// A failed subject's row.
    pub fn failed(subject: &Subject, label: &LabelSelector, kind: &str, message: &str) -> Self {
        let mut s = Self::base(subject, label, Status::Failed);
        s.error_kind = Some(kind.to_string());
        s.error = Some(message.to_string());
        s
    }

    /// The row of a subject from what its folder holds (used for skipped subjects and by
    /// [`summarize_dir`]): a readable `report.json` next to `fit.vtk` → fitted with `status`; else the
    /// `error.json` of a failed run; else failed with kind `missing`.
    pub fn from_dir(
        subject: &Subject,
        label: &LabelSelector,
        dir: &Path,
        status: Status,
        dice_threshold: f64,
    ) -> SubjectSummary {
        let report = std::fs::read_to_string(dir.join(REPORT_FILE))
            .ok()
            .and_then(|t| serde_json::from_str::<FitReport>(&t).ok())
            .filter(|_| dir.join(MESH_FILE).is_file());
        if let Some(r) = report {
            return Self::fitted(subject, label, status, &r, dice_threshold);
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
    /// The Dice threshold of the `low_dice` flag.
    pub dice_threshold: f64,
    /// Covariate column names, in manifest order.
    pub covariate_names: Vec<String>,
    /// Subjects ok / failed / skipped in this run.
    pub counts: BTreeMap<String, usize>,
    /// One row per subject.
    pub subjects: Vec<SubjectSummary>,
}

/// Header of `summary.csv` before the covariate columns.
pub const CSV_COLUMNS: [&str; 17] = [
    "id",
    "status",
    "label",
    "group",
    "image",
    "dice",
    "mean_surface_distance_mm",
    "p95_surface_distance_mm",
    "self_intersecting_pairs",
    "converged",
    "iterations",
    "seconds",
    "flag_low_dice",
    "flag_not_converged",
    "flag_placement_ambiguous",
    "error_kind",
    "error",
];

impl BatchSummary {
    /// A summary of `subjects` (in manifest order).
    pub fn new(
        manifest: &Manifest,
        template: &Path,
        dice_threshold: f64,
        subjects: Vec<SubjectSummary>,
    ) -> BatchSummary {
        let mut counts: BTreeMap<String, usize> = ["ok", "failed", "skipped"]
            .iter()
            .map(|s| (s.to_string(), 0))
            .collect();
        for s in &subjects {
            *counts.entry(s.status.as_str().to_string()).or_default() += 1;
        }
        BatchSummary {
            lapshape_version: env!("CARGO_PKG_VERSION").to_string(),
            manifest: manifest.path.display().to_string(),
            template: template.display().to_string(),
            dice_threshold,
            covariate_names: manifest.covariate_names.clone(),
            counts,
            subjects,
        }
    }

    /// Number of subjects with this status.
    pub fn count(&self, status: Status) -> usize {
        self.subjects.iter().filter(|s| s.status == status).count()
    }

    /// The CSV text: [`CSV_COLUMNS`] then the covariates; numbers with full precision, empty
    /// fields where a value does not apply, booleans as `true`/`false`.
    pub fn to_csv(&self) -> Result<String> {
        let mut w = csv::Writer::from_writer(Vec::new());
        let map = |e: csv::Error| Error::new(ErrorKind::Io, format!("cannot write CSV: {e}"));
        let header: Vec<&str> = CSV_COLUMNS
            .iter()
            .copied()
            .chain(self.covariate_names.iter().map(|s| s.as_str()))
            .collect();
        w.write_record(&header).map_err(map)?;
        for s in &self.subjects {
            let q = s.qc.as_ref();
            let num = |f: Option<f64>| f.map(|x| x.to_string()).unwrap_or_default();
            let mut row = vec![
                s.id.clone(),
                s.status.as_str().to_string(),
                s.label.clone(),
                s.group.clone(),
                s.image.clone(),
                num(q.map(|q| q.dice)),
                num(q.map(|q| q.mean_surface_distance)),
                num(q.map(|q| q.p95_surface_distance)),
                q.map(|q| q.self_intersecting_pairs.to_string())
                    .unwrap_or_default(),
                q.map(|q| q.converged.to_string()).unwrap_or_default(),
                q.map(|q| q.iterations.to_string()).unwrap_or_default(),
                num(q.map(|q| q.seconds)),
                s.flags.low_dice.to_string(),
                s.flags.not_converged.to_string(),
                s.flags.placement_ambiguous.to_string(),
                s.error_kind.clone().unwrap_or_default(),
                s.error.clone().unwrap_or_default(),
            ];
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
        crate::batch::outputs::write_json(&dir.join(crate::batch::SUMMARY_JSON), self)
    }
}

/// Summarise an output folder for a manifest without fitting anything (`lapshape batch
/// --summary-only`, the last step of the Snakemake workflow): every subject's row is built by
/// [`SubjectSummary::from_dir`] with status ok.
pub fn summarize_dir(
    manifest: &Manifest,
    template: &Path,
    out_dir: &Path,
    default_label: &LabelSelector,
    dice_threshold: f64,
) -> BatchSummary {
    let rows = manifest
        .subjects
        .iter()
        .map(|s| {
            let label = s.label.unwrap_or(*default_label);
            SubjectSummary::from_dir(s, &label, &out_dir.join(&s.id), Status::Ok, dice_threshold)
        })
        .collect();
    BatchSummary::new(manifest, template, dice_threshold, rows)
}
