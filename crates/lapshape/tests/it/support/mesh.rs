//! Shared builders for the mesh-core tests: voxel-boundary surfaces, cuboids, mesh concatenation.
#![allow(dead_code)]

use std::collections::{BTreeMap, BTreeSet};

use glam::DVec3;
use lapshape::Mesh;

/// The boundary surface of a set of unit cubes (cell (i,j,k) spans [i,i+1]×[j,j+1]×[k,k+1]): one
/// quad per cube face not shared with another cube, split into two triangles wound outward, with
/// corners merged by integer coordinates. Closed and manifold when no two cubes touch only along
/// an edge or at a vertex.
pub fn voxel_surface(cells: &BTreeSet<[i32; 3]>) -> Mesh {
    let mut index: BTreeMap<[i32; 3], u32> = BTreeMap::new();
    let mut positions = Vec::new();
    let mut faces = Vec::new();
    let mut vid = |c: [i32; 3], positions: &mut Vec<DVec3>| -> u32 {
        *index.entry(c).or_insert_with(|| {
            positions.push(DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64));
            (positions.len() - 1) as u32
        })
    };
    for &cell in cells {
        for d in 0..3 {
            for s in [-1i32, 1] {
                let mut nb = cell;
                nb[d] += s;
                if cells.contains(&nb) {
                    continue;
                }
                let (u, v) = ((d + 1) % 3, (d + 2) % 3);
                let mut base = cell;
                if s > 0 {
                    base[d] += 1;
                }
                let mut c1 = base;
                c1[u] += 1;
                let mut c2 = c1;
                c2[v] += 1;
                let mut c3 = base;
                c3[v] += 1;
                let mut q = [base, c1, c2, c3];
                if s < 0 {
                    q.reverse();
                }
                let ids: Vec<u32> = q.iter().map(|&c| vid(c, &mut positions)).collect();
                faces.push([ids[0], ids[1], ids[2]]);
                faces.push([ids[0], ids[2], ids[3]]);
            }
        }
    }
    Mesh::new(positions, faces).unwrap()
}

/// A slab of `nx`×3×1 cubes with through-holes (along z) at cells (x, 1) for each x in `holes`.
pub fn slab_with_holes(nx: i32, holes: &[i32]) -> Mesh {
    let mut cells = BTreeSet::new();
    for i in 0..nx {
        for j in 0..3 {
            if j == 1 && holes.contains(&i) {
                continue;
            }
            cells.insert([i, j, 0]);
        }
    }
    voxel_surface(&cells)
}

pub use lapshape::shapes::cuboid;

/// All meshes in one, indices offset.
pub fn concat(meshes: &[&Mesh]) -> Mesh {
    let mut pos = Vec::new();
    let mut faces = Vec::new();
    for m in meshes {
        let off = pos.len() as u32;
        pos.extend_from_slice(m.positions());
        faces.extend(
            m.faces()
                .iter()
                .map(|f| [f[0] + off, f[1] + off, f[2] + off]),
        );
    }
    Mesh::new(pos, faces).unwrap()
}

/// The same mesh with every face's winding reversed.
pub fn reversed(m: &Mesh) -> Mesh {
    let f = m.faces().iter().map(|&[a, b, c]| [a, c, b]).collect();
    Mesh::new(m.positions().to_vec(), f).unwrap()
}
