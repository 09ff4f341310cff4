//! The outputs of a command: planned and checked before any work, then written as one unit.
//!
//! A command lists every file it will write (with its [`Kind`]) and every folder it will create
//! in an [`OutputPlan`]; each entry is checked as it is added, before any input is read or any
//! work is done: the folder exists (or is one the command creates), the extension is one the
//! kind knows, the path is not an input, not an existing folder, not given for two outputs, and
//! does not exist unless `--force`.
//!
//! [`OutputPlan::begin`] then gives a [`Staging`]: every output is written under its own name
//! in a hidden folder (`.lapshape-<pid>.tmp`) inside its destination folder, and
//! [`Staging::commit`] renames them into place only when all of them have been written. A
//! staging dropped without a commit (any failure) removes its temporary folders and the folders
//! the command created, so a failed command leaves no output behind.

use std::path::{Path, PathBuf};

use lapshape::io::{ImageFormat, MeshFormat};
use lapshape::{Error, ErrorKind};

/// What an output file holds; decides the extensions it may have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A mesh: `.vtk`, `.ply`, `.obj`, `.stl`, `.off`.
    Mesh,
    /// An image: `.nii`, `.nii.gz`, `.nrrd`, `.nhdr`, `.mha`, `.mhd`.
    Image,
    /// A JSON document (report, measures): `.json`.
    Json,
    /// A CSV table (landmarks): `.csv`.
    Csv,
}

impl Kind {
    /// Check that `path` has an extension of this kind; the error lists the known ones.
    pub fn check_extension(self, path: &Path) -> lapshape::Result<()> {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_lowercase())
            .unwrap_or_default();
        let (ok, what, known) = match self {
            Kind::Mesh => return MeshFormat::from_path(path).map(|_| ()),
            Kind::Image => return ImageFormat::from_path(path).map(|_| ()),
            Kind::Json => (name.ends_with(".json"), "JSON", ".json"),
            Kind::Csv => (name.ends_with(".csv"), "CSV", ".csv"),
        };
        if ok {
            Ok(())
        } else {
            Err(Error::new(
                ErrorKind::UnsupportedFormat,
                format!("unknown extension for a {what} output; use {known}"),
            )
            .with_path(path))
        }
    }
}

/// The outputs a command will write, checked as they are added.
#[derive(Debug)]
pub struct OutputPlan {
    inputs: Vec<PathBuf>,
    force: bool,
    /// Planned files: as given and resolved.
    files: Vec<(PathBuf, PathBuf)>,
    /// Folders the command creates.
    folders: Vec<PathBuf>,
}

impl OutputPlan {
    /// A plan for a command reading `inputs`; `force` allows replacing existing outputs.
    pub fn new(inputs: &[&Path], force: bool) -> Self {
        OutputPlan {
            inputs: inputs.iter().map(|p| resolved(p)).collect(),
            force,
            files: Vec::new(),
            folders: Vec::new(),
        }
    }

    /// A folder the command creates (with its parents) when it does not exist: it must be a
    /// folder or not exist, and so must every parent up to the first existing one.
    pub fn folder(&mut self, dir: &Path) -> lapshape::Result<()> {
        check_folder(dir)?;
        self.folders.push(dir.to_path_buf());
        Ok(())
    }

    /// A file the command writes.
    pub fn file(&mut self, path: &Path, kind: Kind) -> lapshape::Result<()> {
        kind.check_extension(path)?;
        let parent = parent_dir(path);
        if !parent.is_dir() && !self.folders.iter().any(|f| f == parent) {
            let problem = if parent.exists() {
                format!(
                    "the output's folder {} is a file, not a folder",
                    parent.display()
                )
            } else {
                format!(
                    "the output folder {} does not exist; create it first (mkdir -p {})",
                    parent.display(),
                    parent.display()
                )
            };
            return Err(Error::invalid_input(problem).with_path(path));
        }
        if path.is_dir() {
            return Err(
                Error::invalid_input("the output is an existing folder; give a file name")
                    .with_path(path),
            );
        }
        let canon = resolved(path);
        if self.inputs.contains(&canon) {
            return Err(Error::new(
                ErrorKind::OutputExists,
                "output path equals an input path; refusing to overwrite an input",
            )
            .with_path(path));
        }
        if self.files.iter().any(|(_, c)| *c == canon) {
            return Err(
                Error::invalid_input("the same path is given for two outputs").with_path(path),
            );
        }
        if !self.force && std::fs::symlink_metadata(path).is_ok() {
            return Err(Error::new(
                ErrorKind::OutputExists,
                "output exists; pass --force to replace it",
            )
            .with_path(path));
        }
        self.files.push((path.to_path_buf(), canon));
        Ok(())
    }

    /// Create the planned folders and start writing.
    pub fn begin(self) -> lapshape::Result<Staging> {
        let mut staging = Staging {
            force: self.force,
            files: self.files.iter().map(|(p, _)| in_folder(p)).collect(),
            created: Vec::new(),
            tmp: Vec::new(),
            done: false,
        };
        for dir in &self.folders {
            let mut missing: Vec<&Path> = dir
                .ancestors()
                .take_while(|a| !a.as_os_str().is_empty() && !a.exists())
                .collect();
            missing.reverse();
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
            staging
                .created
                .extend(missing.into_iter().map(Path::to_path_buf));
        }
        Ok(staging)
    }
}

/// Outputs being written under temporary names; see the module documentation.
#[derive(Debug)]
pub struct Staging {
    force: bool,
    files: Vec<PathBuf>,
    /// Folders created by this command, parents first.
    created: Vec<PathBuf>,
    /// (destination folder, its temporary folder, whether its contents replace what is there).
    tmp: Vec<(PathBuf, PathBuf, bool)>,
    done: bool,
}

impl Staging {
    fn tmp_dir(&mut self, dest: &Path, replace: bool) -> lapshape::Result<PathBuf> {
        if let Some((_, t, _)) = self.tmp.iter().find(|(d, _, _)| d == dest) {
            return Ok(t.clone());
        }
        let t = dest.join(format!(".lapshape-{}.tmp", std::process::id()));
        if t.exists() {
            std::fs::remove_dir_all(&t).map_err(|e| Error::io(&t, e))?;
        }
        std::fs::create_dir(&t).map_err(|e| Error::io(dest, e))?;
        self.tmp.push((dest.to_path_buf(), t.clone(), replace));
        Ok(t)
    }

    /// Write the planned file `out` through `write`, which receives the temporary path to
    /// write (same file name, so the format by extension is kept); errors name `out`.
    pub fn write<T>(
        &mut self,
        out: &Path,
        write: impl FnOnce(&Path) -> lapshape::Result<T>,
    ) -> lapshape::Result<T> {
        debug_assert!(self.files.contains(&in_folder(out)), "unplanned output");
        let dir = self.tmp_dir(parent_dir(out), false)?;
        let name = out
            .file_name()
            .ok_or_else(|| Error::invalid_input("output path has no file name").with_path(out))?;
        write(&dir.join(name)).map_err(|e| e.with_path_replaced(out))
    }

    /// A temporary folder whose contents replace those of the planned folder `dir` on commit
    /// (the outputs of a command that writes a whole folder).
    pub fn folder(&mut self, dir: &Path) -> lapshape::Result<PathBuf> {
        self.tmp_dir(dir, true)
    }

    /// Move every written output into place. Without `--force`, a file written next to a
    /// planned one (the data file of a detached image header) must not exist either.
    pub fn commit(mut self) -> lapshape::Result<()> {
        let mut moves: Vec<(PathBuf, PathBuf)> = Vec::new();
        for (dest, tmp, replace) in &self.tmp {
            let mut here = Vec::new();
            collect_files(tmp, dest, &mut here)?;
            if !*replace && !self.force {
                for (_, to) in &here {
                    if to.exists() && !self.files.contains(to) {
                        return Err(Error::new(
                            ErrorKind::OutputExists,
                            "output exists; pass --force to replace it",
                        )
                        .with_path(to));
                    }
                }
            }
            moves.extend(here);
        }
        let mut moved: Vec<PathBuf> = Vec::new();
        let mut result = Ok(());
        for (from, to) in &moves {
            let existed = to.exists();
            let r = to
                .parent()
                .filter(|p| !p.as_os_str().is_empty() && !p.is_dir())
                .map_or(Ok(()), std::fs::create_dir_all)
                .and_then(|_| std::fs::rename(from, to));
            if let Err(e) = r {
                result = Err(Error::io(to, e));
                break;
            }
            if !existed {
                moved.push(to.clone());
            }
        }
        if result.is_err() {
            // Take back what was moved so far (a replaced file cannot be restored).
            for p in &moved {
                let _ = std::fs::remove_file(p);
            }
            return result;
        }
        for (_, tmp, _) in &self.tmp {
            let _ = std::fs::remove_dir_all(tmp);
        }
        self.done = true;
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        for (_, tmp, _) in &self.tmp {
            let _ = std::fs::remove_dir_all(tmp);
        }
        if !self.done {
            for dir in self.created.iter().rev() {
                let _ = std::fs::remove_dir(dir);
            }
        }
    }
}

/// Every file under `from` with its destination under `to`.
fn collect_files(
    from: &Path,
    to: &Path,
    out: &mut Vec<(PathBuf, PathBuf)>,
) -> lapshape::Result<()> {
    let entries = std::fs::read_dir(from).map_err(|e| Error::io(from, e))?;
    let mut entries: Vec<_> = entries
        .collect::<std::io::Result<Vec<_>>>()
        .map_err(|e| Error::io(from, e))?;
    entries.sort_by_key(|e| e.file_name());
    for e in entries {
        let (src, dst) = (e.path(), to.join(e.file_name()));
        if src.is_dir() {
            collect_files(&src, &dst, out)?;
        } else {
            out.push((src, dst));
        }
    }
    Ok(())
}

/// Check that `dir` can be an output folder: a folder, or missing with its first existing
/// parent a folder.
pub fn check_folder(dir: &Path) -> lapshape::Result<()> {
    for a in dir.ancestors() {
        if a.as_os_str().is_empty() {
            break;
        }
        if let Ok(meta) = std::fs::metadata(a) {
            if meta.is_dir() {
                return Ok(());
            }
            let problem = if a == dir {
                "the output must be a folder, but this path is a file".to_string()
            } else {
                format!(
                    "the output must be a folder, but {} on its path is a file",
                    a.display()
                )
            };
            return Err(Error::invalid_input(problem).with_path(dir));
        }
    }
    Ok(())
}

/// `path` as its folder joined with its name (`./x` for `x`), as a commit names it.
fn in_folder(path: &Path) -> PathBuf {
    parent_dir(path).join(path.file_name().unwrap_or_default())
}

/// The folder of `path` (`.` for a bare file name).
fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// `p` with its existing part resolved (symbolic links, `..`), so that two spellings of one
/// file compare equal.
fn resolved(p: &Path) -> PathBuf {
    if let Ok(c) = p.canonicalize() {
        return c;
    }
    match (p.parent(), p.file_name()) {
        (Some(_), Some(name)) => resolved(parent_dir(p)).join(name),
        _ => p.to_path_buf(),
    }
}

/// `OUT` with its extension replaced by `suffix` (`fit.vtk` → `fit_report.json`).
pub fn sibling(out: &Path, suffix: &str) -> PathBuf {
    // Only the extension goes: `sub.01.vtk` and `sub.02.vtk` must not share `sub_report.json`,
    // and `lapshape report sub.01.vtk` looks for `sub.01_report.json`.
    let stem = out
        .file_stem()
        .map(|n| n.to_string_lossy().into_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "fit".to_string());
    out.with_file_name(format!("{stem}{suffix}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sibling_replaces_only_the_extension() {
        let s = |p: &str| sibling(Path::new(p), "_report.json");
        assert_eq!(s("out/fit.vtk"), Path::new("out/fit_report.json"));
        assert_eq!(s("out/sub.01.vtk"), Path::new("out/sub.01_report.json"));
        assert_eq!(s("tf_0.5.ply"), Path::new("tf_0.5_report.json"));
        assert_eq!(s("noext"), Path::new("noext_report.json"));
    }

    #[test]
    fn a_failed_command_leaves_nothing_and_a_committed_one_everything() {
        let d = tempfile::tempdir().unwrap();
        let sub = d.path().join("new/inner");
        let a = d.path().join("a.json");
        let b = sub.join("b.csv");
        let mut plan = OutputPlan::new(&[], false);
        plan.folder(&sub).unwrap();
        plan.file(&a, Kind::Json).unwrap();
        plan.file(&b, Kind::Csv).unwrap();
        {
            let mut s = plan.begin().unwrap();
            s.write(&a, |p| std::fs::write(p, "{}").map_err(|e| Error::io(p, e)))
                .unwrap();
            let e = s
                .write(&b, |p| Err::<(), _>(Error::format("boom").with_path(p)))
                .unwrap_err();
            assert_eq!(
                e.path(),
                Some(b.as_path()),
                "the error names the final path"
            );
        }
        let left: Vec<_> = std::fs::read_dir(d.path()).unwrap().collect();
        assert!(left.is_empty(), "left behind: {left:?}");

        let mut plan = OutputPlan::new(&[], false);
        plan.folder(&sub).unwrap();
        plan.file(&a, Kind::Json).unwrap();
        plan.file(&b, Kind::Csv).unwrap();
        let mut s = plan.begin().unwrap();
        for p in [&a, &b] {
            s.write(p, |t| std::fs::write(t, "x").map_err(|e| Error::io(t, e)))
                .unwrap();
            assert!(!p.exists(), "nothing in place before the commit");
        }
        s.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "x");
        assert_eq!(std::fs::read_to_string(&b).unwrap(), "x");
        let names: Vec<_> = std::fs::read_dir(d.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names.len(), 2, "no temporary folder left: {names:?}");
    }

    #[test]
    fn plan_refuses_bad_paths() {
        let d = tempfile::tempdir().unwrap();
        let input = d.path().join("in.vtk");
        std::fs::write(&input, "x").unwrap();
        let mut plan = OutputPlan::new(&[&input], false);
        let kind = |r: lapshape::Result<()>| r.unwrap_err().kind();
        assert_eq!(
            kind(plan.file(&d.path().join("no/x.vtk"), Kind::Mesh)),
            ErrorKind::InvalidInput
        );
        assert_eq!(
            kind(plan.file(&d.path().join("x.txt"), Kind::Mesh)),
            ErrorKind::UnsupportedFormat
        );
        assert_eq!(
            kind(plan.file(&d.path().join("x.vtk"), Kind::Json)),
            ErrorKind::UnsupportedFormat
        );
        assert_eq!(kind(plan.file(&input, Kind::Mesh)), ErrorKind::OutputExists);
        let dotted = d.path().join(".").join("in.vtk");
        assert_eq!(
            kind(plan.file(&dotted, Kind::Mesh)),
            ErrorKind::OutputExists
        );
        plan.file(&d.path().join("r.json"), Kind::Json).unwrap();
        assert_eq!(
            kind(plan.file(&d.path().join("./r.json"), Kind::Json)),
            ErrorKind::InvalidInput
        );
        assert_eq!(
            kind(plan.folder(&input.join("sub"))),
            ErrorKind::InvalidInput
        );
        assert_eq!(kind(plan.folder(&input)), ErrorKind::InvalidInput);
    }
}
