//! Generalized Procrustes analysis: exact alignment of transformed copies, order and reference
//! independence, proper rotations, monotone objective, sizes under rigid and similarity GPA.

use glam::{DMat3, DVec3};
use lapshape::error::ErrorKind;
use lapshape_stats::gpa::{gpa, optimal_rotation, Gpa, GpaOptions};

use crate::ssm_support::*;

fn options(scale: bool) -> GpaOptions {
    GpaOptions {
        scale,
        ..GpaOptions::default()
    }
}

fn residual(p: &[DVec3], q: &[DVec3], r: DMat3) -> f64 {
    p.iter()
        .zip(q)
        .map(|(a, b)| (r * *a - *b).length_squared())
        .sum()
}

fn centred(s: &[DVec3]) -> Vec<DVec3> {
    let c = s.iter().copied().sum::<DVec3>() / s.len() as f64;
    s.iter().map(|&x| x - c).collect()
}

/// A noisy cohort (2 mm noise) of the base shape under random similarity (or rigid) transforms.
fn noisy_cohort(n: usize, scale: bool, seed: u64) -> Vec<Vec<DVec3>> {
    let base = base_shape(2);
    let mut rng = rng(seed);
    (0..n)
        .map(|_| {
            let noisy = with_noise(&base, 2.0, &mut rng);
            let t = random_similarity(&mut rng, scale);
            transform(&noisy, t)
        })
        .collect()
}

fn check_proper(g: &Gpa) {
    for (i, t) in g.transforms.iter().enumerate() {
        let r = t.rotation;
        assert!(
            (r.determinant() - 1.0).abs() < 1e-12,
            "det R_{i} = {}",
            r.determinant()
        );
        let e = r.transpose() * r - DMat3::IDENTITY;
        let worst = e.to_cols_array().iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(worst < 1e-12, "R_{i} not orthogonal: {worst}");
    }
}

fn check_transforms_reproduce(shapes: &[Vec<DVec3>], g: &Gpa) {
    let size = centroid_size(&g.mean);
    for (i, (s, t)) in shapes.iter().zip(&g.transforms).enumerate() {
        let mapped: Vec<DVec3> = s.iter().map(|&x| t.apply(x)).collect();
        let d = max_diff1(&mapped, &g.aligned[i]);
        assert!(
            d < 1e-12 * size,
            "transform {i} does not give its aligned shape: {d}"
        );
    }
}

#[test]
fn kabsch_recovers_known_rotations() {
    let p = centred(&base_shape(1));
    let mut rng = rng(1);
    for _ in 0..20 {
        let r0 = random_rotation(&mut rng);
        let q: Vec<DVec3> = p.iter().map(|&x| r0 * x).collect();
        let r = optimal_rotation(&p, &q).unwrap();
        let worst = (r - r0)
            .to_cols_array()
            .iter()
            .fold(0.0f64, |m, x| m.max(x.abs()));
        assert!(worst < 1e-12, "recovered rotation off by {worst}");
    }
}

#[test]
fn kabsch_returns_a_proper_rotation_for_a_mirror_image() {
    // q is an exact reflection of p: the improper M = R0·diag(−1,1,1) fits it with zero residual.
    let p = centred(&base_shape(1));
    let mut rng = rng(2);
    let r0 = random_rotation(&mut rng);
    let m = r0 * DMat3::from_diagonal(DVec3::new(-1.0, 1.0, 1.0));
    let q: Vec<DVec3> = p.iter().map(|&x| m * x).collect();
    assert!(residual(&p, &q, m) < 1e-18);
    let r = optimal_rotation(&p, &q).unwrap();
    assert!((r.determinant() - 1.0).abs() < 1e-12);
    let best = residual(&p, &q, r);
    assert!(
        best > 1.0,
        "a proper rotation cannot fit a mirror image: {best}"
    );
    // Optimal among proper rotations: no small rotation of it does better.
    for k in 0..200 {
        let axis = DVec3::new(normal(&mut rng), normal(&mut rng), normal(&mut rng)).normalize();
        let angle = 1e-3 * (1 + k % 10) as f64;
        let perturbed = DMat3::from_axis_angle(axis, angle) * r;
        assert!(residual(&p, &q, perturbed) >= best * (1.0 - 1e-12));
    }
}

#[test]
fn identical_shapes_under_random_transforms_align_exactly() {
    let base = base_shape(2);
    for scale in [false, true] {
        let mut rng = rng(3);
        let applied: Vec<_> = (0..12)
            .map(|_| random_similarity(&mut rng, scale))
            .collect();
        let shapes: Vec<Vec<DVec3>> = applied.iter().map(|&t| transform(&base, t)).collect();
        let g = gpa(&shapes, &options(scale)).unwrap();
        assert!(g.converged && g.iterations >= 1);
        let size = centroid_size(&g.mean);
        let worst = g
            .aligned
            .iter()
            .map(|a| max_diff1(a, &g.mean))
            .fold(0.0, f64::max);
        eprintln!(
            "identical, scale={scale}: residual {:.1e} × size, {} iterations",
            worst / size,
            g.iterations
        );
        assert!(
            worst < 1e-9 * size,
            "scale={scale}: residual {worst} (size {size})"
        );
        check_proper(&g);
        check_transforms_reproduce(&shapes, &g);
        // The composition (GPA transform ∘ applied transform) is one common similarity.
        let (r0, s0) = (
            g.transforms[0].rotation * applied[0].0,
            g.transforms[0].scale * applied[0].1,
        );
        for (t, a) in g.transforms.iter().zip(&applied) {
            let d = (t.rotation * a.0 - r0)
                .to_cols_array()
                .iter()
                .fold(0.0f64, |m, x| m.max(x.abs()));
            assert!(d < 1e-9 && (t.scale * a.1 - s0).abs() < 1e-9 * s0);
        }
        // Centroid sizes of the inputs, and the size of the result.
        let base_size = centroid_size(&base);
        for (cs, a) in g.centroid_sizes.iter().zip(&applied) {
            assert!((cs - a.1 * base_size).abs() < 1e-9 * base_size);
        }
        let mean_input = g.centroid_sizes.iter().sum::<f64>() / 12.0;
        let expected = if scale { mean_input } else { base_size };
        assert!(
            (size - expected).abs() < 1e-9 * expected,
            "mean size {size} vs {expected}"
        );
    }
}

#[test]
fn result_is_independent_of_input_order() {
    for scale in [false, true] {
        let shapes = noisy_cohort(20, scale, 4);
        let g = gpa(&shapes, &options(scale)).unwrap();
        // perm[k]: the original index of the k-th permuted subject.
        let perm: Vec<usize> = (0..20).map(|k| (7 * k + 3) % 20).collect();
        let permuted: Vec<Vec<DVec3>> = perm.iter().map(|&i| shapes[i].clone()).collect();
        let h = gpa(&permuted, &options(scale)).unwrap();
        let size = centroid_size(&g.mean);
        let back: Vec<Vec<DVec3>> = perm.iter().map(|&i| g.aligned[i].clone()).collect();
        let d = max_diff(&back, &h.aligned);
        eprintln!(
            "order, scale={scale}: aligned shapes differ by {:.1e} × size",
            d / size
        );
        assert!(
            d < 1e-9 * size,
            "scale={scale}: aligned shapes differ by {d}"
        );
        assert!(max_diff1(&g.mean, &h.mean) < 1e-9 * size);
        for (k, &i) in perm.iter().enumerate() {
            assert_eq!(g.centroid_sizes[i], h.centroid_sizes[k]);
        }
        let (og, oh) = (g.objective.last().unwrap(), h.objective.last().unwrap());
        assert!((og - oh).abs() < 1e-9 * og);
    }
}

#[test]
fn result_is_independent_of_the_initial_reference() {
    for scale in [false, true] {
        let shapes = noisy_cohort(16, scale, 5);
        let g = gpa(&shapes, &options(scale)).unwrap();
        let size = centroid_size(&g.mean);
        for reference in [0, 7, 15] {
            let o = GpaOptions {
                reference: Some(reference),
                ..options(scale)
            };
            let h = gpa(&shapes, &o).unwrap();
            assert!(h.converged);
            let d = max_diff(&g.aligned, &h.aligned);
            eprintln!(
                "reference {reference}, scale={scale}: differ by {:.1e} × size ({} iterations)",
                d / size,
                h.iterations
            );
            assert!(
                d < 1e-9 * size,
                "scale={scale}, reference {reference}: differ by {d}"
            );
        }
    }
}

#[test]
fn rotations_stay_proper_with_a_mirrored_shape() {
    let base = base_shape(2);
    let mirror: Vec<DVec3> = base.iter().map(|x| DVec3::new(-x.x, x.y, x.z)).collect();
    let mut rng = rng(6);
    let mut shapes: Vec<Vec<DVec3>> = (0..8)
        .map(|_| {
            let t = random_similarity(&mut rng, false);
            transform(&with_noise(&base, 0.5, &mut rng), t)
        })
        .collect();
    let t = random_similarity(&mut rng, true);
    shapes.push(transform(&mirror, t));
    for scale in [false, true] {
        let g = gpa(&shapes, &options(scale)).unwrap();
        check_proper(&g);
        check_transforms_reproduce(&shapes, &g);
        // The mirror image stays one: far from the others (a reflection would bring it within the
        // noise of 0.5 mm).
        let rms = |a: &[DVec3], b: &[DVec3]| {
            (a.iter()
                .zip(b)
                .map(|(p, q)| (*p - *q).length_squared())
                .sum::<f64>()
                / a.len() as f64)
                .sqrt()
        };
        let other = rms(&g.aligned[1], &g.aligned[0]);
        let mirrored = rms(&g.aligned[8], &g.aligned[0]);
        assert!(
            mirrored > 10.0 * other,
            "mirror {mirrored} vs others {other}"
        );
    }
}

#[test]
fn objective_never_increases_and_matches_the_result() {
    for scale in [false, true] {
        let shapes = noisy_cohort(25, scale, 7);
        let g = gpa(&shapes, &options(scale)).unwrap();
        assert!(g.converged);
        assert_eq!(g.iterations, g.objective.len());
        assert!(
            g.iterations >= 3,
            "too few iterations to test: {}",
            g.iterations
        );
        for w in g.objective.windows(2) {
            assert!(
                w[1] <= w[0] * (1.0 + 1e-12),
                "objective rose: {} -> {}",
                w[0],
                w[1]
            );
        }
        let direct: f64 = g
            .aligned
            .iter()
            .map(|a| {
                a.iter()
                    .zip(&g.mean)
                    .map(|(p, q)| (*p - *q).length_squared())
                    .sum::<f64>()
            })
            .sum();
        let last = *g.objective.last().unwrap();
        assert!(
            (last - direct).abs() < 1e-9 * direct,
            "objective {last} vs {direct}"
        );
        // Noise of 2 mm per coordinate on V vertices: Σ|a − ā|² ≈ (n − 1)·3V·4 minus the
        // degrees of freedom taken by the transforms (same order), so well above zero.
        let nv = shapes[0].len() as f64;
        let expected = 24.0 * 3.0 * nv * 4.0;
        eprintln!(
            "scale={scale}: objective {last:.1}, (n-1)·3V·σ² = {expected:.1}, {} iterations",
            g.iterations
        );
        assert!(last > 0.5 * expected && last < 1.5 * expected);
    }
}

#[test]
fn rigid_gpa_keeps_sizes_similarity_equalises_them() {
    let base = base_shape(2);
    let mut rng = rng(8);
    let factors = [0.8, 0.9, 1.0, 1.1, 1.25, 1.4];
    let shapes: Vec<Vec<DVec3>> = factors
        .iter()
        .map(|&s| {
            let (r, _, t) = random_similarity(&mut rng, false);
            transform(&with_noise(&base, 0.3, &mut rng), (r, s, t))
        })
        .collect();
    let rigid = gpa(&shapes, &options(false)).unwrap();
    for (i, a) in rigid.aligned.iter().enumerate() {
        assert_eq!(rigid.transforms[i].scale, 1.0);
        let (before, after) = (centroid_size(&shapes[i]), centroid_size(a));
        assert!((before - after).abs() < 1e-12 * before);
        assert!((rigid.centroid_sizes[i] - before).abs() < 1e-12 * before);
    }
    // Ratios of the input sizes are kept.
    let r_in = rigid.centroid_sizes[5] / rigid.centroid_sizes[0];
    let r_out = centroid_size(&rigid.aligned[5]) / centroid_size(&rigid.aligned[0]);
    assert!((r_in - r_out).abs() < 1e-12 && (r_in - 1.4 / 0.8).abs() < 0.01);
    let sim = gpa(&shapes, &options(true)).unwrap();
    let sizes: Vec<f64> = sim.aligned.iter().map(|a| centroid_size(a)).collect();
    let mean_size = sizes.iter().sum::<f64>() / sizes.len() as f64;
    for s in &sizes {
        // Equal up to the noise (0.3 mm on a ~30 mm shape).
        assert!(
            (s - mean_size).abs() < 0.01 * mean_size,
            "size {s} vs {mean_size}"
        );
    }
    let input_mean = sim.centroid_sizes.iter().sum::<f64>() / 6.0;
    assert!((centroid_size(&sim.mean) - input_mean).abs() < 1e-9 * input_mean);
}

#[test]
fn two_shapes_rigid_is_ordinary_procrustes() {
    let shapes = noisy_cohort(2, false, 9);
    let g = gpa(&shapes, &options(false)).unwrap();
    let (p, q) = (centred(&shapes[0]), centred(&shapes[1]));
    let r = optimal_rotation(&p, &q).unwrap();
    // Σ_i |a_i − ā|² = ½ |a_0 − a_1|² = ½ min_R |R p − q|².
    let expected = 0.5 * residual(&p, &q, r);
    let last = *g.objective.last().unwrap();
    assert!(
        (last - expected).abs() < 1e-9 * expected,
        "{last} vs {expected}"
    );
}

#[test]
fn a_cohort_in_one_frame_stays_in_it() {
    // Shapes fitted in one scanner frame (noise only, no transforms): the result keeps their
    // position and orientation, so the mean overlays the inputs.
    let base = base_shape(2);
    let mut rng = rng(10);
    let shapes: Vec<Vec<DVec3>> = (0..10)
        .map(|_| {
            let s: Vec<DVec3> = with_noise(&base, 0.5, &mut rng)
                .into_iter()
                .map(|x| x + DVec3::new(100.0, -20.0, 35.0))
                .collect();
            s
        })
        .collect();
    for scale in [false, true] {
        let g = gpa(&shapes, &options(scale)).unwrap();
        for t in &g.transforms {
            let angle = ((t.rotation.to_cols_array()[0]
                + t.rotation.to_cols_array()[4]
                + t.rotation.to_cols_array()[8]
                - 1.0)
                / 2.0)
                .clamp(-1.0, 1.0)
                .acos();
            assert!(
                angle.to_degrees() < 0.5,
                "rotation of {} degrees",
                angle.to_degrees()
            );
            assert!((t.scale - 1.0).abs() < 0.01);
        }
        let input_mean = lapshape_stats_mean(&shapes);
        assert!(max_diff1(&g.mean, &input_mean) < 0.5, "mean moved");
        let c = g.mean.iter().copied().sum::<DVec3>() / g.mean.len() as f64;
        let ci = input_mean.iter().copied().sum::<DVec3>() / input_mean.len() as f64;
        assert!(c.distance(ci) < 1e-9);
    }
}

fn lapshape_stats_mean(shapes: &[Vec<DVec3>]) -> Vec<DVec3> {
    (0..shapes[0].len())
        .map(|v| shapes.iter().map(|s| s[v]).sum::<DVec3>() / shapes.len() as f64)
        .collect()
}

#[test]
fn bad_input_is_an_error() {
    let base = base_shape(1);
    let o = GpaOptions::default();
    let kind = |r: lapshape::error::Result<Gpa>| r.unwrap_err().kind();
    assert_eq!(kind(gpa(&[], &o)), ErrorKind::InvalidInput);
    let short = base[..10].to_vec();
    assert_eq!(
        kind(gpa(&[base.clone(), short], &o)),
        ErrorKind::InvalidInput
    );
    let mut nan = base.clone();
    nan[3].y = f64::NAN;
    assert_eq!(kind(gpa(&[base.clone(), nan], &o)), ErrorKind::InvalidInput);
    let point = vec![DVec3::ONE; base.len()];
    assert_eq!(
        kind(gpa(&[base.clone(), point], &o)),
        ErrorKind::InvalidInput
    );
    let bad_ref = GpaOptions {
        reference: Some(2),
        ..GpaOptions::default()
    };
    assert_eq!(
        kind(gpa(&[base.clone(), base.clone()], &bad_ref)),
        ErrorKind::InvalidInput
    );
    let bad_tol = GpaOptions {
        tolerance: 0.0,
        ..GpaOptions::default()
    };
    assert_eq!(
        kind(gpa(&[base.clone(), base.clone()], &bad_tol)),
        ErrorKind::InvalidInput
    );
    let message = gpa(&[base.clone(), base[..10].to_vec()], &o)
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("shape 1") && message.contains("vertex order"),
        "{message}"
    );
}
