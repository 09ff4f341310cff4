//! Integration tests of lapshape-stats, one module per step (one test binary for the crate).

mod calibration;
mod design;
mod fdr;
mod figures_plots;
mod glm;
mod gpa;
mod inference;
mod model_measures;
mod pca;
mod ssm_support;
mod support;
mod tfce;
