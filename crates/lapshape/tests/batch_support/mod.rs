//! Shared helpers of the batch tests: a VerSe vertebra template (label 20 of verse004: light
//! Gaussian blur σ = 1.5 mm → marching cubes at ½ → meshoptimizer decimation to ≈ 3000
//! vertices, the construction of `fit_verse.rs`).
#![allow(dead_code)]

use lapshape::extract::marching_cubes::extract;
use lapshape::image::label::{select, LabelSelector};
use lapshape::mesh::checks::require_closed_manifold;
use lapshape::{Mesh, Volume};

/// The VerSe segmentation shipped in the repository.
pub const SEG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../data/verse004-thoracolumbar/sub-verse004_seg-vert_msk.nii.gz"
);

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
