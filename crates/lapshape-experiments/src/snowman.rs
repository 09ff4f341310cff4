//! Fig. 2: the progressive weighting scheme on a snowman, starting at α = 50.
//!
//! A sphere template is placed on the snowman label volume (centre of mass and one isotropic
//! scale from the volume ratio) and deformed with the progressive scheme of Eq. 4–5: α starts at
//! α_max = 50, and every time the mean vertex displacement E_deform of an iteration falls below ε
//! the next, smaller α of Eq. 5 takes over. Each run of iterations at one α is a *period*.
//!
//! The periods are run as consecutive fits with α fixed at the period's value, each starting from
//! the previous period's result with the placement switched off and with the boundary search
//! distance t_boundary(α) of the progressive schedule. A fixed-α fit stops exactly when
//! E_deform < ε, which is where the progressive schedule lowers α, so the chain is the
//! progressive run — and it exposes the mesh at the end of every period.
//!
//! Outputs: the α and E_deform per iteration (plot with dashed lines at the period boundaries,
//! where α changes), and the mesh at the end of each period coloured by each vertex's
//! displacement during that period (VTK).

use std::path::{Path, PathBuf};

use glam::DVec3;
use serde::Serialize;

use super::{csv_table, ensure_dir, markdown_table, num, write_text, Progress};
use crate::plot::{write_figure, Panel, Series, SeriesStyle};
use lapshape::align::InitMode;
use lapshape::error::{Error, Result};
use lapshape::eval::{evaluate, EvalReport};
use lapshape::fit::{fit, FitConfig, Length, NoObserver};
use lapshape::image::Volume;
use lapshape::io::mesh::{write_mesh, PointData};
use lapshape::mesh::Mesh;
use lapshape::schedule::Schedule;

/// Parameters of the snowman experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct SnowmanConfig {
    /// Fit parameters; `alpha_max` (the paper: 50), `alpha_min` and `kappa_max` define the
    /// periods. `init` is used for the first period only.
    pub fit: FitConfig,
}

impl Default for SnowmanConfig {
    fn default() -> Self {
        SnowmanConfig {
            fit: FitConfig {
                init: InitMode::MomentsScale { isotropic: true },
                alpha_max: 50.0,
                alpha_min: 1.0,
                kappa_max: 5,
                max_iterations: 300,
                // The paper's deformation (`method = "paper"`), with the engine's default
                // placement refinement for the first period.
                affine_refinement: FitConfig::default().affine_refinement,
                ..FitConfig::paper()
            },
        }
    }
}

/// One period (one α).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SnowmanPeriod {
    /// κ of Eq. 5.
    pub kappa: u32,
    /// α of the period.
    pub alpha: f64,
    /// Boundary search distance used, mm.
    pub t_boundary_mm: f64,
    /// Global index of the period's first iteration (1-based).
    pub first_iteration: usize,
    /// Iterations in the period.
    pub iterations: usize,
    /// Whether the period ended by E_deform < ε (not by the iteration cap).
    pub converged: bool,
    /// Mean over vertices of the displacement during the period, mm.
    pub mean_displacement_mm: f64,
    /// Largest displacement during the period, mm.
    pub max_displacement_mm: f64,
}

/// One iteration of the whole run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SnowmanIteration {
    /// Global iteration (1-based).
    pub iteration: usize,
    /// α.
    pub alpha: f64,
    /// Mean vertex displacement of the iteration (Eq. 4), mm.
    pub e_deform: f64,
}

/// Everything the snowman experiment produced.
#[derive(Debug, Clone, Serialize)]
pub struct SnowmanResults {
    /// The periods, in order.
    pub periods: Vec<SnowmanPeriod>,
    /// Every iteration.
    pub trace: Vec<SnowmanIteration>,
    /// The final mesh against the target (Dice, surface distance, edges).
    pub eval: EvalReport,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Run the experiment: fit `template` (a sphere) to `target` (the snowman label volume) and
/// write `snowman.md`, `snowman.csv` (per iteration), `snowman.json`, the figure
/// `fig2_snowman.{svg,png}`, the placed template and one VTK mesh per period into `out_dir`.
///
/// Errors: as [`lapshape::fit::fit`]; [`lapshape::ErrorKind::InvalidInput`] for a schedule that is not
/// progressive (α_max ≤ α_min).
pub fn run_snowman(
    template: &Mesh,
    target: &Volume<u8>,
    cfg: &SnowmanConfig,
    out_dir: &Path,
    progress: Progress<'_>,
) -> Result<SnowmanResults> {
    let base = &cfg.fit;
    if base.alpha_max.partial_cmp(&base.alpha_min) != Some(std::cmp::Ordering::Greater) {
        return Err(Error::invalid_input(format!(
            "the snowman experiment needs a progressive schedule (α_max > α_min), got {} → {}",
            base.alpha_max, base.alpha_min
        )));
    }
    ensure_dir(out_dir)?;
    let mut files = Vec::new();
    let schedule = Schedule {
        alpha_max: base.alpha_max,
        alpha_min: base.alpha_min,
        kappa_max: base.kappa_max,
        epsilon: 1.0,
        max_iterations: base.max_iterations,
    };
    schedule.validate()?;
    let mut current = template.clone();
    let mut periods = Vec::new();
    let mut trace = Vec::new();
    let mut resolved = None;
    for kappa in 0..=schedule.last_kappa() {
        let alpha = schedule.alpha(kappa);
        let mut pcfg = FitConfig {
            alpha_max: alpha,
            alpha_min: alpha,
            ..base.clone()
        };
        let mut t_boundary = f64::NAN;
        if kappa > 0 {
            pcfg.init = InitMode::None;
            if let Some(r) = &resolved {
                let r: &lapshape::fit::ResolvedConfig = r;
                t_boundary = r.t_boundary(alpha);
                pcfg.t_boundary_max = Length::Mm(t_boundary);
                pcfg.t_boundary_min = Length::Mm(t_boundary);
            }
        }
        progress(&format!("snowman: period κ = {kappa}, α = {alpha:.2}"));
        let res = fit(&current, target, &pcfg, None, &mut NoObserver)?;
        if kappa == 0 {
            // The progressive schedule's search distances, resolved on the placed template.
            let placed = &res.placed;
            let e = placed.edge_lengths();
            let mean_edge = e.iter().sum::<f64>() / e.len().max(1) as f64;
            let n = placed.n_vertices().max(1) as f64;
            let c = placed.positions().iter().copied().sum::<DVec3>() / n;
            let size = (placed
                .positions()
                .iter()
                .map(|p| (*p - c).length_squared())
                .sum::<f64>()
                / n)
                .sqrt();
            let r = base.resolve(target.spacing().min_element(), mean_edge, size)?;
            t_boundary = r.t_boundary(alpha);
            resolved = Some(r);
            let path = out_dir.join("snowman_placed.vtk");
            write_mesh(&path, placed, &PointData::default())?;
            files.push(path);
            current = res.placed.clone();
        }
        let first = trace.len() + 1;
        for r in &res.report.trace {
            trace.push(SnowmanIteration {
                iteration: trace.len() + 1,
                alpha,
                e_deform: r.e_deform,
            });
        }
        let dvec: Vec<DVec3> = res
            .fitted
            .positions()
            .iter()
            .zip(current.positions())
            .map(|(a, b)| *a - *b)
            .collect();
        let d: Vec<f64> = dvec.iter().map(|v| v.length()).collect();
        let period = SnowmanPeriod {
            kappa,
            alpha,
            t_boundary_mm: t_boundary,
            first_iteration: first,
            iterations: res.report.iterations,
            converged: res.report.converged,
            mean_displacement_mm: d.iter().sum::<f64>() / d.len().max(1) as f64,
            max_displacement_mm: d.iter().copied().fold(0.0, f64::max),
        };
        progress(&format!(
            "snowman: period α = {alpha:.2}: {} iterations, mean displacement {:.3} mm",
            period.iterations, period.mean_displacement_mm
        ));
        let path = out_dir.join(format!("snowman_period{}.vtk", kappa + 1));
        write_mesh(
            &path,
            &res.fitted,
            &PointData::default()
                .with_vectors("period_displacement", dvec)
                .with_scalars("period_displacement_mm", d),
        )?;
        files.push(path);
        periods.push(period);
        current = res.fitted;
    }
    let eval = evaluate(&current, target, Some(template), None)?;

    let boundaries: Vec<f64> = periods
        .iter()
        .skip(1)
        .map(|p| p.first_iteration as f64 - 0.5)
        .collect();
    let panels = [
        Panel {
            title: "Fig. 2 — rigidity weight α per iteration (progressive weighting)".into(),
            x_label: "iteration".into(),
            y_label: "α".into(),
            series: vec![Series {
                label: "α".into(),
                points: trace
                    .iter()
                    .flat_map(|t| {
                        let x = t.iteration as f64;
                        [(x - 0.5, t.alpha), (x + 0.5, t.alpha)]
                    })
                    .collect(),
                style: SeriesStyle::Line,
            }],
            vlines: boundaries.clone(),
            vline_label: "α changes".into(),
            y_range: Some((0.0, base.alpha_max * 1.05)),
            integer_y: false,
            ..Panel::default()
        },
        Panel {
            title: "Average vertex displacement per iteration (E_deform, Eq. 4)".into(),
            x_label: "iteration".into(),
            y_label: "mean displacement (mm)".into(),
            series: vec![Series::line(
                "E_deform",
                trace
                    .iter()
                    .map(|t| (t.iteration as f64, t.e_deform))
                    .collect(),
            )],
            vlines: boundaries,
            vline_label: "α changes".into(),
            y_range: None,
            integer_y: false,
            ..Panel::default()
        },
    ];
    files.extend(write_figure(
        &panels,
        &out_dir.join("fig2_snowman"),
        800,
        1000,
    )?);

    let header: Vec<String> = ["iteration", "alpha", "e_deform_mm"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let rows: Vec<Vec<String>> = trace
        .iter()
        .map(|t| vec![t.iteration.to_string(), num(t.alpha, 3), num(t.e_deform, 5)])
        .collect();
    write_text(
        &out_dir.join("snowman.csv"),
        &csv_table(&header, &rows),
        &mut files,
    )?;
    let ph: Vec<String> = [
        "period",
        "α",
        "t_boundary (mm)",
        "first iteration",
        "iterations",
        "converged",
        "mean displacement (mm)",
        "max displacement (mm)",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let pr: Vec<Vec<String>> = periods
        .iter()
        .map(|p| {
            vec![
                (p.kappa + 1).to_string(),
                num(p.alpha, 2),
                num(p.t_boundary_mm, 3),
                p.first_iteration.to_string(),
                p.iterations.to_string(),
                p.converged.to_string(),
                num(p.mean_displacement_mm, 3),
                num(p.max_displacement_mm, 3),
            ]
        })
        .collect();
    let md = format!(
        "# Fig. 2 — progressive weighting on a snowman\n\nFinal mesh: Dice {:.3}, surface \
         distance mean {:.3} mm (p95 {:.3} mm), {} self-intersecting pairs.\n\n{}",
        eval.dice,
        eval.surface_distance.mean,
        eval.surface_distance.p95,
        eval.self_intersections,
        markdown_table(&ph, &pr)
    );
    write_text(&out_dir.join("snowman.md"), &md, &mut files)?;
    let mut out = SnowmanResults {
        periods,
        trace,
        eval,
        files: Vec::new(),
    };
    let json = serde_json::to_string_pretty(&out)
        .map_err(|e| Error::invalid_input(format!("cannot serialise the results: {e}")))?;
    write_text(&out_dir.join("snowman.json"), &json, &mut files)?;
    out.files = files;
    Ok(out)
}
