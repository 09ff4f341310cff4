//! obj (being written).
