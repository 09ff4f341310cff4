//! Time of the mesh renderer: a 10,242-vertex sphere (icosphere level 5) with a smooth colour
//! field, six named views at 400×400 px, raster (2×2 supersampled) and SVG, and the whole
//! six-view sheet with a colour bar written as PNG and SVG.
//!
//! `cargo run --release -p lapshape-figures --example render_bench [OUT_DIR]` prints the times
//! (best of 5 runs each, the sheet best of 3) and writes them to `docs/results/render_bench.md`,
//! which docs/figures.md quotes; with OUT_DIR it also keeps the sheet there
//! (render_bench.png/.svg).

use std::time::Instant;

#[path = "../../lapshape/tests/it/support/results.rs"]
mod results;

use glam::DVec3;
use lapshape_figures::colormap::ColorScale;
use lapshape_figures::render::{
    render_raster, svg_polygons, Framing, RenderOptions, Surface, View,
};
use lapshape_figures::sheet::{write_sheet, ColourBar, Sheet, Tile};

fn best_of<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..runs {
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    (best, out.expect("at least one run"))
}

fn main() -> lapshape::error::Result<()> {
    let mesh = lapshape::shapes::icosphere::icosphere(5, 40.0, DVec3::ZERO);
    // A bumpy surface so that the views differ: r(1 + 0.08 sin 3x sin 2y).
    let positions: Vec<DVec3> = mesh
        .positions()
        .iter()
        .map(|p| {
            let u = p.normalize();
            *p * (1.0 + 0.08 * (3.0 * u.x).sin() * (2.0 * u.y).sin() + 0.15 * u.z.max(0.0))
        })
        .collect();
    let values: Vec<f64> = positions
        .iter()
        .map(|p| (p.x / 20.0).sin() * 4.0 + p.y / 30.0)
        .collect();
    let scale = ColorScale::for_values(&values, true).with_threshold(1.0);
    let colours = scale.colours(&values);
    let surface = Surface::new(&positions, mesh.faces(), &colours)?;
    let framing = Framing::enclosing(&[&positions]);
    let opts = RenderOptions::default();
    println!(
        "mesh: {} vertices, {} faces; views: 6 at {}×{} px",
        positions.len(),
        mesh.faces().len(),
        opts.width,
        opts.height
    );
    let (raster, _) = best_of(5, || {
        View::NAMED
            .iter()
            .map(|(_, v)| render_raster(&surface, v, &framing, &opts).map(|i| i.data.len()))
            .collect::<lapshape::error::Result<Vec<_>>>()
    });
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|l| l.split_whitespace().next().map(str::to_string))
        .unwrap_or_else(|| "unknown".into());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut rows: Vec<Vec<String>> = Vec::new();
    let mut row = |step: &str, secs: f64| {
        println!("{step}: {:.0} ms", secs * 1e3);
        rows.push(vec![step.to_string(), format!("{:.0} ms", secs * 1e3)]);
    };
    row("raster, 6 views, 2 × 2 supersampled", raster);
    let (png, _) = best_of(5, || {
        View::NAMED
            .iter()
            .map(|(_, v)| render_raster(&surface, v, &framing, &opts)?.to_png())
            .collect::<lapshape::error::Result<Vec<_>>>()
    });
    row("raster + PNG encoding, 6 views", png);
    let (svg, bytes) = best_of(5, || {
        View::NAMED
            .iter()
            .map(|(_, v)| svg_polygons(&surface, v, &framing, &opts, 0.0, 0.0).map(|s| s.len()))
            .collect::<lapshape::error::Result<Vec<_>>>()
    });
    let bytes: usize = bytes?.iter().sum();
    row(
        &format!("SVG polygons, 6 views ({:.1} MB)", bytes as f64 / 1e6),
        svg,
    );
    let dir = std::env::args().nth(1).map(std::path::PathBuf::from);
    let out = dir.clone().unwrap_or_else(std::env::temp_dir);
    std::fs::create_dir_all(&out).map_err(|e| lapshape::error::Error::io(&out, e))?;
    let mut sheet = Sheet::new("A 10,242-vertex surface from six views", 3, 400);
    for (name, view) in View::NAMED {
        sheet.tiles.push(Tile {
            title: name.to_string(),
            surface,
            view,
        });
    }
    sheet.colour_bar = Some(ColourBar {
        scale,
        label: "value (|value| < 1 grey)".into(),
    });
    let stem = out.join("render_bench");
    let (whole, files) = best_of(3, || write_sheet(&sheet, &stem));
    let files = files?;
    row(
        "six-view sheet with a colour bar, PNG and SVG written",
        whole,
    );
    results::record(
        "render_bench",
        "cargo run --release -p lapshape-figures --example render_bench",
        &format!(
            "{}\n{} vertices, {} faces, 400 × 400 px per view; load average {load} on {cores} cores \
             at the start.",
            results::table(&["step", "time (best of 5; the sheet best of 3)"], &rows),
            positions.len(),
            mesh.faces().len()
        ),
        results::Mode::Write,
    );
    if dir.is_none() {
        for f in files {
            let _ = std::fs::remove_file(f);
        }
    }
    Ok(())
}
