//! The bounding-volume tree of the mesh's geometric queries: a median-split tree over items
//! (faces) with single-precision boxes rounded outward, built once over a set of items and
//! refitted when the boxes move (same structure, every box recomputed bottom-up). It answers two
//! queries: the items whose box overlaps a query box ([`Bvh::query_boxes`], the
//! self-intersection test and its incremental checker; the tree keeps the items' boxes in leaf
//! order and compares them exactly) and the items of the leaves whose box a segment meets
//! ([`Bvh::segment_query`], the fit's segment–mesh guard, a superset it tests exactly). Because
//! the boxes contain the items' exact boxes, the queries never miss an item whose exact box meets
//! the query.

// Index loops over parallel arrays (axes, nodes) read clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

use glam::DVec3;

/// The next `f32` above `x` (`x` itself for +∞ and NaN); `f32::next_up` needs Rust 1.86.
pub(crate) fn f32_up(x: f32) -> f32 {
    if x.is_nan() || x == f32::INFINITY {
        x
    } else if x == 0.0 {
        f32::from_bits(1)
    } else if x > 0.0 {
        f32::from_bits(x.to_bits() + 1)
    } else {
        f32::from_bits(x.to_bits() - 1)
    }
}

/// The largest `f32` ≤ `x` (−∞ for NaN: a bound that excludes nothing).
pub(crate) fn f32_down_of(x: f64) -> f32 {
    if x.is_nan() {
        return f32::NEG_INFINITY;
    }
    let y = x as f32;
    if f64::from(y) > x {
        -f32_up(-y)
    } else {
        y
    }
}

/// The smallest `f32` ≥ `x` (+∞ for NaN).
pub(crate) fn f32_up_of(x: f64) -> f32 {
    -f32_down_of(-x)
}

/// A closed box with single-precision bounds; built from double-precision ones by rounding
/// outward, so it contains them (overlap tests on such boxes are conservative).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Box32 {
    pub(crate) lo: [f32; 3],
    pub(crate) hi: [f32; 3],
}

impl Box32 {
    /// The smallest box with `f32` bounds containing `[lo, hi]` (a NaN bound becomes infinite).
    pub(crate) fn outward(lo: DVec3, hi: DVec3) -> Box32 {
        Box32 {
            lo: lo.to_array().map(f32_down_of),
            hi: hi.to_array().map(f32_up_of),
        }
    }

    /// The smallest such box containing the points `ps` (rounding is monotone, so this is
    /// also the union of the points' boxes).
    pub(crate) fn around(ps: &[DVec3]) -> Box32 {
        let (lo, hi) = ps.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        );
        Box32::outward(lo, hi)
    }

    pub(crate) fn union(self, o: Box32) -> Box32 {
        Box32 {
            lo: [0, 1, 2].map(|k| self.lo[k].min(o.lo[k])),
            hi: [0, 1, 2].map(|k| self.hi[k].max(o.hi[k])),
        }
    }

    /// Closed boxes overlap (touching counts), compared exactly.
    #[inline]
    pub(crate) fn overlaps(&self, o: &Box32) -> bool {
        (self.lo[0] <= o.hi[0])
            & (o.lo[0] <= self.hi[0])
            & (self.lo[1] <= o.hi[1])
            & (o.lo[1] <= self.hi[1])
            & (self.lo[2] <= o.hi[2])
            & (o.lo[2] <= self.hi[2])
    }

    /// `p` lies in the closed box, compared exactly (in double precision).
    pub(crate) fn contains(&self, p: DVec3) -> bool {
        (0..3).all(|k| f64::from(self.lo[k]) <= p[k] && p[k] <= f64::from(self.hi[k]))
    }

    /// Twice the centre (a split key; may overflow to ±∞ or be NaN, compared by `total_cmp`).
    fn centre2(&self) -> [f32; 3] {
        [0, 1, 2].map(|k| self.lo[k] + self.hi[k])
    }

    /// Whether the segment a + s·d, s ∈ [0, 1], meets the box (`inv` = 1/d per axis; a slab
    /// test in double precision).
    #[inline]
    fn meets_segment(&self, a: DVec3, inv: DVec3) -> bool {
        let mut t0 = 0.0f64;
        let mut t1 = 1.0f64;
        for k in 0..3 {
            let (lo, hi) = (f64::from(self.lo[k]), f64::from(self.hi[k]));
            let (o, i) = (a[k], inv[k]);
            if i.is_infinite() {
                if o < lo || o > hi {
                    return false;
                }
                continue;
            }
            let (mut ta, mut tb) = ((lo - o) * i, (hi - o) * i);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return false;
            }
        }
        true
    }
}

/// Marks a leaf in [`Node::a`].
const LEAF: u32 = 1 << 31;

/// A node of the tree (32 bytes): a leaf (`a` = [`LEAF`] | start, `b` = end: the items
/// `order[start..end]`) or an inner node (its left child is the next node, `a` its right child).
#[derive(Debug, Clone, Copy)]
struct Node {
    bbox: Box32,
    a: u32,
    b: u32,
}

/// A bounding-volume tree over items `u32` (fewer than 2^31) with boxes given by the caller at
/// build and refit. It holds its nodes (32 bytes per leaf of up to `leaf_size` items, and as
/// many inner nodes less one) and the items in leaf order (4 bytes each); a tree made by
/// [`Bvh::build_boxed`] also keeps the items' boxes in leaf order (24 bytes each), so that
/// [`Bvh::query_boxes`] tests them in the leaves' scan instead of the caller recomputing them.
#[derive(Debug, Clone)]
pub(crate) struct Bvh {
    /// In pre-order: children come after their parent.
    nodes: Vec<Node>,
    /// The items, permuted so each leaf covers a contiguous range.
    order: Vec<u32>,
    /// [`Bvh::build_boxed`]: the box of `order[k]` at `boxes[k]`; else empty.
    boxes: Vec<Box32>,
    /// [`Bvh::build_boxed`]: where each item is in `order` (indexed by item); else empty.
    slot: Vec<u32>,
}

/// The number of nodes of a tree over `n` > 0 items with at most `leaf_size` per leaf (the
/// splits depend only on the sizes).
pub(crate) fn node_count(n: usize, leaf_size: usize) -> usize {
    if n <= leaf_size {
        1
    } else {
        1 + node_count(n / 2, leaf_size) + node_count(n - n / 2, leaf_size)
    }
}

impl Bvh {
    /// The tree over `items` whose boxes are `box_of(item)`, with at most `leaf_size` (≥ 1)
    /// items per leaf: every range of more items is split at the median of the boxes' centres
    /// along the widest axis of those centres (ties by item index).
    pub(crate) fn build(box_of: impl Fn(u32) -> Box32, items: Vec<u32>, leaf_size: usize) -> Bvh {
        let n = items.len();
        let leaf_size = leaf_size.max(1);
        let mut tree = Bvh {
            nodes: Vec::with_capacity(if n == 0 { 0 } else { node_count(n, leaf_size) }),
            order: items,
            boxes: Vec::new(),
            slot: Vec::new(),
        };
        if n > 0 {
            // The split key of every item, indexed by item.
            let top = tree.order.iter().max().map_or(0, |&m| m as usize + 1);
            let mut centres = vec![[0f32; 3]; top];
            for &f in &tree.order {
                centres[f as usize] = box_of(f).centre2();
            }
            tree.build_range(&box_of, &centres, leaf_size, 0, n);
            debug_assert_eq!(tree.nodes.len(), tree.nodes.capacity());
        }
        tree
    }

    /// [`Bvh::build`], keeping the items' boxes in leaf order for [`Bvh::query_boxes`] (the same
    /// tree: same splits, same node boxes).
    pub(crate) fn build_boxed(
        box_of: impl Fn(u32) -> Box32,
        items: Vec<u32>,
        leaf_size: usize,
    ) -> Bvh {
        let mut tree = Bvh::build(&box_of, items, leaf_size);
        tree.boxes = tree.order.iter().map(|&f| box_of(f)).collect();
        let top = tree.order.iter().max().map_or(0, |&m| m as usize + 1);
        tree.slot = vec![u32::MAX; top];
        for (k, &f) in tree.order.iter().enumerate() {
            tree.slot[f as usize] = k as u32;
        }
        tree
    }

    fn build_range(
        &mut self,
        box_of: &impl Fn(u32) -> Box32,
        centres: &[[f32; 3]],
        leaf_size: usize,
        start: usize,
        end: usize,
    ) -> u32 {
        let id = self.nodes.len() as u32;
        let slice = &mut self.order[start..end];
        if end - start <= leaf_size {
            let bbox = slice
                .iter()
                .map(|&f| box_of(f))
                .reduce(Box32::union)
                .expect("non-empty range");
            self.nodes.push(Node {
                bbox,
                a: LEAF | start as u32,
                b: end as u32,
            });
            return id;
        }
        // Split at the median centre along the widest axis of the centres.
        let centre = |f: u32| centres[f as usize];
        let (clo, chi) = slice.iter().fold(
            ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]),
            |(lo, hi), &f| {
                let c = centre(f);
                (
                    [0, 1, 2].map(|k| lo[k].min(c[k])),
                    [0, 1, 2].map(|k| hi[k].max(c[k])),
                )
            },
        );
        let ext = [0, 1, 2].map(|k| chi[k] - clo[k]);
        let axis = if ext[0] >= ext[1] && ext[0] >= ext[2] {
            0
        } else if ext[1] >= ext[2] {
            1
        } else {
            2
        };
        let mid = slice.len() / 2;
        slice.select_nth_unstable_by(mid, |&a, &b| {
            centre(a)[axis].total_cmp(&centre(b)[axis]).then(a.cmp(&b))
        });
        // Placeholder replaced once the children exist.
        self.nodes.push(Node {
            bbox: Box32 {
                lo: [0.0; 3],
                hi: [0.0; 3],
            },
            a: 0,
            b: 0,
        });
        let left = self.build_range(box_of, centres, leaf_size, start, start + mid);
        debug_assert_eq!(left, id + 1);
        let right = self.build_range(box_of, centres, leaf_size, start + mid, end);
        let bbox = self.nodes[left as usize]
            .bbox
            .union(self.nodes[right as usize].bbox);
        self.nodes[id as usize] = Node {
            bbox,
            a: right,
            b: 0,
        };
        id
    }

    /// The number of nodes.
    #[cfg(test)]
    pub(crate) fn n_nodes(&self) -> usize {
        self.nodes.len()
    }

    /// The number of items.
    pub(crate) fn n_items(&self) -> usize {
        self.order.len()
    }

    /// Recomputes every node's box from the items' boxes `box_of` (same structure): the tree
    /// stays exact for queries, only looser when the boxes moved a lot.
    pub(crate) fn refit(&mut self, box_of: impl Fn(u32) -> Box32) {
        let boxed = !self.boxes.is_empty();
        for n in (0..self.nodes.len()).rev() {
            let Node { a, b, .. } = self.nodes[n];
            let bbox = if a & LEAF != 0 {
                let range = (a & !LEAF) as usize..b as usize;
                if boxed {
                    for k in range.clone() {
                        self.boxes[k] = box_of(self.order[k]);
                    }
                    self.boxes[range]
                        .iter()
                        .copied()
                        .reduce(Box32::union)
                        .expect("non-empty leaf")
                } else {
                    self.order[range]
                        .iter()
                        .map(|&f| box_of(f))
                        .reduce(Box32::union)
                        .expect("non-empty leaf")
                }
            } else {
                self.nodes[n + 1].bbox.union(self.nodes[a as usize].bbox)
            };
            self.nodes[n].bbox = bbox;
        }
    }

    /// The refit of a tree made by [`Bvh::build_boxed`] when only the boxes of `items` (any
    /// order) changed: their kept boxes become `box_of(item)`, then every node's box is
    /// recomputed from the kept ones. Items not in the tree are ignored.
    pub(crate) fn refit_items(&mut self, items: &[u32], box_of: impl Fn(u32) -> Box32) {
        debug_assert!(!self.boxes.is_empty(), "refit_items needs a boxed tree");
        for &f in items {
            if let Some(&k) = self.slot.get(f as usize).filter(|&&k| k != u32::MAX) {
                self.boxes[k as usize] = box_of(f);
            }
        }
        for n in (0..self.nodes.len()).rev() {
            let Node { a, b, .. } = self.nodes[n];
            self.nodes[n].bbox = if a & LEAF != 0 {
                self.boxes[(a & !LEAF) as usize..b as usize]
                    .iter()
                    .copied()
                    .reduce(Box32::union)
                    .expect("non-empty leaf")
            } else {
                self.nodes[n + 1].bbox.union(self.nodes[a as usize].bbox)
            };
        }
    }

    /// Calls `visit` for exactly the items whose box (as kept by [`Bvh::build_boxed`] and the
    /// last refit) overlaps `q`, compared exactly, in the order of the traversal. A tree built
    /// without boxes visits nothing.
    pub(crate) fn query_boxes(&self, q: &Box32, mut visit: impl FnMut(u32)) {
        if self.boxes.is_empty() || !self.nodes[0].bbox.overlaps(q) {
            return;
        }
        // Median splits halve every range, so the depth is at most 33 for u32 items; a node is
        // pushed only when its box overlaps `q`.
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let id = stack[sp] as usize;
            let Node { a, b, .. } = self.nodes[id];
            if a & LEAF != 0 {
                let range = (a & !LEAF) as usize..b as usize;
                for (&f, bx) in self.order[range.clone()].iter().zip(&self.boxes[range]) {
                    if bx.overlaps(q) {
                        visit(f);
                    }
                }
            } else {
                for child in [a, id as u32 + 1] {
                    if self.nodes[child as usize].bbox.overlaps(q) {
                        stack[sp] = child;
                        sp += 1;
                    }
                }
            }
        }
    }

    /// The children of inner node `n` (left, right).
    fn children(&self, n: u32) -> (u32, u32) {
        (n + 1, self.nodes[n as usize].a)
    }

    fn is_leaf(&self, n: u32) -> bool {
        self.nodes[n as usize].a & LEAF != 0
    }

    /// The kept boxes of leaf `n`'s items, with the items.
    fn leaf_items(&self, n: u32) -> (&[u32], &[Box32]) {
        let Node { a, b, .. } = self.nodes[n as usize];
        let range = (a & !LEAF) as usize..b as usize;
        (&self.order[range.clone()], &self.boxes[range])
    }

    /// The subproblems a self-join task (`a`, `b`) splits into (it is not a pair of leaves or
    /// a leaf with itself): for a = b the pairs within each child and, if their boxes overlap,
    /// between the two; else the pairs between `b` (or `a`) and each child of the other whose
    /// box overlaps it (the node with the longer box is split, a leaf never).
    fn split_task(&self, (a, b): (u32, u32), mut push: impl FnMut((u32, u32))) {
        let bbox = |n: u32| self.nodes[n as usize].bbox;
        if a == b {
            let (l, r) = self.children(a);
            push((l, l));
            push((r, r));
            if bbox(l).overlaps(&bbox(r)) {
                push((l, r));
            }
            return;
        }
        let extent = |n: u32| {
            let bx = bbox(n);
            (0..3).map(|k| bx.hi[k] - bx.lo[k]).fold(0.0f32, f32::max)
        };
        let split_a = !self.is_leaf(a) && (self.is_leaf(b) || extent(a) >= extent(b));
        let (x, other) = if split_a { (a, b) } else { (b, a) };
        let (l, r) = self.children(x);
        for c in [l, r] {
            if bbox(c).overlaps(&bbox(other)) {
                push((c, other));
            }
        }
    }

    /// Whether task (`a`, `b`) is answered by testing items (a leaf with itself or two leaves).
    fn is_leaf_task(&self, (a, b): (u32, u32)) -> bool {
        self.is_leaf(a) && self.is_leaf(b)
    }

    /// Tasks of the self-join of a tree made by [`Bvh::build_boxed`]: node pairs (a, b), a = b
    /// for the pairs within one subtree, split breadth-first until there are at least `min` of
    /// them (or only pairs of leaves are left). Every unordered pair of items whose boxes overlap
    /// belongs to exactly one task ([`Bvh::task_pairs`]).
    pub(crate) fn pair_tasks(&self, min: usize) -> Vec<(u32, u32)> {
        if self.boxes.is_empty() {
            return Vec::new();
        }
        let mut tasks = vec![(0u32, 0u32)];
        while tasks.len() < min && tasks.iter().any(|&t| !self.is_leaf_task(t)) {
            let mut next = Vec::with_capacity(3 * tasks.len());
            for t in tasks {
                if self.is_leaf_task(t) {
                    next.push(t);
                } else {
                    self.split_task(t, |u| next.push(u));
                }
            }
            tasks = next;
        }
        tasks
    }

    /// Calls `visit(f, g)` once for every unordered pair of items of task `task`
    /// ([`Bvh::pair_tasks`]) whose kept boxes overlap, compared exactly: both in the subtree
    /// for a task (a, a), one in each subtree otherwise. The order of the calls is that of the
    /// traversal.
    pub(crate) fn task_pairs(&self, task: (u32, u32), mut visit: impl FnMut(u32, u32)) {
        let mut stack = vec![task];
        while let Some(t) = stack.pop() {
            if !self.is_leaf_task(t) {
                self.split_task(t, |u| stack.push(u));
                continue;
            }
            let (items_a, boxes_a) = self.leaf_items(t.0);
            if t.0 == t.1 {
                for i in 0..items_a.len() {
                    for j in i + 1..items_a.len() {
                        if boxes_a[i].overlaps(&boxes_a[j]) {
                            visit(items_a[i], items_a[j]);
                        }
                    }
                }
            } else {
                let (items_b, boxes_b) = self.leaf_items(t.1);
                for (&f, bf) in items_a.iter().zip(boxes_a) {
                    for (&g, bg) in items_b.iter().zip(boxes_b) {
                        if bf.overlaps(bg) {
                            visit(f, g);
                        }
                    }
                }
            }
        }
    }

    /// Calls `visit` for the items of the leaves whose box the closed segment `a`–`b` meets,
    /// until a call returns true; returns whether one did (a first-hit test: which item stops
    /// it depends on the traversal, the answer does not).
    pub(crate) fn segment_query(
        &self,
        a: DVec3,
        b: DVec3,
        mut visit: impl FnMut(u32) -> bool,
    ) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        let d = b - a;
        let inv = DVec3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
        let meets = |id: u32| self.nodes[id as usize].bbox.meets_segment(a, inv);
        if !meets(0) {
            return false;
        }
        // Depth-first, testing both children's boxes before descending, so only nodes whose box
        // the segment meets are visited (depth ≤ 33 as above).
        let mut stack = [0u32; 64];
        let mut top = 0usize;
        let mut id = 0u32;
        loop {
            let Node { a: na, b: nb, .. } = self.nodes[id as usize];
            if na & LEAF != 0 {
                for &f in &self.order[(na & !LEAF) as usize..nb as usize] {
                    if visit(f) {
                        return true;
                    }
                }
            } else {
                let (left, right) = (id + 1, na);
                match (meets(left), meets(right)) {
                    (true, true) => {
                        stack[top] = right;
                        top += 1;
                        id = left;
                        continue;
                    }
                    (true, false) => {
                        id = left;
                        continue;
                    }
                    (false, true) => {
                        id = right;
                        continue;
                    }
                    (false, false) => {}
                }
            }
            if top == 0 {
                return false;
            }
            top -= 1;
            id = stack[top];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Boxes of random-ish small cubes along a curve, and their item ids.
    fn cubes(n: u32) -> Vec<Box32> {
        (0..n)
            .map(|i| {
                let t = f64::from(i);
                let c = DVec3::new((t * 0.37).sin() * 9.0, (t * 0.71).cos() * 9.0, t * 0.01);
                Box32::outward(c - 0.3, c + 0.3 * (1.0 + (t * 1.7).sin().abs()))
            })
            .collect()
    }

    #[test]
    fn node_count_matches_the_built_tree() {
        for leaf in [1usize, 8, 16] {
            for n in [1u32, 7, 8, 9, 16, 17, 100, 1000, 4097] {
                let b = cubes(n);
                let t = Bvh::build(|f| b[f as usize], (0..n).collect(), leaf);
                assert_eq!(t.n_nodes(), node_count(n as usize, leaf), "{n} / {leaf}");
                assert_eq!(t.nodes.capacity(), t.nodes.len());
                assert_eq!(t.n_items(), n as usize);
            }
        }
        let t = Bvh::build(|_| unreachable!("no items"), Vec::new(), 8);
        assert_eq!(t.n_nodes(), 0);
        assert!(!t.segment_query(DVec3::ZERO, DVec3::ONE, |_| true));
    }

    #[test]
    fn box_queries_find_exactly_the_overlapping_items_before_and_after_refit() {
        let n = 600u32;
        let mut any = 0;
        let mut b = cubes(n);
        // A subset of the items, as the self-intersection test builds it.
        let items: Vec<u32> = (0..n).filter(|i| i % 7 != 3).collect();
        let mut t = Bvh::build_boxed(|f| b[f as usize], items.clone(), 16);
        // Without kept boxes the tree answers no box query.
        let bare = Bvh::build(|f| b[f as usize], items.clone(), 16);
        let mut none = 0;
        bare.query_boxes(&b[items[0] as usize], |_| none += 1);
        assert_eq!(none, 0);
        for round in 0..3 {
            for (qi, q) in cubes(50).iter().enumerate() {
                let q = Box32::outward(
                    DVec3::from_array(q.lo.map(f64::from)) * 0.9,
                    DVec3::from_array(q.hi.map(f64::from)) * 1.1 + qi as f64 * 0.01,
                );
                let mut got = Vec::new();
                t.query_boxes(&q, |f| got.push(f));
                got.sort_unstable();
                let mut unique = got.clone();
                unique.dedup();
                assert_eq!(unique, got, "an item is visited once");
                // Exactly the items whose (refitted) box overlaps the query.
                let want: Vec<u32> = items
                    .iter()
                    .copied()
                    .filter(|&f| b[f as usize].overlaps(&q))
                    .collect();
                assert_eq!(got, want, "round {round}, query {qi}");
                any += want.len();
            }
            if round == 0 {
                // Move every box (a shear) and refit.
                for x in &mut b {
                    let lo = DVec3::from_array(x.lo.map(f64::from));
                    let hi = DVec3::from_array(x.hi.map(f64::from));
                    let s = DVec3::new(0.0, 0.3 * lo.x, 0.0);
                    *x = Box32::outward(lo + s, hi + s + 0.1);
                }
                t.refit(|f| b[f as usize]);
            } else {
                // Only some boxes move: refitting those equals refitting all.
                let moved: Vec<u32> = items.iter().copied().filter(|f| f % 3 == round).collect();
                for &f in &moved {
                    let x = &mut b[f as usize];
                    *x = Box32::outward(
                        DVec3::from_array(x.lo.map(f64::from)) - 0.2,
                        DVec3::from_array(x.hi.map(f64::from)) + 0.4,
                    );
                }
                let mut all = t.clone();
                all.refit(|f| b[f as usize]);
                t.refit_items(&moved, |f| b[f as usize]);
                assert_eq!(t.boxes, all.boxes);
                assert!(t
                    .nodes
                    .iter()
                    .zip(&all.nodes)
                    .all(|(x, y)| x.bbox == y.bbox));
            }
        }
        assert!(any > 100, "{any}");
    }

    #[test]
    fn the_self_join_finds_every_overlapping_pair_once() {
        for (n, leaf) in [(1u32, 16usize), (2, 1), (17, 4), (600, 16), (1000, 8)] {
            let b = cubes(n);
            let items: Vec<u32> = (0..n).filter(|i| i % 11 != 5).collect();
            let t = Bvh::build_boxed(|f| b[f as usize], items.clone(), leaf);
            let mut want = Vec::new();
            for (k, &f) in items.iter().enumerate() {
                for &g in &items[k + 1..] {
                    if b[f as usize].overlaps(&b[g as usize]) {
                        want.push((f, g));
                    }
                }
            }
            for min in [1, 7, 64] {
                let tasks = t.pair_tasks(min);
                let mut got = Vec::new();
                for &task in &tasks {
                    t.task_pairs(task, |f, g| got.push((f.min(g), f.max(g))));
                }
                got.sort_unstable();
                assert_eq!(got, want, "{n} items, leaf {leaf}, {} tasks", tasks.len());
            }
        }
        // Without kept boxes: no tasks.
        let b = cubes(40);
        assert!(Bvh::build(|f| b[f as usize], (0..40).collect(), 4)
            .pair_tasks(8)
            .is_empty());
    }

    #[test]
    fn segment_query_meets_the_boxes_it_should() {
        let n = 300u32;
        let b = cubes(n);
        let t = Bvh::build(|f| b[f as usize], (0..n).collect(), 8);
        let mut any = 0;
        for i in 0..200 {
            let s = f64::from(i);
            let a = DVec3::new((s * 0.3).cos() * 12.0, (s * 0.5).sin() * 12.0, 1.0);
            let e = -a * 0.5 + DVec3::new(0.0, 0.0, (s * 0.1).sin() * 2.0);
            let mut seen = Vec::new();
            assert!(!t.segment_query(a, e, |f| {
                seen.push(f);
                false
            }));
            // Every box the segment meets (by the same slab test) belongs to a visited leaf.
            let d = e - a;
            let inv = DVec3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
            for f in 0..n {
                if b[f as usize].meets_segment(a, inv) {
                    any += 1;
                    assert!(seen.contains(&f), "segment {i} missed item {f}");
                    // Stopping at that item reports a hit.
                    assert!(t.segment_query(a, e, |g| g == f));
                }
            }
        }
        assert!(any > 50, "{any}");
        // An axis-parallel segment (infinite inverse components) and a point.
        let c = DVec3::from_array(b[5].lo.map(f64::from)) + 0.01;
        assert!(t.segment_query(c - DVec3::X * 50.0, c + DVec3::X * 50.0, |f| f == 5));
        assert!(t.segment_query(c, c, |f| f == 5));
    }

    #[test]
    fn outward_f32_bounds_contain_the_f64_ones() {
        let xs = [
            0.1,
            -0.1,
            1.0 / 3.0,
            16_777_217.0, // 2^24 + 1
            1e300,
            -1e300,
            1e-50,
            -1e-50,
            0.0,
            -0.0,
            f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1.5,
        ];
        for x in xs {
            let (lo, hi) = (f32_down_of(x), f32_up_of(x));
            assert!(
                f64::from(lo) <= x && x <= f64::from(hi),
                "{x}: [{lo}, {hi}]"
            );
            // The tightest such bounds.
            if x.is_finite() {
                assert!(f64::from(f32_up(lo)) > x || f64::from(lo) == x, "{x}");
                assert!(f64::from(-f32_up(-hi)) < x || f64::from(hi) == x, "{x}");
            }
            if f64::from(x as f32) == x {
                assert!(lo == hi && f64::from(lo) == x, "{x} is representable");
            }
        }
        assert_eq!(f32_down_of(f64::NAN), f32::NEG_INFINITY);
        assert_eq!(f32_up_of(f64::NAN), f32::INFINITY);
        let p = DVec3::new(0.1, -1.0 / 3.0, 16_777_217.0);
        let b = Box32::outward(p, p);
        assert!(b.contains(p));
        assert!(b.lo.iter().zip(&b.hi).all(|(l, h)| l < h));
        assert_eq!(
            Box32::around(&[p, -p]),
            Box32::outward(p.min(-p), p.max(-p))
        );
        // Boxes that touch exactly at an unrepresentable coordinate still overlap.
        let third = 1.0 / 3.0;
        let a = Box32::outward(DVec3::ZERO, DVec3::splat(third));
        let c = Box32::outward(DVec3::splat(third), DVec3::ONE);
        assert!(a.overlaps(&c) && c.overlaps(&a));
    }
}
