//! Edge-length and point-distribution statistics (filled by the mesh-core work).
