//! `mpfuse.evaluate` and the folds of `mpfuse.distributed.evaluate`: cross-validation of a
//! manifest's library (`mpfuse::evaluate`, the CLI's `mpfuse evaluate`), whole or fold by fold.

use std::path::PathBuf;

use mpfuse::MpfuseError;
use mpfuse::evaluate::{EvalData, EvalPlan, EvaluateOptions, Fold, Folds, TpGmmMode};
use mpfuse::io::Manifest;
use pyo3::prelude::*;
use pyo3::types::PyList;

use crate::errors::{Context, input, quick, run};
use crate::library::{kwargs, rule_of};
use crate::params::train_options;

/// `v` as JSON (the CLI's `--json`), a JSON error as an input error.
macro_rules! to_json {
    ($v:expr) => {
        serde_json::to_string($v).map_err(|e| input(format!("cannot write JSON: {e}")))
    };
}

/// The evaluation's data and options (what every fold task rebuilds from the same arguments).
fn setup(
    path: &PathBuf,
    opts: &mpfuse::train::TrainOptions,
    eval: &EvalArgs,
) -> Result<(EvalData, EvaluateOptions), MpfuseError> {
    let manifest = Manifest::load(path)?;
    let mut data = EvalData::from_manifest(&manifest)?;
    if eval.normalise_time {
        data = data.with_normalised_time()?;
    }
    let mut o = EvaluateOptions::new(opts.library_params(data.n_demos())?);
    o.folds = match eval.folds.as_str() {
        "demo" => Folds::Demo,
        "dataset" => Folds::Dataset,
        other => {
            return Err(input(format!(
                "folds must be \"demo\" or \"dataset\", got {other:?}"
            )));
        }
    };
    o.rules = eval
        .fusion
        .as_ref()
        .map(|v| v.iter().map(|r| rule_of(r)).collect::<Result<Vec<_>, _>>())
        .transpose()?;
    o.experts = eval.experts;
    o.baselines = eval.baselines;
    o.promp = eval.promp;
    o.tpgmm = match eval.tpgmm.as_str() {
        "auto" => TpGmmMode::Auto,
        "on" => TpGmmMode::On,
        "off" => TpGmmMode::Off,
        other => {
            return Err(input(format!(
                "tpgmm must be \"auto\", \"on\" or \"off\", got {other:?}"
            )));
        }
    };
    o.seed = opts.seed;
    o.threads = opts.n_threads;
    Ok((data, o))
}

/// The evaluation's own arguments.
struct EvalArgs {
    folds: String,
    fusion: Option<Vec<String>>,
    experts: bool,
    tpgmm: String,
    baselines: bool,
    promp: bool,
    normalise_time: bool,
}

/// Cross-validates the manifest's library. `mode`: `"all"` (the whole evaluation as JSON, as
/// `mpfuse evaluate --json` prints it), `"count"` (the number of folds), `"folds"` (the folds
/// `indices`, each as JSON) or `"assemble"` (the evaluation from `folds_json`, every fold once).
#[pyfunction]
#[pyo3(signature = (path, n_components, preset, hyper, kernel, seed, n_threads, communication=None, gmr_refit=None, theta_end=None, time_windows=None, task_frame=None, path_residual=None, task_blend=None, folds="demo".to_string(), fusion=None, experts=true, tpgmm="auto".to_string(), baselines=true, promp=true, normalise_time=false, mode="all".to_string(), indices=None, folds_json=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn evaluate<'py>(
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
    folds: String,
    fusion: Option<Vec<String>>,
    experts: bool,
    tpgmm: String,
    baselines: bool,
    promp: bool,
    normalise_time: bool,
    mode: String,
    indices: Option<Vec<usize>>,
    folds_json: Option<Vec<String>>,
) -> PyResult<Bound<'py, PyAny>> {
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
    let eval = EvalArgs {
        folds,
        fusion,
        experts,
        tpgmm,
        baselines,
        promp,
        normalise_time,
    };
    enum Out {
        Text(String),
        Count(usize),
        Many(Vec<String>),
    }
    let out = run(py, Context::Input, move || {
        let (data, o) = setup(&path, &opts, &eval)?;
        Ok(match mode.as_str() {
            "all" => Out::Text(to_json!(&mpfuse::evaluate::evaluate(&data, &o, None)?)?),
            "count" => Out::Count(EvalPlan::new(&data, &o)?.n_folds()),
            "folds" => {
                let plan = EvalPlan::new(&data, &o)?;
                let idx = indices.ok_or_else(|| input("mode \"folds\" needs indices"))?;
                Out::Many(
                    idx.iter()
                        .map(|&i| to_json!(&plan.fold(&data, &o, i)))
                        .collect::<Result<_, _>>()?,
                )
            }
            "assemble" => {
                let plan = EvalPlan::new(&data, &o)?;
                let parts =
                    folds_json.ok_or_else(|| input("mode \"assemble\" needs folds_json"))?;
                let folds = parts
                    .iter()
                    .map(|t| {
                        serde_json::from_str::<Fold>(t)
                            .map_err(|e| input(format!("not a fold of this evaluation: {e}")))
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                Out::Text(to_json!(&plan.assemble(&data, &o, folds)?)?)
            }
            other => {
                return Err(input(format!(
                    "mode must be \"all\", \"count\", \"folds\" or \"assemble\", got {other:?}"
                )));
            }
        })
    })?;
    Ok(match out {
        Out::Text(t) => t.into_pyobject(py)?.into_any(),
        Out::Count(n) => n.into_pyobject(py)?.into_any(),
        Out::Many(v) => PyList::new(py, v)?.into_any(),
    })
}
