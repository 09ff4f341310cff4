//! Measured numbers the docs quote: each probe (a test, an example or a benchmark) writes its
//! table to `docs/results/NAME.md`, and the docs quote that file verbatim between
//! `<!-- results/NAME.md -->` and `<!-- end results -->` (checked by the CLI's `docs_numbers`
//! test). So a number in the docs is always one a command in the repository wrote.
//!
//! The file's first line names the command that writes it. A test that CI runs checks its file
//! instead of writing it ([`Mode::Check`]): a change in what it measures fails the test until
//! the file is re-recorded with `LAPSHAPE_RECORD_RESULTS=1` (and the docs' quote updated). Slow
//! probes that CI does not run ([`Mode::Write`]) always write theirs.
#![allow(dead_code)]

use std::path::PathBuf;

/// What [`record`] does with the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// A test CI runs: compare with the committed file (write it when
    /// `LAPSHAPE_RECORD_RESULTS=1`).
    Check,
    /// A probe run by hand (an ignored test, an example, a benchmark): write the file.
    Write,
}

/// The folder of the results files.
pub fn results_dir() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/results"))
}

/// The header line of a results file written by `command`.
pub fn header(command: &str) -> String {
    format!("<!-- written by `{command}`; quoted verbatim in docs/ -->")
}

/// Record `body` (Markdown, usually one table) as `docs/results/{name}.md`, written by
/// `command`; see the module docs for `mode`.
pub fn record(name: &str, command: &str, body: &str, mode: Mode) {
    let text = format!("{}\n{}\n", header(command), body.trim_end());
    let path = results_dir().join(format!("{name}.md"));
    let write =
        mode == Mode::Write || std::env::var("LAPSHAPE_RECORD_RESULTS").is_ok_and(|v| v == "1");
    if write {
        let tmp = path.with_extension("md.tmp");
        std::fs::create_dir_all(results_dir()).unwrap();
        std::fs::write(&tmp, &text).unwrap();
        std::fs::rename(&tmp, &path).unwrap();
        eprintln!("wrote {}", path.display());
        return;
    }
    let old = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; record it with LAPSHAPE_RECORD_RESULTS=1 {command}",
            path.display()
        )
    });
    if old != text {
        let diff: Vec<String> = old
            .lines()
            .zip(text.lines())
            .filter(|(a, b)| a != b)
            .map(|(a, b)| format!("  recorded: {a}\n  measured: {b}"))
            .collect();
        panic!(
            "{} no longer holds what this test measures ({} lines recorded, {} measured):\n{}\n\
             If the change is intended, re-record with LAPSHAPE_RECORD_RESULTS=1 {command} and \
             update the docs' quote of it.",
            path.display(),
            old.lines().count(),
            text.lines().count(),
            diff.join("\n")
        );
    }
}

/// A Markdown table: a header row, the separator, the rows.
pub fn table(head: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = format!("| {} |\n", head.join(" | "));
    s += &format!("|{}\n", "---|".repeat(head.len()));
    for r in rows {
        assert_eq!(r.len(), head.len(), "row {r:?}");
        s += &format!("| {} |\n", r.join(" | "));
    }
    s
}
