//! Probabilistic movement primitives (ProMP; Paraschos, Daniel, Peters and Neumann, "Probabilistic
//! movement primitives", NeurIPS 2013) and contextual ProMPs, a baseline beside TP-GMM (GitHub
//! issue 20). Defaults, basis and formulas are those of movement_primitives 0.9.1 by DFKI
//! (`movement_primitives.promp.ProMP`), the contextual form its
//! `test/test_contextual_promps.py` recipe with gmr 2.0.3; each item names what it mirrors.
//!
//! A demonstration has rows `[t, x1..xd]`; its time becomes the phase
//! `s = (t − t0) / (t_end − t0)` ∈ [0, 1]. A position is `y(s) = Ψ(s)ᵀ w` with `n` normalised
//! RBFs per dimension ([`ProMpParams::basis`]); [`ProMp::fit`] fits each demonstration's
//! weights by ridge regression and their Gaussian `N(μ_w, Σ_w)`; [`ProMp::trajectory`] gives
//! the mean and covariance `Ψᵀ Σ_w Ψ` per phase; [`ProMp::condition_via_point`] conditions on
//! a via point. [`ContextualProMp`] fits one Gaussian over `[context, weights]` and conditions
//! it on a new context; optionally (our extension, [`ProMpParams::learn_duration`]) it also
//! regresses the duration, to return to absolute time. [`ContextualPoseProMp`] adds
//! orientations: unit quaternions, sign-aligned ([`align_quaternion_signs`]), as four more
//! outputs, normalised after conditioning (a Euclidean approximation, not a Riemannian model).
//!
//! Deliberately left out: movement_primitives' EM learning (`ProMP.imitate`), velocities,
//! sampling, mixtures of more than one component over `[context, weights]`, phase estimation
//! and time warping; query phases are used as given (movement_primitives divides its query
//! times by their maximum).
//!
//! Numerics: solves by Cholesky, never explicit inverses; a factorisation that fails is retried
//! with jitter up to [`MAX_RELATIVE_JITTER`] × its mean diagonal and the jitter is recorded in
//! [`ProMpReport`]; covariances are symmetrised after every update. Cross-check against the
//! Python reference: `tests/xcheck.rs` (numbers from `xcheck/contextual_promp.py`), ≤ 1e-9.

mod contextual;
mod error;
mod linalg;
mod orientation;
mod params;
mod promp;

pub use contextual::ContextualProMp;
pub use error::ProMpError;
pub use linalg::MAX_RELATIVE_JITTER;
pub use orientation::{
    ContextualPoseProMp, MIN_PREDICTED_QUATERNION_NORM, PosePrediction, UNIT_QUATERNION_TOLERANCE,
    align_quaternion_signs,
};
pub use params::ProMpParams;
pub use promp::{ProMp, ProMpReport, ProMpTrajectory};

#[cfg(test)]
mod tests;
