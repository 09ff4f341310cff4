//! Isotropic remeshing of a closed manifold triangle mesh (Botsch & Kobbelt, "A remeshing
//! approach to multiresolution modeling", SGP 2004) — the "mesh regularisation" step the paper
//! applies after decimation (Section II) to get a uniform point distribution.
//!
//! # Target edge length
//! An equilateral triangle of side L has area √3/4·L². A closed surface of area A tiled by such
//! triangles has F = 4A/(√3 L²) faces, and on a closed surface 2E = 3F and V − E + F = 2 − 2g, so
//! V = F/2 + 2 − 2g ≈ 2A/(√3 L²). For K requested vertices therefore
//!
//! L = sqrt(2·A / (√3·K)) = sqrt(4·A / (√3·2·K)).
//!
//! # One iteration
//! 1. split every edge longer than 4/3·L at its midpoint;
//! 2. collapse every edge shorter than 4/5·L into its midpoint, only when the collapse keeps the
//!    mesh a closed 2-manifold of the same genus (link condition: the two endpoints share exactly
//!    the two opposite vertices), creates no edge longer than 4/3·L and turns no surviving face
//!    normal by more than ≈ 78° (cosine ≥ 0.2);
//! 3. flip an edge when that brings the valences of its four vertices closer to 6 (Σ (val − 6)²
//!    decreases), the new edge does not exist yet, no endpoint drops below valence 4, and the two
//!    new faces agree in orientation with the old pair;
//! 4. tangential relaxation: every vertex moves to the area-weighted centroid of its incident
//!    faces' centroids, projected onto its tangent plane (the vertex normal);
//! 5. projection of every vertex onto the closest point of the reference surface (the input mesh,
//!    or a denser one: a BVH query of parry3d's `TriMesh`).
//!
//! Every operation preserves closedness, manifoldness, orientation and genus by construction.
//! After the iterations the vertex count is adjusted to exactly the request (when the checks
//! allow) by collapsing the shortest or splitting the longest edges, followed by two more
//! flip/relax/project rounds. The output is deterministic (edges are processed in a sorted order).

use glam::DVec3;
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::TriMesh;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Error, ErrorKind, Result};
use crate::mesh::checks::analyze;
use crate::mesh::surface_point::projection_surface;
use crate::mesh::Mesh;

/// Parameters of [`remesh`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RemeshOptions {
    /// Requested vertex count K (≥ 20).
    pub target_vertices: usize,
    /// Split/collapse/flip/relax/project rounds per pass (Botsch–Kobbelt use 5–10).
    pub iterations: usize,
    /// Maximum passes; after each pass L is rescaled by sqrt(V/K) until V is within
    /// `count_tolerance` of K.
    pub max_passes: usize,
    /// Relative tolerance on the vertex count before the final exact adjustment (0.05 = 5 %).
    pub count_tolerance: f64,
}

impl Default for RemeshOptions {
    fn default() -> Self {
        RemeshOptions {
            target_vertices: 3000,
            iterations: 8,
            max_passes: 4,
            count_tolerance: 0.02,
        }
    }
}

/// What [`remesh`] did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RemeshReport {
    /// Target edge length of the first pass, sqrt(2A/(√3K)), mm.
    pub initial_edge_length: f64,
    /// Target edge length of the last pass, mm.
    pub final_edge_length: f64,
    /// Passes run.
    pub passes: usize,
    /// Vertex count after each pass (before the exact adjustment).
    pub pass_vertices: Vec<usize>,
    /// Edge splits performed over all passes.
    pub splits: usize,
    /// Edge collapses performed.
    pub collapses: usize,
    /// Edge flips performed.
    pub flips: usize,
    /// Collapses rejected by the link condition, the length or the normal check.
    pub rejected_collapses: usize,
    /// Largest distance of a final vertex from the reference surface, mm (0 up to rounding:
    /// every vertex ends on it).
    pub max_projection_distance: f64,
}

/// Mutable triangle soup with vertex→face incidence, for local edits of a closed manifold.
struct Work {
    pos: Vec<DVec3>,
    faces: Vec<[u32; 3]>,
    face_alive: Vec<bool>,
    vf: Vec<Vec<u32>>,
    v_alive: Vec<bool>,
    n_alive: usize,
}

fn rotate_to(f: [u32; 3], a: u32) -> [u32; 3] {
    if f[0] == a {
        f
    } else if f[1] == a {
        [f[1], f[2], f[0]]
    } else {
        [f[2], f[0], f[1]]
    }
}

fn tri_normal(a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    (b - a).cross(c - a)
}

impl Work {
    fn new(mesh: &Mesh) -> Work {
        let nv = mesh.n_vertices();
        let mut vf = vec![Vec::new(); nv];
        for (fi, f) in mesh.faces().iter().enumerate() {
            for &v in f {
                vf[v as usize].push(fi as u32);
            }
        }
        Work {
            pos: mesh.positions().to_vec(),
            faces: mesh.faces().to_vec(),
            face_alive: vec![true; mesh.n_faces()],
            vf,
            v_alive: vec![true; nv],
            n_alive: nv,
        }
    }

    /// Compact into a mesh (vertex order kept among survivors).
    fn to_mesh(&self) -> Result<Mesh> {
        let mut remap = vec![u32::MAX; self.pos.len()];
        let mut pos = Vec::with_capacity(self.n_alive);
        for (v, &alive) in self.v_alive.iter().enumerate() {
            if alive {
                remap[v] = pos.len() as u32;
                pos.push(self.pos[v]);
            }
        }
        let faces = self
            .faces
            .iter()
            .zip(&self.face_alive)
            .filter(|(_, &a)| a)
            .map(|(f, _)| f.map(|v| remap[v as usize]))
            .collect();
        Mesh::new(pos, faces)
    }

    /// Rebuild from the compacted mesh (drops dead slots).
    fn compact(&mut self) -> Result<()> {
        let m = self.to_mesh()?;
        *self = Work::new(&m);
        Ok(())
    }

    /// Undirected edges of live faces, each once, sorted.
    fn edges(&self) -> Vec<[u32; 2]> {
        let mut e = Vec::with_capacity(self.faces.len() * 3 / 2);
        for (f, &alive) in self.faces.iter().zip(&self.face_alive) {
            if alive {
                for k in 0..3 {
                    let (a, b) = (f[k], f[(k + 1) % 3]);
                    if a < b {
                        e.push([a, b]);
                    }
                }
            }
        }
        e.sort_unstable();
        e
    }

    fn len(&self, a: u32, b: u32) -> f64 {
        (self.pos[a as usize] - self.pos[b as usize]).length()
    }

    /// The face holding the directed edge a→b and the one holding b→a, with their third
    /// vertices: (f1, c, f2, d). `None` when the edge no longer exists.
    fn edge_faces(&self, a: u32, b: u32) -> Option<(u32, u32, u32, u32)> {
        if !self.v_alive[a as usize] || !self.v_alive[b as usize] {
            return None;
        }
        let mut f1 = None;
        let mut f2 = None;
        for &f in &self.vf[a as usize] {
            let t = rotate_to(self.faces[f as usize], a);
            if t[1] == b {
                f1 = Some((f, t[2]));
            } else if t[2] == b {
                f2 = Some((f, t[1]));
            }
        }
        match (f1, f2) {
            (Some((f1, c)), Some((f2, d))) => Some((f1, c, f2, d)),
            _ => None,
        }
    }

    fn neighbors(&self, v: u32) -> Vec<u32> {
        let mut n: Vec<u32> = self.vf[v as usize]
            .iter()
            .flat_map(|&f| self.faces[f as usize])
            .filter(|&w| w != v)
            .collect();
        n.sort_unstable();
        n.dedup();
        n
    }

    fn valence(&self, v: u32) -> usize {
        // On a closed manifold the valence equals the number of incident faces.
        self.vf[v as usize].len()
    }

    fn split(&mut self, a: u32, b: u32) -> bool {
        let Some((f1, c, f2, d)) = self.edge_faces(a, b) else {
            return false;
        };
        let m = self.pos.len() as u32;
        self.pos
            .push(0.5 * (self.pos[a as usize] + self.pos[b as usize]));
        self.v_alive.push(true);
        self.n_alive += 1;
        let f3 = self.faces.len() as u32;
        let f4 = f3 + 1;
        self.faces[f1 as usize] = [a, m, c];
        self.faces.push([m, b, c]);
        self.faces[f2 as usize] = [b, m, d];
        self.faces.push([m, a, d]);
        self.face_alive.push(true);
        self.face_alive.push(true);
        let replace = |list: &mut Vec<u32>, old: u32, new: u32| {
            if let Some(x) = list.iter_mut().find(|x| **x == old) {
                *x = new;
            }
        };
        replace(&mut self.vf[a as usize], f2, f4);
        replace(&mut self.vf[b as usize], f1, f3);
        self.vf[c as usize].push(f3);
        self.vf[d as usize].push(f4);
        self.vf.push(vec![f1, f3, f2, f4]);
        true
    }

    /// Try to collapse edge a–b into its midpoint. Returns `Some(true)` when done, `Some(false)`
    /// when rejected by a check, `None` when the edge no longer exists.
    fn collapse(&mut self, a: u32, b: u32, max_len: f64) -> Option<bool> {
        let (f1, c, f2, d) = self.edge_faces(a, b)?;
        if self.n_alive <= 4 {
            return Some(false);
        }
        let na = self.neighbors(a);
        let nb = self.neighbors(b);
        let common: Vec<u32> = na
            .iter()
            .copied()
            .filter(|x| nb.binary_search(x).is_ok())
            .collect();
        if common.len() != 2 || !common.contains(&c) || !common.contains(&d) {
            return Some(false);
        }
        if self.valence(c) <= 3 || self.valence(d) <= 3 {
            return Some(false);
        }
        let p = 0.5 * (self.pos[a as usize] + self.pos[b as usize]);
        for &w in na.iter().chain(&nb) {
            if w != a && w != b && (self.pos[w as usize] - p).length() > max_len {
                return Some(false);
            }
        }
        // Normal check on the surviving faces around a and b.
        for &v in &[a, b] {
            for &f in &self.vf[v as usize] {
                if f == f1 || f == f2 {
                    continue;
                }
                let t = self.faces[f as usize];
                let old = tri_normal(
                    self.pos[t[0] as usize],
                    self.pos[t[1] as usize],
                    self.pos[t[2] as usize],
                );
                let q = |x: u32| {
                    if x == a || x == b {
                        p
                    } else {
                        self.pos[x as usize]
                    }
                };
                let new = tri_normal(q(t[0]), q(t[1]), q(t[2]));
                let (lo, ln) = (old.length(), new.length());
                if ln <= 1e-12 * max_len * max_len || old.dot(new) < 0.2 * lo * ln {
                    return Some(false);
                }
            }
        }
        // Apply: b's faces take a; f1 and f2 die.
        self.face_alive[f1 as usize] = false;
        self.face_alive[f2 as usize] = false;
        let bf = std::mem::take(&mut self.vf[b as usize]);
        for &f in &bf {
            if f == f1 || f == f2 {
                continue;
            }
            for x in self.faces[f as usize].iter_mut() {
                if *x == b {
                    *x = a;
                }
            }
            self.vf[a as usize].push(f);
        }
        self.vf[a as usize].retain(|&f| f != f1 && f != f2);
        self.vf[c as usize].retain(|&f| f != f1);
        self.vf[d as usize].retain(|&f| f != f2);
        self.v_alive[b as usize] = false;
        self.n_alive -= 1;
        self.pos[a as usize] = p;
        Some(true)
    }

    fn flip_if_better(&mut self, a: u32, b: u32) -> bool {
        let Some((f1, c, f2, d)) = self.edge_faces(a, b) else {
            return false;
        };
        if c == d {
            return false;
        }
        let (va, vb, vc, vd) = (
            self.valence(a) as i64,
            self.valence(b) as i64,
            self.valence(c) as i64,
            self.valence(d) as i64,
        );
        if va <= 3 || vb <= 3 {
            return false;
        }
        let dev = |x: i64| (x - 6) * (x - 6);
        let before = dev(va) + dev(vb) + dev(vc) + dev(vd);
        let after = dev(va - 1) + dev(vb - 1) + dev(vc + 1) + dev(vd + 1);
        if after >= before {
            return false;
        }
        if self.vf[c as usize]
            .iter()
            .any(|&f| self.faces[f as usize].contains(&d))
        {
            return false;
        }
        let p = |x: u32| self.pos[x as usize];
        let n1 = tri_normal(p(a), p(b), p(c));
        let n2 = tri_normal(p(b), p(a), p(d));
        let m1 = tri_normal(p(a), p(d), p(c));
        let m2 = tri_normal(p(d), p(b), p(c));
        let old = (n1.normalize_or_zero() + n2.normalize_or_zero()).normalize_or_zero();
        let (u1, u2) = (m1.normalize_or_zero(), m2.normalize_or_zero());
        if u1 == DVec3::ZERO || u2 == DVec3::ZERO {
            return false;
        }
        if u1.dot(old) < 0.3 || u2.dot(old) < 0.3 || u1.dot(u2) < 0.0 {
            return false;
        }
        self.faces[f1 as usize] = [a, d, c];
        self.faces[f2 as usize] = [d, b, c];
        self.vf[a as usize].retain(|&f| f != f2);
        self.vf[b as usize].retain(|&f| f != f1);
        self.vf[c as usize].push(f2);
        self.vf[d as usize].push(f1);
        true
    }

    fn split_long(&mut self, high: f64) -> usize {
        let mut total = 0;
        for _ in 0..10 {
            let mut long: Vec<(f64, [u32; 2])> = self
                .edges()
                .into_iter()
                .map(|[a, b]| (self.len(a, b), [a, b]))
                .filter(|(l, _)| *l > high)
                .collect();
            if long.is_empty() {
                break;
            }
            long.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
            for (_, [a, b]) in long {
                if self.split(a, b) {
                    total += 1;
                }
            }
        }
        total
    }

    fn collapse_short(&mut self, low: f64, high: f64) -> (usize, usize) {
        let mut short: Vec<(f64, [u32; 2])> = self
            .edges()
            .into_iter()
            .map(|[a, b]| (self.len(a, b), [a, b]))
            .filter(|(l, _)| *l < low)
            .collect();
        short.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
        let (mut done, mut rejected) = (0, 0);
        for (_, [a, b]) in short {
            if self.edge_faces(a, b).is_none() || self.len(a, b) >= low {
                continue;
            }
            match self.collapse(a, b, high) {
                Some(true) => done += 1,
                Some(false) => rejected += 1,
                None => {}
            }
        }
        (done, rejected)
    }

    fn flip_all(&mut self) -> usize {
        let mut total = 0;
        for _ in 0..3 {
            let mut n = 0;
            for [a, b] in self.edges() {
                if self.flip_if_better(a, b) {
                    n += 1;
                }
            }
            total += n;
            if n == 0 {
                break;
            }
        }
        total
    }

    /// Tangential relaxation toward the area-weighted centroid, then projection.
    fn relax_project(&mut self, reference: &TriMesh) {
        let nv = self.pos.len();
        let mut area_vec = vec![DVec3::ZERO; self.faces.len()];
        let mut centroid = vec![DVec3::ZERO; self.faces.len()];
        for (fi, f) in self.faces.iter().enumerate() {
            if self.face_alive[fi] {
                let [a, b, c] = f.map(|v| self.pos[v as usize]);
                area_vec[fi] = tri_normal(a, b, c);
                centroid[fi] = (a + b + c) / 3.0;
            }
        }
        let new: Vec<DVec3> = (0..nv)
            .into_par_iter()
            .map(|v| {
                let p = self.pos[v];
                if !self.v_alive[v] {
                    return p;
                }
                let mut n = DVec3::ZERO;
                let mut c = DVec3::ZERO;
                let mut w = 0.0;
                for &f in &self.vf[v] {
                    let av = area_vec[f as usize];
                    n += av;
                    let a = av.length();
                    c += centroid[f as usize] * a;
                    w += a;
                }
                if w <= 0.0 {
                    return p;
                }
                let n = n.normalize_or_zero();
                let d = c / w - p;
                let q = p + (d - n * n.dot(d));
                reference.project_local_point(q, false).point
            })
            .collect();
        self.pos = new;
    }
}

/// The target edge length for `k` vertices on a closed surface of area `area`:
/// L = sqrt(2·A/(√3·K)) (module docs).
pub fn target_edge_length(area: f64, k: usize) -> f64 {
    (2.0 * area / (3f64.sqrt() * k.max(1) as f64)).sqrt()
}

/// Isotropic remeshing of the closed manifold `mesh` to about `opts.target_vertices` vertices,
/// every vertex projected onto `reference` (the surface to stay on; pass `mesh` itself when no
/// denser surface is available). See the module docs for the method and guarantees.
///
/// Errors: [`ErrorKind::InvalidMesh`] when `mesh` is not a closed, oriented 2-manifold (its
/// genus is undefined); [`ErrorKind::InvalidInput`] for fewer than 20 requested vertices or zero
/// iterations; [`ErrorKind::Numerical`] if the result lost its genus or manifoldness (a bug).
pub fn remesh(mesh: &Mesh, reference: &Mesh, opts: &RemeshOptions) -> Result<(Mesh, RemeshReport)> {
    remesh_with(mesh, reference, opts, &mut |_| {})
}

/// Where a running [`remesh_with`] is: after each split–collapse–flip–relax iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RemeshProgress {
    /// The pass (0-based); each pass after the first rescales the target edge length.
    pub pass: usize,
    /// The iteration within the pass (0-based) that has just finished.
    pub iteration: usize,
    /// Iterations per pass ([`RemeshOptions::iterations`]).
    pub iterations: usize,
    /// The most passes that may run ([`RemeshOptions::max_passes`]).
    pub max_passes: usize,
    /// Vertices of the mesh now.
    pub vertices: usize,
    /// The requested vertex count.
    pub target_vertices: usize,
}

/// [`remesh`], calling `progress` after every iteration (for a progress bar on long remeshes:
/// about 2 ms per requested vertex).
pub fn remesh_with(
    mesh: &Mesh,
    reference: &Mesh,
    opts: &RemeshOptions,
    progress: &mut dyn FnMut(RemeshProgress),
) -> Result<(Mesh, RemeshReport)> {
    if opts.target_vertices < 20 {
        return Err(Error::invalid_input(format!(
            "remeshing needs at least 20 target vertices, got {}",
            opts.target_vertices
        )));
    }
    if opts.iterations == 0 || opts.max_passes == 0 {
        return Err(Error::invalid_input(
            "remeshing needs at least one iteration and one pass",
        ));
    }
    if !(opts.count_tolerance.is_finite() && opts.count_tolerance >= 0.0) {
        return Err(Error::invalid_input(format!(
            "the vertex-count tolerance must be a non-negative number, got {}",
            opts.count_tolerance
        )));
    }
    let rep = analyze(mesh);
    let genus = rep
        .genus
        .filter(|_| rep.consistently_oriented)
        .ok_or_else(|| {
            Error::invalid_mesh(
            "remeshing needs a closed, consistently oriented 2-manifold (boundary, non-manifold \
             or inconsistently wound elements found)",
        )
        })?;
    let k = opts.target_vertices;
    let surface = projection_surface(reference)?;
    let mut w = Work::new(mesh);
    let l0 = target_edge_length(mesh.area(), k);
    let mut l = l0;
    let mut report = RemeshReport {
        initial_edge_length: l0,
        final_edge_length: l0,
        passes: 0,
        pass_vertices: Vec::new(),
        splits: 0,
        collapses: 0,
        flips: 0,
        rejected_collapses: 0,
        max_projection_distance: 0.0,
    };
    for pass in 0..opts.max_passes {
        let (low, high) = (0.8 * l, 4.0 / 3.0 * l);
        for iteration in 0..opts.iterations {
            report.splits += w.split_long(high);
            let (c, r) = w.collapse_short(low, high);
            report.collapses += c;
            report.rejected_collapses += r;
            w.compact()?;
            report.flips += w.flip_all();
            w.relax_project(&surface);
            progress(RemeshProgress {
                pass,
                iteration,
                iterations: opts.iterations,
                max_passes: opts.max_passes,
                vertices: w.n_alive,
                target_vertices: k,
            });
        }
        report.passes = pass + 1;
        report.pass_vertices.push(w.n_alive);
        report.final_edge_length = l;
        let ratio = w.n_alive as f64 / k as f64;
        if (ratio - 1.0).abs() <= opts.count_tolerance {
            break;
        }
        if pass + 1 < opts.max_passes {
            l *= ratio.sqrt();
        }
    }
    // Exact adjustment of the vertex count.
    let high = 4.0 / 3.0 * l;
    for _ in 0..8 {
        if w.n_alive == k {
            break;
        }
        if w.n_alive > k {
            let mut edges: Vec<(f64, [u32; 2])> = w
                .edges()
                .into_iter()
                .map(|[a, b]| (w.len(a, b), [a, b]))
                .collect();
            edges.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            for (_, [a, b]) in edges {
                if w.n_alive <= k {
                    break;
                }
                match w.collapse(a, b, high) {
                    Some(true) => report.collapses += 1,
                    Some(false) => report.rejected_collapses += 1,
                    None => {}
                }
            }
        } else {
            let mut edges: Vec<(f64, [u32; 2])> = w
                .edges()
                .into_iter()
                .map(|[a, b]| (w.len(a, b), [a, b]))
                .collect();
            edges.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
            for (_, [a, b]) in edges {
                if w.n_alive >= k {
                    break;
                }
                if w.split(a, b) {
                    report.splits += 1;
                }
            }
        }
        w.compact()?;
        for _ in 0..2 {
            report.flips += w.flip_all();
            w.relax_project(&surface);
        }
    }
    for _ in 0..2 {
        report.flips += w.flip_all();
        w.relax_project(&surface);
    }
    let out = w.to_mesh()?;
    report.max_projection_distance = out
        .positions()
        .par_iter()
        .map(|&p| (surface.project_local_point(p, false).point - p).length())
        .reduce(|| 0.0, f64::max);
    let after = analyze(&out);
    if after.genus != Some(genus) || !after.consistently_oriented || !after.outward && rep.outward {
        return Err(Error::new(
            ErrorKind::Numerical,
            format!(
                "remeshing changed the topology (genus {:?} → {:?}); this is a bug, please report it",
                rep.genus, after.genus
            ),
        ));
    }
    Ok((out, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::quality::edge_stats;
    use crate::shapes::{icosphere, torus};

    #[test]
    fn target_length_matches_an_icosphere() {
        // A level-4 icosphere of radius 1: 2562 vertices, edges ≈ 0.075.
        let m = icosphere(4, 1.0, DVec3::ZERO);
        let l = target_edge_length(m.area(), m.n_vertices());
        let mean = edge_stats(&m).mean;
        assert!((l / mean - 1.0).abs() < 0.06, "L {l} vs mean edge {mean}");
    }

    #[test]
    fn split_and_collapse_are_inverse_in_counts() {
        let m = icosphere(2, 1.0, DVec3::ZERO);
        let mut w = Work::new(&m);
        let [a, b] = w.edges()[0];
        assert!(w.split(a, b));
        assert_eq!(w.n_alive, m.n_vertices() + 1);
        let out = w.to_mesh().unwrap();
        assert_eq!(analyze(&out).genus, Some(0));
        assert_eq!(out.n_faces(), m.n_faces() + 2);
        let mut w = Work::new(&out);
        let m_idx = out.n_vertices() as u32 - 1;
        assert_eq!(w.collapse(a, m_idx, 10.0), Some(true));
        let back = w.to_mesh().unwrap();
        assert_eq!(back.n_vertices(), m.n_vertices());
        assert_eq!(analyze(&back).genus, Some(0));
    }

    #[test]
    fn torus_keeps_genus_at_a_coarse_count() {
        let t = torus(10.0, 4.0, 48, 24, DVec3::ZERO);
        let opts = RemeshOptions {
            target_vertices: 400,
            ..RemeshOptions::default()
        };
        let (out, _) = remesh(&t, &t, &opts).unwrap();
        assert_eq!(analyze(&out).genus, Some(1));
        assert_eq!(out.n_vertices(), 400);
    }

    #[test]
    fn progress_is_reported_after_every_iteration_and_changes_nothing() {
        let t = torus(10.0, 4.0, 48, 24, DVec3::ZERO);
        let opts = RemeshOptions {
            target_vertices: 400,
            ..RemeshOptions::default()
        };
        let mut seen = Vec::new();
        let (out, rep) = remesh_with(&t, &t, &opts, &mut |p| seen.push(p)).unwrap();
        // One call per iteration of every pass run, in order.
        assert_eq!(seen.len(), rep.passes * opts.iterations);
        for (i, p) in seen.iter().enumerate() {
            assert_eq!(
                (p.pass, p.iteration),
                (i / opts.iterations, i % opts.iterations)
            );
            assert_eq!(p.target_vertices, 400);
        }
        // The vertex count at the end of each pass is the report's.
        let ends: Vec<usize> = seen
            .iter()
            .filter(|p| p.iteration + 1 == opts.iterations)
            .map(|p| p.vertices)
            .collect();
        assert_eq!(ends, rep.pass_vertices);
        // Same result as without an observer.
        let (plain, _) = remesh(&t, &t, &opts).unwrap();
        assert_eq!(out.positions(), plain.positions());
        assert_eq!(out.faces(), plain.faces());
    }
}
