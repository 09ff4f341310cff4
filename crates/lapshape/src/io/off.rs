//! off (being written).
