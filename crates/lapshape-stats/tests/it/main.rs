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
/// The writer of docs/results/ files, shared with the core library's tests.
#[path = "../../../lapshape/tests/it/support/results.rs"]
mod results;
mod ssm_support;
mod support;
mod tfce;
