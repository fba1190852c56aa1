//! The crate's error type.

use crate::FusionRule;

/// Everything that can go wrong when fusing expert predictions.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BcmError {
    /// No expert predictions were given.
    #[error("no experts to fuse")]
    NoExperts,
    /// No outputs (or no queries) were given.
    #[error("empty prediction: {n_queries} queries x {n_outputs} outputs")]
    Empty {
        /// Number of query points.
        n_queries: usize,
        /// Number of output dimensions.
        n_outputs: usize,
    },
    /// A buffer does not have the length its shape implies.
    #[error("buffer `{what}` has length {got}, expected {expected}")]
    ShapeMismatch {
        /// Which buffer.
        what: &'static str,
        /// Length that the shape implies.
        expected: usize,
        /// Length actually given.
        got: usize,
    },
    /// An expert mean is NaN or infinite, or an expert variance is not a finite positive number.
    #[error(
        "expert {expert}, query {query}, output {output}: invalid prediction (mean {mean}, variance {var})"
    )]
    InvalidPrediction {
        /// Expert index.
        expert: usize,
        /// Query index.
        query: usize,
        /// Output index.
        output: usize,
        /// The mean given.
        mean: f64,
        /// The variance given.
        var: f64,
    },
    /// The prior (or communication expert) is NaN/infinite or has a non-positive variance.
    #[error("invalid {what} at index {index}: mean {mean}, variance {var}")]
    InvalidBase {
        /// "prior" or "communication expert".
        what: &'static str,
        /// Flat index (output for the prior, query * n_outputs + output for the communication expert).
        index: usize,
        /// The mean given.
        mean: f64,
        /// The variance given.
        var: f64,
    },
    /// The fused mean or variance is not finite although every input was (the precision-weighted
    /// sums overflowed, e.g. means near ±1e300 with tiny variances).
    #[error(
        "query {query}, output {output}: fused result overflowed (mean {mean}, variance {var})"
    )]
    NonFiniteResult {
        /// Query index.
        query: usize,
        /// Output index.
        output: usize,
        /// The fused mean computed.
        mean: f64,
        /// The fused variance computed.
        var: f64,
    },
    /// GRBCM was requested without the communication expert's prediction.
    #[error("GRBCM needs the communication expert's prediction")]
    MissingCommunication,
    /// A parameter is out of range.
    #[error("invalid parameter `{name}`: {value}")]
    InvalidParam {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// Fusion statistics were computed for another rule than the one merging or finishing them.
    #[error("fusion statistics for rule {got:?} where {expected:?} was expected")]
    StatsRuleMismatch {
        /// The rule of the receiving statistics (or of the engine).
        expected: FusionRule,
        /// The rule of the statistics given.
        got: FusionRule,
    },
    /// Fusion statistics of another shape (queries × outputs).
    #[error(
        "fusion statistics of {got_queries} x {got_outputs} where {expected_queries} x {expected_outputs} was expected"
    )]
    StatsShapeMismatch {
        /// Queries expected.
        expected_queries: usize,
        /// Outputs expected.
        expected_outputs: usize,
        /// Queries of the statistics given.
        got_queries: usize,
        /// Outputs of the statistics given.
        got_outputs: usize,
    },
    /// Fusion statistics computed against another base: the prior, or GRBCM's communication
    /// expert, compared bit for bit (`0.0` and `-0.0` differ).
    #[error(
        "fusion statistics against another {what} at index {index}: N({got_mean}, {got_var}) where N({expected_mean}, {expected_var}) was expected"
    )]
    StatsBaseMismatch {
        /// "prior" or "communication expert".
        what: &'static str,
        /// Flat index of the first difference (output for the prior, query * n_outputs + output
        /// for the communication expert).
        index: usize,
        /// Base mean of the receiving statistics.
        expected_mean: f64,
        /// Base variance of the receiving statistics.
        expected_var: f64,
        /// Base mean of the statistics given.
        got_mean: f64,
        /// Base variance of the statistics given.
        got_var: f64,
    },
    /// The fallback rule must itself never fail (PoE or gPoE).
    #[error("fallback rule {rule:?} can fail itself; use Poe or Gpoe")]
    InvalidFallback {
        /// The rule given.
        rule: FusionRule,
    },
}
