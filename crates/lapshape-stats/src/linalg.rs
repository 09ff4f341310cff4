//! Small dense linear algebra on plain vectors: Gram–Schmidt bases and dot products.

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
