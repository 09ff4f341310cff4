//! Table 1 of the paper on the genus-3 C2 phantom: six affine variants of the template
//! (uniform, non-uniform, non-uniform + rotation about x and y by 10°, applied about the
//! centroid), voxelised at 0.2 mm; the template is fitted to each with the default
//! configuration. Criteria: Dice ≥ 0.99, no self-intersecting triangles, relative SD (Eq. 7) per
//! axis within 0.02 of the truth's, mean per-vertex correspondence error against the known
//! transform ≤ 0.3 × mean edge length of the truth.

use crate::support;

use glam::DMat3;
use lapshape::fit::{fit, FitConfig, NoObserver};
use lapshape::mesh::quality::{edge_stats, relative_sd};
use lapshape::shapes::phantom::c2;
use lapshape::synth::{rotation_xyz_deg, table1_case, TABLE1_CASES};
use lapshape::voxelize::{grid_around, voxelize};
use support::results::{record, table, Mode};
use support::{mean_vertex_distance, transformed};

/// The linear part of case `k` (0-based) of `synth::TABLE1_CASES`: scale, then rotate about x,
/// then about y.
fn case_linear(k: usize) -> DMat3 {
    let spec = table1_case(k + 1, 0.2);
    rotation_xyz_deg(spec.rotate_deg) * DMat3::from_diagonal(spec.scale)
}

#[test]
fn table1_cases_on_the_c2_phantom() {
    let template = c2(3000);
    let mut failures = Vec::new();
    let mut rows = Vec::new();
    for k in 0..TABLE1_CASES.len() {
        let truth = transformed(&template, case_linear(k));
        let grid = grid_around(&truth, 0.2, 2.0).unwrap();
        let mask = voxelize(&truth, grid.dims, grid.affine).unwrap();
        let r = fit(
            &template,
            &mask,
            &FitConfig::default(),
            None,
            &mut NoObserver,
        )
        .unwrap();
        let rep = &r.report;
        let qc = &rep.qc;
        let rel = relative_sd(&r.fitted, &template);
        let rel_truth = relative_sd(&truth, &template);
        let corr = mean_vertex_distance(&r.fitted, &truth);
        let edge = edge_stats(&truth).mean;
        let placed = mean_vertex_distance(&r.placed, &truth);
        rows.push(vec![
            (k + 1).to_string(),
            format!("{:.4}", qc.dice),
            qc.self_intersecting_pairs.to_string(),
            format!("{:.3}", (rel - rel_truth).abs().max_element()),
            format!("{:.2}", corr / edge),
            format!("{:.2}", placed / edge),
            rep.iterations.to_string(),
            rep.stop_reason.as_str().to_string(),
        ]);
        eprintln!(
            "case {}: it {} conv {} fact {} {:.2}s dice {:.4} selfint {} relSD {:.3?} (truth \
             {:.3?}) corr {:.3} mm = {:.2} edge, msd {:.3} p95 {:.3} placement score {:.3} \
             ambiguous {}",
            k + 1,
            rep.iterations,
            rep.converged,
            rep.solver.numeric_factorizations,
            rep.wall_seconds,
            qc.dice,
            qc.self_intersecting_pairs,
            rel,
            rel_truth,
            corr,
            corr / edge,
            qc.surface_distance.mean,
            qc.surface_distance.p95,
            rep.placement.score,
            rep.placement.ambiguous
        );
        if !(rep.converged
            && qc.dice >= 0.99
            && qc.self_intersecting_pairs == 0
            && (rel - rel_truth).abs().max_element() <= 0.02
            && corr <= 0.3 * edge)
        {
            failures.push(k + 1);
        }
    }
    record(
        "fit_table1",
        "cargo test -p lapshape --test it fit_table1",
        &table(
            &[
                "case",
                "Dice",
                "self-int. pairs",
                "max Δ relSD",
                "corr. error (mean edges)",
                "placed only (mean edges)",
                "iterations",
                "stop",
            ],
            &rows,
        ),
        Mode::Check,
    );
    assert!(
        failures.is_empty(),
        "cases failing a criterion: {failures:?}"
    );
}
