//! lapshape-experiments: the paper's experiments and their figures, reproducible end to end on
//! generated data. Kept out of the core library (`lapshape`), so that the library and the
//! packages built on it carry no plotting or font code.
//!
//! | experiment | paper | module |
//! |---|---|---|
//! | rigidity α vs the spread of a single-vertex pull | Fig. 1 | [`rigidity`] |
//! | progressive weighting on a snowman, α and displacement per iteration | Fig. 2 | [`snowman`] |
//! | six synthetic C2 cases (Table 1), their Table 2, and fixed vs progressive α on case 6 | Tables 1–2, Figs. 3–4 | [`paper`] |
//!
//! Every runner takes plain arguments and an output directory, writes its tables (Markdown and
//! CSV), figures (SVG and PNG, [`crate::plot`]) and meshes (VTK with point data), and returns the
//! numbers as a struct. A `progress` callback receives one human-readable line per step.

pub mod paper;
pub mod rigidity;
pub mod snowman;

/// The figure helpers (moved to `lapshape-figures`, re-exported under their old path).
pub use lapshape_figures::plot;

use std::path::{Path, PathBuf};

use lapshape::error::{Error, Result};
use lapshape::io::write_atomic;

/// A progress callback: one line per step.
pub type Progress<'a> = &'a mut dyn FnMut(&str);

/// Create `dir` (and parents) if needed.
pub(crate) fn ensure_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))
}

/// Write `text` to `path` atomically and remember the path.
pub(crate) fn write_text(path: &Path, text: &str, files: &mut Vec<PathBuf>) -> Result<()> {
    write_atomic(path, |w| {
        w.write_all(text.as_bytes()).map_err(|e| Error::io(path, e))
    })?;
    files.push(path.to_path_buf());
    Ok(())
}

/// A Markdown table from a header and rows (cells already formatted).
pub(crate) fn markdown_table(header: &[String], rows: &[Vec<String>]) -> String {
    let mut s = String::new();
    s.push_str(&format!("| {} |\n", header.join(" | ")));
    s.push_str(&format!(
        "|{}\n",
        header.iter().map(|_| "---|").collect::<String>()
    ));
    for r in rows {
        s.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    s
}

/// CSV text from a header and rows; cells containing a comma or quote are quoted.
pub(crate) fn csv_table(header: &[String], rows: &[Vec<String>]) -> String {
    let cell = |c: &String| {
        if c.contains(',') || c.contains('"') {
            format!("\"{}\"", c.replace('"', "\"\""))
        } else {
            c.clone()
        }
    };
    let mut s = String::new();
    s.push_str(&header.iter().map(cell).collect::<Vec<_>>().join(","));
    s.push('\n');
    for r in rows {
        s.push_str(&r.iter().map(cell).collect::<Vec<_>>().join(","));
        s.push('\n');
    }
    s
}

/// A number with `digits` decimals ("-" for NaN).
pub(crate) fn num(v: f64, digits: usize) -> String {
    if v.is_nan() {
        "-".to_string()
    } else {
        format!("{v:.digits$}")
    }
}

/// Population standard deviation (0 for fewer than one value).
pub(crate) fn population_sd(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / n).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_format() {
        let h = vec!["a".to_string(), "b,c".to_string()];
        let rows = vec![vec!["1".to_string(), "x\"y".to_string()]];
        assert_eq!(
            markdown_table(&h, &rows),
            "| a | b,c |\n|---|---|\n| 1 | x\"y |\n"
        );
        assert_eq!(csv_table(&h, &rows), "a,\"b,c\"\n1,\"x\"\"y\"\n");
        assert_eq!(num(f64::NAN, 2), "-");
        assert!((population_sd(&[1.0, 3.0]) - 1.0).abs() < 1e-15);
    }
}
