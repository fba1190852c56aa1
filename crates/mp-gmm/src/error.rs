//! The crate's error type.

/// Everything that can go wrong in this crate, with the values a caller needs to act on it.
///
/// Data-dependent failures (non-finite samples, too few samples, covariances that stay
/// singular after regularisation) and invalid parameters are reported here, never by a panic.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GmmError {
    /// A NaN or infinite value in an input (`what` names the argument).
    #[error("non-finite value {value} in {what} at row {row}, column {col}")]
    NonFinite {
        /// Which argument held the value (e.g. "data", "mean", "cov", "query").
        what: &'static str,
        /// Row of the value (0 for vectors).
        row: usize,
        /// Column of the value.
        col: usize,
        /// The offending value.
        value: f64,
    },
    /// The data set has no samples or no dimensions.
    #[error("empty data: {n_samples} samples of dimension {dim}")]
    EmptyData {
        /// Number of rows given.
        n_samples: usize,
        /// Number of columns given.
        dim: usize,
    },
    /// Fewer samples than mixture components.
    #[error(
        "{n_samples} samples for {n_components} components: need at least one sample per component"
    )]
    TooFewSamples {
        /// Number of samples given.
        n_samples: usize,
        /// Number of components asked for.
        n_components: usize,
    },
    /// A covariance matrix that is not symmetric positive definite (Cholesky failed).
    ///
    /// `component` is `None` for a lone [`Gaussian`](crate::Gaussian).
    #[error(
        "covariance of component {component:?} is not SPD: Cholesky pivot {pivot} is {min_pivot:e}"
    )]
    NotSpd {
        /// Mixture component, if the matrix belongs to one.
        component: Option<usize>,
        /// Index of the first failing pivot.
        pivot: usize,
        /// Value of that pivot before the square root (≤ 0 or non-finite).
        min_pivot: f64,
    },
    /// A covariance matrix that is not symmetric (beyond round-off).
    #[error(
        "covariance is not symmetric: entry ({row}, {col}) differs from its transpose by {diff:e}"
    )]
    NotSymmetric {
        /// Row of the worst entry.
        row: usize,
        /// Column of the worst entry.
        col: usize,
        /// Absolute difference to the transposed entry.
        diff: f64,
    },
    /// During EM a component covariance stayed singular even after `reg_covar` and the largest
    /// jitter (typically zero-variance data with `reg_covar = 0`).
    #[error(
        "component {component} singular at EM iteration {iteration} after jitter {jitter:e} (pivot {min_pivot:e})"
    )]
    SingularCovariance {
        /// Component index.
        component: usize,
        /// EM iteration (0 = initialisation).
        iteration: usize,
        /// Largest jitter tried (added to the diagonal on top of `reg_covar`).
        jitter: f64,
        /// The failing Cholesky pivot at that jitter.
        min_pivot: f64,
    },
    /// Two arguments disagree on a dimension (`what` says which).
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    DimMismatch {
        /// What was being compared.
        what: &'static str,
        /// The expected size.
        expected: usize,
        /// The size given.
        got: usize,
    },
    /// An invalid list of dimension indices (out of range, repeated, empty, or leaving no output).
    #[error("bad dimension index list {dims:?} for dimension {dim}: {reason}")]
    BadDims {
        /// The indices given.
        dims: Vec<usize>,
        /// The model's dimension.
        dim: usize,
        /// What is wrong with them.
        reason: &'static str,
    },
    /// Mixture weights that are negative, non-finite, or do not sum to one.
    #[error("bad mixture weights (sum {sum}): {reason}")]
    BadWeights {
        /// Sum of the given weights.
        sum: f64,
        /// What is wrong with them.
        reason: &'static str,
    },
    /// An invalid fitting parameter.
    #[error("bad parameter {name} = {value}: {reason}")]
    BadParam {
        /// The parameter's name in [`GmmParams`](crate::GmmParams).
        name: &'static str,
        /// Its value (as f64).
        value: f64,
        /// The constraint it violates.
        reason: &'static str,
    },
    /// The data have zero range along the dimension used for time-bin initialisation.
    #[error("dimension {dim} is constant ({value}): cannot split it into time bins")]
    ConstantDimension {
        /// The dimension.
        dim: usize,
        /// Its constant value.
        value: f64,
    },
    /// A quaternion whose norm is too far from one (or zero) to be taken as a rotation.
    #[error("quaternion {index} has norm {norm}, not within {tol:e} of one")]
    NotUnitQuaternion {
        /// Row or sample index of the quaternion (0 for a single one).
        index: usize,
        /// Its Euclidean norm.
        norm: f64,
        /// The accepted deviation `|‖q‖ − 1|`.
        tol: f64,
    },
    /// An iteration (a Gauss–Newton mean on the manifold, a GMR output estimate) reached its
    /// iteration cap without meeting its tolerance.
    #[error(
        "{what} did not converge (component {component:?}): {n_iter} iterations, last step {last_change:e}"
    )]
    NotConverged {
        /// Which iteration.
        what: &'static str,
        /// Mixture component, if the iteration belongs to one.
        component: Option<usize>,
        /// Iterations performed.
        n_iter: usize,
        /// Norm of the last step (the quantity compared with the tolerance).
        last_change: f64,
    },
    /// A component of a manifold mixture explains less than one sample (or an initial time bin
    /// holds none): its mean is undefined. The manifold EM does not re-seed; fit fewer components.
    #[error("component {component} collapsed at EM iteration {iteration}: mass {mass}")]
    CollapsedComponent {
        /// Component index.
        component: usize,
        /// EM iteration (0 = initialisation).
        iteration: usize,
        /// Its responsibility mass `N_k` (samples).
        mass: f64,
    },
}

/// Result alias of this crate.
pub type Result<T, E = GmmError> = std::result::Result<T, E>;
