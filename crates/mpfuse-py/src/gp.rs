//! `GaussianProcess`'s native half: evidence maximisation and predictions.

use mpfuse::gp::{Gp, GpParams, Kernel, OutputScaling, Tuning};
use mpfuse::models::GpModel;
use numpy::{PyArray1, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::convert::{array1, array2, from_matrix, matrix};
use crate::errors::{Context, input, quick, run};

/// A fitted GP (with column names, as a CLI GP model file).
#[pyclass(module = "mpfuse._native", name = "NativeGp", frozen)]
pub(crate) struct NativeGp {
    model: GpModel,
}

/// The kernel named `name` (`"se"`, `"matern32"`, `"matern52"`).
pub(crate) fn kernel_of(name: &str) -> Result<Kernel, mpfuse::MpfuseError> {
    match name {
        "se" | "rbf" | "squared_exponential" => Ok(Kernel::SquaredExponential),
        "matern32" => Ok(Kernel::Matern32),
        "matern52" => Ok(Kernel::Matern52),
        other => Err(input(format!(
            "kernel must be \"se\", \"matern32\" or \"matern52\", got {other:?}"
        ))),
    }
}

fn kernel_name(k: Kernel) -> &'static str {
    match k {
        Kernel::SquaredExponential => "se",
        Kernel::Matern32 => "matern32",
        Kernel::Matern52 => "matern52",
    }
}

fn tuning(fixed: Option<f64>, bounds: (f64, f64)) -> Tuning {
    match fixed {
        Some(v) => Tuning::Fixed(v),
        None => Tuning::Optimised {
            lower: bounds.0,
            upper: bounds.1,
        },
    }
}

/// Fits a GP from `x` (n × d) to `y` (n × p) by maximising the log marginal likelihood.
#[pyfunction]
#[pyo3(signature = (x, y, kernel, normalize, restarts, seed, max_iter, signal_variance, length_scale, noise_variance, signal_bounds, length_scale_bounds, noise_bounds))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn gp_fit(
    py: Python<'_>,
    x: PyReadonlyArray2<'_, f64>,
    y: PyReadonlyArray2<'_, f64>,
    kernel: &str,
    normalize: bool,
    restarts: usize,
    seed: u64,
    max_iter: u64,
    signal_variance: Option<f64>,
    length_scale: Option<f64>,
    noise_variance: Option<f64>,
    signal_bounds: (f64, f64),
    length_scale_bounds: (f64, f64),
    noise_bounds: (f64, f64),
) -> PyResult<NativeGp> {
    let kernel = quick(Context::Input, || kernel_of(kernel))?;
    let (xm, ym) = (matrix(&x), matrix(&y));
    let params = GpParams::new(kernel)
        .output_scaling(if normalize {
            OutputScaling::Standardize
        } else {
            OutputScaling::None
        })
        .n_restarts(restarts)
        .seed(seed)
        .max_iters(max_iter)
        .signal_variance(tuning(signal_variance, signal_bounds))
        .length_scale(tuning(length_scale, length_scale_bounds))
        .noise_variance(tuning(noise_variance, noise_bounds));
    run(py, Context::Input, move || {
        let gp = params.fit(&xm, &ym)?;
        Ok(NativeGp {
            model: GpModel {
                input_columns: (0..xm.ncols()).map(|i| format!("q{i}")).collect(),
                output_columns: (0..ym.ncols()).map(|i| format!("y{i}")).collect(),
                gp,
            },
        })
    })
}

impl NativeGp {
    fn gp(&self) -> &Gp {
        &self.model.gp
    }
}

#[pymethods]
impl NativeGp {
    /// Means `(m, p)`, latent variances `(m, p)` and noisy variances `(m, p)` (original units).
    #[allow(clippy::type_complexity)]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray2<f64>>,
    )> {
        let xm = matrix(&x);
        let preds = run(py, Context::Input, || {
            if xm.ncols() != self.gp().n_inputs() {
                return Err(input(format!(
                    "X has {} columns, the GP was fitted on {}",
                    xm.ncols(),
                    self.gp().n_inputs()
                )));
            }
            Ok(self.gp().predict_batch(&xm)?)
        })?;
        let (m, p) = (preds.len(), self.gp().n_outputs());
        let flat = |f: &dyn Fn(&mpfuse::gp::Prediction) -> &Vec<f64>| {
            preds
                .iter()
                .flat_map(|r| f(r).iter().copied())
                .collect::<Vec<_>>()
        };
        Ok((
            array2(py, m, p, flat(&|r| &r.mean)),
            array2(py, m, p, flat(&|r| &r.variance)),
            array2(py, m, p, flat(&|r| &r.noisy_variance)),
        ))
    }

    /// Joint prediction: means `(m, p)`, latent covariance `(m, m)` in scaled units, the output
    /// scales `(p,)` and the noise variance (scaled units).
    #[allow(clippy::type_complexity)]
    fn predict_covariance<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray1<f64>>,
        f64,
    )> {
        let xm = matrix(&x);
        let c = run(py, Context::Input, || {
            if xm.ncols() != self.gp().n_inputs() {
                return Err(input(format!(
                    "X has {} columns, the GP was fitted on {}",
                    xm.ncols(),
                    self.gp().n_inputs()
                )));
            }
            Ok(self.gp().predict_covariance(&xm)?)
        })?;
        Ok((
            from_matrix(py, &c.mean),
            from_matrix(py, &c.latent),
            array1(py, c.scale.clone()),
            c.noise_variance,
        ))
    }

    /// Log marginal likelihood (Eq. (12), scaled units).
    #[getter]
    fn log_marginal_likelihood(&self) -> f64 {
        self.gp().log_marginal_likelihood()
    }

    /// `(signal_variance, length_scales, noise_variance)` (scaled units).
    #[getter]
    fn hyperparameters(&self) -> (f64, Vec<f64>, f64) {
        let h = self.gp().hyperparameters();
        (h.signal_variance, h.length_scales.clone(), h.noise_variance)
    }

    /// Output scaling `(mean, scale)` per output column.
    #[getter]
    fn scaling(&self) -> (Vec<f64>, Vec<f64>) {
        let s = self.gp().scaling();
        (s.mean.clone(), s.scale.clone())
    }

    /// The kernel's name.
    #[getter]
    fn kernel(&self) -> &'static str {
        kernel_name(self.gp().kernel())
    }

    /// Number of inputs `d` and outputs `p`.
    #[getter]
    fn dims(&self) -> (usize, usize) {
        (self.gp().n_inputs(), self.gp().n_outputs())
    }

    /// The fit report as JSON.
    #[getter]
    fn report_json(&self) -> String {
        serde_json::to_string(self.gp().report()).unwrap_or_default()
    }

    /// Writes the model file (the CLI's GP format).
    fn save(&self, py: Python<'_>, path: std::path::PathBuf) -> PyResult<()> {
        run(py, Context::ModelFile, || {
            mpfuse::io::save_model(&path, &self.model)
        })
    }

    /// Reads a GP model file.
    #[staticmethod]
    fn load(py: Python<'_>, path: std::path::PathBuf) -> PyResult<NativeGp> {
        run(py, Context::ModelFile, || {
            Ok(NativeGp {
                model: mpfuse::io::load_model(&path)?,
            })
        })
    }

    /// The model-file bytes (for pickling).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let b = quick(Context::ModelFile, || Ok(mpfuse::io::encode(&self.model)?))?;
        Ok(PyBytes::new(py, &b))
    }

    /// A model from model-file bytes.
    #[staticmethod]
    fn from_bytes(b: &[u8]) -> PyResult<NativeGp> {
        quick(Context::ModelFile, || {
            Ok(NativeGp {
                model: mpfuse::io::decode(b)?,
            })
        })
    }
}
