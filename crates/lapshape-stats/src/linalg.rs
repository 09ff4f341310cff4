//! Small dense linear algebra: Gram–Schmidt bases, dot products, and the symmetric eigen
//! decomposition (faer, sequential) the shape model and GPA's scaling step share.

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{self_adjoint_evd, self_adjoint_evd_scratch, ComputeEigenvectors};
use faer::{Mat, Par};
use lapshape::error::{Error, ErrorKind, Result};

/// An orthonormal basis of span(`vectors`) orthogonal to the (orthonormal) `against`, by
/// modified Gram–Schmidt with one re-orthogonalization; vectors whose remaining norm is below
/// 1e-10 of their original norm are dependent and dropped.
pub fn orthonormal_basis(vectors: &[Vec<f64>], against: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut basis: Vec<Vec<f64>> = Vec::new();
    for v in vectors {
        let norm0 = dot(v, v).sqrt();
        if norm0 == 0.0 {
            continue;
        }
        let mut w = v.clone();
        for _ in 0..2 {
            for b in against.iter().chain(basis.iter()) {
                let c = dot(&w, b);
                for (wi, bi) in w.iter_mut().zip(b) {
                    *wi -= c * bi;
                }
            }
        }
        let norm = dot(&w, &w).sqrt();
        if norm > 1e-10 * norm0 {
            w.iter_mut().for_each(|x| *x /= norm);
            basis.push(w);
        }
    }
    basis
}

/// The dot product of two equally long vectors.
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Eigenvalues (descending, clamped at 0) and eigenvectors of a symmetric matrix (faer,
/// sequential).
pub fn eigen_descending(g: &Mat<f64>, what: &str) -> Result<(Vec<f64>, Vec<Vec<f64>>)> {
    let n = g.nrows();
    let mut s = Diag::<f64>::zeros(n);
    let mut u = Mat::<f64>::zeros(n, n);
    let mut buf = MemBuffer::new(self_adjoint_evd_scratch::<f64>(
        n,
        ComputeEigenvectors::Yes,
        Par::Seq,
        Default::default(),
    ));
    self_adjoint_evd(
        g.as_ref(),
        s.as_mut(),
        Some(u.as_mut()),
        Par::Seq,
        MemStack::new(&mut buf),
        Default::default(),
    )
    .map_err(|e| {
        Error::new(
            ErrorKind::Numerical,
            format!("{what} failed ({e:?}); check the shapes for extreme coordinates"),
        )
    })?;
    // Ascending eigenvalues: walk from the last.
    let values = (0..n).rev().map(|k| s[k].max(0.0)).collect();
    let vectors = (0..n)
        .rev()
        .map(|k| (0..n).map(|i| u[(i, k)]).collect())
        .collect();
    Ok((values, vectors))
}
