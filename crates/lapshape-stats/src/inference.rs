//! Permutation inference for one contrast at every vertex: Freedman–Lane (Freedman & Lane 1983;
//! Winkler et al. 2014) with family-wise error control by the maximum statistic over the vertices
//! (Nichols & Holmes 2002), for the vertex statistic, TFCE and cluster mass, and BH q-values.
//!
//! With the partition of [`crate::glm::Partition`], the data are reduced to the residuals of the
//! nuisance model, R_z = (I − Q_zQ_zᵀ) Y. A rearrangement (π, s) of [`crate::permutation`] gives the
//! data Y* = S P_π R_z + Q_zQ_zᵀY, and because Q_x ⊥ Q_z every statistic of the full model on Y*
//! needs only B = P̃ᵀ R_z, with P̃ the rows of [Q_z Q_x] rearranged by (π, s)⁻¹:
//! Q_xᵀY* = B_x, RSS = |R_z|² − |B_z|² − |B_x|² (and the same with outer products for a
//! 3-vector response). So a permutation costs one (p × n)·(n × m) product plus O(m) per vertex,
//! the data are never copied, and memory does not grow with the number of permutations: each
//! permutation leaves its maxima (three numbers) and increments a per-vertex exceedance count.
//!
//! p-values count the identity: p = #{j : T_j ≥ T_obs} / N over the N rearrangements (so p ≥ 1/N;
//! with exact enumeration p lies on the grid k/N). Signed statistics (t) are tested two-sided by
//! |t|, TFCE by |TFCE| of the two-sided map, cluster mass over clusters of either sign.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use rayon::prelude::*;

use lapshape::error::{Error, Result};

use crate::cluster::{Cluster, Clusterer};
use crate::design::{Contrast, Design};
use crate::fdr::bh_qvalues;
use crate::glm::{vertex_statistic, Partition, Response, Statistic};
use crate::permutation::{PermutationSet, Rearrangement, Scheme};
use crate::surface::Surface;
use crate::tfce::{Tfce, TfceParams};

/// Per-vertex responses of every subject: n × (V · dim), column v·dim + c.
#[derive(Debug, Clone)]
pub struct Responses {
    /// What the values are.
    pub response: Response,
    /// The data, subjects as rows.
    pub data: Mat<f64>,
}

impl Responses {
    /// Number of vertices.
    pub fn n_vertices(&self) -> usize {
        self.data.ncols() / self.response.dim()
    }
}

/// How to test.
#[derive(Debug, Clone, serde::Serialize)]
pub struct InferenceOptions {
    /// Rearrangements asked for (the identity included); fewer when they can all be enumerated.
    pub permutations: usize,
    /// Seed of the random rearrangements.
    pub seed: u64,
    /// TFCE with these exponents, or none.
    pub tfce: Option<TfceParams>,
    /// Cluster-forming threshold as an uncorrected parametric p-value, or none.
    pub cluster_p: Option<f64>,
    /// Force a scheme; by default sign flips when the effect of interest is the constant
    /// (a one-sample test), permutations otherwise.
    pub scheme: Option<Scheme>,
}

impl Default for InferenceOptions {
    fn default() -> Self {
        InferenceOptions {
            permutations: 5000,
            seed: 0,
            tfce: Some(TfceParams::default()),
            cluster_p: Some(0.001),
            scheme: None,
        }
    }
}

/// The null distributions of the maxima (one entry per rearrangement, the identity first).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct NullMaxima {
    /// max_v |T_v|.
    pub statistic: Vec<f64>,
    /// max_v |TFCE_v| (empty without TFCE).
    pub tfce: Vec<f64>,
    /// The largest cluster mass (empty without clusters).
    pub cluster_mass: Vec<f64>,
}

/// A cluster of the observed map with its family-wise p-value.
#[derive(Debug, Clone)]
pub struct ClusterResult {
    /// The cluster.
    pub cluster: Cluster,
    /// Fraction of rearrangements whose largest mass is at least this one's.
    pub p_fwe: f64,
}

/// Everything the test of one contrast on one response gives.
#[derive(Debug, Clone)]
pub struct ContrastResult {
    /// The statistic.
    pub statistic: Statistic,
    /// Numerator degrees of freedom.
    pub q: usize,
    /// Residual degrees of freedom.
    pub nu: usize,
    /// Permutations or sign flips.
    pub scheme: Scheme,
    /// Whether every distinct rearrangement was used.
    pub exact: bool,
    /// Number of rearrangements N.
    pub permutations: usize,
    /// The observed statistic per vertex.
    pub stat: Vec<f64>,
    /// Parametric p-value per vertex.
    pub p_parametric: Vec<f64>,
    /// Permutation p-value per vertex (uncorrected).
    pub p_uncorrected: Vec<f64>,
    /// Family-wise p-value of the vertex statistic (max-statistic).
    pub p_fwe: Vec<f64>,
    /// BH q-value of the uncorrected permutation p-values.
    pub q_fdr: Vec<f64>,
    /// The observed TFCE map (two-sided maps are signed).
    pub tfce: Option<Vec<f64>>,
    /// Family-wise p-value of TFCE.
    pub p_tfce_fwe: Option<Vec<f64>>,
    /// The cluster-forming threshold on the statistic (|t| for t).
    pub cluster_threshold: Option<f64>,
    /// Observed clusters by decreasing mass.
    pub clusters: Vec<ClusterResult>,
    /// Family-wise cluster p-value per vertex (1 outside clusters).
    pub p_cluster_fwe: Option<Vec<f64>>,
    /// Effect per vertex: cᵀβ̂ for q = 1 (mm; 3 values per vertex for the vector response),
    /// empty for q > 1.
    pub effect: Vec<f64>,
    /// Partial R² (t²/(t²+ν), qF/(qF+ν)) or, for the vector response, Pillai's trace over s.
    pub partial_r2: Vec<f64>,
    /// The null maxima.
    pub null: NullMaxima,
}

/// Test `contrast` of `design` on `responses` at every vertex of `surface`. `progress` is called
/// with the number of rearrangements finished so far and their total (from any thread).
pub fn infer(
    responses: &Responses,
    design: &Design,
    contrast: &Contrast,
    surface: &Surface,
    options: &InferenceOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<ContrastResult> {
    let n = design.n;
    let dim = responses.response.dim();
    let nv = responses.n_vertices();
    if responses.data.nrows() != n {
        return Err(Error::invalid_input(format!(
            "the responses have {} subjects but the design {n}",
            responses.data.nrows()
        )));
    }
    if nv != surface.n_vertices() {
        return Err(Error::invalid_input(format!(
            "the responses have {nv} vertices but the surface {}",
            surface.n_vertices()
        )));
    }
    if let Some(p) = options.cluster_p {
        if !(p > 0.0 && p < 1.0) {
            return Err(Error::invalid_input(format!(
                "the cluster-forming p-value {p} is not in (0, 1)"
            )));
        }
    }
    let part = Partition::new(design, contrast)?;
    let (k, q, nu) = (part.qz.len(), part.q(), part.nu);
    let statistic = Statistic::of(responses.response, q);
    if responses.response == Response::Vector && nu < 4 {
        return Err(Error::invalid_input(format!(
            "the 3-D displacement test needs at least 4 residual degrees of freedom (n − p = {nu})"
        )));
    }
    let scheme = options.scheme.unwrap_or_else(|| {
        let constant = part.qx.iter().all(|v| {
            let m = v.iter().sum::<f64>() / n as f64;
            v.iter().all(|x| (x - m).abs() <= 1e-9)
        });
        if constant {
            Scheme::SignFlip
        } else {
            Scheme::Permute
        }
    });
    let set = PermutationSet::new(scheme, &design.x, n, options.permutations, options.seed);
    let n_perm = set.len();

    // Residuals of the nuisance model: R_z = Y − Q_z (Q_zᵀ Y).
    let m = responses.data.ncols();
    let basis = Mat::from_fn(n, k + q, |i, j| {
        if j < k {
            part.qz[j][i]
        } else {
            part.qx[j - k][i]
        }
    });
    let mut rz = responses.data.clone();
    if k > 0 {
        let qz = basis.subcols(0, k);
        let mut a = Mat::<f64>::zeros(k, m);
        matmul(
            &mut a,
            Accum::Replace,
            qz.transpose(),
            &responses.data,
            1.0,
            Par::Seq,
        );
        matmul(&mut rz, Accum::Add, qz, &a, -1.0, Par::Seq);
    }
    // Per-vertex sums of squares / SSCP of R_z (invariant under rearrangement).
    let yty: Vec<f64> = (0..nv)
        .flat_map(|v| {
            let mut s = vec![0.0; dim * dim];
            for a in 0..dim {
                for b in 0..dim {
                    let (ca, cb) = (rz.col(v * dim + a), rz.col(v * dim + b));
                    s[a * dim + b] = (0..n).map(|i| ca[i] * cb[i]).sum();
                }
            }
            s
        })
        .collect();

    let two_sided = statistic.signed();
    let cluster_threshold = options.cluster_p.map(|p| statistic.threshold(p, q, nu));
    let ctx = Context {
        rz: &rz,
        basis: &basis,
        yty: &yty,
        set: &set,
        surface,
        statistic,
        k,
        q,
        nu,
        dim,
        tfce: options.tfce,
        cluster_threshold,
        two_sided,
    };

    // The observed maps.
    let mut st = State::new(&ctx);
    ctx.run(0, &mut st);
    let observed = st.stat.clone();
    let observed_tfce = options.tfce.map(|_| st.tfce_out.clone());
    let abs_obs: Vec<f64> = observed.iter().map(|x| x.abs()).collect();
    let effect_bx = st.b.clone();

    let done = std::sync::atomic::AtomicUsize::new(0);
    let merged = (0..n_perm)
        .into_par_iter()
        .fold(
            || {
                (
                    State::new(&ctx),
                    vec![0u32; nv],
                    Vec::<(usize, [f64; 3])>::new(),
                )
            },
            |(mut st, mut counts, mut maxima), j| {
                ctx.run(j, &mut st);
                for v in 0..nv {
                    if exceeds(st.stat[v].abs(), abs_obs[v]) {
                        counts[v] += 1;
                    }
                }
                maxima.push((j, [st.max_stat, st.max_tfce, st.max_mass]));
                let d = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                progress(d, n_perm);
                (st, counts, maxima)
            },
        )
        .map(|(_, c, m)| (c, m))
        .reduce(
            || (vec![0u32; nv], Vec::new()),
            |(mut ca, mut ma), (cb, mb)| {
                ca.iter_mut().zip(&cb).for_each(|(a, b)| *a += b);
                ma.extend(mb);
                (ca, ma)
            },
        );
    let (counts, mut maxima) = merged;
    maxima.sort_by_key(|(j, _)| *j);
    let null = NullMaxima {
        statistic: maxima.iter().map(|(_, m)| m[0]).collect(),
        tfce: if options.tfce.is_some() {
            maxima.iter().map(|(_, m)| m[1]).collect()
        } else {
            Vec::new()
        },
        cluster_mass: if cluster_threshold.is_some() {
            maxima.iter().map(|(_, m)| m[2]).collect()
        } else {
            Vec::new()
        },
    };

    let nf = n_perm as f64;
    let p_uncorrected: Vec<f64> = counts.iter().map(|&c| c as f64 / nf).collect();
    let p_fwe = fwe(&null.statistic, &abs_obs);
    let q_fdr = bh_qvalues(&p_uncorrected);
    let p_parametric = observed
        .iter()
        .map(|&x| statistic.p_value(x, q, nu))
        .collect();
    let p_tfce_fwe = observed_tfce.as_ref().map(|t| {
        let a: Vec<f64> = t.iter().map(|x| x.abs()).collect();
        fwe(&null.tfce, &a)
    });
    let mut clusters = Vec::new();
    let mut p_cluster_fwe = None;
    if let Some(u) = cluster_threshold {
        let mut cl = Clusterer::default();
        let mut sorted = null.cluster_mass.clone();
        sorted.sort_by(f64::total_cmp);
        let mut per_vertex = vec![1.0; nv];
        for c in cl.clusters(&observed, surface, u, two_sided) {
            let p = tail_fraction(&sorted, c.mass);
            for &v in &c.vertices {
                per_vertex[v as usize] = p;
            }
            clusters.push(ClusterResult {
                cluster: c,
                p_fwe: p,
            });
        }
        p_cluster_fwe = Some(per_vertex);
    }
    // Effect sizes.
    let effect = if q == 1 {
        (0..nv)
            .flat_map(|v| {
                (0..dim)
                    .map(|c| part.effect_scale * effect_bx[(k, v * dim + c)])
                    .collect::<Vec<_>>()
            })
            .collect()
    } else {
        Vec::new()
    };
    let nu_f = nu as f64;
    let partial_r2 = observed
        .iter()
        .map(|&x| match statistic {
            Statistic::T => x * x / (x * x + nu_f),
            Statistic::F => q as f64 * x / (q as f64 * x + nu_f),
            Statistic::T2 => x / (x + nu_f),
            Statistic::PillaiF => {
                let qf = q as f64;
                let s = qf.min(3.0);
                let mm = ((3.0 - qf).abs() - 1.0) / 2.0;
                let kk = (nu_f - 4.0) / 2.0;
                let (d1, d2) = (s * (2.0 * mm + s + 1.0), s * (2.0 * kk + s + 1.0));
                (s * x * d1 / (d2 + x * d1)) / s
            }
        })
        .collect();
    Ok(ContrastResult {
        statistic,
        q,
        nu,
        scheme,
        exact: set.is_exact(),
        permutations: n_perm,
        stat: observed,
        p_parametric,
        p_uncorrected,
        p_fwe,
        q_fdr,
        tfce: observed_tfce,
        p_tfce_fwe,
        cluster_threshold,
        clusters,
        p_cluster_fwe,
        effect,
        partial_r2,
        null,
    })
}

/// `a ≥ b` up to rounding (an equivalent rearrangement reproduces the observed value only to
/// the last bits).
#[inline]
fn exceeds(a: f64, b: f64) -> bool {
    a >= b - 1e-10 * b.abs()
}

/// Fraction of `null` at least each value of `observed`.
fn fwe(null: &[f64], observed: &[f64]) -> Vec<f64> {
    let mut sorted = null.to_vec();
    sorted.sort_by(f64::total_cmp);
    observed
        .iter()
        .map(|&x| tail_fraction(&sorted, x))
        .collect()
}

fn tail_fraction(sorted: &[f64], x: f64) -> f64 {
    let below = sorted.partition_point(|&m| !exceeds(m, x));
    (sorted.len() - below) as f64 / sorted.len() as f64
}

struct Context<'a> {
    rz: &'a Mat<f64>,
    basis: &'a Mat<f64>,
    yty: &'a [f64],
    set: &'a PermutationSet,
    surface: &'a Surface,
    statistic: Statistic,
    k: usize,
    q: usize,
    nu: usize,
    dim: usize,
    tfce: Option<TfceParams>,
    cluster_threshold: Option<f64>,
    two_sided: bool,
}

struct State {
    re: Rearrangement,
    p: Mat<f64>,
    b: Mat<f64>,
    stat: Vec<f64>,
    tfce: Tfce,
    tfce_out: Vec<f64>,
    clusterer: Clusterer,
    bz: Vec<f64>,
    bx: Vec<f64>,
    max_stat: f64,
    max_tfce: f64,
    max_mass: f64,
}

impl State {
    fn new(ctx: &Context) -> Self {
        let (n, pp) = (ctx.basis.nrows(), ctx.basis.ncols());
        let nv = ctx.surface.n_vertices();
        State {
            re: Rearrangement {
                perm: Vec::new(),
                signs: Vec::new(),
            },
            p: Mat::zeros(n, pp),
            b: Mat::zeros(pp, ctx.rz.ncols()),
            stat: vec![0.0; nv],
            tfce: Tfce::default(),
            tfce_out: vec![0.0; nv],
            clusterer: Clusterer::default(),
            bz: vec![0.0; ctx.k * ctx.dim],
            bx: vec![0.0; ctx.q * ctx.dim],
            max_stat: 0.0,
            max_tfce: 0.0,
            max_mass: 0.0,
        }
    }
}

impl Context<'_> {
    /// The statistic map of rearrangement `j` and its maxima, into `st`.
    fn run(&self, j: usize, st: &mut State) {
        self.set.get(j, &mut st.re);
        let (n, pp) = (self.basis.nrows(), self.basis.ncols());
        // P̃[π(i)] = s_i P[i], so that P̃ᵀ R_z = Pᵀ (S P_π R_z).
        for i in 0..n {
            let (dst, s) = (st.re.perm[i] as usize, st.re.signs[i]);
            for c in 0..pp {
                st.p[(dst, c)] = s * self.basis[(i, c)];
            }
        }
        matmul(
            &mut st.b,
            Accum::Replace,
            st.p.transpose(),
            self.rz,
            1.0,
            Par::Seq,
        );
        let dim = self.dim;
        let nv = st.stat.len();
        let mut max_stat = 0.0f64;
        for v in 0..nv {
            for r in 0..pp {
                for c in 0..dim {
                    let x = st.b[(r, v * dim + c)];
                    if r < self.k {
                        st.bz[r * dim + c] = x;
                    } else {
                        st.bx[(r - self.k) * dim + c] = x;
                    }
                }
            }
            let yty = &self.yty[v * dim * dim..(v + 1) * dim * dim];
            let t = vertex_statistic(self.statistic, &st.bz, &st.bx, yty, self.q, self.nu);
            st.stat[v] = t;
            max_stat = max_stat.max(t.abs());
        }
        st.max_stat = max_stat;
        st.max_tfce = 0.0;
        if let Some(params) = self.tfce {
            if self.two_sided {
                st.tfce
                    .enhance_two_sided(&st.stat, self.surface, params, &mut st.tfce_out);
            } else {
                st.tfce
                    .enhance(&st.stat, self.surface, params, 1.0, &mut st.tfce_out);
            }
            st.max_tfce = st.tfce_out.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        }
        st.max_mass = match self.cluster_threshold {
            Some(u) => st
                .clusterer
                .max_mass(&st.stat, self.surface, u, self.two_sided),
            None => 0.0,
        };
    }
}
