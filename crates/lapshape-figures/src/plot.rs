//! Small figure helpers on [plotters]: line plots with markers and dashed vertical lines, bars,
//! error bars, and histograms drawn as density outlines, written as SVG and PNG.
//!
//! Text is rendered with an embedded DejaVu Sans (assets/DejaVuSans.ttf, Bitstream Vera licence,
//! see assets/DejaVuSans.LICENSE.txt) through plotters' pure-Rust `ab_glyph` font backend, so PNG
//! output needs no system fonts. PNG files are encoded here (zlib via flate2, CRC-32 from flate2),
//! so no image crate is needed either.
//!
//! A figure is one or more [`Panel`]s stacked vertically (Fig. 2 shows α and the mean vertex
//! displacement one above the other, sharing the iteration axis).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use plotters::style::FontStyle;

use lapshape::error::{Error, ErrorKind, Result};
use lapshape::io::write_atomic;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");
pub(crate) const FAMILY: &str = "sans-serif";

/// Register the embedded font once; every drawing function calls this first.
pub(crate) fn ensure_font() -> Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok()
            && plotters::style::register_font(FAMILY, FontStyle::Bold, FONT).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(Error::new(
            ErrorKind::Numerical,
            "the embedded plot font could not be parsed",
        ))
    }
}

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeriesStyle {
    /// A polyline through the points.
    Line,
    /// A polyline with a circle marker at every point.
    LineMarkers,
    /// Markers only.
    Markers,
    /// Filled bars from 0 to y, 0.8 of the smallest spacing of the x values wide.
    Bars,
}

/// One named data series of a panel.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend entry.
    pub label: String,
    /// (x, y) points in drawing order.
    pub points: Vec<(f64, f64)>,
    /// Line, markers or both.
    pub style: SeriesStyle,
}

impl Series {
    /// A series drawn as a polyline.
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series {
            label: label.into(),
            points,
            style: SeriesStyle::Line,
        }
    }
}

/// One plot area: title, axis labels, series, and dashed vertical marker lines.
#[derive(Debug, Clone, Default)]
pub struct Panel {
    /// Title drawn above the plot area.
    pub title: String,
    /// Label of the horizontal axis.
    pub x_label: String,
    /// Label of the vertical axis.
    pub y_label: String,
    /// The data.
    pub series: Vec<Series>,
    /// x positions of dashed vertical lines (e.g. the iterations where α changes).
    pub vlines: Vec<f64>,
    /// Legend entry for the vertical lines (none when empty).
    pub vline_label: String,
    /// Fixed y range; derived from the data (with 5 % padding) when `None`.
    pub y_range: Option<(f64, f64)>,
    /// The y values are counts: tick labels are whole numbers ("25", not "25.0").
    pub integer_y: bool,
    /// The x values are whole numbers (e.g. a number of modes): only whole ticks are labelled,
    /// and the x range reaches half a step beyond the end points.
    pub integer_x: bool,
    /// Vertical error bars on the points of some series.
    pub error_bars: Vec<ErrorBars>,
}

/// Error bars y ± e on the points of one series, in its colour, with caps.
#[derive(Debug, Clone, Default)]
pub struct ErrorBars {
    /// Index of the series in [`Panel::series`].
    pub series: usize,
    /// Half-length e of the bar at each point of the series (non-finite: no bar).
    pub half_widths: Vec<f64>,
}

/// Half the smallest spacing between distinct x values of `points` (0.5 for fewer than two).
fn half_spacing(points: &[(f64, f64)]) -> f64 {
    let mut xs: Vec<f64> = points
        .iter()
        .map(|p| p.0)
        .filter(|x| x.is_finite())
        .collect();
    xs.sort_by(f64::total_cmp);
    let d = xs
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|&d| d > 0.0)
        .fold(f64::INFINITY, f64::min);
    if d.is_finite() {
        0.5 * d
    } else {
        0.5
    }
}

/// The outline of a histogram as a step polyline, normalised to a density (area 1) when `density`
/// is set, else raw counts. Values outside `range` are ignored; `bins` ≥ 1.
pub fn histogram_outline(
    values: &[f64],
    bins: usize,
    range: (f64, f64),
    density: bool,
) -> Vec<(f64, f64)> {
    let bins = bins.max(1);
    let (lo, hi) = range;
    let width = if hi > lo {
        (hi - lo) / bins as f64
    } else {
        1.0
    };
    let mut counts = vec![0usize; bins];
    let mut n = 0usize;
    for &v in values {
        if !v.is_finite() || v < lo || v > hi {
            continue;
        }
        let b = (((v - lo) / width) as usize).min(bins - 1);
        counts[b] += 1;
        n += 1;
    }
    let scale = if density && n > 0 {
        1.0 / (n as f64 * width)
    } else {
        1.0
    };
    let mut pts = Vec::with_capacity(2 * bins + 2);
    pts.push((lo, 0.0));
    for (b, &c) in counts.iter().enumerate() {
        let y = c as f64 * scale;
        let x0 = lo + b as f64 * width;
        pts.push((x0, y));
        pts.push((x0 + width, y));
    }
    pts.push((lo + bins as f64 * width, 0.0));
    pts
}

fn palette(i: usize) -> RGBColor {
    const C: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
    ];
    C[i % C.len()]
}

fn data_range(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let mut xr = (f64::INFINITY, f64::NEG_INFINITY);
    let mut yr = (f64::INFINITY, f64::NEG_INFINITY);
    for s in &panel.series {
        for &(x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                xr = (xr.0.min(x), xr.1.max(x));
                yr = (yr.0.min(y), yr.1.max(y));
            }
        }
    }
    for &x in &panel.vlines {
        if x.is_finite() {
            xr = (xr.0.min(x), xr.1.max(x));
        }
    }
    if panel.integer_x {
        // Half a step of room at both ends, so the end points' markers and bars stay clear of
        // the axes.
        for s in &panel.series {
            for &(x, y) in &s.points {
                if x.is_finite() && y.is_finite() {
                    xr = (xr.0.min(x - 0.5), xr.1.max(x + 0.5));
                }
            }
        }
    }
    for s in panel.series.iter().filter(|s| s.style == SeriesStyle::Bars) {
        let hw = 0.8 * half_spacing(&s.points);
        for &(x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                xr = (xr.0.min(x - hw), xr.1.max(x + hw));
                yr = (yr.0.min(0.0), yr.1.max(0.0));
            }
        }
    }
    for eb in &panel.error_bars {
        let Some(s) = panel.series.get(eb.series) else {
            continue;
        };
        for (&(x, y), &e) in s.points.iter().zip(&eb.half_widths) {
            if x.is_finite() && y.is_finite() && e.is_finite() {
                yr = (yr.0.min(y - e.abs()), yr.1.max(y + e.abs()));
            }
        }
    }
    let fix = |r: (f64, f64), pad: f64| {
        if !r.0.is_finite() {
            return (0.0, 1.0);
        }
        let span = r.1 - r.0;
        if span <= 0.0 {
            let d = if r.0 == 0.0 { 1.0 } else { r.0.abs() * 0.1 };
            (r.0 - d, r.1 + d)
        } else {
            (r.0 - pad * span, r.1 + pad * span)
        }
    };
    // A little room on both sides so a bar or step at the end of the range is not cut by the axis.
    let xr = fix(xr, 0.02);
    let yr = panel.y_range.unwrap_or_else(|| fix(yr, 0.05));
    (xr, yr)
}

pub(crate) fn plot_err<E: std::fmt::Debug>(e: E) -> Error {
    Error::new(ErrorKind::Io, format!("drawing the figure failed: {e:?}"))
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> Result<()> {
    let ((x0, x1), (y0, y1)) = data_range(panel);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FAMILY, 20))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(plot_err)?;
    let whole = |v: &f64| format!("{v:.0}");
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .label_style((FAMILY, 13))
        .axis_desc_style((FAMILY, 15))
        .light_line_style(RGBColor(235, 235, 235));
    if panel.integer_y {
        mesh.y_label_formatter(&whole);
    }
    let whole_only = |v: &f64| {
        if (v - v.round()).abs() < 1e-9 {
            format!("{v:.0}")
        } else {
            String::new()
        }
    };
    if panel.integer_x {
        mesh.x_labels(((x1 - x0).floor() as usize + 1).clamp(2, 12))
            .x_label_formatter(&whole_only);
    }
    mesh.draw().map_err(plot_err)?;
    let mut any_legend = false;
    for (i, s) in panel.series.iter().enumerate() {
        let color = palette(i);
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        let style = color.stroke_width(2);
        let has_line = matches!(s.style, SeriesStyle::Line | SeriesStyle::LineMarkers);
        if has_line {
            // Solid, dashed, dotted in turn, so overlapping lines stay apart in print too.
            let label = !s.label.is_empty();
            match i % 3 {
                0 => {
                    let a = chart
                        .draw_series(LineSeries::new(pts.clone(), style))
                        .map_err(plot_err)?;
                    if label {
                        a.label(s.label.as_str()).legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 24, y)], style)
                        });
                    }
                }
                k => {
                    let (dash, gap) = if k == 1 { (9, 5) } else { (2, 4) };
                    let a = chart
                        .draw_series(DashedLineSeries::new(pts.clone(), dash, gap, style))
                        .map_err(plot_err)?;
                    if label {
                        a.label(s.label.as_str()).legend(move |(x, y)| {
                            DashedPathElement::new(vec![(x, y), (x + 24, y)], dash, gap, style)
                        });
                    }
                }
            }
            any_legend |= label;
        }
        if s.style == SeriesStyle::Bars {
            let hw = 0.8 * half_spacing(&s.points);
            let fill = color.mix(0.8).filled();
            let a = chart
                .draw_series(
                    pts.iter()
                        .map(|&(x, y)| Rectangle::new([(x - hw, 0.0), (x + hw, y)], fill)),
                )
                .map_err(plot_err)?;
            if !s.label.is_empty() {
                a.label(s.label.as_str())
                    .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], fill));
                any_legend = true;
            }
        }
        if matches!(s.style, SeriesStyle::LineMarkers | SeriesStyle::Markers) {
            let a = chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
                .map_err(plot_err)?;
            if !has_line && !s.label.is_empty() {
                a.label(s.label.as_str())
                    .legend(move |(x, y)| Circle::new((x + 10, y), 3, color.filled()));
                any_legend = true;
            }
        }
    }
    for eb in &panel.error_bars {
        let Some(s) = panel.series.get(eb.series) else {
            continue;
        };
        let style = palette(eb.series).stroke_width(1);
        let cap = 0.3 * half_spacing(&s.points);
        let mut segs = Vec::new();
        for (&(x, y), &e) in s.points.iter().zip(&eb.half_widths) {
            if !(x.is_finite() && y.is_finite() && e.is_finite()) {
                continue;
            }
            let (lo, hi) = (y - e.abs(), y + e.abs());
            segs.push(PathElement::new(vec![(x, lo), (x, hi)], style));
            segs.push(PathElement::new(vec![(x - cap, lo), (x + cap, lo)], style));
            segs.push(PathElement::new(vec![(x - cap, hi), (x + cap, hi)], style));
        }
        chart.draw_series(segs).map_err(plot_err)?;
    }
    let grey = RGBColor(90, 90, 90);
    for (n, &x) in panel.vlines.iter().enumerate() {
        // Dashes drawn as short segments so the SVG and PNG look alike.
        let steps = 40;
        let dy = (y1 - y0) / steps as f64;
        let segs: Vec<PathElement<(f64, f64)>> = (0..steps)
            .step_by(2)
            .map(|k| {
                let ya = y0 + k as f64 * dy;
                PathElement::new(vec![(x, ya), (x, ya + dy)], grey.stroke_width(1))
            })
            .collect();
        let a = chart.draw_series(segs).map_err(plot_err)?;
        if n == 0 && !panel.vline_label.is_empty() {
            a.label(panel.vline_label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 6, y)], grey.stroke_width(1))
            });
            any_legend = true;
        }
    }
    if any_legend {
        chart
            .configure_series_labels()
            .label_font((FAMILY, 13))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(plot_err)?;
    }
    Ok(())
}

fn draw_all<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, panels: &[Panel]) -> Result<()> {
    root.fill(&WHITE).map_err(plot_err)?;
    let areas = root.split_evenly((panels.len(), 1));
    for (a, p) in areas.iter().zip(panels) {
        draw_panel(a, p)?;
    }
    root.present().map_err(plot_err)?;
    Ok(())
}

/// Render `panels` stacked vertically into `<stem>.svg` and `<stem>.png`, each `width`×`height`
/// pixels in total (800×500 per panel is legible). Returns the two paths written.
pub fn write_figure(
    panels: &[Panel],
    stem: &Path,
    width: u32,
    height: u32,
) -> Result<Vec<PathBuf>> {
    if panels.is_empty() {
        return Err(Error::invalid_input("a figure needs at least one panel"));
    }
    if width < 100 || height < 100 || width > 8000 || height > 8000 {
        return Err(Error::invalid_input(format!(
            "figure size {width}×{height} px is out of range (100–8000 px per side)"
        )));
    }
    ensure_font()?;
    let svg_path = stem.with_extension("svg");
    let png_path = stem.with_extension("png");
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        draw_all(root, panels)?;
    }
    write_atomic(&svg_path, |w| {
        w.write_all(svg.as_bytes())
            .map_err(|e| Error::io(&svg_path, e))
    })?;
    let mut rgb = vec![255u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        draw_all(root, panels)?;
    }
    let png = encode_png_rgb(&rgb, width, height)?;
    write_atomic(&png_path, |w| {
        w.write_all(&png).map_err(|e| Error::io(&png_path, e))
    })?;
    Ok(vec![svg_path, png_path])
}

/// Encode an 8-bit RGB buffer (row-major, top row first) as a PNG file (filter 0 on every row,
/// zlib-compressed IDAT).
pub fn encode_png_rgb(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    let row = width as usize * 3;
    if rgb.len() != row * height as usize {
        return Err(Error::invalid_input(format!(
            "an RGB buffer of {width}×{height} needs {} bytes, got {}",
            row * height as usize,
            rgb.len()
        )));
    }
    let mut raw = Vec::with_capacity((row + 1) * height as usize);
    for r in rgb.chunks_exact(row) {
        raw.push(0u8);
        raw.extend_from_slice(r);
    }
    let mut enc = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(&raw)
        .map_err(|e| Error::new(ErrorKind::Io, format!("PNG compression failed: {e}")))?;
    let idat = enc
        .finish()
        .map_err(|e| Error::new(ErrorKind::Io, format!("PNG compression failed: {e}")))?;
    let mut out = Vec::with_capacity(idat.len() + 64);
    out.extend_from_slice(&[0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n']);
    let mut ihdr = Vec::with_capacity(13);
    ihdr.extend_from_slice(&width.to_be_bytes());
    ihdr.extend_from_slice(&height.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]); // 8-bit, truecolour, deflate, adaptive, no interlace
    chunk(&mut out, b"IHDR", &ihdr);
    chunk(&mut out, b"IDAT", &idat);
    chunk(&mut out, b"IEND", &[]);
    Ok(out)
}

fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], data: &[u8]) {
    out.extend_from_slice(&(data.len() as u32).to_be_bytes());
    out.extend_from_slice(kind);
    out.extend_from_slice(data);
    let mut crc = flate2::Crc::new();
    crc.update(kind);
    crc.update(data);
    out.extend_from_slice(&crc.sum().to_be_bytes());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_density_integrates_to_one() {
        let v: Vec<f64> = (0..1000).map(|i| (i as f64 / 999.0).powi(2)).collect();
        let pts = histogram_outline(&v, 20, (0.0, 1.0), true);
        // area = Σ height·width over the flat steps (pairs 1..)
        let area: f64 = pts[1..pts.len() - 1]
            .chunks_exact(2)
            .map(|p| p[0].1 * (p[1].0 - p[0].0))
            .sum();
        assert!((area - 1.0).abs() < 1e-9, "area {area}");
        let counts = histogram_outline(&v, 20, (0.0, 1.0), false);
        let total: f64 = counts[1..counts.len() - 1]
            .chunks_exact(2)
            .map(|p| p[0].1)
            .sum();
        assert_eq!(total, 1000.0);
    }

    #[test]
    fn figure_writes_valid_svg_and_png_with_text() {
        let dir = tempfile::tempdir().unwrap();
        let stem = dir.path().join("fig");
        let panel = Panel {
            title: "Title".into(),
            x_label: "iteration".into(),
            y_label: "α".into(),
            series: vec![
                Series::line("a", vec![(0.0, 1.0), (1.0, 2.0), (2.0, 0.5)]),
                Series {
                    label: "b".into(),
                    points: vec![(0.0, 0.0), (2.0, 1.0)],
                    style: SeriesStyle::LineMarkers,
                },
            ],
            vlines: vec![1.0],
            vline_label: "α changes".into(),
            y_range: None,
            integer_y: false,
            ..Panel::default()
        };
        let files = write_figure(&[panel.clone(), panel], &stem, 800, 1000).unwrap();
        let svg = std::fs::read_to_string(&files[0]).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("Title") && svg.contains("α changes"));
        let png = std::fs::read(&files[1]).unwrap();
        assert_eq!(
            &png[..8],
            &[0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n']
        );
        // Decode the IDAT back and check that dark (text/axis) pixels exist but most are white.
        let idat_start = 8 + 25 + 8;
        let len = u32::from_be_bytes(png[33..37].try_into().unwrap()) as usize;
        assert_eq!(&png[37..41], b"IDAT");
        let mut dec = flate2::read::ZlibDecoder::new(&png[idat_start..idat_start + len]);
        let mut raw = Vec::new();
        std::io::Read::read_to_end(&mut dec, &mut raw).unwrap();
        assert_eq!(raw.len(), (800 * 3 + 1) * 1000);
        let dark = raw.iter().filter(|&&b| b < 80).count();
        assert!(dark > 1000 && dark < raw.len() / 4, "dark bytes {dark}");
        // The title band (top 30 rows, no axes there) has glyph pixels: text was rasterised.
        let title_dark = raw[..(800 * 3 + 1) * 30]
            .iter()
            .filter(|&&b| b < 128)
            .count();
        assert!(title_dark > 20, "title pixels {title_dark}");
    }
}
