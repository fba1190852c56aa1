//! Fusion rules, parameters, inputs, results and the fused kernel.

use rayon::prelude::*;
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
    mean: &'a [f64],
    var: &'a [f64],
    n_experts: usize,
    n_queries: usize,
    n_outputs: usize,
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

fn check_len(what: &'static str, expected: usize, got: usize) -> Result<(), BcmError> {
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
    /// Number of experts.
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
const MAX_CHUNK_CELLS: usize = 4096;
/// Smallest number of cells per parallel task.
const MIN_CHUNK_CELLS: usize = 1024;

/// Per-output base (prior or communication expert): precision, mean, log-variance.
#[derive(Clone, Copy)]
struct Base {
    prec: f64,
    mean: f64,
    ln_var: f64,
}

/// Fused result of one output before the weights pass.
#[derive(Clone, Copy, Default)]
struct Cell {
    mean: f64,
    var: f64,
    fallback: bool,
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
        let n_outputs = prior.n_outputs();
        if n_outputs == 0 {
            return Err(BcmError::Empty {
                n_queries: 1,
                n_outputs,
            });
        }
        let n_experts = mean.len() / n_outputs;
        let experts = ExpertPredictions::new(mean, var, n_experts, 1, n_outputs)?;
        let batch = self.run(&experts, prior, communication, true, false)?;
        let weights = batch.weights.unwrap_or_default();
        let base_weight: Vec<f64> = (0..n_outputs)
            .map(|o| {
                let s: f64 = (0..n_experts).map(|k| weights[k * n_outputs + o]).sum();
                1.0 - s
            })
            .collect();
        let mut expert_weight = vec![0.0; n_experts];
        let mut n_counted = 0usize;
        for o in 0..n_outputs {
            let s: f64 = (0..n_experts).map(|k| weights[k * n_outputs + o]).sum();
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
        let base_weight = base_weight
            .into_iter()
            .enumerate()
            .map(|(o, w)| {
                if batch.fallback[o] || !self.params.rule.can_fail() {
                    0.0
                } else {
                    w
                }
            })
            .collect();
        Ok(Fused {
            mean: batch.mean,
            var: batch.var,
            weights,
            base_weight,
            expert_weight,
            rule: batch.rule,
            fallback_rule: batch.fallback_rule,
            fallback: batch.fallback,
            n_clamped_beta: batch.n_clamped_beta,
        })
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

    fn run(
        &self,
        experts: &ExpertPredictions<'_>,
        prior: &Prior<'_>,
        communication: Option<(&[f64], &[f64])>,
        with_weights: bool,
        parallel: bool,
    ) -> Result<FusedBatch, BcmError> {
        let (nq, no) = (experts.n_queries, experts.n_outputs);
        let n_cells = nq * no;
        check_len("prior.var", no, prior.var.len())?;
        if let Some(m) = prior.mean {
            check_len("prior.mean", no, m.len())?;
        }
        let rule = self.params.rule;
        // Bases: the prior per output, or the communication expert per (query, output).
        let bases: Vec<Base> = if rule.needs_communication() {
            let (cm, cv) = communication.ok_or(BcmError::MissingCommunication)?;
            check_len("communication.mean", n_cells, cm.len())?;
            check_len("communication.var", n_cells, cv.len())?;
            make_bases("communication expert", cm, cv)?
        } else {
            let zeros;
            let pm = match prior.mean {
                Some(m) => m,
                None => {
                    zeros = vec![0.0; no];
                    &zeros
                }
            };
            make_bases("prior", pm, prior.var)?
        };
        let base_of = |j: usize| -> Base {
            if bases.len() == n_cells {
                bases[j]
            } else {
                bases[j % no]
            }
        };

        let mut cells = vec![Cell::default(); n_cells];
        // At least MIN_CHUNK_CELLS per task (small chunks lose the contiguous reads per expert),
        // at most MAX_CHUNK_CELLS (accumulators in L2), about two tasks per thread.
        let max_q = (MAX_CHUNK_CELLS / no).max(1);
        let chunk_queries = if parallel {
            nq.div_ceil(2 * rayon::current_num_threads())
                .max(MIN_CHUNK_CELLS.div_ceil(no))
                .min(max_q)
        } else {
            max_q
        };
        let chunk = chunk_queries * no;
        let kernel = |(ci, out): (usize, &mut [Cell])| -> (bool, usize) {
            let j0 = ci * chunk;
            let b: Vec<Base> = (j0..j0 + out.len()).map(base_of).collect();
            self.kernel(experts, j0, &b, out)
        };
        let (ok, n_clamped_beta) = if parallel && nq > chunk_queries {
            let parts: Vec<(bool, usize)> = cells
                .par_chunks_mut(chunk)
                .enumerate()
                .map(kernel)
                .collect();
            parts
                .into_iter()
                .fold((true, 0), |(a, n), (b, m)| (a && b, n + m))
        } else {
            cells
                .chunks_mut(chunk)
                .enumerate()
                .map(kernel)
                .fold((true, 0), |(a, n), (b, m)| (a && b, n + m))
        };
        if !ok {
            return Err(first_invalid(experts));
        }
        // Finite inputs can still overflow the precision-weighted sums (e.g. means ±1e300 with
        // variances 1e-10): never return a non-finite fused Gaussian.
        if let Some(j) = cells
            .iter()
            .position(|c| !(c.mean.is_finite() && c.var.is_finite() && c.var > 0.0))
        {
            return Err(BcmError::NonFiniteResult {
                query: j / no,
                output: j % no,
                mean: cells[j].mean,
                var: cells[j].var,
            });
        }

        let weights = with_weights.then(|| {
            let block = n_cells;
            let mut w = vec![0.0; experts.n_experts * block];
            let fill = |(k, wk): (usize, &mut [f64])| {
                let v = &experts.var[k * block..(k + 1) * block];
                for (j, wj) in wk.iter_mut().enumerate() {
                    let c = cells[j];
                    let r = if c.fallback {
                        self.params.fallback
                    } else {
                        rule
                    };
                    let beta = beta_of(r, experts.n_experts, base_of(j).ln_var, v[j]);
                    *wj = beta / v[j] * c.var;
                }
            };
            if parallel {
                w.par_chunks_mut(block).enumerate().for_each(fill);
            } else {
                w.chunks_mut(block).enumerate().for_each(fill);
            }
            w
        });
        let fallback: Vec<bool> = cells.iter().map(|c| c.fallback).collect();
        Ok(FusedBatch {
            mean: cells.iter().map(|c| c.mean).collect(),
            var: cells.iter().map(|c| c.var).collect(),
            weights,
            n_fallback: fallback.iter().filter(|&&f| f).count(),
            fallback,
            n_clamped_beta,
            rule,
            fallback_rule: self.params.fallback,
            n_queries: nq,
            n_outputs: no,
        })
    }

    /// Fuses the cells `j0 .. j0 + out.len()`; returns (all inputs valid, clamped betas).
    fn kernel(
        &self,
        experts: &ExpertPredictions<'_>,
        j0: usize,
        bases: &[Base],
        out: &mut [Cell],
    ) -> (bool, usize) {
        let n = out.len();
        let m_f = experts.n_experts as f64;
        let block = experts.n_queries * experts.n_outputs;
        let rule = self.params.rule;
        let robust = matches!(rule, FusionRule::Rbcm | FusionRule::Grbcm);
        // Plain sums Σσ⁻², Σσ⁻²μ (PoE, gPoE, BCM and the fallback) and β-weighted sums (rBCM).
        let mut s1 = vec![0.0; n];
        let mut s2 = vec![0.0; n];
        let (mut sb, mut sb1, mut sb2) = if robust {
            (vec![0.0; n], vec![0.0; n], vec![0.0; n])
        } else {
            (Vec::new(), Vec::new(), Vec::new())
        };
        let mut ok = true;
        let mut n_clamped = 0usize;
        for k in 0..experts.n_experts {
            let off = k * block + j0;
            let mk = &experts.mean[off..off + n];
            let vk = &experts.var[off..off + n];
            for i in 0..n {
                let (m, v) = (mk[i], vk[i]);
                ok &= valid(m, v);
                let p = 1.0 / v;
                s1[i] += p;
                s2[i] += p * m;
            }
            if robust {
                for i in 0..n {
                    let (m, v) = (mk[i], vk[i]);
                    let raw = 0.5 * (bases[i].ln_var - v.ln());
                    n_clamped += usize::from(raw < 0.0);
                    let b = raw.max(0.0);
                    let bp = b / v;
                    sb[i] += b;
                    sb1[i] += bp;
                    sb2[i] += bp * m;
                }
            }
        }
        let ratio = self.params.min_precision_ratio;
        for i in 0..n {
            let base = bases[i];
            let (prec, eta) = match rule {
                FusionRule::Poe => (s1[i], s2[i]),
                FusionRule::Gpoe => (s1[i] / m_f, s2[i] / m_f),
                FusionRule::Bcm => {
                    let c = (m_f - 1.0) * base.prec;
                    (s1[i] - c, s2[i] - c * base.mean)
                }
                FusionRule::Rbcm | FusionRule::Grbcm => {
                    let c = (1.0 - sb[i]) * base.prec;
                    (sb1[i] + c, sb2[i] + c * base.mean)
                }
            };
            let failed = rule.can_fail()
                && !(prec > ratio * base.prec && prec.is_finite() && eta.is_finite());
            out[i] = if failed {
                let (p, e) = match self.params.fallback {
                    FusionRule::Poe => (s1[i], s2[i]),
                    _ => (s1[i] / m_f, s2[i] / m_f),
                };
                Cell {
                    mean: e / p,
                    var: 1.0 / p,
                    fallback: true,
                }
            } else {
                Cell {
                    mean: eta / prec,
                    var: 1.0 / prec,
                    fallback: false,
                }
            };
        }
        (ok, n_clamped)
    }
}

/// `β_k` of a rule for an expert of variance `v` against a base of log-variance `ln_base`.
fn beta_of(rule: FusionRule, n_experts: usize, ln_base: f64, v: f64) -> f64 {
    match rule {
        FusionRule::Poe | FusionRule::Bcm => 1.0,
        FusionRule::Gpoe => 1.0 / n_experts as f64,
        FusionRule::Rbcm | FusionRule::Grbcm => (0.5 * (ln_base - v.ln())).max(0.0),
    }
}

/// A usable Gaussian: finite mean, finite normal positive variance.
#[inline]
fn valid(m: f64, v: f64) -> bool {
    (f64::MIN_POSITIVE..f64::INFINITY).contains(&v) & m.is_finite()
}

fn make_bases(what: &'static str, mean: &[f64], var: &[f64]) -> Result<Vec<Base>, BcmError> {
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

fn first_invalid(experts: &ExpertPredictions<'_>) -> BcmError {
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
