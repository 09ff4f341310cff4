//! nifti (being written).
