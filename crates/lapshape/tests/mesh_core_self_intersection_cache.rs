//! The incremental self-intersection checker (`IncrementalChecker`) returns exactly the pairs
//! of the full search (`pairs_of`, and the brute force on small meshes) over sequences of
//! perturbations: tiny and large, local and global, ones that create intersections, snaps to a
//! coarse grid (touching and coplanar contacts), blends, repeats, and candidates that are tested
//! and then discarded.

use glam::DVec3;
use lapshape::mesh::self_intersections::{
    pairs_of, self_intersecting_pairs_brute_force, IncrementalChecker,
};
use lapshape::shapes::{icosphere, torus};
use lapshape::{ErrorKind, Mesh};
use proptest::prelude::*;

/// One step of a sequence, applied to the current base positions to make a candidate.
#[derive(Debug, Clone)]
enum Step {
    /// Every `stride`-th vertex (from `offset`) moves by `amp` mean edges along a pseudo-random
    /// direction.
    Jitter {
        stride: usize,
        offset: usize,
        amp: f64,
        seed: u64,
    },
    /// Every vertex moves along a smooth field by `amp` edges (a global, fit-like motion).
    Smooth { amp: f64, phase: f64 },
    /// The vertices within `radius` edges of vertex `v` are pushed through the surface toward
    /// (and past) the centre: creates intersections.
    Dent { v: usize, radius: f64, depth: f64 },
    /// Snap every coordinate to multiples of `q` edges (exact touching and coplanar contacts).
    Snap { q: f64 },
    /// The blend base + t (previous candidate − base), as the fit's hold stage tests.
    Blend { t: f64 },
    /// The previous candidate again (bitwise the same positions).
    Repeat,
}

fn step() -> impl Strategy<Value = Step> {
    prop_oneof![
        (
            1usize..40,
            0usize..40,
            prop_oneof![Just(1e-4), Just(0.05), Just(0.3), Just(1.0), Just(3.0)],
            any::<u64>()
        )
            .prop_map(|(stride, offset, amp, seed)| Step::Jitter {
                stride,
                offset,
                amp,
                seed
            }),
        (
            prop_oneof![Just(0.01), Just(0.2), Just(0.6), Just(2.0)],
            0.0..6.3f64
        )
            .prop_map(|(amp, phase)| Step::Smooth { amp, phase }),
        (0usize..10_000, 0.5..4.0f64, 0.5..3.0f64).prop_map(|(v, radius, depth)| Step::Dent {
            v,
            radius,
            depth
        }),
        prop_oneof![Just(0.25), Just(0.5), Just(1.0)].prop_map(|q| Step::Snap { q }),
        prop_oneof![Just(0.0), Just(0.5), Just(1.0), 0.0..1.0f64].prop_map(|t| Step::Blend { t }),
        Just(Step::Repeat),
    ]
}

fn hash(mut x: u64) -> u64 {
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51afd7ed558ccd);
    x ^= x >> 33;
    x = x.wrapping_mul(0xc4ceb9fe1a85ec53);
    x ^ (x >> 33)
}

fn unit(seed: u64, i: usize, k: u64) -> f64 {
    (hash(seed ^ (i as u64).wrapping_mul(0x9e3779b97f4a7c15) ^ k) >> 11) as f64
        / (1u64 << 53) as f64
        * 2.0
        - 1.0
}

fn mean_edge(m: &Mesh) -> f64 {
    let p = m.positions();
    let sum: f64 = m
        .faces()
        .iter()
        .map(|&[a, b, c]| {
            let (a, b, c) = (p[a as usize], p[b as usize], p[c as usize]);
            a.distance(b) + b.distance(c) + c.distance(a)
        })
        .sum();
    sum / (3 * m.n_faces()) as f64
}

fn apply(step: &Step, base: &[DVec3], prev: &[DVec3], e: f64, centre: DVec3) -> Vec<DVec3> {
    match *step {
        Step::Jitter {
            stride,
            offset,
            amp,
            seed,
        } => base
            .iter()
            .enumerate()
            .map(|(i, &p)| {
                if i % stride == offset % stride {
                    let d = DVec3::new(unit(seed, i, 1), unit(seed, i, 2), unit(seed, i, 3));
                    p + d * amp * e
                } else {
                    p
                }
            })
            .collect(),
        Step::Smooth { amp, phase } => base
            .iter()
            .map(|&p| {
                let s = p / e * 0.15;
                p + DVec3::new(
                    (s.y + phase).sin(),
                    (s.z * 1.3 + phase).cos(),
                    (s.x * 0.7 - phase).sin(),
                ) * amp
                    * e
            })
            .collect(),
        Step::Dent { v, radius, depth } => {
            let c = base[v % base.len()];
            base.iter()
                .map(|&p| {
                    let d = p.distance(c) / e;
                    if d < radius {
                        let w = 1.0 - d / radius;
                        p + (centre - c) * (w * depth)
                    } else {
                        p
                    }
                })
                .collect()
        }
        Step::Snap { q } => base
            .iter()
            .map(|&p| ((p - centre) / (q * e)).round() * (q * e) + centre)
            .collect(),
        Step::Blend { t } => base
            .iter()
            .zip(prev)
            .map(|(&p, &q)| p + (q - p) * t)
            .collect(),
        Step::Repeat => prev.to_vec(),
    }
}

/// Runs `steps` on `mesh`: each candidate is checked against the full search (and the brute
/// force when `brute`), then kept as the new base when its `keep` flag is set, else discarded.
/// Returns the total number of pairs seen and the checker's counters.
fn run(
    mesh: &Mesh,
    skin: f64,
    steps: &[(Step, bool)],
    brute: bool,
) -> (usize, lapshape::mesh::self_intersections::CheckerStats) {
    let faces = mesh.faces().to_vec();
    let e = mean_edge(mesh);
    let centre = mesh.positions().iter().copied().sum::<DVec3>() / mesh.n_vertices() as f64;
    let mut cache = IncrementalChecker::with_skin(&faces, mesh.n_vertices(), skin).unwrap();
    let mut base = mesh.positions().to_vec();
    let mut prev = base.clone();
    let mut seen = 0;
    assert_eq!(cache.pairs(&base).unwrap(), pairs_of(&faces, &base));
    for (i, (s, keep)) in steps.iter().enumerate() {
        let cand = apply(s, &base, &prev, e, centre);
        let got = cache.pairs(&cand).unwrap();
        let want = pairs_of(&faces, &cand);
        assert_eq!(got, want, "step {i} {s:?}: checker and full search differ");
        if brute {
            let m = Mesh::new(cand.clone(), faces.clone()).unwrap();
            assert_eq!(
                got,
                self_intersecting_pairs_brute_force(&m),
                "step {i} {s:?}: brute force differs"
            );
        }
        seen += got.len();
        prev = cand.clone();
        if *keep {
            base = cand;
        }
    }
    (seen, cache.stats())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, failure_persistence: None, ..ProptestConfig::default() })]

    /// Small meshes (sphere and torus), against both references.
    #[test]
    fn checker_equals_full_and_brute_force_search(
        torus_mesh in any::<bool>(),
        skin in prop_oneof![Just(0.0), Just(0.1), Just(0.5), Just(2.0)],
        steps in prop::collection::vec((step(), any::<bool>()), 1..14),
    ) {
        let mesh = if torus_mesh {
            torus(3.0, 1.0, 16, 8, DVec3::new(0.3, -0.2, 0.1))
        } else {
            icosphere(2, 2.0, DVec3::new(0.1, 0.2, -0.3))
        };
        run(&mesh, skin, &steps, true);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, failure_persistence: None, ..ProptestConfig::default() })]

    /// A larger mesh (10k faces) with the default margin, against the full search.
    #[test]
    fn checker_equals_full_search_on_a_larger_mesh(
        steps in prop::collection::vec((step(), any::<bool>()), 1..10),
    ) {
        let mesh = icosphere(5, 20.0, DVec3::new(1.0, 2.0, 3.0));
        run(&mesh, IncrementalChecker::DEFAULT_SKIN, &steps, false);
    }
}

/// A fixed sequence that must exercise every path: rebuilds, partial updates, unchanged
/// faces, intersections that appear and disappear, discarded candidates.
#[test]
fn a_fit_like_sequence_exercises_every_path() {
    let mesh = icosphere(3, 10.0, DVec3::ZERO);
    let steps = vec![
        (
            Step::Smooth {
                amp: 0.05,
                phase: 0.0,
            },
            true,
        ),
        (
            Step::Dent {
                v: 5,
                radius: 3.0,
                depth: 2.0,
            },
            false,
        ), // intersects, discarded
        (Step::Blend { t: 0.5 }, false),
        (Step::Blend { t: 0.25 }, false),
        (
            Step::Jitter {
                stride: 50,
                offset: 3,
                amp: 1.0,
                seed: 7,
            },
            true,
        ), // partial update
        (Step::Repeat, true),
        (
            Step::Smooth {
                amp: 2.0,
                phase: 1.0,
            },
            true,
        ), // rebuild
        (
            Step::Dent {
                v: 100,
                radius: 2.5,
                depth: 1.5,
            },
            true,
        ),
        (
            Step::Jitter {
                stride: 1,
                offset: 0,
                amp: 1e-4,
                seed: 9,
            },
            true,
        ),
        (Step::Snap { q: 0.5 }, true),
    ];
    let (seen, stats) = run(&mesh, IncrementalChecker::DEFAULT_SKIN, &steps, true);
    assert!(seen > 0, "the sequence must create intersections");
    assert!(stats.rebuilds >= 2, "{stats:?}");
    assert!(stats.updates >= 1 && stats.updated_faces > 0, "{stats:?}");
    assert_eq!(stats.calls, steps.len() + 1);
}

#[test]
fn bad_input_is_an_error_and_non_finite_positions_fall_back() {
    let mesh = icosphere(1, 1.0, DVec3::ZERO);
    let faces = mesh.faces().to_vec();
    let n = mesh.n_vertices();
    let err = IncrementalChecker::new(&[[0, 1, n as u32]], n).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::InvalidMesh);
    let err = IncrementalChecker::with_skin(&faces, n, f64::NAN).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::InvalidInput);
    let err = IncrementalChecker::with_skin(&faces, n, -1.0).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::InvalidInput);
    let mut cache = IncrementalChecker::new(&faces, n).unwrap();
    let err = cache.pairs(&mesh.positions()[1..]).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::InvalidInput);
    let mut p = mesh.positions().to_vec();
    assert_eq!(cache.pairs(&p).unwrap(), pairs_of(&faces, &p));
    p[3] = DVec3::new(f64::NAN, 0.0, f64::INFINITY);
    assert_eq!(cache.pairs(&p).unwrap(), pairs_of(&faces, &p));
    assert_eq!(cache.stats().fallbacks, 1);
    p[3] = mesh.positions()[3];
    assert_eq!(cache.pairs(&p).unwrap(), pairs_of(&faces, &p));
    // A mesh without faces, and faces with a repeated index.
    let mut empty = IncrementalChecker::new(&[], 3).unwrap();
    assert!(empty.pairs(&[DVec3::ZERO; 3]).unwrap().is_empty());
    let mut rep = IncrementalChecker::new(&[[0, 0, 1], [1, 2, 3]], 4).unwrap();
    assert!(rep
        .pairs(&[DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z])
        .unwrap()
        .is_empty());
}

/// Counts the bytes live on the heap and their peak, for [`checker_memory_probe`].
struct Counting;

static LIVE: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
static PEAK: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        use std::sync::atomic::Ordering::Relaxed;
        let p = std::alloc::System.alloc(layout);
        if !p.is_null() {
            let now = LIVE.fetch_add(layout.size(), Relaxed) + layout.size();
            PEAK.fetch_max(now, Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        std::alloc::System.dealloc(ptr, layout);
        LIVE.fetch_sub(layout.size(), std::sync::atomic::Ordering::Relaxed);
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new: usize) -> *mut u8 {
        use std::sync::atomic::Ordering::Relaxed;
        let p = std::alloc::System.realloc(ptr, layout, new);
        if !p.is_null() {
            // Counted as a copy: both blocks live at once.
            let now = LIVE.fetch_add(new, Relaxed) + new;
            PEAK.fetch_max(now, Relaxed);
            LIVE.fetch_sub(layout.size(), Relaxed);
        }
        p
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// The checker's heap at 20k vertices: resident after construction and a first call, and the
/// peak above that during calls after a local perturbation (10% of the vertices by 0.3 mean
/// edges), a repeat and a small global motion, with their wall times
/// (`cargo test -p lapshape --release --test mesh_core_self_intersection_cache
/// checker_memory_probe -- --ignored --nocapture`).
#[test]
#[ignore = "memory and timing probe"]
fn checker_memory_probe() {
    use std::sync::atomic::Ordering::Relaxed;
    use std::time::Instant;
    let mesh = lapshape::shapes::phantom::c2(20000);
    let (faces, positions) = (mesh.faces().to_vec(), mesh.positions().to_vec());
    let e = mean_edge(&mesh);
    // Warm up the thread pool (its allocations are not the checker's).
    let _ = pairs_of(&faces, &positions);
    let live = || LIVE.load(Relaxed) as f64 / 1e6;
    let reset = || PEAK.store(LIVE.load(Relaxed), Relaxed);
    let peak = || PEAK.load(Relaxed) as f64 / 1e6;
    let b0 = live();
    reset();
    let t = Instant::now();
    let mut cache = IncrementalChecker::new(&faces, positions.len()).unwrap();
    let first = cache.pairs(&positions).unwrap();
    let t_first = t.elapsed().as_secs_f64() * 1e3;
    drop(first);
    let resident = live() - b0;
    println!(
        "{} vertices, {} faces: resident {resident:.3} MB after new + first pairs \
         (peak {:.3} MB, {t_first:.1} ms)",
        positions.len(),
        faces.len(),
        peak() - b0
    );
    let local = |seed: u64| -> Vec<DVec3> {
        positions
            .iter()
            .enumerate()
            .map(|(i, &p)| {
                if hash(seed ^ i as u64) % 10 == 0 {
                    p + DVec3::new(unit(seed, i, 1), unit(seed, i, 2), unit(seed, i, 3)) * 0.3 * e
                } else {
                    p
                }
            })
            .collect()
    };
    let smooth = |amp: f64| -> Vec<DVec3> {
        apply(
            &Step::Smooth { amp, phase: 0.3 },
            &positions,
            &positions,
            e,
            DVec3::ZERO,
        )
    };
    let cases: Vec<(&str, Vec<DVec3>)> = vec![
        ("local 10% x 0.3 edge", local(1)),
        ("repeat", local(1)),
        ("local, other 10%", local(2)),
        ("smooth 0.02 edge", smooth(0.02)),
        ("smooth 0.1 edge", smooth(0.1)),
        ("smooth 2 edges (rebuild)", smooth(2.0)),
        ("back to the start", positions.clone()),
    ];
    for (name, q) in &cases {
        let mut times = Vec::new();
        let mut transient = 0.0f64;
        for _ in 0..5 {
            // Alternate with the start so that every call sees the same change.
            cache.pairs(&positions).unwrap();
            let before = live();
            reset();
            let t = Instant::now();
            let got = cache.pairs(q).unwrap();
            times.push(t.elapsed().as_secs_f64() * 1e3);
            transient = transient.max(peak() - before);
            drop(got);
        }
        times.sort_by(f64::total_cmp);
        println!(
            "{name:>26}: peak {transient:.3} MB above resident, median {:.2} ms (min {:.2})",
            times[2], times[0]
        );
    }
    assert_eq!(
        cache.pairs(&cases[0].1).unwrap(),
        pairs_of(&faces, &cases[0].1)
    );
    drop(cases);
    let resident = live() - b0;
    println!("resident at the end {resident:.3} MB; {:?}", cache.stats());
}
