//! The surface the per-vertex statistics live on: the mean shape's vertex adjacency (its edges)
//! and vertex areas, so that cluster extent and TFCE extent are areas in mm², not vertex counts.
//!
//! Vertex area (PALM's `palm_calcarea`): a_v = ⅓ Σ_{f ∋ v} A_f, one third of the area of every
//! incident triangle, so Σ_v a_v equals the surface area and refining the mesh leaves the area of
//! a region unchanged.

use glam::DVec3;
use lapshape::error::{Error, Result};
use lapshape::mesh::topology::{Csr, Topology};

/// Adjacency and vertex areas of a triangle mesh.
#[derive(Debug, Clone)]
pub struct Surface {
    neighbors: Csr,
    areas: Vec<f64>,
}

impl Surface {
    /// The surface of `positions` joined by `faces`.
    pub fn new(positions: &[DVec3], faces: &[[u32; 3]]) -> Result<Self> {
        let n = positions.len();
        if let Some(f) = faces.iter().find(|f| f.iter().any(|&i| i as usize >= n)) {
            return Err(Error::invalid_input(format!(
                "a face {f:?} indexes a vertex beyond the {n} vertices of the mesh"
            )));
        }
        let topology = Topology::new(n, faces);
        let mut areas = vec![0.0; n];
        for f in faces {
            let [a, b, c] = f.map(|i| positions[i as usize]);
            let third = 0.5 * (b - a).cross(c - a).length() / 3.0;
            for &i in f {
                areas[i as usize] += third;
            }
        }
        Ok(Surface {
            neighbors: topology.neighbor_rows().clone(),
            areas,
        })
    }

    /// Number of vertices.
    pub fn n_vertices(&self) -> usize {
        self.areas.len()
    }

    /// The 1-ring neighbours of vertex `v`, ascending.
    #[inline]
    pub fn neighbors(&self, v: usize) -> &[u32] {
        self.neighbors.row(v)
    }

    /// The area of every vertex (mm² for a mesh in mm).
    pub fn areas(&self) -> &[f64] {
        &self.areas
    }

    /// The total area.
    pub fn total_area(&self) -> f64 {
        self.areas.iter().sum()
    }
}
