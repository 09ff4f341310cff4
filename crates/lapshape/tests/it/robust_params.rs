//! Parameter ranges: random fit-configuration values are either refused with
//! `InvalidInput` or accepted and resolved to finite values (never a panic); every key of the
//! documented TOML has its comment and parses back; parameter-sized allocations are refused
//! before they are made.

use lapshape::fit::config::FIT_PARAMS;
use lapshape::fit::{FitConfig, Length, Method};
use lapshape::glam::{DMat4, DVec3};
use lapshape::params::{Valid, Value};
use lapshape::template::{build_template_from_mask, TemplateOptions};
use lapshape::{ErrorKind, Volume};
use proptest::prelude::*;

/// Values a float key may get: ordinary ones, the range ends' neighbours and the extremes.
fn float() -> impl Strategy<Value = f64> {
    prop_oneof![
        -10.0f64..2000.0,
        1e-9f64..1e-2,
        prop::sample::select(vec![
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e300,
            -1e300,
            f64::MIN_POSITIVE,
            1e6,
            1e6 + 1.0,
            1e-3,
            0.999_999_999,
        ]),
    ]
}

fn count() -> impl Strategy<Value = usize> {
    prop_oneof![
        0usize..2000,
        prop::sample::select(vec![
            0usize,
            1,
            4,
            5,
            100_000,
            100_001,
            u32::MAX as usize,
            usize::MAX,
            usize::MAX / 2,
            1 << 53,
        ]),
    ]
}

fn length() -> impl Strategy<Value = Length> {
    prop_oneof![Just(Length::Auto), float().prop_map(Length::Mm)]
}

prop_compose! {
    fn config()(
        (affine_refinement, alpha_max, alpha_min, kappa_max, epsilon, max_iterations, beta) in
            (count(), float(), float(), count(), length(), count(), float()),
        (rings, t_sampling, t_boundary_max, t_boundary_min, fold_repair_rounds, affine_min_overlap, tangential_weight) in
            (count(), length(), length(), length(), count(), float(), float()),
        crease_relaxation in count(),
        method in prop_oneof![Just(Method::Lapshape), Just(Method::Paper)],
    ) -> FitConfig {
        FitConfig {
            method,
            affine_refinement,
            alpha_max,
            alpha_min,
            kappa_max: kappa_max.min(u32::MAX as usize) as u32,
            epsilon,
            max_iterations,
            beta,
            rings,
            t_sampling,
            t_boundary_max,
            t_boundary_min,
            fold_repair_rounds,
            affine_min_overlap,
            tangential_weight,
            crease_relaxation,
            ..FitConfig::default()
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, failure_persistence: None, ..ProptestConfig::default() })]

    /// check() accepts a configuration exactly when every key is in its documented range (and
    /// the relations hold); an accepted one resolves to finite values for any positive data
    /// and round-trips through its documented TOML; a refused one names a key.
    #[test]
    fn random_config_values(c in config(), h in 1e-3f64..10.0, edge in 0.0f64..20.0, size in 0.0f64..500.0) {
        let in_range = FIT_PARAMS.iter().all(|p| match (p.valid, (p.get)(&c)) {
            (Valid::Number(r) | Valid::NumberOrAuto(r), Value::Num(v)) => r.contains(v),
            _ => true,
        });
        match c.check() {
            Ok(()) => {
                prop_assert!(in_range);
                prop_assert!(c.alpha_max >= c.alpha_min);
                let text = c.to_documented_toml();
                prop_assert_eq!(FitConfig::from_toml_str(&text).unwrap(), c.clone());
                match c.resolve(h, edge, size) {
                    Ok(r) => {
                        for v in [r.t_sampling, r.t_boundary_max, r.t_boundary_min, r.schedule.epsilon, r.beta] {
                            prop_assert!(v.is_finite() && v > 0.0, "{v} in {r:?}");
                        }
                        prop_assert!(r.t_boundary_min <= r.t_boundary_max);
                        prop_assert!(r.t_boundary_max / r.t_sampling <= lapshape::fit::config::MAX_SEARCH_STEPS);
                        for a in [r.schedule.alpha(0), r.schedule.alpha(r.schedule.kappa_max)] {
                            prop_assert!(a.is_finite() && a > 0.0);
                            let g = r.tangential_weight_at(a);
                            prop_assert!((0.0..=1.0).contains(&g), "γ = {g} at α = {a}");
                        }
                    }
                    Err(e) => prop_assert_eq!(e.kind(), ErrorKind::InvalidInput, "{}", e),
                }
            }
            Err(e) => {
                prop_assert_eq!(e.kind(), ErrorKind::InvalidInput);
                let named = FIT_PARAMS.iter().any(|p| e.message().contains(p.key.rsplit('.').next().unwrap()));
                prop_assert!(named, "{}", e.message());
            }
        }
    }
}

/// Every printed key has a table entry (a key added to FitConfig without one fails here), and
/// the documented TOML parses to the same configuration.
#[test]
fn every_config_key_is_documented() {
    let c = FitConfig::default();
    let plain = c.to_toml_string();
    let doc = c.to_documented_toml();
    assert_eq!(FitConfig::from_toml_str(&doc).unwrap(), c);
    let mut table = String::new();
    let mut n = 0;
    for line in plain.lines().map(str::trim) {
        if line.starts_with('[') {
            table = line.trim_matches(|c| c == '[' || c == ']').to_string();
        } else if let Some((k, _)) = line.split_once('=') {
            let k = k.trim();
            let path = if table.is_empty() {
                k.to_string()
            } else {
                format!("{table}.{k}")
            };
            assert!(
                FIT_PARAMS.iter().any(|p| p.key == path),
                "{path} has no entry in FIT_PARAMS"
            );
            n += 1;
        }
    }
    assert_eq!(doc.matches("# default: ").count(), n, "{doc}");
    assert!(
        doc.contains("# default: 1; valid: (0, 1]\nbeta = 1"),
        "{doc}"
    );
    assert!(
        doc.contains("# default: \"auto\"; valid: \"auto\" or (0, 100] mm\nepsilon = \"auto\""),
        "{doc}"
    );
}

/// A σ within the range on a grid so fine that the 3σ padding would need far more than the
/// memory cap: refused with TooLarge, at once (the old code allocated it: 448 GB at σ = 1000 mm
/// on 1 × 1 × 2 mm voxels).
#[test]
fn regression_template_smoothing_memory_is_checked_before_allocating() {
    let mut data = vec![0u8; 8 * 8 * 8];
    for k in 2..6 {
        for j in 2..6 {
            for i in 2..6 {
                data[i + 8 * (j + 8 * k)] = 1;
            }
        }
    }
    let mask = Volume::new([8, 8, 8], data, DMat4::from_scale(DVec3::splat(0.005))).unwrap();
    let opts = TemplateOptions {
        smoothing_sigma_mm: 10.0,
        ..TemplateOptions::default()
    };
    let t = std::time::Instant::now();
    let e = build_template_from_mask(&mask, &opts).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::TooLarge, "{e}");
    assert!(
        e.message().contains("σ = 10 mm") && e.message().contains("GiB"),
        "{e}"
    );
    assert!(t.elapsed().as_secs_f64() < 1.0);
    let e = build_template_from_mask(
        &mask,
        &TemplateOptions {
            smoothing_sigma_mm: 1000.0,
            ..TemplateOptions::default()
        },
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidInput);
    assert!(
        e.message().contains("smoothing_sigma_mm = 1000") && e.message().contains("[0, 10] mm"),
        "{e}"
    );
    let e = build_template_from_mask(
        &mask,
        &TemplateOptions {
            target_vertices: 100_000_000,
            ..TemplateOptions::default()
        },
    )
    .unwrap_err();
    assert!(e.message().contains("target_vertices = 100000000"), "{e}");
}
