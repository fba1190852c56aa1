//! The crate's error type.

use thiserror::Error;

/// Everything that can go wrong when fitting or reproducing a [`crate::TpGmm`].
///
/// Indices are 0-based. `demo: None` means the offending frame was passed to a reproduction
/// rather than being part of a training demonstration.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum TpGmmError {
    /// A hyper-parameter is out of its valid range (see [`crate::TpGmmParams`]).
    #[error("invalid parameter `{name}` = {value}")]
    InvalidParam {
        /// Parameter name, as in [`crate::TpGmmParams`].
        name: &'static str,
        /// The rejected value (counts are converted to `f64`).
        value: f64,
    },
    /// `fit` was given no demonstrations.
    #[error("no demonstrations")]
    NoDemonstrations,
    /// A demonstration has no samples.
    #[error("demonstration {demo} has no samples")]
    EmptyDemonstration {
        /// Demonstration index.
        demo: usize,
    },
    /// Samples need a time column and at least one output column.
    #[error("samples have {found} columns; need time plus at least one output (>= 2)")]
    TooFewColumns {
        /// Number of columns found.
        found: usize,
    },
    /// A demonstration's sample dimension differs from the first demonstration's.
    #[error("demonstration {demo} has {found} columns, expected {expected}")]
    DimensionMismatch {
        /// Demonstration index.
        demo: usize,
        /// Columns of the first demonstration.
        expected: usize,
        /// Columns of this demonstration.
        found: usize,
    },
    /// A demonstration (or a reproduction) does not carry the model's P frames.
    #[error("demo {demo:?} has {found} frames, expected {expected}")]
    FrameCountMismatch {
        /// Demonstration index, `None` for a reproduction.
        demo: Option<usize>,
        /// Number of frames P of the model (or of the first demonstration).
        expected: usize,
        /// Number of frames given.
        found: usize,
    },
    /// Zero frames were given (a TP-GMM needs P >= 1).
    #[error("no task frames (P = 0)")]
    NoFrames,
    /// A sample holds NaN or infinity.
    #[error("demonstration {demo}, sample {sample}, column {column} is not finite")]
    NonFiniteSample {
        /// Demonstration index.
        demo: usize,
        /// Row of the sample.
        sample: usize,
        /// Column holding the non-finite value.
        column: usize,
    },
    /// A frame's `A` is not `dim × dim` or its `b` is not of length `dim`.
    #[error(
        "demo {demo:?}, frame {frame}: A is {a_rows}x{a_cols}, b has {b_len}; expected dim {dim}"
    )]
    FrameShape {
        /// Demonstration index, `None` for a reproduction.
        demo: Option<usize>,
        /// Frame index.
        frame: usize,
        /// Expected dimension (time + outputs).
        dim: usize,
        /// Rows of `A`.
        a_rows: usize,
        /// Columns of `A`.
        a_cols: usize,
        /// Length of `b`.
        b_len: usize,
    },
    /// A frame holds NaN or infinity.
    #[error("demo {demo:?}, frame {frame} is not finite")]
    NonFiniteFrame {
        /// Demonstration index, `None` for a reproduction.
        demo: Option<usize>,
        /// Frame index.
        frame: usize,
    },
    /// A frame's `A` is singular or numerically so (reciprocal condition number below 1e-12).
    #[error("demo {demo:?}, frame {frame}: A is not invertible (rcond = {rcond:e})")]
    FrameNotInvertible {
        /// Demonstration index, `None` for a reproduction.
        demo: Option<usize>,
        /// Frame index.
        frame: usize,
        /// Smallest over largest singular value of `A`.
        rcond: f64,
    },
    /// The model is time-driven: `A` must be `blockdiag(1, A_x)` and `b[0] = 0`.
    #[error("demo {demo:?}, frame {frame} does not pass time through unchanged")]
    TimeNotPreserved {
        /// Demonstration index, `None` for a reproduction.
        demo: Option<usize>,
        /// Frame index.
        frame: usize,
    },
    /// Fewer samples in total than components.
    #[error("{n_samples} samples for {n_components} components")]
    TooFewSamples {
        /// Total number of samples over all demonstrations.
        n_samples: usize,
        /// Requested number of components K.
        n_components: usize,
    },
    /// A time bin (or k-means cluster) of the initialisation holds no sample.
    #[error("initialisation left component {component} without samples")]
    EmptyInitCluster {
        /// Component index.
        component: usize,
    },
    /// A component lost all its responsibility during EM.
    #[error(
        "component {component} collapsed (total responsibility {weight_sum:e}) at iteration {n_iter}"
    )]
    ComponentCollapsed {
        /// Component index.
        component: usize,
        /// EM iteration (1-based).
        n_iter: usize,
        /// Sum of its responsibilities over all samples.
        weight_sum: f64,
    },
    /// The log-likelihood overflowed (samples astronomically far from every component).
    #[error("non-finite log-likelihood {value} at EM iteration {n_iter}")]
    NonFiniteLikelihood {
        /// EM iteration (1-based; `n_iter + 1` for the final evaluation).
        n_iter: usize,
        /// The value.
        value: f64,
    },
    /// A covariance (or a product's precision) is not positive definite, even after jitter.
    #[error("component {component}, frame {frame:?}: not SPD (min pivot {min_pivot:e})")]
    NotSpd {
        /// Component index.
        component: usize,
        /// Frame index, `None` for a product or GMR quantity.
        frame: Option<usize>,
        /// The first non-positive pivot met by the Cholesky factorisation.
        min_pivot: f64,
    },
    /// The time grid of a reproduction is empty.
    #[error("empty time grid")]
    EmptyTimeGrid,
    /// A time of the reproduction grid is NaN or infinite.
    #[error("time step {step} is not finite")]
    NonFiniteTime {
        /// Index in the time grid.
        step: usize,
    },
    /// [`crate::product`] was given no Gaussians.
    #[error("product of no Gaussians")]
    EmptyProduct,
    /// [`crate::product`] was given Gaussians of different dimensions.
    #[error("Gaussian {index} has dimension {found}, expected {expected}")]
    ProductDimMismatch {
        /// Index in the list passed.
        index: usize,
        /// Dimension of the first Gaussian.
        expected: usize,
        /// Dimension of this one.
        found: usize,
    },
    /// An error of the underlying GMM/GMR crate (building a Gaussian or running GMR).
    #[error(transparent)]
    Gmm(#[from] mp_gmm::GmmError),
    /// [`crate::TpGmmParams::fit_per_dataset`] or [`crate::reproduce_per_dataset`] was given
    /// no datasets (models).
    #[error("no datasets")]
    NoDatasets,
    /// An error in one dataset of [`crate::TpGmmParams::fit_per_dataset`] (or in one model of
    /// [`crate::reproduce_per_dataset`]).
    #[error("dataset {dataset}: {source}")]
    InDataset {
        /// Dataset (model) index.
        dataset: usize,
        /// What went wrong there.
        #[source]
        source: Box<TpGmmError>,
    },
    /// Pose samples must be `[t, x, y]` or `[t, x, y, z]` ([`crate::PoseTpGmmParams::fit`]).
    #[error("pose samples have {found} columns; need 3 ([t, x, y]) or 4 ([t, x, y, z])")]
    PoseDimension {
        /// Number of columns found.
        found: usize,
    },
    /// A pose demonstration has a different number of quaternions than samples.
    #[error("demonstration {demo} has {samples} samples but {quats} quaternions")]
    QuaternionCountMismatch {
        /// Demonstration index.
        demo: usize,
        /// Rows of its samples.
        samples: usize,
        /// Number of quaternions.
        quats: usize,
    },
    /// A quaternion component is NaN or infinite.
    #[error("demonstration {demo}, quaternion row {row}, component {column} is not finite")]
    NonFiniteQuaternion {
        /// Demonstration index.
        demo: usize,
        /// Row (sample) of the quaternion.
        row: usize,
        /// Component (`0 = w`, `1..=3 = x, y, z`).
        column: usize,
    },
    /// A quaternion's norm differs from one by more than `tol`
    /// ([`mp_gmm::manifold::UNIT_NORM_TOL`]).
    #[error("demonstration {demo}, quaternion row {row} has norm {norm}, not 1 within {tol:e}")]
    NotUnitQuaternion {
        /// Demonstration index.
        demo: usize,
        /// Row (sample) of the quaternion.
        row: usize,
        /// Its Euclidean norm.
        norm: f64,
        /// Accepted deviation `|‖q‖ − 1|`.
        tol: f64,
    },
    /// A pose frame's spatial block is not a rotation: `max |AᵀA − I| > ROTATION_TOL` or
    /// `det A ≤ 0` ([`crate::ROTATION_TOL`]).
    #[error(
        "demo {demo:?}, frame {frame}: not a rotation (max |AᵀA − I| = {orthonormality_err:e}, det = {det})"
    )]
    FrameNotRotation {
        /// Demonstration index, `None` for a reproduction.
        demo: Option<usize>,
        /// Frame index.
        frame: usize,
        /// `max |AᵀA − I|` of the spatial block.
        orthonormality_err: f64,
        /// Its determinant.
        det: f64,
    },
    /// A Gauss–Newton mean of a pose component did not converge (data spread near the
    /// antipodal ambiguity have no unique mean).
    #[error(
        "component {component}, frame {frame}: Gauss-Newton mean not converged after {n_iter} iterations (last step {last_step:e})"
    )]
    MeanNotConverged {
        /// Component index.
        component: usize,
        /// Frame index.
        frame: usize,
        /// Iterations performed.
        n_iter: usize,
        /// Norm of the last tangent step.
        last_step: f64,
    },
    /// The iterative product of Gaussians on R^d × S³ did not converge
    /// ([`crate::manifold_product`]).
    #[error(
        "product on the manifold (component {component:?}) not converged after {n_iter} iterations (last step {last_step:e})"
    )]
    ProductNotConverged {
        /// Component index, `None` for a direct call of [`crate::manifold_product`].
        component: Option<usize>,
        /// Iterations performed.
        n_iter: usize,
        /// Norm of the last tangent step.
        last_step: f64,
    },
    /// A deserialised model whose parts do not fit together.
    #[error("inconsistent model: {reason}")]
    InconsistentModel {
        /// Which invariant failed.
        reason: &'static str,
    },
}
