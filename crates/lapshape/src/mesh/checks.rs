//! Mesh validity checks (filled by the mesh-core work).
