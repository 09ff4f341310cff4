//! Placement of the template on the target by centre of mass and principal axes (II.A).
//!
//! The template's exact volume moments ([`volume_moments`]) and the target mask's voxel moments
//! ([`mask_moments`]: voxel centres in world mm, each voxel's own extent added to the covariance) give two centres
//! c_m, c_t and two covariance eigen-decompositions U Λ_m Uᵀ, W Λ_t Wᵀ (eigenvalues descending).
//! A placement maps x ↦ c_t + A (x − c_m) with A = W · diag(s) · P · Uᵀ, where P is a signed
//! permutation assigning template axes to target axes. Every assignment with det(W P Uᵀ) = +1 is a
//! candidate (24 proper rotations); each is scored by the volume overlap of the placed template
//! with the mask ([`VolumeOverlap`]: the fraction of the template's interior samples that land
//! inside the mask and the fraction of the mask's voxels that land inside the template, averaged
//! — an estimate of the Dice overlap) and the best is taken. A volume score, unlike a probe of
//! the surface at about one edge length, still separates the right assignment from a flipped one
//! when the template and the target differ in shape by more than an edge (a vertebra of another
//! level: the surface probe scored a 167° flip best on one VerSe vertebra).
//!
//! Among the candidates whose score is within [`TIE_TOLERANCE`] of the best the one with the
//! smallest rotation angle (closest to the identity) is chosen: the template and the subjects
//! of a study are normally imaged in the same anatomical frame, so a near-tie is resolved toward
//! no rotation rather than by noise. When two eigenvalues of either solid are nearly equal
//! (relative gap below [`AMBIGUITY_GAP`]) the axes are not determined by the moments and the
//! placement is flagged ambiguous; the tie window is then [`AMBIGUOUS_TIE_TOLERANCE`].
//!
//! [`InitMode`] selects what is matched: centre and axes ([`InitMode::Moments`], the paper),
//! additionally the size ([`InitMode::MomentsScale`]; per axis s_k = sqrt(λ_t,k / λ_m,P(k)) or
//! isotropically s = (V_t/V_m)^{1/3}), only the centre ([`InitMode::Com`]) or nothing.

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

/// Relative eigenvalue gap (λ_a − λ_b)/λ_a below which two principal axes count as undetermined.
pub const AMBIGUITY_GAP: f64 = 0.05;
/// Candidates scoring within this of the best count as tied (the one closest to the identity
/// is taken).
pub const TIE_TOLERANCE: f64 = 0.01;
/// The tie window when the placement is ambiguous (nearly equal principal variances).
pub const AMBIGUOUS_TIE_TOLERANCE: f64 = 0.02;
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
    /// Two principal variances (of template or target) are nearly equal.
    pub ambiguous: bool,
    /// Overlap score in [0, 1] of the final placement (with the mode's scale).
    pub score: f64,
    /// Overlap score of the chosen rotation as compared among the candidates (isotropic scale).
    pub selection_score: f64,
    /// Index of the chosen candidate among the 24 (0 when no rotation is searched).
    pub candidate: usize,
    /// Rotation angle of the chosen candidate, degrees.
    pub rotation_angle_deg: f64,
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

fn ambiguous_gap(l: DVec3) -> bool {
    let top = l.x.abs().max(f64::MIN_POSITIVE);
    (l.x - l.y) / top < AMBIGUITY_GAP
        || (l.y - l.z) / l.y.abs().max(f64::MIN_POSITIVE) < AMBIGUITY_GAP
}

/// Place `template` on `mask` by `mode`. Errors: the template encloses no volume (InvalidMesh),
/// the mask is empty (InvalidImage).
pub fn place(template: &Mesh, mask: &Volume<u8>, mode: InitMode) -> Result<(Mesh, Placement)> {
    place_scored(template, mask, mode, None)
}

/// [`place`] with the volume overlap of `template` and `mask` prepared by the caller (so it can
/// be used again, e.g. by the affine refinement), or `None` to prepare it here.
pub fn place_scored(
    template: &Mesh,
    mask: &Volume<u8>,
    mode: InitMode,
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
    let ambiguous = matches!(mode, InitMode::Moments | InitMode::MomentsScale { .. })
        && (ambiguous_gap(lm) || ambiguous_gap(lt));
    let local;
    let overlap = match overlap {
        Some(o) => o,
        None => {
            local = VolumeOverlap::new(template, tm.volume, mask)?;
            &local
        }
    };

    // (linear map scored, rotation, final scale): the rotation is chosen on the template scaled
    // isotropically (by the volume ratio for the scaling modes), because with one scale per axis
    // every axis assignment matches the covariance exactly and only the shape would tell them
    // apart; the chosen rotation then gets the mode's scale.
    let iso = (target.volume_mm3 / tm.volume).cbrt();
    let mut candidates: Vec<(DMat3, DMat3, [f64; 3])> = Vec::new();
    match mode {
        InitMode::None | InitMode::Com => {
            candidates.push((DMat3::IDENTITY, DMat3::IDENTITY, [1.0; 3]))
        }
        InitMode::Moments | InitMode::MomentsScale { .. } => {
            let det_sign = (w * u.transpose()).determinant().signum();
            for p in signed_permutations(det_sign) {
                let rot = w * p * u.transpose();
                // Template variance along the axis mapped to target axis k.
                let lm_on_target = p * lm;
                let (score_scale, s): (f64, [f64; 3]) = match mode {
                    InitMode::MomentsScale { isotropic: false } => (
                        iso,
                        std::array::from_fn(|k| {
                            (lt[k] / lm_on_target[k].abs().max(f64::MIN_POSITIVE)).sqrt()
                        }),
                    ),
                    InitMode::MomentsScale { isotropic: true } => (iso, [iso; 3]),
                    _ => (1.0, [1.0; 3]),
                };
                candidates.push((rot * score_scale, rot, s));
            }
        }
    }
    let translate_to = if matches!(mode, InitMode::None) {
        cm
    } else {
        ct
    };
    let scored: Vec<(f64, usize)> = candidates
        .iter()
        .enumerate()
        .map(|(ci, (lin, _, _))| (overlap.score(*lin, cm, translate_to), ci))
        .collect();
    let best = scored
        .iter()
        .copied()
        .max_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)))
        .expect("at least one candidate");
    let tolerance = if ambiguous {
        AMBIGUOUS_TIE_TOLERANCE
    } else {
        TIE_TOLERANCE
    };
    let chosen = scored
        .iter()
        .copied()
        .filter(|s| s.0 >= best.0 - tolerance)
        .min_by(|a, b| {
            rotation_angle(candidates[a.1].1)
                .total_cmp(&rotation_angle(candidates[b.1].1))
                .then(a.1.cmp(&b.1))
        })
        .expect("best is among the ties");
    let (_, rot, scale) = candidates[chosen.1];
    let lin = match mode {
        InitMode::None | InitMode::Com => DMat3::IDENTITY,
        _ => rot * DMat3::from_diagonal(DVec3::from_array(scale)).transpose(),
    };
    // Per-axis scale acts along the target's principal axes: A = W diag(s) P Uᵀ = W diag(s) Wᵀ R.
    let lin = match mode {
        InitMode::MomentsScale { isotropic: false } => {
            w * DMat3::from_diagonal(DVec3::from_array(scale)) * w.transpose() * rot
        }
        _ => lin,
    };
    let pos: Vec<DVec3> = template
        .positions()
        .iter()
        .map(|&x| translate_to + lin * (x - cm))
        .collect();
    let translation = translate_to - lin * cm;
    // A new mesh, not a clone: the template's connectivity cache is not copied.
    let placed = Mesh::new(pos, template.faces().to_vec())?;
    let final_score = overlap.score(lin, cm, translate_to);
    // Overlap check: no vertex sample inside the image means the placement is useless.
    if chosen.0 <= 0.5 && !placed.positions().iter().any(|&p| field.value(p) > 0.0) {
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
            selection_score: chosen.0,
            score: final_score,
            candidate: chosen.1,
            rotation_angle_deg: rotation_angle(rot).to_degrees(),
            refinement_steps: 0,
            refinement_score: None,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::icosphere;
    use glam::{DMat4, DVec4};

    #[test]
    fn jacobi_recovers_a_known_decomposition() {
        let r = DMat3::from_rotation_x(0.3) * DMat3::from_rotation_z(-1.1);
        let m = r * DMat3::from_diagonal(DVec3::new(9.0, 4.0, 1.0)) * r.transpose();
        let (l, v) = symmetric_eigen(m);
        assert!((l - DVec3::new(9.0, 4.0, 1.0)).length() < 1e-10);
        assert!((v.determinant() - 1.0).abs() < 1e-12);
        for k in 0..3 {
            let e = v.col(k);
            assert!((m * e - e * l[k]).length() < 1e-9);
            assert!(e.dot(r.col(k)).abs() > 1.0 - 1e-10);
        }
    }

    #[test]
    fn there_are_24_proper_assignments() {
        let p = signed_permutations(1.0);
        assert_eq!(p.len(), 24);
        assert!(p.iter().all(|m| (m.determinant() - 1.0).abs() < 1e-12));
    }

    /// An ellipsoid mask with semi-axes `ax` rotated by `r` about `c`, spacing `h`.
    fn ellipsoid_mask(ax: DVec3, r: DMat3, c: DVec3, h: f64) -> Volume<u8> {
        let ext = ax.max_element() + 2.0;
        let n = (2.0 * ext / h).ceil() as usize;
        let o = c - DVec3::splat(ext);
        let aff = DMat4::from_cols(
            DVec4::new(h, 0.0, 0.0, 0.0),
            DVec4::new(0.0, h, 0.0, 0.0),
            DVec4::new(0.0, 0.0, h, 0.0),
            o.extend(1.0),
        );
        let mut d = vec![0u8; n * n * n];
        let rt = r.transpose();
        for k in 0..n {
            for j in 0..n {
                for i in 0..n {
                    let p = aff.transform_point3(DVec3::new(i as f64, j as f64, k as f64));
                    let q = rt * (p - c);
                    if (q / ax).length_squared() <= 1.0 {
                        d[i + n * (j + n * k)] = 1;
                    }
                }
            }
        }
        Volume::new([n, n, n], d, aff).unwrap()
    }

    #[test]
    fn mask_moments_of_an_ellipsoid_are_analytic() {
        let ax = DVec3::new(8.0, 5.0, 3.0);
        let r = DMat3::from_rotation_y(0.4);
        let c = DVec3::new(3.0, -2.0, 7.0);
        let m = ellipsoid_mask(ax, r, c, 0.25);
        let mm = mask_moments(&m).unwrap();
        let v = 4.0 / 3.0 * std::f64::consts::PI * ax.x * ax.y * ax.z;
        assert!((mm.volume_mm3 - v).abs() / v < 0.01);
        assert!((mm.centroid - c).length() < 0.02);
        let (l, _) = symmetric_eigen(mm.covariance);
        let want = ax * ax / 5.0;
        assert!(
            (l - want).abs().max_element() / want.x < 0.01,
            "{l:?} {want:?}"
        );
    }

    #[test]
    fn moments_scale_places_a_sphere_on_a_rotated_ellipsoid() {
        let ax = DVec3::new(9.0, 6.0, 4.0);
        let r = DMat3::from_rotation_z(0.5) * DMat3::from_rotation_x(0.2);
        let c = DVec3::new(1.0, 2.0, 3.0);
        let mask = ellipsoid_mask(ax, r, c, 0.3);
        let sphere = icosphere(3, 5.0, DVec3::new(-20.0, 4.0, 0.0));
        let (placed, pl) =
            place(&sphere, &mask, InitMode::MomentsScale { isotropic: false }).unwrap();
        // The sphere is fully ambiguous; the placed vertices land on the ellipsoid surface.
        assert!(pl.ambiguous);
        for p in placed.positions() {
            let q = r.transpose() * (*p - c);
            let rho = (q / ax).length();
            assert!((rho - 1.0).abs() < 0.03, "{rho}");
        }
        assert!(pl.score > 0.95);
        // Com mode only translates.
        let (placed, pl) = place(&sphere, &mask, InitMode::Com).unwrap();
        assert_eq!(pl.scale, [1.0; 3]);
        let d = placed.positions()[0] - sphere.positions()[0];
        assert!((d - (c - DVec3::new(-20.0, 4.0, 0.0))).length() < 0.05);
    }

    #[test]
    fn empty_mask_and_far_template_are_rejected() {
        let mask = Volume::new([4, 4, 4], vec![0u8; 64], DMat4::IDENTITY).unwrap();
        let s = icosphere(1, 1.0, DVec3::ZERO);
        let e = place(&s, &mask, InitMode::Com).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidImage);
        let mut d = vec![0u8; 64];
        d[21] = 1;
        let mask = Volume::new([4, 4, 4], d, DMat4::IDENTITY).unwrap();
        let far = icosphere(1, 1.0, DVec3::splat(500.0));
        let e = place(&far, &mask, InitMode::None).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::FitFailed);
    }
}
