//! # lapshape
//!
//! Fits a template triangle mesh to segmented organs in 3D images so that every result is in
//! point correspondence with the template, by the Laplacian deformation framework with the
//! progressive weighting scheme of Kim & Park, "Organ Shape Modeling Based on the Laplacian
//! Deformation Framework for Surface-Based Morphometry Studies", JCSE 6(3), 2012,
//! doi:10.5626/JCSE.2012.6.3.219.
//!
//! The pipeline, one module per stage (see ARCHITECTURE.md):
//!
//! | stage | module |
//! |---|---|
//! | read images and meshes | [`io`] |
//! | images, labels, orientation | [`image`] |
//! | meshes, topology, checks, moments | [`mesh`] |
//! | generated shapes (sphere, torus, genus-3 phantom) | [`shapes`] |
//! | label → surface (marching cubes) | [`extract`] |
//! | mesh → label (voxelisation) | [`voxelize`] |
//! | placement by moments (II.A) | [`align`] |
//! | Laplacian operator (Eq. 1) | [`laplacian`] |
//! | boundary search along normals | [`boundary`] |
//! | segment–mesh intersection guard | [`intersect`] |
//! | progressive weighting schedule (Eq. 4–5) | [`schedule`] |
//! | the fit loop and its solver (Eq. 2–3) | [`fit`] |
//! | evaluation (Eq. 6–7) | [`eval`] |
//! | valid ranges of parameters, memory checks | [`params`] |
#![warn(missing_docs)]

pub mod align;
pub mod batch;
pub mod boundary;
pub mod error;
pub mod eval;
pub mod extract;
pub mod fit;
pub mod image;
pub mod intersect;
pub mod io;
pub mod laplacian;
pub mod mesh;
pub mod params;
pub mod schedule;
pub mod shapes;
pub mod synth;
pub mod template;
pub mod voxelize;

pub use error::{Error, ErrorKind, Result, ResultExt};
pub use glam;
pub use image::Volume;
pub use mesh::Mesh;
