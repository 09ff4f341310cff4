//! Which output a path is.
//!
//! | path | kind |
//! |---|---|
//! | a folder with `summary.json` | cohort (`lapshape batch` output) |
//! | a folder with `stats.json` | statistics (`lapshape stats` output) |
//! | a folder with `report.json` and `fit.vtk` | fit (a subject folder of a batch) |
//! | a file `NAME_report.json` (or `NAME.json`) next to `NAME.vtk` | fit (`lapshape fit -o NAME.vtk`) |
//! | a fitted mesh `NAME.vtk` next to `NAME_report.json` (or `fit.vtk` next to `report.json`) | fit |

use std::path::{Path, PathBuf};

use lapshape::error::{Error, Result};

/// A detected input.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Input {
    /// A fit: the fitted mesh and its report JSON.
    Fit(FitFiles),
    /// A `lapshape batch` output folder.
    Cohort(PathBuf),
    /// A `lapshape stats` output folder.
    Stats(PathBuf),
}

/// The files of one fit.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FitFiles {
    /// The fitted mesh (with point data).
    pub mesh: PathBuf,
    /// The report JSON.
    pub report: PathBuf,
}

/// The report JSON of a fitted mesh written by `lapshape fit -o NAME.vtk` (`NAME_report.json`)
/// and the mesh of a report (`NAME_report.json` → `NAME.vtk`; `report.json` → `fit.vtk`).
fn mesh_of_report(report: &Path) -> PathBuf {
    let dir = report.parent().unwrap_or(Path::new(""));
    let name = report.file_name().and_then(|n| n.to_str()).unwrap_or("");
    if name == "report.json" {
        return dir.join("fit.vtk");
    }
    let stem = name
        .strip_suffix("_report.json")
        .or_else(|| name.strip_suffix(".json"))
        .unwrap_or(name);
    dir.join(format!("{stem}.vtk"))
}

/// Detect the kind of `path` (see the module table).
pub fn detect(path: &Path) -> Result<Input> {
    if path.is_dir() {
        if path.join("summary.json").is_file() {
            return Ok(Input::Cohort(path.to_path_buf()));
        }
        if path.join("stats.json").is_file() {
            return Ok(Input::Stats(path.to_path_buf()));
        }
        if path.join("report.json").is_file() && path.join("fit.vtk").is_file() {
            return Ok(Input::Fit(FitFiles {
                mesh: path.join("fit.vtk"),
                report: path.join("report.json"),
            }));
        }
        return Err(Error::invalid_input(
            "this folder holds no lapshape output: expected summary.json (lapshape batch), \
             stats.json (lapshape stats) or report.json with fit.vtk (a fit)",
        )
        .with_path(path));
    }
    if !path.is_file() {
        return Err(Error::invalid_input(
            "no such file or folder; give a fit report, a batch or a stats output folder",
        )
        .with_path(path));
    }
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let (mesh, report) = if name.ends_with(".json") {
        (mesh_of_report(path), path.to_path_buf())
    } else {
        let stem = path.file_stem().and_then(|n| n.to_str()).unwrap_or("");
        let dir = path.parent().unwrap_or(Path::new(""));
        let own = dir.join(format!("{stem}_report.json"));
        let report = if !own.is_file() && name == "fit.vtk" {
            dir.join("report.json")
        } else {
            own
        };
        (path.to_path_buf(), report)
    };
    if !report.is_file() {
        return Err(Error::invalid_input(format!(
            "the fit report {} is missing; give the report JSON that `lapshape fit` wrote",
            report.display()
        ))
        .with_path(path));
    }
    if !mesh.is_file() {
        return Err(Error::invalid_input(format!(
            "the fitted mesh {} of this report is missing; pass it with --mesh",
            mesh.display()
        ))
        .with_path(path));
    }
    Ok(Input::Fit(FitFiles { mesh, report }))
}

/// The first existing file among `path` as written (relative to the working folder) and `path`
/// relative to `bases`.
pub fn resolve(path: &str, bases: &[&Path]) -> Option<PathBuf> {
    let p = Path::new(path);
    if p.is_file() {
        return Some(p.to_path_buf());
    }
    if p.is_absolute() {
        return None;
    }
    bases.iter().map(|b| b.join(p)).find(|c| c.is_file())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_are_told_apart_by_their_files() {
        let d = tempfile::tempdir().unwrap();
        let root = d.path();
        assert!(detect(root).is_err());
        std::fs::write(root.join("a.vtk"), "x").unwrap();
        std::fs::write(root.join("a_report.json"), "{}").unwrap();
        let want = Input::Fit(FitFiles {
            mesh: root.join("a.vtk"),
            report: root.join("a_report.json"),
        });
        assert_eq!(detect(&root.join("a_report.json")).unwrap(), want);
        assert_eq!(detect(&root.join("a.vtk")).unwrap(), want);
        std::fs::create_dir(root.join("s")).unwrap();
        std::fs::write(root.join("s/report.json"), "{}").unwrap();
        assert!(detect(&root.join("s")).is_err());
        std::fs::write(root.join("s/fit.vtk"), "x").unwrap();
        assert!(matches!(detect(&root.join("s")).unwrap(), Input::Fit(_)));
        let batch_like = Input::Fit(FitFiles {
            mesh: root.join("s/fit.vtk"),
            report: root.join("s/report.json"),
        });
        assert_eq!(detect(&root.join("s/fit.vtk")).unwrap(), batch_like);
        std::fs::write(root.join("s/fit_report.json"), "{}").unwrap();
        assert_eq!(
            detect(&root.join("s/fit.vtk")).unwrap().clone(),
            Input::Fit(FitFiles {
                mesh: root.join("s/fit.vtk"),
                report: root.join("s/fit_report.json")
            })
        );
        std::fs::write(root.join("stats.json"), "{}").unwrap();
        assert_eq!(detect(root).unwrap(), Input::Stats(root.to_path_buf()));
        std::fs::write(root.join("summary.json"), "{}").unwrap();
        assert_eq!(detect(root).unwrap(), Input::Cohort(root.to_path_buf()));
    }
}
