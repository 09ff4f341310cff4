//! Cohort processing: fit one template to every subject of a manifest, in parallel, resumably,
//! with each subject's failure isolated from the others.
//!
//! - [`manifest`]: the CSV manifest (`id,image[,label,group,covariates…]`), validated up front.
//! - [`hash`]: input hashes and the `done.json` record that makes reruns skip finished subjects.
//! - [`summary`]: per-subject QC rows and flags, `summary.csv` / `summary.json`.
//! - [`synthetic`]: a generated cohort on disk (phantom template and transformed targets).
//! - [`run`]: the runner.
//!
//! # Output layout
//! `OUT/<id>/fit.vtk` (the fitted mesh with point data, see [`crate::fit::outputs::point_data`]),
//! `OUT/<id>/report.json` (the fit report, [`crate::fit::outputs::report_json`]), `OUT/<id>/landmarks.csv`
//! (when landmarks are given), `OUT/<id>/done.json` (written last) or `OUT/<id>/error.json` (a
//! failed subject), and `OUT/summary.csv`, `OUT/summary.json`. Every file is written atomically
//! ([`crate::io::write_atomic`]): a process killed at any moment leaves either the old file or
//! the new one, never a partial one, and at most a hidden `.<name>.<pid>.tmp` file that the next
//! run of that subject removes.
//!
//! # Parallelism and determinism
//! `jobs` worker threads take subjects in manifest order; each runs its subjects' fits inside
//! its own one-thread rayon pool, so the inner parallel loops of the fit do not oversubscribe
//! the machine: `jobs` workers use `jobs` cores. The fit is bitwise deterministic for any
//! number of threads (see [`crate::fit`]), so outputs are byte-identical for every `jobs`
//! (apart from the timings inside the report).

pub mod hash;
pub mod manifest;
pub mod summary;
pub mod synthetic;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use crate::error::{Error, ErrorKind, Result};
use crate::fit::outputs as fit_outputs;
use crate::fit::{fit, FitConfig, NoObserver};
use crate::image::label::LabelSelector;
use crate::io::landmarks::{self, Landmark};
use crate::io::{self, image as image_io, mesh as mesh_io, ReadLimits};
use crate::mesh::checks::require_closed_manifold;
use crate::mesh::Mesh;

pub use hash::{DoneRecord, InputHasher};
pub use manifest::{Manifest, Subject};
pub use summary::{summarize_dir, BatchSummary, ErrorRecord, Status, SubjectSummary};

/// The fitted mesh of a subject.
pub const MESH_FILE: &str = "fit.vtk";
/// The fit report of a subject.
pub const REPORT_FILE: &str = "report.json";
/// The fitted landmarks of a subject (when landmarks are given).
pub const LANDMARKS_FILE: &str = "landmarks.csv";
/// The completion record of a subject, written last.
pub const DONE_FILE: &str = "done.json";
/// The error record of a failed subject.
pub const ERROR_FILE: &str = "error.json";
/// The cohort summary (CSV).
pub const SUMMARY_CSV: &str = "summary.csv";
/// The cohort summary (JSON).
pub const SUMMARY_JSON: &str = "summary.json";

/// Valid numbers of subjects fitted in parallel (`--jobs`).
pub const JOBS_RANGE: crate::params::Range = crate::params::Range::count(1, 1024);

/// Valid Dice thresholds of the low-Dice flag (`--dice-threshold`).
pub const DICE_THRESHOLD_RANGE: crate::params::Range = crate::params::Range::closed(0.0, 1.0);

/// Everything a batch needs.
#[derive(Debug, Clone)]
pub struct BatchSpec {
    /// The validated manifest.
    pub manifest: Manifest,
    /// The template mesh file.
    pub template: PathBuf,
    /// The output folder.
    pub out_dir: PathBuf,
    /// Fit parameters, the same for every subject.
    pub config: FitConfig,
    /// Template landmarks file (`name,index` or `name,x,y,z`), if any.
    pub landmarks: Option<PathBuf>,
    /// Label selector of rows without a `label`.
    pub default_label: LabelSelector,
    /// Parallel subjects (worker threads), at least 1.
    pub jobs: usize,
    /// Dice below this raises the `low_dice` flag in the summary, overriding `qc.min_dice` of
    /// the configuration (which the reports' own flags use); `None`: the reports' flags.
    pub dice_threshold: Option<f64>,
    /// Refit every subject, even those whose `done.json` matches.
    pub force: bool,
}

/// Receives the progress of a batch, from the worker threads.
pub trait BatchObserver: Sync {
    /// Called once before any fit: `total` subjects of which `to_run` will be fitted (the
    /// others are done with the same inputs: their outputs are reused).
    fn planned(&self, _total: usize, _to_run: usize) {}
    /// Called once before any fit with each warning about the shared inputs (e.g. a template
    /// with slivers, [`crate::fit::flags::template_warnings`]).
    fn warning(&self, _message: &str) {}
    /// Called when a subject starts fitting.
    fn started(&self, _id: &str) {}
    /// Called when a subject to run has finished (ok or failed), with its wall seconds
    /// (reading, fitting and writing).
    fn finished(&self, _summary: &SubjectSummary, _seconds: f64) {}
}

/// An observer that ignores everything.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoBatchObserver;

impl BatchObserver for NoBatchObserver {}

/// The shared, read-once inputs of a batch.
struct Shared {
    template: Mesh,
    /// Hasher that has absorbed the scheme, version and template bytes.
    hasher: InputHasher,
    config_toml: String,
    landmarks_bytes: Option<Vec<u8>>,
    landmarks: Option<Vec<Landmark>>,
}

impl Shared {
    fn load(spec: &BatchSpec) -> Result<Shared> {
        let template_bytes = io::read_file(&spec.template)?;
        let template = mesh_io::read_mesh_with(&spec.template, &ReadLimits::default())?.mesh;
        require_closed_manifold(&template, "template").map_err(|e| e.with_path(&spec.template))?;
        spec.config.check()?;
        let mut hasher = InputHasher::new();
        hasher.part("template", &template_bytes);
        let (landmarks_bytes, landmarks) = match &spec.landmarks {
            Some(p) => {
                let lms = landmarks::read_landmarks(p, &template)?;
                // Refused here, before any subject runs (every fit would refuse them).
                crate::fit::flags::check_landmarks(&lms, &template, &spec.config.qc)
                    .map_err(|e| e.with_path(p))?;
                (Some(io::read_file(p)?), Some(lms))
            }
            None => (None, None),
        };
        Ok(Shared {
            template,
            hasher,
            config_toml: spec.config.to_toml_string(),
            landmarks_bytes,
            landmarks,
        })
    }

    /// The input hash of a subject, given its image bytes.
    fn subject_hash(&self, image_bytes: &[u8], label: &LabelSelector) -> String {
        let mut h = self.hasher.clone();
        h.part("image", image_bytes)
            .part("label", label.to_string().as_bytes())
            .part("config", self.config_toml.as_bytes())
            .optional("landmarks", self.landmarks_bytes.as_deref());
        h.finish()
    }
}

/// The input hash of every subject (`Err` for an unreadable image), reading each distinct
/// image file once.
fn plan_hashes(spec: &BatchSpec, shared: &Shared) -> Vec<std::result::Result<String, Error>> {
    let mut cache: std::collections::BTreeMap<PathBuf, std::result::Result<Vec<u8>, String>> =
        Default::default();
    spec.manifest
        .subjects
        .iter()
        .map(|s| {
            let label = s.label.unwrap_or(spec.default_label);
            let entry = cache
                .entry(s.image.clone())
                .or_insert_with(|| io::read_file(&s.image).map_err(|e| e.to_string()));
            match entry {
                Ok(bytes) => Ok(shared.subject_hash(bytes, &label)),
                Err(_) => Err(Error::new(
                    ErrorKind::Io,
                    format!(
                        "image \"{}\" (manifest line {}) cannot be read: {}",
                        s.image_field,
                        s.line,
                        match std::fs::metadata(&s.image) {
                            Err(e) if e.kind() == std::io::ErrorKind::NotFound =>
                                "no such file".to_string(),
                            Err(e) => e.to_string(),
                            Ok(_) => "it is not a readable file".to_string(),
                        }
                    ),
                )
                .with_path(&s.image)),
            }
        })
        .collect()
}

/// Refuse output paths that are inputs (a template or image inside `OUT/<id>/` under an
/// output's name).
fn check_outputs_are_not_inputs(spec: &BatchSpec) -> Result<()> {
    let canon = |p: &Path| p.canonicalize().ok();
    let mut inputs: Vec<PathBuf> = [Some(&spec.template), spec.landmarks.as_ref()]
        .into_iter()
        .flatten()
        .chain(spec.manifest.subjects.iter().map(|s| &s.image))
        .filter_map(|p| canon(p))
        .collect();
    if let Some(m) = canon(&spec.manifest.path) {
        inputs.push(m);
    }
    inputs.sort();
    for s in &spec.manifest.subjects {
        for name in [
            MESH_FILE,
            REPORT_FILE,
            LANDMARKS_FILE,
            DONE_FILE,
            ERROR_FILE,
        ] {
            let out = spec.out_dir.join(&s.id).join(name);
            if let Some(c) = canon(&out) {
                if inputs.binary_search(&c).is_ok() {
                    return Err(Error::new(
                        ErrorKind::OutputExists,
                        "this output of the batch is also one of its inputs; choose another output folder",
                    )
                    .with_path(out));
                }
            }
        }
    }
    for name in [SUMMARY_CSV, SUMMARY_JSON] {
        let out = spec.out_dir.join(name);
        if let Some(c) = canon(&out) {
            if inputs.binary_search(&c).is_ok() {
                return Err(Error::new(
                    ErrorKind::OutputExists,
                    "the batch summary would overwrite one of its inputs; choose another output folder",
                )
                .with_path(out));
            }
        }
    }
    Ok(())
}

/// Remove the temporary files (`.<name>.<pid>.tmp`) a killed run may have left in `dir`.
fn remove_stale_temporaries(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.ends_with(".tmp") && e.path().is_file() {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

fn remove_if_exists(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(Error::io(path, e)),
    }
}

/// Remove a subject's outputs other than `done.json` (mesh, report, landmarks, error record).
fn remove_outputs(dir: &Path) -> Result<()> {
    for name in [MESH_FILE, REPORT_FILE, LANDMARKS_FILE, ERROR_FILE] {
        remove_if_exists(&dir.join(name))?;
    }
    Ok(())
}

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".to_string())
}

/// Fit one subject and write its outputs, `done.json` last; returns the report.
fn fit_subject(
    spec: &BatchSpec,
    shared: &Shared,
    subject: &Subject,
    label: &LabelSelector,
    dir: &Path,
    input_hash: &str,
) -> Result<crate::fit::FitReport> {
    let mask = image_io::read_mask(&subject.image, label, &ReadLimits::default())?;
    crate::image::label::require_selected(&mask, label, &subject.image)?;
    let result = fit(
        &shared.template,
        &mask,
        &spec.config,
        shared.landmarks.as_deref(),
        &mut NoObserver,
    )
    .map_err(|e| {
        let msg = format!(
            "fitting {} to {}: {}",
            spec.template.display(),
            subject.image.display(),
            e
        );
        Error::new(e.kind(), msg)
    })?;
    let mesh_path = dir.join(MESH_FILE);
    mesh_io::write_mesh(
        &mesh_path,
        &result.fitted,
        &fit_outputs::point_data(&result),
    )?;
    let report_path = dir.join(REPORT_FILE);
    crate::io::write_json(
        &report_path,
        &fit_outputs::report_json(&result, &spec.template, &subject.image, label)?,
    )?;
    let mut written = vec![MESH_FILE, REPORT_FILE];
    if let Some(lms) = &shared.landmarks {
        landmarks::write_landmarks(&dir.join(LANDMARKS_FILE), lms, &result.fitted)?;
        written.push(LANDMARKS_FILE);
    }
    let mut output_hashes = std::collections::BTreeMap::new();
    for name in written {
        output_hashes.insert(name.to_string(), hash::file_sha256(&dir.join(name))?);
    }
    DoneRecord {
        id: subject.id.clone(),
        input_hash: input_hash.to_string(),
        lapshape_version: env!("CARGO_PKG_VERSION").to_string(),
        outputs: output_hashes,
    }
    .write(&dir.join(DONE_FILE))?;
    Ok(result.report)
}

/// Run one subject to completion, never panicking: the row for the summary.
fn run_subject(
    spec: &BatchSpec,
    shared: &Shared,
    subject: &Subject,
    input_hash: &str,
) -> SubjectSummary {
    let label = subject.label.unwrap_or(spec.default_label);
    let dir = spec.out_dir.join(&subject.id);
    let attempt = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| -> Result<_> {
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        remove_stale_temporaries(&dir);
        // The old completion record goes first: from here on, the folder is "not done".
        remove_if_exists(&dir.join(DONE_FILE))?;
        // Then the outputs of an earlier run with other inputs: none may outlive this run
        // (a stale landmarks.csv next to a new mesh, or an old report that `--summary-only`
        // would take for this run's result after the refit failed).
        remove_outputs(&dir)?;
        fit_subject(spec, shared, subject, &label, &dir, input_hash)
    }));
    let (kind, message) = match attempt {
        Ok(Ok(report)) => {
            // The row from the report as written (and parsed back), so that this run, a
            // later skip and `summarize_dir` give bitwise the same numbers.
            let row = SubjectSummary::from_dir(subject, &label, &dir, false, spec.dice_threshold);
            return if row.qc.is_some() {
                row
            } else {
                SubjectSummary::fitted(subject, &label, false, &report, spec.dice_threshold)
            };
        }
        Ok(Err(e)) => (e.kind().as_str().to_string(), e.to_string()),
        Err(p) => (
            "panic".to_string(),
            format!("internal error (please report): {}", panic_message(&*p)),
        ),
    };
    record_failure(&dir, subject, &label, &kind, &message)
}

fn record_failure(
    dir: &Path,
    subject: &Subject,
    label: &LabelSelector,
    kind: &str,
    message: &str,
) -> SubjectSummary {
    let rec = ErrorRecord {
        id: subject.id.clone(),
        kind: kind.to_string(),
        message: message.to_string(),
    };
    // Best effort: the summary carries the error either way. Outputs of an earlier run are
    // removed so that the folder says "failed", not the old result.
    if std::fs::create_dir_all(dir).is_ok() {
        let _ = remove_if_exists(&dir.join(DONE_FILE));
        let _ = remove_outputs(dir);
        let _ = crate::io::write_json(&dir.join(ERROR_FILE), &rec);
    }
    SubjectSummary::failed(subject, label, kind, message)
}

/// Run a batch: validate the shared inputs (template closed manifold, configuration,
/// landmarks, outputs not overwriting inputs — these abort the batch with an error), hash every
/// subject's inputs, skip subjects whose `done.json` matches (unless `force`), fit the others on
/// `jobs` workers, and write `summary.csv` and `summary.json`. Subject failures (unreadable or
/// corrupt image, empty selection, failed fit, even a panic) are recorded in the summary and in
/// `OUT/<id>/error.json`; the other subjects finish. Returns the summary in manifest order.
pub fn run(spec: &BatchSpec, observer: &dyn BatchObserver) -> Result<BatchSummary> {
    JOBS_RANGE.check_count("jobs", spec.jobs as u64)?;
    if let Some(t) = spec.dice_threshold {
        DICE_THRESHOLD_RANGE.check("the Dice threshold", t)?;
    }
    let shared = Shared::load(spec)?;
    for w in crate::fit::flags::template_warnings(&shared.template) {
        observer.warning(&format!("{}: {w}", spec.template.display()));
    }
    if spec.out_dir.exists() && !spec.out_dir.is_dir() {
        return Err(
            Error::invalid_input("the output must be a folder, but this path is a file")
                .with_path(&spec.out_dir),
        );
    }
    std::fs::create_dir_all(&spec.out_dir).map_err(|e| Error::io(&spec.out_dir, e))?;
    check_outputs_are_not_inputs(spec)?;
    remove_stale_temporaries(&spec.out_dir);

    let subjects = &spec.manifest.subjects;
    let hashes = plan_hashes(spec, &shared);
    let mut rows: Vec<Option<SubjectSummary>> = vec![None; subjects.len()];
    let mut todo: Vec<(usize, String)> = Vec::new();
    let mut failed_early: Vec<usize> = Vec::new();
    for (i, (s, h)) in subjects.iter().zip(hashes).enumerate() {
        let label = s.label.unwrap_or(spec.default_label);
        let dir = spec.out_dir.join(&s.id);
        match h {
            Err(e) => {
                rows[i] = Some(record_failure(
                    &dir,
                    s,
                    &label,
                    e.kind().as_str(),
                    &e.to_string(),
                ));
                failed_early.push(i);
            }
            Ok(h) => {
                let done = (!spec.force)
                    .then(|| DoneRecord::read(&dir.join(DONE_FILE)))
                    .flatten()
                    .is_some_and(|d| d.is_valid(&dir, &h));
                if done {
                    rows[i] = Some(SubjectSummary::from_dir(
                        s,
                        &label,
                        &dir,
                        true,
                        spec.dice_threshold,
                    ));
                } else {
                    todo.push((i, h));
                }
            }
        }
    }
    observer.planned(subjects.len(), todo.len() + failed_early.len());
    for &i in &failed_early {
        if let Some(row) = &rows[i] {
            observer.finished(row, 0.0);
        }
    }

    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(usize, SubjectSummary)>> = Mutex::new(Vec::new());
    let workers = spec.jobs.min(todo.len()).max(1);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                // A worker whose pool cannot start leaves its subjects to the others (or,
                // if none can start, to the "not run" rows below).
                let Ok(pool) = rayon::ThreadPoolBuilder::new().num_threads(1).build() else {
                    return;
                };
                loop {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    let Some((i, h)) = todo.get(k) else { break };
                    let s = &subjects[*i];
                    observer.started(&s.id);
                    let t = Instant::now();
                    let row = pool.install(|| run_subject(spec, &shared, s, h));
                    observer.finished(&row, t.elapsed().as_secs_f64());
                    results
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .push((*i, row));
                }
            });
        }
    });
    for (i, row) in results.into_inner().unwrap_or_else(|p| p.into_inner()) {
        rows[i] = Some(row);
    }
    let rows: Vec<SubjectSummary> = rows
        .into_iter()
        .zip(subjects)
        .map(|(r, s)| {
            r.unwrap_or_else(|| {
                SubjectSummary::failed(
                    s,
                    &s.label.unwrap_or(spec.default_label),
                    "io",
                    "the subject was not run (no worker thread could start)",
                )
            })
        })
        .collect();
    let summary = BatchSummary::new(&spec.manifest, &spec.template, spec.dice_threshold, rows);
    summary.write(&spec.out_dir)?;
    Ok(summary)
}
