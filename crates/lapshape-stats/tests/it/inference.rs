//! Permutation inference on synthetic cohorts with known truth: exact enumeration, sign flips,
//! determinism, agreement with the parametric p-values, power on a planted patch, a tangential
//! shift seen by T² only, and confounding removed by Freedman–Lane.

use faer::Mat;
use glam::DVec3;
use lapshape_stats::glm::Response;
use lapshape_stats::inference::{infer, ContrastResult, InferenceOptions};
use lapshape_stats::permutation::Scheme;
use lapshape_stats::synthetic::{responses as synth, subject_rng, SmoothKernel};
use rand_distr::{Distribution, StandardNormal};

use crate::support::{design, dice, responses, sphere, test_group, two_groups};

fn options(permutations: usize, seed: u64) -> InferenceOptions {
    InferenceOptions {
        permutations,
        seed,
        ..Default::default()
    }
}

#[test]
fn four_plus_four_enumerates_the_seventy_relabelings() {
    let (pos, _, surface) = sphere(1);
    let d = design("group", &[("group", two_groups(4, 4))]);
    let kernel = SmoothKernel::new(&pos, 15.0);
    let data = synth(
        &kernel,
        8,
        1,
        1.0,
        5,
        |i, _, _| if i >= 4 { 0.7 } else { 0.0 },
    );
    let r = infer(
        &responses(Response::Normal, data),
        &d,
        &d.contrast("group").unwrap(),
        &surface,
        &options(5000, 1),
        &|_, _| {},
    )
    .unwrap();
    assert!(r.exact);
    assert_eq!(r.permutations, 70);
    assert_eq!(r.scheme, Scheme::Permute);
    for p in r
        .p_uncorrected
        .iter()
        .chain(&r.p_fwe)
        .chain(r.p_tfce_fwe.as_ref().unwrap())
    {
        let k = p * 70.0;
        assert!(
            (k - k.round()).abs() < 1e-9,
            "p = {p} is not on the grid k/70"
        );
    }
    // Two-sided: swapping the groups gives −t, so the smallest p is 2/70.
    let min = r.p_uncorrected.iter().cloned().fold(1.0, f64::min);
    assert!(min >= 2.0 / 70.0 - 1e-12, "{min}");
    // Asking for fewer than 70 gives random permutations instead.
    let d2 = design("group", &[("group", two_groups(4, 4))]);
    let data = synth(&kernel, 8, 1, 1.0, 5, |_, _, _| 0.0);
    let r = infer(
        &responses(Response::Normal, data),
        &d2,
        &d2.contrast("group").unwrap(),
        &surface,
        &options(50, 1),
        &|_, _| {},
    )
    .unwrap();
    assert!(!r.exact);
    assert_eq!(r.permutations, 50);
}

#[test]
fn one_sample_designs_flip_signs() {
    let (pos, _, surface) = sphere(1);
    let kernel = SmoothKernel::new(&pos, 15.0);
    let n = 6;
    let d = design("1", &[("x", vec!["0".to_string(); n])]);
    let data = synth(&kernel, n, 1, 1.0, 9, |_, v, _| {
        if pos[v].z > 10.0 {
            3.0
        } else {
            0.0
        }
    });
    let r = infer(
        &responses(Response::Normal, data),
        &d,
        &d.contrast("1").unwrap(),
        &surface,
        &options(1000, 3),
        &|_, _| {},
    )
    .unwrap();
    assert_eq!(r.scheme, Scheme::SignFlip);
    assert!(r.exact);
    assert_eq!(r.permutations, 64);
    for p in &r.p_uncorrected {
        assert!(((p * 64.0) - (p * 64.0).round()).abs() < 1e-9);
    }
    // The all-flipped pattern gives −t: two-sided p ≥ 2/64.
    assert!(r.p_uncorrected.iter().all(|&p| p >= 2.0 / 64.0 - 1e-12));
}

#[test]
fn results_do_not_depend_on_the_thread_count_and_follow_the_seed() {
    let (pos, _, surface) = sphere(2);
    let kernel = SmoothKernel::new(&pos, 12.0);
    let d = design("group", &[("group", two_groups(10, 12))]);
    let data = synth(&kernel, 22, 3, 1.0, 11, |i, v, c| {
        if i >= 10 && pos[v].x > 12.0 && c == 0 {
            0.8
        } else {
            0.0
        }
    });
    let run = |threads: usize, seed: u64, response: Response| {
        let data = if response == Response::Normal {
            Mat::from_fn(22, pos.len(), |i, v| data[(i, 3 * v)])
        } else {
            data.clone()
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            infer(
                &responses(response, data),
                &d,
                &d.contrast("group").unwrap(),
                &surface,
                &options(300, seed),
                &|_, _| {},
            )
            .unwrap()
        })
    };
    for response in [Response::Normal, Response::Vector] {
        let (a, b, c) = (
            run(1, 7, response),
            run(2, 7, response),
            run(2, 8, response),
        );
        assert_eq!(a.null.statistic, b.null.statistic);
        assert_eq!(a.null.tfce, b.null.tfce);
        assert_eq!(a.null.cluster_mass, b.null.cluster_mass);
        assert_eq!(a.p_uncorrected, b.p_uncorrected);
        assert_eq!(a.p_tfce_fwe, b.p_tfce_fwe);
        assert_ne!(
            a.null.statistic, c.null.statistic,
            "another seed, other permutations"
        );
        assert_eq!(
            a.stat, c.stat,
            "the observed map does not depend on the seed"
        );
        assert_eq!(
            a.null.statistic[0],
            a.stat.iter().fold(0.0, |m: f64, x| m.max(x.abs()))
        );
    }
}

fn gaussian(n: usize, m: usize, seed: u64) -> Mat<f64> {
    let mut rng = subject_rng(seed, 0);
    Mat::from_fn(n, m, |_, _| StandardNormal.sample(&mut rng))
}

#[test]
fn permutation_p_values_agree_with_the_parametric_ones_on_gaussian_data() {
    let (_, _, surface) = sphere(0);
    let opts = InferenceOptions {
        permutations: 40_000,
        seed: 2,
        tfce: None,
        cluster_p: None,
        scheme: None,
    };
    let check = |r: &ContrastResult, what: &str| {
        let worst = r
            .p_uncorrected
            .iter()
            .zip(&r.p_parametric)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 0.01, "{what}: |p_perm − p_param| up to {worst}");
    };
    // t: two groups of 20 with a graded effect so the p-values span (0, 1).
    let d = design("group", &[("group", two_groups(20, 20))]);
    let mut data = gaussian(40, 12, 21);
    for i in 20..40 {
        for v in 0..12 {
            data[(i, v)] += 0.08 * v as f64;
        }
    }
    check(
        &test_group(Response::Normal, data, &d, &surface, &opts),
        "t",
    );
    // F: three groups.
    let groups: Vec<String> = (0..39)
        .map(|i| ["x", "y", "z"][i % 3].to_string())
        .collect();
    let d = design("group", &[("group", groups)]);
    let mut data = gaussian(39, 12, 22);
    for i in 0..39 {
        for v in 0..12 {
            data[(i, v)] += 0.06 * v as f64 * (i % 3) as f64;
        }
    }
    check(
        &test_group(Response::Normal, data, &d, &surface, &opts),
        "F",
    );
    // T²: two groups, 3-vectors.
    let d = design("group", &[("group", two_groups(20, 20))]);
    let mut data = gaussian(40, 36, 23);
    for i in 20..40 {
        for v in 0..12 {
            data[(i, 3 * v)] += 0.07 * v as f64;
        }
    }
    check(
        &test_group(Response::Vector, data, &d, &surface, &opts),
        "T²",
    );
}

/// Geodesic distance on the radius-20 sphere.
fn geodesic(a: DVec3, b: DVec3) -> f64 {
    20.0 * a.normalize().dot(b.normalize()).clamp(-1.0, 1.0).acos()
}

#[test]
fn a_planted_bump_is_found_by_tfce_where_it_is_and_nowhere_else() {
    let (pos, _, surface) = sphere(3);
    // FWHM 15 % of the 40 mm diameter; the patch is a cap of geodesic radius 10 % of the diameter.
    let fwhm = 6.0;
    let kernel = SmoothKernel::new(&pos, fwhm);
    let centre = DVec3::new(0.0, 0.0, 20.0);
    let patch: Vec<bool> = pos.iter().map(|p| geodesic(*p, centre) <= 4.0).collect();
    let d = design("group", &[("group", two_groups(20, 20))]);
    let (mut recall, mut dice_sum, mut clean) = (0.0, 0.0, 0);
    let runs = 8;
    for run in 0..runs {
        let data = synth(&kernel, 40, 1, 1.0, 100 + run, |i, v, _| {
            if i >= 20 && patch[v] {
                2.0
            } else {
                0.0
            }
        });
        let r = infer(
            &responses(Response::Normal, data),
            &d,
            &d.contrast("group").unwrap(),
            &surface,
            &options(500, run),
            &|_, _| {},
        )
        .unwrap();
        let detected: Vec<bool> = r
            .p_tfce_fwe
            .as_ref()
            .unwrap()
            .iter()
            .map(|&p| p < 0.05)
            .collect();
        let hit = (0..pos.len()).filter(|&v| patch[v] && detected[v]).count() as f64;
        recall += hit / patch.iter().filter(|x| **x).count() as f64;
        dice_sum += dice(&detected, &patch);
        assert!(
            (0..pos.len())
                .filter(|&v| detected[v])
                .all(|v| r.stat[v] > 0.0),
            "the sign is right"
        );
        let far = (0..pos.len()).any(|v| {
            detected[v]
                && pos
                    .iter()
                    .zip(&patch)
                    .filter(|(_, p)| **p)
                    .all(|(q, _)| geodesic(pos[v], *q) > fwhm)
        });
        if !far {
            clean += 1;
        }
    }
    let (recall, dice_mean) = (recall / runs as f64, dice_sum / runs as f64);
    assert!(recall >= 0.8, "recall {recall}");
    assert!(dice_mean >= 0.7, "Dice {dice_mean}");
    // Family-wise control at 5 % allows a false detection of the null part of the sphere in one
    // run of twenty; the rate over many runs is measured by the calibration (docs/stats.md).
    assert!(
        clean >= runs - 1,
        "detections farther than one FWHM from the patch in {} of {runs} runs",
        runs - clean
    );
}

#[test]
fn a_tangential_shift_is_seen_by_t2_and_not_by_the_normal_t() {
    let (pos, _, surface) = sphere(3);
    let kernel = SmoothKernel::new(&pos, 6.0);
    let centre = DVec3::new(20.0, 0.0, 0.0);
    let patch: Vec<bool> = pos.iter().map(|p| geodesic(*p, centre) <= 5.0).collect();
    let d = design("group", &[("group", two_groups(20, 20))]);
    let mut t2_found = 0;
    let mut t_found = 0;
    let runs = 6;
    for run in 0..runs {
        // Shift along +z (tangent at the patch centre on the equator), in 3-D; the normal
        // response is its projection on the sphere's normal.
        let vec = synth(&kernel, 40, 3, 1.0, 300 + run, |i, v, c| {
            if i >= 20 && patch[v] {
                let n = pos[v].normalize();
                let tangent = (DVec3::Z - n * n.z).normalize();
                2.0 * tangent[c]
            } else {
                0.0
            }
        });
        let normal = Mat::from_fn(40, pos.len(), |i, v| {
            let n = pos[v].normalize();
            (0..3).map(|c| vec[(i, 3 * v + c)] * n[c]).sum()
        });
        let c = d.contrast("group").unwrap();
        let rv = infer(
            &responses(Response::Vector, vec),
            &d,
            &c,
            &surface,
            &options(400, run),
            &|_, _| {},
        )
        .unwrap();
        let rn = infer(
            &responses(Response::Normal, normal),
            &d,
            &c,
            &surface,
            &options(400, run),
            &|_, _| {},
        )
        .unwrap();
        if rv
            .p_fwe
            .iter()
            .zip(&patch)
            .any(|(p, in_patch)| *in_patch && *p < 0.05)
        {
            t2_found += 1;
        }
        if rn.p_fwe.iter().any(|p| *p < 0.05) {
            t_found += 1;
        }
    }
    assert_eq!(t2_found, runs, "T² finds the tangential shift");
    assert!(
        t_found <= 1,
        "the normal t found it in {t_found} of {runs} runs"
    );
}

#[test]
fn freedman_lane_removes_a_confounded_age_effect() {
    let (pos, _, surface) = sphere(3);
    let kernel = SmoothKernel::new(&pos, 6.0);
    let group_patch: Vec<bool> = pos
        .iter()
        .map(|p| geodesic(*p, DVec3::new(0.0, 0.0, 20.0)) <= 4.5)
        .collect();
    let age_patch: Vec<bool> = pos
        .iter()
        .map(|p| geodesic(*p, DVec3::new(0.0, 0.0, -20.0)) <= 4.5)
        .collect();
    let n = 80;
    let groups = two_groups(40, 40);
    // Age correlated with group (r ≈ 0.5): standardized age = 0.5·(±1) + √0.75·noise.
    let mut rng = subject_rng(77, 0);
    let age: Vec<f64> = (0..n)
        .map(|i| {
            let g = if i >= 40 { 1.0 } else { -1.0 };
            let z: f64 = StandardNormal.sample(&mut rng);
            0.5 * g + 0.75f64.sqrt() * z
        })
        .collect();
    let g: Vec<f64> = (0..n).map(|i| if i >= 40 { 1.0 } else { -1.0 }).collect();
    let r = {
        let (mg, ma) = (
            g.iter().sum::<f64>() / n as f64,
            age.iter().sum::<f64>() / n as f64,
        );
        let c: f64 = g.iter().zip(&age).map(|(a, b)| (a - mg) * (b - ma)).sum();
        c / (g.iter().map(|a| (a - mg).powi(2)).sum::<f64>()
            * age.iter().map(|b| (b - ma).powi(2)).sum::<f64>())
        .sqrt()
    };
    assert!((r - 0.5).abs() < 0.15, "r(age, group) = {r}");
    let data = synth(&kernel, n, 1, 0.5, 78, |i, v, _| {
        let mut x = 0.0;
        if group_patch[v] && i >= 40 {
            x += 1.0;
        }
        if age_patch[v] {
            x += 2.0 * age[i];
        }
        x
    });
    let ages: Vec<String> = age
        .iter()
        .map(|a| format!("{:.6}", 60.0 + 8.0 * a))
        .collect();
    let detected = |formula: &str| {
        let d = design(formula, &[("group", groups.clone()), ("age", ages.clone())]);
        let r = infer(
            &responses(Response::Normal, data.clone()),
            &d,
            &d.contrast("group").unwrap(),
            &surface,
            &options(1000, 5),
            &|_, _| {},
        )
        .unwrap();
        let det: Vec<bool> = r.p_tfce_fwe.unwrap().iter().map(|&p| p < 0.05).collect();
        let share = |patch: &[bool]| {
            (0..pos.len()).filter(|&v| patch[v] && det[v]).count() as f64
                / patch.iter().filter(|x| **x).count() as f64
        };
        (share(&group_patch), share(&age_patch))
    };
    let (g_without, a_without) = detected("group");
    let (g_with, a_with) = detected("group + age");
    assert!(
        a_without > 0.5,
        "without age in the model, the age patch shows as a group effect ({a_without})"
    );
    assert!(a_with < 0.05, "with age, it vanishes ({a_with})");
    assert!(
        g_without > 0.8 && g_with > 0.8,
        "the group patch stays ({g_without}, {g_with})"
    );
}
