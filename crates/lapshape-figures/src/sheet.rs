//! A figure of rendered views: tiles in a grid, each with a title, under an optional sheet title,
//! above an optional horizontal colour bar with ticks and a label. Written as PNG (the tiles
//! rasterised by [`render_raster`]) and SVG (the tiles as polygons by [`svg_polygons`]); the
//! text, the colour bar and the layout are drawn by the same plotters code for both, with the
//! embedded font of [`crate::plot`].
//!
//! All tiles share one [`Framing`] (by default the sphere enclosing every tile's mesh), so that
//! shapes drawn side by side are at one scale and centred alike.

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use lapshape::error::{Error, Result};
use lapshape::io::write_atomic;

use crate::colormap::ColorScale;
use crate::plot::{ensure_font, plot_err, FAMILY};
use crate::render::{
    render_raster, svg_polygons, Framing, RenderOptions, RgbImage, Surface, View, SVG_POLYGON_GROUP,
};

/// One rendered view of a coloured mesh, with its title.
#[derive(Debug, Clone)]
pub struct Tile<'a> {
    /// Drawn above the tile (may be empty).
    pub title: String,
    /// The mesh and its vertex colours.
    pub surface: Surface<'a>,
    /// The camera.
    pub view: View,
}

/// A horizontal colour bar: the scale's colours from its min to its max, ticks, a label.
#[derive(Debug, Clone)]
pub struct ColourBar {
    /// The scale the tiles were coloured with (its threshold greys the bar's band too).
    pub scale: ColorScale,
    /// Drawn under the ticks (what the colours mean, with units).
    pub label: String,
}

/// A grid of rendered views.
#[derive(Debug, Clone)]
pub struct Sheet<'a> {
    /// Drawn above the grid (none when empty).
    pub title: String,
    /// Tiles per row (≥ 1); tiles fill the rows left to right, top to bottom.
    pub columns: usize,
    /// Side of each square tile, pixels (16–2000).
    pub tile_size: u32,
    /// The views.
    pub tiles: Vec<Tile<'a>>,
    /// Colour bar under the grid (none when `None`).
    pub colour_bar: Option<ColourBar>,
    /// Camera sphere shared by the tiles; `None`: the sphere enclosing every tile's mesh.
    pub framing: Option<Framing>,
    /// Shading, margin, background and supersampling of the tiles (their width and height are
    /// the tile size).
    pub render: RenderOptions,
}

impl<'a> Sheet<'a> {
    /// An empty sheet with `columns` tiles of `tile_size` px per row, default rendering, no
    /// colour bar.
    pub fn new(title: impl Into<String>, columns: usize, tile_size: u32) -> Self {
        Sheet {
            title: title.into(),
            columns,
            tile_size,
            tiles: Vec::new(),
            colour_bar: None,
            framing: None,
            render: RenderOptions::default(),
        }
    }

    /// Where everything goes.
    pub fn layout(&self) -> Result<Layout> {
        Layout::new(
            self.tiles.len(),
            self.columns,
            self.tile_size,
            !self.title.is_empty(),
            self.colour_bar.is_some(),
        )
    }

    fn framing(&self) -> Framing {
        self.framing.unwrap_or_else(|| {
            let all: Vec<&[_]> = self.tiles.iter().map(|t| t.surface.positions()).collect();
            Framing::enclosing(&all)
        })
    }

    fn tile_options(&self) -> RenderOptions {
        RenderOptions {
            width: self.tile_size,
            height: self.tile_size,
            ..self.render
        }
    }
}

/// A rectangle in pixels, from the top-left corner.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rect {
    /// Left edge.
    pub x: u32,
    /// Top edge.
    pub y: u32,
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

impl Rect {
    /// The pixel at the centre.
    pub fn centre(&self) -> (u32, u32) {
        (self.x + self.width / 2, self.y + self.height / 2)
    }
}

const MARGIN: u32 = 12;
const GAP: u32 = 10;
const TITLE_BAND: u32 = 34;
const TILE_TITLE_BAND: u32 = 22;
const BAR_HEIGHT: u32 = 16;
const BAR_MAX_WIDTH: u32 = 480;
const BAR_MIN_WIDTH: u32 = 240;
/// Space under the bar: ticks, their labels and the bar's label.
const BAR_BELOW: u32 = 58;

/// The geometry of a sheet: its size, the tiles' squares and the colour bar.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// The square of each tile, in tile order (its title is in the band just above it).
    pub tiles: Vec<Rect>,
    /// The colour bar's rectangle.
    pub colour_bar: Option<Rect>,
}

impl Layout {
    /// The layout of `n` tiles of `tile` px, `columns` per row, with or without a title band and
    /// a colour bar. Sheets are at most 8000 px per side.
    pub fn new(n: usize, columns: usize, tile: u32, title: bool, bar: bool) -> Result<Layout> {
        if n == 0 {
            return Err(Error::invalid_input("a sheet needs at least one tile"));
        }
        if columns == 0 {
            return Err(Error::invalid_input("a sheet needs at least one column"));
        }
        if !(16..=2000).contains(&tile) {
            return Err(Error::invalid_input(format!(
                "tile size {tile} px is out of range (16–2000 px)"
            )));
        }
        let cols = columns.min(n) as u64;
        let rows = n.div_ceil(columns) as u64;
        let (t, g, m) = (tile as u64, GAP as u64, MARGIN as u64);
        let grid_w = cols * t + (cols - 1) * g;
        let bar_need = if bar { BAR_MIN_WIDTH as u64 + 60 } else { 0 };
        let width = (2 * m + grid_w).max(bar_need);
        let top = m + if title { TITLE_BAND as u64 } else { 0 };
        let row_h = TILE_TITLE_BAND as u64 + t + g;
        let grid_bottom = top + rows * row_h - g;
        let height = if bar {
            grid_bottom + 18 + BAR_HEIGHT as u64 + BAR_BELOW as u64 + m
        } else {
            grid_bottom + m
        };
        if width > 8000 || height > 8000 {
            return Err(Error::invalid_input(format!(
                "a sheet of {n} tiles of {tile} px in {columns} columns would be {width}×{height} px; \
                 at most 8000 px per side: use smaller tiles or fewer tiles"
            )));
        }
        let x_start = (width - grid_w) / 2;
        let tiles = (0..n as u64)
            .map(|i| Rect {
                x: (x_start + (i % cols) * (t + g)) as u32,
                y: (top + (i / cols) * row_h + TILE_TITLE_BAND as u64) as u32,
                width: tile,
                height: tile,
            })
            .collect();
        let colour_bar = bar.then(|| {
            let w = (width - 2 * m - 40).clamp(BAR_MIN_WIDTH as u64, BAR_MAX_WIDTH as u64);
            Rect {
                x: ((width - w) / 2) as u32,
                y: (grid_bottom + 18) as u32,
                width: w as u32,
                height: BAR_HEIGHT,
            }
        });
        Ok(Layout {
            width: width as u32,
            height: height as u32,
            tiles,
            colour_bar,
        })
    }
}

/// Tick positions of an axis from `lo` to `hi`: the multiples in [lo, hi] of the smallest "nice"
/// step (1, 2, 2.5 or 5 × 10^k) that gives at most `target` + 1 ticks; the one value when the
/// range is empty. Returns the ticks and the number of decimals that prints them exactly.
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, usize) {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        let v = if lo.is_finite() { lo } else { 0.0 };
        return (vec![v], decimals_for(v.abs().max(1e-12) / 10.0));
    }
    let target = target.max(1);
    let mag = 10f64.powf(((hi - lo) / target as f64).log10().floor() - 1.0);
    let span = |step: f64| {
        (
            (lo / step - 1e-9).ceil() as i64,
            (hi / step + 1e-9).floor() as i64,
        )
    };
    let step = (0..4)
        .flat_map(|k| [1.0, 2.0, 2.5, 5.0].map(|m| m * mag * 10f64.powi(k)))
        .find(|&s| {
            let (a, b) = span(s);
            b - a <= target as i64 // b − a + 1 ticks, at most target + 1
        })
        .unwrap_or(mag * 1e4);
    let (first, last) = span(step);
    let ticks = (first..=last)
        .map(|k| {
            let v = k as f64 * step;
            if v.abs() < step * 1e-9 {
                0.0
            } else {
                v
            }
        })
        .collect();
    (ticks, decimals_for(step))
}

/// Decimals needed to print multiples of `step` (1, 2, 2.5 or 5 × 10^k).
fn decimals_for(step: f64) -> usize {
    let mut d = 0usize;
    while d < 12
        && ((step * 10f64.powi(d as i32)).round() - step * 10f64.powi(d as i32)).abs() > 1e-6
    {
        d += 1;
    }
    d
}

/// Format a tick value with `decimals` decimals, with a real minus sign.
fn tick_label(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    match s.strip_prefix('-') {
        Some(rest) if rest.chars().any(|c| c.is_ascii_digit() && c != '0') => format!("−{rest}"),
        Some(rest) => rest.to_string(),
        None => s,
    }
}

fn draw_chrome<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    sheet: &Sheet,
    layout: &Layout,
) -> Result<()> {
    let centred = Pos::new(HPos::Center, VPos::Top);
    if !sheet.title.is_empty() {
        let style = TextStyle::from((FAMILY, 20).into_font()).pos(centred);
        root.draw_text(
            &sheet.title,
            &style,
            ((layout.width / 2) as i32, MARGIN as i32 + 4),
        )
        .map_err(plot_err)?;
    }
    let small = TextStyle::from((FAMILY, 15).into_font()).pos(centred);
    for (tile, rect) in sheet.tiles.iter().zip(&layout.tiles) {
        if tile.title.is_empty() {
            continue;
        }
        let x = (rect.x + rect.width / 2) as i32;
        let y = (rect.y - TILE_TITLE_BAND + 3) as i32;
        root.draw_text(&tile.title, &small, (x, y))
            .map_err(plot_err)?;
    }
    if let (Some(bar), Some(r)) = (&sheet.colour_bar, layout.colour_bar) {
        let s = &bar.scale;
        let (x0, y0) = (r.x as i32, r.y as i32);
        let (w, h) = (r.width as i32, r.height as i32);
        for i in 0..w {
            let v = s.min + (i as f64 + 0.5) / w as f64 * (s.max - s.min);
            let [cr, cg, cb] = s.colour(v);
            root.draw(&Rectangle::new(
                [(x0 + i, y0), (x0 + i + 1, y0 + h)],
                RGBColor(cr, cg, cb).filled(),
            ))
            .map_err(plot_err)?;
        }
        root.draw(&Rectangle::new(
            [(x0, y0), (x0 + w, y0 + h)],
            BLACK.stroke_width(1),
        ))
        .map_err(plot_err)?;
        let (ticks, decimals) = nice_ticks(s.min, s.max, 6);
        let labels = TextStyle::from((FAMILY, 13).into_font()).pos(centred);
        for t in ticks {
            let x = if s.max > s.min {
                x0 + ((t - s.min) / (s.max - s.min) * w as f64).round() as i32
            } else {
                x0 + w / 2
            };
            root.draw(&PathElement::new(
                vec![(x, y0 + h), (x, y0 + h + 5)],
                BLACK.stroke_width(1),
            ))
            .map_err(plot_err)?;
            root.draw_text(&tick_label(t, decimals), &labels, (x, y0 + h + 7))
                .map_err(plot_err)?;
        }
        if !bar.label.is_empty() {
            let style = TextStyle::from((FAMILY, 15).into_font()).pos(centred);
            root.draw_text(&bar.label, &style, (x0 + w / 2, y0 + h + 30))
                .map_err(plot_err)?;
        }
    }
    Ok(())
}

/// Draw the sheet: the SVG document and the raster image.
pub fn render_sheet(sheet: &Sheet) -> Result<(String, RgbImage)> {
    let layout = sheet.layout()?;
    ensure_font()?;
    let framing = sheet.framing();
    let opts = sheet.tile_options();
    let bg = opts.background;
    // Raster: the tiles first, then the text and colour bar over the buffer.
    let mut img = RgbImage::filled(layout.width, layout.height, bg);
    for (tile, rect) in sheet.tiles.iter().zip(&layout.tiles) {
        let t = render_raster(&tile.surface, &tile.view, &framing, &opts)?;
        img.blit(&t, rect.x, rect.y);
    }
    {
        let root = BitMapBackend::with_buffer(&mut img.data, (layout.width, layout.height))
            .into_drawing_area();
        draw_chrome(&root, sheet, &layout)?;
        root.present().map_err(plot_err)?;
    }
    // Vector: background, text and colour bar by plotters, then one group of polygons per tile.
    let mut svg = String::new();
    {
        let root =
            SVGBackend::with_string(&mut svg, (layout.width, layout.height)).into_drawing_area();
        root.fill(&RGBColor(bg[0], bg[1], bg[2]))
            .map_err(plot_err)?;
        draw_chrome(&root, sheet, &layout)?;
        root.present().map_err(plot_err)?;
    }
    let end = svg
        .rfind("</svg>")
        .ok_or_else(|| Error::invalid_input("the SVG backend wrote no closing tag"))?;
    let mut body = String::new();
    for (tile, rect) in sheet.tiles.iter().zip(&layout.tiles) {
        body.push_str(&format!("<g {SVG_POLYGON_GROUP}>\n"));
        body.push_str(&svg_polygons(
            &tile.surface,
            &tile.view,
            &framing,
            &opts,
            rect.x as f64,
            rect.y as f64,
        )?);
        body.push_str("</g>\n");
    }
    svg.insert_str(end, &body);
    Ok((svg, img))
}

/// Draw the sheet into `<stem>.svg` and `<stem>.png` (each written atomically: a temporary file
/// renamed into place). Returns the two paths, SVG first.
pub fn write_sheet(sheet: &Sheet, stem: &Path) -> Result<Vec<PathBuf>> {
    let (svg, img) = render_sheet(sheet)?;
    let png = img.to_png()?;
    let svg_path = stem.with_extension("svg");
    let png_path = stem.with_extension("png");
    write_atomic(&svg_path, |w| {
        w.write_all(svg.as_bytes())
            .map_err(|e| Error::io(&svg_path, e))
    })?;
    write_atomic(&png_path, |w| {
        w.write_all(&png).map_err(|e| Error::io(&png_path, e))
    })?;
    Ok(vec![svg_path, png_path])
}

#[cfg(test)]
mod tests;
