//! QC flags of the fit (`fit::flags`): a fit that is wrong in ways Dice does not show raises
//! them, a clean fit raises none, and the fit's QC numbers are `eval`'s.
//!
//! - a C2 phantom fitted without placement to its own 180°-rotated copy (upside down): the
//!   vertices land on the wrong anatomy, faces point against the template;
//! - the same target with the default placement: the 180° placement rotation is flagged;
//! - a clean fit (the phantom under a Table-1-like scale and a 10° rotation): no flag, and the
//!   fit's Dice, surface distances, flipped faces and self-intersections equal
//!   `eval::evaluate`'s on the same mesh;
//! - that fitted mesh folded by hand (a cap pushed through the body): self-intersection and
//!   flipped-face flags;
//! - a sliver-laden template: warned about, naming `lapshape template`;
//! - landmarks in the wrong frame (x and y negated, LPS read as RAS): refused with a message
//!   naming the landmark, its distance and the frame; `qc.landmark_snap = "flag"` fits and flags.

use crate::support::results;
use crate::support::transformed;

use glam::{DMat3, DVec3};
use lapshape::eval::evaluate;
use lapshape::fit::flags::check_landmarks;
use lapshape::fit::{fit, FitConfig, FitReport, NoObserver, QcFlags, SnapPolicy, StopReason};
use lapshape::io::landmarks::parse_landmarks;
use lapshape::mesh::moments::volume_moments;
use lapshape::shapes::phantom::c2;
use lapshape::voxelize::{grid_around, voxelize};
use lapshape::{ErrorKind, Mesh, Volume};
use results::{record, table, Mode};

fn mask_of(truth: &Mesh, h: f64) -> Volume<u8> {
    let grid = grid_around(truth, h, 2.0).unwrap();
    voxelize(truth, grid.dims, grid.affine).unwrap()
}

fn no_placement() -> FitConfig {
    FitConfig::from_toml_str("init = { mode = \"none\" }\naffine_refinement = 0\n").unwrap()
}

fn describe(r: &FitReport) -> String {
    format!(
        "stop {:?}, Dice {:.4}, p95 {:.3} mm, flipped {}/{}, distorted {}, self-int {}, rotation \
         {:.1}°, flags {:?}",
        r.stop_reason,
        r.qc.dice,
        r.qc.surface_distance.p95,
        r.qc.flipped_faces,
        r.qc.n_faces,
        r.qc.distorted_faces,
        r.qc.self_intersecting_pairs,
        r.placement.rotation_angle_deg,
        r.flags.raised
    )
}

const HEAD: [&str; 9] = [
    "fit",
    "stop",
    "Dice",
    "p95 surface distance, mm",
    "flipped faces",
    "distorted faces",
    "self-int. pairs",
    "placement rotation, °",
    "flags raised",
];

/// One row of the measured tables: the fit's QC, its raised flags.
fn row(name: &str, r: &FitReport, flags: &[String]) -> Vec<String> {
    vec![
        name.to_string(),
        r.stop_reason.as_str().to_string(),
        format!("{:.4}", r.qc.dice),
        format!("{:.2}", r.qc.surface_distance.p95),
        format!("{} / {}", r.qc.flipped_faces, r.qc.n_faces),
        r.qc.distorted_faces.to_string(),
        r.qc.self_intersecting_pairs.to_string(),
        format!("{:.1}", r.placement.rotation_angle_deg),
        if flags.is_empty() {
            "none".to_string()
        } else {
            flags.join(", ")
        },
    ]
}

const CMD: &str = "cargo test -p lapshape --test it fit_qc_flags";

#[test]
fn an_upside_down_fit_raises_flags() {
    let template = c2(1500);
    // The phantom turned upside down about its centroid (180° about x).
    let truth = transformed(&template, DMat3::from_rotation_x(std::f64::consts::PI));
    let mask = mask_of(&truth, 0.4);

    // Without placement the template is deformed into its upside-down copy.
    let r = fit(&template, &mask, &no_placement(), None, &mut NoObserver).unwrap();
    let rep = &r.report;
    eprintln!("upside down, init none: {}", describe(rep));
    let mut rows = vec![row(
        "its own 180°-rotated copy, `init = { mode = \"none\" }`",
        rep,
        &rep.flags.raised,
    )];
    // Measured: Dice 0.80, p95 14.1 mm, 165 faces distorted, 2 of 3008 flipped (the paper's
    // method: Dice 0.73, 36 flipped). The mesh is either turned inside out (flipped faces) or
    // crushed (distorted faces); a flag says which.
    assert!(rep.flags.any(), "{}", describe(rep));
    assert!(
        rep.flags.low_dice
            && rep.flags.high_surface_distance
            && (rep.flags.flipped_faces || rep.flags.distortion),
        "{}",
        describe(rep)
    );
    assert_eq!(
        rep.flags.raised,
        QcFlags::evaluate(rep, &rep.config.qc).raised
    );

    // With the default placement the fit is good in shape, but only by a 180° rotation, which
    // in a study sharing one scanner frame is far more often a wrong axis assignment.
    let r = fit(
        &template,
        &mask,
        &FitConfig::default(),
        None,
        &mut NoObserver,
    )
    .unwrap();
    let rep = &r.report;
    eprintln!("upside down, default placement: {}", describe(rep));
    rows.push(row(
        "its own 180°-rotated copy, default placement",
        rep,
        &rep.flags.raised,
    ));
    record("fit_qc_upside_down", CMD, &table(&HEAD, &rows), Mode::Check);
    if rep.placement.rotation_angle_deg > 45.0 {
        assert!(rep.flags.large_rotation, "{}", describe(rep));
    } else {
        // A placement that keeps the frame deforms the template like `init = none` does.
        assert!(rep.flags.flipped_faces, "{}", describe(rep));
    }
}

#[test]
fn a_clean_fit_raises_no_flag_and_its_qc_is_evals() {
    let template = c2(1500);
    let a = DMat3::from_rotation_y(10f64.to_radians())
        * DMat3::from_rotation_x(10f64.to_radians())
        * DMat3::from_diagonal(DVec3::new(1.3, 1.1, 0.9));
    let truth = transformed(&template, a);
    let mask = mask_of(&truth, 0.4);
    let r = fit(
        &template,
        &mask,
        &FitConfig::default(),
        None,
        &mut NoObserver,
    )
    .unwrap();
    let rep = &r.report;
    eprintln!("clean: {}", describe(rep));
    let mut rows = vec![row(
        "scale (1.3, 1.1, 0.9), 10° + 10° rotation, defaults",
        rep,
        &rep.flags.raised,
    )];
    assert_eq!(rep.stop_reason, StopReason::Converged);
    assert!(rep.converged);
    assert!(rep.flags.raised.is_empty(), "{}", describe(rep));
    assert!(rep.warnings.is_empty(), "{:?}", rep.warnings);

    // One implementation of each measure: eval gives the same numbers on the same mesh.
    let e = evaluate(&r.fitted, &mask, Some(&template), None).unwrap();
    assert_eq!(e.surface_distance, rep.qc.surface_distance);
    assert_eq!(e.surface_distance.mean, rep.qc.surface_distance.mean);
    assert_eq!(e.surface_distance.p95, rep.qc.surface_distance.p95);
    assert_eq!(e.surface_distance.max, rep.qc.surface_distance.max);
    assert_eq!(e.flipped_faces, Some(rep.qc.flipped_faces));
    assert_eq!(e.self_intersections, rep.qc.self_intersecting_pairs);
    assert_eq!(e.dice, rep.qc.dice);
    // The symmetric distance pools both directions: its mean lies between theirs.
    let sd = &rep.qc.surface_distance;
    let (lo, hi) = (
        sd.mesh_to_mask_mean.min(sd.mask_to_mesh_mean),
        sd.mesh_to_mask_mean.max(sd.mask_to_mesh_mean),
    );
    assert!(lo <= sd.mean && sd.mean <= hi, "{sd:?}");
    assert!(sd.max >= sd.mesh_to_mask_max.max(sd.mask_to_mesh_max) - 1e-12);

    // Fold the fitted mesh by hand: push the vertices of one end of the phantom through the
    // body (mirror them beyond the centroid plane along the longest axis).
    let mut folded = r.fitted.clone();
    let c = volume_moments(&folded).unwrap().centroid;
    let axis = {
        let (lo, hi) = folded
            .positions()
            .iter()
            .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(l, h), p| {
                (l.min(*p), h.max(*p))
            });
        let ext = hi - lo;
        if ext.x >= ext.y && ext.x >= ext.z {
            DVec3::X
        } else if ext.y >= ext.z {
            DVec3::Y
        } else {
            DVec3::Z
        }
    };
    let reach = folded
        .positions()
        .iter()
        .map(|p| (*p - c).dot(axis))
        .fold(0.0f64, f64::max);
    for p in folded.positions_mut() {
        let t = (*p - c).dot(axis);
        if t > 0.6 * reach {
            *p -= axis * (2.0 * t);
        }
    }
    let e = evaluate(&folded, &mask, Some(&template), None).unwrap();
    let mut rep2 = rep.clone();
    rep2.qc = lapshape::fit::qc::quality(
        &template,
        &r.placed,
        &folded,
        &mask,
        None,
        rep.config.qc.distortion_ratio,
    )
    .unwrap();
    let flags = QcFlags::evaluate(&rep2, &rep.config.qc);
    eprintln!(
        "folded: self-int {}, flipped {}, flags {:?}",
        rep2.qc.self_intersecting_pairs, rep2.qc.flipped_faces, flags.raised
    );
    rows.push(row(
        "that fit with one end pushed through the body (by hand)",
        &rep2,
        &flags.raised,
    ));
    rows[1][1] = "—".to_string();
    record("fit_qc_clean", CMD, &table(&HEAD, &rows), Mode::Check);
    assert_eq!(e.self_intersections, rep2.qc.self_intersecting_pairs);
    assert_eq!(e.flipped_faces, Some(rep2.qc.flipped_faces));
    assert!(rep2.qc.self_intersecting_pairs > 0);
    assert!(flags.self_intersections && flags.flipped_faces, "{flags:?}");
}

#[test]
fn misframed_landmarks_are_refused_or_flagged() {
    let template = c2(800);
    let p = template.positions();
    // Two landmarks given as points on the template (RAS), and the same points as an LPS
    // export read as RAS would give them: x and y negated.
    let (a, b) = (p[10], p[400]);
    let good = format!(
        "name,x,y,z\ntip,{},{},{}\nbase,{},{},{}\n",
        a.x, a.y, a.z, b.x, b.y, b.z
    );
    let lms = parse_landmarks(&good, &template).unwrap();
    let snaps = check_landmarks(&lms, &template, &Default::default()).unwrap();
    assert!(snaps
        .iter()
        .all(|s| s.distance_mm < 1e-9 && s.shares_vertex_with.is_none()));

    let far = DVec3::new(-a.x, -a.y, a.z) + DVec3::new(200.0, 200.0, 0.0);
    let bad = format!(
        "name,x,y,z\ntip,{},{},{}\nbase,{},{},{}\n",
        far.x,
        far.y,
        far.z,
        far.x + 0.01,
        far.y,
        far.z
    );
    let lms = parse_landmarks(&bad, &template).unwrap();
    let e = check_landmarks(&lms, &template, &Default::default()).unwrap_err();
    let msg = e.message();
    eprintln!("{msg}");
    assert_eq!(e.kind(), ErrorKind::InvalidInput);
    assert!(msg.contains("\"tip\"") && msg.contains("mm"), "{msg}");
    assert!(msg.contains("from the template surface"), "{msg}");
    assert!(msg.contains("LPS") && msg.contains("RAS"), "{msg}");
    assert!(msg.contains("landmark_snap"), "{msg}");
    // Two surface points stay two points though they share a nearest vertex; two vertex
    // landmarks on one vertex are one point and are refused.
    assert!(!msg.contains("both snap"), "{msg}");
    let e = check_landmarks(
        &parse_landmarks("tip,10\nbase,10\n", &template).unwrap(),
        &template,
        &Default::default(),
    )
    .unwrap_err();
    assert!(
        e.message().contains("both snap to template vertex 10"),
        "{}",
        e.message()
    );

    // The fit refuses them before any work.
    let mask = mask_of(&template, 0.5);
    let e = fit(
        &template,
        &mask,
        &FitConfig::default(),
        Some(&lms),
        &mut NoObserver,
    )
    .unwrap_err();
    assert_eq!(e.kind(), ErrorKind::InvalidInput);

    // With `landmark_snap = "flag"` the fit runs, reports the snaps and raises the flag.
    let mut cfg = FitConfig::from_toml_str("[qc]\nlandmark_snap = \"flag\"\n").unwrap();
    assert_eq!(cfg.qc.landmark_snap, SnapPolicy::Flag);
    cfg.max_iterations = 3;
    let r = fit(&template, &mask, &cfg, Some(&lms), &mut NoObserver).unwrap();
    let snaps = &r.report.landmark_snaps;
    assert_eq!(snaps.len(), 2);
    assert!(snaps[0].distance_mm > 100.0, "{snaps:?}");
    assert!(snaps.iter().all(|s| s.face.is_some()), "{snaps:?}");
    assert_eq!(snaps[1].shares_vertex_with, None);
    assert!(r.report.flags.landmark_snap, "{:?}", r.report.flags);
}

/// A closed manifold template with slivers: every edge of an icosphere split at 1/1000 of its
/// length, so each original triangle becomes four with two needle triangles along each edge.
fn sliver_template() -> Mesh {
    let base = lapshape::shapes::icosphere(3, 8.0, DVec3::ZERO);
    let mut pos = base.positions().to_vec();
    let mut split: std::collections::BTreeMap<(u32, u32), u32> = Default::default();
    let mut mid = |a: u32, b: u32, pos: &mut Vec<DVec3>| -> u32 {
        let key = (a.min(b), a.max(b));
        *split.entry(key).or_insert_with(|| {
            let (p, q) = (pos[key.0 as usize], pos[key.1 as usize]);
            pos.push(p + (q - p) * 1e-3);
            (pos.len() - 1) as u32
        })
    };
    let mut faces = Vec::new();
    for &[a, b, c] in base.faces() {
        let (ab, bc, ca) = (
            mid(a, b, &mut pos),
            mid(b, c, &mut pos),
            mid(c, a, &mut pos),
        );
        faces.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    Mesh::new(pos, faces).unwrap()
}

#[test]
fn a_sliver_template_is_warned_about() {
    let template = sliver_template();
    lapshape::mesh::checks::require_closed_manifold(&template, "sliver template").unwrap();
    let w = lapshape::fit::flags::template_warnings(&template);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].contains("lapshape template"), "{w:?}");
    assert!(lapshape::fit::flags::template_warnings(&c2(800)).is_empty());
    // The fit reports it.
    let mask = mask_of(&template, 0.5);
    let cfg = FitConfig {
        max_iterations: 2,
        ..FitConfig::default()
    };
    let r = fit(&template, &mask, &cfg, None, &mut NoObserver).unwrap();
    assert_eq!(r.report.warnings, w);
}

/// A fit stopped by the fold check is not convergence. The sliver template fitted to its own
/// copy with a bump raised on one cap: the needle triangles fold under almost any step, so the
/// fold check holds most vertices at their previous positions; E_deform then falls under ε
/// although the solver's own step did not, and every stage ends that way (before the rule, the
/// fit was reported converged). The fit must say
/// `steps_rejected` and raise `not_converged`; the same target from the clean icosphere
/// converges.
#[test]
fn a_fold_check_stopped_fit_is_not_converged() {
    let bump = |t: &Mesh| {
        Mesh::new(
            t.positions()
                .iter()
                .map(|&p| {
                    let d2 = (p - DVec3::new(0.0, 0.0, 8.0)).length_squared();
                    p + DVec3::Z * 4.0 * (-d2 / 20.0).exp()
                })
                .collect(),
            t.faces().to_vec(),
        )
        .unwrap()
    };
    let template = sliver_template();
    let mask = mask_of(&bump(&template), 0.5);
    let cfg = FitConfig::default();
    let r = fit(&template, &mask, &cfg, None, &mut NoObserver).unwrap();
    let eps = r.report.config.schedule.epsilon;
    let held: Vec<usize> = r
        .report
        .trace
        .iter()
        .skip(1)
        .map(|it| it.held_by_fold_check)
        .collect();
    let mut rows = vec![row(
        &format!(
            "sliver icosphere ({} vertices, every edge split at 1/1000) to its copy with a 4 mm \
             bump; the fold check held up to {} vertices in one iteration",
            template.n_vertices(),
            held.iter().max().unwrap()
        ),
        &r.report,
        &r.report.flags.raised,
    )];
    assert_eq!(
        r.report.stop_reason,
        StopReason::StepsRejected,
        "{}",
        describe(&r.report)
    );
    assert!(!r.report.converged);
    assert!(r.report.flags.not_converged, "{}", describe(&r.report));
    assert!(r.report.stages_ended_by_rejection >= 1);
    // The forced ends are visible in the trace: a step the fold check cut under ε.
    let forced = r
        .report
        .trace
        .iter()
        .filter(|it| {
            it.e_deform < eps
                && it.e_deform_solved >= eps
                && (it.held_by_fold_check as f64
                    >= lapshape::fit::FORCED_HOLD_FRACTION * template.n_vertices() as f64
                    || it.step_rejected)
        })
        .count();
    assert!(forced >= r.report.stages_ended_by_rejection, "{forced}");

    // The clean icosphere on the same target converges, with no forced stage end.
    let clean = lapshape::shapes::icosphere(3, 8.0, DVec3::ZERO);
    let mask = mask_of(&bump(&clean), 0.5);
    let r = fit(&clean, &mask, &cfg, None, &mut NoObserver).unwrap();
    rows.push(row(
        &format!(
            "the clean icosphere ({} vertices) on the same target",
            clean.n_vertices()
        ),
        &r.report,
        &r.report.flags.raised,
    ));
    record(
        "fit_qc_fold_stopped",
        CMD,
        &table(&HEAD, &rows),
        Mode::Check,
    );
    assert_eq!(
        r.report.stop_reason,
        StopReason::Converged,
        "{}",
        describe(&r.report)
    );
    assert_eq!(r.report.stages_ended_by_rejection, 0);
    assert!(!r.report.flags.not_converged);
}
