//! The fit page: the template, the placed template, the fitted mesh and the target's surface in
//! one WebGL view (toggles and opacity), per-vertex colour maps of the fitted mesh with a legend
//! (displacement from placement, signed distance to the target, constraint state, area change),
//! landmarks, the α and E_deform trace as SVG plots and the QC table with raised flags
//! highlighted.
//!
//! The target surface is the label image's boundary extracted with lapshape's marching cubes
//! ([`lapshape::extract::marching_cubes::extract_mask`]) and decimated for display to
//! [`crate::Options::target_vertices`] with the template decimator (meshoptimizer quadric
//! simplification). The distance map is the signed Euclidean distance transform of the mask
//! ([`lapshape::image::distance::signed_edt`], negative inside) interpolated trilinearly at each
//! fitted vertex. The area change of vertex i is the mean over its faces f of log2(A_f / A_f⁰),
//! fitted over placed area.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use glam::DVec3;
use lapshape::error::{Error, Result};
use lapshape::fit::FitReport;
use lapshape::image::label::LabelSelector;
use lapshape::io::mesh::read_mesh_with;
use lapshape::io::ReadLimits;
use lapshape::mesh::Mesh;
use lapshape_figures::colormap::{ColorMap, ColorScale};
use lapshape_figures::render::View;
use serde_json::{json, Value};

use crate::detect::{resolve, FitFiles};
use crate::encode::{base64, faces_u32, positions_f32};
use crate::html::{escape, num, page, Scripts};
use crate::meshdata::{luts, sample_trilinear, scalar_map, thumbnail};
use crate::svg::line_plot;
use crate::{write_file, Options, Written};

/// Everything a fit page shows, read from a fit's files.
#[derive(Debug, Clone)]
pub struct FitData {
    /// The fitted mesh.
    pub fitted: Mesh,
    /// Vertex positions of the placed template (fitted − displacement).
    pub placed: Vec<DVec3>,
    /// The template as read (its own frame), when found.
    pub template: Option<Mesh>,
    /// The target's surface (decimated), when the image was found.
    pub target: Option<Mesh>,
    /// |displacement| per vertex, mm.
    pub displacement_mm: Vec<f64>,
    /// Constraint state per vertex (0 constrained, 1 dropped by the guard, 2 no boundary, 3
    /// dropped by the fold check).
    pub constraint_state: Vec<f64>,
    /// Signed distance of each fitted vertex to the target boundary, mm (negative inside).
    pub distance_mm: Option<Vec<f64>>,
    /// Mean log2 area ratio fitted/placed of each vertex's faces.
    pub area_log2: Vec<f64>,
    /// The report.
    pub report: FitReport,
    /// The report's `inputs` object.
    pub inputs: Value,
    /// What could not be shown and why.
    pub notes: Vec<String>,
}

fn bad_report(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::invalid_input(format!("not a lapshape fit report ({e}); give the report JSON that `lapshape fit` or `lapshape batch` wrote")).with_path(path)
}

/// Per-vertex mean log2 of the fitted/placed face area ratio.
fn area_change(fitted: &Mesh, placed: &[DVec3]) -> Vec<f64> {
    let n = fitted.n_vertices();
    let (mut sum, mut cnt) = (vec![0.0; n], vec![0usize; n]);
    let p = fitted.positions();
    for f in fitted.faces() {
        let [a, b, c] = f.map(|i| i as usize);
        let af = (p[b] - p[a]).cross(p[c] - p[a]).length();
        let a0 = (placed[b] - placed[a])
            .cross(placed[c] - placed[a])
            .length();
        let r = if a0 > 0.0 && af > 0.0 {
            (af / a0).log2()
        } else {
            f64::NAN
        };
        for v in [a, b, c] {
            if r.is_finite() {
                sum[v] += r;
                cnt[v] += 1;
            }
        }
    }
    sum.iter()
        .zip(&cnt)
        .map(|(s, c)| if *c > 0 { s / *c as f64 } else { f64::NAN })
        .collect()
}

/// Read a fit: the fitted mesh with its point data, the report, and (unless turned off or not
/// found) the template and the target surface. `bases`: folders against which the report's
/// relative input paths are tried, after the working folder.
pub fn load(files: &FitFiles, options: &Options, bases: &[&Path]) -> Result<FitData> {
    let text = std::fs::read_to_string(&files.report).map_err(|e| Error::io(&files.report, e))?;
    let value: Value = serde_json::from_str(&text).map_err(|e| bad_report(&files.report, e))?;
    let report: FitReport =
        serde_json::from_value(value.clone()).map_err(|e| bad_report(&files.report, e))?;
    let inputs = value.get("inputs").cloned().unwrap_or(Value::Null);
    let mesh_path = options.mesh.clone().unwrap_or_else(|| files.mesh.clone());
    let file = read_mesh_with(&mesh_path, &ReadLimits::default())?;
    let fitted = file.mesh;
    let n = fitted.n_vertices();
    let disp = file.point_data.vector("displacement").ok_or_else(|| {
        Error::invalid_input("this mesh has no `displacement` point array: give the fitted mesh that `lapshape fit` wrote").with_path(&mesh_path)
    })?;
    if disp.len() != n {
        return Err(Error::invalid_input(
            "the displacement array does not have one vector per vertex",
        )
        .with_path(&mesh_path));
    }
    let placed: Vec<DVec3> = fitted
        .positions()
        .iter()
        .zip(disp)
        .map(|(f, d)| *f - *d)
        .collect();
    let displacement_mm = disp.iter().map(|d| d.length()).collect();
    let constraint_state = file
        .point_data
        .scalar("constraint_state")
        .map(|s| s.to_vec())
        .unwrap_or_else(|| vec![f64::NAN; n]);
    let area_log2 = area_change(&fitted, &placed);
    let mut notes = Vec::new();
    let report_dir = files.report.parent().unwrap_or(Path::new("."));
    let mut all_bases: Vec<&Path> = vec![report_dir];
    all_bases.extend_from_slice(bases);
    let find = |over: &Option<PathBuf>, key: &str| -> Option<PathBuf> {
        if let Some(p) = over {
            return Some(p.clone());
        }
        inputs
            .get(key)
            .and_then(|v| v.as_str())
            .and_then(|p| resolve(p, &all_bases))
    };
    let template = match find(&options.template, "template") {
        Some(p) => match read_mesh_with(&p, &ReadLimits::default()) {
            Ok(f) if f.mesh.n_vertices() == n => Some(f.mesh),
            Ok(_) => {
                notes.push(format!(
                    "template {} has another vertex count than the fit; left out",
                    p.display()
                ));
                None
            }
            Err(e) => {
                notes.push(format!("template not shown: {e}"));
                None
            }
        },
        None => {
            notes.push("template not found (pass --template); left out".into());
            None
        }
    };
    let (mut target, mut distance_mm) = (None, None);
    if !options.no_target {
        match find(&options.image, "image") {
            Some(img) => {
                let label: LabelSelector = inputs
                    .get("label")
                    .and_then(|v| v.as_str())
                    .and_then(|s| s.parse().ok())
                    .unwrap_or(LabelSelector::NonZero);
                match target_surface(&img, &label, &fitted, options.target_vertices) {
                    Ok((t, d)) => {
                        target = Some(t);
                        distance_mm = Some(d);
                    }
                    Err(e) => notes.push(format!("target surface not shown: {e}")),
                }
            }
            None => {
                notes.push("label image not found (pass --image); target surface left out".into())
            }
        }
    }
    Ok(FitData {
        fitted,
        placed,
        template,
        target,
        displacement_mm,
        constraint_state,
        distance_mm,
        area_log2,
        report,
        inputs,
        notes,
    })
}

/// The target's surface (marching cubes of the selected mask, decimated to about `budget`
/// vertices) and the signed distance of each fitted vertex to it.
pub fn target_surface(
    image: &Path,
    label: &LabelSelector,
    fitted: &Mesh,
    budget: usize,
) -> Result<(Mesh, Vec<f64>)> {
    let mask = lapshape::io::image::read_mask(image, label, &ReadLimits::default())?;
    let surface =
        lapshape::extract::marching_cubes::extract_mask(&mask).map_err(|e| e.with_path(image))?;
    let v = surface.n_vertices() as i64;
    let f = surface.n_faces() as i64;
    let chi = v - f / 2; // V − E + F with E = 3F/2 (closed surface)
    let genus = ((2 - chi) / 2).max(0) as u32;
    let surface = if surface.n_vertices() > budget {
        lapshape::template::decimate::decimate(&surface, budget, genus, 1.0)?
    } else {
        surface
    };
    let sdf = lapshape::image::distance::signed_edt(&mask);
    let d = fitted
        .positions()
        .iter()
        .map(|p| sample_trilinear(&sdf, *p))
        .collect();
    Ok((surface, d))
}

/// Rotation angle of a row-major rotation matrix, degrees.
fn rotation_deg(r: &[[f64; 3]; 3]) -> f64 {
    let tr = r[0][0] + r[1][1] + r[2][2];
    ((tr - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Colours of the constraint states (index = state).
pub const STATE_COLOURS: [[u8; 3]; 4] = [
    [170, 178, 189],
    [230, 140, 30],
    [200, 30, 40],
    [130, 60, 170],
];
/// Names of the constraint states.
pub const STATE_NAMES: [&str; 4] = [
    "constrained",
    "dropped by guard",
    "no boundary",
    "dropped by fold check",
];

/// The page's data block.
pub fn data_block(d: &FitData, title: &str) -> Value {
    let faces = faces_u32(d.fitted.faces());
    let mut layers = vec![];
    if let Some(t) = &d.template {
        layers.push(json!({"key": "template", "label": "template", "positions": positions_f32(t.positions()), "faces": "shared", "colour": [150, 150, 150], "visible": false, "opacity": 0.35}));
    }
    layers.push(json!({"key": "placed", "label": "placed template", "positions": positions_f32(&d.placed), "faces": "shared", "colour": [90, 140, 220], "visible": false, "opacity": 0.35}));
    layers.push(json!({"key": "fitted", "label": "fitted mesh", "positions": positions_f32(d.fitted.positions()), "faces": "shared", "colour": [220, 200, 160], "visible": true, "opacity": 1.0}));
    let mut buffers = json!({ "shared": faces });
    if let Some(t) = &d.target {
        buffers["target"] = json!(faces_u32(t.faces()));
        layers.push(json!({"key": "target", "label": "target surface", "positions": positions_f32(t.positions()), "faces": "target", "colour": [240, 120, 120], "visible": false, "opacity": 0.4}));
    }
    let mut maps = vec![scalar_map(
        "displacement",
        "displacement from placement",
        "fitted",
        &d.displacement_mm,
        "sequential",
        "mm",
    )];
    if let Some(dist) = &d.distance_mm {
        maps.push(scalar_map(
            "distance",
            "signed distance to the target (− inside)",
            "fitted",
            dist,
            "diverging",
            "mm",
        ));
    }
    let state_bytes: Vec<u8> = d
        .constraint_state
        .iter()
        .map(|s| {
            if s.is_finite() && (0.0..4.0).contains(s) {
                *s as u8
            } else {
                255
            }
        })
        .collect();
    maps.push(json!({"key": "constraint", "label": "constraint state", "layer": "fitted", "kind": "categorical",
        "codes": base64(&state_bytes),
        "categories": STATE_NAMES.iter().zip(STATE_COLOURS).map(|(n, c)| json!({"label": n, "colour": c})).collect::<Vec<_>>()}));
    maps.push(scalar_map(
        "area",
        "area change log2(fitted / placed)",
        "fitted",
        &d.area_log2,
        "diverging",
        "log2",
    ));
    let landmarks: Vec<Value> = d
        .report
        .landmarks
        .iter()
        .map(|(n, v, p)| json!({"name": n, "vertex": v, "position": p}))
        .collect();
    json!({
        "kind": "fit", "title": title, "luts": luts(), "buffers": buffers, "layers": layers,
        "maps": maps, "landmarks": landmarks, "defaultMap": "displacement",
        "n_vertices": d.fitted.n_vertices(),
    })
}

fn qc_table(r: &FitReport) -> String {
    let raised = |f: &str| r.flags.raised.iter().any(|x| x == f);
    let q = &r.qc;
    let rows: Vec<(&str, String, &str)> = vec![
        ("Dice", num(q.dice, 4), "low_dice"),
        (
            "surface distance mean, mm",
            num(q.surface_distance.mean, 3),
            "high_surface_distance",
        ),
        (
            "surface distance p95, mm",
            num(q.surface_distance.p95, 3),
            "high_surface_distance",
        ),
        (
            "surface distance max, mm",
            num(q.surface_distance.max, 3),
            "high_surface_distance",
        ),
        (
            "self-intersecting pairs",
            q.self_intersecting_pairs.to_string(),
            "self_intersections",
        ),
        (
            "flipped faces",
            format!("{} of {}", q.flipped_faces, q.n_faces),
            "flipped_faces",
        ),
        ("folded edges", q.folded_edges.to_string(), ""),
        (
            "distorted faces",
            q.distorted_faces.to_string(),
            "distortion",
        ),
        (
            "placement rotation, °",
            num(rotation_deg(&r.placement.rotation), 1),
            "large_rotation",
        ),
        (
            "deformation's affine part: stretch, volume, rotation °",
            q.affine_after_placement.map_or("–".into(), |a| {
                format!(
                    "{} / {} / {}, {}, {}",
                    num(a.stretch[0], 3),
                    num(a.stretch[1], 3),
                    num(a.stretch[2], 3),
                    num(a.determinant, 3),
                    a.rotation_deg.map_or("–".into(), |d| num(d, 1))
                )
            }),
            "",
        ),
        (
            "iterations",
            format!("{} ({})", r.iterations, r.stop_reason.as_str()),
            "not_converged",
        ),
        ("wall time, s", num(r.wall_seconds, 2), ""),
    ];
    let mut s = String::from("<table class=\"qc\"><thead><tr><th>quantity</th><th>value</th><th>flag</th></tr></thead><tbody>\n");
    for (name, value, flag) in rows {
        let cls = if !flag.is_empty() && raised(flag) {
            "raised"
        } else {
            ""
        };
        let _ = writeln!(
            s,
            "<tr class=\"{cls}\"><td>{}</td><td>{}</td><td>{}</td></tr>",
            escape(name),
            escape(&value),
            if cls.is_empty() {
                String::new()
            } else {
                escape(flag)
            }
        );
    }
    for f in ["placement_ambiguous", "landmark_snap"] {
        if raised(f) {
            let _ = writeln!(
                s,
                "<tr class=\"raised\"><td>{f}</td><td>raised</td><td>{f}</td></tr>"
            );
        }
    }
    s.push_str("</tbody></table>");
    s
}

/// The page's HTML body (everything but the data block and scripts). `fallback_png`: the
/// static rendering shown without WebGL. `back`: a link to a parent page.
pub fn body(d: &FitData, title: &str, fallback_png: &[u8], back: Option<&str>) -> String {
    let r = &d.report;
    let mut s = String::new();
    if let Some(b) = back {
        let _ = writeln!(
            s,
            "<p class=\"back\"><a href=\"{}\">← cohort</a></p>",
            escape(b)
        );
    }
    let _ = writeln!(s, "<h1>{}</h1>", escape(title));
    let flags = if r.flags.raised.is_empty() {
        "<span class=\"ok\">no QC flag raised</span>".to_string()
    } else {
        r.flags
            .raised
            .iter()
            .map(|f| format!("<span class=\"flag\">{}</span>", escape(f)))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let _ = writeln!(
        s,
        "<p class=\"summary\">{} vertices, {} faces · Dice {} · mean surface distance {} mm · {} iterations · {}</p>",
        d.fitted.n_vertices(), d.fitted.n_faces(), num(r.qc.dice, 4), num(r.qc.surface_distance.mean, 3), r.iterations, flags
    );
    s.push_str("<div class=\"viewer\"><canvas id=\"view\"></canvas>");
    let _ = write!(s, "<img class=\"fallback\" alt=\"fitted mesh coloured by displacement (static rendering)\" src=\"data:image/png;base64,{}\">", base64(fallback_png));
    s.push_str("<div id=\"controls\" class=\"controls\"></div><div id=\"legend\" class=\"legend\"></div></div>\n");
    s.push_str("<p id=\"nowebgl\" class=\"note hidden\">WebGL is not available in this browser: the static rendering above shows the fitted mesh coloured by displacement (viridis, 0 to the largest displacement).</p>\n");
    s.push_str("<h2>Trace</h2><div class=\"plots\">");
    let it: Vec<f64> = r.trace.iter().map(|t| t.iteration as f64).collect();
    s.push_str(&line_plot(
        "α (data weight)",
        "iteration",
        &it,
        &r.trace.iter().map(|t| t.alpha).collect::<Vec<_>>(),
    ));
    s.push_str(&line_plot(
        "E_deform",
        "iteration",
        &it,
        &r.trace.iter().map(|t| t.e_deform).collect::<Vec<_>>(),
    ));
    s.push_str(&line_plot(
        "constrained vertices m",
        "iteration",
        &it,
        &r.trace.iter().map(|t| t.m as f64).collect::<Vec<_>>(),
    ));
    s.push_str("</div>\n<h2>Quality control</h2>\n");
    s.push_str(&qc_table(r));
    if !r.landmarks.is_empty() {
        s.push_str("\n<h2>Landmarks</h2><table><thead><tr><th>name</th><th>vertex</th><th>x</th><th>y</th><th>z</th></tr></thead><tbody>");
        for (n, v, p) in &r.landmarks {
            let _ = write!(
                s,
                "<tr><td>{}</td><td>{v}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                escape(n),
                num(p[0], 2),
                num(p[1], 2),
                num(p[2], 2)
            );
        }
        s.push_str("</tbody></table>");
    }
    if !r.warnings.is_empty() || !d.notes.is_empty() {
        s.push_str("\n<h2>Notes</h2><ul>");
        for w in r.warnings.iter().chain(&d.notes) {
            let _ = write!(s, "<li>{}</li>", escape(w));
        }
        s.push_str("</ul>");
    }
    s.push_str("\n<h2>Inputs</h2><table>");
    if let Some(obj) = d.inputs.as_object() {
        for (k, v) in obj {
            let _ = write!(
                s,
                "<tr><td>{}</td><td>{}</td></tr>",
                escape(k),
                escape(v.as_str().unwrap_or(&v.to_string()))
            );
        }
    }
    s.push_str("</table>\n<pre id=\"selftest\" class=\"hidden\"></pre>\n");
    s
}

/// The fitted mesh coloured by displacement (viridis over [0, max]) from the anterior view.
pub fn render_thumbnail(d: &FitData, px: u32) -> Result<Vec<u8>> {
    let max = d
        .displacement_mm
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
        .max(1e-9);
    let scale = ColorScale::new(ColorMap::Viridis, 0.0, max)?;
    thumbnail(&d.fitted, &d.displacement_mm, &scale, &View::ANTERIOR, px)
}

/// A complete fit page.
pub fn fit_page(d: &FitData, title: &str, scripts: &Scripts, back: Option<&str>) -> Result<String> {
    let png = render_thumbnail(d, 360)?;
    Ok(page(
        title,
        &body(d, title, &png, back),
        &data_block(d, title),
        scripts,
    ))
}

/// `OUT/index.html` for one fit.
pub fn write(files: &FitFiles, out: &Path, options: &Options) -> Result<Written> {
    let data = load(files, options, &[])?;
    let title = format!("lapshape fit: {}", files.mesh.display());
    let html = fit_page(&data, &title, &Scripts::Inline, None)?;
    let index = out.join("index.html");
    write_file(&index, html.as_bytes())?;
    Ok(Written {
        kind: "fit",
        index: index.clone(),
        files: vec![index],
        notes: data.notes,
    })
}

/// A fit page's values as decoded by its script, for tests: the Float32 buffer of a layer.
pub fn layer_positions(block: &Value, key: &str) -> Option<Vec<f32>> {
    let l = block["layers"]
        .as_array()?
        .iter()
        .find(|l| l["key"] == key)?;
    crate::encode::decode_f32(l["positions"].as_str()?)
}
