//! Group template: the surface of the mean shape image of several subjects (Section II; the
//! paper uses non-rigid registration, here a moment-based similarity alignment followed by an
//! optional fit-and-average refinement).
//!
//! # Mean shape image
//! 1. every subject mask's moments ([`mask_moments`]): centroid c and principal axes E (the
//!    covariance's eigenvectors, a proper rotation);
//! 2. a reference: the first subject or the one whose volume is closest to the mean volume;
//! 3. each subject s is mapped into the reference frame by the similarity
//!    x ↦ c_s + σ_s · E_s P E_rᵀ (x − c_r) (reference world → subject world), with
//!    σ_s = (V_s/V_r)^{1/3} when `scale` is on, and P the signed permutation (det +1, 24
//!    candidates) chosen by the fit configuration's placement rule
//!    ([`crate::align::choose`]) on the Dice of the resampled mask against the reference mask
//!    (thresholded at ½ on every other voxel of the grid): in the shared frame (default) the
//!    kept frame (no rotation, P such that the map is the identity rotation) or the candidate
//!    closest to the identity within `rotation_margin` of the best Dice, in the independent
//!    frame the best Dice — this resolves the sign and order ambiguity of the principal axes;
//! 4. the 0/1 masks are resampled (trilinear, outside the subject's grid = 0) onto an axis-aligned
//!    grid of the reference (spacing = the reference's smallest spacing unless given, covering its
//!    bounding box plus 25 % of its largest extent) and averaged: the mean shape image, the
//!    fraction of subjects inside each voxel;
//! 5. the mean image goes through [`super::template_from_field`]: smoothed with the template σ
//!    (raised until the ½ level has `expected_genus`, when set), extracted at ½ (the voxels
//!    inside for at least half of the subjects), decimated and remeshed.
//!
//! # Refinement (optional, `refine_rounds` > 0)
//! The template is fitted to every subject ([`crate::fit::fit`]); the fitted meshes, in vertex
//! correspondence, are aligned onto the reference subject's fitted mesh by a least-squares
//! similarity (Umeyama's Procrustes; onto the current template if the reference's fit is left
//! out), averaged vertex by vertex, and the mean becomes the next template. It thus keeps the
//! reference's position and size, as the mean shape image does. The RMS and
//! maximum vertex displacement of the mean per round are reported, and the change of its
//! *surface* (the mean and maximum distance of the new mean's vertices from the previous
//! template's surface: vertices also slide along the surface from round to round, which moves
//! vertices without changing the shape). The loop stops when the mean surface change falls
//! below `refine_tolerance_mm`. A round whose mean is not a closed manifold of the template's
//! genus free of self-intersections is rejected and ends the refinement (reported). The fits of
//! a round run in parallel (rayon); each is deterministic, so the result does not depend on the
//! thread count.

use glam::{DMat3, DMat4, DVec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use parry3d_f64::query::PointQuery;

use super::{template_from_field, StageQuality, TemplateOptions, TemplateResult};
use crate::align::{choose, ill_defined_axes, symmetric_eigen, PlacementFrame};
use crate::error::{Error, Result};
use crate::fit::{fit, FitConfig, NoObserver};
use crate::image::label::mask_moments;
use crate::image::Volume;
use crate::mesh::checks::analyze;
use crate::mesh::self_intersections::count_self_intersections;
use crate::mesh::surface_point::projection_surface;
use crate::mesh::Mesh;

/// How the reference subject is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReferenceChoice {
    /// The first subject.
    First,
    /// The subject whose volume is closest to the mean volume (ties: the lower index).
    #[default]
    ClosestToMeanVolume,
}

/// Parameters of [`group_template`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GroupOptions {
    /// Surface extraction, decimation and remeshing of the mean image.
    pub template: TemplateOptions,
    /// The reference subject.
    pub reference: ReferenceChoice,
    /// Similarity alignment: scale every subject to the reference's volume.
    pub scale: bool,
    /// Spacing of the mean image, mm (default: the reference's smallest voxel spacing).
    pub spacing_mm: Option<f64>,
    /// Fit-and-average refinement rounds (0 = none).
    pub refine_rounds: usize,
    /// Stop refining when the mean's surface moves less than this (mean distance of its
    /// vertices from the previous template's surface), mm.
    pub refine_tolerance_mm: f64,
    /// Fits whose Dice against their subject is below this are left out of the average (a
    /// failed fit would distort the mean; reported per round).
    pub refine_min_dice: f64,
    /// Configuration of the refinement fits.
    pub fit: FitConfig,
}

impl Default for GroupOptions {
    fn default() -> Self {
        GroupOptions {
            template: TemplateOptions::default(),
            reference: ReferenceChoice::default(),
            scale: true,
            spacing_mm: None,
            refine_rounds: 0,
            refine_tolerance_mm: 0.1,
            refine_min_dice: 0.8,
            fit: FitConfig::default(),
        }
    }
}

/// How one subject was aligned to the reference.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubjectAlignment {
    /// Subject volume, mm³.
    pub volume_mm3: f64,
    /// Similarity scale σ_s (subject size / reference size).
    pub scale: f64,
    /// Reference world → subject world: linear part (row-major).
    pub linear: [[f64; 3]; 3],
    /// Reference world → subject world: translation, mm.
    pub translation: [f64; 3],
    /// Dice of the chosen candidate against the reference mask (subsampled grid).
    pub dice: f64,
    /// Best Dice among the other candidates (the 24 axis assignments and the kept frame; how
    /// clear the choice was).
    pub runner_up_dice: f64,
}

/// One refinement round.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RefineRound {
    /// RMS displacement of the template's vertices in this round, mm.
    pub rms_change_mm: f64,
    /// Maximum displacement, mm.
    pub max_change_mm: f64,
    /// Mean distance of the new mean's vertices from the round's input template surface, mm
    /// (the change of the shape, without the sliding of vertices along the surface).
    pub surface_change_mm: f64,
    /// Maximum of those distances, mm.
    pub max_surface_change_mm: f64,
    /// Dice (on each subject's grid) of every fit of this round's input template.
    pub fit_dice: Vec<f64>,
    /// Whether each fit converged.
    pub fit_converged: Vec<bool>,
    /// Self-intersecting face pairs of each fitted mesh.
    pub fit_self_intersections: Vec<usize>,
    /// Wall-clock time of the round, ms.
    pub ms: f64,
    /// Subjects left out of this round's average (fit Dice below `refine_min_dice`).
    pub excluded: Vec<usize>,
    /// Whether the round's mean was kept.
    pub accepted: bool,
}

/// What [`group_template`] did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupReport {
    /// Index of the reference subject.
    pub reference: usize,
    /// Alignment of every subject (the reference's is the identity).
    pub subjects: Vec<SubjectAlignment>,
    /// Mean image grid size.
    pub grid_dims: [usize; 3],
    /// Mean image spacing, mm.
    pub spacing_mm: f64,
    /// Refinement rounds run.
    pub refine: Vec<RefineRound>,
    /// Why refinement stopped early, if it did.
    pub refine_stopped: Option<String>,
    /// Wall-clock time of the alignment and averaging, ms.
    pub align_ms: f64,
    /// Wall-clock time of extraction and remeshing of the mean image, ms.
    pub surface_ms: f64,
    /// Wall-clock time of the refinement, ms.
    pub refine_ms: f64,
    /// Quality of the mean image's surface before refinement.
    pub surface: StageQuality,
    /// Quality of the final template after refinement (None without refinement; then the
    /// template is `surface`).
    pub refined: Option<StageQuality>,
}

/// A group template.
#[derive(Debug, Clone)]
pub struct GroupResult {
    /// The template (after refinement, when it ran) and its construction report.
    pub template: TemplateResult,
    /// The mean shape image (fraction of subjects inside, before smoothing), reference frame.
    pub mean_image: Volume<f32>,
    /// Alignment and refinement details.
    pub report: GroupReport,
}

/// Receives the progress of [`group_template_with`] (e.g. for a progress bar). Called from
/// worker threads.
pub trait GroupObserver: Sync {
    /// Called once with the number of subjects and the number of refinement rounds requested.
    fn planned(&self, _subjects: usize, _rounds: usize) {}
    /// Called when a subject has been aligned to the reference.
    fn aligned(&self, _subject: usize, _alignment: &SubjectAlignment) {}
    /// Called when the mean image's surface has been extracted and remeshed.
    fn surface(&self, _template: &TemplateResult) {}
    /// Called when a refinement fit of `subject` in `round` (0-based) has finished.
    fn fitted(&self, _round: usize, _subject: usize, _dice: f64, _converged: bool) {}
    /// Called at the end of every refinement round.
    fn round(&self, _round: usize, _report: &RefineRound) {}
}

/// An observer that ignores everything.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoGroupObserver;

impl GroupObserver for NoGroupObserver {}

/// Trilinear sample of a 0/1 mask at voxel coordinates `q` (0 outside the grid).
fn sample(mask: &Volume<u8>, q: DVec3) -> f32 {
    let [nx, ny, nz] = mask.dims();
    let f = q.floor();
    let t = q - f;
    let (i0, j0, k0) = (f.x as i64, f.y as i64, f.z as i64);
    let mut acc = 0.0f64;
    for c in 0..8 {
        let (di, dj, dk) = ((c & 1) as i64, ((c >> 1) & 1) as i64, ((c >> 2) & 1) as i64);
        let (i, j, k) = (i0 + di, j0 + dj, k0 + dk);
        if i < 0 || j < 0 || k < 0 || i >= nx as i64 || j >= ny as i64 || k >= nz as i64 {
            continue;
        }
        if *mask.get(i as usize, j as usize, k as usize) == 0 {
            continue;
        }
        let w = (if di == 1 { t.x } else { 1.0 - t.x })
            * (if dj == 1 { t.y } else { 1.0 - t.y })
            * (if dk == 1 { t.z } else { 1.0 - t.z });
        acc += w;
    }
    acc as f32
}

/// Resample `mask` through `ref_to_subject` (reference world → subject world) onto the grid
/// (`dims`, `affine`), taking every `stride`-th voxel along each axis (others 0).
fn resample(
    mask: &Volume<u8>,
    ref_to_subject: DMat4,
    dims: [usize; 3],
    affine: DMat4,
    stride: usize,
) -> Vec<f32> {
    let to_vox = mask.world_to_voxel_affine() * ref_to_subject * affine;
    let [nx, ny, nz] = dims;
    let mut out = vec![0f32; nx * ny * nz];
    out.par_chunks_mut(nx * ny)
        .enumerate()
        .for_each(|(k, slab)| {
            if k % stride != 0 {
                return;
            }
            for j in (0..ny).step_by(stride) {
                for i in (0..nx).step_by(stride) {
                    let q = to_vox.transform_point3(DVec3::new(i as f64, j as f64, k as f64));
                    slab[i + nx * j] = sample(mask, q);
                }
            }
        });
    let _ = nz;
    out
}

fn dice_strided(a: &[f32], b: &[f32], dims: [usize; 3], stride: usize) -> f64 {
    let [nx, ny, nz] = dims;
    let (mut ab, mut na, mut nb) = (0usize, 0usize, 0usize);
    for k in (0..nz).step_by(stride) {
        for j in (0..ny).step_by(stride) {
            for i in (0..nx).step_by(stride) {
                let idx = i + nx * (j + ny * k);
                let (x, y) = (a[idx] > 0.5, b[idx] > 0.5);
                ab += (x && y) as usize;
                na += x as usize;
                nb += y as usize;
            }
        }
    }
    if na + nb == 0 {
        0.0
    } else {
        2.0 * ab as f64 / (na + nb) as f64
    }
}

/// The 24 signed permutation matrices of determinant +1.
fn proper_signed_permutations() -> Vec<DMat3> {
    let perms = [
        [0usize, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    let mut out = Vec::with_capacity(24);
    for p in perms {
        for signs in 0..8u32 {
            let mut cols = [DVec3::ZERO; 3];
            for (k, col) in cols.iter_mut().enumerate() {
                col[p[k]] = if signs & (1 << k) != 0 { -1.0 } else { 1.0 };
            }
            let m = DMat3::from_cols(cols[0], cols[1], cols[2]);
            if m.determinant() > 0.0 {
                out.push(m);
            }
        }
    }
    out
}

/// Rotation angle of a proper rotation, radians.
fn rotation_angle(r: DMat3) -> f64 {
    ((r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0) * 0.5)
        .clamp(-1.0, 1.0)
        .acos()
}

fn rows(m: DMat3) -> [[f64; 3]; 3] {
    m.transpose().to_cols_array_2d()
}

/// Least-squares similarity (Umeyama 1991) mapping `src` onto `dst` (same length ≥ 3):
/// returns (s, R, t) minimising Σ |s R src_i + t − dst_i|².
pub fn procrustes_similarity(src: &[DVec3], dst: &[DVec3]) -> Result<(f64, DMat3, DVec3)> {
    if src.len() != dst.len() || src.len() < 3 {
        return Err(Error::invalid_input(format!(
            "Procrustes alignment needs two point sets of the same size ≥ 3, got {} and {}",
            src.len(),
            dst.len()
        )));
    }
    let n = src.len() as f64;
    let ms = src.iter().copied().sum::<DVec3>() / n;
    let md = dst.iter().copied().sum::<DVec3>() / n;
    let mut cov = DMat3::ZERO;
    let mut var_s = 0.0;
    for (a, b) in src.iter().zip(dst) {
        let (x, y) = (*a - ms, *b - md);
        // cov = Σ y xᵀ / n
        cov += DMat3::from_cols(y * x.x, y * x.y, y * x.z);
        var_s += x.length_squared();
    }
    cov *= 1.0 / n;
    var_s /= n;
    if var_s <= 0.0 {
        return Err(Error::invalid_input(
            "Procrustes alignment: the source points all coincide",
        ));
    }
    // SVD of cov via the eigen-decomposition of covᵀcov: cov = U Σ Vᵀ.
    let (ev, v) = symmetric_eigen(cov.transpose() * cov);
    let sig = DVec3::new(
        ev.x.max(0.0).sqrt(),
        ev.y.max(0.0).sqrt(),
        ev.z.max(0.0).sqrt(),
    );
    let eps = 1e-12 * sig.x.max(f64::MIN_POSITIVE);
    let u0 = if sig.x > eps {
        cov * v.x_axis / sig.x
    } else {
        DVec3::X
    };
    let u1 = if sig.y > eps {
        cov * v.y_axis / sig.y
    } else {
        u0.any_orthonormal_vector()
    };
    let u1 = (u1 - u0 * u0.dot(u1)).normalize_or_zero();
    let u2 = u0.cross(u1);
    let u = DMat3::from_cols(u0, u1, u2);
    // u2 was chosen for det(U) = +1; the sign of σ₃ follows from cov v₃ = σ₃' u₂.
    let s3 = (cov * v.z_axis).dot(u2);
    let d = if v.determinant() < 0.0 { -1.0 } else { 1.0 };
    let r = u * DMat3::from_diagonal(DVec3::new(1.0, 1.0, d)) * v.transpose();
    let trace = sig.x + sig.y + s3 * d;
    let s = trace / var_s;
    let t = md - r * ms * s;
    Ok((s, r, t))
}

/// Build the group template of `subjects` (0/1 masks, voxels ≠ 0 inside). See the module docs.
///
/// Errors: [`crate::ErrorKind::InvalidInput`] for no subjects or bad options,
/// [`crate::ErrorKind::InvalidImage`] for an empty mask (naming the subject), and the errors of
/// [`super::template_from_field`] and [`crate::fit::fit`].
pub fn group_template(subjects: &[Volume<u8>], opts: &GroupOptions) -> Result<GroupResult> {
    group_template_with(subjects, opts, &NoGroupObserver)
}

/// [`group_template`] reporting its progress to `observer`.
pub fn group_template_with(
    subjects: &[Volume<u8>],
    opts: &GroupOptions,
    observer: &dyn GroupObserver,
) -> Result<GroupResult> {
    if subjects.is_empty() {
        return Err(Error::invalid_input(
            "a group template needs at least one subject mask",
        ));
    }
    opts.template.check()?;
    if let Some(h) = opts.spacing_mm {
        if !(h.is_finite() && h > 0.0) {
            return Err(Error::invalid_input(format!(
                "spacing_mm must be a positive number, got {h}"
            )));
        }
    }
    super::TOLERANCE_RANGE.check("refine_tolerance_mm", opts.refine_tolerance_mm)?;
    super::ROUNDS_RANGE.check_count("refine_rounds", opts.refine_rounds as u64)?;
    if !(opts.refine_min_dice.is_finite() && (0.0..=1.0).contains(&opts.refine_min_dice)) {
        return Err(Error::invalid_input(format!(
            "refine_min_dice must be a number in [0, 1], got {}",
            opts.refine_min_dice
        )));
    }
    opts.fit.check()?;
    observer.planned(subjects.len(), opts.refine_rounds);
    let t_align = std::time::Instant::now();
    let moments = subjects
        .iter()
        .enumerate()
        .map(|(i, m)| {
            mask_moments(m).ok_or_else(|| {
                Error::invalid_image(format!("subject {i}'s mask is empty: no voxel is set"))
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let reference = match opts.reference {
        ReferenceChoice::First => 0,
        ReferenceChoice::ClosestToMeanVolume => {
            let mean = moments.iter().map(|m| m.volume_mm3).sum::<f64>() / moments.len() as f64;
            (0..moments.len())
                .min_by(|&a, &b| {
                    (moments[a].volume_mm3 - mean)
                        .abs()
                        .total_cmp(&(moments[b].volume_mm3 - mean).abs())
                        .then(a.cmp(&b))
                })
                .unwrap_or(0)
        }
    };
    let rm = moments[reference];
    let (lr, er) = symmetric_eigen(rm.covariance);
    let rule = opts.fit.placement_rule();
    let rmask = &subjects[reference];
    let h = opts
        .spacing_mm
        .unwrap_or_else(|| rmask.spacing().min_element());
    // Grid: the reference's world bounding box (voxel corners) plus 25 % of its largest extent.
    let (lo, hi) = world_bbox(rmask);
    let margin = 0.25 * (hi - lo).max_element() + 3.0 * h;
    let (lo, hi) = (lo - DVec3::splat(margin), hi + DVec3::splat(margin));
    let n = ((hi - lo) / h).ceil();
    let dims = [n.x as usize + 1, n.y as usize + 1, n.z as usize + 1];
    let grid_affine = DMat4::from_translation(lo) * DMat4::from_scale(DVec3::splat(h));
    let ref_field = resample(rmask, DMat4::IDENTITY, dims, grid_affine, 1);
    let cands = proper_signed_permutations();

    let mut sum = vec![0f64; ref_field.len()];
    let mut aligns = Vec::with_capacity(subjects.len());
    for (s, mask) in subjects.iter().enumerate() {
        let m = moments[s];
        let (map, field, dice, runner) = if s == reference {
            (DMat4::IDENTITY, ref_field.clone(), 1.0, f64::NAN)
        } else {
            let (ls, es) = symmetric_eigen(m.covariance);
            let sc = if opts.scale {
                (m.volume_mm3 / rm.volume_mm3).cbrt()
            } else {
                1.0
            };
            let similarity = |rot: DMat3| {
                DMat4::from_translation(m.centroid)
                    * DMat4::from_mat3(rot * sc)
                    * DMat4::from_translation(-rm.centroid)
            };
            let rots: Vec<DMat3> = cands.iter().map(|p| es * *p * er.transpose()).collect();
            let mut maps: Vec<DMat4> = rots.iter().map(|&r| similarity(r)).collect();
            let score = |map: DMat4| {
                let f = resample(mask, map, dims, grid_affine, 2);
                dice_strided(&f, &ref_field, dims, 2)
            };
            let scores: Vec<f64> = maps.iter().map(|&map| score(map)).collect();
            // The fit's placement rule: in the shared frame the kept frame (no rotation) or the
            // candidate closest to it within the margin of the best Dice.
            let angles: Vec<f64> = rots.iter().map(|&r| rotation_angle(r)).collect();
            let ambiguous = ill_defined_axes(lr, rule.ambiguity_gap)
                || ill_defined_axes(ls, rule.ambiguity_gap);
            let kept_map = similarity(DMat3::IDENTITY);
            let kept = (rule.frame == PlacementFrame::Shared).then(|| score(kept_map));
            let choice = choose(&scores, &angles, kept, ambiguous, &rule);
            maps.push(kept_map);
            let mut scores = scores;
            scores.push(kept.unwrap_or(0.0));
            let best = choice.index;
            let runner = (0..scores.len())
                .filter(|&c| c != best)
                .map(|c| scores[c])
                .fold(0.0, f64::max);
            let f = resample(mask, maps[best], dims, grid_affine, 1);
            (maps[best], f, scores[best], runner)
        };
        for (acc, v) in sum.iter_mut().zip(&field) {
            *acc += *v as f64;
        }
        let lin = DMat3::from_mat4(map);
        aligns.push(SubjectAlignment {
            volume_mm3: m.volume_mm3,
            scale: lin.determinant().cbrt(),
            linear: rows(lin),
            translation: map.w_axis.truncate().to_array(),
            dice,
            runner_up_dice: runner,
        });
        observer.aligned(s, aligns.last().expect("just pushed"));
    }
    let ns = subjects.len() as f64;
    let mean_data: Vec<f32> = sum.iter().map(|&v| (v / ns) as f32).collect();
    let mean_image = Volume::new(dims, mean_data, grid_affine)?;
    let align_ms = t_align.elapsed().as_secs_f64() * 1e3;
    let t_surface = std::time::Instant::now();
    let mut template = template_from_field(&mean_image, &opts.template)?;
    observer.surface(&template);
    let surface_ms = t_surface.elapsed().as_secs_f64() * 1e3;

    let mut report = GroupReport {
        reference,
        subjects: aligns,
        grid_dims: dims,
        spacing_mm: h,
        refine: Vec::new(),
        refine_stopped: None,
        align_ms,
        surface_ms,
        refine_ms: 0.0,
        surface: template.report.result.clone(),
        refined: None,
    };
    if opts.refine_rounds > 0 {
        let t_refine = std::time::Instant::now();
        refine(&mut template, subjects, opts, &mut report, observer)?;
        report.refined = Some(StageQuality::of(&template.mesh));
        report.refine_ms = t_refine.elapsed().as_secs_f64() * 1e3;
    }
    Ok(GroupResult {
        template,
        mean_image,
        report,
    })
}

fn world_bbox(mask: &Volume<u8>) -> (DVec3, DVec3) {
    let [nx, ny, nz] = mask.dims();
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if *mask.get(i, j, k) != 0 {
                    for c in 0..8 {
                        let o = DVec3::new(
                            (c & 1) as f64 - 0.5,
                            ((c >> 1) & 1) as f64 - 0.5,
                            ((c >> 2) & 1) as f64 - 0.5,
                        );
                        let p = mask.voxel_to_world(DVec3::new(i as f64, j as f64, k as f64) + o);
                        lo = lo.min(p);
                        hi = hi.max(p);
                    }
                }
            }
        }
    }
    (lo, hi)
}

/// Mean and maximum distance of `points` from the surface `to`.
fn surface_change(points: &[DVec3], to: &Mesh) -> Result<(f64, f64)> {
    let surf = projection_surface(to)?;
    let d: Vec<f64> = points
        .par_iter()
        .map(|p| (surf.project_local_point(*p, false).point - *p).length())
        .collect();
    let n = d.len().max(1) as f64;
    Ok((
        d.iter().sum::<f64>() / n,
        d.iter().copied().fold(0.0, f64::max),
    ))
}

fn refine(
    template: &mut TemplateResult,
    subjects: &[Volume<u8>],
    opts: &GroupOptions,
    report: &mut GroupReport,
    observer: &dyn GroupObserver,
) -> Result<()> {
    let genus = template.report.genus;
    for round in 0..opts.refine_rounds {
        let t_round = std::time::Instant::now();
        let cur = template.mesh.clone();
        let fits = subjects
            .par_iter()
            .enumerate()
            .map(|(i, m)| {
                let r = fit(&cur, m, &opts.fit, None, &mut NoObserver).map_err(|e| {
                    Error::new(
                        e.kind(),
                        format!(
                            "refinement round {}, fit to subject {i}: {}",
                            round + 1,
                            e.message()
                        ),
                    )
                })?;
                observer.fitted(round, i, r.report.qc.dice, r.report.converged);
                Ok(r)
            })
            .collect::<Result<Vec<_>>>()?;
        let fit_dice: Vec<f64> = fits.iter().map(|r| r.report.qc.dice).collect();
        let fit_converged: Vec<bool> = fits.iter().map(|r| r.report.converged).collect();
        let fit_self_intersections: Vec<usize> = fits
            .iter()
            .map(|r| r.report.qc.self_intersecting_pairs)
            .collect();
        let nv = cur.n_vertices();
        let mut acc = vec![DVec3::ZERO; nv];
        let excluded: Vec<usize> = (0..fits.len())
            .filter(|&i| fit_dice[i] < opts.refine_min_dice)
            .collect();
        let used: Vec<&Mesh> = (0..fits.len())
            .filter(|i| !excluded.contains(i))
            .map(|i| &fits[i].fitted)
            .collect();
        let mut rr = RefineRound {
            rms_change_mm: 0.0,
            max_change_mm: 0.0,
            surface_change_mm: 0.0,
            max_surface_change_mm: 0.0,
            fit_dice,
            fit_converged,
            fit_self_intersections,
            excluded,
            accepted: false,
            ms: 0.0,
        };
        if used.is_empty() {
            rr.ms = t_round.elapsed().as_secs_f64() * 1e3;
            observer.round(round, &rr);
            report.refine.push(rr);
            report.refine_stopped = Some(format!(
                "no fit reached Dice {}; kept the template",
                opts.refine_min_dice
            ));
            break;
        }
        // The fits are aligned onto the reference subject's fit (when it is among those
        // averaged): the mean then lives in the reference's frame and has its size, as the mean
        // shape image does, and the shrinkage of the smoothed first template is not carried on.
        let target = if rr.excluded.contains(&report.reference) {
            &cur
        } else {
            &fits[report.reference].fitted
        };
        for f in &used {
            let (s, r, t) = procrustes_similarity(f.positions(), target.positions())?;
            for (a, p) in acc.iter_mut().zip(f.positions()) {
                *a += r * *p * s + t;
            }
        }
        let mean: Vec<DVec3> = acc.iter().map(|a| *a / used.len() as f64).collect();
        let d2: Vec<f64> = mean
            .iter()
            .zip(cur.positions())
            .map(|(a, b)| (*a - *b).length_squared())
            .collect();
        rr.rms_change_mm = (d2.iter().sum::<f64>() / nv as f64).sqrt();
        rr.max_change_mm = d2.iter().copied().fold(0.0, f64::max).sqrt();
        (rr.surface_change_mm, rr.max_surface_change_mm) = surface_change(&mean, &cur)?;
        let mut next = cur.clone();
        next.set_positions(mean)?;
        let rep = analyze(&next);
        rr.accepted = rep.genus == Some(genus)
            && rep.outward
            && rep.degenerate_faces == 0
            && count_self_intersections(&next) == 0;
        rr.ms = t_round.elapsed().as_secs_f64() * 1e3;
        observer.round(round, &rr);
        let (accepted, change) = (rr.accepted, rr.surface_change_mm);
        report.refine.push(rr);
        if !accepted {
            report.refine_stopped = Some(
                "the averaged mesh self-intersects or lost its topology; kept the previous template"
                    .into(),
            );
            break;
        }
        template.mesh = next;
        if change < opts.refine_tolerance_mm {
            report.refine_stopped = Some(format!(
                "the mean surface moved {change:.4} mm (< refine_tolerance_mm = {} mm)",
                opts.refine_tolerance_mm
            ));
            break;
        }
    }
    template.report.result = StageQuality::of(&template.mesh);
    template.report.volume_mm3 = crate::mesh::moments::signed_volume(&template.mesh);
    template.report.area_mm2 = template.mesh.area();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn procrustes_recovers_a_similarity() {
        let pts: Vec<DVec3> = (0..50)
            .map(|i| {
                let t = i as f64;
                DVec3::new((t * 0.7).sin() * 3.0, (t * 1.3).cos() * 2.0, t * 0.1 - 2.0)
            })
            .collect();
        let r = DMat3::from_axis_angle(DVec3::new(1.0, 2.0, -0.5).normalize(), 2.1);
        let (s, t) = (1.7, DVec3::new(4.0, -1.0, 9.0));
        let dst: Vec<DVec3> = pts.iter().map(|p| r * *p * s + t).collect();
        let (s2, r2, t2) = procrustes_similarity(&pts, &dst).unwrap();
        assert!((s2 - s).abs() < 1e-9, "{s2}");
        assert!((r2 - r).abs_diff_eq(DMat3::ZERO, 1e-9), "{r2} vs {r}");
        assert!((t2 - t).length() < 1e-8);
        // A reflection in the data is not reproduced: R stays a rotation.
        let mir: Vec<DVec3> = dst.iter().map(|p| DVec3::new(-p.x, p.y, p.z)).collect();
        let (_, r3, _) = procrustes_similarity(&pts, &mir).unwrap();
        assert!((r3.determinant() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn there_are_24_proper_signed_permutations() {
        let c = proper_signed_permutations();
        assert_eq!(c.len(), 24);
        for (i, a) in c.iter().enumerate() {
            for b in &c[i + 1..] {
                assert!(!a.abs_diff_eq(*b, 1e-12));
            }
        }
    }
}
