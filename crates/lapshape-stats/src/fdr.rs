//! Benjamini–Hochberg false discovery rate (Benjamini & Hochberg 1995): q-values over the
//! vertices of one map.
//!
//! With the m p-values sorted ascending, p₍₁₎ ≤ … ≤ p₍ₘ₎, the q-value of rank k is
//! q₍ₖ₎ = min_{j ≥ k} min(1, m·p₍ⱼ₎ / j); rejecting every vertex with q ≤ α controls the FDR at α
//! for independent or positively dependent tests.

/// The BH q-value of every p-value (same order as `p`).
pub fn bh_qvalues(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]).then(a.cmp(&b)));
    let mut q = vec![0.0; m];
    let mut running = 1.0f64;
    for rank in (0..m).rev() {
        let i = order[rank];
        running = running.min((p[i] * m as f64 / (rank + 1) as f64).min(1.0));
        q[i] = running;
    }
    q
}
