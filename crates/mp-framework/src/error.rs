//! The crate's error type.

use mp_bcm::BcmError;
use mp_gmm::GmmError;
use mp_gp::GpError;

/// Everything that can go wrong when building or querying a [`Library`](crate::Library).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FrameworkError {
    /// A dataset has fewer than two demonstrations (a GP over task parameters needs ≥ 2).
    #[error("dataset {dataset} has {n_demos} demonstrations; at least 2 are needed")]
    TooFewDemos {
        /// Dataset index.
        dataset: usize,
        /// Number of demonstrations it has.
        n_demos: usize,
    },
    /// No datasets (training) or no experts (prediction).
    #[error("empty library: no datasets")]
    EmptyLibrary,
    /// Dimensions disagree across demonstrations (`what` says which).
    #[error("dataset {dataset}, demo {demo}: {what} is {got}, expected {expected}")]
    DimMismatch {
        /// What was compared ("sample columns", "task parameters").
        what: &'static str,
        /// Dataset index.
        dataset: usize,
        /// Demonstration index in the dataset.
        demo: usize,
        /// Expected size (from the first demonstration of the library).
        expected: usize,
        /// Size found.
        got: usize,
    },
    /// A demonstration is too small: fewer than 2 columns (`[t, x…]`) or fewer rows than `K`.
    #[error(
        "dataset {dataset}, demo {demo}: {n_rows} samples of {n_cols} columns is too small for K = {n_components}"
    )]
    DemoTooSmall {
        /// Dataset index.
        dataset: usize,
        /// Demonstration index.
        demo: usize,
        /// Rows.
        n_rows: usize,
        /// Columns.
        n_cols: usize,
        /// Components asked for.
        n_components: usize,
    },
    /// A NaN or infinite value in the input (`what`: "samples", "task", "query", "time grid").
    #[error("non-finite value {value} in {what} ({})", location(what, *dataset, *demo, *index))]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Dataset index (0, and not shown, for inputs of no demonstration: a query, a time grid).
        dataset: usize,
        /// Demonstration index (0, and not shown, for inputs of no demonstration).
        demo: usize,
        /// Flat index of the value (column-major for samples).
        index: usize,
        /// The value.
        value: f64,
    },
    /// The query's task parameters `Q*` have the wrong length.
    #[error("Q* has {got} task parameters, the library was trained with {expected}")]
    TaskLength {
        /// Task dimension of the library.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// An invalid parameter.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParam {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The constraint violated.
        reason: &'static str,
    },
    /// GRBCM was asked for but the library has no communication expert.
    #[error("GRBCM needs a communication expert: set LibraryParams::communication before training")]
    NoCommunicationExpert,
    /// Fitting the GMM of a demonstration failed.
    #[error("GMM fit of dataset {dataset}, demo {demo}: {source}")]
    Gmm {
        /// Dataset index.
        dataset: usize,
        /// Demonstration index.
        demo: usize,
        /// The mp-gmm error.
        source: GmmError,
    },
    /// Decoding a Θ or running GMR on it failed (should not happen: see [`crate::ThetaCodec`]).
    #[error("decoding Θ / GMR: {0}")]
    Decode(GmmError),
    /// Fitting or querying the GP of an expert failed (`expert` = `usize::MAX` for the
    /// communication expert).
    #[error("GP of {}: {source}", expert_label(*expert))]
    Gp {
        /// Expert (dataset) index.
        expert: usize,
        /// The mp-gp error.
        source: GpError,
    },
    /// A frame or task-frame map is invalid (shape, non-finite, not a rotation, bad index).
    #[error("invalid frame: {reason}")]
    InvalidFrame {
        /// What is wrong.
        reason: String,
    },
    /// A declared cos/sin pair of the task vector is not a unit vector.
    #[error(
        "task orientation (cos, sin) = ({cos}, {sin}) is not a unit vector (|cos² + sin² − 1| > {tolerance})"
    )]
    NotUnitOrientation {
        /// The cosine given.
        cos: f64,
        /// The sine given.
        sin: f64,
        /// The tolerance.
        tolerance: f64,
    },
    /// A shard of a [`ShardedLibrary`](crate::ShardedLibrary) differs from the first shard in
    /// something every shard must share (model files from different trainings).
    #[error(
        "shard {shard} does not match shard 0: its {what} differs (shards must come from one training)"
    )]
    ShardMismatch {
        /// Index of the shard.
        shard: usize,
        /// What differs.
        what: &'static str,
    },
    /// An error in one shard of a [`ShardedLibrary`](crate::ShardedLibrary).
    #[error("shard {shard}: {source}")]
    InShard {
        /// Index of the shard.
        shard: usize,
        /// The shard's error.
        #[source]
        source: Box<FrameworkError>,
    },
    /// A staged (distributed) training was given its parts out of step: a summary or directive
    /// of another stage, shards out of order, a template of another library
    /// ([`TrainPlan`](crate::TrainPlan), [`ShardTraining`](crate::ShardTraining)).
    #[error("staged training out of step: {reason}")]
    Staging {
        /// What did not fit.
        reason: String,
    },
    /// A stored library is internally inconsistent (edited or crafted model file).
    #[error("inconsistent library: {reason}")]
    Inconsistent {
        /// What does not match.
        reason: String,
    },
    /// An expert index out of range.
    #[error("no expert {index}: the library has {n_experts}")]
    NoSuchExpert {
        /// Index asked for.
        index: usize,
        /// Number of experts.
        n_experts: usize,
    },
    /// The fusion failed.
    #[error("fusion: {0}")]
    Bcm(#[from] BcmError),
    /// A demonstration's orientations cannot be used: missing where others have them, of the
    /// wrong length, not unit, or spread too widely for one mean (issue 21).
    #[error("orientation of dataset {dataset}, demo {demo}: {reason}")]
    Orientation {
        /// Dataset index (0 for a library-wide problem).
        dataset: usize,
        /// Demonstration index.
        demo: usize,
        /// What is wrong.
        reason: String,
    },
}

/// Where a non-finite value sits: dataset and demonstration only for a demonstration's data.
fn location(what: &str, dataset: usize, demo: usize, index: usize) -> String {
    match what {
        "samples" | "task" => format!("dataset {dataset}, demo {demo}, index {index}"),
        _ => format!("index {index}"),
    }
}

/// `expert k`, or the communication expert for [`COMMUNICATION_EXPERT`].
fn expert_label(expert: usize) -> String {
    if expert == COMMUNICATION_EXPERT {
        "the communication expert (GRBCM)".into()
    } else {
        format!("expert {expert}")
    }
}

/// Result alias of this crate.
pub type Result<T, E = FrameworkError> = std::result::Result<T, E>;

/// Index used in [`FrameworkError::Gp`] for the communication expert.
pub const COMMUNICATION_EXPERT: usize = usize::MAX;
