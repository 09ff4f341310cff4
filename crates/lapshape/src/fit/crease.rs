//! Crease relaxation after the fit loop (`crease_relaxation = R`, off by default): a fitted mesh
//! can fold where no boundary target holds it (a vertex with no boundary along its normal
//! within reach, or one the fold check dropped), the Laplacian term alone placing it. Each such
//! crease is an edge whose two faces' normals point against each other
//! ([`crate::mesh::quality::folded_edges`]). The relaxation moves the vertices of the folded
//! edges and R rings around them to the mean of their 1-ring neighbours (one Jacobi sweep of the
//! umbrella operator, x'ᵢ = (1/|N(i)|) Σ_{j∈N(i)} xⱼ), recomputes the folded edges and repeats
//! with the region of the edges still folded, until none is left or
//! [`CREASE_MAX_SWEEPS`] sweeps are done. The result is kept only if it has no more
//! self-intersecting face pairs than the fit's own result; otherwise the fit's result stands.
//! Only the vertices of the regions move, so the rest of the mesh keeps its correspondence.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::mesh::quality::folded_edge_indices;
use crate::mesh::self_intersections::count_self_intersections;
use crate::mesh::topology::Topology;
use crate::mesh::Mesh;

/// Sweeps of the crease relaxation at most.
pub const CREASE_MAX_SWEEPS: usize = 10;

/// What the crease relaxation did (the report's `crease_relaxation`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CreaseRelaxation {
    /// Folded edges of the fit loop's result.
    pub folded_before: usize,
    /// Folded edges after the relaxation (= `folded_before` when it was not kept).
    pub folded_after: usize,
    /// Vertices moved (0 when it was not kept).
    pub moved: usize,
    /// Sweeps run.
    pub sweeps: usize,
    /// Whether the relaxed positions were kept (false: they added self-intersections).
    pub kept: bool,
}

/// Relax the folded edges of `positions` (the mesh of `faces`) in place with `rings` rings
/// around each (module docs). `pairs_before`: the self-intersecting pairs of `positions` when
/// known (else counted). Returns what it did and, when it moved vertices, the pairs of the new
/// positions.
pub(super) fn relax(
    positions: &mut Vec<DVec3>,
    faces: &[[u32; 3]],
    rings: usize,
    pairs_before: Option<usize>,
) -> Result<(CreaseRelaxation, Option<usize>)> {
    let topo = Topology::new(positions.len(), faces);
    let mut bad = folded_edge_indices(&topo, faces, positions);
    let mut out = CreaseRelaxation {
        folded_before: bad.len(),
        folded_after: bad.len(),
        kept: true,
        ..CreaseRelaxation::default()
    };
    if bad.is_empty() {
        return Ok((out, pairs_before));
    }
    let n = positions.len();
    let mut moved = vec![false; n];
    let mut p = positions.clone();
    while out.sweeps < CREASE_MAX_SWEEPS && !bad.is_empty() {
        // This sweep's region: the ends of the edges still folded, grown by `rings` rings.
        let mut region = vec![false; n];
        for &e in &bad {
            let [a, b] = topo.edges()[e];
            region[a as usize] = true;
            region[b as usize] = true;
        }
        for _ in 0..rings {
            let prev = region.clone();
            for v in 0..n {
                if !prev[v] && topo.neighbors(v).iter().any(|&w| prev[w as usize]) {
                    region[v] = true;
                }
            }
        }
        let q = p.clone();
        for v in (0..n).filter(|&v| region[v]) {
            let nb = topo.neighbors(v);
            let sum: DVec3 = nb.iter().map(|&w| q[w as usize]).sum();
            p[v] = sum / nb.len() as f64;
            moved[v] = true;
        }
        out.sweeps += 1;
        bad = folded_edge_indices(&topo, faces, &p);
    }
    let before = match pairs_before {
        Some(k) => k,
        None => count_self_intersections(&Mesh::new(positions.clone(), faces.to_vec())?),
    };
    let after = count_self_intersections(&Mesh::new(p.clone(), faces.to_vec())?);
    if after > before {
        out.kept = false;
        return Ok((out, Some(before)));
    }
    out.moved = moved.iter().filter(|&&m| m).count();
    out.folded_after = bad.len();
    *positions = p;
    Ok((out, Some(after)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::quality::folded_edges;
    use crate::shapes::icosphere;

    #[test]
    fn a_spike_is_relaxed_and_the_rest_of_the_mesh_stays() {
        // One vertex of a sphere pushed through the centre: its 1-ring's edges fold.
        let s = icosphere(3, 10.0, DVec3::ZERO);
        let mut p = s.positions().to_vec();
        p[0] = -0.9 * p[0];
        let spiked = Mesh::new(p.clone(), s.faces().to_vec()).unwrap();
        let before = folded_edges(&spiked);
        assert!(before > 0);
        let (o, pairs) = relax(&mut p, s.faces(), 1, None).unwrap();
        assert!(o.kept);
        assert_eq!(o.folded_before, before);
        assert_eq!(o.folded_after, 0, "{o:?}");
        let relaxed = Mesh::new(p.clone(), s.faces().to_vec()).unwrap();
        assert_eq!(folded_edges(&relaxed), 0);
        assert_eq!(pairs, Some(count_self_intersections(&relaxed)));
        assert_eq!(pairs, Some(0));
        // Only the region moved: every vertex outside it is where it was, and the pushed vertex
        // is back on its own side of the centre (a dent remains: the umbrella operator averages,
        // it does not restore the sphere).
        let moved = (0..p.len())
            .filter(|&v| p[v] != spiked.positions()[v])
            .count();
        assert_eq!(moved, o.moved);
        assert!(o.moved < p.len() / 10, "{} of {}", o.moved, p.len());
        assert!(p[0].dot(s.positions()[0]) > 0.0, "{:?}", p[0]);
        assert!(
            p[0].length() > 5.0 && p[0].length() < 10.0,
            "{}",
            p[0].length()
        );
        // A mesh without folds is returned as it is.
        let mut q = s.positions().to_vec();
        let (o, pairs) = relax(&mut q, s.faces(), 2, Some(0)).unwrap();
        assert_eq!(
            (o.folded_before, o.moved, o.sweeps, pairs),
            (0, 0, 0, Some(0))
        );
        assert_eq!(q, s.positions());
    }
}
