//! Iso-surface extraction by marching tetrahedra over the Kuhn (Freudenthal) triangulation of the
//! voxel lattice — a marching-cubes variant with no ambiguous cases.
//!
//! # Method
//! Samples sit on voxel centres. Every cube of 8 neighbouring samples is split into 6 tetrahedra
//! sharing the main diagonal (0,0,0)–(1,1,1); every cube is split the same way, so the
//! triangulations of neighbouring cubes match on their shared faces and the tetrahedra tile
//! space. A sample is *inside* when its value is `> iso` (a value equal to iso, or NaN, is
//! outside), so no sample lies on the surface. On each tetrahedron the field is interpolated
//! linearly and its iso-level is a triangle (one corner separated) or a planar quad (two and two,
//! split along its shorter diagonal). The result is the iso-surface of a piecewise-linear field,
//! which is therefore always a closed, embedded 2-manifold: every edge has exactly two faces,
//! every vertex's faces form one disk fan, components never touch, any genus.
//!
//! The grid is padded by one sample of "outside" on every side, so surfaces that reach the
//! border are closed there; a crossing towards a padding sample is put half-way (t = ½).
//! Crossing parameters are clamped to [10⁻³, 1 − 10⁻³] of the lattice edge so no vertex
//! coincides with a sample (no zero-area faces from exact-iso samples); the surface stays
//! embedded because every vertex stays on its own lattice edge.
//!
//! # Topology convention
//! Two inside samples are connected through the surface's interior iff they are joined by a
//! lattice edge of the triangulation: the 6 face neighbours, the 6 face diagonals ±(1,1,0),
//! ±(1,0,1), ±(0,1,1) and the 2 body diagonals ±(1,1,1) — the 14-neighbourhood of the Kuhn
//! triangulation (an anisotropic connectivity between 6- and 26-connectivity). Outside samples
//! use the same 14-neighbourhood. Sets that are 6-connected stay connected; diagonal contacts
//! are joined only along those 8 directions.
//!
//! # Sizes
//! One vertex per crossed lattice edge (7 lattice edges per sample: 3 axes, 3 face diagonals, 1
//! body diagonal); one or two triangles per crossed tetrahedron. For a closed component of genus
//! g, #F = 2·#V − 4 + 4g. A binary mask gives every vertex at an edge midpoint (t = ½). Typical
//! counts are ≈ 3–4 vertices per boundary voxel — more than classic marching cubes, with many
//! thin triangles; remesh (e.g. [`crate::shapes::phantom`] simplifies and relaxes) where
//! triangle quality matters.
//!
//! # Orientation and order
//! Faces wind counter-clockwise seen from outside (normals point from `> iso` to `≤ iso`) in world
//! coordinates: when the affine's determinant is negative the winding is flipped. Vertices are
//! numbered in order of first use while cubes are visited in storage order (i fastest), so the
//! output is deterministic.

use std::collections::HashMap;

use glam::{DVec3, IVec3};

use crate::error::{Error, Result};
use crate::image::Volume;
use crate::mesh::Mesh;

/// Cube corner offsets by bit index (bit 0 = i, bit 1 = j, bit 2 = k).
fn corner(c: usize) -> IVec3 {
    IVec3::new((c & 1) as i32, ((c >> 1) & 1) as i32, ((c >> 2) & 1) as i32)
}

/// The 6 Kuhn tetrahedra as corner indices, each ordered with positive orientation.
fn kuhn_tets() -> [[usize; 4]; 6] {
    let perms = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];
    let mut out = [[0usize; 4]; 6];
    for (t, p) in perms.iter().enumerate() {
        let c1 = 1usize << p[0];
        let c2 = c1 | (1usize << p[1]);
        let mut tet = [0, c1, c2, 7];
        let (a, b, c, d) = (
            corner(tet[0]),
            corner(tet[1]),
            corner(tet[2]),
            corner(tet[3]),
        );
        let det = (b - a)
            .as_dvec3()
            .dot((c - a).as_dvec3().cross((d - a).as_dvec3()));
        if det < 0.0 {
            tet.swap(1, 2);
        }
        out[t] = tet;
    }
    out
}

/// Even permutations of (0,1,2,3) starting with each index.
const EVEN_FROM: [[usize; 4]; 4] = [[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]];

fn parity(p: [usize; 4]) -> bool {
    let mut inv = 0;
    for a in 0..4 {
        for b in a + 1..4 {
            if p[a] > p[b] {
                inv += 1;
            }
        }
    }
    inv % 2 == 0
}

/// The surface of {value > iso} in world coordinates (see the module docs for the method,
/// guarantees and conventions).
///
/// Errors: [`crate::ErrorKind::InvalidImage`] when no sample is above `iso` (nothing to extract)
/// or the surface would need more than 2³² vertices; [`crate::ErrorKind::InvalidInput`] for a
/// non-finite `iso`.
pub fn extract(volume: &Volume<f32>, iso: f32) -> Result<Mesh> {
    if !iso.is_finite() {
        return Err(Error::invalid_input(format!(
            "iso value must be finite, got {iso}"
        )));
    }
    let [nx, ny, nz] = volume.dims();
    let data = volume.data();
    if !data.iter().any(|&v| v > iso) {
        return Err(Error::invalid_image(format!(
            "no voxel is above the iso value {iso}: the image holds no surface to extract"
        )));
    }
    let (nxi, nyi, nzi) = (nx as i64, ny as i64, nz as i64);
    // Sample at padded lattice point p (inside the grid or one outside).
    let sample = |p: [i64; 3]| -> Option<f32> {
        if p[0] < 0 || p[1] < 0 || p[2] < 0 || p[0] >= nxi || p[1] >= nyi || p[2] >= nzi {
            None
        } else {
            Some(data[(p[0] + nxi * (p[1] + nyi * p[2])) as usize])
        }
    };
    let tets = kuhn_tets();
    let flip = volume.linear().determinant() < 0.0;
    let affine = volume.affine();

    // Inside bits for fast rejection of uniform cubes.
    let inside: Vec<bool> = data.iter().map(|&v| v > iso).collect();
    let in_at = |i: i64, j: i64, k: i64| -> bool {
        i >= 0
            && j >= 0
            && k >= 0
            && i < nxi
            && j < nyi
            && k < nzi
            && inside[(i + nxi * (j + nyi * k)) as usize]
    };

    let lin = |p: [i64; 3]| -> u64 {
        // Padded linear index (coordinates −1..=n).
        ((p[0] + 1) + (nxi + 2) * ((p[1] + 1) + (nyi + 2) * (p[2] + 1))) as u64
    };
    let mut vmap: HashMap<(u64, u64), u32> = HashMap::new();
    let mut positions: Vec<DVec3> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();

    for k in -1..nzi {
        for j in -1..nyi {
            for i in -1..nxi {
                let mut bits = 0u8;
                for c in 0..8 {
                    let o = corner(c);
                    if in_at(i + o.x as i64, j + o.y as i64, k + o.z as i64) {
                        bits |= 1 << c;
                    }
                }
                if bits == 0 || bits == 0xff {
                    continue;
                }
                let cp = |c: usize| -> [i64; 3] {
                    let o = corner(c);
                    [i + o.x as i64, j + o.y as i64, k + o.z as i64]
                };
                for tet in &tets {
                    let ins: [bool; 4] = tet.map(|c| bits & (1 << c) != 0);
                    let n_in = ins.iter().filter(|&&b| b).count();
                    if n_in == 0 || n_in == 4 {
                        continue;
                    }
                    let pts = tet.map(cp);
                    // Vertex on the lattice edge between tet corners a (inside) and b (outside).
                    let mut vert = |a: usize, b: usize| -> Result<u32> {
                        let (pa, pb) = (pts[a], pts[b]);
                        let (la, lb) = (lin(pa), lin(pb));
                        let key = (la.min(lb), la.max(lb));
                        if let Some(&v) = vmap.get(&key) {
                            return Ok(v);
                        }
                        let fa = sample(pa);
                        let fb = sample(pb);
                        let t = match (fa, fb) {
                            (Some(fa), Some(fb)) => {
                                let t = (fa as f64 - iso as f64) / (fa as f64 - fb as f64);
                                if t.is_finite() {
                                    t.clamp(1e-3, 1.0 - 1e-3)
                                } else {
                                    0.5
                                }
                            }
                            _ => 0.5,
                        };
                        let qa = DVec3::new(pa[0] as f64, pa[1] as f64, pa[2] as f64);
                        let qb = DVec3::new(pb[0] as f64, pb[1] as f64, pb[2] as f64);
                        let w = affine.transform_point3(qa + (qb - qa) * t);
                        let id = u32::try_from(positions.len()).map_err(|_| {
                            Error::invalid_image("the surface needs more than 2^32 vertices")
                        })?;
                        positions.push(w);
                        vmap.insert(key, id);
                        Ok(id)
                    };
                    let emit = |f: [u32; 3], faces: &mut Vec<[u32; 3]>| {
                        if flip {
                            faces.push([f[0], f[2], f[1]]);
                        } else {
                            faces.push(f);
                        }
                    };
                    if n_in == 1 || n_in == 3 {
                        let lone = (0..4)
                            .find(|&x| ins[x] == (n_in == 1))
                            .expect("one corner differs");
                        let [a, b, c, d] = EVEN_FROM[lone];
                        if n_in == 1 {
                            // a inside: (ab, ac, ad) faces away from a.
                            let f = [vert(a, b)?, vert(a, c)?, vert(a, d)?];
                            emit(f, &mut faces);
                        } else {
                            // a outside: reversed.
                            let f = [vert(b, a)?, vert(d, a)?, vert(c, a)?];
                            emit(f, &mut faces);
                        }
                    } else {
                        let mut inn = [0usize; 2];
                        let mut out = [0usize; 2];
                        let (mut ni, mut no) = (0, 0);
                        for (x, &is_in) in ins.iter().enumerate() {
                            if is_in {
                                inn[ni] = x;
                                ni += 1;
                            } else {
                                out[no] = x;
                                no += 1;
                            }
                        }
                        let mut p = [inn[0], inn[1], out[0], out[1]];
                        if !parity(p) {
                            p.swap(2, 3);
                        }
                        let [a, b, c, d] = p;
                        // Quad cycle ac → ad → bd → bc, outward (see the module docs).
                        let q = [vert(a, c)?, vert(a, d)?, vert(b, d)?, vert(b, c)?];
                        let pos = |v: u32| positions[v as usize];
                        let d02 = (pos(q[0]) - pos(q[2])).length_squared();
                        let d13 = (pos(q[1]) - pos(q[3])).length_squared();
                        if d02 <= d13 {
                            emit([q[0], q[1], q[2]], &mut faces);
                            emit([q[0], q[2], q[3]], &mut faces);
                        } else {
                            emit([q[0], q[1], q[3]], &mut faces);
                            emit([q[1], q[2], q[3]], &mut faces);
                        }
                    }
                }
            }
        }
    }
    Mesh::new(positions, faces)
}

/// The surface of a binary mask (non-zero = inside): [`extract`] at iso ½ of the 0/1 mask, so
/// every vertex is at the midpoint of a lattice edge between an inside and an outside voxel
/// centre. Voxelising the result on the same grid reproduces the mask exactly.
///
/// Errors: [`crate::ErrorKind::InvalidImage`] for a mask with no non-zero voxel.
pub fn extract_mask(mask: &Volume<u8>) -> Result<Mesh> {
    if !mask.data().iter().any(|&v| v != 0) {
        return Err(Error::invalid_image(
            "the mask is empty (no non-zero voxel): nothing to extract; check the label value",
        ));
    }
    extract(&mask.map(|&v| if v != 0 { 1.0f32 } else { 0.0 }), 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DMat4;

    #[test]
    fn kuhn_tets_tile_the_cube() {
        let mut vol = 0.0;
        for t in kuhn_tets() {
            let [a, b, c, d] = t.map(|c| corner(c).as_dvec3());
            let det = (b - a).dot((c - a).cross(d - a));
            assert!(det > 0.0);
            vol += det / 6.0;
        }
        assert!((vol - 1.0).abs() < 1e-12);
    }

    #[test]
    fn single_voxel_is_an_outward_closed_octahedron_like_surface() {
        let mut data = vec![0u8; 27];
        data[13] = 1;
        let m = extract_mask(&Volume::new([3, 3, 3], data, DMat4::IDENTITY).unwrap()).unwrap();
        // 14 lattice edges leave the centre sample: 14 vertices, F = 2V − 4.
        assert_eq!(m.n_vertices(), 14);
        assert_eq!(m.n_faces(), 24);
        assert!(crate::mesh::moments::signed_volume(&m) > 0.0);
    }

    #[test]
    fn empty_mask_is_an_invalid_image() {
        let v = Volume::new([2, 2, 2], vec![0u8; 8], DMat4::IDENTITY).unwrap();
        assert_eq!(
            extract_mask(&v).unwrap_err().kind(),
            crate::ErrorKind::InvalidImage
        );
    }
}
