//! Marching tetrahedra: closed, oriented, manifold surfaces of the right genus that voxelise back
//! to the input mask.

use crate::support::geom;

use geom::{check_closed_oriented_manifold, components, dice, genus};
use glam::{DMat3, DMat4, DVec3};
use lapshape::extract::marching_cubes::{extract, extract_mask};
use lapshape::mesh::moments::signed_volume;
use lapshape::shapes::{icosphere, torus};
use lapshape::voxelize::{grid_around, voxelize};
use lapshape::{Mesh, Volume};
use proptest::prelude::*;

fn roundtrip(m: &Mesh, aff: Option<(DMat4, [usize; 3])>, expect_genus: i64) {
    let (aff, dims) = aff.unwrap_or_else(|| {
        let g = grid_around(m, 0.5, 1.5).unwrap();
        (g.affine, g.dims)
    });
    let mask = voxelize(m, dims, aff).unwrap();
    let s = extract_mask(&mask).unwrap();
    check_closed_oriented_manifold(&s).unwrap();
    assert_eq!(genus(&s), expect_genus);
    let v = signed_volume(&s);
    let mv = signed_volume(m);
    assert!(v > 0.0);
    assert!((v - mv).abs() / mv < 0.05, "{v} vs {mv}");
    let back = voxelize(&s, dims, aff).unwrap();
    let d = dice(&mask, &back);
    assert!(d >= 0.98, "dice {d}");
    // Stronger: every voxel centre is on the right side of the extracted surface.
    assert_eq!(back, mask);
}

#[test]
fn sphere_round_trip() {
    roundtrip(&icosphere(4, 8.0, DVec3::new(0.3, 0.1, -0.2)), None, 0);
}

#[test]
fn torus_round_trip() {
    roundtrip(&torus(9.0, 3.0, 96, 48, DVec3::ZERO), None, 1);
}

#[test]
fn negative_determinant_oblique_grid_stays_outward() {
    let rot = DMat3::from_axis_angle(DVec3::new(0.3, -1.0, 0.5).normalize(), 0.6);
    let lin = rot * DMat3::from_diagonal(DVec3::new(0.5, -0.6, 0.7));
    let aff = DMat4::from_mat3_translation(lin, -(lin * DVec3::splat(25.0)));
    roundtrip(
        &torus(9.0, 3.5, 96, 48, DVec3::ZERO),
        Some((aff, [50, 50, 50])),
        1,
    );
}

#[test]
fn float_field_sphere_is_close_to_the_analytic_surface() {
    let n = 40;
    let data: Vec<f32> = (0..n * n * n)
        .map(|x| {
            let (i, j, k) = (x % n, (x / n) % n, x / (n * n));
            let p = DVec3::new(i as f64, j as f64, k as f64) * 0.5 - DVec3::splat(9.75);
            (8.0 - p.length()) as f32
        })
        .collect();
    let aff = DMat4::from_translation(DVec3::splat(-9.75)) * DMat4::from_scale(DVec3::splat(0.5));
    let vol = Volume::new([n, n, n], data, aff).unwrap();
    let m = extract(&vol, 0.0).unwrap();
    check_closed_oriented_manifold(&m).unwrap();
    assert_eq!(genus(&m), 0);
    for p in m.positions() {
        assert!((p.length() - 8.0).abs() < 0.05, "{}", p.length());
    }
    let exact = 4.0 / 3.0 * std::f64::consts::PI * 512.0;
    assert!((signed_volume(&m) - exact).abs() / exact < 0.01);
    assert!(extract(&vol, 100.0).is_err());
}

#[test]
fn surface_touching_the_border_is_closed() {
    let mask = Volume::new([4, 3, 2], vec![1u8; 24], DMat4::IDENTITY).unwrap();
    let m = extract_mask(&mask).unwrap();
    check_closed_oriented_manifold(&m).unwrap();
    assert_eq!(genus(&m), 0);
    // The padding crossings are half a voxel beyond the outer centres: the bounding box is the
    // 4×3×2 voxel box; the solid lies between the centres' hull (3×2×1) and that box.
    let (lo, hi) = m.bounding_box().unwrap();
    assert!((lo - DVec3::splat(-0.5)).length() < 1e-12, "{lo}");
    assert!((hi - DVec3::new(3.5, 2.5, 1.5)).length() < 1e-12, "{hi}");
    let v = signed_volume(&m);
    assert!(v > 6.0 && v < 24.0, "{v}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, .. ProptestConfig::default() })]
    #[test]
    fn random_blobs_give_closed_manifolds(
        nx in 8usize..=12, ny in 8usize..=12, nz in 8usize..=12,
        density in 0.2f64..0.8,
        seed in any::<u64>(),
        neg in any::<bool>(),
    ) {
        let mut s = seed | 1;
        let n = nx * ny * nz;
        let data: Vec<u8> = (0..n).map(|_| {
            s ^= s << 13; s ^= s >> 7; s ^= s << 17;
            u8::from(((s >> 11) as f64 / (1u64 << 53) as f64) < density)
        }).collect();
        let lin = if neg {
            DMat3::from_diagonal(DVec3::new(1.0, -0.8, 1.3))
        } else {
            DMat3::from_diagonal(DVec3::new(0.9, 1.0, 1.1))
        };
        let aff = DMat4::from_mat3_translation(lin, DVec3::new(3.0, -2.0, 1.0));
        let mask = Volume::new([nx, ny, nz], data, aff).unwrap();
        if mask.data().iter().all(|&v| v == 0) {
            return Ok(());
        }
        let m = extract_mask(&mask).unwrap();
        if let Err(e) = check_closed_oriented_manifold(&m) {
            return Err(TestCaseError::fail(e));
        }
        let comps = components(&m);
        let outer: Vec<f64> = comps.iter().map(|c| c.1).collect();
        // Each component bounds a solid (positive) or a cavity inside one (negative); the total
        // is positive and voxelisation reproduces the mask exactly.
        prop_assert!(outer.iter().any(|&v| v > 0.0));
        prop_assert!(outer.iter().all(|&v| v != 0.0));
        prop_assert!(signed_volume(&m) > 0.0);
        let back = voxelize(&m, mask.dims(), mask.affine()).unwrap();
        prop_assert_eq!(back.data(), mask.data());
    }
}

/// Samples exactly at the iso value count as outside and never produce a vertex on a sample:
/// the surface stays a closed manifold without zero-area faces.
#[test]
fn samples_exactly_at_iso_give_no_degenerate_faces() {
    let n = 24;
    let data: Vec<f32> = (0..n * n * n)
        .map(|x| {
            let (i, j, k) = (x % n, (x / n) % n, x / (n * n));
            let p = DVec3::new(i as f64, j as f64, k as f64) - DVec3::splat(11.5);
            (7.0 - p.length()).round() as f32 // many samples exactly 0
        })
        .collect();
    assert!(data.iter().filter(|&&v| v == 0.0).count() > 500);
    let vol = Volume::new([n, n, n], data, DMat4::IDENTITY).unwrap();
    let m = extract(&vol, 0.0).unwrap();
    check_closed_oriented_manifold(&m).unwrap();
    assert_eq!(genus(&m), 0);
    assert!(m.face_areas().iter().all(|&a| a > 1e-8));
    // Deterministic.
    assert_eq!(extract(&vol, 0.0).unwrap(), m);
}
