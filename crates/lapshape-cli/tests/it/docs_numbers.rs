//! The numbers the docs quote come from files the tests, examples and benchmarks write.
//!
//! Each measuring probe writes its table to `docs/results/NAME.md` (first line: the command that
//! writes it; see `crates/lapshape/tests/it/support/results.rs`); a probe that CI runs checks
//! its file instead and fails when what it measures changes. The docs quote a results file
//! verbatim between `<!-- results/NAME.md -->` and `<!-- end results -->`. Checked here:
//! - every quote equals its file (the header line aside);
//! - every results file is quoted, and names a command whose test, example or benchmark exists
//!   and writes that file;
//! - a Markdown table in README.md or docs/*.md that holds a measured-looking number (a decimal
//!   fraction) is a results quote, or one of the few tables listed in [`NOT_MEASURED`] with the
//!   reason (specifications, the paper's own numbers, outputs compared with the command that
//!   writes them). docs/history.md, the record of earlier engine states, is exempt.
//!
//! `LAPSHAPE_RECORD_RESULTS=1 cargo test -p lapshape-cli --test it docs_numbers` rewrites every
//! quote with its file's current content (after re-recording the files).

use std::collections::BTreeSet;

use crate::docs_commands::{doc_files, read, repo};

/// Tables with decimal numbers that are not measurements of this tool, by the doc and the start
/// of their header row, with the reason.
const NOT_MEASURED: &[(&str, &str, &str)] = &[
    (
        "docs/fit.md",
        "| flag | raised when |",
        "the flags' definitions and default thresholds",
    ),
    (
        "docs/experiments.md",
        "| Measure | Template | Case 1 |",
        "the paper's published Table 2",
    ),
    (
        "docs/experiments.md",
        "| alpha | mean_mm |",
        "`lapshape experiment rigidity`'s table, compared with its output by docs_commands.rs",
    ),
    (
        "docs/experiments.md",
        "| period | α |",
        "`lapshape experiment snowman`'s table, compared with its output by docs_commands.rs",
    ),
    (
        "docs/measured-demo.md",
        "",
        "the demo's own demo.md, compared with a fresh run by docs_commands.rs",
    ),
];

const OPEN: &str = "<!-- results/";
const CLOSE: &str = "<!-- end results -->";

/// A quote: the doc, the line of its opening marker, the results file's name, the quoted body.
struct Quote {
    doc: String,
    line: usize,
    name: String,
    body: String,
}

/// The quotes of a doc, and the doc's text outside them; malformed markers are problems.
fn quotes(doc: &str, text: &str, problems: &mut Vec<String>) -> (Vec<Quote>, String) {
    let mut out = Vec::new();
    let mut rest = String::new();
    let mut open: Option<(usize, String, Vec<&str>)> = None;
    for (i, l) in text.lines().enumerate() {
        let t = l.trim();
        let quoted = open.is_some() || t.starts_with(OPEN) || t == CLOSE;
        // Lines of quotes stay as blank lines, so that line numbers in `rest` are the doc's.
        if quoted {
            rest.push('\n');
        }
        if let Some(name) = t.strip_prefix(OPEN) {
            let Some(name) = name.strip_suffix(" -->") else {
                problems.push(format!("{doc}:{}: malformed marker `{t}`", i + 1));
                continue;
            };
            if open.is_some() {
                problems.push(format!("{doc}:{}: a quote opened inside a quote", i + 1));
            }
            open = Some((i + 1, name.to_string(), Vec::new()));
        } else if t == CLOSE {
            match open.take() {
                Some((line, name, body)) => out.push(Quote {
                    doc: doc.to_string(),
                    line,
                    name,
                    body: body.join("\n"),
                }),
                None => problems.push(format!("{doc}:{}: `{CLOSE}` without a quote", i + 1)),
            }
        } else if let Some((_, _, body)) = open.as_mut() {
            body.push(l);
        } else {
            rest.push_str(l);
            rest.push('\n');
        }
    }
    if let Some((line, name, _)) = open {
        problems.push(format!("{doc}:{line}: the quote of {name} is never closed"));
    }
    (out, rest)
}

/// A cell that looks measured: a decimal fraction (`0.9915`, `14.55`), not a range or a default.
fn has_decimal(cell: &str) -> bool {
    let b = cell.as_bytes();
    (1..b.len().saturating_sub(1)).any(|i| {
        b[i] == b'.'
            && b[i - 1].is_ascii_digit()
            && b[i + 1].is_ascii_digit()
            && !cell.contains('[')
            && !cell.contains("default")
    })
}

/// A table row of measurements: at least two cells with a decimal fraction (a single one is
/// usually a value in prose, such as `>=0.5`).
fn is_measured_row(row: &str) -> bool {
    row.split('|').filter(|c| has_decimal(c)).count() >= 2
}

/// The Markdown tables of a text (outside fenced blocks): their first line number and lines.
fn tables(text: &str) -> Vec<(usize, Vec<String>)> {
    let mut out = Vec::new();
    let mut cur: Vec<String> = Vec::new();
    let mut start = 0;
    let mut fenced = false;
    for (i, l) in text.lines().enumerate() {
        if l.trim_start().starts_with("```") {
            fenced = !fenced;
        }
        if !fenced && l.trim_start().starts_with('|') {
            if cur.is_empty() {
                start = i + 1;
            }
            cur.push(l.trim().to_string());
        } else if !cur.is_empty() {
            out.push((start, std::mem::take(&mut cur)));
        }
    }
    if !cur.is_empty() {
        out.push((start, cur));
    }
    out
}

/// Where the command of a results file's header is, and whether it writes `name`.
fn check_writer(name: &str, header: &str) -> Result<(), String> {
    let cmd = header
        .strip_prefix("<!-- written by `")
        .and_then(|h| h.split_once('`'))
        .map(|(c, _)| c)
        .ok_or_else(|| format!("first line `{header}` does not name the command that writes it"))?;
    let words: Vec<&str> = cmd.split_whitespace().collect();
    let after = |flag: &str| {
        words
            .iter()
            .position(|w| *w == flag)
            .and_then(|i| words.get(i + 1))
            .copied()
    };
    let package = after("-p").ok_or_else(|| format!("`{cmd}` names no package"))?;
    let dir = repo().join("crates").join(package);
    let source = if let Some(t) = after("--test") {
        // A test crate of modules: `--test it MODULE` is tests/it/MODULE.rs.
        match after(t) {
            Some(m) if dir.join("tests").join(t).join("main.rs").is_file() => {
                dir.join("tests").join(t).join(format!("{m}.rs"))
            }
            _ => dir.join("tests").join(format!("{t}.rs")),
        }
    } else if let Some(e) = after("--example") {
        dir.join("examples").join(format!("{e}.rs"))
    } else if let Some(b) = after("--bench") {
        dir.join("benches").join(format!("{b}.rs"))
    } else {
        return Err(format!("`{cmd}` names no test, example or bench"));
    };
    let text = std::fs::read_to_string(&source)
        .map_err(|e| format!("`{cmd}`: {}: {e}", source.display()))?;
    // The probe names the file it writes: literally, or as the literal start of a name it
    // formats (`"placement_{cohort}{stem}"` writes placement_c2.md, placement_sym.md, …).
    let literal = text.contains(&format!("\"{name}\""));
    let formatted = text.match_indices('"').any(|(i, _)| {
        let rest = &text[i + 1..];
        rest.find('{').map(|j| &rest[..j]).is_some_and(|prefix| {
            !prefix.is_empty()
                && !prefix.contains('"')
                && !prefix.contains(char::is_whitespace)
                && name.starts_with(prefix)
        })
    });
    if !(literal || formatted) {
        return Err(format!(
            "`{cmd}`: {} does not write results/{name}.md",
            source.display()
        ));
    }
    Ok(())
}

/// The doc's text with every quote replaced by its file's current body.
fn with_current_quotes(text: &str) -> String {
    let mut out = String::new();
    let mut skipping = false;
    for l in text.split_inclusive('\n') {
        let t = l.trim();
        if let Some(name) = t.strip_prefix(OPEN).and_then(|n| n.strip_suffix(" -->")) {
            let indent = &l[..l.len() - l.trim_start().len()];
            out.push_str(l);
            let file = read(&format!("docs/results/{name}"));
            for b in file.lines().skip(1) {
                if b.is_empty() {
                    out.push('\n');
                } else {
                    out.push_str(&format!("{indent}{b}\n"));
                }
            }
            skipping = true;
        } else if t == CLOSE {
            skipping = false;
            out.push_str(l);
        } else if !skipping {
            out.push_str(l);
        }
    }
    out
}

#[test]
fn the_numbers_the_docs_quote_are_the_results_files() {
    if std::env::var("LAPSHAPE_RECORD_RESULTS").is_ok_and(|v| v == "1") {
        for doc in doc_files() {
            let text = read(&doc);
            let new = with_current_quotes(&text);
            if new != text {
                let path = repo().join(&doc);
                let tmp = path.with_extension("md.tmp");
                std::fs::write(&tmp, new).unwrap();
                std::fs::rename(&tmp, &path).unwrap();
                eprintln!("updated the quotes of {doc}");
            }
        }
    }
    let mut problems = Vec::new();
    let mut quoted = BTreeSet::new();
    let mut n_quotes = 0;
    for doc in doc_files() {
        let text = read(&doc);
        let (qs, rest) = quotes(&doc, &text, &mut problems);
        for q in qs {
            n_quotes += 1;
            let rel = format!("docs/results/{}", q.name);
            let file = match std::fs::read_to_string(repo().join(&rel)) {
                Ok(f) => f,
                Err(e) => {
                    problems.push(format!("{}:{}: quotes {rel}: {e}", q.doc, q.line));
                    continue;
                }
            };
            let body = file.split_once('\n').map_or("", |(_, b)| b);
            let unindented: Vec<&str> = q.body.lines().map(|l| l.trim_start()).collect();
            if body.trim_end() != unindented.join("\n").trim_end() {
                problems.push(format!(
                    "{}:{}: the quote of {rel} differs from the file (copy the file's lines \
                     after its first)",
                    q.doc, q.line
                ));
            }
            quoted.insert(q.name);
        }
        if doc == "docs/history.md" {
            continue;
        }
        for (line, t) in tables(&rest) {
            let head = &t[0];
            let measured = t.iter().skip(2).any(|row| is_measured_row(row));
            if !measured {
                continue;
            }
            let allowed = NOT_MEASURED
                .iter()
                .any(|(d, h, _)| *d == doc && head.starts_with(h));
            if !allowed {
                problems.push(format!(
                    "{doc}:{line}: a table of measured numbers that is not a quote of \
                     docs/results/ (`{head}`): have its probe write it (results::record) and \
                     quote the file"
                ));
            }
        }
    }
    for (d, h, why) in NOT_MEASURED {
        assert!(!why.is_empty());
        if !read(d).lines().any(|l| l.trim().starts_with(h)) {
            problems.push(format!("NOT_MEASURED lists `{h}` of {d}, no longer there"));
        }
    }
    let mut files: Vec<String> = std::fs::read_dir(repo().join("docs/results"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    for f in &files {
        if !f.ends_with(".md") {
            problems.push(format!("docs/results/{f}: not a results file (.md)"));
            continue;
        }
        let text = read(&format!("docs/results/{f}"));
        let header = text.lines().next().unwrap_or("");
        if let Err(e) = check_writer(f.trim_end_matches(".md"), header) {
            problems.push(format!("docs/results/{f}: {e}"));
        }
        if !quoted.contains(f) {
            problems.push(format!("docs/results/{f} is quoted by no doc"));
        }
    }
    if n_quotes < 5 {
        problems.push(format!("only {n_quotes} quotes found"));
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn a_changed_quote_or_an_unquoted_table_is_found() {
    // The checker itself, on made-up docs: a quote that differs from its file is a problem, a
    // measured table outside a quote is found, a specification table is not.
    let mut problems = Vec::new();
    let doc = "intro\n<!-- results/x.md -->\n| a | b |\n|---|---|\n| 1 | 0.5 |\n<!-- end results -->\n\
               | n | value |\n|---|---|\n| 1.5 | 2.25 |\n\n| key | range |\n|---|---|\n| k | [0, 1.5] |\n| >=0.5 | 1 |\n";
    let (qs, rest) = quotes("d.md", doc, &mut problems);
    assert!(problems.is_empty());
    assert_eq!(qs.len(), 1);
    assert_eq!(qs[0].body, "| a | b |\n|---|---|\n| 1 | 0.5 |");
    let measured: Vec<usize> = tables(&rest)
        .into_iter()
        .filter(|(_, t)| t.iter().skip(2).any(|r| is_measured_row(r)))
        .map(|(l, _)| l)
        .collect();
    assert_eq!(measured, vec![7], "only the `value` table is measured");
    quotes("d.md", "<!-- results/y.md -->\n| a |\n", &mut problems);
    assert_eq!(problems.len(), 1, "{problems:?}");
}
