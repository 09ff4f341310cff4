//! Whole-file reads and atomic writes: every reader and writer of `io` goes through these.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// Read a whole file, mapping failure to an [`ErrorKind::Io`](crate::error::ErrorKind::Io) error
/// naming it.
pub fn read_file(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// Write `path` atomically: `fill` writes into a temporary file in the same folder, which is
/// flushed, synced and renamed over `path` only if `fill` succeeds. On any error the temporary
/// file is removed and `path` is untouched.
pub fn write_atomic(path: &Path, fill: impl FnOnce(&mut dyn Write) -> Result<()>) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| Error::invalid_input("output path has no file name").with_path(path))?;
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| -> Result<()> {
        let file = std::fs::File::create(&tmp).map_err(|e| Error::io(path, e))?;
        let mut w = std::io::BufWriter::new(file);
        fill(&mut w).map_err(|e| e.with_path(path))?;
        let file = w
            .into_inner()
            .map_err(|e| Error::io(path, e.into_error()))?;
        file.sync_all().map_err(|e| Error::io(path, e))?;
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Map an `std::io::Error` from writing into a temporary buffer to the library error.
pub(crate) fn write_err(e: std::io::Error) -> Error {
    Error::from_io(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_atomic_write_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.vtk");
        let r = write_atomic(&p, |w| {
            w.write_all(b"partial").map_err(write_err)?;
            Err(Error::format("boom"))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
        write_atomic(&p, |w| w.write_all(b"ok").map_err(write_err)).unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"ok");
    }
}
