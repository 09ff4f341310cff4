//! Mesh validity checks: counts, boundary and non-manifold elements, orientation, connected
//! components, Euler characteristic and genus, enclosed volume, degenerate faces and duplicate
//! vertices.
//!
//! Definitions used throughout:
//!
//! - an *edge* is an unordered vertex pair used by at least one face (faces with a repeated index
//!   contribute only their distinct edges); a *boundary edge* has exactly one incident face, a
//!   *non-manifold edge* more than two;
//! - a vertex is *manifold* when its incident faces form one fan: they are connected through the
//!   edges incident to the vertex, and none of those edges has more than two of them. A vertex on a
//!   non-manifold edge is therefore also non-manifold;
//! - *components* are the connected components of the referenced vertices, two vertices being
//!   connected when they share a face (vertex connectivity through faces: two fans touching at a
//!   single vertex form one component);
//! - the Euler characteristic χ = V − E + F counts only referenced vertices;
//! - the genus is defined only for a closed, edge- and vertex-manifold, orientable mesh, where each
//!   component is a closed orientable surface: g = (2·c − χ)/2 summed over the c components.

use glam::DVec3;
use serde::Serialize;

use super::moments::signed_volume;
use super::{Mesh, Topology};
use crate::error::{Error, Result};

/// Relative threshold for a degenerate face: area < `DEGENERATE_AREA_REL` · (mean edge length)².
pub const DEGENERATE_AREA_REL: f64 = 1e-12;

/// Everything [`analyze`] finds out about a mesh.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MeshReport {
    /// Number of vertices, including unreferenced ones.
    pub n_vertices: usize,
    /// Number of faces, including degenerate ones.
    pub n_faces: usize,
    /// Number of unique undirected edges.
    pub n_edges: usize,
    /// Vertices no face refers to (excluded from χ and the components).
    pub unreferenced_vertices: usize,
    /// Edges with exactly one incident face.
    pub boundary_edges: usize,
    /// Edges with more than two incident faces.
    pub non_manifold_edges: usize,
    /// Referenced vertices whose incident faces do not form a single fan.
    pub non_manifold_vertices: usize,
    /// No boundary edges (and at least one face).
    pub closed: bool,
    /// No non-manifold edges.
    pub edge_manifold: bool,
    /// No non-manifold vertices.
    pub vertex_manifold: bool,
    /// Every edge with exactly two faces is traversed in opposite directions by them.
    pub consistently_oriented: bool,
    /// The faces could be re-wound to be consistently oriented (checked across the edges with
    /// exactly two faces).
    pub orientable: bool,
    /// Connected components of the referenced vertices (vertex connectivity through faces).
    pub components: usize,
    /// χ = V − E + F over the referenced vertices.
    pub euler_characteristic: i64,
    /// Total genus Σ g_c = (2·c − χ)/2 for a closed orientable manifold mesh, else `None`.
    pub genus: Option<u32>,
    /// Genus of each component (components ordered by their smallest vertex index), when
    /// [`Self::genus`] is defined.
    pub component_genus: Option<Vec<u32>>,
    /// Signed enclosed volume in mm³ (meaningful for a closed mesh).
    pub signed_volume: f64,
    /// The signed volume is positive: faces wind outward (meaningful for a closed mesh).
    pub outward: bool,
    /// Faces with a repeated vertex index or area < 1e-12·(mean edge length)².
    pub degenerate_faces: usize,
    /// Vertices at exactly the same position as a vertex with a lower index.
    pub duplicate_vertices: usize,
    /// Total surface area in mm².
    pub area: f64,
}

/// Union–find with path halving and union by index (the smaller index becomes the root, which
/// keeps the result deterministic).
struct UnionFind(Vec<u32>);

impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind((0..n as u32).collect())
    }
    fn find(&mut self, mut x: u32) -> u32 {
        while self.0[x as usize] != x {
            let p = self.0[self.0[x as usize] as usize];
            self.0[x as usize] = p;
            x = p;
        }
        x
    }
    fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.0[hi as usize] = lo;
        }
    }
}

/// Whether face `f` contains the directed edge a→b.
fn has_directed(f: &[u32; 3], a: u32, b: u32) -> bool {
    (0..3).any(|k| f[k] == a && f[(k + 1) % 3] == b)
}

fn has_repeated_index(f: &[u32; 3]) -> bool {
    f[0] == f[1] || f[1] == f[2] || f[0] == f[2]
}

/// Whether vertex `v` is non-manifold: its incident faces do not form one fan.
fn vertex_is_non_manifold(mesh: &Mesh, topo: &Topology, v: u32) -> bool {
    let vf = topo.vertex_faces(v as usize);
    if vf.is_empty() {
        return false;
    }
    // (other vertex w of an edge v–w, local face index)
    let mut spokes: Vec<(u32, u32)> = Vec::with_capacity(2 * vf.len());
    for (li, &f) in vf.iter().enumerate() {
        let face = &mesh.faces()[f as usize];
        let mut others: Vec<u32> = face.iter().copied().filter(|&w| w != v).collect();
        others.sort_unstable();
        others.dedup();
        for w in others {
            spokes.push((w, li as u32));
        }
    }
    spokes.sort_unstable();
    let mut uf = UnionFind::new(vf.len());
    let mut i = 0;
    while i < spokes.len() {
        let mut j = i + 1;
        while j < spokes.len() && spokes[j].0 == spokes[i].0 {
            uf.union(spokes[i].1, spokes[j].1);
            j += 1;
        }
        if j - i > 2 {
            return true;
        }
        i = j;
    }
    let root = uf.find(0);
    (1..vf.len() as u32).any(|k| uf.find(k) != root)
}

/// Analyse `mesh`: topology, orientation, genus, volume, degeneracies. See the module
/// documentation for the definitions.
pub fn analyze(mesh: &Mesh) -> MeshReport {
    analyze_with(mesh, mesh.topology())
}

/// [`analyze`] with the connectivity `topo` of `mesh`'s faces given (built by the caller, e.g.
/// so that it is not cached in the mesh).
pub fn analyze_with(mesh: &Mesh, topo: &Topology) -> MeshReport {
    let faces = mesh.faces();
    let nv = mesh.n_vertices();
    let nf = mesh.n_faces();
    let edges = topo.edges();
    let ne = edges.len();

    let referenced: Vec<bool> = (0..nv).map(|v| !topo.vertex_faces(v).is_empty()).collect();
    let n_referenced = referenced.iter().filter(|&&r| r).count();

    // Edge classes and orientation consistency.
    let mut boundary_edges = 0;
    let mut non_manifold_edges = 0;
    let mut consistently_oriented = true;
    for (e, &[a, b]) in edges.iter().enumerate() {
        let ef = topo.edge_faces(e);
        match ef.len() {
            1 => boundary_edges += 1,
            2 => {
                let (f, g) = (&faces[ef[0] as usize], &faces[ef[1] as usize]);
                let opposite = (has_directed(f, a, b)
                    && !has_directed(f, b, a)
                    && has_directed(g, b, a)
                    && !has_directed(g, a, b))
                    || (has_directed(f, b, a)
                        && !has_directed(f, a, b)
                        && has_directed(g, a, b)
                        && !has_directed(g, b, a));
                if !opposite {
                    consistently_oriented = false;
                }
            }
            _ => non_manifold_edges += 1,
        }
    }

    let non_manifold_vertices = (0..nv as u32)
        .filter(|&v| referenced[v as usize] && vertex_is_non_manifold(mesh, topo, v))
        .count();

    let orientable = check_orientable(mesh, topo);

    // Components by vertex connectivity through faces.
    let mut uf = UnionFind::new(nv);
    for f in faces {
        uf.union(f[0], f[1]);
        uf.union(f[1], f[2]);
    }
    let mut comp_of = vec![u32::MAX; nv];
    let mut n_comp = 0usize;
    for v in 0..nv {
        if referenced[v] {
            let r = uf.find(v as u32) as usize;
            // Roots are the smallest vertex of their component, so they are visited first.
            if comp_of[r] == u32::MAX {
                comp_of[r] = n_comp as u32;
                n_comp += 1;
            }
            comp_of[v] = comp_of[r];
        }
    }

    let euler = n_referenced as i64 - ne as i64 + nf as i64;
    let closed = boundary_edges == 0 && nf > 0;
    let edge_manifold = non_manifold_edges == 0;
    let vertex_manifold = non_manifold_vertices == 0;

    let component_genus = if closed && edge_manifold && vertex_manifold && orientable {
        let mut chi = vec![0i64; n_comp];
        for v in 0..nv {
            if referenced[v] {
                chi[comp_of[v] as usize] += 1;
            }
        }
        for &[a, _] in edges {
            chi[comp_of[a as usize] as usize] -= 1;
        }
        for f in faces {
            chi[comp_of[f[0] as usize] as usize] += 1;
        }
        chi.iter()
            .map(|&c| {
                if c <= 2 && (2 - c) % 2 == 0 {
                    Some(((2 - c) / 2) as u32)
                } else {
                    None
                }
            })
            .collect::<Option<Vec<u32>>>()
    } else {
        None
    };
    let genus = component_genus.as_ref().map(|g| g.iter().sum());

    // Degenerate faces.
    let lengths = topo.edge_lengths(mesh.positions());
    let mean_len = if lengths.is_empty() {
        0.0
    } else {
        lengths.iter().sum::<f64>() / lengths.len() as f64
    };
    let tiny = DEGENERATE_AREA_REL * mean_len * mean_len;
    let areas = mesh.face_areas();
    let degenerate_faces = faces
        .iter()
        .zip(&areas)
        .filter(|(f, &a)| has_repeated_index(f) || a < tiny || a == 0.0)
        .count();

    let volume = signed_volume(mesh);
    MeshReport {
        n_vertices: nv,
        n_faces: nf,
        n_edges: ne,
        unreferenced_vertices: nv - n_referenced,
        boundary_edges,
        non_manifold_edges,
        non_manifold_vertices,
        closed,
        edge_manifold,
        vertex_manifold,
        consistently_oriented,
        orientable,
        components: n_comp,
        euler_characteristic: euler,
        genus,
        component_genus,
        signed_volume: volume,
        outward: volume > 0.0,
        degenerate_faces,
        duplicate_vertices: count_duplicate_vertices(mesh.positions()),
        area: areas.iter().sum(),
    }
}

/// Whether the faces can be given orientations (keep or reverse each) such that every edge with
/// exactly two faces is traversed in opposite directions: a two-colouring of the face graph.
fn check_orientable(mesh: &Mesh, topo: &Topology) -> bool {
    let faces = mesh.faces();
    let nf = faces.len();
    // Per face, its neighbours across 2-face edges with a flag "same direction" (needs a flip).
    let mut adj: Vec<Vec<(u32, bool)>> = vec![Vec::new(); nf];
    for (e, &[a, b]) in topo.edges().iter().enumerate() {
        let ef = topo.edge_faces(e);
        if ef.len() != 2 {
            continue;
        }
        let (f, g) = (ef[0], ef[1]);
        let fd = has_directed(&faces[f as usize], a, b);
        let gd = has_directed(&faces[g as usize], a, b);
        let same = fd == gd;
        adj[f as usize].push((g, same));
        adj[g as usize].push((f, same));
    }
    let mut flip: Vec<Option<bool>> = vec![None; nf];
    let mut stack = Vec::new();
    for start in 0..nf {
        if flip[start].is_some() {
            continue;
        }
        flip[start] = Some(false);
        stack.push(start as u32);
        while let Some(f) = stack.pop() {
            let ff = flip[f as usize].expect("set before push");
            for &(g, same) in &adj[f as usize] {
                let want = ff ^ same;
                match flip[g as usize] {
                    None => {
                        flip[g as usize] = Some(want);
                        stack.push(g);
                    }
                    Some(x) if x != want => return false,
                    Some(_) => {}
                }
            }
        }
    }
    true
}

/// Number of positions exactly equal to a position with a lower index (−0 equals +0).
fn count_duplicate_vertices(pos: &[DVec3]) -> usize {
    // Adding 0.0 maps −0.0 to +0.0, so bit patterns compare like the values (all are finite).
    let key = |p: &DVec3| {
        [
            (p.x + 0.0).to_bits(),
            (p.y + 0.0).to_bits(),
            (p.z + 0.0).to_bits(),
        ]
    };
    let mut keys: Vec<[u64; 3]> = pos.iter().map(key).collect();
    keys.sort_unstable();
    keys.windows(2).filter(|w| w[0] == w[1]).count()
}

/// Analyse `mesh` and require a closed, edge- and vertex-manifold, consistently and outward
/// oriented mesh without degenerate faces — what a fit template must be. `what` names the mesh in
/// the message (e.g. "template").
///
/// Errors with [`crate::ErrorKind::InvalidMesh`] listing every violated requirement with its
/// count and what to do, e.g. "template is open: 12 boundary edges; close holes first".
pub fn require_closed_manifold(mesh: &Mesh, what: &str) -> Result<MeshReport> {
    require_closed_manifold_with(mesh, mesh.topology(), what)
}

/// [`require_closed_manifold`] with the connectivity `topo` of `mesh`'s faces given.
pub fn require_closed_manifold_with(
    mesh: &Mesh,
    topo: &Topology,
    what: &str,
) -> Result<MeshReport> {
    if mesh.n_faces() == 0 {
        return Err(Error::invalid_mesh(format!("{what} has no faces")));
    }
    let r = analyze_with(mesh, topo);
    let mut problems: Vec<String> = Vec::new();
    if r.boundary_edges > 0 {
        problems.push(format!(
            "{what} is open: {} boundary edges; close holes first",
            r.boundary_edges
        ));
    }
    if r.non_manifold_edges > 0 {
        problems.push(format!(
            "{what} has {} non-manifold edges (shared by more than two faces); split or remove the extra faces",
            r.non_manifold_edges
        ));
    }
    if r.non_manifold_vertices > 0 {
        problems.push(format!(
            "{what} has {} non-manifold vertices (incident faces do not form one fan); split those vertices",
            r.non_manifold_vertices
        ));
    }
    if r.degenerate_faces > 0 {
        problems.push(format!(
            "{what} has {} degenerate faces (repeated vertex or near-zero area); make a clean template from the segmentation with `lapshape template` (it remeshes), or remesh the mesh",
            r.degenerate_faces
        ));
    }
    if !r.consistently_oriented {
        problems.push(if r.orientable {
            format!("{what} is not consistently oriented (neighbouring faces wind in the same direction across an edge); re-orient the faces consistently")
        } else {
            format!("{what} is not orientable; it cannot be used as a closed surface")
        });
    } else if r.closed && r.edge_manifold && !r.outward {
        problems.push(format!(
            "{what} faces wind inward (signed volume {:.6} mm³); reverse the winding of every face",
            r.signed_volume
        ));
    }
    if problems.is_empty() {
        Ok(r)
    } else {
        Err(Error::invalid_mesh(problems.join("; ")))
    }
}

/// Remove faces with a repeated vertex index or exactly zero area, keeping the vertices (order and
/// positions) unchanged. Returns the cleaned mesh and the number of faces removed.
pub fn drop_degenerate_faces(mesh: &Mesh) -> (Mesh, usize) {
    let areas = mesh.face_area_vectors();
    let kept: Vec<[u32; 3]> = mesh
        .faces()
        .iter()
        .zip(&areas)
        .filter(|(f, n)| !has_repeated_index(f) && n.length_squared() > 0.0)
        .map(|(f, _)| *f)
        .collect();
    let removed = mesh.n_faces() - kept.len();
    let out = Mesh::new(mesh.positions().to_vec(), kept)
        .expect("indices of a valid mesh stay valid after removing faces");
    (out, removed)
}
