//! Connected components of a mesh (vertices connected through faces).

use crate::error::Result;
use crate::mesh::Mesh;

/// Split `mesh` into its connected components (two vertices are connected when they share a
/// face), each a mesh of its own with the vertex order kept. Components are sorted by vertex
/// count, largest first; ties by their smallest original vertex index. Unreferenced vertices are
/// dropped.
pub fn split_components(mesh: &Mesh) -> Result<Vec<Mesh>> {
    let nv = mesh.n_vertices();
    let mut parent: Vec<u32> = (0..nv as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            let g = p[p[x as usize] as usize];
            p[x as usize] = g;
            x = g;
        }
        x
    }
    for f in mesh.faces() {
        for k in 0..2 {
            let (a, b) = (find(&mut parent, f[k]), find(&mut parent, f[k + 1]));
            if a != b {
                let (lo, hi) = (a.min(b), a.max(b));
                parent[hi as usize] = lo;
            }
        }
    }
    let mut referenced = vec![false; nv];
    for f in mesh.faces() {
        for &v in f {
            referenced[v as usize] = true;
        }
    }
    // Component id by root, in order of the smallest vertex (roots are the smallest index).
    let mut comp_of_root = vec![u32::MAX; nv];
    let mut n_comp = 0u32;
    let mut comp = vec![u32::MAX; nv];
    for v in 0..nv {
        if referenced[v] {
            let r = find(&mut parent, v as u32) as usize;
            if comp_of_root[r] == u32::MAX {
                comp_of_root[r] = n_comp;
                n_comp += 1;
            }
            comp[v] = comp_of_root[r];
        }
    }
    let mut local = vec![u32::MAX; nv];
    let mut positions: Vec<Vec<glam::DVec3>> = vec![Vec::new(); n_comp as usize];
    for v in 0..nv {
        if referenced[v] {
            let c = comp[v] as usize;
            local[v] = positions[c].len() as u32;
            positions[c].push(mesh.positions()[v]);
        }
    }
    let mut faces: Vec<Vec<[u32; 3]>> = vec![Vec::new(); n_comp as usize];
    for f in mesh.faces() {
        faces[comp[f[0] as usize] as usize].push(f.map(|v| local[v as usize]));
    }
    let mut out: Vec<(usize, Mesh)> = positions
        .into_iter()
        .zip(faces)
        .enumerate()
        .map(|(i, (p, f))| Mesh::new(p, f).map(|m| (i, m)))
        .collect::<Result<_>>()?;
    out.sort_by(|a, b| b.1.n_vertices().cmp(&a.1.n_vertices()).then(a.0.cmp(&b.0)));
    Ok(out.into_iter().map(|(_, m)| m).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::icosphere;
    use glam::DVec3;

    #[test]
    fn two_spheres_split_largest_first() {
        let a = icosphere(1, 1.0, DVec3::ZERO);
        let b = icosphere(2, 1.0, DVec3::new(5.0, 0.0, 0.0));
        let mut pos = a.positions().to_vec();
        pos.extend_from_slice(b.positions());
        let off = a.n_vertices() as u32;
        let mut faces = a.faces().to_vec();
        faces.extend(b.faces().iter().map(|f| f.map(|v| v + off)));
        let m = Mesh::new(pos, faces).unwrap();
        let parts = split_components(&m).unwrap();
        assert_eq!(parts.len(), 2);
        assert_eq!(parts[0].n_vertices(), b.n_vertices());
        assert_eq!(parts[0].positions(), b.positions());
        assert_eq!(parts[0].faces(), b.faces());
        assert_eq!(parts[1].n_vertices(), a.n_vertices());
    }
}
