//! Evaluation measures — the single source of the numbers in the paper's Table 2 and of the fit's
//! quality control: volume overlap (Eq. 6), symmetric surface distance, edge-length statistics,
//! point-distribution SDs and relative SD (Eq. 7), self-intersections, flipped faces, folded
//! edges, faces against the target, enclosed volume, and the correspondence error against a
//! ground-truth mesh.
//!
//! | measure | function |
//! |---|---|
//! | Dice / similarity index (Eq. 6) | [`dice`] |
//! | symmetric surface distance | [`surface_distance()`] |
//! | correspondence error | [`correspondence_error`] |
//! | faces against the target | [`face_sides`] |
//! | everything at once | [`evaluate`] → [`EvalReport`] |

pub mod correspondence;
pub mod dice;
pub mod orientation;
pub mod surface_distance;

pub use correspondence::{correspondence_error, correspondence_errors, CorrespondenceError};
pub use dice::{dice, dice_masks, overlap, overlap_masks, Overlap};
pub use orientation::{face_side_of_each, face_sides, FaceSides, Side};
pub use surface_distance::{surface_distance, SurfaceDistance};

use serde::Serialize;

use crate::error::{Error, Result};
use crate::image::Volume;
use crate::mesh::moments::signed_volume;
use crate::mesh::quality::{
    coordinate_sd, edge_stats, flipped_faces, folded_edges, relative_sd, EdgeStats,
};
use crate::mesh::self_intersections::count_self_intersections;
use crate::mesh::Mesh;

/// All evaluation measures of one fitted mesh against its target mask (and optionally its
/// template and a ground-truth mesh). Serialises to JSON for reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// Number of vertices of the mesh.
    pub n_vertices: usize,
    /// Number of faces of the mesh.
    pub n_faces: usize,
    /// Enclosed (signed) volume of the mesh, mm³ ("result volume" of Table 2).
    pub volume_mm3: f64,
    /// Foreground voxel count × voxel volume of the mask, mm³.
    pub mask_volume_mm3: f64,
    /// Similarity index, Eq. 6 ("volume overlap" of Table 2).
    pub dice: f64,
    /// Symmetric surface distance to the mask boundary with both directions, mm (the fit's QC
    /// reports the same numbers).
    pub surface_distance: SurfaceDistance,
    /// Edge-length statistics (average, SD, max, min), mm.
    pub edges: EdgeStats,
    /// Population SD of the x, y, z vertex coordinates, mm.
    pub coordinate_sd: [f64; 3],
    /// Relative SD per axis against the template, Eq. 7 (when a template is given).
    pub relative_sd: Option<[f64; 3]>,
    /// Faces whose normal points against the same face's normal in the template as given
    /// (dot product < 0; [`flipped_faces`], the definition the fit's QC uses too), when a
    /// template is given.
    pub flipped_faces: Option<usize>,
    /// Edges across which the surface turns by more than 90° (the two faces' normals point
    /// against each other; [`folded_edges`]): local folds, with or without a self-intersection.
    pub folded_edges: usize,
    /// Number of intersecting pairs of non-adjacent triangles.
    pub self_intersections: usize,
    /// Faces on the mask's boundary and, of those, faces whose outer side is the object's
    /// ([`face_sides`]: the mask sampled one voxel either side of each face centre).
    pub face_sides: FaceSides,
    /// Correspondence error against the ground-truth mesh (when given), in mm and in template
    /// mean edge lengths (the template's, or the truth's when no template is given).
    pub correspondence: Option<CorrespondenceError>,
}

fn same_connectivity(mesh: &Mesh, other: &Mesh, what: &str) -> Result<()> {
    if mesh.n_vertices() != other.n_vertices() {
        return Err(Error::invalid_input(format!(
            "the mesh has {} vertices but the {what} has {}; evaluation against a {what} needs \
             the same vertex order (a fit result of that template)",
            mesh.n_vertices(),
            other.n_vertices()
        )));
    }
    if mesh.faces() != other.faces() {
        return Err(Error::invalid_input(if mesh.n_faces() == other.n_faces() {
            format!(
                "the mesh has as many faces as the {what} ({}) but a different connectivity: it \
                 does not keep the {what}'s vertex order (e.g. after a round trip through STL, \
                 which stores no shared vertices); evaluate the mesh as `lapshape fit` wrote it, \
                 in .vtk, .ply, .obj or .off",
                mesh.n_faces()
            )
        } else {
            format!(
                "the mesh has {} faces but the {what} {}; evaluation against a {what} needs \
                 the same connectivity (a fit result of that template)",
                mesh.n_faces(),
                other.n_faces()
            )
        }));
    }
    Ok(())
}

/// Evaluate `mesh` against the foreground of `mask`; with a `template` (the mesh the fit started
/// from) also relative SD (Eq. 7) and flipped faces; with a `truth` mesh (same vertex order) also
/// the correspondence error.
///
/// Errors: [`crate::ErrorKind::InvalidInput`] when the template or truth do not share the mesh's
/// vertex count and faces, when the mask is empty, or the mesh has no faces.
pub fn evaluate(
    mesh: &Mesh,
    mask: &Volume<u8>,
    template: Option<&Mesh>,
    truth: Option<&Mesh>,
) -> Result<EvalReport> {
    if let Some(t) = template {
        same_connectivity(mesh, t, "template")?;
    }
    if let Some(t) = truth {
        same_connectivity(mesh, t, "truth mesh")?;
    }
    let ov = overlap(mesh, mask)?;
    let sd = coordinate_sd(mesh);
    let (relative, flipped) = match template {
        Some(t) => (
            Some(relative_sd(mesh, t).to_array()),
            Some(flipped_faces(mesh, t)?),
        ),
        None => (None, None),
    };
    let correspondence = match truth {
        Some(t) => {
            let edge = edge_stats(template.unwrap_or(t)).mean;
            Some(correspondence_error(mesh, t, edge)?)
        }
        None => None,
    };
    Ok(EvalReport {
        n_vertices: mesh.n_vertices(),
        n_faces: mesh.n_faces(),
        volume_mm3: signed_volume(mesh),
        mask_volume_mm3: ov.mask_voxels as f64 * mask.voxel_volume(),
        dice: ov.dice(),
        surface_distance: surface_distance(mesh, mask)?,
        edges: edge_stats(mesh),
        coordinate_sd: sd.to_array(),
        relative_sd: relative,
        flipped_faces: flipped,
        folded_edges: folded_edges(mesh),
        self_intersections: count_self_intersections(mesh),
        face_sides: face_sides(mesh, mask),
        correspondence,
    })
}
