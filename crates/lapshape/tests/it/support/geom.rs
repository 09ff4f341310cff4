//! Shared topology checks for the geom_* integration tests (computed directly from the faces,
//! independent of the library's mesh checks).
#![allow(dead_code)]

use lapshape::mesh::moments::signed_volume;
use lapshape::{Mesh, Volume};

/// Every edge has exactly two faces traversing it in opposite directions, no face is degenerate,
/// and every vertex's faces form a single fan (its link is one cycle).
pub fn check_closed_oriented_manifold(m: &Mesh) -> Result<(), String> {
    let top = m.topology();
    for (fi, f) in m.faces().iter().enumerate() {
        if f[0] == f[1] || f[1] == f[2] || f[2] == f[0] {
            return Err(format!("face {fi} is degenerate {f:?}"));
        }
    }
    for (e, &[a, b]) in top.edges().iter().enumerate() {
        let fs = top.edge_faces(e);
        if fs.len() != 2 {
            return Err(format!("edge {a}-{b} has {} faces", fs.len()));
        }
        let dir = |f: u32| {
            let t = m.faces()[f as usize];
            (0..3).any(|k| t[k] == a && t[(k + 1) % 3] == b)
        };
        if dir(fs[0]) == dir(fs[1]) {
            return Err(format!("edge {a}-{b}: faces wind the same way"));
        }
    }
    for v in 0..m.n_vertices() {
        let fs = top.vertex_faces(v);
        if fs.is_empty() {
            return Err(format!("vertex {v} has no face"));
        }
        // Link: directed edge next→prev for each incident face; must form one cycle.
        let mut next = std::collections::BTreeMap::new();
        for &f in fs {
            let t = m.faces()[f as usize];
            let k = t.iter().position(|&x| x as usize == v).unwrap();
            let (b, c) = (t[(k + 1) % 3], t[(k + 2) % 3]);
            if next.insert(b, c).is_some() {
                return Err(format!("vertex {v}: link is not a simple cycle"));
            }
        }
        let start = *next.keys().next().unwrap();
        let mut cur = start;
        let mut n = 0;
        loop {
            cur = match next.get(&cur) {
                Some(&c) => c,
                None => return Err(format!("vertex {v}: link is open")),
            };
            n += 1;
            if cur == start || n > fs.len() {
                break;
            }
        }
        if n != fs.len() {
            return Err(format!("vertex {v}: faces form more than one fan"));
        }
    }
    Ok(())
}

/// Connected components of faces (through shared vertices): (genus, signed volume) each, ordered
/// by their smallest face index.
pub fn components(m: &Mesh) -> Vec<(i64, f64)> {
    let nv = m.n_vertices();
    let mut parent: Vec<usize> = (0..nv).collect();
    fn find(p: &mut [usize], mut x: usize) -> usize {
        while p[x] != x {
            p[x] = p[p[x]];
            x = p[x];
        }
        x
    }
    for f in m.faces() {
        let a = find(&mut parent, f[0] as usize);
        for &v in &f[1..] {
            let b = find(&mut parent, v as usize);
            parent[b] = a;
        }
    }
    let mut roots: Vec<usize> = Vec::new();
    let mut comp_of = vec![usize::MAX; nv];
    for (v, slot) in comp_of.iter_mut().enumerate() {
        let r = find(&mut parent, v);
        let id = match roots.iter().position(|&x| x == r) {
            Some(i) => i,
            None => {
                roots.push(r);
                roots.len() - 1
            }
        };
        *slot = id;
    }
    let nc = roots.len();
    let mut vc = vec![0i64; nc];
    let mut ec = vec![0i64; nc];
    let mut fc = vec![0i64; nc];
    let mut faces: Vec<Vec<[u32; 3]>> = vec![Vec::new(); nc];
    for c in &comp_of {
        vc[*c] += 1;
    }
    for &[a, _] in m.topology().edges() {
        ec[comp_of[a as usize]] += 1;
    }
    for f in m.faces() {
        let c = comp_of[f[0] as usize];
        fc[c] += 1;
        faces[c].push(*f);
    }
    (0..nc)
        .map(|c| {
            let chi = vc[c] - ec[c] + fc[c];
            let sub = Mesh::new(m.positions().to_vec(), faces[c].clone()).unwrap();
            ((2 - chi) / 2, signed_volume(&sub))
        })
        .collect()
}

/// Total genus of a single-component mesh (panics if more than one component).
pub fn genus(m: &Mesh) -> i64 {
    let c = components(m);
    assert_eq!(c.len(), 1, "expected one component, got {}", c.len());
    c[0].0
}

/// Dice overlap of two masks on the same grid.
pub fn dice(a: &Volume<u8>, b: &Volume<u8>) -> f64 {
    assert_eq!(a.dims(), b.dims());
    let (mut both, mut na, mut nb) = (0usize, 0usize, 0usize);
    for (&x, &y) in a.data().iter().zip(b.data()) {
        let (x, y) = (x != 0, y != 0);
        both += (x && y) as usize;
        na += x as usize;
        nb += y as usize;
    }
    2.0 * both as f64 / (na + nb) as f64
}
