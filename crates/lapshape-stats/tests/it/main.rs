//! Integration tests of lapshape-stats, one module per step (one test binary for the crate).

mod fdr;
mod tfce;
mod design;
mod glm;
mod support;
