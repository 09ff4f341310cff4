//! Acceptance tests of mesh quality statistics (edge lengths, coordinate SD, Eq. 7 relative SD,
//! angles, flipped faces).

use crate::support::mesh as mesh_support;

use glam::DVec3;
use lapshape::mesh::quality::{
    coordinate_sd, edge_stats, flipped_faces, folded_edges, min_angle_deg, relative_sd,
};
use lapshape::shapes::{icosphere, torus};
use lapshape::{ErrorKind, Mesh};
use mesh_support::{cuboid, reversed, slab_with_holes};

fn scaled_about(m: &Mesh, s: DVec3, pivot: DVec3) -> Mesh {
    let p = m
        .positions()
        .iter()
        .map(|&v| pivot + s * (v - pivot))
        .collect();
    Mesh::new(p, m.faces().to_vec()).unwrap()
}

#[test]
fn relative_sd_of_a_scaled_mesh_is_the_scale() {
    let meshes = [
        torus(20.0, 6.0, 32, 16, DVec3::new(3.0, -7.0, 11.0)),
        icosphere(3, 15.0, DVec3::new(-40.0, 2.0, 5.0)),
    ];
    let cases = [
        (DVec3::new(1.5, 1.3, 1.1), DVec3::ZERO),
        (DVec3::new(0.5, 0.7, 0.9), DVec3::new(100.0, -20.0, 3.0)),
        (DVec3::new(2.0, 0.25, 1.0), DVec3::new(-5.0, 60.0, -80.0)),
    ];
    for m in &meshes {
        for &(s, pivot) in &cases {
            let r = relative_sd(&scaled_about(m, s, pivot), m);
            assert!((r - s).abs().max_element() < 1e-12, "{r} vs {s}");
        }
        // Rigid translation leaves the point distribution unchanged.
        let r = relative_sd(&scaled_about(m, DVec3::ONE, DVec3::splat(1e3)), m);
        assert!((r - DVec3::ONE).abs().max_element() < 1e-12);
    }
}

#[test]
fn coordinate_sd_of_a_box_is_half_its_sides() {
    // Corners sit at 0 or a (half each): population SD a/2.
    let m = cuboid(2.0, 3.0, 5.0, DVec3::new(7.0, 8.0, 9.0));
    let sd = coordinate_sd(&m);
    assert!((sd - DVec3::new(1.0, 1.5, 2.5)).abs().max_element() < 1e-12);
    assert_eq!(
        coordinate_sd(&Mesh::new(vec![], vec![]).unwrap()),
        DVec3::ZERO
    );
}

#[test]
fn edge_stats_of_a_cube_are_analytic() {
    // 12 sides of length a and 6 face diagonals of length a·√2.
    let a = 2.5;
    let m = cuboid(a, a, a, DVec3::new(-1.0, 4.0, 0.5));
    let s = edge_stats(&m);
    let d = a * 2f64.sqrt();
    let mean = (12.0 * a + 6.0 * d) / 18.0;
    let sd = ((12.0 * (a - mean).powi(2) + 6.0 * (d - mean).powi(2)) / 18.0).sqrt();
    assert_eq!(s.count, 18);
    assert!((s.min - a).abs() < 1e-12);
    assert!((s.max - d).abs() < 1e-12);
    assert!((s.mean - mean).abs() < 1e-12);
    assert!((s.sd - sd).abs() < 1e-12);
    assert!((s.cv - sd / mean).abs() < 1e-12);
    // Voxel-surface slab of unit cubes: every edge is 1 or √2, so the bounds are exact.
    let s = edge_stats(&slab_with_holes(5, &[1, 3]));
    assert!((s.min - 1.0).abs() < 1e-15 && (s.max - 2f64.sqrt()).abs() < 1e-15);
    assert!(s.sd > 0.0);
}

#[test]
fn edge_stats_scale_with_the_mesh() {
    let m = icosphere(3, 1.0, DVec3::ZERO);
    let big = scaled_about(&m, DVec3::splat(3.0), DVec3::new(1.0, 2.0, 3.0));
    let (s, b) = (edge_stats(&m), edge_stats(&big));
    assert_eq!(s.count, b.count);
    for (x, y) in [
        (s.min, b.min),
        (s.mean, b.mean),
        (s.max, b.max),
        (s.sd, b.sd),
    ] {
        assert!((3.0 * x - y).abs() < 1e-12, "{x} {y}");
    }
    assert!((s.cv - b.cv).abs() < 1e-12);
    let e = edge_stats(&Mesh::new(vec![], vec![]).unwrap());
    assert_eq!((e.count, e.mean, e.sd), (0, 0.0, 0.0));
}

#[test]
fn min_angle_of_known_shapes() {
    // Cube triangles are right isosceles: 45°.
    assert!((min_angle_deg(&cuboid(1.0, 1.0, 1.0, DVec3::ZERO)) - 45.0).abs() < 1e-12);
    // An equilateral triangle: 60°.
    let h = 3f64.sqrt() / 2.0;
    let tri = Mesh::new(
        vec![DVec3::ZERO, DVec3::X, DVec3::new(0.5, h, 0.0)],
        vec![[0, 1, 2]],
    )
    .unwrap();
    assert!((min_angle_deg(&tri) - 60.0).abs() < 1e-12);
    // A 1×3 box face: its diagonal triangles have angle atan(1/3).
    let m = cuboid(1.0, 3.0, 3.0, DVec3::ZERO);
    assert!((min_angle_deg(&m) - (1.0f64 / 3.0).atan().to_degrees()).abs() < 1e-12);
    assert!(min_angle_deg(&Mesh::new(vec![], vec![]).unwrap()).is_nan());
}

#[test]
fn flipped_faces_against_known_references() {
    let cube = cuboid(1.0, 2.0, 3.0, DVec3::ZERO);
    assert_eq!(flipped_faces(&cube, &cube).unwrap(), 0);
    // Reversing every face flips all 12.
    assert_eq!(flipped_faces(&reversed(&cube), &cube).unwrap(), 12);
    // Mirror x → −x and reverse the winding: normals become (−nx, ny, nz). Only the 4 triangles of
    // the two ±x faces turn by 180°; the other normals are unchanged.
    let mirrored: Vec<DVec3> = cube
        .positions()
        .iter()
        .map(|p| DVec3::new(-p.x, p.y, p.z))
        .collect();
    let mm = reversed(&Mesh::new(mirrored, cube.faces().to_vec()).unwrap());
    assert_eq!(flipped_faces(&mm, &cube).unwrap(), 4);
    // Pushing one vertex of a sphere through the centre to the far side flips its fan.
    let s = icosphere(2, 1.0, DVec3::ZERO);
    let mut p = s.positions().to_vec();
    p[0] = -1.5 * p[0];
    let pushed = Mesh::new(p, s.faces().to_vec()).unwrap();
    let fan = s.topology().vertex_faces(0).len();
    assert_eq!(flipped_faces(&pushed, &s).unwrap(), fan);
    // Different connectivity is an error.
    let e = flipped_faces(&s, &cube).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidInput);
}

#[test]
fn flipped_faces_rejects_other_corners() {
    let a = cuboid(1.0, 1.0, 1.0, DVec3::ZERO);
    let mut f = a.faces().to_vec();
    f[3] = [0, 1, 6];
    let b = Mesh::new(a.positions().to_vec(), f).unwrap();
    let e = flipped_faces(&b, &a).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidInput);
    assert!(e.message().contains("face 3"), "{}", e.message());
}

/// Two triangles hinged on the x axis, the second turned out of the first's plane by `turn`
/// degrees (0: flat; their normals' dot product is cos(turn)).
fn hinge(turn: f64) -> Mesh {
    let t = turn.to_radians();
    let p = vec![
        DVec3::ZERO,
        DVec3::X,
        DVec3::new(0.5, 1.0, 0.0),
        DVec3::new(0.5, -t.cos(), t.sin()),
    ];
    Mesh::new(p, vec![[0, 1, 2], [1, 0, 3]]).unwrap()
}

#[test]
fn folded_edges_of_known_shapes() {
    // A hinge is folded once its second face turns past a right angle.
    for (turn, folded) in [
        (0.0, 0),
        (45.0, 0),
        (89.0, 0),
        (91.0, 1),
        (135.0, 1),
        (179.0, 1),
    ] {
        assert_eq!(folded_edges(&hinge(turn)), folded, "turn {turn}°");
    }
    // A face of zero area (its apex on the hinge's line) has no normal: nothing counts.
    let flat = Mesh::new(
        vec![
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(0.5, 1.0, 0.0),
            DVec3::new(2.0, 0.0, 0.0),
        ],
        vec![[0, 1, 2], [1, 0, 3]],
    )
    .unwrap();
    assert_eq!(folded_edges(&flat), 0);
    // Regular tetrahedron: adjacent normals meet at cos = −1/3, all six edges are folds;
    // regular octahedron: cos = +1/3, none; a box: exactly 90° (cos = 0) at its edges, none.
    let tet = Mesh::new(
        vec![
            DVec3::new(1.0, 1.0, 1.0),
            DVec3::new(1.0, -1.0, -1.0),
            DVec3::new(-1.0, 1.0, -1.0),
            DVec3::new(-1.0, -1.0, 1.0),
        ],
        vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]],
    )
    .unwrap();
    assert_eq!(folded_edges(&tet), 6);
    assert_eq!(
        folded_edges(&reversed(&tet)),
        6,
        "independent of the winding"
    );
    let o = [DVec3::X, DVec3::Y, -DVec3::X, -DVec3::Y];
    let mut oct_p = o.to_vec();
    oct_p.extend([DVec3::Z, -DVec3::Z]);
    let mut oct_f = Vec::new();
    for k in 0..4u32 {
        oct_f.push([k, (k + 1) % 4, 4]);
        oct_f.push([(k + 1) % 4, k, 5]);
    }
    assert_eq!(folded_edges(&Mesh::new(oct_p, oct_f).unwrap()), 0);
    assert_eq!(folded_edges(&cuboid(1.0, 2.0, 3.0, DVec3::ZERO)), 0);
    // Smooth closed surfaces have none; pushing one vertex of a sphere far inwards, through the
    // centre, makes a spike whose ring edges (the vertex's 1-ring) fold: at least the fan's
    // spokes' outer edges.
    let s = icosphere(3, 1.0, DVec3::ZERO);
    assert_eq!(folded_edges(&s), 0);
    assert_eq!(folded_edges(&torus(2.0, 0.7, 32, 16, DVec3::ZERO)), 0);
    let mut p = s.positions().to_vec();
    p[0] = -0.9 * p[0];
    let spike = Mesh::new(p, s.faces().to_vec()).unwrap();
    let ring = s.topology().neighbors(0).len();
    let n = folded_edges(&spike);
    assert!(
        n >= ring && n <= 2 * ring,
        "{n} folded edges, 1-ring of {ring}"
    );
}
