//! Robustness of the text readers: landmark CSV (`io::landmarks`) and the fit configuration TOML
//! (`fit::FitConfig::from_toml_str`). Generated lines and tables must give `Ok` with values that
//! satisfy the documented constraints, or a typed error naming the line or key — never a panic.

use glam::DVec3;
use lapshape::fit::FitConfig;
use lapshape::io::landmarks::{parse_landmarks, read_landmarks};
use lapshape::shapes::icosphere;
use lapshape::ErrorKind;
use proptest::prelude::*;

fn mesh() -> lapshape::Mesh {
    icosphere(1, 3.0, DVec3::ZERO)
}

#[test]
fn landmark_index_out_of_range_names_the_line() {
    let m = mesh();
    let n = m.n_vertices();
    let e = parse_landmarks(&format!("name,index\na,0\nb,{n}\n"), &m).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidInput);
    assert!(e.message().contains("line 3"), "{e}");
    assert!(e.message().contains(&n.to_string()), "{e}");
    for bad in ["-1", "1e3", "4294967296", "18446744073709551616", "1.5", ""] {
        let e = parse_landmarks(&format!("a,0\nb,{bad}\n"), &m).unwrap_err();
        assert!(
            matches!(e.kind(), ErrorKind::InvalidInput | ErrorKind::Format),
            "{bad}: {e}"
        );
        assert!(e.message().contains("line 2"), "{bad}: {e}");
    }
}

#[test]
fn landmark_malformed_lines_are_format_errors() {
    let m = mesh();
    for (text, line) in [
        ("a,1,2\n", 1),
        ("a,0\nb,1,2,3,4,5,6\n", 2),
        ("a,0\n,1\n", 2),
        ("a,0\nb,1,nan,3\n", 2),
        ("a,0\nb,inf,2,3\n", 2),
        ("a,0\nb,x,2,3\n", 2),
        ("a,0\nb\n", 2),
    ] {
        let e = parse_landmarks(text, &m).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Format, "{text:?}: {e}");
        assert!(
            e.message().contains(&format!("line {line}")),
            "{text:?}: {e}"
        );
    }
}

#[test]
fn landmark_files_that_are_not_utf8_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("lm.csv");
    std::fs::write(&p, b"a,0\n\xff\xfe,1\n").unwrap();
    let e = read_landmarks(&p, &mesh()).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Format);
    assert_eq!(e.path(), Some(p.as_path()));
    let p2 = dir.path().join("bad.csv");
    std::fs::write(&p2, b"a,99999\n").unwrap();
    let e = read_landmarks(&p2, &mesh()).unwrap_err();
    assert!(e.to_string().contains("bad.csv"), "{e}");
}

#[test]
fn config_bad_values_are_invalid_input() {
    for (text, word) in [
        ("alpha_maxx = 3\n", "alpha_maxx"),
        ("alpha_max = \"big\"\n", "alpha_max"),
        ("epsilon = -0.1\n", "epsilon"),
        ("epsilon = 0\n", "epsilon"),
        ("epsilon = nan\n", "epsilon"),
        ("epsilon = \"huge\"\n", "epsilon"),
        ("alpha_min = 5\nalpha_max = 2\n", "alpha_max"),
        ("alpha_min = 0\n", "alpha_min"),
        ("alpha_min = -inf\n", "alpha_min"),
        ("alpha_max = inf\n", "alpha_max"),
        ("kappa_max = 0\n", "kappa_max"),
        ("kappa_max = -1\n", "kappa_max"),
        ("max_iterations = 0\n", "max_iterations"),
        ("beta = 0\n", "beta"),
        ("beta = nan\n", "beta"),
        ("rings = 0\n", "rings"),
        ("t_sampling = -1\n", "t_sampling"),
        ("t_boundary_max = inf\n", "t_boundary_max"),
        ("init = { mode = \"sideways\" }\n", "init"),
        ("alpha_max = 3\nalpha_max = 4\n", "alpha_max"),
        ("[alpha_max]\n", "alpha_max"),
        ("= 3\n", "invalid"),
    ] {
        let e = FitConfig::from_toml_str(text).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidInput, "{text:?}: {e}");
        assert!(
            e.message().contains(word),
            "{text:?} should mention {word}: {e}"
        );
    }
}

const KEYS: &[&str] = &[
    "init",
    "affine_refinement",
    "alpha_max",
    "alpha_min",
    "kappa_max",
    "epsilon",
    "max_iterations",
    "beta",
    "rings",
    "laplacian_reference",
    "t_sampling",
    "t_boundary_max",
    "t_boundary_min",
    "guard",
    "solver",
    "bogus",
];

fn toml_value() -> impl Strategy<Value = String> {
    prop_oneof![
        (-5.0f64..50.0).prop_map(|v| format!("{v:?}")),
        (-3i64..20).prop_map(|v| v.to_string()),
        prop::sample::select(vec![
            "nan",
            "inf",
            "-inf",
            "\"auto\"",
            "\"none\"",
            "true",
            "[1, 2]",
            "{ mode = \"none\" }",
            "{ mode = \"com\" }",
            "{ mode = \"moments_scale\", isotropic = true }",
            "\"\"",
            "1e400",
            "9223372036854775807",
            "18446744073709551616",
            "\"template\"",
            "{ mm = 1.0 }",
        ])
        .prop_map(String::from),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1500, failure_persistence: None, ..ProptestConfig::default() })]

    /// Random tables: an accepted configuration satisfies every documented constraint.
    #[test]
    fn generated_configs(entries in prop::collection::vec((prop::sample::select(KEYS.to_vec()), toml_value()), 0..6)) {
        let text: String = entries.iter().map(|(k, v)| format!("{k} = {v}\n")).collect();
        match FitConfig::from_toml_str(&text) {
            Ok(c) => {
                prop_assert!(c.alpha_min > 0.0 && c.alpha_min.is_finite());
                prop_assert!(c.alpha_max >= c.alpha_min && c.alpha_max.is_finite());
                prop_assert!(c.kappa_max >= 1 && c.max_iterations >= 1 && c.rings >= 1);
                prop_assert!(c.beta > 0.0 && c.beta.is_finite());
                // An accepted configuration round-trips through its TOML form.
                let again = FitConfig::from_toml_str(&c.to_toml_string()).unwrap();
                prop_assert_eq!(again, c);
            }
            Err(e) => prop_assert_eq!(e.kind(), ErrorKind::InvalidInput),
        }
    }

    /// Random bytes as a configuration never panic.
    #[test]
    fn random_config_text(s in "\\PC{0,80}") {
        if let Err(e) = FitConfig::from_toml_str(&s) {
            prop_assert_eq!(e.kind(), ErrorKind::InvalidInput);
        }
    }

    /// Random landmark lines: accepted landmarks refer to existing vertices (and faces).
    #[test]
    fn generated_landmark_lines(lines in prop::collection::vec(prop::collection::vec(prop_oneof![
        (0i64..200).prop_map(|v| v.to_string()),
        (-10.0f64..10.0).prop_map(|v| format!("{v}")),
        prop::sample::select(vec!["a", "\"b\"", "", " ", "nan", "-1", "#", "\"", "1e999", "name", "x"]).prop_map(String::from),
    ], 0..10), 0..6)) {
        let m = mesh();
        let text: String = lines.iter().map(|l| l.join(",") + "\n").collect();
        match parse_landmarks(&text, &m) {
            Ok(lms) => {
                for l in lms {
                    prop_assert!((l.vertex as usize) < m.n_vertices());
                    // A surface point (a `name,x,y,z` line or the written nine-field form) is a
                    // face of the mesh with barycentric weights, so it has a finite position.
                    if let Some(sp) = l.surface {
                        prop_assert!((sp.face as usize) < m.n_faces());
                        prop_assert!(sp.weights.iter().all(|w| *w >= 0.0));
                        prop_assert!((sp.weights.iter().sum::<f64>() - 1.0).abs() < 1e-9);
                    }
                    prop_assert!(l.position(&m).unwrap().is_finite());
                    prop_assert!(l.snap_distance.is_finite() && l.snap_distance >= 0.0);
                    prop_assert!(!l.name.is_empty());
                }
            }
            Err(e) => {
                prop_assert!(matches!(e.kind(), ErrorKind::Format | ErrorKind::InvalidInput), "{}", e);
                prop_assert!(e.message().starts_with("line "), "{}", e);
            }
        }
    }
}
