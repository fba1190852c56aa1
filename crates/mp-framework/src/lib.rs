//! The distributed movement-primitive framework (the paper's Sect. 4): a library of datasets,
//! one GP expert per dataset mapping task parameters `Q` to GMM parameters Θ, fused by a
//! Bayesian committee.
//!
//! Pipeline ([`Library::train`], [`Library::predict`]): each [`Demonstration`] (`[t, x…]` rows
//! plus task parameters) → a `K`-component GMM by EM with time-bin initialisation, components
//! sorted by time mean (mp-gmm) → Θ in an unconstrained encoding that always decodes to a valid
//! GMM ([`ThetaCodec`]: centred log-ratio weights, raw means, matrix-log or log-Cholesky
//! covariances) → one library-wide [`Standardisation`] of Θ, so every expert has the same prior
//! → one GP per [`Dataset`] (mp-gp; per-expert or shared hyperparameters, Eq. (14)) → for `Q*`
//! every expert's Θ prediction with its variance is fused by mp-bcm (BCM Eqs. (20)-(21) by
//! default; PoE, gPoE, rBCM, GRBCM) → decoded GMM → GMR trajectory, plus an optional band that
//! carries the committee's uncertainty about Θ through decode + GMR ([`BandMethod`]).
//! [`Prediction`] exposes what the paper's Fig. 6 plots: every expert's prediction, interval,
//! the coefficient the rule really applies to it and its share of the information over the
//! prior ([`ExpertPrediction`]), the prior's/base's coefficient, the safeguard counts
//! ([`Diagnostics`]) and whether any expert is informed at `Q*` ([`Competence`]).
//! [`Library::suggest`] ranks the task vectors where the committee is least certain. [`Library::fuse_theta_batch`] fuses Θ at many
//! `Q*` at once (mp-bcm's flat batch API); [`Library::add_dataset`] adds an expert without
//! retraining the others (the Θ standardisation is frozen at the first training).
//! [`Library::into_shards`] splits a library into shards of experts that a [`ShardedLibrary`]
//! predicts with as the whole library, through mp-bcm's mergeable fusion statistics.
//!
//! Errors are typed ([`FrameworkError`]): fewer than 2 demonstrations, inconsistent sample or
//! task dimensions, NaN/inf, a `Q*` of the wrong length, an empty library (`K` is a library
//! parameter, so it cannot differ between demonstrations).
//!
//! Not here: file formats and plotting (mpfuse, mp-bench), TP-GMM (mp-tpgmm), task-frame
//! geometry (the caller encodes `Q`, angles as cos/sin).
//!
//! Deviations from the paper (docs/paper-notes.md): Θ is encoded, not raw; Θ is
//! standardised library-wide; the GP prior variance is common to all experts; the length-scale
//! bounds come by default from the library's spread of task parameters ([`LengthScaleBounds`]:
//! `[0.1, 0.5] × R`, `R` the RMS distance of all `Q` from their mean, fixed at the first
//! training), so that an expert with four demonstrations cannot stay confident a library-width
//! away from its data, with the lower bound raised to the spacing of a dataset's own
//! demonstrations, below which the evidence cannot tell signal from noise (the paper does not
//! say how its bounds were set). Since issue 20 the default also encodes every demonstration on
//! its phase with its duration learned from the task ([`TimeAxis`], [`Timing`]) and lets the
//! experts model what a library-wide linear trend of Θ in the task leaves ([`Trend`],
//! [`LibraryTrend`]); since its second round it writes every demonstration relative to a task
//! offset blended over the movement ([`TaskBlend`]), appends the path detail the mixture cannot
//! draw to Θ as RBF weights ([`ResidualBasis`]) and shares the time windows
//! ([`TimePartition::Shared`]); the paper preset keeps none of these.
//!
//! Cost: training `O(Σ_demos EM) + O(M n³)` per hyperparameter evaluation, parallel over
//! demonstrations and experts with rayon (identical results for any thread count); a
//! prediction is `M` GP predictions (`O(n²)` each), an `O(M P)` fusion and one GMR. Measured
//! (release, loaded 2-core machine): training M = 1,000 experts of n = 4 demonstrations in
//! ≈ 0.7 s, one prediction for M = 12 in ≈ 22 µs (GMR over 100 steps included).

mod blend;
mod data;
mod error;
mod experts;
mod frames;
mod library;
mod orientation;
mod params;
mod predict;
mod residual;
mod shard;
mod staged;
mod suggest;
#[cfg(test)]
mod tests;
mod theta;
pub(crate) mod trend;

pub use blend::{BlendPoints, PHASE_BINS, SHAPE_TERMS, TaskBlend};
pub use data::{Dataset, Demonstration, Dims};
pub use error::{COMMUNICATION_EXPERT, FrameworkError, Result};
pub use experts::Expert;
pub use frames::{Frame, FrameAssignment, FrameChoice, Orientation, TaskFrameMap, UNIT_TOLERANCE};
pub use library::{BOUND_TOLERANCE, BoundCounts, Library, TrainProgress, TrainReport, TrainStage};
pub use mp_bcm::{Fused, FusionRule};
pub use orientation::{
    ORIENTATION_DIMS, OrientationCodec, OrientationPoints, OrientationTrajectory, PROFILE_BINS,
    fuse_on_manifold, yaw_quat,
};
pub use params::{
    CommunicationParams, DEFAULT_PATH_RESIDUAL, FramePolicy, GmrRefit, GpSettings, GpStructure,
    HyperMode, LengthScaleBounds, LibraryParams, MAX_PATH_RESIDUAL, MeanFunction, TaskScaling,
    ThetaEnd, TimeAxis, TimePartition, Trend,
};
pub use predict::{
    Band, BandMethod, COMPETENCE_THRESHOLD, Competence, Diagnostics, ExpertKind, ExpertPrediction,
    NearestDataset, PredictOptions, Prediction, ShardOutputs, TimeGrid, Trajectory, retrieve,
};
pub use residual::ResidualBasis;
pub use shard::ShardedLibrary;
pub use staged::{Directive, PlanStep, ShardSummary, ShardTraining, TrainPlan, TrainTemplate};
pub use suggest::{SuggestOptions, Suggestion, TaskBox};
pub use theta::{CovarianceEncoding, Standardisation, ThetaCodec};
pub use trend::{LibraryTrend, RIDGE_GRID, Timing};
