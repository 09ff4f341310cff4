//! lapshape-figures: figures written as PNG and SVG with no system fonts or image libraries.
pub mod plot;
