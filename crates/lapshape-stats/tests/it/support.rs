//! Shared builders: synthetic surfaces, designs and responses.

use faer::Mat;
use glam::DVec3;
use lapshape::shapes::icosphere;
use lapshape_stats::design::{Design, Variables};
use lapshape_stats::glm::Response;
use lapshape_stats::inference::{infer, ContrastResult, InferenceOptions, Responses};
use lapshape_stats::surface::Surface;

/// An icosphere of radius 20 mm.
pub fn sphere(level: u32) -> (Vec<DVec3>, Vec<[u32; 3]>, Surface) {
    let m = icosphere(level, 20.0, DVec3::ZERO);
    let s = Surface::new(m.positions(), m.faces()).unwrap();
    (m.positions().to_vec(), m.faces().to_vec(), s)
}

/// A variables table from columns.
pub fn variables(columns: &[(&str, Vec<String>)]) -> Variables {
    let n = columns[0].1.len();
    let mut csv = String::from("id");
    for (name, _) in columns {
        csv.push(',');
        csv.push_str(name);
    }
    csv.push('\n');
    for i in 0..n {
        csv.push_str(&format!("s{i:03}"));
        for (_, v) in columns {
            csv.push(',');
            csv.push_str(&v[i]);
        }
        csv.push('\n');
    }
    Variables::parse(csv.as_bytes()).unwrap()
}

/// Two groups `a` (first n1) and `b` (next n2).
pub fn two_groups(n1: usize, n2: usize) -> Vec<String> {
    (0..n1 + n2)
        .map(|i| if i < n1 { "a".into() } else { "b".into() })
        .collect()
}

/// The design of `formula` on `columns`.
pub fn design(formula: &str, columns: &[(&str, Vec<String>)]) -> Design {
    Design::new(formula, &variables(columns)).unwrap()
}

/// Wrap a data matrix.
pub fn responses(response: Response, data: Mat<f64>) -> Responses {
    Responses { response, data }
}

/// Dice of two vertex sets given as masks.
pub fn dice(a: &[bool], b: &[bool]) -> f64 {
    let inter = a.iter().zip(b).filter(|(x, y)| **x && **y).count() as f64;
    let total = (a.iter().filter(|x| **x).count() + b.iter().filter(|x| **x).count()) as f64;
    if total == 0.0 {
        1.0
    } else {
        2.0 * inter / total
    }
}

/// The test of the model's `group` term on `data` (no progress output).
pub fn test_group(
    response: Response,
    data: Mat<f64>,
    d: &Design,
    surface: &Surface,
    opts: &InferenceOptions,
) -> ContrastResult {
    let c = d.contrast("group").unwrap();
    infer(&responses(response, data), d, &c, surface, opts, &|_, _| {}).unwrap()
}
