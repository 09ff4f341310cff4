//! The one JSON writer of the library and the command line: pretty-printed, a final newline,
//! written atomically (temporary file + rename).

use std::path::Path;

use crate::error::{Error, ErrorKind, Result};
use crate::io::files::{write_atomic, write_err};

/// Write a JSON value, pretty-printed with a final newline, atomically.
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| Error::new(ErrorKind::Io, format!("cannot serialise JSON: {e}")))?;
    write_atomic(path, |w| {
        w.write_all(text.as_bytes())
            .and_then(|_| w.write_all(b"\n"))
            .map_err(write_err)
    })
}
