//! Section III of the paper: the six synthetic C2 cases of Table 1, the measurements of Table 2,
//! and the fixed-α versus progressive comparison of Fig. 4 — with the ground truth the paper did
//! not report: because every target is the template under a known map ([`lapshape::synth`]), each
//! fitted vertex has a true position, and the correspondence error is measured directly.
//!
//! For every case the template is mapped by the case's scale (about its volume centroid) and
//! rotation (x then y), voxelised at `spacing_mm`, and the template is fitted to that label
//! volume from its original position and size (the paper's Fig. 3 first row: template and target
//! overlaid), so the deformation has to recover the whole size and shape change. Table 2's rows
//! are computed by [`lapshape::eval::evaluate`].
//!
//! Fig. 4 repeats case 6 with fixed α = 1, fixed α = 20 and progressive α = 20 → 1, all other
//! parameters equal, and reports the template landmarks' fitted positions and their errors.
//!
//! Longer than the project's ~800-line guide on purpose: the cases, the per-case measurements,
//! Fig. 4's three schemes and the writing of their tables and figures are one experiment whose
//! parts share its result types; the plotting itself is in `lapshape_figures::plot`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::DVec3;
use serde::Serialize;

use super::{csv_table, ensure_dir, markdown_table, num, write_text, Progress};
use lapshape::error::{Error, Result};
use lapshape::eval::{correspondence_errors, evaluate, EvalReport};
use lapshape::fit::{fit, FitConfig, FitObserver, IterationRecord};
use lapshape::io::landmarks::Landmark;
use lapshape::io::mesh::{write_mesh, PointData};
use lapshape::mesh::moments::{signed_volume, volume_moments};
use lapshape::mesh::quality::{coordinate_sd, edge_stats, EdgeStats};
use lapshape::mesh::Mesh;
use lapshape::synth::{synthesize, SynthSpec};

/// One synthetic case of Table 1.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperCase {
    /// "Case 1" … "Case 6".
    pub name: String,
    /// Scale factors along x, y, z.
    pub scale: DVec3,
    /// Rotation about x, y, z in degrees (x first).
    pub rotate_deg: DVec3,
}

/// Table 1 ([`lapshape::synth::TABLE1_CASES`]): uniform scales (cases 1–2), non-uniform scales
/// (3–4), and cases 3–4 rotated by 10° about x and then 10° about y (5–6).
pub fn table1_cases() -> Vec<PaperCase> {
    lapshape::synth::TABLE1_CASES
        .iter()
        .enumerate()
        .map(|(i, &(scale, rotate_deg))| PaperCase {
            name: format!("Case {}", i + 1),
            scale: DVec3::from_array(scale),
            rotate_deg: DVec3::from_array(rotate_deg),
        })
        .collect()
}

/// Parameters of the paper experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperConfig {
    /// Voxel spacing of the synthetic label volumes (the paper: 0.2 mm).
    pub spacing_mm: f64,
    /// The progressive fit (α_max → α_min); Fig. 4's fixed-α runs copy it with α fixed.
    pub fit: FitConfig,
    /// The two fixed rigidities of Fig. 4 (the paper: 1 and 20).
    pub fixed_alphas: [f64; 2],
    /// Which of [`table1_cases`] Fig. 4 uses (0-based; the paper: case 6 → 5).
    pub fig4_case: usize,
}

impl PaperConfig {
    /// The paper's setting at `spacing_mm`: progressive α = 20 → 1, with the engine's default
    /// placement (centre of mass, principal axes and per-axis size; docs/fit.md measures that
    /// the centre-of-mass-only and no-scale placements fail on the shrunken cases).
    pub fn new(spacing_mm: f64) -> Self {
        PaperConfig {
            spacing_mm,
            // The paper's method (`method = "paper"`): placement by moments only (no affine
            // refinement, which would fit these affine targets before the deformation starts),
            // the template's differential coordinates, point-to-point targets, progressive
            // α 20 → 1; everything else at the engine's defaults.
            fit: FitConfig {
                alpha_max: 20.0,
                alpha_min: 1.0,
                ..FitConfig::paper()
            },
            fixed_alphas: [1.0, 20.0],
            fig4_case: 5,
        }
    }
}

/// The template's column of Table 2.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TemplateRow {
    /// Vertices.
    pub n_vertices: usize,
    /// Enclosed volume, mm³.
    pub volume_mm3: f64,
    /// Edge-length statistics, mm.
    pub edges: EdgeStats,
    /// SD of x, y, z, mm.
    pub coordinate_sd: [f64; 3],
}

/// One fitted case (a column of Table 2).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseResult {
    /// Case name.
    pub name: String,
    /// Fit scheme ("progressive 20→1", "fixed α = 1", …).
    pub scheme: String,
    /// Scale factors.
    pub scale: [f64; 3],
    /// Rotation, degrees.
    pub rotate_deg: [f64; 3],
    /// Enclosed volume of the ground-truth mesh, mm³ (Table 1's target volume).
    pub target_volume_mm3: f64,
    /// The evaluation of the fitted mesh (against the label volume, the template and the truth).
    pub eval: EvalReport,
    /// Iterations of the fit.
    pub iterations: usize,
    /// Whether the fit converged within its iteration cap.
    pub converged: bool,
    /// Wall-clock seconds of the fit.
    pub seconds: f64,
    /// Template landmarks at their fitted positions.
    pub landmarks: Vec<LandmarkResult>,
}

/// A template landmark and where the fit put it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LandmarkResult {
    /// Landmark name.
    pub name: String,
    /// Template vertex.
    pub vertex: u32,
    /// Position on the template, mm.
    pub template: [f64; 3],
    /// True position (template landmark under the known map), mm.
    pub truth: [f64; 3],
    /// Fitted position, mm.
    pub fitted: [f64; 3],
    /// |fitted − truth|, mm.
    pub error_mm: f64,
}

/// Everything the paper experiment produced.
#[derive(Debug, Clone, Serialize)]
pub struct PaperResults {
    /// Voxel spacing used, mm.
    pub spacing_mm: f64,
    /// Template column.
    pub template: TemplateRow,
    /// The six cases, progressive scheme.
    pub cases: Vec<CaseResult>,
    /// Fig. 4: fixed α (two runs) and progressive on the Fig. 4 case.
    pub fig4: Vec<CaseResult>,
    /// Total wall-clock seconds.
    pub seconds: f64,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Template landmarks: the vertices extremal along the 6 axis directions and the 8 diagonals of
/// the template's principal frame (here the world frame), seen from the volume centroid, named by
/// direction ("+x", "-x+y+z", …). Duplicates are dropped.
pub fn template_landmarks(template: &Mesh) -> Result<Vec<Landmark>> {
    let c = volume_moments(template)
        .ok_or_else(|| Error::invalid_mesh("the template encloses no volume"))?
        .centroid;
    let mut dirs: Vec<(String, DVec3)> = Vec::new();
    for (n, d) in [("x", DVec3::X), ("y", DVec3::Y), ("z", DVec3::Z)] {
        dirs.push((format!("+{n}"), d));
        dirs.push((format!("-{n}"), -d));
    }
    for sx in [1.0, -1.0] {
        for sy in [1.0, -1.0] {
            for sz in [1.0, -1.0] {
                let sign = |s: f64| if s > 0.0 { '+' } else { '-' };
                dirs.push((
                    format!("{}x{}y{}z", sign(sx), sign(sy), sign(sz)),
                    DVec3::new(sx, sy, sz).normalize(),
                ));
            }
        }
    }
    let mut out: Vec<Landmark> = Vec::new();
    for (name, d) in dirs {
        let v = template
            .positions()
            .iter()
            .enumerate()
            .max_by(|a, b| (*a.1 - c).dot(d).total_cmp(&(*b.1 - c).dot(d)))
            .map(|(i, _)| i as u32)
            .ok_or_else(|| Error::invalid_mesh("the template has no vertices"))?;
        if !out.iter().any(|l| l.vertex == v) {
            out.push(Landmark::at_vertex(name, v));
        }
    }
    Ok(out)
}

struct Forward<'p, 'q> {
    progress: &'p mut dyn FnMut(&str),
    prefix: &'q str,
}

impl FitObserver for Forward<'_, '_> {
    fn iteration(&mut self, r: &IterationRecord) {
        if r.iteration % 50 == 0 {
            (self.progress)(&format!(
                "{}: iteration {} α = {:.2} E_deform = {:.4} mm, {} constraints",
                self.prefix, r.iteration, r.alpha, r.e_deform, r.m
            ));
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn fit_case(
    template: &Mesh,
    case: &PaperCase,
    scheme: &str,
    cfg: &FitConfig,
    spacing: f64,
    landmarks: &[Landmark],
    out_dir: &Path,
    file_stem: &str,
    truth_stem: Option<&str>,
    files: &mut Vec<PathBuf>,
    progress: Progress<'_>,
) -> Result<CaseResult> {
    let synth = synthesize(
        template,
        &SynthSpec {
            scale: case.scale,
            rotate_deg: case.rotate_deg,
            warp: None,
            spacing_mm: spacing,
        },
    )?;
    let dims = synth.mask.dims();
    progress(&format!(
        "{} ({scheme}): target {}×{}×{} voxels at {spacing} mm, fitting",
        case.name, dims[0], dims[1], dims[2]
    ));
    let t0 = Instant::now();
    let prefix = format!("{} ({scheme})", case.name);
    let res = fit(
        template,
        &synth.mask,
        cfg,
        None,
        &mut Forward {
            progress: &mut *progress,
            prefix: &prefix,
        },
    )?;
    let seconds = t0.elapsed().as_secs_f64();
    let fitted = res.fitted;
    let eval = evaluate(&fitted, &synth.mask, Some(template), Some(&synth.truth))?;
    let err = correspondence_errors(&fitted, &synth.truth)?;
    let disp: Vec<DVec3> = fitted
        .positions()
        .iter()
        .zip(template.positions())
        .map(|(a, b)| *a - *b)
        .collect();
    let truth_disp: Vec<DVec3> = fitted
        .positions()
        .iter()
        .zip(synth.truth.positions())
        .map(|(a, b)| *a - *b)
        .collect();
    let path = out_dir.join(format!("{file_stem}_fitted.vtk"));
    write_mesh(
        &path,
        &fitted,
        &PointData::default()
            .with_vectors("displacement", disp)
            .with_vectors("error_vector", truth_disp)
            .with_scalars("correspondence_error_mm", err.clone()),
    )?;
    files.push(path);
    if let Some(stem) = truth_stem {
        let path = out_dir.join(format!("{stem}_truth.vtk"));
        write_mesh(&path, &synth.truth, &PointData::default())?;
        files.push(path);
    }
    let lms = landmarks
        .iter()
        .map(|l| {
            let i = l.vertex as usize;
            LandmarkResult {
                name: l.name.clone(),
                vertex: l.vertex,
                template: template.positions()[i].to_array(),
                truth: synth.truth.positions()[i].to_array(),
                fitted: fitted.positions()[i].to_array(),
                error_mm: err[i],
            }
        })
        .collect();
    let c = eval.correspondence.as_ref();
    progress(&format!(
        "{} ({scheme}): Dice {:.3}, correspondence error mean {:.3} mm, {} iterations, {:.1} s",
        case.name,
        eval.dice,
        c.map(|c| c.mean_mm).unwrap_or(f64::NAN),
        res.report.iterations,
        seconds
    ));
    Ok(CaseResult {
        name: case.name.clone(),
        scheme: scheme.to_string(),
        scale: case.scale.to_array(),
        rotate_deg: case.rotate_deg.to_array(),
        target_volume_mm3: signed_volume(&synth.truth),
        eval,
        iterations: res.report.iterations,
        converged: res.report.converged,
        seconds,
        landmarks: lms,
    })
}

fn scheme_name(cfg: &FitConfig) -> String {
    if cfg.alpha_max == cfg.alpha_min {
        format!("fixed α = {}", cfg.alpha_max)
    } else {
        format!("progressive {} → {}", cfg.alpha_max, cfg.alpha_min)
    }
}

/// [`run_paper_with`] with [`PaperConfig::new`]`(spacing_mm)`.
pub fn run_paper(
    template: &Mesh,
    spacing_mm: f64,
    out_dir: &Path,
    progress: Progress<'_>,
) -> Result<PaperResults> {
    run_paper_with(template, &PaperConfig::new(spacing_mm), out_dir, progress)
}

/// Run the six cases and the Fig. 4 comparison; write into `out_dir`: `table2.md`,
/// `table2.csv`, `fig_table2.{svg,png}`, `fig4.md`, `fig4.csv`, `fig4_landmarks.{svg,png}`, `landmarks.csv`, `paper.json`, `template.vtk`, and per
/// case and scheme the fitted mesh (point data: displacement from the template, error vector and
/// correspondence error against the truth) and per case the truth mesh as VTK (`case<k>_truth.vtk`;
/// the Fig. 4 runs share their case's truth).
///
/// Errors: an invalid template (not closed) or configuration, or a failed fit.
pub fn run_paper_with(
    template: &Mesh,
    cfg: &PaperConfig,
    out_dir: &Path,
    progress: Progress<'_>,
) -> Result<PaperResults> {
    let t0 = Instant::now();
    let cases = table1_cases();
    if cfg.fig4_case >= cases.len() {
        return Err(Error::invalid_input(format!(
            "Fig. 4 case index {} is out of range (0–{})",
            cfg.fig4_case,
            cases.len() - 1
        )));
    }
    ensure_dir(out_dir)?;
    let mut files = Vec::new();
    let landmarks = template_landmarks(template)?;
    let tpl = TemplateRow {
        n_vertices: template.n_vertices(),
        volume_mm3: signed_volume(template),
        edges: edge_stats(template),
        coordinate_sd: coordinate_sd(template).to_array(),
    };
    let path = out_dir.join("template.vtk");
    write_mesh(&path, template, &PointData::default())?;
    files.push(path);

    let progressive = scheme_name(&cfg.fit);
    let mut results = Vec::new();
    for (k, case) in cases.iter().enumerate() {
        results.push(fit_case(
            template,
            case,
            &progressive,
            &cfg.fit,
            cfg.spacing_mm,
            &landmarks,
            out_dir,
            &format!("case{}", k + 1),
            Some(&format!("case{}", k + 1)),
            &mut files,
            &mut *progress,
        )?);
    }
    let mut fig4 = Vec::new();
    let case = &cases[cfg.fig4_case];
    for a in cfg.fixed_alphas {
        let fcfg = FitConfig {
            alpha_max: a,
            alpha_min: a,
            ..cfg.fit.clone()
        };
        let scheme = scheme_name(&fcfg);
        fig4.push(fit_case(
            template,
            case,
            &scheme,
            &fcfg,
            cfg.spacing_mm,
            &landmarks,
            out_dir,
            &format!(
                "fig4_case{}_fixed{}",
                cfg.fig4_case + 1,
                super::rigidity::alpha_tag(a)
            ),
            None,
            &mut files,
            &mut *progress,
        )?);
    }
    let mut prog = results[cfg.fig4_case].clone();
    prog.scheme = progressive.clone();
    fig4.push(prog);

    write_tables(&tpl, &results, &fig4, case, out_dir, &mut files)?;
    write_figures(&results, &fig4, out_dir, &mut files)?;
    let mut out = PaperResults {
        spacing_mm: cfg.spacing_mm,
        template: tpl,
        cases: results,
        fig4,
        seconds: t0.elapsed().as_secs_f64(),
        files: Vec::new(),
    };
    let json = serde_json::to_string_pretty(&out)
        .map_err(|e| Error::invalid_input(format!("cannot serialise the results: {e}")))?;
    write_text(&out_dir.join("paper.json"), &json, &mut files)?;
    out.files = files;
    Ok(out)
}

/// The volume overlap the paper reports per case (Table 2), for the figure's comparison.
pub const PAPER_DICE: [f64; 6] = [0.97, 0.94, 0.97, 0.94, 0.97, 0.94];

/// Table 2 and Fig. 4 drawn: `fig_table2.{svg,png}` (top: the relative SD of Eq. 7 of each axis
/// against the scale applied along it, on the line y = x that a proportional point distribution
/// follows; bottom: Dice per case, ours and the paper's) and `fig4_landmarks.{svg,png}` (the
/// error of each template landmark per scheme, and the correspondence error of every vertex as a
/// distribution per scheme).
fn write_figures(
    cases: &[CaseResult],
    fig4: &[CaseResult],
    out_dir: &Path,
    files: &mut Vec<PathBuf>,
) -> Result<()> {
    use crate::plot::{write_figure, Panel, Series, SeriesStyle};
    let mut rsd = Vec::new();
    for (a, n) in ["x", "y", "z"].iter().enumerate() {
        let points: Vec<(f64, f64)> = cases
            .iter()
            .filter_map(|c| c.eval.relative_sd.map(|r| (c.scale[a], r[a])))
            .collect();
        rsd.push(Series {
            label: format!("relative SD of {n}"),
            points,
            style: SeriesStyle::Markers,
        });
    }
    let (lo, hi) = cases
        .iter()
        .flat_map(|c| c.scale)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
    if lo.is_finite() {
        rsd.push(Series::line(
            "y = x (proportional)",
            vec![(lo, lo), (hi, hi)],
        ));
    }
    let dice = vec![
        Series {
            label: "lapshape".into(),
            points: cases
                .iter()
                .enumerate()
                .map(|(i, c)| (i as f64 + 1.0, c.eval.dice))
                .collect(),
            style: SeriesStyle::LineMarkers,
        },
        Series {
            label: "Kim & Park 2012, Table 2".into(),
            points: PAPER_DICE
                .iter()
                .take(cases.len())
                .enumerate()
                .map(|(i, &d)| (i as f64 + 1.0, d))
                .collect(),
            style: SeriesStyle::Markers,
        },
    ];
    let panels = [
        Panel {
            title: "Table 2 — relative SD (Eq. 7) against the applied scale".into(),
            x_label: "scale factor applied along the axis".into(),
            y_label: "relative SD of the fitted vertices".into(),
            series: rsd,
            ..Panel::default()
        },
        Panel {
            title: "Table 2 — volume overlap per case".into(),
            x_label: "case (Table 1)".into(),
            y_label: "Dice (Eq. 6)".into(),
            series: dice,
            ..Panel::default()
        },
    ];
    files.extend(write_figure(
        &panels,
        &out_dir.join("fig_table2"),
        800,
        1000,
    )?);

    let landmark_err: Vec<Series> = fig4
        .iter()
        .map(|c| Series {
            label: c.scheme.clone(),
            points: c
                .landmarks
                .iter()
                .enumerate()
                .map(|(i, l)| (i as f64 + 1.0, l.error_mm))
                .collect(),
            style: SeriesStyle::LineMarkers,
        })
        .collect();
    let corr: Vec<Series> = fig4
        .iter()
        .filter_map(|c| {
            c.eval.correspondence.map(|x| {
                Series::line(
                    c.scheme.clone(),
                    vec![(0.0, x.mean_mm), (1.0, x.p95_mm), (2.0, x.max_mm)],
                )
            })
        })
        .collect();
    let panels = [
        Panel {
            title: "Fig. 4 — template landmark error per scheme".into(),
            x_label: "landmark".into(),
            y_label: "|fitted − true position| (mm)".into(),
            series: landmark_err,
            integer_y: false,
            ..Panel::default()
        },
        Panel {
            title: "Fig. 4 — correspondence error of every vertex: mean (0), p95 (1), max (2)"
                .into(),
            x_label: "statistic".into(),
            y_label: "error (mm)".into(),
            series: corr,
            ..Panel::default()
        },
    ];
    files.extend(write_figure(
        &panels,
        &out_dir.join("fig4_landmarks"),
        800,
        1000,
    )?);
    Ok(())
}

/// The rows of Table 2 (paper rows first, then ours) as (label, template cell, case cells).
pub fn table2_rows(tpl: &TemplateRow, cases: &[CaseResult]) -> Vec<Vec<String>> {
    let dash = || "-".to_string();
    let mut rows: Vec<Vec<String>> = Vec::new();
    let mut row = |label: &str, t: String, f: &dyn Fn(&CaseResult) -> String| {
        let mut r = vec![label.to_string(), t];
        r.extend(cases.iter().map(f));
        rows.push(r);
    };
    row("Result volume (mm³)", num(tpl.volume_mm3, 1), &|c| {
        num(c.eval.volume_mm3, 1)
    });
    row("Volume overlap (Dice, Eq. 6)", dash(), &|c| {
        num(c.eval.dice, 3)
    });
    row("Avg. of edge length (mm)", num(tpl.edges.mean, 3), &|c| {
        num(c.eval.edges.mean, 3)
    });
    row("SD of edge length (mm)", num(tpl.edges.sd, 3), &|c| {
        num(c.eval.edges.sd, 3)
    });
    row("Max. of edge length (mm)", num(tpl.edges.max, 3), &|c| {
        num(c.eval.edges.max, 3)
    });
    row("Min. of edge length (mm)", num(tpl.edges.min, 3), &|c| {
        num(c.eval.edges.min, 3)
    });
    for (a, n) in ["x", "y", "z"].iter().enumerate() {
        row(
            &format!("SD of {n} coordinate (mm)"),
            num(tpl.coordinate_sd[a], 2),
            &|c| num(c.eval.coordinate_sd[a], 2),
        );
    }
    for (a, n) in ["x", "y", "z"].iter().enumerate() {
        row(&format!("Relative SD of {n} (Eq. 7)"), dash(), &|c| {
            c.eval
                .relative_sd
                .map(|r| num(r[a], 3))
                .unwrap_or_else(dash)
        });
    }
    row("Target volume (mm³)", dash(), &|c| {
        num(c.target_volume_mm3, 1)
    });
    row("Applied scale", dash(), &|c| {
        format!("{} {} {}", c.scale[0], c.scale[1], c.scale[2])
    });
    let corr = |c: &CaseResult, f: &dyn Fn(&lapshape::eval::CorrespondenceError) -> f64| {
        c.eval
            .correspondence
            .as_ref()
            .map(|x| num(f(x), 3))
            .unwrap_or_else(dash)
    };
    row("Correspondence error mean (mm)", dash(), &|c| {
        corr(c, &|x| x.mean_mm)
    });
    row("Correspondence error p95 (mm)", dash(), &|c| {
        corr(c, &|x| x.p95_mm)
    });
    row("Correspondence error mean (edges)", dash(), &|c| {
        corr(c, &|x| x.mean_edges)
    });
    row("Correspondence error p95 (edges)", dash(), &|c| {
        corr(c, &|x| x.p95_edges)
    });
    row("Surface distance mean (mm)", dash(), &|c| {
        num(c.eval.surface_distance.mean, 3)
    });
    row("Surface distance p95 (mm)", dash(), &|c| {
        num(c.eval.surface_distance.p95, 3)
    });
    row("Self-intersecting pairs", dash(), &|c| {
        c.eval.self_intersections.to_string()
    });
    row("Flipped faces vs template", dash(), &|c| {
        c.eval
            .flipped_faces
            .map(|f| f.to_string())
            .unwrap_or_else(dash)
    });
    row("Iterations", dash(), &|c| {
        format!(
            "{}{}",
            c.iterations,
            if c.converged { "" } else { " (cap)" }
        )
    });
    row("Seconds", dash(), &|c| num(c.seconds, 1));
    rows
}

fn write_tables(
    tpl: &TemplateRow,
    cases: &[CaseResult],
    fig4: &[CaseResult],
    fig4_case: &PaperCase,
    out_dir: &Path,
    files: &mut Vec<PathBuf>,
) -> Result<()> {
    let mut header = vec!["Measure".to_string(), "Template".to_string()];
    header.extend(cases.iter().map(|c| c.name.clone()));
    let rows = table2_rows(tpl, cases);
    write_text(
        &out_dir.join("table2.csv"),
        &csv_table(&header, &rows),
        files,
    )?;
    let md = format!(
        "# Table 2 (reproduced)\n\nTemplate: {} vertices. Scheme: {}. Rows above \"Target \
         volume\" are the paper's; the rest are ours (ground truth from the known map).\n\n{}",
        tpl.n_vertices,
        cases.first().map(|c| c.scheme.as_str()).unwrap_or("-"),
        markdown_table(&header, &rows)
    );
    write_text(&out_dir.join("table2.md"), &md, files)?;

    let mut h4 = vec!["Measure".to_string()];
    h4.extend(fig4.iter().map(|c| c.scheme.clone()));
    let nan = f64::NAN;
    let cell = |f: &dyn Fn(&CaseResult) -> f64, d: usize| -> Vec<String> {
        fig4.iter().map(|c| num(f(c), d)).collect()
    };
    let mut rows4: Vec<Vec<String>> = Vec::new();
    let mut add = |label: &str, cells: Vec<String>| {
        let mut r = vec![label.to_string()];
        r.extend(cells);
        rows4.push(r);
    };
    let co = |c: &CaseResult| c.eval.correspondence;
    add("Dice (Eq. 6)", cell(&|c| c.eval.dice, 3));
    add(
        "Surface distance mean (mm)",
        cell(&|c| c.eval.surface_distance.mean, 3),
    );
    add(
        "Surface distance p95 (mm)",
        cell(&|c| c.eval.surface_distance.p95, 3),
    );
    add(
        "Correspondence error mean (mm)",
        cell(&|c| co(c).map_or(nan, |x| x.mean_mm), 3),
    );
    add(
        "Correspondence error p95 (mm)",
        cell(&|c| co(c).map_or(nan, |x| x.p95_mm), 3),
    );
    add(
        "Correspondence error max (mm)",
        cell(&|c| co(c).map_or(nan, |x| x.max_mm), 3),
    );
    add(
        "Correspondence error mean (edges)",
        cell(&|c| co(c).map_or(nan, |x| x.mean_edges), 3),
    );
    add(
        "Landmark error mean (mm)",
        cell(
            &|c| {
                c.landmarks.iter().map(|l| l.error_mm).sum::<f64>()
                    / c.landmarks.len().max(1) as f64
            },
            3,
        ),
    );
    add("SD of edge length (mm)", cell(&|c| c.eval.edges.sd, 3));
    add("Min. of edge length (mm)", cell(&|c| c.eval.edges.min, 3));
    for (a, n) in ["x", "y", "z"].iter().enumerate() {
        add(
            &format!("Relative SD of {n}"),
            cell(&|c| c.eval.relative_sd.map_or(nan, |r| r[a]), 3),
        );
    }
    add(
        "Self-intersecting pairs",
        fig4.iter()
            .map(|c| c.eval.self_intersections.to_string())
            .collect(),
    );
    add(
        "Flipped faces",
        fig4.iter()
            .map(|c| c.eval.flipped_faces.map_or("-".into(), |f| f.to_string()))
            .collect(),
    );
    add(
        "Iterations",
        fig4.iter().map(|c| c.iterations.to_string()).collect(),
    );
    add("Seconds", cell(&|c| c.seconds, 1));
    write_text(&out_dir.join("fig4.csv"), &csv_table(&h4, &rows4), files)?;

    // Landmarks: one row per landmark, one error column per scheme.
    let mut hl = vec!["Landmark".to_string(), "Vertex".to_string()];
    hl.extend(fig4.iter().map(|c| format!("error (mm), {}", c.scheme)));
    let lrows: Vec<Vec<String>> = fig4
        .first()
        .map(|f| {
            (0..f.landmarks.len())
                .map(|i| {
                    let mut r = vec![
                        f.landmarks[i].name.clone(),
                        f.landmarks[i].vertex.to_string(),
                    ];
                    r.extend(fig4.iter().map(|c| num(c.landmarks[i].error_mm, 3)));
                    r
                })
                .collect()
        })
        .unwrap_or_default();
    let md4 = format!(
        "# Fig. 4 (reproduced): fixed vs progressive α on {}\n\nScale {:?}, rotation {:?}°; \
         all other fit parameters equal.\n\n{}\n## Template landmarks\n\n{}",
        fig4_case.name,
        fig4_case.scale.to_array(),
        fig4_case.rotate_deg.to_array(),
        markdown_table(&h4, &rows4),
        markdown_table(&hl, &lrows)
    );
    write_text(&out_dir.join("fig4.md"), &md4, files)?;

    let hcsv: Vec<String> = [
        "case",
        "scheme",
        "landmark",
        "vertex",
        "template_x",
        "template_y",
        "template_z",
        "truth_x",
        "truth_y",
        "truth_z",
        "fitted_x",
        "fitted_y",
        "fitted_z",
        "error_mm",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut body = Vec::new();
    for c in cases
        .iter()
        .chain(fig4.iter().filter(|c| c.scheme != cases[0].scheme))
    {
        for l in &c.landmarks {
            let mut r = vec![
                c.name.clone(),
                c.scheme.clone(),
                l.name.clone(),
                l.vertex.to_string(),
            ];
            for p in [l.template, l.truth, l.fitted] {
                r.extend(p.iter().map(|v| num(*v, 4)));
            }
            r.push(num(l.error_mm, 4));
            body.push(r);
        }
    }
    write_text(
        &out_dir.join("landmarks.csv"),
        &csv_table(&hcsv, &body),
        files,
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table1_has_the_papers_six_cases() {
        let c = table1_cases();
        assert_eq!(c.len(), 6);
        assert_eq!(c[2].scale, DVec3::new(1.5, 1.3, 1.1));
        assert_eq!(c[4].scale, c[2].scale);
        assert_eq!(c[5].scale, c[3].scale);
        assert_eq!(c[5].rotate_deg, DVec3::new(10.0, 10.0, 0.0));
        assert_eq!(c[1].rotate_deg, DVec3::ZERO);
    }

    #[test]
    fn landmarks_are_distinct_extreme_vertices() {
        let m = lapshape::shapes::icosphere(3, 5.0, DVec3::ZERO);
        let l = template_landmarks(&m).unwrap();
        assert!(l.len() >= 6);
        let top = l.iter().find(|l| l.name == "+z").unwrap();
        assert!((m.positions()[top.vertex as usize].z - 5.0).abs() < 1e-9);
        let mut v: Vec<u32> = l.iter().map(|l| l.vertex).collect();
        v.sort();
        v.dedup();
        assert_eq!(v.len(), l.len());
    }
}
