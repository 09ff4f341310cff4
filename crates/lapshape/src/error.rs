//! Typed errors of the library.
//!
//! Every error carries an [`ErrorKind`] that callers (the CLI, the batch runner) can match on, a
//! message that says what is wrong and what to do, and — where a file is involved — its path.

use std::fmt;
use std::path::{Path, PathBuf};

/// What went wrong, in categories a caller can act on.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// The operating system refused a read or write (missing file, permission, full disk).
    Io,
    /// The file extension names no format lapshape reads or writes. Use one of the listed extensions.
    UnsupportedFormat,
    /// The file's bytes do not follow its format (bad magic, truncated, inconsistent header).
    Format,
    /// The file declares more data than it holds or than the memory cap allows.
    TooLarge,
    /// A mesh violates a requirement of the operation (open, non-manifold, bad face index, NaN).
    InvalidMesh,
    /// An image violates a requirement (singular affine, empty or absent label, zero spacing).
    InvalidImage,
    /// An argument or configuration value is out of range or inconsistent.
    InvalidInput,
    /// A numerical step failed (matrix not positive definite, non-finite result).
    Numerical,
    /// The fit ran but did not produce a usable result (template outside the image, diverged).
    FitFailed,
    /// Refused to write: the output exists (use `--force`) or equals an input.
    OutputExists,
}

impl ErrorKind {
    /// A short stable name, used in JSON reports and batch summaries.
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorKind::Io => "io",
            ErrorKind::UnsupportedFormat => "unsupported_format",
            ErrorKind::Format => "format",
            ErrorKind::TooLarge => "too_large",
            ErrorKind::InvalidMesh => "invalid_mesh",
            ErrorKind::InvalidImage => "invalid_image",
            ErrorKind::InvalidInput => "invalid_input",
            ErrorKind::Numerical => "numerical",
            ErrorKind::FitFailed => "fit_failed",
            ErrorKind::OutputExists => "output_exists",
        }
    }
}

/// The library's error: a kind, a message and, where a file is involved, its path.
#[derive(Debug)]
pub struct Error {
    kind: ErrorKind,
    path: Option<PathBuf>,
    message: String,
    /// The operating system's error kind, for [`ErrorKind::Io`] errors made from one.
    io_kind: Option<std::io::ErrorKind>,
}

/// Result with the library's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// A new error of `kind` with a human-readable `message`.
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        Error {
            kind,
            path: None,
            message: message.into(),
            io_kind: None,
        }
    }

    /// Shorthand for [`ErrorKind::Format`].
    pub fn format(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Format, message)
    }

    /// Shorthand for [`ErrorKind::InvalidInput`].
    pub fn invalid_input(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::InvalidInput, message)
    }

    /// Shorthand for [`ErrorKind::InvalidMesh`].
    pub fn invalid_mesh(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::InvalidMesh, message)
    }

    /// Shorthand for [`ErrorKind::InvalidImage`].
    pub fn invalid_image(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::InvalidImage, message)
    }

    /// An I/O error on `path`.
    pub fn io(path: impl AsRef<Path>, err: std::io::Error) -> Self {
        Error::from_io(err).with_path(path)
    }

    /// An I/O error without a path. The message is the operating system's, said once (the
    /// error has no separate source, so a printed cause chain does not repeat it).
    pub fn from_io(err: std::io::Error) -> Self {
        let text = err.to_string();
        // "No such file or directory (os error 2)" → "No such file or directory".
        let message = match text.rfind(" (os error ") {
            Some(i) if text.ends_with(')') => text[..i].to_string(),
            _ => text,
        };
        Error {
            kind: ErrorKind::Io,
            path: None,
            message,
            io_kind: Some(err.kind()),
        }
    }

    /// Attach the file this error is about (keeps an already attached path).
    pub fn with_path(mut self, path: impl AsRef<Path>) -> Self {
        if self.path.is_none() {
            self.path = Some(path.as_ref().to_path_buf());
        }
        self
    }

    /// The same error about `path` instead of the file it names (a file written under a
    /// temporary name reported under its final one).
    pub fn with_path_replaced(mut self, path: impl AsRef<Path>) -> Self {
        self.path = Some(path.as_ref().to_path_buf());
        self
    }

    /// The same error with `what: ` before its message (what was being done when it happened).
    pub fn prefixed(mut self, what: impl fmt::Display) -> Self {
        self.message = format!("{what}: {}", self.message);
        self
    }

    /// The category of this error.
    pub fn kind(&self) -> ErrorKind {
        self.kind
    }

    /// The file this error is about, if any.
    pub fn path(&self) -> Option<&Path> {
        self.path.as_deref()
    }

    /// The message without the path.
    pub fn message(&self) -> &str {
        &self.message
    }

    /// The operating system's error kind behind an [`ErrorKind::Io`] error (missing file,
    /// permission denied, …), if it came from one.
    pub fn io_kind(&self) -> Option<std::io::ErrorKind> {
        self.io_kind
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.path {
            Some(p) => write!(f, "{}: {}", p.display(), self.message),
            None => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for Error {}

/// Extension to attach a path to any `Result<_, Error>`.
pub trait ResultExt<T> {
    /// Attach `path` to the error, if any.
    fn at(self, path: impl AsRef<Path>) -> Result<T>;
}

impl<T> ResultExt<T> for Result<T> {
    fn at(self, path: impl AsRef<Path>) -> Result<T> {
        self.map_err(|e| e.with_path(path))
    }
}
