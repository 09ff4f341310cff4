//! Generalized Procrustes analysis (GPA) of shapes in point correspondence.
//!
//! Each subject `i` is a configuration `X_i` of the same `V` vertices. GPA finds for every subject
//! a similarity (or rigid) transform so that the transformed configurations agree as well as
//! possible, in the least-squares sense of Gower (1975):
//!
//! ```text
//! minimise  G = Σ_i Σ_v |a_iv − ā_v|²,   a_iv = s_i R_i x_iv + t_i,   ā = (1/n) Σ_i a_i,
//! ```
//!
//! over proper rotations `R_i` (det +1), translations `t_i` and — for similarity GPA — scales
//! `s_i` under the size constraint `Σ_i s_i² |X_i − c_i|² = n` on the centred, unit-size inputs
//! (without it the minimum is the collapse `s_i = 0`).
//!
//! The algorithm (Gower 1975, with the scaling step of ten Berge 1977):
//! 1. centre every shape at its centroid `c_i`; its centroid size is `S_i = sqrt(Σ_v |x_iv − c_i|²)`;
//!    for similarity GPA divide it by `S_i`;
//! 2. rotate every shape onto the target (first the initial reference, then the current mean) by
//!    the Kabsch/Umeyama rotation ([`optimal_rotation`]);
//! 3. similarity GPA: rescale by ten Berge's optimal factors
//!    `β_i = sqrt(Σ_j |a_j|²) φ_i / |a_i|`, `φ` the leading eigenvector of the correlation matrix
//!    `Φ_ij = ⟨a_i, a_j⟩ / (|a_i| |a_j|)`; this minimises `G` over the scales under the constraint;
//! 4. record `G` and repeat from 2 until no shape moves by more than `tolerance` times its size.
//!
//! Each step minimises `G` over one block of unknowns, so `G` never increases from one iteration
//! to the next.
//!
//! **The frame of the result.** GPA fixes the shapes only up to one common similarity transform.
//! This implementation fixes it so that the result depends on the cohort alone, not on the input
//! order nor on the initial reference, and stays in the inputs' coordinates and units:
//! - position: every aligned shape is centred at the mean of the input centroids `(1/n) Σ_i c_i`;
//! - orientation: the common rotation `Q` that best fits the mean shape to the inputs,
//!   `Q = argmax_Q Σ_i ⟨Q ā, (X_i − c_i)/S_i⟩` (the Kabsch rotation of the mean onto the sum of the
//!   centred unit-size inputs); a cohort fitted in one scanner frame keeps its anatomical axes;
//! - size (similarity GPA): a common factor gives the mean shape the mean input centroid size
//!   `(1/n) Σ_i S_i`, so aligned shapes are in millimetres; rigid GPA changes no size.
//!
//! References: Gower J.C. (1975), Generalized Procrustes analysis, Psychometrika 40:33–51.
//! ten Berge J.M.F. (1977), Orthogonal Procrustes rotation for two or more matrices,
//! Psychometrika 42:267–276. Umeyama S. (1991), Least-squares estimation of transformation
//! parameters between two point patterns, IEEE TPAMI 13(4):376–380. Kabsch W. (1976), Acta Cryst.
//! A32:922–923.

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::svd::{svd, svd_scratch, ComputeSvdVectors};
use faer::{Mat, Par};
use glam::{DMat3, DVec3};
use lapshape::error::{Error, ErrorKind, Result};

/// Options of [`gpa`].
#[derive(Debug, Clone, PartialEq)]
pub struct GpaOptions {
    /// Similarity GPA (rotation, translation and scale; `--scale`) when true, rigid GPA (rotation
    /// and translation only, sizes kept) when false.
    pub scale: bool,
    /// Convergence: stop when no shape moves by more than `tolerance` times its centroid size
    /// in one iteration (RMS over the vertices, relative). Default 1e-10.
    pub tolerance: f64,
    /// Upper bound on the iterations (default 200); [`Gpa::converged`] tells whether it was hit.
    pub max_iterations: usize,
    /// The subject the first iteration aligns to; `None` (default): the mean of the centred
    /// (for similarity GPA also unit-size) inputs. The result does not depend on it beyond the
    /// convergence tolerance; it only helps cohorts in wildly different orientations.
    pub reference: Option<usize>,
}

impl Default for GpaOptions {
    fn default() -> Self {
        GpaOptions {
            scale: false,
            tolerance: 1e-10,
            max_iterations: 200,
            reference: None,
        }
    }
}

/// A similarity transform `x ↦ scale · R x + translation` (rigid when `scale` is 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    /// Proper rotation (det +1).
    pub rotation: DMat3,
    /// Isotropic scale factor (1 for rigid GPA).
    pub scale: f64,
    /// Translation, applied after rotation and scaling.
    pub translation: DVec3,
}

impl Similarity {
    /// The transformed point `scale · R x + translation`.
    pub fn apply(&self, x: DVec3) -> DVec3 {
        self.scale * (self.rotation * x) + self.translation
    }
}

/// The result of [`gpa`].
#[derive(Debug, Clone)]
pub struct Gpa {
    /// The aligned shapes, in the input order: `aligned[i][v] = transforms[i].apply(shapes[i][v])`.
    pub aligned: Vec<Vec<DVec3>>,
    /// The mean of the aligned shapes, vertex by vertex.
    pub mean: Vec<DVec3>,
    /// The transform of each input shape onto its aligned shape.
    pub transforms: Vec<Similarity>,
    /// Centroid size of each input shape before alignment, `S_i = sqrt(Σ_v |x_iv − c_i|²)` (the
    /// input's units), for use as a covariate.
    pub centroid_sizes: Vec<f64>,
    /// The objective `Σ_i Σ_v |a_iv − ā_v|²` after each iteration, in the units of the result
    /// (mm² for millimetre inputs); non-increasing. The last entry is that of `aligned`/`mean`.
    pub objective: Vec<f64>,
    /// Number of iterations run (`objective.len()`).
    pub iterations: usize,
    /// Whether the tolerance was reached within `max_iterations`.
    pub converged: bool,
}

/// Generalized Procrustes analysis of `shapes` (n subjects, each the same V vertices in
/// correspondence): see the [module documentation](self) for the method and the frame of the
/// result.
///
/// Errors (`InvalidInput`): no shapes, fewer than 3 vertices, shapes of different vertex counts,
/// non-finite coordinates, a shape with all vertices at one point, a reference out of range, a
/// non-positive tolerance or zero iterations. `Numerical`: a shape negatively correlated with the
/// others after rotation (no meaningful common scale; check the correspondence).
pub fn gpa(shapes: &[Vec<DVec3>], options: &GpaOptions) -> Result<Gpa> {
    let (n, nv) = check_shapes(shapes, "GPA")?;
    if !(options.tolerance > 0.0 && options.tolerance.is_finite()) {
        return Err(Error::invalid_input(format!(
            "GPA tolerance must be a positive number, got {}",
            options.tolerance
        )));
    }
    if options.max_iterations == 0 {
        return Err(Error::invalid_input(
            "GPA needs at least one iteration (max_iterations = 0)",
        ));
    }
    if let Some(r) = options.reference {
        if r >= n {
            return Err(Error::invalid_input(format!(
                "GPA reference subject {r} is out of range: the cohort has {n} shapes (0..{})",
                n - 1
            )));
        }
    }

    let centroids: Vec<DVec3> = shapes.iter().map(|s| centroid(s)).collect();
    let centred: Vec<Vec<DVec3>> = shapes
        .iter()
        .zip(&centroids)
        .map(|(s, &c)| s.iter().map(|&x| x - c).collect())
        .collect();
    let sizes: Vec<f64> = centred.iter().map(|s| norm(s)).collect();
    for (i, &s) in sizes.iter().enumerate() {
        // Below the round-off of centring its coordinates, the shape is one point.
        if s <= 1e-12 * norm(&shapes[i]) {
            return Err(Error::invalid_input(format!(
                "shape {i} is degenerate: all its {nv} vertices are at one point (centroid size {s})"
            )));
        }
    }
    // Centred unit-size inputs: the orientation target of the final frame, and the start of
    // similarity GPA.
    let unit: Vec<Vec<DVec3>> = centred
        .iter()
        .zip(&sizes)
        .map(|(s, &size)| s.iter().map(|&x| x / size).collect())
        .collect();
    let mut a: Vec<Vec<DVec3>> = if options.scale {
        unit.clone()
    } else {
        centred.clone()
    };

    let mut target = match options.reference {
        Some(r) => a[r].clone(),
        None => mean_shape(&a),
    };
    let mut objective = Vec::new();
    let mut converged = false;
    for _ in 0..options.max_iterations {
        let mut max_change = 0.0f64;
        let old: Vec<Vec<DVec3>> = a.clone();
        for ai in a.iter_mut() {
            let r = optimal_rotation(ai, &target)?;
            for x in ai.iter_mut() {
                *x = r * *x;
            }
        }
        if options.scale {
            let beta = ten_berge_scales(&a)?;
            for (ai, b) in a.iter_mut().zip(beta) {
                for x in ai.iter_mut() {
                    *x *= b;
                }
            }
        }
        for (ai, oi) in a.iter().zip(&old) {
            let d: f64 = ai
                .iter()
                .zip(oi)
                .map(|(p, q)| (*p - *q).length_squared())
                .sum::<f64>()
                .sqrt();
            max_change = max_change.max(d / norm(oi));
        }
        let m = mean_shape(&a);
        objective.push(spread(&a, &m));
        target = m;
        if max_change <= options.tolerance {
            converged = true;
            break;
        }
    }

    // The frame: orientation from the inputs, size from the input sizes, position from the input
    // centroids.
    let sum_unit = sum_shapes(&unit);
    let q = optimal_rotation(&target, &sum_unit)?;
    let kappa = if options.scale {
        let mean_size = sizes.iter().sum::<f64>() / n as f64;
        mean_size / norm(&target)
    } else {
        1.0
    };
    let centre = centroids.iter().copied().sum::<DVec3>() / n as f64;
    let mut transforms = Vec::with_capacity(n);
    for i in 0..n {
        // a_i = β_i ρ_i z_i with z_i the start configuration, so its rotation and scale are found
        // afresh from the pair (exactly orthogonal, no accumulated round-off).
        let start = if options.scale { &unit[i] } else { &centred[i] };
        let rho = optimal_rotation(start, &a[i])?;
        let beta = if options.scale {
            norm(&a[i]) / norm(start)
        } else {
            1.0
        };
        let rotation = q * rho;
        let scale = if options.scale {
            kappa * beta / sizes[i]
        } else {
            1.0
        };
        transforms.push(Similarity {
            rotation,
            scale,
            translation: centre - scale * (rotation * centroids[i]),
        });
    }
    let aligned: Vec<Vec<DVec3>> = shapes
        .iter()
        .zip(&transforms)
        .map(|(s, t)| s.iter().map(|&x| t.apply(x)).collect())
        .collect();
    let mean = mean_shape(&aligned);
    let objective: Vec<f64> = objective.iter().map(|g| g * kappa * kappa).collect();
    Ok(Gpa {
        aligned,
        mean,
        transforms,
        centroid_sizes: sizes,
        iterations: objective.len(),
        objective,
        converged,
    })
}

/// The proper rotation `R` (det +1) minimising `Σ_v |R p_v − q_v|²` for two configurations
/// already centred at the origin (Kabsch 1976; Umeyama 1991, with his reflection correction):
///
/// ```text
/// H = Σ_v q_v p_vᵀ = U Σ Vᵀ (SVD),   R = U diag(1, 1, det(U Vᵀ)) Vᵀ.
/// ```
///
/// Without the correction a reflection would be returned where it fits better (a mirrored
/// shape); with it the best proper rotation. The SVD is faer's, run sequentially.
///
/// Errors (`InvalidInput`): configurations of different lengths; `Numerical`: the SVD failed
/// (non-finite input).
pub fn optimal_rotation(p: &[DVec3], q: &[DVec3]) -> Result<DMat3> {
    if p.len() != q.len() {
        return Err(Error::invalid_input(format!(
            "rotation fit between configurations of {} and {} points; they must correspond point \
             by point",
            p.len(),
            q.len()
        )));
    }
    let mut h = [[0.0f64; 3]; 3];
    for (a, b) in p.iter().zip(q) {
        let (a, b) = (a.to_array(), b.to_array());
        for (r, hr) in h.iter_mut().enumerate() {
            for (c, hrc) in hr.iter_mut().enumerate() {
                *hrc += b[r] * a[c];
            }
        }
    }
    let hm = Mat::from_fn(3, 3, |r, c| h[r][c]);
    let mut s = Diag::<f64>::zeros(3);
    let mut u = Mat::<f64>::zeros(3, 3);
    let mut v = Mat::<f64>::zeros(3, 3);
    let mut buf = MemBuffer::new(svd_scratch::<f64>(
        3,
        3,
        ComputeSvdVectors::Full,
        ComputeSvdVectors::Full,
        Par::Seq,
        Default::default(),
    ));
    svd(
        hm.as_ref(),
        s.as_mut(),
        Some(u.as_mut()),
        Some(v.as_mut()),
        Par::Seq,
        MemStack::new(&mut buf),
        Default::default(),
    )
    .map_err(|e| {
        Error::new(
            ErrorKind::Numerical,
            format!("SVD of the 3×3 cross-covariance failed ({e:?}); are the coordinates finite?"),
        )
    })?;
    let um = DMat3::from_cols_array_2d(&[
        [u[(0, 0)], u[(1, 0)], u[(2, 0)]],
        [u[(0, 1)], u[(1, 1)], u[(2, 1)]],
        [u[(0, 2)], u[(1, 2)], u[(2, 2)]],
    ]);
    let vm = DMat3::from_cols_array_2d(&[
        [v[(0, 0)], v[(1, 0)], v[(2, 0)]],
        [v[(0, 1)], v[(1, 1)], v[(2, 1)]],
        [v[(0, 2)], v[(1, 2)], v[(2, 2)]],
    ]);
    let d = if (um * vm.transpose()).determinant() < 0.0 {
        -1.0
    } else {
        1.0
    };
    Ok(um * DMat3::from_diagonal(DVec3::new(1.0, 1.0, d)) * vm.transpose())
}

/// Ten Berge's (1977) optimal scale factors of centred configurations `a_i` under the constraint
/// `Σ_i β_i² |a_i|² = Σ_i |a_i|²`: `β_i = sqrt(Σ_j |a_j|²) φ_i / |a_i|` with `φ` the leading
/// eigenvector of `Φ_ij = ⟨a_i, a_j⟩ / (|a_i| |a_j|)`, signed so that `Σ φ > 0`.
fn ten_berge_scales(a: &[Vec<DVec3>]) -> Result<Vec<f64>> {
    let n = a.len();
    let norms: Vec<f64> = a.iter().map(|s| norm(s)).collect();
    let total: f64 = norms.iter().map(|x| x * x).sum();
    let mut phi = Mat::<f64>::zeros(n, n);
    for i in 0..n {
        for j in 0..=i {
            let d: f64 = a[i].iter().zip(&a[j]).map(|(p, q)| p.dot(*q)).sum();
            let c = d / (norms[i] * norms[j]);
            phi[(i, j)] = c;
            phi[(j, i)] = c;
        }
    }
    let (_, vectors) =
        crate::linalg::eigen_descending(&phi, "eigen-decomposition of the GPA scaling matrix")?;
    let mut lead = vectors[0].clone();
    if lead.iter().sum::<f64>() < 0.0 {
        lead.iter_mut().for_each(|x| *x = -*x);
    }
    let mut beta = Vec::with_capacity(n);
    for (i, (&f, &ni)) in lead.iter().zip(&norms).enumerate() {
        if f.is_nan() || f <= 0.0 {
            return Err(Error::new(
                ErrorKind::Numerical,
                format!(
                    "similarity GPA: shape {i} does not correlate positively with the others \
                     after rotation, so no common scale exists; check that the meshes are in \
                     correspondence (the template's vertex order) or use rigid alignment"
                ),
            ));
        }
        beta.push(total.sqrt() * f / ni);
    }
    Ok(beta)
}

/// Checks a cohort of corresponded shapes: at least one shape, at least 3 vertices, one vertex
/// count, finite coordinates. Returns (n, V). `what` names the caller in messages.
pub(crate) fn check_shapes(shapes: &[Vec<DVec3>], what: &str) -> Result<(usize, usize)> {
    let Some(first) = shapes.first() else {
        return Err(Error::invalid_input(format!(
            "{what} needs at least one shape; the cohort is empty"
        )));
    };
    let nv = first.len();
    if nv < 3 {
        return Err(Error::invalid_input(format!(
            "{what} needs shapes of at least 3 vertices; shape 0 has {nv}"
        )));
    }
    for (i, s) in shapes.iter().enumerate() {
        if s.len() != nv {
            return Err(Error::invalid_input(format!(
                "shape {i} has {} vertices but shape 0 has {nv}; all meshes must be in the \
                 template's vertex order (one vertex count)",
                s.len()
            )));
        }
        if let Some(v) = s.iter().position(|x| !x.is_finite()) {
            return Err(Error::invalid_input(format!(
                "shape {i} has a non-finite coordinate at vertex {v}"
            )));
        }
    }
    Ok((shapes.len(), nv))
}

/// Centroid `(1/V) Σ_v x_v`.
pub(crate) fn centroid(s: &[DVec3]) -> DVec3 {
    s.iter().copied().sum::<DVec3>() / s.len() as f64
}

/// Centroid size `sqrt(Σ_v |x_v − c|²)` of a shape, `c` its centroid.
pub fn centroid_size(s: &[DVec3]) -> f64 {
    let c = centroid(s);
    s.iter()
        .map(|&x| (x - c).length_squared())
        .sum::<f64>()
        .sqrt()
}

/// Frobenius norm `sqrt(Σ_v |x_v|²)`.
fn norm(s: &[DVec3]) -> f64 {
    s.iter().map(|x| x.length_squared()).sum::<f64>().sqrt()
}

fn sum_shapes(shapes: &[Vec<DVec3>]) -> Vec<DVec3> {
    let mut m = vec![DVec3::ZERO; shapes[0].len()];
    for s in shapes {
        for (mv, &x) in m.iter_mut().zip(s) {
            *mv += x;
        }
    }
    m
}

/// Vertex-wise mean of corresponded shapes.
pub(crate) fn mean_shape(shapes: &[Vec<DVec3>]) -> Vec<DVec3> {
    let n = shapes.len() as f64;
    sum_shapes(shapes).into_iter().map(|x| x / n).collect()
}

/// `Σ_i Σ_v |a_iv − m_v|²`.
fn spread(a: &[Vec<DVec3>], m: &[DVec3]) -> f64 {
    a.iter()
        .map(|s| {
            s.iter()
                .zip(m)
                .map(|(p, q)| (*p - *q).length_squared())
                .sum::<f64>()
        })
        .sum()
}
