//! `mpfuse gmm fit` and `mpfuse gmm regress`.

use std::process::ExitCode;

use mpfuse::gmm::{GmmParams, Init};
use mpfuse::models::{GmmModel, column_range, table_matrix};
use serde_json::json;

use super::emit_trajectory;
use crate::cli::{GmmFitArgs, GmmRegressArgs, InitArg};
use crate::out::{CliError, CliResult, print_json, rows, save_model};

pub fn fit(a: &GmmFitArgs, json: bool) -> CliResult<ExitCode> {
    let mut table = mpfuse::io::read_table(&a.data, None)?;
    if let Some(cols) = &a.columns {
        let names: Vec<&str> = cols.iter().map(String::as_str).collect();
        table = table.select(&names)?;
    } else if let Some(t) = table.without_orientation()? {
        eprintln!(
            "note: {}: the orientation columns qw, qx, qy, qz are left out (a GMM over them as plain numbers would treat q and -q as two rotations; `mpfuse train` learns them on S3); name them with --columns to fit them anyway",
            a.data.display()
        );
        table = t;
    }
    let init = match a.init {
        InitArg::Kmeans => Init::KMeansPlusPlus,
        InitArg::Time => Init::TimeBins { dim: 0 },
    };
    // The table is already row-major, the layout EM works in: no copy.
    let fit = GmmParams::new(a.components)
        .init(init)
        .seed(a.seed)
        .max_iter(a.max_iter)
        .fit_row_major(&table.data, table.n_cols())?;
    // The fit's final pass is the returned mixture's mean log-likelihood on these rows when
    // its parameters are the mixture's to the bit and the components keep their order (the
    // sum over components runs in component order): then no second pass.
    let fitted_ll = fit.mean_log_likelihood_on_fitted();
    let (mut gmm, report) = fit.into_parts();
    let mut reordered = false;
    if matches!(a.init, InitArg::Time) {
        let order = gmm.sort_components_by(0)?;
        reordered = order.iter().enumerate().any(|(i, &c)| i != c);
    }
    let mean_ll = match fitted_ll {
        Some(ll) if !reordered => ll,
        _ => gmm.mean_log_likelihood(&table_matrix(&table))?,
    };
    let model = GmmModel {
        columns: table.columns.clone(),
        input_range: column_range(&table, 0),
        gmm,
    };
    if let Some(out) = &a.output {
        save_model(out, &model)?;
    }
    let gmm = &model.gmm;
    let means: Vec<Vec<f64>> = gmm
        .components()
        .iter()
        .map(|c| c.mean().iter().copied().collect())
        .collect();
    let covs: Vec<Vec<Vec<f64>>> = gmm.components().iter().map(|c| rows(c.cov())).collect();
    if json {
        print_json(&json!({
            "weights": gmm.weights(),
            "means": means,
            "covariances": covs,
            "mean_log_likelihood": mean_ll,
            "n_iter": report.n_iter,
            "converged": report.converged,
            "columns": model.columns,
            "n_samples": report.n_samples,
            "reg_covar": report.reg_covar,
            "n_jitter_events": report.jitter.len(),
            "n_reseeded": report.reseeded.len(),
        }));
    } else {
        outln!(
            "GMM with {} components on {} samples of [{}]: mean log-likelihood {mean_ll:.6} per sample, {} EM iterations, {}",
            gmm.n_components(),
            report.n_samples,
            model.columns.join(", "),
            report.n_iter,
            if report.converged {
                "converged"
            } else {
                "NOT converged (raise --max-iter)"
            }
        );
        for (k, (w, m)) in gmm.weights().iter().zip(&means).enumerate() {
            let m: Vec<String> = m.iter().map(|v| format!("{v:.4}")).collect();
            outln!("  component {k}: weight {w:.4}, mean [{}]", m.join(", "));
        }
    }
    Ok(ExitCode::SUCCESS)
}

pub fn regress(a: &GmmRegressArgs, json: bool) -> CliResult<ExitCode> {
    let model: GmmModel = mpfuse::io::load_model(&a.model)?;
    if a.steps == 0 {
        return Err(CliError::Usage("--steps must be at least 1".into()));
    }
    let traj = model.regress(a.from, a.to, a.steps)?;
    let doc = serde_json::to_value(&traj).unwrap_or_default();
    let rapid = super::rapid_options(
        &crate::cli::RapidArgs {
            arm: crate::cli::ArmArg::Right,
            z: 0.0,
            orientation: None,
        },
        None,
        format!("GMR of {}", a.model.display()),
    )?;
    emit_trajectory(
        &traj,
        a.output.as_deref(),
        a.format,
        &rapid,
        crate::cli::ArmArg::Right,
        json,
        doc,
    )?;
    Ok(ExitCode::SUCCESS)
}
