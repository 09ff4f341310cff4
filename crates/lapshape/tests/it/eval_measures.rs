//! Acceptance tests of the evaluation measures against independent expectations: analytic
//! spheres, known affine maps, a mesh against itself, and a hand-counted pair of crossing boxes.

use glam::{DMat4, DVec3};
use lapshape::eval::{correspondence_error, dice, evaluate, surface_distance};
use lapshape::shapes::icosphere;
use lapshape::voxelize::{grid_around, voxelize};
use lapshape::{ErrorKind, Mesh, Volume};

fn sphere_mask(radius: f64, spacing: f64, half_extent: f64) -> Volume<u8> {
    // Analytic ball on a grid centred at the origin (voxel centre inside ⇔ |x| < r).
    let n = (2.0 * half_extent / spacing).ceil() as usize + 1;
    let lo = -(n as f64 - 1.0) * spacing / 2.0;
    let aff = DMat4::from_translation(DVec3::splat(lo)) * DMat4::from_scale(DVec3::splat(spacing));
    let mut data = vec![0u8; n * n * n];
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = aff.transform_point3(DVec3::new(i as f64, j as f64, k as f64));
                if p.length() < radius {
                    data[i + n * (j + n * k)] = 1;
                }
            }
        }
    }
    Volume::new([n, n, n], data, aff).unwrap()
}

#[test]
fn icosphere_volume_lies_within_its_inscribed_polyhedron_bounds() {
    let r = 10.0;
    let m = icosphere(5, r, DVec3::ZERO);
    let mask = sphere_mask(r, 0.5, 11.0);
    let rep = evaluate(&m, &mask, None, None).unwrap();
    // The polyhedron is inscribed in the sphere and contains the ball of radius h_min, the
    // smallest distance from the centre to a face plane.
    let h_min = (0..m.n_faces())
        .map(|f| {
            let [a, b, c] = m.triangle(f);
            let n = (b - a).cross(c - a).normalize();
            n.dot(a).abs()
        })
        .fold(f64::INFINITY, f64::min);
    let ball = |x: f64| 4.0 / 3.0 * std::f64::consts::PI * x * x * x;
    assert!(rep.volume_mm3 < ball(r), "{} ≥ {}", rep.volume_mm3, ball(r));
    assert!(
        rep.volume_mm3 > ball(h_min),
        "{} ≤ {}",
        rep.volume_mm3,
        ball(h_min)
    );
    assert!((rep.volume_mm3 / ball(r) - 1.0).abs() < 1e-3);
    // The analytic ball's voxel volume is within a percent too.
    assert!((rep.mask_volume_mm3 / ball(r) - 1.0).abs() < 0.01);
}

#[test]
fn dice_is_one_against_own_voxelisation_and_the_analytic_ratio_against_a_larger_sphere() {
    let r = 8.0;
    let m = icosphere(5, r, DVec3::ZERO);
    let grid = grid_around(&m, 0.25, 3.0).unwrap();
    let own = voxelize(&m, grid.dims, grid.affine).unwrap();
    assert_eq!(dice(&m, &own).unwrap(), 1.0);
    // A ⊂ B: SI = 2|A|/(|A| + |B|) = 2r³/(r³ + R³).
    let big_r = 8.8;
    let big = icosphere(5, big_r, DVec3::ZERO);
    let big_mask = voxelize(&big, grid.dims, grid.affine).unwrap();
    let expect = 2.0 * r.powi(3) / (r.powi(3) + big_r.powi(3));
    let d = dice(&m, &big_mask).unwrap();
    assert!((d - expect).abs() < 0.005, "Dice {d} vs analytic {expect}");
    // Against an analytic ball mask (independent of the voxeliser).
    let ball = sphere_mask(big_r, 0.25, 10.0);
    let d = dice(&m, &ball).unwrap();
    assert!((d - expect).abs() < 0.005, "Dice {d} vs analytic {expect}");
    let empty = Volume::new([4, 4, 4], vec![0u8; 64], DMat4::IDENTITY).unwrap();
    assert_eq!(
        dice(&m, &empty).unwrap_err().kind(),
        ErrorKind::InvalidInput
    );
}

#[test]
fn a_known_affine_scale_gives_relative_sd_equal_to_the_scale_factors() {
    let t = icosphere(3, 5.0, DVec3::new(3.0, -2.0, 7.0));
    let s = DVec3::new(1.5, 0.7, 1.1);
    let pivot = DVec3::new(-4.0, 1.0, 2.5);
    let scaled = Mesh::new(
        t.positions()
            .iter()
            .map(|&p| pivot + (p - pivot) * s)
            .collect(),
        t.faces().to_vec(),
    )
    .unwrap();
    let grid = grid_around(&scaled, 0.5, 2.0).unwrap();
    let mask = voxelize(&scaled, grid.dims, grid.affine).unwrap();
    let rep = evaluate(&scaled, &mask, Some(&t), None).unwrap();
    let rel = rep.relative_sd.unwrap();
    for a in 0..3 {
        assert!((rel[a] - s[a]).abs() < 1e-12, "{rel:?}");
    }
    assert_eq!(rep.flipped_faces, Some(0));
    // Each edge scales by between the smallest and largest factor.
    let t_rep = evaluate(
        &t,
        &voxelize(&t, grid.dims, grid.affine).unwrap(),
        None,
        None,
    )
    .unwrap();
    assert!(rep.edges.mean > 0.7 * t_rep.edges.mean && rep.edges.mean < 1.5 * t_rep.edges.mean);
}

#[test]
fn a_mesh_against_itself_has_zero_correspondence_error_and_voxel_precision_distance() {
    let m = icosphere(4, 6.0, DVec3::new(0.3, 0.1, -0.2));
    for spacing in [0.2, 0.5] {
        let grid = grid_around(&m, spacing, 1.0).unwrap();
        let mask = voxelize(&m, grid.dims, grid.affine).unwrap();
        let rep = evaluate(&m, &mask, Some(&m), Some(&m)).unwrap();
        let c = rep.correspondence.unwrap();
        assert_eq!((c.mean_mm, c.p95_mm, c.max_mm), (0.0, 0.0, 0.0));
        let half_diag = 0.5 * spacing * 3f64.sqrt();
        let d = rep.surface_distance;
        assert!(d.max <= half_diag, "spacing {spacing}: {d:?}");
        assert!(d.mean < 0.5 * spacing, "spacing {spacing}: {d:?}");
        assert!(rep.dice > 0.95);
        assert_eq!(rep.self_intersections, 0);
        assert_eq!(rep.flipped_faces, Some(0));
    }
    // Surface distance grows with a known offset: a sphere 1 mm larger is ~1 mm away.
    let grid = grid_around(&m, 0.2, 2.0).unwrap();
    let mask = voxelize(&m, grid.dims, grid.affine).unwrap();
    let bigger = icosphere(4, 7.0, DVec3::new(0.3, 0.1, -0.2));
    let d = surface_distance(&bigger, &mask).unwrap();
    assert!((d.mean - 1.0).abs() < 0.15, "{d:?}");
    assert!(d.max < 1.0 + 0.5 * 0.2 * 3f64.sqrt(), "{d:?}");
    // Correspondence against a 1 mm radially larger sphere: every vertex is 1 mm off.
    let e = correspondence_error(&bigger, &m, 2.0).unwrap();
    assert!((e.mean_mm - 1.0).abs() < 1e-9 && (e.max_mm - 1.0).abs() < 1e-9);
    assert!((e.mean_edges - 0.5).abs() < 1e-9);
}

/// An axis-aligned box with each quad split along its first diagonal (see the face list).
fn boxed(lo: DVec3, hi: DVec3, base: u32, pos: &mut Vec<DVec3>, faces: &mut Vec<[u32; 3]>) {
    for k in 0..2 {
        for j in 0..2 {
            for i in 0..2 {
                pos.push(DVec3::new(
                    if i == 1 { hi.x } else { lo.x },
                    if j == 1 { hi.y } else { lo.y },
                    if k == 1 { hi.z } else { lo.z },
                ));
            }
        }
    }
    // Outward quads (corner index = i + 2j + 4k), split into [a,b,c] and [a,c,d].
    for q in [
        [0, 4, 6, 2],
        [1, 3, 7, 5],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 2, 3, 1],
        [4, 5, 7, 6],
    ] {
        faces.push([base + q[0], base + q[1], base + q[2]]);
        faces.push([base + q[0], base + q[2], base + q[3]]);
    }
}

#[test]
fn two_crossing_boxes_have_the_hand_counted_intersecting_pairs() {
    // Box A = [0,2]³. Box B = [1,3]×[0.2,0.8]×[1.2,1.8] pokes through A's +x face only. A's +x
    // face is split along y = z into (z < y) and (z > y); B's cross-section there lies in z > y.
    // Each of B's 4 side faces has 2 triangles, all spanning x ∈ [1, 3] and so crossing x = 2:
    // 8 triangles × 1 triangle of A = 8 intersecting pairs.
    let mut pos = Vec::new();
    let mut faces = Vec::new();
    boxed(DVec3::ZERO, DVec3::splat(2.0), 0, &mut pos, &mut faces);
    boxed(
        DVec3::new(1.0, 0.2, 1.2),
        DVec3::new(3.0, 0.8, 1.8),
        8,
        &mut pos,
        &mut faces,
    );
    let m = Mesh::new(pos.clone(), faces.clone()).unwrap();
    let grid = grid_around(&m, 0.1, 0.5).unwrap();
    let mask = voxelize(&m, grid.dims, grid.affine).unwrap();
    let rep = evaluate(&m, &mask, None, None).unwrap();
    assert_eq!(rep.self_intersections, 8);
    // Separated boxes do not intersect.
    let apart: Vec<DVec3> = pos
        .iter()
        .enumerate()
        .map(|(i, p)| if i >= 8 { *p + DVec3::X * 5.0 } else { *p })
        .collect();
    let m2 = Mesh::new(apart, faces).unwrap();
    let grid = grid_around(&m2, 0.1, 0.5).unwrap();
    let mask = voxelize(&m2, grid.dims, grid.affine).unwrap();
    assert_eq!(
        evaluate(&m2, &mask, None, None).unwrap().self_intersections,
        0
    );
}

#[test]
fn evaluate_rejects_meshes_out_of_correspondence() {
    let m = icosphere(3, 5.0, DVec3::ZERO);
    let other = icosphere(2, 5.0, DVec3::ZERO);
    let grid = grid_around(&m, 0.5, 1.0).unwrap();
    let mask = voxelize(&m, grid.dims, grid.affine).unwrap();
    let e = evaluate(&m, &mask, Some(&other), None).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidInput);
    assert!(e.message().contains("vertices"), "{}", e.message());
    let e = evaluate(&m, &mask, None, Some(&other)).unwrap_err();
    assert!(e.message().contains("truth"), "{}", e.message());
    let json = serde_json::to_value(evaluate(&m, &mask, Some(&m), Some(&m)).unwrap()).unwrap();
    assert!(json["dice"].as_f64().unwrap() > 0.9);
    assert!(json["correspondence"]["mean_edges"].as_f64().unwrap() == 0.0);
}
