//! Fusion of independent Gaussian expert predictions: PoE, gPoE, BCM, rBCM and GRBCM.
//!
//! Given `M` experts that each predict a Gaussian `N(μ_k, σ_k²)` per output dimension (outputs
//! are fused independently: diagonal covariances), [`Bcm`] combines them into one Gaussian with
//! the Bayesian committee machine of the paper's Eqs. (15)-(21) (default), its robust and
//! generalised robust variants, or the (generalised) product of experts. It knows nothing about
//! where the predictions come from (it does not depend on mp-gp): the caller passes means,
//! variances, the prior variance `σ_**²` per output, and for GRBCM the communication expert's
//! prediction.
//!
//! A fused precision that is not positive (BCM can produce one when an expert's variance exceeds
//! the prior's) is never returned: that output is recomputed with the fallback rule (gPoE by
//! default) and flagged in the result ([`Fused::fallback`]).
//!
//! Main types: [`FusionRule`], [`BcmParams`], [`Bcm`] ([`Bcm::fuse`] for one query,
//! [`Bcm::fuse_batch`] for experts × queries × outputs in one flat buffer, [`ExpertPredictions`]),
//! results [`Fused`] (means, variances, per-expert weights `β_k σ_k⁻² / σ_*⁻²` as plotted in the
//! paper's Fig. 6, fallbacks) and [`FusedBatch`].
//!
//! Fusion across machines: [`FusionStats`] are the per-output sums every rule (and its fallback)
//! fuses through, `O(n_queries · n_outputs)` whatever the number of experts, and serde-ready.
//! Each shard computes its experts' ([`Bcm::stats`], [`Bcm::stats_batch`]), shards merge
//! associatively ([`FusionStats::merge`]; rule, shape and base must match bit for bit), and
//! [`Bcm::finish`] / [`Bcm::finish_batch`] give what `fuse` / `fuse_batch` give on all experts,
//! fallbacks included; `fuse` is itself stats + finish. Exact up to the order of the additions:
//! bit-identical for a left fold over one-expert shards in expert order. The per-expert weights
//! are not in the statistics: each shard computes its own from the merged result
//! ([`Bcm::shard_weights`], then [`Fused::with_weights`]; single queries only). Moving shards
//! between machines is the caller's business (the Python layer); this crate does no IO.
//!
//! Cross-checks (tests): one expert is returned unchanged by every rule; closed forms for `M`
//! identical experts; invariance to the order of experts; the BCM precision identity
//! `Σσ_k⁻² − (M−1)σ_**⁻²`; rBCM weight 0 for an expert at the prior variance; weights plus the
//! base weight sum to 1 and reproduce the fused mean (proptest); sharded fusion over random
//! splits and merge orders equals single-machine fusion (proptest).
//!
//! Cost: one pass over the `M · n_queries · n_outputs` inputs (plus one `ln` per input for
//! rBCM/GRBCM, and one more pass if weights are requested); no allocation per expert. Batch
//! fusion runs in parallel over chunks of queries with bit-identical results. Measured (release,
//! shared 2-core machine, `cargo bench -p mp-bench --bench bcm`): one BCM fusion of M = 12
//! experts × 30 outputs 2.2 µs; batch of 1,000 queries × 1,000 experts 1.0 ms (BCM), 5.5 ms
//! (rBCM); × 10,000 experts 29 ms / 70 ms.

mod error;
mod fuse;
mod merge;
#[cfg(test)]
mod tests;

pub use error::BcmError;
pub use fuse::{Bcm, BcmParams, ExpertPredictions, Fused, FusedBatch, FusionRule, Prior};
pub use merge::FusionStats;
