//! Faces against the target: faces whose outer side lies in the object and whose inner side
//! lies outside it, read from the mask itself.
//!
//! A face's orientation can be judged against two references.
//! [`crate::mesh::quality::flipped_faces`] compares it with the template's: a face that turned
//! by more than 90° is flipped, whether the target turned there too or the mesh folded. This
//! measure compares it with the target: at the face's centre c, with its unit normal n (by its
//! winding, outward on a closed mesh wound outward) and the smallest voxel spacing h, the
//! trilinear mask values
//!
//! ```text
//! f₊ = f(c + h n),   f₋ = f(c − h n)
//! ```
//!
//! tell the two sides apart. The face lies on the boundary when they differ by at least one
//! half (|f₋ − f₊| ≥ ½: one side in the object, the other out, within a voxel of it); of
//! those, it faces against the target when its outer side is the object's (f₊ − f₋ ≥ ½). A
//! face away from the boundary (both samples on one side) is neither. On a mesh that follows
//! the target, every boundary face has the object on its inner side; a face against the target
//! is surface laid wrong side out on the object — across a gap between two parts of the object
//! with the object on its outer side, or a fold's reversed layer lying on the boundary. One
//! voxel either side keeps both samples within the band the fitted surface sits in, and on the
//! object's side of a part two voxels thin.

use serde::Serialize;

use crate::boundary::MaskField;
use crate::image::Volume;
use crate::mesh::Mesh;

/// Where one face lies against the target ([`face_side_of_each`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// Not on the boundary: both samples on one side of it, or a face of zero area.
    Off,
    /// On the boundary with the object on its inner side.
    Outward,
    /// On the boundary with the object on its outer side.
    Against,
}

/// The faces' sides against the target mask ([`face_sides`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct FaceSides {
    /// Faces on the boundary: one voxel either side of the face centre, one sample is in the
    /// object and the other out (trilinear values differing by at least ½).
    pub on_boundary: usize,
    /// Of those, faces whose outer side (along their normal) is the object's.
    pub against_target: usize,
}

/// The [`Side`] of every face of `mesh` against the foreground of `mask` (module docs).
pub fn face_side_of_each(mesh: &Mesh, mask: &Volume<u8>) -> Vec<Side> {
    let field = MaskField::new(mask);
    let h = mask.spacing().min_element();
    mesh.face_normals()
        .into_iter()
        .enumerate()
        .map(|(f, n)| {
            if n == glam::DVec3::ZERO {
                return Side::Off;
            }
            let [a, b, c] = mesh.triangle(f);
            let centre = (a + b + c) / 3.0;
            let outer = field.value(centre + n * h);
            let inner = field.value(centre - n * h);
            if outer - inner >= 0.5 {
                Side::Against
            } else if inner - outer >= 0.5 {
                Side::Outward
            } else {
                Side::Off
            }
        })
        .collect()
}

/// The counts of [`face_side_of_each`].
pub fn face_sides(mesh: &Mesh, mask: &Volume<u8>) -> FaceSides {
    let sides = face_side_of_each(mesh, mask);
    let against_target = sides.iter().filter(|&&s| s == Side::Against).count();
    FaceSides {
        on_boundary: against_target + sides.iter().filter(|&&s| s == Side::Outward).count(),
        against_target,
    }
}

#[cfg(test)]
mod tests {
    use glam::{DMat4, DVec3};

    use super::*;
    use crate::shapes::{icosphere, torus};
    use crate::voxelize::{grid_around, voxelize};

    fn reversed(mesh: &Mesh) -> Mesh {
        let faces = mesh.faces().iter().map(|&[a, b, c]| [a, c, b]).collect();
        Mesh::new(mesh.positions().to_vec(), faces).unwrap()
    }

    fn mask_of(mesh: &Mesh, spacing: f64) -> Volume<u8> {
        let g = grid_around(mesh, spacing, 3.0 * spacing).unwrap();
        voxelize(mesh, g.dims, g.affine).unwrap()
    }

    #[test]
    fn a_surface_on_its_own_mask_faces_out_and_wound_backwards_faces_in() {
        for mesh in [
            icosphere(4, 10.0, DVec3::new(1.0, 2.0, 3.0)),
            torus(12.0, 4.0, 64, 24, DVec3::ZERO),
        ] {
            let mask = mask_of(&mesh, 0.5);
            let s = face_sides(&mesh, &mask);
            // Every face lies within the voxel band of its own voxelisation.
            assert!(
                s.on_boundary as f64 >= 0.98 * mesh.n_faces() as f64,
                "{s:?}"
            );
            assert_eq!(s.against_target, 0, "{s:?}");
            // The same surface wound the other way: every boundary face faces into the object.
            let r = face_sides(&reversed(&mesh), &mask);
            assert_eq!(r.on_boundary, s.on_boundary);
            assert_eq!(r.against_target, r.on_boundary);
        }
    }

    #[test]
    fn a_genus_3_surface_off_its_mask_by_a_fraction_of_a_voxel_and_a_plate_two_voxels_thin() {
        // Shapes unlike a sphere: the C2 phantom (genus 3, thin arches) on 0.5 mm voxels, and
        // its surface moved off the mask as a fit's is — grown and shrunk by 1 % about its
        // centroid (up to about 0.25 mm, half a voxel) — faces out everywhere it is on the
        // boundary, and wound backwards faces in on exactly those faces.
        let c2 = crate::shapes::phantom::c2(6000);
        let mask = mask_of(&c2, 0.5);
        let n = c2.n_vertices() as f64;
        let centre = c2.positions().iter().fold(DVec3::ZERO, |a, &p| a + p) / n;
        for scale in [0.99, 1.0, 1.01] {
            let moved: Vec<DVec3> = c2
                .positions()
                .iter()
                .map(|&p| centre + (p - centre) * scale)
                .collect();
            let m = Mesh::new(moved, c2.faces().to_vec()).unwrap();
            let s = face_sides(&m, &mask);
            assert!(
                s.on_boundary as f64 >= 0.9 * m.n_faces() as f64,
                "{scale}: {s:?}"
            );
            assert_eq!(s.against_target, 0, "{scale}: {s:?}");
            let r = face_sides(&reversed(&m), &mask);
            assert_eq!(
                (r.on_boundary, r.against_target),
                (s.on_boundary, s.on_boundary)
            );
        }
        // A plate 1 mm thin on 0.5 mm voxels (two voxels across): its large faces' inner
        // samples, one voxel deep, are still in the object.
        let plate = crate::shapes::cuboid(20.0, 16.0, 1.0, DVec3::new(0.1, 0.2, 0.0));
        let mask = mask_of(&plate, 0.5);
        let s = face_sides(&plate, &mask);
        assert_eq!(s.against_target, 0, "{s:?}");
        // The two large sides (four triangles) are on the boundary.
        assert!(s.on_boundary >= 4, "{s:?}");
        let r = face_sides(&reversed(&plate), &mask);
        assert_eq!(
            (r.on_boundary, r.against_target),
            (s.on_boundary, s.on_boundary)
        );
    }

    #[test]
    fn faces_away_from_the_object_are_on_neither_side() {
        let mesh = icosphere(3, 10.0, DVec3::ZERO);
        let mask = mask_of(&mesh, 0.5);
        // Shrunk to half its radius the sphere lies inside the object, far from its boundary;
        // grown by half it lies outside: no face is on the boundary either way.
        for scale in [0.5, 1.5] {
            let moved: Vec<DVec3> = mesh.positions().iter().map(|&p| p * scale).collect();
            let m = Mesh::new(moved, mesh.faces().to_vec()).unwrap();
            assert_eq!(
                face_sides(&m, &mask),
                FaceSides {
                    on_boundary: 0,
                    against_target: 0
                }
            );
        }
    }

    #[test]
    fn a_cap_wound_backwards_faces_in_on_anisotropic_oblique_voxels() {
        // A sphere on voxels of 0.4 × 0.4 × 1.2 mm turned by 30° about x: the samples are one
        // smallest spacing (0.4 mm) either side, in world coordinates.
        let mesh = icosphere(4, 10.0, DVec3::ZERO);
        let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let rot = DMat4::from_cols_array_2d(&[
            [1.0, 0.0, 0.0, 0.0],
            [0.0, c, s, 0.0],
            [0.0, -s, c, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]);
        // The grid's centre (16, 16, 24) mm in its own frame at the world's origin.
        let affine = rot
            * DMat4::from_translation(-DVec3::new(16.0, 16.0, 24.0))
            * DMat4::from_scale(DVec3::new(0.4, 0.4, 1.2));
        let mask = voxelize(&mesh, [80, 80, 40], affine).unwrap();
        // The grid holds the sphere: its voxels' volume against the ball's.
        let set = mask.data().iter().filter(|&&v| v > 0).count() as f64 * mask.voxel_volume();
        let ball = 4.0 / 3.0 * std::f64::consts::PI * 1000.0;
        assert!((set / ball - 1.0).abs() < 0.05, "{set} against {ball}");
        let before = face_side_of_each(&mesh, &mask);
        assert!(!before.contains(&Side::Against));
        // The faces of the upper cap (centre z > 8 mm) wound backwards.
        let p = mesh.positions();
        let faces: Vec<[u32; 3]> = mesh
            .faces()
            .iter()
            .map(|&[a, b, c]| {
                let z = (p[a as usize].z + p[b as usize].z + p[c as usize].z) / 3.0;
                if z > 8.0 {
                    [a, c, b]
                } else {
                    [a, b, c]
                }
            })
            .collect();
        let turned_mesh = Mesh::new(p.to_vec(), faces.clone()).unwrap();
        let after = face_side_of_each(&turned_mesh, &mask);
        // Exactly the cap's faces on the boundary turn against the target; every other face
        // keeps its side.
        let mut cap = 0;
        let mut cap_on_boundary = 0;
        for f in 0..faces.len() {
            let turned = faces[f] != mesh.faces()[f];
            let want = match (before[f], turned) {
                (Side::Outward, true) => Side::Against,
                (side, _) => side,
            };
            assert_eq!(after[f], want, "face {f}");
            cap += turned as usize;
            cap_on_boundary += (turned && before[f] == Side::Outward) as usize;
        }
        // Most of the cap lies on the boundary even across the 1.2 mm voxels.
        assert!(cap > 100, "{cap}");
        assert!(
            cap_on_boundary as f64 >= 0.8 * cap as f64,
            "{cap_on_boundary} of {cap}"
        );
        assert_eq!(
            face_sides(&turned_mesh, &mask).against_target,
            cap_on_boundary
        );
    }
}
