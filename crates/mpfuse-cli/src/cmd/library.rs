//! `mpfuse train` and `mpfuse predict`: the distributed framework on a manifest.

use std::io::IsTerminal;
use std::process::ExitCode;

use mpfuse::framework::{
    BandMethod, CommunicationParams, FusionRule, HyperMode, LibraryParams, PredictOptions, TimeGrid,
};
use mpfuse::io::Manifest;
use mpfuse::models::LibraryModel;
use serde_json::json;

use super::{emit_trajectory, rapid_options};
use crate::cli::{Components, FusionArg, HyperArg, PredictArgs, PresetArg, TrainArgs};
use crate::out::{CliError, CliResult, print_json, save_model};

/// Largest communication subset drawn for GRBCM.
const MAX_COMMUNICATION_DEMOS: usize = 8;

pub fn train(a: &TrainArgs, json: bool) -> CliResult<ExitCode> {
    let spinner = (!json && std::io::stderr().is_terminal()).then(|| {
        let pb = indicatif::ProgressBar::new_spinner();
        pb.enable_steady_tick(std::time::Duration::from_millis(100));
        pb.set_message(format!("reading {}", a.manifest.display()));
        pb
    });
    let manifest = Manifest::load(&a.manifest)?;
    let n_demos: usize = manifest.datasets.iter().map(|d| d.demos.len()).sum();
    let k = match a.components {
        Components::Fixed(k) => k,
        Components::Auto => 3,
    };
    let mut params = match a.preset {
        PresetArg::Default => LibraryParams::new(k),
        PresetArg::Paper => LibraryParams::paper(k),
    };
    if a.components == Components::Auto {
        params.select_k = Some((2, 10));
    }
    params.seed = a.seed;
    params.n_threads = a.threads;
    if let Some(h) = a.hyper {
        params.hyper_mode = match h {
            HyperArg::PerExpert => HyperMode::PerExpert,
            HyperArg::Shared => HyperMode::Shared,
        };
    }
    // A communication expert makes `--fusion grbcm` available; it needs demonstrations to spare.
    if n_demos >= 4 {
        params.communication = Some(CommunicationParams::new(
            (n_demos / 2).min(MAX_COMMUNICATION_DEMOS),
            a.seed,
        ));
    }
    if let Some(pb) = &spinner {
        pb.set_message(format!(
            "training {} experts on {n_demos} demonstrations (K = {})",
            manifest.datasets.len(),
            if params.select_k.is_some() {
                "auto".to_string()
            } else {
                k.to_string()
            }
        ));
    }
    let model = LibraryModel::train(&manifest, &params);
    if let Some(pb) = &spinner {
        pb.finish_and_clear();
    }
    let model = model?;
    save_model(&a.output, &model)?;
    let report = model.library.report();
    let lib = &model.library;
    let k_chosen = lib.params().n_components;
    if json {
        print_json(&json!({
            "model": a.output.display().to_string(),
            "n_experts": model.library.n_experts(),
            "n_demos": n_demos,
            "n_components": k_chosen,
            "k_selection": report.k_selection,
            "preset": format!("{:?}", a.preset).to_lowercase(),
            "frames": lib.frames().per_component,
            "datasets": model.meta.datasets,
            "log_marginal_likelihood": report.log_marginal_likelihood,
            "gmm_not_converged": report.gmm_not_converged,
            "grbcm_available": model.library.has_communication(),
        }));
    } else {
        outln!(
            "trained {} experts on {n_demos} demonstrations (K = {k_chosen}, preset {}) → {}",
            model.library.n_experts(),
            format!("{:?}", a.preset).to_lowercase(),
            a.output.display()
        );
        if !report.k_selection.is_empty() {
            let table: Vec<String> = report
                .k_selection
                .iter()
                .map(|(k, b)| format!("K={k}: {b:.1}"))
                .collect();
            outln!(
                "  K by BIC (summed over demonstrations): {}",
                table.join(", ")
            );
        }
        outln!("  components' frames: {:?}", lib.frames().per_component);
        for (k, name) in model.meta.datasets.iter().enumerate() {
            outln!(
                "  expert {k} `{name}`: {} demos, log marginal likelihood {:.3}",
                model.meta.n_demos[k],
                report
                    .log_marginal_likelihood
                    .get(k)
                    .copied()
                    .unwrap_or(f64::NAN)
            );
        }
        if !report.gmm_not_converged.is_empty() {
            eprintln!(
                "warning: EM hit its iteration cap on {} demonstrations",
                report.gmm_not_converged.len()
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn rule_of(f: FusionArg) -> FusionRule {
    match f {
        FusionArg::Bcm => FusionRule::Bcm,
        FusionArg::Rbcm => FusionRule::Rbcm,
        FusionArg::Gpoe => FusionRule::Gpoe,
        FusionArg::Poe => FusionRule::Poe,
        FusionArg::Grbcm => FusionRule::Grbcm,
    }
}

pub fn predict(a: &PredictArgs, json: bool) -> CliResult<ExitCode> {
    let model: LibraryModel = mpfuse::io::load_model(&a.model)?;
    let task = &a.task.0;
    if task.len() != model.meta.task_dim {
        return Err(mpfuse::MpfuseError::Invalid {
            message: format!(
                "--task has {} values, but {} was trained on task vectors of {}{}",
                task.len(),
                a.model.display(),
                model.meta.task_dim,
                if model.meta.task_names.is_empty() {
                    String::new()
                } else {
                    format!(" ({})", model.meta.task_names.join(", "))
                }
            ),
        }
        .into());
    }
    if a.steps == 0 {
        return Err(CliError::Usage("--steps must be at least 1".into()));
    }
    let mut opts = PredictOptions::new(rule_of(a.fusion));
    opts.times = TimeGrid::Uniform { n_steps: a.steps };
    opts.band = a.band.then_some(BandMethod::SigmaPoints);
    let (pred, mut traj) = model.predict_trajectory(task, &opts)?;
    let yaw = model.yaw_of(task);
    let rapid = rapid_options(
        &a.rapid,
        yaw,
        format!(
            "{} fusion of {} experts for task [{}]",
            format!("{:?}", pred.fusion.rule).to_uppercase(),
            model.library.n_experts(),
            task.iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    )?;
    traj.orientation = Some(rapid.orientation);
    let experts: Vec<serde_json::Value> = pred
        .experts
        .iter()
        .enumerate()
        .map(|(k, e)| {
            json!({
                "dataset": model.meta.datasets.get(k),
                "weight": e.weight,
                "interval_95": e.interval_95,
                "latent_variance": e.latent_variance,
            })
        })
        .collect();
    let n_fallback = pred.fusion.fallback.iter().filter(|f| **f).count();
    if n_fallback > 0 {
        eprintln!(
            "warning: fused precision not positive for {n_fallback} of {} parameters; {:?} used there",
            pred.fusion.fallback.len(),
            pred.fusion.fallback_rule
        );
    }
    let doc = json!({
        "fusion": format!("{:?}", pred.fusion.rule).to_lowercase(),
        "fallback_rule": format!("{:?}", pred.fusion.fallback_rule).to_lowercase(),
        "n_fallback": n_fallback,
        "band": pred.band.as_ref().map(|b| b.n_points),
        "task": task,
        "experts": experts,
        "trajectory": traj,
    });
    if !json && a.output.is_some() {
        for (k, e) in pred.experts.iter().enumerate() {
            eprintln!(
                "  expert {k} `{}`: weight {:.3}, 95% interval ±{:.3}",
                model.meta.datasets.get(k).map_or("?", String::as_str),
                e.weight,
                e.interval_95
            );
        }
    }
    if let Some(svg) = &a.plot {
        plot_prediction(&model, &pred, task, svg, a.plot_manifest.as_deref())?;
    }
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

/// `predict --plot`: the prediction's picture (demonstrations from `manifest` if given).
fn plot_prediction(
    model: &LibraryModel,
    pred: &mpfuse::framework::Prediction,
    task: &[f64],
    svg: &std::path::Path,
    manifest: Option<&std::path::Path>,
) -> CliResult<()> {
    let demos = match manifest {
        Some(m) => Some(Manifest::load(m)?.load_demos()?),
        None => None,
    };
    let mut plot =
        mpfuse::plot::PredictionPlot::from_prediction(model, pred, task, demos.as_deref())?;
    // The CLI's trajectories are in metres (the YuMi base frame of `check` and RAPID).
    plot.unit = Some("m".into());
    mpfuse::plot::prediction_svg(svg, &plot).map_err(CliError::Output)?;
    eprintln!("wrote {}", svg.display());
    Ok(())
}
