//! Python keyword arguments → the facade's `TrainOptions`: the ONE place that maps them, so
//! that `Library.train`, `Library.from_manifest` and `mpfuse train` share their defaults and
//! options (`mpfuse::train`), and new options need a change here only.

use mpfuse::MpfuseError;
use mpfuse::framework::{GmrRefit, HyperMode, ThetaEnd, TimePartition};
use mpfuse::io::TaskFrameSpec;
use mpfuse::train::{Communication, Preset, TrainOptions};

use crate::errors::input;
use crate::gp::kernel_of;

/// The keyword arguments of `Library.train` / `Library.from_manifest`, as Python passed them.
pub(crate) struct TrainKwargs {
    /// GMM components per demonstration.
    pub n_components: usize,
    /// `"default"` or `"paper"` (`LibraryParams::new` / `LibraryParams::paper`).
    pub preset: String,
    /// `"preset"` (the preset's mode), `"per_expert"` or `"shared"`.
    pub hyper: String,
    /// `"se"`, `"matern32"`, `"matern52"`.
    pub kernel: String,
    /// Seed of every random choice.
    pub seed: u64,
    /// rayon threads for training (0: the global pool).
    pub n_threads: usize,
    /// `None`: no communication expert (the default, as `mpfuse train`); `Some(None)`: as
    /// `mpfuse train --grbcm` (`"auto"`); `Some(Some(n))`: `n` demonstrations.
    pub communication: Option<Option<usize>>,
    /// `"preset"`, `"none"`, `"least_squares"`, `"end"`, `"end_means"`, `"both_ends"`
    /// (`GmrRefit`).
    pub gmr_refit: String,
    /// `"preset"`, `"component_mean"`, `"end_point"` (`ThetaEnd`).
    pub theta_end: String,
    /// `"preset"`, `"per_demo"`, `"shared"` (`TimePartition`).
    pub time_windows: String,
    /// The task frame as the JSON of a manifest's `task_frame` table (the Python layer dumps
    /// the dict), if declared.
    pub task_frame: Option<String>,
    /// RBFs per output for the path residual (`None`: the preset's; 0 = none).
    pub path_residual: Option<usize>,
    /// Blend the task offset over the movement (`None`: the preset's).
    pub task_blend: Option<bool>,
}

/// The task frame declared by the JSON of a manifest-style `task_frame` table.
///
/// # Errors
/// An input error naming the problem (an unknown key, a wrong type, `yaw` with `yaw_angle`);
/// indices outside the task vector are the framework's error at training.
pub(crate) fn task_frame_of(json: &str) -> Result<TaskFrameSpec, MpfuseError> {
    let spec: TaskFrameSpec = serde_json::from_str(json).map_err(|e| {
        input(format!(
            "task_frame must be a dict like {{\"position\": [0, 1], \"yaw\": [2, 3]}} with the keys position, yaw, yaw_angle, yaw_degrees, position_scale: {e}"
        ))
    })?;
    spec.map().map_err(|e| input(format!("task_frame: {e}")))?;
    Ok(spec)
}

/// The facade's `TrainOptions` for `kw`.
///
/// # Errors
/// An input error for an unknown preset, hyperparameter mode, kernel, refit, end or windows
/// choice, or a malformed task frame.
pub(crate) fn train_options(kw: &TrainKwargs) -> Result<TrainOptions, MpfuseError> {
    let mut o = TrainOptions::new(kw.n_components);
    o.preset = Preset::from_name(&kw.preset).ok_or_else(|| {
        input(format!(
            "preset must be \"default\" or \"paper\", got {:?}",
            kw.preset
        ))
    })?;
    o.seed = kw.seed;
    o.n_threads = kw.n_threads;
    o.hyper_mode = match kw.hyper.as_str() {
        "preset" => None,
        "per_expert" => Some(HyperMode::PerExpert),
        "shared" => Some(HyperMode::Shared),
        other => {
            return Err(input(format!(
                "hyper must be \"preset\", \"per_expert\" or \"shared\", got {other:?}"
            )));
        }
    };
    o.gmr_refit = match kw.gmr_refit.as_str() {
        "preset" => None,
        "none" => Some(GmrRefit::None),
        "least_squares" => Some(GmrRefit::LeastSquares),
        "end" => Some(GmrRefit::AnchorEnd),
        "end_means" => Some(GmrRefit::AnchorEndMeansOnly),
        "both_ends" => Some(GmrRefit::AnchorBothEnds),
        other => {
            return Err(input(format!(
                "gmr_refit must be \"preset\", \"none\", \"least_squares\", \"end\", \"end_means\" or \"both_ends\", got {other:?}"
            )));
        }
    };
    o.theta_end = match kw.theta_end.as_str() {
        "preset" => None,
        "component_mean" => Some(ThetaEnd::ComponentMean),
        "end_point" => Some(ThetaEnd::EndPoint),
        other => {
            return Err(input(format!(
                "theta_end must be \"preset\", \"component_mean\" or \"end_point\", got {other:?}"
            )));
        }
    };
    // Shared windows also select the regression form of the covariances (as the CLI).
    o.time_partition = match kw.time_windows.as_str() {
        "preset" => None,
        "per_demo" => Some(TimePartition::PerDemo),
        "shared" => Some(TimePartition::Shared),
        other => {
            return Err(input(format!(
                "time_windows must be \"preset\", \"per_demo\" or \"shared\", got {other:?}"
            )));
        }
    };
    o.kernel = Some(kernel_of(&kw.kernel)?);
    o.communication = match kw.communication {
        None => Communication::None,
        Some(None) => Communication::Auto,
        Some(Some(n)) => Communication::Demos(n),
    };
    o.task_frame = kw.task_frame.as_deref().map(task_frame_of).transpose()?;
    o.path_residual = kw.path_residual;
    o.task_blend = kw.task_blend;
    Ok(o)
}
