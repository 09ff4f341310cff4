//! Acceptance tests of mesh checks (topology, orientation, genus, degeneracies).

use crate::support::mesh as mesh_support;

use glam::DVec3;
use lapshape::mesh::checks::{analyze, drop_degenerate_faces, require_closed_manifold};
use lapshape::shapes::{icosphere, torus};
use lapshape::{ErrorKind, Mesh};
use mesh_support::{concat, cuboid, reversed, slab_with_holes, voxel_surface};

#[test]
fn icosphere_is_a_closed_oriented_sphere() {
    let m = icosphere(2, 3.0, DVec3::new(10.0, -4.0, 2.0));
    let r = analyze(&m);
    assert!(r.closed && r.edge_manifold && r.vertex_manifold);
    assert!(r.consistently_oriented && r.orientable && r.outward);
    assert_eq!(r.components, 1);
    assert_eq!(r.euler_characteristic, 2);
    assert_eq!(r.genus, Some(0));
    assert_eq!(r.component_genus, Some(vec![0]));
    assert_eq!(r.n_edges * 2, r.n_faces * 3);
    assert_eq!(
        (
            r.boundary_edges,
            r.non_manifold_edges,
            r.non_manifold_vertices
        ),
        (0, 0, 0)
    );
    assert_eq!(
        (
            r.degenerate_faces,
            r.duplicate_vertices,
            r.unreferenced_vertices
        ),
        (0, 0, 0)
    );
    // Inscribed polyhedron: slightly less than the sphere.
    let sphere_area = 4.0 * std::f64::consts::PI * 9.0;
    assert!(
        r.area < sphere_area && r.area > 0.97 * sphere_area,
        "{}",
        r.area
    );
    let sphere_vol = 4.0 / 3.0 * std::f64::consts::PI * 27.0;
    assert!(r.signed_volume < sphere_vol && r.signed_volume > 0.95 * sphere_vol);
    assert!(require_closed_manifold(&m, "template").is_ok());
}

#[test]
fn torus_has_genus_one() {
    let m = torus(5.0, 1.5, 24, 12, DVec3::ZERO);
    let r = analyze(&m);
    assert!(r.closed && r.edge_manifold && r.vertex_manifold && r.consistently_oriented);
    assert!(r.outward);
    assert_eq!(r.euler_characteristic, 0);
    assert_eq!(r.genus, Some(1));
    assert_eq!(r.components, 1);
}

#[test]
fn two_spheres_are_two_components() {
    let a = icosphere(1, 1.0, DVec3::ZERO);
    let b = icosphere(2, 1.0, DVec3::new(5.0, 0.0, 0.0));
    let r = analyze(&concat(&[&a, &b]));
    assert_eq!(r.components, 2);
    assert_eq!(r.euler_characteristic, 4);
    assert_eq!(r.genus, Some(0));
    assert_eq!(r.component_genus, Some(vec![0, 0]));
    // A sphere and a torus: genera per component in vertex order.
    let t = torus(3.0, 1.0, 12, 8, DVec3::new(0.0, 9.0, 0.0));
    let r = analyze(&concat(&[&a, &t]));
    assert_eq!(r.component_genus, Some(vec![0, 1]));
    assert_eq!(r.genus, Some(1));
    assert_eq!(r.euler_characteristic, 2);
}

#[test]
fn flipped_winding_is_inward() {
    let m = reversed(&icosphere(2, 1.0, DVec3::ZERO));
    let r = analyze(&m);
    assert!(r.consistently_oriented);
    assert!(!r.outward);
    assert!(r.signed_volume < 0.0);
    let e = require_closed_manifold(&m, "template").unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidMesh);
    assert!(e.message().contains("inward"), "{}", e.message());
}

#[test]
fn one_reversed_face_breaks_consistency() {
    let m = icosphere(2, 1.0, DVec3::ZERO);
    let mut f = m.faces().to_vec();
    f[7] = [f[7][0], f[7][2], f[7][1]];
    let m = Mesh::new(m.positions().to_vec(), f).unwrap();
    let r = analyze(&m);
    assert!(!r.consistently_oriented);
    assert!(r.orientable);
    assert!(r.closed && r.edge_manifold);
    let e = require_closed_manifold(&m, "template").unwrap_err();
    assert!(
        e.message().contains("not consistently oriented"),
        "{}",
        e.message()
    );
}

#[test]
fn mobius_strip_is_not_orientable() {
    // A strip of n quads whose ends are glued with a half twist.
    let n = 8u32;
    let mut pos = Vec::new();
    for i in 0..n {
        let t = std::f64::consts::TAU * i as f64 / n as f64;
        for s in [-1.0, 1.0] {
            let w = 0.3 * s;
            let (c, h) = ((t / 2.0).cos() * w, (t / 2.0).sin() * w);
            pos.push(DVec3::new((2.0 + c) * t.cos(), (2.0 + c) * t.sin(), h));
        }
    }
    let mut faces = Vec::new();
    for i in 0..n {
        let (a, b) = (2 * i, 2 * i + 1);
        let (c, d) = if i + 1 < n {
            (2 * i + 2, 2 * i + 3)
        } else {
            (1, 0) // half twist
        };
        faces.push([a, c, d]);
        faces.push([a, d, b]);
    }
    let r = analyze(&Mesh::new(pos, faces).unwrap());
    assert!(!r.orientable);
    assert!(!r.consistently_oriented);
    assert!(!r.closed);
    assert_eq!(r.euler_characteristic, 0);
    assert_eq!(r.genus, None);
}

#[test]
fn missing_face_leaves_three_boundary_edges() {
    let m = icosphere(2, 1.0, DVec3::ZERO);
    let mut f = m.faces().to_vec();
    f.remove(11);
    let m = Mesh::new(m.positions().to_vec(), f).unwrap();
    let r = analyze(&m);
    assert!(!r.closed);
    assert_eq!(r.boundary_edges, 3);
    assert_eq!(r.genus, None);
    assert_eq!(r.euler_characteristic, 1);
    assert!(r.vertex_manifold && r.edge_manifold && r.consistently_oriented);
    let e = require_closed_manifold(&m, "template").unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidMesh);
    assert!(
        e.message()
            .contains("template is open: 3 boundary edges; close holes first"),
        "{}",
        e.message()
    );
}

#[test]
fn bowtie_vertex_is_non_manifold() {
    // Two triangles sharing only vertex 0.
    let pos = vec![
        DVec3::ZERO,
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(1.0, 1.0, 0.0),
        DVec3::new(-1.0, 0.0, 0.0),
        DVec3::new(-1.0, -1.0, 0.0),
    ];
    let r = analyze(&Mesh::new(pos, vec![[0, 1, 2], [0, 3, 4]]).unwrap());
    assert_eq!(r.non_manifold_vertices, 1);
    assert_eq!(r.non_manifold_edges, 0);
    assert_eq!(r.components, 1);
    // Two closed cubes touching at one corner: closed and edge-manifold, but one bad vertex.
    let a = cuboid(1.0, 1.0, 1.0, DVec3::ZERO);
    let b = cuboid(1.0, 1.0, 1.0, DVec3::ONE);
    let mut f = b
        .faces()
        .iter()
        .map(|f| f.map(|v| v + 8))
        .collect::<Vec<_>>();
    // Merge b's corner 0 (at (1,1,1)) into a's corner 6.
    for face in &mut f {
        for v in face.iter_mut() {
            if *v == 8 {
                *v = 6;
            }
        }
    }
    let mut faces = a.faces().to_vec();
    faces.extend(f);
    let mut pos = a.positions().to_vec();
    pos.extend_from_slice(b.positions());
    let m = Mesh::new(pos, faces).unwrap();
    let r = analyze(&m);
    assert!(r.closed && r.edge_manifold);
    assert_eq!(r.non_manifold_vertices, 1);
    assert!(!r.vertex_manifold);
    assert_eq!(r.unreferenced_vertices, 1);
    assert_eq!(r.components, 1);
    assert_eq!(r.genus, None);
    let e = require_closed_manifold(&m, "template").unwrap_err();
    assert!(
        e.message().contains("1 non-manifold vertices"),
        "{}",
        e.message()
    );
}

#[test]
fn three_faces_on_one_edge_is_non_manifold() {
    let pos = vec![
        DVec3::ZERO,
        DVec3::X,
        DVec3::new(0.5, 1.0, 0.0),
        DVec3::new(0.5, -1.0, 0.0),
        DVec3::new(0.5, 0.0, 1.0),
    ];
    let m = Mesh::new(pos, vec![[0, 1, 2], [1, 0, 3], [0, 1, 4]]).unwrap();
    let r = analyze(&m);
    assert_eq!(r.non_manifold_edges, 1);
    assert!(!r.edge_manifold);
    assert_eq!(r.boundary_edges, 6);
    assert_eq!(r.n_edges, 7);
    // Both ends of the fin edge lack a single fan.
    assert_eq!(r.non_manifold_vertices, 2);
    let e = require_closed_manifold(&m, "template").unwrap_err();
    assert!(
        e.message().contains("1 non-manifold edges"),
        "{}",
        e.message()
    );
}

#[test]
fn degenerate_faces_are_counted_and_dropped() {
    let m = icosphere(1, 1.0, DVec3::ZERO);
    let mut pos = m.positions().to_vec();
    let mut faces = m.faces().to_vec();
    let n = pos.len() as u32;
    // A repeated index, and a face with three collinear corners (zero area).
    faces.push([0, 0, 1]);
    pos.push(DVec3::new(5.0, 0.0, 0.0));
    pos.push(DVec3::new(6.0, 0.0, 0.0));
    pos.push(DVec3::new(7.0, 0.0, 0.0));
    faces.push([n, n + 1, n + 2]);
    let m2 = Mesh::new(pos, faces).unwrap();
    let r = analyze(&m2);
    assert_eq!(r.degenerate_faces, 2);
    let e = require_closed_manifold(&m2, "template").unwrap_err();
    assert!(
        e.message().contains("2 degenerate faces"),
        "{}",
        e.message()
    );
    let (clean, removed) = drop_degenerate_faces(&m2);
    assert_eq!(removed, 2);
    assert_eq!(clean.positions(), m2.positions());
    assert_eq!(clean.faces(), m.faces());
    let rc = analyze(&clean);
    assert_eq!(rc.degenerate_faces, 0);
    assert_eq!(rc.unreferenced_vertices, 3);
    assert_eq!(rc.genus, Some(0));
    assert_eq!(rc.euler_characteristic, 2);
}

#[test]
fn duplicate_vertices_are_counted() {
    let m = icosphere(1, 1.0, DVec3::ZERO);
    let mut pos = m.positions().to_vec();
    pos.push(pos[3]);
    pos.push(pos[3]);
    pos.push(pos[5]);
    pos.push(pos[5] + DVec3::splat(1e-9)); // near, not exact
    let mut z = DVec3::new(0.0, 0.0, 9.0);
    pos.push(z);
    z.x = -0.0;
    pos.push(z); // −0 equals +0
    let r = analyze(&Mesh::new(pos, m.faces().to_vec()).unwrap());
    assert_eq!(r.duplicate_vertices, 4);
    assert_eq!(r.unreferenced_vertices, 6);
    assert_eq!(r.euler_characteristic, 2);
}

#[test]
fn voxel_surfaces_have_the_genus_of_their_holes() {
    // A single cube: the 8-corner, 12-triangle cube.
    let one = voxel_surface(&[[0, 0, 0]].into_iter().collect());
    let r = analyze(&one);
    assert_eq!((r.n_vertices, r.n_faces, r.genus), (8, 12, Some(0)));
    assert!((r.signed_volume - 1.0).abs() < 1e-12 && r.outward);
    for (holes, g) in [
        (vec![], 0u32),
        (vec![1], 1),
        (vec![1, 3], 2),
        (vec![1, 3, 5], 3),
    ] {
        let m = slab_with_holes(7, &holes);
        let r = analyze(&m);
        assert!(
            r.closed && r.edge_manifold && r.vertex_manifold,
            "{holes:?}"
        );
        assert!(r.consistently_oriented && r.outward, "{holes:?}");
        assert_eq!(r.genus, Some(g), "{holes:?}");
        assert_eq!(r.euler_characteristic, 2 - 2 * g as i64);
        assert!((r.signed_volume - (21 - holes.len()) as f64).abs() < 1e-9);
        assert!(require_closed_manifold(&m, "template").is_ok());
    }
}

#[test]
fn empty_mesh_is_rejected() {
    let m = Mesh::new(vec![], vec![]).unwrap();
    let r = analyze(&m);
    assert!(!r.closed);
    assert_eq!(r.components, 0);
    let e = require_closed_manifold(&m, "template").unwrap_err();
    assert!(e.message().contains("no faces"));
}

#[test]
fn report_serialises_to_json() {
    let r = analyze(&torus(5.0, 1.5, 12, 8, DVec3::ZERO));
    let v: serde_json::Value = serde_json::to_value(&r).unwrap();
    assert_eq!(v["genus"], 1);
    assert_eq!(v["closed"], true);
    assert_eq!(v["n_faces"], 192);
    assert_eq!(v["component_genus"], serde_json::json!([1]));
    let open = analyze(&Mesh::new(vec![DVec3::ZERO, DVec3::X, DVec3::Y], vec![[0, 1, 2]]).unwrap());
    let v = serde_json::to_value(&open).unwrap();
    assert!(v["genus"].is_null());
    assert_eq!(v["boundary_edges"], 3);
}
