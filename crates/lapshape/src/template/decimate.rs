//! Quadric-error decimation with meshoptimizer (`meshopt::simplify`, edge collapses ordered by
//! the quadric error metric, with its `Regularize` option for a more even triangle size).

use glam::Vec3;

use crate::error::{Error, ErrorKind, Result};
use crate::mesh::Mesh;

/// Decimate `mesh` (closed, of genus `genus`) to about `target_vertices` vertices. The face
/// budget follows #F = 2·#V − 4 + 4g of a closed genus-g surface; unused vertices are dropped.
/// `max_error` is meshoptimizer's relative error bound (fraction of the mesh extent); 1.0 lets it
/// reach the budget. meshoptimizer does not guarantee manifoldness: callers check the result.
/// A target at or above the mesh's own face count returns the mesh unchanged (meshoptimizer
/// asserts that it is never asked for more triangles than the mesh has).
pub fn decimate(mesh: &Mesh, target_vertices: usize, genus: u32, max_error: f32) -> Result<Mesh> {
    let target_faces = (2 * target_vertices as i64 - 4 + 4 * genus as i64).max(4) as usize;
    if target_faces >= mesh.n_faces() {
        return Ok(mesh.clone());
    }
    let pos: Vec<Vec3> = mesh.positions().iter().map(|p| p.as_vec3()).collect();
    let idx: Vec<u32> = mesh.faces().iter().flatten().copied().collect();
    let bytes = meshopt::utilities::typed_to_bytes(&pos);
    let adapter = meshopt::VertexDataAdapter::new(bytes, std::mem::size_of::<Vec3>(), 0)
        .map_err(|e| Error::new(ErrorKind::Numerical, format!("meshoptimizer: {e}")))?;
    let out = meshopt::simplify(
        &idx,
        &adapter,
        3 * target_faces,
        max_error,
        meshopt::SimplifyOptions::Regularize,
        None,
    );
    let mut remap = vec![u32::MAX; mesh.n_vertices()];
    let mut positions = Vec::new();
    let mut faces = Vec::with_capacity(out.len() / 3);
    for t in out.chunks_exact(3) {
        let mut f = [0u32; 3];
        for (c, &v) in f.iter_mut().zip(t) {
            if remap[v as usize] == u32::MAX {
                remap[v as usize] = positions.len() as u32;
                positions.push(mesh.positions()[v as usize]);
            }
            *c = remap[v as usize];
        }
        faces.push(f);
    }
    Mesh::new(positions, faces)
}
