//! The discrete Laplacian of Eq. (1): δᵢ = vᵢ − (1/dᵢ) Σ_{j∈N(vᵢ)} vⱼ.
//!
//! [`Laplacian::uniform`] builds the n×n operator L with uniform ("umbrella") weights over the
//! N-ring neighbourhood N(vᵢ) (N = 1 by default in the fit): Lᵢᵢ = 1, Lᵢⱼ = −1/dᵢ for j ∈ N(vᵢ),
//! so every row sums to 0 and L·V gives the differential coordinates δ of all vertices. The
//! operator depends only on the connectivity, never on positions.
//!
//! Storage is compressed rows with the diagonal first in each row, then the neighbours ascending.
//! LᵀL, the smoothness block of the normal equations, is built from these rows in [`ltl`].

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod affine;
pub mod ltl;
pub mod rotation;

use glam::DVec3;

use crate::mesh::Mesh;
pub use ltl::{ltl_diagonal, Column, LtlColumns, UniformRows};

/// A sparse n×n uniform Laplacian (Eq. 1) in compressed-row form.
#[derive(Debug, Clone, PartialEq)]
pub struct Laplacian {
    n: usize,
    /// Row `i` occupies `offsets[i]..offsets[i+1]` of `cols`/`vals`; its first entry is (i, 1).
    offsets: Vec<usize>,
    cols: Vec<u32>,
    vals: Vec<f64>,
}

impl Laplacian {
    /// The uniform Laplacian of `mesh` over the `rings`-ring neighbourhood (`rings ≥ 1`; 0 is
    /// treated as 1). An isolated vertex (no neighbours) gets the row δᵢ = vᵢ − vᵢ = 0, i.e. an all
    /// zero row, so it contributes nothing to the smoothness term.
    pub fn uniform(mesh: &Mesh, rings: usize) -> Laplacian {
        Laplacian::uniform_with(mesh.topology(), rings)
    }

    /// [`Laplacian::uniform`] of the connectivity `topo` (weights depend on it alone).
    pub fn uniform_with(topo: &crate::mesh::topology::Topology, rings: usize) -> Laplacian {
        let n = topo.n_vertices();
        let ring_csr;
        let row_of = |i: usize, csr: Option<&crate::mesh::topology::Csr>| -> Vec<u32> {
            match csr {
                Some(c) => c.row(i).to_vec(),
                None => topo.neighbors(i).to_vec(),
            }
        };
        let csr = if rings > 1 {
            ring_csr = topo.n_ring(rings);
            Some(&ring_csr)
        } else {
            None
        };
        let mut offsets = Vec::with_capacity(n + 1);
        let mut cols = Vec::new();
        let mut vals = Vec::new();
        offsets.push(0);
        for i in 0..n {
            let ring = row_of(i, csr);
            if ring.is_empty() {
                cols.push(i as u32);
                vals.push(0.0);
            } else {
                let w = 1.0 / ring.len() as f64;
                cols.push(i as u32);
                vals.push(1.0);
                for j in ring {
                    cols.push(j);
                    vals.push(-w);
                }
            }
            offsets.push(cols.len());
        }
        // The pushes above over-allocate by up to 2×; this operator lives for a whole fit.
        cols.shrink_to_fit();
        vals.shrink_to_fit();
        Laplacian {
            n,
            offsets,
            cols,
            vals,
        }
    }

    /// Number of rows (= columns = vertices).
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of stored entries: n diagonal entries plus the sum of the ring sizes.
    pub fn nnz(&self) -> usize {
        self.cols.len()
    }

    /// Row `i` as (column indices, values); the diagonal comes first.
    pub fn row(&self, i: usize) -> (&[u32], &[f64]) {
        let r = self.offsets[i]..self.offsets[i + 1];
        (&self.cols[r.clone()], &self.vals[r])
    }

    /// The differential coordinates δ = L·V of `positions` (Eq. 1), one per vertex.
    pub fn apply(&self, positions: &[DVec3]) -> Vec<DVec3> {
        (0..self.n)
            .map(|i| {
                let (c, v) = self.row(i);
                c.iter()
                    .zip(v)
                    .fold(DVec3::ZERO, |acc, (&j, &w)| acc + positions[j as usize] * w)
            })
            .collect()
    }

    /// Lᵀ·X for one vector per vertex.
    pub fn apply_transpose(&self, x: &[DVec3]) -> Vec<DVec3> {
        let mut out = vec![DVec3::ZERO; self.n];
        for i in 0..self.n {
            let (c, v) = self.row(i);
            for (&j, &w) in c.iter().zip(v) {
                out[j as usize] += x[i] * w;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::{icosphere, torus};

    /// A planar (nx+1)×(ny+1) grid of unit squares split into triangles along alternating
    /// diagonals ("union jack") so interior vertices have a symmetric 1-ring.
    fn regular_grid(nx: usize, ny: usize) -> Mesh {
        let mut p = Vec::new();
        for j in 0..=ny {
            for i in 0..=nx {
                p.push(DVec3::new(i as f64 * 1.5, j as f64 * 0.75, 3.0));
            }
        }
        let id = |i: usize, j: usize| (i + j * (nx + 1)) as u32;
        let mut f = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
                if (i + j) % 2 == 0 {
                    f.push([a, b, c]);
                    f.push([a, c, d]);
                } else {
                    f.push([a, b, d]);
                    f.push([b, c, d]);
                }
            }
        }
        Mesh::new(p, f).unwrap()
    }

    #[test]
    fn rows_sum_to_zero_with_unit_diagonal() {
        for rings in [1, 2, 3] {
            let m = torus(10.0, 3.0, 16, 8, DVec3::ZERO);
            let l = Laplacian::uniform(&m, rings);
            for i in 0..l.n() {
                let (c, v) = l.row(i);
                assert_eq!(c[0] as usize, i);
                assert_eq!(v[0], 1.0);
                assert!(v.iter().sum::<f64>().abs() < 1e-12, "row {i} rings {rings}");
            }
        }
    }

    #[test]
    fn nnz_is_n_plus_ring_sizes() {
        let m = icosphere(2, 5.0, DVec3::ZERO);
        let topo = m.topology();
        for rings in [1, 2] {
            let l = Laplacian::uniform(&m, rings);
            let ring = topo.n_ring(rings);
            assert_eq!(l.nnz(), m.n_vertices() + ring.n_items());
        }
        // 1-ring: Σ ring sizes = 2·#E.
        let l = Laplacian::uniform(&m, 1);
        assert_eq!(l.nnz(), m.n_vertices() + 2 * topo.edges().len());
    }

    #[test]
    fn planar_regular_grid_interior_has_zero_laplacian() {
        // On the union-jack grid an interior vertex's 1-ring is point-symmetric about it,
        // so its umbrella average is the vertex itself.
        let (nx, ny) = (8, 6);
        let m = regular_grid(nx, ny);
        let l = Laplacian::uniform(&m, 1);
        let d = l.apply(m.positions());
        let mut interior = 0;
        for j in 1..ny {
            for i in 1..nx {
                let v = i + j * (nx + 1);
                assert!(d[v].length() < 1e-12, "vertex ({i},{j}): {:?}", d[v]);
                interior += 1;
            }
        }
        assert_eq!(interior, (nx - 1) * (ny - 1));
        // A corner is not its neighbours' average.
        assert!(d[0].length() > 0.1);
    }

    #[test]
    fn sphere_laplacian_points_to_the_centre_and_transpose_is_adjoint() {
        let c = DVec3::new(1.0, 2.0, 3.0);
        let m = icosphere(2, 5.0, c);
        let l = Laplacian::uniform(&m, 1);
        let d = l.apply(m.positions());
        // δ points outward, close to radially (uniform weights on the slightly irregular
        // icosphere 1-rings add a tangential part, largest near the valence-5 vertices).
        let cos: Vec<f64> = m
            .positions()
            .iter()
            .zip(&d)
            .map(|(p, di)| di.normalize().dot((*p - c).normalize()))
            .collect();
        assert!(cos.iter().all(|&x| x > 0.8), "{cos:?}");
        assert!(cos.iter().sum::<f64>() / cos.len() as f64 > 0.9);
        // ⟨L x, y⟩ = ⟨x, Lᵀ y⟩ for arbitrary fields.
        let x: Vec<DVec3> = (0..m.n_vertices())
            .map(|i| DVec3::new((i as f64).sin(), (i as f64 * 0.3).cos(), i as f64 * 1e-3))
            .collect();
        let y: Vec<DVec3> = (0..m.n_vertices())
            .map(|i| DVec3::new((i as f64 * 0.7).cos(), 1.0, (i as f64).sqrt()))
            .collect();
        let lx = l.apply(&x);
        let lty = l.apply_transpose(&y);
        let a: f64 = lx.iter().zip(&y).map(|(a, b)| a.dot(*b)).sum();
        let b: f64 = x.iter().zip(&lty).map(|(a, b)| a.dot(*b)).sum();
        assert!((a - b).abs() < 1e-9 * a.abs().max(1.0));
    }
}
