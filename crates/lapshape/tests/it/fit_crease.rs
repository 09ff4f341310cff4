//! The crease relaxation (`crease_relaxation`, docs/correspondence.md, Folded edges) on real
//! anatomy: the 3,000-vertex VerSe L1 template fitted to T9 and L5 of the same scan with the
//! default configuration folds a few edges where no boundary target holds the mesh; with
//! `crease_relaxation = 2` the fit loop's result is the same and only the relaxed regions move,
//! the folded edges fall to at most a quarter, Dice stays within 0.003 and no self-intersection
//! appears. The report's counts agree with an independent count on the output mesh.

use crate::support;

use support::{verse_template, VERSE_SEG as SEG};

use lapshape::fit::{fit, FitConfig, NoObserver};
use lapshape::image::label::{select, LabelSelector};
use lapshape::io::image::read_image;
use lapshape::mesh::quality::folded_edges;
use lapshape::mesh::self_intersections::count_self_intersections;

#[test]
fn crease_relaxation_unfolds_verse_fits_and_moves_only_their_regions() {
    let image = read_image(std::path::Path::new(SEG)).unwrap().volume;
    let template = verse_template(&image);
    // The default relaxes two rings; the same fit without it is the reference.
    let relaxed_cfg = FitConfig::default();
    assert_eq!(relaxed_cfg.crease_relaxation, 2);
    let plain_cfg = FitConfig {
        crease_relaxation: 0,
        ..FitConfig::default()
    };
    let (mut before, mut after) = (0, 0);
    for label in [16.0, 24.0] {
        let mask = select(&image, &LabelSelector::Label(label));
        let a = fit(&template, &mask, &plain_cfg, None, &mut NoObserver).unwrap();
        let b = fit(&template, &mask, &relaxed_cfg, None, &mut NoObserver).unwrap();
        assert!(a.report.crease_relaxation.is_none());
        let c = b.report.crease_relaxation.expect("the relaxation's record");
        let (qa, qb) = (&a.report.qc, &b.report.qc);
        eprintln!(
            "label {label}: folded {} -> {} ({c:?}), Dice {:.4} -> {:.4}, flipped {} -> {}",
            qa.folded_edges, qb.folded_edges, qa.dice, qb.dice, qa.flipped_faces, qb.flipped_faces
        );
        // The counts: the report's, the relaxation's and an independent count on the meshes.
        assert_eq!(qa.folded_edges, folded_edges(&a.fitted));
        assert_eq!(c.folded_before, qa.folded_edges);
        assert_eq!(qb.folded_edges, folded_edges(&b.fitted));
        assert_eq!(c.folded_after, qb.folded_edges);
        // The fit loop is the same; only the relaxed regions moved.
        assert_eq!(a.report.iterations, b.report.iterations);
        let moved = (0..a.fitted.n_vertices())
            .filter(|&v| a.fitted.positions()[v] != b.fitted.positions()[v])
            .count();
        assert_eq!(moved, c.moved);
        assert!(c.moved * 10 < template.n_vertices(), "{c:?}");
        // Surface and validity.
        assert!(qb.dice >= qa.dice - 0.003, "{} vs {}", qb.dice, qa.dice);
        assert_eq!(qb.self_intersecting_pairs, 0);
        assert_eq!(count_self_intersections(&b.fitted), 0);
        before += qa.folded_edges;
        after += qb.folded_edges;
    }
    assert!(
        before > 0,
        "the default fits have no folded edge: nothing was tested"
    );
    assert!(after * 4 <= before, "{before} -> {after}");
}
