//! `lapshape stats` end to end: a generated two-group study of the C2 phantom with a planted
//! bump (`lapshape phantom-study`), fitted by `lapshape batch`, analysed by `lapshape stats`,
//! finds the planted difference where it is, with the right sign, and nowhere else; the
//! outputs read back; bad input fails with exit code 2 and leaves no output.

use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_lapshape");

fn run(args: &[&str]) -> std::process::Output {
    let out = Command::new(BIN).args(args).output().unwrap();
    out
}

fn ok(args: &[&str]) {
    let out = run(args);
    assert!(
        out.status.success(),
        "lapshape {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `lapshape phantom-study -o OUT --per-group N --seed S [extra…]`.
fn phantom_study(out: &str, per_group: &str, seed: &str, extra: &[&str]) {
    let mut args = vec![
        "phantom-study",
        "-o",
        out,
        "--per-group",
        per_group,
        "--seed",
        seed,
    ];
    args.extend_from_slice(extra);
    ok(&args);
}

fn column(csv: &Path, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let c = header
        .iter()
        .position(|h| *h == name)
        .unwrap_or_else(|| panic!("{name} in {header:?}"));
    lines
        .map(|l| {
            l.split(',')
                .nth(c)
                .unwrap()
                .parse::<f64>()
                .unwrap_or(f64::NAN)
        })
        .collect()
}

#[test]
fn batch_then_stats_finds_the_planted_difference() {
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).to_string_lossy().into_owned();
    phantom_study(&d("study"), "10", "3", &[]);
    ok(&[
        "batch",
        "--manifest",
        &d("study/manifest.csv"),
        "--template",
        &d("study/template.vtk"),
        "-o",
        &d("fits"),
        "--quiet",
    ]);
    ok(&[
        "stats",
        "--meshes",
        &d("fits"),
        "-o",
        &d("stats"),
        "--permutations",
        "1000",
        "--quiet",
    ]);

    let truth = lapshape::io::mesh::read_mesh_with(
        &dir.path().join("study/truth.vtk"),
        &Default::default(),
    )
    .unwrap();
    let patch = truth.point_data.scalar("patch").unwrap().to_vec();
    let pos = truth.mesh.positions().to_vec();
    let centre = pos[(0..pos.len())
        .max_by(|&a, &b| pos[a].y.total_cmp(&pos[b].y))
        .unwrap()];
    let vertices = dir.path().join("stats/group/normal_vertices.csv");
    let p = column(&vertices, "p_tfce_fwe");
    let t = column(&vertices, "t");
    let planted = truth
        .point_data
        .scalar("planted_normal_mm")
        .unwrap()
        .to_vec();
    let height = planted.iter().cloned().fold(0.0, f64::max);
    // The patch's core: where the planted bump is at least half its height.
    let core: Vec<usize> = (0..pos.len())
        .filter(|&v| planted[v] >= 0.5 * height)
        .collect();
    let detected: Vec<usize> = (0..p.len()).filter(|&v| p[v] < 0.05).collect();
    let hit = core.iter().filter(|&&v| p[v] < 0.05).count();
    eprintln!(
        "{hit} of {} core vertices detected, {} detected in all",
        core.len(),
        detected.len()
    );
    assert!(
        hit as f64 >= 0.5 * core.len() as f64,
        "{hit} of {} core vertices detected",
        core.len()
    );
    for &v in &detected {
        assert!(t[v] > 0.0, "group b bulges outward: t > 0 at vertex {v}");
        let d = pos[v].distance(centre);
        assert!(
            d < 7.0 + 5.0,
            "vertex {v} detected {d:.1} mm from the patch centre"
        );
    }
    // The strongest cluster is on the patch; the effect there is about the planted height.
    let peak = column(
        &dir.path().join("stats/group/normal_clusters.csv"),
        "peak_vertex",
    )[0] as usize;
    assert!(patch[peak] > 0.0);
    let effect = column(&vertices, "effect_mm");
    assert!(
        (effect[peak] - planted[peak]).abs() < 0.5,
        "effect {} vs planted {}",
        effect[peak],
        planted[peak]
    );

    // Every output reads back: meshes with their arrays, JSON, the figures.
    let stats = lapshape::io::mesh::read_mesh_with(
        &dir.path().join("stats/group/normal.vtk"),
        &Default::default(),
    )
    .unwrap();
    for name in ["t", "mlog10p_tfce_fwe", "mlog10p_fwe", "q_fdr", "effect_mm"] {
        assert!(stats.point_data.scalar(name).is_some(), "{name}");
    }
    let vector = lapshape::io::mesh::read_mesh_with(
        &dir.path().join("stats/group/vector.vtk"),
        &Default::default(),
    )
    .unwrap();
    assert!(
        vector.point_data.vector("effect_mm").is_some() && vector.point_data.scalar("T2").is_some()
    );
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("stats/stats.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(json["subjects"].as_array().unwrap().len(), 20);
    assert_eq!(json["model"], "group");
    assert_eq!(
        column(&dir.path().join("stats/subjects.csv"), "pc1").len(),
        20
    );

    // The same run again gives the same bytes.
    ok(&[
        "stats",
        "--meshes",
        &d("fits"),
        "-o",
        &d("stats2"),
        "--permutations",
        "1000",
        "--quiet",
        "--response",
        "normal",
    ]);
    assert_eq!(
        std::fs::read(dir.path().join("stats/group/normal_vertices.csv")).unwrap(),
        std::fs::read(dir.path().join("stats2/group/normal_vertices.csv")).unwrap()
    );

    // Bad input: a model naming a missing variable; an existing output folder without --force.
    let out = run(&[
        "stats",
        "--meshes",
        &d("fits"),
        "-o",
        &d("bad"),
        "--model",
        "weight",
        "--quiet",
    ]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stderr).contains("weight"));
    assert!(!dir.path().join("bad").exists(), "no output left behind");
    let out = run(&[
        "stats",
        "--meshes",
        &d("fits"),
        "-o",
        &d("stats"),
        "--quiet",
    ]);
    assert_ne!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--force"));
}

#[test]
fn numeric_options_of_stats_and_phantom_study_show_and_enforce_their_ranges() {
    // Each option's help names its valid range, and a value outside it is refused before any
    // work: exit 2, a message naming the option, nothing written.
    let d = tempfile::tempdir().unwrap();
    let bin = env!("CARGO_BIN_EXE_lapshape");
    let help = |sub: &str| {
        let out = std::process::Command::new(bin)
            .args([sub, "--help"])
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ")
    };
    // (option, a value outside its range, the range as the help shows it, the range itself);
    // every option is also run at 0, negative, NaN, ±infinity and huge, each value outside its
    // range refused alike.
    use lapshape_stats::run::{
        CLUSTER_P_RANGE, MODES_RANGE, MODE_SD_RANGE, PERMUTATIONS_RANGE, SPECIFICITY_SAMPLES_RANGE,
        TFCE_EXPONENT_RANGE,
    };
    use lapshape_stats::synthetic::{
        BUMP_RANGE, PER_GROUP_RANGE, STRETCH_RANGE, STUDY_SPACING_RANGE, STUDY_VERTICES_RANGE,
    };
    type Range = lapshape::params::Range;
    type Opts = &'static [(&'static str, &'static str, &'static str, Range)];
    const EXTREMES: [&str; 6] = ["0", "-1", "nan", "inf", "-inf", "1e300"];
    let cases: &[(&str, Opts)] = &[
        (
            "stats",
            &[
                ("--permutations", "0", "[1, 10000000]", PERMUTATIONS_RANGE),
                ("--modes", "0", "[1, 1000]", MODES_RANGE),
                (
                    "--specificity-samples",
                    "1000000",
                    "[1, 100000]",
                    SPECIFICITY_SAMPLES_RANGE,
                ),
                ("--mode-sd", "0", "(0, 10]", MODE_SD_RANGE),
                ("--tfce-e", "-1", "(0, 10]", TFCE_EXPONENT_RANGE),
                ("--tfce-h", "nan", "(0, 10]", TFCE_EXPONENT_RANGE),
                ("--cluster-p", "0.7", "[0, 0.5]", CLUSTER_P_RANGE),
            ],
        ),
        (
            "phantom-study",
            &[
                ("--per-group", "1", "[2, 500]", PER_GROUP_RANGE),
                ("--vertices", "100", "[500, 50000]", STUDY_VERTICES_RANGE),
                ("--spacing", "0.01", "[0.1, 2] mm", STUDY_SPACING_RANGE),
                ("--bump", "-4", "[-3, 3] mm", BUMP_RANGE),
                ("--stretch", "0.7", "[0, 0.5]", STRETCH_RANGE),
            ],
        ),
    ];
    for (sub, opts) in cases {
        let text = help(sub);
        for (flag, bad, range, valid) in *opts {
            let shown = format!("Valid range: {range}.");
            let at = text
                .find(&format!("{flag} <"))
                .unwrap_or_else(|| panic!("{sub} {flag}"));
            assert!(
                text[at..].split(" --").next().unwrap().contains(&shown),
                "{sub} {flag}: help does not show {shown}: {}",
                &text[at..(at + 200).min(text.len())]
            );
            let outside = EXTREMES
                .into_iter()
                .filter(|v| !valid.contains(v.parse::<f64>().unwrap()));
            for bad in std::iter::once(*bad).chain(outside) {
                let out_dir = d.path().join(format!("{sub}{flag}{bad}"));
                let mut args = vec![sub.to_string(), "-o".into(), out_dir.display().to_string()];
                if *sub == "stats" {
                    args.extend(["--meshes".into(), d.path().display().to_string()]);
                }
                args.push(format!("{flag}={bad}"));
                let out = std::process::Command::new(bin)
                    .args(&args)
                    .output()
                    .unwrap();
                let err = String::from_utf8_lossy(&out.stderr);
                assert_eq!(out.status.code(), Some(2), "{sub} {flag}={bad}: {err}");
                assert!(err.contains(flag), "{sub} {flag}={bad}: {err}");
                assert!(
                    !out_dir.exists(),
                    "{sub} {flag}={bad} wrote {}",
                    out_dir.display()
                );
            }
        }
    }
}

#[test]
fn phantom_study_writes_every_subjects_true_surface() {
    // Each subject's truth/sub-XX.vtk is the template moved by that subject's normal offsets
    // and a rigid pose: distances between vertices are those of template + offset × normal
    // (a rigid motion keeps them), group b carries the study's planted bump and group a none,
    // and the surface is the one the subject's image was made from (Dice against it).
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).to_string_lossy().into_owned();
    phantom_study(&d("study"), "2", "5", &[]);
    let read = |p: &str| {
        lapshape::io::mesh::read_mesh_with(&dir.path().join(p), &Default::default()).unwrap()
    };
    let template = read("study/template.vtk");
    let truth = read("study/truth.vtk");
    let planted = truth.point_data.scalar("planted_normal_mm").unwrap();
    let pos = template.mesh.positions();
    let normals = template.mesh.vertex_normals();
    let nv = pos.len();
    for (i, group_b) in [(1, false), (2, true), (3, false), (4, true)] {
        let s = read(&format!("study/truth/sub-{i:02}.vtk"));
        assert_eq!(s.mesh.faces(), template.mesh.faces(), "sub-{i:02}");
        let carried = s.point_data.scalar("planted_normal_mm").unwrap();
        let variation = s.point_data.scalar("variation_normal_mm").unwrap();
        for v in 0..nv {
            let want = if group_b { planted[v] } else { 0.0 };
            assert_eq!(carried[v], want, "sub-{i:02} vertex {v}");
        }
        let sd = (variation.iter().map(|x| x * x).sum::<f64>() / nv as f64).sqrt();
        assert!((0.1..0.6).contains(&sd), "sub-{i:02}: variation SD {sd}");
        let unposed: Vec<glam::DVec3> = (0..nv)
            .map(|v| pos[v] + (carried[v] + variation[v]) * normals[v])
            .collect();
        let moved = s.mesh.positions();
        let mut moved_at_all = 0.0f64;
        for v in 0..nv {
            let w = (v * 7919 + 13) % nv;
            let (a, b) = (unposed[v].distance(unposed[w]), moved[v].distance(moved[w]));
            assert!((a - b).abs() < 1e-9, "sub-{i:02}: |{v}-{w}| {a} vs {b}");
            moved_at_all = moved_at_all.max(moved[v].distance(unposed[v]));
        }
        assert!(moved_at_all > 0.1, "sub-{i:02} has a pose");
        let json = d(&format!("eval{i}.json"));
        ok(&[
            "eval",
            "--mesh",
            &d(&format!("study/truth/sub-{i:02}.vtk")),
            "--image",
            &d(&format!("study/sub-{i:02}.nii.gz")),
            "--json",
            &json,
        ]);
        let ev: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let dice = ev["dice"].as_f64().unwrap();
        assert!(
            dice > 0.995,
            "sub-{i:02}: Dice {dice} against its own image"
        );
    }
}

#[test]
fn phantom_study_stretch_scales_each_subject_within_its_range() {
    // With --stretch s every subject is its normal offsets, then a linear map with singular
    // values in [1 − s, 1 + s], then a rigid pose: every ratio of a distance on its true surface
    // to the same distance before the map lies in that range, and the ratios spread (the map
    // is not a rotation). Without --stretch the same seed gives the same images.
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).to_string_lossy().into_owned();
    phantom_study(&d("plain"), "2", "5", &[]);
    phantom_study(&d("stretched"), "2", "5", &["--stretch", "0.2"]);
    let read = |p: &str| {
        lapshape::io::mesh::read_mesh_with(&dir.path().join(p), &Default::default()).unwrap()
    };
    let template = read("plain/template.vtk");
    let pos = template.mesh.positions();
    let normals = template.mesh.vertex_normals();
    let nv = pos.len();
    let mut spread_any = 0.0f64;
    for i in 1..=4 {
        let plain = read(&format!("plain/truth/sub-{i:02}.vtk"));
        let s = read(&format!("stretched/truth/sub-{i:02}.vtk"));
        let carried = s.point_data.scalar("planted_normal_mm").unwrap();
        let variation = s.point_data.scalar("variation_normal_mm").unwrap();
        assert_eq!(
            variation,
            plain.point_data.scalar("variation_normal_mm").unwrap(),
            "sub-{i:02}: the stretch changes nothing else"
        );
        let unposed: Vec<glam::DVec3> = (0..nv)
            .map(|v| pos[v] + (carried[v] + variation[v]) * normals[v])
            .collect();
        let moved = s.mesh.positions();
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for v in 0..nv {
            let w = (v * 7919 + 13) % nv;
            let a = unposed[v].distance(unposed[w]);
            if a < 1.0 {
                continue;
            }
            let r = moved[v].distance(moved[w]) / a;
            lo = lo.min(r);
            hi = hi.max(r);
        }
        assert!(
            lo >= 0.8 - 1e-9 && hi <= 1.2 + 1e-9,
            "sub-{i:02}: ratios {lo}..{hi}"
        );
        spread_any = spread_any.max(hi - lo);
    }
    assert!(spread_any > 0.05, "the stretch stretches: {spread_any}");
    assert_eq!(
        std::fs::read(dir.path().join("plain/sub-03.nii.gz")).unwrap(),
        {
            phantom_study(&d("again"), "2", "5", &["--stretch", "0"]);
            std::fs::read(dir.path().join("again/sub-03.nii.gz")).unwrap()
        },
        "--stretch 0 is the study without a stretch"
    );
}

#[test]
fn an_inward_bump_is_planted_on_the_same_patch() {
    // --bump accepts [-3, 3] mm: an inward bump marks the same patch as the outward one of the
    // same height, with the planted offsets negated (the patch is where anything is planted).
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).to_string_lossy().into_owned();
    phantom_study(&d("out"), "2", "5", &["--bump", "1.5"]);
    phantom_study(&d("in"), "2", "5", &["--bump=-1.5"]);
    let read = |p: &str| {
        lapshape::io::mesh::read_mesh_with(&dir.path().join(p), &Default::default()).unwrap()
    };
    let (outward, inward) = (read("out/truth.vtk"), read("in/truth.vtk"));
    let patch_out = outward.point_data.scalar("patch").unwrap();
    let patch_in = inward.point_data.scalar("patch").unwrap();
    assert!(patch_out.iter().sum::<f64>() > 10.0);
    assert_eq!(patch_in, patch_out);
    let (p_out, p_in) = (
        outward.point_data.scalar("planted_normal_mm").unwrap(),
        inward.point_data.scalar("planted_normal_mm").unwrap(),
    );
    for v in 0..p_out.len() {
        assert_eq!(p_in[v], -p_out[v], "vertex {v}");
    }
    let b_in = read("in/truth/sub-02.vtk");
    assert_eq!(b_in.point_data.scalar("planted_normal_mm").unwrap(), p_in);
}

#[test]
fn the_bumps_sign_leaves_the_subjects_as_they_are() {
    // The benchmark pairs a study with its dent (bench/run.py, study_pairs) on the premise that
    // the sign of --bump changes nothing else: group a's images are the same bytes, and group
    // b's subjects keep their own variation and differ only by the planted offsets.
    let dir = tempfile::tempdir().unwrap();
    let d = |p: &str| dir.path().join(p).to_string_lossy().into_owned();
    phantom_study(&d("out"), "2", "7", &["--bump", "1.5", "--stretch", "0.1"]);
    phantom_study(&d("in"), "2", "7", &["--bump=-1.5", "--stretch", "0.1"]);
    for a in ["sub-01", "sub-03"] {
        assert_eq!(
            std::fs::read(dir.path().join(format!("out/{a}.nii.gz"))).unwrap(),
            std::fs::read(dir.path().join(format!("in/{a}.nii.gz"))).unwrap(),
            "{a} (group a)"
        );
    }
    let read = |p: &str| {
        lapshape::io::mesh::read_mesh_with(&dir.path().join(p), &Default::default()).unwrap()
    };
    for b in ["sub-02", "sub-04"] {
        let (o, i) = (
            read(&format!("out/truth/{b}.vtk")),
            read(&format!("in/truth/{b}.vtk")),
        );
        assert_eq!(
            o.point_data.scalar("variation_normal_mm").unwrap(),
            i.point_data.scalar("variation_normal_mm").unwrap(),
            "{b}: its own variation"
        );
        let (po, pi) = (
            o.point_data.scalar("planted_normal_mm").unwrap(),
            i.point_data.scalar("planted_normal_mm").unwrap(),
        );
        assert!(po.iter().any(|&x| x > 1.0), "{b} carries the bump");
        for v in 0..po.len() {
            assert_eq!(pi[v], -po[v], "{b} vertex {v}");
        }
    }
}
