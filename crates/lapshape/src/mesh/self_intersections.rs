//! Self-intersecting triangle pairs (being written).
