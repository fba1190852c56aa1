//! Calinon's task-parametrised Gaussian mixture model (TP-GMM), the baseline of the paper's
//! Sec. 5.1 (Calinon, "A tutorial on task-parameterized movement learning and retrieval", 2016;
//! defaults and algorithm as pbdlib, its reference implementation).
//!
//! Demonstrations `[t, x…]` are observed in P task frames `{A_j, b_j}` ([`Frame`]); every sample
//! is projected into every frame, `ξ⁽ʲ⁾ = A_j⁻¹ (ξ − b_j)`, and one EM fits K components that
//! each hold a Gaussian per frame ([`TpGmmParams::fit`] → [`TpGmm`]; the E-step multiplies the
//! per-frame likelihoods, in log space). For new frames, [`TpGmm::reproduce`] takes per component
//! the product of the frames' transformed Gaussians `N(A_j μ + b_j, A_j Σ Aⱼᵀ)` ([`product`]) and
//! runs GMR on time; [`ReproductionMethod::GmrThenProduct`] does GMR in each frame first.
//!
//! EM settings are data ([`TpGmmParams`]): pbdlib-matlab's by default, pbdlib-python's by name
//! ([`TpGmmParams::pbdlib`]). [`TpGmmParams::fit_per_dataset`] and [`reproduce_per_dataset`] give
//! one TP-GMM per dataset (the paper's Figs. 4/7).
//!
//! [`PoseTpGmmParams::fit`] → [`PoseTpGmm`] adds orientation: samples `[t, x…]` with a unit
//! quaternion each, frames that rotate positions and orientations, one Gaussian on
//! R^{1+d} × S³ per (component, frame) and, for new frames, the product on the manifold
//! ([`manifold_product`], Gauss–Newton) then GMR (module `orientation`; issue 21, item 4).
//!
//! Deliberately left out: frames that change during a demonstration, missing frames, HMM/HSMM
//! variants, LQR tracking, non-time inputs; time must pass through every frame unchanged.
//!
//! Cross-checks (tests): one identity frame equals a plain GMM EM on the same data with the same
//! init; a common rigid motion of demos and frames moves the reproduction by that motion; the
//! product matches the closed form; the two reproduction orders agree for one frame; with
//! [`TpGmmParams::pbdlib`], pbdlib-python (4124b95) on a deterministic 2-frame planar case: the
//! same iteration count, likelihood, parameters and reproductions to ~1e-15 relative
//! (`src/tests_pbdlib.rs`, numbers from `tests/reference/pbdlib/make_reference.py`).
//!
//! Cost: fit O(n_iter · N · K · P · dim²), reproduce O(K·P·dim³ + n_steps·K·dim²); nothing
//! allocates inside the EM loop, the E-step is one vectorised pass per (component, frame) with
//! unrolled kernels for dim 2..=4, the M-step is dot products with fixed per-sample moments.
//! Issue 5's workload (4 demos × 200 points, P = 2, K = 3, 100 EM iterations, 4 reproductions)
//! takes ~3.1 ms on the 2-core CI VM (`cargo bench -p mp-bench --bench tpgmm`).

mod error;
mod frame;
mod gaussian;
mod linalg;
mod model;
mod orientation;
mod per_dataset;
mod reproduce;
pub mod synthetic;

pub use error::TpGmmError;
pub use frame::{Frame, MIN_RCOND};
pub use gaussian::product;
pub use model::{TpComponent, TpDemonstration, TpGmm, TpGmmInit, TpGmmParams, TpGmmReport};
pub use mp_gmm::{Gaussian, Gmm};
pub use orientation::{
    ManifoldProduct, PRODUCT_MAX_FINAL_STEP, PoseComponent, PoseDemonstration, PoseReproduction,
    PoseTpGmm, PoseTpGmmParams, PoseTpGmmReport, ProductReport, ROTATION_TOL, manifold_product,
};
pub use per_dataset::reproduce_per_dataset;
pub use reproduce::{Reproduction, ReproductionMethod};

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_pbdlib;
