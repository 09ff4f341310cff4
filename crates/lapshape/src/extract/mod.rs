//! Label → surface extraction.

pub mod marching_cubes;
