//! Connectivity of a triangle mesh: unique edges, vertex 1-ring adjacency, vertex–face incidence,
//! edge–face incidence, and N-ring neighbourhoods. Depends only on the faces, never on positions.

/// Compressed rows: `offsets[i]..offsets[i+1]` indexes `items` for row `i`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Csr {
    offsets: Vec<usize>,
    items: Vec<u32>,
}

impl Csr {
    /// Build from per-row lists.
    pub fn from_rows(rows: Vec<Vec<u32>>) -> Self {
        let mut offsets = Vec::with_capacity(rows.len() + 1);
        let mut items = Vec::with_capacity(rows.iter().map(Vec::len).sum());
        offsets.push(0);
        for r in rows {
            items.extend_from_slice(&r);
            offsets.push(items.len());
        }
        Csr { offsets, items }
    }

    /// Row `i`.
    #[inline]
    pub fn row(&self, i: usize) -> &[u32] {
        &self.items[self.offsets[i]..self.offsets[i + 1]]
    }

    /// Number of rows.
    pub fn n_rows(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Total number of items over all rows.
    pub fn n_items(&self) -> usize {
        self.items.len()
    }
}

/// The unique undirected edges `[a, b]`, a < b, of `faces`, sorted: [`Topology::edges`] without
/// the rest of the connectivity (one key per half-edge while sorting, then 8 bytes per edge).
pub fn unique_edges(faces: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let mut keys: Vec<u64> = Vec::with_capacity(faces.len() * 3);
    for f in faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            if a != b {
                keys.push((u64::from(a.min(b)) << 32) | u64::from(a.max(b)));
            }
        }
    }
    keys.sort_unstable();
    keys.dedup();
    keys.into_iter()
        .map(|k| [(k >> 32) as u32, k as u32])
        .collect()
}

/// Euclidean length of each edge `[a, b]` of `edges` at `positions`, in that order.
pub fn edge_lengths_of(edges: &[[u32; 2]], positions: &[glam::DVec3]) -> Vec<f64> {
    edges
        .iter()
        .map(|&[a, b]| (positions[a as usize] - positions[b as usize]).length())
        .collect()
}

/// Mesh connectivity, built once from the faces.
#[derive(Debug, Clone)]
pub struct Topology {
    n_vertices: usize,
    /// Unique undirected edges `[a, b]` with `a < b`, sorted lexicographically. #E.
    edges: Vec<[u32; 2]>,
    /// For each edge, the faces that contain it (2 for a closed edge-manifold mesh).
    edge_faces: Csr,
    /// For each vertex, its 1-ring neighbours, sorted ascending and unique.
    neighbors: Csr,
    /// For each vertex, its incident faces, ascending.
    vertex_faces: Csr,
}

impl Topology {
    /// Build the connectivity of `n_vertices` vertices joined by `faces`. Faces with a repeated
    /// index contribute only their distinct edges.
    pub fn new(n_vertices: usize, faces: &[[u32; 3]]) -> Self {
        // Directed half-edges (min, max, face) sorted gives unique edges and their faces.
        let mut half: Vec<(u32, u32, u32)> = Vec::with_capacity(faces.len() * 3);
        for (fi, f) in faces.iter().enumerate() {
            for k in 0..3 {
                let a = f[k];
                let b = f[(k + 1) % 3];
                if a != b {
                    half.push((a.min(b), a.max(b), fi as u32));
                }
            }
        }
        half.sort_unstable();
        let mut edges = Vec::new();
        let mut edge_face_rows: Vec<Vec<u32>> = Vec::new();
        for &(a, b, f) in &half {
            if edges.last() != Some(&[a, b]) {
                edges.push([a, b]);
                edge_face_rows.push(Vec::with_capacity(2));
            }
            let row = edge_face_rows.last_mut().expect("row pushed above");
            if row.last() != Some(&f) {
                row.push(f);
            }
        }
        let mut nb: Vec<Vec<u32>> = vec![Vec::new(); n_vertices];
        for &[a, b] in &edges {
            nb[a as usize].push(b);
            nb[b as usize].push(a);
        }
        for r in &mut nb {
            r.sort_unstable();
        }
        let mut vf: Vec<Vec<u32>> = vec![Vec::new(); n_vertices];
        for (fi, f) in faces.iter().enumerate() {
            for (k, &v) in f.iter().enumerate() {
                if !f[..k].contains(&v) {
                    vf[v as usize].push(fi as u32);
                }
            }
        }
        Topology {
            n_vertices,
            edges,
            edge_faces: Csr::from_rows(edge_face_rows),
            neighbors: Csr::from_rows(nb),
            vertex_faces: Csr::from_rows(vf),
        }
    }

    /// Number of vertices.
    pub fn n_vertices(&self) -> usize {
        self.n_vertices
    }

    /// The 1-ring neighbours of every vertex as rows ([`Topology::neighbors`] is row i).
    pub fn neighbor_rows(&self) -> &Csr {
        &self.neighbors
    }

    /// Euclidean length of every edge of [`Topology::edges`] at `positions`, in that order.
    pub fn edge_lengths(&self, positions: &[glam::DVec3]) -> Vec<f64> {
        edge_lengths_of(&self.edges, positions)
    }

    /// Unique undirected edges `[a, b]`, `a < b`, sorted. #E.
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }

    /// Faces incident to edge `e` (index into [`Self::edges`]).
    pub fn edge_faces(&self, e: usize) -> &[u32] {
        self.edge_faces.row(e)
    }

    /// The index of edge `{a, b}` in [`Self::edges`], if it exists.
    pub fn edge_index(&self, a: u32, b: u32) -> Option<usize> {
        let key = [a.min(b), a.max(b)];
        self.edges.binary_search(&key).ok()
    }

    /// 1-ring neighbours of vertex `v`, sorted.
    pub fn neighbors(&self, v: usize) -> &[u32] {
        self.neighbors.row(v)
    }

    /// Faces incident to vertex `v`.
    pub fn vertex_faces(&self, v: usize) -> &[u32] {
        self.vertex_faces.row(v)
    }

    /// The N-ring neighbourhood of every vertex: all vertices within `n` edges, excluding the vertex
    /// itself, sorted. `n = 1` equals [`Self::neighbors`].
    pub fn n_ring(&self, n: usize) -> Csr {
        let nv = self.n_vertices;
        let mut mark = vec![u32::MAX; nv];
        let mut rows = Vec::with_capacity(nv);
        for v in 0..nv {
            mark[v] = v as u32;
            let mut ring: Vec<u32> = Vec::new();
            let mut frontier: Vec<u32> = vec![v as u32];
            for _ in 0..n {
                let mut next = Vec::new();
                for &u in &frontier {
                    for &w in self.neighbors(u as usize) {
                        if mark[w as usize] != v as u32 {
                            mark[w as usize] = v as u32;
                            next.push(w);
                        }
                    }
                }
                ring.extend_from_slice(&next);
                frontier = next;
            }
            ring.sort_unstable();
            rows.push(ring);
        }
        Csr::from_rows(rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two tetrahedra glued on a face ("diamond" without the shared face): 5 vertices, 6 faces.
    fn diamond() -> Vec<[u32; 3]> {
        vec![
            [0, 1, 2],
            [0, 2, 3],
            [0, 3, 1],
            [4, 2, 1],
            [4, 3, 2],
            [4, 1, 3],
        ]
    }

    #[test]
    fn unique_edges_are_the_topology_edges() {
        let torus = crate::shapes::torus(5.0, 2.0, 9, 7, glam::DVec3::ZERO);
        let mut with_degenerate = diamond();
        with_degenerate.push([1, 1, 4]);
        with_degenerate.push([2, 3, 2]);
        for (n, faces) in [
            (5, diamond()),
            (5, with_degenerate.clone()),
            (torus.n_vertices(), torus.faces().to_vec()),
        ] {
            let t = Topology::new(n, &faces);
            assert_eq!(unique_edges(&faces), t.edges());
        }
        // The degenerate faces add only edges the diamond has (1–4, 2–3): still 9.
        assert_eq!(unique_edges(&diamond()).len(), 9);
        assert_eq!(unique_edges(&with_degenerate).len(), 9);
    }

    #[test]
    fn diamond_counts_match_euler() {
        let t = Topology::new(5, &diamond());
        // V - E + F = 2 for a sphere: 5 - E + 6 = 2 → E = 9.
        assert_eq!(t.edges().len(), 9);
        for e in 0..t.edges().len() {
            assert_eq!(t.edge_faces(e).len(), 2);
        }
        assert_eq!(t.neighbors(0), &[1, 2, 3]);
        assert_eq!(t.neighbors(1), &[0, 2, 3, 4]);
        assert_eq!(t.vertex_faces(4), &[3, 4, 5]);
        assert_eq!(t.edge_index(3, 0), Some(t.edge_index(0, 3).unwrap()));
        assert_eq!(t.edge_index(0, 4), None);
    }

    #[test]
    fn two_ring_of_diamond_is_everything() {
        let t = Topology::new(5, &diamond());
        let r2 = t.n_ring(2);
        assert_eq!(r2.row(0), &[1, 2, 3, 4]);
        let r1 = t.n_ring(1);
        for v in 0..5 {
            assert_eq!(r1.row(v), t.neighbors(v));
        }
    }
}
