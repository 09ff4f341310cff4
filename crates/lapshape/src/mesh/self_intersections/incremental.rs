//! The incremental checker of the fit's fold check: a Verlet (skin) candidate list of face
//! pairs, updated where vertices leave their grown boxes, whose results are exactly those of the
//! full test ([`super::pairs_of`]).

use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};

use glam::DVec3;
use rayon::prelude::*;

use super::{
    distinct, pairs_of, share_vertex, testable, triangle_of, triangles_intersect, Aabb, LEAF_SIZE,
};
use crate::error::{Error, ErrorKind, Result};
use crate::mesh::bvh::{Box32, Bvh};

/// Faces per parallel work item of the checker.
pub(super) const CHUNK: usize = 256;

/// Counters of an [`IncrementalChecker`] since it was created.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CheckerStats {
    /// Calls of [`IncrementalChecker::pairs`].
    pub calls: usize,
    /// Calls that rebuilt the whole candidate list (the first call always does).
    pub rebuilds: usize,
    /// Calls that updated the candidates of the faces of the vertices that left their boxes.
    pub updates: usize,
    /// Faces whose candidates were recomputed by those updates, in total.
    pub updated_faces: usize,
    /// Calls answered by the full recomputation [`pairs_of`] (non-finite positions).
    pub fallbacks: usize,
    /// Candidate pairs in the list now.
    pub candidates: usize,
    /// Exact triangle–triangle tests run, over all calls.
    pub narrow_tests: usize,
}

/// Per face f, its candidate partners g > f, ascending: `items[start[f]..start[f + 1]]` (one
/// allocation each, instead of a vector per face).
#[derive(Debug, Clone, Default)]
pub(super) struct Rows {
    pub(super) start: Vec<u32>,
    pub(super) items: Vec<u32>,
}

impl Rows {
    pub(super) fn row(&self, f: usize) -> &[u32] {
        &self.items[self.start[f] as usize..self.start[f + 1] as usize]
    }

    pub(super) fn len(&self) -> usize {
        self.items.len()
    }

    /// Replaces the rows of the faces `touched` (ascending) by `new` (theirs, in that order:
    /// `new.row(k)` is that of `touched[k]`) and merges the partners `inserts` ((g, f), sorted,
    /// no duplicates, g not touched) into the other rows. One sweep writes a new array (the old
    /// one is freed after it): the unchanged rows between two changed ones are copied as one
    /// slice and their offsets shifted. The new length, at most `len + new.len() +
    /// inserts.len()`, must fit in u32.
    pub(super) fn splice(&mut self, touched: &[u32], new: &Rows, inserts: &[(u32, u32)]) {
        let nf = self.start.len() - 1;
        let mut out: Vec<u32> = Vec::with_capacity(self.items.len() + new.len() + inserts.len());
        let mut merged = Vec::new();
        let (mut ti, mut ii) = (0usize, 0usize);
        // Row f's old items start at `old_lo` (`start[f]` already holds its new offset).
        let (mut f, mut old_lo) = (0usize, 0usize);
        while f < nf {
            let next = touched
                .get(ti)
                .map_or(nf, |&t| t as usize)
                .min(inserts.get(ii).map_or(nf, |&(g, _)| g as usize));
            if next > f {
                // Rows f..next are unchanged: one copy, offsets shifted by the same amount.
                let old_next = self.start[next] as usize;
                let (to, from) = (out.len() as i64, old_lo as i64);
                out.extend_from_slice(&self.items[old_lo..old_next]);
                for s in &mut self.start[f + 1..=next] {
                    *s = (i64::from(*s) + to - from) as u32;
                }
                (f, old_lo) = (next, old_next);
                continue;
            }
            let old_hi = self.start[f + 1] as usize;
            if touched.get(ti) == Some(&(f as u32)) {
                out.extend_from_slice(new.row(ti));
                ti += 1;
            } else {
                let n = inserts[ii..].partition_point(|&(g, _)| g as usize == f);
                merged.clear();
                merged.extend_from_slice(&self.items[old_lo..old_hi]);
                merged.extend(inserts[ii..ii + n].iter().map(|&(_, h)| h));
                merged.sort_unstable();
                merged.dedup();
                out.extend_from_slice(&merged);
                ii += n;
            }
            self.start[f + 1] = out.len() as u32;
            (f, old_lo) = (f + 1, old_hi);
        }
        debug_assert!(ti == touched.len() && ii == inserts.len());
        self.items = out;
    }
}

/// The candidate list of an [`IncrementalChecker`].
///
/// Invariant, for the vertex boxes B_v (`boxes`, single-precision bounds, the values compared
/// exactly) and the face boxes G_f (the union of the boxes of f's vertices, kept in the tree's
/// leaves since its last refit: exact, unions of `f32` bounds are `f32` bounds): every pair of
/// faces sharing no vertex, both with three distinct indices, whose boxes G overlap is in `rows`
/// (`rows` may hold more after updates; right after a rebuild it holds exactly those). While every vertex is inside its box, a face's current box (the min/max of its
/// corners, exact) lies inside G_f, so every pair of faces whose current boxes overlap — every
/// pair that can intersect — is in `rows`.
#[derive(Debug, Clone)]
pub(super) struct Skin {
    /// Per vertex: its box, its position at the last rebuild or update ± `margin` rounded
    /// outward to `f32` (contains that position: rounding is monotone, `p − m ≤ p ≤ p + m`).
    pub(super) boxes: Vec<Box32>,
    /// A tree over the boxes G_f of the faces with distinct indices (kept in its leaves), refitted
    /// after updates.
    pub(super) tree: Bvh,
    pub(super) rows: Rows,
    pub(super) margin: f64,
    /// Faces updated since the tree was built (a refitted tree loosens; rebuild after F).
    pub(super) updated_since_build: usize,
}

/// The box of a vertex at `p` with margin `m` ≥ 0 (contains `p`).
pub(super) fn vertex_box(p: DVec3, m: f64) -> Box32 {
    Box32::outward(p - m, p + m)
}

/// The box G of `face`: the union of its vertices' `boxes`.
pub(super) fn grown_box(boxes: &[Box32], face: [u32; 3]) -> Box32 {
    let [a, b, c] = face.map(|v| boxes[v as usize]);
    a.union(b).union(c)
}

/// Tasks of the tree's self-join a rebuild asks for (split further as the tree allows), so that
/// the pool's threads share the work evenly.
pub(super) const SELF_JOIN_TASKS: usize = 64;

/// Faces (with distinct indices) per sequential batch of an update: bounds the memory of the
/// new rows held before they are spliced in.
pub(super) const UPDATE_BATCH: usize = 16 * CHUNK;

/// An exact self-intersection test for a mesh whose faces are fixed and whose vertices move a
/// little between calls (the fit's fold check), returning for every call exactly the pairs of
/// [`pairs_of`] on the same positions.
///
/// It keeps a Verlet-style candidate list: every vertex has a box (its position when the box was
/// made, grown by a margin m = `skin` × mean edge length at the last rebuild), every face the
/// union of its vertices' boxes, and the list holds all pairs of faces sharing no vertex whose
/// such boxes overlap. At a call, a vertex outside its box (compared exactly) gets a new box
/// around its new position and the candidates of its faces are recomputed against the refitted
/// tree of face boxes (the whole list is rebuilt when more than a quarter of the vertices left
/// their boxes, or when the updates since the last rebuild touched more faces than the mesh has).
/// Then every vertex is in its box, so every pair whose current boxes overlap is a candidate, and
/// only candidates get [`pairs_of`]'s box test, degeneracy test and exact triangle test. A
/// candidate whose six corners are bitwise those of the previous call keeps its previous answer
/// (the fit's hold stage changes only the positions near the offending faces). Only the speed
/// depends on the state: the result is that of the full search for every call, so position sets
/// may be tested and discarded in any order.
///
/// Memory: it borrows the faces; the boxes (vertex boxes, and the tree's nodes and grown face
/// boxes) have single-precision bounds rounded outward, the candidates are one array with
/// offsets, and a call allocates a rounded box (24 bytes) and a few flags per face.
#[derive(Debug, Clone)]
pub struct IncrementalChecker<'a> {
    pub(super) faces: &'a [[u32; 3]],
    pub(super) n_vertices: usize,
    pub(super) skin: f64,
    pub(super) list: Option<Skin>,
    /// The positions of the last call and its pairs: a pair of faces whose six corners are
    /// bitwise the same has the same answer.
    pub(super) last: Option<(Vec<DVec3>, Vec<[u32; 2]>)>,
    pub(super) stats: CheckerStats,
}

impl<'a> IncrementalChecker<'a> {
    /// The default margin, in mean edge lengths.
    pub const DEFAULT_SKIN: f64 = 0.25;

    /// A checker for the triangles `faces` over `n_vertices` vertices, with the default margin.
    /// Errors (InvalidMesh) when a face index is out of range.
    pub fn new(faces: &'a [[u32; 3]], n_vertices: usize) -> Result<Self> {
        Self::with_skin(faces, n_vertices, Self::DEFAULT_SKIN)
    }

    /// [`IncrementalChecker::new`] with the margin `skin` in mean edge lengths (finite, ≥ 0;
    /// 0 updates whenever a vertex moves). The margin changes only the speed, never the result.
    pub fn with_skin(faces: &'a [[u32; 3]], n_vertices: usize, skin: f64) -> Result<Self> {
        if !(skin.is_finite() && skin >= 0.0) {
            return Err(Error::new(
                ErrorKind::InvalidInput,
                format!("the self-intersection skin must be finite and ≥ 0, got {skin}"),
            ));
        }
        if let Some((f, face)) = faces
            .iter()
            .enumerate()
            .find(|(_, face)| face.iter().any(|&v| v as usize >= n_vertices))
        {
            return Err(Error::new(
                ErrorKind::InvalidMesh,
                format!(
                    "face {f} {face:?} indexes a vertex outside the {n_vertices} vertices of the \
                     mesh"
                ),
            ));
        }
        if faces.len() >= u32::MAX as usize / 3 {
            return Err(Error::new(
                ErrorKind::TooLarge,
                format!(
                    "{} faces are too many for the self-intersection checker",
                    faces.len()
                ),
            ));
        }
        Ok(IncrementalChecker {
            faces,
            n_vertices,
            skin,
            list: None,
            last: None,
            stats: CheckerStats::default(),
        })
    }

    /// The counters so far.
    pub fn stats(&self) -> CheckerStats {
        self.stats
    }

    /// Exactly [`pairs_of`]`(faces, positions)`: the self-intersecting pairs `[f, g]`, f < g,
    /// sorted. Errors (InvalidInput) when `positions` does not have one entry per vertex.
    pub fn pairs(&mut self, positions: &[DVec3]) -> Result<Vec<[u32; 2]>> {
        if positions.len() != self.n_vertices {
            return Err(Error::new(
                ErrorKind::InvalidInput,
                format!(
                    "the self-intersection checker was made for {} vertices, got {} positions",
                    self.n_vertices,
                    positions.len()
                ),
            ));
        }
        self.stats.calls += 1;
        if positions.iter().all(|p| p.is_finite()) {
            let out: Vec<u32> = match &self.list {
                None => Vec::new(),
                Some(l) => (0..self.n_vertices as u32)
                    .into_par_iter()
                    .filter(|&v| !l.boxes[v as usize].contains(positions[v as usize]))
                    .collect(),
            };
            let rebuild = match &self.list {
                None => true,
                Some(l) => {
                    4 * out.len() > self.n_vertices || l.updated_since_build > self.faces.len()
                }
            };
            if rebuild {
                self.rebuild(positions);
            } else if !out.is_empty() {
                self.update(positions, &out);
            }
        } else {
            // No margin is meaningful.
            self.list = None;
        }
        if self.list.is_none() {
            // Non-finite positions, or more candidates than u32 offsets hold: the full test
            // decides.
            self.stats.fallbacks += 1;
            self.last = None;
            self.stats.candidates = 0;
            return Ok(pairs_of(self.faces, positions));
        }
        Ok(self.query(positions))
    }

    /// The triangle of face `f` at `positions`.
    pub(super) fn tri(&self, positions: &[DVec3], f: usize) -> [DVec3; 3] {
        triangle_of(self.faces, positions, f)
    }

    /// Whether face `f` has three distinct indices (else it is never tested).
    pub(super) fn distinct(&self, f: usize) -> bool {
        distinct(self.faces[f])
    }

    /// Calls `visit(g)` for the candidates g of face `f` (with distinct indices) in the tree
    /// of `list`: partners with distinct indices sharing no vertex whose grown boxes overlap
    /// `f`'s, all of them (`all_partners`) or only those with a larger index. The tree keeps the
    /// grown boxes of its last refit, which are those of `list.boxes`.
    pub(super) fn candidates_of(
        &self,
        list: &Skin,
        f: u32,
        all_partners: bool,
        mut visit: impl FnMut(u32),
    ) {
        let face = self.faces[f as usize];
        let q = grown_box(&list.boxes, face);
        list.tree.query_boxes(&q, |g| {
            if g != f && (all_partners || g > f) && !share_vertex(&face, &self.faces[g as usize]) {
                visit(g);
            }
        });
    }

    /// Rebuilds the whole list at `positions` (the new anchor); leaves no list when the
    /// candidates are more than u32 offsets hold.
    pub(super) fn rebuild(&mut self, positions: &[DVec3]) {
        self.stats.rebuilds += 1;
        self.list = None;
        let nf = self.faces.len();
        let margin = self.skin * mean_edge_length(self.faces, positions);
        let margin = if margin.is_finite() { margin } else { 0.0 };
        let boxes: Vec<Box32> = positions.iter().map(|&p| vertex_box(p, margin)).collect();
        let items: Vec<u32> = (0..nf as u32)
            .filter(|&f| self.distinct(f as usize))
            .collect();
        let tree = Bvh::build_boxed(
            |f| grown_box(&boxes, self.faces[f as usize]),
            items,
            LEAF_SIZE,
        );
        let mut list = Skin {
            boxes,
            tree,
            rows: Rows::default(),
            margin,
            updated_since_build: 0,
        };
        // The pairs of the tree's self-join, in parallel over its tasks; a running total stops
        // every task once the list cannot have u32 offsets (then no list is kept, whichever task
        // noticed). Then one array with offsets, each row sorted: the result does not depend on
        // the tasks.
        let total = AtomicU64::new(0);
        let limit = u64::from(u32::MAX);
        let faces = self.faces;
        let tasks = list.tree.pair_tasks(SELF_JOIN_TASKS);
        let parts: Vec<Vec<(u32, u32)>> = tasks
            .par_iter()
            .map(|&task| {
                let mut pairs = Vec::new();
                if total.load(Ordering::Relaxed) > limit {
                    return pairs;
                }
                list.tree.task_pairs(task, |f, g| {
                    if !share_vertex(&faces[f as usize], &faces[g as usize]) {
                        pairs.push((f.min(g), f.max(g)));
                    }
                });
                total.fetch_add(pairs.len() as u64, Ordering::Relaxed);
                pairs
            })
            .collect();
        let total = total.into_inner();
        if total > limit {
            return;
        }
        let mut start = vec![0u32; nf + 1];
        for &(f, _) in parts.iter().flatten() {
            start[f as usize + 1] += 1;
        }
        for f in 0..nf {
            start[f + 1] += start[f];
        }
        let mut items = vec![0u32; total as usize];
        let mut at: Vec<u32> = start[..nf].to_vec();
        for &(f, g) in parts.iter().flatten() {
            items[at[f as usize] as usize] = g;
            at[f as usize] += 1;
        }
        drop((parts, at));
        for f in 0..nf {
            items[start[f] as usize..start[f + 1] as usize].sort_unstable();
        }
        self.stats.candidates = items.len();
        list.rows = Rows { start, items };
        self.list = Some(list);
    }

    /// Moves the vertices `out` (outside their boxes) to `positions`: new anchors and boxes, and
    /// the candidates of every face using one of them.
    pub(super) fn update(&mut self, positions: &[DVec3], out: &[u32]) {
        self.stats.updates += 1;
        let Some(mut list) = self.list.take() else {
            return;
        };
        let m = list.margin;
        let mut is_out = vec![false; self.n_vertices];
        for &v in out {
            let v = v as usize;
            list.boxes[v] = vertex_box(positions[v], m);
            is_out[v] = true;
        }
        let touched: Vec<u32> = (0..self.faces.len() as u32)
            .filter(|&f| {
                let face = self.faces[f as usize];
                distinct(face) && face.iter().any(|&v| is_out[v as usize])
            })
            .collect();
        drop(is_out);
        list.tree
            .refit_items(&touched, |f| grown_box(&list.boxes, self.faces[f as usize]));
        list.updated_since_build += touched.len();
        self.stats.updated_faces += touched.len();
        // In batches: the new rows of the touched faces (all partners g > f), and the pairs
        // (g, f) with an untouched g < f, which belong in g's row. Touched rows are replaced,
        // untouched ones only get insertions: the result does not depend on the batches.
        let is_touched = |g: u32| touched.binary_search(&g).is_ok();
        for batch in touched.chunks(UPDATE_BATCH) {
            type Part = (Vec<u32>, Vec<u32>, Vec<(u32, u32)>);
            let parts: Vec<Part> = batch
                .par_chunks(CHUNK)
                .map(|chunk| {
                    let (mut lens, mut items, mut inserts) =
                        (Vec::with_capacity(chunk.len()), Vec::new(), Vec::new());
                    for &f in chunk {
                        let at = items.len();
                        self.candidates_of(&list, f, true, |g| {
                            if g > f {
                                items.push(g);
                            } else if !is_touched(g) {
                                inserts.push((g, f));
                            }
                        });
                        items[at..].sort_unstable();
                        lens.push((items.len() - at) as u32);
                    }
                    (lens, items, inserts)
                })
                .collect();
            let n_items: usize = parts.iter().map(|p| p.1.len()).sum();
            let n_inserts: usize = parts.iter().map(|p| p.2.len()).sum();
            if list.rows.len() + n_items + n_inserts > u32::MAX as usize {
                // The offsets would overflow: no list, the full test decides.
                return;
            }
            let mut new = Rows {
                start: Vec::with_capacity(batch.len() + 1),
                items: Vec::with_capacity(n_items),
            };
            new.start.push(0);
            let mut inserts = Vec::with_capacity(n_inserts);
            for (lens, items, ins) in parts {
                for l in lens {
                    new.start.push(new.start.last().copied().unwrap_or(0) + l);
                }
                new.items.extend_from_slice(&items);
                inserts.extend_from_slice(&ins);
            }
            inserts.sort_unstable();
            inserts.dedup();
            list.rows.splice(batch, &new, &inserts);
        }
        self.stats.candidates = list.rows.len();
        self.list = Some(list);
    }

    /// The pairs at `positions`, every vertex inside its box.
    pub(super) fn query(&mut self, positions: &[DVec3]) -> Vec<[u32; 2]> {
        let Some(list) = self.list.as_ref() else {
            return Vec::new();
        };
        let faces = self.faces;
        let nf = faces.len();
        // Faces with a corner that moved (bitwise) since the last call; a pair of unmoved faces
        // keeps its answer.
        let changed: Vec<bool> = match &self.last {
            None => vec![true; nf],
            Some((prev, _)) => {
                let moved: Vec<bool> = positions
                    .par_iter()
                    .zip(prev)
                    .map(|(p, q)| p.to_array().map(f64::to_bits) != q.to_array().map(f64::to_bits))
                    .collect();
                faces
                    .par_iter()
                    .map(|f| f.iter().any(|&v| moved[v as usize]))
                    .collect()
            }
        };
        // Every face's box over its corners rounded to nearest `f32` (24 bytes a face, for the
        // call): rounding is monotone, so boxes that overlap still do once their bounds are
        // rounded, and the rounded boxes are a conservative filter before the exact one.
        let rounded: Vec<Box32> = faces
            .par_iter()
            .map(|face| {
                let [a, b, c] = face.map(|v| positions[v as usize].to_array().map(|x| x as f32));
                Box32 {
                    lo: [0, 1, 2].map(|k| a[k].min(b[k]).min(c[k])),
                    hi: [0, 1, 2].map(|k| a[k].max(b[k]).max(c[k])),
                }
            })
            .collect();
        // Whether a face is tested, as in `pairs_of`; computed when first needed.
        // 0: not known yet, 1: tested, 2: not (racing threads store the same value).
        let ok: Vec<AtomicU8> = (0..nf).map(|_| AtomicU8::new(0)).collect();
        let is_ok = |f: usize| match ok[f].load(Ordering::Relaxed) {
            0 => {
                let t = testable(faces[f], &self.tri(positions, f));
                ok[f].store(if t { 1 } else { 2 }, Ordering::Relaxed);
                t
            }
            k => k == 1,
        };
        let parts: Vec<(Vec<[u32; 2]>, usize)> = (0..nf.div_ceil(CHUNK))
            .into_par_iter()
            .map(|c| {
                let (mut hits, mut narrow) = (Vec::new(), 0usize);
                for fi in c * CHUNK..((c + 1) * CHUNK).min(nf) {
                    let (cf, b1) = (changed[fi], rounded[fi]);
                    for &g in list.rows.row(fi) {
                        let gi = g as usize;
                        if !(cf || changed[gi]) || !b1.overlaps(&rounded[gi]) {
                            continue;
                        }
                        let (t1, t2) = (self.tri(positions, fi), self.tri(positions, gi));
                        if Aabb::of(&t1).overlaps(&Aabb::of(&t2)) && is_ok(fi) && is_ok(gi) {
                            narrow += 1;
                            if triangles_intersect(&t1, &t2) {
                                hits.push([fi as u32, g]);
                            }
                        }
                    }
                }
                (hits, narrow)
            })
            .collect();
        let mut hits = Vec::new();
        for (h, narrow) in parts {
            hits.extend_from_slice(&h);
            self.stats.narrow_tests += narrow;
        }
        if let Some((_, prev_hits)) = &self.last {
            let kept = prev_hits
                .iter()
                .filter(|[f, g]| !changed[*f as usize] && !changed[*g as usize]);
            if kept.clone().next().is_some() {
                hits.extend(kept);
                hits.sort_unstable();
            }
        }
        // The buffers of the last call are reused (no second copy of the positions).
        match &mut self.last {
            Some((prev, prev_hits)) => {
                prev.copy_from_slice(positions);
                prev_hits.clone_from(&hits);
            }
            None => self.last = Some((positions.to_vec(), hits.clone())),
        }
        hits
    }
}

/// The mean length of the faces' edges (each interior edge counted once per face); 0 without
/// faces.
pub(super) fn mean_edge_length(faces: &[[u32; 3]], positions: &[DVec3]) -> f64 {
    if faces.is_empty() {
        return 0.0;
    }
    let sum: f64 = faces
        .iter()
        .map(|&[a, b, c]| {
            let (a, b, c) = (
                positions[a as usize],
                positions[b as usize],
                positions[c as usize],
            );
            a.distance(b) + b.distance(c) + c.distance(a)
        })
        .sum();
    sum / (3 * faces.len()) as f64
}
