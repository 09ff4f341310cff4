//! Correspondence error: how far each fitted vertex lies from the same vertex of a ground-truth
//! mesh (a template transformed by a known map, see [`crate::synth`]).
//!
//! The error of vertex i is |vᵢ − tᵢ| in mm, with v the fitted mesh and t the truth, which share
//! the template's vertex order. It is also reported in units of the template's mean edge length
//! ("edges"), which makes it comparable across template resolutions: an error below 1 edge means
//! the vertex sits within about one mesh spacing of its true anatomical position.

use serde::Serialize;

use super::surface_distance::percentile_sorted;
use crate::error::{Error, Result};
use crate::mesh::Mesh;

/// Statistics of the per-vertex correspondence error.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CorrespondenceError {
    /// Mean error, mm.
    pub mean_mm: f64,
    /// 95th percentile, mm (linear interpolation between order statistics).
    pub p95_mm: f64,
    /// Largest error, mm.
    pub max_mm: f64,
    /// Mean error in template mean edge lengths.
    pub mean_edges: f64,
    /// 95th percentile in template mean edge lengths.
    pub p95_edges: f64,
    /// Largest error in template mean edge lengths.
    pub max_edges: f64,
}

/// Per-vertex error |vᵢ − tᵢ| in mm.
///
/// Errors: [`crate::ErrorKind::InvalidInput`] when the meshes have different vertex counts or
/// different faces (they must both descend from the same template).
pub fn correspondence_errors(mesh: &Mesh, truth: &Mesh) -> Result<Vec<f64>> {
    if mesh.n_vertices() != truth.n_vertices() {
        return Err(Error::invalid_input(format!(
            "correspondence error needs meshes in vertex correspondence: the mesh has {} \
             vertices and the truth {}",
            mesh.n_vertices(),
            truth.n_vertices()
        )));
    }
    if mesh.faces() != truth.faces() {
        return Err(Error::invalid_input(
            "correspondence error needs meshes with identical faces (both derived from the same \
             template); the faces differ",
        ));
    }
    Ok(mesh
        .positions()
        .iter()
        .zip(truth.positions())
        .map(|(a, b)| (*a - *b).length())
        .collect())
}

/// Correspondence error statistics in mm and in units of `template_mean_edge` (mm, > 0).
///
/// Errors as [`correspondence_errors`]; also [`crate::ErrorKind::InvalidInput`] for a
/// non-positive edge length or an empty mesh.
pub fn correspondence_error(
    mesh: &Mesh,
    truth: &Mesh,
    template_mean_edge: f64,
) -> Result<CorrespondenceError> {
    if !(template_mean_edge.is_finite() && template_mean_edge > 0.0) {
        return Err(Error::invalid_input(format!(
            "the template mean edge length must be positive, got {template_mean_edge}"
        )));
    }
    let mut e = correspondence_errors(mesh, truth)?;
    if e.is_empty() {
        return Err(Error::invalid_input(
            "correspondence error of an empty mesh is undefined",
        ));
    }
    let mean = e.iter().sum::<f64>() / e.len() as f64;
    e.sort_by(f64::total_cmp);
    let p95 = percentile_sorted(&e, 0.95);
    let max = e[e.len() - 1];
    Ok(CorrespondenceError {
        mean_mm: mean,
        p95_mm: p95,
        max_mm: max,
        mean_edges: mean / template_mean_edge,
        p95_edges: p95 / template_mean_edge,
        max_edges: max / template_mean_edge,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::icosphere;
    use glam::DVec3;

    #[test]
    fn a_translation_gives_a_uniform_error() {
        let a = icosphere(2, 1.0, DVec3::ZERO);
        let mut b = a.clone();
        for p in b.positions_mut() {
            *p += DVec3::new(0.3, 0.4, 0.0);
        }
        let e = correspondence_error(&b, &a, 0.25).unwrap();
        for v in [e.mean_mm, e.p95_mm, e.max_mm] {
            assert!((v - 0.5).abs() < 1e-12);
        }
        assert!((e.mean_edges - 2.0).abs() < 1e-12);
        let other = icosphere(1, 1.0, DVec3::ZERO);
        assert!(correspondence_error(&other, &a, 0.25).is_err());
        assert!(correspondence_error(&a, &a, 0.0).is_err());
    }
}
