//! The native half of `mpfuse.distributed`: staged training and prediction parts as bytes that
//! Dask moves between processes (`mpfuse::distributed`).
//!
//! Every message crosses as the facade's tagged, CRC-checked bytes, so a worker that receives
//! the wrong or a damaged message raises an `MpfuseError` saying which it expected. The heavy
//! calls release the GIL.

use std::path::PathBuf;

use mpfuse::distributed::{MessageKind, ShardTrainer, ShardedHead, decode, encode, shard_outputs};
use mpfuse::framework::{Directive, PlanStep, ShardOutputs, ShardSummary, TrainPlan};
use mpfuse::io::{FrameSpec, Manifest};
use mpfuse::models::{LibraryMeta, rigid_frames};
use numpy::PyReadonlyArray2;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyList};

use crate::convert::matrix;
use crate::errors::{Context, input, quick, run};
use crate::library::{
    NativeLibrary, PyDemos, PyFrame, batch_dicts, default_columns, kwargs, prediction_dict,
};
use crate::params::train_options;

/// The training parameters, metadata, dataset names and demonstration counts of a manifest
/// trained with these keyword arguments (as `Library.from_manifest`).
#[pyfunction]
#[pyo3(signature = (path, n_components, preset, hyper, kernel, seed, n_threads, communication=None, gmr_refit=None, theta_end=None, time_windows=None, task_frame=None, path_residual=None, task_blend=None))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub(crate) fn plan_manifest<'py>(
    py: Python<'py>,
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
) -> PyResult<(
    Bound<'py, PyBytes>,
    Bound<'py, PyBytes>,
    Vec<String>,
    Vec<usize>,
)> {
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
    let (params, meta, names, n_demos) = run(py, Context::Input, move || {
        let m = Manifest::load(&path)?;
        let meta = opts.manifest_meta(&m);
        let params = encode(MessageKind::Params, &opts.manifest_params(&m)?)?;
        let names = meta.datasets.clone();
        let n_demos = meta.n_demos.clone();
        Ok((params, encode(MessageKind::Meta, &meta)?, names, n_demos))
    })?;
    Ok((
        PyBytes::new(py, &params),
        PyBytes::new(py, &meta),
        names,
        n_demos,
    ))
}

/// The training parameters and metadata of datasets given as arrays (as `Library.train`):
/// `n_demos` demonstrations in all, samples of `dim` columns, tasks of `task_dim`.
#[pyfunction]
#[pyo3(signature = (n_demos, dim, task_dim, n_components, preset, hyper, kernel, seed, n_threads, communication=None, columns=None, task_names=None, name=None, gmr_refit=None, theta_end=None, time_windows=None, task_frame=None, path_residual=None, task_blend=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn plan_arrays<'py>(
    py: Python<'py>,
    n_demos: usize,
    dim: usize,
    task_dim: usize,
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
) -> PyResult<(Bound<'py, PyBytes>, Bound<'py, PyBytes>)> {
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
    let (params, meta) = run(py, Context::Input, move || {
        let meta = LibraryMeta {
            name,
            task_names: task_names.unwrap_or_default(),
            task_dim,
            task_yaw: opts.task_frame.as_ref().and_then(|tf| tf.yaw),
            columns: columns.unwrap_or_else(|| default_columns(dim)),
            ..LibraryMeta::default()
        };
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
        Ok((
            encode(MessageKind::Params, &opts.library_params(n_demos)?)?,
            encode(MessageKind::Meta, &meta)?,
        ))
    })?;
    Ok((PyBytes::new(py, &params), PyBytes::new(py, &meta)))
}

fn specs_of(frames: &[PyFrame]) -> Vec<FrameSpec> {
    frames
        .iter()
        .map(|(m, b)| FrameSpec::with_matrix(b.clone(), m.clone()))
        .collect()
}

/// Which explicit frames a library of these demonstrations keeps: `frames[dataset][demo]` is a
/// demonstration's list of `(A rows, b)`.
#[pyfunction]
pub(crate) fn rigid_mask(frames: Vec<Vec<Vec<PyFrame>>>) -> Vec<bool> {
    let specs: Vec<Vec<Vec<FrameSpec>>> = frames
        .iter()
        .map(|ds| ds.iter().map(|f| specs_of(f)).collect())
        .collect();
    rigid_frames(
        specs
            .iter()
            .map(|ds| ds.iter().map(Vec::as_slice).collect::<Vec<_>>()),
    )
}

/// One shard's training state, kept where its data is (picklable: `to_bytes` / `from_bytes`).
#[pyclass(module = "mpfuse._native", name = "NativeShardTrainer")]
pub(crate) struct NativeShardTrainer {
    inner: ShardTrainer,
}

#[pymethods]
impl NativeShardTrainer {
    /// Shard `shard` with datasets `(name, [(samples, task, frames), ...])` from the library's
    /// dataset `first` on; `rigid` from `rigid_mask` over the whole library.
    #[staticmethod]
    fn from_arrays(
        py: Python<'_>,
        params: Vec<u8>,
        datasets: Vec<(String, PyDemos<'_>)>,
        rigid: Vec<bool>,
        first: usize,
        shard: usize,
    ) -> PyResult<Self> {
        let names: Vec<String> = datasets.iter().map(|(n, _)| n.clone()).collect();
        let arrays = datasets
            .iter()
            .map(|(_, demos)| {
                demos
                    .iter()
                    .map(|(a, q, f, _)| (matrix(a), q.clone(), specs_of(f)))
                    .collect()
            })
            .collect();
        let mut sets = mpfuse::models::framework_datasets_masked(arrays, &rigid);
        quick(Context::Input, || {
            crate::library::set_orientations(&datasets, &mut sets)
        })?;
        run(py, Context::Input, move || {
            let params = decode(MessageKind::Params, &params)?;
            Ok(Self {
                inner: ShardTrainer::from_datasets(&params, names, sets, first, shard)?,
            })
        })
    }

    /// Shard `shard` with the manifest's datasets `lo..hi`, read from their files here.
    #[staticmethod]
    fn from_manifest(
        py: Python<'_>,
        params: Vec<u8>,
        path: PathBuf,
        lo: usize,
        hi: usize,
        shard: usize,
    ) -> PyResult<Self> {
        run(py, Context::Input, move || {
            let params = decode(MessageKind::Params, &params)?;
            let m = Manifest::load(&path)?;
            Ok(Self {
                inner: ShardTrainer::from_manifest(&params, &m, lo..hi, shard)?,
            })
        })
    }

    /// What the coordinator needs of this stage (bytes).
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let b = run(py, Context::Input, || {
            encode(MessageKind::Summary, &self.inner.summary()?)
        })?;
        Ok(PyBytes::new(py, &b))
    }

    /// The next stage with the coordinator's directive (bytes); this state is unchanged.
    fn apply(&self, py: Python<'_>, directive: Vec<u8>) -> PyResult<Self> {
        run(py, Context::Input, || {
            let d: Directive = decode(MessageKind::Directive, &directive)?;
            Ok(Self {
                inner: self.inner.apply(&d)?,
            })
        })
    }

    /// The shard library: its experts fitted with the template, with the library's metadata.
    fn finish(&self, py: Python<'_>, template: Vec<u8>, meta: Vec<u8>) -> PyResult<NativeLibrary> {
        run(py, Context::Input, || {
            let t = decode(MessageKind::Template, &template)?;
            let meta = decode(MessageKind::Meta, &meta)?;
            Ok(NativeLibrary::from_model(self.inner.finish(&t, &meta)?))
        })
    }

    /// Number of datasets of the shard.
    #[getter]
    fn n_datasets(&self) -> usize {
        self.inner.training().n_datasets()
    }

    /// Index in the library of the shard's first dataset.
    #[getter]
    fn first(&self) -> usize {
        self.inner.training().first()
    }

    /// The state as bytes (for pickling).
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let b = run(py, Context::Input, || {
            encode(MessageKind::Trainer, &self.inner)
        })?;
        Ok(PyBytes::new(py, &b))
    }

    /// A state from `to_bytes`.
    #[staticmethod]
    fn from_bytes(py: Python<'_>, b: Vec<u8>) -> PyResult<Self> {
        run(py, Context::Input, move || {
            Ok(Self {
                inner: decode(MessageKind::Trainer, &b)?,
            })
        })
    }
}

/// The coordinator of a staged training (on the client).
#[pyclass(module = "mpfuse._native", name = "NativeTrainPlan")]
pub(crate) struct NativeTrainPlan {
    plan: TrainPlan,
}

#[pymethods]
impl NativeTrainPlan {
    /// The plan for these training parameters (bytes of `plan_manifest` / `plan_arrays`).
    #[new]
    fn new(py: Python<'_>, params: Vec<u8>) -> PyResult<Self> {
        run(py, Context::Input, move || {
            Ok(Self {
                plan: TrainPlan::new(&decode(MessageKind::Params, &params)?),
            })
        })
    }

    /// Takes every shard's summary (bytes, shard order): `(False, directive)` for the next
    /// stage, `(True, template)` when the shards are to fit their experts.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        summaries: Vec<Vec<u8>>,
    ) -> PyResult<(bool, Bound<'py, PyBytes>)> {
        let plan = &mut self.plan;
        let (done, b) = run(py, Context::Input, move || {
            let sums = summaries
                .iter()
                .map(|s| decode::<ShardSummary>(MessageKind::Summary, s))
                .collect::<Result<Vec<_>, _>>()?;
            Ok(match plan.step(&sums)? {
                PlanStep::Apply(d) => (false, encode(MessageKind::Directive, &d)?),
                PlanStep::Finish(t) => (true, encode(MessageKind::Template, &*t)?),
            })
        })?;
        Ok((done, PyBytes::new(py, &b)))
    }
}

/// A shard's outputs at every row of `tasks` (bytes): what a worker returns for a
/// prediction; `offset` is the index of the shard's first expert in the library.
#[pyfunction]
#[pyo3(signature = (shard, offset, tasks, fusion, steps, band, times=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn outputs<'py>(
    py: Python<'py>,
    shard: PyRef<'_, NativeLibrary>,
    offset: usize,
    tasks: PyReadonlyArray2<'_, f64>,
    fusion: &str,
    steps: usize,
    band: bool,
    times: Option<Vec<f64>>,
) -> PyResult<Bound<'py, PyBytes>> {
    let q = matrix(&tasks);
    let model = shard.model();
    let b = run(py, Context::Input, || {
        let opts = NativeLibrary::options(fusion, steps, times, band)?;
        let parts = (0..q.nrows())
            .map(|i| {
                let row: Vec<f64> = q.row(i).iter().copied().collect();
                shard_outputs(model, offset, &row, &opts)
            })
            .collect::<Result<Vec<ShardOutputs>, _>>()?;
        encode(MessageKind::Outputs, &parts)
    })?;
    Ok(PyBytes::new(py, &b))
}

/// What the client keeps to fuse the shards' outputs: one shard and the joined metadata.
#[pyclass(module = "mpfuse._native", name = "NativeShardedHead")]
pub(crate) struct NativeShardedHead {
    head: ShardedHead,
}

impl NativeShardedHead {
    /// Every shard's outputs (bytes, shard order) as one list per query.
    fn by_query(
        &self,
        parts: &[Vec<u8>],
        n: usize,
    ) -> Result<Vec<Vec<ShardOutputs>>, mpfuse::MpfuseError> {
        let mut per_query: Vec<Vec<ShardOutputs>> = vec![Vec::with_capacity(parts.len()); n];
        for p in parts {
            let outs: Vec<ShardOutputs> = decode(MessageKind::Outputs, p)?;
            if outs.len() != n {
                return Err(input(format!(
                    "a shard's outputs for {} queries, expected {n}",
                    outs.len()
                )));
            }
            for (q, o) in per_query.iter_mut().zip(outs) {
                q.push(o);
            }
        }
        Ok(per_query)
    }
}

#[pymethods]
impl NativeShardedHead {
    /// The head from shard `head` and every dataset's name and demonstration count.
    #[new]
    fn new(
        py: Python<'_>,
        head: PyRef<'_, NativeLibrary>,
        datasets: Vec<String>,
        n_demos: Vec<usize>,
    ) -> PyResult<Self> {
        let model = head.model().clone();
        run(py, Context::Input, move || {
            let meta = LibraryMeta {
                datasets,
                n_demos,
                ..model.meta.clone()
            };
            Ok(Self {
                head: ShardedHead::new(model, meta)?,
            })
        })
    }

    /// The fused prediction at `task` from every shard's `outputs` (bytes, shard order).
    #[pyo3(signature = (parts, task, fusion, steps, band, times=None))]
    #[allow(clippy::too_many_arguments)]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        parts: Vec<Vec<u8>>,
        task: Vec<f64>,
        fusion: &str,
        steps: usize,
        band: bool,
        times: Option<Vec<f64>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let p = run(py, Context::Input, || {
            let opts = NativeLibrary::options(fusion, steps, times, band)?;
            let per = self.by_query(&parts, 1)?;
            Ok(self.head.predict(&per[0], &task, &opts)?.0)
        })?;
        prediction_dict(py, &p, self.head.meta())
    }

    /// The fused predictions at every row of `tasks` from every shard's `outputs` for them.
    #[pyo3(signature = (parts, tasks, fusion, steps, band, times=None))]
    #[allow(clippy::too_many_arguments)]
    fn predict_batch<'py>(
        &self,
        py: Python<'py>,
        parts: Vec<Vec<u8>>,
        tasks: PyReadonlyArray2<'_, f64>,
        fusion: &str,
        steps: usize,
        band: bool,
        times: Option<Vec<f64>>,
    ) -> PyResult<Bound<'py, PyList>> {
        let q = matrix(&tasks);
        let (opts, per) = quick(Context::Input, || {
            Ok((
                NativeLibrary::options(fusion, steps, times, band)?,
                self.by_query(&parts, q.nrows())?,
            ))
        })?;
        batch_dicts(py, &q, self.head.meta(), &|i, row| {
            Ok(self.head.predict(&per[i], row, &opts)?.0)
        })
    }

    /// Number of experts of the library.
    #[getter]
    fn n_experts(&self) -> usize {
        self.head.meta().datasets.len()
    }
}
