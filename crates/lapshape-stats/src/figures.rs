//! The figures of a study, as PNG and SVG: the scree plot and the model measures of the shape
//! model, its mode shapes, and maps of a per-vertex statistic on the mean shape.
//!
//! Every function takes plain slices, writes `<stem>.svg` and `<stem>.png` (each atomically:
//! a temporary file renamed into place; `stem` has no extension) and returns the two paths, SVG
//! first. Surfaces are drawn by `lapshape_figures::render` (orthographic, Lambert-shaded with a
//! headlight, all views of a figure at one scale) in RAS coordinates (+x right, +y anterior,
//! +z superior); colours come from `lapshape_figures::colormap`: the diverging blue–white–red
//! map (ColorBrewer RdBu) centred on 0 for signed values, viridis for non-negative ones.

use std::path::{Path, PathBuf};

use glam::DVec3;
use lapshape::error::{Error, Result};
use lapshape_figures::colormap::ColorScale;
use lapshape_figures::plot::{write_figure, ErrorBars, Panel, Series, SeriesStyle};
use lapshape_figures::render::{Surface, View};
use lapshape_figures::sheet::{write_sheet, ColourBar, Layout, Sheet, Tile};

/// The views of [`statistic_map`], in its 3 × 2 grid: right, anterior, superior over left,
/// posterior, inferior (each view above its opposite).
pub const MAP_VIEWS: [(&str, View); 6] = [
    ("right", View::RIGHT),
    ("anterior", View::ANTERIOR),
    ("superior", View::SUPERIOR),
    ("left", View::LEFT),
    ("posterior", View::POSTERIOR),
    ("inferior", View::INFERIOR),
];
/// Tile size of [`statistic_map`], pixels.
pub const MAP_TILE: u32 = 400;
/// The views of [`mode_shapes`]: anterior and right.
pub const MODE_VIEWS: [(&str, View); 2] = [("anterior", View::ANTERIOR), ("right", View::RIGHT)];
/// Largest tile size of [`mode_shapes`], pixels (smaller when many modes are drawn).
pub const MODE_TILE: u32 = 220;

/// Scree plot of the model's variances λ_1 ≥ λ_2 ≥ … : the fraction λ_m / Σλ of the total
/// variance per mode (bars) and the cumulative fraction Σ_{j≤m} λ_j / Σλ (line with markers).
/// Variances must be finite and non-negative (values down to −1e−12·max λ count as 0) with a
/// positive sum.
pub fn scree(stem: &Path, variances: &[f64]) -> Result<Vec<PathBuf>> {
    if variances.is_empty() {
        return Err(Error::invalid_input(
            "a scree plot needs at least one mode variance",
        ));
    }
    let max = variances.iter().copied().fold(0.0, f64::max);
    if let Some((m, v)) = variances
        .iter()
        .enumerate()
        .find(|(_, v)| !v.is_finite() || **v < -1e-12 * max)
    {
        return Err(Error::invalid_input(format!(
            "variance of mode {} is {v}; mode variances must be finite and non-negative",
            m + 1
        )));
    }
    let total: f64 = variances.iter().map(|v| v.max(0.0)).sum();
    if total <= 0.0 {
        return Err(Error::invalid_input(
            "every mode variance is 0 (the shapes are identical after alignment): nothing to plot",
        ));
    }
    let mut cum = 0.0;
    let mut fraction = Vec::with_capacity(variances.len());
    let mut cumulative = Vec::with_capacity(variances.len());
    for (m, v) in variances.iter().enumerate() {
        let f = v.max(0.0) / total;
        cum += f;
        fraction.push(((m + 1) as f64, f));
        cumulative.push(((m + 1) as f64, cum));
    }
    let panel = Panel {
        title: format!(
            "Scree plot: share of the total variance per mode ({} modes)",
            variances.len()
        ),
        x_label: "mode".into(),
        y_label: "fraction of the total variance".into(),
        series: vec![
            Series {
                label: "per mode".into(),
                points: fraction,
                style: SeriesStyle::Bars,
            },
            Series {
                label: "cumulative".into(),
                points: cumulative,
                style: SeriesStyle::LineMarkers,
            },
        ],
        // Room above 1 for the legend, clear of the cumulative line.
        y_range: Some((0.0, 1.2)),
        integer_x: true,
        ..Panel::default()
    };
    write_figure(&[panel], stem, 800, 500)
}

/// The model measures at one number of modes with their standard errors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasureRow {
    /// Number of modes M.
    pub modes: usize,
    /// Compactness C(M) (mm²).
    pub compactness: f64,
    /// Standard error of C(M).
    pub compactness_se: f64,
    /// Generalization G(M) (mm).
    pub generalization: f64,
    /// Standard error of G(M).
    pub generalization_se: f64,
    /// Specificity S(M) (mm).
    pub specificity: f64,
    /// Standard error of S(M).
    pub specificity_se: f64,
}

/// Compactness, generalization and specificity against the number of modes, three panels one
/// above the other, each value with a ±1 standard error bar (SE on the y axis label). Non-finite
/// values are left out.
pub fn model_measures(stem: &Path, rows: &[MeasureRow]) -> Result<Vec<PathBuf>> {
    if rows.is_empty() {
        return Err(Error::invalid_input(
            "a model-measures figure needs at least one number of modes",
        ));
    }
    let panel = |title: &str, y_label: &str, value: fn(&MeasureRow) -> (f64, f64)| {
        let (points, se): (Vec<(f64, f64)>, Vec<f64>) = rows
            .iter()
            .map(|r| {
                let (v, e) = value(r);
                ((r.modes as f64, v), e)
            })
            .unzip();
        Panel {
            title: title.into(),
            x_label: "number of modes M".into(),
            y_label: y_label.into(),
            series: vec![Series {
                label: String::new(),
                points,
                style: SeriesStyle::LineMarkers,
            }],
            error_bars: vec![ErrorBars {
                series: 0,
                half_widths: se,
            }],
            integer_x: true,
            ..Panel::default()
        }
    };
    let panels = [
        panel(
            "Compactness: variance of the first M modes",
            "C(M) (mm²), ± 1 SE",
            |r| (r.compactness, r.compactness_se),
        ),
        panel(
            "Generalization: leave-one-out reconstruction error",
            "G(M) (mm), ± 1 SE",
            |r| (r.generalization, r.generalization_se),
        ),
        panel(
            "Specificity: distance of model samples to the nearest training shape",
            "S(M) (mm), ± 1 SE",
            |r| (r.specificity, r.specificity_se),
        ),
    ];
    write_figure(&panels, stem, 800, 1200)
}

/// Check a mesh's faces against its vertex count (before normals are computed from them).
fn check_faces(faces: &[[u32; 3]], n: usize, what: &str) -> Result<()> {
    if let Some(f) = faces
        .iter()
        .position(|f| f.iter().any(|&v| v as usize >= n))
    {
        return Err(Error::invalid_input(format!(
            "face {f} of the {what} ({:?}) refers to a vertex beyond its {n} vertices",
            faces[f]
        )));
    }
    Ok(())
}

/// Signed displacement of `shape` from `mean` along the mean shape's outward vertex normals:
/// d_i = (x_i − m_i) · n_i, with n_i the normalised sum of the area vectors of the faces around
/// vertex i of the mean (positive outward). Shapes in the mean's vertex order.
pub fn normal_displacement(
    faces: &[[u32; 3]],
    mean: &[DVec3],
    shape: &[DVec3],
) -> Result<Vec<f64>> {
    if shape.len() != mean.len() {
        return Err(Error::invalid_input(format!(
            "a shape of {} vertices cannot be compared with a mean of {} vertices",
            shape.len(),
            mean.len()
        )));
    }
    check_faces(faces, mean.len(), "mean shape")?;
    let normals = lapshape::mesh::vertex_normals_of(faces, mean);
    Ok(shape
        .iter()
        .zip(mean)
        .zip(&normals)
        .map(|((x, m), n)| (*x - *m).dot(*n))
        .collect())
}

/// Format k for a title: at most two decimals, trailing zeros dropped.
fn short(k: f64) -> String {
    let s = format!("{k:.2}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// The tile size of [`mode_shapes`] for `modes` rows: [`MODE_TILE`], smaller when the sheet
/// would exceed its 8000 px.
fn mode_tile(modes: usize) -> u32 {
    let fit = 7600 / modes.max(1) as u64;
    (fit.saturating_sub(32)).min(MODE_TILE as u64) as u32
}

/// Where [`mode_shapes`] puts its tiles for `modes` modes and `views` views: row j holds mode
/// j + 1, three tiles per view (−kσ, mean, +kσ).
pub fn mode_shapes_layout(modes: usize, views: usize) -> Result<Layout> {
    Layout::new(modes * views * 3, views * 3, mode_tile(modes), true, true)
}

/// The mode shapes of a shape model: one row per mode with the shapes at −kσ, the mean and +kσ
/// from each of [`MODE_VIEWS`], coloured by their signed normal displacement from the mean
/// ([`normal_displacement`]; the mean is white), with one diverging colour bar over
/// [−max|d|, max|d|] of all drawn shapes. `modes[j]` is (mean − kσ_j w_j, mean + kσ_j w_j).
pub fn mode_shapes(
    stem: &Path,
    faces: &[[u32; 3]],
    mean: &[DVec3],
    modes: &[(Vec<DVec3>, Vec<DVec3>)],
    k: f64,
) -> Result<Vec<PathBuf>> {
    mode_shapes_from(stem, faces, mean, modes, k, &MODE_VIEWS)
}

/// [`mode_shapes`] from the given named views.
pub fn mode_shapes_from(
    stem: &Path,
    faces: &[[u32; 3]],
    mean: &[DVec3],
    modes: &[(Vec<DVec3>, Vec<DVec3>)],
    k: f64,
    views: &[(&str, View)],
) -> Result<Vec<PathBuf>> {
    if modes.is_empty() || views.is_empty() {
        return Err(Error::invalid_input(
            "a mode-shape figure needs at least one mode and one view",
        ));
    }
    if !(k.is_finite() && k > 0.0) {
        return Err(Error::invalid_input(format!(
            "mode shapes are drawn at ±kσ with k > 0, got k = {k}"
        )));
    }
    let mut disp = Vec::with_capacity(modes.len());
    for (j, (minus, plus)) in modes.iter().enumerate() {
        let d = |s: &[DVec3]| {
            normal_displacement(faces, mean, s).map_err(|e| e.prefixed(format!("mode {}", j + 1)))
        };
        disp.push((d(minus)?, d(plus)?));
    }
    let m = disp
        .iter()
        .flat_map(|(a, b)| a.iter().chain(b))
        .filter(|v| v.is_finite())
        .fold(0.0, |m: f64, v| m.max(v.abs()));
    let scale = ColorScale::diverging(m);
    let zero = vec![0.0; mean.len()];
    let colours: Vec<(Vec<_>, Vec<_>, Vec<_>)> = disp
        .iter()
        .map(|(a, b)| (scale.colours(a), scale.colours(&zero), scale.colours(b)))
        .collect();
    let ks = short(k);
    let mut sheet = Sheet::new(
        format!("Modes of variation at −{ks}σ, the mean and +{ks}σ"),
        views.len() * 3,
        mode_tile(modes.len()),
    );
    for (j, ((minus, plus), (cm, c0, cp))) in modes.iter().zip(&colours).enumerate() {
        for &(name, view) in views {
            for (what, shape, c) in [
                (format!("−{ks}σ"), minus.as_slice(), cm),
                ("mean".to_string(), mean, c0),
                (format!("+{ks}σ"), plus.as_slice(), cp),
            ] {
                sheet.tiles.push(Tile {
                    title: format!("mode {} {what} ({name})", j + 1),
                    surface: Surface::new(shape, faces, c)?,
                    view,
                });
            }
        }
    }
    sheet.colour_bar = Some(ColourBar {
        scale,
        label: "normal displacement from the mean shape (mm, + outward)".into(),
    });
    write_sheet(&sheet, stem)
}

/// Where [`statistic_map`] puts its six tiles ([`MAP_VIEWS`] order) and its colour bar.
pub fn statistic_map_layout() -> Layout {
    Layout::new(MAP_VIEWS.len(), 3, MAP_TILE, false, true).expect("a fixed, valid layout")
}

/// A per-vertex statistic on the mean shape from the six [`MAP_VIEWS`], with a labelled colour
/// bar. `symmetric`: the diverging map over [−max|v|, max|v|] (t, effects; 0 is white);
/// otherwise viridis over [min(0, min v), max(0, max v)] (−log10 p, magnitudes). With a
/// threshold t, vertices with |v| < |t| are light grey (so are the bar's values in that band);
/// NaN values are dark grey.
pub fn statistic_map(
    stem: &Path,
    faces: &[[u32; 3]],
    positions: &[DVec3],
    values: &[f64],
    label: &str,
    symmetric: bool,
    threshold: Option<f64>,
) -> Result<Vec<PathBuf>> {
    if values.len() != positions.len() {
        return Err(Error::invalid_input(format!(
            "statistic map '{label}': {} values for {} vertices; give one value per vertex",
            values.len(),
            positions.len()
        )));
    }
    let mut scale = ColorScale::for_values(values, symmetric);
    let mut bar_label = label.to_string();
    if let Some(t) = threshold {
        if !t.is_finite() {
            return Err(Error::invalid_input(format!(
                "statistic map '{label}': the threshold must be finite, got {t}"
            )));
        }
        scale = scale.with_threshold(t);
        bar_label = format!("{label} (grey: |value| < {})", short_sig(t.abs()));
    }
    let colours = scale.colours(values);
    let surface = Surface::new(positions, faces, &colours)
        .map_err(|e| e.prefixed(format!("statistic map '{label}'")))?;
    let mut sheet = Sheet::new("", 3, MAP_TILE);
    for (name, view) in MAP_VIEWS {
        sheet.tiles.push(Tile {
            title: name.to_string(),
            surface,
            view,
        });
    }
    sheet.colour_bar = Some(ColourBar {
        scale,
        label: bar_label,
    });
    write_sheet(&sheet, stem)
}

/// A threshold for a label: four significant digits, trailing zeros dropped.
fn short_sig(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let decimals = (3 - v.abs().log10().floor() as i32).clamp(0, 12) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_numbers() {
        assert_eq!(short(2.0), "2");
        assert_eq!(short(2.5), "2.5");
        assert_eq!(short(1.0 / 3.0), "0.33");
        assert_eq!(short_sig(1.3010299956639813), "1.301");
        assert_eq!(short_sig(2.5), "2.5");
        assert_eq!(short_sig(3.0), "3");
        assert_eq!(short_sig(0.001234567), "0.001235");
        assert_eq!(short_sig(12345.6), "12346");
    }

    #[test]
    fn mode_tiles_shrink_to_fit() {
        assert_eq!(mode_tile(3), MODE_TILE);
        assert!(mode_tile(40) < MODE_TILE);
        assert!(mode_shapes_layout(40, 2).unwrap().height <= 8000);
        assert!(mode_shapes_layout(5, 2).unwrap().height <= 8000);
    }
}
