//! Self-intersecting triangle pairs of a mesh.
//!
//! Narrow phase: the Guigue–Devillers triangle–triangle overlap test ("Fast and robust triangle–
//! triangle overlap test using orientation predicates", JGT 8(1), 2003), which decides everything
//! by signs of 3×3 (and, for coplanar triangles, 2×2) orientation determinants. Those signs are
//! computed exactly: a floating-point evaluation with Shewchuk's static error bound, and when that
//! cannot decide, an exact evaluation with floating-point expansions (error-free sums and
//! products). Triangles are closed sets, so touching counts as intersecting, and coplanar
//! overlapping triangles intersect.
//!
//! Broad phase: the mesh's bounding-volume tree (`mesh::bvh`, single-precision boxes rounded
//! outward and kept per face in leaf order, [`LEAF_SIZE`] faces per leaf) over the faces, queried
//! once per face in parallel; the results are sorted per face and collected in face order, so the
//! output is deterministic.
//!
//! Only faces that share no vertex index are tested (faces sharing a vertex always touch there).
//! Degenerate faces (exactly collinear corners, or a repeated index) are skipped: they have no
//! plane, and [`crate::mesh::checks::analyze`] reports them.
//!
//! Files: `predicates.rs` (exact orientation signs), `tri_tri.rs` (the triangle–triangle test),
//! `incremental.rs` (the fold check's incremental checker); this file holds the full test. The
//! box tree is the mesh's shared one (`mesh/bvh.rs`).

mod incremental;
mod predicates;
mod tri_tri;

use glam::DVec3;
use rayon::prelude::*;

pub use incremental::{CheckerStats, IncrementalChecker};
pub use predicates::is_degenerate_triangle;
pub use tri_tri::triangles_intersect;

use super::bvh::{Box32, Bvh};
use super::Mesh;

/// Most faces in a leaf of the tree (a range is split while it has more). 4, 8 and 16 query at
/// the same speed at 20k vertices; 16 has the fewest nodes (at most F / 4).
pub(super) const LEAF_SIZE: usize = 16;

/// A closed box in double precision (a triangle's exact box).
#[derive(Debug, Clone, Copy)]
pub(super) struct Aabb {
    pub(super) lo: DVec3,
    pub(super) hi: DVec3,
}

impl Aabb {
    pub(super) fn of(t: &[DVec3; 3]) -> Self {
        Aabb {
            lo: t[0].min(t[1]).min(t[2]),
            hi: t[0].max(t[1]).max(t[2]),
        }
    }
    /// Closed boxes overlap (touching counts).
    pub(super) fn overlaps(&self, o: &Aabb) -> bool {
        self.lo.cmple(o.hi).all() && o.lo.cmple(self.hi).all()
    }
}

pub(super) fn share_vertex(a: &[u32; 3], b: &[u32; 3]) -> bool {
    a.iter().any(|v| b.contains(v))
}

/// Whether `face` has three distinct vertex indices (else it is never tested).
pub(super) fn distinct(face: [u32; 3]) -> bool {
    let [a, b, c] = face;
    a != b && b != c && a != c
}

/// Whether `face`, with corners `tri`, takes part in the test: no repeated index and not exactly
/// collinear.
pub(super) fn testable(face: [u32; 3], tri: &[DVec3; 3]) -> bool {
    distinct(face) && !is_degenerate_triangle(tri)
}

/// The corners of face `f` of `faces` at `positions`.
pub(super) fn triangle_of(faces: &[[u32; 3]], positions: &[DVec3], f: usize) -> [DVec3; 3] {
    faces[f].map(|v| positions[v as usize])
}

/// All pairs `[f, g]` (f < g, sorted lexicographically) of faces that share no vertex index and
/// intersect (touching counts), decided exactly. Degenerate faces are skipped (see the module
/// documentation).
pub fn self_intersecting_pairs(mesh: &Mesh) -> Vec<[u32; 2]> {
    pairs_of(mesh.faces(), mesh.positions())
}

/// [`self_intersecting_pairs`] of the triangles `faces` over `positions` (indices in range).
pub fn pairs_of(faces: &[[u32; 3]], positions: &[DVec3]) -> Vec<[u32; 2]> {
    let nf = faces.len();
    let tris: Vec<[DVec3; 3]> = (0..nf).map(|f| triangle_of(faces, positions, f)).collect();
    let boxes: Vec<Aabb> = tris.iter().map(Aabb::of).collect();
    let ok: Vec<bool> = (0..nf)
        .into_par_iter()
        .map(|f| testable(faces[f], &tris[f]))
        .collect();
    let items: Vec<u32> = (0..nf as u32).filter(|&f| ok[f as usize]).collect();
    let box32 = |f: usize| Box32::outward(boxes[f].lo, boxes[f].hi);
    let tree = Bvh::build_boxed(|f| box32(f as usize), items.clone(), LEAF_SIZE);
    let per_face: Vec<Vec<u32>> = items
        .par_iter()
        .map(|&f| {
            let mut hits = Vec::new();
            let fi = f as usize;
            tree.query_boxes(&box32(fi), |g| {
                let gi = g as usize;
                if g > f
                    && boxes[gi].overlaps(&boxes[fi])
                    && !share_vertex(&faces[fi], &faces[gi])
                    && triangles_intersect(&tris[fi], &tris[gi])
                {
                    hits.push(g);
                }
            });
            hits.sort_unstable();
            hits
        })
        .collect();
    items
        .iter()
        .zip(per_face)
        .flat_map(|(&f, hits)| hits.into_iter().map(move |g| [f, g]))
        .collect()
}

/// Number of self-intersecting face pairs, `self_intersecting_pairs(mesh).len()`.
pub fn count_self_intersections(mesh: &Mesh) -> usize {
    self_intersecting_pairs(mesh).len()
}

/// The same pairs as [`self_intersecting_pairs`] by testing every face pair (O(F²)); a reference
/// for tests and tiny meshes.
pub fn self_intersecting_pairs_brute_force(mesh: &Mesh) -> Vec<[u32; 2]> {
    let nf = mesh.n_faces();
    let faces = mesh.faces();
    let ok: Vec<bool> = (0..nf)
        .map(|f| testable(faces[f], &mesh.triangle(f)))
        .collect();
    let mut out = Vec::new();
    for f in 0..nf {
        if !ok[f] {
            continue;
        }
        for g in f + 1..nf {
            if ok[g]
                && !share_vertex(&faces[f], &faces[g])
                && triangles_intersect(&mesh.triangle(f), &mesh.triangle(g))
            {
                out.push([f as u32, g as u32]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::incremental::{grown_box, mean_edge_length, vertex_box, Rows};
    use super::predicates::{orient2d, orient3d};
    use super::*;

    #[test]
    fn exact_orientation_decides_near_degenerate_cases() {
        // Points on integer multiples of 2^-30 offset by 10^6: exactly representable, but their
        // f64 determinants round, so the exact stage decides.
        let s = 2f64.powi(-30);
        let p = [
            DVec3::new(1.0, 2.0, 3.0) * s + DVec3::splat(1e6),
            DVec3::new(4.0, 5.0, 6.0) * s + DVec3::splat(1e6),
            DVec3::new(7.0, 8.0, 10.0) * s + DVec3::splat(1e6),
        ];
        // q = p1 + p2 − p0 is exactly coplanar with them.
        let q = DVec3::new(10.0, 11.0, 13.0) * s + DVec3::splat(1e6);
        assert_eq!(orient3d(p[0], p[1], p[2], q), 0);
        let q_up = q + DVec3::new(s, 0.0, 0.0); // the plane normal is (1, −1, 0)
        assert_ne!(orient3d(p[0], p[1], p[2], q_up), 0);
        assert_eq!(
            orient3d(p[0], p[1], p[2], q_up),
            -orient3d(p[1], p[0], p[2], q_up)
        );
        assert_eq!(orient2d([0.0, 0.0], [1.0, 0.0], [0.5, 1e-300]), 1);
        assert_eq!(orient2d([0.0, 0.0], [1.0, 0.0], [0.5, 0.0]), 0);
    }

    #[test]
    fn coplanar_and_touching_triangles() {
        let t = [DVec3::ZERO, DVec3::X, DVec3::Y];
        // Shares only a corner point (as a position, not an index).
        let u = [
            DVec3::X,
            DVec3::new(2.0, 0.0, 0.0),
            DVec3::new(1.0, 1.0, 0.0),
        ];
        assert!(triangles_intersect(&t, &u));
        // Coplanar, disjoint.
        let v = [
            DVec3::new(2.0, 2.0, 0.0),
            DVec3::new(3.0, 2.0, 0.0),
            DVec3::new(2.0, 3.0, 0.0),
        ];
        assert!(!triangles_intersect(&t, &v));
        // Coplanar, one inside the other.
        let w = [
            DVec3::new(0.1, 0.1, 0.0),
            DVec3::new(0.2, 0.1, 0.0),
            DVec3::new(0.1, 0.2, 0.0),
        ];
        assert!(triangles_intersect(&t, &w) && triangles_intersect(&w, &t));
        // Piercing, and just missing.
        let pierce = [
            DVec3::new(0.2, 0.2, -1.0),
            DVec3::new(0.2, 0.2, 1.0),
            DVec3::new(5.0, 5.0, 0.5),
        ];
        assert!(triangles_intersect(&t, &pierce));
        let miss = pierce.map(|p| p + DVec3::new(0.7, 0.7, 0.0));
        assert!(!triangles_intersect(&t, &miss));
        // Vertex touching the interior from above.
        let touch = [
            DVec3::new(0.25, 0.25, 0.0),
            DVec3::new(0.25, 0.25, 1.0),
            DVec3::new(1.25, 0.25, 1.0),
        ];
        assert!(triangles_intersect(&t, &touch) && triangles_intersect(&touch, &t));
        // Coplanar (z equal), disjoint (x ranges apart), the first nearly but not exactly
        // collinear: its rounded normal once picked the (y, z) plane, where both are segments.
        let nearly = [
            DVec3::new(
                -1.0906707959404045,
                -2.9813415918808084,
                -0.45626831837616166,
            ),
            DVec3::new(
                0.021865840811918613,
                -4.093878228633131,
                -0.45626831837616166,
            ),
            DVec3::new(
                -0.25626831837616215,
                -3.8157440694450506,
                -0.45626831837616166,
            ),
        ];
        let apart = [
            DVec3::new(
                1.1344024775642416,
                -2.9813415918808084,
                -0.45626831837616166,
            ),
            DVec3::new(0.8562683183761609, -1.868804955128485, -0.45626831837616166),
            DVec3::new(
                2.2469391143165645,
                -2.9813415918808084,
                -0.45626831837616166,
            ),
        ];
        assert!(!is_degenerate_triangle(&nearly));
        assert!(!triangles_intersect(&nearly, &apart));
        assert!(!triangles_intersect(&apart, &nearly));
        assert!(is_degenerate_triangle(&[
            DVec3::ZERO,
            DVec3::X,
            DVec3::X * 3.0
        ]));
        assert!(!is_degenerate_triangle(&t));
    }
    #[test]
    fn a_vertex_box_contains_its_point() {
        for p in [
            DVec3::new(0.1, -1.0 / 3.0, 16_777_217.0),
            DVec3::new(1e-50, -0.0, 1e300),
        ] {
            for m in [0.0, 1e-9, 0.5] {
                let b = vertex_box(p, m);
                assert!(
                    b.contains(p) && b.contains(p + m) && b.contains(p - m),
                    "{p} ± {m}"
                );
            }
        }
    }

    #[test]
    fn faces_touching_at_an_unrepresentable_coordinate_are_found() {
        // Face 1 touches face 0 only at the point (1/3, 1/3, 0) (a corner of each, as
        // positions, not indices): their boxes meet in a plane x = 1/3 that no f32 holds.
        let c = 1.0 / 3.0;
        let positions = vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(c, c, 0.0),
            DVec3::new(0.0, c, 0.0),
            DVec3::new(c, c, 0.0),
            DVec3::new(c + 1.0, c + 1.0, 1.0),
            DVec3::new(c + 1.0, c + 0.5, -1.0),
        ];
        let faces = vec![[0, 1, 2], [3, 4, 5]];
        let mesh = Mesh::new(positions.clone(), faces.clone()).unwrap();
        assert_eq!(self_intersecting_pairs_brute_force(&mesh), vec![[0, 1]]);
        assert_eq!(pairs_of(&faces, &positions), vec![[0, 1]]);
        for skin in [0.0, 0.25] {
            let mut cache = IncrementalChecker::with_skin(&faces, 6, skin).unwrap();
            assert_eq!(cache.pairs(&positions).unwrap(), vec![[0, 1]]);
            // Moving face 1 away by one f64 step separates them.
            let mut q = positions.clone();
            for p in &mut q[3..] {
                p.x = p.x.next_up();
            }
            assert_eq!(cache.pairs(&q).unwrap(), pairs_of(&faces, &q));
            assert!(cache.pairs(&q).unwrap().is_empty());
            assert_eq!(cache.pairs(&positions).unwrap(), vec![[0, 1]]);
        }
    }

    /// The candidate list against its definition on a moving mesh: after every call each vertex
    /// is inside its box, every pair of faces (distinct indices, no shared vertex) whose grown
    /// boxes overlap is a candidate, and right after a rebuild the candidates are exactly those
    /// pairs (the tree's kept boxes, refitted for the updated faces only, answer exactly).
    #[test]
    fn candidates_are_the_pairs_whose_grown_boxes_overlap() {
        let mesh = crate::shapes::icosphere(3, 10.0, DVec3::new(0.5, -1.0, 2.0));
        let (faces, p0) = (mesh.faces(), mesh.positions().to_vec());
        let nf = faces.len();
        let e = mean_edge_length(faces, &p0);
        let mut checker = IncrementalChecker::new(faces, p0.len()).unwrap();
        let mut base = p0.clone();
        for step in 0..14 {
            // Every fourth step a global motion (a rebuild), else local moves (updates).
            let q: Vec<DVec3> = base
                .iter()
                .enumerate()
                .map(|(i, &p)| {
                    if step % 4 == 0 {
                        p + DVec3::new((p.y * 0.3).sin(), (p.z * 0.2).cos(), (p.x * 0.4).sin())
                            * (0.6 * e)
                    } else if (i + step) % 37 == 0 {
                        let k = (i * 7 + step) as f64;
                        p + DVec3::new(k.sin(), k.cos(), (k * 0.5).sin()) * (0.6 * e)
                    } else {
                        p
                    }
                })
                .collect();
            let before = checker.stats();
            assert_eq!(
                checker.pairs(&q).unwrap(),
                pairs_of(faces, &q),
                "step {step}"
            );
            let rebuilt = checker.stats().rebuilds > before.rebuilds;
            let list = checker.list.as_ref().expect("a list");
            assert!(q
                .iter()
                .enumerate()
                .all(|(v, p)| list.boxes[v].contains(*p)));
            for f in 0..nf {
                let row = list.rows.row(f);
                for g in f + 1..nf {
                    let (a, b) = (faces[f], faces[g]);
                    let want = distinct(a)
                        && distinct(b)
                        && !share_vertex(&a, &b)
                        && grown_box(&list.boxes, a).overlaps(&grown_box(&list.boxes, b));
                    let has = row.binary_search(&(g as u32)).is_ok();
                    assert!(has || !want, "step {step}: pair {f}, {g} missing");
                    assert!(!rebuilt || has == want, "step {step}: pair {f}, {g} extra");
                }
            }
            base = q;
        }
        let st = checker.stats();
        assert!(st.rebuilds >= 3 && st.updates >= 6, "{st:?}");
    }

    #[test]
    fn splicing_rows_in_place_equals_rebuilding_them() {
        let mut seed = 12345u64;
        let mut rnd = |n: u32| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 33) % u64::from(n)) as u32
        };
        for case in 0..300 {
            let nf = 1 + rnd(40) as usize;
            let max_len = [0, 2, 8][case % 3] + 1;
            let mut rows: Vec<Vec<u32>> = (0..nf)
                .map(|_| {
                    let mut r: Vec<u32> = (0..rnd(max_len)).map(|_| rnd(100)).collect();
                    r.sort_unstable();
                    r.dedup();
                    r
                })
                .collect();
            let mut csr = Rows {
                start: std::iter::once(0)
                    .chain(rows.iter().scan(0u32, |s, r| {
                        *s += r.len() as u32;
                        Some(*s)
                    }))
                    .collect(),
                items: rows.concat(),
            };
            let touched: Vec<u32> = (0..nf as u32).filter(|_| rnd(3) == 0).collect();
            let new_rows: Vec<Vec<u32>> = touched
                .iter()
                .map(|_| {
                    let mut r: Vec<u32> = (0..rnd(3 * max_len)).map(|_| rnd(100)).collect();
                    r.sort_unstable();
                    r.dedup();
                    r
                })
                .collect();
            let new = Rows {
                start: std::iter::once(0)
                    .chain(new_rows.iter().scan(0u32, |s, r| {
                        *s += r.len() as u32;
                        Some(*s)
                    }))
                    .collect(),
                items: new_rows.concat(),
            };
            let mut inserts: Vec<(u32, u32)> = (0..rnd(30))
                .map(|_| (rnd(nf as u32), rnd(100)))
                .filter(|(g, _)| touched.binary_search(g).is_err())
                .collect();
            inserts.sort_unstable();
            inserts.dedup();
            csr.splice(&touched, &new, &inserts);
            for (k, &f) in touched.iter().enumerate() {
                rows[f as usize] = new_rows[k].clone();
            }
            for &(g, f) in &inserts {
                let r = &mut rows[g as usize];
                if let Err(k) = r.binary_search(&f) {
                    r.insert(k, f);
                }
            }
            for (f, r) in rows.iter().enumerate() {
                assert_eq!(csr.row(f), &r[..], "case {case}, row {f}");
            }
            assert_eq!(csr.len(), rows.iter().map(Vec::len).sum::<usize>());
        }
    }

    /// Where the time of [`pairs_of`] goes at 20k vertices, and the checker's costs on a smooth
    /// random motion (`cargo test -p lapshape --lib profile_pairs_of -- --ignored --nocapture`).
    #[test]
    #[ignore = "timing probe"]
    fn profile_pairs_of() {
        use std::time::Instant;
        let mesh = crate::shapes::phantom::c2(20000);
        let (faces, positions) = (mesh.faces(), mesh.positions());
        let nf = faces.len();
        for _ in 0..3 {
            let t = Instant::now();
            let tris: Vec<[DVec3; 3]> = (0..nf).map(|f| mesh.triangle(f)).collect();
            let boxes: Vec<Aabb> = tris.iter().map(Aabb::of).collect();
            let ok: Vec<bool> = (0..nf).map(|f| testable(faces[f], &tris[f])).collect();
            let t_geom = t.elapsed().as_secs_f64();
            let items: Vec<u32> = (0..nf as u32).filter(|&f| ok[f as usize]).collect();
            let t = Instant::now();
            let box32 = |f: usize| Box32::outward(boxes[f].lo, boxes[f].hi);
            let tree = Bvh::build_boxed(|f| box32(f as usize), items.clone(), LEAF_SIZE);
            let t_build = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let mut cand = Vec::new();
            for &f in &items {
                let fi = f as usize;
                tree.query_boxes(&box32(fi), |g| {
                    let gi = g as usize;
                    if g > f
                        && boxes[gi].overlaps(&boxes[fi])
                        && !share_vertex(&faces[fi], &faces[gi])
                    {
                        cand.push([f, g]);
                    }
                });
            }
            let t_query = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let hits = cand
                .iter()
                .filter(|[f, g]| triangles_intersect(&tris[*f as usize], &tris[*g as usize]))
                .count();
            let t_narrow = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let all = pairs_of(faces, positions);
            let t_all = t.elapsed().as_secs_f64();
            println!(
                "{nf} faces: geometry {:.1} ms, build {:.1} ms, queries {:.1} ms ({} candidates), \
                 narrow {:.1} ms ({hits} hits); pairs_of (parallel) {:.1} ms ({} pairs)",
                t_geom * 1e3,
                t_build * 1e3,
                t_query * 1e3,
                cand.len(),
                t_narrow * 1e3,
                t_all * 1e3,
                all.len()
            );
        }
        let e = mean_edge_length(faces, positions);
        // Local moves: every k-th vertex by 0.6 edges.
        for k in [20usize, 200] {
            let mut cache = IncrementalChecker::new(faces, positions.len()).unwrap();
            let t = Instant::now();
            cache.pairs(positions).unwrap();
            let t_build = t.elapsed().as_secs_f64();
            let q: Vec<DVec3> = positions
                .iter()
                .enumerate()
                .map(|(i, &p)| {
                    if i % k == 0 {
                        p + DVec3::new(0.6, -0.3, 0.2) * e
                    } else {
                        p
                    }
                })
                .collect();
            let t = Instant::now();
            let a = cache.pairs(&q).unwrap();
            let t_update = t.elapsed().as_secs_f64();
            let t = Instant::now();
            cache.pairs(&q).unwrap();
            let t_query = t.elapsed().as_secs_f64();
            assert_eq!(a, pairs_of(faces, &q));
            println!(
                "every {k}th vertex: build {:.1} ms, update + query {:.1} ms, query {:.1} ms; {:?}",
                t_build * 1e3,
                t_update * 1e3,
                t_query * 1e3,
                cache.stats()
            );
        }
        // A smooth motion: every vertex moves along a fixed random-ish field, step by step.
        for skin in [0.25, 0.5, 1.0] {
            let mut cache = IncrementalChecker::with_skin(faces, positions.len(), skin).unwrap();
            let (mut t_cache, mut t_full, mut t_rebuild) = (0.0, 0.0, 0.0);
            for step in 0..20 {
                let amp = e * 0.05 * step as f64;
                let q: Vec<DVec3> = positions
                    .iter()
                    .map(|&p| {
                        p + DVec3::new(
                            (p.y * 0.7).sin(),
                            (p.z * 0.5 + 1.0).sin(),
                            (p.x * 0.6 + 2.0).cos(),
                        ) * amp
                    })
                    .collect();
                let t = Instant::now();
                let r0 = cache.stats().rebuilds;
                let a = cache.pairs(&q).unwrap();
                let dt = t.elapsed().as_secs_f64();
                t_cache += dt;
                if cache.stats().rebuilds > r0 {
                    t_rebuild += dt;
                }
                let t = Instant::now();
                let b = pairs_of(faces, &q);
                t_full += t.elapsed().as_secs_f64();
                assert_eq!(a, b);
            }
            println!(
                "skin {skin}: cache {:.1} ms (rebuilds {:.1} ms), full {:.1} ms over 20 calls; {:?}",
                t_cache * 1e3,
                t_rebuild * 1e3,
                t_full * 1e3,
                cache.stats()
            );
        }
    }
}
