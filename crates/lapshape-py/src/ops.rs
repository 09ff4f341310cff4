//! The operations: read/write meshes and images, fit, template, eval, batch, stats.
//!
//! Inputs given as paths are read exactly as the command line reads them (so the same inputs
//! give the same vertices as `lapshape fit`); inputs given as arrays are converted by
//! [`crate::convert`] and then go through the same library calls. The GIL is released for the
//! work itself.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use lapshape::batch::{
    self as lbatch, BatchObserver, BatchSpec, BatchSummary, Manifest, SubjectSummary,
};
use lapshape::fit::{self as lfit, FitConfig, NoObserver};
use lapshape::image::label::{require_selected, LabelSelector};
use lapshape::io::{self, image as image_io, landmarks, mesh as mesh_io};
use lapshape::template as tpl;
use lapshape::{Mesh, Volume};
use lapshape_stats::cohort::Cohort;
use lapshape_stats::design::Variables;
use lapshape_stats::glm::Response;
use lapshape_stats::inference::InferenceOptions;
use lapshape_stats::run::{self as study, Event, StudySpec};
use lapshape_stats::tfce::TfceParams;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::convert::{self, json_to_py, to_py_value};
use crate::errors::{bad_input, to_py, IntoPy};

/// Add the functions to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(read_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(write_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(read_image, m)?)?;
    m.add_function(wrap_pyfunction!(write_image, m)?)?;
    m.add_function(wrap_pyfunction!(default_config, m)?)?;
    m.add_function(wrap_pyfunction!(config_toml, m)?)?;
    m.add_function(wrap_pyfunction!(fit, m)?)?;
    m.add_function(wrap_pyfunction!(template, m)?)?;
    m.add_function(wrap_pyfunction!(group_template, m)?)?;
    m.add_function(wrap_pyfunction!(eval, m)?)?;
    m.add_function(wrap_pyfunction!(batch, m)?)?;
    m.add_function(wrap_pyfunction!(stats, m)?)?;
    Ok(())
}

/// A path argument (str or os.PathLike), or None for anything else.
fn as_path(obj: &Bound<'_, PyAny>) -> Option<PathBuf> {
    if obj.is_instance_of::<PyTuple>() {
        return None;
    }
    obj.extract::<PathBuf>().ok()
}

/// A mesh argument: a path (read as the command line reads it; reader warnings returned) or a
/// `(vertices, faces)` tuple.
fn mesh_arg(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    what: &str,
) -> PyResult<(Mesh, Option<PathBuf>, Vec<String>)> {
    match as_path(obj) {
        Some(p) => {
            let file = py
                .detach(|| mesh_io::read_mesh_with(&p, &io::ReadLimits::default()))
                .py_err()?;
            let warnings = file
                .warnings
                .iter()
                .map(|w| format!("{}: {w}", p.display()))
                .collect();
            Ok((file.mesh, Some(p), warnings))
        }
        None => Ok((convert::mesh_from_tuple(obj, what)?, None, Vec::new())),
    }
}

fn selector(label: &str) -> PyResult<LabelSelector> {
    label
        .parse::<LabelSelector>()
        .map_err(|e| e.prefixed(format!("label {label:?}")))
        .py_err()
}

/// A target mask: a path (read as `lapshape fit` reads `--image`) or an `(array, affine)` tuple.
fn mask_arg(
    py: Python<'_>,
    obj: &Bound<'_, PyAny>,
    sel: &LabelSelector,
) -> PyResult<(Volume<u8>, Option<PathBuf>)> {
    match as_path(obj) {
        Some(p) => {
            let mask = py
                .detach(|| {
                    let mask = image_io::read_mask(&p, sel, &io::ReadLimits::default())?;
                    require_selected(&mask, sel, &p)?;
                    Ok(mask)
                })
                .py_err()?;
            Ok((mask, Some(p)))
        }
        None => {
            let (dims, data, m) = image_tuple(obj)?;
            Ok((py.detach(|| convert::mask_of(dims, &data, m, sel))?, None))
        }
    }
}

type ImageParts = ([usize; 3], Vec<f32>, lapshape::glam::DMat4);

fn image_tuple(obj: &Bound<'_, PyAny>) -> PyResult<ImageParts> {
    let t = obj.cast::<PyTuple>().map_err(|_| {
        bad_input("image: expected a path or a (data, affine) tuple of numpy arrays")
    })?;
    if t.len() != 2 {
        return Err(bad_input(format!(
            "image: expected a (data, affine) tuple, got a tuple of {} items",
            t.len()
        )));
    }
    let (dims, data) = convert::voxels(&t.get_item(0)?)?;
    let m = convert::affine(&t.get_item(1)?)?;
    Ok((dims, data, m))
}

/// A fit configuration: None (defaults), a TOML file path, or a dict of the TOML's keys.
fn config_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<FitConfig> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(FitConfig::default());
    };
    if let Some(p) = as_path(obj).filter(|_| !obj.is_instance_of::<PyDict>()) {
        let text = std::fs::read_to_string(&p)
            .map_err(|e| lapshape::Error::io(&p, e))
            .py_err()?;
        return FitConfig::from_toml_str(&text)
            .map_err(|e| e.with_path(&p))
            .py_err();
    }
    if !obj.is_instance_of::<PyDict>() {
        return Err(bad_input(
            "config: expected None, a TOML file path or a dict of its keys",
        ));
    }
    let json = convert::py_to_json(obj)?;
    let value: toml::Value =
        serde_json::from_value(json).map_err(|e| bad_input(format!("config: {e}")))?;
    let text =
        toml::to_string(&value).map_err(|e| bad_input(format!("config: not TOML-able: {e}")))?;
    FitConfig::from_toml_str(&text)
        .map_err(|e| e.prefixed("config"))
        .py_err()
}

/// Landmarks: None, a CSV path (`name,index` or `name,x,y,z`), or a dict name → vertex index
/// or (x, y, z).
fn landmarks_arg(
    obj: Option<&Bound<'_, PyAny>>,
    mesh: &Mesh,
) -> PyResult<Option<Vec<landmarks::Landmark>>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(None);
    };
    if let Some(p) = as_path(obj).filter(|_| !obj.is_instance_of::<PyDict>()) {
        return landmarks::read_landmarks(&p, mesh).map(Some).py_err();
    }
    let d = obj.cast::<PyDict>().map_err(|_| {
        bad_input("landmarks: expected None, a CSV path or a dict name → index or (x, y, z)")
    })?;
    let mut text = String::new();
    for (k, v) in d.iter() {
        let name: String = k.extract()?;
        if name.contains(',') || name.contains('\n') {
            return Err(bad_input(format!(
                "landmarks: the name {name:?} holds a comma or a newline"
            )));
        }
        if let Ok(i) = v.extract::<i64>() {
            text.push_str(&format!("{name},{i}\n"));
        } else if let Ok((x, y, z)) = v.extract::<(f64, f64, f64)>() {
            text.push_str(&format!("{name},{x:e},{y:e},{z:e}\n"));
        } else {
            return Err(bad_input(format!(
                "landmarks[{name:?}]: expected a vertex index or an (x, y, z) point"
            )));
        }
    }
    landmarks::parse_landmarks(&text, mesh)
        .map(Some)
        .map_err(|e| e.prefixed("landmarks"))
        .py_err()
}

/// read_mesh(path) -> (vertices, faces, point_data)
///
/// Read a mesh file (VTK, PLY, OBJ, OFF, STL by extension) as `(vertices (n, 3) float64,
/// faces (m, 3) int64, point_data dict)`.
#[pyfunction]
fn read_mesh<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyTuple>> {
    let file = py
        .detach(|| mesh_io::read_mesh_with(&path, &io::ReadLimits::default()))
        .py_err()?;
    let v = convert::positions_array(py, file.mesh.positions());
    let f = convert::faces_array(py, file.mesh.faces());
    let d = convert::point_data_dict(py, &file.point_data)?;
    PyTuple::new(py, [v, f, d.into_any()])
}

/// write_mesh(path, vertices, faces, point_data=None)
///
/// Write a mesh (format by extension), atomically, with optional point data (a dict of
/// (n,) scalars and (n, 3) vectors, float64; VTK and PLY carry it).
#[pyfunction]
#[pyo3(signature = (path, vertices, faces, point_data=None))]
fn write_mesh(
    py: Python<'_>,
    path: PathBuf,
    vertices: &Bound<'_, PyAny>,
    faces: &Bound<'_, PyAny>,
    point_data: Option<&Bound<'_, PyAny>>,
) -> PyResult<()> {
    let mesh = Mesh::new(
        convert::positions(vertices, "vertices")?,
        convert::faces(faces, "faces")?,
    )
    .py_err()?;
    let data = convert::point_data_from(point_data)?;
    py.detach(|| mesh_io::write_mesh(&path, &mesh, &data))
        .py_err()
}

/// read_image(path) -> (data, affine)
///
/// Read an image (NIfTI-1/2, NRRD, MetaImage) as `(data float32 [i, j, k] Fortran-ordered,
/// affine (4, 4) voxel → RAS mm)`, intensity scaling applied.
#[pyfunction]
fn read_image<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyTuple>> {
    let img = py.detach(|| image_io::read_image(&path)).py_err()?;
    let data = convert::volume_array(py, &img.volume);
    let a = convert::affine_array(py, &img.volume.affine());
    PyTuple::new(py, [data, a])
}

/// write_image(path, data, affine)
///
/// Write a 3-D array (indexed [i, j, k]) with its voxel → RAS mm affine as an image (format by
/// extension), as float32 samples, atomically.
#[pyfunction]
fn write_image(
    py: Python<'_>,
    path: PathBuf,
    data: &Bound<'_, PyAny>,
    affine: &Bound<'_, PyAny>,
) -> PyResult<()> {
    let (dims, vals) = convert::voxels(data)?;
    let m = convert::affine(affine)?;
    let vol = Volume::new(dims, vals, m).py_err()?;
    py.detach(|| image_io::write_image(&path, &vol)).py_err()
}

/// default_config() -> dict
///
/// The default fit configuration as a dict of its TOML keys.
#[pyfunction]
fn default_config(py: Python<'_>) -> PyResult<Bound<'_, PyAny>> {
    to_py_value(py, &FitConfig::default())
}

/// config_toml(config=None) -> str
///
/// The configuration (defaults, a TOML path or a dict merged over them) as documented TOML:
/// each key with its meaning, default and valid range (`lapshape fit --print-config`).
#[pyfunction]
#[pyo3(signature = (config=None))]
fn config_toml(config: Option<&Bound<'_, PyAny>>) -> PyResult<String> {
    Ok(config_arg(config)?.to_documented_toml())
}

/// fit(template, image, label="binary", config=None, landmarks=None) -> dict
///
/// Fit the template to the object of the image; keys `vertices`, `faces`, `placed`,
/// `point_data`, `report` (the JSON report of `lapshape fit`), `qc`, `flags`, `converged`,
/// `landmarks`, `warnings`.
#[pyfunction]
#[pyo3(signature = (template, image, label="binary", config=None, landmarks=None))]
fn fit<'py>(
    py: Python<'py>,
    template: &Bound<'py, PyAny>,
    image: &Bound<'py, PyAny>,
    label: &str,
    config: Option<&Bound<'py, PyAny>>,
    landmarks: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let cfg = config_arg(config)?;
    let sel = selector(label)?;
    let (tmesh, tpath, mut warnings) = mesh_arg(py, template, "template")?;
    let (mask, ipath) = mask_arg(py, image, &sel)?;
    let lms = landmarks_arg(landmarks, &tmesh)?;
    let result = py
        .detach(|| {
            lfit::fit(&tmesh, &mask, &cfg, lms.as_deref(), &mut NoObserver).map_err(|e| {
                match (&tpath, &ipath) {
                    (Some(t), Some(i)) => {
                        e.prefixed(format!("fitting {} to {}", t.display(), i.display()))
                    }
                    _ => e,
                }
            })
        })
        .py_err()?;
    let array = PathBuf::from("<array>");
    let report = lfit::outputs::report_json(
        &result,
        tpath.as_deref().unwrap_or(&array),
        ipath.as_deref().unwrap_or(&array),
        &sel,
    )
    .py_err()?;
    warnings.extend(result.report.warnings.iter().cloned());
    let out = PyDict::new(py);
    out.set_item(
        "vertices",
        convert::positions_array(py, result.fitted.positions()),
    )?;
    out.set_item("faces", convert::faces_array(py, result.fitted.faces()))?;
    out.set_item(
        "placed",
        convert::positions_array(py, result.placed.positions()),
    )?;
    out.set_item(
        "point_data",
        convert::point_data_dict(py, &lfit::outputs::point_data(&result))?,
    )?;
    out.set_item("qc", json_to_py(py, &report["qc"])?)?;
    out.set_item("flags", result.report.flags.raised.clone())?;
    out.set_item("converged", result.report.converged)?;
    let lm = PyDict::new(py);
    if let Some(lms) = &lms {
        for l in lms {
            let p = l.position(&result.fitted).py_err()?;
            lm.set_item(&l.name, (p.x, p.y, p.z))?;
        }
    }
    out.set_item("landmarks", lm)?;
    out.set_item("warnings", warnings)?;
    out.set_item("report", json_to_py(py, &report)?)?;
    Ok(out)
}

/// template(image, label="binary", smooth=None, vertices=None, genus=None) -> dict
///
/// A template surface from one segmentation (`lapshape template --image`); keys `vertices`,
/// `faces`, `report`.
#[pyfunction]
#[pyo3(signature = (image, label="binary", smooth=None, vertices=None, genus=None))]
fn template<'py>(
    py: Python<'py>,
    image: &Bound<'py, PyAny>,
    label: &str,
    smooth: Option<f64>,
    vertices: Option<usize>,
    genus: Option<u32>,
) -> PyResult<Bound<'py, PyDict>> {
    let sel = selector(label)?;
    let mut opts = tpl::TemplateOptions::default();
    if let Some(s) = smooth {
        opts.smoothing_sigma_mm = s;
    }
    if let Some(k) = vertices {
        opts.target_vertices = k;
    }
    opts.expected_genus = genus;
    opts.check().py_err()?;
    let (mask, path) = mask_arg(py, image, &sel)?;
    let result = py
        .detach(|| {
            tpl::build_template_from_mask_with(&mask, &opts, &mut tpl::NoTemplateObserver).map_err(
                |e| match &path {
                    Some(p) => e.with_path(p),
                    None => e,
                },
            )
        })
        .py_err()?;
    let out = PyDict::new(py);
    out.set_item(
        "vertices",
        convert::positions_array(py, result.mesh.positions()),
    )?;
    out.set_item("faces", convert::faces_array(py, result.mesh.faces()))?;
    out.set_item("report", to_py_value(py, &result.report)?)?;
    Ok(out)
}

/// group_template(manifest, label="binary", smooth=None, vertices=None, genus=None, rounds=0,
/// tolerance=None, reference="closest", config=None) -> dict
///
/// The group template of a manifest's subjects (`lapshape template --manifest`): moment
/// alignment to a reference, the mean shape image thresholded at ½, its surface; `rounds` of
/// fit-and-average refinement. Keys `vertices`, `faces`, `report` (the group report),
/// `template_report`, `mean_image` (data, affine), `subjects`.
#[pyfunction]
#[pyo3(signature = (manifest, label="binary", smooth=None, vertices=None, genus=None, rounds=0,
                    tolerance=None, reference="closest", config=None))]
#[allow(clippy::too_many_arguments)]
fn group_template<'py>(
    py: Python<'py>,
    manifest: PathBuf,
    label: &str,
    smooth: Option<f64>,
    vertices: Option<usize>,
    genus: Option<u32>,
    rounds: usize,
    tolerance: Option<f64>,
    reference: &str,
    config: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let default_label = selector(label)?;
    let reference = match reference {
        "closest" => tpl::ReferenceChoice::ClosestToMeanVolume,
        "first" => tpl::ReferenceChoice::First,
        other => {
            return Err(bad_input(format!(
                "reference must be \"closest\" or \"first\", got {other:?}"
            )))
        }
    };
    let mut opts = tpl::GroupOptions {
        reference,
        refine_rounds: rounds,
        fit: config_arg(config)?,
        ..tpl::GroupOptions::default()
    };
    if let Some(s) = smooth {
        opts.template.smoothing_sigma_mm = s;
    }
    if let Some(k) = vertices {
        opts.template.target_vertices = k;
    }
    opts.template.expected_genus = genus;
    if let Some(t) = tolerance {
        opts.refine_tolerance_mm = t;
    }
    opts.template.check().py_err()?;
    let (m, result) = py
        .detach(|| -> lapshape::Result<_> {
            let m = Manifest::read(&manifest)?;
            m.require_images()?;
            let mut images: std::collections::BTreeMap<PathBuf, Volume<f32>> = Default::default();
            let mut masks = Vec::with_capacity(m.subjects.len());
            for s in &m.subjects {
                if !images.contains_key(&s.image) {
                    images.insert(s.image.clone(), image_io::read_image(&s.image)?.volume);
                }
                let sel = s.label.unwrap_or(default_label);
                let mask = lapshape::image::label::select_checked(&images[&s.image], &sel)
                    .map_err(|e| e.with_path(&s.image))?;
                require_selected(&mask, &sel, &s.image)?;
                masks.push(mask);
            }
            drop(images);
            let r = tpl::group_template(&masks, &opts).map_err(|e| e.with_path(&manifest))?;
            Ok((m, r))
        })
        .py_err()?;
    let mesh = &result.template.mesh;
    let out = PyDict::new(py);
    out.set_item("vertices", convert::positions_array(py, mesh.positions()))?;
    out.set_item("faces", convert::faces_array(py, mesh.faces()))?;
    out.set_item("report", to_py_value(py, &result.report)?)?;
    out.set_item("template_report", to_py_value(py, &result.template.report)?)?;
    let mean = PyTuple::new(
        py,
        [
            convert::volume_array(py, &result.mean_image),
            convert::affine_array(py, &result.mean_image.affine()),
        ],
    )?;
    out.set_item("mean_image", mean)?;
    let ids: Vec<String> = m.subjects.iter().map(|s| s.id.clone()).collect();
    out.set_item("subjects", ids)?;
    Ok(out)
}

/// eval(mesh, image, label="binary", template=None, truth=None) -> dict
///
/// The measures of `lapshape eval`: Dice, surface distances, and with the template relative SD
/// and flipped faces, with a ground truth the correspondence error.
#[pyfunction]
#[pyo3(signature = (mesh, image, label="binary", template=None, truth=None))]
fn eval<'py>(
    py: Python<'py>,
    mesh: &Bound<'py, PyAny>,
    image: &Bound<'py, PyAny>,
    label: &str,
    template: Option<&Bound<'py, PyAny>>,
    truth: Option<&Bound<'py, PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let sel = selector(label)?;
    let (m, mpath, _) = mesh_arg(py, mesh, "mesh")?;
    let (mask, _) = mask_arg(py, image, &sel)?;
    let t = match template.filter(|o| !o.is_none()) {
        Some(o) => Some(mesh_arg(py, o, "template")?.0),
        None => None,
    };
    let g = match truth.filter(|o| !o.is_none()) {
        Some(o) => Some(mesh_arg(py, o, "truth")?.0),
        None => None,
    };
    let report = py
        .detach(|| {
            lapshape::eval::evaluate(&m, &mask, t.as_ref(), g.as_ref()).map_err(|e| match &mpath {
                Some(p) => e.with_path(p),
                None => e,
            })
        })
        .py_err()?;
    to_py_value(py, &report)
}

/// The batch observer: forwards each finished subject to the Python callback and stops the
/// batch (before its next group of subjects) when the callback raises.
struct PyBatchObserver<'a> {
    callback: Option<&'a Py<PyAny>>,
    total: usize,
    done: AtomicUsize,
    stop: AtomicBool,
    error: Mutex<Option<PyErr>>,
    warnings: Mutex<Vec<String>>,
}

impl BatchObserver for PyBatchObserver<'_> {
    fn warning(&self, message: &str) {
        let mut w = self.warnings.lock().expect("warnings lock");
        if !w.iter().any(|x| x == message) {
            w.push(message.to_string());
        }
    }

    fn finished(&self, summary: &SubjectSummary, seconds: f64) {
        let Some(cb) = self.callback else { return };
        if self.stop.load(Ordering::SeqCst) {
            return;
        }
        Python::attach(|py| {
            // Counted while the GIL is held, so the callbacks of parallel subjects see 1, 2, …
            // in the order they are called (counted before, two workers could call 6 before 5).
            let done = self.done.fetch_add(1, Ordering::SeqCst) + 1;
            let res = to_py_value(py, summary).and_then(|row| {
                if let Ok(d) = row.cast::<PyDict>() {
                    d.set_item("seconds_wall", seconds)?;
                }
                cb.call1(py, (done, self.total, row))
            });
            if let Err(e) = res {
                self.stop.store(true, Ordering::SeqCst);
                *self.error.lock().expect("error lock") = Some(e);
            }
        });
    }
}

/// batch(manifest, template, output, config=None, landmarks=None, label="binary", jobs=None,
/// dice_threshold=None, force=False, progress=None) -> dict
///
/// `lapshape batch`: fit the template to every subject of the manifest, writing
/// OUT/<id>/ and the summary; `progress(done, total, subject)` is called after each subject.
#[pyfunction]
#[pyo3(signature = (manifest, template, output, config=None, landmarks=None, label="binary",
                    jobs=None, dice_threshold=None, force=false, progress=None))]
#[allow(clippy::too_many_arguments)]
fn batch<'py>(
    py: Python<'py>,
    manifest: PathBuf,
    template: PathBuf,
    output: PathBuf,
    config: Option<&Bound<'py, PyAny>>,
    landmarks: Option<PathBuf>,
    label: &str,
    jobs: Option<usize>,
    dice_threshold: Option<f64>,
    force: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyAny>> {
    let cfg = config_arg(config)?;
    let default_label = selector(label)?;
    let full = py.detach(|| Manifest::read(&manifest)).py_err()?;
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    lbatch::JOBS_RANGE
        .check_count("jobs", jobs as u64)
        .py_err()?;
    let observer = PyBatchObserver {
        callback: progress.as_ref(),
        total: full.subjects.len(),
        done: AtomicUsize::new(0),
        stop: AtomicBool::new(false),
        error: Mutex::new(None),
        warnings: Mutex::new(Vec::new()),
    };
    // Subjects run in groups of `jobs` (each group one library batch on `jobs` workers), so that
    // Ctrl-C and a raising callback stop the batch between groups: the subjects finished so far
    // keep their outputs (and done.json, so a rerun resumes), the summary lists them.
    let mut rows: Vec<SubjectSummary> = Vec::new();
    let mut interrupted: Option<PyErr> = None;
    for chunk in full.subjects.chunks(jobs.max(1)) {
        let spec = BatchSpec {
            manifest: Manifest {
                subjects: chunk.to_vec(),
                ..full.clone()
            },
            template: template.clone(),
            out_dir: output.clone(),
            config: cfg.clone(),
            landmarks: landmarks.clone(),
            default_label,
            jobs,
            dice_threshold,
            force,
        };
        let summary = py.detach(|| lbatch::run(&spec, &observer)).py_err()?;
        rows.extend(summary.subjects);
        if let Some(e) = observer.error.lock().expect("error lock").take() {
            interrupted = Some(e);
            break;
        }
        if let Err(e) = py.check_signals() {
            interrupted = Some(e);
            break;
        }
    }
    let done_ids: Vec<&str> = rows.iter().map(|r| r.id.as_str()).collect();
    let m = Manifest {
        subjects: full
            .subjects
            .iter()
            .filter(|s| done_ids.contains(&s.id.as_str()))
            .cloned()
            .collect(),
        ..full.clone()
    };
    let summary = BatchSummary::new(&m, &template, dice_threshold, rows);
    py.detach(|| summary.write(&output)).py_err()?;
    if let Some(e) = interrupted {
        return Err(e);
    }
    let out = to_py_value(py, &summary)?;
    if let Ok(d) = out.cast::<PyDict>() {
        d.set_item(
            "warnings",
            observer.warnings.lock().expect("warnings lock").clone(),
        )?;
    }
    Ok(out)
}

/// stats(output, meshes=None, manifest=None, variables=None, model=None, contrasts=(),
/// responses=("normal", "vector"), permutations=5000, seed=0, tfce=True, tfce_e=1.0,
/// tfce_h=2.0, cluster_p=0.001, scale=False, modes=10, specificity_samples=1000, mode_sd=2.0,
/// figures=True, force=False, progress=None) -> dict
///
/// `lapshape stats`: alignment, shape model and permutation inference on corresponded meshes,
/// written to `output`; `progress(event, value)` receives the run's events.
#[pyfunction]
#[pyo3(signature = (output, meshes=None, manifest=None, variables=None, model=None,
                    contrasts=Vec::new(), responses=vec!["normal".to_string(), "vector".to_string()],
                    permutations=5000, seed=0, tfce=true, tfce_e=1.0, tfce_h=2.0, cluster_p=0.001,
                    scale=false, modes=10, specificity_samples=1000, mode_sd=2.0, figures=true,
                    force=false, progress=None))]
#[allow(clippy::too_many_arguments)]
fn stats<'py>(
    py: Python<'py>,
    output: PathBuf,
    meshes: Option<PathBuf>,
    manifest: Option<PathBuf>,
    variables: Option<PathBuf>,
    model: Option<String>,
    contrasts: Vec<String>,
    responses: Vec<String>,
    permutations: usize,
    seed: u64,
    tfce: bool,
    tfce_e: f64,
    tfce_h: f64,
    cluster_p: f64,
    scale: bool,
    modes: usize,
    specificity_samples: usize,
    mode_sd: f64,
    figures: bool,
    force: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let cohort = match (&meshes, &manifest) {
        (Some(d), None) => py.detach(|| Cohort::from_dir(d)).py_err()?,
        (None, Some(m)) => py.detach(|| Cohort::from_manifest(m)).py_err()?,
        _ => {
            return Err(bad_input(
                "stats: give exactly one of meshes= (a folder) and manifest= (a CSV id,mesh)",
            ))
        }
    };
    let variables = match &variables {
        Some(p) => Some(Variables::read(p).py_err()?),
        None => None,
    };
    let responses = responses
        .iter()
        .map(|r| match r.trim() {
            "normal" => Ok(Response::Normal),
            "vector" => Ok(Response::Vector),
            other => Err(bad_input(format!(
                "responses: {other:?}: use \"normal\", \"vector\" or both"
            ))),
        })
        .collect::<PyResult<Vec<_>>>()?;
    // Every numeric setting is checked by the library (`lapshape_stats::run`), as for the CLI.
    let spec = StudySpec {
        cohort,
        variables,
        model,
        contrasts,
        responses,
        inference: InferenceOptions {
            permutations,
            seed,
            tfce: tfce.then_some(TfceParams {
                e: tfce_e,
                h: tfce_h,
            }),
            // 0 is no cluster inference; any other value is checked by the library.
            cluster_p: (cluster_p != 0.0).then_some(cluster_p),
            scheme: None,
        },
        scale,
        max_modes: modes,
        specificity_samples,
        k_sigma: mode_sd,
        figures,
        out_dir: output.clone(),
        force,
    };
    let cb = progress.as_ref();
    let events = |e: Event| {
        let Some(cb) = cb else { return };
        Python::attach(|py| {
            let r = match e {
                Event::Step(s) => cb.call1(py, ("step", s)),
                Event::Permutations(label) => cb.call1(py, ("permutations", label)),
                Event::PermutationsDone(k, total) => {
                    cb.call1(py, ("permutations_done", (k, total)))
                }
                Event::Tested(line) => cb.call1(py, ("tested", line)),
            };
            // The run cannot be stopped from an event; a raising callback is reported, not
            // fatal.
            if let Err(err) = r {
                err.print(py);
            }
        });
    };
    let outcome = py.detach(|| study::run(&spec, &events)).map_err(to_py)?;
    let out = PyDict::new(py);
    out.set_item("output", output.display().to_string())?;
    out.set_item("n_subjects", outcome.n_subjects)?;
    out.set_item("excluded", outcome.excluded.clone())?;
    out.set_item("model", outcome.model.clone())?;
    out.set_item("tests", to_py_value(py, &outcome.tests)?)?;
    out.set_item("seconds", outcome.seconds)?;
    Ok(out)
}
