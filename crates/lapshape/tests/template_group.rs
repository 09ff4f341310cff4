//! A group template from the nine VerSe verse004 vertebrae (labels 16–24): moment alignment to
//! the reference, mean shape image, extraction and remeshing give a closed genus-1 manifold; the
//! alignment recovers a known similarity; a refinement round (two vertebrae, a coarse template, to
//! keep the test fast) fits the group template back to each with Dice ≥ 0.85 and averages.

use glam::{DMat3, DMat4, DVec3};
use lapshape::image::label::{select, LabelSelector};
use lapshape::io::image::read_image;
use lapshape::mesh::checks::analyze;
use lapshape::mesh::self_intersections::count_self_intersections;
use lapshape::template::{group_template, GroupOptions, ReferenceChoice, TemplateOptions};
use lapshape::Volume;

const SEG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../data/verse004-thoracolumbar/sub-verse004_seg-vert_msk.nii.gz"
);

#[test]
fn nine_vertebrae_give_a_genus_one_group_template() {
    let img = read_image(std::path::Path::new(SEG)).unwrap().volume;
    let masks: Vec<Volume<u8>> = (16..=24)
        .map(|l| select(&img, &LabelSelector::Label(l as f64)))
        .collect();
    let opts = GroupOptions {
        template: TemplateOptions {
            target_vertices: 3000,
            expected_genus: Some(1),
            ..TemplateOptions::default()
        },
        ..GroupOptions::default()
    };
    let t = std::time::Instant::now();
    let g = group_template(&masks, &opts).unwrap();
    let m = &g.template.mesh;
    let a = analyze(m);
    let q = &g.template.report;
    eprintln!(
        "group: ref {}, dice {:?}, V {}, CV {:.3} → {:.3}, min angle {:.2}° → {:.2}°, refine {:?}, \
         align {:.0} ms, surface {:.0} ms, refine {:.0} ms, {:.1} s",
        g.report.reference,
        g.report.subjects.iter().map(|s| (s.dice * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
        m.n_vertices(),
        q.extracted.edges.cv,
        q.result.edges.cv,
        q.extracted.min_angle_deg,
        q.result.min_angle_deg,
        g.report.refine,
        g.report.align_ms,
        g.report.surface_ms,
        g.report.refine_ms,
        t.elapsed().as_secs_f64()
    );
    assert!(a.closed && a.edge_manifold && a.vertex_manifold && a.outward);
    assert_eq!(a.genus, Some(1));
    assert_eq!(count_self_intersections(m), 0);
    // The reference is the vertebra closest to the mean volume.
    let vols: Vec<f64> = g.report.subjects.iter().map(|s| s.volume_mm3).collect();
    let mean = vols.iter().sum::<f64>() / 9.0;
    for v in &vols {
        assert!((vols[g.report.reference] - mean).abs() <= (v - mean).abs() + 1e-9);
    }
    // Neighbouring vertebrae are similar: aligned overlaps are high and the chosen axes clear
    // (label 20, index 4, carries an extra attached piece and overlaps least: 0.54 measured).
    for (i, s) in g.report.subjects.iter().enumerate() {
        if i == g.report.reference {
            assert_eq!(s.dice, 1.0);
            assert!((s.scale - 1.0).abs() < 1e-12);
        } else {
            assert!(s.dice > 0.5 && s.dice > s.runner_up_dice, "{s:?}");
        }
    }
    // The mean shape image is a fraction in [0, 1].
    assert!(g
        .mean_image
        .data()
        .iter()
        .all(|&v| (0.0..=1.0 + 1e-6).contains(&v)));
    assert!(g.report.refine.is_empty() && g.report.refined.is_none());
}

#[test]
fn refinement_fits_back_and_averages() {
    let img = read_image(std::path::Path::new(SEG)).unwrap().volume;
    let masks: Vec<Volume<u8>> = [19.0, 21.0]
        .iter()
        .map(|&l| select(&img, &LabelSelector::Label(l)))
        .collect();
    let opts = GroupOptions {
        template: TemplateOptions {
            target_vertices: 800,
            ..TemplateOptions::default()
        },
        refine_rounds: 2,
        refine_tolerance_mm: 0.0,
        ..GroupOptions::default()
    };
    let g = group_template(&masks, &opts).unwrap();
    eprintln!(
        "refine: {:?}, {:.0} ms",
        g.report.refine, g.report.refine_ms
    );
    assert!(!g.report.refine.is_empty());
    for round in &g.report.refine {
        assert_eq!(round.fit_dice.len(), 2);
        for d in &round.fit_dice {
            assert!(*d >= 0.85, "fit Dice {d}");
        }
        // Fits below refine_min_dice are left out of the average.
        for (i, d) in round.fit_dice.iter().enumerate() {
            assert_eq!(round.excluded.contains(&i), *d < opts.refine_min_dice);
        }
        assert!(round.rms_change_mm.is_finite() && round.rms_change_mm > 0.0);
        assert!(round.max_change_mm >= round.rms_change_mm);
    }
    let m = &g.template.mesh;
    let a = analyze(m);
    assert_eq!(a.genus, Some(1));
    assert!(a.closed && a.vertex_manifold && a.outward);
    assert_eq!(count_self_intersections(m), 0);
    assert_eq!(m.n_vertices(), g.template.report.result.vertices);
    assert!(g.report.refined.is_some());
}

#[test]
fn alignment_undoes_a_known_rotation_and_scale() {
    // Subject 1 is subject 0 rotated by 90° about z and scaled ×1.25 (voxel-exact: a permutation
    // of the grid axes with a scaled affine), so aligning it to subject 0 must give back Dice ≈ 1
    // and scale 1.25.
    let img = read_image(std::path::Path::new(SEG)).unwrap().volume;
    let m0 = select(&img, &LabelSelector::Label(20.0));
    let [nx, ny, nz] = m0.dims();
    let mut d1 = vec![0u8; nx * ny * nz];
    // New grid (j, i, k): voxel (a, b, c) of the new image holds old voxel (b, a, c).
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                d1[j + ny * (i + nx * k)] = *m0.get(i, j, k);
            }
        }
    }
    let swap = DMat4::from_cols(
        glam::DVec4::new(0.0, 1.0, 0.0, 0.0),
        glam::DVec4::new(1.0, 0.0, 0.0, 0.0),
        glam::DVec4::Z,
        glam::DVec4::W,
    );
    let rot = DMat4::from_mat3(DMat3::from_rotation_z(std::f64::consts::FRAC_PI_2));
    let aff1 = rot
        * DMat4::from_translation(DVec3::new(30.0, -20.0, 5.0))
        * DMat4::from_scale(DVec3::splat(1.25))
        * m0.affine()
        * swap;
    let m1 = Volume::new([ny, nx, nz], d1, aff1).unwrap();
    let opts = GroupOptions {
        template: TemplateOptions {
            target_vertices: 1500,
            ..TemplateOptions::default()
        },
        reference: ReferenceChoice::First,
        ..GroupOptions::default()
    };
    let g = group_template(&[m0, m1], &opts).unwrap();
    let s = &g.report.subjects[1];
    assert!((s.scale - 1.25).abs() < 0.01, "scale {}", s.scale);
    assert!(s.dice > 0.97, "dice {}", s.dice);
    assert!(s.runner_up_dice < s.dice);
    assert_eq!(analyze(&g.template.mesh).genus, Some(1));
}
