//! Templates from the nine VerSe verse004 vertebrae (labels 16–24, 1×1×2 mm) at 3000 vertices:
//! each is closed, manifold, genus 1 (after smoothing), within 5 % of the requested count, of
//! regular edge lengths (CV ≤ 0.25), free of self-intersections, and covers its own label with
//! Dice ≥ 0.90 on the scan's grid.

use crate::support::results;

use lapshape::image::label::LabelSelector;
use lapshape::io::image::read_image;
use lapshape::mesh::checks::analyze;
use lapshape::mesh::self_intersections::count_self_intersections;
use lapshape::template::{build_template, TemplateOptions};
use lapshape::voxelize::voxelize_like;
use lapshape::Volume;
use results::{record, table, Mode};

const SEG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../data/verse004-thoracolumbar/sub-verse004_seg-vert_msk.nii.gz"
);

fn dice(a: &Volume<u8>, b: &[bool]) -> f64 {
    let (mut ab, mut na, mut nb) = (0usize, 0usize, 0usize);
    for (&x, &y) in a.data().iter().zip(b) {
        ab += (x != 0 && y) as usize;
        na += (x != 0) as usize;
        nb += y as usize;
    }
    2.0 * ab as f64 / (na + nb) as f64
}

#[test]
fn every_verse_vertebra_gives_a_regular_genus_one_template() {
    let img = read_image(std::path::Path::new(SEG)).unwrap().volume;
    let opts = TemplateOptions {
        target_vertices: 3000,
        ..TemplateOptions::default()
    };
    let mut rows = Vec::new();
    for label in 16..=24 {
        let t = std::time::Instant::now();
        let sel = LabelSelector::Label(label as f64);
        let r = build_template(&img, &sel, &opts).unwrap();
        let m = &r.mesh;
        let rep = analyze(m);
        let truth: Vec<bool> = img.data().iter().map(|&v| sel.matches(v)).collect();
        let d = dice(&voxelize_like(m, &img).unwrap(), &truth);
        let q = &r.report;
        eprintln!(
            "label {label}: genus raw {:?} → {}, comps {} {:?}, V {} → dec {:?} → {}, CV {:.3} → {:.3}, \
             min angle {:.2}° → {:.2}°, Dice {d:.4}, {:.2} s ({:?})",
            q.genus_unsmoothed,
            q.genus,
            q.components,
            q.discarded_component_vertices,
            q.extracted.vertices,
            q.decimated.as_ref().map(|s| s.vertices),
            m.n_vertices(),
            q.extracted.edges.cv,
            q.result.edges.cv,
            q.extracted.min_angle_deg,
            q.result.min_angle_deg,
            t.elapsed().as_secs_f64(),
            q.timings,
        );
        rows.push(vec![
            label.to_string(),
            format!("{:.2}", q.sigma_used_mm),
            format!(
                "{} → {}",
                q.genus_unsmoothed
                    .map_or("—".to_string(), |g| g.to_string()),
                q.genus
            ),
            format!("{} → {}", q.extracted.vertices, m.n_vertices()),
            format!("{:.3} → {:.3}", q.extracted.edges.cv, q.result.edges.cv),
            format!(
                "{:.2} → {:.1}",
                q.extracted.min_angle_deg, q.result.min_angle_deg
            ),
            format!("{d:.4}"),
        ]);
        assert!(
            rep.closed && rep.edge_manifold && rep.vertex_manifold,
            "label {label}"
        );
        assert!(rep.consistently_oriented && rep.outward, "label {label}");
        assert_eq!(rep.genus, Some(1), "label {label}");
        assert_eq!(rep.components, 1, "label {label}");
        let dv = (m.n_vertices() as f64 / 3000.0 - 1.0).abs();
        assert!(dv <= 0.05, "label {label}: {} vertices", m.n_vertices());
        assert!(
            q.result.edges.cv <= 0.25,
            "label {label}: CV {}",
            q.result.edges.cv
        );
        assert!(q.result.edges.cv < q.extracted.edges.cv, "label {label}");
        assert_eq!(count_self_intersections(m), 0, "label {label}");
        assert!(d >= 0.90, "label {label}: Dice {d}");
    }
    record(
        "template_verse",
        "cargo test -p lapshape --test it template_verse",
        &table(
            &[
                "label",
                "σ used, mm",
                "genus raw → smoothed",
                "vertices extracted → final",
                "edge-length CV",
                "minimum angle, °",
                "Dice vs label",
            ],
            &rows,
        ),
        Mode::Check,
    );
}

#[test]
fn the_genus_search_raises_sigma_until_the_vertebra_has_genus_one() {
    // Label 20 keeps spurious handles at σ = 1 mm (genus 2, measured); asking for genus 1 makes
    // build_template raise σ in 0.25 mm steps until the handles close (at 1.5 mm, measured).
    let img = read_image(std::path::Path::new(SEG)).unwrap().volume;
    let sel = LabelSelector::Label(20.0);
    let base = TemplateOptions {
        smoothing_sigma_mm: 1.0,
        decimate: false,
        remesh: false,
        ..TemplateOptions::default()
    };
    let plain = build_template(&img, &sel, &base).unwrap();
    assert!(plain.report.genus > 1, "genus {}", plain.report.genus);
    assert_eq!(plain.report.sigma_used_mm, 1.0);
    let searched = TemplateOptions {
        expected_genus: Some(1),
        ..base.clone()
    };
    let r = build_template(&img, &sel, &searched).unwrap();
    assert_eq!(r.report.genus, 1);
    assert_eq!(analyze(&r.mesh).genus, Some(1));
    assert!(r.report.sigma_used_mm > 1.0 && r.report.sigma_used_mm <= 3.0);
    // A genus no smoothing can reach is an error that names the tried values.
    let impossible = TemplateOptions {
        expected_genus: Some(5),
        max_sigma_mm: 1.5,
        ..base
    };
    let e = build_template(&img, &sel, &impossible).unwrap_err();
    assert_eq!(e.kind(), lapshape::ErrorKind::InvalidMesh);
    assert!(e.message().contains("σ 1.5 mm"), "{}", e.message());
    // An absent label is an image error.
    let e = build_template(
        &img,
        &LabelSelector::Label(99.0),
        &TemplateOptions::default(),
    )
    .unwrap_err();
    assert_eq!(e.kind(), lapshape::ErrorKind::InvalidImage);
}
