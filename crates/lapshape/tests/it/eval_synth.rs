//! Acceptance tests of the synthetic targets: a pure scale reproduces the scaled volume and the
//! analytically transformed template; rotations follow the documented order; the warp is a
//! deterministic, bounded, orientation-preserving map.

use glam::{DMat3, DVec3};
use lapshape::eval::dice;
use lapshape::mesh::moments::signed_volume;
use lapshape::shapes::icosphere;
use lapshape::synth::{synthesize, SynthSpec, WARP_CENTRES};

#[test]
fn a_pure_scale_reproduces_the_scaled_volume_and_the_transformed_template() {
    let c = DVec3::new(2.0, -1.0, 4.0);
    let t = icosphere(4, 6.0, c);
    let s = DVec3::new(1.5, 1.3, 1.1);
    let out = synthesize(&t, &SynthSpec::scale(s, 0.2)).unwrap();
    // Truth = c + S (x − c): the icosphere's centroid is its centre by symmetry.
    for (p, q) in t.positions().iter().zip(out.truth.positions()) {
        let expect = c + (*p - c) * s;
        assert!((expect - *q).length() < 1e-9, "{expect} vs {q}");
    }
    assert_eq!(out.truth.faces(), t.faces());
    let analytic = signed_volume(&t) * s.x * s.y * s.z;
    let voxels = out.mask.data().iter().filter(|&&v| v != 0).count() as f64;
    let vol = voxels * out.mask.voxel_volume();
    assert!((vol / analytic - 1.0).abs() < 0.02, "{vol} vs {analytic}");
    assert!((out.mask.spacing() - DVec3::splat(0.2)).length() < 1e-12);
    assert!(dice(&out.truth, &out.mask).unwrap() == 1.0);
    // The serialised map reproduces the truth.
    let json = serde_json::to_string(&out.transform).unwrap();
    let back: lapshape::synth::SynthTransform = serde_json::from_str(&json).unwrap();
    for (p, q) in t.positions().iter().zip(out.truth.positions()) {
        assert!((back.apply(*p) - *q).length() < 1e-9);
    }
}

#[test]
fn rotation_is_x_then_y_about_the_centroid() {
    let c = DVec3::new(1.0, 2.0, 3.0);
    let t = icosphere(3, 5.0, c);
    let spec = SynthSpec {
        scale: DVec3::new(0.5, 0.7, 0.9),
        rotate_deg: DVec3::new(10.0, 10.0, 0.0),
        warp: None,
        spacing_mm: 0.3,
    };
    let out = synthesize(&t, &spec).unwrap();
    let (a, b) = (10f64.to_radians(), 10f64.to_radians());
    // Hand-written rotation matrices (column-major), x first.
    let rx =
        DMat3::from_cols_array(&[1.0, 0.0, 0.0, 0.0, a.cos(), a.sin(), 0.0, -a.sin(), a.cos()]);
    let ry =
        DMat3::from_cols_array(&[b.cos(), 0.0, -b.sin(), 0.0, 1.0, 0.0, b.sin(), 0.0, b.cos()]);
    for (p, q) in t.positions().iter().zip(out.truth.positions()) {
        let expect = c + ry * (rx * ((*p - c) * spec.scale));
        assert!((expect - *q).length() < 1e-9);
    }
    // A rotation preserves the volume of the scaled shape.
    let v = signed_volume(&out.truth) / (signed_volume(&t) * 0.5 * 0.7 * 0.9);
    assert!((v - 1.0).abs() < 1e-9);
}

#[test]
fn the_warp_is_deterministic_bounded_and_orientation_preserving() {
    let t = icosphere(4, 8.0, DVec3::ZERO);
    let spec = |seed| SynthSpec {
        scale: DVec3::ONE,
        rotate_deg: DVec3::ZERO,
        warp: Some((1.0, seed)),
        spacing_mm: 0.4,
    };
    let a = synthesize(&t, &spec(3)).unwrap();
    let b = synthesize(&t, &spec(3)).unwrap();
    let c = synthesize(&t, &spec(4)).unwrap();
    assert_eq!(a.truth, b.truth);
    assert_eq!(a.mask, b.mask);
    assert_ne!(a.truth, c.truth);
    let w = a.transform.warp.as_ref().unwrap();
    assert!(w.min_jacobian_det > 0.0 && w.lipschitz_bound < 0.5);
    let mut moved = 0.0f64;
    for (p, q) in t.positions().iter().zip(a.truth.positions()) {
        let d = (*q - *p).length();
        assert!(d <= WARP_CENTRES as f64 * 1.0 + 1e-12);
        moved = moved.max(d);
    }
    assert!(moved > 0.1, "the warp should move vertices, max {moved}");
    // Orientation preserved: no face flips, still a valid closed surface, volume positive.
    let flipped = lapshape::mesh::quality::flipped_faces(&a.truth, &t).unwrap();
    assert_eq!(flipped, 0);
    assert!(signed_volume(&a.truth) > 0.0);
    assert_eq!(
        lapshape::mesh::self_intersections::count_self_intersections(&a.truth),
        0
    );
    // Refused when too large for a diffeomorphism.
    let e = synthesize(
        &t,
        &SynthSpec {
            warp: Some((50.0, 1)),
            ..spec(1)
        },
    )
    .unwrap_err();
    assert_eq!(e.kind(), lapshape::ErrorKind::InvalidInput);
    assert!(e.message().contains("at most"), "{}", e.message());
}
