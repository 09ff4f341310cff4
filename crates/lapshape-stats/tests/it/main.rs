//! Integration tests of lapshape-stats, one module per step (one test binary for the crate).

mod gpa;
mod model_measures;
mod pca;
mod ssm_support;
