//! The rearrangements of the permutation test: permutations of the subjects (exchangeable
//! errors) or sign flips (symmetric errors, for one-sample designs), drawn at random from a seed
//! or, when there are few enough, every distinct one exactly once.
//!
//! - Permutations: two permutations that give every subject the same design row give the same
//!   statistic, so the distinct ones are the arrangements of the design's distinct rows over the
//!   subjects, n! / Π_k m_k! for row multiplicities m_k (70 for two groups of 4). When this count
//!   is at most the number asked for, each is enumerated once (lexicographic order of the
//!   arrangement) and the p-values lie on the grid k / count; otherwise permutation 0 is the
//!   identity and the others are uniform random permutations (Fisher–Yates).
//! - Sign flips: 2ⁿ patterns, enumerated when 2ⁿ is at most the number asked for.
//!
//! Rearrangement j is a pure function of (seed, j): a ChaCha8 generator seeded with the seed
//! on stream j. The test is therefore the same for any number of threads and any order of work.
//!
//! A rearrangement applies to the residuals: row i of the rearranged data is s_i · r_{π(i)}.

use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Permute subjects or flip signs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    /// Exchangeable errors: permutations of the subjects.
    Permute,
    /// Independent symmetric errors: sign flips.
    SignFlip,
}

/// One rearrangement: row i takes subject `perm[i]`'s residual times `signs[i]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Rearrangement {
    /// π.
    pub perm: Vec<u32>,
    /// s (±1).
    pub signs: Vec<f64>,
}

/// The set of rearrangements of a test.
#[derive(Debug, Clone)]
pub struct PermutationSet {
    scheme: Scheme,
    n: usize,
    seed: u64,
    count: usize,
    exact: bool,
    /// The design-row class of each subject (permutations).
    classes: Vec<usize>,
    /// Exact permutations: the class arrangement of every rearrangement.
    arrangements: Vec<Vec<u16>>,
}

impl PermutationSet {
    /// `requested` rearrangements for `n` subjects whose design rows are `rows` (row-major,
    /// `rows.len() / n` values per subject).
    pub fn new(scheme: Scheme, rows: &[f64], n: usize, requested: usize, seed: u64) -> Self {
        let requested = requested.max(1);
        let p = rows.len().checked_div(n).unwrap_or(0);
        // Classes of identical design rows, numbered in order of first appearance.
        let mut distinct: Vec<&[f64]> = Vec::new();
        let classes: Vec<usize> = (0..n)
            .map(|i| {
                let r = &rows[i * p..(i + 1) * p];
                match distinct.iter().position(|d| *d == r) {
                    Some(k) => k,
                    None => {
                        distinct.push(r);
                        distinct.len() - 1
                    }
                }
            })
            .collect();
        let distinct_count = match scheme {
            Scheme::Permute => {
                let mut mult = vec![0usize; distinct.len()];
                classes.iter().for_each(|&c| mult[c] += 1);
                multinomial(n, &mult, requested as u128)
            }
            Scheme::SignFlip => {
                if n < 64 {
                    Some(1u128 << n).filter(|&c| c <= requested as u128)
                } else {
                    None
                }
            }
        };
        let mut set = PermutationSet {
            scheme,
            n,
            seed,
            count: requested,
            exact: false,
            classes,
            arrangements: Vec::new(),
        };
        if let Some(c) = distinct_count {
            set.exact = true;
            set.count = c as usize;
            if scheme == Scheme::Permute {
                set.arrangements = enumerate_arrangements(&set.classes);
            }
        }
        set
    }

    /// Number of rearrangements (the identity included).
    pub fn len(&self) -> usize {
        self.count
    }

    /// Never empty (the identity is always in the set).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Whether the set is every distinct rearrangement (exact test).
    pub fn is_exact(&self) -> bool {
        self.exact
    }

    /// The scheme.
    pub fn scheme(&self) -> Scheme {
        self.scheme
    }

    /// Rearrangement `j` (0 is the identity).
    pub fn get(&self, j: usize, out: &mut Rearrangement) {
        let n = self.n;
        out.perm.clear();
        out.perm.extend(0..n as u32);
        out.signs.clear();
        out.signs.resize(n, 1.0);
        match (self.scheme, self.exact) {
            (Scheme::Permute, true) => {
                let a = &self.arrangements[j];
                // Subjects assigned class c fill the rows of class c, both ascending.
                let k = 1 + self.classes.iter().copied().max().unwrap_or(0);
                let mut subjects: Vec<Vec<u32>> = vec![Vec::new(); k];
                for (s, &c) in a.iter().enumerate() {
                    subjects[c as usize].push(s as u32);
                }
                let mut next = vec![0usize; k];
                for (i, &c) in self.classes.iter().enumerate() {
                    out.perm[i] = subjects[c][next[c]];
                    next[c] += 1;
                }
            }
            (Scheme::Permute, false) => {
                if j > 0 {
                    out.perm.shuffle(&mut self.rng(j));
                }
            }
            (Scheme::SignFlip, true) => {
                for (i, s) in out.signs.iter_mut().enumerate() {
                    if (j >> i) & 1 == 1 {
                        *s = -1.0;
                    }
                }
            }
            (Scheme::SignFlip, false) => {
                if j > 0 {
                    let mut rng = self.rng(j);
                    for s in out.signs.iter_mut() {
                        if rng.random::<bool>() {
                            *s = -1.0;
                        }
                    }
                }
            }
        }
    }

    fn rng(&self, j: usize) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(j as u64);
        rng
    }
}

/// n! / Π m_k!, or None when it exceeds `cap`.
fn multinomial(n: usize, mult: &[usize], cap: u128) -> Option<u128> {
    let mut total: u128 = 1;
    let mut left = n;
    for &m in mult {
        // Multiply by C(left, m) step by step; each partial product is an integer.
        let mut c: u128 = 1;
        for i in 0..m {
            c = c.checked_mul((left - i) as u128)? / (i as u128 + 1);
            if c > cap {
                return None;
            }
        }
        total = total.checked_mul(c)?;
        if total > cap {
            return None;
        }
        left -= m;
    }
    Some(total)
}

/// Every distinct arrangement of `classes`, the original first, then the others in
/// lexicographic order.
fn enumerate_arrangements(classes: &[usize]) -> Vec<Vec<u16>> {
    let original: Vec<u16> = classes.iter().map(|&c| c as u16).collect();
    let mut a = original.clone();
    a.sort_unstable();
    let mut out = vec![original.clone()];
    loop {
        if a != original {
            out.push(a.clone());
        }
        if !next_permutation(&mut a) {
            break;
        }
    }
    out
}

fn next_permutation(a: &mut [u16]) -> bool {
    if a.len() < 2 {
        return false;
    }
    let mut i = a.len() - 1;
    while i > 0 && a[i - 1] >= a[i] {
        i -= 1;
    }
    if i == 0 {
        return false;
    }
    let mut j = a.len() - 1;
    while a[j] <= a[i - 1] {
        j -= 1;
    }
    a.swap(i - 1, j);
    a[i..].reverse();
    true
}
