//! Real data: a template made from one VerSe vertebra label (verse004, label 20, L1: the
//! remeshed surface of its smoothed mask, as `lapshape template` makes it) fitted to each of the
//! other eight labels in the scan's own grid (PIR, 1×1×2 mm) with the default configuration:
//! every fit converges, reaches Dice ≥ 0.90 and has no self-intersecting triangle pairs.

use crate::support;

use support::results::{record, table, Mode};
use support::{verse_template, VERSE_SEG as SEG};

use lapshape::fit::{fit, FitConfig, NoObserver};
use lapshape::image::label::{select, LabelSelector};
use lapshape::io::image::read_image;
use lapshape::mesh::self_intersections::count_self_intersections;

#[test]
fn verse_vertebra_template_fits_the_other_eight_labels() {
    let image = read_image(std::path::Path::new(SEG)).unwrap().volume;
    let template = verse_template(&image);
    assert_eq!(count_self_intersections(&template), 0);
    eprintln!("template: {} vertices", template.n_vertices());
    let cfg = FitConfig::default();
    let mut failures = Vec::new();
    let mut rows = Vec::new();
    for label in (16..=24).filter(|&l| l != 20) {
        let mask = select(&image, &LabelSelector::Label(label as f64));
        let r = fit(&template, &mask, &cfg, None, &mut NoObserver).unwrap();
        let q = &r.report.qc;
        eprintln!(
            "label {label}: it {} conv {} dice {:.4} self-int {} flipped {} msd {:.3} p95 {:.3} \
             placement score {:.3} rotation {:.1}° {:.2}s",
            r.report.iterations,
            r.report.converged,
            q.dice,
            q.self_intersecting_pairs,
            q.flipped_faces,
            q.surface_distance.mean,
            q.surface_distance.p95,
            r.report.placement.score,
            r.report.placement.rotation_angle_deg,
            r.report.wall_seconds
        );
        rows.push(vec![
            label.to_string(),
            format!("{:.4}", q.dice),
            q.self_intersecting_pairs.to_string(),
            q.flipped_faces.to_string(),
            format!(
                "{:.2} / {:.2}",
                q.surface_distance.mean, q.surface_distance.p95
            ),
            format!("{:.1}", r.report.placement.rotation_angle_deg),
            r.report.iterations.to_string(),
            r.report.stop_reason.as_str().to_string(),
        ]);
        // The QC count (taken from the fold check's incremental checker) equals the full test on
        // the output.
        let pairs = count_self_intersections(&r.fitted);
        assert_eq!(pairs, q.self_intersecting_pairs);
        // Same scan, same patient orientation: the placement must not flip the vertebra.
        if !(r.report.converged
            && q.dice >= 0.90
            && pairs == 0
            && r.report.placement.rotation_angle_deg < 60.0)
        {
            failures.push((label, r.report.converged, q.dice, pairs));
        }
    }
    record(
        "fit_verse",
        "cargo test -p lapshape --test it fit_verse",
        &table(
            &[
                "label",
                "Dice",
                "self-int. pairs",
                "flipped faces",
                "surface distance mean / p95, mm (symmetric)",
                "placement rotation, °",
                "iterations",
                "stop",
            ],
            &rows,
        ),
        Mode::Check,
    );
    assert!(
        failures.is_empty(),
        "labels failing a criterion (label, converged, dice, self-intersecting pairs): {failures:?}"
    );
}
