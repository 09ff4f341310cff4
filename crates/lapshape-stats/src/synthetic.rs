//! Synthetic cohorts with known truth, for the tests, the calibration and the benchmark: smooth
//! Gaussian random fields on a mesh and the responses built from them.
//!
//! A smooth field is white noise convolved with a Gaussian kernel of the given full width at half
//! maximum (Euclidean distance between vertices, cut at 3σ), each row of the kernel scaled so the
//! field has unit variance at every vertex.

use faer::Mat;
use glam::DVec3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// A smoothing kernel on a set of vertices.
#[derive(Debug, Clone)]
pub struct SmoothKernel {
    rows: Vec<Vec<(u32, f64)>>,
}

impl SmoothKernel {
    /// The kernel of full width at half maximum `fwhm` on `positions`.
    pub fn new(positions: &[DVec3], fwhm: f64) -> Self {
        let sigma = fwhm / (8.0 * std::f64::consts::LN_2).sqrt();
        let cut2 = (3.0 * sigma).powi(2);
        let rows = positions
            .iter()
            .map(|p| {
                let mut r: Vec<(u32, f64)> = positions
                    .iter()
                    .enumerate()
                    .filter_map(|(j, q)| {
                        let d2 = p.distance_squared(*q);
                        (d2 <= cut2).then(|| (j as u32, (-d2 / (2.0 * sigma * sigma)).exp()))
                    })
                    .collect();
                let norm = r.iter().map(|(_, w)| w * w).sum::<f64>().sqrt();
                r.iter_mut().for_each(|(_, w)| *w /= norm);
                r
            })
            .collect();
        SmoothKernel { rows }
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether there is no vertex.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// One unit-variance smooth field from `rng`.
    pub fn field(&self, rng: &mut ChaCha8Rng) -> Vec<f64> {
        let white: Vec<f64> = (0..self.rows.len())
            .map(|_| StandardNormal.sample(rng))
            .collect();
        self.rows
            .iter()
            .map(|r| r.iter().map(|&(j, w)| w * white[j as usize]).sum())
            .collect()
    }
}

/// A deterministic generator for subject `i` of cohort `seed`.
pub fn subject_rng(seed: u64, i: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(i as u64);
    rng
}

/// Responses (n × V·dim) whose value for subject i, vertex v, component c is
/// `signal(i, v, c)` + `noise_sd` × a smooth unit-variance field (independent per subject and
/// component).
pub fn responses(
    kernel: &SmoothKernel,
    n: usize,
    dim: usize,
    noise_sd: f64,
    seed: u64,
    signal: impl Fn(usize, usize, usize) -> f64,
) -> Mat<f64> {
    let nv = kernel.len();
    let mut data = Mat::<f64>::zeros(n, nv * dim);
    for i in 0..n {
        let mut rng = subject_rng(seed, i);
        for c in 0..dim {
            let f = kernel.field(&mut rng);
            for v in 0..nv {
                data[(i, v * dim + c)] = signal(i, v, c) + noise_sd * f[v];
            }
        }
    }
    data
}
