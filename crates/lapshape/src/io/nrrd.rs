//! nrrd (being written).
