//! The report crate's integration tests, one test binary: `pages` (page generation from real
//! fit, cohort and statistics outputs).

mod pages;
