//! numpy arrays in and out.
//!
//! Inputs are `float64` arrays; C-contiguous ones are read in place (no copy). The Python layer
//! passes every array through `numpy.ascontiguousarray(x, dtype=float64)` first, which is a
//! no-op for such arrays and a copy otherwise, so a non-contiguous array never reaches here;
//! if one does anyway, it is copied.

use std::borrow::Cow;

use mpfuse::nalgebra::DMatrix;
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

/// The samples of an `n × d` array, row-major: borrowed when C-contiguous, copied otherwise.
pub(crate) fn rows<'a>(a: &'a PyReadonlyArray2<'_, f64>) -> (Cow<'a, [f64]>, usize, usize) {
    let (n, d) = (a.shape()[0], a.shape()[1]);
    let data = match a.as_slice() {
        Ok(s) if a.is_c_contiguous() => Cow::Borrowed(s),
        _ => Cow::Owned(a.as_array().iter().copied().collect()),
    };
    (data, n, d)
}

/// An `n × d` array as a nalgebra matrix (always a copy: nalgebra is column-major).
pub(crate) fn matrix(a: &PyReadonlyArray2<'_, f64>) -> DMatrix<f64> {
    let (data, n, d) = rows(a);
    DMatrix::from_row_slice(n, d, &data)
}

/// A row-major buffer as an `n × d` array (no copy of the buffer).
pub(crate) fn array2<'py>(
    py: Python<'py>,
    n: usize,
    d: usize,
    data: Vec<f64>,
) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_vec((n, d), data)
        .expect("buffer length is n · d")
        .into_pyarray(py)
}

/// A row-major buffer as an `n × a × b` array.
pub(crate) fn array3<'py>(
    py: Python<'py>,
    shape: (usize, usize, usize),
    data: Vec<f64>,
) -> Bound<'py, PyArray3<f64>> {
    Array3::from_shape_vec(shape, data)
        .expect("buffer length is n · a · b")
        .into_pyarray(py)
}

/// A vector as a 1-D array.
pub(crate) fn array1<'py>(py: Python<'py>, data: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    Array1::from_vec(data).into_pyarray(py)
}

/// A nalgebra matrix as a 2-D array.
pub(crate) fn from_matrix<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    array2(py, m.nrows(), m.ncols(), row_major(m))
}

/// A nalgebra matrix row-major.
pub(crate) fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    let mut out = Vec::with_capacity(m.len());
    for i in 0..m.nrows() {
        out.extend(m.row(i).iter());
    }
    out
}

/// Matrices of one shape stacked into a `len × r × c` array.
pub(crate) fn stack<'py>(
    py: Python<'py>,
    ms: &[DMatrix<f64>],
    r: usize,
    c: usize,
) -> Bound<'py, PyArray3<f64>> {
    let mut data = Vec::with_capacity(ms.len() * r * c);
    for m in ms {
        data.extend(row_major(m));
    }
    array3(py, (ms.len(), r, c), data)
}
