//! The triangle mesh: flat arrays of positions (world mm, f64) and faces (u32 indices), with
//! connectivity caches built on first request.
//!
//! Shapes: `positions` is #V×3, `faces` is #F×3 with counter-clockwise winding seen from outside
//! (outward normals by the right-hand rule).
//!
//! Faces are fixed once the mesh is built; positions may change (a fit moves vertices), which keeps
//! every connectivity cache valid. Geometry (normals, areas, volume) is computed on each call.

pub(crate) mod bvh;
pub mod checks;
pub mod moments;
pub mod quality;
pub mod self_intersections;
pub mod surface_point;
pub mod topology;

use std::sync::OnceLock;

use glam::DVec3;

use crate::error::{Error, Result};
pub use topology::Topology;

/// A triangle mesh in world coordinates (mm).
#[derive(Debug, Clone)]
pub struct Mesh {
    positions: Vec<DVec3>,
    faces: Vec<[u32; 3]>,
    topology: OnceLock<Topology>,
}

impl PartialEq for Mesh {
    fn eq(&self, other: &Self) -> bool {
        self.positions == other.positions && self.faces == other.faces
    }
}

impl Mesh {
    /// Build a mesh, checking that every face index is in range, no face repeats a vertex index
    /// unless `allow_degenerate`-style cleanup is done by the caller, and every coordinate is finite.
    ///
    /// Faces with a repeated index are allowed here (readers must preserve files as written);
    /// [`checks`] reports them.
    pub fn new(positions: Vec<DVec3>, faces: Vec<[u32; 3]>) -> Result<Self> {
        let n = positions.len();
        if n > u32::MAX as usize {
            return Err(Error::invalid_mesh(format!(
                "{n} vertices exceed the u32 index range"
            )));
        }
        if let Some((i, p)) = positions.iter().enumerate().find(|(_, p)| !p.is_finite()) {
            return Err(Error::invalid_mesh(format!(
                "vertex {i} has a non-finite coordinate ({}, {}, {})",
                p.x, p.y, p.z
            )));
        }
        for (fi, f) in faces.iter().enumerate() {
            for &v in f {
                if v as usize >= n {
                    return Err(Error::invalid_mesh(format!(
                        "face {fi} refers to vertex {v}, but the mesh has only {n} vertices"
                    )));
                }
            }
        }
        Ok(Mesh {
            positions,
            faces,
            topology: OnceLock::new(),
        })
    }

    /// The vertex positions, giving up the mesh.
    pub fn into_positions(self) -> Vec<DVec3> {
        self.positions
    }

    /// Number of vertices, #V.
    pub fn n_vertices(&self) -> usize {
        self.positions.len()
    }

    /// Number of faces, #F.
    pub fn n_faces(&self) -> usize {
        self.faces.len()
    }

    /// Vertex positions, #V.
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// Mutable vertex positions (connectivity caches stay valid).
    pub fn positions_mut(&mut self) -> &mut [DVec3] {
        &mut self.positions
    }

    /// Replace all positions; the count must equal #V.
    pub fn set_positions(&mut self, positions: Vec<DVec3>) -> Result<()> {
        if positions.len() != self.positions.len() {
            return Err(Error::invalid_input(format!(
                "{} positions given for a mesh of {} vertices",
                positions.len(),
                self.positions.len()
            )));
        }
        self.positions = positions;
        Ok(())
    }

    /// Faces, #F×3 vertex indices.
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }

    /// Connectivity (adjacency, edges, incidences), built on first request and cached.
    pub fn topology(&self) -> &Topology {
        self.topology
            .get_or_init(|| Topology::new(self.positions.len(), &self.faces))
    }

    /// The connectivity if it was built already ([`Mesh::topology`] builds and caches it).
    pub fn topology_if_built(&self) -> Option<&Topology> {
        self.topology.get()
    }

    /// The three corner positions of face `f`.
    #[inline]
    pub fn triangle(&self, f: usize) -> [DVec3; 3] {
        let [a, b, c] = self.faces[f];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Unnormalised face normals: (b−a)×(c−a), whose length is twice the face area. #F.
    pub fn face_area_vectors(&self) -> Vec<DVec3> {
        (0..self.faces.len())
            .map(|f| {
                let [a, b, c] = self.triangle(f);
                (b - a).cross(c - a)
            })
            .collect()
    }

    /// Unit face normals, #F; a zero-area face gets the zero vector.
    pub fn face_normals(&self) -> Vec<DVec3> {
        self.face_area_vectors()
            .into_iter()
            .map(|n| n.normalize_or_zero())
            .collect()
    }

    /// Face areas in mm², #F.
    pub fn face_areas(&self) -> Vec<f64> {
        self.face_area_vectors()
            .into_iter()
            .map(|n| 0.5 * n.length())
            .collect()
    }

    /// Total surface area in mm².
    pub fn area(&self) -> f64 {
        self.face_areas().iter().sum()
    }

    /// Area-weighted unit vertex normals, #V: the normalised sum of the unnormalised normals of the
    /// incident faces. A vertex whose incident faces cancel (or that has none) gets the zero vector.
    pub fn vertex_normals(&self) -> Vec<DVec3> {
        vertex_normals_of(&self.faces, &self.positions)
    }

    /// Axis-aligned bounding box (min, max); `None` for an empty mesh.
    pub fn bounding_box(&self) -> Option<(DVec3, DVec3)> {
        let first = *self.positions.first()?;
        Some(
            self.positions
                .iter()
                .fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p))),
        )
    }

    /// Euclidean length of every edge of [`Topology::edges`], in that order.
    pub fn edge_lengths(&self) -> Vec<f64> {
        self.topology().edge_lengths(&self.positions)
    }
}

/// [`Mesh::vertex_normals`] of the triangles `faces` at `positions` (indices in range), without
/// building a mesh: the normalised sum of the area vectors of each vertex's faces, in face order.
pub fn vertex_normals_of(faces: &[[u32; 3]], positions: &[DVec3]) -> Vec<DVec3> {
    let mut acc = vec![DVec3::ZERO; positions.len()];
    for f in faces {
        let [a, b, c] = f.map(|v| positions[v as usize]);
        let n = (b - a).cross(c - a);
        for &v in f {
            acc[v as usize] += n;
        }
    }
    acc.into_iter().map(|n| n.normalize_or_zero()).collect()
}
