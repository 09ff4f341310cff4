//! The per-vertex responses of aligned shapes: each subject's displacement from the mean shape,
//! as the signed distance along the mean's outward vertex normal (mm) and as the 3-D vector (mm).
//!
//! d_iv = (x_iv − x̄_v) · n̄_v, where n̄_v is the area-weighted vertex normal of the mean shape
//! (positive = outward for an outward-oriented template); u_iv = x_iv − x̄_v.

use faer::Mat;
use glam::DVec3;

use crate::glm::Response;
use crate::inference::Responses;

/// The normal and vector responses of `aligned` shapes about `mean`, and the mean's unit normals.
pub fn displacements(
    aligned: &[Vec<DVec3>],
    mean: &[DVec3],
    faces: &[[u32; 3]],
) -> (Responses, Responses, Vec<DVec3>) {
    let normals = lapshape::mesh::vertex_normals_of(faces, mean);
    let (n, nv) = (aligned.len(), mean.len());
    let normal = Mat::from_fn(n, nv, |i, v| (aligned[i][v] - mean[v]).dot(normals[v]));
    let vector = Mat::from_fn(n, 3 * nv, |i, c| {
        let v = c / 3;
        (aligned[i][v] - mean[v])[c % 3]
    });
    (
        Responses {
            response: Response::Normal,
            data: normal,
        },
        Responses {
            response: Response::Vector,
            data: vector,
        },
        normals,
    )
}
