//! `mpfuse tpgmm fit` and `mpfuse tpgmm reproduce`: the TP-GMM baseline.

use std::process::ExitCode;

use mpfuse::io::Manifest;
use mpfuse::models::{TpGmmModel, column_range, table_matrix, tp_frame};
use mpfuse::tpgmm::{TpDemonstration, TpGmmInit, TpGmmParams};
use serde_json::json;

use super::{emit_trajectory, rapid_options};
use crate::cli::{TpInitArg, TpPresetArg, TpgmmFitArgs, TpgmmReproduceArgs};
use crate::out::{CliError, CliResult, print_json, save_model};

pub fn fit(a: &TpgmmFitArgs, json: bool) -> CliResult<ExitCode> {
    let manifest = Manifest::load(&a.manifest)?;
    if manifest.n_frames() == 0 {
        return Err(mpfuse::MpfuseError::Manifest {
            path: a.manifest.clone(),
            message: "the TP-GMM baseline needs `frames` for every demonstration".into(),
        }
        .into());
    }
    let datasets = manifest.load_demos()?;
    if let Some(name) = &a.dataset
        && !datasets.iter().any(|d| &d.name == name)
    {
        return Err(CliError::Usage(format!(
            "no dataset `{name}` in {}",
            a.manifest.display()
        )));
    }
    if datasets
        .iter()
        .any(|d| d.demos.iter().any(|m| m.orientation.is_some()))
    {
        eprintln!(
            "note: {}: the demonstrations' orientation columns are not used: `tpgmm fit` is the position TP-GMM (the pose TP-GMM, frames rotating the quaternions, is `mpfuse::tpgmm::PoseTpGmm` in the library)",
            a.manifest.display()
        );
    }
    let mut demos = Vec::new();
    let mut range = [f64::INFINITY, f64::NEG_INFINITY];
    let mut columns = Vec::new();
    for ds in datasets
        .iter()
        .filter(|d| a.dataset.as_ref().is_none_or(|n| n == &d.name))
    {
        for demo in &ds.demos {
            let dim = demo.table.n_cols();
            let frames = demo
                .spec
                .frames
                .iter()
                .map(|f| tp_frame(f, dim))
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| mpfuse::MpfuseError::Manifest {
                    path: a.manifest.clone(),
                    message: format!("{}: {e}", demo.spec.file.display()),
                })?;
            let r = column_range(&demo.table, 0);
            range = [range[0].min(r[0]), range[1].max(r[1])];
            columns.clone_from(&demo.table.columns);
            demos.push(TpDemonstration::new(table_matrix(&demo.table), frames));
        }
    }
    let params = fit_params(a);
    let model = params.fit(&demos)?;
    let report = model.report().clone();
    let file = TpGmmModel {
        columns,
        input_range: range,
        model,
    };
    save_model(&a.output, &file)?;
    if json {
        print_json(&json!({
            "n_components": file.model.n_components(),
            "n_frames": file.model.n_frames(),
            "n_demos": demos.len(),
            "columns": file.columns,
            "mean_log_likelihood": report.final_log_likelihood,
            "n_iter": report.n_iter,
            "converged": report.converged,
            "settings": {
                "preset": match a.preset {
                    TpPresetArg::Default => "default",
                    TpPresetArg::Pbdlib => "pbdlib",
                },
                "init": match params.init {
                    TpGmmInit::KMeans => "kmeans",
                    TpGmmInit::TimeBins => "time",
                    TpGmmInit::SampleBins => "bins",
                },
                "reg_covar": params.reg_covar,
                "init_reg": params.init_reg,
                "tol": params.tol,
                "min_iter": params.min_iter,
                "max_iter": params.max_iter,
            },
            "model": a.output.display().to_string(),
        }));
    } else {
        outln!(
            "TP-GMM with {} components and {} frames on {} demonstrations: mean log-likelihood {:.6}, {} EM iterations, {}",
            file.model.n_components(),
            file.model.n_frames(),
            demos.len(),
            report.final_log_likelihood,
            report.n_iter,
            if report.converged {
                "converged"
            } else {
                "not converged"
            }
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The EM settings: the preset, then every flag given.
fn fit_params(a: &TpgmmFitArgs) -> TpGmmParams {
    let mut p = match a.preset {
        TpPresetArg::Default => TpGmmParams::default(),
        TpPresetArg::Pbdlib => TpGmmParams::pbdlib(),
    };
    p.n_components = a.components;
    match a.init {
        None => {}
        Some(TpInitArg::Kmeans) => p.init = TpGmmInit::KMeans,
        Some(TpInitArg::Time) => p.init = TpGmmInit::TimeBins,
        Some(TpInitArg::Bins) => p.init = TpGmmInit::SampleBins,
    }
    p.reg_covar = a.reg_covar.unwrap_or(p.reg_covar);
    p.init_reg = a.init_reg.unwrap_or(p.init_reg);
    p.tol = a.tol.unwrap_or(p.tol);
    p.min_iter = a.min_iter.unwrap_or(p.min_iter);
    p.max_iter = a.max_iter.unwrap_or(p.max_iter);
    p.seed = a.seed;
    p
}

pub fn reproduce(a: &TpgmmReproduceArgs, json: bool) -> CliResult<ExitCode> {
    let file: TpGmmModel = mpfuse::io::load_model(&a.model)?;
    if a.frames.len() != file.model.n_frames() {
        return Err(CliError::Usage(format!(
            "the model has {} frames, {} --frame given",
            file.model.n_frames(),
            a.frames.len()
        )));
    }
    if a.steps == 0 {
        return Err(CliError::Usage("--steps must be at least 1".into()));
    }
    let frames = a
        .frames
        .iter()
        .map(|f| {
            file.frame(&f.0)
                .map_err(|e| CliError::Usage(format!("--frame: {e}")))
        })
        .collect::<CliResult<Vec<_>>>()?;
    let traj = file.reproduce_trajectory(&frames, a.steps)?;
    // The last frame is the task frame by convention (docs/formats.md).
    let yaw = a.frames.last().filter(|f| f.0.len() == 3).map(|f| f.0[2]);
    let rapid = rapid_options(
        &a.rapid,
        yaw,
        format!("TP-GMM reproduction of {}", a.model.display()),
    )?;
    let doc = serde_json::to_value(&traj).unwrap_or_default();
    emit_trajectory(
        &traj,
        a.output.as_deref(),
        a.format,
        &rapid,
        a.rapid.arm,
        json,
        doc,
    )?;
    Ok(ExitCode::SUCCESS)
}
