//! `mpfuse train` and `mpfuse predict`: the distributed framework on a manifest.

use std::io::IsTerminal;
use std::process::ExitCode;

use mpfuse::framework::{
    BandMethod, ExpertPrediction, FusionRule, HyperMode, PredictOptions, TimeGrid, TrainProgress,
    TrainStage,
};
use mpfuse::io::Manifest;
use mpfuse::models::{LibraryModel, io_trajectory};
use mpfuse::train::{Communication, MIN_AUTO_COMMUNICATION_LIBRARY};
use serde_json::json;

use super::{emit_trajectory, rapid_options, rule_of, train_options};
use crate::cli::{HyperArg, PredictArgs, TrainArgs};
use crate::out::{CliError, CliResult, print_json, save_model};

pub fn train(a: &TrainArgs, json: bool) -> CliResult<ExitCode> {
    let spinner = (!json && std::io::stderr().is_terminal()).then(|| {
        let pb = indicatif::ProgressBar::new(0);
        if let Ok(style) =
            indicatif::ProgressStyle::with_template("{spinner} {msg} [{bar:30}] {pos}/{len}")
        {
            pb.set_style(style.progress_chars("=> "));
        }
        pb.enable_steady_tick(std::time::Duration::from_millis(100));
        pb.set_message(format!("reading {}", a.manifest.display()));
        pb
    });
    let manifest = Manifest::load(&a.manifest)?;
    let n_demos: usize = manifest.datasets.iter().map(|d| d.demos.len()).sum();
    let mut opts = train_options(&a.model);
    opts.seed = a.seed;
    opts.n_threads = a.threads;
    opts.hyper_mode = a.hyper.map(|h| match h {
        HyperArg::PerExpert => HyperMode::PerExpert,
        HyperArg::Shared => HyperMode::Shared,
    });
    // A communication expert makes `--fusion grbcm` available; it needs demonstrations to spare.
    if a.grbcm {
        if n_demos < MIN_AUTO_COMMUNICATION_LIBRARY {
            return Err(CliError::Usage(format!(
                "--grbcm needs at least {MIN_AUTO_COMMUNICATION_LIBRARY} demonstrations for a communication set, the manifest has {n_demos}"
            )));
        }
        opts.communication = Communication::Auto;
    }
    let k = opts.n_components;
    if let Some(pb) = &spinner {
        pb.set_message(format!(
            "training {} experts on {n_demos} demonstrations (K = {})",
            manifest.datasets.len(),
            if opts.select_k.is_some() {
                "auto".to_string()
            } else {
                k.to_string()
            }
        ));
    }
    let progress = |t: TrainProgress| {
        if let Some(pb) = &spinner {
            let stage = match t.stage {
                TrainStage::Gmm => "EM per dataset",
                TrainStage::Experts => "GP experts",
                TrainStage::Communication => "GRBCM experts",
            };
            pb.set_message(stage);
            pb.set_length(t.total as u64);
            pb.set_position(t.done as u64);
        }
    };
    let model = opts.train_manifest(&manifest, &progress);
    if let Some(pb) = &spinner {
        pb.finish_and_clear();
    }
    let model = model?;
    save_model(&a.output, &model)?;
    if let Some(n) = a.shards {
        for (i, shard) in model.clone().into_shards(n)?.iter().enumerate() {
            save_model(&shard_path(&a.output, i), shard)?;
        }
    }
    let with_orientation = manifest.orientation_files()?;
    if !with_orientation.is_empty() {
        eprintln!(
            "note: {} of {} demonstrations carry the tool orientation (qw, qx, qy, qz; checked, normalised, made sign-continuous): learned with the positions, predictions write it per waypoint",
            with_orientation.len(),
            manifest
                .datasets
                .iter()
                .map(|d| d.demos.len())
                .sum::<usize>()
        );
    }
    let report = model.library.report();
    let lib = &model.library;
    let k_chosen = lib.params().n_components;
    let bounds = report.at_bound;
    if bounds.mostly_at_bound() {
        eprintln!(
            "warning: {} of {} fitted GP hyperparameters sit on a bound ({} of {} length scales, {} of {} noise variances at the floor): the demonstrations do not determine them; predictions away from the data lean on the bounds",
            bounds.n_at_bound(),
            bounds.n_fitted(),
            bounds.n_length_scales_at_bound,
            bounds.n_length_scales,
            bounds.n_noise_at_floor,
            bounds.n_noise
        );
    }
    if json {
        print_json(&json!({
            "model": a.output.display().to_string(),
            "n_experts": model.library.n_experts(),
            "n_demos": n_demos,
            "n_components": k_chosen,
            "k_selection": report.k_selection,
            "preset": format!("{:?}", a.model.preset).to_lowercase(),
            "frames": lib.frames().per_component,
            "gmr_refit": lib.params().gmr_refit,
            "theta_end": lib.params().theta_end,
            "time_partition": lib.params().time_partition,
            "path_residual": lib.residual().map(|r| r.n_basis),
            "task_blend": lib.blend(),
            "end_time": lib.end_time(),
            "datasets": model.meta.datasets,
            "log_marginal_likelihood": report.log_marginal_likelihood,
            "gmm_not_converged": report.gmm_not_converged,
            "grbcm_available": model.library.has_communication(),
            "hyperparameters_at_bound": {
                "length_scales": bounds.n_length_scales_at_bound,
                "n_length_scales": bounds.n_length_scales,
                "noise_at_floor": bounds.n_noise_at_floor,
                "n_noise": bounds.n_noise,
                "at_bound": bounds.n_at_bound(),
                "n_fitted": bounds.n_fitted(),
                "mostly_at_bound": bounds.mostly_at_bound(),
            },
        }));
    } else {
        outln!(
            "trained {} experts on {n_demos} demonstrations (K = {k_chosen}, preset {}) → {}",
            model.library.n_experts(),
            format!("{:?}", a.model.preset).to_lowercase(),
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
        match lib.trend() {
            Some(t) if t.ridge.is_some() => outln!(
                "  library trend of Θ in the task: ridge {} by leave-one-out (LOO error {:.3} vs {:.3} without a trend, standardised)",
                t.ridge.unwrap_or_default(),
                t.loo_mse,
                t.loo_mse_flat
            ),
            Some(_) => outln!(
                "  library trend of Θ in the task: none (leave-one-out preferred the library mean)"
            ),
            None => {}
        }
        outln!(
            "  time windows: {:?}; GMR refit: {:?}; Θ's last component: {}",
            lib.params().time_partition,
            lib.params().gmr_refit,
            match lib.end_time() {
                Some(t) => format!("the retrieved end point at t = {t}"),
                None => "its mean".into(),
            }
        );
        outln!(
            "  path residual: {}; task offset blended over the movement: {}",
            match lib.residual() {
                Some(r) => format!("{} RBFs per output", r.n_basis),
                None => "none".into(),
            },
            match lib.blend() {
                Some(b) => format!(
                    "weight {:.2} at the start → {:.2} at the end",
                    b.start, b.end
                ),
                None => "no".into(),
            }
        );
        outln!(
            "  hyperparameters at a bound: {} of {} length scales, {} of {} noise variances at the floor{}",
            bounds.n_length_scales_at_bound,
            bounds.n_length_scales,
            bounds.n_noise_at_floor,
            bounds.n_noise,
            if lib.has_communication() {
                "; GRBCM available"
            } else {
                ""
            }
        );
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

/// `lib.mpf` → `lib-<i>.mpf` (the shard files of `train --shards`).
fn shard_path(output: &std::path::Path, i: usize) -> std::path::PathBuf {
    let stem = output
        .file_stem()
        .map_or_else(|| "library".into(), |s| s.to_string_lossy().into_owned());
    let name = match output.extension() {
        Some(ext) => format!("{stem}-{i}.{}", ext.to_string_lossy()),
        None => format!("{stem}-{i}"),
    };
    output.with_file_name(name)
}

pub fn predict(a: &PredictArgs, json: bool) -> CliResult<ExitCode> {
    // With shards: the prediction runs over them; the joined model names the experts.
    let sharded = if a.shards.is_empty() {
        None
    } else {
        let mut paths = vec![a.model.clone()];
        paths.extend(a.shards.iter().cloned());
        Some(mpfuse::shards::ShardedModel::load(&paths)?)
    };
    let model: LibraryModel = match &sharded {
        Some(s) => s.clone().into_model()?,
        None => mpfuse::io::load_model(&a.model)?,
    };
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
    if let Some(name) = &a.expert {
        return predict_expert(a, &model, name, json);
    }
    let rule = rule_of(a.fusion);
    if rule == FusionRule::Grbcm && !model.library.has_communication() {
        return Err(mpfuse::MpfuseError::Invalid {
            message: format!(
                "{} has no communication expert, so GRBCM cannot run; retrain with `mpfuse train --grbcm`",
                a.model.display()
            ),
        }
        .into());
    }
    let mut opts = PredictOptions::new(rule);
    opts.times = TimeGrid::Uniform { n_steps: a.steps };
    opts.band = (!a.no_band).then_some(BandMethod::SigmaPoints);
    let (pred, mut traj) = match &sharded {
        Some(s) => s.predict_trajectory(task, &opts)?,
        None => model.predict_trajectory(task, &opts)?,
    };
    if a.rapid.orientation.is_some() {
        // An explicit `--orientation` replaces a learned one.
        traj.orientations.clear();
        traj.orientation_std.clear();
    }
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
    let name_of = |k: usize| model.meta.datasets.get(k).map_or("?", String::as_str);
    let expert_json = |name: &str, e: &ExpertPrediction| {
        json!({
            "dataset": name,
            "kind": e.kind.name(),
            "coefficient": e.coefficient,
            "information_share": e.information_share,
            "variance_reduction": e.variance_reduction,
            "local_reduction": e.local_reduction,
            "weight": e.weight,
            "interval_95": e.interval_95,
            "latent_variance": e.latent_variance,
        })
    };
    let experts: Vec<serde_json::Value> = pred
        .experts
        .iter()
        .enumerate()
        .map(|(k, e)| expert_json(name_of(k), e))
        .collect();
    let d = &pred.diagnostics;
    if d.n_fallback > 0 {
        eprintln!(
            "warning: fused precision not positive for {} of {} parameters; {:?} used there",
            d.n_fallback,
            pred.fusion.fallback.len(),
            pred.fusion.fallback_rule
        );
    }
    let c = &pred.competence;
    let nearest: Vec<serde_json::Value> = c
        .nearest
        .iter()
        .map(|n| {
            json!({
                "dataset": name_of(n.dataset),
                "distance": n.distance,
                "distance_task_units": n.distance_raw,
                "nearest_task": n.task,
            })
        })
        .collect();
    if !c.informed {
        let near: Vec<String> = c
            .nearest
            .iter()
            .take(3)
            .map(|n| {
                format!(
                    "`{}` at {:.3} (task units; {:.2} standardised)",
                    name_of(n.dataset),
                    n.distance_raw,
                    n.distance
                )
            })
            .collect();
        eprintln!(
            "warning: no expert is informed at this task (best local variance reduction {:.3} < {}): the prediction extrapolates; nearest datasets: {}",
            c.best_local_reduction,
            c.threshold,
            near.join(", ")
        );
    }
    let doc = json!({
        "fusion": format!("{:?}", pred.fusion.rule).to_lowercase(),
        "fallback_rule": format!("{:?}", pred.fusion.fallback_rule).to_lowercase(),
        "n_fallback": d.n_fallback,
        "band": pred.band.as_ref().map(|b| b.n_points),
        "covariance": if pred.band.is_some() {
            "band: GMR covariance of the fused GMM + the committee's uncertainty about Θ"
        } else {
            "gmr: GMR covariance of the fused GMM alone (--no-band)"
        },
        "task": task,
        "experts": experts,
        "communication": pred.communication.as_ref().map(|e| expert_json("communication", e)),
        "base_coefficient": pred.base_coefficient,
        "base": base_name(pred.fusion.rule),
        "diagnostics": {
            "n_decode_clamped": d.n_decode_clamped,
            "n_variance_floored": d.n_variance_floored,
            "n_fallback": d.n_fallback,
            "n_clamped_beta": d.n_clamped_beta,
        },
        "competence": {
            "informed": c.informed,
            "best_local_reduction": c.best_local_reduction,
            "best_expert": c.best_expert.map(name_of),
            "threshold": c.threshold,
            "nearest": nearest,
        },
        "trajectory": traj,
    });
    if !json && a.output.is_some() {
        eprintln!(
            "  expert                         coefficient  info share  var. reduction  local red."
        );
        let row = |name: &str, e: &ExpertPrediction| {
            eprintln!(
                "  {:<30} {:>11.3} {:>11.3} {:>15.3} {:>11.3}",
                format!("{name} ({})", e.kind.name()),
                e.coefficient,
                e.information_share,
                e.variance_reduction,
                e.local_reduction
            );
        };
        for (k, e) in pred.experts.iter().enumerate() {
            row(name_of(k), e);
        }
        if let Some(e) = &pred.communication {
            row("communication", e);
        }
        if let Some(b) = base_name(pred.fusion.rule) {
            eprintln!("  {b:<30} {:>11.3}", pred.base_coefficient);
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
    if a.strict && !c.informed {
        return Ok(ExitCode::from(crate::out::EXIT_INPUT));
    }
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

/// `predict --expert NAME`: one dataset's expert alone.
fn predict_expert(
    a: &PredictArgs,
    model: &LibraryModel,
    name: &str,
    json: bool,
) -> CliResult<ExitCode> {
    let k = model
        .meta
        .datasets
        .iter()
        .position(|d| d == name)
        .ok_or_else(|| {
            CliError::Usage(format!(
                "--expert `{name}`: no such dataset; the model has {}",
                model.meta.datasets.join(", ")
            ))
        })?;
    if a.band {
        return Err(CliError::Usage(
            "--band fuses the committee's uncertainty and cannot be combined with --expert (one expert's trajectory carries its GMR covariance)".into(),
        ));
    }
    let task = &a.task.0;
    let (_, t) = model
        .library
        .predict_expert(k, task, &TimeGrid::Uniform { n_steps: a.steps })?;
    let mut traj = io_trajectory(&t, &model.meta.columns[1..])?;
    let rapid = rapid_options(
        &a.rapid,
        model.yaw_of(task),
        format!("expert `{name}` alone for task {task:?}"),
    )?;
    traj.orientation = Some(rapid.orientation);
    if let (Some(o), None) = (&t.orientation, &a.rapid.orientation) {
        traj.orientations = o.quats.clone();
        traj.orientation_std = o.angle_std();
    }
    let doc = json!({
        "expert": name,
        "task": task,
        "trajectory": traj,
    });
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

/// What the base coefficient belongs to.
fn base_name(rule: FusionRule) -> Option<&'static str> {
    match rule {
        FusionRule::Bcm | FusionRule::Rbcm => Some("prior"),
        FusionRule::Grbcm => Some("communication (base)"),
        _ => None,
    }
}
