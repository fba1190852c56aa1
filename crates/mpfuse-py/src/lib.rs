//! Python bindings of mpfuse: the native module `mpfuse._native`, wrapped by the pure-Python
//! package `mpfuse` (`python/mpfuse/`), which gives the scikit-learn-style classes users import.
//!
//! What lives here: thin `#[pyclass]` wrappers over the facade's models ([`gmm`]: `Gmm` fitted
//! by EM and GMR; [`gp`]: `Gp`; [`library`]: the framework's `Library` with model files in the
//! CLI's format; [`tpgmm`]: the TP-GMM baseline; [`yumi`]: YuMi kinematics and trajectory
//! checks), the conversion of numpy arrays ([`convert`]: C-contiguous float64 arrays are read in
//! place, without a copy; the Python layer makes every other layout C-contiguous first), the
//! mapping of errors and panics to the Python exception hierarchy ([`errors`]), and the one
//! function that turns Python keyword arguments into `LibraryParams` ([`params`]).
//!
//! Every call that can take long (EM, GP fits, library training, batch predictions, GMR,
//! trajectory checks) runs with the GIL released ([`errors::run`]) and inside
//! `catch_unwind`, so no Rust panic reaches Python as anything but `mpfuse.InternalError`.
//!
//! Not here: argument defaults, docstrings and validation of Python types (the Python layer),
//! any algorithm (the facade). The crate is excluded from the root workspace; see
//! ARCHITECTURE.md.

mod convert;
mod distributed;
mod errors;
mod evaluate;
mod gmm;
mod gp;
mod library;
mod params;
mod tpgmm;
mod yumi;

use pyo3::prelude::*;

/// The native module; the package `mpfuse` re-exports what users need.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("MpfuseError", py.get_type::<errors::MpfuseError>())?;
    m.add("InputError", py.get_type::<errors::InputError>())?;
    m.add("ModelFileError", py.get_type::<errors::ModelFileError>())?;
    m.add(
        "NotConvergedError",
        py.get_type::<errors::NotConvergedError>(),
    )?;
    m.add("NumericalError", py.get_type::<errors::NumericalError>())?;
    m.add("InternalError", py.get_type::<errors::InternalError>())?;
    m.add_class::<gmm::NativeGmm>()?;
    m.add_class::<gp::NativeGp>()?;
    m.add_class::<library::NativeLibrary>()?;
    m.add_class::<library::NativeShardedLibrary>()?;
    m.add_class::<distributed::NativeShardTrainer>()?;
    m.add_class::<distributed::NativeTrainPlan>()?;
    m.add_class::<distributed::NativeShardedHead>()?;
    m.add_function(wrap_pyfunction!(distributed::plan_manifest, m)?)?;
    m.add_function(wrap_pyfunction!(distributed::plan_arrays, m)?)?;
    m.add_function(wrap_pyfunction!(distributed::rigid_mask, m)?)?;
    m.add_function(wrap_pyfunction!(distributed::outputs, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate::evaluate, m)?)?;
    m.add_class::<tpgmm::NativeTpGmm>()?;
    m.add_class::<yumi::NativeYumi>()?;
    m.add_function(wrap_pyfunction!(gmm::gmm_fit, m)?)?;
    m.add_function(wrap_pyfunction!(gp::gp_fit, m)?)?;
    m.add_function(wrap_pyfunction!(errors::_panic_for_tests, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
