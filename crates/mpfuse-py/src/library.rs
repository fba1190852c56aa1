//! `Library`'s native half: training (from arrays or a manifest), prediction with per-expert
//! diagnostics, adding datasets, and model files in the CLI's format.

use std::path::PathBuf;

use mpfuse::framework::{
    BandMethod, Dataset, ExpertPrediction, FusionRule, Library, PredictOptions, Prediction,
    TimeGrid,
};
use mpfuse::io::{FrameSpec, Manifest};
use mpfuse::models::{LibraryMeta, LibraryModel, framework_datasets_of};
use mpfuse::nalgebra::DMatrix;
use mpfuse::shards::ShardedModel;
use numpy::{PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};

use crate::convert::{array1, array2, from_matrix, matrix, rows, stack};
use crate::errors::{Context, input, quick, run};
use crate::params::{TrainKwargs, train_options};

/// A frame as Python passes it: the rows of `A` and the origin `b`.
pub(crate) type PyFrame = (Vec<Vec<f64>>, Vec<f64>);

/// One demonstration as Python passes it: `(samples, task, frames, orientation)`, the
/// orientation an `n × 4` array of quaternions `w, x, y, z` or `None`.
pub(crate) type PyDemo<'py> = (
    PyReadonlyArray2<'py, f64>,
    Vec<f64>,
    Vec<PyFrame>,
    Option<PyReadonlyArray2<'py, f64>>,
);

/// Demonstrations of one dataset as Python passes them ([`PyDemo`]).
pub(crate) type PyDemos<'py> = Vec<PyDemo<'py>>;

/// A trained library with the metadata of a CLI library file.
#[pyclass(module = "mpfuse._native", name = "NativeLibrary")]
pub(crate) struct NativeLibrary {
    model: LibraryModel,
}

/// Default column names for `[t, x…]` samples of `dim` columns.
pub(crate) fn default_columns(dim: usize) -> Vec<String> {
    let mut c = vec!["t".to_owned()];
    match dim {
        2..=4 => c.extend(["x", "y", "z"][..dim - 1].iter().map(|s| (*s).to_owned())),
        _ => c.extend((1..dim).map(|i| format!("x{i}"))),
    }
    c
}

/// The framework's datasets, with the rigid frames kept as a manifest's are
/// ([`framework_datasets_of`]), so that arrays and a manifest train the same library, and each
/// demonstration's orientation (`n × 4`) where it has one.
fn datasets_of(datasets: &[(String, PyDemos<'_>)]) -> Result<Vec<Dataset>, mpfuse::MpfuseError> {
    let mut sets = framework_datasets_of(
        datasets
            .iter()
            .map(|(_, demos)| {
                demos
                    .iter()
                    .map(|(a, q, frames, _)| {
                        let specs = frames
                            .iter()
                            .map(|(m, b)| FrameSpec::with_matrix(b.clone(), m.clone()))
                            .collect();
                        (matrix(a), q.clone(), specs)
                    })
                    .collect()
            })
            .collect(),
    );
    set_orientations(datasets, &mut sets)?;
    Ok(sets)
}

/// Each demonstration's orientation (`n × 4`) of `datasets` into the framework's `sets` (built
/// from them, in order).
pub(crate) fn set_orientations(
    datasets: &[(String, PyDemos<'_>)],
    sets: &mut [Dataset],
) -> Result<(), mpfuse::MpfuseError> {
    for ((name, demos), set) in datasets.iter().zip(sets) {
        for (j, ((_, _, _, o), demo)) in demos.iter().zip(&mut set.demos).enumerate() {
            if let Some(o) = o {
                let (data, n, c) = rows(o);
                if c != 4 {
                    return Err(input(format!(
                        "dataset {name:?}, demonstration {j}: the orientation must be n × 4 (w, x, y, z), got {n} × {c}"
                    )));
                }
                demo.orientation = Some(
                    data.chunks_exact(4)
                        .map(|q| [q[0], q[1], q[2], q[3]])
                        .collect(),
                );
            }
        }
    }
    Ok(())
}

/// The fusion rule named `name`.
pub(crate) fn rule_of(name: &str) -> Result<FusionRule, mpfuse::MpfuseError> {
    FusionRule::ALL
        .into_iter()
        .find(|r| r.name() == name)
        .ok_or_else(|| {
            input(format!(
                "fusion must be one of \"bcm\", \"rbcm\", \"gpoe\", \"poe\", \"grbcm\", got {name:?}"
            ))
        })
}

fn communication_of(v: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Option<usize>>> {
    match v {
        None => Ok(None),
        Some(v) if v.is_none() => Ok(None),
        Some(v) => {
            if let Ok(s) = v.extract::<String>() {
                if s == "auto" {
                    return Ok(Some(None));
                }
            } else if let Ok(n) = v.extract::<usize>() {
                return Ok(Some(Some(n)));
            }
            quick(Context::Input, || {
                Err(input(
                    "communication must be None, \"auto\" or a number of demonstrations",
                ))
            })
        }
    }
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn kwargs(
    n_components: usize,
    preset: String,
    hyper: String,
    kernel: String,
    seed: u64,
    n_threads: usize,
    communication: Option<&Bound<'_, PyAny>>,
    gmr_refit: Option<String>,
    theta_end: Option<String>,
    time_windows: Option<String>,
    task_frame: Option<String>,
    (path_residual, task_blend): (Option<usize>, Option<bool>),
) -> PyResult<TrainKwargs> {
    Ok(TrainKwargs {
        n_components,
        preset,
        hyper,
        kernel,
        seed,
        n_threads,
        communication: communication_of(communication)?,
        gmr_refit: gmr_refit.unwrap_or_else(|| "preset".into()),
        theta_end: theta_end.unwrap_or_else(|| "preset".into()),
        time_windows: time_windows.unwrap_or_else(|| "preset".into()),
        task_frame,
        path_residual,
        task_blend,
    })
}

/// A prediction of query `i` (row `q` of the batch).
pub(crate) type BatchPredict<'a> =
    dyn Fn(usize, &[f64]) -> Result<Prediction, mpfuse::MpfuseError> + Sync + 'a;

/// `predict` at every row of `tasks` with one GIL release, as prediction dicts.
pub(crate) fn batch_dicts<'py>(
    py: Python<'py>,
    tasks: &DMatrix<f64>,
    meta: &LibraryMeta,
    predict: &BatchPredict<'_>,
) -> PyResult<Bound<'py, PyList>> {
    let preds = run(py, Context::Input, || {
        (0..tasks.nrows())
            .map(|i| predict(i, &tasks.row(i).iter().copied().collect::<Vec<f64>>()))
            .collect::<Result<Vec<_>, mpfuse::MpfuseError>>()
    })?;
    let out = PyList::empty(py);
    for p in &preds {
        out.append(prediction_dict(py, p, meta)?)?;
    }
    Ok(out)
}

fn expert_dict<'py>(
    py: Python<'py>,
    name: Option<&str>,
    e: &ExpertPrediction,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("name", name)?;
    d.set_item("theta", array1(py, e.theta.clone()))?;
    d.set_item("latent_variance", e.latent_variance)?;
    d.set_item("interval_95", e.interval_95)?;
    d.set_item("weight", e.weight)?;
    d.set_item("kind", e.kind.name())?;
    d.set_item("coefficient", e.coefficient)?;
    d.set_item("information_share", e.information_share)?;
    d.set_item("variance_reduction", e.variance_reduction)?;
    d.set_item("local_reduction", e.local_reduction)?;
    Ok(d)
}

/// The competence of a prediction (dataset indices become names).
fn competence_dict<'py>(
    py: Python<'py>,
    p: &Prediction,
    meta: &LibraryMeta,
) -> PyResult<Bound<'py, PyDict>> {
    let c = &p.competence;
    let name = |k: usize| meta.datasets.get(k).cloned();
    let d = PyDict::new(py);
    d.set_item("informed", c.informed)?;
    d.set_item("best_local_reduction", c.best_local_reduction)?;
    d.set_item("best_expert", c.best_expert.and_then(name))?;
    d.set_item("threshold", c.threshold)?;
    let nearest = PyList::empty(py);
    for n in &c.nearest {
        let nd = PyDict::new(py);
        nd.set_item("dataset", name(n.dataset))?;
        nd.set_item("distance", n.distance)?;
        nd.set_item("distance_task_units", n.distance_raw)?;
        nd.set_item("task", array1(py, n.task.clone()))?;
        nearest.append(nd)?;
    }
    d.set_item("nearest", nearest)?;
    Ok(d)
}

fn trajectory_arrays<'py>(
    py: Python<'py>,
    mean: &DMatrix<f64>,
    cov: &[DMatrix<f64>],
    d: &Bound<'py, PyDict>,
) -> PyResult<()> {
    let o = mean.ncols();
    d.set_item("mean", from_matrix(py, mean))?;
    d.set_item("cov", stack(py, cov, o, o))?;
    Ok(())
}

/// `orientation` (S × 4 quaternions `w, x, y, z`) and `orientation_cov` (S × 3 × 3 tangent
/// covariances), or `None` for both when the library learned no orientation.
fn orientation_arrays<'py>(
    py: Python<'py>,
    o: Option<&mpfuse::framework::OrientationTrajectory>,
    d: &Bound<'py, PyDict>,
) -> PyResult<()> {
    match o {
        Some(o) => {
            let n = o.quats.len();
            let q: Vec<f64> = o.quats.iter().flatten().copied().collect();
            d.set_item("orientation", array2(py, n, 4, q))?;
            let covs: Vec<DMatrix<f64>> = o
                .cov
                .iter()
                .map(|c| DMatrix::from_fn(3, 3, |i, j| c[(i, j)]))
                .collect();
            d.set_item("orientation_cov", stack(py, &covs, 3, 3))?;
        }
        None => {
            d.set_item("orientation", py.None())?;
            d.set_item("orientation_cov", py.None())?;
        }
    }
    Ok(())
}

/// A prediction as a dict of numpy arrays and numbers (the Python layer makes it a dataclass).
pub(crate) fn prediction_dict<'py>(
    py: Python<'py>,
    p: &Prediction,
    meta: &LibraryMeta,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("times", array1(py, p.trajectory.times.clone()))?;
    trajectory_arrays(py, &p.trajectory.mean, &p.trajectory.cov, &d)?;
    orientation_arrays(py, p.trajectory.orientation.as_ref(), &d)?;
    d.set_item("theta", array1(py, p.theta.clone()))?;
    d.set_item("theta_var", array1(py, p.theta_var.clone()))?;
    d.set_item("rule", p.fusion.rule.name())?;
    d.set_item("fallback_rule", p.fusion.fallback_rule.name())?;
    d.set_item("fallback", p.fusion.fallback.clone())?;
    d.set_item("n_fallback", p.fusion.n_fallback())?;
    d.set_item("n_clamped_beta", p.fusion.n_clamped_beta)?;
    d.set_item("n_variance_floored", p.n_variance_floored)?;
    d.set_item("n_decode_clamped", p.n_decode_clamped)?;
    d.set_item("base_coefficient", p.base_coefficient)?;
    d.set_item("competence", competence_dict(py, p, meta)?)?;
    let experts = PyList::empty(py);
    for (k, e) in p.experts.iter().enumerate() {
        experts.append(expert_dict(
            py,
            meta.datasets.get(k).map(String::as_str),
            e,
        )?)?;
    }
    d.set_item("experts", experts)?;
    match &p.communication {
        Some(c) => d.set_item("communication", expert_dict(py, Some("communication"), c)?)?,
        None => d.set_item("communication", py.None())?,
    }
    match &p.band {
        Some(b) => {
            let bd = PyDict::new(py);
            trajectory_arrays(py, &b.mean, &b.cov, &bd)?;
            bd.set_item(
                "orientation_cov",
                match &b.orientation {
                    Some(o) => {
                        let covs: Vec<DMatrix<f64>> = o
                            .cov
                            .iter()
                            .map(|c| DMatrix::from_fn(3, 3, |i, j| c[(i, j)]))
                            .collect();
                        stack(py, &covs, 3, 3).into_any()
                    }
                    None => py.None().into_bound(py),
                },
            )?;
            bd.set_item("n_points", b.n_points)?;
            d.set_item("band", bd)?;
        }
        None => d.set_item("band", py.None())?,
    }
    let g = &p.gmm;
    let means: Vec<f64> = g
        .components()
        .iter()
        .flat_map(|c| c.mean().iter().copied())
        .collect();
    let covs: Vec<_> = g.components().iter().map(|c| c.cov().clone()).collect();
    d.set_item(
        "gmm",
        (
            array1(py, g.weights().to_vec()),
            array2(py, g.n_components(), g.dim(), means),
            stack(py, &covs, g.dim(), g.dim()),
        ),
    )?;
    Ok(d)
}

impl NativeLibrary {
    fn library(&self) -> &Library {
        &self.model.library
    }

    /// The library with its metadata.
    pub(crate) fn model(&self) -> &LibraryModel {
        &self.model
    }

    /// A Python library of `model`.
    pub(crate) fn from_model(model: LibraryModel) -> Self {
        Self { model }
    }

    fn check_task(&self, task: &[f64]) -> Result<(), mpfuse::MpfuseError> {
        let m = &self.model.meta;
        if task.len() != m.task_dim {
            return Err(input(format!(
                "the task has {} values, the library was trained on task vectors of {}{}",
                task.len(),
                m.task_dim,
                if m.task_names.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", m.task_names.join(", "))
                }
            )));
        }
        Ok(())
    }

    pub(crate) fn options(
        fusion: &str,
        steps: usize,
        times: Option<Vec<f64>>,
        band: bool,
    ) -> Result<PredictOptions, mpfuse::MpfuseError> {
        if times.is_none() && steps == 0 {
            return Err(input("steps must be at least 1"));
        }
        Ok(PredictOptions::new(rule_of(fusion)?)
            .with_times(match times {
                Some(t) => TimeGrid::Given(t),
                None => TimeGrid::Uniform { n_steps: steps },
            })
            .with_band(band.then_some(BandMethod::SigmaPoints)))
    }
}

#[pymethods]
impl NativeLibrary {
    /// Trains a library on `datasets`: a list of `(name, [(samples, task, frames), ...])`,
    /// `frames` a list of `(A rows, b)`; `task_frame` is the JSON of a manifest's `task_frame`.
    #[staticmethod]
    #[pyo3(signature = (datasets, n_components, preset, hyper, kernel, seed, n_threads, communication=None, columns=None, task_names=None, name=None, gmr_refit=None, theta_end=None, time_windows=None, task_frame=None, path_residual=None, task_blend=None))]
    #[allow(clippy::too_many_arguments)]
    fn train(
        py: Python<'_>,
        datasets: Vec<(String, PyDemos<'_>)>,
        n_components: usize,
        preset: String,
        hyper: String,
        kernel: String,
        seed: u64,
        n_threads: usize,
        communication: Option<&Bound<'_, PyAny>>,
        columns: Option<Vec<String>>,
        task_names: Option<Vec<String>>,
        name: Option<String>,
        gmr_refit: Option<String>,
        theta_end: Option<String>,
        time_windows: Option<String>,
        task_frame: Option<String>,
        path_residual: Option<usize>,
        task_blend: Option<bool>,
    ) -> PyResult<NativeLibrary> {
        let kw = kwargs(
            n_components,
            preset,
            hyper,
            kernel,
            seed,
            n_threads,
            communication,
            gmr_refit,
            theta_end,
            time_windows,
            task_frame,
            (path_residual, task_blend),
        )?;
        let opts = quick(Context::Input, || train_options(&kw))?;
        let sets: Vec<Dataset> = quick(Context::Input, || datasets_of(&datasets))?;
        let dim = datasets
            .first()
            .and_then(|(_, d)| d.first())
            .map_or(0, |(a, _, _, _)| a.shape()[1]);
        let task_dim = datasets
            .first()
            .and_then(|(_, d)| d.first())
            .map_or(0, |(_, q, _, _)| q.len());
        let meta = LibraryMeta {
            name,
            datasets: datasets.iter().map(|(n, _)| n.clone()).collect(),
            n_demos: sets.iter().map(Dataset::n_demos).collect(),
            task_names: task_names.unwrap_or_default(),
            task_dim,
            task_yaw: None,
            columns: columns.unwrap_or_else(|| default_columns(dim)),
        };
        run(py, Context::Input, move || {
            if sets.is_empty() {
                // the framework's own error for an empty library
                Library::train(&opts.library_params(0)?, &sets)?;
            }
            if meta.columns.len() != dim {
                return Err(input(format!(
                    "{} column names for samples of {dim} columns",
                    meta.columns.len()
                )));
            }
            if !meta.task_names.is_empty() && meta.task_names.len() != task_dim {
                return Err(input(format!(
                    "{} task names for task vectors of {task_dim}",
                    meta.task_names.len()
                )));
            }
            Ok(NativeLibrary {
                model: opts.train_datasets(meta, &sets)?,
            })
        })
    }

    /// Trains a library on a manifest's demonstrations (as `mpfuse train`).
    #[staticmethod]
    #[pyo3(signature = (path, n_components, preset, hyper, kernel, seed, n_threads, communication=None, gmr_refit=None, theta_end=None, time_windows=None, task_frame=None, path_residual=None, task_blend=None))]
    #[allow(clippy::too_many_arguments)]
    fn from_manifest(
        py: Python<'_>,
        path: PathBuf,
        n_components: usize,
        preset: String,
        hyper: String,
        kernel: String,
        seed: u64,
        n_threads: usize,
        communication: Option<&Bound<'_, PyAny>>,
        gmr_refit: Option<String>,
        theta_end: Option<String>,
        time_windows: Option<String>,
        task_frame: Option<String>,
        path_residual: Option<usize>,
        task_blend: Option<bool>,
    ) -> PyResult<NativeLibrary> {
        let kw = kwargs(
            n_components,
            preset,
            hyper,
            kernel,
            seed,
            n_threads,
            communication,
            gmr_refit,
            theta_end,
            time_windows,
            task_frame,
            (path_residual, task_blend),
        )?;
        let opts = quick(Context::Input, || train_options(&kw))?;
        run(py, Context::Input, move || {
            let manifest = Manifest::load(&path)?;
            Ok(NativeLibrary {
                model: opts.train_manifest(&manifest, &|_| {})?,
            })
        })
    }

    /// Predicts the fused trajectory for task parameters `task`.
    #[pyo3(signature = (task, fusion, steps, band, times=None))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        task: Vec<f64>,
        fusion: &str,
        steps: usize,
        band: bool,
        times: Option<Vec<f64>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let p = run(py, Context::Input, || {
            self.check_task(&task)?;
            let opts = Self::options(fusion, steps, times, band)?;
            Ok(self.library().predict(&task, &opts)?)
        })?;
        prediction_dict(py, &p, &self.model.meta)
    }

    /// Predictions for every row of `tasks` (one GIL release for all of them).
    #[pyo3(signature = (tasks, fusion, steps, band, times=None))]
    fn predict_batch<'py>(
        &self,
        py: Python<'py>,
        tasks: PyReadonlyArray2<'_, f64>,
        fusion: &str,
        steps: usize,
        band: bool,
        times: Option<Vec<f64>>,
    ) -> PyResult<Bound<'py, PyList>> {
        let opts = quick(Context::Input, || Self::options(fusion, steps, times, band))?;
        batch_dicts(py, &matrix(&tasks), &self.model.meta, &|_, q| {
            self.check_task(q)?;
            Ok(self.library().predict(q, &opts)?)
        })
    }

    /// Splits the library into `n` shard libraries of contiguous datasets, each a complete
    /// library (issue 22).
    #[pyo3(name = "into_shards")]
    fn shards(&self, py: Python<'_>, n: usize) -> PyResult<Vec<NativeLibrary>> {
        let model = self.model.clone();
        let shards = run(py, Context::Input, move || model.into_shards(n))?;
        Ok(shards
            .into_iter()
            .map(|model| NativeLibrary { model })
            .collect())
    }

    /// Adds a dataset as a new expert (the others are not retrained); returns its index.
    fn add_dataset(&mut self, py: Python<'_>, name: String, demos: PyDemos<'_>) -> PyResult<usize> {
        let set = quick(Context::Input, || datasets_of(&[(name.clone(), demos)]))?.remove(0);
        let model = &mut self.model;
        run(py, Context::Input, move || {
            let k = model.library.add_dataset(&set)?;
            model.meta.datasets.push(name);
            model.meta.n_demos.push(set.n_demos());
            Ok(k)
        })
    }

    /// Number of experts.
    #[getter]
    fn n_experts(&self) -> usize {
        self.library().n_experts()
    }

    /// GMM components per demonstration.
    #[getter]
    fn n_components(&self) -> usize {
        self.library().params().n_components
    }

    /// Dataset names, in expert order.
    #[getter]
    fn dataset_names(&self) -> Vec<String> {
        self.model.meta.datasets.clone()
    }

    /// Demonstrations per dataset.
    #[getter]
    fn n_demos(&self) -> Vec<usize> {
        self.model.meta.n_demos.clone()
    }

    /// Length of the task vector.
    #[getter]
    fn task_dim(&self) -> usize {
        self.model.meta.task_dim
    }

    /// Names of the task parameters (may be empty).
    #[getter]
    fn task_names(&self) -> Vec<String> {
        self.model.meta.task_names.clone()
    }

    /// Sample columns (`t, x, y[, z]`).
    #[getter]
    fn columns(&self) -> Vec<String> {
        self.model.meta.columns.clone()
    }

    /// The library's name (from the manifest), if any.
    #[getter]
    fn name(&self) -> Option<String> {
        self.model.meta.name.clone()
    }

    /// Time range of the training demonstrations.
    #[getter]
    fn time_range(&self) -> (f64, f64) {
        self.library().time_range()
    }

    /// Whether GRBCM can run (a communication expert was trained).
    #[getter]
    fn has_communication(&self) -> bool {
        self.library().has_communication()
    }

    /// Per expert, per GP (one for the paper's joint GP, one per Θ entry by default):
    /// `(signal_variance, length_scales, noise_variance)` (standardised units).
    #[getter]
    fn hyperparameters(&self) -> Vec<Vec<(f64, Vec<f64>, f64)>> {
        self.library()
            .experts()
            .iter()
            .map(|e| {
                e.hyperparameters()
                    .iter()
                    .map(|h| (h.signal_variance, h.length_scales.clone(), h.noise_variance))
                    .collect()
            })
            .collect()
    }

    /// The training report as JSON.
    #[getter]
    fn report_json(&self) -> String {
        serde_json::to_string(self.library().report()).unwrap_or_default()
    }

    /// The JSON summary `mpfuse inspect` prints.
    #[getter]
    fn summary_json(&self) -> String {
        self.model.summary().to_string()
    }

    /// Writes the library file (the format of `mpfuse train`).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        run(py, Context::ModelFile, || {
            mpfuse::io::save_model(&path, &self.model)
        })
    }

    /// Reads a library file (written by `mpfuse train` or `save`).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<NativeLibrary> {
        run(py, Context::ModelFile, || {
            Ok(NativeLibrary {
                model: mpfuse::io::load_model(&path)?,
            })
        })
    }

    /// The library with its first expert only (what fuses other shards' outputs).
    fn head(&self, py: Python<'_>) -> PyResult<NativeLibrary> {
        run(py, Context::Input, || {
            Ok(NativeLibrary {
                model: self.model.head()?,
            })
        })
    }

    /// The model-file bytes (for pickling).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let b = run(py, Context::ModelFile, || {
            Ok(mpfuse::io::encode(&self.model)?)
        })?;
        Ok(PyBytes::new(py, &b))
    }

    /// A library from model-file bytes.
    #[staticmethod]
    fn from_bytes(py: Python<'_>, b: Vec<u8>) -> PyResult<NativeLibrary> {
        run(py, Context::ModelFile, move || {
            Ok(NativeLibrary {
                model: mpfuse::io::decode(&b)?,
            })
        })
    }
}

/// Shards of one library that predict as the whole library (`mpfuse::shards::ShardedModel`).
#[pyclass(module = "mpfuse._native", name = "NativeShardedLibrary")]
pub(crate) struct NativeShardedLibrary {
    model: ShardedModel,
}

#[pymethods]
impl NativeShardedLibrary {
    /// Shards of one training, in order.
    #[new]
    fn new(py: Python<'_>, shards: Vec<PyRef<'_, NativeLibrary>>) -> PyResult<Self> {
        let models: Vec<LibraryModel> = shards.iter().map(|s| s.model.clone()).collect();
        run(py, Context::Input, move || {
            Ok(NativeShardedLibrary {
                model: ShardedModel::new(models)?,
            })
        })
    }

    /// Reads shard files (`mpfuse train --shards`, `Library.save` of a shard).
    #[staticmethod]
    fn load(py: Python<'_>, paths: Vec<PathBuf>) -> PyResult<Self> {
        run(py, Context::ModelFile, move || {
            Ok(NativeShardedLibrary {
                model: ShardedModel::load(&paths)?,
            })
        })
    }

    /// The fused prediction at `task` over every shard.
    #[pyo3(signature = (task, fusion, steps, band, times=None))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        task: Vec<f64>,
        fusion: &str,
        steps: usize,
        band: bool,
        times: Option<Vec<f64>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let p = run(py, Context::Input, || {
            let opts = NativeLibrary::options(fusion, steps, times, band)?;
            self.model.predict(&task, &opts)
        })?;
        prediction_dict(py, &p, self.model.meta())
    }

    /// Predictions for every row of `tasks` (one GIL release for all of them).
    #[pyo3(signature = (tasks, fusion, steps, band, times=None))]
    fn predict_batch<'py>(
        &self,
        py: Python<'py>,
        tasks: PyReadonlyArray2<'_, f64>,
        fusion: &str,
        steps: usize,
        band: bool,
        times: Option<Vec<f64>>,
    ) -> PyResult<Bound<'py, PyList>> {
        let opts = quick(Context::Input, || {
            NativeLibrary::options(fusion, steps, times, band)
        })?;
        batch_dicts(py, &matrix(&tasks), self.model.meta(), &|_, q| {
            self.model.predict(q, &opts)
        })
    }

    /// Number of experts over all shards.
    #[getter]
    fn n_experts(&self) -> usize {
        self.model.library().n_experts()
    }

    /// Number of shards.
    #[getter]
    fn n_shards(&self) -> usize {
        self.model.library().shards().len()
    }

    /// Dataset names, in shard order.
    #[getter]
    fn dataset_names(&self) -> Vec<String> {
        self.model.meta().datasets.clone()
    }

    /// The shards joined into one library.
    fn to_library(&self, py: Python<'_>) -> PyResult<NativeLibrary> {
        let model = self.model.clone();
        run(py, Context::Input, move || {
            Ok(NativeLibrary {
                model: model.into_model()?,
            })
        })
    }
}
