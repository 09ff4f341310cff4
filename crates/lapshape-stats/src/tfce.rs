//! Threshold-free cluster enhancement on a mesh (Smith & Nichols 2009), integrated exactly.
//!
//! TFCE(v) = ∫₀^{x_v} e_v(h)^E · h^H dh, where e_v(h) is the area of the connected component of
//! {u : x_u ≥ h} (vertex adjacency of the mesh) that contains v. Surface data use E = 1, H = 2
//! (PALM's `-tfce2D`; volumes use E = 0.5). Each tail is enhanced separately: the two-sided map
//! is TFCE(x) − TFCE(−x).
//!
//! PALM and FSL integrate with a rectangle rule, dh = max/100. Here the integral is exact: e_v(h)
//! is a step function that changes only at the values x_u, so the vertices are added in
//! descending order of value and the components merged with a union–find whose nodes carry
//! potentials (the integral accumulated so far is the sum of the potentials on the path to the
//! root). A component of area a that last changed at height h₁ contributes
//! a^E (h₁^{H+1} − h₀^{H+1}) / (H+1) when it next changes at h₀, so the whole map costs one sort and
//! O(#edges · α) union–find steps. A plateau of height h and area A gives A^E h^{H+1}/(H+1).

use crate::surface::Surface;

/// The TFCE exponents.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TfceParams {
    /// Extent exponent E (1 for surfaces).
    pub e: f64,
    /// Height exponent H (2).
    pub h: f64,
}

impl Default for TfceParams {
    fn default() -> Self {
        TfceParams { e: 1.0, h: 2.0 }
    }
}

/// Reusable buffers for [`Tfce::enhance`] (one per thread in the permutation loop).
#[derive(Debug, Default, Clone)]
pub struct Tfce {
    order: Vec<u32>,
    parent: Vec<u32>,
    potential: Vec<f64>,
    area: Vec<f64>,
    last: Vec<f64>,
    added: Vec<bool>,
    path: Vec<u32>,
    negative: Vec<f64>,
}

impl Tfce {
    /// TFCE of the positive part of `values` (vertices with value ≤ 0 get 0), into `out`.
    pub fn enhance(
        &mut self,
        values: &[f64],
        surface: &Surface,
        params: TfceParams,
        sign: f64,
        out: &mut [f64],
    ) {
        let n = values.len();
        debug_assert_eq!(n, surface.n_vertices());
        let hp1 = params.h + 1.0;
        let integral =
            |area: f64, hi: f64, lo: f64| area.powf(params.e) * (hi.powf(hp1) - lo.powf(hp1)) / hp1;
        self.order.clear();
        self.order
            .extend((0..n as u32).filter(|&v| sign * values[v as usize] > 0.0));
        // Descending value; ties by index so the result never depends on the sort.
        self.order.sort_unstable_by(|&a, &b| {
            let (xa, xb) = (sign * values[a as usize], sign * values[b as usize]);
            xb.total_cmp(&xa).then(a.cmp(&b))
        });
        self.parent.clear();
        self.parent.extend(0..n as u32);
        self.potential.clear();
        self.potential.resize(n, 0.0);
        self.area.clear();
        self.area.extend_from_slice(surface.areas());
        self.last.clear();
        self.last.resize(n, 0.0);
        self.added.clear();
        self.added.resize(n, false);
        for k in 0..self.order.len() {
            let u = self.order[k] as usize;
            let x = sign * values[u];
            self.added[u] = true;
            self.last[u] = x;
            for &w in surface.neighbors(u) {
                let w = w as usize;
                if !self.added[w] {
                    continue;
                }
                let (ru, rw) = (self.find(u), self.find(w));
                if ru == rw {
                    continue;
                }
                for r in [ru, rw] {
                    self.potential[r] += integral(self.area[r], self.last[r], x);
                    self.last[r] = x;
                }
                // Attach the smaller component under the larger (ties: lower index is root).
                let (root, child) = if (self.area[ru], rw) > (self.area[rw], ru) {
                    (ru, rw)
                } else {
                    (rw, ru)
                };
                self.parent[child] = root as u32;
                self.potential[child] -= self.potential[root];
                self.area[root] += self.area[child];
            }
        }
        for k in 0..self.order.len() {
            let u = self.order[k] as usize;
            if self.parent[u] as usize == u {
                self.potential[u] += integral(self.area[u], self.last[u], 0.0);
                self.last[u] = 0.0;
            }
        }
        for (v, o) in out.iter_mut().enumerate() {
            *o = 0.0;
            if self.added[v] {
                let r = self.find(v);
                let mut value = self.potential[r];
                if r != v {
                    value += self.potential[v];
                }
                *o = sign * value;
            }
        }
    }

    /// Two-sided TFCE: TFCE(x) − TFCE(−x), into `out` (length = #V).
    pub fn enhance_two_sided(
        &mut self,
        values: &[f64],
        surface: &Surface,
        params: TfceParams,
        out: &mut [f64],
    ) {
        self.enhance(values, surface, params, 1.0, out);
        let mut neg = std::mem::take(&mut self.negative);
        neg.resize(values.len(), 0.0);
        self.enhance(values, surface, params, -1.0, &mut neg);
        for (o, n) in out.iter_mut().zip(&neg) {
            if *n != 0.0 {
                *o = *n;
            }
        }
        self.negative = neg;
    }

    /// Root of `v`, compressing the path so that every node on it points at the root with its
    /// potential set to the sum of the potentials strictly below the root.
    fn find(&mut self, v: usize) -> usize {
        self.path.clear();
        let mut r = v;
        while self.parent[r] as usize != r {
            self.path.push(r as u32);
            r = self.parent[r] as usize;
        }
        // path = [v, p(v), …, child of root]; walk from the top down accumulating potentials.
        let mut acc = 0.0;
        for i in (0..self.path.len()).rev() {
            let node = self.path[i] as usize;
            acc += self.potential[node];
            self.potential[node] = acc;
            self.parent[node] = r as u32;
        }
        r
    }
}

/// TFCE of `values` with fresh buffers: two-sided when `two_sided`, else the positive tail.
pub fn tfce(values: &[f64], surface: &Surface, params: TfceParams, two_sided: bool) -> Vec<f64> {
    let mut out = vec![0.0; values.len()];
    let mut t = Tfce::default();
    if two_sided {
        t.enhance_two_sided(values, surface, params, &mut out);
    } else {
        t.enhance(values, surface, params, 1.0, &mut out);
    }
    out
}
