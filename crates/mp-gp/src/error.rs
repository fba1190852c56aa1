//! The crate's error type.

use std::fmt;

/// Which hyperparameter an error or a policy refers to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Hyperparameter {
    /// The signal variance `σ_f²` of Eq. (9).
    SignalVariance,
    /// The length scale `l_dim` of input dimension `dim` (Eq. (9)'s `Λ`).
    LengthScale {
        /// Input dimension (column of `x`).
        dim: usize,
    },
    /// The white-noise variance `σ_ω²` of Eq. (8).
    NoiseVariance,
    /// The prior variance `σ_b²` of the explicit basis's constant coefficient.
    BiasVariance,
    /// The prior variance `σ_l²` of the explicit basis's slope coefficients.
    SlopeVariance,
}

impl fmt::Display for Hyperparameter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::SignalVariance => write!(f, "signal variance"),
            Self::LengthScale { dim } => write!(f, "length scale {dim}"),
            Self::NoiseVariance => write!(f, "noise variance"),
            Self::BiasVariance => write!(f, "bias variance"),
            Self::SlopeVariance => write!(f, "slope variance"),
        }
    }
}

/// Which argument a data error refers to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum DataKind {
    /// Training inputs `x` (n × d).
    Inputs,
    /// Training outputs `y` (n × p).
    Outputs,
    /// A query point `x_*`.
    Query,
}

impl fmt::Display for DataKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Inputs => write!(f, "inputs"),
            Self::Outputs => write!(f, "outputs"),
            Self::Query => write!(f, "query"),
        }
    }
}

/// Errors of Gaussian-process fitting and prediction.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GpError {
    /// No training rows, no input columns, no output columns, or no datasets.
    #[error("empty data: {n_rows} rows, {n_inputs} input columns, {n_outputs} output columns")]
    EmptyData {
        /// Number of rows.
        n_rows: usize,
        /// Number of input columns `d`.
        n_inputs: usize,
        /// Number of output columns `p`.
        n_outputs: usize,
    },
    /// A NaN or infinite value in the data.
    #[error("non-finite value {value} in {kind} at row {row}, column {col}")]
    NonFinite {
        /// Which argument.
        kind: DataKind,
        /// Row of the value (0 for a query point).
        row: usize,
        /// Column of the value.
        col: usize,
        /// The offending value.
        value: f64,
    },
    /// `x` and `y` have different numbers of rows.
    #[error("inputs have {x_rows} rows but outputs have {y_rows}")]
    RowMismatch {
        /// Rows of `x`.
        x_rows: usize,
        /// Rows of `y`.
        y_rows: usize,
    },
    /// A dimension does not match the model (query width, length-scale count, scaling length).
    #[error("{what}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// What was measured.
        what: &'static str,
        /// Expected size.
        expected: usize,
        /// Size given.
        found: usize,
    },
    /// Two training rows are identical while the noise variance is zero, so `K` is singular.
    #[error(
        "rows {first} and {second} have identical inputs and the noise variance is zero: K is singular"
    )]
    DuplicateInputs {
        /// First row.
        first: usize,
        /// Second row.
        second: usize,
    },
    /// The kernel matrix `K + σ_ω² I` is not numerically positive definite, even with jitter.
    #[error(
        "kernel matrix not positive definite at pivot {pivot} (jitter tried up to {max_jitter})"
    )]
    NotSpd {
        /// Index of the failing Cholesky pivot.
        pivot: usize,
        /// Largest absolute jitter tried on the diagonal.
        max_jitter: f64,
    },
    /// Bounds that are not `0 < lower < upper < ∞`.
    #[error(
        "invalid bounds for {hyperparameter}: [{lower}, {upper}] (need 0 < lower < upper < inf)"
    )]
    InvalidBounds {
        /// Which hyperparameter.
        hyperparameter: Hyperparameter,
        /// Lower bound given.
        lower: f64,
        /// Upper bound given.
        upper: f64,
    },
    /// A hyperparameter value that is non-finite or non-positive (the noise and basis variances
    /// may be 0).
    #[error("invalid value {value} for {hyperparameter}")]
    InvalidHyperparameter {
        /// Which hyperparameter.
        hyperparameter: Hyperparameter,
        /// Value given.
        value: f64,
    },
    /// A given output scale that is not finite and positive, or a non-finite mean.
    #[error("invalid output scaling for column {column}: mean {mean}, scale {scale}")]
    InvalidScaling {
        /// Output column.
        column: usize,
        /// Mean given.
        mean: f64,
        /// Scale given.
        scale: f64,
    },
    /// An optimiser setting out of range (zero iterations, non-positive tolerance, ...).
    #[error("invalid optimiser setting {name} = {value}")]
    InvalidSetting {
        /// Name of the setting.
        name: &'static str,
        /// Value given.
        value: f64,
    },
    /// A prediction overflowed from finite inputs (only a crafted or corrupted stored model, whose
    /// `α` holds huge finite values, can get here): an error, never an `Ok` with inf or NaN.
    #[error("the prediction's {what} is not finite (a corrupted or hostile stored model?)")]
    NonFiniteResult {
        /// Which quantity overflowed.
        what: &'static str,
    },
    /// Every objective evaluation of every restart failed (non-SPD kernel matrix).
    #[error("hyperparameter optimisation found no valid point ({n_rejected} rejected evaluations)")]
    OptimisationFailed {
        /// Number of rejected evaluations.
        n_rejected: usize,
    },
}
