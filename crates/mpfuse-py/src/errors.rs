//! The Python exception hierarchy and the one place where Rust errors and panics become Python
//! exceptions.
//!
//! `MpfuseError(ValueError)` is the base; `InputError` (bad data, parameters, manifests, CSV),
//! `ModelFileError` (model files that are missing, truncated, corrupted, foreign or of another
//! kind), `NotConvergedError` (IK that does not converge, GP evidence maximisation that found no
//! valid point), `NumericalError` (covariances that stay singular, overflowing stored models) and
//! `InternalError` (a Rust panic: a bug, reported instead of crashing the interpreter).

use std::panic::{AssertUnwindSafe, catch_unwind};

use mpfuse::MpfuseError as Error;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

pyo3::create_exception!(
    mpfuse,
    MpfuseError,
    PyValueError,
    "Base of every mpfuse error (a ValueError); the message is the Rust error's."
);
pyo3::create_exception!(
    mpfuse,
    InputError,
    MpfuseError,
    "Invalid input: NaN/inf, empty or mismatched data, bad parameters, malformed manifests or data files."
);
pyo3::create_exception!(
    mpfuse,
    ModelFileError,
    MpfuseError,
    "A model file that cannot be read or written: missing, truncated, corrupted, foreign, newer, or of another kind."
);
pyo3::create_exception!(
    mpfuse,
    NotConvergedError,
    MpfuseError,
    "An iterative method did not converge (IK, GP evidence maximisation with no valid point)."
);
pyo3::create_exception!(
    mpfuse,
    NumericalError,
    MpfuseError,
    "A numerical failure the data caused: a covariance singular after regularisation and jitter, an overflow."
);
pyo3::create_exception!(
    mpfuse,
    InternalError,
    MpfuseError,
    "A Rust panic inside mpfuse (a bug): reported as an exception instead of aborting Python."
);

/// Where an error arose: IO errors on model files are model-file errors, others input errors.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Context {
    /// Data, parameters, manifests.
    Input,
    /// Reading or writing a model file.
    ModelFile,
}

/// The Python exception for a facade error (message: the Rust error's `Display`).
pub(crate) fn to_py(e: &Error, ctx: Context) -> PyErr {
    use mpfuse::framework::FrameworkError as Fw;
    use mpfuse::gmm::GmmError;
    use mpfuse::gp::GpError;
    use mpfuse::yumi::YumiError;
    let msg = e.to_string();
    let gmm_numerical = |g: &GmmError| {
        matches!(
            g,
            GmmError::SingularCovariance { .. } | GmmError::NotSpd { .. }
        )
    };
    let gp_kind = |g: &GpError| match g {
        GpError::OptimisationFailed { .. } => Some(Kind::NotConverged),
        GpError::NotSpd { .. } | GpError::NonFiniteResult { .. } => Some(Kind::Numerical),
        _ => None,
    };
    let kind = match e {
        Error::ModelFile { .. } => Kind::ModelFile,
        Error::Io { .. } if ctx == Context::ModelFile => Kind::ModelFile,
        Error::Gmm(g) if gmm_numerical(g) => Kind::Numerical,
        Error::Gp(g) => gp_kind(g).unwrap_or(Kind::Input),
        Error::Framework(Fw::Gp { source, .. }) => gp_kind(source).unwrap_or(Kind::Input),
        Error::Framework(Fw::Gmm { source, .. }) if gmm_numerical(source) => Kind::Numerical,
        Error::Framework(Fw::Decode(_)) => Kind::Numerical,
        Error::Yumi(YumiError::IkNotConverged { .. }) => Kind::NotConverged,
        _ => Kind::Input,
    };
    match kind {
        Kind::Input => InputError::new_err(msg),
        Kind::ModelFile => ModelFileError::new_err(msg),
        Kind::NotConverged => NotConvergedError::new_err(msg),
        Kind::Numerical => NumericalError::new_err(msg),
    }
}

enum Kind {
    Input,
    ModelFile,
    NotConverged,
    Numerical,
}

/// An input error with a message (argument checks of the bindings themselves).
pub(crate) fn input(msg: impl Into<String>) -> Error {
    Error::Invalid {
        message: msg.into(),
    }
}

/// Runs `f` with the GIL released and panics caught: a facade error becomes its exception
/// ([`to_py`]), a panic `InternalError`.
pub(crate) fn run<T, F>(py: Python<'_>, ctx: Context, f: F) -> PyResult<T>
where
    T: Send,
    F: FnOnce() -> Result<T, Error> + Send,
{
    match py.detach(|| catch_unwind(AssertUnwindSafe(f))) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py(&e, ctx)),
        Err(panic) => Err(internal(panic.as_ref())),
    }
}

/// As [`run`] for quick calls: the GIL is kept, panics are still caught.
pub(crate) fn quick<T, F>(ctx: Context, f: F) -> PyResult<T>
where
    F: FnOnce() -> Result<T, Error>,
{
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py(&e, ctx)),
        Err(panic) => Err(internal(panic.as_ref())),
    }
}

fn internal(panic: &(dyn std::any::Any + Send)) -> PyErr {
    let what = panic
        .downcast_ref::<&str>()
        .map(|s| (*s).to_owned())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".to_owned());
    InternalError::new_err(format!(
        "internal error (a bug in mpfuse, please report it): {what}"
    ))
}

/// Panics inside [`run`] on purpose, so that the tests can check that a panic arrives in Python
/// as `InternalError` (not as pyo3's `PanicException`, a `BaseException`).
#[pyfunction]
pub(crate) fn _panic_for_tests(py: Python<'_>) -> PyResult<()> {
    run(py, Context::Input, || -> Result<(), Error> {
        panic!("deliberate panic for the tests")
    })
}
