//! Output-path safety: never overwrite an input, never replace an existing output unless asked.

use std::path::{Path, PathBuf};

use lapshape::{Error, ErrorKind};

/// Check that `out` may be written: it must differ from every input (after resolving the path)
/// and, unless `force`, must not exist yet.
pub fn check_output(out: &Path, inputs: &[&Path], force: bool) -> lapshape::Result<()> {
    let canon_out = canonical_or_joined(out);
    for inp in inputs {
        if canonical_or_joined(inp) == canon_out {
            return Err(Error::new(
                ErrorKind::OutputExists,
                "output path equals an input path; refusing to overwrite an input",
            )
            .with_path(out));
        }
    }
    if !force && out.exists() {
        return Err(Error::new(
            ErrorKind::OutputExists,
            "output exists; pass --force to replace it",
        )
        .with_path(out));
    }
    Ok(())
}

fn canonical_or_joined(p: &Path) -> PathBuf {
    if let Ok(c) = p.canonicalize() {
        return c;
    }
    // A file that does not exist yet: canonicalise its folder.
    match (p.parent(), p.file_name()) {
        (Some(dir), Some(name)) => {
            let dir = if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                dir
            };
            dir.canonicalize()
                .map(|d| d.join(name))
                .unwrap_or_else(|_| p.to_path_buf())
        }
        _ => p.to_path_buf(),
    }
}

/// Create a folder (and parents), with an error naming it.
pub fn create_dir(dir: &Path) -> lapshape::Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))
}
