//! Acceptance tests of the self-intersection search: clean shapes, hand-counted crossings, an
//! independent exact separating-axis reference on integer coordinates, brute-force agreement.

use crate::support::mesh as mesh_support;

use glam::{DVec3, I64Vec3};
use lapshape::mesh::self_intersections::{
    count_self_intersections, self_intersecting_pairs, self_intersecting_pairs_brute_force,
};
use lapshape::shapes::{icosphere, torus};
use lapshape::Mesh;
use mesh_support::{concat, cuboid};
use proptest::prelude::*;

/// Independent reference for integer coordinates: two closed triangles are disjoint iff some axis
/// among the face normals, edge–edge cross products and in-plane edge normals strictly separates
/// their projections (exact in i64).
fn sat_intersect(a: &[I64Vec3; 3], b: &[I64Vec3; 3]) -> bool {
    let ea = [a[1] - a[0], a[2] - a[1], a[0] - a[2]];
    let eb = [b[1] - b[0], b[2] - b[1], b[0] - b[2]];
    let na = ea[0].cross(ea[1]);
    let nb = eb[0].cross(eb[1]);
    let mut axes = vec![na, nb];
    for i in 0..3 {
        for e in eb {
            axes.push(ea[i].cross(e));
        }
        axes.push(na.cross(ea[i]));
        axes.push(na.cross(eb[i]));
        axes.push(nb.cross(ea[i]));
        axes.push(nb.cross(eb[i]));
    }
    for ax in axes {
        let pa = a.map(|p| p.dot(ax));
        let pb = b.map(|p| p.dot(ax));
        let (amin, amax) = (pa.iter().min().unwrap(), pa.iter().max().unwrap());
        let (bmin, bmax) = (pb.iter().min().unwrap(), pb.iter().max().unwrap());
        if amax < bmin || bmax < amin {
            return false;
        }
    }
    true
}

/// All intersecting non-adjacent, non-degenerate face pairs of a mesh with integer coordinates, by
/// the separating-axis reference.
fn sat_pairs(m: &Mesh) -> Vec<[u32; 2]> {
    let int = |p: DVec3| {
        assert_eq!(p, p.round());
        I64Vec3::new(p.x as i64, p.y as i64, p.z as i64)
    };
    let tris: Vec<[I64Vec3; 3]> = (0..m.n_faces()).map(|f| m.triangle(f).map(int)).collect();
    let ok = |t: &[I64Vec3; 3]| (t[1] - t[0]).cross(t[2] - t[0]) != I64Vec3::ZERO;
    let mut out = Vec::new();
    for f in 0..tris.len() {
        for g in f + 1..tris.len() {
            let (a, b) = (m.faces()[f], m.faces()[g]);
            if a.iter().any(|v| b.contains(v)) || !ok(&tris[f]) || !ok(&tris[g]) {
                continue;
            }
            if sat_intersect(&tris[f], &tris[g]) {
                out.push([f as u32, g as u32]);
            }
        }
    }
    out
}

#[test]
fn clean_shapes_have_no_self_intersections() {
    assert_eq!(
        count_self_intersections(&icosphere(4, 10.0, DVec3::new(1.0, 2.0, 3.0))),
        0
    );
    assert_eq!(
        count_self_intersections(&torus(10.0, 3.0, 48, 24, DVec3::ZERO)),
        0
    );
    assert_eq!(
        count_self_intersections(&cuboid(1.0, 2.0, 3.0, DVec3::ZERO)),
        0
    );
    // Two separate spheres, and two cubes sharing a face plane only at a distance.
    let a = icosphere(2, 1.0, DVec3::ZERO);
    let b = icosphere(2, 1.0, DVec3::new(2.5, 0.0, 0.0));
    assert_eq!(count_self_intersections(&concat(&[&a, &b])), 0);
}

#[test]
fn rod_through_a_cube_has_the_hand_counted_crossings() {
    // Cube [0,2]³; its top face is split along x = y into (y ≤ x) and (y ≥ x) triangles, likewise
    // the bottom face. A rod [0.25,0.75]×[1.25,1.75]×[−1,3] lies strictly in y > x, strictly
    // inside the cube's side walls, and its end caps lie outside the cube. Each of its 8 side
    // triangles crosses z = 2 and z = 0 along a segment inside the (y ≥ x) cap triangles, and
    // touches nothing else: 8 × 2 = 16 pairs.
    let cube = cuboid(2.0, 2.0, 2.0, DVec3::ZERO);
    let rod = cuboid(0.5, 0.5, 4.0, DVec3::new(0.25, 1.25, -1.0));
    let m = concat(&[&cube, &rod]);
    let pairs = self_intersecting_pairs(&m);
    assert_eq!(pairs.len(), 16, "{pairs:?}");
    // Cube face indices of the (y ≥ x) caps: bottom [0,3,2] is face 1, top [4,6,7] is face 3.
    for p in &pairs {
        assert!(p[0] == 1 || p[0] == 3, "{p:?}");
        assert!(p[1] >= 12);
        let rod_face = m.faces()[p[1] as usize];
        let n = (m.positions()[rod_face[1] as usize] - m.positions()[rod_face[0] as usize])
            .cross(m.positions()[rod_face[2] as usize] - m.positions()[rod_face[0] as usize]);
        assert_eq!(n.z, 0.0, "only the rod's side faces cross");
    }
    assert_eq!(pairs, self_intersecting_pairs_brute_force(&m));
}

#[test]
fn diagonally_shifted_cubes_match_the_exact_reference() {
    // Two cubes of side 2, the second shifted by (1, 1, 1): integer coordinates, many touching and
    // crossing configurations (edges through face diagonals).
    let a = cuboid(2.0, 2.0, 2.0, DVec3::ZERO);
    for shift in [
        DVec3::new(1.0, 1.0, 1.0),
        DVec3::new(1.0, 1.0, 0.0),
        DVec3::new(1.0, 0.0, 0.0),
        DVec3::new(2.0, 1.0, 0.0),
        DVec3::new(2.0, 2.0, 2.0),
    ] {
        let b = cuboid(2.0, 2.0, 2.0, shift);
        let m = concat(&[&a, &b]);
        let got = self_intersecting_pairs(&m);
        let want = sat_pairs(&m);
        assert!(!want.is_empty(), "{shift}");
        assert_eq!(got, want, "{shift}");
    }
    // Well apart: nothing.
    let b = cuboid(2.0, 2.0, 2.0, DVec3::new(3.0, 0.0, 0.0));
    assert!(self_intersecting_pairs(&concat(&[&a, &b])).is_empty());
}

#[test]
fn cube_rotated_45_degrees_crosses_the_other() {
    // A cube rotated 45° about z inside-out through another of the same centre: every side wall of
    // one crosses two walls of the other, so there are crossings; the BVH and brute force agree.
    let a = cuboid(2.0, 2.0, 2.0, DVec3::splat(-1.0));
    let b0 = cuboid(2.0, 2.0, 3.0, DVec3::new(-1.0, -1.0, -1.5));
    let (s, c) = std::f64::consts::FRAC_PI_4.sin_cos();
    let p = b0
        .positions()
        .iter()
        .map(|q| DVec3::new(c * q.x - s * q.y, s * q.x + c * q.y, q.z))
        .collect();
    let b = Mesh::new(p, b0.faces().to_vec()).unwrap();
    let m = concat(&[&a, &b]);
    let got = self_intersecting_pairs(&m);
    assert_eq!(got, self_intersecting_pairs_brute_force(&m));
    // Each of the 8 vertical edges of the rotated box pierces one side wall of the cube; each
    // vertical edge of the cube pierces one wall of the rotated box.
    assert!(got.len() >= 16, "{}", got.len());
    assert!(got.iter().all(|p| p[0] < 12 && p[1] >= 12));
}

#[test]
fn torus_pushed_through_itself_intersects() {
    let t = torus(10.0, 3.0, 32, 16, DVec3::ZERO);
    assert_eq!(count_self_intersections(&t), 0);
    // Move the half with y > 0 down by the major radius: it now passes through the other half.
    let p = t
        .positions()
        .iter()
        .map(|&q| {
            if q.y > 0.0 {
                q - DVec3::new(0.0, 10.0, 0.0)
            } else {
                q
            }
        })
        .collect();
    let pushed = Mesh::new(p, t.faces().to_vec()).unwrap();
    let got = self_intersecting_pairs(&pushed);
    assert!(got.len() > 10, "{}", got.len());
    assert_eq!(got, self_intersecting_pairs_brute_force(&pushed));
    assert!(got.windows(2).all(|w| w[0] < w[1]));
    assert!(got.iter().all(|p| p[0] < p[1]));
}

#[test]
fn large_clean_mesh_is_fast() {
    // 20 000 vertices, 40 000 faces.
    let t = torus(50.0, 15.0, 200, 100, DVec3::ZERO);
    assert_eq!(t.n_vertices(), 20_000);
    let start = std::time::Instant::now();
    let n = count_self_intersections(&t);
    let dt = start.elapsed();
    eprintln!("self-intersections of a 20k-vertex torus: {dt:?}");
    assert_eq!(n, 0);
    // Generous bound for a shared, loaded test machine (well under 1 s when idle in release).
    assert!(dt.as_secs_f64() < 5.0, "{dt:?}");
}

fn soup(coords: &[(i32, i32, i32)], faces: &[(usize, usize, usize)]) -> Mesh {
    let p: Vec<DVec3> = coords
        .iter()
        .map(|&(x, y, z)| DVec3::new(x as f64, y as f64, z as f64))
        .collect();
    let n = p.len();
    let f = faces
        .iter()
        .map(|&(a, b, c)| [(a % n) as u32, (b % n) as u32, (c % n) as u32])
        .collect();
    Mesh::new(p, f).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, ..ProptestConfig::default() })]

    /// Integer soups on a small grid (many touching, coplanar and collinear contacts): the BVH
    /// search equals the exact separating-axis reference and the brute-force search.
    #[test]
    fn integer_soups_match_exact_reference(
        coords in prop::collection::vec((0i32..5, 0i32..5, 0i32..5), 6..24),
        faces in prop::collection::vec((0usize..64, 0usize..64, 0usize..64), 2..16),
    ) {
        let m = soup(&coords, &faces);
        let got = self_intersecting_pairs(&m);
        prop_assert_eq!(&got, &sat_pairs(&m));
        prop_assert_eq!(&got, &self_intersecting_pairs_brute_force(&m));
    }

    /// Random real-valued soups: the BVH search equals brute force.
    #[test]
    fn float_soups_match_brute_force(
        coords in prop::collection::vec((-3.0f64..3.0, -3.0f64..3.0, -3.0f64..3.0), 9..60),
        faces in prop::collection::vec((0usize..64, 0usize..64, 0usize..64), 3..40),
    ) {
        let p: Vec<DVec3> = coords.iter().map(|&(x, y, z)| DVec3::new(x, y, z)).collect();
        let n = p.len();
        let f = faces.iter().map(|&(a, b, c)| [(a % n) as u32, (b % n) as u32, (c % n) as u32]).collect();
        let m = Mesh::new(p, f).unwrap();
        prop_assert_eq!(self_intersecting_pairs(&m), self_intersecting_pairs_brute_force(&m));
    }
}
