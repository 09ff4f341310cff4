//! Every numeric option of every subcommand and every fit-configuration key, at extreme values
//! (0, 1, −1, NaN, ±inf, 1e300, huge integers), on tiny generated inputs. For every run: no
//! panic and no signal, an exit code in {0, 2, 3}, a `lapshape: ` or clap message on stderr when
//! it is not 0, and no file left in the run's output folder when it fails.
//!
//! The options are read from each subcommand's `--help` (an option whose help shows a "Valid
//! range" is numeric; every other option taking a value must be one of the known path or text
//! options, so a new numeric option without a range fails here), and the configuration keys
//! from `lapshape fit --print-config`, so options and keys added later are covered without
//! editing this file. Also the crashes that used to abort the binary (`regression_*`).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lapshape::glam::DVec3;
use lapshape::io::image::write_image;
use lapshape::io::mesh::{write_mesh, PointData};
use lapshape::Mesh;

const EXTREMES: &[&str] = &[
    "0",
    "1",
    "-1",
    "NaN",
    "inf",
    "-inf",
    "1e300",
    "9223372036854775807",
    "18446744073709551616",
];

/// Options that take a value but are not numbers (paths, selectors, words).
const TEXT_OPTIONS: &[&str] = &[
    "--template",
    "--image",
    "--manifest",
    "--output",
    "--out",
    "--config",
    "--landmarks",
    "--landmarks-out",
    "--landmark-snap",
    "--report",
    "--mesh",
    "--json",
    "--truth",
    "--reference",
    "--mean-image",
    "--html",
];

/// Options whose value is a number inside a text (`--label 16`, `--scale 1,1,1`, `--rotate
/// x=10`, `--warp A,SEED`): tested with the extremes put into that form.
const NUMBER_IN_TEXT: &[(&str, &str)] = &[
    ("--label", "{}"),
    ("--scale", "{}"),
    ("--rotate", "x={}"),
    ("--warp", "{},1"),
];

fn lapshape(args: &[String]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lapshape"))
        .args(args)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .expect("the lapshape binary runs")
}

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

/// Tiny inputs shared by every run.
struct Inputs {
    _dir: tempfile::TempDir,
    root: PathBuf,
    template: PathBuf,
    image: PathBuf,
    manifest: PathBuf,
    fast: PathBuf,
}

/// An ellipsoid (semi-axes 6, 5, 4.5 mm) at `c`, voxelised at 1 mm.
fn ellipsoid_mask(c: DVec3, scale: f64) -> lapshape::Volume<u8> {
    let sph = lapshape::shapes::icosphere(3, 1.0, DVec3::ZERO);
    let ell = Mesh::new(
        sph.positions()
            .iter()
            .map(|p| c + *p * DVec3::new(6.0, 5.0, 4.5) * scale)
            .collect(),
        sph.faces().to_vec(),
    )
    .unwrap();
    let g = lapshape::voxelize::grid_around(&ell, 1.0, 3.0).unwrap();
    lapshape::voxelize::voxelize(&ell, g.dims, g.affine).unwrap()
}

impl Inputs {
    fn new() -> Inputs {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().to_path_buf();
        let inp = root.join("inp");
        std::fs::create_dir(&inp).unwrap();
        let template = inp.join("template.vtk");
        write_mesh(
            &template,
            &lapshape::shapes::icosphere(3, 5.0, DVec3::ZERO),
            &PointData::default(),
        )
        .unwrap();
        let image = inp.join("target.nii.gz");
        write_image(&image, &ellipsoid_mask(DVec3::ZERO, 1.0)).unwrap();
        let second = inp.join("second.nii.gz");
        write_image(&second, &ellipsoid_mask(DVec3::new(1.0, 0.0, 0.0), 1.1)).unwrap();
        let manifest = inp.join("manifest.csv");
        std::fs::write(
            &manifest,
            "id,image\na,target.nii.gz\nb,second.nii.gz\n".as_bytes(),
        )
        .unwrap();
        let fast = inp.join("fast.toml");
        std::fs::write(&fast, "max_iterations = 20\n").unwrap();
        Inputs {
            _dir: dir,
            root,
            template,
            image,
            manifest,
            fast,
        }
    }

    /// A fresh, empty output folder for one run.
    fn out_dir(&self, tag: &str) -> PathBuf {
        let n = std::fs::read_dir(&self.root).unwrap().count();
        let d = self.root.join(format!("run{n}-{tag}"));
        std::fs::create_dir(&d).unwrap();
        d
    }
}

/// Files (not folders) under `dir`, recursively.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(files_under(&p));
            } else {
                out.push(p);
            }
        }
    }
    out
}

/// The assertions of every run; returns the exit code.
fn check_run(what: &str, o: &Output, out: &Path) -> i32 {
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("panicked"), "{what}: panic: {err}");
    let code = o
        .status
        .code()
        .unwrap_or_else(|| panic!("{what}: killed by a signal: {:?}; {err}", o.status));
    assert!(
        [0, 2, 3].contains(&code),
        "{what}: exit code {code}; stderr: {err}"
    );
    if code != 0 {
        assert!(
            err.trim_start().starts_with("lapshape: ") || err.trim_start().starts_with("error: "),
            "{what}: exit {code} needs a message on stderr, got {err:?}"
        );
        let left = files_under(out);
        assert!(left.is_empty(), "{what}: failed but left {left:?}");
    }
    code
}

/// The options of `lapshape <sub...> --help` that take a value, with their help text.
fn value_options(sub: &[&str]) -> Vec<(String, String)> {
    let mut args: Vec<String> = sub.iter().map(|a| a.to_string()).collect();
    args.push("--help".into());
    let o = lapshape(&args);
    assert_eq!(o.status.code(), Some(0), "{sub:?} --help");
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let mut blocks: Vec<(String, String)> = Vec::new();
    for line in text.lines() {
        let t = line.trim_start();
        if t.starts_with('-') && line.starts_with("  ") {
            blocks.push((t.to_string(), String::new()));
        } else if let Some(b) = blocks.last_mut() {
            b.1.push(' ');
            b.1.push_str(t);
        }
    }
    blocks
        .into_iter()
        .filter_map(|(head, rest)| {
            let flag = head
                .split(|c: char| c.is_whitespace() || c == ',')
                .find(|w| w.starts_with("--"))?
                .to_string();
            let takes_value = head.contains('<');
            let help = format!("{head} {rest}")
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ");
            takes_value.then_some((flag, help))
        })
        .collect()
}

/// Run `base` + `--opt=value` for every numeric option of `sub` and every extreme value.
/// `skip` lists options tested elsewhere (or not applicable with this base).
fn sweep(inp: &Inputs, sub: &[&str], base: &dyn Fn(&Path) -> Vec<String>, skip: &[&str]) {
    let opts = value_options(sub);
    let mut numeric = 0;
    for (flag, help) in &opts {
        let form = NUMBER_IN_TEXT
            .iter()
            .find(|(f, _)| f == flag)
            .map(|(_, form)| *form);
        let ranged = help.contains("Valid range");
        if !ranged && form.is_none() {
            assert!(
                TEXT_OPTIONS.contains(&flag.as_str()),
                "{sub:?} {flag} takes a value but shows no valid range: {help}"
            );
            continue;
        }
        if skip.contains(&flag.as_str()) {
            continue;
        }
        numeric += 1;
        for v in EXTREMES {
            let value = form.unwrap_or("{}").replace("{}", v);
            let out = inp.out_dir(&flag[2..]);
            let mut args: Vec<String> = sub.iter().map(|a| a.to_string()).collect();
            args.extend(base(&out));
            args.push(format!("{flag}={value}"));
            let o = lapshape(&args);
            let what = args.join(" ");
            let code = check_run(&what, &o, &out);
            if ranged && code == 2 {
                let err = String::from_utf8_lossy(&o.stderr);
                if err.contains("outside its valid range") {
                    assert!(
                        err.contains(flag.as_str()),
                        "{what}: names the option: {err}"
                    );
                }
            }
        }
    }
    eprintln!("{sub:?}: {numeric} numeric options swept");
}

#[test]
fn every_numeric_option_of_fit_eval_info_and_phantom() {
    let inp = Inputs::new();
    // fit and eval: `--label` (a number inside a selector).
    sweep(
        &inp,
        &["fit"],
        &|out| {
            vec![
                "--template".into(),
                s(&inp.template),
                "--image".into(),
                s(&inp.image),
                "-o".into(),
                s(&out.join("fit.vtk")),
                "--config".into(),
                s(&inp.fast),
                "-q".into(),
            ]
        },
        &[],
    );
    sweep(
        &inp,
        &["eval"],
        &|out| {
            vec![
                "--mesh".into(),
                s(&inp.template),
                "--image".into(),
                s(&inp.image),
                "--json".into(),
                s(&out.join("eval.json")),
            ]
        },
        &[],
    );
    assert!(value_options(&["info"]).is_empty(), "info takes no options");
    for shape in ["sphere", "c2", "snowman"] {
        sweep(
            &inp,
            &["phantom", shape],
            &|out| vec!["-o".into(), s(&out.join("p.vtk"))],
            &[],
        );
    }
}

#[test]
fn every_numeric_option_of_synth_template_and_batch() {
    let inp = Inputs::new();
    sweep(
        &inp,
        &["synth"],
        &|out| {
            vec![
                "--mesh".into(),
                s(&inp.template),
                "-o".into(),
                s(&out.join("s")),
                "--spacing".into(),
                "1".into(),
            ]
        },
        &[],
    );
    sweep(
        &inp,
        &["template"],
        &|out| {
            vec![
                "--image".into(),
                s(&inp.image),
                "--label".into(),
                "1".into(),
                "--vertices".into(),
                "200".into(),
                "-o".into(),
                s(&out.join("t.vtk")),
                "-q".into(),
            ]
        },
        &["--label"],
    );
    sweep(
        &inp,
        &["template"],
        &|out| {
            vec![
                "--manifest".into(),
                s(&inp.manifest),
                "--config".into(),
                s(&inp.fast),
                "--vertices".into(),
                "200".into(),
                "-o".into(),
                s(&out.join("t.vtk")),
                "-q".into(),
            ]
        },
        &["--label", "--smooth", "--genus", "--vertices"],
    );
    sweep(
        &inp,
        &["batch"],
        &|out| {
            vec![
                "--manifest".into(),
                s(&inp.manifest),
                "--template".into(),
                s(&inp.template),
                "--config".into(),
                s(&inp.fast),
                "-o".into(),
                s(&out.join("b")),
                "-q".into(),
            ]
        },
        &["--label"],
    );
}

#[test]
fn every_numeric_option_of_experiment_and_demo() {
    let inp = Inputs::new();
    sweep(
        &inp,
        &["experiment", "paper"],
        &|out| {
            vec![
                "--template".into(),
                s(&inp.template),
                "--spacing".into(),
                "1".into(),
                "-o".into(),
                s(&out.join("p")),
            ]
        },
        &[],
    );
    sweep(
        &inp,
        &["experiment", "snowman"],
        &|out| {
            vec![
                "--vertices".into(),
                "642".into(),
                "--spacing".into(),
                "1".into(),
                "-o".into(),
                s(&out.join("sn")),
            ]
        },
        &[],
    );
    assert!(
        value_options(&["experiment", "rigidity"])
            .iter()
            .all(|(f, _)| TEXT_OPTIONS.contains(&f.as_str())),
        "rigidity takes no numeric option"
    );
    sweep(
        &inp,
        &["demo"],
        &|out| {
            vec![
                "--vertices".into(),
                "500".into(),
                "--spacing".into(),
                "1".into(),
                "-o".into(),
                s(&out.join("d")),
            ]
        },
        &[],
    );
}

/// The keys of `lapshape fit --print-config` as TOML paths (`alpha_max`, `init.mode`).
fn config_keys() -> Vec<String> {
    let o = lapshape(&["fit".into(), "--print-config".into()]);
    assert_eq!(o.status.code(), Some(0));
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let mut table = String::new();
    let mut keys = Vec::new();
    for line in text.lines().map(str::trim) {
        if line.starts_with('#') || line.is_empty() {
            continue;
        }
        if line.starts_with('[') {
            table = line.trim_matches(|c| c == '[' || c == ']').to_string();
        } else if let Some((k, _)) = line.split_once('=') {
            let k = k.trim();
            keys.push(if table.is_empty() {
                k.to_string()
            } else {
                format!("{table}.{k}")
            });
        }
    }
    keys
}

/// A configuration file's text with `key = value` (a dotted key goes into its table), on top of
/// a small iteration cap unless the key is the cap.
fn config_text(key: &str, value: &str) -> String {
    let mut t = String::new();
    if key != "max_iterations" {
        t.push_str("max_iterations = 20\n");
    }
    match key.split_once('.') {
        Some((table, k)) => t.push_str(&format!("[{table}]\n{k} = {value}\n")),
        None => t.push_str(&format!("{key} = {value}\n")),
    }
    t
}

#[test]
fn every_config_key_at_extreme_values() {
    let inp = Inputs::new();
    let keys = config_keys();
    assert!(keys.len() >= 20, "{keys:?}");
    let mut values: Vec<String> = EXTREMES
        .iter()
        .map(|v| match *v {
            "NaN" => "nan".to_string(),
            other => other.to_string(),
        })
        .collect();
    values.extend(["0.5", "\"auto\"", "true", "\"x\""].map(String::from));
    let mut accepted = 0;
    for key in &keys {
        for v in &values {
            let out = inp.out_dir("cfg");
            let cfg = out.join("c.toml");
            std::fs::write(&cfg, config_text(key, v)).unwrap();
            let fit = out.join("fit");
            std::fs::create_dir(&fit).unwrap();
            let args: Vec<String> = [
                "fit",
                "--template",
                &s(&inp.template),
                "--image",
                &s(&inp.image),
                "-o",
                &s(&fit.join("fit.vtk")),
                "--config",
                &s(&cfg),
                "-q",
            ]
            .map(String::from)
            .to_vec();
            let o = lapshape(&args);
            let code = check_run(&format!("{key} = {v}"), &o, &fit);
            if code == 0 {
                accepted += 1;
            } else if code == 2 {
                let err = String::from_utf8_lossy(&o.stderr);
                // The key, or for a key inside a table the table (`[init]` without its `mode`).
                let leaf = key.rsplit('.').next().unwrap();
                let table = key.split('.').next().unwrap();
                assert!(
                    err.contains(leaf) || err.contains(table),
                    "{key} = {v}: names the key: {err}"
                );
            }
        }
    }
    eprintln!(
        "{} keys × {} values, {accepted} accepted",
        keys.len(),
        values.len()
    );
    assert!(accepted > keys.len() / 2, "{accepted}");
}

#[test]
fn print_config_documents_every_key_and_parses_back() {
    let o = lapshape(&["fit".into(), "--print-config".into()]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    let parsed = lapshape::fit::FitConfig::from_toml_str(&text).unwrap();
    assert_eq!(parsed, lapshape::fit::FitConfig::default());
    let lines: Vec<&str> = text.lines().collect();
    for (i, l) in lines.iter().enumerate() {
        let t = l.trim();
        if t.is_empty() || t.starts_with('#') || t.starts_with('[') {
            continue;
        }
        assert!(
            i >= 2 && lines[i - 1].starts_with("# default: ") && lines[i - 2].starts_with("# "),
            "{t} needs a meaning and a default/valid comment:\n{text}"
        );
        assert!(lines[i - 1].contains("valid: "), "{}", lines[i - 1]);
    }
    assert!(
        text.contains("# default: 20; valid: [0.001, 1000000]\nalpha_max = 20"),
        "{text}"
    );
}

// ----- crashes that used to abort the binary ----------------------------------------------------

fn run_expect(args: &[&str], out: &Path, code: i32, names: &[&str]) -> String {
    let a: Vec<String> = args.iter().map(|x| x.to_string()).collect();
    let t = std::time::Instant::now();
    let o = lapshape(&a);
    let what = args.join(" ");
    assert_eq!(check_run(&what, &o, out), code, "{what}");
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    for n in names {
        assert!(err.contains(n), "{what}: should name {n}: {err}");
    }
    eprintln!("{what}: {:.2} s", t.elapsed().as_secs_f64());
    err
}

#[test]
fn regression_template_smooth_1000_is_refused_before_allocating() {
    let inp = Inputs::new();
    let out = inp.out_dir("smooth");
    let t = std::time::Instant::now();
    run_expect(
        &[
            "template",
            "--image",
            &s(&inp.image),
            "--smooth",
            "1000",
            "-o",
            &s(&out.join("t.vtk")),
        ],
        &out,
        2,
        &["--smooth", "1000", "[0, 10] mm"],
    );
    assert!(t.elapsed().as_secs_f64() < 5.0);
}

#[test]
fn regression_template_vertices_1e8_is_refused() {
    let inp = Inputs::new();
    let out = inp.out_dir("vertices");
    for v in ["100000000", "1e8"] {
        run_expect(
            &[
                "template",
                "--image",
                &s(&inp.image),
                "--vertices",
                v,
                "-o",
                &s(&out.join("t.vtk")),
            ],
            &out,
            2,
            &["--vertices", "[20, 200000]"],
        );
    }
}

#[test]
fn regression_phantom_out_of_range_is_refused_not_clamped() {
    let inp = Inputs::new();
    let out = inp.out_dir("phantom");
    for (shape, v) in [("c2", "499"), ("snowman", "200001"), ("sphere", "11")] {
        run_expect(
            &[
                "phantom",
                shape,
                "--vertices",
                v,
                "-o",
                &s(&out.join("p.vtk")),
            ],
            &out,
            2,
            &["--vertices", v],
        );
    }
}

/// `lapshape experiment snowman` (the README's Fig. 2 command) panicked: its 20 000-vertex
/// snowman target had a non-manifold edge. A small sphere and coarse voxels keep it fast; the
/// target phantom is the same.
#[test]
fn regression_experiment_snowman_runs() {
    let inp = Inputs::new();
    let out = inp.out_dir("snowman");
    let dir = out.join("sn");
    run_expect(
        &[
            "experiment",
            "snowman",
            "--vertices",
            "642",
            "--spacing",
            "1",
            "-o",
            &s(&dir),
        ],
        &out,
        0,
        &[],
    );
    assert!(dir.join("snowman.md").exists());
}
