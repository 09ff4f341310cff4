//! The statistics page of a `lapshape stats` output folder: the mean shape coloured by any map
//! of any contrast (`<contrast>/normal.vtk`, `<contrast>/vector.vtk`: t, −log10 p, q_fdr,
//! effect sizes…, and the scalar arrays of `mean.vtk`) with a colour bar and a threshold slider
//! (vertices with |value| below it grey); the shape modes animated as mean + k·σ_K·sin(2πt/T)
//! along `mode_K` of `ssm/modes.vtk` (the displacement at +1 SD); the scree plot
//! (`ssm/variances.csv`) and the model measures (`ssm/measures.csv`) as SVG plots.

use std::fmt::Write as _;
use std::path::Path;

use lapshape::error::{Error, Result};
use lapshape::io::mesh::read_mesh_with;
use lapshape::io::ReadLimits;
use lapshape::mesh::Mesh;
use lapshape_figures::colormap::ColorScale;
use lapshape_figures::render::View;
use serde_json::{json, Value};

use crate::encode::{base64, faces_u32, positions_f32};
use crate::html::{escape, page, Scripts};
use crate::meshdata::{luts, scalar_map, thumbnail};
use crate::svg::line_plot;
use crate::{write_file, Written};

/// A CSV file of numbers with a header: column name → values (non-numbers NaN).
pub fn read_csv(path: &Path) -> Result<Vec<(String, Vec<f64>)>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let head: Vec<String> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(|s| s.trim().to_string())
        .collect();
    let mut cols: Vec<(String, Vec<f64>)> = head.into_iter().map(|h| (h, Vec::new())).collect();
    for l in lines {
        for (k, cell) in l.split(',').enumerate() {
            if let Some(c) = cols.get_mut(k) {
                c.1.push(cell.trim().parse().unwrap_or(f64::NAN));
            }
        }
    }
    Ok(cols)
}

fn col<'a>(cols: &'a [(String, Vec<f64>)], name: &str) -> &'a [f64] {
    cols.iter()
        .find(|c| c.0 == name)
        .map(|c| c.1.as_slice())
        .unwrap_or(&[])
}

/// Whether array `name` of `response` is signed by construction (t, the −log10 p maps of the
/// normal response signed by t, and the normal effect), so it is shown on the diverging map
/// even when a small cohort's values happen to share one sign.
fn signed_map(name: &str, response: &str) -> bool {
    name == "t"
        || (response == "normal"
            && (name.starts_with("mlog10p_") || name == "effect_mm" || name == "tfce"))
}

/// Write the statistics report of `dir` into `out/index.html` (self-contained).
pub fn write(dir: &Path, out: &Path) -> Result<Written> {
    let mean_path = dir.join("mean.vtk");
    let mean = read_mesh_with(&mean_path, &ReadLimits::default())?;
    let n = mean.mesh.n_vertices();
    let mut maps: Vec<Value> = Vec::new();
    let mut contrasts: Vec<String> = Vec::new();
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    entries.sort();
    let mut first_signed: Option<(Mesh, Vec<f64>)> = None;
    for sub in entries {
        let name = sub
            .file_name()
            .and_then(|s| s.to_str())
            .unwrap_or("")
            .to_string();
        for response in ["normal", "vector"] {
            let p = sub.join(format!("{response}.vtk"));
            if !p.is_file() {
                continue;
            }
            let f = read_mesh_with(&p, &ReadLimits::default())?;
            if f.mesh.n_vertices() != n {
                continue;
            }
            if !contrasts.contains(&name) {
                contrasts.push(name.clone());
            }
            for (a, v) in &f.point_data.scalars {
                let signed = signed_map(a, response) || v.iter().any(|x| *x < 0.0);
                let kind = if signed { "diverging" } else { "sequential" };
                maps.push(scalar_map(
                    &format!("{name}/{response}/{a}"),
                    &format!("{name} · {response} · {a}"),
                    "mean",
                    v,
                    kind,
                    "",
                ));
                if first_signed.is_none() && a == "mlog10p_tfce_fwe" {
                    first_signed = Some((f.mesh.clone(), v.clone()));
                }
            }
        }
    }
    for (a, v) in &mean.point_data.scalars {
        let signed = v.iter().any(|x| *x < 0.0);
        maps.push(scalar_map(
            &format!("mean/{a}"),
            &format!("mean · {a}"),
            "mean",
            v,
            if signed { "diverging" } else { "sequential" },
            "",
        ));
    }
    // Modes.
    let mut modes: Vec<Value> = Vec::new();
    let mut mode_mesh = None;
    let modes_path = dir.join("ssm").join("modes.vtk");
    if modes_path.is_file() {
        let f = read_mesh_with(&modes_path, &ReadLimits::default())?;
        let mut vs: Vec<(usize, &Vec<glam::DVec3>)> = f
            .point_data
            .vectors
            .iter()
            .filter_map(|(k, v)| {
                k.strip_prefix("mode_")
                    .and_then(|s| s.parse().ok())
                    .map(|i: usize| (i, v))
            })
            .collect();
        vs.sort_by_key(|x| x.0);
        for (k, v) in vs {
            modes.push(json!({"mode": k, "vectors": positions_f32(v)}));
        }
        mode_mesh =
            Some(json!({"positions": positions_f32(f.mesh.positions()), "faces": "shared"}));
    }
    let variances = dir.join("ssm").join("variances.csv");
    let measures = dir.join("ssm").join("measures.csv");
    let mut body = String::new();
    let _ = writeln!(
        body,
        "<h1>lapshape statistics: {}</h1>",
        escape(&dir.display().to_string())
    );
    let _ = writeln!(
        body,
        "<p class=\"summary\">mean shape of {n} vertices · contrasts: {}</p>",
        escape(&contrasts.join(", "))
    );
    body.push_str(
        "<h2>Maps on the mean shape</h2><div class=\"viewer\"><canvas id=\"view\"></canvas>",
    );
    let (mesh_for_png, values) = first_signed.unwrap_or_else(|| (mean.mesh.clone(), vec![0.0; n]));
    let png = thumbnail(
        &mesh_for_png,
        &values,
        &ColorScale::for_values(&values, true),
        &View::ANTERIOR,
        360,
    )?;
    let _ = write!(body, "<img class=\"fallback\" alt=\"mean shape coloured by the first TFCE map (static rendering)\" src=\"data:image/png;base64,{}\">", base64(&png));
    body.push_str("<div id=\"controls\" class=\"controls\"></div><div id=\"legend\" class=\"legend\"></div></div>\n");
    body.push_str("<p id=\"nowebgl\" class=\"note hidden\">WebGL is not available in this browser: the static rendering shows the first contrast's signed −log10 TFCE family-wise p (blue–white–red).</p>\n");
    if !modes.is_empty() {
        body.push_str("<h2>Shape modes</h2><div class=\"viewer\"><canvas id=\"modes\"></canvas><div id=\"mode-controls\" class=\"controls\"></div></div>\n");
    }
    body.push_str("<h2>Shape model</h2><div class=\"plots\">");
    if variances.is_file() {
        let c = read_csv(&variances)?;
        body.push_str(&line_plot(
            "variance explained (scree)",
            "mode",
            col(&c, "mode"),
            col(&c, "fraction"),
        ));
        body.push_str(&line_plot(
            "cumulative fraction",
            "mode",
            col(&c, "mode"),
            col(&c, "cumulative_fraction"),
        ));
    }
    if measures.is_file() {
        let c = read_csv(&measures)?;
        let m = col(&c, "modes");
        body.push_str(&line_plot(
            "compactness (fraction)",
            "modes",
            m,
            col(&c, "compactness_fraction"),
        ));
        body.push_str(&line_plot(
            "generalization, mm",
            "modes",
            m,
            col(&c, "generalization_mm"),
        ));
        body.push_str(&line_plot(
            "specificity, mm",
            "modes",
            m,
            col(&c, "specificity_mm"),
        ));
    }
    body.push_str("</div>\n<pre id=\"selftest\" class=\"hidden\"></pre>\n");
    let data = json!({
        "kind": "stats", "luts": luts(),
        "buffers": {"shared": faces_u32(mean.mesh.faces())},
        "layers": [{"key": "mean", "label": "mean shape", "positions": positions_f32(mean.mesh.positions()), "faces": "shared", "colour": [200, 200, 200], "visible": true, "opacity": 1.0}],
        "maps": maps, "defaultMap": maps.iter().map(|m| m["key"].as_str().unwrap_or("")).find(|k| k.ends_with("/mlog10p_tfce_fwe")).unwrap_or(""),
        "modeMesh": mode_mesh, "modes": modes,
    });
    let html = page("lapshape statistics", &body, &data, &Scripts::Inline);
    let index = out.join("index.html");
    write_file(&index, html.as_bytes())?;
    Ok(Written {
        kind: "stats",
        index: index.clone(),
        files: vec![index],
        notes: vec![],
    })
}
