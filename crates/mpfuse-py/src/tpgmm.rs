//! `TpGmm`'s native half: the TP-GMM baseline fitted on demonstrations with frames, reproduced
//! for new frames; model files in the CLI's format.

use std::path::PathBuf;

use mpfuse::io::{FrameSpec, Manifest};
use mpfuse::models::{TpGmmModel, column_range, linspace, table_matrix, tp_frame};
use mpfuse::nalgebra::DMatrix;
use mpfuse::tpgmm::{Frame, TpDemonstration, TpGmmInit, TpGmmParams};
use numpy::{PyArray1, PyArray2, PyArray3, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::convert::{array1, array3, from_matrix, matrix};
use crate::errors::{Context, input, quick, run};

/// A frame as Python passes it: the rotation/affine part `A` (rows) and the origin `b` of the
/// position dimensions (time is embedded as by the CLI: `A = blockdiag(1, A_x)`).
type PyFrame = (Vec<Vec<f64>>, Vec<f64>);

/// A fitted TP-GMM with its column names and time range.
#[pyclass(module = "mpfuse._native", name = "NativeTpGmm", frozen)]
pub(crate) struct NativeTpGmm {
    model: TpGmmModel,
}

fn frame_of(f: &PyFrame, dim: usize) -> Result<Frame, mpfuse::MpfuseError> {
    let spec = FrameSpec::with_matrix(f.1.clone(), f.0.clone());
    tp_frame(&spec, dim)
}

fn params_of(
    n_components: usize,
    init: &str,
    reg_covar: f64,
    tol: f64,
    max_iter: usize,
    seed: u64,
) -> Result<TpGmmParams, mpfuse::MpfuseError> {
    Ok({
        let mut p = TpGmmParams::default();
        p.n_components = n_components;
        p.init = match init {
            "time" => TpGmmInit::TimeBins,
            "kmeans" => TpGmmInit::KMeans,
            other => {
                return Err(input(format!(
                    "init must be \"time\" or \"kmeans\", got {other:?}"
                )));
            }
        };
        p.reg_covar = reg_covar;
        p.tol = tol;
        p.max_iter = max_iter;
        p.seed = seed;
        p
    })
}

#[pymethods]
impl NativeTpGmm {
    /// Fits on `demos`: a list of `(samples, frames)`.
    #[staticmethod]
    #[pyo3(signature = (demos, n_components, init, reg_covar, tol, max_iter, seed, columns=None))]
    #[allow(clippy::too_many_arguments)]
    fn fit(
        py: Python<'_>,
        demos: Vec<(PyReadonlyArray2<'_, f64>, Vec<PyFrame>)>,
        n_components: usize,
        init: &str,
        reg_covar: f64,
        tol: f64,
        max_iter: usize,
        seed: u64,
        columns: Option<Vec<String>>,
    ) -> PyResult<NativeTpGmm> {
        let params = quick(Context::Input, || {
            params_of(n_components, init, reg_covar, tol, max_iter, seed)
        })?;
        let samples: Vec<DMatrix<f64>> = demos.iter().map(|(a, _)| matrix(a)).collect();
        let frames: Vec<Vec<PyFrame>> = demos.into_iter().map(|(_, f)| f).collect();
        run(py, Context::Input, move || {
            let mut tp = Vec::with_capacity(samples.len());
            let mut range = [f64::INFINITY, f64::NEG_INFINITY];
            for (s, fs) in samples.into_iter().zip(&frames) {
                let dim = s.ncols();
                let fr = fs
                    .iter()
                    .map(|f| frame_of(f, dim))
                    .collect::<Result<Vec<_>, _>>()?;
                for v in s.column(0).iter() {
                    range = [range[0].min(*v), range[1].max(*v)];
                }
                tp.push(TpDemonstration::new(s, fr));
            }
            let dim = tp.first().map_or(0, |d| d.samples.ncols());
            let columns = columns.unwrap_or_else(|| {
                std::iter::once("t".to_owned())
                    .chain((1..dim).map(|i| {
                        ["x", "y", "z"]
                            .get(i - 1)
                            .map_or(format!("x{i}"), |s| (*s).to_owned())
                    }))
                    .collect()
            });
            let model = params.fit(&tp)?;
            Ok(NativeTpGmm {
                model: TpGmmModel {
                    columns,
                    input_range: range,
                    model,
                },
            })
        })
    }

    /// Fits on a manifest's demonstrations and frames (as `mpfuse tpgmm fit`).
    #[staticmethod]
    #[pyo3(signature = (path, n_components, init, reg_covar, tol, max_iter, seed, dataset=None))]
    #[allow(clippy::too_many_arguments)]
    fn from_manifest(
        py: Python<'_>,
        path: PathBuf,
        n_components: usize,
        init: &str,
        reg_covar: f64,
        tol: f64,
        max_iter: usize,
        seed: u64,
        dataset: Option<String>,
    ) -> PyResult<NativeTpGmm> {
        let params = quick(Context::Input, || {
            params_of(n_components, init, reg_covar, tol, max_iter, seed)
        })?;
        run(py, Context::Input, move || {
            let manifest = Manifest::load(&path)?;
            if manifest.n_frames() == 0 {
                return Err(input(format!(
                    "{}: the TP-GMM baseline needs `frames` for every demonstration",
                    path.display()
                )));
            }
            let sets = manifest.load_demos()?;
            if let Some(n) = &dataset
                && !sets.iter().any(|d| &d.name == n)
            {
                return Err(input(format!("no dataset `{n}` in {}", path.display())));
            }
            let mut demos = Vec::new();
            let mut range = [f64::INFINITY, f64::NEG_INFINITY];
            let mut columns = Vec::new();
            for ds in sets
                .iter()
                .filter(|d| dataset.as_ref().is_none_or(|n| n == &d.name))
            {
                for demo in &ds.demos {
                    let dim = demo.table.n_cols();
                    let frames = demo
                        .spec
                        .frames
                        .iter()
                        .map(|f| tp_frame(f, dim))
                        .collect::<Result<Vec<_>, _>>()?;
                    let r = column_range(&demo.table, 0);
                    range = [range[0].min(r[0]), range[1].max(r[1])];
                    columns.clone_from(&demo.table.columns);
                    demos.push(TpDemonstration::new(table_matrix(&demo.table), frames));
                }
            }
            let model = params.fit(&demos)?;
            Ok(NativeTpGmm {
                model: TpGmmModel {
                    columns,
                    input_range: range,
                    model,
                },
            })
        })
    }

    /// Reproduction for new frames: times `(S,)`, means `(S, D-1)`, covariances `(S, D-1, D-1)`.
    #[pyo3(signature = (frames, steps, times=None))]
    #[allow(clippy::type_complexity)]
    fn reproduce<'py>(
        &self,
        py: Python<'py>,
        frames: Vec<PyFrame>,
        steps: usize,
        times: Option<Vec<f64>>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f64>>,
        Bound<'py, PyArray2<f64>>,
        Bound<'py, PyArray3<f64>>,
    )> {
        let file = &self.model;
        let rep = run(py, Context::Input, || {
            let dim = file.model.dim();
            let fr = frames
                .iter()
                .map(|f| frame_of(f, dim))
                .collect::<Result<Vec<_>, _>>()?;
            let t = match times {
                Some(t) => t,
                None if steps == 0 => return Err(input("steps must be at least 1")),
                None => linspace(file.input_range[0], file.input_range[1], steps),
            };
            Ok(file.model.reproduce(&fr, &t)?)
        })?;
        let (s, o) = (rep.n_steps(), rep.n_out());
        let mut covs = Vec::with_capacity(s * o * o);
        for k in 0..s {
            let c = rep.cov(k);
            for i in 0..o {
                for j in 0..o {
                    covs.push(c[(i, j)]);
                }
            }
        }
        Ok((
            array1(py, rep.times.clone()),
            from_matrix(py, &rep.means.transpose()),
            array3(py, (s, o, o), covs),
        ))
    }

    /// Number of components.
    #[getter]
    fn n_components(&self) -> usize {
        self.model.model.n_components()
    }

    /// Number of frames.
    #[getter]
    fn n_frames(&self) -> usize {
        self.model.model.n_frames()
    }

    /// Dimension (time included).
    #[getter]
    fn dim(&self) -> usize {
        self.model.model.dim()
    }

    /// Component priors.
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        array1(
            py,
            self.model
                .model
                .components()
                .iter()
                .map(|c| c.weight)
                .collect(),
        )
    }

    /// Column names.
    #[getter]
    fn columns(&self) -> Vec<String> {
        self.model.columns.clone()
    }

    /// Time range of the demonstrations.
    #[getter]
    fn input_range(&self) -> (f64, f64) {
        (self.model.input_range[0], self.model.input_range[1])
    }

    /// The fit report as JSON.
    #[getter]
    fn report_json(&self) -> String {
        serde_json::to_string(self.model.model.report()).unwrap_or_default()
    }

    /// Writes the model file (the format of `mpfuse tpgmm fit`).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        run(py, Context::ModelFile, || {
            mpfuse::io::save_model(&path, &self.model)
        })
    }

    /// Reads a TP-GMM model file.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<NativeTpGmm> {
        run(py, Context::ModelFile, || {
            Ok(NativeTpGmm {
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
    fn from_bytes(b: &[u8]) -> PyResult<NativeTpGmm> {
        quick(Context::ModelFile, || {
            Ok(NativeTpGmm {
                model: mpfuse::io::decode(b)?,
            })
        })
    }
}
