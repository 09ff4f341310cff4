//! metaimage (being written).
