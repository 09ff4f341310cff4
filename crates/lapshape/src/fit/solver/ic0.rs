//! Zero-fill incomplete Cholesky, IC(0), of the normal-equation matrix M = α²LᵀL + S + μI on
//! the pattern of LᵀL: the preconditioner of the matrix-free solver (module `matrix_free`).
//!
//! Only the lower triangle of the pattern is stored (vertex pairs at most two rings apart, the
//! diagonal last in each row), with the factor's values in single precision (the factor only
//! preconditions; the arithmetic is double): 8 bytes per stored entry, about 80 bytes per vertex
//! for the 1-ring Laplacian. LᵀL's values are recomputed from the neighbour lists row by row at
//! each factorization (`laplacian::ltl`) instead of stored (they cost as much as the
//! factorization's own loop).
//! The factor LₙLₙᵀ ≈ M keeps only the entries of the pattern (no fill), so factoring
//! costs O(Σ row²) and applying it two sparse triangular sweeps; it is recomputed whenever α or the
//! constrained set changed. M is not an M-matrix (LᵀL has positive entries between vertices two
//! rings apart), so IC(0) can meet a non-positive pivot; then the diagonal is scaled by 1 + σ
//! (σ = 10⁻³, growing fourfold) until it succeeds — a standard shifted IC, still a symmetric
//! positive definite preconditioner.
//!
//! Everything runs sequentially in index order: bitwise reproducible.

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

use glam::DVec3;

use super::strategy::TIKHONOV_MU;
use crate::laplacian::{LtlColumns, UniformRows};

/// The largest diagonal shift tried before giving up on IC(0).
const MAX_SHIFT: f64 = 1.0;

/// IC(0) factor of M on the lower pattern of LᵀL.
pub(super) struct Ic0 {
    n: usize,
    /// Row i of the lower pattern: `cols[offsets[i]..offsets[i + 1]]`, ascending, ending with i.
    offsets: Vec<u32>,
    cols: Vec<u32>,
    /// Factor values in the pattern (single precision; valid when `made_for` is set).
    fac: Vec<f32>,
    /// α and the diagonal S the factor was made for.
    made_for: Option<(f64, Vec<f64>)>,
    /// Diagonal shift σ of the last successful factorization.
    shift: f64,
}

impl Ic0 {
    /// The lower pattern of LᵀL for the uniform Laplacian `op`.
    pub fn new<R: UniformRows + ?Sized>(op: &R) -> Ic0 {
        let n = op.n();
        let mut offsets = Vec::with_capacity(n + 1);
        let mut cols: Vec<u32> = Vec::new();
        let mut ltl = LtlColumns::new(n);
        offsets.push(0u32);
        for i in 0..n {
            // Row i of the lower triangle is column i above the diagonal (LᵀL is symmetric).
            cols.extend_from_slice(ltl.column(op, i, i).rows);
            offsets.push(cols.len() as u32);
        }
        cols.shrink_to_fit();
        let fac = vec![0.0f32; cols.len()];
        Ic0 {
            n,
            offsets,
            cols,
            fac,
            made_for: None,
            shift: 0.0,
        }
    }

    /// Make sure the factor is that of α and `s` for the operator `op` it was made from; false if
    /// IC(0) failed for every shift tried (the caller then preconditions otherwise).
    pub fn refresh<R: UniformRows + ?Sized>(&mut self, op: &R, alpha: f64, s: &[f64]) -> bool {
        // Refactoring costs about ten CG iterations; keeping the factor of an older constrained
        // set saved no iterations on the C2 phantom and let the solution drift further from the
        // exact one (the relative stop then lands elsewhere), so any change refactors.
        if let Some((a, s0)) = &self.made_for {
            if *a == alpha && s0.as_slice() == s {
                return true;
            }
        }
        self.made_for = None;
        let mut shift = self.shift * 0.25;
        // One work space for every attempt: a retry repeats the columns of the failed attempt,
        // so the LᵀL entries that attempt's last writer left behind are summed twice (see
        // `LtlColumns`); the factor is still a symmetric preconditioner and CG converges to the
        // same tolerance.
        let mut ltl = LtlColumns::new(self.n);
        loop {
            if self.factor(op, &mut ltl, alpha * alpha, s, shift) {
                self.shift = shift;
                self.made_for = Some((alpha, s.to_vec()));
                return true;
            }
            shift = if shift == 0.0 { 1e-3 } else { shift * 4.0 };
            if shift > MAX_SHIFT {
                return false;
            }
        }
    }

    /// IC(0) of α²LᵀL + S + μI with its diagonal scaled by 1 + `shift`; false at a pivot that is
    /// not positive. LᵀL's entries are recomputed row by row (not stored) and rounded to single
    /// precision, as the factor's are.
    fn factor<R: UniformRows + ?Sized>(
        &mut self,
        op: &R,
        cols: &mut LtlColumns,
        a2: f64,
        s: &[f64],
        shift: f64,
    ) -> bool {
        for i in 0..self.n {
            let (start, end) = (self.offsets[i] as usize, self.offsets[i + 1] as usize);
            let last = end - 1;
            let column = cols.column(op, i, i);
            let ltl = |k: u32| f64::from(column.value(k) as f32);
            for p in start..last {
                let k = self.cols[p] as usize;
                // v = a_ik − Σ_{j<k} L_ij L_kj over j in both rows.
                let mut v = a2 * ltl(k as u32);
                let (ks, ke) = (self.offsets[k] as usize, self.offsets[k + 1] as usize - 1);
                let (mut a, mut b) = (start, ks);
                while a < p && b < ke {
                    let (ca, cb) = (self.cols[a], self.cols[b]);
                    if ca == cb {
                        v -= f64::from(self.fac[a]) * f64::from(self.fac[b]);
                        a += 1;
                        b += 1;
                    } else if ca < cb {
                        a += 1;
                    } else {
                        b += 1;
                    }
                }
                self.fac[p] = (v / f64::from(self.fac[ke])) as f32;
            }
            let a_ii = (a2 * ltl(i as u32) + s[i] + TIKHONOV_MU) * (1.0 + shift);
            let d = a_ii
                - self.fac[start..last]
                    .iter()
                    .map(|&f| f64::from(f) * f64::from(f))
                    .sum::<f64>();
            if d.is_nan() || d <= 1e-12 * a_ii {
                return false;
            }
            self.fac[last] = d.sqrt() as f32;
        }
        true
    }

    /// z = (LₙLₙᵀ)⁻¹ r by a forward and a backward sweep, three columns at once.
    pub fn apply(&self, r: &[DVec3], z: &mut [DVec3]) {
        for i in 0..self.n {
            let (start, last) = (self.offsets[i] as usize, self.offsets[i + 1] as usize - 1);
            let mut v = r[i];
            for p in start..last {
                v -= z[self.cols[p] as usize] * f64::from(self.fac[p]);
            }
            z[i] = v / f64::from(self.fac[last]);
        }
        for i in (0..self.n).rev() {
            let (start, last) = (self.offsets[i] as usize, self.offsets[i + 1] as usize - 1);
            let zi = z[i] / f64::from(self.fac[last]);
            z[i] = zi;
            for p in start..last {
                z[self.cols[p] as usize] -= zi * f64::from(self.fac[p]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laplacian::Laplacian;
    use crate::shapes::torus;

    /// IC(0)'s defining property: LₙLₙᵀ equals M on every entry of the pattern (without a
    /// shift), and the pattern is exactly that of LᵀL (entries two rings apart at most).
    #[test]
    fn factor_reproduces_the_matrix_on_its_pattern() {
        let mesh = torus(5.0, 2.0, 9, 7, DVec3::ZERO);
        let n = mesh.n_vertices();
        let lap = Laplacian::uniform(&mesh, 1);
        let mut ic = Ic0::new(&lap);
        let s: Vec<f64> = (0..n).map(|i| if i % 4 == 0 { 0.0 } else { 1.0 }).collect();
        let alpha = 3.0;
        assert!(ic.refresh(&lap, alpha, &s));
        // Dense M = α²LᵀL + S + μI.
        let mut l = vec![vec![0.0; n]; n];
        for i in 0..n {
            let (c, v) = lap.row(i);
            for (&j, &x) in c.iter().zip(v) {
                l[i][j as usize] = x;
            }
        }
        let m = |i: usize, k: usize| {
            let ltl: f64 = (0..n).map(|j| l[j][i] * l[j][k]).sum();
            alpha * alpha * ltl + if i == k { s[i] + TIKHONOV_MU } else { 0.0 }
        };
        let row = |i: usize| ic.offsets[i] as usize..ic.offsets[i + 1] as usize;
        let entry = |i: usize, k: usize| -> f64 {
            row(i)
                .find(|&p| ic.cols[p] as usize == k)
                .map_or(0.0, |p| f64::from(ic.fac[p]))
        };
        let mut in_pattern = 0;
        for i in 0..n {
            for k in 0..=i {
                let stored = row(i).any(|p| ic.cols[p] as usize == k);
                if !stored {
                    // Outside the pattern, LᵀL itself is zero.
                    assert!(m(i, k).abs() < 1e-12, "({i},{k}) missing from the pattern");
                    continue;
                }
                in_pattern += 1;
                let llt: f64 = (0..=k).map(|j| entry(i, j) * entry(k, j)).sum();
                // Single-precision storage: relative to the diagonal's scale.
                let scale = m(i, i).max(m(k, k));
                assert!(
                    (llt - m(i, k)).abs() < 1e-6 * scale,
                    "({i},{k}): {llt} vs {}",
                    m(i, k)
                );
            }
        }
        assert!(in_pattern > 5 * n);
        assert_eq!(ic.shift, 0.0);
        // Applying the factor inverts LₙLₙᵀ.
        let r: Vec<DVec3> = (0..n)
            .map(|i| DVec3::new(i as f64, 1.0, (i as f64).sin()))
            .collect();
        let mut z = vec![DVec3::ZERO; n];
        ic.apply(&r, &mut z);
        // y = Lₙᵀz, then Lₙy must give r back.
        let y: Vec<DVec3> = (0..n)
            .map(|j| (j..n).fold(DVec3::ZERO, |a, i| a + z[i] * entry(i, j)))
            .collect();
        for i in 0..n {
            let back = (0..=i).fold(DVec3::ZERO, |a, j| a + y[j] * entry(i, j));
            assert!((back - r[i]).length() < 1e-9 * (1.0 + r[i].length()));
        }
    }
}
