//! Placement probe: fits the default configuration (or the one in CONFIG.toml) to seeded cohorts
//! whose correspondence is known, and prints per subject the placement rotation angle, Dice, the
//! mean / p95 correspondence error against the known map and the faces whose normal points
//! opposite to their true counterpart.
//!
//! `cargo run --release -p lapshape --example placement_cohorts -- COHORT [CONFIG.toml] [N]`
//!
//! - `c2`: N (default 20) subjects of the genus-3 C2 phantom (3000 vertices, 0.3 mm voxels),
//!   each scaled per world axis so that the order of its principal variances differs from the
//!   template's, rotated by up to 30° about a random axis and smoothly warped (2 mm RBFs);
//! - `verse`: the VerSe verse004 L1 template (3000 vertices): (i) N (default 9) stretched,
//!   rotated (≤ 30°) and warped copies of it, voxelised at 0.5 mm (known map); (ii) a copy of the
//!   template stretched along its principal axes so that their order changes, fitted to the
//!   eight other real labels: its rotation and its vertex-wise distance from the fit of the
//!   unstretched template;
//! - `sym`: near-symmetric cohorts: a sphere (radius 20 mm) and an ellipsoid (semi-axes 24, 20,
//!   16 mm) template, N (default 40) subjects each with smooth shape noise (RBF warp, 3 mm), a
//!   pose within 10° and, for half of them, a bump on the +z cap; voxels 1 mm. The error is
//!   given relative to the template's RMS radius.
//!
//! The cohort generators are the ones of `tests/it/fit_placement.rs`.
//!
//! The summary of each cohort (c2, sym) is written to `docs/results/placement_COHORT.md`, or
//! `placement_COHORT_STEM.md` with a CONFIG file `STEM.toml`, which the docs quote.

use std::process::ExitCode;

use glam::DVec3;
use lapshape::eval::correspondence_error;
use lapshape::fit::{fit, FitConfig, NoObserver};
use lapshape::Mesh;

#[path = "../tests/it/support/cohorts.rs"]
mod cohorts;
#[path = "../tests/it/support/results.rs"]
mod results;

use cohorts::*;

struct Row {
    name: String,
    true_angle: f64,
    placed_angle: f64,
    dice: f64,
    mean: f64,
    p95: f64,
    flipped: usize,
    faces: usize,
    rms: f64,
    extra: String,
}

/// One summary row of a cohort: n, the largest placement rotation, the smallest Dice, the mean
/// and largest per-subject mean correspondence error, the largest p95, the largest mean error
/// over the template's RMS radius, the largest share of faces flipped against the truth.
fn summary_row(title: &str, rows: &[Row]) -> Vec<String> {
    let max = |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
    let min = |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).fold(f64::INFINITY, f64::min);
    let mean = |f: &dyn Fn(&Row) -> f64| rows.iter().map(f).sum::<f64>() / rows.len() as f64;
    vec![
        title.to_string(),
        rows.len().to_string(),
        format!("{:.1}", max(&|r| r.placed_angle)),
        format!("{:.4}", min(&|r| r.dice)),
        format!("{:.3}", mean(&|r| r.mean)),
        format!("{:.3}", max(&|r| r.mean)),
        format!("{:.3}", max(&|r| r.p95)),
        format!("{:.3}", max(&|r| r.mean / r.rms)),
        format!("{:.1}", max(&|r| 100.0 * r.flipped as f64 / r.faces as f64)),
    ]
}

const SUMMARY_HEAD: [&str; 9] = [
    "cohort",
    "subjects",
    "largest placement rotation, °",
    "smallest Dice",
    "corr. error: mean of subjects, mm",
    "corr. error: worst subject's mean, mm",
    "worst p95, mm",
    "worst mean / RMS radius",
    "most faces flipped vs truth, %",
];

fn print_rows(title: &str, rows: &[Row]) {
    println!("\n## {title}");
    println!(
        "| subject | true rot. ° | placement rot. ° | Dice | corr. mean mm | corr. p95 mm | mean/R | \
         flipped vs truth | note |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        println!(
            "| {} | {:.1} | {:.1} | {:.4} | {:.3} | {:.3} | {:.3} | {} ({:.1} %) | {} |",
            r.name,
            r.true_angle,
            r.placed_angle,
            r.dice,
            r.mean,
            r.p95,
            r.mean / r.rms,
            r.flipped,
            100.0 * r.flipped as f64 / r.faces as f64,
            r.extra
        );
    }
    summary(title, rows);
}

fn summary(title: &str, rows: &[Row]) {
    if rows.is_empty() {
        return;
    }
    println!(
        "SUMMARY {}",
        SUMMARY_HEAD
            .iter()
            .zip(summary_row(title, rows))
            .map(|(h, v)| format!("{h}: {v}"))
            .collect::<Vec<_>>()
            .join(" | ")
    );
}

fn run_known(template: &Mesh, subject: &Subject, cfg: &FitConfig) -> Row {
    let r = fit(template, &subject.mask, cfg, None, &mut NoObserver).expect("fit");
    let edge = mean_edge(template);
    let c = correspondence_error(&r.fitted, &subject.truth, edge).expect("same template");
    Row {
        name: subject.name.clone(),
        true_angle: subject.true_angle_deg,
        placed_angle: r.report.placement.rotation_angle_deg,
        dice: r.report.qc.dice,
        mean: c.mean_mm,
        p95: c.p95_mm,
        flipped: flipped_against(&r.fitted, &subject.truth),
        faces: template.n_faces(),
        rms: rms_radius(template),
        extra: {
            let p = &r.report.placement;
            format!(
                "it {}{} amb {} kept {} refine {} score {:.3} runner-up {:.3} at {:.0}° | {}",
                r.report.iterations,
                if r.report.converged {
                    ""
                } else {
                    " (not conv.)"
                },
                p.ambiguous,
                p.frame_kept,
                p.refinement_steps,
                p.selection_score,
                p.runner_up_score,
                p.runner_up_angle_deg,
                p.candidates
                    .iter()
                    .map(|c| format!("{:.0}:{:.3}", c[0], c[1]))
                    .collect::<Vec<_>>()
                    .join(" ")
            )
        },
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(cohort) = args.first().cloned() else {
        eprintln!("usage: placement_cohorts c2|verse|sym [CONFIG.toml|-] [N]");
        return ExitCode::from(2);
    };
    let cfg = match args.get(1).map(String::as_str) {
        None | Some("-") => FitConfig::default(),
        Some(p) => match std::fs::read_to_string(p)
            .map_err(|e| e.to_string())
            .and_then(|t| FitConfig::from_toml_str(&t).map_err(|e| e.to_string()))
        {
            Ok(c) => c,
            Err(e) => {
                eprintln!("placement_cohorts: {p}: {e}");
                return ExitCode::from(2);
            }
        },
    };
    let n: Option<usize> = args.get(2).and_then(|t| t.parse().ok());
    let stem = match args.get(1).map(String::as_str) {
        None | Some("-") => String::new(),
        Some(p) => format!(
            "_{}",
            std::path::Path::new(p)
                .file_stem()
                .map_or("config".into(), |s| s.to_string_lossy())
        ),
    };
    let command = format!(
        "cargo run --release -p lapshape --example placement_cohorts -- {}",
        args.join(" ")
    );
    let mut summaries = Vec::new();
    let t0 = std::time::Instant::now();
    match cohort.as_str() {
        "c2" => {
            let template = lapshape::shapes::phantom::c2(3000);
            let rows: Vec<Row> = (0..n.unwrap_or(20) as u64)
                .map(|i| run_known(&template, &c2_subject(&template, i, 0.3), &cfg))
                .collect();
            let title = "C2 phantom, stretched + rotated ≤ 30° + warped";
            print_rows(title, &rows);
            summaries.push(summary_row(title, &rows));
        }
        "verse" => {
            let image = lapshape::io::image::read_image(std::path::Path::new(VERSE_SEG))
                .expect("VerSe image")
                .volume;
            let template = verse_template(&image, 20, 3000);
            let rows: Vec<Row> = (0..n.unwrap_or(9) as u64)
                .map(|i| run_known(&template, &verse_subject(&template, i, 0.5), &cfg))
                .collect();
            print_rows(
                "VerSe L1 template, stretched + rotated + warped copies",
                &rows,
            );
            // A stretched template on the real labels.
            let stretched = stretch_along_principal_axes(&template, DVec3::new(0.8, 1.0, 1.4));
            println!(
                "\n## VerSe real labels, L1 template stretched (0.8, 1.0, 1.4) along its axes"
            );
            println!(
                "| label | rot. plain ° | Dice plain | rot. stretched ° | Dice stretched | mean \
                 |stretched fit − plain fit| mm | p95 mm | flipped vs plain fit |"
            );
            println!("|---|---|---|---|---|---|---|---|");
            for label in (16..=24).filter(|&l| l != 20) {
                let mask = lapshape::image::label::select(
                    &image,
                    &lapshape::image::label::LabelSelector::Label(label as f64),
                );
                let a = fit(&template, &mask, &cfg, None, &mut NoObserver).expect("fit");
                let b = fit(&stretched, &mask, &cfg, None, &mut NoObserver).expect("fit");
                let c = correspondence_error(&b.fitted, &a.fitted, mean_edge(&template))
                    .expect("same faces");
                println!(
                    "| {label} | {:.1} | {:.4} | {:.1} | {:.4} | {:.3} | {:.3} | {} |",
                    a.report.placement.rotation_angle_deg,
                    a.report.qc.dice,
                    b.report.placement.rotation_angle_deg,
                    b.report.qc.dice,
                    c.mean_mm,
                    c.p95_mm,
                    flipped_against(&b.fitted, &a.fitted)
                );
            }
        }
        "sym" => {
            let n = n.unwrap_or(40) as u64;
            for (name, template) in [
                ("sphere r = 20 mm", ellipsoid(DVec3::splat(20.0))),
                (
                    "ellipsoid 24 × 20 × 16 mm",
                    ellipsoid(DVec3::new(24.0, 20.0, 16.0)),
                ),
            ] {
                let rows: Vec<Row> = (0..n)
                    .map(|i| run_known(&template, &symmetric_subject(&template, i, 1.0), &cfg))
                    .collect();
                let title = format!("near-symmetric: {name}");
                print_rows(&title, &rows);
                summaries.push(summary_row(&title, &rows));
            }
        }
        other => {
            eprintln!("placement_cohorts: unknown cohort \"{other}\" (c2, verse or sym)");
            return ExitCode::from(2);
        }
    }
    if !summaries.is_empty() {
        results::record(
            &format!("placement_{cohort}{stem}"),
            &command,
            &results::table(&SUMMARY_HEAD, &summaries),
            results::Mode::Write,
        );
    }
    eprintln!("wall {:.1} s", t0.elapsed().as_secs_f64());
    ExitCode::SUCCESS
}
