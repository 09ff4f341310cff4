//! Edge-length and point-distribution statistics of a mesh (Table 2 of the paper), the relative
//! standard deviation of Eq. 7, the smallest triangle angle, faces flipped relative to a
//! reference mesh, and folded edges (creases sharper than a right angle).
//!
//! All standard deviations are population SDs (divide by n).

use glam::DVec3;
use serde::Serialize;

use super::topology::Topology;
use super::Mesh;
use crate::error::{Error, Result};

/// Statistics of the lengths of the unique edges (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EdgeStats {
    /// Number of unique edges.
    pub count: usize,
    /// Shortest edge (0 when there are no edges).
    pub min: f64,
    /// Mean edge length (0 when there are no edges).
    pub mean: f64,
    /// Longest edge (0 when there are no edges).
    pub max: f64,
    /// Population standard deviation of the edge lengths.
    pub sd: f64,
    /// Coefficient of variation sd/mean (0 when the mean is 0).
    pub cv: f64,
}

/// Length statistics over the unique edges of [`crate::mesh::Topology::edges`].
pub fn edge_stats(mesh: &Mesh) -> EdgeStats {
    edge_stats_of(&mesh.edge_lengths())
}

/// [`edge_stats`] of given edge lengths.
pub fn edge_stats_of(l: &[f64]) -> EdgeStats {
    if l.is_empty() {
        return EdgeStats {
            count: 0,
            min: 0.0,
            mean: 0.0,
            max: 0.0,
            sd: 0.0,
            cv: 0.0,
        };
    }
    let n = l.len() as f64;
    let mean = l.iter().sum::<f64>() / n;
    let var = l.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
    let sd = var.sqrt();
    EdgeStats {
        count: l.len(),
        min: l.iter().copied().fold(f64::INFINITY, f64::min),
        mean,
        max: l.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        sd,
        cv: if mean > 0.0 { sd / mean } else { 0.0 },
    }
}

/// Population standard deviation of the vertex x, y and z coordinates (all vertices); zero for an
/// empty mesh.
pub fn coordinate_sd(mesh: &Mesh) -> DVec3 {
    let p = mesh.positions();
    if p.is_empty() {
        return DVec3::ZERO;
    }
    let n = p.len() as f64;
    let mean = p.iter().copied().sum::<DVec3>() / n;
    let var = p.iter().map(|&q| (q - mean) * (q - mean)).sum::<DVec3>() / n;
    DVec3::new(var.x.sqrt(), var.y.sqrt(), var.z.sqrt())
}

/// Relative standard deviation per axis, Eq. 7: stdev(V)/stdev(V̄), with V the vertices of `mesh`
/// (a fit result) and V̄ those of `template`. An axis along which the template is flat (SD 0)
/// gives an infinite (or NaN, if both are flat) component.
pub fn relative_sd(mesh: &Mesh, template: &Mesh) -> DVec3 {
    coordinate_sd(mesh) / coordinate_sd(template)
}

/// The smallest interior angle over all faces, in degrees. A face with a zero-length edge counts
/// as angle 0; an empty mesh gives NaN.
pub fn min_angle_deg(mesh: &Mesh) -> f64 {
    let mut best = f64::NAN;
    for f in 0..mesh.n_faces() {
        let t = mesh.triangle(f);
        for k in 0..3 {
            let (p, q, r) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            let (u, v) = (q - p, r - p);
            let angle = if u.length_squared() == 0.0 || v.length_squared() == 0.0 {
                0.0
            } else {
                // atan2(|u×v|, u·v) is accurate for small and near-straight angles alike.
                u.cross(v).length().atan2(u.dot(v)).to_degrees()
            };
            if best.is_nan() || angle < best {
                best = angle;
            }
        }
    }
    best
}

/// Number of edges shared by exactly two faces whose normals point against each other (their
/// dot product is negative): the surface turns by more than 90° across the edge, a crease no
/// smooth organ surface has at the resolution of a fitted template — a local fold of the mesh
/// that need not intersect itself. The measure of the mesh alone (no reference): a template's
/// own count is its baseline. Edges with a face of zero area (no normal) and edges of one or of
/// more than two faces are not counted.
pub fn folded_edges(mesh: &Mesh) -> usize {
    folded_edge_indices(mesh.topology(), mesh.faces(), mesh.positions()).len()
}

/// The folded edges of [`folded_edges`] as indices into `topology.edges()`, for the mesh of
/// `faces` at `positions` (positions that are not a [`Mesh`] yet, as the crease relaxation's).
pub fn folded_edge_indices(
    topology: &Topology,
    faces: &[[u32; 3]],
    positions: &[DVec3],
) -> Vec<usize> {
    let normal = |f: u32| {
        let [a, b, c] = faces[f as usize].map(|v| positions[v as usize]);
        (b - a).cross(c - a)
    };
    (0..topology.edges().len())
        .filter(|&e| match topology.edge_faces(e) {
            &[f, g] => normal(f).dot(normal(g)) < 0.0,
            _ => false,
        })
        .collect()
}

/// Number of faces whose normal turned by more than 90° relative to the normal of the same face
/// in `reference` (their dot product is negative): the one definition of flipped faces, used
/// by the fit's QC and by `lapshape eval --template` with the template as given as `reference`
/// (a symmetric positive-definite placement scale never flips a normal, so only rotation and
/// deformation count). Faces with zero area in either mesh have no
/// normal and are not counted. Face `i` of both meshes must have the same three corners (the same
/// connectivity, as a fit result has with its template); each mesh's normal follows its own
/// winding, so a face whose winding was reversed counts as flipped unless its geometry turned too.
pub fn flipped_faces(mesh: &Mesh, reference: &Mesh) -> Result<usize> {
    if mesh.n_faces() != reference.n_faces() {
        return Err(Error::invalid_input(format!(
            "flipped-face count needs the same connectivity: the mesh has {} faces and the reference {}",
            mesh.n_faces(),
            reference.n_faces()
        )));
    }
    let sorted = |f: &[u32; 3]| {
        let mut g = *f;
        g.sort_unstable();
        g
    };
    if let Some(i) =
        (0..mesh.n_faces()).find(|&i| sorted(&mesh.faces()[i]) != sorted(&reference.faces()[i]))
    {
        return Err(Error::invalid_input(format!(
            "flipped-face count needs the same connectivity: face {i} has corners {:?} in the mesh but {:?} in the reference",
            mesh.faces()[i],
            reference.faces()[i]
        )));
    }
    let a = mesh.face_area_vectors();
    let b = reference.face_area_vectors();
    Ok(a.iter().zip(&b).filter(|(x, y)| x.dot(**y) < 0.0).count())
}
