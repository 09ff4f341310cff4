//! `lapshape._lapshape`: the Python extension module over the lapshape library (pyo3, abi3).
//!
//! The Python package `lapshape` (python/lapshape/__init__.py) re-exports these functions with
//! the conversions from nibabel, trimesh and pyvista objects. Every function here takes either
//! file paths (read exactly as `lapshape` on the command line reads them) or numpy arrays, copies
//! the inputs out of Python, then releases the GIL for the work (`Python::detach`). Library
//! errors become instances of `lapshape.LapshapeError` subclasses, one per
//! [`lapshape::ErrorKind`], with the library's message and `kind`/`path` attributes.
//!
//! Module order: `convert` (numpy ↔ meshes, volumes, JSON), `errors`, then the operations here.

mod convert;
mod errors;
mod ops;

use pyo3::prelude::*;

/// The extension module.
#[pymodule]
fn _lapshape(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    ops::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
