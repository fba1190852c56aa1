//! Fusion rules, parameters, inputs and results; the kernel (sums over experts, then the fused
//! moments) lives in `merge`, shared by single-machine and sharded fusion.

use serde::{Deserialize, Serialize};

use crate::BcmError;

/// How the experts' Gaussian predictions are combined (all per output dimension).
///
/// With expert means `μ_k`, variances `σ_k²`, the prior `N(μ_**, σ_**²)` and weights `β_k`,
/// every rule computes a precision `σ_*⁻² = Σ β_k σ_k⁻² + (1 − Σ β_k) σ_b⁻²` and a mean
/// `μ_* = σ_*² (Σ β_k σ_k⁻² μ_k + (1 − Σ β_k) σ_b⁻² μ_b)`, where the *base* `b` is the prior
/// (BCM, rBCM), the communication expert (GRBCM) or absent (PoE, gPoE).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum FusionRule {
    /// Product of experts: `β_k = 1`, no prior term (Hinton 2002). Over-confident for large M.
    Poe,
    /// Generalised PoE with `β_k = 1/M` (Cao & Fleet 2014): the fused variance is a harmonic
    /// mean of the experts' variances. Never fails; the default fallback.
    Gpoe,
    /// Bayesian committee machine, the paper's Eqs. (20)-(21) (Tresp 2000): `β_k = 1` and the
    /// prior counted `1 − M` times. The paper's (and our) default.
    #[default]
    Bcm,
    /// Robust BCM (Deisenroth & Ng 2015): `β_k = ½ (log σ_**² − log σ_k²)`, the differential
    /// entropy between prior and expert, clamped at 0.
    Rbcm,
    /// Generalised robust BCM (Liu et al. 2018): rBCM with the prior replaced by a communication
    /// expert `N(μ_c, σ_c²)` trained on a random subset of all data;
    /// `β_k = ½ (log σ_c² − log σ_k²)` (clamped at 0). The local experts are expected to be
    /// trained on their own data plus the communication subset.
    Grbcm,
}

impl FusionRule {
    /// Every rule, in a fixed order.
    pub const ALL: [FusionRule; 5] = [
        FusionRule::Poe,
        FusionRule::Gpoe,
        FusionRule::Bcm,
        FusionRule::Rbcm,
        FusionRule::Grbcm,
    ];

    /// Short lower-case name (`"bcm"`, `"rbcm"`, ...).
    pub fn name(self) -> &'static str {
        match self {
            FusionRule::Poe => "poe",
            FusionRule::Gpoe => "gpoe",
            FusionRule::Bcm => "bcm",
            FusionRule::Rbcm => "rbcm",
            FusionRule::Grbcm => "grbcm",
        }
    }

    /// Whether the rule needs the communication expert's prediction.
    pub fn needs_communication(self) -> bool {
        self == FusionRule::Grbcm
    }

    /// Whether the rule subtracts a base (prior or communication expert) and can therefore
    /// produce a non-positive precision that triggers the fallback.
    pub fn can_fail(self) -> bool {
        matches!(self, FusionRule::Bcm | FusionRule::Rbcm | FusionRule::Grbcm)
    }
}

/// Parameters of the fusion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct BcmParams {
    /// The rule to run. Default [`FusionRule::Bcm`], as in the paper.
    pub rule: FusionRule,
    /// Rule used for an output whose fused precision is not positive. Must be PoE or gPoE
    /// (which cannot fail). Default [`FusionRule::Gpoe`].
    pub fallback: FusionRule,
    /// An output falls back when its fused precision is not above
    /// `min_precision_ratio · σ_b⁻²` (the base precision). Default `1e-6`: a fused variance may
    /// exceed the prior's by at most 10⁶. Must be in `[0, 1)`.
    pub min_precision_ratio: f64,
    /// Run batch fusion in parallel over chunks of queries (rayon). Results do not depend on it:
    /// every output sums over experts in expert order. Default `true`.
    pub parallel: bool,
}

impl Default for BcmParams {
    fn default() -> Self {
        Self {
            rule: FusionRule::Bcm,
            fallback: FusionRule::Gpoe,
            min_precision_ratio: 1e-6,
            parallel: true,
        }
    }
}

impl BcmParams {
    /// Default parameters with the given rule.
    pub fn new(rule: FusionRule) -> Self {
        Self {
            rule,
            ..Self::default()
        }
    }

    /// Sets [`BcmParams::rule`].
    pub fn rule(mut self, v: FusionRule) -> Self {
        self.rule = v;
        self
    }

    /// Sets [`BcmParams::fallback`].
    pub fn fallback(mut self, v: FusionRule) -> Self {
        self.fallback = v;
        self
    }

    /// Sets [`BcmParams::min_precision_ratio`].
    pub fn min_precision_ratio(mut self, v: f64) -> Self {
        self.min_precision_ratio = v;
        self
    }

    /// Sets [`BcmParams::parallel`].
    pub fn parallel(mut self, v: bool) -> Self {
        self.parallel = v;
        self
    }

    /// Checks the parameters.
    ///
    /// # Errors
    /// [`BcmError::InvalidFallback`] unless the fallback is PoE or gPoE;
    /// [`BcmError::InvalidParam`] for a ratio outside `[0, 1)`.
    pub fn validate(&self) -> Result<(), BcmError> {
        if self.fallback.can_fail() {
            return Err(BcmError::InvalidFallback {
                rule: self.fallback,
            });
        }
        if !(0.0..1.0).contains(&self.min_precision_ratio) {
            return Err(BcmError::InvalidParam {
                name: "min_precision_ratio",
                value: self.min_precision_ratio,
            });
        }
        Ok(())
    }
}

/// The prior `p(f_*) = N(μ_**, σ_**²)` per output, shared by all experts (and all queries).
#[derive(Debug, Clone, Copy)]
#[non_exhaustive]
pub struct Prior<'a> {
    /// Prior mean per output; `None` means zero (the GP convention, used by Eq. (20)).
    pub mean: Option<&'a [f64]>,
    /// Prior variance `σ_**²` per output (for a stationary kernel, the signal variance `σ_f²`).
    pub var: &'a [f64],
}

impl<'a> Prior<'a> {
    /// A zero-mean prior with variance `var[o]` for output `o`.
    pub fn zero_mean(var: &'a [f64]) -> Self {
        Self { mean: None, var }
    }

    /// A prior with mean `mean[o]` and variance `var[o]` for output `o`.
    pub fn new(mean: &'a [f64], var: &'a [f64]) -> Self {
        Self {
            mean: Some(mean),
            var,
        }
    }

    /// Number of outputs.
    pub fn n_outputs(&self) -> usize {
        self.var.len()
    }
}

/// Borrowed Gaussian predictions of `n_experts` experts at `n_queries` points for `n_outputs`
/// independent outputs, in one flat expert-major buffer: the element for expert `k`, query `q`,
/// output `o` is at `(k · n_queries + q) · n_outputs + o`.
#[derive(Debug, Clone, Copy)]
pub struct ExpertPredictions<'a> {
    pub(crate) mean: &'a [f64],
    pub(crate) var: &'a [f64],
    pub(crate) n_experts: usize,
    pub(crate) n_queries: usize,
    pub(crate) n_outputs: usize,
}

impl<'a> ExpertPredictions<'a> {
    /// Wraps two flat buffers (see the type's docs for the layout). Values are checked during
    /// fusion, not here.
    ///
    /// # Errors
    /// [`BcmError::NoExperts`], [`BcmError::Empty`], or [`BcmError::ShapeMismatch`] if a buffer's
    /// length is not `n_experts · n_queries · n_outputs`.
    pub fn new(
        mean: &'a [f64],
        var: &'a [f64],
        n_experts: usize,
        n_queries: usize,
        n_outputs: usize,
    ) -> Result<Self, BcmError> {
        if n_experts == 0 {
            return Err(BcmError::NoExperts);
        }
        if n_queries == 0 || n_outputs == 0 {
            return Err(BcmError::Empty {
                n_queries,
                n_outputs,
            });
        }
        let expected = n_experts * n_queries * n_outputs;
        check_len("mean", expected, mean.len())?;
        check_len("var", expected, var.len())?;
        Ok(Self {
            mean,
            var,
            n_experts,
            n_queries,
            n_outputs,
        })
    }

    /// Number of experts `M`.
    pub fn n_experts(&self) -> usize {
        self.n_experts
    }
    /// Number of query points.
    pub fn n_queries(&self) -> usize {
        self.n_queries
    }
    /// Number of outputs per query.
    pub fn n_outputs(&self) -> usize {
        self.n_outputs
    }
}

pub(crate) fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), BcmError> {
    if expected == got {
        Ok(())
    } else {
        Err(BcmError::ShapeMismatch {
            what,
            expected,
            got,
        })
    }
}

/// The fusion of one query point (all outputs), with what the paper's Fig. 6 plots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct Fused {
    /// Fused mean per output, Eq. (20).
    pub mean: Vec<f64>,
    /// Fused variance per output, the inverse of Eq. (21).
    pub var: Vec<f64>,
    /// Normalised contribution `w_k = β_k σ_k⁻² / σ_*⁻²` of expert `k` to output `o`, at
    /// `k · n_outputs + o`. With the base weight `w_b` (below) the fused mean is
    /// `μ_* = Σ_k w_k μ_k + w_b μ_b`, and `Σ_k w_k + w_b = 1`.
    pub weights: Vec<f64>,
    /// Weight `w_b = (1 − Σβ_k) σ_b⁻² / σ_*⁻²` of the base (prior or communication expert) per
    /// output; negative for BCM with `M > 1`, zero for PoE/gPoE.
    pub base_weight: Vec<f64>,
    /// Aggregated weight per expert: its share `w_k / Σ_j w_j` averaged over the outputs (sums
    /// to 1 over the experts; outputs where no expert contributes are skipped).
    pub expert_weight: Vec<f64>,
    /// The rule requested.
    pub rule: FusionRule,
    /// The rule used where the requested one failed.
    pub fallback_rule: FusionRule,
    /// Per output: whether the fused precision was not positive and the fallback rule ran.
    pub fallback: Vec<bool>,
    /// Number of `β_k` (rBCM/GRBCM) clamped to 0 because an expert's variance exceeded the base's.
    pub n_clamped_beta: usize,
}

impl Fused {
    /// Attaches per-expert weights `w_k` (layout `k · n_outputs + o`, as [`Fused::weights`])
    /// and derives [`Fused::base_weight`] and [`Fused::expert_weight`] from them, exactly as
    /// [`Bcm::fuse`] does. For a result of [`Bcm::finish`], whose weights are the
    /// concatenation of every shard's [`Bcm::shard_weights`].
    ///
    /// # Errors
    /// [`BcmError::ShapeMismatch`] if `weights.len()` is not a positive multiple of the number
    /// of outputs.
    pub fn with_weights(mut self, weights: Vec<f64>) -> Result<Self, BcmError> {
        let n_outputs = self.n_outputs();
        if n_outputs == 0 || weights.is_empty() || !weights.len().is_multiple_of(n_outputs) {
            return Err(BcmError::ShapeMismatch {
                what: "weights (a multiple of the outputs)",
                expected: n_outputs * (weights.len() / n_outputs.max(1)).max(1),
                got: weights.len(),
            });
        }
        let n_experts = weights.len() / n_outputs;
        let totals: Vec<f64> = (0..n_outputs)
            .map(|o| (0..n_experts).map(|k| weights[k * n_outputs + o]).sum())
            .collect();
        let mut expert_weight = vec![0.0; n_experts];
        let mut n_counted = 0usize;
        for (o, &s) in totals.iter().enumerate() {
            if s > 0.0 {
                n_counted += 1;
                for (k, ew) in expert_weight.iter_mut().enumerate() {
                    *ew += weights[k * n_outputs + o] / s;
                }
            }
        }
        if n_counted > 0 {
            expert_weight
                .iter_mut()
                .for_each(|w| *w /= n_counted as f64);
        }
        // Exact zeros for PoE/gPoE, whose weights sum to one by construction.
        self.base_weight = totals
            .iter()
            .enumerate()
            .map(|(o, s)| {
                if self.fallback[o] || !self.rule.can_fail() {
                    0.0
                } else {
                    1.0 - s
                }
            })
            .collect();
        self.weights = weights;
        self.expert_weight = expert_weight;
        Ok(self)
    }

    /// Number of experts (0 for a result of [`Bcm::finish`] before [`Fused::with_weights`]).
    pub fn n_experts(&self) -> usize {
        self.expert_weight.len()
    }
    /// Number of outputs.
    pub fn n_outputs(&self) -> usize {
        self.mean.len()
    }
    /// Number of outputs that fell back.
    pub fn n_fallback(&self) -> usize {
        self.fallback.iter().filter(|&&f| f).count()
    }
    /// The rule that produced output `o`.
    pub fn rule_for(&self, o: usize) -> FusionRule {
        if self.fallback[o] {
            self.fallback_rule
        } else {
            self.rule
        }
    }
}

/// The fusion of many query points; buffers are query-major (`q · n_outputs + o`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct FusedBatch {
    /// Fused means, `n_queries · n_outputs`.
    pub mean: Vec<f64>,
    /// Fused variances, `n_queries · n_outputs`.
    pub var: Vec<f64>,
    /// Per-expert normalised contributions in the experts' layout
    /// (`(k · n_queries + q) · n_outputs + o`), if requested.
    pub weights: Option<Vec<f64>>,
    /// Per query and output: whether the fallback rule ran.
    pub fallback: Vec<bool>,
    /// Number of outputs (over all queries) that fell back.
    pub n_fallback: usize,
    /// Number of clamped `β_k` over all queries and outputs.
    pub n_clamped_beta: usize,
    /// The rule requested.
    pub rule: FusionRule,
    /// The rule used where the requested one failed.
    pub fallback_rule: FusionRule,
    /// Number of query points.
    pub n_queries: usize,
    /// Number of outputs per query.
    pub n_outputs: usize,
}

impl FusedBatch {
    /// A batch from single-query fusions of `n_outputs` outputs each, in query order (for
    /// callers whose prior differs per query, e.g. a GP with a linear basis). No per-expert
    /// weights are kept.
    pub fn from_queries(rule: FusionRule, n_outputs: usize, fused: &[Fused]) -> Self {
        let mut b = FusedBatch {
            mean: Vec::with_capacity(fused.len() * n_outputs),
            var: Vec::with_capacity(fused.len() * n_outputs),
            weights: None,
            fallback: Vec::with_capacity(fused.len() * n_outputs),
            n_fallback: 0,
            n_clamped_beta: 0,
            rule,
            fallback_rule: fused.first().map_or(rule, |f| f.fallback_rule),
            n_queries: fused.len(),
            n_outputs,
        };
        for f in fused {
            b.mean.extend_from_slice(&f.mean);
            b.var.extend_from_slice(&f.var);
            b.fallback.extend_from_slice(&f.fallback);
            b.n_fallback += f.n_fallback();
            b.n_clamped_beta += f.n_clamped_beta;
        }
        b
    }
}

/// The fusion engine: validated parameters; stateless otherwise.
///
/// ```
/// use mp_bcm::{Bcm, BcmParams, FusionRule, Prior};
/// // Two experts, one output each, prior N(0, 1).
/// let bcm = Bcm::new(BcmParams::new(FusionRule::Bcm)).unwrap();
/// let fused = bcm
///     .fuse(&[1.0, 3.0], &[0.5, 0.5], &Prior::zero_mean(&[1.0]), None)
///     .unwrap();
/// // Eq. (21): 1/0.5 + 1/0.5 - (2 - 1)/1 = 3.
/// assert!((fused.var[0] - 1.0 / 3.0).abs() < 1e-12);
/// // Eq. (20): (2·1 + 2·3) / 3.
/// assert!((fused.mean[0] - 8.0 / 3.0).abs() < 1e-12);
/// assert!(!fused.fallback[0]);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bcm {
    params: BcmParams,
}

/// Largest number of cells (query × output) fused per task: the accumulators (up to five
/// `f64` per cell) then stay in L2, while every expert's slice of the chunk is read
/// contiguously. The chunking never changes the result (each cell sums over the experts in
/// expert order), so it may depend on the thread count.
pub(crate) const MAX_CHUNK_CELLS: usize = 4096;
/// Smallest number of cells per parallel task.
pub(crate) const MIN_CHUNK_CELLS: usize = 1024;

/// Per-output base (prior or communication expert): precision, mean, log-variance.
#[derive(Clone, Copy)]
pub(crate) struct Base {
    pub(crate) prec: f64,
    pub(crate) mean: f64,
    pub(crate) ln_var: f64,
}

/// Fused result of one output before the weights pass.
#[derive(Clone, Copy, Default)]
pub(crate) struct Cell {
    pub(crate) mean: f64,
    pub(crate) var: f64,
    pub(crate) fallback: bool,
}

impl Bcm {
    /// Validates the parameters.
    ///
    /// # Errors
    /// See [`BcmParams::validate`].
    pub fn new(params: BcmParams) -> Result<Self, BcmError> {
        params.validate()?;
        Ok(Self { params })
    }

    /// The parameters.
    pub fn params(&self) -> &BcmParams {
        &self.params
    }

    /// Fuses the predictions of `M` experts at one query point.
    ///
    /// `mean` and `var` are expert-major (`k · n_outputs + o`), `n_outputs = prior.var.len()`.
    /// `communication` is the communication expert's `(mean, var)` (one per output); required by
    /// GRBCM, ignored by the other rules. Cost `O(M · n_outputs)`, one pass plus the weights.
    /// Implemented as [`Bcm::stats`], [`Bcm::finish`], [`Bcm::shard_weights`] over all experts
    /// and [`Fused::with_weights`].
    ///
    /// # Errors
    /// Shape errors, [`BcmError::InvalidPrediction`] for NaN/inf means or variances that are not
    /// finite and positive, [`BcmError::InvalidBase`], [`BcmError::MissingCommunication`].
    pub fn fuse(
        &self,
        mean: &[f64],
        var: &[f64],
        prior: &Prior<'_>,
        communication: Option<(&[f64], &[f64])>,
    ) -> Result<Fused, BcmError> {
        let stats = self.stats(mean, var, prior, communication)?;
        let fused = self.finish(&stats)?;
        let experts = ExpertPredictions::new(mean, var, stats.n_experts, 1, prior.n_outputs())?;
        let weights = self.weights_impl(&stats, &fused.var, &fused.fallback, &experts, false);
        fused.with_weights(weights)
    }

    /// Fuses the predictions at many query points (see [`ExpertPredictions`] for the layout).
    ///
    /// `communication` is the communication expert's `(mean, var)`, query-major
    /// (`q · n_outputs + o`). With `with_weights` the per-expert contributions are returned too
    /// (one more pass and a buffer as large as the input). Runs in parallel over chunks of
    /// queries when [`BcmParams::parallel`] is set; the result is bit-identical either way.
    ///
    /// # Errors
    /// As [`Bcm::fuse`].
    pub fn fuse_batch(
        &self,
        experts: &ExpertPredictions<'_>,
        prior: &Prior<'_>,
        communication: Option<(&[f64], &[f64])>,
        with_weights: bool,
    ) -> Result<FusedBatch, BcmError> {
        self.run(
            experts,
            prior,
            communication,
            with_weights,
            self.params.parallel,
        )
    }

    /// Statistics, finish and (optionally) weights: the one code path of every fusion.
    fn run(
        &self,
        experts: &ExpertPredictions<'_>,
        prior: &Prior<'_>,
        communication: Option<(&[f64], &[f64])>,
        with_weights: bool,
        parallel: bool,
    ) -> Result<FusedBatch, BcmError> {
        let stats = self.stats_impl(experts, prior, communication, parallel)?;
        let mut batch = self.finish_impl(&stats)?;
        if with_weights {
            batch.weights =
                Some(self.weights_impl(&stats, &batch.var, &batch.fallback, experts, parallel));
        }
        Ok(batch)
    }
}

/// `β_k` of a rule for an expert of variance `v` against a base of log-variance `ln_base`.
pub(crate) fn beta_of(rule: FusionRule, n_experts: usize, ln_base: f64, v: f64) -> f64 {
    match rule {
        FusionRule::Poe | FusionRule::Bcm => 1.0,
        FusionRule::Gpoe => 1.0 / n_experts as f64,
        FusionRule::Rbcm | FusionRule::Grbcm => (0.5 * (ln_base - v.ln())).max(0.0),
    }
}

/// A usable Gaussian: finite mean, finite normal positive variance.
#[inline]
pub(crate) fn valid(m: f64, v: f64) -> bool {
    (f64::MIN_POSITIVE..f64::INFINITY).contains(&v) & m.is_finite()
}

pub(crate) fn make_bases(
    what: &'static str,
    mean: &[f64],
    var: &[f64],
) -> Result<Vec<Base>, BcmError> {
    mean.iter()
        .zip(var)
        .enumerate()
        .map(|(index, (&m, &v))| {
            if valid(m, v) {
                Ok(Base {
                    prec: 1.0 / v,
                    mean: m,
                    ln_var: v.ln(),
                })
            } else {
                Err(BcmError::InvalidBase {
                    what,
                    index,
                    mean: m,
                    var: v,
                })
            }
        })
        .collect()
}

pub(crate) fn first_invalid(experts: &ExpertPredictions<'_>) -> BcmError {
    let no = experts.n_outputs;
    let nq = experts.n_queries;
    let idx = experts
        .mean
        .iter()
        .zip(experts.var)
        .position(|(&m, &v)| !valid(m, v))
        .unwrap_or(0);
    BcmError::InvalidPrediction {
        expert: idx / (nq * no),
        query: (idx / no) % nq,
        output: idx % no,
        mean: experts.mean[idx],
        var: experts.var[idx],
    }
}
