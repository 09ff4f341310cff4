//! The assembled backend of the normal equations (every [`SolveStrategy`] but
//! [`SolveStrategy::MatrixFree`]): LᵀL in a full symmetric CSC pattern, its symbolic Cholesky
//! analysis (once per fit), the numeric factor of M = α² LᵀL + S + μI, and the per-strategy
//! answers — refactor, low-rank (Woodbury) correction of the factor (module `lowrank`), or
//! conjugate gradients preconditioned with the level's factor.

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, LltRef, SymbolicCholesky,
    SymbolicCholeskyRaw,
};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par, Side};
use glam::DVec3;

use super::strategy::{SolveStrategy, SolverStats, TIKHONOV_MU};
use super::{cg, lowrank};
use crate::error::{Error, ErrorKind, Result};
use crate::laplacian::{Laplacian, LtlColumns};

/// The assembled normal-equation matrix of Eq. (3) for one mesh, with its symbolic
/// factorization (every strategy but [`SolveStrategy::MatrixFree`]).
pub(super) struct Direct {
    n: usize,
    /// Full symmetric CSC pattern of LᵀL (rows sorted in each column, diagonal included).
    col_ptr: Vec<usize>,
    pub(super) row_idx: Vec<usize>,
    /// Values of LᵀL in that pattern.
    ltl: Vec<f64>,
    /// Position of the diagonal entry of each column in `row_idx`.
    diag_pos: Vec<usize>,
    symbolic: SymbolicCholesky<usize>,
    /// Values of the current matrix M = α² LᵀL + S + μI.
    m_vals: Vec<f64>,
    /// The factored matrix: its L values, α and diagonal S.
    factor: Option<Factor>,
    strategy: SolveStrategy,
    /// Scratch memory of the triangular solves (three right-hand sides), allocated once.
    solve_mem: MemBuffer,
    /// CG stops when the RMS residual of every column is below this (mm; the matrix is O(1) on
    /// constrained vertices, so this bounds the RMS error of the solution in mm up to the
    /// conditioning of the unconstrained part).
    pub pcg_tolerance: f64,
    /// CG iterations after which the solver refactors instead.
    pub pcg_max_iterations: usize,
    /// [`SolveStrategy::Adaptive`]: refactor when more than this many vertices changed their
    /// constraint (S) since the factorization.
    pub refactor_flips: usize,
    /// [`SolveStrategy::Adaptive`]: refactor when the previous CG solve needed more than this
    /// many iterations.
    pub refactor_cg_iterations: usize,
    /// [`SolveStrategy::LowRank`]: the largest number of flipped constraints corrected by
    /// Woodbury before refactoring.
    pub max_rank: usize,
    /// [`SolveStrategy::LowRank`]: refactor when the sparse solves of one correction's new
    /// columns would touch more than this multiple of nnz(L) entries.
    pub max_new_column_work: f64,
    /// Fill-reducing permutation: permuted position p holds original index `perm_fwd[p]`.
    perm_fwd: Vec<usize>,
    perm_inv: Vec<usize>,
    /// Interleaved scratch of the low-rank solve.
    lr_scratch: Vec<[f64; 3]>,
    /// CG iterations of the previous solve answered by CG (0 after a direct solve).
    last_cg_iterations: usize,
    stats: SolverStats,
}

struct Factor {
    l_vals: Vec<f64>,
    alpha: f64,
    s: Vec<f64>,
    /// Woodbury column cache of this factor ([`SolveStrategy::LowRank`]).
    lowrank: Option<lowrank::LowRank>,
}

impl Direct {
    /// Assemble LᵀL of `lap` (`laplacian::ltl`) and its symbolic Cholesky analysis.
    pub(super) fn new(lap: &Laplacian, strategy: SolveStrategy) -> Result<Direct> {
        let n = lap.n();
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        let mut ltl = Vec::new();
        let mut diag_pos = Vec::with_capacity(n);
        let mut columns = LtlColumns::new(n);
        col_ptr.push(0);
        for j in 0..n {
            let column = columns.column(lap, j, usize::MAX);
            for &k in column.rows {
                if k as usize == j {
                    diag_pos.push(row_idx.len());
                }
                row_idx.push(k as usize);
                ltl.push(column.value(k));
            }
            col_ptr.push(row_idx.len());
        }
        let sym = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
        // The low-rank correction works on the supernodal layout, so it forces it (faer picks it
        // anyway beyond a few hundred vertices).
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: if strategy == SolveStrategy::LowRank {
                SupernodalThreshold::FORCE_SUPERNODAL
            } else {
                SupernodalThreshold::AUTO
            },
            ..Default::default()
        };
        let symbolic = factorize_symbolic_cholesky(sym, Side::Lower, Default::default(), params)
            .map_err(|e| {
                Error::new(
                    ErrorKind::Numerical,
                    format!("symbolic Cholesky analysis of the {n}×{n} system failed: {e:?}"),
                )
            })?;
        let (perm_fwd, perm_inv) = match symbolic.perm() {
            Some(p) => {
                let (f, i) = p.arrays();
                (f.to_vec(), i.to_vec())
            }
            None => ((0..n).collect(), (0..n).collect()),
        };
        let nnz = row_idx.len();
        let solve_mem = MemBuffer::try_new(symbolic.solve_in_place_scratch::<f64>(3, Par::Seq))
            .map_err(|_| Error::new(ErrorKind::Numerical, "out of memory for the solver"))?;
        Ok(Direct {
            solve_mem,
            n,
            col_ptr,
            row_idx,
            ltl,
            diag_pos,
            symbolic,
            m_vals: vec![0.0; nnz],
            factor: None,
            strategy,
            pcg_tolerance: 1e-7,
            pcg_max_iterations: 60,
            refactor_flips: 64,
            refactor_cg_iterations: usize::MAX,
            max_rank: 256,
            max_new_column_work: 16.0,
            perm_fwd,
            perm_inv,
            lr_scratch: Vec::new(),
            last_cg_iterations: 0,
            stats: SolverStats::default(),
        })
    }

    /// Number of unknown vertices.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Work counters so far.
    pub fn stats(&self) -> SolverStats {
        self.stats
    }

    /// Forget the current factorization, so the next solve factors (e.g. at a new α level).
    pub fn invalidate(&mut self) {
        self.factor = None;
    }

    /// LᵀL·X for one vector per vertex.
    pub fn ltl_apply(&self, x: &[DVec3]) -> Vec<DVec3> {
        (0..self.n)
            .map(|j| {
                let r = self.col_ptr[j]..self.col_ptr[j + 1];
                self.row_idx[r.clone()]
                    .iter()
                    .zip(&self.ltl[r])
                    .fold(DVec3::ZERO, |a, (&k, &v)| a + x[k] * v)
            })
            .collect()
    }

    /// [`NormalSystem::solve`] on the assembled matrix, for the right-hand side `rhs` (one vector
    /// per vertex); `v_cur` starts the CG strategies.
    pub(super) fn solve(
        &mut self,
        alpha: f64,
        s: &[f64],
        rhs: &[DVec3],
        v_cur: &[DVec3],
    ) -> Result<Vec<DVec3>> {
        let n = self.n;
        let a2 = alpha * alpha;
        // Column-major n×3, the layout of faer's triangular solves.
        let mut b = vec![0.0f64; 3 * n];
        for (i, r) in rhs.iter().enumerate() {
            b[i] = r.x;
            b[n + i] = r.y;
            b[2 * n + i] = r.z;
        }
        let flips = match &self.factor {
            Some(f) if f.alpha == alpha => Some(f.s.iter().zip(s).filter(|(a, b)| a != b).count()),
            _ => None,
        };
        let reuse = match (flips, self.strategy) {
            (Some(_), SolveStrategy::PerLevel) => true,
            (Some(k), SolveStrategy::Adaptive) => {
                k <= self.refactor_flips && self.last_cg_iterations <= self.refactor_cg_iterations
            }
            _ => false,
        };
        let lowrank_ok = self.strategy == SolveStrategy::LowRank
            && matches!(self.symbolic.raw(), SymbolicCholeskyRaw::Supernodal(_))
            && flips.is_some_and(|k| k <= self.max_rank);
        let x = if flips == Some(0) {
            self.last_cg_iterations = 0;
            self.stats.direct_solves += 1;
            self.factor_solve(b)
        } else if lowrank_ok {
            match self.lowrank_solve(s, &b) {
                Some(x) => {
                    self.stats.lowrank_solves += 1;
                    x
                }
                None => {
                    self.refactor(alpha, s)?;
                    self.stats.direct_solves += 1;
                    self.factor_solve(b)
                }
            }
        } else if reuse {
            let before = self.stats.pcg_iterations;
            let res = self.pcg(a2, s, rhs.to_vec(), v_cur);
            let its = self.stats.pcg_iterations - before;
            match res {
                Some(x) => {
                    self.last_cg_iterations = its;
                    self.stats.pcg_solves += 1;
                    return Ok(x);
                }
                None => {
                    self.last_cg_iterations = 0;
                    self.refactor(alpha, s)?;
                    self.stats.direct_solves += 1;
                    self.factor_solve(b)
                }
            }
        } else {
            self.last_cg_iterations = 0;
            self.refactor(alpha, s)?;
            self.stats.direct_solves += 1;
            self.factor_solve(b)
        };
        Ok((0..n)
            .map(|i| DVec3::new(x[i], x[n + i], x[2 * n + i]))
            .collect())
    }

    fn fill_matrix(&mut self, a2: f64, s: &[f64]) {
        for (m, l) in self.m_vals.iter_mut().zip(&self.ltl) {
            *m = a2 * l;
        }
        for j in 0..self.n {
            self.m_vals[self.diag_pos[j]] += s[j] + TIKHONOV_MU;
        }
    }

    fn refactor(&mut self, alpha: f64, s: &[f64]) -> Result<()> {
        self.fill_matrix(alpha * alpha, s);
        let n = self.n;
        let (mut l_vals, mut lowrank) = match self.factor.take() {
            Some(f) => (f.l_vals, f.lowrank),
            None => (vec![0.0f64; self.symbolic.len_val()], None),
        };
        let sym = SymbolicSparseColMatRef::new_checked(n, n, &self.col_ptr, None, &self.row_idx);
        let a = SparseColMatRef::new(sym, &self.m_vals);
        let mut mem = MemBuffer::try_new(
            self.symbolic
                .factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()),
        )
        .map_err(|_| {
            Error::new(
                ErrorKind::Numerical,
                "out of memory for the Cholesky factor",
            )
        })?;
        self.symbolic
            .factorize_numeric_llt(
                &mut l_vals,
                a,
                Side::Lower,
                Default::default(),
                Par::Seq,
                MemStack::new(&mut mem),
                Default::default(),
            )
            .map_err(|e| {
                Error::new(
                    ErrorKind::Numerical,
                    format!("the normal-equation matrix is not positive definite: {e:?}"),
                )
            })?;
        self.stats.numeric_factorizations += 1;
        if let Some(lr) = lowrank.as_mut() {
            lr.clear();
        }
        self.factor = Some(Factor {
            l_vals,
            alpha,
            s: s.to_vec(),
            lowrank,
        });
        Ok(())
    }

    /// Solve with the stored factor, in place on a column-major n×k buffer.
    fn factor_apply(&mut self, b: &mut [f64]) {
        let f = self.factor.as_ref().expect("factor present");
        let llt = LltRef::new(&self.symbolic, &f.l_vals);
        let rhs = MatMut::from_column_major_slice_mut(b, self.n, 3);
        llt.solve_in_place_with_conj(Conj::No, rhs, Par::Seq, MemStack::new(&mut self.solve_mem));
    }

    /// Exact solve for the flipped diagonal by a Woodbury correction of the stored factor
    /// (column-major `b`, three columns); `None` if the capacitance matrix is singular.
    fn lowrank_solve(&mut self, s: &[f64], b: &[f64]) -> Option<Vec<f64>> {
        let n = self.n;
        let SymbolicCholeskyRaw::Supernodal(sn) = self.symbolic.raw() else {
            return None;
        };
        let f = self.factor.as_mut()?;
        let flips: Vec<(usize, f64)> = (0..n)
            .filter(|&i| f.s[i] != s[i])
            .map(|i| (i, s[i] - f.s[i]))
            .collect();
        let lr = f.lowrank.get_or_insert_with(|| lowrank::LowRank::new(sn));
        // Measured on the C2 phantom (docs/fit.md): a numeric factorization costs about as much
        // as sparse column solves touching 16–20 × nnz(L) entries (by this upper bound). Refactor
        // (which also resets the flip set) once this solve's new columns would cost more.
        if lr.new_column_cost(&flips, &self.perm_inv)
            > self.max_new_column_work * f.l_vals.len() as f64
        {
            return None;
        }
        let before = lr.cached();
        let mut x: Vec<[f64; 3]> = (0..n).map(|i| [b[i], b[n + i], b[2 * n + i]]).collect();
        let ok = lr.solve(
            sn,
            &f.l_vals,
            &self.perm_fwd,
            &self.perm_inv,
            &flips,
            &mut x,
            &mut self.lr_scratch,
        );
        self.stats.lowrank_columns += lr.cached() - before;
        ok?;
        let mut out = vec![0.0f64; 3 * n];
        for i in 0..n {
            out[i] = x[i][0];
            out[n + i] = x[i][1];
            out[2 * n + i] = x[i][2];
        }
        Some(out)
    }

    fn factor_solve(&mut self, mut b: Vec<f64>) -> Vec<f64> {
        self.factor_apply(&mut b);
        b
    }

    /// Conjugate gradients (module `cg`) on the three columns, preconditioned by the stored
    /// factor, started at `x0`, until the RMS residual of every column is at most
    /// `pcg_tolerance` (the norm test √(rᵀr) ≤ tolerance · √n). `None` if they did not reach it
    /// within `pcg_max_iterations` (their iterations are counted either way).
    fn pcg(&mut self, a2: f64, s: &[f64], b: Vec<DVec3>, x0: &[DVec3]) -> Option<Vec<DVec3>> {
        let n = self.n;
        let stop = cg::Stop::norm(
            self.pcg_tolerance * (n as f64).sqrt(),
            self.pcg_max_iterations,
        );
        let f = self.factor.as_ref().expect("factor present");
        let m = Assembled {
            col_ptr: &self.col_ptr,
            row_idx: &self.row_idx,
            ltl: &self.ltl,
            a2,
            s,
        };
        let mut pre = FactorPreconditioner {
            llt: LltRef::new(&self.symbolic, &f.l_vals),
            mem: &mut self.solve_mem,
            buf: vec![0.0; 3 * n],
        };
        let out = cg::solve(&m, &mut pre, b, x0, None, stop, cg::Sums::Sequential);
        self.stats.pcg_iterations += out.iterations;
        out.converged.then_some(out.x)
    }
}

/// M = α² LᵀL + S + μI on the assembled LᵀL (one pass over its columns, three coordinates).
struct Assembled<'a> {
    col_ptr: &'a [usize],
    row_idx: &'a [usize],
    ltl: &'a [f64],
    a2: f64,
    s: &'a [f64],
}

impl cg::Operator for Assembled<'_> {
    fn apply(&self, x: &[DVec3], _scratch: &mut [DVec3], y: &mut [DVec3]) {
        for j in 0..y.len() {
            let r = self.col_ptr[j]..self.col_ptr[j + 1];
            let acc = self.row_idx[r.clone()]
                .iter()
                .zip(&self.ltl[r])
                .fold(DVec3::ZERO, |a, (&k, &v)| a + x[k] * v);
            y[j] = acc * self.a2 + x[j] * (self.s[j] + TIKHONOV_MU);
        }
    }
}

/// z = (LLᵀ)⁻¹ r by the level's Cholesky factor (faer's triangular solves on a column-major
/// copy).
struct FactorPreconditioner<'a> {
    llt: LltRef<'a, usize, f64>,
    mem: &'a mut MemBuffer,
    /// Column-major n×3 scratch.
    buf: Vec<f64>,
}

impl cg::Preconditioner for FactorPreconditioner<'_> {
    fn apply(&mut self, r: &[DVec3], z: &mut [DVec3]) {
        let n = r.len();
        for (i, v) in r.iter().enumerate() {
            self.buf[i] = v.x;
            self.buf[n + i] = v.y;
            self.buf[2 * n + i] = v.z;
        }
        let rhs = MatMut::from_column_major_slice_mut(&mut self.buf, n, 3);
        self.llt
            .solve_in_place_with_conj(Conj::No, rhs, Par::Seq, MemStack::new(self.mem));
        for (i, o) in z.iter_mut().enumerate() {
            *o = DVec3::new(self.buf[i], self.buf[n + i], self.buf[2 * n + i]);
        }
    }
}
