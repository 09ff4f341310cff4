//! The solver's one conjugate-gradient loop: M X = B for the normal-equation matrix
//! M = α² LᵀL + S + μI on the three coordinate columns at once (one vector per vertex), behind an
//! [`Operator`] (M·x: the assembled matrix or the matrix-free passes) and a [`Preconditioner`]
//! (the level's Cholesky factor, IC(0) or Jacobi).
//!
//! Each column stops when its sum of squared residuals is at most its limit ([`Stop`]); a column
//! without positive curvature (pᵀMp ≤ 0) takes no step in that iteration. Dot products are summed
//! in a fixed order ([`Sums`]), so every solve is bitwise reproducible for any thread count.

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

use glam::DVec3;
use rayon::prelude::*;

use super::strategy::TIKHONOV_MU;

/// Vertices per chunk of the parallel passes and of the chunked reductions.
pub(super) const CHUNK: usize = 2048;

/// `f(chunk index, chunk)` over `out` in chunks of [`CHUNK`], in parallel when `par`.
pub(super) fn each_chunk<T: Send>(
    out: &mut [T],
    par: bool,
    f: impl Fn(usize, &mut [T]) + Sync + Send,
) {
    if par {
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, o)| f(c, o));
    } else {
        out.chunks_mut(CHUNK).enumerate().for_each(|(c, o)| f(c, o));
    }
}

/// y = M·x for the matrix of a solve.
pub(super) trait Operator {
    /// Writes M·`x` into `y`; `scratch` (one vector per vertex) may be overwritten.
    fn apply(&self, x: &[DVec3], scratch: &mut [DVec3], y: &mut [DVec3]);
}

/// z = P⁻¹ r for a symmetric positive definite P ≈ M.
pub(super) trait Preconditioner {
    fn apply(&mut self, r: &[DVec3], z: &mut [DVec3]);
}

/// Jacobi: z = r / diag(M), diag(M)ⱼ = α² (LᵀL)ⱼⱼ + sⱼ + μ.
pub(super) struct Jacobi<'a> {
    /// α².
    pub a2: f64,
    /// The diagonal of LᵀL.
    pub ltl_diag: &'a [f64],
    /// The constrained set S.
    pub s: &'a [f64],
    /// Whether the pass runs on the thread pool.
    pub par: bool,
}

impl Preconditioner for Jacobi<'_> {
    fn apply(&mut self, r: &[DVec3], z: &mut [DVec3]) {
        let (a2, d, s) = (self.a2, self.ltl_diag, self.s);
        each_chunk(z, self.par, |c, out| {
            let base = c * CHUNK;
            for (q, o) in out.iter_mut().enumerate() {
                let j = base + q;
                *o = r[j] / (a2 * d[j] + s[j] + TIKHONOV_MU);
            }
        });
    }
}

/// How the dot products of a solve are summed (either way in a fixed order).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Sums {
    /// In index order, one running sum per column.
    Sequential,
    /// Over chunks of [`CHUNK`] vertices, then the chunks' sums in index order; on the thread
    /// pool when `parallel` (the same bits either way). The elementwise passes of the loop
    /// follow `parallel` too.
    Chunked { parallel: bool },
}

impl Sums {
    fn parallel(self) -> bool {
        matches!(self, Sums::Chunked { parallel: true })
    }

    /// Column-wise dot products of two per-vertex vector fields.
    fn dot(self, u: &[DVec3], v: &[DVec3]) -> DVec3 {
        let chunk = |(a, b): (&[DVec3], &[DVec3])| {
            a.iter().zip(b).fold(DVec3::ZERO, |s, (x, y)| s + *x * *y)
        };
        match self {
            Sums::Sequential => DVec3::new(
                u.iter().zip(v).map(|(a, b)| a.x * b.x).sum::<f64>(),
                u.iter().zip(v).map(|(a, b)| a.y * b.y).sum::<f64>(),
                u.iter().zip(v).map(|(a, b)| a.z * b.z).sum::<f64>(),
            ),
            Sums::Chunked { parallel: false } => u
                .chunks(CHUNK)
                .zip(v.chunks(CHUNK))
                .map(chunk)
                .fold(DVec3::ZERO, |s, x| s + x),
            Sums::Chunked { parallel: true } => {
                let partial: Vec<DVec3> = u
                    .par_chunks(CHUNK)
                    .zip(v.par_chunks(CHUNK))
                    .map(chunk)
                    .collect();
                partial.into_iter().fold(DVec3::ZERO, |s, x| s + x)
            }
        }
    }
}

/// When CG stops: a column is done when its sum of squared residuals rᵀr is at most
/// max(`relative`² · r₀ᵀr₀, `squares`), r₀ the residual at the start `x0`; the solve stops when
/// every column is done or after `max_iterations`.
#[derive(Debug, Clone, Copy)]
pub(super) struct Stop {
    /// The bound on rᵀr per column.
    pub squares: f64,
    /// Fraction of the initial residual's norm per column (0: none).
    pub relative: f64,
    /// Iteration cap.
    pub max_iterations: usize,
}

impl Stop {
    /// Stop at an RMS residual of `rms` per column over `n` vertices (or `relative` of the
    /// initial one): rᵀr ≤ `rms`² · n.
    pub fn rms(rms: f64, relative: f64, max_iterations: usize, n: usize) -> Stop {
        Stop {
            squares: rms * rms * n as f64,
            relative,
            max_iterations,
        }
    }

    /// Stop when √(rᵀr) ≤ `norm` exactly as that comparison decides (the largest rᵀr whose
    /// correctly rounded square root is at most `norm`; square roots are monotone), with no
    /// relative criterion.
    pub fn norm(norm: f64, max_iterations: usize) -> Stop {
        let squares = if norm.is_nan() || norm < 0.0 || norm == f64::INFINITY {
            norm
        } else {
            // Positive doubles are ordered as their bit patterns.
            let (up, down) = (
                |x: f64| f64::from_bits(x.to_bits() + 1),
                |x: f64| f64::from_bits(x.to_bits() - 1),
            );
            let mut x = norm * norm;
            while x > 0.0 && x.sqrt() > norm {
                x = down(x);
            }
            while x < f64::MAX && up(x).sqrt() <= norm {
                x = up(x);
            }
            x
        };
        Stop {
            squares,
            relative: 0.0,
            max_iterations,
        }
    }
}

/// The result of one solve.
pub(super) struct Outcome {
    pub x: Vec<DVec3>,
    pub iterations: usize,
    /// Every column reached its limit (else the cap stopped the solve; `x` is its last iterate).
    pub converged: bool,
}

/// Solve M X = B by preconditioned CG on the three columns, started at `x0`, or at `guess` when
/// its residual is smaller (summed over the columns); the stop's relative criterion is measured
/// from the residual at `x0` wherever CG starts.
pub(super) fn solve(
    op: &impl Operator,
    pre: &mut dyn Preconditioner,
    b: Vec<DVec3>,
    x0: &[DVec3],
    guess: Option<&[DVec3]>,
    stop: Stop,
    sums: Sums,
) -> Outcome {
    let n = x0.len();
    let par = sums.parallel();
    let dot = |u: &[DVec3], v: &[DVec3]| sums.dot(u, v);
    // Five vectors in all (peak memory): x, r (in b's storage), q = M·p, z = P⁻¹r (also the
    // scratch of M·p, dead while it runs) and p (the scratch of the start's products).
    let mut x = x0.to_vec();
    let mut q = vec![DVec3::ZERO; n];
    let mut z = vec![DVec3::ZERO; n];
    let mut p = vec![DVec3::ZERO; n];
    op.apply(&x, &mut p, &mut q);
    let guess = guess.filter(|g| g.len() == n);
    if let Some(g) = guess {
        // The guess's residual, in z.
        op.apply(g, &mut p, &mut z);
        for (zi, bi) in z.iter_mut().zip(&b) {
            *zi = *bi - *zi;
        }
    }
    let mut r = b;
    for (ri, qi) in r.iter_mut().zip(&q) {
        *ri -= *qi;
    }
    let mut rr = dot(&r, &r);
    let limit = (rr * stop.relative * stop.relative).max(DVec3::splat(stop.squares));
    if let Some(g) = guess {
        let rrg = dot(&z, &z);
        if rrg.element_sum() < rr.element_sum() {
            x.copy_from_slice(g);
            std::mem::swap(&mut r, &mut z);
            rr = rrg;
        }
    }
    pre.apply(&r, &mut z);
    p.copy_from_slice(&z);
    let mut rz = dot(&r, &z);
    let mut it = 0;
    let done = |rr: DVec3| rr.cmple(limit).all();
    while !done(rr) && it < stop.max_iterations {
        it += 1;
        op.apply(&p, &mut z, &mut q);
        let pq = dot(&p, &q);
        // Columns already converged (or without curvature) take no step.
        let active = rr.cmpgt(limit) & pq.cmpgt(DVec3::ZERO);
        let a = DVec3::select(active, rz / pq, DVec3::ZERO);
        let step = |c: usize, xs: &mut [DVec3], rs: &mut [DVec3]| {
            let base = c * CHUNK;
            for k in 0..xs.len() {
                xs[k] += a * p[base + k];
                rs[k] -= a * q[base + k];
            }
        };
        if par {
            x.par_chunks_mut(CHUNK)
                .zip(r.par_chunks_mut(CHUNK))
                .enumerate()
                .for_each(|(c, (xs, rs))| step(c, xs, rs));
        } else {
            x.chunks_mut(CHUNK)
                .zip(r.chunks_mut(CHUNK))
                .enumerate()
                .for_each(|(c, (xs, rs))| step(c, xs, rs));
        }
        rr = dot(&r, &r);
        if done(rr) {
            break;
        }
        pre.apply(&r, &mut z);
        let rz_new = dot(&r, &z);
        let beta = DVec3::select(active, rz_new / rz, DVec3::ZERO);
        rz = DVec3::select(active, rz_new, rz);
        each_chunk(&mut p, par, |c, ps| {
            let base = c * CHUNK;
            for k in 0..ps.len() {
                ps[k] = z[base + k] + beta * ps[k];
            }
        });
    }
    Outcome {
        x,
        iterations: it,
        converged: done(rr),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_norm_stop_decides_as_the_square_root_comparison() {
        for norm in [
            1e-7 * 3000f64.sqrt(),
            1e-7,
            0.1,
            1.0,
            2.0,
            3.3e-5,
            1e150,
            0.0,
        ] {
            let lim = Stop::norm(norm, 1).squares;
            assert!(lim.sqrt() <= norm, "{norm}");
            assert!(f64::from_bits(lim.to_bits() + 1).sqrt() > norm, "{norm}");
        }
        assert!(Stop::norm(f64::NAN, 1).squares.is_nan());
        assert_eq!(Stop::norm(f64::INFINITY, 1).squares, f64::INFINITY);
        assert_eq!(Stop::rms(0.5, 0.1, 3, 8).squares, 2.0);
    }

    /// M = diag(d) − a path graph's adjacency (d ≥ 3.5: diagonally dominant, so SPD).
    struct Tridiagonal(Vec<f64>);

    impl Operator for Tridiagonal {
        fn apply(&self, x: &[DVec3], _scratch: &mut [DVec3], y: &mut [DVec3]) {
            let n = x.len();
            for i in 0..n {
                let mut v = x[i] * self.0[i];
                if i > 0 {
                    v -= x[i - 1];
                }
                if i + 1 < n {
                    v -= x[i + 1];
                }
                y[i] = v;
            }
        }
    }

    #[test]
    fn every_summation_order_reaches_the_solution() {
        let n = 5000;
        let d: Vec<f64> = (0..n).map(|i| 4.5 + (i as f64 * 0.37).sin()).collect();
        let m = Tridiagonal(d.clone());
        let want: Vec<DVec3> = (0..n)
            .map(|i| DVec3::new(i as f64 * 1e-3, (i as f64 * 0.1).cos(), 1.0))
            .collect();
        let mut b = vec![DVec3::ZERO; n];
        m.apply(&want, &mut [], &mut b);
        let x0 = vec![DVec3::ZERO; n];
        let mut results = Vec::new();
        for sums in [
            Sums::Sequential,
            Sums::Chunked { parallel: false },
            Sums::Chunked { parallel: true },
        ] {
            let s = vec![0.0; n];
            let mut pre = Jacobi {
                a2: 1.0,
                ltl_diag: &d,
                s: &s,
                par: false,
            };
            let out = solve(
                &m,
                &mut pre,
                b.clone(),
                &x0,
                None,
                Stop::norm(1e-10, 500),
                sums,
            );
            assert!(out.converged, "{sums:?}");
            let err = out
                .x
                .iter()
                .zip(&want)
                .map(|(a, b)| (*a - *b).length())
                .fold(0.0, f64::max);
            assert!(err < 1e-10, "{sums:?}: {err:e}");
            results.push(out.x);
        }
        // The chunked sums give the same bits on the pool and on the calling thread.
        assert_eq!(results[1], results[2]);
        // A cap stops early and says so; a start at the solution needs no iteration.
        let mut pre = Jacobi {
            a2: 1.0,
            ltl_diag: &d,
            s: &vec![0.0; n],
            par: false,
        };
        let capped = solve(
            &m,
            &mut pre,
            b.clone(),
            &x0,
            None,
            Stop::norm(1e-12, 2),
            Sums::Sequential,
        );
        assert!(!capped.converged && capped.iterations == 2);
        let exact = solve(
            &m,
            &mut pre,
            b.clone(),
            &x0,
            Some(&want),
            Stop::rms(1e-9, 0.0, 9, n),
            Sums::Sequential,
        );
        assert!(exact.converged && exact.iterations == 0);
    }
}
