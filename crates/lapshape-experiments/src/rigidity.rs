//! Fig. 1: how the rigidity α distributes a single-vertex pull over the surface.
//!
//! A sphere (icosphere); a reference point outside it drives its closest vertex k (cₖ = the
//! reference point), and every other vertex is constrained at its current position (cᵢ = vᵢ), as
//! the paper describes. Eq. (2)–(3) is solved once per α with the fit engine's Laplacian
//! ([`lapshape::laplacian::Laplacian::uniform`], 1-ring) and normal-equation solver
//! ([`lapshape::fit::solver::NormalSystem`]):
//!
//! (α²LᵀL + I)·V' = α²LᵀL·V + C.
//!
//! For every α the distribution of vertex displacements |v'ᵢ − vᵢ| is summarised (mean, SD, peak,
//! number of vertices moved by more than a threshold) and drawn: displacement against the
//! distance from the driven vertex, and the histogram of the moved vertices' displacements.
//! The paper's claim: a small α deforms a small region (a high, narrow peak), a larger α moves
//! more vertices together (a lower, wider spread).

use std::path::{Path, PathBuf};

use glam::DVec3;
use serde::Serialize;

use super::{csv_table, ensure_dir, markdown_table, num, population_sd, write_text, Progress};
use crate::plot::{histogram_outline, write_figure, Panel, Series, SeriesStyle};
use lapshape::error::{Error, Result};
use lapshape::fit::solver::{NormalSystem, SolveStrategy};
use lapshape::io::mesh::{write_mesh, PointData};
use lapshape::laplacian::Laplacian;
use lapshape::mesh::Mesh;
use lapshape::shapes::icosphere;

/// Parameters of the rigidity experiment.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidityConfig {
    /// Icosphere subdivision level (4: 2562 vertices).
    pub level: u32,
    /// Sphere radius, mm.
    pub radius_mm: f64,
    /// Distance of the reference point outside the sphere along the driven vertex's normal, mm.
    pub pull_mm: f64,
    /// The rigidities compared (the paper: 1, 5, 10).
    pub alphas: Vec<f64>,
    /// A vertex counts as moved when its displacement exceeds this fraction of `pull_mm`.
    pub moved_fraction: f64,
}

impl Default for RigidityConfig {
    fn default() -> Self {
        RigidityConfig {
            level: 4,
            radius_mm: 10.0,
            pull_mm: 3.0,
            alphas: vec![1.0, 5.0, 10.0],
            moved_fraction: 0.01,
        }
    }
}

/// The displacement distribution for one α.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RigidityRow {
    /// Rigidity α.
    pub alpha: f64,
    /// Mean displacement over all vertices, mm.
    pub mean_mm: f64,
    /// Population SD of the displacements, mm (the legend of Fig. 1).
    pub sd_mm: f64,
    /// Largest displacement (the driven vertex's), mm.
    pub peak_mm: f64,
    /// Vertices displaced by more than the threshold.
    pub moved: usize,
    /// The threshold, mm.
    pub threshold_mm: f64,
    /// Displacement-weighted mean distance from the driven vertex, mm: how far the pull spreads.
    pub spread_mm: f64,
}

/// Everything the rigidity experiment produced.
#[derive(Debug, Clone, Serialize)]
pub struct RigidityResults {
    /// Number of sphere vertices.
    pub n_vertices: usize,
    /// Index of the driven vertex.
    pub driven_vertex: usize,
    /// The reference point, mm.
    pub reference_point: [f64; 3],
    /// One row per α, in the order given.
    pub rows: Vec<RigidityRow>,
    /// Files written.
    pub files: Vec<PathBuf>,
}

/// Solve Eq. (2)–(3) once with vertex `driven` pulled to `target` and every other vertex
/// constrained at its current position; returns the new positions.
///
/// Errors: [`lapshape::ErrorKind::InvalidInput`] for a vertex index out of range or α ≤ 0;
/// [`lapshape::ErrorKind::Numerical`] if the solve fails.
pub fn pull_vertex(mesh: &Mesh, driven: usize, target: DVec3, alpha: f64) -> Result<Vec<DVec3>> {
    if driven >= mesh.n_vertices() {
        return Err(Error::invalid_input(format!(
            "driven vertex {driven} is out of range for a mesh of {} vertices",
            mesh.n_vertices()
        )));
    }
    if !(alpha.is_finite() && alpha > 0.0) {
        return Err(Error::invalid_input(format!(
            "the rigidity α must be positive, got {alpha}"
        )));
    }
    let lap = Laplacian::uniform(mesh, 1);
    let mut sys = NormalSystem::new(&lap, SolveStrategy::default())?;
    let v = mesh.positions();
    let ltl_v = sys.ltl_apply(v);
    let s = vec![1.0; v.len()];
    let mut c = v.to_vec();
    c[driven] = target;
    sys.solve(alpha, &s, &c, &ltl_v, v)
}

/// Run the experiment, writing `rigidity.md`, `rigidity.csv`, `rigidity.json`, the figure
/// `fig1_rigidity.{svg,png}` and one VTK mesh per α (point data: displacement vector and
/// magnitude) plus the initial sphere into `out_dir`.
pub fn run_rigidity(
    cfg: &RigidityConfig,
    out_dir: &Path,
    progress: Progress<'_>,
) -> Result<RigidityResults> {
    if cfg.alphas.is_empty() {
        return Err(Error::invalid_input(
            "the rigidity experiment needs at least one α",
        ));
    }
    if !(cfg.radius_mm > 0.0 && cfg.pull_mm > 0.0 && cfg.moved_fraction > 0.0) {
        return Err(Error::invalid_input(
            "radius, pull distance and moved fraction must be positive",
        ));
    }
    ensure_dir(out_dir)?;
    let mut files = Vec::new();
    let sphere = icosphere(cfg.level, cfg.radius_mm, DVec3::ZERO);
    // The reference point: above the north pole; the driven vertex is the one closest to it.
    let reference = DVec3::Z * (cfg.radius_mm + cfg.pull_mm);
    let driven = sphere
        .positions()
        .iter()
        .enumerate()
        .min_by(|a, b| {
            (*a.1 - reference)
                .length_squared()
                .total_cmp(&(*b.1 - reference).length_squared())
        })
        .map(|(i, _)| i)
        .ok_or_else(|| Error::invalid_mesh("the sphere has no vertices"))?;
    let origin = sphere.positions()[driven];
    let dist: Vec<f64> = sphere
        .positions()
        .iter()
        .map(|p| (*p - origin).length())
        .collect();
    let p = sphere.n_vertices();
    write_mesh(
        &out_dir.join("rigidity_initial.vtk"),
        &sphere,
        &PointData::default().with_scalars("distance_from_driven", dist.clone()),
    )?;
    files.push(out_dir.join("rigidity_initial.vtk"));
    let threshold = cfg.moved_fraction * cfg.pull_mm;
    let mut rows = Vec::new();
    let mut profile = Vec::new();
    let mut hist = Vec::new();
    let mut all_disp = Vec::new();
    for &alpha in &cfg.alphas {
        progress(&format!("rigidity: solving for α = {alpha} ({p} vertices)"));
        let moved = pull_vertex(&sphere, driven, reference, alpha)?;
        let dvec: Vec<DVec3> = moved
            .iter()
            .zip(sphere.positions())
            .map(|(a, b)| *a - *b)
            .collect();
        let d: Vec<f64> = dvec.iter().map(|v| v.length()).collect();
        let total: f64 = d.iter().sum();
        let row = RigidityRow {
            alpha,
            mean_mm: total / p as f64,
            sd_mm: population_sd(&d),
            peak_mm: d.iter().copied().fold(0.0, f64::max),
            moved: d.iter().filter(|&&x| x > threshold).count(),
            threshold_mm: threshold,
            spread_mm: if total > 0.0 {
                d.iter().zip(&dist).map(|(a, b)| a * b).sum::<f64>() / total
            } else {
                0.0
            },
        };
        let mut mesh = sphere.clone();
        mesh.set_positions(moved)?;
        let name = format!("rigidity_alpha{}.vtk", alpha_tag(alpha));
        write_mesh(
            &out_dir.join(&name),
            &mesh,
            &PointData::default()
                .with_vectors("displacement", dvec)
                .with_scalars("displacement_mm", d.clone()),
        )?;
        files.push(out_dir.join(name));
        let label = format!("α = {alpha} (SD {:.3} mm)", row.sd_mm);
        let mut pts: Vec<(f64, f64)> = dist.iter().copied().zip(d.iter().copied()).collect();
        // Show the moved region and as much again beyond it, not the whole sphere.
        let reach = 2.0
            * pts
                .iter()
                .filter(|p| p.1 > threshold)
                .map(|p| p.0)
                .fold(0.0, f64::max)
            + 1e-9;
        let far = reach.max(3.0 * cfg.radius_mm * 4f64.powi(-(cfg.level as i32)).sqrt());
        pts.retain(|p| p.0 <= far);
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        profile.push(Series {
            label: label.clone(),
            points: pts,
            style: SeriesStyle::Markers,
        });
        all_disp.push((label, d));
        rows.push(row);
    }
    let hi = all_disp
        .iter()
        .flat_map(|(_, d)| d.iter().copied())
        .fold(threshold, f64::max);
    for (label, d) in &all_disp {
        let moved: Vec<f64> = d.iter().copied().filter(|&x| x > threshold).collect();
        hist.push(Series::line(
            label.clone(),
            histogram_outline(&moved, 40, (threshold, hi), false),
        ));
    }
    let panels = [
        Panel {
            title: format!(
                "Fig. 1 — pull of {} mm on one vertex of a {p}-vertex sphere (r = {} mm)",
                cfg.pull_mm, cfg.radius_mm
            ),
            x_label: "distance from the driven vertex (mm)".into(),
            y_label: "vertex displacement (mm)".into(),
            series: profile,
            ..Panel::default()
        },
        Panel {
            title: format!("Displacements of the vertices moved by more than {threshold:.3} mm"),
            x_label: "vertex displacement (mm)".into(),
            y_label: "number of vertices".into(),
            series: hist,
            integer_y: true,
            ..Panel::default()
        },
    ];
    files.extend(write_figure(
        &panels,
        &out_dir.join("fig1_rigidity"),
        800,
        1000,
    )?);

    let header: Vec<String> = [
        "alpha",
        "mean_mm",
        "sd_mm",
        "peak_mm",
        "moved",
        "threshold_mm",
        "spread_mm",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let body: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            vec![
                num(r.alpha, 1),
                num(r.mean_mm, 4),
                num(r.sd_mm, 4),
                num(r.peak_mm, 4),
                r.moved.to_string(),
                num(r.threshold_mm, 4),
                num(r.spread_mm, 3),
            ]
        })
        .collect();
    write_text(
        &out_dir.join("rigidity.csv"),
        &csv_table(&header, &body),
        &mut files,
    )?;
    let md = format!(
        "# Fig. 1 — rigidity\n\nSphere: {p} vertices, radius {} mm; vertex {driven} pulled {} mm \
         outward, all others constrained in place.\n\n{}",
        cfg.radius_mm,
        cfg.pull_mm,
        markdown_table(&header, &body)
    );
    write_text(&out_dir.join("rigidity.md"), &md, &mut files)?;
    let mut res = RigidityResults {
        n_vertices: p,
        driven_vertex: driven,
        reference_point: reference.to_array(),
        rows,
        files: Vec::new(),
    };
    let json = serde_json::to_string_pretty(&res)
        .map_err(|e| Error::invalid_input(format!("cannot serialise the results: {e}")))?;
    write_text(&out_dir.join("rigidity.json"), &json, &mut files)?;
    res.files = files;
    Ok(res)
}

/// A file-name-safe tag of α ("1", "2.5" → "2p5").
pub(crate) fn alpha_tag(alpha: f64) -> String {
    let s = format!("{alpha}");
    s.replace('.', "p").replace('-', "m")
}
