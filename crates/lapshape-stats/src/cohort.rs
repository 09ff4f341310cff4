//! The meshes of a study: every subject's mesh in one vertex order, read and checked.
//!
//! Three sources:
//! - a `lapshape batch` output folder (it holds `summary.csv`): the subjects with status `ok`,
//!   `<id>/fit.vtk` each; failed subjects are listed as excluded, and the summary's `group` and
//!   covariate columns are the default variables;
//! - any folder of mesh files (`.vtk`, `.ply`, `.obj`, `.stl`, `.off`): one subject per file, the
//!   id being the file name without its extension, in name order;
//! - a manifest CSV with columns `id,mesh` (paths relative to the manifest's folder).
//!
//! Every mesh must have the same vertex count and the same faces as the first one (the
//! template's vertex order); the first that does not is named in the error.

use std::path::{Path, PathBuf};

use glam::DVec3;
use rayon::prelude::*;

use lapshape::batch::{MESH_FILE, SUMMARY_CSV};
use lapshape::error::{Error, Result};
use lapshape::io::mesh as mesh_io;
use lapshape::io::MeshFormat;

use crate::design::Variables;

/// The corresponded meshes of a study.
#[derive(Debug, Clone)]
pub struct Cohort {
    /// Subject ids, in input order.
    pub ids: Vec<String>,
    /// The mesh file of each subject.
    pub paths: Vec<PathBuf>,
    /// The shared faces.
    pub faces: Vec<[u32; 3]>,
    /// Each subject's vertex positions.
    pub shapes: Vec<Vec<DVec3>>,
    /// Subjects of the input left out, with the reason (a failed batch subject).
    pub excluded: Vec<(String, String)>,
    /// Variables the input carries (a batch summary's `group` and covariates), if any.
    pub variables: Option<Variables>,
}

impl Cohort {
    /// Read a batch output folder or a folder of mesh files.
    pub fn from_dir(dir: &Path) -> Result<Self> {
        if !dir.is_dir() {
            return Err(Error::invalid_input(format!(
                "--meshes {}: not a folder (give a `lapshape batch` output folder or a folder of mesh files)",
                dir.display()
            )));
        }
        let summary = dir.join(SUMMARY_CSV);
        if summary.is_file() {
            return Self::from_batch(dir, &summary);
        }
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| Error::io(dir, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file() && MeshFormat::from_path(p).is_ok())
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(Error::invalid_input(format!(
                "--meshes {}: the folder holds neither a batch summary ({SUMMARY_CSV}) nor mesh files (.vtk, .ply, .obj, .stl, .off)",
                dir.display()
            )));
        }
        let ids = files
            .iter()
            .map(|p| {
                let name = p.file_name().unwrap_or_default().to_string_lossy();
                name.split('.').next().unwrap_or("").to_string()
            })
            .collect();
        Self::read(ids, files, Vec::new(), None)
    }

    /// Read a manifest with columns `id,mesh`.
    pub fn from_manifest(path: &Path) -> Result<Self> {
        let bytes = lapshape::io::read_file(path)?;
        let base = path.parent().unwrap_or(Path::new("."));
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(bytes.as_slice());
        let headers = reader
            .headers()
            .map_err(|e| Error::format(format!("the header row: {e}")).with_path(path))?
            .clone();
        let col = |name: &str| {
            headers
                .iter()
                .position(|h| h.eq_ignore_ascii_case(name))
                .ok_or_else(|| {
                    Error::format(format!(
                        "the manifest has no `{name}` column (it needs `id,mesh`)"
                    ))
                    .with_path(path)
                })
        };
        let (ic, mc) = (col("id")?, col("mesh")?);
        let (mut ids, mut files) = (Vec::new(), Vec::new());
        for (row, rec) in reader.records().enumerate() {
            let rec =
                rec.map_err(|e| Error::format(format!("row {}: {e}", row + 2)).with_path(path))?;
            let (id, mesh) = (rec.get(ic).unwrap_or(""), rec.get(mc).unwrap_or(""));
            if id.is_empty() || mesh.is_empty() {
                return Err(
                    Error::format(format!("row {}: empty id or mesh path", row + 2))
                        .with_path(path),
                );
            }
            ids.push(id.to_string());
            files.push(base.join(mesh));
        }
        Self::read(ids, files, Vec::new(), None)
    }

    fn from_batch(dir: &Path, summary: &Path) -> Result<Self> {
        let table = Variables::read(summary)?;
        let status = table
            .columns
            .iter()
            .find(|(n, _)| n == "status")
            .map(|(_, v)| v.clone())
            .ok_or_else(|| {
                Error::format("the batch summary has no `status` column").with_path(summary)
            })?;
        let error = table
            .columns
            .iter()
            .find(|(n, _)| n == "error")
            .map(|(_, v)| v.clone());
        let (mut ids, mut files, mut excluded) = (Vec::new(), Vec::new(), Vec::new());
        for (i, id) in table.ids.iter().enumerate() {
            if status[i] == "ok" {
                ids.push(id.clone());
                files.push(dir.join(id).join(MESH_FILE));
            } else {
                let why = error
                    .as_ref()
                    .map(|e| e[i].clone())
                    .filter(|e| !e.is_empty())
                    .unwrap_or_else(|| format!("status {}", status[i]));
                excluded.push((id.clone(), why));
            }
        }
        // The summary's own columns end at `error`; `group` and what follows are the manifest's.
        let header = lapshape::batch::summary::csv_header();
        let variables = Variables {
            ids: table.ids.clone(),
            columns: table
                .columns
                .iter()
                .filter(|(n, _)| n == "group" || !header.iter().any(|h| h == n))
                .filter(|(_, v)| v.iter().any(|x| !x.is_empty()))
                .cloned()
                .collect(),
        };
        Self::read(ids, files, excluded, Some(variables))
    }

    fn read(
        ids: Vec<String>,
        paths: Vec<PathBuf>,
        excluded: Vec<(String, String)>,
        variables: Option<Variables>,
    ) -> Result<Self> {
        for (i, id) in ids.iter().enumerate() {
            if ids[..i].contains(id) {
                return Err(Error::invalid_input(format!(
                    "subject `{id}` is listed twice"
                )));
            }
        }
        if ids.len() < 3 {
            return Err(Error::invalid_input(format!(
                "a study needs at least 3 meshes, got {}",
                ids.len()
            )));
        }
        let meshes: Vec<lapshape::mesh::Mesh> = paths
            .par_iter()
            .map(|p| mesh_io::read_mesh(p))
            .collect::<Result<_>>()?;
        let faces = meshes[0].faces().to_vec();
        let nv = meshes[0].n_vertices();
        for (m, p) in meshes.iter().zip(&paths).skip(1) {
            if m.n_vertices() != nv || m.faces() != faces.as_slice() {
                return Err(Error::invalid_input(format!(
                    "{} is not in the vertex order of {} ({} vertices and {} faces vs {} and {}, or other faces): every mesh must come from the same template",
                    p.display(),
                    paths[0].display(),
                    m.n_vertices(),
                    m.n_faces(),
                    nv,
                    faces.len()
                ))
                .with_path(p));
            }
        }
        Ok(Cohort {
            ids,
            paths,
            faces,
            shapes: meshes.into_iter().map(|m| m.into_positions()).collect(),
            excluded,
            variables,
        })
    }

    /// Number of subjects.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// Whether there is no subject.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }
}
