//! numpy arrays ↔ the library's meshes and volumes, JSON values ↔ Python objects.
//!
//! Every array is read through an `ndarray` view, so any memory layout is accepted (C or
//! Fortran order, strided views); dtypes outside the listed ones are refused with `BadInput`
//! naming the dtype. Volumes are indexed `data[i, j, k]` (the nibabel convention: axis 0 is the
//! affine's first voxel axis), and copied in the library's order (i fastest).

use lapshape::glam::{DMat4, DVec3, DVec4};
use lapshape::image::label::{empty_selection, LabelSelector, ValueTally};
use lapshape::{Mesh, Volume};
use numpy::ndarray::{Array2, Array3, ShapeBuilder};
use numpy::{
    IntoPyArray, PyArrayDyn, PyArrayMethods, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

use crate::errors::{bad_input, IntoPy};

/// The dtype and shape of a numpy array, for messages.
fn describe(obj: &Bound<'_, PyAny>) -> String {
    match obj.cast::<PyUntypedArray>() {
        Ok(a) => format!("dtype {} and shape {:?}", a.dtype(), a.shape()),
        Err(_) => format!(
            "a {}",
            obj.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_default()
        ),
    }
}

/// Vertex positions from an (n, 3) float32 or float64 array.
pub fn positions(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<DVec3>> {
    fn rows<T: Copy + Into<f64>>(a: numpy::ndarray::ArrayView2<'_, T>) -> Vec<DVec3> {
        a.rows()
            .into_iter()
            .map(|r| DVec3::new(r[0].into(), r[1].into(), r[2].into()))
            .collect()
    }
    let out = if let Ok(a) = obj.extract::<PyReadonlyArray2<'_, f64>>() {
        check_cols(a.shape(), 3, what)?;
        rows(a.as_array())
    } else if let Ok(a) = obj.extract::<PyReadonlyArray2<'_, f32>>() {
        check_cols(a.shape(), 3, what)?;
        rows(a.as_array())
    } else {
        return Err(bad_input(format!(
            "{what}: expected a float64 or float32 numpy array of shape (n, 3), got {}",
            describe(obj)
        )));
    };
    Ok(out)
}

fn check_cols(shape: &[usize], cols: usize, what: &str) -> PyResult<()> {
    if shape.len() != 2 || shape[1] != cols {
        return Err(bad_input(format!(
            "{what}: expected shape (n, {cols}), got {shape:?}"
        )));
    }
    Ok(())
}

/// Triangles from an (m, 3) integer array (int32, int64, uint32, uint64); negative or
/// too-large indices are refused.
pub fn faces(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<[u32; 3]>> {
    fn tri<T: Copy + TryInto<u32> + std::fmt::Display>(
        a: numpy::ndarray::ArrayView2<'_, T>,
        what: &str,
    ) -> PyResult<Vec<[u32; 3]>> {
        let mut out = Vec::with_capacity(a.nrows());
        for (f, r) in a.rows().into_iter().enumerate() {
            let mut t = [0u32; 3];
            for c in 0..3 {
                t[c] = r[c].try_into().map_err(|_| {
                    bad_input(format!(
                        "{what}: face {f} has vertex index {}, outside 0..2^32; indices must be \
                         non-negative vertex numbers",
                        r[c]
                    ))
                })?;
            }
            out.push(t);
        }
        Ok(out)
    }
    macro_rules! try_dtype {
        ($($t:ty),*) => {
            $(if let Ok(a) = obj.extract::<PyReadonlyArray2<'_, $t>>() {
                check_cols(a.shape(), 3, what)?;
                return tri(a.as_array(), what);
            })*
        };
    }
    try_dtype!(i64, i32, u32, u64);
    Err(bad_input(format!(
        "{what}: expected an integer numpy array (int32, int64, uint32 or uint64) of shape (m, 3), \
         got {}",
        describe(obj)
    )))
}

/// A mesh from `(vertices, faces)` arrays, checked by [`Mesh::new`].
pub fn mesh_from_tuple(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Mesh> {
    let t = obj.cast::<PyTuple>().map_err(|_| {
        bad_input(format!(
            "{what}: expected a path or a (vertices, faces) tuple of numpy arrays, got {}",
            describe(obj)
        ))
    })?;
    if t.len() != 2 {
        return Err(bad_input(format!(
            "{what}: expected a (vertices, faces) tuple, got a tuple of {} items",
            t.len()
        )));
    }
    let v = positions(&t.get_item(0)?, &format!("{what} vertices"))?;
    let f = faces(&t.get_item(1)?, &format!("{what} faces"))?;
    Mesh::new(v, f).map_err(|e| e.prefixed(what)).py_err()
}

/// A 4×4 affine from a float array (row-major maths: `affine[r, c]`).
pub fn affine(obj: &Bound<'_, PyAny>) -> PyResult<DMat4> {
    let a: Array2<f64> = if let Ok(a) = obj.extract::<PyReadonlyArray2<'_, f64>>() {
        a.as_array().to_owned()
    } else if let Ok(a) = obj.extract::<PyReadonlyArray2<'_, f32>>() {
        a.as_array().mapv(f64::from)
    } else {
        return Err(bad_input(format!(
            "affine: expected a float64 numpy array of shape (4, 4), got {}",
            describe(obj)
        )));
    };
    if a.shape() != [4, 4] {
        return Err(bad_input(format!(
            "affine: expected shape (4, 4), got {:?}",
            a.shape()
        )));
    }
    let col = |c: usize| DVec4::new(a[[0, c]], a[[1, c]], a[[2, c]], a[[3, c]]);
    Ok(DMat4::from_cols(col(0), col(1), col(2), col(3)))
}

/// The affine as a (4, 4) float64 array.
pub fn affine_array<'py>(py: Python<'py>, m: &DMat4) -> Bound<'py, PyAny> {
    let a = Array2::from_shape_fn((4, 4), |(r, c)| m.col(c)[r]);
    a.into_pyarray(py).into_any()
}

/// The voxel values of a 3-D numeric array as `f32` in the library's order (i fastest), each
/// value converted as the image readers convert a file's samples (through f64, then f32).
pub fn voxels(obj: &Bound<'_, PyAny>) -> PyResult<([usize; 3], Vec<f32>)> {
    macro_rules! try_dtype {
        ($($t:ty),*) => {
            $(if let Ok(a) = obj.extract::<PyReadonlyArray3<'_, $t>>() {
                let v = a.as_array();
                let s = v.shape();
                let dims = [s[0], s[1], s[2]];
                // The transposed view iterates with axis 0 (i) fastest.
                let data = v.t().iter().map(|&x| x as f64 as f32).collect();
                return Ok((dims, data));
            })*
        };
    }
    try_dtype!(u8, i8, u16, i16, u32, i32, u64, i64, f32, f64);
    if let Ok(a) = obj.extract::<PyReadonlyArray3<'_, bool>>() {
        let v = a.as_array();
        let s = v.shape();
        let data = v.t().iter().map(|&x| x as u8 as f32).collect();
        return Ok(([s[0], s[1], s[2]], data));
    }
    Err(bad_input(format!(
        "image data: expected a 3-D numpy array of a numeric or bool dtype, got {}",
        describe(obj)
    )))
}

/// The mask an in-memory image's selection picks, with the checks of a file read
/// (`lapshape::io::image::read_mask` and `require_selected`): a multi-label image refused by
/// `binary`, an empty selection refused.
pub fn mask_of(
    dims: [usize; 3],
    data: &[f32],
    m: DMat4,
    sel: &LabelSelector,
) -> PyResult<Volume<u8>> {
    let mut tally = ValueTally::default();
    let mask: Vec<u8> = data
        .iter()
        .map(|&v| {
            tally.add(v);
            sel.matches(v) as u8
        })
        .collect();
    if *sel == LabelSelector::Binary {
        tally.require_binary().py_err()?;
    }
    let vol = Volume::new(dims, mask, m).py_err()?;
    if !vol.data().iter().any(|&v| v != 0) {
        return Err(crate::errors::to_py(empty_selection(sel, None)));
    }
    Ok(vol)
}

/// (n, 3) float64 array of positions.
pub fn positions_array<'py>(py: Python<'py>, p: &[DVec3]) -> Bound<'py, PyAny> {
    let a = Array2::from_shape_fn((p.len(), 3), |(i, c)| p[i][c]);
    a.into_pyarray(py).into_any()
}

/// (m, 3) int64 array of faces.
pub fn faces_array<'py>(py: Python<'py>, f: &[[u32; 3]]) -> Bound<'py, PyAny> {
    let a = Array2::from_shape_fn((f.len(), 3), |(i, c)| i64::from(f[i][c]));
    a.into_pyarray(py).into_any()
}

/// A volume as a Fortran-ordered array indexed `[i, j, k]`.
pub fn volume_array<'py, T: numpy::Element + Clone>(
    py: Python<'py>,
    v: &Volume<T>,
) -> Bound<'py, PyAny> {
    let [nx, ny, nz] = v.dims();
    let a = Array3::from_shape_vec((nx, ny, nz).f(), v.data().to_vec())
        .expect("the volume holds nx·ny·nz voxels");
    a.into_pyarray(py).into_any()
}

/// Point data as a dict of arrays: scalars (n,), vectors (n, 3).
pub fn point_data_dict<'py>(
    py: Python<'py>,
    d: &lapshape::io::mesh::PointData,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    for (name, vals) in &d.scalars {
        out.set_item(name, vals.clone().into_pyarray(py))?;
    }
    for (name, vals) in &d.vectors {
        out.set_item(name, positions_array(py, vals))?;
    }
    Ok(out)
}

/// Point data from a dict of arrays: 1-D arrays of n values are scalars, (n, 3) arrays
/// vectors.
pub fn point_data_from(obj: Option<&Bound<'_, PyAny>>) -> PyResult<lapshape::io::mesh::PointData> {
    let mut d = lapshape::io::mesh::PointData::default();
    let Some(obj) = obj else { return Ok(d) };
    if obj.is_none() {
        return Ok(d);
    }
    let dict = obj
        .cast::<PyDict>()
        .map_err(|_| bad_input("point_data: expected a dict of name → numpy array"))?;
    for (k, v) in dict.iter() {
        let name: String = k.extract()?;
        let arr = v
            .cast::<PyArrayDyn<f64>>()
            .map_err(|_| {
                bad_input(format!(
                    "point_data[{name:?}]: expected a float64 numpy array, got {}",
                    describe(&v)
                ))
            })?
            .readonly();
        let view = arr.as_array();
        match view.ndim() {
            1 => d.scalars.push((name, view.iter().copied().collect())),
            2 if view.shape()[1] == 3 => d.vectors.push((
                name,
                view.rows()
                    .into_iter()
                    .map(|r| DVec3::new(r[0], r[1], r[2]))
                    .collect(),
            )),
            _ => {
                return Err(bad_input(format!(
                    "point_data[{name:?}]: expected shape (n,) or (n, 3), got {:?}",
                    view.shape()
                )))
            }
        }
    }
    Ok(d)
}

/// A JSON value as Python objects (dict, list, float, int, str, bool, None).
pub fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_json::Value;
    Ok(match v {
        Value::Null => py.None().into_bound(py),
        Value::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Value::Number(n) => {
            if let Some(i) = n.as_i64() {
                i.into_pyobject(py)?.into_any()
            } else if let Some(u) = n.as_u64() {
                u.into_pyobject(py)?.into_any()
            } else {
                n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any()
            }
        }
        Value::String(s) => s.into_pyobject(py)?.into_any(),
        Value::Array(a) => {
            let items = a
                .iter()
                .map(|x| json_to_py(py, x))
                .collect::<PyResult<Vec<_>>>()?;
            PyList::new(py, items)?.into_any()
        }
        Value::Object(o) => {
            let d = PyDict::new(py);
            for (k, x) in o {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any()
        }
    })
}

/// A Python value (dict, list, number, str, bool) as JSON, through the `json` module.
pub fn py_to_json(obj: &Bound<'_, PyAny>) -> PyResult<serde_json::Value> {
    let json = obj.py().import("json")?;
    let text: String = json.call_method1("dumps", (obj,))?.extract()?;
    serde_json::from_str(&text).map_err(|e| bad_input(format!("cannot read the value: {e}")))
}

/// A serialisable library value as Python objects.
pub fn to_py_value<'py, T: serde::Serialize>(
    py: Python<'py>,
    v: &T,
) -> PyResult<Bound<'py, PyAny>> {
    let j = serde_json::to_value(v)
        .map_err(|e| bad_input(format!("cannot serialise the result: {e}")))?;
    json_to_py(py, &j)
}
