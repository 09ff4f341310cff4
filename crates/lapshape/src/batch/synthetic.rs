//! A synthetic cohort on disk, for demonstrations, tests, the throughput benchmark and the
//! workflow test: the genus-3 C2 phantom ([`crate::shapes::phantom::c2`]) as template and,
//! per subject, the phantom under a known affine map (anisotropic scale and a small rotation
//! about its centroid) voxelised ([`crate::voxelize`]) and written as gzipped NIfTI.

use std::path::{Path, PathBuf};

use glam::{DMat3, DVec3};

use crate::error::{Error, Result};
use crate::io::{image as image_io, mesh as mesh_io};
use crate::mesh::moments::volume_moments;
use crate::mesh::Mesh;
use crate::shapes::phantom::c2;
use crate::voxelize::{grid_around, voxelize};

/// The files of a synthetic cohort.
#[derive(Debug, Clone)]
pub struct SyntheticCohort {
    /// The template mesh (`template.vtk`).
    pub template: PathBuf,
    /// The manifest (`manifest.csv`: `id,image,label,group,scale_x`).
    pub manifest: PathBuf,
    /// The subject images, in manifest order.
    pub images: Vec<PathBuf>,
}

/// The affine map of subject `k`: scale (0.8 + 0.04 k, 0.9 − 0.03 k, 1 + 0.02 k) and a rotation
/// of (3 + k)° about x and (2 k − 4)° about z, applied about the template's centroid.
pub fn subject_map(k: usize) -> DMat3 {
    let k = k as f64;
    DMat3::from_rotation_z((2.0 * k - 4.0).to_radians())
        * DMat3::from_rotation_x((3.0 + k).to_radians())
        * DMat3::from_diagonal(DVec3::new(0.8 + 0.04 * k, 0.9 - 0.03 * k, 1.0 + 0.02 * k))
}

/// Write a cohort of `subjects` synthetic subjects into `dir` (created if needed): the C2
/// phantom of about `template_vertices` vertices as `template.vtk`, `sub-XX.nii.gz` masks on
/// isotropic grids of `spacing` mm, and `manifest.csv` with relative image paths, the label
/// `1`, two alternating groups and the x scale as a covariate. Deterministic.
pub fn write_phantom_cohort(
    dir: &Path,
    subjects: usize,
    template_vertices: usize,
    spacing: f64,
) -> Result<SyntheticCohort> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let template = c2(template_vertices);
    let c = volume_moments(&template)
        .ok_or_else(|| Error::invalid_mesh("the phantom has no volume"))?
        .centroid;
    let template_path = dir.join("template.vtk");
    mesh_io::write_mesh(&template_path, &template, &Default::default())?;
    let mut manifest = String::from("id,image,label,group,scale_x\n");
    let mut images = Vec::new();
    for k in 0..subjects {
        let a = subject_map(k);
        let target = Mesh::new(
            template
                .positions()
                .iter()
                .map(|&p| c + a * (p - c))
                .collect(),
            template.faces().to_vec(),
        )?;
        let grid = grid_around(&target, spacing, 3.0)?;
        let mask = voxelize(&target, grid.dims, grid.affine)?;
        let name = format!("sub-{:02}.nii.gz", k + 1);
        let path = dir.join(&name);
        image_io::write_image(&path, &mask)?;
        manifest.push_str(&format!(
            "sub-{:02},{name},1,{},{}\n",
            k + 1,
            if k % 2 == 0 { "a" } else { "b" },
            0.8 + 0.04 * k as f64
        ));
        images.push(path);
    }
    let manifest_path = dir.join("manifest.csv");
    crate::io::write_atomic(&manifest_path, |w| {
        w.write_all(manifest.as_bytes())
            .map_err(crate::io::write_err)
    })?;
    Ok(SyntheticCohort {
        template: template_path,
        manifest: manifest_path,
        images,
    })
}
