//! One file per subcommand: argument struct (clap) and `run`, which resolves the arguments and
//! calls the library.

pub mod batch;
pub mod demo;
pub mod eval;
pub mod experiment;
pub mod fit;
pub mod info;
pub mod phantom;
pub mod phantom_study;
pub mod report;
pub mod stats;
pub mod synth;
pub mod template;
