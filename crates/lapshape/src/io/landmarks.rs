//! landmarks (being written).
