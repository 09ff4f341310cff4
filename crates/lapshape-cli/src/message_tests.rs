//! Guards on the user-facing text: every option has help, and every option or configuration key
//! a message names exists.

use std::collections::BTreeSet;
use std::path::Path;

use clap::CommandFactory;

use crate::Cli;

/// Every (sub)command of the tool, depth first.
fn commands() -> Vec<clap::Command> {
    fn walk(c: &clap::Command, out: &mut Vec<clap::Command>) {
        out.push(c.clone());
        for s in c.get_subcommands() {
            walk(s, out);
        }
    }
    let mut cmd = Cli::command();
    cmd.build();
    let mut out = Vec::new();
    walk(&cmd, &mut out);
    out
}

#[test]
fn every_option_has_help() {
    let mut missing = Vec::new();
    for c in commands() {
        for a in c.get_arguments().filter(|a| !a.is_hide_set()) {
            let help = a.get_help().map(|h| h.to_string()).unwrap_or_default();
            if help.trim().is_empty() {
                missing.push(format!("{} {}", c.get_name(), a.get_id()));
            }
        }
    }
    assert!(missing.is_empty(), "arguments without help: {missing:?}");
}

/// The string literals of a Rust source, and in the CLI also its `///` doc comments (they are
/// the `--help` texts).
fn literals(src: &str, doc_comments: bool) -> Vec<String> {
    let b: Vec<char> = src.chars().collect();
    let (mut out, mut i) = (Vec::new(), 0);
    while i < b.len() {
        match b[i] {
            '/' if b.get(i + 1) == Some(&'/') => {
                let end = (i..b.len()).find(|&j| b[j] == '\n').unwrap_or(b.len());
                let line: String = b[i..end].iter().collect();
                if doc_comments && line.starts_with("///") {
                    out.push(line);
                }
                i = end;
            }
            '\'' if b.get(i + 2) == Some(&'\'') => i += 3,
            '\'' if b.get(i + 1) == Some(&'\\') && b.get(i + 3) == Some(&'\'') => i += 4,
            '"' => {
                let mut s = String::new();
                i += 1;
                while i < b.len() && b[i] != '"' {
                    if b[i] == '\\' {
                        i += 1;
                    }
                    s.push(b[i]);
                    i += 1;
                }
                out.push(s);
                i += 1;
            }
            _ => i += 1,
        }
    }
    out
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// `--name` tokens and `section.key` configuration keys in `text`.
fn names(text: &str) -> Vec<String> {
    let c: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let word = |j: usize| {
        c[j..]
            .iter()
            .take_while(|ch| {
                ch.is_ascii_lowercase() || **ch == '_' || **ch == '-' || ch.is_ascii_digit()
            })
            .collect::<String>()
    };
    for i in 0..c.len() {
        let before = if i == 0 { ' ' } else { c[i - 1] };
        if before.is_alphanumeric() || before == '-' || before == '_' || before == '.' {
            continue;
        }
        if c[i] == '-'
            && c.get(i + 1) == Some(&'-')
            && c.get(i + 2).is_some_and(|ch| ch.is_ascii_lowercase())
        {
            out.push(format!("--{}", word(i + 2).trim_end_matches('-')));
        }
        for section in ["qc.", "init."] {
            let s: Vec<char> = section.chars().collect();
            if c[i..].starts_with(&s)
                && c.get(i + s.len()).is_some_and(|ch| ch.is_ascii_lowercase())
            {
                out.push(format!("{section}{}", word(i + s.len())));
            }
        }
    }
    out
}

#[test]
fn messages_name_only_existing_options_and_keys() {
    let mut flags: BTreeSet<String> = ["--help", "--version"].map(String::from).into();
    for c in commands() {
        for a in c.get_arguments() {
            if let Some(l) = a.get_long() {
                flags.insert(format!("--{l}"));
            }
        }
    }
    // Configuration keys: `section.key` for the keys under `[section]` of the documented TOML.
    let mut keys = BTreeSet::new();
    let mut section = String::new();
    for line in lapshape::fit::FitConfig::default()
        .to_documented_toml()
        .lines()
    {
        let line = line.trim();
        if let Some(s) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = format!("{s}.");
        } else if let Some((k, _)) = line.split_once(" = ").filter(|_| !line.starts_with('#')) {
            keys.insert(format!("{section}{k}"));
        }
    }
    assert!(
        keys.contains("qc.min_dice") && keys.contains("init.mode"),
        "{keys:?}"
    );
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let mut files = Vec::new();
    for dir in ["lapshape/src", "lapshape-stats/src", "lapshape-cli/src"] {
        rust_files(&root.join(dir), &mut files);
    }
    let mut unknown = Vec::new();
    for f in &files {
        if f.ends_with("message_tests.rs") {
            continue;
        }
        let cli = f.components().any(|c| c.as_os_str() == "lapshape-cli");
        let src = std::fs::read_to_string(f).unwrap();
        for lit in literals(&src, cli) {
            for n in names(&lit) {
                let known = if n.starts_with("--") {
                    flags.contains(&n)
                } else {
                    keys.contains(&n)
                };
                if !known {
                    unknown.push(format!("{}: {n} in {lit:?}", f.display()));
                }
            }
        }
    }
    assert!(
        unknown.is_empty(),
        "messages name options or keys that do not exist:\n{}",
        unknown.join("\n")
    );
}

#[test]
fn the_name_scan_finds_options_and_keys_in_literals() {
    let src = "let a = '\"'; /// see --smooth\nlet m = format!(\"raise qc.max_nope or pass --no-such \\\"x\\\"\"); // --not-this";
    let lits = literals(src, true);
    let found: Vec<String> = lits.iter().flat_map(|l| names(l)).collect();
    assert_eq!(found, ["--smooth", "qc.max_nope", "--no-such"]);
}
