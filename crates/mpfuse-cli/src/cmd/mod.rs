//! Subcommand implementations.

mod evaluate;
mod gmm;
mod gp;
mod inspect;
mod library;
mod suggest;
mod tpgmm;
mod yumi;

use std::path::Path;
use std::process::ExitCode;

use mpfuse::framework::{
    CommunicationParams, FusionRule, GmrRefit, LibraryParams, ThetaEnd, TimePartition,
};
use mpfuse::io::{RapidOptions, Trajectory};
use mpfuse::train::{MAX_AUTO_COMMUNICATION_DEMOS, Preset, TrainOptions};

use crate::cli::{
    Cli, Cmd, Components, FusionArg, GmmCmd, GpCmd, ModelArgs, PresetArg, RapidArgs, RefitArg,
    ThetaEndArg, TimeWindowsArg, TpgmmCmd, TrajFormat, YumiCmd,
};
use crate::out::{CliError, CliResult, print_json, write_output};

/// The training options of `--preset`, `-k` (`auto`: K by BIC in `2..=10`, starting at 3),
/// `--gmr-refit`, `--theta-end`, `--time-windows`, `--path-residual` and `--no-task-blend`: the facade's [`TrainOptions`], which
/// Python's `Library.train` and `Library.from_manifest` build too.
fn train_options(m: &ModelArgs) -> TrainOptions {
    let ModelArgs {
        components,
        preset,
        gmr_refit: refit,
        theta_end,
        time_windows,
        path_residual,
        no_task_blend,
    } = *m;
    let mut opts = TrainOptions::new(match components {
        Components::Fixed(k) => k,
        Components::Auto => 3,
    });
    opts.preset = match preset {
        PresetArg::Default => Preset::Default,
        PresetArg::Paper => Preset::Paper,
    };
    if components == Components::Auto {
        opts.select_k = Some((2, 10));
    }
    opts.gmr_refit = refit.map(|r| match r {
        RefitArg::None => GmrRefit::None,
        RefitArg::LeastSquares => GmrRefit::LeastSquares,
        RefitArg::End => GmrRefit::AnchorEnd,
        RefitArg::EndMeans => GmrRefit::AnchorEndMeansOnly,
        RefitArg::BothEnds => GmrRefit::AnchorBothEnds,
    });
    opts.theta_end = theta_end.map(|e| match e {
        ThetaEndArg::ComponentMean => ThetaEnd::ComponentMean,
        ThetaEndArg::EndPoint => ThetaEnd::EndPoint,
    });
    opts.time_partition = time_windows.map(|t| match t {
        TimeWindowsArg::PerDemo => TimePartition::PerDemo,
        TimeWindowsArg::Shared => TimePartition::Shared,
    });
    opts.path_residual = path_residual;
    if no_task_blend {
        opts.task_blend = Some(false);
    }
    opts
}

/// The library parameters of the modelling flags ([`train_options`] without a communication
/// expert or task frame, which cannot fail).
fn library_params(m: &ModelArgs) -> LibraryParams {
    train_options(m)
        .library_params(0)
        .expect("no communication expert, no task frame: nothing to fail")
}

/// GRBCM's communication set for a library of `n_demos` demonstrations (`evaluate`): as
/// [`mpfuse::train::Communication::Auto`], half of them, at most [`MAX_AUTO_COMMUNICATION_DEMOS`].
fn communication(n_demos: usize, seed: u64) -> CommunicationParams {
    CommunicationParams::new((n_demos / 2).min(MAX_AUTO_COMMUNICATION_DEMOS), seed)
}

/// The fusion rule of `--fusion`.
fn rule_of(f: FusionArg) -> FusionRule {
    match f {
        FusionArg::Bcm => FusionRule::Bcm,
        FusionArg::Rbcm => FusionRule::Rbcm,
        FusionArg::Gpoe => FusionRule::Gpoe,
        FusionArg::Poe => FusionRule::Poe,
        FusionArg::Grbcm => FusionRule::Grbcm,
    }
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> CliResult<ExitCode> {
    let json = cli.json;
    match cli.cmd {
        Cmd::Gmm(GmmCmd::Fit(a)) => gmm::fit(&a, json),
        Cmd::Gmm(GmmCmd::Regress(a)) => gmm::regress(&a, json),
        Cmd::Gp(GpCmd::Fit(a)) => gp::fit(&a, json),
        Cmd::Train(a) => library::train(&a, json),
        Cmd::Predict(a) => library::predict(&a, json),
        Cmd::Suggest(a) => suggest::suggest(&a, json),
        Cmd::Tpgmm(TpgmmCmd::Fit(a)) => tpgmm::fit(&a, json),
        Cmd::Tpgmm(TpgmmCmd::Reproduce(a)) => tpgmm::reproduce(&a, json),
        Cmd::Check(a) => yumi::check(&a, json),
        Cmd::Yumi(YumiCmd::Fk(a)) => yumi::fk(&a, json),
        Cmd::Yumi(YumiCmd::Ik(a)) => yumi::ik(&a, json),
        Cmd::Inspect(a) => inspect::inspect(&a, json),
        Cmd::Evaluate(a) => evaluate::evaluate(&a, json),
    }
}

/// The trajectory format: explicit, else from the output's extension, else CSV.
fn traj_format(format: Option<TrajFormat>, output: Option<&Path>) -> TrajFormat {
    format.unwrap_or_else(
        || match output.and_then(|p| p.extension()).and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("json") => TrajFormat::Json,
            Some(e) if e.eq_ignore_ascii_case("npy") => TrajFormat::Npy,
            Some(e) if e.eq_ignore_ascii_case("mod") || e.eq_ignore_ascii_case("modx") => {
                TrajFormat::Rapid
            }
            _ => TrajFormat::Csv,
        },
    )
}

/// RAPID options from the command line; `yaw` is the task frame's yaw when known.
fn rapid_options(args: &RapidArgs, yaw: Option<f64>, comment: String) -> CliResult<RapidOptions> {
    let orientation = match &args.orientation {
        Some(q) if q.0.len() == 4 => [q.0[0], q.0[1], q.0[2], q.0[3]],
        Some(q) => {
            return Err(CliError::Usage(format!(
                "--orientation needs 4 values qw,qx,qy,qz, got {}",
                q.0.len()
            )));
        }
        None => mpfuse::io::quat_from_yaw(yaw.unwrap_or(0.0)),
    };
    let mut opts = RapidOptions::default();
    opts.orientation = orientation;
    opts.plane_z_m = args.z;
    opts.comment = comment;
    Ok(opts)
}

/// Writes a trajectory in the chosen format to `output` (or stdout). With `--json` and no output
/// file, stdout receives `json_doc` instead (which embeds the trajectory).
fn emit_trajectory(
    traj: &Trajectory,
    output: Option<&Path>,
    format: Option<TrajFormat>,
    rapid: &RapidOptions,
    arm: crate::cli::ArmArg,
    json: bool,
    json_doc: serde_json::Value,
) -> CliResult<()> {
    let fmt = traj_format(format, output);
    let text = match fmt {
        TrajFormat::Npy => {
            let path = output.filter(|p| p.as_os_str() != "-").ok_or_else(|| {
                CliError::Usage("NPY is binary: give the output file with -o FILE.npy".to_string())
            })?;
            mpfuse::io::write_atomic(path, &traj.to_npy()?).map_err(CliError::Output)?;
            eprintln!(
                "wrote {} (columns {})",
                path.display(),
                traj.table_columns().join(", ")
            );
            if json {
                print_json(&json_doc);
            }
            return Ok(());
        }
        TrajFormat::Csv => traj.to_csv()?,
        TrajFormat::Json => traj.to_json() + "\n",
        TrajFormat::Rapid => {
            let mut rapid = rapid.clone();
            rapid.joints_deg = yumi::ik_joints_deg(traj, &rapid, arm)?;
            mpfuse::io::rapid_module(traj, &rapid)?
        }
    };
    if output.is_some() {
        write_output(output, &text)?;
    }
    if json {
        print_json(&json_doc);
    } else if output.is_none() {
        write_output(None, &text)?;
    }
    Ok(())
}
