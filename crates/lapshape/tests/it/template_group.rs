//! A group template from the nine VerSe verse004 vertebrae (labels 16–24): moment alignment to
//! the reference, mean shape image, extraction and remeshing give a closed genus-1 manifold, and
//! (the acceptance test of issue 5) it fits back to every one of the nine — converged, Dice ≥ 0.90
//! on the scan's grid, no self-intersections — before and after one refinement round; the
//! alignment recovers a known similarity; refinement on two vertebrae at a coarse resolution
//! averages and reports its change per round.

use crate::support::results;

use glam::{DMat3, DMat4, DVec3};
use lapshape::fit::{fit, FitConfig, NoObserver};
use lapshape::image::label::{select, LabelSelector};
use lapshape::io::image::read_image;
use lapshape::mesh::checks::analyze;
use lapshape::mesh::self_intersections::count_self_intersections;
use lapshape::template::{group_template, GroupOptions, ReferenceChoice, TemplateOptions};
use lapshape::voxelize::voxelize_like;
use lapshape::{Mesh, Volume};
use results::{record, table, Mode};

const SEG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../data/verse004-thoracolumbar/sub-verse004_seg-vert_msk.nii.gz"
);

/// Dice of a closed mesh against a mask, on the mask's grid (the mesh voxelised at the voxel
/// centres).
fn dice(mesh: &Mesh, mask: &Volume<u8>) -> f64 {
    let v = voxelize_like(mesh, mask).unwrap();
    let (mut ab, mut n) = (0usize, 0usize);
    for (&x, &y) in v.data().iter().zip(mask.data()) {
        ab += (x != 0 && y != 0) as usize;
        n += (x != 0) as usize + (y != 0) as usize;
    }
    2.0 * ab as f64 / n as f64
}

/// One test function so the group template (alignment, mean image, surface, one refinement
/// round of nine fits) is built once for all its assertions.
#[test]
fn nine_vertebrae_give_a_genus_one_group_template_that_fits_back_to_each() {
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
        refine_rounds: 1,
        ..GroupOptions::default()
    };
    let t = std::time::Instant::now();
    let g = group_template(&masks, &opts).unwrap();
    let build_s = t.elapsed().as_secs_f64();
    let m = &g.template.mesh;
    let a = analyze(m);
    let q = &g.template.report;
    eprintln!(
        "group: ref {}, dice {:?}, mean image genus {:?} → {} (σ {} mm), V {}, CV {:.3} → {:.3} \
         (refined {:.3}), min angle {:.2}° → {:.2}° (refined {:.2}°), align {:.0} ms, \
         surface {:.0} ms, refine {:.0} ms, {:.1} s",
        g.report.reference,
        g.report
            .subjects
            .iter()
            .map(|s| (s.dice * 1000.0).round() / 1000.0)
            .collect::<Vec<_>>(),
        q.genus_unsmoothed,
        q.genus,
        q.sigma_used_mm,
        m.n_vertices(),
        q.extracted.edges.cv,
        g.report.surface.edges.cv,
        q.result.edges.cv,
        q.extracted.min_angle_deg,
        g.report.surface.min_angle_deg,
        q.result.min_angle_deg,
        g.report.align_ms,
        g.report.surface_ms,
        g.report.refine_ms,
        build_s
    );
    assert!(a.closed && a.edge_manifold && a.vertex_manifold && a.outward);
    assert_eq!(a.genus, Some(1));
    assert_eq!(q.genus, 1);
    // The template before refinement: regular (as a single-label template) and genus 1.
    assert_eq!(g.report.surface.genus, Some(1));
    assert!(g.report.surface.edges.cv <= 0.25 && q.result.edges.cv <= 0.25);
    assert!((g.report.surface.vertices as f64 / 3000.0 - 1.0).abs() <= 0.05);
    assert_eq!(g.report.refined.as_ref(), Some(&q.result));
    assert_eq!(count_self_intersections(m), 0);
    // The reference is the vertebra closest to the mean volume.
    let vols: Vec<f64> = g.report.subjects.iter().map(|s| s.volume_mm3).collect();
    let mean = vols.iter().sum::<f64>() / 9.0;
    for v in &vols {
        assert!((vols[g.report.reference] - mean).abs() <= (v - mean).abs() + 1e-9);
    }
    // Neighbouring vertebrae are similar: aligned overlaps are high
    // (label 20, index 4, carries an extra attached piece and overlaps least: 0.54 measured).
    for (i, s) in g.report.subjects.iter().enumerate() {
        if i == g.report.reference {
            assert_eq!(s.dice, 1.0);
            assert!((s.scale - 1.0).abs() < 1e-12);
        } else {
            // The study shares one frame: an alignment farther from the identity is taken only
            // when it overlaps clearly better (by the rotation margin).
            assert!(
                s.dice > 0.5 && s.dice + lapshape::align::ROTATION_MARGIN >= s.runner_up_dice,
                "{s:?}"
            );
        }
    }
    // The mean shape image is a fraction in [0, 1].
    assert!(g
        .mean_image
        .data()
        .iter()
        .all(|&v| (0.0..=1.0 + 1e-6).contains(&v)));

    // Fit-back of the group template (before refinement): the refinement round's fits are
    // exactly that — the mean-image template fitted to each of the nine.
    assert_eq!(g.report.refine.len(), 1);
    let r0 = &g.report.refine[0];
    eprintln!(
        "fit-back of the mean-image template: Dice {:?}, converged {:?}, self-intersections {:?}; \
         round: RMS change {:.3} mm (max {:.3}), surface change {:.3} mm (max {:.3}), {:.1} s",
        r0.fit_dice
            .iter()
            .map(|d| (d * 1e4).round() / 1e4)
            .collect::<Vec<_>>(),
        r0.fit_converged,
        r0.fit_self_intersections,
        r0.rms_change_mm,
        r0.max_change_mm,
        r0.surface_change_mm,
        r0.max_surface_change_mm,
        r0.ms / 1e3
    );
    for (i, l) in (16..=24).enumerate() {
        assert!(r0.fit_converged[i], "label {l}: not converged");
        assert!(r0.fit_dice[i] >= 0.90, "label {l}: Dice {}", r0.fit_dice[i]);
        assert_eq!(r0.fit_self_intersections[i], 0, "label {l}");
    }
    assert!(r0.excluded.is_empty() && r0.accepted);
    assert!(r0.surface_change_mm > 0.0 && r0.max_surface_change_mm >= r0.surface_change_mm);
    assert!(r0.max_change_mm >= r0.rms_change_mm);

    // Fit-back of the refined template, with Dice measured here on each scan grid.
    let refined = &g.template.mesh;
    let ra = analyze(refined);
    assert!(ra.closed && ra.vertex_manifold && ra.outward);
    assert_eq!(ra.genus, Some(1));
    assert_eq!(count_self_intersections(refined), 0);
    let t = std::time::Instant::now();
    let mut rows = Vec::new();
    for (mask, l) in masks.iter().zip(16..=24) {
        let r = fit(refined, mask, &FitConfig::default(), None, &mut NoObserver).unwrap();
        let d = dice(&r.fitted, mask);
        let si = count_self_intersections(&r.fitted);
        rows.push((l, r.report.converged, r.report.iterations, d, si));
        assert!(r.report.converged, "label {l}: not converged");
        assert!(d >= 0.90, "label {l}: Dice {d}");
        assert_eq!(si, 0, "label {l}: self-intersections");
        assert_eq!(r.fitted.faces(), refined.faces(), "correspondence kept");
        assert!((d - r.report.qc.dice).abs() < 1e-9, "label {l}");
    }
    eprintln!(
        "fit-back of the refined template (label, converged, iterations, Dice, self-int.): \
         {rows:.4?}, {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let cells = |name: &str, f: &dyn Fn(usize) -> String| {
        let mut r = vec![name.to_string()];
        r.extend((0..9).map(f));
        r
    };
    let summary = vec![
        cells("aligned Dice vs the reference", &|i| {
            format!("{:.2}", g.report.subjects[i].dice)
        }),
        cells("mean-image template: fit-back Dice", &|i| {
            format!("{:.4}", r0.fit_dice[i])
        }),
        cells("after 1 round: fit-back Dice", &|i| {
            format!("{:.4}", rows[i].3)
        }),
        cells("after 1 round: iterations", &|i| rows[i].2.to_string()),
    ];
    let head: Vec<String> = std::iter::once("label".to_string())
        .chain((16..=24).map(|l: i32| l.to_string()))
        .collect();
    let head: Vec<&str> = head.iter().map(|s| s.as_str()).collect();
    record(
        "template_group",
        "cargo test -p lapshape --test it template_group",
        &format!(
            "{}\nReference label {} (closest to the mean volume); template {} vertices, genus {}, \
             edge-length CV {:.3} before refinement, {:.3} after one round (minimum angle \
             {:.1}° → {:.1}°); round change: RMS {:.3} mm, surface {:.3} mm.",
            table(&head, &summary).trim_end(),
            16 + g.report.reference,
            refined.n_vertices(),
            ra.genus.unwrap(),
            g.report.surface.edges.cv,
            q.result.edges.cv,
            g.report.surface.min_angle_deg,
            q.result.min_angle_deg,
            r0.rms_change_mm,
            r0.surface_change_mm
        ),
        Mode::Check,
    );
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
