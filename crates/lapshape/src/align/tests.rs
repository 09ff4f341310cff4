//! Unit tests of the placement (`align`).

use super::*;

/// The largest absolute entry of a matrix.
fn mat_max_abs(m: DMat3) -> f64 {
    m.to_cols_array().iter().fold(0.0, |a, &b| a.max(b.abs()))
}
use crate::shapes::icosphere;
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
    let (placed, pl) = place(&sphere, &mask, InitMode::MomentsScale { isotropic: false }).unwrap();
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

/// A mesh of the implicit solid `inside` ≈ ellipsoid: the icosphere of level 4 scaled by
/// `ax`, with vertex radius multiplied by 1 + `bump`·exp(−|d̂ − x̂|²/0.32) (a bump on the
/// +x cap).
fn egg(ax: DVec3, bump: f64) -> Mesh {
    let s = icosphere(4, 1.0, DVec3::ZERO);
    let pos = s
        .positions()
        .iter()
        .map(|&p| {
            let d = p.normalize();
            let w = (-(d - DVec3::X).length_squared() / 0.32).exp();
            p * ax * (1.0 + bump * w)
        })
        .collect();
    Mesh::new(pos, s.faces().to_vec()).unwrap()
}

/// The voxel mask of `mesh` mapped by x ↦ r x + c at spacing `h`.
fn mask_of(mesh: &Mesh, r: DMat3, c: DVec3, h: f64) -> Volume<u8> {
    let m = Mesh::new(
        mesh.positions().iter().map(|&p| r * p + c).collect(),
        mesh.faces().to_vec(),
    )
    .unwrap();
    let g = crate::voxelize::grid_around(&m, h, 2.0).unwrap();
    crate::voxelize::voxelize(&m, g.dims, g.affine).unwrap()
}

fn rule(frame: PlacementFrame) -> PlacementRule {
    PlacementRule {
        frame,
        ..PlacementRule::default()
    }
}

#[test]
fn choose_prefers_the_identity_within_the_margin_and_the_best_score_outside_it() {
    let angles = [3.0, 0.2, 1.5];
    let shared = rule(PlacementFrame::Shared);
    let indep = rule(PlacementFrame::Independent);
    // 0.2 rad scores 0.04 below the best: within the shared margin, outside the tie window.
    let scores = [0.90, 0.86, 0.70];
    assert_eq!(choose(&scores, &angles, None, false, &shared).index, 1);
    assert_eq!(choose(&scores, &angles, None, false, &indep).index, 0);
    // 0.06 below: clearly worse, the best wins in both frames.
    let scores = [0.92, 0.86, 0.70];
    assert_eq!(choose(&scores, &angles, None, false, &shared).index, 0);
    // Ambiguous: the kept frame unless a candidate beats it by more than the margin.
    let c = choose(&scores, &angles, Some(0.88), true, &shared);
    assert!(c.frame_kept && c.index == 3);
    let c = choose(&scores, &angles, Some(0.80), true, &shared);
    assert!(!c.frame_kept && c.index == 0);
    assert!(!choose(&scores, &angles, Some(0.88), true, &indep).frame_kept);
}

#[test]
fn covariance_map_is_symmetric_and_matches_the_covariances() {
    let r = DMat3::from_rotation_x(0.4) * DMat3::from_rotation_z(1.2);
    let sm = r * DMat3::from_diagonal(DVec3::new(9.0, 5.0, 2.0)) * r.transpose();
    let q = DMat3::from_rotation_y(-0.7);
    let st = q * DMat3::from_diagonal(DVec3::new(4.0, 3.9, 1.0)) * q.transpose();
    let a = covariance_map(sm, st);
    let back = a * sm * a.transpose();
    for k in 0..3 {
        assert!((back.col(k) - st.col(k)).length() < 1e-9, "{back:?}");
        assert!((a.col(k) - a.row(k)).length() < 1e-12);
    }
    let (l, _) = symmetric_eigen(a);
    assert!(l.z > 0.0);
    // Between a covariance and itself it is the identity.
    let i = covariance_map(sm, sm);
    assert!(mat_max_abs(i - DMat3::IDENTITY) < 1e-9);
}

#[test]
fn an_egg_posed_at_5_degrees_is_placed_at_5_not_175_degrees() {
    // Template: an egg (bump on the +x cap). Target: the same egg rotated 5° about z, with
    // extra mass on its −x cap, so that the 180° flip about z (which puts the template's
    // bump on the −x cap) overlaps slightly better than the right placement.
    let ax = DVec3::new(12.0, 8.0, 5.0);
    let template = egg(ax, 0.12);
    let target_shape = {
        let s = icosphere(4, 1.0, DVec3::ZERO);
        let pos = s
            .positions()
            .iter()
            .map(|&p| {
                let d = p.normalize();
                let wp = (-(d - DVec3::X).length_squared() / 0.32).exp();
                let wm = (-(d + DVec3::X).length_squared() / 0.32).exp();
                p * ax * (1.0 + 0.12 * wp + 0.2 * wm)
            })
            .collect();
        Mesh::new(pos, s.faces().to_vec()).unwrap()
    };
    let pose = DMat3::from_rotation_z(5f64.to_radians());
    let mask = mask_of(&target_shape, pose, DVec3::new(2.0, -1.0, 3.0), 0.4);
    let mode = InitMode::MomentsScale { isotropic: false };
    let (_, shared) =
        place_with(&template, &mask, mode, &rule(PlacementFrame::Shared), None).unwrap();
    let (_, indep) = place_with(
        &template,
        &mask,
        mode,
        &rule(PlacementFrame::Independent),
        None,
    )
    .unwrap();
    assert!(!shared.ambiguous);
    // The flip scores better, by less than the margin: the independent frame takes it.
    assert!(
        (indep.rotation_angle_deg - 175.0).abs() < 3.0,
        "independent: {:?}",
        indep.candidates
    );
    assert!(indep.selection_score > shared.selection_score + TIE_TOLERANCE);
    // The shared frame keeps the frame (0°) or takes the 5° assignment, never the flip.
    assert!(
        shared.rotation_angle_deg < 8.0,
        "shared: {:?}",
        shared.candidates
    );
    assert!((shared.runner_up_angle_deg - 175.0).abs() < 3.0);
    assert!(shared.runner_up_score > shared.selection_score);
}

#[test]
fn a_c2_phantom_rotated_by_180_degrees_is_found_in_both_frames() {
    let template = crate::shapes::phantom::c2(1500);
    let c = volume_moments(&template).unwrap().centroid;
    let r = DMat3::from_rotation_z(std::f64::consts::PI) * DMat3::from_rotation_x(0.1);
    let mask = mask_of(&template, r, c - r * c, 0.5);
    let mode = InitMode::MomentsScale { isotropic: false };
    for frame in [PlacementFrame::Independent, PlacementFrame::Shared] {
        let (_, p) = place_with(&template, &mask, mode, &rule(frame), None).unwrap();
        let want = rotation_angle(r).to_degrees();
        assert!(
            (p.rotation_angle_deg - want).abs() < 3.0 && p.score > 0.9,
            "{frame:?}: {} vs {want}, score {}",
            p.rotation_angle_deg,
            p.score
        );
    }
}

#[test]
fn an_ambiguous_sphere_keeps_the_frame_in_the_shared_frame() {
    // A near-sphere (bump on one cap: variances differ by < 5 %) posed by 8° about y.
    let template = icosphere(4, 10.0, DVec3::ZERO);
    let shape = egg(DVec3::splat(10.0), 0.05);
    let pose = DMat3::from_rotation_y(8f64.to_radians());
    let mask = mask_of(&shape, pose, DVec3::new(1.0, 2.0, -3.0), 0.4);
    let mode = InitMode::MomentsScale { isotropic: false };
    let (placed, p) =
        place_with(&template, &mask, mode, &rule(PlacementFrame::Shared), None).unwrap();
    assert!(p.ambiguous && p.frame_kept, "{p:?}");
    assert_eq!(p.rotation_angle_deg, 0.0);
    assert_eq!(p.candidate, KEPT_FRAME_CANDIDATE);
    // No rotation: the linear part is symmetric positive definite (a pure stretch).
    let a = mat_from_rows(p.linear);
    assert!(mat_max_abs(a - a.transpose()) < 1e-12);
    let (l, _) = symmetric_eigen(a);
    assert!(l.z > 0.9 && l.x < 1.1, "{l:?}");
    assert_eq!(placed.n_vertices(), template.n_vertices());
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
