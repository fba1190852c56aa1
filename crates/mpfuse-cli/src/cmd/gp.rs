//! `mpfuse gp fit`.

use std::process::ExitCode;

use mpfuse::gp::{Gp, GpParams, Hyperparameters, Kernel, OutputScaling, Tuning};
use mpfuse::models::{GpModel, table_matrix};
use serde_json::json;

use crate::cli::{GpFitArgs, KernelArg, NormalizeArg};
use crate::out::{CliError, CliResult, print_json, save_model};

pub fn fit(a: &GpFitArgs, json: bool) -> CliResult<ExitCode> {
    let mut table = mpfuse::io::read_table(&a.data, None)?;
    if let Some(t) = table.without_orientation()? {
        eprintln!(
            "note: {}: the orientation columns qw, qx, qy, qz are left out of the outputs (`mpfuse train` learns them on S3)",
            a.data.display()
        );
        table = t;
    }
    let d = a.inputs;
    if d == 0 || d >= table.n_cols() {
        return Err(CliError::Usage(format!(
            "--inputs {d}: need at least one input and one output column ({} has {} columns: {})",
            a.data.display(),
            table.n_cols(),
            table.columns.join(", ")
        )));
    }
    let m = table_matrix(&table);
    let x = m.columns(0, d).into_owned();
    let y = m.columns(d, m.ncols() - d).into_owned();
    let kernel = match a.kernel {
        KernelArg::Se => Kernel::SquaredExponential,
        KernelArg::Matern32 => Kernel::Matern32,
        KernelArg::Matern52 => Kernel::Matern52,
    };
    let scaling = match a.normalize {
        NormalizeArg::None => OutputScaling::None,
        NormalizeArg::Center => OutputScaling::Center,
        NormalizeArg::Standardize => OutputScaling::Standardize,
    };
    if let Some(ls) = &a.length_scales
        && ls.0.len() != d
    {
        return Err(CliError::Usage(format!(
            "--length-scales has {} values, expected one per input ({d})",
            ls.0.len()
        )));
    }
    let gp = match (a.signal_variance, &a.length_scales, a.noise_variance) {
        (Some(sf2), Some(ls), Some(sn2)) => {
            let hyp = Hyperparameters {
                signal_variance: sf2,
                length_scales: ls.0.clone(),
                noise_variance: sn2,
                bias_variance: 0.0,
                slope_variance: 0.0,
            };
            Gp::with_hyperparameters(kernel, hyp, &x, &y, &scaling)?
        }
        (sf2, ls, sn2) => {
            let mut params = GpParams::new(kernel)
                .output_scaling(scaling)
                .n_restarts(a.restarts)
                .seed(a.seed);
            if let Some(v) = sf2 {
                params = params.signal_variance(Tuning::Fixed(v));
            }
            if let Some(ls) = ls {
                params = params.length_scales(ls.0.iter().map(|&l| Tuning::Fixed(l)).collect());
            }
            if let Some(v) = sn2 {
                params = params.noise_variance(Tuning::Fixed(v));
            }
            params.fit(&x, &y)?
        }
    };
    let hyp = gp.hyperparameters();
    let report = gp.report();
    let model = GpModel {
        input_columns: table.columns[..d].to_vec(),
        output_columns: table.columns[d..].to_vec(),
        gp: gp.clone(),
    };
    if let Some(out) = &a.output {
        save_model(out, &model)?;
    }
    if json {
        print_json(&json!({
            "log_marginal_likelihood": gp.log_marginal_likelihood(),
            "hyperparameters": {
                "signal_variance": hyp.signal_variance,
                "length_scales": hyp.length_scales,
                "noise_variance": hyp.noise_variance,
            },
            "kernel": format!("{:?}", gp.kernel()),
            "inputs": model.input_columns,
            "outputs": model.output_columns,
            "n_samples": gp.n_samples(),
            "optimised": report.optimised,
            "converged": report.converged,
            "n_iter": report.n_iter,
            "n_restarts": report.n_restarts,
            "n_rejected": report.n_rejected,
            "jitter": report.jitter,
        }));
    } else {
        outln!(
            "GP ({:?}) on {} samples, inputs [{}] → outputs [{}]",
            gp.kernel(),
            gp.n_samples(),
            model.input_columns.join(", "),
            model.output_columns.join(", ")
        );
        outln!(
            "  log marginal likelihood {:.6}",
            gp.log_marginal_likelihood()
        );
        outln!("  signal variance {:.6e}", hyp.signal_variance);
        let ls: Vec<String> = hyp
            .length_scales
            .iter()
            .map(|l| format!("{l:.6e}"))
            .collect();
        outln!("  length scales   [{}]", ls.join(", "));
        outln!("  noise variance  {:.6e}", hyp.noise_variance);
        if report.optimised {
            outln!(
                "  optimised: {} iterations, {} restarts, {}",
                report.n_iter,
                report.n_restarts,
                if report.converged {
                    "converged"
                } else {
                    "not converged"
                }
            );
        } else {
            outln!("  evaluated at the given hyperparameters (not optimised)");
        }
    }
    Ok(ExitCode::SUCCESS)
}
