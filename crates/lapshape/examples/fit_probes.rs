//! Measurement probes behind the defaults and the solver choices in docs/fit.md and
//! docs/history.md: variant comparisons on Table 1 and VerSe, solver timings, the fold check's
//! share of a fit. Not tests: they print what they measure and take minutes.
//!
//! `cargo run --release -p lapshape --example fit_probes -- PROBE` with PROBE one of
//! ellipsoid_without_scaling, solver_timings, table1_variants, verse_variants, verse_progression, verse_self_intersection_diagnosis, fold_share_no_affine.

use std::process::ExitCode;

#[path = "../tests/it/support/mod.rs"]
#[allow(unused_imports)]
mod support;

mod variants {
    use crate::support::{coord_sd, implicit_mask};
    use glam::DVec3;
    use lapshape::align::InitMode;
    use lapshape::fit::{fit, FitConfig, LaplacianReference, NoObserver};
    use lapshape::shapes::icosphere;

    pub fn ellipsoid_without_scaling() {
        let center = DVec3::new(12.0, -30.0, 5.0);
        let ax = DVec3::new(14.0, 10.0, 7.0);
        let template = icosphere(4, 10.0, DVec3::ZERO);
        let mask = implicit_mask(center - ax, center + ax, 0.5, |p| {
            ((p - center) / ax).length_squared() <= 1.0
        });
        for init in [
            InitMode::Com,
            InitMode::Moments,
            InitMode::MomentsScale { isotropic: true },
        ] {
            for reference in [LaplacianReference::Current, LaplacianReference::Template] {
                let cfg = FitConfig {
                    init,
                    laplacian_reference: reference,
                    ..FitConfig::default()
                };
                let r = fit(&template, &mask, &cfg, None, &mut NoObserver).unwrap();
                let rep = &r.report;
                let mut worst = 0.0f64;
                let mut mean = 0.0;
                for p in r.fitted.positions() {
                    let q = (*p - center) / ax;
                    let d = ((q.length() - 1.0) * ax.min_element()).abs();
                    worst = worst.max(d);
                    mean += d;
                }
                mean /= r.fitted.n_vertices() as f64;
                let rel = coord_sd(&r.fitted) / coord_sd(&template);
                let tot = |f: fn(&lapshape::fit::IterationRecord) -> f64| {
                    rep.trace.iter().map(f).sum::<f64>()
                };
                eprintln!(
                    "  search {:.3} guard {:.3} solve {:.3} pcg its {}",
                    tot(|t| t.search_seconds),
                    tot(|t| t.guard_seconds),
                    tot(|t| t.solve_seconds),
                    rep.solver.pcg_iterations
                );
                eprintln!(
                    "{init:?} {reference:?}: it {} conv {} fact {} wall {:.3}s mean {mean:.3} worst {worst:.3} relSD {rel:.3?}",
                    rep.iterations, rep.converged, rep.solver.numeric_factorizations, rep.wall_seconds
                );
            }
        }
    }

    pub fn solver_timings() {
        use lapshape::fit::{NormalSystem, SolveStrategy};
        use lapshape::laplacian::Laplacian;
        use std::time::Instant;
        let mesh = icosphere(5, 10.0, DVec3::ZERO);
        let n = mesh.n_vertices();
        let lap = Laplacian::uniform(&mesh, 1);
        let t = Instant::now();
        let mut sys = NormalSystem::new(&lap, SolveStrategy::PerLevel).unwrap();
        eprintln!(
            "n {n} nnz {} symbolic {:.3}s",
            sys.nnz(),
            t.elapsed().as_secs_f64()
        );
        let v = mesh.positions().to_vec();
        let ltl = sys.ltl_apply(&v);
        let c: Vec<DVec3> = v.iter().map(|p| *p * 1.01).collect();
        let s1: Vec<f64> = (0..n)
            .map(|i| if i % 10 == 0 { 0.0 } else { 1.0 })
            .collect();
        let s2: Vec<f64> = (0..n)
            .map(|i| if i % 10 == 1 { 0.0 } else { 1.0 })
            .collect();
        let t = Instant::now();
        let x = sys.solve(20.0, &s1, &c, &ltl, &v).unwrap();
        eprintln!("factor+solve {:.4}s", t.elapsed().as_secs_f64());
        let t = Instant::now();
        let _ = sys.solve(20.0, &s1, &c, &ltl, &x).unwrap();
        eprintln!("solve only {:.4}s", t.elapsed().as_secs_f64());
        let t = Instant::now();
        let _ = sys.solve(20.0, &s2, &c, &ltl, &x).unwrap();
        eprintln!(
            "pcg {:.4}s stats {:?}",
            t.elapsed().as_secs_f64(),
            sys.stats()
        );
    }

    /// Table 1 (c2 phantom) under configuration variants. `FIT_EXP_VERTS` (default 3000) sets the
    /// phantom size; `FIT_EXP_VARIANTS` a comma list of variant names (default all).
    pub fn table1_variants() {
        use glam::DMat3;
        use lapshape::fit::{GuardMode, SolveStrategy};
        use lapshape::mesh::moments::volume_moments;
        use lapshape::mesh::quality::{edge_stats, relative_sd};
        use lapshape::shapes::phantom::c2;
        use lapshape::voxelize::{grid_around, voxelize};
        use lapshape::Mesh;
        let verts: usize = std::env::var("FIT_EXP_VERTS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(3000);
        let wanted: Option<Vec<String>> = std::env::var("FIT_EXP_VARIANTS")
            .ok()
            .map(|v| v.split(',').map(str::to_string).collect());
        let template = c2(verts);
        let c = volume_moments(&template).unwrap().centroid;
        let targets: Vec<(Mesh, lapshape::Volume<u8>)> = (1..=6)
            .map(|case| {
                let spec = lapshape::synth::table1_case(case, 0.2);
                let a = lapshape::synth::rotation_xyz_deg(spec.rotate_deg)
                    * DMat3::from_diagonal(spec.scale);
                let truth = Mesh::new(
                    template
                        .positions()
                        .iter()
                        .map(|&p| c + a * (p - c))
                        .collect(),
                    template.faces().to_vec(),
                )
                .unwrap();
                let g = grid_around(&truth, 0.2, 2.0).unwrap();
                let m = voxelize(&truth, g.dims, g.affine).unwrap();
                (truth, m)
            })
            .collect();
        let base = FitConfig::default();
        let variants: Vec<(&str, FitConfig)> = vec![
            ("default", base.clone()),
            (
                "moments",
                FitConfig {
                    init: InitMode::Moments,
                    ..base.clone()
                },
            ),
            (
                "iso",
                FitConfig {
                    init: InitMode::MomentsScale { isotropic: true },
                    ..base.clone()
                },
            ),
            (
                "com",
                FitConfig {
                    init: InitMode::Com,
                    ..base.clone()
                },
            ),
            (
                "affine10",
                FitConfig {
                    affine_refinement: 10,
                    ..base.clone()
                },
            ),
            (
                "affine30",
                FitConfig {
                    affine_refinement: 30,
                    ..base.clone()
                },
            ),
            (
                "template_ref",
                FitConfig {
                    laplacian_reference: LaplacianReference::Template,
                    ..base.clone()
                },
            ),
            (
                "current_ref",
                FitConfig {
                    laplacian_reference: LaplacianReference::Current,
                    ..base.clone()
                },
            ),
            (
                "affine30_template",
                FitConfig {
                    affine_refinement: 30,
                    laplacian_reference: LaplacianReference::Template,
                    ..base.clone()
                },
            ),
            (
                "affine30_current",
                FitConfig {
                    affine_refinement: 30,
                    laplacian_reference: LaplacianReference::Current,
                    ..base.clone()
                },
            ),
            (
                "guard_to_boundary",
                FitConfig {
                    guard: GuardMode::ToBoundary,
                    ..base.clone()
                },
            ),
            (
                "guard_off",
                FitConfig {
                    guard: GuardMode::Off,
                    ..base.clone()
                },
            ),
            (
                "refactor",
                FitConfig {
                    solver: SolveStrategy::Refactor,
                    ..base.clone()
                },
            ),
            (
                "k4",
                FitConfig {
                    kappa_max: 4,
                    ..base.clone()
                },
            ),
            (
                "k12",
                FitConfig {
                    kappa_max: 12,
                    ..base.clone()
                },
            ),
            (
                "eps002",
                FitConfig {
                    epsilon: lapshape::fit::Length::Mm(0.02),
                    ..base.clone()
                },
            ),
            (
                "eps005",
                FitConfig {
                    epsilon: lapshape::fit::Length::Mm(0.005),
                    ..base.clone()
                },
            ),
            (
                "k4_eps002",
                FitConfig {
                    kappa_max: 4,
                    epsilon: lapshape::fit::Length::Mm(0.02),
                    ..base.clone()
                },
            ),
            (
                "fixed20",
                FitConfig {
                    alpha_min: 20.0,
                    ..base.clone()
                },
            ),
            (
                "fixed1",
                FitConfig {
                    alpha_max: 1.0,
                    ..base.clone()
                },
            ),
        ];
        for (name, cfg) in variants {
            if let Some(w) = &wanted {
                if !w.iter().any(|x| x == name) {
                    continue;
                }
            }
            let mut line = String::new();
            let mut worst_dice: f64 = 1.0;
            let mut worst_corr: f64 = 0.0;
            let mut worst_rel: f64 = 0.0;
            let mut selfint = 0;
            let mut secs = 0.0;
            let mut fit_secs = 0.0;
            let mut all_conv = true;
            for (k, (truth, mask)) in targets.iter().enumerate() {
                let t = std::time::Instant::now();
                let r = match fit(&template, mask, &cfg, None, &mut NoObserver) {
                    Ok(r) => r,
                    Err(e) => {
                        line += &format!(" case{}: error {e}", k + 1);
                        continue;
                    }
                };
                secs += t.elapsed().as_secs_f64();
                fit_secs += r.report.trace.iter().map(|t| t.seconds).sum::<f64>();
                let edge = edge_stats(truth).mean;
                let corr = |m: &Mesh| {
                    m.positions()
                        .iter()
                        .zip(truth.positions())
                        .map(|(a, b)| (*a - *b).length())
                        .sum::<f64>()
                        / m.n_vertices() as f64
                        / edge
                };
                let rel = (relative_sd(&r.fitted, &template) - relative_sd(truth, &template))
                    .abs()
                    .max_element();
                let q = &r.report.qc;
                worst_dice = worst_dice.min(q.dice);
                worst_corr = worst_corr.max(corr(&r.fitted));
                worst_rel = worst_rel.max(rel);
                selfint += q.self_intersecting_pairs;
                all_conv &= r.report.converged;
                line += &format!(
                    "\n   case{} it {:3} f {:2} dice {:.4} corr {:.2}/{:.2} relSD {:.3} si {} flip {} msd {:.3} p95 {:.3} {:.2}s",
                    k + 1,
                    r.report.iterations,
                    r.report.solver.numeric_factorizations,
                    q.dice,
                    corr(&r.placed),
                    corr(&r.fitted),
                    rel,
                    q.self_intersecting_pairs,
                    q.flipped_faces,
                    q.surface_distance.mean,
                    q.surface_distance.p95,
                    t.elapsed().as_secs_f64()
                );
            }
            eprintln!(
                "{name}: worst dice {worst_dice:.4} worst corr {worst_corr:.2} edge, worst relSD dev {worst_rel:.3}, self-int {selfint}, all converged {all_conv}, {secs:.2}s total ({fit_secs:.2}s in iterations){line}"
            );
        }
    }

    /// The VerSe template on the eight other labels under configuration variants
    /// (`FIT_EXP_VARIANTS`, comma list).
    pub fn verse_variants() {
        use lapshape::fit::GuardMode;
        use lapshape::image::label::{select, LabelSelector};
        let image =
            lapshape::io::image::read_image(std::path::Path::new(crate::support::VERSE_SEG))
                .unwrap()
                .volume;
        let template = crate::support::verse_template(&image);
        let wanted: Option<Vec<String>> = std::env::var("FIT_EXP_VARIANTS")
            .ok()
            .map(|v| v.split(',').map(str::to_string).collect());
        let base = FitConfig {
            max_iterations: 300,
            ..FitConfig::default()
        };
        let variants: Vec<(&str, FitConfig)> = vec![
            ("default", base.clone()),
            (
                "affine10",
                FitConfig {
                    affine_refinement: 10,
                    ..base.clone()
                },
            ),
            (
                "current",
                FitConfig {
                    laplacian_reference: LaplacianReference::Current,
                    ..base.clone()
                },
            ),
            (
                "amin2",
                FitConfig {
                    alpha_min: 2.0,
                    ..base.clone()
                },
            ),
            (
                "amin5",
                FitConfig {
                    alpha_min: 5.0,
                    ..base.clone()
                },
            ),
            (
                "moments",
                FitConfig {
                    init: InitMode::Moments,
                    ..base.clone()
                },
            ),
            (
                "iso",
                FitConfig {
                    init: InitMode::MomentsScale { isotropic: true },
                    ..base.clone()
                },
            ),
            (
                "to_boundary",
                FitConfig {
                    guard: GuardMode::ToBoundary,
                    ..base.clone()
                },
            ),
            (
                "guard_off",
                FitConfig {
                    guard: GuardMode::Off,
                    ..base.clone()
                },
            ),
            (
                "tb3",
                FitConfig {
                    t_boundary_max: lapshape::fit::Length::Mm(3.0),
                    ..base.clone()
                },
            ),
            (
                "tb4",
                FitConfig {
                    t_boundary_max: lapshape::fit::Length::Mm(4.0),
                    ..base.clone()
                },
            ),
            (
                "tb3_min1",
                FitConfig {
                    t_boundary_max: lapshape::fit::Length::Mm(3.0),
                    t_boundary_min: lapshape::fit::Length::Mm(1.0),
                    ..base.clone()
                },
            ),
            (
                "tb3_affine",
                FitConfig {
                    t_boundary_max: lapshape::fit::Length::Mm(3.0),
                    affine_refinement: 10,
                    ..base.clone()
                },
            ),
            (
                "tb3_current",
                FitConfig {
                    t_boundary_max: lapshape::fit::Length::Mm(3.0),
                    laplacian_reference: LaplacianReference::Current,
                    ..base.clone()
                },
            ),
            (
                "rings2",
                FitConfig {
                    rings: 2,
                    ..base.clone()
                },
            ),
            (
                "tbmin1",
                FitConfig {
                    t_boundary_min: lapshape::fit::Length::Mm(1.0),
                    ..base.clone()
                },
            ),
            (
                "tbmin05",
                FitConfig {
                    t_boundary_min: lapshape::fit::Length::Mm(0.5),
                    ..base.clone()
                },
            ),
            (
                "tbmin1_amin2",
                FitConfig {
                    t_boundary_min: lapshape::fit::Length::Mm(1.0),
                    alpha_min: 2.0,
                    ..base.clone()
                },
            ),
            (
                "affine10_amin2",
                FitConfig {
                    affine_refinement: 10,
                    alpha_min: 2.0,
                    ..base.clone()
                },
            ),
            (
                "affine10_current",
                FitConfig {
                    affine_refinement: 10,
                    laplacian_reference: LaplacianReference::Current,
                    ..base.clone()
                },
            ),
        ];
        for (name, cfg) in variants {
            if let Some(w) = &wanted {
                if !w.iter().any(|x| x == name) {
                    continue;
                }
            }
            let mut line = String::new();
            let (mut worst, mut si, mut conv, mut secs) = (1.0f64, 0usize, 0usize, 0.0);
            for label in (16..=24).filter(|&l| l != 20) {
                let mask = select(&image, &LabelSelector::Label(label as f64));
                let r = fit(&template, &mask, &cfg, None, &mut NoObserver).unwrap();
                let q = &r.report.qc;
                worst = worst.min(q.dice);
                si += q.self_intersecting_pairs;
                conv += r.report.converged as usize;
                secs += r.report.wall_seconds;
                line += &format!(
                    "\n    L{label}: it {} conv {} dice {:.4} si {} flip {} msd {:.3} score {:.3} placed dice {:.3} angle {:.1}",
                    r.report.iterations, r.report.converged, q.dice, q.self_intersecting_pairs, q.flipped_faces,
                    q.surface_distance.mean, r.report.placement.score,
                    lapshape::eval::dice_masks(&lapshape::voxelize::voxelize_like(&r.placed, &mask).unwrap(), &mask),
                    r.report.placement.rotation_angle_deg,
                );
            }
            eprintln!(
                "{name}: worst dice {worst:.4} self-int {si} converged {conv}/8 {secs:.1}s{line}"
            );
        }
    }

    pub fn verse_progression() {
        use lapshape::image::label::{select, LabelSelector};
        let image =
            lapshape::io::image::read_image(std::path::Path::new(crate::support::VERSE_SEG))
                .unwrap()
                .volume;
        let template = crate::support::verse_template(&image);
        let label: f64 = std::env::var("FIT_EXP_LABEL")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(16.0);
        let mask = select(&image, &LabelSelector::Label(label));
        for cap in [1usize, 2, 4, 8, 16, 32, 64] {
            let cfg = FitConfig {
                max_iterations: cap,
                ..FitConfig::default()
            };
            let r = fit(&template, &mask, &cfg, None, &mut NoObserver).unwrap();
            let t = r.report.trace.last().unwrap();
            eprintln!(
                "cap {cap}: alpha {:.2} m {} dropped {} e {:.4} tb {:.2} dice {:.4} si {} flip {} edges {:.2}/{:.2}",
                t.alpha, t.m, t.dropped_by_guard, t.e_deform, t.t_boundary, r.report.qc.dice,
                r.report.qc.self_intersecting_pairs, r.report.qc.flipped_faces,
                r.report.qc.edges_fitted.min, r.report.qc.edges_fitted.max
            );
        }
    }

    pub fn verse_self_intersection_diagnosis() {
        use lapshape::image::label::{select, LabelSelector};
        use lapshape::mesh::self_intersections::self_intersecting_pairs;
        let image =
            lapshape::io::image::read_image(std::path::Path::new(crate::support::VERSE_SEG))
                .unwrap()
                .volume;
        let template = crate::support::verse_template(&image);
        let label: f64 = std::env::var("FIT_EXP_LABEL")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(16.0);
        let mask = select(&image, &LabelSelector::Label(label));
        let cap: usize = std::env::var("FIT_EXP_CAP")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(600);
        let cfg = FitConfig {
            max_iterations: cap,
            ..FitConfig::default()
        };
        let r = fit(&template, &mask, &cfg, None, &mut NoObserver).unwrap();
        let pairs = self_intersecting_pairs(&r.fitted);
        let e = r.report.config.mean_edge;
        let cent = |m: &lapshape::Mesh, f: u32| {
            let [a, b, c] = m.triangle(f as usize);
            (a + b + c) / 3.0
        };
        let mut hist = [0usize; 6];
        for &[f, g] in &pairs {
            let d = (cent(&r.placed, f) - cent(&r.placed, g)).length() / e;
            let k = if d < 1.5 {
                0
            } else if d < 3.0 {
                1
            } else if d < 6.0 {
                2
            } else if d < 12.0 {
                3
            } else if d < 24.0 {
                4
            } else {
                5
            };
            hist[k] += 1;
        }
        let states: Vec<_> = pairs
            .iter()
            .flat_map(|&[f, g]| [f, g])
            .flat_map(|f| r.fitted.faces()[f as usize])
            .map(|v| r.constraints[v as usize])
            .collect();
        let c = states
            .iter()
            .filter(|s| **s == lapshape::fit::ConstraintState::Constrained)
            .count();
        eprintln!("pairs {} placed-distance histogram (<1.5,<3,<6,<12,<24,>=24 edges) {hist:?}; corner states constrained {c}/{}", pairs.len(), states.len());
    }
}

mod fold {
    use lapshape::fit::{fit, FitConfig, NoObserver};
    use lapshape::shapes::phantom::c2;
    use lapshape::synth::{synthesize, table1_case};
    use lapshape::{Mesh, Volume};

    /// Table 1 case 6 of `template` at 0.2 mm (the library's synthetic-target construction).
    fn case6(template: &Mesh) -> Volume<u8> {
        synthesize(template, &table1_case(6, 0.2))
            .expect("case 6")
            .mask
    }

    pub fn fold_share_no_affine() {
        let n: usize = std::env::var("PROBE_N")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(20000);
        let template = c2(n);
        let mask = case6(&template);
        let cfg = FitConfig {
            affine_refinement: 0,
            ..FitConfig::default()
        };
        let t = std::time::Instant::now();
        let r = fit(&template, &mask, &cfg, None, &mut NoObserver).expect("fit");
        let wall = t.elapsed().as_secs_f64();
        let fold: f64 = r.report.trace.iter().map(|t| t.fold_seconds).sum();
        let solve: f64 = r.report.trace.iter().map(|t| t.solve_seconds).sum();
        let held: usize = r.report.trace.iter().map(|t| t.held_by_fold_check).sum();
        let mut h: u64 = 0xcbf29ce484222325;
        for p in r.fitted.positions() {
            for c in p.to_array() {
                h = (h ^ c.to_bits()).wrapping_mul(0x100000001b3);
            }
        }
        println!(
            "{} vertices: wall {wall:.2} s, {} iterations, fold {fold:.2} s ({:.0} %), solve {solve:.2} s, held {held}, position hash {h:016x}",
            template.n_vertices(),
            r.report.iterations,
            100.0 * fold / wall
        );
    }
}

fn main() -> ExitCode {
    let probe = std::env::args().nth(1).unwrap_or_default();
    match probe.as_str() {
        "ellipsoid_without_scaling" => variants::ellipsoid_without_scaling(),
        "solver_timings" => variants::solver_timings(),
        "table1_variants" => variants::table1_variants(),
        "verse_variants" => variants::verse_variants(),
        "verse_progression" => variants::verse_progression(),
        "verse_self_intersection_diagnosis" => variants::verse_self_intersection_diagnosis(),
        "fold_share_no_affine" => fold::fold_share_no_affine(),
        _ => {
            eprintln!("usage: fit_probes PROBE, PROBE one of: ellipsoid_without_scaling, solver_timings, table1_variants, verse_variants, verse_progression, verse_self_intersection_diagnosis, fold_share_no_affine");
            return ExitCode::from(2);
        }
    }
    ExitCode::SUCCESS
}
