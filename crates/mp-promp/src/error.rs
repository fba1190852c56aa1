//! The crate's error type.

/// Everything that can go wrong when fitting or querying a (contextual) ProMP.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ProMpError {
    /// No demonstrations were given.
    #[error("no demonstrations")]
    NoDemonstrations,
    /// A demonstration has fewer than 2 rows or no position column (rows are `[t, x1..xd]`).
    #[error("demonstration {demo_idx} is {n_rows}×{n_cols}: need at least 2 rows and 2 columns")]
    EmptyDemonstration {
        /// Index of the demonstration.
        demo_idx: usize,
        /// Its number of rows (samples).
        n_rows: usize,
        /// Its number of columns (time + dimensions).
        n_cols: usize,
    },
    /// A contextual ProMP needs at least `min` demonstrations.
    #[error("{n_demos} demonstration(s), need at least {min}")]
    TooFewDemonstrations {
        /// Number given.
        n_demos: usize,
        /// Number needed.
        min: usize,
    },
    /// A demonstration holds NaN or ±inf.
    #[error("demonstration {demo_idx} has a non-finite value at row {row}, column {col}")]
    NonFinite {
        /// Index of the demonstration.
        demo_idx: usize,
        /// Row of the value.
        row: usize,
        /// Column of the value.
        col: usize,
    },
    /// An argument other than a demonstration (a context, phase, via point, …) is NaN or ±inf.
    #[error("non-finite value in {what}")]
    NonFiniteInput {
        /// Which argument.
        what: &'static str,
    },
    /// Time does not strictly increase in a demonstration (so its duration may be zero).
    #[error("time does not increase at row {row} of demonstration {demo_idx}")]
    NonIncreasingTime {
        /// Index of the demonstration.
        demo_idx: usize,
        /// First row whose time is not larger than the previous one.
        row: usize,
    },
    /// Sizes that must agree do not (number of dimensions, via-point length, …).
    #[error("dimension mismatch in {what}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// Which argument.
        what: &'static str,
        /// The size the model expects.
        expected: usize,
        /// The size given.
        found: usize,
    },
    /// The number of contexts differs from the number of demonstrations.
    #[error("{n_contexts} contexts for {n_demos} demonstrations")]
    ContextCountMismatch {
        /// Number of demonstrations.
        n_demos: usize,
        /// Number of contexts.
        n_contexts: usize,
    },
    /// A context has the wrong length (or is empty).
    #[error("context of length {found}, expected {expected}")]
    ContextLengthMismatch {
        /// The model's context length (that of the first context when fitting; at least 1).
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// A covariance (or Gram) matrix stayed singular after the documented regulariser and the
    /// largest jitter [`MAX_RELATIVE_JITTER`](crate::MAX_RELATIVE_JITTER) × mean diagonal.
    #[error("{what} ({size}×{size}) is not positive definite even with jitter {max_jitter:e}")]
    SingularCovariance {
        /// Which matrix.
        what: &'static str,
        /// Its size.
        size: usize,
        /// The largest jitter tried on its diagonal.
        max_jitter: f64,
    },
    /// A parameter is out of its range.
    #[error("parameter {name} = {value} is out of range")]
    InvalidParameter {
        /// Its name in [`ProMpParams`](crate::ProMpParams).
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// [`ContextualProMp::predict_duration`](crate::ContextualProMp::predict_duration) on a
    /// model fitted without [`ProMpParams::learn_duration`](crate::ProMpParams::learn_duration).
    #[error("the model was fitted without learn_duration")]
    DurationNotLearned,
    /// The number of quaternion trajectories differs from the number of demonstrations
    /// ([`ContextualPoseProMp::fit`](crate::ContextualPoseProMp::fit)).
    #[error("{n_quaternions} quaternion trajectories for {n_demos} demonstrations")]
    QuaternionCountMismatch {
        /// Number of demonstrations.
        n_demos: usize,
        /// Number of quaternion trajectories.
        n_quaternions: usize,
    },
    /// A demonstration's quaternions are not `expected_rows × 4` (one `[w, x, y, z]` row per
    /// sample of the demonstration, at least one).
    #[error(
        "quaternions of demonstration {demo_idx} are {n_rows}×{n_cols}, expected {expected_rows}×4"
    )]
    QuaternionShape {
        /// Index of the demonstration.
        demo_idx: usize,
        /// Number of samples (rows) the demonstration has.
        expected_rows: usize,
        /// Rows of its quaternion matrix.
        n_rows: usize,
        /// Columns of its quaternion matrix.
        n_cols: usize,
    },
    /// An input quaternion holds NaN or ±inf.
    #[error(
        "quaternion at row {row} of demonstration {demo_idx} has a non-finite component {component}"
    )]
    NonFiniteQuaternion {
        /// Index of the demonstration.
        demo_idx: usize,
        /// Row (sample) of the quaternion.
        row: usize,
        /// Its component, 0..4 for `w, x, y, z`.
        component: usize,
    },
    /// An input quaternion is not of unit length: `|‖q‖ − 1|` exceeds
    /// [`UNIT_QUATERNION_TOLERANCE`](crate::UNIT_QUATERNION_TOLERANCE).
    #[error("quaternion at row {row} of demonstration {demo_idx} has norm {norm}, not 1")]
    NonUnitQuaternion {
        /// Index of the demonstration.
        demo_idx: usize,
        /// Row (sample) of the quaternion.
        row: usize,
        /// Its Euclidean norm.
        norm: f64,
    },
    /// A predicted quaternion (the conditional mean of the four components, before
    /// normalisation) is shorter than
    /// [`MIN_PREDICTED_QUATERNION_NORM`](crate::MIN_PREDICTED_QUATERNION_NORM), so it names no
    /// rotation: the demonstrations disagree there by about 360° (q against −q).
    #[error("predicted quaternion at phase index {phase_idx} has norm {norm:e}, too close to 0")]
    DegenerateQuaternion {
        /// Index into the queried phases.
        phase_idx: usize,
        /// Norm of the unnormalised prediction.
        norm: f64,
    },
}
