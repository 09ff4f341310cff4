//! Text headers of the detached-header image formats (NRRD and MetaImage): reading the header
//! lines up to their end marker within a size cap, resolving a detached data file name, and
//! writing numbers that parse back exactly.
//!
//! Depends on [`super::samples`] only (for its read-error mapping).

use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::io::samples::read_err;

/// Longest text header accepted (NRRD and MetaImage).
pub(crate) const MAX_HEADER: u64 = 1 << 20;

/// Read header lines from the start of `r` until `is_last(line)` is true (the terminating line
/// is included) or, if `eof_ok`, the stream ends. Returns the lines (without line endings) and
/// the byte offset just past the header.
pub(crate) fn read_text_header(
    r: &mut BufReader<File>,
    is_last: &dyn Fn(&str) -> bool,
    eof_ok: bool,
    what: &str,
) -> Result<(Vec<String>, u64)> {
    let mut lines = Vec::new();
    let mut used: u64 = 0;
    let mut buf = Vec::new();
    loop {
        buf.clear();
        let n = r
            .by_ref()
            .take(MAX_HEADER + 1 - used)
            .read_until(b'\n', &mut buf)
            .map_err(|e| read_err(e, what))?;
        used += n as u64;
        if used > MAX_HEADER {
            return Err(Error::format(format!(
                "{what} header is longer than {MAX_HEADER} bytes (or its end marker is missing)"
            )));
        }
        if n == 0 {
            if eof_ok {
                return Ok((lines, used));
            }
            return Err(Error::format(format!(
                "{what} header ends before its data starts (file truncated?)"
            )));
        }
        let ended = buf.last() == Some(&b'\n');
        let text = std::str::from_utf8(&buf)
            .map_err(|_| Error::format(format!("{what} header is not text (invalid UTF-8)")))?;
        let line = text.trim_end_matches(['\n', '\r']).to_string();
        let last = is_last(&line);
        lines.push(line);
        if last {
            return Ok((lines, used));
        }
        if !ended {
            if eof_ok {
                return Ok((lines, used));
            }
            return Err(Error::format(format!(
                "{what} header ends before its data starts (file truncated?)"
            )));
        }
    }
}

/// Resolve a detached data file name against the header's folder.
pub(crate) fn data_path(header: &Path, name: &str) -> PathBuf {
    let p = Path::new(name);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        header
            .parent()
            .map(|d| d.join(p))
            .unwrap_or_else(|| p.to_path_buf())
    }
}

/// Format a float so that it parses back to the same `f64` (shortest round-trip form).
pub(crate) fn fmt_f64(v: f64) -> String {
    let v = if v == 0.0 { 0.0 } else { v };
    format!("{v:?}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn float_formatting_round_trips() {
        for v in [0.1, -1.0 / 3.0, 1e-300, 12345.678, -0.0] {
            assert_eq!(
                fmt_f64(v).parse::<f64>().unwrap(),
                if v == 0.0 { 0.0 } else { v }
            );
        }
    }
}
