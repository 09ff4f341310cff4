//! QC flags: the checks that mark a fit whose vertex correspondence may be wrong even though it
//! looks right (high Dice, no error).
//!
//! The thresholds are the `[qc]` table of the fit configuration ([`QcThresholds`], each with a
//! default and a valid range checked by [`crate::fit::FitConfig::check`]); the flags
//! ([`QcFlags`]) are a pure function of the report's numbers and the thresholds
//! ([`QcFlags::evaluate`]), stored in [`crate::fit::FitReport::flags`]. The thresholds' type lives
//! with the configuration ([`crate::fit::config`]) and the flags' type with the report
//! ([`crate::fit::report`]); this module computes them.
//!
//! | flag | raised when | default |
//! |---|---|---|
//! | `flipped_faces` | F_flip / F > `max_flipped_fraction`, F_flip = faces whose normal points against the same face's normal in the template as given (n_fit · n_template < 0) | 0.01 |
//! | `large_rotation` | placement rotation angle > `max_rotation_deg` | 45° |
//! | `self_intersections` | self-intersecting pairs > `max_self_intersecting_pairs` | 0 |
//! | `high_surface_distance` | symmetric p95 surface distance > `max_p95_distance_voxels` · h (h = smallest voxel spacing) | 2 |
//! | `distortion` | F_dist / F > `max_distorted_fraction`, F_dist = faces with normalised area ratio r_f outside [1/k, k], k = `distortion_ratio` | 0.05, k = 4 |
//! | `low_dice` | Dice (Eq. 6) < `min_dice` (or NaN) | 0.9 |
//! | `not_converged` | the fit stopped for another reason than convergence (iteration cap, or a stage ended by the fold check: a rejected step, or one of which it held ≥ 5 % of the vertices) | — |
//! | `placement_ambiguous` | two principal variances nearly equal (II.A) | — |
//! | `landmark_snap` | with `landmark_snap = "flag"`: a landmark farther than `landmark_max_snap_edges` mean edge lengths from the template (its vertex or surface point), or two vertex landmarks on one vertex | 3 |
//!
//! The normalised area ratio of face f is r_f = (A_f / Ā_f) / (Σ A / Σ Ā), with A the fitted and
//! Ā the placed template's face areas: a uniform scale gives r_f = 1 everywhere.

use crate::error::{Error, Result};
use crate::fit::report::{FitReport, LandmarkSnap, StopReason};
use crate::io::landmarks::Landmark;
use crate::mesh::quality::edge_stats_of;
use crate::mesh::topology::{edge_lengths_of, unique_edges};
use crate::mesh::Mesh;

pub use crate::fit::config::{QcThresholds, SnapPolicy};
pub use crate::fit::report::{QcFlags, FLAG_NAMES};

impl QcFlags {
    /// The flag values in the order of [`FLAG_NAMES`].
    pub fn values(&self) -> [bool; 9] {
        [
            self.flipped_faces,
            self.large_rotation,
            self.self_intersections,
            self.high_surface_distance,
            self.distortion,
            self.low_dice,
            self.not_converged,
            self.placement_ambiguous,
            self.landmark_snap,
        ]
    }

    /// Flags from their values in the order of [`FLAG_NAMES`], with `raised` filled in.
    pub fn from_values(v: [bool; 9]) -> QcFlags {
        QcFlags {
            flipped_faces: v[0],
            large_rotation: v[1],
            self_intersections: v[2],
            high_surface_distance: v[3],
            distortion: v[4],
            low_dice: v[5],
            not_converged: v[6],
            placement_ambiguous: v[7],
            landmark_snap: v[8],
            raised: FLAG_NAMES
                .iter()
                .zip(v)
                .filter(|(_, on)| *on)
                .map(|(n, _)| n.to_string())
                .collect(),
        }
    }

    /// The flags of `report` under thresholds `t` (see the module table).
    pub fn evaluate(report: &FitReport, t: &QcThresholds) -> QcFlags {
        let q = &report.qc;
        let faces = q.n_faces.max(1) as f64;
        let h = report.config.min_spacing;
        QcFlags::from_values([
            q.flipped_faces as f64 / faces > t.max_flipped_fraction,
            report.placement.rotation_angle_deg > t.max_rotation_deg,
            q.self_intersecting_pairs > t.max_self_intersecting_pairs,
            q.surface_distance.p95.is_nan()
                || q.surface_distance.p95 > t.max_p95_distance_voxels * h,
            q.distorted_faces as f64 / faces > t.max_distorted_fraction,
            q.dice.is_nan() || q.dice < t.min_dice,
            report.stop_reason != StopReason::Converged,
            report.placement.ambiguous,
            report.landmark_snaps.iter().any(|s| s.suspect(t)),
        ])
    }

    /// Whether any flag is raised.
    pub fn any(&self) -> bool {
        self.values().iter().any(|&v| v)
    }

    /// The raised flags' names joined by `;` ("" when none).
    pub fn joined(&self) -> String {
        self.raised.join(";")
    }
}

impl LandmarkSnap {
    /// Whether this snap breaks the landmark rule of `t` (too far, or a shared vertex).
    pub fn suspect(&self, t: &QcThresholds) -> bool {
        self.shares_vertex_with.is_some()
            || self.distance_edges.is_nan()
            || self.distance_edges > t.landmark_max_snap_edges
    }
}

/// Mean edge length of `mesh` over its unique edges, mm.
fn mean_edge(mesh: &Mesh) -> f64 {
    edge_stats_of(&edge_lengths_of(
        &unique_edges(mesh.faces()),
        mesh.positions(),
    ))
    .mean
}

/// The snap record of every landmark on `template`: distance to its vertex in mm and in mean
/// edge lengths, and the earlier landmark sharing its vertex. Errors (InvalidInput) for a vertex
/// index outside the template.
pub fn landmark_snaps(landmarks: &[Landmark], template: &Mesh) -> Result<Vec<LandmarkSnap>> {
    if let Some(l) = landmarks
        .iter()
        .find(|l| l.vertex as usize >= template.n_vertices())
    {
        return Err(Error::invalid_input(format!(
            "landmark \"{}\" refers to vertex {}, but the template has {} vertices",
            l.name,
            l.vertex,
            template.n_vertices()
        )));
    }
    if let Some((l, face)) = landmarks.iter().find_map(|l| {
        l.surface
            .map(|s| s.face)
            .filter(|&f| f as usize >= template.n_faces())
            .map(|f| (l, f))
    }) {
        return Err(Error::invalid_input(format!(
            "landmark \"{}\" refers to face {face}, but the template has {} faces",
            l.name,
            template.n_faces()
        )));
    }
    let edge = mean_edge(template);
    let mut owner: std::collections::BTreeMap<u32, &str> = Default::default();
    Ok(landmarks
        .iter()
        .map(|l| {
            // Two vertex landmarks on one vertex are one point; surface points stay distinct.
            let shares = match l.surface {
                Some(_) => None,
                None => {
                    let s = owner.get(&l.vertex).map(|n| n.to_string());
                    owner.entry(l.vertex).or_insert(&l.name);
                    s
                }
            };
            LandmarkSnap {
                name: l.name.clone(),
                vertex: l.vertex,
                face: l.surface.map(|s| s.face),
                distance_mm: l.snap_distance,
                distance_edges: if edge > 0.0 {
                    l.snap_distance / edge
                } else {
                    0.0
                },
                shares_vertex_with: shares,
            }
        })
        .collect())
}

/// One sentence per suspect snap of `snaps` on `template` (farther than `limit_edges` mean edge lengths from
/// its vertex, or sharing a vertex with an earlier landmark); empty when none is suspect.
pub fn snap_problems(snaps: &[LandmarkSnap], template: &Mesh, limit_edges: f64) -> Vec<String> {
    let edge = mean_edge(template);
    let mut problems = Vec::new();
    for s in snaps {
        if s.distance_edges.is_nan() || s.distance_edges > limit_edges {
            let from = match s.face {
                Some(f) => format!("the template surface (face {f})"),
                None => format!("the nearest template vertex ({})", s.vertex),
            };
            problems.push(format!(
                "landmark \"{}\" lies {:.3} mm from {from}, {:.1} mean edge lengths (limit \
                 {limit_edges} = {:.3} mm)",
                s.name,
                s.distance_mm,
                s.distance_edges,
                limit_edges * edge
            ));
        }
        if let Some(other) = &s.shares_vertex_with {
            problems.push(format!(
                "landmarks \"{other}\" and \"{}\" both snap to template vertex {}",
                s.name, s.vertex
            ));
        }
    }
    problems
}

/// The landmark check of a fit: [`landmark_snaps`], then — with `landmark_snap = "refuse"` —
/// an error (InvalidInput) for any of [`snap_problems`]; the message names the landmark and the
/// distance, and points at the frame (LPS vs RAS) as the likely cause.
pub fn check_landmarks(
    landmarks: &[Landmark],
    template: &Mesh,
    t: &QcThresholds,
) -> Result<Vec<LandmarkSnap>> {
    let snaps = landmark_snaps(landmarks, template)?;
    if t.landmark_snap == SnapPolicy::Refuse {
        let problems = snap_problems(&snaps, template, t.landmark_max_snap_edges);
        if !problems.is_empty() {
            return Err(Error::invalid_input(format!(
                "{}; the landmarks are probably not in the template's frame (RAS mm): points \
                 exported in LPS have x and y negated — convert them, or set qc.landmark_snap = \
                 \"flag\" in the fit configuration to fit anyway and flag the result",
                problems.join("; ")
            )));
        }
    }
    Ok(snaps)
}

/// Smallest interior angle below which a face counts as a sliver, degrees.
pub const SLIVER_ANGLE_DEG: f64 = 2.0;
/// Edge length below which (as a fraction of the mean edge) an edge counts as degenerate.
pub const SHORT_EDGE_FRACTION: f64 = 0.02;

/// Warnings about a template with slivers or degenerate faces (a face with an interior angle
/// below [`SLIVER_ANGLE_DEG`], or an edge shorter than [`SHORT_EDGE_FRACTION`] × the mean
/// edge): such faces make the Laplacian and the fold check ill-conditioned (steps get
/// rejected), so the warning names `lapshape template` (isotropic remeshing) as the fix.
pub fn template_warnings(template: &Mesh) -> Vec<String> {
    let lengths = edge_lengths_of(&unique_edges(template.faces()), template.positions());
    let e = edge_stats_of(&lengths);
    let short = lengths
        .iter()
        .filter(|&&l| l < SHORT_EDGE_FRACTION * e.mean)
        .count();
    let mut slivers = 0usize;
    let mut min_angle = f64::INFINITY;
    for f in 0..template.n_faces() {
        let t = template.triangle(f);
        let mut face_min = f64::INFINITY;
        for k in 0..3 {
            let (p, q, r) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            let (u, v) = (q - p, r - p);
            let a = u.cross(v).length().atan2(u.dot(v)).to_degrees();
            face_min = face_min.min(a);
        }
        min_angle = min_angle.min(face_min);
        slivers += (face_min < SLIVER_ANGLE_DEG) as usize;
    }
    if slivers == 0 && short == 0 {
        return Vec::new();
    }
    vec![format!(
        "the template has {slivers} sliver or degenerate faces (interior angle below \
         {SLIVER_ANGLE_DEG}°; smallest {min_angle:.3}°) and {short} edges shorter than \
         {SHORT_EDGE_FRACTION} × the mean edge ({:.4} mm; shortest {:.3e} mm): the fit's steps \
         may be rejected and the result unreliable; remesh it with `lapshape template` \
         (isotropic remeshing)",
        e.mean, e.min
    )]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholds_are_checked_against_their_ranges_by_the_config() {
        use crate::fit::FitConfig;
        FitConfig::from_toml_str("[qc]\nmin_dice = 0.9\n").unwrap();
        for (key, value) in [
            ("max_flipped_fraction", "1.5"),
            ("max_rotation_deg", "-1.0"),
            ("max_p95_distance_voxels", "0.0"),
            ("distortion_ratio", "1.0"),
            ("min_dice", "nan"),
            ("landmark_max_snap_edges", "inf"),
        ] {
            let e = FitConfig::from_toml_str(&format!("[qc]\n{key} = {value}\n")).unwrap_err();
            assert!(
                e.message().contains(&format!("qc.{key}")),
                "{key} = {value}: {}",
                e.message()
            );
        }
    }

    #[test]
    fn raised_names_follow_the_values() {
        let f = QcFlags::from_values([true, false, false, false, false, true, false, false, true]);
        assert_eq!(f.joined(), "flipped_faces;low_dice;landmark_snap");
        assert!(f.any());
        assert_eq!(f.values()[5], f.low_dice);
        assert!(!QcFlags::from_values([false; 9]).any());
    }
}
