//! The format-neutral mesh data of the readers and writers: a mesh read from a file with its
//! warnings and point data ([`MeshFile`]), and the per-vertex arrays written with a mesh
//! ([`PointData`]).

use glam::DVec3;

use crate::error::{Error, Result};
use crate::mesh::Mesh;

/// A mesh read from a file, with what the reader noticed on the way.
#[derive(Debug, Clone)]
pub struct MeshFile {
    /// The mesh, vertices in file order.
    pub mesh: Mesh,
    /// Non-fatal remarks (STL vertex merge, fan-triangulated polygons, skipped sections).
    pub warnings: Vec<String>,
    /// Per-vertex data found in the file (VTK `POINT_DATA` scalars/vectors, PLY extra vertex
    /// properties); empty for formats without point data.
    pub point_data: PointData,
}

/// Per-vertex data to write along with a mesh (VTK `POINT_DATA`, PLY extra vertex properties).
///
/// Every array must have exactly #V entries and every name must be non-empty ASCII without
/// whitespace and unique; [`crate::io::mesh::write_mesh`] checks this and fails with [`ErrorKind::InvalidInput`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointData {
    /// Named scalar arrays, one value per vertex.
    pub scalars: Vec<(String, Vec<f64>)>,
    /// Named 3-vector arrays, one vector per vertex.
    pub vectors: Vec<(String, Vec<DVec3>)>,
}

impl PointData {
    /// Add a scalar array (builder style).
    pub fn with_scalars(mut self, name: impl Into<String>, values: Vec<f64>) -> Self {
        self.scalars.push((name.into(), values));
        self
    }

    /// Add a vector array (builder style).
    pub fn with_vectors(mut self, name: impl Into<String>, values: Vec<DVec3>) -> Self {
        self.vectors.push((name.into(), values));
        self
    }

    /// Whether there is no array at all.
    pub fn is_empty(&self) -> bool {
        self.scalars.is_empty() && self.vectors.is_empty()
    }

    /// The scalar array called `name`, if any.
    pub fn scalar(&self, name: &str) -> Option<&[f64]> {
        self.scalars
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }

    /// The vector array called `name`, if any.
    pub fn vector(&self, name: &str) -> Option<&[DVec3]> {
        self.vectors
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }

    /// Check lengths against `n_vertices` and the names (non-empty ASCII, no whitespace, unique).
    pub fn check(&self, n_vertices: usize) -> Result<()> {
        let mut names: Vec<&str> = Vec::new();
        let lens = self
            .scalars
            .iter()
            .map(|(n, v)| (n.as_str(), v.len()))
            .chain(self.vectors.iter().map(|(n, v)| (n.as_str(), v.len())));
        for (name, len) in lens {
            if name.is_empty()
                || !name.is_ascii()
                || name
                    .bytes()
                    .any(|b| b.is_ascii_whitespace() || b.is_ascii_control())
            {
                return Err(Error::invalid_input(format!(
                    "point data name {name:?} must be non-empty ASCII without whitespace"
                )));
            }
            if names.contains(&name) {
                return Err(Error::invalid_input(format!(
                    "point data name {name:?} is used twice"
                )));
            }
            names.push(name);
            if len != n_vertices {
                return Err(Error::invalid_input(format!(
                    "point data {name:?} has {len} entries but the mesh has {n_vertices} vertices"
                )));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;

    #[test]
    fn point_data_checks() {
        let d = PointData::default().with_scalars("a", vec![1.0, 2.0]);
        assert!(d.check(2).is_ok());
        assert_eq!(d.check(3).unwrap_err().kind(), ErrorKind::InvalidInput);
        let d = d.with_vectors("a", vec![DVec3::ZERO; 2]);
        assert_eq!(d.check(2).unwrap_err().kind(), ErrorKind::InvalidInput);
        let d = PointData::default().with_scalars("a b", vec![1.0]);
        assert_eq!(d.check(1).unwrap_err().kind(), ErrorKind::InvalidInput);
    }
}
