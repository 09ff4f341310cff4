//! Voxelisation against exact volumes, oblique grids, a genus-1 hole and degenerate ray hits.

use glam::{DMat3, DMat4, DVec3};
use lapshape::mesh::moments::signed_volume;
use lapshape::shapes::{icosphere, torus};
use lapshape::voxelize::{grid_around, voxelize};
use lapshape::Mesh;

fn count(v: &lapshape::Volume<u8>) -> usize {
    v.data().iter().map(|&x| x as usize).sum()
}

#[test]
fn sphere_volume_matches_mesh_volume() {
    let m = icosphere(5, 10.0, DVec3::new(1.3, -2.1, 0.7));
    let exact = signed_volume(&m);
    let g = grid_around(&m, 0.5, 1.0).unwrap();
    let v = voxelize(&m, g.dims, g.affine).unwrap();
    let vol = count(&v) as f64 * v.voxel_volume();
    assert!((vol - exact).abs() / exact < 0.02, "{vol} vs {exact}");
    // Reversed winding: the winding number is −1 inside, still non-zero.
    let rev: Vec<[u32; 3]> = m.faces().iter().map(|&[a, b, c]| [a, c, b]).collect();
    let r = Mesh::new(m.positions().to_vec(), rev).unwrap();
    assert_eq!(voxelize(&r, g.dims, g.affine).unwrap(), v);
}

#[test]
fn oblique_anisotropic_negative_determinant_grid() {
    let m = icosphere(5, 10.0, DVec3::new(2.0, 3.0, -4.0));
    let exact = signed_volume(&m);
    let rot = DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 0.7);
    // Columns: rotated axes scaled 0.4, 0.6, −0.5 (negative determinant).
    let lin = rot * DMat3::from_diagonal(DVec3::new(0.4, 0.6, -0.5));
    assert!(lin.determinant() < 0.0);
    let origin = DVec3::new(2.0, 3.0, -4.0) - lin * DVec3::splat(30.0);
    let aff = DMat4::from_mat3_translation(lin, origin);
    let v = voxelize(&m, [60, 60, 60], aff).unwrap();
    let vol = count(&v) as f64 * v.voxel_volume();
    assert!((vol - exact).abs() / exact < 0.02, "{vol} vs {exact}");
    // Every voxel agrees with the analytic sphere outside the thin band between the inscribed
    // polyhedron (all faces farther than 0.995 r from the centre) and the sphere.
    for k in 0..60 {
        for j in 0..60 {
            for i in 0..60 {
                let p = v.voxel_to_world(DVec3::new(i as f64, j as f64, k as f64));
                let r = (p - DVec3::new(2.0, 3.0, -4.0)).length();
                let inside = *v.get(i, j, k) == 1;
                if r < 10.0 * 0.995 - 1e-9 {
                    assert!(inside, "({i},{j},{k}) r={r}");
                } else if r > 10.0 + 1e-9 {
                    assert!(!inside, "({i},{j},{k}) r={r}");
                }
            }
        }
    }
}

#[test]
fn torus_hole_is_empty() {
    let m = torus(10.0, 3.0, 96, 48, DVec3::ZERO);
    let exact = signed_volume(&m);
    let g = grid_around(&m, 0.4, 1.0).unwrap();
    let v = voxelize(&m, g.dims, g.affine).unwrap();
    let vol = count(&v) as f64 * v.voxel_volume();
    assert!((vol - exact).abs() / exact < 0.02, "{vol} vs {exact}");
    let inv = g.affine.inverse();
    for &p in &[
        DVec3::ZERO,
        DVec3::new(5.0, 0.0, 0.0),
        DVec3::new(0.0, -5.0, 1.0),
    ] {
        let q = inv.transform_point3(p).round();
        assert_eq!(*v.get(q.x as usize, q.y as usize, q.z as usize), 0, "{p}");
    }
    let q = inv.transform_point3(DVec3::new(10.0, 0.0, 0.0)).round();
    assert_eq!(*v.get(q.x as usize, q.y as usize, q.z as usize), 1);
    // Every voxel centre in the hole (cylinder r < 6.5) is outside.
    for k in 0..g.dims[2] {
        for j in 0..g.dims[1] {
            for i in 0..g.dims[0] {
                let p = g
                    .affine
                    .transform_point3(DVec3::new(i as f64, j as f64, k as f64));
                if p.truncate().length() < 6.5 {
                    assert_eq!(*v.get(i, j, k), 0);
                }
            }
        }
    }
}

/// A mesh with vertices exactly on voxel-centre planes (and many rays exactly through vertices
/// and edges) gives the same count as the analytically expected half-open count, and the same as
/// a run on a grid shifted by a non-degenerate offset, up to the boundary layer.
#[test]
fn vertices_on_voxel_centre_planes_are_counted_once() {
    // An octahedron |x|+|y|+|z| <= 6 (vertices at integer voxel centres; every face plane passes
    // through many voxel centres and its edges through rows).
    let r = 6.0;
    let pos = vec![
        DVec3::new(r, 0.0, 0.0),
        DVec3::new(-r, 0.0, 0.0),
        DVec3::new(0.0, r, 0.0),
        DVec3::new(0.0, -r, 0.0),
        DVec3::new(0.0, 0.0, r),
        DVec3::new(0.0, 0.0, -r),
    ];
    let faces = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    let m = Mesh::new(pos, faces).unwrap();
    assert!(signed_volume(&m) > 0.0);
    let aff = DMat4::from_translation(DVec3::splat(-8.0));
    let v = voxelize(&m, [17, 17, 17], aff).unwrap();
    // Independent count: strictly-inside lattice points plus the boundary points that the
    // perturbation (x − δ, y + δ², z + δ⁴) moves inside.
    let mut expected = 0;
    for z in -8i32..=8 {
        for y in -8i32..=8 {
            for x in -8i32..=8 {
                let p = [x as f64, y as f64, z as f64];
                let d = [-1e-3, 1e-6, 1e-12];
                let inside = (p[0] + d[0]).abs() + (p[1] + d[1]).abs() + (p[2] + d[2]).abs() <= r;
                if inside {
                    expected += 1;
                }
                let inside_vox = *v.get((x + 8) as usize, (y + 8) as usize, (z + 8) as usize) == 1;
                assert_eq!(inside_vox, inside, "({x},{y},{z})");
            }
        }
    }
    assert_eq!(count(&v), expected);
    // Offset grid: the count of a generic shift differs from the exact lattice count only by the
    // voxels within the boundary layer; its volume estimate agrees with the octahedron's.
    let shifted = DMat4::from_translation(DVec3::new(-8.0 + 0.123, -8.0 + 0.377, -8.0 + 0.291));
    let w = voxelize(&m, [17, 17, 17], shifted).unwrap();
    let exact = signed_volume(&m);
    for c in [count(&v), count(&w)] {
        assert!(((c as f64) - exact).abs() / exact < 0.08, "{c} vs {exact}");
    }
}

#[test]
fn ten_thousand_triangles_into_200_cubed() {
    let m = icosphere(5, 45.0, DVec3::ZERO); // 20480 faces
    let aff = DMat4::from_translation(DVec3::splat(-49.75)) * DMat4::from_scale(DVec3::splat(0.5));
    let t = std::time::Instant::now();
    let v = voxelize(&m, [200, 200, 200], aff).unwrap();
    let dt = t.elapsed();
    eprintln!("voxelize 20480 faces into 200^3: {dt:?}");
    // Typically ~20 ms; the bound leaves room for a loaded machine.
    assert!(dt.as_secs_f64() < 1.0, "{dt:?}");
    let vol = count(&v) as f64 * v.voxel_volume();
    let exact = signed_volume(&m);
    assert!((vol - exact).abs() / exact < 0.01);
}

#[test]
fn result_does_not_depend_on_the_thread_count() {
    let m = torus(10.0, 3.0, 64, 32, DVec3::new(0.1, 0.2, 0.3));
    let g = grid_around(&m, 0.3, 1.0).unwrap();
    let many = voxelize(&m, g.dims, g.affine).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let one = pool.install(|| voxelize(&m, g.dims, g.affine).unwrap());
    assert_eq!(one, many);
}
