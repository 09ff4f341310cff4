//! The command-line tool's integration tests, one test binary (one link instead of one per
//! file). Each module is one former test file: `cli` per command, `batch_*`, `template_cli`,
//! `qc_cli`, `outputs_cli`, `robust_*`, and the docs' commands and numbers (`docs_*`). Run one
//! module with `cargo test -p lapshape-cli --test it MODULE`.

/// The library's test builders (the VerSe template), shared with its integration tests.
#[path = "../../../lapshape/tests/it/support/mod.rs"]
#[allow(unused_imports)]
mod lib_support;

mod batch_cli;
mod batch_verse;
mod cli;
mod docs_commands;
mod docs_numbers;
mod outputs_cli;
mod qc_cli;
mod report_cli;
mod robust_cli;
mod robust_params;
mod stats_cli;
mod template_cli;
