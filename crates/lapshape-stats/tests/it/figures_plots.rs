//! The study's figures: files, sizes and the colours at known places.

use std::path::PathBuf;

use glam::DVec3;
use lapshape::shapes::icosphere::icosphere;
use lapshape_figures::colormap::{ColorMap, Rgb, BELOW_THRESHOLD, NAN_COLOUR};
use lapshape_figures::render::{front_faces, RgbImage, Surface, View};
use lapshape_stats::figures::{
    mode_shapes, mode_shapes_layout, model_measures, normal_displacement, scree, statistic_map,
    statistic_map_layout, MeasureRow, MAP_VIEWS, MODE_VIEWS,
};

fn read_png(p: &PathBuf) -> RgbImage {
    RgbImage::from_png(&std::fs::read(p).unwrap()).unwrap()
}

fn close(a: Rgb, b: Rgb, tol: i32) -> bool {
    (0..3).all(|c| (a[c] as i32 - b[c] as i32).abs() <= tol)
}

fn sphere() -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let m = icosphere(3, 10.0, DVec3::new(2.0, -1.0, 30.0));
    (m.positions().to_vec(), m.faces().to_vec())
}

#[test]
fn scree_bars_are_proportional_to_the_variances() {
    let dir = tempfile::tempdir().unwrap();
    let files = scree(&dir.path().join("scree"), &[6.0, 3.0, 1.0]).unwrap();
    assert_eq!(
        files,
        vec![dir.path().join("scree.svg"), dir.path().join("scree.png")]
    );
    let svg = std::fs::read_to_string(&files[0]).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("cumulative") && svg.contains("per mode"));
    let img = read_png(&files[1]);
    assert_eq!((img.width, img.height), (800, 500));
    // Bars: the first palette colour at 80 % opacity over white, (76, 146, 195).
    let bar = |c: Rgb| close(c, [76, 146, 195], 8);
    let cols: Vec<usize> = (0..img.width)
        .map(|x| {
            (0..img.height)
                .filter(|&y| bar(img.pixel(x, y).unwrap()))
                .count()
        })
        .collect();
    // Runs of columns holding bar pixels (a grid line across a bar leaves a gap of a pixel or
    // two; the legend's swatch is too short to count): three bars.
    let mut runs: Vec<(u32, u32)> = Vec::new();
    for x in 0..img.width {
        if cols[x as usize] > 20 {
            match runs.last_mut() {
                Some(r) if x <= r.1 + 3 => r.1 = x,
                _ => runs.push((x, x)),
            }
        }
    }
    assert_eq!(runs.len(), 3, "{runs:?}");
    // Height of each bar in its left quarter (clear of the cumulative line and its markers).
    let h: Vec<f64> = runs
        .iter()
        .map(|&(a, b)| cols[(a + (b - a) / 4) as usize] as f64)
        .collect();
    assert!((h[0] / h[1] - 2.0).abs() < 0.05, "{h:?}");
    assert!((h[0] / h[2] - 6.0).abs() < 0.4, "{h:?}");
    // Bad variances are refused and write nothing.
    for bad in [&[][..], &[1.0, -0.5], &[1.0, f64::NAN], &[0.0, 0.0]] {
        assert!(scree(&dir.path().join("bad"), bad).is_err(), "{bad:?}");
    }
    assert!(!dir.path().join("bad.png").exists() && !dir.path().join("bad.svg").exists());
    // Rounding noise below zero counts as zero.
    assert!(scree(&dir.path().join("noise"), &[2.0, -1e-15]).is_ok());
}

#[test]
fn model_measures_draw_three_panels_with_error_bars() {
    let dir = tempfile::tempdir().unwrap();
    let rows = |se: f64| -> Vec<MeasureRow> {
        (1..=6)
            .map(|m| MeasureRow {
                modes: m,
                compactness: 10.0 - 8.0 / m as f64,
                compactness_se: se,
                generalization: 2.0 / m as f64,
                generalization_se: se * 0.1,
                specificity: 1.0 + 0.1 * m as f64,
                specificity_se: se * 0.05,
            })
            .collect()
    };
    let with = model_measures(&dir.path().join("with"), &rows(1.0)).unwrap();
    let without = model_measures(&dir.path().join("without"), &rows(0.0)).unwrap();
    let svg = std::fs::read_to_string(&with[0]).unwrap();
    for t in [
        "Compactness",
        "Generalization",
        "Specificity",
        "C(M) (mm²), ± 1 SE",
        "number of modes M",
    ] {
        assert!(svg.contains(t), "{t}");
    }
    let a = read_png(&with[1]);
    let b = read_png(&without[1]);
    assert_eq!((a.width, a.height), (800, 1200));
    // The error bars add pixels of the series colour (31, 119, 180) in every panel.
    let blue = |img: &RgbImage, y0: u32, y1: u32| {
        (y0..y1)
            .flat_map(|y| (0..img.width).map(move |x| (x, y)))
            .filter(|&(x, y)| close(img.pixel(x, y).unwrap(), [31, 119, 180], 30))
            .count()
    };
    for p in 0..3 {
        let (y0, y1) = (p * 400, (p + 1) * 400);
        let (na, nb) = (blue(&a, y0, y1), blue(&b, y0, y1));
        assert!(na > nb + 60, "panel {p}: {na} vs {nb} series pixels");
    }
    assert!(model_measures(&dir.path().join("none"), &[]).is_err());
}

#[test]
fn statistic_map_colours_each_side_and_greys_below_threshold() {
    let (p, f) = sphere();
    let c = p.iter().fold(DVec3::ZERO, |a, q| a + *q) / p.len() as f64;
    // t = 5·(x − cₓ)/r: +5 on the right pole, −5 on the left; NaN on the superior cap.
    let values: Vec<f64> = p
        .iter()
        .map(|q| {
            let d = (*q - c) / 10.0;
            if d.z > 0.8 {
                f64::NAN
            } else {
                5.0 * d.x
            }
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let files =
        statistic_map(&dir.path().join("t"), &f, &p, &values, "t", true, Some(1.0)).unwrap();
    let img = read_png(&files[1]);
    let layout = statistic_map_layout();
    assert_eq!((img.width, img.height), (layout.width, layout.height));
    let centre = |name: &str| {
        let i = MAP_VIEWS.iter().position(|(n, _)| *n == name).unwrap();
        let (x, y) = layout.tiles[i].centre();
        img.pixel(x, y).unwrap()
    };
    // Seen head-on the shading factor is 1: the pole colours are the map's ends.
    let max = values
        .iter()
        .filter(|v| v.is_finite())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let right = centre("right");
    assert!(
        close(right, ColorMap::BlueWhiteRed.at(0.5 + 0.5 * 5.0 / max), 6),
        "{right:?}"
    );
    assert!(right[0] > 80 && right[2] < 60, "red: {right:?}");
    let left = centre("left");
    assert!(left[2] > 80 && left[0] < 40, "blue: {left:?}");
    // The anterior and posterior centres have x = cₓ: t = 0, below the threshold.
    assert!(
        close(centre("anterior"), BELOW_THRESHOLD, 3),
        "{:?}",
        centre("anterior")
    );
    assert!(close(centre("posterior"), BELOW_THRESHOLD, 3));
    assert!(
        close(centre("superior"), NAN_COLOUR, 3),
        "{:?}",
        centre("superior")
    );
    let svg = std::fs::read_to_string(&files[0]).unwrap();
    assert!(svg.contains("t (grey: |value| &lt; 1)") || svg.contains("t (grey: |value| < 1)"));
    let colours = vec![[0, 0, 0]; p.len()];
    let s = Surface::new(&p, &f, &colours).unwrap();
    let fronts: usize = MAP_VIEWS
        .iter()
        .map(|(_, v)| front_faces(&s, v).unwrap().len())
        .sum();
    assert_eq!(svg.matches("<polygon ").count(), fronts);
    // Same inputs, same bytes.
    let again = statistic_map(
        &dir.path().join("t2"),
        &f,
        &p,
        &values,
        "t",
        true,
        Some(1.0),
    )
    .unwrap();
    for (a, b) in files.iter().zip(&again) {
        assert_eq!(std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    }
    // −log10 p, sequential: the high end (yellow) where p is smallest.
    let mlp: Vec<f64> = p
        .iter()
        .map(|q| 3.0 * ((q.x - c.x) / 10.0).max(0.0))
        .collect();
    let seq = statistic_map(&dir.path().join("p"), &f, &p, &mlp, "−log10 p", false, None).unwrap();
    let img = read_png(&seq[1]);
    let i = MAP_VIEWS.iter().position(|(n, _)| *n == "right").unwrap();
    let (x, y) = layout.tiles[i].centre();
    assert!(close(
        img.pixel(x, y).unwrap(),
        ColorMap::Viridis.at(1.0),
        8
    ));
    let i = MAP_VIEWS.iter().position(|(n, _)| *n == "left").unwrap();
    let (x, y) = layout.tiles[i].centre();
    assert!(close(
        img.pixel(x, y).unwrap(),
        ColorMap::Viridis.at(0.0),
        8
    ));
    // Bad inputs.
    assert!(statistic_map(&dir.path().join("b"), &f, &p, &values[1..], "t", true, None).is_err());
    assert!(statistic_map(
        &dir.path().join("b"),
        &f,
        &p,
        &values,
        "t",
        true,
        Some(f64::NAN)
    )
    .is_err());
    let mut bad = f.clone();
    bad[0][0] = 10_000;
    assert!(statistic_map(&dir.path().join("b"), &bad, &p, &values, "t", true, None).is_err());
    assert!(!dir.path().join("b.png").exists());
}

#[test]
fn mode_shapes_colour_outward_red_inward_blue_and_the_mean_white() {
    let (mean, f) = sphere();
    let c = mean.iter().fold(DVec3::ZERO, |a, q| a + *q) / mean.len() as f64;
    // Mode 1: inflation by 1 mm along the radius (normal displacement ±1 everywhere).
    let radial =
        |s: f64| -> Vec<DVec3> { mean.iter().map(|q| *q + s * (*q - c).normalize()).collect() };
    // Mode 2: a 1 mm shift along +x (normal displacement ±nₓ: largest at the right pole).
    let shift =
        |s: f64| -> Vec<DVec3> { mean.iter().map(|q| *q + DVec3::new(s, 0.0, 0.0)).collect() };
    let d = normal_displacement(&f, &mean, &radial(1.0)).unwrap();
    assert!(
        d.iter().all(|v| (v - 1.0).abs() < 0.01),
        "radial displacement ±1"
    );
    let modes = vec![(radial(-1.0), radial(1.0)), (shift(-1.0), shift(1.0))];
    let dir = tempfile::tempdir().unwrap();
    let files = mode_shapes(&dir.path().join("modes"), &f, &mean, &modes, 2.0).unwrap();
    let img = read_png(&files[1]);
    let layout = mode_shapes_layout(2, MODE_VIEWS.len()).unwrap();
    assert_eq!((img.width, img.height), (layout.width, layout.height));
    let tile = |mode: usize, view: &str, which: usize| {
        let v = MODE_VIEWS.iter().position(|(n, _)| *n == view).unwrap();
        let (x, y) = layout.tiles[mode * 3 * MODE_VIEWS.len() + v * 3 + which].centre();
        img.pixel(x, y).unwrap()
    };
    let red = ColorMap::BlueWhiteRed.at(1.0);
    let blue = ColorMap::BlueWhiteRed.at(0.0);
    let white = ColorMap::BlueWhiteRed.at(0.5);
    for view in ["anterior", "right"] {
        assert!(
            close(tile(0, view, 0), blue, 8),
            "{view} −kσ {:?}",
            tile(0, view, 0)
        );
        assert!(
            close(tile(0, view, 1), white, 3),
            "{view} mean {:?}",
            tile(0, view, 1)
        );
        assert!(
            close(tile(0, view, 2), red, 8),
            "{view} +kσ {:?}",
            tile(0, view, 2)
        );
    }
    // The shift: seen from the right the pole moves outward (+kσ red). Seen from the front,
    // the tiles share the framing of all shapes, so the centre pixel of the shifted sphere is
    // 1 mm off its front pole, away from the shift: d = ±1 · n_x = −0.1 of the ±1 range at
    // both ±kσ, t ≈ 0.45.
    assert!(
        close(tile(1, "right", 2), red, 12),
        "{:?}",
        tile(1, "right", 2)
    );
    assert!(
        close(tile(1, "right", 0), blue, 12),
        "{:?}",
        tile(1, "right", 0)
    );
    let near_white = ColorMap::BlueWhiteRed.at(0.45);
    assert!(
        close(tile(1, "anterior", 2), near_white, 8),
        "{:?}",
        tile(1, "anterior", 2)
    );
    assert!(
        close(tile(1, "anterior", 0), near_white, 8),
        "{:?}",
        tile(1, "anterior", 0)
    );
    let svg = std::fs::read_to_string(&files[0]).unwrap();
    for t in [
        "mode 1 −2σ (anterior)",
        "mode 2 +2σ (right)",
        "normal displacement",
    ] {
        assert!(svg.contains(t), "{t}");
    }
    // Bad inputs.
    let short = vec![(mean[1..].to_vec(), mean.clone())];
    assert!(mode_shapes(&dir.path().join("b"), &f, &mean, &short, 2.0).is_err());
    assert!(mode_shapes(&dir.path().join("b"), &f, &mean, &modes, 0.0).is_err());
    assert!(mode_shapes(&dir.path().join("b"), &f, &mean, &[], 2.0).is_err());
    assert!(!dir.path().join("b.png").exists());
    let _ = View::RIGHT;
}
