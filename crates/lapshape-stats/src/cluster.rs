//! Clusters of supra-threshold vertices on the mesh's own adjacency, with their area and mass.
//!
//! For a cluster-forming threshold u > 0, the positive clusters are the connected components
//! (vertex adjacency) of {v : x_v > u} and the negative ones those of {v : x_v < −u}. A cluster's
//! extent is its area Σ a_v (mm²) and its mass the area-weighted sum of the statistic,
//! m = Σ_{v ∈ c} a_v |x_v| (the cluster mass of Bullmore et al. 1999, weighted by vertex area as
//! for surfaces in PALM, so that it does not depend on the mesh resolution). Family-wise error
//! control uses the largest mass of each permutation (either sign).

use crate::surface::Surface;

/// One connected supra-threshold cluster.
#[derive(Debug, Clone, PartialEq)]
pub struct Cluster {
    /// +1 for x > u, −1 for x < −u.
    pub sign: i8,
    /// Its vertices, ascending.
    pub vertices: Vec<u32>,
    /// Σ a_v (mm²).
    pub area: f64,
    /// Σ a_v |x_v|.
    pub mass: f64,
    /// The vertex of largest |x|.
    pub peak: u32,
}

/// Reusable buffers for cluster labelling (one per thread in the permutation loop).
#[derive(Debug, Default, Clone)]
pub struct Clusterer {
    label: Vec<u32>,
    stack: Vec<u32>,
}

const NONE: u32 = u32::MAX;

impl Clusterer {
    /// The largest cluster mass of `values` at threshold `u` (both signs when `two_sided`),
    /// 0 when no vertex exceeds it.
    pub fn max_mass(&mut self, values: &[f64], surface: &Surface, u: f64, two_sided: bool) -> f64 {
        let mut best = 0.0f64;
        self.each(values, surface, u, two_sided, |_, mass, _| {
            best = best.max(mass)
        });
        best
    }

    /// Every cluster, ordered by decreasing mass (ties: by first vertex).
    pub fn clusters(
        &mut self,
        values: &[f64],
        surface: &Surface,
        u: f64,
        two_sided: bool,
    ) -> Vec<Cluster> {
        let mut out = Vec::new();
        let areas = surface.areas();
        self.each(values, surface, u, two_sided, |sign, mass, members| {
            let mut vertices = members.to_vec();
            vertices.sort_unstable();
            let area = vertices.iter().map(|&v| areas[v as usize]).sum();
            let peak = *vertices
                .iter()
                .max_by(|&&a, &&b| {
                    values[a as usize]
                        .abs()
                        .total_cmp(&values[b as usize].abs())
                        .then(b.cmp(&a))
                })
                .expect("a cluster has a vertex");
            out.push(Cluster {
                sign,
                vertices,
                area,
                mass,
                peak,
            });
        });
        out.sort_by(|a, b| {
            b.mass
                .total_cmp(&a.mass)
                .then(a.vertices[0].cmp(&b.vertices[0]))
        });
        out
    }

    fn each(
        &mut self,
        values: &[f64],
        surface: &Surface,
        u: f64,
        two_sided: bool,
        mut visit: impl FnMut(i8, f64, &[u32]),
    ) {
        let n = values.len();
        let areas = surface.areas();
        self.label.clear();
        self.label.resize(n, NONE);
        let side = |x: f64| -> i8 {
            if x > u {
                1
            } else if two_sided && x < -u {
                -1
            } else {
                0
            }
        };
        let mut members: Vec<u32> = Vec::new();
        for seed in 0..n {
            let s = side(values[seed]);
            if s == 0 || self.label[seed] != NONE {
                continue;
            }
            members.clear();
            self.label[seed] = seed as u32;
            self.stack.clear();
            self.stack.push(seed as u32);
            let mut mass = 0.0;
            while let Some(v) = self.stack.pop() {
                let v = v as usize;
                members.push(v as u32);
                mass += areas[v] * values[v].abs();
                for &w in surface.neighbors(v) {
                    let w = w as usize;
                    if self.label[w] == NONE && side(values[w]) == s {
                        self.label[w] = seed as u32;
                        self.stack.push(w as u32);
                    }
                }
            }
            visit(s, mass, &members);
        }
    }
}
