//! Gaussians on the product manifold R^d × S³ (Euclidean coordinates such as time and
//! position, and one unit quaternion), their mixtures fitted by EM, and GMR with a Euclidean
//! input and a position + orientation output — Zeestraten et al. 2017, "An approach for
//! imitation learning on Riemannian manifolds" (RA-L), and Calinon 2020, "Gaussians on
//! Riemannian manifolds" (RAM), as in pbdlib-matlab's `demo_Riemannian_S3_GMR02` and
//! `demo_Riemannian_pose_GMM01`.
//!
//! - [`Quat`] (`w, x, y, z`, Hamilton product) and the S³ maps: [`exp_map`], [`log_map`]
//!   (rotations: `q ≡ −q`, pbdlib's convention), [`log_map_sphere`], [`transport`] (parallel
//!   transport between tangent spaces), [`geodesic`], [`make_continuous`] (sign continuity),
//!   [`normalize_quats`] (unit norm within [`UNIT_NORM_TOL`], else a typed error). Tangent
//!   vectors are 3-D in the base's basis (pbdlib's rotation to the identity); their norm is
//!   half the rotation angle.
//! - [`RdS3Gaussian`]: mean point and tangent covariance at it; [`weighted_mean`] by
//!   Gauss–Newton with an iteration cap and a tolerance ([`GaussNewton`]), reporting
//!   [`GmmError::NotConverged`](crate::GmmError::NotConverged) instead of looping.
//! - [`RdS3GmmParams`] → [`FittedRdS3Gmm`]: EM with time-bin or given initialisation, E-step in
//!   log space, M-step with warm-started Gauss–Newton means and `reg_covar`.
//! - [`RdS3Gmr`]: per query the iterative output mean on the manifold, covariances transported
//!   to it.
//!
//! Everything is invariant under `q → −q` of any sample. Not here: several quaternions per
//! point, other manifolds (SPD matrices, S²), k-means initialisation or re-seeding of collapsed
//! components (a collapse is an error), densities normalised on S³ (the tangent-space Gaussian
//! is used, as in the papers), and parallel passes (all serial and deterministic).
//!
//! Cross-checks (tests): closed forms (round trips, sign invariance, transport isometry,
//! point-mass and one-component cases) under proptest; quaternion products, exp/log, slerp and
//! rotation matrices against scipy 1.17.1's `Rotation` to 1e-13 (`xcheck/quaternion_reference.py`);
//! EM (priors, means, covariances, log-likelihood) and GMR (means, transported covariances)
//! against pbdlib-matlab's own maps in GNU Octave 7.3.0, from the same initialisation and
//! iteration counts, to 1e-10 (observed < 1e-14; `xcheck/riemannian_reference.m`). Unlike the
//! Euclidean EM, the manifold EM is not exactly monotone: once converged the log-likelihood may
//! drift down by ~1e-7 per iteration (see [`RdS3FitReport::log_likelihood_trace`]).
//!
//! Cost: an EM iteration is `O(N K (d+3)²)` plus `O(N K)` map evaluations per Gauss–Newton step;
//! a GMR query `O(K (d+3)²)` per fixed-point iteration (typically 3–6).

mod em;
mod gaussian;
mod gmr;
mod quat;

pub use em::{FittedRdS3Gmm, RdS3FitReport, RdS3Gmm, RdS3GmmParams, RdS3Init};
pub use gaussian::{
    GaussNewton, MeanEstimate, RdS3Gaussian, RdS3Point, RdS3Samples, weighted_mean,
};
pub use gmr::{RdS3Gmr, RdS3Prediction};
pub use quat::{
    Quat, UNIT_NORM_TOL, exp_map, geodesic, log_map, log_map_sphere, make_continuous,
    normalize_quats, transport,
};

#[cfg(test)]
mod tests;
#[cfg(test)]
mod xcheck;
