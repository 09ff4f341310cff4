//! Exit codes, documented in the README.
//!
//! | code | meaning |
//! |---|---|
//! | 0 | success |
//! | 1 | an operating-system failure other than a missing or unreadable path (full disk, …), or an unexpected failure |
//! | 2 | bad input: usage, a missing or unreadable input file or output folder, a malformed file, an invalid mesh or image, a refused output (exists without `--force`, or equals an input) |
//! | 3 | the fit ran but failed (numerical failure, template outside the image) |
//! | 4 | a batch finished with some subjects failed |
//!
//! A fit that reaches the iteration cap without converging is not a failure: it exits 0 with a
//! warning (and `flag_not_converged` in a batch summary).

use lapshape::ErrorKind;

/// Success.
#[allow(dead_code)]
pub const OK: i32 = 0;
/// I/O or unexpected failure.
pub const IO: i32 = 1;
/// Bad input.
pub const BAD_INPUT: i32 = 2;
/// The fit failed.
pub const FIT_FAILED: i32 = 3;
/// A batch partially failed.
#[allow(dead_code)]
pub const PARTIAL: i32 = 4;

/// The exit code for an error: the first `lapshape::Error` in the chain decides.
pub fn code_for(err: &anyhow::Error) -> i32 {
    for cause in err.chain() {
        if let Some(e) = cause.downcast_ref::<lapshape::Error>() {
            return match e.kind() {
                // A missing or unreadable input, or an output folder that does not exist, is
                // the caller's to fix; other operating-system failures (full disk, …) are not.
                ErrorKind::Io => match e.io_kind() {
                    Some(
                        std::io::ErrorKind::NotFound
                        | std::io::ErrorKind::PermissionDenied
                        | std::io::ErrorKind::IsADirectory
                        | std::io::ErrorKind::NotADirectory
                        | std::io::ErrorKind::AlreadyExists
                        | std::io::ErrorKind::InvalidFilename,
                    ) => BAD_INPUT,
                    _ => IO,
                },
                ErrorKind::Numerical | ErrorKind::FitFailed => FIT_FAILED,
                _ => BAD_INPUT,
            };
        }
    }
    IO
}
