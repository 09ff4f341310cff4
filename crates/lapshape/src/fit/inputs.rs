//! The checks of a fit's inputs before any work: the configuration, the template (a closed
//! manifold; its connectivity is built here when it is not cached), the landmarks (their snap
//! distances, [`super::flags::check_landmarks`]), the template's warnings and a non-empty target
//! mask.

use super::config::FitConfig;
use super::flags::{check_landmarks, template_warnings};
use super::report::LandmarkSnap;
use crate::error::{Error, Result};
use crate::image::Volume;
use crate::io::landmarks::Landmark;
use crate::mesh::checks::require_closed_manifold_with;
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;

/// The template's connectivity: its cached one, or one made for the fit and freed before the
/// loop, which keeps only the 1-ring neighbours (peak memory; the template's cache stays empty).
pub(super) struct TemplateTopology<'t> {
    template: &'t Mesh,
    own: Option<Topology>,
}

impl<'t> TemplateTopology<'t> {
    fn of(template: &'t Mesh) -> TemplateTopology<'t> {
        let own = template
            .topology_if_built()
            .is_none()
            .then(|| Topology::new(template.n_vertices(), template.faces()));
        TemplateTopology { template, own }
    }

    /// The connectivity.
    pub(super) fn get(&self) -> &Topology {
        self.own
            .as_ref()
            .unwrap_or_else(|| self.template.topology())
    }
}

/// The checked inputs of a fit.
pub(super) struct Inputs<'t> {
    /// The template's connectivity.
    pub topology: TemplateTopology<'t>,
    /// The landmarks' snaps (empty without landmarks).
    pub landmark_snaps: Vec<LandmarkSnap>,
    /// Warnings about the template ([`super::flags::template_warnings`]).
    pub warnings: Vec<String>,
}

/// Check the inputs of a fit of `template` to `mask` by `config`. Errors: an invalid
/// configuration, a template that is not a closed manifold (InvalidMesh), refused landmark
/// snaps (InvalidInput), an empty mask (InvalidImage).
pub(super) fn check<'t>(
    template: &'t Mesh,
    mask: &Volume<u8>,
    config: &FitConfig,
    landmarks: Option<&[Landmark]>,
) -> Result<Inputs<'t>> {
    config.check()?;
    let topology = TemplateTopology::of(template);
    require_closed_manifold_with(template, topology.get(), "template")?;
    let landmark_snaps = match landmarks {
        Some(lms) => check_landmarks(lms, template, &config.qc)?,
        None => Vec::new(),
    };
    let warnings = template_warnings(template);
    if !mask.data().iter().any(|&v| v > 0) {
        return Err(Error::invalid_image(
            "the target mask is empty: no voxel is set (wrong label?), nothing to fit",
        ));
    }
    Ok(Inputs {
        topology,
        landmark_snaps,
        warnings,
    })
}
