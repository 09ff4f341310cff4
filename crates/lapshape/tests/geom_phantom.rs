//! The C2 phantom, snowman and sphere fixtures: topology, size, moments, quality.

mod geom_util;

use geom_util::{check_closed_oriented_manifold, genus};
use glam::DVec3;
use lapshape::fixtures::phantom::{c2, c2_implicit, snowman, snowman_implicit, sphere};
use lapshape::mesh::moments::volume_moments;
use lapshape::Mesh;

fn stats(m: &Mesh) {
    let (lo, hi) = m.bounding_box().unwrap();
    let q: Vec<f64> = (0..m.n_faces())
        .map(|f| {
            let [a, b, c] = m.triangle(f);
            let (la, lb, lc) = ((b - a).length(), (c - b).length(), (a - c).length());
            let area = 0.5 * (b - a).cross(c - a).length();
            4.0 * 3f64.sqrt() * area / (la * la + lb * lb + lc * lc)
        })
        .collect();
    let minq = q.iter().cloned().fold(1.0, f64::min);
    let meanq = q.iter().sum::<f64>() / q.len() as f64;
    eprintln!(
        "V {} F {} bbox {:?} minq {minq:.3} meanq {meanq:.3}",
        m.n_vertices(),
        m.n_faces(),
        hi - lo
    );
}

#[test]
fn c2_default() {
    let t = std::time::Instant::now();
    let m = c2(8000);
    eprintln!("c2: {:?}", t.elapsed());
    stats(&m);
    check_closed_oriented_manifold(&m).unwrap();
    assert_eq!(genus(&m), 3);
    let mm = volume_moments(&m).unwrap();
    let e = lapshape_eigen(mm.covariance);
    eprintln!("eig {e:?} vol {}", mm.volume);
    let _ = c2_implicit(DVec3::ZERO);
    let s = snowman(3000);
    stats(&s);
    check_closed_oriented_manifold(&s).unwrap();
    assert_eq!(genus(&s), 0);
    let _ = snowman_implicit(DVec3::ZERO);
    assert_eq!(sphere(642).n_vertices(), 642);
}

fn lapshape_eigen(m: glam::DMat3) -> [f64; 3] {
    // Jacobi eigenvalues of a symmetric 3×3 matrix.
    let mut a = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            a[i][j] = m.col(j)[i];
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
