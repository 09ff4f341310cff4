//! lapshape-figures: the figures of lapshape's experiments and shape statistics, written as PNG
//! and SVG with no system fonts or image libraries.
//!
//! - [`plot`]: line, marker, bar and error-bar panels on plotters, the embedded font, the PNG
//!   encoder.
//! - [`colormap`]: value → colour maps (a diverging blue–white–red map, viridis) with a range
//!   and a colour for missing values.
//! - [`render`]: a software renderer of triangle meshes with per-vertex colours (orthographic,
//!   Lambert shading with a headlight), as a z-buffered raster image or as SVG polygons.
//! - [`sheet`]: several rendered views in a grid with titles and a colour bar.
//!
//! Kept out of the core library (`lapshape`), so that the library and the packages built on it
//! carry no plotting or font code.

pub mod colormap;
pub mod plot;
pub mod render;
pub mod sheet;
