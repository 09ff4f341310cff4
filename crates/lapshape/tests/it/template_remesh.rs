//! Isotropic remeshing on analytic shapes: an icosphere remeshed to another vertex count stays a
//! genus-0 sphere on its surface with regular edges; a torus stays genus 1; no self-intersections.

use glam::DVec3;
use lapshape::mesh::checks::analyze;
use lapshape::mesh::quality::{edge_stats, min_angle_deg};
use lapshape::mesh::self_intersections::count_self_intersections;
use lapshape::shapes::{icosphere, torus};
use lapshape::template::{remesh, target_edge_length, RemeshOptions};
use lapshape::Mesh;

/// A fine reference sphere for projection, and a coarse irregular start: the icosphere with its
/// vertices pushed along the sphere by a smooth tangential warp (uneven edge lengths).
fn warped_sphere(level: u32, r: f64) -> Mesh {
    let m = icosphere(level, r, DVec3::ZERO);
    let pos: Vec<DVec3> = m
        .positions()
        .iter()
        .map(|p| {
            let u = *p / r;
            let w = u + DVec3::new(0.35 * (2.0 * u.z).sin(), 0.0, 0.25 * u.x * u.y);
            w.normalize() * r
        })
        .collect();
    Mesh::new(pos, m.faces().to_vec()).unwrap()
}

#[test]
fn icosphere_remeshed_to_another_count_is_a_regular_sphere() {
    let r = 10.0;
    let start = warped_sphere(4, r); // 2562 vertices, uneven
    let reference = icosphere(6, r, DVec3::ZERO);
    let before = edge_stats(&start);
    for k in [1500usize, 4000] {
        let opts = RemeshOptions {
            target_vertices: k,
            ..RemeshOptions::default()
        };
        let (out, rep) = remesh(&start, &reference, &opts).unwrap();
        let a = analyze(&out);
        let st = edge_stats(&out);
        eprintln!(
            "K {k}: V {}, CV {:.3} → {:.3}, min angle {:.1}° → {:.1}°, L {:.3} mean {:.3}, {:?}",
            out.n_vertices(),
            before.cv,
            st.cv,
            min_angle_deg(&start),
            min_angle_deg(&out),
            rep.final_edge_length,
            st.mean,
            rep.pass_vertices
        );
        assert_eq!(a.genus, Some(0));
        assert!(a.closed && a.edge_manifold && a.vertex_manifold && a.outward);
        assert!((out.n_vertices() as f64 / k as f64 - 1.0).abs() <= 0.05);
        assert!(st.cv <= 0.2, "CV {}", st.cv);
        assert!(st.cv < before.cv);
        assert!(min_angle_deg(&out) > 15.0);
        // On the sphere: every vertex at radius r (within the chord sag of the reference).
        for p in out.positions() {
            assert!((p.length() - r).abs() < 0.01, "radius {}", p.length());
        }
        // The mean edge is close to the equilateral prediction for K vertices.
        let l = target_edge_length(4.0 * std::f64::consts::PI * r * r, k);
        assert!((st.mean / l - 1.0).abs() < 0.1, "mean {} vs L {l}", st.mean);
        assert_eq!(count_self_intersections(&out), 0);
    }
}

#[test]
fn torus_remeshed_keeps_genus_one_and_its_surface() {
    let (big, small) = (12.0, 4.0);
    let start = torus(big, small, 40, 12, DVec3::ZERO); // anisotropic quads
    let reference = torus(big, small, 400, 160, DVec3::ZERO);
    let opts = RemeshOptions {
        target_vertices: 1200,
        ..RemeshOptions::default()
    };
    let (out, _) = remesh(&start, &reference, &opts).unwrap();
    let a = analyze(&out);
    let st = edge_stats(&out);
    eprintln!(
        "torus: V {}, CV {:.3} → {:.3}, min angle {:.1}° → {:.1}°",
        out.n_vertices(),
        edge_stats(&start).cv,
        st.cv,
        min_angle_deg(&start),
        min_angle_deg(&out)
    );
    assert_eq!(a.genus, Some(1));
    assert!(a.closed && a.vertex_manifold && a.consistently_oriented && a.outward);
    assert!((out.n_vertices() as f64 / 1200.0 - 1.0).abs() <= 0.05);
    assert!(st.cv <= 0.2, "CV {}", st.cv);
    for p in out.positions() {
        // Distance from the tube's centre circle equals the tube radius.
        let rho = (p.x * p.x + p.y * p.y).sqrt();
        let d = ((rho - big).powi(2) + p.z * p.z).sqrt();
        assert!((d - small).abs() < 0.01, "tube distance {d}");
    }
    assert_eq!(count_self_intersections(&out), 0);
}

#[test]
fn open_meshes_and_bad_counts_are_rejected() {
    let s = icosphere(2, 1.0, DVec3::ZERO);
    let open = Mesh::new(s.positions().to_vec(), s.faces()[1..].to_vec()).unwrap();
    let e = remesh(&open, &open, &RemeshOptions::default()).unwrap_err();
    assert_eq!(e.kind(), lapshape::ErrorKind::InvalidMesh);
    let opts = RemeshOptions {
        target_vertices: 5,
        ..RemeshOptions::default()
    };
    let e = remesh(&s, &s, &opts).unwrap_err();
    assert_eq!(e.kind(), lapshape::ErrorKind::InvalidInput);
}
