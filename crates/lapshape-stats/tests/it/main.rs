//! Integration tests of lapshape-stats, one module per step (one test binary for the crate).

mod design;
mod fdr;
mod glm;
mod inference;
mod support;
mod tfce;
