//! Mergeable sufficient statistics of a set of experts: fusion as map-reduce over shards.
//!
//! Every rule fuses through a handful of per-output sums over the experts; [`FusionStats`]
//! holds them, [`FusionStats::merge`] adds two shards' sums, and [`Bcm::finish`] turns the total
//! into the fused Gaussian. [`Bcm::fuse`] itself is `stats` + `finish` (+ weights), so the
//! sharded and the single-machine fusion share one code path.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::fuse::{
    Base, Cell, MAX_CHUNK_CELLS, MIN_CHUNK_CELLS, beta_of, check_len, first_invalid, make_bases,
    valid,
};
use crate::{Bcm, BcmError, ExpertPredictions, Fused, FusedBatch, FusionRule, Prior};

/// Per-cell (query × output) sums over experts, each accumulated in expert order.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub(crate) struct Sums {
    /// `Σ σ_k⁻²` (PoE, gPoE, BCM, and every rule's fallback).
    pub(crate) prec: Vec<f64>,
    /// `Σ σ_k⁻² μ_k`.
    pub(crate) eta: Vec<f64>,
    /// `Σ β_k` (rBCM and GRBCM only; empty for the other rules).
    pub(crate) beta: Vec<f64>,
    /// `Σ β_k σ_k⁻²` (rBCM and GRBCM only).
    pub(crate) beta_prec: Vec<f64>,
    /// `Σ β_k σ_k⁻² μ_k` (rBCM and GRBCM only).
    pub(crate) beta_eta: Vec<f64>,
}

impl Sums {
    fn zeros(n: usize, robust: bool) -> Self {
        let nb = if robust { n } else { 0 };
        Self {
            prec: vec![0.0; n],
            eta: vec![0.0; n],
            beta: vec![0.0; nb],
            beta_prec: vec![0.0; nb],
            beta_eta: vec![0.0; nb],
        }
    }

    fn append(&mut self, mut other: Sums) {
        self.prec.append(&mut other.prec);
        self.eta.append(&mut other.eta);
        self.beta.append(&mut other.beta);
        self.beta_prec.append(&mut other.beta_prec);
        self.beta_eta.append(&mut other.beta_eta);
    }

    fn add(&mut self, other: &Sums) {
        let pairs = [
            (&mut self.prec, &other.prec),
            (&mut self.eta, &other.eta),
            (&mut self.beta, &other.beta),
            (&mut self.beta_prec, &other.beta_prec),
            (&mut self.beta_eta, &other.beta_eta),
        ];
        for (a, b) in pairs {
            a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        }
    }
}

/// Whether a rule weights its experts by `β_k` computed against the base (rBCM, GRBCM).
fn robust(rule: FusionRule) -> bool {
    matches!(rule, FusionRule::Rbcm | FusionRule::Grbcm)
}

/// The base of a rule: the communication expert for GRBCM, the prior otherwise.
fn base_name(rule: FusionRule) -> &'static str {
    if rule.needs_communication() {
        "communication expert"
    } else {
        "prior"
    }
}

/// Sufficient statistics of a set of experts for one rule: everything [`Bcm::finish`] needs to
/// reproduce [`Bcm::fuse`] on all experts, for `n_queries × n_outputs` cells.
///
/// Per cell it holds `Σ σ_k⁻²` and `Σ σ_k⁻² μ_k` (PoE, gPoE = these over `M`, BCM, and the
/// fallback rule of every rule), for rBCM/GRBCM also `Σ β_k`, `Σ β_k σ_k⁻²` and
/// `Σ β_k σ_k⁻² μ_k`; then the expert count `M`, the number of clamped `β_k`, and the base the
/// sums were computed against: the prior (per output; every rule but GRBCM) or, for GRBCM, the
/// communication expert (per cell), which is shipped to every shard so that each shard's
/// `β_k = ½ (log σ_c² − log σ_k²)` is the one single-machine fusion would use. Size
/// `O(n_queries · n_outputs)`, independent of `M`; serde-serialisable, to ship between processes.
///
/// Merging is exact up to floating-point addition order: a left fold over one-expert shards in
/// expert order reproduces [`Bcm::fuse`] bit for bit; any other split or order agrees to
/// rounding (about `M · ε` relative to the sums of absolute terms).
///
/// ```
/// use mp_bcm::{Bcm, BcmParams, FusionRule, Prior};
/// let bcm = Bcm::new(BcmParams::new(FusionRule::Bcm))?;
/// let prior_var = [1.0, 2.0];
/// let prior = Prior::zero_mean(&prior_var);
/// // Three experts, two outputs (expert-major); machine A holds expert 0, machine B 1 and 2.
/// let mean = [1.0, -0.5, 3.0, 0.25, 2.0, 1.5];
/// let var = [0.5, 0.3, 0.5, 0.2, 0.25, 0.4];
/// let mut stats = bcm.stats(&mean[..2], &var[..2], &prior, None)?; // on machine A
/// let b = bcm.stats(&mean[2..], &var[2..], &prior, None)?; // on machine B
/// stats.merge(&b)?; // on the reducer
/// let fused = bcm.finish(&stats)?;
/// let all = bcm.fuse(&mean, &var, &prior, None)?;
/// for o in 0..2 {
///     assert!((fused.mean[o] - all.mean[o]).abs() <= 1e-12 * all.mean[o].abs());
///     assert!((fused.var[o] - all.var[o]).abs() <= 1e-12 * all.var[o]);
/// }
/// // Per-expert weights: each machine computes its own experts', concatenated in shard order.
/// let mut w = bcm.shard_weights(&stats, &fused, &mean[..2], &var[..2])?;
/// w.extend(bcm.shard_weights(&stats, &fused, &mean[2..], &var[2..])?);
/// let fused = fused.with_weights(w)?;
/// assert_eq!(fused.n_experts(), 3);
/// # Ok::<(), mp_bcm::BcmError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FusionStats {
    pub(crate) rule: FusionRule,
    pub(crate) n_experts: usize,
    pub(crate) n_queries: usize,
    pub(crate) n_outputs: usize,
    pub(crate) n_clamped_beta: usize,
    /// Base means: per output (prior) or per cell (GRBCM's communication expert).
    pub(crate) base_mean: Vec<f64>,
    /// Base variances, laid out as `base_mean`.
    pub(crate) base_var: Vec<f64>,
    pub(crate) sums: Sums,
}

impl FusionStats {
    /// The rule the statistics were computed for.
    pub fn rule(&self) -> FusionRule {
        self.rule
    }
    /// Number of experts summed so far.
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
    /// Number of `β_k` clamped to 0 so far (rBCM/GRBCM).
    pub fn n_clamped_beta(&self) -> usize {
        self.n_clamped_beta
    }

    /// Adds the experts of `other` to `self` (`self`'s sums on the left of each addition).
    ///
    /// Associative and commutative up to floating-point rounding; `O(n_queries · n_outputs)`.
    ///
    /// # Errors
    /// [`BcmError::StatsRuleMismatch`], [`BcmError::StatsShapeMismatch`] or
    /// [`BcmError::StatsBaseMismatch`] (prior or communication expert not equal bit for bit);
    /// [`BcmError::ShapeMismatch`] for inconsistent (e.g. badly deserialised) statistics. On
    /// error `self` is unchanged.
    pub fn merge(&mut self, other: &FusionStats) -> Result<(), BcmError> {
        self.check()?;
        other.check()?;
        self.check_compatible(other)?;
        self.n_experts += other.n_experts;
        self.n_clamped_beta += other.n_clamped_beta;
        self.sums.add(&other.sums);
        Ok(())
    }

    /// Errors unless `other` has the same rule, shape and base (bit for bit).
    fn check_compatible(&self, other: &FusionStats) -> Result<(), BcmError> {
        if self.rule != other.rule {
            return Err(BcmError::StatsRuleMismatch {
                expected: self.rule,
                got: other.rule,
            });
        }
        if (self.n_queries, self.n_outputs) != (other.n_queries, other.n_outputs) {
            return Err(BcmError::StatsShapeMismatch {
                expected_queries: self.n_queries,
                expected_outputs: self.n_outputs,
                got_queries: other.n_queries,
                got_outputs: other.n_outputs,
            });
        }
        let differs = |a: &[f64], b: &[f64], j: usize| a[j].to_bits() != b[j].to_bits();
        if let Some(index) = (0..self.base_mean.len()).find(|&j| {
            differs(&self.base_mean, &other.base_mean, j)
                || differs(&self.base_var, &other.base_var, j)
        }) {
            return Err(BcmError::StatsBaseMismatch {
                what: base_name(self.rule),
                index,
                expected_mean: self.base_mean[index],
                expected_var: self.base_var[index],
                got_mean: other.base_mean[index],
                got_var: other.base_var[index],
            });
        }
        Ok(())
    }

    /// Checks that the buffers have the lengths the shape implies.
    fn check(&self) -> Result<(), BcmError> {
        if self.n_experts == 0 {
            return Err(BcmError::NoExperts);
        }
        if self.n_queries == 0 || self.n_outputs == 0 {
            return Err(BcmError::Empty {
                n_queries: self.n_queries,
                n_outputs: self.n_outputs,
            });
        }
        let n_cells = self.n_queries * self.n_outputs;
        let n_base = if self.rule.needs_communication() {
            n_cells
        } else {
            self.n_outputs
        };
        let n_beta = if robust(self.rule) { n_cells } else { 0 };
        check_len("stats.base_mean", n_base, self.base_mean.len())?;
        check_len("stats.base_var", n_base, self.base_var.len())?;
        check_len("stats.prec", n_cells, self.sums.prec.len())?;
        check_len("stats.eta", n_cells, self.sums.eta.len())?;
        check_len("stats.beta", n_beta, self.sums.beta.len())?;
        check_len("stats.beta_prec", n_beta, self.sums.beta_prec.len())?;
        check_len("stats.beta_eta", n_beta, self.sums.beta_eta.len())
    }
}

impl Bcm {
    /// Sufficient statistics of one shard's experts at one query point (inputs as
    /// [`Bcm::fuse`]); merge shards with [`FusionStats::merge`], then [`Bcm::finish`].
    ///
    /// Every shard must pass the same prior and (GRBCM) communication expert, bit for bit.
    ///
    /// # Errors
    /// As [`Bcm::fuse`], except [`BcmError::NonFiniteResult`] (reported by `finish`); expert
    /// indices in errors are local to the shard.
    pub fn stats(
        &self,
        mean: &[f64],
        var: &[f64],
        prior: &Prior<'_>,
        communication: Option<(&[f64], &[f64])>,
    ) -> Result<FusionStats, BcmError> {
        let n_outputs = prior.n_outputs();
        if n_outputs == 0 {
            return Err(BcmError::Empty {
                n_queries: 1,
                n_outputs,
            });
        }
        let experts = ExpertPredictions::new(mean, var, mean.len() / n_outputs, 1, n_outputs)?;
        self.stats_impl(&experts, prior, communication, false)
    }

    /// Sufficient statistics of one shard's experts at many query points (inputs as
    /// [`Bcm::fuse_batch`]; parallel over chunks of queries if [`crate::BcmParams::parallel`],
    /// bit-identical either way).
    ///
    /// # Errors
    /// As [`Bcm::stats`].
    pub fn stats_batch(
        &self,
        experts: &ExpertPredictions<'_>,
        prior: &Prior<'_>,
        communication: Option<(&[f64], &[f64])>,
    ) -> Result<FusionStats, BcmError> {
        self.stats_impl(experts, prior, communication, self.params().parallel)
    }

    /// The fusion of one query point from (merged) statistics: means, variances, fallbacks and
    /// clamped-β count equal to [`Bcm::fuse`] on all experts (see [`FusionStats`] for the
    /// rounding), with this engine's fallback rule and threshold.
    ///
    /// Per-expert weights need every expert's variance, which the statistics do not keep:
    /// `weights`, `base_weight` and `expert_weight` are left empty; fill them exactly with
    /// [`Bcm::shard_weights`] and [`Fused::with_weights`].
    ///
    /// # Errors
    /// [`BcmError::StatsRuleMismatch`] if the statistics are for another rule than this
    /// engine's; [`BcmError::StatsShapeMismatch`] for batch statistics (more than one query);
    /// [`BcmError::NonFiniteResult`]; shape or base errors for inconsistent statistics.
    pub fn finish(&self, stats: &FusionStats) -> Result<Fused, BcmError> {
        if stats.n_queries != 1 {
            return Err(BcmError::StatsShapeMismatch {
                expected_queries: 1,
                expected_outputs: stats.n_outputs,
                got_queries: stats.n_queries,
                got_outputs: stats.n_outputs,
            });
        }
        let b = self.finish_batch(stats)?;
        Ok(Fused {
            mean: b.mean,
            var: b.var,
            weights: Vec::new(),
            base_weight: Vec::new(),
            expert_weight: Vec::new(),
            rule: b.rule,
            fallback_rule: b.fallback_rule,
            fallback: b.fallback,
            n_clamped_beta: b.n_clamped_beta,
        })
    }

    /// The fusion of many query points from (merged) statistics, as [`Bcm::fuse_batch`]
    /// without weights (`weights` is `None`).
    ///
    /// # Errors
    /// As [`Bcm::finish`], except that any number of queries is accepted.
    pub fn finish_batch(&self, stats: &FusionStats) -> Result<FusedBatch, BcmError> {
        stats.check()?;
        if stats.rule != self.params().rule {
            return Err(BcmError::StatsRuleMismatch {
                expected: self.params().rule,
                got: stats.rule,
            });
        }
        self.finish_impl(stats)
    }

    /// The normalised weights `w_k = β_k σ_k⁻² σ_*²` of one shard's experts (layout
    /// `k · n_outputs + o`, `k` local to the shard), given the merged statistics of all shards
    /// and the fused result [`Bcm::finish`] computed from them.
    ///
    /// Concatenated in expert order (shard by shard) and passed to [`Fused::with_weights`], they
    /// equal [`Bcm::fuse`]'s weights (bit for bit when `fused` is). Cost
    /// `O(shard experts · n_outputs)`.
    ///
    /// # Errors
    /// As [`Bcm::finish`]; shape errors if `mean`, `var` or `fused` do not fit `merged`;
    /// [`BcmError::InvalidPrediction`] (shard-local expert index).
    pub fn shard_weights(
        &self,
        merged: &FusionStats,
        fused: &Fused,
        mean: &[f64],
        var: &[f64],
    ) -> Result<Vec<f64>, BcmError> {
        merged.check()?;
        if merged.rule != self.params().rule {
            return Err(BcmError::StatsRuleMismatch {
                expected: self.params().rule,
                got: merged.rule,
            });
        }
        let no = merged.n_outputs;
        if merged.n_queries != 1 {
            return Err(BcmError::StatsShapeMismatch {
                expected_queries: 1,
                expected_outputs: no,
                got_queries: merged.n_queries,
                got_outputs: no,
            });
        }
        check_len("fused.var", no, fused.var.len())?;
        check_len("fused.fallback", no, fused.fallback.len())?;
        let experts = ExpertPredictions::new(mean, var, mean.len() / no, 1, no)?;
        if mean.iter().zip(var).any(|(&m, &v)| !valid(m, v)) {
            return Err(first_invalid(&experts));
        }
        Ok(self.weights_impl(merged, &fused.var, &fused.fallback, &experts, false))
    }

    /// Statistics of `experts` (validated): one pass in expert order per cell, in parallel
    /// over chunks of queries if `parallel` (the chunking does not change the result).
    pub(crate) fn stats_impl(
        &self,
        experts: &ExpertPredictions<'_>,
        prior: &Prior<'_>,
        communication: Option<(&[f64], &[f64])>,
        parallel: bool,
    ) -> Result<FusionStats, BcmError> {
        let (nq, no) = (experts.n_queries, experts.n_outputs);
        let n_cells = nq * no;
        check_len("prior.var", no, prior.var.len())?;
        if let Some(m) = prior.mean {
            check_len("prior.mean", no, m.len())?;
        }
        let rule = self.params().rule;
        // The base: the prior per output, or the communication expert per (query, output).
        let (base_mean, base_var) = if rule.needs_communication() {
            let (cm, cv) = communication.ok_or(BcmError::MissingCommunication)?;
            check_len("communication.mean", n_cells, cm.len())?;
            check_len("communication.var", n_cells, cv.len())?;
            (cm.to_vec(), cv.to_vec())
        } else {
            let pm = prior.mean.map_or_else(|| vec![0.0; no], <[f64]>::to_vec);
            (pm, prior.var.to_vec())
        };
        let bases = make_bases(base_name(rule), &base_mean, &base_var)?;
        let base_of = |j: usize| bases[if bases.len() == n_cells { j } else { j % no }];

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
        let is_robust = robust(rule);
        let part = |ci: usize| -> (bool, usize, Sums) {
            let j0 = ci * chunk;
            let b: Vec<Base> = (j0..(j0 + chunk).min(n_cells)).map(base_of).collect();
            accumulate(experts, j0, &b, is_robust)
        };
        let n_chunks = n_cells.div_ceil(chunk);
        let parts: Vec<(bool, usize, Sums)> = if parallel && nq > chunk_queries {
            (0..n_chunks).into_par_iter().map(part).collect()
        } else {
            (0..n_chunks).map(part).collect()
        };
        let (mut ok, mut n_clamped_beta) = (true, 0usize);
        let mut sums = Sums::default();
        for (a, n, s) in parts {
            ok &= a;
            n_clamped_beta += n;
            sums.append(s);
        }
        if !ok {
            return Err(first_invalid(experts));
        }
        Ok(FusionStats {
            rule,
            n_experts: experts.n_experts,
            n_queries: nq,
            n_outputs: no,
            n_clamped_beta,
            base_mean,
            base_var,
            sums,
        })
    }

    /// Fused moments of every cell from checked statistics of this engine's rule.
    pub(crate) fn finish_impl(&self, stats: &FusionStats) -> Result<FusedBatch, BcmError> {
        let (nq, no) = (stats.n_queries, stats.n_outputs);
        let n_cells = nq * no;
        let rule = self.params().rule;
        let fallback_rule = self.params().fallback;
        let ratio = self.params().min_precision_ratio;
        let bases = make_bases(base_name(rule), &stats.base_mean, &stats.base_var)?;
        let base_of = |j: usize| bases[if bases.len() == n_cells { j } else { j % no }];
        let m_f = stats.n_experts as f64;
        let s = &stats.sums;
        let cells: Vec<Cell> = (0..n_cells)
            .map(|i| {
                let base = base_of(i);
                let (prec, eta) = match rule {
                    FusionRule::Poe => (s.prec[i], s.eta[i]),
                    FusionRule::Gpoe => (s.prec[i] / m_f, s.eta[i] / m_f),
                    FusionRule::Bcm => {
                        let c = (m_f - 1.0) * base.prec;
                        (s.prec[i] - c, s.eta[i] - c * base.mean)
                    }
                    FusionRule::Rbcm | FusionRule::Grbcm => {
                        let c = (1.0 - s.beta[i]) * base.prec;
                        (s.beta_prec[i] + c, s.beta_eta[i] + c * base.mean)
                    }
                };
                let failed = rule.can_fail()
                    && !(prec > ratio * base.prec && prec.is_finite() && eta.is_finite());
                if failed {
                    let (p, e) = match fallback_rule {
                        FusionRule::Poe => (s.prec[i], s.eta[i]),
                        _ => (s.prec[i] / m_f, s.eta[i] / m_f),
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
                }
            })
            .collect();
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
        let fallback: Vec<bool> = cells.iter().map(|c| c.fallback).collect();
        Ok(FusedBatch {
            mean: cells.iter().map(|c| c.mean).collect(),
            var: cells.iter().map(|c| c.var).collect(),
            weights: None,
            n_fallback: fallback.iter().filter(|&&f| f).count(),
            fallback,
            n_clamped_beta: stats.n_clamped_beta,
            rule,
            fallback_rule,
            n_queries: nq,
            n_outputs: no,
        })
    }

    /// Weights `β_k σ_k⁻² σ_*²` of `experts` (layout of the experts) against the total
    /// statistics `stats` and the fused variances and fallbacks per cell.
    pub(crate) fn weights_impl(
        &self,
        stats: &FusionStats,
        fused_var: &[f64],
        fallback: &[bool],
        experts: &ExpertPredictions<'_>,
        parallel: bool,
    ) -> Vec<f64> {
        let block = stats.n_queries * stats.n_outputs;
        let no = stats.n_outputs;
        let ln_base: Vec<f64> = stats.base_var.iter().map(|v| v.ln()).collect();
        let ln_base_of = |j: usize| ln_base[if ln_base.len() == block { j } else { j % no }];
        let rule = self.params().rule;
        let fallback_rule = self.params().fallback;
        let mut w = vec![0.0; experts.n_experts * block];
        let fill = |(k, wk): (usize, &mut [f64])| {
            let v = &experts.var[k * block..(k + 1) * block];
            for (j, wj) in wk.iter_mut().enumerate() {
                let r = if fallback[j] { fallback_rule } else { rule };
                let beta = beta_of(r, stats.n_experts, ln_base_of(j), v[j]);
                *wj = beta / v[j] * fused_var[j];
            }
        };
        if parallel {
            w.par_chunks_mut(block).enumerate().for_each(fill);
        } else {
            w.chunks_mut(block).enumerate().for_each(fill);
        }
        w
    }
}

/// Sums over the experts, in expert order, for the cells `j0 .. j0 + bases.len()`; returns
/// (all inputs valid, number of clamped `β_k`, sums).
fn accumulate(
    experts: &ExpertPredictions<'_>,
    j0: usize,
    bases: &[Base],
    robust: bool,
) -> (bool, usize, Sums) {
    let n = bases.len();
    let block = experts.n_queries * experts.n_outputs;
    let mut sums = Sums::zeros(n, robust);
    let Sums {
        prec: s1,
        eta: s2,
        beta: sb,
        beta_prec: sb1,
        beta_eta: sb2,
    } = &mut sums;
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
    (ok, n_clamped, sums)
}

#[cfg(test)]
mod tests;
