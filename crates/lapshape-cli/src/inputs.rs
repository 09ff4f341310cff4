//! Reading the inputs every subcommand shares: a fit configuration, a `--label` selector, a
//! target mask and a template mesh (reader warnings printed), with errors naming the file.

use std::path::Path;

use anyhow::{Context, Result};
use lapshape::fit::FitConfig;
use lapshape::image::label::LabelSelector;
use lapshape::io::{self, image as image_io, mesh as mesh_io};
use lapshape::{Error, Mesh, Volume};

/// Read a fit configuration file.
pub fn read_config(path: Option<&Path>) -> Result<FitConfig> {
    match path {
        None => Ok(FitConfig::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?;
            Ok(FitConfig::from_toml_str(&text).map_err(|e| e.with_path(p))?)
        }
    }
}

/// Parse a `--label` argument.
pub fn parse_selector(text: &str) -> Result<LabelSelector> {
    text.parse::<LabelSelector>().context("invalid --label")
}

/// Read the target mask, with a clear error when the selection is empty.
pub fn read_target(path: &Path, selector: &LabelSelector) -> Result<Volume<u8>> {
    let mask = image_io::read_mask(path, selector, &io::ReadLimits::default())?;
    lapshape::image::label::require_selected(&mask, selector, path)?;
    Ok(mask)
}

/// Read a template mesh, printing reader warnings.
pub fn read_template(path: &Path) -> Result<Mesh> {
    let file = mesh_io::read_mesh_with(path, &io::ReadLimits::default())?;
    for w in &file.warnings {
        eprintln!("lapshape: warning: {}: {w}", path.display());
    }
    Ok(file.mesh)
}
