//! The per-vertex statistics against their textbook formulas (a second construction).

use faer::Mat;
use glam::{DMat3, DVec3};
use lapshape_stats::glm::{Response, Statistic};
use lapshape_stats::inference::{infer, InferenceOptions};
use lapshape_stats::synthetic::subject_rng;
use rand_distr::{Distribution, StandardNormal};

use crate::support::{design, responses, sphere, test_group, two_groups};

fn observed_only() -> InferenceOptions {
    InferenceOptions {
        permutations: 1,
        tfce: None,
        cluster_p: None,
        ..Default::default()
    }
}

fn gaussian(n: usize, m: usize, seed: u64) -> Mat<f64> {
    let mut rng = subject_rng(seed, 0);
    Mat::from_fn(n, m, |_, _| StandardNormal.sample(&mut rng))
}

#[test]
fn t_is_the_pooled_two_sample_t_and_the_regression_slope_t() {
    let (_, _, surface) = sphere(0);
    let (n1, n2) = (7, 9);
    let groups = two_groups(n1, n2);
    let d = design("group", &[("group", groups)]);
    let data = gaussian(n1 + n2, 12, 1);
    let mut data2 = data.clone();
    for i in n1..n1 + n2 {
        for v in 0..12 {
            data2[(i, v)] += 0.8 + 0.1 * v as f64;
        }
    }
    let r = test_group(
        Response::Normal,
        data2.clone(),
        &d,
        &surface,
        &observed_only(),
    );
    assert_eq!(r.statistic, Statistic::T);
    for v in 0..12 {
        let a: Vec<f64> = (0..n1).map(|i| data2[(i, v)]).collect();
        let b: Vec<f64> = (n1..n1 + n2).map(|i| data2[(i, v)]).collect();
        let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
        let ss = |x: &[f64]| x.iter().map(|y| (y - mean(x)).powi(2)).sum::<f64>();
        let sp = ((ss(&a) + ss(&b)) / (n1 + n2 - 2) as f64).sqrt();
        let t = (mean(&b) - mean(&a)) / (sp * (1.0 / n1 as f64 + 1.0 / n2 as f64).sqrt());
        assert!(
            (r.stat[v] - t).abs() < 1e-10 * t.abs().max(1.0),
            "{} vs {t}",
            r.stat[v]
        );
        assert!((r.effect[v] - (mean(&b) - mean(&a))).abs() < 1e-12);
    }
    // Simple regression: t = r √(ν / (1 − r²)).
    let n = 16;
    let age: Vec<f64> = (0..n)
        .map(|i| 50.0 + 1.7 * i as f64 + (i % 3) as f64)
        .collect();
    let d = design(
        "age",
        &[("age", age.iter().map(|a| a.to_string()).collect())],
    );
    let r = infer(
        &responses(Response::Normal, data.clone()),
        &d,
        &d.contrast("age").unwrap(),
        &surface,
        &observed_only(),
        &|_, _| {},
    )
    .unwrap();
    for v in 0..12 {
        let y: Vec<f64> = (0..n).map(|i| data[(i, v)]).collect();
        let (ma, my) = (
            age.iter().sum::<f64>() / n as f64,
            y.iter().sum::<f64>() / n as f64,
        );
        let sxy: f64 = age.iter().zip(&y).map(|(a, y)| (a - ma) * (y - my)).sum();
        let sxx: f64 = age.iter().map(|a| (a - ma).powi(2)).sum();
        let syy: f64 = y.iter().map(|y| (y - my).powi(2)).sum();
        let rr = sxy / (sxx * syy).sqrt();
        let t = rr * ((n - 2) as f64 / (1.0 - rr * rr)).sqrt();
        assert!((r.stat[v] - t).abs() < 1e-9 * t.abs().max(1.0));
        // Parametric p of a t: checked against a tabulated quantile (t₁₄, 0.975 = 2.144787).
    }
    let p = Statistic::T.p_value(2.144_786_7, 1, 14);
    assert!((p - 0.05).abs() < 1e-6, "{p}");
    assert!((Statistic::T.threshold(0.05, 1, 14) - 2.144_786_7).abs() < 1e-5);
}

#[test]
fn f_is_the_one_way_anova_f() {
    let (_, _, surface) = sphere(0);
    let groups: Vec<String> = (0..18)
        .map(|i| ["x", "y", "z"][i % 3].to_string())
        .collect();
    let d = design("group", &[("group", groups)]);
    let data = gaussian(18, 12, 2);
    let r = test_group(
        Response::Normal,
        data.clone(),
        &d,
        &surface,
        &observed_only(),
    );
    assert_eq!((r.statistic, r.q, r.nu), (Statistic::F, 2, 15));
    for v in 0..12 {
        let y: Vec<f64> = (0..18).map(|i| data[(i, v)]).collect();
        let grand = y.iter().sum::<f64>() / 18.0;
        let (mut ssb, mut ssw) = (0.0, 0.0);
        for g in 0..3 {
            let m: Vec<f64> = (0..18).filter(|i| i % 3 == g).map(|i| y[i]).collect();
            let mean = m.iter().sum::<f64>() / 6.0;
            ssb += 6.0 * (mean - grand).powi(2);
            ssw += m.iter().map(|x| (x - mean).powi(2)).sum::<f64>();
        }
        let f = (ssb / 2.0) / (ssw / 15.0);
        assert!((r.stat[v] - f).abs() < 1e-9 * f.max(1.0));
    }
    // F(2, 15) at 0.95 is 3.68232.
    assert!((Statistic::F.threshold(0.05, 2, 15) - 3.682_32).abs() < 1e-4);
}

#[test]
fn hotelling_and_pillai_match_the_sscp_formulas() {
    let (_, _, surface) = sphere(0);
    let (n1, n2) = (8, 10);
    let n = n1 + n2;
    let d = design("group", &[("group", two_groups(n1, n2))]);
    let data = gaussian(n, 36, 3);
    let r = test_group(
        Response::Vector,
        data.clone(),
        &d,
        &surface,
        &observed_only(),
    );
    assert_eq!(r.statistic, Statistic::T2);
    let at = |i: usize, v: usize| {
        DVec3::new(data[(i, 3 * v)], data[(i, 3 * v + 1)], data[(i, 3 * v + 2)])
    };
    let outer = |a: DVec3, b: DVec3| DMat3::from_cols(a * b.x, a * b.y, a * b.z);
    for v in 0..12 {
        let ma = (0..n1).map(|i| at(i, v)).sum::<DVec3>() / n1 as f64;
        let mb = (n1..n).map(|i| at(i, v)).sum::<DVec3>() / n2 as f64;
        let mut w = DMat3::ZERO;
        for i in 0..n {
            let m = if i < n1 { ma } else { mb };
            w += outer(at(i, v) - m, at(i, v) - m);
        }
        let s = w * (1.0 / (n - 2) as f64);
        let dlt = mb - ma;
        let t2 = (n1 * n2) as f64 / n as f64 * dlt.dot(s.inverse() * dlt);
        assert!(
            (r.stat[v] - t2).abs() < 1e-9 * t2.max(1.0),
            "{} vs {t2}",
            r.stat[v]
        );
        for c in 0..3 {
            assert!((r.effect[3 * v + c] - dlt[c]).abs() < 1e-12);
        }
    }
    // Three groups: Pillai's trace V = tr(H (H + E)⁻¹) from the between and within SSCP.
    let groups: Vec<String> = (0..n).map(|i| ["x", "y", "z"][i % 3].to_string()).collect();
    let d = design("group", &[("group", groups)]);
    let r = test_group(
        Response::Vector,
        data.clone(),
        &d,
        &surface,
        &observed_only(),
    );
    assert_eq!(r.statistic, Statistic::PillaiF);
    for v in 0..12 {
        let grand = (0..n).map(|i| at(i, v)).sum::<DVec3>() / n as f64;
        let (mut h, mut e) = (DMat3::ZERO, DMat3::ZERO);
        for g in 0..3 {
            let idx: Vec<usize> = (0..n).filter(|i| i % 3 == g).collect();
            let m = idx.iter().map(|&i| at(i, v)).sum::<DVec3>() / idx.len() as f64;
            h += outer(m - grand, m - grand) * idx.len() as f64;
            for &i in &idx {
                e += outer(at(i, v) - m, at(i, v) - m);
            }
        }
        let hm = h * (h + e).inverse();
        let pillai = hm.x_axis.x + hm.y_axis.y + hm.z_axis.z;
        // s = 2, m = 0, k = (15 − 4)/2: F = (2k + 3)/3 · V/(2 − V).
        let k = (15.0 - 4.0) / 2.0;
        let f = (2.0 * k + 3.0) / 3.0 * pillai / (2.0 - pillai);
        assert!(
            (r.stat[v] - f).abs() < 1e-9 * f.max(1.0),
            "{} vs {f}",
            r.stat[v]
        );
        assert!((r.partial_r2[v] - pillai / 2.0).abs() < 1e-9);
    }
}
