//! Broad phase: a median-split bounding-box tree over the faces with single-precision boxes
//! (rounded outward), queried once per face in parallel.

use glam::DVec3;

/// Most items in a leaf of the tree (a range is split while it has more). 4, 8 and 16 query at
/// the same speed at 20k vertices; 16 has the fewest nodes (at most F / 4).
pub(super) const LEAF_SIZE: usize = 16;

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

/// The next `f32` above `x` (`x` itself for +∞ and NaN); `f32::next_up` needs Rust 1.86.
pub(super) fn f32_up(x: f32) -> f32 {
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
pub(super) struct Box32 {
    pub(super) lo: [f32; 3],
    pub(super) hi: [f32; 3],
}

impl Box32 {
    /// The smallest box with `f32` bounds containing `[lo, hi]` (a NaN bound becomes infinite).
    pub(super) fn outward(lo: DVec3, hi: DVec3) -> Box32 {
        Box32 {
            lo: lo.to_array().map(f32_down_of),
            hi: hi.to_array().map(f32_up_of),
        }
    }
    pub(super) fn union(self, o: Box32) -> Box32 {
        Box32 {
            lo: [0, 1, 2].map(|k| self.lo[k].min(o.lo[k])),
            hi: [0, 1, 2].map(|k| self.hi[k].max(o.hi[k])),
        }
    }
    /// Closed boxes overlap (touching counts), compared exactly.
    #[inline]
    pub(super) fn overlaps(&self, o: &Box32) -> bool {
        (self.lo[0] <= o.hi[0])
            & (o.lo[0] <= self.hi[0])
            & (self.lo[1] <= o.hi[1])
            & (o.lo[1] <= self.hi[1])
            & (self.lo[2] <= o.hi[2])
            & (o.lo[2] <= self.hi[2])
    }
    /// `p` lies in the closed box, compared exactly (in double precision).
    pub(super) fn contains(&self, p: DVec3) -> bool {
        (0..3).all(|k| f64::from(self.lo[k]) <= p[k] && p[k] <= f64::from(self.hi[k]))
    }
    /// Twice the centre (a split key; may overflow to ±∞ or be NaN, compared by `total_cmp`).
    pub(super) fn centre2(&self) -> [f32; 3] {
        [0, 1, 2].map(|k| self.lo[k] + self.hi[k])
    }
}

/// Marks a leaf in [`Node::a`].
pub(super) const LEAF: u32 = 1 << 31;

/// A node of the tree (32 bytes): a leaf (`a` = [`LEAF`] | start, `b` = end: the items
/// `order[start..end]`) or an inner node (its left child is the next node, `a` its right child).
#[derive(Debug, Clone, Copy)]
pub(super) struct Node {
    pub(super) bbox: Box32,
    pub(super) a: u32,
    pub(super) b: u32,
}

#[derive(Debug, Clone)]
pub(super) struct Tree {
    /// In pre-order: children come after their parent.
    pub(super) nodes: Vec<Node>,
    /// The items, permuted so each leaf covers a contiguous range.
    pub(super) order: Vec<u32>,
}

/// The number of nodes of a tree over `n` > 0 items (the splits depend only on the sizes).
pub(super) fn node_count(n: usize) -> usize {
    if n <= LEAF_SIZE {
        1
    } else {
        1 + node_count(n / 2) + node_count(n - n / 2)
    }
}

impl Tree {
    /// The tree over `items` (< 2^31 of them), whose boxes are `box_of(item)`.
    pub(super) fn build(box_of: impl Fn(u32) -> Box32, items: Vec<u32>) -> Tree {
        let n = items.len();
        let mut tree = Tree {
            nodes: Vec::with_capacity(if n == 0 { 0 } else { node_count(n) }),
            order: items,
        };
        if n > 0 {
            // The split key of every item, indexed by item.
            let top = tree.order.iter().max().map_or(0, |&m| m as usize + 1);
            let mut centres = vec![[0f32; 3]; top];
            for &f in &tree.order {
                centres[f as usize] = box_of(f).centre2();
            }
            tree.build_range(&box_of, &centres, 0, n);
            debug_assert_eq!(tree.nodes.len(), tree.nodes.capacity());
        }
        tree
    }

    pub(super) fn build_range(
        &mut self,
        box_of: &impl Fn(u32) -> Box32,
        centres: &[[f32; 3]],
        start: usize,
        end: usize,
    ) -> u32 {
        let id = self.nodes.len() as u32;
        let slice = &mut self.order[start..end];
        if end - start <= LEAF_SIZE {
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
        // Split at the median centroid along the widest axis of the centroids.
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
        let left = self.build_range(box_of, centres, start, start + mid);
        debug_assert_eq!(left, id + 1);
        let right = self.build_range(box_of, centres, start + mid, end);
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

    /// Recomputes every node's box from the items' boxes `box_of` (same structure): the tree
    /// stays exact for queries, only looser when the boxes moved a lot.
    pub(super) fn refit(&mut self, box_of: impl Fn(u32) -> Box32) {
        for n in (0..self.nodes.len()).rev() {
            let Node { a, b, .. } = self.nodes[n];
            let bbox = if a & LEAF != 0 {
                self.order[(a & !LEAF) as usize..b as usize]
                    .iter()
                    .map(|&f| box_of(f))
                    .reduce(Box32::union)
                    .expect("non-empty leaf")
            } else {
                self.nodes[n + 1].bbox.union(self.nodes[a as usize].bbox)
            };
            self.nodes[n].bbox = bbox;
        }
    }

    /// Calls `visit` for every item of every leaf whose box overlaps `q` (a superset of the
    /// items whose boxes overlap `q`: the caller tests each).
    pub(super) fn query(&self, q: &Box32, mut visit: impl FnMut(u32)) {
        if self.nodes.is_empty() || !self.nodes[0].bbox.overlaps(q) {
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
                for &f in &self.order[(a & !LEAF) as usize..b as usize] {
                    visit(f);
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
}
