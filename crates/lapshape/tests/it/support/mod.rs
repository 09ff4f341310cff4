//! Test-only helpers for the fit tests: an analytic implicit-function voxeliser and small
//! statistics. Not a mesh voxeliser: targets here are defined by implicit functions.
#![allow(dead_code)]

pub mod cohorts;
pub mod geom;
pub mod mesh;
pub mod results;

use glam::{DMat4, DVec3, DVec4};
use lapshape::image::label::LabelSelector;
use lapshape::mesh::checks::require_closed_manifold;
use lapshape::template::{build_template, TemplateOptions};
use lapshape::{Mesh, Volume};

/// The VerSe verse004 vertebra label image shipped with the repository.
pub const VERSE_SEG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../data/verse004-thoracolumbar/sub-verse004_seg-vert_msk.nii.gz"
);

/// Voxelise the implicit solid `inside(p)` over the box [lo, hi] (padded by 3 voxels) at
/// isotropic spacing `h`; a voxel is set when its centre is inside.
pub fn implicit_mask(lo: DVec3, hi: DVec3, h: f64, inside: impl Fn(DVec3) -> bool) -> Volume<u8> {
    let lo = lo - DVec3::splat(3.0 * h);
    let hi = hi + DVec3::splat(3.0 * h);
    let dims = ((hi - lo) / h).ceil();
    let dims = [
        dims.x as usize + 1,
        dims.y as usize + 1,
        dims.z as usize + 1,
    ];
    let aff = DMat4::from_cols(
        DVec4::new(h, 0.0, 0.0, 0.0),
        DVec4::new(0.0, h, 0.0, 0.0),
        DVec4::new(0.0, 0.0, h, 0.0),
        lo.extend(1.0),
    );
    let mut data = vec![0u8; dims[0] * dims[1] * dims[2]];
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                let p = aff.transform_point3(DVec3::new(i as f64, j as f64, k as f64));
                if inside(p) {
                    data[i + dims[0] * (j + dims[1] * k)] = 1;
                }
            }
        }
    }
    Volume::new(dims, data, aff).unwrap()
}

/// Per-axis standard deviation of the vertex coordinates.
pub fn coord_sd(m: &Mesh) -> DVec3 {
    let n = m.n_vertices() as f64;
    let c = m.positions().iter().fold(DVec3::ZERO, |a, p| a + *p) / n;
    let v = m
        .positions()
        .iter()
        .fold(DVec3::ZERO, |a, p| a + (*p - c) * (*p - c))
        / n;
    DVec3::new(v.x.sqrt(), v.y.sqrt(), v.z.sqrt())
}

/// Mean edge length.
pub fn mean_edge(m: &Mesh) -> f64 {
    let e = m.edge_lengths();
    e.iter().sum::<f64>() / e.len() as f64
}

/// The label-20 (L1) template of the shipped VerSe scan, made as `lapshape template --label 20
/// --vertices 3000` makes it: Gaussian smoothing of the mask (σ raised until the surface has
/// the vertebra's genus 1), marching cubes, decimation and isotropic remeshing.
pub fn verse_template(image: &Volume<f32>) -> Mesh {
    let opts = TemplateOptions {
        target_vertices: 3000,
        expected_genus: Some(1),
        ..TemplateOptions::default()
    };
    let t = build_template(image, &LabelSelector::Label(20.0), &opts).unwrap();
    require_closed_manifold(&t.mesh, "VerSe template").unwrap();
    assert_eq!(t.report.genus, 1);
    t.mesh
}

/// `template` under the linear map `a` about its volume centroid (Table 1's construction).
pub fn transformed(template: &Mesh, a: glam::DMat3) -> Mesh {
    let c = lapshape::mesh::moments::volume_moments(template)
        .unwrap()
        .centroid;
    Mesh::new(
        template
            .positions()
            .iter()
            .map(|&p| c + a * (p - c))
            .collect(),
        template.faces().to_vec(),
    )
    .unwrap()
}

/// Mean distance between corresponding vertices of two meshes with the same vertex order, mm.
pub fn mean_vertex_distance(a: &Mesh, b: &Mesh) -> f64 {
    a.positions()
        .iter()
        .zip(b.positions())
        .map(|(p, q)| (*p - *q).length())
        .sum::<f64>()
        / a.n_vertices() as f64
}
