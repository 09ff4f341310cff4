//! Integration tests of lapshape-stats, one module per step (one test binary for the crate).
mod figures_plots;
