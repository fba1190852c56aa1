//! Gaussian mixture models fitted by EM, and Gaussian mixture regression (GMR): Sect. 3.1–3.2
//! of the paper (Eqs. (1)–(7)).
//!
//! - [`Gaussian`]: a multivariate normal with its Cholesky factor cached; log-density (the
//!   normalised `√((2π)ᴰ|Σ|)`), sampling, marginals, conditioning ([`Conditional`]: regression
//!   matrix `Σ_OI Σ_I⁻¹` and covariance `Σ_O − Σ_OI Σ_I⁻¹ Σ_IO`), products of Gaussians.
//! - [`Gmm`]: weights and components; log-likelihood, BIC/AIC, responsibilities (log space),
//!   ordering components by a time mean, [`Gmm::gmr`], and a mixture on given input windows
//!   ([`Gmm::on_partition`]: the M-step with the windows' responsibilities; [`Gmm::mean_marginal`]
//!   averages several mixtures' windows).
//! - [`GmmParams`] → [`FittedGmm`] with a [`FitReport`]: EM with scikit-learn's defaults
//!   (`reg_covar = 1e-6`, `tol = 1e-3`, `max_iter = 100`, `n_init = 1`), initialised by
//!   k-means++, by equal time bins (pbdlib) or from a given mixture; collapsed components are
//!   re-seeded and every regularisation is recorded.
//! - [`Gmr`]: the conditional mixture (Eqs. (1)–(2)) and its moment-matched Gaussian, by the
//!   exact law of total covariance (default) or the paper's Eq. (3) ([`GmrCovariance`]).
//!
//! - [`manifold`]: Gaussians on R^d × S³ (time, position, one unit quaternion): quaternion
//!   log/exp maps and parallel transport, Gauss–Newton means, EM and GMR with the output mean
//!   found on the manifold (Zeestraten et al. 2017; Calinon 2020), checked against scipy and
//!   pbdlib-matlab in Octave.
//!
//! Not here: diagonal/tied covariances, variational or Bayesian GMMs, model selection loops
//! (BIC/AIC are given, the search over `K` is the caller's), file IO.
//!
//! Cost: one EM iteration is one fused pass over the data, `O(N K D²)`, parallel over fixed
//! chunks of 256 samples with an ordered reduction, so results are bit-identical for any
//! thread count; memory beyond the data is a row-major copy plus `O(K D²)` per chunk. GMR costs
//! `O(K (|I|² + |O|²))` per query with all per-component factors precomputed.
//!
//! Cross-checks (tests): closed forms for the bivariate conditional, products and densities;
//! EM recovering a known mixture, and matching scikit-learn 1.9.1 to 1e-8 from the same start;
//! GMR against its definitions; properties (responsibilities sum to one, SPD covariances,
//! monotone likelihood, order and thread-count invariance) under proptest.
//! Deviations from the paper are listed in docs/paper-notes.md.

// Index loops are the clearest way to write the small dense kernels here.
#![allow(clippy::needless_range_loop)]

mod em;
mod error;
mod gaussian;
mod gmm;
mod gmr;
mod kernel;
mod linalg;
pub mod manifold;
pub mod serde_matrix;

pub use em::{FitReport, FittedGmm, GmmParams, Init, JitterEvent, MIN_COMPONENT_MASS, ReseedEvent};
pub use error::{GmmError, Result};
pub use gaussian::{Conditional, Gaussian};
pub use gmm::Gmm;
pub use gmr::{Gmr, GmrBatch, GmrCovariance, GmrPrediction, RefitTerms};

#[cfg(test)]
mod proptests;

/// Encodes with bincode 2's serde path (with a decode limit, as the file formats do), decodes,
/// and checks that every byte was consumed.
#[cfg(test)]
pub(crate) fn bincode_round_trip<T>(v: &T) -> Result<T, bincode::error::DecodeError>
where
    T: serde::Serialize + serde::de::DeserializeOwned,
{
    let cfg = bincode::config::standard().with_limit::<1_000_000>();
    let bytes = bincode::serde::encode_to_vec(v, cfg).expect("encode");
    let (back, used) = bincode::serde::decode_from_slice(&bytes, cfg)?;
    assert_eq!(used, bytes.len(), "trailing bytes");
    Ok(back)
}
