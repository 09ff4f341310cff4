//! Exact low-rank (Woodbury) correction of a supernodal Cholesky factor for a changed diagonal.
//!
//! Within an α level the normal-equation matrix changes only on the diagonal: M = M_f + U D Uᵀ
//! where M_f = Pᵀ L Lᵀ P is the factored matrix, U = [e_i] over the k vertices whose constraint
//! flipped since the factorization and D = diag(±1) (+1: newly constrained). By the Woodbury
//! identity, with W = L⁻¹ P U (n×k) and the k×k capacitance C = D + WᵀW,
//!
//! ```text
//! M⁻¹ b = Pᵀ L⁻ᵀ (y − W C⁻¹ Wᵀ y),   y = L⁻¹ P b,
//! ```
//!
//! an exact solve (up to round-off) that costs one forward and one backward triangular solve
//! plus the k sparse columns of W. Column i of W, L⁻¹ e_p, is non-zero only on the supernodal
//! elimination-tree path from p to the root (about a quarter of L's entries at 8k vertices), so it
//! is computed by a sparse forward solve, cached for the life of the factor together with its
//! inner products (WᵀW), and reused while the vertex stays flipped.

// Index loops over parallel arrays (supernode blocks, right-hand sides) read clearer than zips.
#![allow(clippy::needless_range_loop)]

use faer::sparse::linalg::cholesky::supernodal::SymbolicSupernodalCholesky;
use rayon::prelude::*;

/// Forward solve L y = x in place (x in permuted order, three interleaved columns).
pub(crate) fn forward(sn: &SymbolicSupernodalCholesky<usize>, lv: &[f64], x: &mut [[f64; 3]]) {
    let (beg, end) = (sn.supernode_begin(), sn.supernode_end());
    let (cpr, cpv, ri) = (sn.col_ptr_for_row_idx(), sn.col_ptr_for_val(), sn.row_idx());
    for s in 0..sn.n_supernodes() {
        let (a, nc) = (beg[s], end[s] - beg[s]);
        let pat = &ri[cpr[s]..cpr[s + 1]];
        let nr = nc + pat.len();
        let blk = &lv[cpv[s]..cpv[s + 1]];
        for c in 0..nc {
            let col = &blk[c * nr..(c + 1) * nr];
            let d = col[c];
            let v = x[a + c];
            let v = [v[0] / d, v[1] / d, v[2] / d];
            x[a + c] = v;
            for r in c + 1..nc {
                let l = col[r];
                let t = &mut x[a + r];
                t[0] -= l * v[0];
                t[1] -= l * v[1];
                t[2] -= l * v[2];
            }
            for (idx, &row) in pat.iter().enumerate() {
                let l = col[nc + idx];
                let t = &mut x[row];
                t[0] -= l * v[0];
                t[1] -= l * v[1];
                t[2] -= l * v[2];
            }
        }
    }
}

/// Backward solve Lᵀ x = y in place.
pub(crate) fn backward(sn: &SymbolicSupernodalCholesky<usize>, lv: &[f64], x: &mut [[f64; 3]]) {
    let (beg, end) = (sn.supernode_begin(), sn.supernode_end());
    let (cpr, cpv, ri) = (sn.col_ptr_for_row_idx(), sn.col_ptr_for_val(), sn.row_idx());
    for s in (0..sn.n_supernodes()).rev() {
        let (a, nc) = (beg[s], end[s] - beg[s]);
        let pat = &ri[cpr[s]..cpr[s + 1]];
        let nr = nc + pat.len();
        let blk = &lv[cpv[s]..cpv[s + 1]];
        for c in (0..nc).rev() {
            let col = &blk[c * nr..(c + 1) * nr];
            let mut acc = x[a + c];
            for r in c + 1..nc {
                let l = col[r];
                let t = x[a + r];
                acc[0] -= l * t[0];
                acc[1] -= l * t[1];
                acc[2] -= l * t[2];
            }
            for (idx, &row) in pat.iter().enumerate() {
                let l = col[nc + idx];
                let t = x[row];
                acc[0] -= l * t[0];
                acc[1] -= l * t[1];
                acc[2] -= l * t[2];
            }
            let d = col[c];
            x[a + c] = [acc[0] / d, acc[1] / d, acc[2] / d];
        }
    }
}

/// One cached column of W: sorted permuted row indices and values of L⁻¹ e_p.
struct Column {
    idx: Vec<u32>,
    val: Vec<f64>,
}

/// The per-factor cache of W columns and of their inner products.
pub(crate) struct LowRank {
    /// Supernode of each permuted column.
    sup_of: Vec<u32>,
    /// Supernodal elimination-tree parent (u32::MAX at a root).
    parent: Vec<u32>,
    /// L entries a sparse forward solve touches from each supernode to the root.
    path_entries: Vec<f64>,
    /// Cache slot of each vertex (original index), u32::MAX when not cached.
    slot_of: Vec<u32>,
    cols: Vec<Column>,
    /// gram[a][b] = w_a · w_b for b ≤ a, NaN until a solve needs it.
    gram: Vec<Vec<f64>>,
    /// Unknowns (the order of the system).
    n: usize,
}

impl LowRank {
    pub(crate) fn new(sn: &SymbolicSupernodalCholesky<usize>) -> LowRank {
        let n = sn.nrows();
        let (beg, end) = (sn.supernode_begin(), sn.supernode_end());
        let (cpr, ri) = (sn.col_ptr_for_row_idx(), sn.row_idx());
        let mut sup_of = vec![0u32; n];
        for s in 0..sn.n_supernodes() {
            for j in beg[s]..end[s] {
                sup_of[j] = s as u32;
            }
        }
        let parent: Vec<u32> = (0..sn.n_supernodes())
            .map(|s| {
                if cpr[s + 1] > cpr[s] {
                    sup_of[ri[cpr[s]]]
                } else {
                    u32::MAX
                }
            })
            .collect();
        let mut path_entries = vec![0.0f64; sn.n_supernodes()];
        for s in (0..sn.n_supernodes()).rev() {
            let nc = (end[s] - beg[s]) as f64;
            let nr = nc + (cpr[s + 1] - cpr[s]) as f64;
            let up: &Vec<u32> = &parent;
            let above = match up[s] {
                u32::MAX => 0.0,
                q => path_entries[q as usize],
            };
            path_entries[s] = above + nc * nr;
        }
        LowRank {
            path_entries,
            sup_of,
            parent,
            slot_of: vec![u32::MAX; n],
            cols: Vec::new(),
            gram: Vec::new(),
            n,
        }
    }

    /// Forget every cached column (the factor changed).
    pub(crate) fn clear(&mut self) {
        self.slot_of.iter_mut().for_each(|s| *s = u32::MAX);
        self.cols.clear();
        self.gram.clear();
    }

    /// L entries the sparse solves of the not yet cached columns among `flips` would touch
    /// (an upper bound: whole supernodes along each path).
    pub(crate) fn new_column_cost(&self, flips: &[(usize, f64)], inv: &[usize]) -> f64 {
        flips
            .iter()
            .filter(|&&(v, _)| self.slot_of[v] == u32::MAX)
            .map(|&(v, _)| self.path_entries[self.sup_of[inv[v]] as usize])
            .sum()
    }

    /// Number of cached columns.
    pub(crate) fn cached(&self) -> usize {
        self.cols.len()
    }

    /// The cache slots of the vertices `flips` (vertex, d_i), ready for one solve: the columns
    /// L⁻¹ e_p not cached yet (p = `inv[v]`) are computed — independent sparse forward solves,
    /// in parallel — and appended in the order of `flips`; then the inner products among these
    /// slots not known yet are computed, in parallel over the slots. A column's inner products
    /// are only computed for the flip sets it is solved with (a vertex that flipped back keeps
    /// its column, but costs no inner products while it stays back). Each product is summed in
    /// one fixed order (`inner`), so the result does not depend on the number of threads or on
    /// the order the products were first needed in.
    fn slots(
        &mut self,
        sn: &SymbolicSupernodalCholesky<usize>,
        lv: &[f64],
        flips: &[(usize, f64)],
        inv: &[usize],
    ) -> Vec<usize> {
        let n = self.n;
        let new: Vec<(usize, usize)> = flips
            .iter()
            .filter(|&&(v, _)| self.slot_of[v] == u32::MAX)
            .map(|&(v, _)| (v, inv[v]))
            .collect();
        if !new.is_empty() {
            let (sup_of, parent) = (&self.sup_of, &self.parent);
            let fresh: Vec<Column> = new
                .par_iter()
                .map_init(
                    || vec![0.0f64; n],
                    |w, &(_, p)| sparse_column(sn, lv, sup_of, parent, w, p),
                )
                .collect();
            for ((v, _), col) in new.into_iter().zip(fresh) {
                let slot = self.cols.len();
                self.slot_of[v] = slot as u32;
                self.cols.push(col);
                self.gram.push(vec![f64::NAN; slot + 1]);
            }
        }
        let slots: Vec<usize> = flips
            .iter()
            .map(|&(v, _)| self.slot_of[v] as usize)
            .collect();
        // Per slot a, the slots b ≤ a of this set whose product w_a · w_b is not known yet.
        let mut sorted = slots.clone();
        sorted.sort_unstable();
        // (The repeated solves of one iteration, with one flip set, find every product known:
        // a scan, no allocation.)
        let missing: Vec<(usize, Vec<usize>)> = sorted
            .iter()
            .enumerate()
            .filter(|&(i, &a)| sorted[..=i].iter().any(|&b| self.gram[a][b].is_nan()))
            .map(|(i, &a)| {
                let row = &self.gram[a];
                (
                    a,
                    sorted[..=i]
                        .iter()
                        .copied()
                        .filter(|&b| row[b].is_nan())
                        .collect(),
                )
            })
            .collect();
        if !missing.is_empty() {
            let cols = &self.cols;
            let values: Vec<Vec<f64>> = missing
                .par_iter()
                .map_init(
                    || vec![0.0f64; n],
                    |w, (a, m)| {
                        let col = &cols[*a];
                        for (&j, &x) in col.idx.iter().zip(&col.val) {
                            w[j as usize] = x;
                        }
                        let out = m.iter().map(|&b| inner(&cols[b], w)).collect();
                        for &j in &col.idx {
                            w[j as usize] = 0.0;
                        }
                        out
                    },
                )
                .collect();
            for ((a, m), vals) in missing.iter().zip(values) {
                for (&b, v) in m.iter().zip(vals) {
                    self.gram[*a][b] = v;
                }
            }
        }
        slots
    }

    /// Solve M x = b exactly for M = M_f + Σ d_i e_i eᵢᵀ over `flips` = (vertex, d_i), given the
    /// factor (L values `lv`, permutation `fwd`/`inv`). `x` holds b on entry (original order,
    /// interleaved) and the solution on exit. `None` when the capacitance matrix is singular to
    /// working precision (the caller refactors).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn solve(
        &mut self,
        sn: &SymbolicSupernodalCholesky<usize>,
        lv: &[f64],
        fwd: &[usize],
        inv: &[usize],
        flips: &[(usize, f64)],
        x: &mut [[f64; 3]],
        y: &mut Vec<[f64; 3]>,
    ) -> Option<()> {
        let n = x.len();
        let k = flips.len();
        let slots = self.slots(sn, lv, flips, inv);
        y.clear();
        y.extend((0..n).map(|p| x[fwd[p]]));
        forward(sn, lv, y);
        // t = Wᵀ y (k×3), C = D + WᵀW.
        let mut c = vec![0.0f64; k * k];
        let mut t = vec![[0.0f64; 3]; k];
        for (a, &sa) in slots.iter().enumerate() {
            let col = &self.cols[sa];
            let mut acc = [0.0f64; 3];
            for (&j, &w) in col.idx.iter().zip(&col.val) {
                let yj = y[j as usize];
                acc[0] += w * yj[0];
                acc[1] += w * yj[1];
                acc[2] += w * yj[2];
            }
            t[a] = acc;
            for (b, &sb) in slots.iter().enumerate() {
                let g = if sa >= sb {
                    self.gram[sa][sb]
                } else {
                    self.gram[sb][sa]
                };
                c[a * k + b] = g;
            }
            c[a * k + a] += flips[a].1;
        }
        let z = dense_solve(&mut c, k, t)?;
        for (a, &sa) in slots.iter().enumerate() {
            let col = &self.cols[sa];
            let za = z[a];
            for (&j, &w) in col.idx.iter().zip(&col.val) {
                let yj = &mut y[j as usize];
                yj[0] -= w * za[0];
                yj[1] -= w * za[1];
                yj[2] -= w * za[2];
            }
        }
        backward(sn, lv, y);
        for p in 0..n {
            x[fwd[p]] = y[p];
        }
        Some(())
    }
}

/// The inner product w_b · w_a of the column `other` (w_b) with the column w_a scattered into
/// the dense `w`: summed over w_b's entries in their order, as every product of the cache is.
fn inner(other: &Column, w: &[f64]) -> f64 {
    other
        .idx
        .iter()
        .zip(&other.val)
        .map(|(&j, &x)| x * w[j as usize])
        .sum()
}

/// Column p of W, L⁻¹ e_p: a sparse forward solve along the supernodal elimination-tree path
/// from p's supernode (`sup_of`) to the root (`parent`), in the dense scratch `w` (n zeros on
/// entry and on exit).
fn sparse_column(
    sn: &SymbolicSupernodalCholesky<usize>,
    lv: &[f64],
    sup_of: &[u32],
    parent: &[u32],
    w: &mut [f64],
    p: usize,
) -> Column {
    let (beg, end) = (sn.supernode_begin(), sn.supernode_end());
    let (cpr, cpv, ri) = (sn.col_ptr_for_row_idx(), sn.col_ptr_for_val(), sn.row_idx());
    w[p] = 1.0;
    let mut idx = Vec::new();
    let mut s = sup_of[p] as usize;
    let mut first = p;
    loop {
        let (a, nc) = (beg[s], end[s] - beg[s]);
        let pat = &ri[cpr[s]..cpr[s + 1]];
        let nr = nc + pat.len();
        let blk = &lv[cpv[s]..cpv[s + 1]];
        for c in first - a..nc {
            let j = a + c;
            idx.push(j as u32);
            if w[j] == 0.0 {
                continue;
            }
            let col = &blk[c * nr..(c + 1) * nr];
            let v = w[j] / col[c];
            w[j] = v;
            for r in c + 1..nc {
                w[a + r] -= col[r] * v;
            }
            for (k, &row) in pat.iter().enumerate() {
                w[row] -= col[nc + k] * v;
            }
        }
        let up = parent[s];
        if up == u32::MAX {
            break;
        }
        s = up as usize;
        first = beg[s];
    }
    let val: Vec<f64> = idx
        .iter()
        .map(|&j| std::mem::replace(&mut w[j as usize], 0.0))
        .collect();
    Column { idx, val }
}

/// Gaussian elimination with partial pivoting on the k×k row-major `a`, three right-hand sides.
fn dense_solve(a: &mut [f64], k: usize, mut b: Vec<[f64; 3]>) -> Option<Vec<[f64; 3]>> {
    let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1.0);
    for p in 0..k {
        let piv = (p..k).max_by(|&x, &y| a[x * k + p].abs().total_cmp(&a[y * k + p].abs()))?;
        if a[piv * k + p].abs() <= 1e-13 * scale {
            return None;
        }
        if piv != p {
            for col in 0..k {
                a.swap(p * k + col, piv * k + col);
            }
            b.swap(p, piv);
        }
        let d = a[p * k + p];
        for r in p + 1..k {
            let f = a[r * k + p] / d;
            if f == 0.0 {
                continue;
            }
            for col in p..k {
                a[r * k + col] -= f * a[p * k + col];
            }
            let bp = b[p];
            let br = &mut b[r];
            br[0] -= f * bp[0];
            br[1] -= f * bp[1];
            br[2] -= f * bp[2];
        }
    }
    for p in (0..k).rev() {
        let mut acc = b[p];
        for col in p + 1..k {
            let f = a[p * k + col];
            acc[0] -= f * b[col][0];
            acc[1] -= f * b[col][1];
            acc[2] -= f * b[col][2];
        }
        let d = a[p * k + p];
        b[p] = [acc[0] / d, acc[1] / d, acc[2] / d];
    }
    Some(b)
}
