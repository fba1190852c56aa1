//! `GaussianMixture`'s native half: EM fit, scores, responsibilities, sampling, GMR.

use chacha20::ChaCha8Rng;
use mpfuse::gmm::{FitReport, Gaussian, Gmm, GmmParams, GmrBatch, GmrCovariance, Init};
use mpfuse::models::GmmModel;
use mpfuse::nalgebra::{DMatrix, DVector};
use numpy::{PyArray1, PyArray2, PyArray3, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use rand::SeedableRng;

use crate::convert::{array1, array2, array3, matrix, row_major, rows, stack};
use crate::errors::{Context, input, quick, run};

/// A fitted Gaussian mixture (with its column names and time range, as a CLI `.mpf` GMM file).
#[pyclass(module = "mpfuse._native", name = "NativeGmm", frozen)]
pub(crate) struct NativeGmm {
    model: GmmModel,
    report: Option<FitReport>,
}

/// Fits a GMM by EM on the rows of `x` (C-contiguous float64 arrays are read in place).
#[pyfunction]
#[pyo3(signature = (x, n_components, init, reg_covar, tol, max_iter, n_init, seed, columns=None, given=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn gmm_fit(
    py: Python<'_>,
    x: PyReadonlyArray2<'_, f64>,
    n_components: usize,
    init: &str,
    reg_covar: f64,
    tol: f64,
    max_iter: usize,
    n_init: usize,
    seed: u64,
    columns: Option<Vec<String>>,
    given: Option<(
        Vec<f64>,
        PyReadonlyArray2<'_, f64>,
        PyReadonlyArray3<'_, f64>,
    )>,
) -> PyResult<NativeGmm> {
    let init = match init {
        _ if given.is_some() => {
            let (w, m, c) = given.as_ref().expect("checked");
            let (means, k, d) = rows(m);
            let covs = c.as_array();
            let start = quick(Context::Input, || {
                if covs.shape() != [k, d, d] || w.len() != k {
                    return Err(input(format!(
                        "initial weights {}, means {:?} and covariances {:?} do not fit together",
                        w.len(),
                        [k, d],
                        covs.shape()
                    )));
                }
                let comps = (0..k)
                    .map(|j| {
                        Gaussian::new(
                            DVector::from_column_slice(&means[j * d..(j + 1) * d]),
                            DMatrix::from_fn(d, d, |r, s| covs[[j, r, s]]),
                        )
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                Ok(Gmm::new(w.clone(), comps)?)
            })?;
            Init::Given(start)
        }
        "kmeans" | "k-means++" => Init::KMeansPlusPlus,
        "time" => Init::TimeBins { dim: 0 },
        other => {
            return quick(Context::Input, || {
                Err(input(format!(
                    "init must be \"kmeans\" or \"time\", got {other:?}"
                )))
            });
        }
    };
    let params = GmmParams::new(n_components)
        .init(init)
        .reg_covar(reg_covar)
        .tol(tol)
        .max_iter(max_iter)
        .n_init(n_init)
        .seed(seed);
    let (data, n, d) = rows(&x);
    let data: &[f64] = &data;
    let columns = match columns {
        Some(c) if c.len() != d => {
            return quick(Context::Input, || {
                Err(input(format!("{} column names for {d} columns", c.len())))
            });
        }
        Some(c) => c,
        None => (0..d).map(|i| format!("x{i}")).collect(),
    };
    run(py, Context::Input, move || {
        let fit = params.fit_row_major(data, d)?;
        let range = (0..n)
            .map(|i| data[i * d])
            .fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], v| {
                [lo.min(v), hi.max(v)]
            });
        let (gmm, report) = fit.into_parts();
        Ok(NativeGmm {
            model: GmmModel {
                columns,
                input_range: range,
                gmm,
            },
            report: Some(report),
        })
    })
}

impl NativeGmm {
    fn gmm(&self) -> &Gmm {
        &self.model.gmm
    }

    fn report_field<T>(&self, f: impl FnOnce(&FitReport) -> T) -> Option<T> {
        self.report.as_ref().map(f)
    }
}

#[pymethods]
impl NativeGmm {
    /// Mixture weights, shape `(K,)`.
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array1(py, self.gmm().weights().to_vec())
    }

    /// Component means, shape `(K, D)`.
    #[getter]
    fn means<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let g = self.gmm();
        let data = g
            .components()
            .iter()
            .flat_map(|c| c.mean().iter().copied())
            .collect();
        array2(py, g.n_components(), g.dim(), data)
    }

    /// Component covariances, shape `(K, D, D)`.
    #[getter]
    fn covariances<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let g = self.gmm();
        let covs: Vec<_> = g.components().iter().map(|c| c.cov().clone()).collect();
        stack(py, &covs, g.dim(), g.dim())
    }

    /// EM iterations (None for a model loaded from a file).
    #[getter]
    fn n_iter(&self) -> Option<usize> {
        self.report_field(|r| r.n_iter)
    }

    /// Whether EM converged (None for a loaded model).
    #[getter]
    fn converged(&self) -> Option<bool> {
        self.report_field(|r| r.converged)
    }

    /// Mean log-likelihood per sample of the fitted model (None for a loaded model).
    #[getter]
    fn lower_bound(&self) -> Option<f64> {
        self.report_field(|r| r.final_log_likelihood)
    }

    /// The fit report (iterations, trace, regularisation, jitter, re-seeds) as JSON.
    #[getter]
    fn report_json(&self) -> Option<String> {
        self.report
            .as_ref()
            .and_then(|r| serde_json::to_string(r).ok())
    }

    /// Column names.
    #[getter]
    fn columns(&self) -> Vec<String> {
        self.model.columns.clone()
    }

    /// Range of column 0 in the training data.
    #[getter]
    fn input_range(&self) -> (f64, f64) {
        (self.model.input_range[0], self.model.input_range[1])
    }

    /// Mean log-likelihood per sample.
    fn score(&self, py: Python<'_>, x: PyReadonlyArray2<'_, f64>) -> PyResult<f64> {
        let m = matrix(&x);
        run(py, Context::Input, || {
            Ok(self.gmm().mean_log_likelihood(&m)?)
        })
    }

    /// Log-density of every sample, shape `(N,)`.
    fn score_samples<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (data, _, d) = rows(&x);
        let data: &[f64] = &data;
        let g = self.gmm();
        let out = run(py, Context::Input, || {
            if d != g.dim() {
                return Err(input(format!("X has {d} columns, the model {}", g.dim())));
            }
            if let Some(p) = data.iter().position(|v| !v.is_finite()) {
                return Err(input(format!(
                    "non-finite value {} in X at row {}, column {}",
                    data[p],
                    p / d,
                    p % d
                )));
            }
            Ok(data.chunks_exact(d).map(|r| g.log_density(r)).collect())
        })?;
        Ok(array1(py, out))
    }

    /// Responsibilities `p(k | x_i)`, shape `(N, K)`.
    fn predict_proba<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let m = matrix(&x);
        let r = run(py, Context::Input, || {
            Ok(self.gmm().responsibilities(&m)?)
        })?;
        Ok(array2(py, r.nrows(), r.ncols(), row_major(&r)))
    }

    /// Bayesian information criterion on `x`.
    fn bic(&self, py: Python<'_>, x: PyReadonlyArray2<'_, f64>) -> PyResult<f64> {
        let m = matrix(&x);
        run(py, Context::Input, || Ok(self.gmm().bic(&m)?))
    }

    /// Akaike information criterion on `x`.
    fn aic(&self, py: Python<'_>, x: PyReadonlyArray2<'_, f64>) -> PyResult<f64> {
        let m = matrix(&x);
        run(py, Context::Input, || Ok(self.gmm().aic(&m)?))
    }

    /// `n` samples drawn with a seeded RNG, shape `(n, D)`.
    fn sample<'py>(
        &self,
        py: Python<'py>,
        n: usize,
        seed: u64,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let s = run(py, Context::Input, || {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            Ok(self.gmm().sample(&mut rng, n))
        })?;
        Ok(array2(py, s.nrows(), s.ncols(), row_major(&s)))
    }

    /// GMR on `in_dims` at every row of `x_in`: means `(N, |O|)` and covariances `(N, |O|, |O|)`.
    #[allow(clippy::type_complexity)]
    fn regress<'py>(
        &self,
        py: Python<'py>,
        x_in: PyReadonlyArray2<'_, f64>,
        in_dims: Vec<usize>,
        exact: bool,
    ) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray3<f64>>)> {
        let (data, n, di) = rows(&x_in);
        let data: &[f64] = &data;
        let (batch, o) = run(py, Context::Input, || {
            if di != in_dims.len() {
                return Err(input(format!(
                    "the query has {di} columns for {} input dims",
                    in_dims.len()
                )));
            }
            let gmr = self.gmm().gmr(&in_dims)?.with_covariance(if exact {
                GmrCovariance::Exact
            } else {
                GmrCovariance::Paper
            });
            let mut out = GmrBatch::default();
            gmr.predict_batch_into(data, &mut out)?;
            Ok((out, gmr.output_dims().len()))
        })?;
        Ok((
            array2(py, n, o, batch.means_row_major().to_vec()),
            array3(py, (n, o, o), batch.covs_row_major().to_vec()),
        ))
    }

    /// Writes the model file (the CLI's GMM format).
    fn save(&self, py: Python<'_>, path: std::path::PathBuf) -> PyResult<()> {
        run(py, Context::ModelFile, || {
            mpfuse::io::save_model(&path, &self.model)
        })
    }

    /// Reads a GMM model file (written by the CLI or `save`).
    #[staticmethod]
    fn load(py: Python<'_>, path: std::path::PathBuf) -> PyResult<NativeGmm> {
        run(py, Context::ModelFile, || {
            Ok(NativeGmm {
                model: mpfuse::io::load_model(&path)?,
                report: None,
            })
        })
    }

    /// The model-file bytes (for pickling).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let b = quick(Context::ModelFile, || Ok(mpfuse::io::encode(&self.model)?))?;
        Ok(PyBytes::new(py, &b))
    }

    /// A model from model-file bytes, with the fit report from `report_json` if given.
    #[staticmethod]
    #[pyo3(signature = (b, report_json=None))]
    fn from_bytes(b: &[u8], report_json: Option<&str>) -> PyResult<NativeGmm> {
        quick(Context::ModelFile, || {
            Ok(NativeGmm {
                model: mpfuse::io::decode(b)?,
                report: report_json.and_then(|r| serde_json::from_str(r).ok()),
            })
        })
    }
}
