//! Marching cubes (being written).
