//! Test-only helpers for the fit tests: an analytic implicit-function voxeliser and small
//! statistics. Not a mesh voxeliser: targets here are defined by implicit functions.
#![allow(dead_code)]

use glam::{DMat4, DVec3, DVec4};
use lapshape::extract::marching_cubes::extract;
use lapshape::image::label::{select, LabelSelector};
use lapshape::mesh::checks::require_closed_manifold;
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

/// Separable Gaussian blur of a 0/1 mask with standard deviation `sigma_mm` (per-axis voxel
/// sigma from the spacing), truncated at 3σ, zero outside the grid.
fn blur(mask: &Volume<u8>, sigma_mm: f64) -> Volume<f32> {
    let dims = mask.dims();
    let sp = mask.spacing();
    let mut data: Vec<f32> = mask.data().iter().map(|&v| v as f32).collect();
    for axis in 0..3 {
        let s = sigma_mm / sp[axis];
        let r = (3.0 * s).ceil() as isize;
        let w: Vec<f32> = (-r..=r)
            .map(|d| (-(d as f64 * d as f64) / (2.0 * s * s)).exp() as f32)
            .collect();
        let total: f32 = w.iter().sum();
        let w: Vec<f32> = w.iter().map(|x| x / total).collect();
        let stride = [1, dims[0], dims[0] * dims[1]][axis];
        let mut out = vec![0f32; data.len()];
        for (idx, o) in out.iter_mut().enumerate() {
            let c = [
                idx % dims[0],
                (idx / dims[0]) % dims[1],
                idx / (dims[0] * dims[1]),
            ][axis] as isize;
            let mut acc = 0f32;
            for (k, wk) in w.iter().enumerate() {
                let cc = c + k as isize - r;
                if cc >= 0 && (cc as usize) < dims[axis] {
                    acc += wk * data[(idx as isize + (k as isize - r) * stride as isize) as usize];
                }
            }
            *o = acc;
        }
        data = out;
    }
    Volume::new(dims, data, mask.affine()).unwrap()
}

fn decimate(dense: &Mesh, target: usize) -> Mesh {
    decimate_with(dense, target, 1.0, meshopt::SimplifyOptions::Regularize)
}

/// meshoptimizer decimation to about `target` vertices, dropping unused vertices.
fn decimate_with(dense: &Mesh, target: usize, err: f32, opts: meshopt::SimplifyOptions) -> Mesh {
    let pos: Vec<[f32; 3]> = dense
        .positions()
        .iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect();
    let idx: Vec<u32> = dense.faces().iter().flatten().copied().collect();
    let adapter = meshopt::VertexDataAdapter::new(
        meshopt::utilities::typed_to_bytes(&pos),
        std::mem::size_of::<[f32; 3]>(),
        0,
    )
    .unwrap();
    let out = meshopt::simplify(&idx, &adapter, 3 * 2 * target, err, opts, None);
    let mut remap = vec![u32::MAX; dense.n_vertices()];
    let mut positions = Vec::new();
    let mut faces = Vec::new();
    for t in out.chunks_exact(3) {
        let mut f = [0u32; 3];
        for (c, &v) in f.iter_mut().zip(t) {
            if remap[v as usize] == u32::MAX {
                remap[v as usize] = positions.len() as u32;
                positions.push(dense.positions()[v as usize]);
            }
            *c = remap[v as usize];
        }
        faces.push(f);
    }
    Mesh::new(positions, faces).unwrap()
}

/// The label-20 template: blurred mask → marching cubes → decimation to ≈ 3000 vertices.
pub fn verse_template(image: &Volume<f32>) -> Mesh {
    let mask = select(image, &LabelSelector::Label(20.0));
    // σ = 1.5 mm: at σ = 1 mm the 2 mm slices leave laminae so thin that edge collapses pinch
    // them into non-manifold edges at every target count tried.
    let dense = extract(&blur(&mask, 1.5), 0.5).unwrap();
    require_closed_manifold(&dense, "marching-cubes surface").unwrap();
    // Take the first target count from 3000 up (deterministic order) whose decimation is a
    // closed manifold.
    for target in (0..12).map(|k| 3000 + 250 * k) {
        let t = decimate(&dense, target);
        if require_closed_manifold(&t, "VerSe template").is_ok() {
            return t;
        }
    }
    panic!("no manifold decimation of the label-20 surface near 3000 vertices")
}
