//! Every command line shown in README.md and docs/*.md is run here, or, where it cannot run
//! inside `cargo test`, checked against what runs it; and the outputs the docs quote are compared
//! with what the commands write. So the docs and the tool cannot drift apart unnoticed.
//!
//! What counts as a command:
//! - in fenced blocks marked `sh`, `bash`, `shell` or `console`: every non-blank line (a leading
//!   `$ ` prompt removed, lines ending in `\` joined with the next, `#` comments dropped). A
//!   fenced block of any other language must not hold a line starting with `lapshape ` or
//!   `cargo ` (mark it `sh`).
//! - inline code spans outside fenced blocks (also across a line break; `\|` in tables read as
//!   `|`) whose first word, after `NAME=value` assignments, is a program: `lapshape`, `cargo`,
//!   `snakemake`, `pip`, `python3` or a script path (`.ci/…`). A lone program name (`cargo`,
//!   `python3`) is not a command; a lone script path must be an executable file; `lapshape::…`
//!   is a Rust path.
//!
//! How each is checked:
//! - `lapshape` followed only by subcommand names (`lapshape batch`) is a reference: the
//!   subcommand's `--help` must succeed.
//! - a `lapshape` command written as syntax — `[optional]` parts, `a|b` alternatives, `…`,
//!   `<x>`, or an upper-case placeholder (`FILE`, `M.csv`, `OUT/<id>/fit.vtk`) — is not run: its
//!   subcommands, every option it names and every alternative it offers must appear in the
//!   `--help` of the subcommand.
//! - everything else needs an entry in [`TABLE`], keyed by its text (whitespace collapsed); a
//!   command without an entry fails, and so does an entry whose command no longer appears:
//!   - `Run`: executed in a fresh folder with the doc's words unchanged (`lapshape` and
//!     `cargo run --release --` are the binary this test run built), the input files it names
//!     provided there (small real or generated data), declared smaller sizes appended for the
//!     slow ones; its exit code, key lines of stdout/stderr and the files it writes are checked,
//!     and where the docs quote its output, the quote is compared with it. A command too slow
//!     to finish here at any size (a 200 000-vertex remeshing) is stopped once it prints the
//!     documented line that comes before the work.
//!   - `Defaults`: the same command as another entry with options spelled at their defaults
//!     (`lapshape demo --vertices 8000 --spacing 0.2`): each must be the `[default: …]` of
//!     `--help`.
//!   - `Fragment`: a part of a command in prose (`lapshape eval --template`): help check.
//!   - `Cargo`: a cargo command: its package, test/bench/example targets, test-name filter,
//!     `--ignored` tests, environment variables and paths exist; a `cargo test` without
//!     `--ignored` is run by CI's `cargo test --workspace` (.ci/run must say so).
//!   - `Ci`: a command only CI runs (snakemake, pip, the scripts): the named script holds it.
//!   - `NotRun`: cannot run here at all (a Slurm cluster); the reason is given, the paths and
//!     `lapshape` options it names must exist.
//!
//! Also compared with what the tool writes: docs/measured-demo.md (below its marker line, the
//! `demo.md` of the full-size demo, timings aside), the Fig. 1 and Fig. 2 sections of
//! docs/experiments.md and its list of each experiment's output files, the `--print-config`
//! blocks of docs/fit.md, the README's parameter-range table (each option's `--help`), and every
//! fenced block whose first line is `# <path>` of a repository file (that file, comments and
//! blank lines aside). A code span naming a repository path (`crates/…`, `docs/…`, `data/…`,
//! `workflow/…`, `.ci/…`) must name an existing one.
//!
//! Run time: the full-size demo (≈ 20 s of CPU) runs in parallel with the other commands
//! (≈ 15 s of CPU together); 41–46 s wall on two cores shared with other builds (load ≈ 6).
//!
//! Longer than the project's ~800-line guide on purpose: one table of every command the docs show
//! (with how it is run or checked) and the checkers it needs; splitting them would split the
//! table from the code that reads it.

use std::collections::{BTreeSet, HashMap};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Instant;

// ---------------------------------------------------------------------------------------------
// The table

/// How one documented command is checked.
enum Check {
    Run(Run),
    Fragment,
    Cargo,
    Ci {
        script: &'static str,
        contains: &'static [&'static str],
    },
    NotRun {
        reason: &'static str,
    },
    /// The command `of` with options spelled out at their defaults: each `--option value`
    /// must be the option's default in `--help` (so it is the run of `of`).
    Defaults {
        of: &'static str,
    },
}

/// A command executed in a fresh folder.
struct Run {
    /// Writes the input files the command names into the folder.
    setup: fn(&Path),
    /// Appended to the doc's words (smaller sizes for slow commands).
    extra: &'static [&'static str],
    /// Expected exit code.
    code: i32,
    /// Substrings that must occur in stdout / stderr.
    stdout: &'static [&'static str],
    stderr: &'static [&'static str],
    /// Files (relative to the folder; `*` matches within a name) that must exist afterwards.
    files: &'static [&'static str],
    /// Stop the command once a stderr line contains this (a run too slow to finish here: the
    /// documented announcement is checked, not the result; exit code and files are not).
    stop_after: Option<&'static str>,
    /// Further checks (comparisons with what the docs quote).
    then: Option<fn(&Path, &Output)>,
}

const RUN: Run = Run {
    setup: no_setup,
    extra: &[],
    code: 0,
    stdout: &[],
    stderr: &[],
    files: &[],
    stop_after: None,
    then: None,
};

struct Entry {
    cmd: &'static str,
    check: Check,
}

/// `cargo run --release --` before the arguments is the binary.
const CARGO_RUN: [&str; 4] = ["cargo", "run", "--release", "--"];

/// The README's demo command: the full-size demo, whose `demo.md` is docs/measured-demo.md.
const DEMO: &str = "cargo run --release -- demo";

const TABLE: &[Entry] = &[
    // README.md
    Entry {
        cmd: DEMO,
        check: Check::Run(Run {
            stdout: &["# Table 2 (reproduced)", "# Fig. 4 (reproduced)"],
            stderr: &["template out/demo/c2_phantom.vtk: 8000 vertices, genus 3"],
            files: &[
                "out/demo/demo.md",
                "out/demo/c2_phantom.vtk",
                "out/demo/paper/table2.md",
                "out/demo/paper/fig_table2.png",
                "out/demo/paper/fig4_landmarks.svg",
            ],
            then: Some(demo_matches_measured_demo_md),
            ..RUN
        }),
    },
    Entry {
        // docs/measured-demo.md: the record of the demo names its options.
        cmd: "lapshape demo --vertices 8000 --spacing 0.2",
        check: Check::Defaults { of: DEMO },
    },
    Entry {
        cmd: "cargo test --workspace --release",
        check: Check::Ci {
            script: ".ci/run",
            contains: &["cargo test --workspace --release --locked"],
        },
    },
    Entry {
        cmd: "cargo install --path crates/lapshape-cli",
        check: Check::Cargo,
    },
    Entry {
        cmd: "lapshape fit --print-config",
        check: Check::Run(Run {
            stdout: &["# default: 10; valid: [0, 1000]", "[qc]", "[init]"],
            then: Some(print_config_matches_fit_md),
            ..RUN
        }),
    },
    Entry {
        cmd: "python3 bench/run.py",
        check: Check::NotRun {
            reason: "the correspondence benchmark: about 12 minutes, installs trimesh from PyPI into \
                     bench/.venv; its results are committed in bench/results/ (bench/README.md)",
        },
    },
    Entry {
        cmd: "python3 bench/run.py --quick",
        check: Check::NotRun {
            reason: "the benchmark's subset: a few minutes, installs trimesh from PyPI into \
                     bench/.venv; its results are committed in bench/results/quick/",
        },
    },
    // docs/affine-reference.md
    Entry {
        cmd: "python3 bench/run.py --variant previous=bench/configs/previous.toml",
        check: Check::NotRun {
            reason: "the full benchmark with the previous default as a variant: about 15 \
                     minutes, installs its venv; its results are committed in bench/results/",
        },
    },
    // docs/correspondence.md
    Entry {
        cmd: "python3 bench/run.py --no-peer --variant rotated=bench/configs/rotated.toml --out bench/results/rotated --work bench/work/rotated",
        check: Check::NotRun {
            reason: "the benchmark without the peer, the default against the rotated reference: \
                     a few minutes, installs its venv; its results are committed in \
                     bench/results/rotated/",
        },
    },
    Entry {
        cmd: "python3 bench/run.py --no-peer --variant stiff_rotated2=bench/configs/stiff_rotated2.toml --variant stiff_rotated2_end05=bench/configs/stiff_rotated2_end05.toml --out bench/results/candidates-stiff --work bench/work/candidates-stiff",
        check: Check::NotRun {
            reason: "the benchmark without the peer, the default against a stiffer rotation-aware \
                     prior: a few minutes, installs its venv; its results are committed in \
                     bench/results/candidates-stiff/",
        },
    },
    Entry {
        cmd: "python3 bench/run.py --no-peer --variant sliding=bench/configs/sliding.toml --variant sliding_beta07=bench/configs/sliding_beta07.toml --variant sliding_beta05=bench/configs/sliding_beta05.toml --out bench/results/sliding --work bench/work/sliding",
        check: Check::NotRun {
            reason: "the benchmark without the peer, the default against the sliding data term \
                     and two partial pulls: \
                     a few minutes, installs its venv; its results are committed in \
                     bench/results/sliding/",
        },
    },
    // docs/crease-relaxation.md
    Entry {
        cmd: "python3 bench/run.py --no-peer --variant crease2=bench/configs/crease2.toml --out bench/results/crease --work bench/work/crease",
        check: Check::NotRun {
            reason: "the benchmark without the peer, the default against the crease \
                     relaxation: a few minutes, installs its venv; its results are committed in \
                     bench/results/crease/",
        },
    },
    // docs/surface-fit.md
    Entry {
        cmd: "python3 bench/run.py --no-peer --variant surface=bench/configs/surface.toml --variant surface_sliding=bench/configs/surface_sliding.toml --out bench/results/surface --work bench/work/surface",
        check: Check::NotRun {
            reason: "the benchmark without the peer, the default against the surface fit alone \
                     and with the sliding data term: a few minutes, installs its venv; its \
                     results are committed in bench/results/surface/",
        },
    },
    Entry {
        cmd: "python3 bench/run.py --no-peer --variant rings2=bench/configs/rings2.toml --variant alpha_min2=bench/configs/alpha_min2.toml --out bench/results/candidates --work bench/work/candidates",
        check: Check::NotRun {
            reason: "the benchmark without the peer, the default against two candidate \
                     settings: a few minutes, installs its venv; its results are committed in \
                     bench/results/candidates/",
        },
    },
    Entry {
        cmd: "python3 bench/run.py --no-peer --variant alpha_min05=bench/configs/alpha_min05.toml --out bench/results/alpha-min --work bench/work/alpha-min",
        check: Check::NotRun {
            reason: "the benchmark without the peer, the default against a softer end of the \
                     schedule: a few minutes, installs its venv; its results are committed in \
                     bench/results/alpha-min/",
        },
    },
    // docs/batch.md
    Entry {
        cmd: "lapshape batch --jobs 2 --landmarks",
        check: Check::Fragment,
    },
    Entry {
        cmd: "lapshape batch --summary-only",
        check: Check::Fragment,
    },
    Entry {
        cmd: "python3 -m venv",
        check: Check::Ci {
            script: ".ci/workflow-test.sh",
            contains: &["python3 -m venv \"$VENV\""],
        },
    },
    Entry {
        cmd: "cargo run -p lapshape --example batch_cohort -- DIR 3 3000 0.5",
        check: Check::Ci {
            script: ".ci/workflow-test.sh",
            contains: &[
                "--example batch_cohort",
                "\"$OUTDIR/examples/batch_cohort\" \"$WORK/cohort\" \"$n_subjects\" \"$n_vertices\" \"$spacing\"",
                "${WORKFLOW_COHORT:-3 3000 0.5}",
            ],
        },
    },
    Entry {
        cmd: "cargo test",
        check: Check::Ci {
            script: ".ci/workflow-test.sh",
            contains: &["cargo test --workspace --release --locked --no-run"],
        },
    },
    Entry {
        // docs/history.md: the CI of an earlier date.
        cmd: "cargo test --workspace",
        check: Check::Ci {
            script: ".ci/run",
            contains: &["cargo test --workspace"],
        },
    },
    Entry {
        cmd: "cargo test --no-run",
        check: Check::Ci {
            script: ".ci/workflow-test.sh",
            contains: &["cargo test --workspace --release --locked --no-run"],
        },
    },
    Entry {
        cmd: "WORKFLOW_PROFILE=test .ci/workflow-test.sh",
        check: Check::Ci {
            script: ".ci/run",
            contains: &["WORKFLOW_PROFILE=test .ci/workflow-test.sh"],
        },
    },
    // docs/python.md
    Entry {
        cmd: "pip install maturin numpy pytest",
        check: Check::Ci {
            script: ".ci/python-test.sh",
            contains: &["/bin/pip\" install", "\"maturin==$MATURIN_VERSION\" numpy pytest"],
        },
    },
    Entry {
        cmd: "maturin build --release -m crates/lapshape-py/Cargo.toml -o dist",
        check: Check::Ci {
            script: ".ci/python-test.sh",
            contains: &["maturin\" build --release", "-m crates/lapshape-py/Cargo.toml -o"],
        },
    },
    Entry {
        cmd: "pip install --no-index --find-links dist lapshape",
        check: Check::Ci {
            script: ".ci/python-test.sh",
            contains: &["/bin/pip\" install", "--no-index --find-links \"$WORK/wheels\" lapshape"],
        },
    },
    Entry {
        cmd: "pip install snakemake",
        check: Check::Ci {
            script: ".ci/workflow-test.sh",
            contains: &["/bin/pip\" install", "\"snakemake==$SNAKEMAKE_VERSION\""],
        },
    },
    Entry {
        cmd: "snakemake -s workflow/Snakefile --configfile workflow/config.yaml --cores 8",
        check: Check::Ci {
            // CI runs it with its own generated config and 2 cores.
            script: ".ci/workflow-test.sh",
            contains: &[
                "/bin/snakemake\" -s \"$ROOT/workflow/Snakefile\" --configfile",
                "--cores 2",
            ],
        },
    },
    Entry {
        cmd: "pip install snakemake snakemake-executor-plugin-slurm",
        check: Check::NotRun {
            reason: "the Slurm executor plugin is of use on a Slurm cluster only",
        },
    },
    Entry {
        cmd: "snakemake -s workflow/Snakefile --configfile workflow/config.yaml --profile workflow/profiles/slurm",
        check: Check::NotRun {
            reason: "needs a Slurm cluster; the same workflow runs locally in .ci/workflow-test.sh",
        },
    },
    Entry {
        cmd: "cargo bench -p lapshape --bench batch",
        check: Check::Cargo,
    },
    Entry {
        cmd: "lapshape phantom c2 --vertices 2500 -o template.vtk",
        check: Check::Run(Run {
            stderr: &["wrote template.vtk ("],
            files: &["template.vtk"],
            ..RUN
        }),
    },
    // docs/experiments.md
    Entry {
        cmd: "lapshape experiment paper",
        check: Check::Run(Run {
            // The documented run takes the 8000-vertex phantom at 0.2 mm (as the demo, run
            // above at full size); here its outputs are checked on a small phantom.
            extra: &["--vertices", "500", "--spacing", "1.0"],
            stdout: &["# Table 2 (reproduced)", "Template: 500 vertices", "# Fig. 4"],
            stderr: &["experiment paper: 6 cases + Fig. 4 in"],
            files: &["out/experiment-paper/table2.md"],
            then: Some(paper_writes_the_documented_files),
            ..RUN
        }),
    },
    Entry {
        cmd: "lapshape experiment rigidity",
        check: Check::Run(Run {
            stdout: &["# Fig. 1"],
            files: &["out/experiment-rigidity/rigidity.md"],
            then: Some(rigidity_matches_experiments_md),
            ..RUN
        }),
    },
    Entry {
        cmd: "lapshape experiment snowman",
        check: Check::Run(Run {
            stdout: &["# Fig. 2"],
            files: &["out/experiment-snowman/snowman.md"],
            then: Some(snowman_matches_experiments_md),
            ..RUN
        }),
    },
    Entry {
        cmd: "LAPSHAPE_PAPER_OUT=out/paper cargo run --release -p lapshape-experiments --example paper_run",
        check: Check::Cargo,
    },
    Entry {
        cmd: "cargo test -p lapshape-experiments --test experiments",
        check: Check::Cargo,
    },
    Entry {
        cmd: "cargo run --release --",
        check: Check::Cargo,
    },
    // docs/figures.md
    Entry {
        cmd: "cargo run --release -p lapshape-figures --example render_bench",
        check: Check::Cargo,
    },
    Entry {
        cmd: "cargo test --release -p lapshape-figures",
        check: Check::Cargo,
    },
    Entry {
        cmd: "cargo test --release -p lapshape-stats --test it figures",
        check: Check::Cargo,
    },
    // docs/fit.md
    Entry {
        cmd: "cargo run --release -p lapshape --example placement_cohorts -- c2|sym",
        check: Check::Cargo,
    },
    Entry {
        cmd: "lapshape eval --template",
        check: Check::Fragment,
    },
    Entry {
        cmd: "cargo test -p lapshape --test it fit_qc_flags -- --nocapture",
        check: Check::Cargo,
    },
    Entry {
        cmd: "cargo run --release -p lapshape --example placement_cohorts -- c2",
        check: Check::Cargo,
    },
    Entry {
        cmd: "cargo test -p lapshape --test it fit_qc_flags",
        check: Check::Cargo,
    },
    Entry {
        cmd: "cargo test -p lapshape --test it fit_table1",
        check: Check::Cargo,
    },
    Entry {
        cmd: "cargo test -p lapshape --test it fit_verse",
        check: Check::Cargo,
    },
    Entry {
        cmd: "cargo test -p lapshape --test it template_verse",
        check: Check::Cargo,
    },
    Entry {
        cmd: "cargo test -p lapshape --test it template_group",
        check: Check::Cargo,
    },
    Entry {
        cmd: "cargo test -p lapshape --test it -- --nocapture fit_table1 fit_verse",
        check: Check::Cargo,
    },
    Entry {
        cmd: "cargo run --release -p lapshape --example fit_probes -- table1_variants",
        check: Check::Cargo,
    },
    Entry {
        cmd: "FIT_BENCH_QUICK=1 cargo bench -p lapshape --bench fit",
        check: Check::Cargo,
    },
    Entry {
        cmd: "FIT_BENCH_BASELINE=lapshape-main FIT_BENCH_QUICK=1 cargo bench -p lapshape --bench fit",
        check: Check::Cargo,
    },
    Entry {
        cmd: "lapshape template --image data/verse004-thoracolumbar/sub-verse004_seg-vert_msk.nii.gz --label 20 --genus 1 -o t20.vtk",
        check: Check::Run(Run {
            setup: verse_in_data,
            stderr: &["wrote t20.vtk (3000 vertices, 6000 faces, genus 1)"],
            files: &["t20.vtk", "t20_report.json"],
            ..RUN
        }),
    },
    Entry {
        cmd: "lapshape template --label 20 --genus 1",
        check: Check::Fragment,
    },
    Entry {
        cmd: "cargo run --release -p lapshape --example fit_probes -- fold_share_no_affine",
        check: Check::Cargo,
    },
    // docs/stats.md and the README's shape statistics
    Entry {
        cmd: "lapshape phantom-study -o study",
        check: Check::Run(Run {
            stderr: &["wrote a study of 20 subjects in study"],
            files: &["study/manifest.csv", "study/template.vtk", "study/truth.vtk", "study/sub-20.nii.gz", "study/truth/sub-20.vtk"],
            ..RUN
        }),
    },
    Entry {
        cmd: "lapshape batch --manifest study/manifest.csv --template study/template.vtk -o fits",
        check: Check::Run(Run {
            setup: small_study,
            stderr: &["batch: 6 ok (0 reused), 0 failed"],
            files: &["fits/summary.csv", "fits/sub-06/fit.vtk"],
            ..RUN
        }),
    },
    Entry {
        cmd: "lapshape eval --mesh fits/sub-01/fit.vtk --image study/sub-01.nii.gz --template study/template.vtk --truth study/truth/sub-01.vtk",
        check: Check::Run(Run {
            setup: small_study_fitted,
            stdout: &["\"correspondence\"", "\"mean_mm\"", "\"dice\""],
            ..RUN
        }),
    },
    Entry {
        cmd: "lapshape stats --meshes fits -o stats",
        check: Check::Run(Run {
            setup: small_study_fitted,
            stderr: &["stats: 6 subjects, 1500 vertices", "group [normal t]", "exact rearrangements"],
            files: &[
                "stats/stats.json",
                "stats/subjects.csv",
                "stats/mean.vtk",
                "stats/ssm/modes.vtk",
                "stats/group/normal.vtk",
                "stats/group/vector.vtk",
                "stats/group/normal_clusters.csv",
            ],
            ..RUN
        }),
    },
    Entry {
        cmd: "cargo test --release -p lapshape-stats --test it calibration -- --ignored",
        check: Check::Cargo,
    },
    Entry {
        cmd: "cargo bench -p lapshape-stats --bench stats",
        check: Check::Cargo,
    },
    // docs/report.md and the README's visual reports
    Entry {
        cmd: "lapshape phantom sphere -o template.vtk --vertices 800",
        check: Check::Run(Run {
            stderr: &["wrote template.vtk (642 vertices, 1280 faces)"],
            files: &["template.vtk"],
            ..RUN
        }),
    },
    Entry {
        cmd: "lapshape synth --mesh template.vtk -o target --scale 1.1,1,0.9 --spacing 0.5",
        check: Check::Run(Run {
            setup: sphere_template,
            files: &["target/label.nii.gz", "target/truth.vtk"],
            ..RUN
        }),
    },
    Entry {
        cmd: "lapshape fit --template template.vtk --image target/label.nii.gz -o fit.vtk",
        check: Check::Run(Run {
            setup: sphere_target,
            stderr: &["fit.vtk: converged"],
            files: &["fit.vtk", "fit_report.json"],
            ..RUN
        }),
    },
    Entry {
        cmd: "lapshape report fit_report.json -o fit-report",
        check: Check::Run(Run {
            setup: sphere_fitted,
            stderr: &["fit report: fit-report/index.html (1 files)"],
            files: &["fit-report/index.html"],
            ..RUN
        }),
    },
    Entry {
        cmd: "lapshape report fits -o fits-report",
        check: Check::Run(Run {
            setup: small_study_fitted,
            stderr: &["cohort report: fits-report/index.html (15 files)"],
            files: &[
                "fits-report/index.html",
                "fits-report/subjects/sub-06.html",
                "fits-report/thumbs/sub-06.png",
                "fits-report/assets/three.min.js",
                "fits-report/assets/viewer.js",
            ],
            ..RUN
        }),
    },
    Entry {
        cmd: "lapshape report stats -o stats-report",
        check: Check::Run(Run {
            setup: small_study_stats,
            stderr: &["stats report: stats-report/index.html"],
            files: &["stats-report/index.html"],
            ..RUN
        }),
    },
    Entry {
        cmd: "cargo test -p lapshape-report",
        check: Check::Cargo,
    },
    Entry {
        cmd: "cargo test --release -p lapshape-cli --test it report_cli",
        check: Check::Cargo,
    },
    // docs/template.md
    Entry {
        cmd: "lapshape template --image seg.nii.gz --label 20 --vertices 3000 --genus 1 -o t20.vtk",
        check: Check::Run(Run {
            setup: verse_as_seg,
            stderr: &["wrote t20.vtk (3000 vertices, 6000 faces, genus 1)"],
            files: &["t20.vtk", "t20_report.json"],
            ..RUN
        }),
    },
    Entry {
        cmd: "lapshape template --manifest verse.csv --genus 1 --rounds 3 --mean-image mean.nii.gz -o group.vtk",
        check: Check::Run(Run {
            // Two of the nine vertebrae, at 800 vertices instead of the default 3000.
            setup: verse_manifest,
            extra: &["--vertices", "800"],
            stderr: &[
                "round 1:",
                "wrote group.vtk (800 vertices, 1600 faces, genus 1) from 2 subjects",
            ],
            files: &["group.vtk", "group_report.json", "mean.nii.gz"],
            ..RUN
        }),
    },
    Entry {
        cmd: "lapshape template --help",
        check: Check::Run(Run {
            stdout: &[
                "Valid range: [0, 10] mm",
                "Valid range: [20, 200000]",
                "Valid range: [0, 100].",
                "Valid range: [0, 100] mm",
            ],
            ..RUN
        }),
    },
    Entry {
        cmd: "lapshape template --image sub-verse004_seg-vert_msk.nii.gz --label 20 --vertices 200000 -o l1.vtk",
        check: Check::Run(Run {
            // 7 minutes to the end; the documented announcement comes before the work.
            setup: verse_in_folder,
            stderr: &["remeshing to 200000 vertices takes a while (about 400 s"],
            stop_after: Some("takes a while"),
            ..RUN
        }),
    },
];

// ---------------------------------------------------------------------------------------------
// Inputs

pub(crate) fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("the repository root")
}

pub(crate) fn read(rel: &str) -> String {
    std::fs::read_to_string(repo().join(rel)).unwrap_or_else(|e| panic!("read {rel}: {e}"))
}

const VERSE: &str = "data/verse004-thoracolumbar/sub-verse004_seg-vert_msk.nii.gz";

fn no_setup(_: &Path) {}

/// The docs' `study/`: a generated two-group study with 3 + 3 subjects (the documented 10 + 10
/// take longer to fit).
fn small_study(dir: &Path) {
    lapshape_stats::synthetic::write_phantom_study(
        &dir.join("study"),
        &lapshape_stats::synthetic::PhantomStudyOptions {
            per_group: 3,
            ..Default::default()
        },
    )
    .unwrap();
}

/// The docs' `fits/`: that study fitted by `lapshape batch`.
fn small_study_fitted(dir: &Path) {
    small_study(dir);
    let out = Command::new(env!("CARGO_BIN_EXE_lapshape"))
        .current_dir(dir)
        .args([
            "batch",
            "--manifest",
            "study/manifest.csv",
            "--template",
            "study/template.vtk",
            "-o",
            "fits",
            "--quiet",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Runs the binary in `dir` (a setup step); panics with its stderr on failure.
fn lapshape_in(dir: &Path, args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_lapshape"))
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// docs/report.md's `template.vtk`: the 642-vertex icosphere.
fn sphere_template(dir: &Path) {
    lapshape_in(
        dir,
        &[
            "phantom",
            "sphere",
            "-o",
            "template.vtk",
            "--vertices",
            "800",
        ],
    );
}

/// ... and its synthetic target.
fn sphere_target(dir: &Path) {
    sphere_template(dir);
    lapshape_in(
        dir,
        &[
            "synth",
            "--mesh",
            "template.vtk",
            "-o",
            "target",
            "--scale",
            "1.1,1,0.9",
            "--spacing",
            "0.5",
        ],
    );
}

/// ... fitted (`fit.vtk`, `fit_report.json`).
fn sphere_fitted(dir: &Path) {
    sphere_target(dir);
    lapshape_in(
        dir,
        &[
            "fit",
            "--template",
            "template.vtk",
            "--image",
            "target/label.nii.gz",
            "-o",
            "fit.vtk",
            "--quiet",
        ],
    );
}

/// The docs' `stats/`: the small fitted study analysed (without figures).
fn small_study_stats(dir: &Path) {
    small_study_fitted(dir);
    lapshape_in(
        dir,
        &[
            "stats",
            "--meshes",
            "fits",
            "-o",
            "stats",
            "--quiet",
            "--no-figures",
        ],
    );
}

fn copy_verse(to: &Path) {
    if let Some(d) = to.parent() {
        std::fs::create_dir_all(d).unwrap();
    }
    std::fs::copy(repo().join(VERSE), to).unwrap();
}

/// The docs' `data/…` path, relative to the folder (as from the repository root).
fn verse_in_data(dir: &Path) {
    copy_verse(&dir.join(VERSE));
}

/// The docs' `seg.nii.gz`: the VerSe segmentation (label 20 is L1).
fn verse_as_seg(dir: &Path) {
    copy_verse(&dir.join("seg.nii.gz"));
}

fn verse_in_folder(dir: &Path) {
    copy_verse(&dir.join("sub-verse004_seg-vert_msk.nii.gz"));
}

/// The docs' `verse.csv`, with two of its nine rows.
fn verse_manifest(dir: &Path) {
    verse_in_folder(dir);
    std::fs::write(
        dir.join("verse.csv"),
        "id,image,label\nv19,sub-verse004_seg-vert_msk.nii.gz,19\nv21,sub-verse004_seg-vert_msk.nii.gz,21\n",
    )
    .unwrap();
}

// ---------------------------------------------------------------------------------------------
// Extraction

#[derive(Debug, Clone)]
struct DocCommand {
    at: String,
    text: String,
}

pub(crate) fn doc_files() -> Vec<String> {
    let mut v = vec!["README.md".to_string()];
    let mut docs: Vec<String> = std::fs::read_dir(repo().join("docs"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".md"))
        .map(|n| format!("docs/{n}"))
        .collect();
    docs.sort();
    v.extend(docs);
    v
}

fn normalise(s: &str) -> String {
    s.replace("\\|", "|")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// Drop a shell comment (`#` at the start or after whitespace, outside quotes).
fn strip_comment(line: &str) -> &str {
    let (mut sq, mut dq) = (false, false);
    let mut prev = ' ';
    for (i, c) in line.char_indices() {
        match c {
            '\'' if !dq => sq = !sq,
            '"' if !sq => dq = !dq,
            '#' if !sq && !dq && prev.is_whitespace() => return &line[..i],
            _ => {}
        }
        prev = c;
    }
    line
}

/// Fenced blocks of a Markdown text: (first line number, language, lines).
fn fenced_blocks(text: &str) -> Vec<(usize, String, Vec<String>)> {
    let mut out = Vec::new();
    let mut cur: Option<(usize, String, Vec<String>)> = None;
    for (i, line) in text.lines().enumerate() {
        if let Some(rest) = line.trim_start().strip_prefix("```") {
            match cur.take() {
                Some(b) => out.push(b),
                None => cur = Some((i + 2, rest.trim().to_string(), Vec::new())),
            }
        } else if let Some(b) = cur.as_mut() {
            b.2.push(line.to_string());
        }
    }
    out
}

const SHELL: &[&str] = &["sh", "bash", "shell", "console"];

/// The text outside fenced blocks, with each fenced line blanked (line numbers kept).
fn prose(text: &str) -> String {
    let mut inside = false;
    text.lines()
        .map(|l| {
            if l.trim_start().starts_with("```") {
                inside = !inside;
                ""
            } else if inside {
                ""
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

/// Inline code spans: (line number, content with line breaks as spaces).
fn code_spans(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let b: Vec<char> = text.chars().collect();
    let mut i = 0;
    let mut line = 1;
    while i < b.len() {
        if b[i] == '\n' {
            line += 1;
        }
        if b[i] == '`' {
            // Runs of backticks open a span closed by a run of the same length.
            let mut n = 0;
            while i + n < b.len() && b[i + n] == '`' {
                n += 1;
            }
            let start = i + n;
            let mut j = start;
            let mut found = None;
            while j < b.len() {
                if b[j] == '`' {
                    let mut m = 0;
                    while j + m < b.len() && b[j + m] == '`' {
                        m += 1;
                    }
                    if m == n {
                        found = Some(j);
                        break;
                    }
                    j += m;
                } else {
                    j += 1;
                }
            }
            if let Some(end) = found {
                let s: String = b[start..end].iter().collect();
                if !s.contains("\n\n") {
                    out.push((line, s.replace('\n', " ")));
                    line += b[start..end].iter().filter(|&&c| c == '\n').count();
                    i = end + n;
                    continue;
                }
            }
            i += n;
            continue;
        }
        i += 1;
    }
    out
}

/// Shell-like word splitting (quotes group, and are kept out of the words).
fn words(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut q: Option<char> = None;
    let mut any = false;
    for c in s.chars() {
        match q {
            Some(qc) if c == qc => q = None,
            Some(_) => cur.push(c),
            None if c == '"' || c == '\'' => {
                q = Some(c);
                any = true;
            }
            None if c.is_whitespace() => {
                if any || !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
                any = false;
            }
            None => cur.push(c),
        }
    }
    if any || !cur.is_empty() {
        out.push(cur);
    }
    out
}

fn is_assignment(w: &str) -> bool {
    match w.split_once('=') {
        Some((k, _)) => {
            !k.is_empty()
                && k.chars()
                    .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
        }
        None => false,
    }
}

/// The words after leading `NAME=value` assignments.
fn program_words(text: &str) -> Vec<String> {
    words(text)
        .into_iter()
        .skip_while(|w| is_assignment(w))
        .collect()
}

const PROGRAMS: &[&str] = &["lapshape", "cargo", "snakemake", "pip", "pip3", "python3"];

fn is_script(w: &str) -> bool {
    w.starts_with(".ci/") || w.starts_with("./")
}

/// Every command of the docs, and the problems found while extracting them.
fn doc_commands() -> (Vec<DocCommand>, Vec<String>) {
    let mut cmds = Vec::new();
    let mut problems = Vec::new();
    for f in doc_files() {
        let text = read(&f);
        for (first, lang, lines) in fenced_blocks(&text) {
            if SHELL.contains(&lang.as_str()) {
                let mut joined = String::new();
                let mut at = first;
                for (k, raw) in lines.iter().enumerate() {
                    let mut l = raw.as_str();
                    if lang == "console" {
                        match l.trim_start().strip_prefix("$ ") {
                            Some(r) => l = r,
                            None if joined.is_empty() => continue, // output
                            None => {}
                        }
                    }
                    if joined.is_empty() {
                        at = first + k;
                    }
                    let l = strip_comment(l);
                    match l.trim_end().strip_suffix('\\') {
                        Some(head) => {
                            joined.push_str(head);
                            joined.push(' ');
                        }
                        None => {
                            joined.push_str(l);
                            let t = normalise(&joined);
                            if !t.is_empty() {
                                cmds.push(DocCommand {
                                    at: format!("{f}:{at}"),
                                    text: t,
                                });
                            }
                            joined.clear();
                        }
                    }
                }
                if !joined.trim().is_empty() {
                    problems.push(format!("{f}:{at}: a continuation line ends the block"));
                }
            } else {
                for (k, l) in lines.iter().enumerate() {
                    let t = l.trim_start().trim_start_matches("$ ");
                    if t.starts_with("lapshape ") || t.starts_with("cargo ") {
                        problems.push(format!(
                            "{f}:{}: a command in a ```{lang} block (mark the block sh): {t}",
                            first + k
                        ));
                    }
                }
            }
        }
        for (line, span) in code_spans(&prose(&text)) {
            let t = normalise(&span);
            // A repository path the docs name must exist.
            if !t.contains(' ')
                && ["crates/", "docs/", "data/", "workflow/", ".ci/"]
                    .iter()
                    .any(|p| t.starts_with(p))
                && !repo().join(&t).exists()
            {
                problems.push(format!("{f}:{line}: `{t}` does not exist"));
            }
            let w = program_words(&t);
            let Some(p) = w.first() else { continue };
            if !(PROGRAMS.contains(&p.as_str()) || is_script(p)) {
                continue;
            }
            if w.len() == 1 && words(&t).len() == 1 {
                if is_script(p) {
                    let path = repo().join(p);
                    if !is_executable(&path) {
                        problems.push(format!("{f}:{line}: `{p}` is not an executable file"));
                    }
                }
                continue;
            }
            cmds.push(DocCommand {
                at: format!("{f}:{line}"),
                text: t,
            });
        }
    }
    (cmds, problems)
}

fn is_executable(p: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        p.metadata()
            .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
            .unwrap_or(false)
    }
    #[cfg(not(unix))]
    {
        p.is_file()
    }
}

// ---------------------------------------------------------------------------------------------
// `--help` checks

struct Help {
    cache: HashMap<Vec<String>, String>,
}

impl Help {
    fn text(&mut self, path: &[String]) -> Result<String, String> {
        if let Some(t) = self.cache.get(path) {
            return Ok(t.clone());
        }
        let o = Command::new(env!("CARGO_BIN_EXE_lapshape"))
            .args(path)
            .arg("--help")
            .output()
            .unwrap();
        if !o.status.success() {
            return Err(format!(
                "`lapshape {} --help` fails: {}",
                path.join(" "),
                String::from_utf8_lossy(&o.stderr)
            ));
        }
        let t = String::from_utf8_lossy(&o.stdout).into_owned();
        self.cache.insert(path.to_vec(), t.clone());
        Ok(t)
    }

    fn subcommands(&mut self, path: &[String]) -> Result<Vec<String>, String> {
        let t = self.text(path)?;
        let mut out = Vec::new();
        let mut inside = false;
        for l in t.lines() {
            if l.starts_with("Commands:") {
                inside = true;
            } else if inside {
                match l.split_whitespace().next() {
                    Some(w) if l.starts_with("  ") => out.push(w.to_string()),
                    _ => break,
                }
            }
        }
        Ok(out)
    }

    fn options(&mut self, path: &[String]) -> Result<BTreeSet<String>, String> {
        let t = self.text(path)?;
        let mut out = BTreeSet::new();
        for l in t.lines() {
            let l = l.trim_start();
            if !l.starts_with('-') {
                continue;
            }
            for w in l.split([',', ' ']) {
                if w.is_empty() {
                    continue;
                }
                if !w.starts_with('-') {
                    break;
                }
                out.insert(w.to_string());
            }
        }
        Ok(out)
    }

    /// Check a `lapshape` command or syntax line: subcommands, options, alternatives.
    fn check(&mut self, text: &str) -> Result<(), String> {
        let mut w = program_words(text);
        if w.starts_with(&CARGO_RUN.map(String::from)) {
            w.drain(..3);
            w[0] = "lapshape".into();
        }
        if w[0] != "lapshape" {
            return Err("not a lapshape command".into());
        }
        let toks: Vec<String> = w[1..]
            .iter()
            .map(|t| t.replace(['[', ']'], ""))
            .filter(|t| !t.is_empty() && t != "..." && t != "…")
            .collect();
        self.check_from(&[], &toks)
    }

    fn check_from(&mut self, path: &[String], toks: &[String]) -> Result<(), String> {
        if let Some(first) = toks.first() {
            if !first.starts_with('-') {
                let subs = self.subcommands(path)?;
                let alts: Vec<&str> = first.split('|').collect();
                if alts.iter().all(|a| subs.iter().any(|s| s == a)) {
                    for a in alts {
                        let mut p = path.to_vec();
                        p.push(a.to_string());
                        self.check_from(&p, &toks[1..])?;
                    }
                    return Ok(());
                }
                if path.is_empty() || subs.iter().any(|s| s != "help") {
                    return Err(format!(
                        "`{first}` is not a subcommand of `lapshape {}`",
                        path.join(" ")
                    ));
                }
            }
        }
        let opts = self.options(path)?;
        let help = self.text(path)?;
        for t in toks {
            if t.starts_with('-') {
                let name = t.split('=').next().unwrap();
                if !opts.contains(name) {
                    return Err(format!(
                        "`lapshape {}` has no option {name}",
                        path.join(" ")
                    ));
                }
            } else if t.contains('|') {
                for a in t.split('|') {
                    if !help.contains(a) {
                        return Err(format!(
                            "`lapshape {} --help` does not mention `{a}`",
                            path.join(" ")
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// Every `--option value` of a command is the option's default.
    fn defaults(&mut self, text: &str) -> Result<(), String> {
        let w = program_words(text);
        let path: Vec<String> = w[1..]
            .iter()
            .take_while(|t| !t.starts_with('-'))
            .cloned()
            .collect();
        let help = self.text(&path)?;
        let lines: Vec<&str> = help.lines().collect();
        let rest = &w[1 + path.len()..];
        for pair in rest.chunks(2) {
            let [opt, value] = pair else {
                return Err(format!("`{}` is not an option with a value", pair[0]));
            };
            let at = lines
                .iter()
                .position(|l| l.trim_start().starts_with('-') && l.contains(opt.as_str()))
                .ok_or(format!("no option {opt}"))?;
            let mut block = lines[at].to_string();
            for l in &lines[at + 1..] {
                if l.trim_start().starts_with('-') {
                    break;
                }
                block.push_str(l);
            }
            if !block.contains(&format!("[default: {value}]")) {
                return Err(format!("{value} is not the default of {opt}"));
            }
        }
        Ok(())
    }

    /// `lapshape` followed only by subcommand names.
    fn is_reference(&mut self, text: &str) -> bool {
        let w = program_words(text);
        let mut path: Vec<String> = Vec::new();
        for t in &w[1..] {
            match self.subcommands(&path) {
                Ok(s) if s.contains(t) => path.push(t.clone()),
                _ => return false,
            }
        }
        true
    }
}

/// Syntax rather than a command line: optional parts, alternatives, ellipses, placeholders.
fn is_syntax(text: &str) -> bool {
    program_words(text).iter().skip(1).any(|w| {
        if w.contains(['[', ']', '|', '<', '>', '…']) || w.contains("...") {
            return true;
        }
        if w.starts_with('-') {
            return false;
        }
        let head: String = w
            .chars()
            .take_while(|c| !matches!(c, '.' | '/' | ',' | '='))
            .collect();
        !head.is_empty()
            && head.chars().any(|c| c.is_ascii_uppercase())
            && head
                .chars()
                .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
    })
}

// ---------------------------------------------------------------------------------------------
// Static checks of cargo, CI and not-run commands

/// Paths of the repository a command names (words with a `/`, no placeholder, not an output:
/// the values of `--out` and `--work` are written by the command; in `NAME=PATH`, the path).
fn check_paths(text: &str) -> Result<(), String> {
    let words = program_words(text);
    for (k, w) in words.iter().enumerate() {
        if k > 0 && matches!(words[k - 1].as_str(), "--out" | "--work") {
            continue;
        }
        let w = match w.split_once('=') {
            Some((_, path)) if !w.starts_with('-') => path.to_string(),
            _ => w.clone(),
        };
        if w.starts_with('-') || !w.contains('/') || is_syntax(&format!("x {w}")) {
            continue;
        }
        if !repo().join(&w).exists() {
            return Err(format!("`{w}` does not exist in the repository"));
        }
    }
    Ok(())
}

fn check_ci(script: &str, contains: &[&str]) -> Result<(), String> {
    let path = repo().join(script);
    if !is_executable(&path) {
        return Err(format!("{script} is not an executable script"));
    }
    let text = read(script);
    for c in contains {
        if !text.contains(c) {
            return Err(format!("{script} does not contain `{c}`"));
        }
    }
    Ok(())
}

fn manifest_has(manifest: &str, section: &str, name: &str) -> bool {
    let mut inside = false;
    for l in manifest.lines() {
        let l = l.trim();
        if l.starts_with('[') {
            inside = l == section;
        } else if inside && l.replace(' ', "") == format!("name=\"{name}\"") {
            return true;
        }
    }
    false
}

/// A cargo command: package, targets, filters, `--ignored`, variables and paths exist.
fn check_cargo(text: &str) -> Result<(), String> {
    check_paths(text)?;
    let all = words(text);
    let vars: Vec<String> = all
        .iter()
        .take_while(|w| is_assignment(w))
        .map(|w| w.split('=').next().unwrap().to_string())
        .collect();
    let w = program_words(text);
    if w[0] != "cargo" {
        return Err("not a cargo command".into());
    }
    let sub = w[1].as_str();
    let mut pkg: Option<String> = None;
    let mut tests = Vec::new();
    let mut benches = Vec::new();
    let mut examples = Vec::new();
    let mut path = None;
    let mut filters: Vec<String> = Vec::new();
    let mut i = 2;
    while i < w.len() && w[i] != "--" {
        let next = w.get(i + 1).cloned();
        match w[i].as_str() {
            f if sub == "test" && !f.starts_with('-') => {
                filters.push(f.to_string());
                i += 1;
                continue;
            }
            "-p" | "--package" => pkg = next,
            "--test" => tests.push(next.unwrap()),
            "--bench" => benches.push(next.unwrap()),
            "--example" => examples.push(next.unwrap()),
            "--path" => path = next,
            "--release" | "--workspace" | "--no-run" | "--locked" => {
                i += 1;
                continue;
            }
            other => return Err(format!("unknown cargo option {other}")),
        }
        i += 2;
    }
    let mut rest: Vec<&String> = w.iter().skip(i + 1).collect();
    rest.extend(filters.iter());
    let krate = |p: &str| repo().join("crates").join(p);
    if let Some(p) = &pkg {
        let m = std::fs::read_to_string(krate(p).join("Cargo.toml"))
            .map_err(|_| format!("no package {p} under crates/"))?;
        if !m.contains(&format!("name = \"{p}\"")) {
            return Err(format!("crates/{p}/Cargo.toml is not package {p}"));
        }
    }
    let mut sources = Vec::new();
    let pk = pkg.clone().unwrap_or_default();
    // Test names a filter can match: the functions, and for a test crate with modules
    // (`tests/NAME/main.rs`), the modules' names (the test path is `module::function`).
    let mut modules: Vec<String> = Vec::new();
    for t in &tests {
        let dir = krate(&pk).join("tests").join(t);
        if dir.join("main.rs").is_file() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
                .unwrap()
                .map(|e| e.unwrap().path())
                .filter(|p| p.extension().is_some_and(|e| e == "rs"))
                .collect();
            files.sort();
            for f in files {
                modules.push(f.file_stem().unwrap().to_string_lossy().into_owned());
                sources.push(f);
            }
        } else {
            sources.push(krate(&pk).join("tests").join(format!("{t}.rs")));
        }
    }
    for b in &benches {
        let m = std::fs::read_to_string(krate(&pk).join("Cargo.toml")).unwrap();
        if !manifest_has(&m, "[[bench]]", b) {
            return Err(format!("crates/{pk}/Cargo.toml declares no bench {b}"));
        }
        sources.push(krate(&pk).join("benches").join(format!("{b}.rs")));
    }
    for e in &examples {
        sources.push(krate(&pk).join("examples").join(format!("{e}.rs")));
    }
    let mut texts = Vec::new();
    for s in &sources {
        texts.push(
            std::fs::read_to_string(s).map_err(|_| format!("{} does not exist", s.display()))?,
        );
    }
    for v in &vars {
        if !texts.iter().any(|t| t.contains(&format!("\"{v}\""))) {
            return Err(format!("no target of the command reads {v}"));
        }
    }
    match sub {
        "test" => {
            let ignored = rest.iter().any(|r| *r == "--ignored");
            if ignored && !texts.iter().any(|t| t.contains("#[ignore")) {
                return Err("--ignored, but the targets have no ignored test".into());
            }
            for f in rest.iter().filter(|r| !r.starts_with('-')) {
                if modules.iter().any(|m| m.contains(f.as_str())) {
                    continue;
                }
                if !texts.iter().any(|t| {
                    t.lines()
                        .any(|l| l.trim_start().starts_with("fn ") && l.contains(f.as_str()))
                }) {
                    return Err(format!("no test function matches the filter {f}"));
                }
            }
            if !ignored {
                check_ci(".ci/run", &["cargo test --workspace"])
                    .map_err(|e| format!("CI does not run it: {e}"))?;
            }
        }
        "bench" => {}
        "run" => {
            if examples.is_empty() {
                // `cargo run` in the workspace: exactly one binary, lapshape.
                let bins: Vec<PathBuf> = ["lapshape", "lapshape-cli"]
                    .iter()
                    .map(|p| krate(p))
                    .filter(|c| {
                        c.join("src/main.rs").exists()
                            || c.join("src/bin").exists()
                            || std::fs::read_to_string(c.join("Cargo.toml"))
                                .unwrap()
                                .contains("[[bin]]")
                    })
                    .collect();
                if bins != vec![krate("lapshape-cli")] {
                    return Err(format!("cargo run would not pick lapshape-cli: {bins:?}"));
                }
            }
            // Arguments of an example: each named alternative is matched by the example.
            for a in rest.iter().flat_map(|r| r.split('|')) {
                if a.chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit())
                    && a.chars().any(|c| c.is_ascii_lowercase())
                    && !texts.iter().any(|t| t.contains(&format!("\"{a}\"")))
                {
                    return Err(format!("the example does not take `{a}`"));
                }
            }
        }
        "install" => {
            let p = path.ok_or("cargo install without --path")?;
            let m = std::fs::read_to_string(repo().join(&p).join("Cargo.toml"))
                .map_err(|_| format!("{p} has no Cargo.toml"))?;
            if !manifest_has(&m, "[[bin]]", "lapshape") {
                return Err(format!("{p} declares no binary lapshape"));
            }
        }
        other => return Err(format!("cargo {other} is not checked")),
    }
    Ok(())
}

/// A fenced block that starts with `# <path>` quotes that repository file.
fn quoted_files() -> Vec<String> {
    let strip = |s: &str| -> Vec<String> {
        s.lines()
            .map(|l| strip_comment(l).trim_end().to_string())
            .filter(|l| !l.trim().is_empty())
            .collect()
    };
    let mut problems = Vec::new();
    for f in doc_files() {
        for (line, _, lines) in fenced_blocks(&read(&f)) {
            let Some(p) = lines.first().and_then(|l| l.strip_prefix("# ")) else {
                continue;
            };
            let p = p.trim();
            if p.contains(' ') || !repo().join(p).is_file() {
                continue;
            }
            let quoted = strip(&lines.join("\n"));
            let file = strip(&read(p));
            if quoted != file {
                problems.push(format!(
                    "{f}:{line}: the block quoting {p} differs from it:\n{}\n--- the file:\n{}",
                    quoted.join("\n"),
                    file.join("\n")
                ));
            }
        }
    }
    problems
}

// ---------------------------------------------------------------------------------------------
// Running

fn entry(cmd: &str) -> &'static Entry {
    TABLE.iter().find(|e| e.cmd == cmd).expect("an entry")
}

/// How long a `stop_after` run may take to print its line.
const STOP_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(60);

/// Run one `Run` entry in a fresh folder; panics with the command on a failed check.
fn run(e: &Entry) -> tempfile::TempDir {
    let Check::Run(r) = &e.check else {
        panic!("{} is not a Run entry", e.cmd)
    };
    let dir = tempfile::tempdir().unwrap();
    (r.setup)(dir.path());
    let mut w = words(e.cmd);
    if w.starts_with(&CARGO_RUN.map(String::from)) {
        w.drain(..4);
    } else {
        assert_eq!(
            w[0], "lapshape",
            "{}: only lapshape commands run here",
            e.cmd
        );
        w.remove(0);
    }
    w.extend(r.extra.iter().map(|s| s.to_string()));
    let mut c = Command::new(env!("CARGO_BIN_EXE_lapshape"));
    c.args(&w).current_dir(dir.path());
    let t0 = Instant::now();
    let o = match r.stop_after {
        None => c.output().unwrap(),
        Some(pat) => {
            let mut child = c
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap();
            // Lines arrive through a channel, so that a run that never prints the line is
            // stopped after STOP_TIMEOUT instead of running to its end.
            let (tx, rx) = std::sync::mpsc::channel();
            let pipe = child.stderr.take().unwrap();
            std::thread::spawn(move || {
                for l in BufReader::new(pipe).lines().map_while(Result::ok) {
                    if tx.send(l).is_err() {
                        break;
                    }
                }
            });
            let deadline = Instant::now() + STOP_TIMEOUT;
            let mut err = String::new();
            while let Ok(l) = rx.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
                err.push_str(&l);
                err.push('\n');
                if l.contains(pat) {
                    break;
                }
            }
            child.kill().ok();
            let status = child.wait().unwrap();
            Output {
                status,
                stdout: Vec::new(),
                stderr: err.into_bytes(),
            }
        }
    };
    let (out, err) = (
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr),
    );
    let ctx = format!(
        "`{}` (run as `lapshape {}`)\n--- stdout:\n{out}\n--- stderr:\n{err}",
        e.cmd,
        w.join(" ")
    );
    if r.stop_after.is_none() {
        assert_eq!(o.status.code(), Some(r.code), "exit code of {ctx}");
    }
    for s in r.stdout {
        assert!(out.contains(s), "stdout lacks `{s}`: {ctx}");
    }
    for s in r.stderr {
        assert!(err.contains(s), "stderr lacks `{s}`: {ctx}");
    }
    for f in r.files {
        assert!(
            !glob(dir.path(), f).is_empty(),
            "{f} was not written: {ctx}"
        );
    }
    if let Some(then) = r.then {
        then(dir.path(), &o);
    }
    eprintln!("ran `{}` in {:.1} s", e.cmd, t0.elapsed().as_secs_f64());
    dir
}

/// Files under `dir` matching `pattern` (relative; `*` within the last component).
fn glob(dir: &Path, pattern: &str) -> Vec<PathBuf> {
    let p = Path::new(pattern);
    let parent = dir.join(p.parent().unwrap_or(Path::new("")));
    let name = p.file_name().unwrap().to_string_lossy().into_owned();
    let Ok(rd) = std::fs::read_dir(&parent) else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = rd
        .map(|e| e.unwrap().path())
        .filter(|f| wildcard(&name, &f.file_name().unwrap().to_string_lossy()))
        .collect();
    v.sort();
    v
}

fn wildcard(pat: &str, s: &str) -> bool {
    match pat.split_once('*') {
        None => pat == s,
        Some((head, tail)) => {
            s.starts_with(head)
                && (0..=s.len() - head.len()).any(|k| {
                    s.is_char_boundary(head.len() + k) && wildcard(tail, &s[head.len() + k..])
                })
        }
    }
}

// ---------------------------------------------------------------------------------------------
// What the docs quote

/// The Markdown tables of a text, each as its lines (trimmed).
fn tables(text: &str) -> Vec<Vec<String>> {
    let mut out: Vec<Vec<String>> = Vec::new();
    let mut cur = Vec::new();
    for l in text.lines() {
        if l.trim_start().starts_with('|') {
            cur.push(l.trim().to_string());
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// The part of a Markdown text under the heading that starts with `heading`, to the next
/// heading of the same or a higher level.
fn section<'a>(text: &'a str, heading: &str) -> &'a str {
    let start = text
        .find(&format!("\n{heading}"))
        .unwrap_or_else(|| panic!("no heading `{heading}`"))
        + 1;
    let level = heading.chars().take_while(|&c| c == '#').count();
    let body = &text[start..];
    let mut end = body.len();
    let mut offset = body.find('\n').unwrap_or(body.len());
    let mut fenced = false;
    for l in body[offset..].split_inclusive('\n') {
        let hashes = l.chars().take_while(|&c| c == '#').count();
        if l.trim_start().starts_with("```") {
            fenced = !fenced;
        } else if !fenced && hashes > 0 && hashes <= level && l.chars().nth(hashes) == Some(' ') {
            end = offset;
            break;
        }
        offset += l.len();
    }
    &body[..end]
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The table the docs quote under `heading` equals the command's first table.
fn first_table_matches(doc: &str, heading: &str, o: &Output) {
    let quoted = tables(section(&read(doc), heading));
    let got = tables(&stdout(o));
    assert!(
        !quoted.is_empty() && !got.is_empty(),
        "tables under {heading} in {doc}"
    );
    assert_eq!(
        quoted[0].join("\n"),
        got[0].join("\n"),
        "{doc}, `{heading}`: the quoted table differs from the command's"
    );
}

fn rigidity_matches_experiments_md(dir: &Path, o: &Output) {
    first_table_matches("docs/experiments.md", "## Fig. 1", o);
    documented_outputs("run_rigidity", &dir.join("out/experiment-rigidity"));
}

fn snowman_matches_experiments_md(dir: &Path, o: &Output) {
    first_table_matches("docs/experiments.md", "## Fig. 2", o);
    let final_line = |t: &str| {
        t.lines()
            .find(|l| l.starts_with("Final mesh:"))
            .map(str::to_string)
    };
    let doc = read("docs/experiments.md");
    assert_eq!(
        final_line(section(&doc, "## Fig. 2")),
        final_line(&stdout(o)),
        "docs/experiments.md, Fig. 2: the final-mesh line differs from `lapshape experiment snowman`"
    );
    documented_outputs("run_snowman", &dir.join("out/experiment-snowman"));
}

fn paper_writes_the_documented_files(dir: &Path, _: &Output) {
    documented_outputs("run_paper", &dir.join("out/experiment-paper"));
}

/// The outputs column of docs/experiments.md's table for the runner `runner`: every pattern
/// matches a file in `out`, and every file there matches a pattern; and the README's claim that
/// the experiments write tables, figures (SVG, PNG) and meshes.
fn documented_outputs(runner: &str, out: &Path) {
    let doc = read("docs/experiments.md");
    let row = doc
        .lines()
        .find(|l| l.starts_with('|') && l.contains(&format!("{runner}(")))
        .unwrap_or_else(|| panic!("docs/experiments.md: no table row for {runner}"));
    let cells: Vec<&str> = row.split('|').collect();
    let outputs = cells[cells.len() - 2];
    let mut patterns = Vec::new();
    for (_, span) in code_spans(outputs) {
        match span.split_once('{') {
            Some((head, rest)) => {
                let (alts, tail) = rest.split_once('}').unwrap();
                for a in alts.split(',') {
                    patterns.push(format!("{head}{a}{tail}"));
                }
            }
            None => patterns.push(span),
        }
    }
    let written: Vec<String> = std::fs::read_dir(out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    for p in &patterns {
        assert!(
            written.iter().any(|f| wildcard(p, f)),
            "docs/experiments.md: {runner} writes `{p}`, but it is not in {}: {written:?}",
            out.display()
        );
    }
    for f in &written {
        assert!(
            patterns.iter().any(|p| wildcard(p, f)),
            "{runner} writes {f}, which docs/experiments.md does not list ({patterns:?})"
        );
    }
    for ext in ["md", "csv", "svg", "png", "vtk"] {
        assert!(
            written.iter().any(|f| f.ends_with(&format!(".{ext}"))),
            "README: the experiments write tables, figures (SVG, PNG) and meshes; {runner} wrote no .{ext}"
        );
    }
}

/// `lapshape fit --print-config` equals the block docs/fit.md shows as its output, and the
/// `[qc]` block of the QC-flag section holds its `[qc]` values.
fn print_config_matches_fit_md(_: &Path, o: &Output) {
    let printed = stdout(o);
    let fit = read("docs/fit.md");
    let blocks = fenced_blocks(section(
        &fit,
        "## Configuration keys and their valid ranges",
    ));
    let (_, lang, lines) = blocks
        .first()
        .expect("a block of the printed configuration");
    assert_eq!(lang, "toml");
    assert_eq!(
        lines.join("\n").trim_end(),
        printed.trim_end(),
        "docs/fit.md, `Configuration keys`: the block is not what `lapshape fit --print-config` prints"
    );
    let qc = fenced_blocks(section(&fit, "## QC flags"));
    let (_, _, lines) = qc
        .iter()
        .find(|b| b.2.first().map(String::as_str) == Some("[qc]"))
        .expect("the [qc] block of docs/fit.md");
    let printed_qc: Vec<&str> = printed
        .split("[qc]")
        .nth(1)
        .expect("[qc] printed")
        .lines()
        .filter(|l| l.contains(" = ") && !l.starts_with('#'))
        .collect();
    let shown: Vec<&str> = lines.iter().skip(1).map(String::as_str).collect();
    assert_eq!(
        shown, printed_qc,
        "docs/fit.md, QC flags: the [qc] block differs from `lapshape fit --print-config`"
    );
}

/// Timings blanked: the cells of `Seconds` rows and the `Run time:` line.
fn without_timings(text: &str) -> (String, usize) {
    let mut n = 0;
    let lines: Vec<String> = text
        .lines()
        .map(|l| {
            if l.starts_with("| Seconds |") {
                n += 1;
                "| Seconds | (timings) |".to_string()
            } else if l.starts_with("Run time: ") {
                n += 1;
                "Run time: (timing)".to_string()
            } else {
                l.trim_end().to_string()
            }
        })
        .collect();
    (lines.join("\n").trim().to_string(), n)
}

/// The marker after which docs/measured-demo.md is the demo's `demo.md`, verbatim.
const DEMO_MARKER: &str = "<!-- out/demo/demo.md, verbatim -->";

fn demo_matches_measured_demo_md(dir: &Path, _: &Output) {
    let got = std::fs::read_to_string(dir.join("out/demo/demo.md")).unwrap();
    let doc = read("docs/measured-demo.md");
    let (head, quoted) = doc
        .split_once(DEMO_MARKER)
        .unwrap_or_else(|| panic!("docs/measured-demo.md lacks the line {DEMO_MARKER}"));
    assert!(
        head.contains(&format!("`{DEMO}`")),
        "docs/measured-demo.md names the command it records"
    );
    let (got, n_got) = without_timings(&got);
    let (quoted, n_quoted) = without_timings(quoted);
    assert_eq!(n_got, 3, "demo.md: two Seconds rows and the run time");
    assert_eq!(
        n_quoted, 3,
        "docs/measured-demo.md: two Seconds rows and the run time"
    );
    if got != quoted {
        let diff: Vec<String> = got
            .lines()
            .zip(quoted.lines())
            .filter(|(a, b)| a != b)
            .take(12)
            .map(|(a, b)| format!("demo: {a}\ndocs: {b}"))
            .collect();
        panic!(
            "docs/measured-demo.md no longer records what `{DEMO}` writes (timings aside); run \
             it and replace everything below the marker line with out/demo/demo.md. First \
             differences ({} lines written, {} in the doc):\n{}",
            got.lines().count(),
            quoted.lines().count(),
            diff.join("\n")
        );
    }
}

// ---------------------------------------------------------------------------------------------
// The tests

/// Every documented command has an entry and every entry a command; the commands that are not
/// run are checked here (help, cargo targets, CI scripts), and quoted files are compared.
#[test]
fn every_documented_command_is_covered_and_checked() {
    let (cmds, mut problems) = doc_commands();
    assert!(cmds.len() > 40, "found only {} commands", cmds.len());
    let mut help = Help {
        cache: HashMap::new(),
    };
    let mut used = BTreeSet::new();
    let mut n_syntax = 0;
    for c in &cmds {
        let lapshape = program_words(&c.text)[0] == "lapshape";
        let e = TABLE.iter().find(|e| normalise(e.cmd) == c.text);
        if let Some(e) = e {
            used.insert(e.cmd);
        }
        let result = match (e, lapshape) {
            (None, true) if help.is_reference(&c.text) => help.check(&c.text),
            (None, true) if is_syntax(&c.text) => {
                n_syntax += 1;
                help.check(&c.text)
            }
            (None, _) => Err("no entry in the table of crates/lapshape-cli/tests/it/docs_commands.rs: add how to run or check it".into()),
            (Some(e), _) => match &e.check {
                Check::Defaults { of } => {
                    assert!(TABLE.iter().any(|o| o.cmd == *of));
                    help.check(&c.text).and_then(|_| help.defaults(&c.text))
                }
                Check::Run(_) | Check::Fragment => help.check(&c.text),
                Check::Cargo => check_cargo(&c.text),
                Check::Ci { script, contains } => {
                    check_paths(&c.text).and_then(|_| check_ci(script, contains))
                }
                Check::NotRun { reason } => {
                    assert!(!reason.is_empty());
                    check_paths(&c.text).and_then(|_| {
                        if lapshape {
                            help.check(&c.text)
                        } else {
                            Ok(())
                        }
                    })
                }
            },
        };
        if let Err(m) = result {
            problems.push(format!("{}: `{}`: {m}", c.at, c.text));
        }
    }
    for e in TABLE {
        if !used.contains(e.cmd) {
            problems.push(format!(
                "table entry `{}` is no longer in README.md or docs/*.md",
                e.cmd
            ));
        }
    }
    problems.extend(quoted_files());
    assert!(n_syntax >= 10, "syntax lines checked: {n_syntax}");
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The README's `cargo run --release -- demo`, at full size: its `demo.md` is
/// docs/measured-demo.md (timings aside) and its paper outputs are the documented ones.
#[test]
fn the_readme_demo_writes_what_docs_measured_demo_md_records() {
    let dir = run(entry(DEMO));
    documented_outputs("run_paper", &dir.path().join("out/demo/paper"));
}

/// Every other `Run` entry.
#[test]
fn documented_commands_run_as_documented() {
    for e in TABLE {
        if matches!(e.check, Check::Run(_)) && e.cmd != DEMO {
            run(e);
        }
    }
}

/// The README's table of parameter ranges: each option's `--help` states the range given for
/// it.
#[test]
fn readme_parameter_ranges_are_the_help_texts() {
    let readme = read("README.md");
    let tbl = tables(section(&readme, "## Parameter ranges"));
    let rows = &tbl.first().expect("the range table")[2..];
    assert!(rows.len() >= 7);
    let mut help = Help {
        cache: HashMap::new(),
    };
    let mut problems = Vec::new();
    let mut n = 0;
    for row in rows {
        let row = row.replace("\\|", "|").replace('−', "-");
        let cells: Vec<&str> = row.trim_matches('|').split(" | ").collect();
        let spans: Vec<String> = code_spans(cells[0]).into_iter().map(|s| s.1).collect();
        let ranges: Vec<String> = cells[1]
            .split('[')
            .skip(1)
            .map(|r| format!("[{}]", r.split(']').next().unwrap()))
            .collect();
        let mut sub: Vec<String> = Vec::new();
        for (k, span) in spans.iter().enumerate() {
            let range = if spans.len() == ranges.len() {
                &ranges[k]
            } else {
                &ranges[0]
            };
            let w: Vec<&str> = span.split_whitespace().collect();
            let (opt, head) = w.split_last().unwrap();
            if !head.is_empty() {
                sub = head.iter().map(|s| s.to_string()).collect();
            }
            // `phantom sphere`: a value, not a subcommand; `experiment paper|snowman`: both.
            let mut paths: Vec<Vec<String>> = vec![vec![]];
            for t in &sub {
                let alts: Vec<&str> = t.split('|').collect();
                let base = paths.clone();
                let subs = help.subcommands(&base[0]).unwrap();
                if alts.iter().all(|a| subs.iter().any(|s| s == a)) {
                    paths = base
                        .iter()
                        .flat_map(|p| {
                            alts.iter().map(move |a| {
                                let mut q = p.clone();
                                q.push(a.to_string());
                                q
                            })
                        })
                        .collect();
                }
            }
            for path in paths {
                n += 1;
                let text = help.text(&path).unwrap();
                let lines: Vec<&str> = text.lines().collect();
                let Some(at) = lines.iter().position(|l| {
                    l.trim_start().starts_with('-') && l.contains(&format!("{opt} "))
                }) else {
                    problems.push(format!("`lapshape {}` has no {opt}", path.join(" ")));
                    continue;
                };
                let mut block = lines[at].to_string();
                for l in &lines[at + 1..] {
                    if l.trim_start().starts_with('-') {
                        break;
                    }
                    block.push_str(l);
                }
                if !block.contains("Valid range") || !block.contains(range.as_str()) {
                    problems.push(format!(
                        "README range {range} for `{span}`: `lapshape {} --help` says: {}",
                        path.join(" "),
                        block.trim()
                    ));
                }
            }
        }
    }
    assert!(n >= 15, "{n} options checked");
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The extraction rules themselves, on a made-up document.
#[test]
fn extraction_rules() {
    let md = "Run `lapshape fit --image a.nii -o b.vtk`, or\n`cargo test -p x\n--test y`; not `lapshape::fit` nor `cargo`.\n\n```sh\nlapshape batch --manifest m.csv \\\n  -o out   # comment\n```\n";
    let spans: Vec<String> = code_spans(&prose(md)).into_iter().map(|s| s.1).collect();
    assert_eq!(
        spans,
        [
            "lapshape fit --image a.nii -o b.vtk",
            "cargo test -p x --test y",
            "lapshape::fit",
            "cargo"
        ]
    );
    let blocks = fenced_blocks(md);
    assert_eq!(blocks.len(), 1);
    assert_eq!(blocks[0].1, "sh");
    assert_eq!(strip_comment("  -o out   # comment"), "  -o out   ");
    assert_eq!(strip_comment("a \"#b\" c#d"), "a \"#b\" c#d");
    assert!(is_syntax("lapshape fit --template T --image I"));
    assert!(is_syntax("lapshape info FILE [--json]"));
    assert!(is_syntax("lapshape template --manifest M.csv -o T.vtk"));
    assert!(!is_syntax(
        "lapshape template --image seg.nii.gz --label 20 -o t20.vtk"
    ));
    assert!(!is_syntax("lapshape fit --print-config"));
    assert_eq!(
        words("A=\"x y\" cargo  test '' b"),
        ["A=x y", "cargo", "test", "", "b"]
    );
    assert_eq!(program_words("X=1 Y=2 cargo bench"), ["cargo", "bench"]);
    assert!(wildcard("case*_fitted.vtk", "case12_fitted.vtk"));
    assert!(!wildcard("case*_fitted.vtk", "case1_truth.vtk"));
    let (t, n) = without_timings("| a |\n| Seconds | 1.0 | 2.0 |\nRun time: 3.0 s\n");
    assert_eq!(
        (t.as_str(), n),
        ("| a |\n| Seconds | (timings) |\nRun time: (timing)", 2)
    );
    let mut help = Help {
        cache: HashMap::new(),
    };
    assert!(help
        .check("lapshape phantom c2|sphere -o M.vtk [--vertices K]")
        .is_ok());
    assert!(help
        .check("lapshape phantom -o M.vtk --no-such-option")
        .is_err());
    assert!(help.check("lapshape phantom cube|sphere -o M.vtk").is_err());
    assert!(help
        .check("lapshape experiment paper|rigidity --vertices 5")
        .is_err());
    assert!(help.check("lapshape nosuch").is_err());
    assert!(check_cargo("cargo test -p lapshape --test it fit_qc_flags -- --nocapture").is_ok());
    assert!(check_cargo("cargo test -p lapshape --test no_such_target").is_err());
    assert!(
        check_cargo("cargo test -p lapshape --test it fit_qc_flags -- no_such_test_fn").is_err()
    );
    assert!(check_cargo("cargo test -p lapshape --test it fit_qc_flags -- --ignored").is_err());
    assert!(check_cargo("cargo bench -p lapshape --bench no_such_bench").is_err());
    assert!(check_cargo("NO_SUCH_VARIABLE=1 cargo bench -p lapshape --bench fit").is_err());
    assert!(check_cargo("cargo run -p lapshape --example placement_cohorts -- c2|cube").is_err());
    assert!(check_cargo("cargo install --path crates/lapshape").is_err());
    assert!(check_ci(".ci/run", &["cargo test --workspace", "no such line"]).is_err());
    assert!(check_paths("snakemake --profile workflow/profiles/no_such").is_err());
    assert!(help
        .defaults("lapshape demo --vertices 8000 --spacing 0.2")
        .is_ok());
    assert!(help
        .defaults("lapshape demo --vertices 8000 --spacing 0.3")
        .is_err());
    assert!(help.defaults("lapshape demo --vertices 1500").is_err());
    assert!(help.is_reference("lapshape experiment snowman"));
    assert!(!help.is_reference("lapshape fit --print-config"));
}
