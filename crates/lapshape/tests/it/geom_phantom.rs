//! The C2 phantom, snowman and sphere generators: topology, size, moments, quality, embedding.

use crate::support::geom;

use geom::{check_closed_oriented_manifold, genus};
use glam::{DMat3, DVec3};
use lapshape::extract::marching_cubes::extract_mask;
use lapshape::mesh::moments::{signed_volume, volume_moments};
use lapshape::shapes::phantom::{c2, c2_implicit, snowman, snowman_implicit, sphere};
use lapshape::voxelize::{grid_around, voxelize};
use lapshape::Mesh;

/// Radius ratio quality 4√3·A / Σℓ² (1 for equilateral) of every face.
fn quality(m: &Mesh) -> Vec<f64> {
    (0..m.n_faces())
        .map(|f| {
            let [a, b, c] = m.triangle(f);
            let l2 = (b - a).length_squared() + (c - b).length_squared() + (a - c).length_squared();
            2.0 * 3f64.sqrt() * (b - a).cross(c - a).length() / l2
        })
        .collect()
}

/// Eigenvalues (ascending) of a symmetric 3×3 matrix by cyclic Jacobi rotations.
fn eigenvalues(m: DMat3) -> [f64; 3] {
    let mut a = [[0.0; 3]; 3];
    for (i, row) in a.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = m.col(j)[i];
        }
    }
    for _ in 0..50 {
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q].abs() < 1e-15 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            let mut b = a;
            for k in 0..3 {
                b[k][p] = c * a[k][p] - s * a[k][q];
                b[k][q] = s * a[k][p] + c * a[k][q];
            }
            let mut d = b;
            for k in 0..3 {
                d[p][k] = c * b[p][k] - s * b[q][k];
                d[q][k] = s * b[p][k] + c * b[q][k];
            }
            a = d;
        }
    }
    let mut e = [a[0][0], a[1][1], a[2][2]];
    e.sort_by(|x, y| x.total_cmp(y));
    e
}

/// Whether segment pq crosses triangle abc (proper crossing, by signed volumes).
fn segment_hits_triangle(p: DVec3, q: DVec3, t: [DVec3; 3]) -> bool {
    let vol = |a: DVec3, b: DVec3, c: DVec3, d: DVec3| (b - a).dot((c - a).cross(d - a));
    let sp = vol(t[0], t[1], t[2], p);
    let sq = vol(t[0], t[1], t[2], q);
    if sp * sq >= 0.0 {
        return false;
    }
    let s0 = vol(p, q, t[0], t[1]);
    let s1 = vol(p, q, t[1], t[2]);
    let s2 = vol(p, q, t[2], t[0]);
    (s0 > 0.0 && s1 > 0.0 && s2 > 0.0) || (s0 < 0.0 && s1 < 0.0 && s2 < 0.0)
}

/// Pairs of faces sharing no vertex whose edges cross each other's interiors (a uniform grid
/// narrows the candidates). Faces sharing a vertex are not tested.
fn self_intersections(m: &Mesh, cell: f64) -> usize {
    let (lo, _) = m.bounding_box().unwrap();
    let key = |p: DVec3| {
        let q = ((p - lo) / cell).floor();
        (q.x as i64, q.y as i64, q.z as i64)
    };
    let mut grid: std::collections::BTreeMap<(i64, i64, i64), Vec<usize>> = Default::default();
    for f in 0..m.n_faces() {
        let t = m.triangle(f);
        let a = key(t[0].min(t[1]).min(t[2]));
        let b = key(t[0].max(t[1]).max(t[2]));
        for x in a.0..=b.0 {
            for y in a.1..=b.1 {
                for z in a.2..=b.2 {
                    grid.entry((x, y, z)).or_default().push(f);
                }
            }
        }
    }
    let mut hits = std::collections::BTreeSet::new();
    for fs in grid.values() {
        for (i, &f) in fs.iter().enumerate() {
            for &g in &fs[i + 1..] {
                let (ff, gg) = (m.faces()[f], m.faces()[g]);
                if ff.iter().any(|v| gg.contains(v)) {
                    continue;
                }
                let (tf, tg) = (m.triangle(f), m.triangle(g));
                let cross = (0..3).any(|k| segment_hits_triangle(tf[k], tf[(k + 1) % 3], tg))
                    || (0..3).any(|k| segment_hits_triangle(tg[k], tg[(k + 1) % 3], tf));
                if cross {
                    hits.insert((f.min(g), f.max(g)));
                }
            }
        }
    }
    hits.len()
}

#[test]
fn c2_is_a_genus_3_outward_manifold_of_vertebra_size() {
    let t = std::time::Instant::now();
    let m = c2(8000);
    eprintln!("c2(8000): {:?}", t.elapsed());
    check_closed_oriented_manifold(&m).unwrap();
    assert_eq!(genus(&m), 3);
    assert!(signed_volume(&m) > 0.0);
    assert!(m.n_vertices().abs_diff(8000) <= 800, "{}", m.n_vertices());
    let (lo, hi) = m.bounding_box().unwrap();
    let ext = hi - lo;
    eprintln!("extent {ext}");
    for a in 0..3 {
        assert!(ext[a] >= 30.0 && ext[a] <= 50.0, "extent {ext}");
    }
    // Principal moments pairwise separated by at least 15 %.
    let mm = volume_moments(&m).unwrap();
    let e = eigenvalues(mm.covariance);
    eprintln!("eigenvalues {e:?}, volume {}", mm.volume);
    assert!(e[0] > 0.0);
    assert!(e[1] >= 1.15 * e[0] && e[2] >= 1.15 * e[1], "{e:?}");
    // On the implicit surface, faces facing along the field gradient (outward).
    for p in m.positions() {
        assert!(c2_implicit(*p).abs() < 0.02, "{}", c2_implicit(*p));
    }
    let normals = m.face_normals();
    let mut against = 0;
    for (f, n) in normals.iter().enumerate() {
        let [a, b, c] = m.triangle(f);
        let x = (a + b + c) / 3.0;
        let h = 1e-4;
        let g = DVec3::new(
            c2_implicit(x + DVec3::X * h) - c2_implicit(x - DVec3::X * h),
            c2_implicit(x + DVec3::Y * h) - c2_implicit(x - DVec3::Y * h),
            c2_implicit(x + DVec3::Z * h) - c2_implicit(x - DVec3::Z * h),
        );
        if n.dot(g.normalize()) < 0.5 {
            against += 1;
        }
    }
    assert_eq!(
        against, 0,
        "faces not aligned with the outward field gradient"
    );
    let q = quality(&m);
    let minq = q.iter().cloned().fold(1.0, f64::min);
    let meanq = q.iter().sum::<f64>() / q.len() as f64;
    eprintln!("quality min {minq:.3} mean {meanq:.3}");
    assert!(minq > 0.2 && meanq > 0.85, "{minq} {meanq}");
    assert_eq!(self_intersections(&m, 2.0), 0);
}

#[test]
fn c2_vertex_count_follows_the_request_and_is_deterministic() {
    for n in [1500, 4000, 20000] {
        let m = c2(n);
        check_closed_oriented_manifold(&m).unwrap();
        assert_eq!(genus(&m), 3, "target {n}");
        assert!(
            m.n_vertices().abs_diff(n) * 10 <= n,
            "{} for {n}",
            m.n_vertices()
        );
    }
    assert_eq!(c2(3000), c2(3000));
}

#[test]
fn c2_revoxelised_at_0_2_mm_is_still_genus_3() {
    let m = c2(8000);
    let g = grid_around(&m, 0.2, 1.0).unwrap();
    let mask = voxelize(&m, g.dims, g.affine).unwrap();
    let vox = mask.data().iter().filter(|&&v| v != 0).count() as f64 * mask.voxel_volume();
    let exact = signed_volume(&m);
    assert!((vox - exact).abs() / exact < 0.02, "{vox} vs {exact}");
    let s = extract_mask(&mask).unwrap();
    check_closed_oriented_manifold(&s).unwrap();
    assert_eq!(genus(&s), 3);
}

#[test]
fn snowman_and_sphere() {
    let s = snowman(3000);
    check_closed_oriented_manifold(&s).unwrap();
    assert_eq!(genus(&s), 0);
    assert!(s.n_vertices().abs_diff(3000) <= 300);
    for p in s.positions() {
        assert!(snowman_implicit(*p).abs() < 0.02);
    }
    let (lo, hi) = s.bounding_box().unwrap();
    assert!(
        (hi.z - 27.5).abs() < 0.1 && (lo.z + 10.0).abs() < 0.1,
        "{lo} {hi}"
    );
    assert_eq!(self_intersections(&s, 2.0), 0);
    for (req, n) in [(600, 642), (2000, 2562), (9000, 10242), (1, 12)] {
        let m = sphere(req);
        assert_eq!(m.n_vertices(), n);
        for p in m.positions() {
            assert!((p.length() - 20.0).abs() < 1e-9);
        }
    }
}

/// Valid (closed, manifold, oriented, outward, of the expected genus, within 10 % of the
/// request) at `n` requested vertices; returns the build time in seconds.
fn check_phantom(name: &str, build: fn(usize) -> Mesh, expected_genus: i64, n: usize) -> f64 {
    let t = std::time::Instant::now();
    let m = build(n);
    let dt = t.elapsed().as_secs_f64();
    eprintln!("{name}({n}): {} vertices, {dt:.2} s", m.n_vertices());
    check_closed_oriented_manifold(&m).unwrap_or_else(|e| panic!("{name}({n}): {e}"));
    assert_eq!(genus(&m), expected_genus, "{name}({n})");
    assert!(signed_volume(&m) > 0.0, "{name}({n}) is not outward");
    assert!(
        m.n_vertices().abs_diff(n) * 10 <= n,
        "{name}({n}): {} vertices",
        m.n_vertices()
    );
    dt
}

/// The snowman at 20 000 and 50 000 vertices used to get a non-manifold edge from the
/// simplifier (a panic in `lapshape phantom` and `lapshape experiment snowman`).
#[test]
fn regression_snowman_phantom_at_20000_and_50000_vertices_is_manifold() {
    for n in [20_000, 50_000] {
        check_phantom("snowman", snowman, 0, n);
    }
}

/// From 150 000 vertices up to the documented 200 000, the 0.4 mm sampling gave fewer triangles
/// than requested and meshoptimizer aborted the process (`target_index_count <= index_count`).
/// The range ends, and a denser sweep of small sizes (the upper end of C2 is the slowest case).
#[test]
fn regression_phantoms_are_valid_over_their_whole_vertex_range() {
    let (lo, hi) = (
        lapshape::shapes::phantom::VERTEX_RANGE.lo as usize,
        lapshape::shapes::phantom::VERTEX_RANGE.hi as usize,
    );
    assert_eq!((lo, hi), (500, 200_000));
    let mut total = 0.0;
    for n in [lo, 1500, 5000] {
        total += check_phantom("c2", c2, 3, n);
        total += check_phantom("snowman", snowman, 0, n);
    }
    total += check_phantom("snowman", snowman, 0, 10_000);
    total += check_phantom("c2", c2, 3, hi);
    total += check_phantom("snowman", snowman, 0, hi);
    eprintln!("total {total:.1} s");
    // Below the range the request is clamped to its lower end.
    assert_eq!(c2(1).n_vertices(), c2(lo).n_vertices());
}
