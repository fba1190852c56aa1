//! Gaussian-process regression with ARD kernels and evidence maximisation (the paper's Sect. 4.1).
//!
//! A [`Gp`] maps task parameters (n × d inputs) to p outputs that share one kernel: one Cholesky
//! factor of `K + σ_ω² I` serves all output columns, the log marginal likelihood (Eq. (12), with
//! `−n/2 ln 2π` per output) is summed over them, and its gradient (Eq. (13)) is computed in
//! O(n² (d + p)) after one O(n³) inverse, as `½ tr((α αᵀ − p K⁻¹) ∂K/∂θ)`.
//!
//! - [`Kernel`]: ARD squared exponential (Eq. (9), noise counted once), Matérn 3/2 and 5/2.
//! - [`GpParams`] → [`GpParams::fit`]: hyperparameter policy as data ([`Tuning`]: fixed or optimised
//!   within bounds), data-driven initial guess, seeded restarts, L-BFGS in log space: up to 12
//!   rows argmin's (More–Thuente) with the bounds enforced by a smooth `tanh` reparametrisation,
//!   above it a projected L-BFGS on the box itself (private `bounded` module: a bound is reached
//!   in one step, as L-BFGS-B does). [`GpParams::fit_shared`]
//!   maximises a sum of LMLs with shared hyperparameters (Eq. (14));
//!   [`log_marginal_likelihood_and_gradient`] exposes the objective itself; with a
//!   [`HyperPrior`] (Gaussian on the log-hyperparameters) the fit is a MAP estimate instead.
//! - [`OutputScaling`]: none, centre, standardise, or a given mean/scale shared by many experts.
//! - [`Gp::predict`], [`Gp::predict_batch`], [`Gp::predict_covariance`]: Eqs. (10)-(11) from the
//!   cached factor; [`FitReport`] records iterations, rejected evaluations, jitter.
//! - [`Basis`]: an optional explicit linear basis `h(x) = [1, x]` with a Gaussian prior on its
//!   coefficients (Rasmussen & Williams §2.7, zero prior mean), marginalised into the covariance
//!   as `σ_b² + σ_l² xᵀx'`; [`Gp::prior_variance_at`] is then the query-dependent prior variance.
//!
//! Deliberately left out: sparse/approximate GPs, non-zero prior means of the basis coefficients
//! (b̄ ≠ 0) and vague (infinite-variance) basis priors, other mean functions, per-output kernels,
//! kernel algebra.
//!
//! Costs: one LML + gradient evaluation is n³ flops (Cholesky n³/3, then the lower triangle of
//! `K⁻¹` from the factor, 2n³/3 as LAPACK's potri, by a blocked backward recurrence) plus
//! one O(n² (d + p)) sweep over the lower triangle that yields every gradient entry; the basis
//! adds O(n² d). Up to 12 rows a hand-written unblocked Cholesky and inverse avoid faer's fixed
//! overhead (measured crossover ≈ 8-16 rows); above it a blocked Cholesky and inverse on faer's
//! sequential kernels do the dense work (near the single-core DGEMM rate at n = 1024). Parallelism:
//! callers parallelise over experts; a GP with at least 256 rows fitted from a thread that is not
//! a rayon worker uses rayon's global pool for its fill, factorisation, inverse and sweep (one
//! pool, no nesting; faer's own `rayon` feature stays off), with results bit-identical to the
//! sequential ones (fixed block grid, reductions in column order). Predictions cost O(n (d + p)) for the mean and O(n²) for the
//! variance; [`Gp::predict_batch`] / [`Gp::predict_batch_into`] solve blocks of queries at once.
//! Measured (release, one thread): LML + gradient 1.1 ms at n = 256 and 0.29 s at n = 2048; a fit
//! of 1,000 experts with n = 4, p = 30 and 3 starts ≈ 0.2-0.4 s; inside a fit at n = 1024,
//! d = 3 one evaluation takes ≈ 40 ms (the Cholesky ≈ 13.5 ms, the inverse ≈ 22.5 ms: ≈ 27 and
//! 34 GFlop/s against faer's ≈ 45 GFlop/s DGEMM on the same core; docs/results.md and
//! crates/mpfuse-py/bench/RESULTS.md have the comparisons with scikit-learn).
//! Cross-checked in the tests against closed forms, a dense nalgebra formula (also R&W eqs.
//! (2.41)-(2.42) for the basis), central finite differences, and reference values from
//! scikit-learn's `GaussianProcessRegressor`.

mod bounded;
mod dense;
mod error;
mod kernel;
mod lml;
mod model;
mod params;
mod scaling;
mod serde_matrix;

#[cfg(test)]
mod tests;

pub use error::{DataKind, GpError, Hyperparameter};
pub use kernel::{Hyperparameters, Kernel};
pub use lml::log_marginal_likelihood_and_gradient;
pub use model::{FitReport, Gp, OutputPrediction, Prediction, PredictiveCovariance};
pub use params::{Basis, DEFAULT_BOUNDS, GpParams, HyperPrior, Tuning, pooled_standardization};
pub use scaling::{OutputScaling, Scaling};
