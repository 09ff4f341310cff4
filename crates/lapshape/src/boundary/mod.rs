//! Boundary search along vertex normals.
