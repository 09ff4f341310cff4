//! Mesh to label voxelisation.
