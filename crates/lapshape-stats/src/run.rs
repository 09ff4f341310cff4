//! `lapshape stats` end to end: align, model, test, and write every output into one folder.
//!
//! The outputs are written into a hidden staging folder next to the output folder and moved into
//! place only when all of them are complete, so a failed or interrupted run leaves no partial
//! results (and, with `force`, the previous results stay until the new ones are complete).
//!
//! # Output layout
//! ```text
//! OUT/stats.json               the run: inputs, subjects, options, model, per-contrast summary
//! OUT/subjects.csv             id, centroid size, GPA scale and rotation, Procrustes distance,
//!                              model variables, PCA scores
//! OUT/alignment.csv            GPA objective per iteration
//! OUT/design.csv               the design matrix (id + columns)
//! OUT/mean.vtk                 mean shape: normals, SD of the normal displacement, per-group
//!                              mean displacement (normal and vector)
//! OUT/ssm/variances.csv        mode, variance, SD, explained and cumulative fraction
//! OUT/ssm/measures.csv         compactness, generalization, specificity (± SE) per mode count
//! OUT/ssm/modes.vtk            mean shape with each mode's displacement at +1 SD (vectors)
//! OUT/ssm/mode_K_minus.vtk     mean − k·SD along mode K (and _plus)
//! OUT/ssm/*.png|svg            scree, model measures, mode shapes
//! OUT/CONTRAST/normal.vtk      mean shape with the contrast's maps for the normal response
//! OUT/CONTRAST/vector.vtk      ... for the 3-D displacement
//! OUT/CONTRAST/RESPONSE_vertices.csv, RESPONSE_clusters.csv, RESPONSE_cluster_subjects.csv
//! OUT/CONTRAST/RESPONSE_map.png|svg   the corrected map from six views
//! ```

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::DVec3;
use serde_json::json;

use lapshape::error::{Error, ErrorKind, Result};
use lapshape::io::mesh::{self as mesh_io, PointData};
use lapshape::io::write_atomic;
use lapshape::mesh::Mesh;

use crate::cohort::Cohort;
use crate::design::{Design, Variable, Variables};
use crate::glm::{Response, Statistic};
use crate::gpa::{gpa, Gpa, GpaOptions};
use crate::inference::{infer, ContrastResult, InferenceOptions, Responses};
use crate::model_measures::{model_measures, MeasureOptions, ModelMeasure};
use crate::pca::{pca, Pca};
use crate::responses::displacements;
use crate::surface::Surface;

/// Everything a study run needs.
#[derive(Debug, Clone)]
pub struct StudySpec {
    /// The meshes.
    pub cohort: Cohort,
    /// The variables table; `None` = the cohort's own (a batch summary's group and covariates).
    pub variables: Option<Variables>,
    /// The model formula; `None` = `group` when there is a `group` variable, else no inference.
    pub model: Option<String>,
    /// Contrast specifications; empty = every term of the model.
    pub contrasts: Vec<String>,
    /// The responses tested.
    pub responses: Vec<Response>,
    /// Permutations, seed, TFCE, clusters.
    pub inference: InferenceOptions,
    /// Similarity (true) or rigid GPA.
    pub scale: bool,
    /// Largest number of modes in the model measures.
    pub max_modes: usize,
    /// Random shapes for specificity.
    pub specificity_samples: usize,
    /// Mode shapes are written at mean ± k·SD.
    pub k_sigma: f64,
    /// Write PNG/SVG figures.
    pub figures: bool,
    /// The output folder.
    pub out_dir: PathBuf,
    /// Replace an existing output folder.
    pub force: bool,
}

/// What a run reports as it goes.
#[derive(Debug, Clone)]
pub enum Event {
    /// A step starts.
    Step(String),
    /// A permutation test starts: its label.
    Permutations(String),
    /// Rearrangements finished so far in the current test, and their total.
    PermutationsDone(usize, usize),
    /// A test finished: one summary line.
    Tested(String),
}

/// One tested contrast on one response.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TestSummary {
    /// Contrast name.
    pub contrast: String,
    /// Response.
    pub response: Response,
    /// Statistic.
    pub statistic: Statistic,
    /// Rearrangements.
    pub permutations: usize,
    /// Exact enumeration.
    pub exact: bool,
    /// Smallest family-wise p of the vertex statistic.
    pub min_p_fwe: f64,
    /// Smallest family-wise p of TFCE.
    pub min_p_tfce_fwe: Option<f64>,
    /// Area (mm²) with TFCE family-wise p < 0.05.
    pub tfce_significant_area_mm2: Option<f64>,
    /// Clusters with family-wise p < 0.05.
    pub significant_clusters: usize,
    /// Vertices with q < 0.05.
    pub fdr_significant_vertices: usize,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct StudyOutcome {
    /// Subjects analysed.
    pub n_subjects: usize,
    /// Subjects left out, with the reason.
    pub excluded: Vec<(String, String)>,
    /// The model formula used, if any.
    pub model: Option<String>,
    /// One entry per test.
    pub tests: Vec<TestSummary>,
    /// Seconds.
    pub seconds: f64,
}

/// The variable holding each subject's centroid size (mm) before alignment.
pub const CENTROID_SIZE: &str = "centroid_size";

/// Valid numbers of permutations.
pub const PERMUTATIONS_RANGE: lapshape::params::Range =
    lapshape::params::Range::count(1, 10_000_000);
/// Valid largest numbers of modes (model measures and mode outputs).
pub const MODES_RANGE: lapshape::params::Range = lapshape::params::Range::count(1, 1000);
/// Valid numbers of specificity samples (each is compared with every training shape).
pub const SPECIFICITY_SAMPLES_RANGE: lapshape::params::Range =
    lapshape::params::Range::count(1, 100_000);
/// Valid multiples of σ for the mode shapes (mean ± k·σ).
pub const MODE_SD_RANGE: lapshape::params::Range = lapshape::params::Range::above(0.0, 10.0);
/// Valid TFCE exponents E and H.
pub const TFCE_EXPONENT_RANGE: lapshape::params::Range = lapshape::params::Range::above(0.0, 10.0);
/// Valid cluster-forming thresholds (uncorrected p; 0 turns cluster inference off).
pub const CLUSTER_P_RANGE: lapshape::params::Range = lapshape::params::Range::closed(0.0, 0.5);

/// Run the study.
pub fn run(spec: &StudySpec, events: &(dyn Fn(Event) + Sync)) -> Result<StudyOutcome> {
    let start = Instant::now();
    check_spec(spec)?;
    let cohort = &spec.cohort;
    let staging = Staging::new(&spec.out_dir, spec.force)?;
    let dir = staging.path().to_path_buf();

    // 1. Alignment.
    events(Event::Step(format!(
        "aligning {} shapes ({} GPA)",
        cohort.len(),
        if spec.scale { "similarity" } else { "rigid" }
    )));
    let g = gpa(
        &cohort.shapes,
        &GpaOptions {
            scale: spec.scale,
            ..Default::default()
        },
    )?;
    if !g.converged {
        events(Event::Step(format!(
            "warning: GPA stopped after {} iterations without converging",
            g.iterations
        )));
    }
    let mean_mesh = Mesh::new(g.mean.clone(), cohort.faces.clone())?;
    let surface = Surface::new(&g.mean, &cohort.faces)?;

    // 2. Shape model.
    events(Event::Step(
        "shape model (PCA, compactness, generalization, specificity)".into(),
    ));
    let model = pca(&g.aligned)?;
    let measures = model_measures(
        &g.aligned,
        &MeasureOptions {
            max_modes: spec.max_modes,
            specificity_samples: spec.specificity_samples,
            seed: spec.inference.seed,
        },
    )?;

    // 3. Design.
    let mut variables = match (&spec.variables, &cohort.variables) {
        (Some(v), _) => Some(v.select(&cohort.ids)?),
        (None, Some(v)) => Some(v.select(&cohort.ids)?),
        (None, None) => None,
    };
    // The centroid size of every subject (before alignment) is a variable the model can use
    // (`--model "group + centroid_size"`), unless the table has its own column of that name.
    let sizes: Vec<String> = g.centroid_sizes.iter().map(|s| format!("{s}")).collect();
    match &mut variables {
        Some(v) if !v.columns.iter().any(|(n, _)| n == CENTROID_SIZE) => {
            v.columns.push((CENTROID_SIZE.to_string(), sizes))
        }
        Some(_) => {}
        None => {
            variables = Some(Variables {
                ids: cohort.ids.clone(),
                columns: vec![(CENTROID_SIZE.to_string(), sizes)],
            })
        }
    }
    let formula = match (&spec.model, &variables) {
        (Some(m), _) => Some(m.clone()),
        (None, Some(v)) if v.columns.iter().any(|(n, _)| n == "group") => Some("group".into()),
        _ => None,
    };
    let variables = variables.expect("the centroid sizes are always a variable");
    let design = match &formula {
        Some(f) => Some(Design::new(f, &variables)?),
        None => None,
    };
    let contrasts = match &design {
        Some(d) if spec.contrasts.is_empty() => d.default_contrasts(),
        Some(d) => spec
            .contrasts
            .iter()
            .map(|c| d.contrast(c))
            .collect::<Result<_>>()?,
        None if !spec.contrasts.is_empty() => {
            return Err(Error::invalid_input(
                "--contrast needs a model (--model and --variables)",
            ))
        }
        None => Vec::new(),
    };
    for (i, c) in contrasts.iter().enumerate() {
        if contrasts[..i].iter().any(|d| d.name == c.name) {
            return Err(Error::invalid_input(format!(
                "two contrasts are named `{}`: name them with NAME=SPEC",
                c.name
            )));
        }
        if ["ssm"].contains(&c.name.as_str()) {
            return Err(Error::invalid_input(format!(
                "a contrast cannot be named `{}` (an output folder of its own): name it with NAME=SPEC",
                c.name
            )));
        }
    }

    // Responses.
    let (normal, vector, normals) = displacements(&g.aligned, &g.mean, &cohort.faces);

    // 4. Write alignment, model and mean outputs.
    write_subjects(&dir, cohort, &g, &model, Some(&variables), design.as_ref())?;
    write_csv(
        &dir.join("alignment.csv"),
        &["iteration", "objective"],
        g.objective
            .iter()
            .enumerate()
            .map(|(i, o)| vec![i.to_string(), num(*o)]),
    )?;
    if let Some(d) = &design {
        write_design(&dir, cohort, d)?;
    }
    write_mean(
        &dir,
        &mean_mesh,
        &normals,
        &normal,
        &vector,
        Some(&variables),
        design.as_ref(),
    )?;
    write_ssm(&dir, &mean_mesh, &model, &measures, spec)?;

    // 5. Tests.
    let mut tests = Vec::new();
    let mut test_json = Vec::new();
    for c in &contrasts {
        let d = design.as_ref().expect("contrasts come with a design");
        let cdir = dir.join(&c.name);
        std::fs::create_dir_all(&cdir).map_err(|e| Error::io(&cdir, e))?;
        for &response in &spec.responses {
            let data: &Responses = match response {
                Response::Normal => &normal,
                Response::Vector => &vector,
            };
            let label = format!("{} ({})", c.name, response.as_str());
            events(Event::Permutations(label.clone()));
            let r = infer(data, d, c, &surface, &spec.inference, &|k, total| {
                events(Event::PermutationsDone(k, total))
            })?;
            let summary = summarize(c.name.clone(), response, &r, &surface);
            events(Event::Tested(describe(&summary)));
            write_test(&cdir, &mean_mesh, response, &r, data, cohort, spec)?;
            test_json.push(json!({
                "contrast": c.name, "spec": c.spec, "rows": c.rows, "response": response,
                "statistic": r.statistic, "q": r.q, "nu": r.nu, "scheme": r.scheme,
                "exact": r.exact, "permutations": r.permutations,
                "cluster_threshold": r.cluster_threshold,
                "summary": summary,
            }));
            tests.push(summary);
        }
    }

    let seconds = start.elapsed().as_secs_f64();
    let run_json = json!({
        "lapshape_version": env!("CARGO_PKG_VERSION"),
        "subjects": cohort.ids,
        "mesh_files": cohort.paths,
        "excluded": cohort.excluded.iter().map(|(id, why)| json!({"id": id, "reason": why})).collect::<Vec<_>>(),
        "n_vertices": g.mean.len(),
        "alignment": {"scale": spec.scale, "iterations": g.iterations, "converged": g.converged,
                      "objective": g.objective},
        "shape_model": {"modes": model.variances.len(), "variances": model.variances,
                        "total_variance": model.total_variance, "k_sigma": spec.k_sigma},
        "model": formula,
        "design_columns": design.as_ref().map(|d| d.columns.clone()),
        "inference": spec.inference,
        "tests": test_json,
        "seconds": seconds,
    });
    lapshape::io::write_json(&dir.join("stats.json"), &run_json)?;
    staging.commit()?;
    Ok(StudyOutcome {
        n_subjects: cohort.len(),
        excluded: cohort.excluded.clone(),
        model: formula,
        tests,
        seconds,
    })
}

fn check_spec(spec: &StudySpec) -> Result<()> {
    PERMUTATIONS_RANGE.check_count("--permutations", spec.inference.permutations as u64)?;
    if spec.responses.is_empty() {
        return Err(Error::invalid_input(
            "--response: at least one response is needed",
        ));
    }
    MODE_SD_RANGE.check("--mode-sd", spec.k_sigma)?;
    MODES_RANGE.check_count("--modes", spec.max_modes as u64)?;
    SPECIFICITY_SAMPLES_RANGE
        .check_count("--specificity-samples", spec.specificity_samples as u64)?;
    if let Some(t) = spec.inference.tfce {
        TFCE_EXPONENT_RANGE.check("--tfce-e", t.e)?;
        TFCE_EXPONENT_RANGE.check("--tfce-h", t.h)?;
    }
    if let Some(p) = spec.inference.cluster_p {
        // 0 means no cluster inference (None), so a given threshold is positive.
        if p == 0.0 {
            return Err(Error::invalid_input(
                "--cluster-p 0 is no cluster inference: give no threshold instead",
            ));
        }
        CLUSTER_P_RANGE.check("--cluster-p", p)?;
    }
    let inputs: Vec<&Path> = spec.cohort.paths.iter().map(PathBuf::as_path).collect();
    check_output(&spec.out_dir, &inputs)
}

/// Refuse an output folder that holds an input (it is replaced as a whole when the run
/// completes): the folder of the meshes, a batch folder, the variables table's folder.
pub fn check_output(out: &Path, inputs: &[&Path]) -> Result<()> {
    let Ok(out_c) = out.canonicalize() else {
        return Ok(()); // does not exist yet: holds nothing
    };
    for p in inputs {
        if let Ok(pc) = p.canonicalize() {
            if pc.starts_with(&out_c) {
                return Err(Error::new(
                    ErrorKind::OutputExists,
                    format!(
                        "-o {} holds the input {}: the output folder is replaced as a whole, choose another one",
                        out.display(),
                        p.display()
                    ),
                ));
            }
        }
    }
    Ok(())
}

fn summarize(
    contrast: String,
    response: Response,
    r: &ContrastResult,
    surface: &Surface,
) -> TestSummary {
    let min = |v: &[f64]| v.iter().cloned().fold(1.0, f64::min);
    TestSummary {
        contrast,
        response,
        statistic: r.statistic,
        permutations: r.permutations,
        exact: r.exact,
        min_p_fwe: min(&r.p_fwe),
        min_p_tfce_fwe: r.p_tfce_fwe.as_deref().map(min),
        tfce_significant_area_mm2: r.p_tfce_fwe.as_ref().map(|p| {
            p.iter()
                .zip(surface.areas())
                .filter(|(p, _)| **p < 0.05)
                .map(|(_, a)| a)
                .fold(0.0, |s, a| s + a)
        }),
        significant_clusters: r.clusters.iter().filter(|c| c.p_fwe < 0.05).count(),
        fdr_significant_vertices: r.q_fdr.iter().filter(|q| **q < 0.05).count(),
    }
}

/// One line per test for the console.
pub fn describe(s: &TestSummary) -> String {
    let mut line = format!(
        "{} [{} {}]: min FWE p {:.4}",
        s.contrast,
        s.response.as_str(),
        s.statistic.as_str(),
        s.min_p_fwe
    );
    if let (Some(p), Some(a)) = (s.min_p_tfce_fwe, s.tfce_significant_area_mm2) {
        line.push_str(&format!(", TFCE min FWE p {p:.4} ({a:.1} mm² at p < 0.05)"));
    }
    line.push_str(&format!(
        ", {} significant cluster(s), {} vertices at q < 0.05 ({} {})",
        s.significant_clusters,
        s.fdr_significant_vertices,
        s.permutations,
        if s.exact {
            "exact rearrangements"
        } else {
            "rearrangements"
        }
    ));
    line
}

/// −log10 p, signed by the statistic when it is signed.
fn mlog10(p: f64, stat: f64, signed: bool) -> f64 {
    let v = -p.max(1e-300).log10();
    if signed && stat < 0.0 {
        -v
    } else {
        v
    }
}

fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        String::new()
    }
}

fn write_csv(path: &Path, header: &[&str], rows: impl Iterator<Item = Vec<String>>) -> Result<()> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let map = |e: csv::Error| Error::new(ErrorKind::Io, format!("CSV: {e}")).with_path(path);
    w.write_record(header).map_err(map)?;
    for r in rows {
        w.write_record(&r).map_err(map)?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| Error::new(ErrorKind::Io, format!("CSV: {e}")))?;
    write_atomic(path, |out| {
        out.write_all(&bytes).map_err(|e| Error::io(path, e))
    })
}

fn write_subjects(
    dir: &Path,
    cohort: &Cohort,
    g: &Gpa,
    model: &Pca,
    variables: Option<&Variables>,
    design: Option<&Design>,
) -> Result<()> {
    let used: Vec<&(String, Vec<String>)> = match (variables, design) {
        (Some(v), Some(d)) => v
            .columns
            .iter()
            .filter(|(n, _)| n != CENTROID_SIZE)
            .filter(|(n, _)| d.terms.iter().any(|(t, _)| t.split(':').any(|f| f == n)))
            .collect(),
        _ => Vec::new(),
    };
    let n_modes = model.variances.len();
    let mut header: Vec<String> = [
        "id",
        "centroid_size",
        "gpa_scale",
        "gpa_rotation_deg",
        "procrustes_distance_mm",
        "rms_distance_mm",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    header.extend(used.iter().map(|(n, _)| n.clone()));
    header.extend((1..=n_modes).map(|k| format!("pc{k}")));
    let h: Vec<&str> = header.iter().map(String::as_str).collect();
    let rows = (0..cohort.len()).map(|i| {
        let t = &g.transforms[i];
        let angle = ((t.rotation.x_axis.x + t.rotation.y_axis.y + t.rotation.z_axis.z - 1.0) / 2.0)
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        let dist = g.aligned[i]
            .iter()
            .zip(&g.mean)
            .map(|(a, b)| a.distance_squared(*b))
            .sum::<f64>()
            .sqrt();
        let rms = dist / (g.mean.len() as f64).sqrt();
        let mut r = vec![
            cohort.ids[i].clone(),
            num(g.centroid_sizes[i]),
            num(t.scale),
            num(angle),
            num(dist),
            num(rms),
        ];
        r.extend(used.iter().map(|(_, v)| v[i].clone()));
        r.extend(model.scores[i].iter().map(|s| num(*s)));
        r
    });
    write_csv(&dir.join("subjects.csv"), &h, rows)
}

fn write_design(dir: &Path, cohort: &Cohort, d: &Design) -> Result<()> {
    let mut header = vec!["id"];
    header.extend(d.columns.iter().map(String::as_str));
    let p = d.p();
    write_csv(
        &dir.join("design.csv"),
        &header,
        (0..d.n).map(|i| {
            let mut r = vec![cohort.ids[i].clone()];
            r.extend(d.x[i * p..(i + 1) * p].iter().map(|x| num(*x)));
            r
        }),
    )
}

fn column(r: &Responses, v: usize, c: usize) -> impl Iterator<Item = f64> + '_ {
    let dim = r.response.dim();
    (0..r.data.nrows()).map(move |i| r.data[(i, v * dim + c)])
}

fn write_mean(
    dir: &Path,
    mean: &Mesh,
    normals: &[DVec3],
    normal: &Responses,
    vector: &Responses,
    variables: Option<&Variables>,
    design: Option<&Design>,
) -> Result<()> {
    let nv = mean.n_vertices();
    let n = normal.data.nrows() as f64;
    let sd: Vec<f64> = (0..nv)
        .map(|v| {
            let m = column(normal, v, 0).sum::<f64>() / n;
            (column(normal, v, 0).map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        })
        .collect();
    let mut data = PointData::default()
        .with_vectors("normal", normals.to_vec())
        .with_scalars("sd_normal_displacement_mm", sd);
    // Per-group means of the displacement from the overall mean, for every factor of the model.
    if let (Some(vars), Some(d)) = (variables, design) {
        for name in d.factor_levels.keys() {
            if let Ok(Variable::Factor { levels, codes }) = vars.variable(name) {
                for (l, level) in levels.iter().enumerate() {
                    let members: Vec<usize> = (0..codes.len()).filter(|&i| codes[i] == l).collect();
                    let k = members.len() as f64;
                    let safe = crate::design::safe_name(level);
                    let nm: Vec<f64> = (0..nv)
                        .map(|v| members.iter().map(|&i| normal.data[(i, v)]).sum::<f64>() / k)
                        .collect();
                    let vm: Vec<DVec3> = (0..nv)
                        .map(|v| {
                            members
                                .iter()
                                .map(|&i| {
                                    DVec3::new(
                                        vector.data[(i, 3 * v)],
                                        vector.data[(i, 3 * v + 1)],
                                        vector.data[(i, 3 * v + 2)],
                                    )
                                })
                                .sum::<DVec3>()
                                / k
                        })
                        .collect();
                    data = data
                        .with_scalars(format!("mean_normal_mm_{name}_{safe}"), nm)
                        .with_vectors(format!("mean_displacement_mm_{name}_{safe}"), vm);
                }
            }
        }
    }
    mesh_io::write_mesh(&dir.join("mean.vtk"), mean, &data)
}

fn write_ssm(
    dir: &Path,
    mean: &Mesh,
    model: &Pca,
    measures: &[ModelMeasure],
    spec: &StudySpec,
) -> Result<()> {
    let sdir = dir.join("ssm");
    std::fs::create_dir_all(&sdir).map_err(|e| Error::io(&sdir, e))?;
    let total: f64 = model.total_variance;
    let mut cum = 0.0;
    write_csv(
        &sdir.join("variances.csv"),
        &[
            "mode",
            "variance_mm2",
            "sd_mm",
            "fraction",
            "cumulative_fraction",
        ],
        model.variances.iter().enumerate().map(|(k, &l)| {
            cum += l;
            vec![
                (k + 1).to_string(),
                num(l),
                num(l.sqrt()),
                num(l / total),
                num(cum / total),
            ]
        }),
    )?;
    write_csv(
        &sdir.join("measures.csv"),
        &[
            "modes",
            "compactness_mm2",
            "compactness_fraction",
            "compactness_se",
            "generalization_mm",
            "generalization_se",
            "specificity_mm",
            "specificity_se",
        ],
        measures.iter().map(|m| {
            vec![
                m.modes.to_string(),
                num(m.compactness),
                num(m.compactness_fraction),
                num(m.compactness_se),
                num(m.generalization),
                num(m.generalization_se),
                num(m.specificity),
                num(m.specificity_se),
            ]
        }),
    )?;
    let shown = model.variances.len().min(spec.max_modes);
    let mut data = PointData::default();
    for k in 0..shown {
        let sd = model.variances[k].sqrt();
        data = data.with_vectors(
            format!("mode_{}", k + 1),
            model.modes[k].iter().map(|d| *d * sd).collect(),
        );
    }
    mesh_io::write_mesh(&sdir.join("modes.vtk"), mean, &data)?;
    let mut pairs = Vec::new();
    for k in 0..shown.min(5) {
        let minus = model.shape_at(k, -spec.k_sigma);
        let plus = model.shape_at(k, spec.k_sigma);
        for (tag, shape) in [("minus", &minus), ("plus", &plus)] {
            let m = Mesh::new(shape.clone(), mean.faces().to_vec())?;
            mesh_io::write_mesh(
                &sdir.join(format!("mode_{}_{tag}.vtk", k + 1)),
                &m,
                &PointData::default(),
            )?;
        }
        pairs.push((minus, plus));
    }
    if spec.figures {
        crate::figures::scree(&sdir.join("scree"), &model.variances)?;
        let rows: Vec<crate::figures::MeasureRow> = measures
            .iter()
            .map(|m| crate::figures::MeasureRow {
                modes: m.modes,
                compactness: m.compactness,
                compactness_se: m.compactness_se,
                generalization: m.generalization,
                generalization_se: m.generalization_se,
                specificity: m.specificity,
                specificity_se: m.specificity_se,
            })
            .collect();
        crate::figures::model_measures(&sdir.join("measures"), &rows)?;
        crate::figures::mode_shapes(
            &sdir.join("modes"),
            mean.faces(),
            mean.positions(),
            &pairs,
            spec.k_sigma,
        )?;
    }
    Ok(())
}

fn write_test(
    cdir: &Path,
    mean: &Mesh,
    response: Response,
    r: &ContrastResult,
    data: &Responses,
    cohort: &Cohort,
    spec: &StudySpec,
) -> Result<()> {
    let name = response.as_str();
    let signed = r.statistic.signed();
    let nv = mean.n_vertices();
    let ml = |p: &[f64]| -> Vec<f64> {
        p.iter()
            .zip(&r.stat)
            .map(|(p, s)| mlog10(*p, *s, signed))
            .collect()
    };
    let mut pd = PointData::default()
        .with_scalars(r.statistic.as_str(), r.stat.clone())
        .with_scalars("mlog10p_parametric", ml(&r.p_parametric))
        .with_scalars("mlog10p_uncorrected", ml(&r.p_uncorrected))
        .with_scalars("mlog10p_fwe", ml(&r.p_fwe))
        .with_scalars("q_fdr", r.q_fdr.clone())
        .with_scalars("partial_r2", r.partial_r2.clone());
    if let (Some(t), Some(p)) = (&r.tfce, &r.p_tfce_fwe) {
        pd = pd
            .with_scalars("tfce", t.clone())
            .with_scalars("mlog10p_tfce_fwe", ml(p));
    }
    if let Some(p) = &r.p_cluster_fwe {
        pd = pd.with_scalars("mlog10p_cluster_fwe", ml(p));
    }
    if !r.effect.is_empty() {
        match response {
            Response::Normal => pd = pd.with_scalars("effect_mm", r.effect.clone()),
            Response::Vector => {
                let e: Vec<DVec3> = r
                    .effect
                    .chunks_exact(3)
                    .map(|c| DVec3::new(c[0], c[1], c[2]))
                    .collect();
                pd = pd
                    .with_scalars(
                        "effect_magnitude_mm",
                        e.iter().map(|v| v.length()).collect(),
                    )
                    .with_vectors("effect_mm", e);
            }
        }
    }
    mesh_io::write_mesh(&cdir.join(format!("{name}.vtk")), mean, &pd)?;

    // Vertex table.
    let mut header = vec![
        "vertex",
        "x",
        "y",
        "z",
        r.statistic.as_str(),
        "p_parametric",
        "p_uncorrected",
        "p_fwe",
        "q_fdr",
        "partial_r2",
    ];
    if r.tfce.is_some() {
        header.extend(["tfce", "p_tfce_fwe"]);
    }
    if r.p_cluster_fwe.is_some() {
        header.push("p_cluster_fwe");
    }
    let has_effect = !r.effect.is_empty();
    if has_effect {
        match response {
            Response::Normal => header.push("effect_mm"),
            Response::Vector => header.extend(["effect_x_mm", "effect_y_mm", "effect_z_mm"]),
        }
    }
    let pos = mean.positions();
    write_csv(
        &cdir.join(format!("{name}_vertices.csv")),
        &header,
        (0..nv).map(|v| {
            let mut row = vec![
                v.to_string(),
                num(pos[v].x),
                num(pos[v].y),
                num(pos[v].z),
                num(r.stat[v]),
                num(r.p_parametric[v]),
                num(r.p_uncorrected[v]),
                num(r.p_fwe[v]),
                num(r.q_fdr[v]),
                num(r.partial_r2[v]),
            ];
            if let (Some(t), Some(p)) = (&r.tfce, &r.p_tfce_fwe) {
                row.extend([num(t[v]), num(p[v])]);
            }
            if let Some(p) = &r.p_cluster_fwe {
                row.push(num(p[v]));
            }
            if has_effect {
                let d = response.dim();
                row.extend(r.effect[v * d..(v + 1) * d].iter().map(|x| num(*x)));
            }
            row
        }),
    )?;

    // Cluster tables.
    let areas = Surface::new(pos, mean.faces())?.areas().to_vec();
    write_csv(
        &cdir.join(format!("{name}_clusters.csv")),
        &[
            "cluster",
            "sign",
            "vertices",
            "area_mm2",
            "mass",
            "p_fwe",
            "peak_vertex",
            "peak_x",
            "peak_y",
            "peak_z",
            "peak_statistic",
            "peak_p_uncorrected",
        ],
        r.clusters.iter().enumerate().map(|(k, c)| {
            let pv = c.cluster.peak as usize;
            vec![
                (k + 1).to_string(),
                c.cluster.sign.to_string(),
                c.cluster.vertices.len().to_string(),
                num(c.cluster.area),
                num(c.cluster.mass),
                num(c.p_fwe),
                pv.to_string(),
                num(pos[pv].x),
                num(pos[pv].y),
                num(pos[pv].z),
                num(r.stat[pv]),
                num(r.p_uncorrected[pv]),
            ]
        }),
    )?;
    let dim = response.dim();
    let comp_names: &[&str] = if dim == 1 {
        &["mean_normal_mm"]
    } else {
        &["mean_x_mm", "mean_y_mm", "mean_z_mm"]
    };
    let mut header = vec!["id", "cluster"];
    header.extend(comp_names);
    let mut rows = Vec::new();
    for (k, c) in r.clusters.iter().enumerate() {
        let a: f64 = c.cluster.vertices.iter().map(|&v| areas[v as usize]).sum();
        for (i, id) in cohort.ids.iter().enumerate() {
            let mut row = vec![id.clone(), (k + 1).to_string()];
            for comp in 0..dim {
                let m: f64 = c
                    .cluster
                    .vertices
                    .iter()
                    .map(|&v| areas[v as usize] * data.data[(i, v as usize * dim + comp)])
                    .sum::<f64>()
                    / a;
                row.push(num(m));
            }
            rows.push(row);
        }
    }
    write_csv(
        &cdir.join(format!("{name}_cluster_subjects.csv")),
        &header,
        rows.into_iter(),
    )?;

    if spec.figures {
        let (values, what) = match &r.p_tfce_fwe {
            Some(p) => (ml(p), "−log10 p (TFCE, FWE)"),
            None => (ml(&r.p_fwe), "−log10 p (FWE)"),
        };
        let contrast = cdir.file_name().unwrap_or_default().to_string_lossy();
        let label = format!("{contrast}, {name}: {what}");
        crate::figures::statistic_map(
            &cdir.join(format!("{name}_map")),
            mean.faces(),
            mean.positions(),
            &values,
            &label,
            signed,
            Some(-(0.05f64.log10())),
        )?;
    }
    Ok(())
}

/// The hidden folder the outputs are written into, moved into place by [`Staging::commit`].
struct Staging {
    tmp: PathBuf,
    out: PathBuf,
    committed: bool,
}

impl Staging {
    fn new(out: &Path, force: bool) -> Result<Self> {
        if out.is_file() {
            return Err(Error::new(
                ErrorKind::OutputExists,
                format!("-o {}: a file, not a folder", out.display()),
            ));
        }
        if out.is_dir()
            && !force
            && std::fs::read_dir(out)
                .map_err(|e| Error::io(out, e))?
                .next()
                .is_some()
        {
            return Err(Error::new(
                ErrorKind::OutputExists,
                format!(
                    "-o {}: the folder exists and is not empty (use --force to replace it)",
                    out.display()
                ),
            ));
        }
        let parent = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).map_err(|e| Error::io(&parent, e))?;
        let name = out
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .to_string();
        let tmp = parent.join(format!(".{name}.{}.tmp", std::process::id()));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
        }
        std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
        Ok(Staging {
            tmp,
            out: out.to_path_buf(),
            committed: false,
        })
    }

    fn path(&self) -> &Path {
        &self.tmp
    }

    fn commit(mut self) -> Result<()> {
        if self.out.exists() {
            let old = self.tmp.with_extension("old");
            std::fs::rename(&self.out, &old).map_err(|e| Error::io(&self.out, e))?;
            std::fs::rename(&self.tmp, &self.out).map_err(|e| Error::io(&self.out, e))?;
            std::fs::remove_dir_all(&old).map_err(|e| Error::io(&old, e))?;
        } else {
            std::fs::rename(&self.tmp, &self.out).map_err(|e| Error::io(&self.out, e))?;
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}
