//! TFCE and clusters against analytic values and a brute-force second construction.

use glam::DVec3;
use lapshape::shapes::icosphere;
use lapshape_stats::cluster::Clusterer;
use lapshape_stats::surface::Surface;
use lapshape_stats::tfce::{tfce, TfceParams};

fn sphere(level: u32) -> (Vec<DVec3>, Vec<[u32; 3]>) {
    let m = icosphere(level, 10.0, DVec3::ZERO);
    (m.positions().to_vec(), m.faces().to_vec())
}

/// TFCE by its definition: a rectangle rule with a fine dh and breadth-first components.
fn brute_force(values: &[f64], s: &Surface, p: TfceParams, steps: usize) -> Vec<f64> {
    let max = values.iter().cloned().fold(0.0, f64::max);
    let dh = max / steps as f64;
    let mut out = vec![0.0; values.len()];
    for k in 0..steps {
        let h = (k as f64 + 0.5) * dh;
        let mut seen = vec![false; values.len()];
        for seed in 0..values.len() {
            if seen[seed] || values[seed] < h {
                continue;
            }
            let mut comp = vec![seed];
            seen[seed] = true;
            let mut i = 0;
            while i < comp.len() {
                for &w in s.neighbors(comp[i]) {
                    let w = w as usize;
                    if !seen[w] && values[w] >= h {
                        seen[w] = true;
                        comp.push(w);
                    }
                }
                i += 1;
            }
            let area: f64 = comp.iter().map(|&v| s.areas()[v]).sum();
            for &v in &comp {
                out[v] += area.powf(p.e) * h.powf(p.h) * dh;
            }
        }
    }
    out
}

#[test]
fn vertex_areas_sum_to_the_surface_area() {
    let (pos, faces) = sphere(3);
    let s = Surface::new(&pos, &faces).unwrap();
    let mesh_area = lapshape::mesh::Mesh::new(pos, faces).unwrap().area();
    assert!((s.total_area() - mesh_area).abs() < 1e-9 * mesh_area);
}

#[test]
fn plateau_equals_its_analytic_value() {
    let (pos, faces) = sphere(3);
    let s = Surface::new(&pos, &faces).unwrap();
    let h = 3.5;
    // Two plateaus (caps around +z and −z) separated by zero.
    let values: Vec<f64> = pos
        .iter()
        .map(|p| if p.z.abs() > 6.0 { h } else { 0.0 })
        .collect();
    for params in [TfceParams { e: 1.0, h: 2.0 }, TfceParams { e: 0.5, h: 2.0 }] {
        let t = tfce(&values, &s, params, false);
        for cap in [1.0f64, -1.0] {
            let members: Vec<usize> = (0..pos.len()).filter(|&v| pos[v].z * cap > 6.0).collect();
            let area: f64 = members.iter().map(|&v| s.areas()[v]).sum();
            let expect = area.powf(params.e) * h.powf(params.h + 1.0) / (params.h + 1.0);
            for &v in &members {
                assert!(
                    (t[v] - expect).abs() < 1e-9 * expect,
                    "vertex {v}: {} vs {expect}",
                    t[v]
                );
            }
        }
        for v in 0..pos.len() {
            if values[v] == 0.0 {
                assert_eq!(t[v], 0.0);
            }
        }
    }
}

#[test]
fn exact_integration_matches_the_rectangle_rule_as_dh_shrinks() {
    let (pos, faces) = sphere(3);
    let s = Surface::new(&pos, &faces).unwrap();
    // A smooth field with two peaks of different height and a saddle between them.
    let values: Vec<f64> = pos
        .iter()
        .map(|p| {
            3.0 * (-(p.distance_squared(DVec3::new(10.0, 0.0, 0.0))) / 40.0).exp()
                + 2.0 * (-(p.distance_squared(DVec3::new(0.0, 10.0, 0.0))) / 30.0).exp()
                - 0.3
        })
        .collect();
    let p = TfceParams::default();
    let exact = tfce(&values, &s, p, false);
    let coarse = brute_force(&values, &s, p, 100);
    let fine = brute_force(&values, &s, p, 4000);
    let max = exact.iter().cloned().fold(0.0, f64::max);
    let err = |b: &[f64]| {
        exact
            .iter()
            .zip(b)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
            / max
    };
    assert!(err(&fine) < 2e-3, "fine: {}", err(&fine));
    assert!(err(&fine) < err(&coarse), "dh → 0 converges");
}

#[test]
fn two_sided_map_enhances_each_tail_separately() {
    let (pos, faces) = sphere(3);
    let s = Surface::new(&pos, &faces).unwrap();
    let values: Vec<f64> = pos.iter().map(|p| p.x / 10.0 * 2.0).collect();
    let two = tfce(&values, &s, TfceParams::default(), true);
    let pos_tail = tfce(&values, &s, TfceParams::default(), false);
    let neg: Vec<f64> = values.iter().map(|x| -x).collect();
    let neg_tail = tfce(&neg, &s, TfceParams::default(), false);
    for v in 0..pos.len() {
        assert!((two[v] - (pos_tail[v] - neg_tail[v])).abs() < 1e-12 * pos_tail[v].abs().max(1.0));
    }
    // The field is antisymmetric in x, so is its TFCE.
    let far = (0..pos.len())
        .max_by(|&a, &b| pos[a].x.total_cmp(&pos[b].x))
        .unwrap();
    let near = (0..pos.len())
        .min_by(|&a, &b| pos[a].x.total_cmp(&pos[b].x))
        .unwrap();
    assert!((two[far] + two[near]).abs() < 1e-9 * two[far]);
    assert!(two[far] > 0.0);
}

#[test]
fn renumbering_the_vertices_changes_nothing() {
    let (pos, faces) = sphere(3);
    let n = pos.len();
    let values: Vec<f64> = pos
        .iter()
        .map(|p| (p.x * 0.3).sin() + (p.y * 0.2).cos())
        .collect();
    // A fixed scrambling permutation.
    let new_of_old: Vec<usize> = (0..n).map(|i| (i * 389 + 17) % n).collect();
    let mut pos2 = vec![DVec3::ZERO; n];
    let mut val2 = vec![0.0; n];
    for i in 0..n {
        pos2[new_of_old[i]] = pos[i];
        val2[new_of_old[i]] = values[i];
    }
    let faces2: Vec<[u32; 3]> = faces
        .iter()
        .map(|f| f.map(|i| new_of_old[i as usize] as u32))
        .collect();
    let (s1, s2) = (
        Surface::new(&pos, &faces).unwrap(),
        Surface::new(&pos2, &faces2).unwrap(),
    );
    let t1 = tfce(&values, &s1, TfceParams::default(), true);
    let t2 = tfce(&val2, &s2, TfceParams::default(), true);
    let m1 = Clusterer::default().clusters(&values, &s1, 0.8, true);
    let m2 = Clusterer::default().clusters(&val2, &s2, 0.8, true);
    for i in 0..n {
        assert!((t1[i] - t2[new_of_old[i]]).abs() <= 1e-12 * t1[i].abs().max(1.0));
    }
    assert_eq!(m1.len(), m2.len());
    for (a, b) in m1.iter().zip(&m2) {
        assert!((a.mass - b.mass).abs() < 1e-9 * a.mass);
        assert_eq!(a.vertices.len(), b.vertices.len());
    }
}

#[test]
fn refining_the_mesh_changes_the_detected_area_by_under_ten_percent() {
    let field = |p: &DVec3| 4.0 * (-(p.distance_squared(DVec3::new(0.0, 0.0, 10.0))) / 60.0).exp();
    let detected = |level: u32| {
        let (pos, faces) = sphere(level);
        let s = Surface::new(&pos, &faces).unwrap();
        let values: Vec<f64> = pos.iter().map(field).collect();
        let t = tfce(&values, &s, TfceParams::default(), false);
        let max = t.iter().cloned().fold(0.0, f64::max);
        (0..pos.len())
            .filter(|&v| t[v] > 0.25 * max)
            .map(|v| s.areas()[v])
            .sum::<f64>()
    };
    let (a4, a5) = (detected(4), detected(5));
    assert!((a4 - a5).abs() < 0.1 * a5, "{a4} vs {a5} mm²");
}

#[test]
fn clusters_follow_the_mesh_adjacency() {
    let (pos, faces) = sphere(3);
    let s = Surface::new(&pos, &faces).unwrap();
    // Two positive caps and one negative belt-free cap: three clusters.
    let values: Vec<f64> = pos
        .iter()
        .map(|p| {
            if p.z > 7.0 {
                3.0
            } else if p.z < -7.0 {
                -4.0
            } else if p.x > 8.0 {
                2.5
            } else {
                0.0
            }
        })
        .collect();
    let cl = Clusterer::default().clusters(&values, &s, 2.0, true);
    assert_eq!(cl.len(), 3);
    for c in &cl {
        let expect: f64 = c
            .vertices
            .iter()
            .map(|&v| s.areas()[v as usize] * values[v as usize].abs())
            .sum();
        assert!((c.mass - expect).abs() < 1e-9 * expect);
        assert!(c
            .vertices
            .iter()
            .all(|&v| values[v as usize].signum() == f64::from(c.sign)));
    }
    assert_eq!(cl[0].sign, -1, "the largest mass is the negative cap");
    // One-sided: the negative cap is not a cluster.
    assert_eq!(
        Clusterer::default().clusters(&values, &s, 2.0, false).len(),
        2
    );
    let max = Clusterer::default().max_mass(&values, &s, 2.0, true);
    assert_eq!(max, cl[0].mass);
}
