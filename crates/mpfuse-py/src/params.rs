//! Python keyword arguments → `LibraryParams`: the ONE place that maps them, so that new
//! `LibraryParams` fields (frames, GP structure, presets) need a change here only.

use mpfuse::MpfuseError;
use mpfuse::framework::{
    CommunicationParams, CovarianceEncoding, GmrRefit, HyperMode, LibraryParams, ThetaEnd,
    TimePartition,
};

use crate::errors::input;
use crate::gp::kernel_of;

/// Largest communication subset drawn for GRBCM with `communication="auto"` (as the CLI).
const MAX_AUTO_COMMUNICATION_DEMOS: usize = 8;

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
    /// `None`: no communication expert; `Some(None)`: as the CLI (`"auto"`); `Some(Some(n))`:
    /// `n` demonstrations.
    pub communication: Option<Option<usize>>,
    /// `"preset"`, `"none"`, `"least_squares"`, `"end"`, `"end_means"`, `"both_ends"`
    /// (`GmrRefit`).
    pub gmr_refit: String,
    /// `"preset"`, `"component_mean"`, `"end_point"` (`ThetaEnd`).
    pub theta_end: String,
    /// `"preset"`, `"per_demo"`, `"shared"` (`TimePartition`).
    pub time_windows: String,
}

/// The `LibraryParams` for `kw`, for a library of `n_demos` demonstrations in total.
///
/// # Errors
/// An input error for an unknown preset, hyperparameter mode or kernel.
pub(crate) fn library_params(
    kw: &TrainKwargs,
    n_demos: usize,
) -> Result<LibraryParams, MpfuseError> {
    let mut p = match LibraryParams::preset(&kw.preset, kw.n_components) {
        Some(p) => p,
        None => {
            return Err(input(format!(
                "preset must be \"default\" or \"paper\", got {:?}",
                kw.preset
            )));
        }
    };
    p.seed = kw.seed;
    p.n_threads = kw.n_threads;
    p.hyper_mode = match kw.hyper.as_str() {
        "preset" => p.hyper_mode,
        "per_expert" => HyperMode::PerExpert,
        "shared" => HyperMode::Shared,
        other => {
            return Err(input(format!(
                "hyper must be \"preset\", \"per_expert\" or \"shared\", got {other:?}"
            )));
        }
    };
    p.gmr_refit = match kw.gmr_refit.as_str() {
        "preset" => p.gmr_refit,
        "none" => GmrRefit::None,
        "least_squares" => GmrRefit::LeastSquares,
        "end" => GmrRefit::AnchorEnd,
        "end_means" => GmrRefit::AnchorEndMeansOnly,
        "both_ends" => GmrRefit::AnchorBothEnds,
        other => {
            return Err(input(format!(
                "gmr_refit must be \"preset\", \"none\", \"least_squares\", \"end\", \"end_means\" or \"both_ends\", got {other:?}"
            )));
        }
    };
    p.theta_end = match kw.theta_end.as_str() {
        "preset" => p.theta_end,
        "component_mean" => ThetaEnd::ComponentMean,
        "end_point" => ThetaEnd::EndPoint,
        other => {
            return Err(input(format!(
                "theta_end must be \"preset\", \"component_mean\" or \"end_point\", got {other:?}"
            )));
        }
    };
    match kw.time_windows.as_str() {
        "preset" => {}
        "per_demo" => p.time_partition = TimePartition::PerDemo,
        // As the CLI: shared windows are kept only in the regression form of the covariances.
        "shared" => {
            p.time_partition = TimePartition::Shared;
            p.encoding = CovarianceEncoding::Regression;
        }
        other => {
            return Err(input(format!(
                "time_windows must be \"preset\", \"per_demo\" or \"shared\", got {other:?}"
            )));
        }
    }
    p.gp.kernel = kernel_of(&kw.kernel)?;
    p.communication = match kw.communication {
        None => None,
        // As `mpfuse train --grbcm`: a communication expert when there are demonstrations to spare.
        Some(None) => (n_demos >= 4).then(|| {
            CommunicationParams::new((n_demos / 2).min(MAX_AUTO_COMMUNICATION_DEMOS), kw.seed)
        }),
        Some(Some(n)) => Some(CommunicationParams::new(n, kw.seed)),
    };
    Ok(p)
}
