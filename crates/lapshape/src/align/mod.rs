//! Placement of the template on the target by centre of mass and principal axes (II.A).
//!
//! The template's exact volume moments ([`volume_moments`]) and the target mask's voxel moments
//! ([`mask_moments`]: voxel centres in world mm, each voxel's own extent added to the covariance) give two centres
//! c_m, c_t and two covariance eigen-decompositions Σm = U Λ_m Uᵀ, Σt = W Λ_t Wᵀ (eigenvalues
//! descending). A placement maps x ↦ c_t + A (x − c_m). Every proper axis assignment — a signed
//! permutation P with det(W P Uᵀ) = +1, 24 of them — gives a candidate rotation R = W P Uᵀ and,
//! by [`InitMode`], its linear map A = R ([`InitMode::Moments`], the paper), A = s R with
//! s = (V_t/V_m)^{1/3} (isotropic) or A = W diag(s) Wᵀ R with s_k = sqrt(λ_t,k / λ_m,P(k))
//! (per axis, [`InitMode::MomentsScale`]); [`InitMode::Com`] matches the centre only and
//! [`InitMode::None`] nothing.
//!
//! Each candidate is scored **with its linear map exactly as it will be used** by the volume
//! overlap of the placed template with the mask ([`VolumeOverlap`]: the fraction of the
//! template's interior samples that land inside the mask and the fraction of the mask's voxels
//! that land inside the template, averaged — an estimate of the Dice overlap). With one scale
//! per axis every assignment matches the covariance, but the overlap of the real shape still
//! separates them; scoring the assignments with an isotropic scale and giving only the winner
//! its per-axis scale chose flipped placements on subjects whose principal-axis order differs
//! from the template's. A volume score, unlike a probe of the surface at about one edge length,
//! still separates the right assignment from a flipped one when the template and the target
//! differ in shape by more than an edge.
//!
//! The choice ([`choose`], [`PlacementRule`]) uses a frame prior:
//!
//! - [`PlacementFrame::Shared`] (default): the images of a study share the scanner's anatomical
//!   frame, so a large rotation at placement is far more often a mistake than the truth. Among
//!   the candidates scoring within `rotation_margin` (default [`ROTATION_MARGIN`]) of the best,
//!   the one with the smallest rotation angle is taken. A roughly ellipsoidal shape overlaps
//!   itself almost equally under the 180° flips about its axes, so the overlap cannot choose
//!   among those; the prior does. When two principal variances of the template or the target
//!   are nearly equal (relative gap below `ambiguity_gap`, default [`AMBIGUITY_GAP`]) the
//!   eigenframes do not determine the rotation and the placement is `ambiguous`: the frame is
//!   kept — no rotation, with the symmetric positive-definite covariance map
//!   A = Σm^{-1/2} (Σm^{1/2} Σt Σm^{1/2})^{1/2} Σm^{-1/2} (A Σm Aᵀ = Σt, [`covariance_map`])
//!   as the per-axis scale, s·I for the isotropic one and I without scale — unless a candidate
//!   scores more than the margin above the kept frame.
//! - [`PlacementFrame::Independent`]: for data whose frames differ; the best score wins, and
//!   among the candidates within [`TIE_TOLERANCE`] of it ([`AMBIGUOUS_TIE_TOLERANCE`] when
//!   ambiguous) the one closest to the identity.
//!
//! The [`Placement`] reports the chosen rotation angle, whether the frame was kept, the best
//! clearly different alternative (a rotation more than [`RUNNER_UP_MIN_ANGLE_DEG`] away from
//! the chosen one) and every candidate's (angle, score).

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod refine;

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

use crate::boundary::MaskField;
use crate::error::{Error, ErrorKind, Result};
use crate::image::label::mask_moments;
use crate::image::Volume;
use crate::mesh::moments::volume_moments;
use crate::mesh::Mesh;

/// Default relative eigenvalue gap (λ_a − λ_b)/λ_a below which two principal axes count as
/// undetermined ([`PlacementRule::ambiguity_gap`]).
pub const AMBIGUITY_GAP: f64 = 0.05;
/// Candidates scoring within this of the best count as tied in the `independent` frame (the one
/// closest to the identity is taken). Small: with frames that differ there is no reason to
/// prefer a small rotation over a better overlap (a window of 0.01 took a 90° candidate scoring
/// 0.975 over the 176° one scoring 0.982 on a posed egg, the unit test below), only the
/// sampling noise of the overlap score (about 1e-3) is a tie.
pub const TIE_TOLERANCE: f64 = 0.002;
/// The tie window of the `independent` frame when the placement is ambiguous (nearly equal
/// principal variances).
pub const AMBIGUOUS_TIE_TOLERANCE: f64 = 0.005;
/// Default score margin of the `shared` frame ([`PlacementRule::rotation_margin`]).
pub const ROTATION_MARGIN: f64 = 0.05;
/// Candidates whose rotation differs from the chosen one by more than this (degrees) are the
/// alternatives reported as the runner-up ([`Placement::runner_up_score`]).
pub const RUNNER_UP_MIN_ANGLE_DEG: f64 = 60.0;
/// Index of the kept-frame candidate (no rotation) after the 24 axis assignments.
pub const KEPT_FRAME_CANDIDATE: usize = 24;
/// Interior samples of the template and of the mask used by [`VolumeOverlap`] (at most).
pub const OVERLAP_SAMPLES: usize = 20_000;

/// Volume overlap of a template (in its own frame) with a mask, for scoring placements:
/// interior samples of the template (voxel centres of its voxelisation on a grid with about
/// [`OVERLAP_SAMPLES`] interior voxels) and of the mask (every k-th set voxel centre), with the
/// template's voxelisation for the reverse test.
pub struct VolumeOverlap<'a> {
    template_samples: Vec<DVec3>,
    template_inside: Volume<u8>,
    mask_samples: Vec<DVec3>,
    field: MaskField<'a>,
}

impl<'a> VolumeOverlap<'a> {
    /// Prepare the samples. `volume` is the template's enclosed volume (mm³, > 0).
    pub fn new(template: &Mesh, volume: f64, mask: &'a Volume<u8>) -> Result<VolumeOverlap<'a>> {
        let spacing = (volume / OVERLAP_SAMPLES as f64).cbrt();
        let grid = crate::voxelize::grid_around(template, spacing, spacing)?;
        let template_inside = crate::voxelize::voxelize(template, grid.dims, grid.affine)?;
        let template_samples: Vec<DVec3> = template_inside
            .data()
            .iter()
            .enumerate()
            .filter(|(_, &v)| v > 0)
            .map(|(idx, _)| template_inside.voxel_to_world(template_inside.ijk_of(idx)))
            .collect();
        let set = mask.data().iter().filter(|&&v| v > 0).count();
        let stride = set.div_ceil(OVERLAP_SAMPLES).max(1);
        let mask_samples: Vec<DVec3> = mask
            .data()
            .iter()
            .enumerate()
            .filter(|(_, &v)| v > 0)
            .step_by(stride)
            .map(|(idx, _)| mask.voxel_to_world(mask.ijk_of(idx)))
            .collect();
        Ok(VolumeOverlap {
            template_samples,
            template_inside,
            mask_samples,
            field: MaskField::new(mask),
        })
    }

    /// The score in [0, 1] of the placement x ↦ `to` + `lin` (x − `from`) (`lin` invertible):
    /// the mean of the fraction of template samples mapped inside the mask and the fraction of
    /// mask samples whose preimage is inside the template.
    pub fn score(&self, lin: DMat3, from: DVec3, to: DVec3) -> f64 {
        let inv = lin.inverse();
        if !inv.is_finite() || self.template_samples.is_empty() || self.mask_samples.is_empty() {
            return 0.0;
        }
        let t_in = self
            .template_samples
            .iter()
            .filter(|&&x| self.field.inside(to + lin * (x - from)))
            .count() as f64
            / self.template_samples.len() as f64;
        let tf = MaskField::new(&self.template_inside);
        let m_in = self
            .mask_samples
            .iter()
            .filter(|&&p| tf.inside(from + inv * (p - to)))
            .count() as f64
            / self.mask_samples.len() as f64;
        0.5 * (t_in + m_in)
    }
}

/// What the initial placement matches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "mode")]
pub enum InitMode {
    /// Centre of mass and principal axes (the paper's placement).
    Moments,
    /// Centre, principal axes and size: per principal axis (`isotropic = false`) or one factor
    /// from the volume ratio (`isotropic = true`).
    MomentsScale {
        /// One scale factor (cube root of the volume ratio) instead of one per axis.
        isotropic: bool,
    },
    /// Centre of mass only (no rotation, no scale).
    Com,
    /// Leave the template where it is.
    None,
}

impl Default for InitMode {
    fn default() -> Self {
        InitMode::MomentsScale { isotropic: false }
    }
}

/// Whether the template and the target share an anatomical frame (the prior of the placement).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PlacementFrame {
    /// The images of a study share the scanner's anatomical frame, so the template needs at
    /// most a moderate rotation: among the candidates scoring within
    /// [`PlacementRule::rotation_margin`] of the best the one with the smallest rotation angle
    /// is taken, and where the principal axes are ill-defined the frame is kept (no rotation).
    #[default]
    Shared,
    /// The frames may differ (other scanners, other patient positions): the best score wins,
    /// near-ties ([`TIE_TOLERANCE`]) going to the smallest rotation.
    Independent,
}

/// How the placement chooses among its candidates (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlacementRule {
    /// The frame prior.
    pub frame: PlacementFrame,
    /// In the shared frame, candidates whose overlap score is within this of the best are
    /// considered equally good and the one closest to the identity is taken; in [0, 1].
    pub rotation_margin: f64,
    /// Relative eigenvalue gap (λ_a − λ_b)/λ_a below which two principal axes count as
    /// undetermined (then the placement is `ambiguous`); in [0, 1).
    pub ambiguity_gap: f64,
}

impl Default for PlacementRule {
    fn default() -> Self {
        PlacementRule {
            frame: PlacementFrame::Shared,
            rotation_margin: ROTATION_MARGIN,
            ambiguity_gap: AMBIGUITY_GAP,
        }
    }
}

/// The choice among scored candidates by a [`PlacementRule`] (shared by the fit's placement
/// and the group template's alignment).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Choice {
    /// Index of the chosen candidate (`kept` is index `angles.len()`).
    pub index: usize,
    /// Whether the kept frame (no rotation) was chosen.
    pub frame_kept: bool,
}

/// Choose among candidates with overlap `scores` and rotation angles `angles` (radians), plus
/// an optional kept-frame candidate (no rotation) with score `kept`, by `rule`:
///
/// - `independent`: the best score; among candidates within [`TIE_TOLERANCE`]
///   ([`AMBIGUOUS_TIE_TOLERANCE`] when `ambiguous`) of it, the smallest angle;
/// - `shared`: among candidates within `rotation_margin` of the best score, the smallest
///   angle; the kept frame (angle 0, when given) is taken whenever no candidate scores more
///   than `rotation_margin` above it.
///
/// Ties go to the lower index. `scores` must not be empty.
pub fn choose(
    scores: &[f64],
    angles: &[f64],
    kept: Option<f64>,
    ambiguous: bool,
    rule: &PlacementRule,
) -> Choice {
    let best = scores.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let window = match rule.frame {
        PlacementFrame::Independent if ambiguous => AMBIGUOUS_TIE_TOLERANCE,
        PlacementFrame::Independent => TIE_TOLERANCE,
        PlacementFrame::Shared => rule.rotation_margin,
    };
    if let (PlacementFrame::Shared, Some(k)) = (rule.frame, kept) {
        // The kept frame has rotation angle 0: it is the smallest whenever it is in the window.
        if best <= k + rule.rotation_margin {
            return Choice {
                index: scores.len(),
                frame_kept: true,
            };
        }
    }
    let index = (0..scores.len())
        .filter(|&i| scores[i] >= best - window)
        .min_by(|&a, &b| angles[a].total_cmp(&angles[b]).then(a.cmp(&b)))
        .unwrap_or(0);
    Choice {
        index,
        frame_kept: false,
    }
}

/// √M of a symmetric positive semi-definite 3×3 matrix (and M^{-1/2} when `inverse`).
fn spd_sqrt(m: DMat3, inverse: bool) -> DMat3 {
    let (l, v) = symmetric_eigen(m);
    let f = |x: f64| {
        let r = x.max(0.0).sqrt();
        if inverse {
            1.0 / r.max(f64::MIN_POSITIVE)
        } else {
            r
        }
    };
    v * DMat3::from_diagonal(DVec3::new(f(l.x), f(l.y), f(l.z))) * v.transpose()
}

/// The symmetric positive-definite map between two covariances,
/// A = Σm^{-1/2} (Σm^{1/2} Σt Σm^{1/2})^{1/2} Σm^{-1/2}: A Σm Aᵀ = Σt with no rotation (the
/// polar decomposition of any map with that property has A as its symmetric factor).
pub fn covariance_map(sigma_m: DMat3, sigma_t: DMat3) -> DMat3 {
    let h = spd_sqrt(sigma_m, false);
    let hi = spd_sqrt(sigma_m, true);
    let a = hi * spd_sqrt(h * sigma_t * h, false) * hi;
    // Symmetrise against rounding.
    (a + a.transpose()) * 0.5
}

/// Eigen-decomposition of a symmetric 3×3 matrix by cyclic Jacobi rotations: eigenvalues
/// descending and the matching unit eigenvectors as the columns of a proper rotation (det +1).
pub fn symmetric_eigen(m: DMat3) -> (DVec3, DMat3) {
    let mut a = [[0.0f64; 3]; 3];
    for (r, row) in a.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = 0.5 * (m.col(c)[r] + m.col(r)[c]);
        }
    }
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..64 {
        let off = a[0][1].powi(2) + a[0][2].powi(2) + a[1][2].powi(2);
        let diag = a[0][0].powi(2) + a[1][1].powi(2) + a[2][2].powi(2);
        if off <= 1e-30 * diag.max(f64::MIN_POSITIVE) {
            break;
        }
        for (p, q) in [(0usize, 1usize), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-300 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            for k in 0..3 {
                let (akp, akq) = (a[k][p], a[k][q]);
                a[k][p] = c * akp - s * akq;
                a[k][q] = s * akp + c * akq;
            }
            for k in 0..3 {
                let (apk, aqk) = (a[p][k], a[q][k]);
                a[p][k] = c * apk - s * aqk;
                a[q][k] = s * apk + c * aqk;
            }
            for row in v.iter_mut() {
                let (vp, vq) = (row[p], row[q]);
                row[p] = c * vp - s * vq;
                row[q] = s * vp + c * vq;
            }
        }
    }
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&x, &y| a[y][y].total_cmp(&a[x][x]));
    let vals = DVec3::new(a[idx[0]][idx[0]], a[idx[1]][idx[1]], a[idx[2]][idx[2]]);
    let col = |c: usize| DVec3::new(v[0][c], v[1][c], v[2][c]);
    let (e0, e1) = (col(idx[0]), col(idx[1]));
    // Make the frame right-handed and canonical in sign (largest component of e0, e1 positive).
    let canon = |e: DVec3| {
        let k = if e.x.abs() >= e.y.abs() && e.x.abs() >= e.z.abs() {
            e.x
        } else if e.y.abs() >= e.z.abs() {
            e.y
        } else {
            e.z
        };
        if k < 0.0 {
            -e
        } else {
            e
        }
    };
    let (e0, e1) = (canon(e0), canon(e1));
    (vals, DMat3::from_cols(e0, e1, e0.cross(e1)))
}

/// The chosen placement and how it was chosen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// The mode used.
    pub mode: InitMode,
    /// Linear part A of x ↦ c_t + A (x − c_m) = linear·x + translation, row-major 3×3.
    pub linear: [[f64; 3]; 3],
    /// Rotation part W P Uᵀ (row-major 3×3, det +1); identity for Com/None.
    pub rotation: [[f64; 3]; 3],
    /// Scale per target principal axis (all equal for isotropic; 1 without scaling).
    pub scale: [f64; 3],
    /// Translation of the affine map, mm.
    pub translation: [f64; 3],
    /// Template centre of mass c_m, mm.
    pub template_centroid: [f64; 3],
    /// Target centre of mass c_t, mm.
    pub target_centroid: [f64; 3],
    /// Template principal variances λ_m (descending), mm².
    pub template_eigenvalues: [f64; 3],
    /// Target principal variances λ_t (descending), mm².
    pub target_eigenvalues: [f64; 3],
    /// Two principal variances (of template or target) are nearly equal (relative gap below
    /// the rule's `ambiguity_gap`): the principal axes do not determine the rotation.
    pub ambiguous: bool,
    /// Overlap score in [0, 1] of the final placement (with the mode's scale).
    pub score: f64,
    /// Overlap score of the chosen candidate as it was compared (the moment placement with the
    /// mode's own scale, before any refinement).
    pub selection_score: f64,
    /// Index of the chosen candidate among the 24 axis assignments, [`KEPT_FRAME_CANDIDATE`]
    /// (24) for the kept frame (0 when no rotation is searched).
    pub candidate: usize,
    /// Rotation angle of the chosen candidate, degrees.
    pub rotation_angle_deg: f64,
    /// The frame prior used.
    #[serde(default)]
    pub frame: PlacementFrame,
    /// The frame was kept (no rotation; the principal axes were ill-defined in the shared frame).
    #[serde(default)]
    pub frame_kept: bool,
    /// Best score among the candidates whose rotation differs from the chosen one by more than
    /// [`RUNNER_UP_MIN_ANGLE_DEG`] (the clearly different alternatives); 0 when none.
    #[serde(default)]
    pub runner_up_score: f64,
    /// Rotation angle of that runner-up, degrees.
    #[serde(default)]
    pub runner_up_angle_deg: f64,
    /// Every candidate as (rotation angle in degrees, overlap score), in candidate order (the
    /// kept frame last when it was scored).
    #[serde(default)]
    pub candidates: Vec<[f64; 2]>,
    /// Affine refinement steps applied after the moment placement ([`refine`]); `linear` and
    /// `translation` include them, `rotation` and `scale` describe the moment placement alone.
    pub refinement_steps: usize,
    /// Volume overlap the affine refinement reached, when it ran; the refinement is kept only
    /// when this is at least the configured `affine_min_overlap` (then `refinement_steps` > 0).
    #[serde(default)]
    pub refinement_score: Option<f64>,
}

impl Placement {
    /// Apply the placement to a point.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        mat_from_rows(self.linear) * p + DVec3::from_array(self.translation)
    }
}

fn mat_from_rows(r: [[f64; 3]; 3]) -> DMat3 {
    DMat3::from_cols_array_2d(&r).transpose()
}

fn rows_of(m: DMat3) -> [[f64; 3]; 3] {
    m.transpose().to_cols_array_2d()
}

/// The 24 signed permutation matrices P with det(P) = `det_sign`.
fn signed_permutations(det_sign: f64) -> Vec<DMat3> {
    let perms = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    let mut out = Vec::with_capacity(24);
    for p in perms {
        for signs in 0..8u32 {
            let s = |b: u32| if signs & (1 << b) != 0 { -1.0 } else { 1.0 };
            // Column k of P has ±1 at row perm[k]: template axis k → target axis perm[k].
            let mut cols = [DVec3::ZERO; 3];
            for k in 0..3 {
                let mut c = DVec3::ZERO;
                c[p[k]] = s(k as u32);
                cols[k] = c;
            }
            let m = DMat3::from_cols(cols[0], cols[1], cols[2]);
            if (m.determinant() - det_sign).abs() < 0.5 {
                out.push(m);
            }
        }
    }
    out
}

fn rotation_angle(r: DMat3) -> f64 {
    let tr = r.x_axis.x + r.y_axis.y + r.z_axis.z;
    ((tr - 1.0) * 0.5).clamp(-1.0, 1.0).acos()
}

/// Place `template` on `mask` by `mode` with the default [`PlacementRule`]. Errors: the
/// template encloses no volume (InvalidMesh), the mask is empty (InvalidImage).
pub fn place(template: &Mesh, mask: &Volume<u8>, mode: InitMode) -> Result<(Mesh, Placement)> {
    place_with(template, mask, mode, &PlacementRule::default(), None)
}

/// [`place`] with the volume overlap of `template` and `mask` prepared by the caller (so it can
/// be used again, e.g. by the affine refinement), or `None` to prepare it here.
pub fn place_scored(
    template: &Mesh,
    mask: &Volume<u8>,
    mode: InitMode,
    overlap: Option<&VolumeOverlap<'_>>,
) -> Result<(Mesh, Placement)> {
    place_with(template, mask, mode, &PlacementRule::default(), overlap)
}

/// Whether two of the descending principal variances `l` are nearly equal: a relative gap
/// (λ₁ − λ₂)/λ₁ or (λ₂ − λ₃)/λ₂ below `gap`, so the principal axes are ill-defined.
pub fn ill_defined_axes(l: DVec3, gap: f64) -> bool {
    let top = l.x.abs().max(f64::MIN_POSITIVE);
    (l.x - l.y) / top < gap || (l.y - l.z) / l.y.abs().max(f64::MIN_POSITIVE) < gap
}

/// [`place_scored`] choosing among the candidates by `rule` (see the module documentation).
pub fn place_with(
    template: &Mesh,
    mask: &Volume<u8>,
    mode: InitMode,
    rule: &PlacementRule,
    overlap: Option<&VolumeOverlap<'_>>,
) -> Result<(Mesh, Placement)> {
    let tm = volume_moments(template)
        .filter(|m| m.volume > 0.0)
        .ok_or_else(|| {
            Error::invalid_mesh(
                "the template encloses no positive volume (is it closed and wound outward?)",
            )
        })?;
    let target = mask_moments(mask).ok_or_else(|| {
        Error::invalid_image("the target mask is empty: no voxel is set, nothing to fit")
    })?;
    let (lm, u) = symmetric_eigen(tm.covariance);
    let (lt, w) = symmetric_eigen(target.covariance);
    let cm = tm.centroid;
    let ct = target.centroid;
    let field = MaskField::new(mask);
    let searched = matches!(mode, InitMode::Moments | InitMode::MomentsScale { .. });
    let ambiguous = searched
        && (ill_defined_axes(lm, rule.ambiguity_gap) || ill_defined_axes(lt, rule.ambiguity_gap));
    let local;
    let overlap = match overlap {
        Some(o) => o,
        None => {
            local = VolumeOverlap::new(template, tm.volume, mask)?;
            &local
        }
    };

    // Candidates (linear map, rotation, scale per target axis), each scored with its linear
    // map exactly as it is used: with one scale per axis the assignments all match the
    // covariance, but the overlap of the real shape still tells them apart.
    let iso = (target.volume_mm3 / tm.volume).cbrt();
    let mut candidates: Vec<(DMat3, DMat3, [f64; 3])> = Vec::new();
    if searched {
        let det_sign = (w * u.transpose()).determinant().signum();
        for p in signed_permutations(det_sign) {
            let rot = w * p * u.transpose();
            // Template variance along the axis mapped to target axis k.
            let lm_on_target = p * lm;
            let (lin, s) = match mode {
                InitMode::MomentsScale { isotropic: false } => {
                    let s: [f64; 3] = std::array::from_fn(|k| {
                        (lt[k] / lm_on_target[k].abs().max(f64::MIN_POSITIVE)).sqrt()
                    });
                    // Per-axis scale acts along the target's principal axes:
                    // A = W diag(s) P Uᵀ = W diag(s) Wᵀ R.
                    let lin = w * DMat3::from_diagonal(DVec3::from_array(s)) * w.transpose() * rot;
                    (lin, s)
                }
                InitMode::MomentsScale { isotropic: true } => (rot * iso, [iso; 3]),
                _ => (rot, [1.0; 3]),
            };
            candidates.push((lin, rot, s));
        }
    }
    // The kept frame: no rotation; the covariance map, the volume ratio or nothing as the
    // scale. It is the only candidate of Com/None and scored in the shared frame.
    let kept_lin = match mode {
        InitMode::MomentsScale { isotropic: false } => {
            covariance_map(tm.covariance, target.covariance)
        }
        InitMode::MomentsScale { isotropic: true } => DMat3::IDENTITY * iso,
        _ => DMat3::IDENTITY,
    };
    let kept_scale: [f64; 3] = std::array::from_fn(|k| w.col(k).dot(kept_lin * w.col(k)));
    let translate_to = if matches!(mode, InitMode::None) {
        cm
    } else {
        ct
    };
    let scores: Vec<f64> = candidates
        .iter()
        .map(|(lin, _, _)| overlap.score(*lin, cm, translate_to))
        .collect();
    let angles: Vec<f64> = candidates
        .iter()
        .map(|(_, rot, _)| rotation_angle(*rot))
        .collect();
    let score_kept = (!searched || rule.frame == PlacementFrame::Shared)
        .then(|| overlap.score(kept_lin, cm, translate_to));
    let choice = if searched {
        choose(&scores, &angles, score_kept, ambiguous, rule)
    } else {
        Choice {
            index: 0,
            frame_kept: true,
        }
    };
    let (lin, rot, scale, selection_score, index) = if choice.frame_kept {
        (
            kept_lin,
            DMat3::IDENTITY,
            if searched { kept_scale } else { [1.0; 3] },
            score_kept.unwrap_or(0.0),
            if searched { KEPT_FRAME_CANDIDATE } else { 0 },
        )
    } else {
        let (lin, rot, s) = candidates[choice.index];
        (lin, rot, s, scores[choice.index], choice.index)
    };
    // The clearly different alternatives: rotations far from the chosen one.
    let runner = candidates
        .iter()
        .zip(&scores)
        .filter(|((_, r, _), _)| {
            rotation_angle(rot.transpose() * *r).to_degrees() > RUNNER_UP_MIN_ANGLE_DEG
        })
        .max_by(|a, b| a.1.total_cmp(b.1));
    let (runner_up_score, runner_up_angle_deg) = runner.map_or((0.0, 0.0), |((_, r, _), &sc)| {
        (sc, rotation_angle(*r).to_degrees())
    });
    let mut listed: Vec<[f64; 2]> = angles
        .iter()
        .zip(&scores)
        .map(|(a, s)| [a.to_degrees(), *s])
        .collect();
    if let (true, Some(k)) = (searched, score_kept) {
        listed.push([0.0, k]);
    }
    let pos: Vec<DVec3> = template
        .positions()
        .iter()
        .map(|&x| translate_to + lin * (x - cm))
        .collect();
    let translation = translate_to - lin * cm;
    // A new mesh, not a clone: the template's connectivity cache is not copied.
    let placed = Mesh::new(pos, template.faces().to_vec())?;
    // Overlap check: no vertex sample inside the image means the placement is useless.
    if selection_score <= 0.5 && !placed.positions().iter().any(|&p| field.value(p) > 0.0) {
        return Err(Error::new(
            ErrorKind::FitFailed,
            "the placed template does not overlap the target mask (no vertex falls on or near \
             the object); check that the template and the image share a world frame, or use a \
             moment-based init mode",
        ));
    }
    Ok((
        placed,
        Placement {
            mode,
            linear: rows_of(lin),
            rotation: rows_of(rot),
            scale,
            translation: translation.to_array(),
            template_centroid: cm.to_array(),
            target_centroid: ct.to_array(),
            template_eigenvalues: lm.to_array(),
            target_eigenvalues: lt.to_array(),
            ambiguous,
            selection_score,
            score: selection_score,
            candidate: index,
            rotation_angle_deg: rotation_angle(rot).to_degrees(),
            refinement_steps: 0,
            refinement_score: None,
            frame: rule.frame,
            frame_kept: choice.frame_kept && searched,
            runner_up_score,
            runner_up_angle_deg,
            candidates: if searched { listed } else { Vec::new() },
        },
    ))
}

#[cfg(test)]
mod tests;
