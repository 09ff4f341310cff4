//! Optional affine refinement of the placement (an extension of II.A, off in the paper).
//!
//! The moment placement matches the covariance of the two solids, which fixes an affine map only
//! up to a rotation in the template's covariance metric: for a non-uniform size difference along
//! axes that are not the template's principal axes the placed vertices land on the target surface
//! at tangentially shifted positions, and a fit driven by normal-direction boundary forces cannot
//! undo a tangential shift. The refinement estimates a global affine map by point-to-plane
//! least squares: with the boundary hits of the search (signed distance tᵢ along the normal nᵢ) it
//! solves
//!
//! ```text
//! min_{D, t} Σᵢ (nᵢᵀ (D xᵢ + t) − tᵢ)² + λ |D|²,   xᵢ = vᵢ − v̄,
//! ```
//!
//! (12 unknowns; λ a small ridge that keeps directions the surface does not constrain at the
//! identity), moves every vertex by vᵢ ← vᵢ + D xᵢ + t and repeats. Point-to-plane terms let the
//! surface slide tangentially, so features (processes, holes) pull the map to the right affine.

// Index loops over parallel arrays (vertices, matrix rows) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

use glam::{DMat3, DVec3};

/// One point-to-plane affine step: returns (D, t) so the update is v ← v + D (v − v̄) + t, where
/// v̄ is the mean vertex; `hits[i]` is the signed distance along `normals[i]` to the boundary, if
/// found. `None` when fewer than 12 vertices have hits or the system is singular.
pub fn affine_step(
    positions: &[DVec3],
    normals: &[DVec3],
    hits: &[Option<f64>],
    ridge: f64,
) -> Option<(DMat3, DVec3, DVec3)> {
    let n = positions.len();
    if n == 0 {
        return None;
    }
    let mean = positions.iter().fold(DVec3::ZERO, |a, p| a + *p) / n as f64;
    let mut ata = [[0.0f64; 12]; 12];
    let mut atb = [0.0f64; 12];
    let mut m = 0usize;
    let mut spread = 0.0;
    for i in 0..n {
        let Some(t) = hits[i] else { continue };
        let x = positions[i] - mean;
        let nn = normals[i];
        spread += x.length_squared();
        let mut row = [0.0f64; 12];
        for a in 0..3 {
            for b in 0..3 {
                row[3 * a + b] = nn[a] * x[b];
            }
            row[9 + a] = nn[a];
        }
        for r in 0..12 {
            for c in 0..12 {
                ata[r][c] += row[r] * row[c];
            }
            atb[r] += row[r] * t;
        }
        m += 1;
    }
    if m < 12 {
        return None;
    }
    let lam = ridge * spread;
    for (k, row) in ata.iter_mut().enumerate().take(9) {
        row[k] += lam;
    }
    let sol = solve12(ata, atb)?;
    let d = DMat3::from_cols(
        DVec3::new(sol[0], sol[3], sol[6]),
        DVec3::new(sol[1], sol[4], sol[7]),
        DVec3::new(sol[2], sol[5], sol[8]),
    );
    Some((d, DVec3::new(sol[9], sol[10], sol[11]), mean))
}

/// Gaussian elimination with partial pivoting on a 12×12 system.
fn solve12(mut a: [[f64; 12]; 12], mut b: [f64; 12]) -> Option<[f64; 12]> {
    let scale = (0..12).map(|i| a[i][i].abs()).fold(0.0, f64::max);
    for p in 0..12 {
        let piv = (p..12).max_by(|&x, &y| a[x][p].abs().total_cmp(&a[y][p].abs()))?;
        if a[piv][p].is_nan() || a[piv][p].abs() <= 1e-14 * scale {
            return None;
        }
        a.swap(p, piv);
        b.swap(p, piv);
        for r in p + 1..12 {
            let f = a[r][p] / a[p][p];
            if f != 0.0 {
                for c in p..12 {
                    a[r][c] -= f * a[p][c];
                }
                b[r] -= f * b[p];
            }
        }
    }
    let mut x = [0.0f64; 12];
    for p in (0..12).rev() {
        let mut acc = b[p];
        for c in p + 1..12 {
            acc -= a[p][c] * x[c];
        }
        x[p] = acc / a[p][p];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::icosphere;

    #[test]
    fn recovers_an_affine_map_of_an_ellipsoid_from_exact_plane_distances() {
        // Template: an ellipsoid-like mesh; target: its image under a known small affine map.
        // For exact planar residuals the step is exact to first order; a few steps converge.
        let base = icosphere(3, 1.0, DVec3::ZERO);
        let shape = DMat3::from_diagonal(DVec3::new(10.0, 6.0, 4.0));
        let mesh_pos: Vec<DVec3> = base.positions().iter().map(|p| shape * *p).collect();
        let a = DMat3::from_rotation_z(0.05) * DMat3::from_diagonal(DVec3::new(1.04, 0.97, 1.02));
        let shift = DVec3::new(0.3, -0.2, 0.1);
        // The target surface is {a y + shift : |shape⁻¹ y| = 1}; distance along the normal by
        // bisection on the implicit function.
        let inv = (a * shape).inverse();
        let f = |p: DVec3| (inv * (p - shift)).length() - 1.0;
        let mut pos = mesh_pos.clone();
        let mut mesh = crate::mesh::Mesh::new(pos.clone(), base.faces().to_vec()).unwrap();
        for _ in 0..8 {
            let normals = mesh.vertex_normals();
            let hits: Vec<Option<f64>> = pos
                .iter()
                .zip(&normals)
                .map(|(&p, &n)| {
                    let (mut lo, mut hi) = (-3.0, 3.0);
                    for _ in 0..60 {
                        let mid = 0.5 * (lo + hi);
                        if f(p + n * mid) < 0.0 {
                            lo = mid;
                        } else {
                            hi = mid;
                        }
                    }
                    Some(0.5 * (lo + hi))
                })
                .collect();
            let (d, t, mean) = affine_step(&pos, &normals, &hits, 1e-9).unwrap();
            for p in pos.iter_mut() {
                *p += d * (*p - mean) + t;
            }
            mesh.set_positions(pos.clone()).unwrap();
        }
        // Every vertex now lies on the target surface; ellipsoid symmetry leaves the map
        // determined up to the ellipsoid's own symmetries, so test the surface, not the map.
        for p in &pos {
            assert!(f(*p).abs() < 1e-3, "{}", f(*p));
        }
    }
}
