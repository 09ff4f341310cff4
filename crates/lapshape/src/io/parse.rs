//! Parsing and writing helpers shared by the mesh format modules: a cursor over file bytes that
//! never panics, checked counts, numbers and indices, fan triangulation of polygons, and a write
//! that maps OS errors.

use std::io::Write;

use glam::DVec3;

use crate::error::{Error, ErrorKind, Result};
use crate::io::files::write_err;
use crate::io::ReadLimits;

/// A cursor over file bytes that never panics.
pub(crate) struct Cursor<'a> {
    pub data: &'a [u8],
    pub pos: usize,
}

impl<'a> Cursor<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Cursor { data, pos: 0 }
    }

    /// Bytes not yet consumed.
    pub fn rest(&self) -> &'a [u8] {
        self.data.get(self.pos..).unwrap_or(&[])
    }

    pub fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }

    /// The next line without its `\n` (and a trailing `\r`), or `None` at the end.
    pub fn line(&mut self) -> Option<&'a [u8]> {
        let rest = self.rest();
        if rest.is_empty() {
            return None;
        }
        let (mut line, used) = match rest.iter().position(|&b| b == b'\n') {
            Some(i) => (&rest[..i], i + 1),
            None => (rest, rest.len()),
        };
        if let [head @ .., b'\r'] = line {
            line = head;
        }
        self.pos += used;
        Some(line)
    }

    /// The next line as UTF-8 text; non-UTF-8 bytes are a format error naming `what`.
    pub fn text_line(&mut self, what: &str) -> Result<Option<&'a str>> {
        match self.line() {
            None => Ok(None),
            Some(l) => std::str::from_utf8(l)
                .map(Some)
                .map_err(|_| Error::format(format!("{what} is not valid UTF-8 text"))),
        }
    }

    pub fn skip_ws(&mut self) {
        while let Some(b) = self.data.get(self.pos) {
            if b.is_ascii_whitespace() {
                self.pos += 1;
            } else {
                break;
            }
        }
    }

    /// The next whitespace-separated token, or `None` at the end.
    pub fn token(&mut self) -> Option<&'a [u8]> {
        self.skip_ws();
        let rest = self.rest();
        if rest.is_empty() {
            return None;
        }
        let n = rest
            .iter()
            .position(|b| b.is_ascii_whitespace())
            .unwrap_or(rest.len());
        self.pos += n;
        Some(&rest[..n])
    }

    /// The next token, or a truncation error naming `what`.
    pub fn need_token(&mut self, what: &str) -> Result<&'a [u8]> {
        self.token()
            .ok_or_else(|| Error::format(format!("file ends before {what} (truncated)")))
    }

    /// The next `n` bytes, or a truncation error naming `what`.
    pub fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8]> {
        let rest = self.rest();
        if rest.len() < n {
            return Err(Error::format(format!(
                "file ends inside {what}: {n} bytes needed, {} left (truncated)",
                rest.len()
            )));
        }
        self.pos += n;
        Ok(&rest[..n])
    }
}

/// Check that `count` records of at least `min_bytes` each fit in `available` bytes and under
/// `limits` (`alloc_bytes` per record is what the reader will allocate).
pub(crate) fn check_count(
    count: u64,
    min_bytes: u64,
    alloc_bytes: u64,
    available: usize,
    limits: &ReadLimits,
    what: &str,
) -> Result<()> {
    limits.check(count, alloc_bytes, what)?;
    let need = count.checked_mul(min_bytes).ok_or_else(|| {
        Error::new(
            ErrorKind::TooLarge,
            format!("{what}: declared size overflows"),
        )
    })?;
    if need > available as u64 {
        return Err(Error::new(
            ErrorKind::TooLarge,
            format!(
                "{what}: {count} declared, needing at least {need} bytes, but only {available} \
                 bytes are left in the file (truncated file or wrong count)"
            ),
        ));
    }
    Ok(())
}

/// Parse a text number; `what` names it in the error.
pub(crate) fn parse_f64(tok: &[u8], what: &str) -> Result<f64> {
    std::str::from_utf8(tok)
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .ok_or_else(|| {
            Error::format(format!(
                "{what}: {:?} is not a number",
                String::from_utf8_lossy(tok)
            ))
        })
}

/// Parse a text integer; `what` names it in the error.
pub(crate) fn parse_i64(tok: &[u8], what: &str) -> Result<i64> {
    std::str::from_utf8(tok)
        .ok()
        .and_then(|s| s.parse::<i64>().ok())
        .ok_or_else(|| {
            Error::format(format!(
                "{what}: {:?} is not an integer",
                String::from_utf8_lossy(tok)
            ))
        })
}

/// Parse a text count (non-negative integer).
pub(crate) fn parse_count(tok: &[u8], what: &str) -> Result<u64> {
    std::str::from_utf8(tok)
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .ok_or_else(|| {
            Error::format(format!(
                "{what}: {:?} is not a non-negative integer",
                String::from_utf8_lossy(tok)
            ))
        })
}

/// A finite position or an error naming vertex `i`.
pub(crate) fn finite_point(p: DVec3, i: usize) -> Result<DVec3> {
    if p.is_finite() {
        Ok(p)
    } else {
        Err(Error::invalid_mesh(format!(
            "vertex {i} has a non-finite coordinate ({}, {}, {})",
            p.x, p.y, p.z
        )))
    }
}

/// A 0-based vertex index checked against `n` vertices; `face` names the polygon.
pub(crate) fn vertex_index(v: i64, n: usize, face: usize) -> Result<u32> {
    if v < 0 || v as u64 >= n as u64 {
        return Err(Error::invalid_mesh(format!(
            "face {face} refers to vertex {v}, but the file has only {n} vertices (0..{})",
            n.saturating_sub(1)
        )));
    }
    Ok(v as u32)
}

/// Appends triangles of polygon `poly` (fan from its first corner) to `out`; returns whether
/// the polygon had more than three corners. Fewer than three corners is an error.
pub(crate) fn fan(poly: &[u32], face: usize, out: &mut Vec<[u32; 3]>) -> Result<bool> {
    if poly.len() < 3 {
        return Err(Error::invalid_mesh(format!(
            "face {face} has {} corners; a polygon needs at least 3",
            poly.len()
        )));
    }
    for k in 1..poly.len() - 1 {
        out.push([poly[0], poly[k], poly[k + 1]]);
    }
    Ok(poly.len() > 3)
}

/// The warning for `n` fan-triangulated polygons.
pub(crate) fn fan_warning(n: usize) -> Option<String> {
    (n > 0).then(|| {
        format!(
            "{n} polygon(s) with more than 3 corners were split into triangle fans \
             (correct for convex polygons only)"
        )
    })
}

/// Write text, mapping the I/O error.
pub(crate) fn put(w: &mut dyn Write, bytes: &[u8]) -> Result<()> {
    w.write_all(bytes).map_err(write_err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cursor_lines_and_tokens() {
        let mut c = Cursor::new(b"ab\r\n c  d\n\nlast");
        assert_eq!(c.line(), Some(&b"ab"[..]));
        assert_eq!(c.token(), Some(&b"c"[..]));
        assert_eq!(c.token(), Some(&b"d"[..]));
        assert_eq!(c.token(), Some(&b"last"[..]));
        assert_eq!(c.token(), None);
        assert!(c.take(1, "x").is_err());
    }

    #[test]
    fn fan_splits_and_rejects() {
        let mut out = Vec::new();
        assert!(fan(&[0, 1, 2, 3, 4], 7, &mut out).unwrap());
        assert_eq!(out, vec![[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
        let e = fan(&[0, 1], 7, &mut out).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::InvalidMesh);
        assert!(e.message().contains("face 7"));
    }
}
