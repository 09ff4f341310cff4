//! LᵀL, the smoothness block of the normal equations of Eq. (3) ((α² LᵀL + S + μI) V' = …),
//! built from the Laplacian's rows. Every solver backend takes its entries from here: the
//! assembled one stores all columns once per fit, the matrix-free one's IC(0) preconditioner
//! recomputes the lower part row by row at each factorization (so it never stores them), and
//! its Jacobi preconditioner takes the diagonal.
//!
//! For a uniform Laplacian over a symmetric neighbour relation (j ∈ N(i) ⇔ i ∈ N(j), true for
//! the N-rings of a mesh) column j of L has the pattern of row j, so
//!
//! ```text
//! (LᵀL)_kj = Σ_i L_ik L_ij,   i ∈ {j} ∪ N(j) (ascending),  k ∈ {i} ∪ N(i)
//! ```
//!
//! needs no transpose: [`LtlColumns`] gathers one column at a time (entries two rings apart at
//! most) with one accumulator and one mark per vertex, summing in that fixed order.

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

use super::Laplacian;

/// A uniform Laplacian as LᵀL reads it: row i is Lᵢᵢ = `diag(i)` (1, or 0 for a vertex without
/// neighbours) and Lᵢⱼ = −`weight(i)` for j in `neighbors(i)` (ascending), over a symmetric
/// neighbour relation.
pub trait UniformRows {
    /// Number of rows (vertices).
    fn n(&self) -> usize;
    /// Lᵢᵢ.
    fn diag(&self, i: usize) -> f64;
    /// wᵢ = −Lᵢⱼ for every neighbour j of i (0 without neighbours).
    fn weight(&self, i: usize) -> f64;
    /// N(i), ascending.
    fn neighbors(&self, i: usize) -> &[u32];
}

impl UniformRows for Laplacian {
    fn n(&self) -> usize {
        self.n
    }
    fn diag(&self, i: usize) -> f64 {
        self.vals[self.offsets[i]]
    }
    fn weight(&self, i: usize) -> f64 {
        let (start, end) = (self.offsets[i], self.offsets[i + 1]);
        if end - start > 1 {
            -self.vals[start + 1]
        } else {
            0.0
        }
    }
    fn neighbors(&self, i: usize) -> &[u32] {
        &self.cols[self.offsets[i] + 1..self.offsets[i + 1]]
    }
}

/// The columns of LᵀL one at a time, with the work space of one accumulator and one mark per
/// vertex, reused from column to column. The mark of an accumulator is the column that last
/// wrote it, so a work space computes every column correctly the first time, and again only
/// once every accumulator that column wrote has been written by another column since; otherwise
/// the repeated column misses those rows and adds its values to the stale ones. (IC(0)'s
/// shifted retry repeats its columns in one work space: see `fit/solver/ic0.rs`.)
#[derive(Debug, Clone)]
pub struct LtlColumns {
    acc: Vec<f64>,
    /// The column that last wrote each accumulator (`u32::MAX`: none).
    mark: Vec<u32>,
    rows: Vec<u32>,
}

impl LtlColumns {
    /// The work space for a Laplacian of `n` rows.
    pub fn new(n: usize) -> LtlColumns {
        LtlColumns {
            acc: vec![0.0; n],
            mark: vec![u32::MAX; n],
            rows: Vec::new(),
        }
    }

    /// Column `j` of LᵀL of `lap`, restricted to the rows k ≤ `upto` (`usize::MAX`: all): its
    /// rows, ascending, the diagonal always among them (0 for a vertex without neighbours), and
    /// their values.
    pub fn column<R: UniformRows + ?Sized>(
        &mut self,
        lap: &R,
        j: usize,
        upto: usize,
    ) -> Column<'_> {
        let mark = j as u32;
        self.rows.clear();
        // L_ij for i in the closed neighbourhood of j.
        let l = |i: usize, j: usize| {
            if i == j {
                lap.diag(i)
            } else {
                -lap.weight(i)
            }
        };
        let nb = lap.neighbors(j);
        // {j} ∪ N(j), ascending: j goes before its first larger neighbour.
        let at = nb.partition_point(|&i| (i as usize) < j);
        let closed_j = nb[..at]
            .iter()
            .copied()
            .chain(std::iter::once(j as u32))
            .chain(nb[at..].iter().copied());
        for i in closed_j {
            let i = i as usize;
            let lij = l(i, j);
            // Row i as stored: the diagonal first, then the neighbours ascending.
            let closed_i = std::iter::once(i as u32).chain(lap.neighbors(i).iter().copied());
            for k in closed_i {
                let k = k as usize;
                if k > upto {
                    continue;
                }
                let lik = l(i, k);
                if self.mark[k] != mark {
                    self.mark[k] = mark;
                    self.acc[k] = 0.0;
                    self.rows.push(k as u32);
                }
                self.acc[k] += lik * lij;
            }
        }
        if self.mark[j] != mark {
            self.mark[j] = mark;
            self.acc[j] = 0.0;
            self.rows.push(j as u32);
        }
        self.rows.sort_unstable();
        Column {
            rows: &self.rows,
            acc: &self.acc,
        }
    }
}

/// One column j of LᵀL ([`LtlColumns::column`]).
#[derive(Debug, Clone, Copy)]
pub struct Column<'a> {
    /// Its rows, ascending.
    pub rows: &'a [u32],
    acc: &'a [f64],
}

impl Column<'_> {
    /// (LᵀL)_kj for one of its rows k.
    pub fn value(&self, k: u32) -> f64 {
        self.acc[k as usize]
    }
}

/// The diagonal of LᵀL: (LᵀL)ⱼⱼ = Lⱼⱼ² + Σ_{i∈N(j)} wᵢ², summed in that order.
pub fn ltl_diagonal<R: UniformRows + ?Sized>(lap: &R) -> Vec<f64> {
    (0..lap.n())
        .map(|j| {
            lap.diag(j) * lap.diag(j)
                + lap
                    .neighbors(j)
                    .iter()
                    .map(|&i| lap.weight(i as usize) * lap.weight(i as usize))
                    .sum::<f64>()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::{icosphere, torus};
    use glam::DVec3;

    /// LᵀL by dense products of the Laplacian's rows.
    fn dense_ltl(lap: &Laplacian) -> Vec<Vec<f64>> {
        let n = lap.n();
        let mut l = vec![vec![0.0; n]; n];
        for i in 0..n {
            let (c, v) = lap.row(i);
            for (&j, &w) in c.iter().zip(v) {
                l[i][j as usize] = w;
            }
        }
        (0..n)
            .map(|k| {
                (0..n)
                    .map(|j| (0..n).map(|i| l[i][k] * l[i][j]).sum())
                    .collect()
            })
            .collect()
    }

    #[test]
    fn columns_and_diagonal_equal_the_dense_product() {
        for (mesh, rings) in [
            (torus(5.0, 2.0, 9, 7, DVec3::ZERO), 1),
            (torus(5.0, 2.0, 9, 7, DVec3::ZERO), 2),
            (icosphere(1, 3.0, DVec3::ZERO), 1),
        ] {
            let lap = Laplacian::uniform(&mesh, rings);
            let n = lap.n();
            let want = dense_ltl(&lap);
            let diag = ltl_diagonal(&lap);
            let mut cols = LtlColumns::new(n);
            let mut stored = 0;
            for j in 0..n {
                let col = cols.column(&lap, j, usize::MAX);
                let rows = col.rows.to_vec();
                let full: Vec<(u32, f64)> = rows.iter().map(|&k| (k, col.value(k))).collect();
                assert!(rows.windows(2).all(|w| w[0] < w[1]) && rows.contains(&(j as u32)));
                for k in 0..n {
                    let got = full.iter().find(|e| e.0 == k as u32).map_or(0.0, |e| e.1);
                    assert!((got - want[k][j]).abs() < 1e-14, "({k},{j}) rings {rings}");
                }
                assert!((diag[j] - want[j][j]).abs() < 1e-14);
                // The lower part is the full column's rows up to j, with the same values.
                // (In a work space of its own: this column was just computed in `cols`.)
                let mut own = LtlColumns::new(n);
                let lower = own.column(&lap, j, j);
                let want_lower: Vec<u32> =
                    rows.iter().copied().filter(|&k| k as usize <= j).collect();
                assert_eq!(lower.rows, &want_lower[..]);
                for &k in lower.rows {
                    let f = full.iter().find(|e| e.0 == k).unwrap().1;
                    assert_eq!(lower.value(k).to_bits(), f.to_bits());
                }
                stored += rows.len();
            }
            // Entries two rings apart (of the `rings`-ring relation) at most.
            assert!(stored > 7 * n && stored < n * n, "{stored}");
        }
    }

    #[test]
    fn an_isolated_vertex_has_an_empty_column_but_its_diagonal() {
        // Vertex 3 is in no face.
        let mesh = crate::Mesh::new(
            vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z],
            vec![[0, 1, 2]],
        )
        .unwrap();
        let lap = Laplacian::uniform(&mesh, 1);
        let mut cols = LtlColumns::new(4);
        let col = cols.column(&lap, 3, usize::MAX);
        assert_eq!(col.rows, &[3]);
        assert_eq!(col.value(3), 0.0);
        assert_eq!(ltl_diagonal(&lap)[3], 0.0);
        assert_eq!(cols.column(&lap, 0, usize::MAX).rows, &[0, 1, 2]);
    }
}
