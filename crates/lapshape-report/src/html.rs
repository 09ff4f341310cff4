//! The page shell: HTML escaping, the data block (JSON in a `<script type="application/json">`
//! element, with `<` escaped so no string in it can close the element), and the inlined or
//! shared scripts.

use std::fmt::Write as _;

/// three.js 0.187.0 (bundled and minified, see `assets/PROVENANCE.md`).
pub const THREE_JS: &str = include_str!("../assets/three.bundle.min.js");
/// The licence of three.js, quoted in every page that carries it.
pub const THREE_LICENSE: &str = include_str!("../assets/three.LICENSE");
/// The report viewer (fit, cohort and statistics pages, self-test).
pub const VIEWER_JS: &str = include_str!("../assets/viewer.js");
/// The pages' style sheet.
pub const STYLE_CSS: &str = include_str!("../assets/report.css");

/// Text escaped for HTML element content and double-quoted attribute values.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            _ => out.push(c),
        }
    }
    out
}

/// A path segment escaped for a relative URL (`href`/`src`): unreserved characters (RFC 3986
/// §2.3) kept, every other byte percent-encoded, so an id with `#`, `?`, `/` or spaces still
/// names its own file.
pub fn url_segment(text: &str) -> String {
    let mut out = String::new();
    for b in text.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
            out.push(b as char);
        } else {
            let _ = write!(out, "%{b:02X}");
        }
    }
    out
}

/// A file name for an id: unreserved characters kept, others replaced by `_`, followed by a
/// short hash of the id when anything was replaced (so two ids never share a file).
pub fn file_stem(id: &str) -> String {
    let clean: String = id
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if clean == id && !id.is_empty() {
        return clean;
    }
    // FNV-1a 64 of the id's bytes.
    let mut h: u64 = 0xcbf29ce484222325;
    for b in id.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    format!("{clean}_{:08x}", h as u32)
}

/// JSON for a `<script type="application/json">` element: `<`, `>` and `&` written as
/// `\u003c`, `\u003e`, `\u0026` (valid JSON escapes), so the text never contains `</script`
/// or `<!--`.
pub fn script_json(value: &serde_json::Value) -> String {
    let s = value.to_string();
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '<' => out.push_str("\\u003c"),
            '>' => out.push_str("\\u003e"),
            '&' => out.push_str("\\u0026"),
            '\u{2028}' => out.push_str("\\u2028"),
            '\u{2029}' => out.push_str("\\u2029"),
            _ => out.push(c),
        }
    }
    out
}

/// Where a page finds the viewer's scripts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Scripts {
    /// Inlined into the page (a single self-contained file).
    Inline,
    /// Classic `<script src>` files at this relative folder (`three.min.js`, `viewer.js`),
    /// shared by the pages of a cohort report; classic scripts load from `file://`.
    Beside(String),
}

/// Files [`Scripts::Beside`] pages load, with their contents.
pub fn shared_scripts() -> [(&'static str, String); 2] {
    [
        (
            "three.min.js",
            format!("/*!\n{THREE_LICENSE}*/\n{THREE_JS}"),
        ),
        ("viewer.js", VIEWER_JS.to_string()),
    ]
}

/// A complete page: `body` is trusted HTML (already escaped), `data` goes into the data block.
pub fn page(title: &str, body: &str, data: &serde_json::Value, scripts: &Scripts) -> String {
    let mut s = String::with_capacity(THREE_JS.len() + body.len() + 4096);
    s.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    s.push_str("<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n");
    let _ = writeln!(s, "<title>{}</title>", escape(title));
    let _ = writeln!(s, "<style>\n{STYLE_CSS}</style>\n</head>\n<body>");
    s.push_str(body);
    let _ = writeln!(
        s,
        "\n<script type=\"application/json\" id=\"lapshape-data\">{}</script>",
        script_json(data)
    );
    match scripts {
        Scripts::Inline => {
            // A licence comment ends at the first "*/"; the MIT text contains none.
            let _ = writeln!(s, "<script>/*!\n{THREE_LICENSE}*/\n{THREE_JS}\n</script>");
            let _ = writeln!(s, "<script>\n{VIEWER_JS}\n</script>");
        }
        Scripts::Beside(dir) => {
            let _ = writeln!(s, "<script src=\"{}/three.min.js\"></script>", escape(dir));
            let _ = writeln!(s, "<script src=\"{}/viewer.js\"></script>", escape(dir));
        }
    }
    s.push_str("</body>\n</html>\n");
    s
}

/// A table row of cells (already escaped HTML).
pub fn row(cells: &[String], class: &str) -> String {
    let mut s = format!("<tr class=\"{class}\">");
    for c in cells {
        let _ = write!(s, "<td>{c}</td>");
    }
    s.push_str("</tr>\n");
    s
}

/// A number for a table: up to `digits` decimals, `–` for a missing value.
pub fn num(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "–".to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escaping_keeps_markup_and_script_blocks_closed() {
        let id = "<img src=x onerror=alert(1)>&\"'";
        assert_eq!(
            escape(id),
            "&lt;img src=x onerror=alert(1)&gt;&amp;&quot;&#39;"
        );
        let j = script_json(&serde_json::json!({ "id": "</script><script>alert(1)</script>" }));
        assert!(!j.contains('<') && !j.contains('>'));
        let back: serde_json::Value = serde_json::from_str(&j).unwrap();
        assert_eq!(back["id"], "</script><script>alert(1)</script>");
        assert_eq!(url_segment("a b#?/é"), "a%20b%23%3F%2F%C3%A9");
        assert_eq!(file_stem("sub-01"), "sub-01");
        let a = file_stem("a/b");
        let b = file_stem("a?b");
        assert!(a.starts_with("a_b_") && b.starts_with("a_b_") && a != b);
        assert!(!THREE_LICENSE.contains("*/"));
    }
}
