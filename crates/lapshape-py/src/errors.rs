//! Library errors as Python exceptions: `LapshapeError` and one subclass per
//! [`lapshape::ErrorKind`], each instance carrying `kind` (the kind's stable name, as in the
//! JSON reports), `path` (the file concerned, or None) and `message` (without the path).

use lapshape::{Error, ErrorKind};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(
    lapshape,
    LapshapeError,
    PyException,
    "Base class of every lapshape error; `kind`, `path` and `message` attributes."
);
create_exception!(
    lapshape,
    IoError,
    LapshapeError,
    "The operating system refused a read or write (missing file, permission, full disk)."
);
create_exception!(
    lapshape,
    UnsupportedFormat,
    LapshapeError,
    "The file extension names no format lapshape reads or writes."
);
create_exception!(
    lapshape,
    FormatError,
    LapshapeError,
    "The file's bytes do not follow its format."
);
create_exception!(
    lapshape,
    TooLarge,
    LapshapeError,
    "The input declares more data than it holds or than the memory cap allows."
);
create_exception!(
    lapshape,
    InvalidMesh,
    LapshapeError,
    "A mesh violates a requirement (open, non-manifold, bad face index, NaN)."
);
create_exception!(
    lapshape,
    InvalidImage,
    LapshapeError,
    "An image violates a requirement (singular affine, empty or absent label)."
);
create_exception!(
    lapshape,
    BadInput,
    LapshapeError,
    "An argument or configuration value is out of range or inconsistent."
);
create_exception!(
    lapshape,
    NumericalError,
    LapshapeError,
    "A numerical step failed (matrix not positive definite, non-finite result)."
);
create_exception!(
    lapshape,
    FitFailed,
    LapshapeError,
    "The fit ran but produced no usable result (template outside the image, diverged)."
);
create_exception!(
    lapshape,
    OutputExists,
    LapshapeError,
    "Refused to write: the output exists (pass force=True) or equals an input."
);

/// Add the exception classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("LapshapeError", py.get_type::<LapshapeError>())?;
    m.add("IoError", py.get_type::<IoError>())?;
    m.add("UnsupportedFormat", py.get_type::<UnsupportedFormat>())?;
    m.add("FormatError", py.get_type::<FormatError>())?;
    m.add("TooLarge", py.get_type::<TooLarge>())?;
    m.add("InvalidMesh", py.get_type::<InvalidMesh>())?;
    m.add("InvalidImage", py.get_type::<InvalidImage>())?;
    m.add("BadInput", py.get_type::<BadInput>())?;
    m.add("NumericalError", py.get_type::<NumericalError>())?;
    m.add("FitFailed", py.get_type::<FitFailed>())?;
    m.add("OutputExists", py.get_type::<OutputExists>())?;
    Ok(())
}

/// The Python exception of a library error: the class of its kind, the full message (with the
/// path, as the command line prints it) and the `kind`, `path`, `message` attributes.
pub fn to_py(e: Error) -> PyErr {
    let text = e.to_string();
    let err = match e.kind() {
        ErrorKind::Io => IoError::new_err(text),
        ErrorKind::UnsupportedFormat => UnsupportedFormat::new_err(text),
        ErrorKind::Format => FormatError::new_err(text),
        ErrorKind::TooLarge => TooLarge::new_err(text),
        ErrorKind::InvalidMesh => InvalidMesh::new_err(text),
        ErrorKind::InvalidImage => InvalidImage::new_err(text),
        ErrorKind::InvalidInput => BadInput::new_err(text),
        ErrorKind::Numerical => NumericalError::new_err(text),
        ErrorKind::FitFailed => FitFailed::new_err(text),
        ErrorKind::OutputExists => OutputExists::new_err(text),
        _ => LapshapeError::new_err(text),
    };
    Python::attach(|py| {
        let value = err.value(py);
        // Setting attributes on a fresh exception instance cannot fail in practice; if it did,
        // the exception still carries the message.
        let _ = value.setattr("kind", e.kind().as_str());
        let _ = value.setattr("path", e.path().map(|p| p.display().to_string()));
        let _ = value.setattr("message", e.message());
    });
    err
}

/// A `BadInput` error (kind `invalid_input`) for a wrongly typed or shaped Python argument.
pub fn bad_input(message: impl Into<String>) -> PyErr {
    to_py(Error::invalid_input(message))
}

/// Map a library result.
pub trait IntoPy<T> {
    /// The value, or the error as a Python exception.
    fn py_err(self) -> PyResult<T>;
}

impl<T> IntoPy<T> for lapshape::Result<T> {
    fn py_err(self) -> PyResult<T> {
        self.map_err(to_py)
    }
}
