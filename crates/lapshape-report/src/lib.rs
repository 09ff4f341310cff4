//! lapshape-report: HTML pages a person looks at, for a fit (`lapshape fit` output), a cohort
//! (`lapshape batch` output folder) and a shape-statistics run (`lapshape stats` output folder).
//!
//! Every page opens from `file://` with no network: the viewer (three.js 0.187.0, vendored in
//! `assets/` with its licence and provenance, and the report script) is inlined or, for the pages
//! of a cohort, written once beside them as classic scripts; mesh data are little-endian
//! Float32/Uint32 buffers in base64 ([`encode`]), not JSON number lists. Pages work without
//! WebGL: static PNG renderings (lapshape-figures) and the tables and SVG plots stay. The page
//! has a self-test mode (`page.html#selftest`) that checks its own rendering and writes the
//! result into the DOM (see docs/report.md).
//!
//! - [`fit`]: the fit page (template, placed, fitted mesh and target surface, colour maps,
//!   landmarks, trace plots, QC table).
//! - [`cohort`]: the cohort page (sortable, filterable table with thumbnails, QC distributions,
//!   one fit page per subject).
//! - [`stats`]: the statistics page (maps on the mean shape with a threshold, animated modes,
//!   scree and model-measure plots).
//! - [`detect`]: which kind of output a path is.

pub mod cohort;
pub mod detect;
pub mod encode;
pub mod fit;
pub mod html;
pub mod meshdata;
pub mod stats;
pub mod svg;

use std::path::{Path, PathBuf};

use lapshape::error::{Error, Result};

pub use detect::{detect, Input};

/// What was written.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// The kind of report.
    pub kind: &'static str,
    /// The main page (`OUT/index.html`).
    pub index: PathBuf,
    /// Every file written.
    pub files: Vec<PathBuf>,
    /// Remarks (inputs not found and left out of the page).
    pub notes: Vec<String>,
}

/// Options of [`write_report`].
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Override the fitted mesh of a fit report.
    pub mesh: Option<PathBuf>,
    /// Override the template path recorded in the report(s).
    pub template: Option<PathBuf>,
    /// Override the label image of a fit report.
    pub image: Option<PathBuf>,
    /// Leave out the target surface (no image reading, faster cohort pages).
    pub no_target: bool,
    /// Vertex budget of the displayed target surface (decimated beyond it).
    pub target_vertices: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            mesh: None,
            template: None,
            image: None,
            no_target: false,
            target_vertices: 5000,
        }
    }
}

/// Write the report of `input` (detected by [`detect`]) into the folder `out` (created; files
/// already there with the same names are replaced, each atomically).
pub fn write_report(input: &Path, out: &Path, options: &Options) -> Result<Written> {
    let kind = detect(input)?;
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    match kind {
        Input::Fit(f) => fit::write(&f, out, options),
        Input::Cohort(dir) => cohort::write(&dir, out, options),
        Input::Stats(dir) => stats::write(&dir, out),
    }
}

/// Write `bytes` to `path` atomically.
pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(p) = path.parent() {
        std::fs::create_dir_all(p).map_err(|e| Error::io(p, e))?;
    }
    lapshape::io::write_atomic(path, |w| w.write_all(bytes).map_err(|e| Error::io(path, e)))
}
