//! Prediction: every expert predicts Θ for `Q*`, the committee fuses, Θ decodes to a GMM, GMR
//! retrieves the trajectory.

use chacha20::ChaCha8Rng;
use mp_bcm::{Bcm, BcmParams, Fused, FusionRule, FusionStats, Prior};
use mp_gmm::{Gaussian, Gmm};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::data::check_finite;
use crate::error::{COMMUNICATION_EXPERT, FrameworkError, Result};
use crate::experts::{Expert, ExpertOut, OutMut};
use crate::frames::{Frame, FrameChoice};
use crate::library::{Library, end_from_theta, globalise};
use crate::orientation::OrientationTrajectory;

/// Where the trajectory is retrieved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum TimeGrid {
    /// `n_steps` equally spaced times over the library's training time range.
    Uniform {
        /// Number of time steps (≥ 1; one step is the range's start).
        n_steps: usize,
    },
    /// These times.
    Given(Vec<f64>),
}

/// How the trajectory band propagates the committee's uncertainty about Θ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum BandMethod {
    /// `2P` symmetric points `μ_* ± σ_{*,i} e_i` in standardised Θ space; the band's covariance
    /// adds `½ Σ_i Σ_± (m_{i±} − m)(m_{i±} − m)ᵀ` of their GMR means `m_{i±}` around the fused
    /// trajectory `m` (central differences: exact for a linear decode + GMR; the points stay at
    /// 1σ whatever `P`), deterministic, `2P` decodes.
    SigmaPoints,
    /// `n_samples` seeded draws from `N(μ_*, diag σ_*²)`.
    Sampling {
        /// Number of draws (≥ 2).
        n_samples: usize,
        /// RNG seed.
        seed: u64,
    },
}

/// Options of [`Library::predict`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct PredictOptions {
    /// Fusion rule (default BCM, the paper's Eqs. (20)-(21)).
    pub rule: FusionRule,
    /// Retrieval times (default 100 uniform steps).
    pub times: TimeGrid,
    /// Also compute a band including the committee's uncertainty about Θ (default `None`).
    pub band: Option<BandMethod>,
}

impl Default for PredictOptions {
    fn default() -> Self {
        Self {
            rule: FusionRule::Bcm,
            times: TimeGrid::Uniform { n_steps: 100 },
            band: None,
        }
    }
}

impl PredictOptions {
    /// Default options with `rule`.
    pub fn new(rule: FusionRule) -> Self {
        Self {
            rule,
            ..Self::default()
        }
    }

    /// These options retrieving on `times`.
    pub fn with_times(mut self, times: TimeGrid) -> Self {
        self.times = times;
        self
    }

    /// These options with a band computed by `band` (or none).
    pub fn with_band(mut self, band: Option<BandMethod>) -> Self {
        self.band = band;
        self
    }
}

/// A retrieved trajectory: GMR mean and covariance (Eqs. (1)-(3), exact mixture covariance)
/// at every time step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// The times.
    pub times: Vec<f64>,
    /// Means, `n_steps × n_outputs`.
    #[serde(with = "mp_gmm::serde_matrix::one")]
    pub mean: DMatrix<f64>,
    /// Covariances (`n_outputs × n_outputs`), one per step.
    #[serde(with = "mp_gmm::serde_matrix::many")]
    pub cov: Vec<DMatrix<f64>>,
    /// The tool's orientation per step, if the library learned orientations (issue 21); the
    /// positions' `mean` and `cov` then leave its tangent columns out.
    #[serde(default)]
    pub orientation: Option<OrientationTrajectory>,
}

impl Trajectory {
    /// Root-mean-square distance between the means of two trajectories on the same grid
    /// (`None` if the shapes differ).
    pub fn rms_distance(&self, other: &DMatrix<f64>) -> Option<f64> {
        if self.mean.shape() != other.shape() {
            return None;
        }
        let n = self.mean.nrows().max(1) as f64;
        Some(((&self.mean - other).norm_squared() / n).sqrt())
    }
}

/// What data an expert of a [`Prediction`] was trained on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ExpertKind {
    /// One dataset's demonstrations (every rule but GRBCM).
    Dataset,
    /// One dataset's demonstrations plus the communication set `D_k ∪ D_c` (GRBCM's local
    /// experts).
    Augmented,
    /// The communication set `D_c` alone (GRBCM's base).
    Communication,
}

impl ExpertKind {
    /// The name the CLI's JSON and the Python bindings print: `dataset`,
    /// `dataset+communication` or `communication`.
    pub fn name(self) -> &'static str {
        match self {
            ExpertKind::Dataset => "dataset",
            ExpertKind::Augmented => "dataset+communication",
            ExpertKind::Communication => "communication",
        }
    }
}

/// One expert's prediction at `Q*` and what it contributes to the fusion (the paper's Fig. 6).
///
/// Three different quantities, all averaged over Θ entries as stated:
/// - [`coefficient`](Self::coefficient): the factor the rule really multiplies the expert's
///   mean by, `w_k = β_k σ_k⁻² σ_*²` (mean over all entries of [`Fused::weights`]). With the
///   base's coefficient ([`Prediction::base_coefficient`]) they sum to 1 per entry, so for BCM
///   the experts' coefficients sum to more than 1 and the prior's is negative.
/// - [`information_share`](Self::information_share): what the expert knows beyond the prior,
///   `(σ_k⁻² − σ_**⁻²)⁺` summed over the informative entries, as a share of the committee's
///   total (0 for an expert that returns its prior).
/// - [`variance_reduction`](Self::variance_reduction): `1 − σ_k²/σ_**²` on the informative
///   entries.
///
/// [`weight`](Self::weight) is the older normalised share `w_k / Σ_j w_j`; it is the same for
/// PoE, gPoE and BCM and gives an expert at its prior ≈ 1/M, so it says little by itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct ExpertPrediction {
    /// What the expert was trained on.
    pub kind: ExpertKind,
    /// Predicted Θ, original (unstandardised) units, in the components' frames.
    pub theta: Vec<f64>,
    /// Latent predictive variance (Eq. (11)) in standardised units, mean over the Θ entries
    /// (for [`GpStructure::Joint`](crate::GpStructure::Joint) the same for every entry).
    pub latent_variance: f64,
    /// Latent variance per Θ entry (standardised units).
    pub latent_variances: Vec<f64>,
    /// The GP prior variance at `Q*` per Θ entry (σ_f² plus the basis term): σ_**².
    pub prior_variances: Vec<f64>,
    /// Mean of latent / prior variance over the Θ entries that vary with `Q` (those whose
    /// fitted signal variance is at least their noise variance; all entries if none): 1 for an
    /// expert that knows nothing at `Q*` (it returns its prior), near 0 where it is informed.
    pub variance_ratio: f64,
    /// `1 − variance_ratio`: mean of `1 − σ_k²/σ_**²` over the informative entries. With a
    /// linear basis it stays positive far from the data (the trend is known there; see
    /// [`local_reduction`](Self::local_reduction)).
    pub variance_reduction: f64,
    /// How well the expert's demonstrations cover `Q*`: the variance reduction
    /// `1 − v/σ_f²` of a zero-mean GP with the expert's stationary kernel and noise on its
    /// task vectors, the linear basis dropped ([`mp_gp::Gp::coverage_variance_at`]), mean over
    /// the informative entries: ≥ ½ at the expert's own demonstrations (σ_f² ≥ σ_ω² there),
    /// → 0 away from them whatever the trend. Equals
    /// [`variance_reduction`](Self::variance_reduction) for a zero-mean GP. Drives
    /// [`Competence`].
    pub local_reduction: f64,
    /// Half-width of the 95 % interval, `1.96 √latent_variance`, standardised units.
    pub interval_95: f64,
    /// The coefficient the rule applies to this expert's mean, `β_k σ_k⁻² σ_*²`, mean over all
    /// Θ entries ([`Fused::weights`]; unnormalised: may sum to more than 1 over the experts).
    /// For the communication expert (GRBCM's base): the base coefficient.
    pub coefficient: f64,
    /// Share of the committee's information gain over the prior,
    /// `Σ_e (σ_{k,e}⁻² − σ_{**,e}⁻²)⁺ / Σ_j Σ_e (σ_{j,e}⁻² − σ_{**,e}⁻²)⁺` over the informative
    /// entries `e` (the sum over `j` includes the communication expert): 0 for an expert at its
    /// prior; the shares sum to 1 unless no expert adds anything (then all are 0).
    pub information_share: f64,
    /// Normalised fusion share ([`Fused::expert_weight`]: `w_k / Σ_j w_j`, averaged over Θ;
    /// sums to 1 over the experts, the same for PoE, gPoE and BCM). For the communication expert:
    /// its base coefficient, as [`coefficient`](Self::coefficient).
    pub weight: f64,
}

/// Counts of the numerical safeguards a prediction needed (all 0 in a well-posed query).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Diagnostics {
    /// Exponents or eigenvalues clamped while decoding Θ (the fused one and, with a band, the
    /// band's points).
    pub n_decode_clamped: usize,
    /// Expert latent variances raised to `1e-12 σ_**²` (rounding gave 0).
    pub n_variance_floored: usize,
    /// Θ entries whose fused precision was not positive, fused by the fallback rule instead.
    pub n_fallback: usize,
    /// rBCM/GRBCM `β_k` clamped to 0 (an expert less certain than the base).
    pub n_clamped_beta: usize,
}

/// Below this best [`ExpertPrediction::local_reduction`] at `Q*`, no expert is informed there
/// ([`Competence::informed`] is false).
///
/// For one demonstration at scaled distance `r` length scales (SE kernel, small noise) the local
/// reduction is `exp(−r²)`: 0.2 means "within ≈ 1.3 length scales of a demonstration". Measured
/// on `assets/example` (default preset, BCM): 0.99 at each of the 12 demonstrations' own task
/// vectors; 0.19 at the README's `0.38,-0.24,1,0` (0.11 m beyond the nearest dataset's
/// demonstrations, which lie within 0.04 m of each other, and with 171 of 180 fitted length
/// scales on their lower bound); 0.04 at `0.45,-0.1,1,0`; 0 at `0.6,0,1,0` and at `5,5,1,0`.
pub const COMPETENCE_THRESHOLD: f64 = 0.2;

/// A dataset's nearest demonstration to `Q*`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NearestDataset {
    /// Dataset (expert) index.
    pub dataset: usize,
    /// Euclidean distance in the library's scaled task space (standardised per dimension with
    /// [`TaskScaling::Standardise`](crate::TaskScaling::Standardise), the default).
    pub distance: f64,
    /// Euclidean distance in the task vector's own units.
    pub distance_raw: f64,
    /// That demonstration's task vector (the user's units).
    pub task: Vec<f64>,
}

/// Whether any expert knows something at `Q*` ([`Prediction::competence`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Competence {
    /// `best_local_reduction >= threshold`.
    pub informed: bool,
    /// The largest [`ExpertPrediction::local_reduction`] over the fused experts (and the
    /// communication expert).
    pub best_local_reduction: f64,
    /// The expert that has it (index into [`Prediction::experts`]; `None` for the communication
    /// expert).
    pub best_expert: Option<usize>,
    /// The threshold used ([`COMPETENCE_THRESHOLD`]).
    pub threshold: f64,
    /// Every dataset, nearest first, with the distance of its nearest demonstration.
    pub nearest: Vec<NearestDataset>,
}

/// The committee's uncertainty about Θ pushed through decode + GMR.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct Band {
    /// The method used.
    pub method: BandMethod,
    /// The fused trajectory's mean (the band never moves it), `n_steps × n_outputs`.
    #[serde(with = "mp_gmm::serde_matrix::one")]
    pub mean: DMatrix<f64>,
    /// Total covariance per step: the GMR covariance plus the spread of the points' GMR means
    /// around the fused mean (law of total covariance; see [`BandMethod`]).
    #[serde(with = "mp_gmm::serde_matrix::many")]
    pub cov: Vec<DMatrix<f64>>,
    /// The orientation with the band's tangent covariance, if the library learned
    /// orientations.
    #[serde(default)]
    pub orientation: Option<OrientationTrajectory>,
    /// Number of Θ points decoded.
    pub n_points: usize,
    /// Exponents or eigenvalues clamped while decoding the points.
    pub n_decode_clamped: usize,
}

/// The result of [`Library::predict`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct Prediction {
    /// Fused Θ, original units.
    pub theta: Vec<f64>,
    /// Fused variance of Θ, original units (`σ_*² · scale²`).
    pub theta_var: Vec<f64>,
    /// The fusion in standardised units: weights, the rule that ran, fallbacks per Θ entry.
    pub fusion: Fused,
    /// The fused Θ's mixture entries decoded into a GMM, in the frame the demonstrations were
    /// encoded in: without the path residual ([`ResidualBasis`](crate::ResidualBasis)) and the
    /// blended task offset ([`TaskBlend`](crate::TaskBlend)), which the trajectory adds.
    pub gmm: Gmm,
    /// Exponents or eigenvalues clamped while decoding (see [`ThetaCodec::decode`](crate::ThetaCodec::decode)).
    pub n_decode_clamped: usize,
    /// The GMR trajectory of the fused GMM, plus the path residual and the blended task offset
    /// if the library has them.
    pub trajectory: Trajectory,
    /// Per expert (for GRBCM: the augmented experts, [`ExpertKind::Augmented`]): prediction,
    /// interval, coefficient, information share.
    pub experts: Vec<ExpertPrediction>,
    /// The communication expert's prediction (GRBCM only, [`ExpertKind::Communication`]).
    pub communication: Option<ExpertPrediction>,
    /// Band including the committee's uncertainty about Θ, if requested.
    pub band: Option<Band>,
    /// Expert latent variances raised to `1e-12 σ_**²` (rounding gave 0).
    pub n_variance_floored: usize,
    /// The base's coefficient `(1 − Σβ_k) σ_b⁻² σ_*²` (mean over Θ of [`Fused::base_weight`]):
    /// the prior's for BCM/rBCM (negative for BCM with M > 1), the communication expert's for
    /// GRBCM, 0 for PoE/gPoE. With the experts' coefficients it sums to 1.
    pub base_coefficient: f64,
    /// Every safeguard count of the prediction.
    pub diagnostics: Diagnostics,
    /// Whether any expert is informed at `Q*`, and the nearest datasets.
    pub competence: Competence,
}

/// Smallest latent variance passed to the fusion, relative to the prior variance.
const MIN_REL_VARIANCE: f64 = 1e-12;

/// Experts per rayon task when a library's experts predict in parallel (below it, one task).
const EXPERTS_PER_TASK: usize = 64;

/// One shard's part of a prediction ([`Library::shard_outputs`]), fused by
/// [`Library::predict_from`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardOutputs {
    /// Index of the shard's first expert in the library.
    offset: usize,
    /// Θ entries per expert.
    p: usize,
    /// Every expert's outputs, expert-major (`M × P`): mean, latent variance (floored), prior
    /// variance, local coverage, σ_f².
    mean: Vec<f64>,
    var: Vec<f64>,
    prior: Vec<f64>,
    local: Vec<f64>,
    signal: Vec<f64>,
    n_floored: usize,
    /// The shard's datasets, nearest first (indices in the library).
    nearest: Vec<NearestDataset>,
    /// Per expert, its noise variance per Θ entry (with a product of frames only).
    noise: Vec<Vec<f64>>,
    /// Θ entries that vary with the task (from the shard's first expert).
    informative: Vec<usize>,
}

impl ShardOutputs {
    /// Number of experts in the part.
    pub fn n_experts(&self) -> usize {
        self.mean.len().checked_div(self.p).unwrap_or(0)
    }

    /// Expert `k`'s outputs (within the part).
    fn view(&self, k: usize) -> OutView<'_> {
        let r = k * self.p..(k + 1) * self.p;
        OutView {
            mean: &self.mean[r.clone()],
            var: &self.var[r.clone()],
            prior: &self.prior[r.clone()],
            local: &self.local[r],
        }
    }

    /// Whether the flat arrays have the shape of experts of `p` entries (at least one).
    fn well_formed(&self, p: usize) -> bool {
        let n = self.mean.len();
        self.p == p
            && p > 0
            && n > 0
            && n.is_multiple_of(p)
            && [&self.var, &self.prior, &self.local, &self.signal]
                .iter()
                .all(|v| v.len() == n)
    }
}

/// One expert's outputs at a query (slices of a [`ShardOutputs`] or of an [`ExpertOut`]).
#[derive(Clone, Copy)]
struct OutView<'a> {
    mean: &'a [f64],
    var: &'a [f64],
    prior: &'a [f64],
    local: &'a [f64],
}

impl ExpertOut {
    fn view(&self) -> OutView<'_> {
        OutView {
            mean: &self.mean,
            var: &self.var,
            prior: &self.prior,
            local: &self.local,
        }
    }
}

/// Floors latent variances at [`MIN_REL_VARIANCE`] of the prior; the number floored.
fn floor_variances(var: &mut [f64], prior: &[f64]) -> usize {
    let mut n_floored = 0;
    for (v, pr) in var.iter_mut().zip(prior) {
        let floor = MIN_REL_VARIANCE * pr;
        if *v < floor {
            n_floored += 1;
            *v = floor;
        }
    }
    n_floored
}

/// Expert `k`'s output at the scaled query `q`, latent variances floored at
/// [`MIN_REL_VARIANCE`] of the prior; with the number floored.
fn predict_floored(k: usize, e: &Expert, q: &[f64], p: usize) -> Result<(ExpertOut, usize)> {
    let mut out = e
        .predict(q, p, true)
        .map_err(|source| FrameworkError::Gp { expert: k, source })?;
    let n_floored = floor_variances(&mut out.var, &out.prior);
    Ok((out, n_floored))
}

/// An expert's noise variance per Θ entry.
fn noise_of(e: &Expert, p: usize) -> Vec<f64> {
    match e {
        Expert::Joint(g) => vec![g.hyperparameters().noise_variance; p],
        Expert::PerEntry(gs) => gs
            .iter()
            .map(|g| g.hyperparameters().noise_variance)
            .collect(),
    }
}

/// Nearest first, ties by dataset index.
fn sort_nearest(v: &mut [NearestDataset]) {
    v.sort_by(|a, b| {
        a.distance
            .total_cmp(&b.distance)
            .then(a.dataset.cmp(&b.dataset))
    });
}

impl Library {
    /// Predicts the trajectory for task parameters `q_star` (Sect. 4.2).
    ///
    /// Every expert predicts the standardised Θ (Eq. (10)) with its latent variance (Eq. (11));
    /// the committee ([`mp_bcm`]) fuses them per Θ entry with the common prior `N(0, σ_f²)`
    /// (Eqs. (20)-(21) for BCM); the fused Θ is de-standardised, decoded to a GMM and GMR gives
    /// the trajectory. Cost: `M` GP predictions (`O(n²)` each), one fusion `O(M P)`, one GMR.
    ///
    /// # Errors
    /// [`FrameworkError::TaskLength`], [`FrameworkError::NonFinite`],
    /// [`FrameworkError::NoCommunicationExpert`] for GRBCM without one,
    /// [`FrameworkError::InvalidParam`] for an empty time grid or band of < 2 samples, GP/BCM
    /// errors.
    pub fn predict(&self, q_star: &[f64], opts: &PredictOptions) -> Result<Prediction> {
        self.predict_over(std::slice::from_ref(self), q_star, opts)
    }

    /// [`Library::predict`] with the experts of `shards` (in order; `self` gives everything
    /// library-wide and the communication expert): each shard's experts predict (in parallel
    /// over the shards), each shard's fusion statistics ([`mp_bcm::FusionStats`]) are merged in
    /// shard order and finished, and every shard adds its experts' weights. One shard is
    /// [`Bcm::fuse`](mp_bcm::Bcm::fuse) exactly.
    pub(crate) fn predict_over(
        &self,
        shards: &[Library],
        q_star: &[f64],
        opts: &PredictOptions,
    ) -> Result<Prediction> {
        self.check_query(q_star)?;
        let offsets: Vec<usize> = shards
            .iter()
            .scan(0, |at, s| {
                let o = *at;
                *at += s.n_experts();
                Some(o)
            })
            .collect();
        let run = |(s, &offset): (&Library, &usize)| s.shard_outputs(offset, q_star, opts);
        let parts: Vec<ShardOutputs> = if shards.len() > 1 {
            shards
                .par_iter()
                .zip(&offsets)
                .map(run)
                .collect::<Result<_>>()?
        } else {
            shards
                .iter()
                .zip(&offsets)
                .map(run)
                .collect::<Result<_>>()?
        };
        self.predict_from(&parts, q_star, opts)
    }

    /// This shard's part of a prediction at `q_star` ([`Library::predict_from`]): its experts'
    /// outputs (latent variances floored as in [`Library::predict`]), its datasets' nearest
    /// demonstrations; `offset` is the index of its first expert in the whole library. What a
    /// worker holding the shard returns to the machine that fuses.
    ///
    /// # Errors
    /// As [`Library::predict`].
    pub fn shard_outputs(
        &self,
        offset: usize,
        q_star: &[f64],
        opts: &PredictOptions,
    ) -> Result<ShardOutputs> {
        self.check_query(q_star)?;
        let q = self.task_scaler.apply(q_star);
        let p = self.theta_len();
        let (experts, _) = self.committee(opts.rule)?;
        let n = experts.len() * p;
        let mut sh = ShardOutputs {
            offset,
            p,
            mean: vec![0.0; n],
            var: vec![0.0; n],
            prior: vec![0.0; n],
            local: vec![0.0; n],
            signal: vec![0.0; n],
            n_floored: 0,
            nearest: Vec::new(),
            noise: Vec::new(),
            informative: self.informative_entries(experts.first()),
        };
        // In parallel over the experts, each writing its own rows: identical for any thread
        // count; the first failing expert's error.
        let results: Vec<std::result::Result<usize, mp_gp::GpError>> = sh
            .mean
            .par_chunks_mut(p)
            .zip(sh.var.par_chunks_mut(p))
            .zip(sh.prior.par_chunks_mut(p))
            .zip(sh.local.par_chunks_mut(p))
            .zip(sh.signal.par_chunks_mut(p))
            .zip(experts.par_iter())
            .with_min_len(EXPERTS_PER_TASK)
            .map(|(((((mean, var), prior), local), signal), e)| {
                e.predict_into(
                    &q,
                    true,
                    OutMut {
                        mean,
                        var,
                        prior,
                        local,
                        signal,
                    },
                )?;
                Ok(floor_variances(var, prior))
            })
            .collect();
        for (j, r) in results.into_iter().enumerate() {
            sh.n_floored += r.map_err(|source| FrameworkError::Gp {
                expert: offset + j,
                source,
            })?;
        }
        if !self.frames.product.is_empty() {
            sh.noise = experts.iter().map(|e| noise_of(e, p)).collect();
        }
        let refs: Vec<&Expert> = experts.iter().collect();
        sh.nearest = self.nearest_among(&refs, q_star);
        for n in &mut sh.nearest {
            n.dataset += offset;
        }
        Ok(sh)
    }

    /// The fused prediction from every shard's [`Library::shard_outputs`] at `q_star`, in shard
    /// order (`self`: any shard of the library, for everything library-wide and GRBCM's
    /// communication expert): each part's fusion statistics ([`mp_bcm::FusionStats`]) merged in
    /// order and finished, every part's weights added, the fused Θ decoded and retrieved. One
    /// part is [`Bcm::fuse`](mp_bcm::Bcm::fuse) exactly; [`Library::predict`] is this with its
    /// own outputs.
    ///
    /// # Errors
    /// As [`Library::predict`]; [`FrameworkError::Staging`] for no parts or parts whose
    /// experts are not contiguous from 0.
    pub fn predict_from(
        &self,
        parts: &[ShardOutputs],
        q_star: &[f64],
        opts: &PredictOptions,
    ) -> Result<Prediction> {
        self.check_query(q_star)?;
        let task = self.task_frame_of(q_star)?;
        let q = self.task_scaler.apply(q_star);
        let (times, out_times) = self.phase_times(&q, &opts.times)?;
        let p = self.theta_len();
        let comm = self.committee(opts.rule)?.1;
        let mut at = 0;
        for (i, part) in parts.iter().enumerate() {
            if part.offset != at || !part.well_formed(p) {
                return Err(FrameworkError::Staging {
                    reason: format!(
                        "prediction part {i} holds experts from {} ({} of them), expected them from {at} with {p} Θ entries",
                        part.offset,
                        part.n_experts()
                    ),
                });
            }
            at += part.n_experts();
        }
        let Some(first) = parts.first() else {
            return Err(FrameworkError::Staging {
                reason: "a prediction from no shards".into(),
            });
        };
        let flats: Vec<(&[f64], &[f64])> = parts
            .iter()
            .map(|part| (part.mean.as_slice(), part.var.as_slice()))
            .collect();
        let comm_pred = comm
            .map(|e| predict_floored(COMMUNICATION_EXPERT, e, &q, p))
            .transpose()?;
        let mut n_variance_floored = parts.iter().map(|s| s.n_floored).sum::<usize>();
        let comm_pred = comm_pred.map(|(o, n)| {
            n_variance_floored += n;
            o
        });
        let prior_var = first.prior[..p].to_vec();
        let bcm = Bcm::new(BcmParams::new(opts.rule).parallel(false))?;
        let prior = Prior::zero_mean(&prior_var);
        let comm_mv = comm_pred
            .as_ref()
            .map(|o| (o.mean.as_slice(), o.var.as_slice()));
        let mut fusion = match flats.as_slice() {
            [(mean, var)] => bcm.fuse(mean, var, &prior, comm_mv)?,
            many => {
                let mut stats: Option<FusionStats> = None;
                for (mean, var) in many {
                    let st = bcm.stats(mean, var, &prior, comm_mv)?;
                    match stats.as_mut() {
                        None => stats = Some(st),
                        Some(total) => total.merge(&st)?,
                    }
                }
                let stats = stats.ok_or(FrameworkError::EmptyLibrary)?;
                let fused = bcm.finish(&stats)?;
                let mut weights = Vec::with_capacity(at * p);
                for (mean, var) in many {
                    weights.extend(bcm.shard_weights(&stats, &fused, mean, var)?);
                }
                fused.with_weights(weights)?
            }
        };
        let outs: Vec<OutView<'_>> = parts
            .iter()
            .flat_map(|s| (0..s.n_experts()).map(move |k| s.view(k)))
            .collect();
        let trend = self.trend_at(&q);
        add_trend(trend.as_deref(), &mut fusion.mean);
        let with_trend = |z: &[f64]| -> Vec<f64> {
            let mut z = z.to_vec();
            add_trend(trend.as_deref(), &mut z);
            z
        };
        let s = &self.standardisation;
        let theta = s.invert(&fusion.mean);
        let theta_var = fusion
            .var
            .iter()
            .zip(&s.scale)
            .map(|(v, sc)| v * sc * sc)
            .collect();
        let mean_var = self.mean_uncertainty(&fusion.var, parts.iter().flat_map(|s| &s.noise), at);
        let (gmm, n_decode_clamped) = self.decode_theta(&theta, &mean_var, task.as_ref())?;
        let origin = self.blend_origin(q_star)?;
        let trajectory =
            self.retrieve_theta(&gmm, &theta, &times, task.as_ref(), origin.as_deref())?;
        let informative = &first.informative;
        let gain = |o: OutView<'_>| -> f64 {
            informative
                .iter()
                .map(|&e| (1.0 / o.var[e] - 1.0 / o.prior[e]).max(0.0))
                .sum()
        };
        let total_gain: f64 = outs.iter().map(|&o| gain(o)).sum::<f64>()
            + comm_pred.as_ref().map_or(0.0, |o| gain(o.view()));
        let mean_over = |v: &mut dyn Iterator<Item = f64>| {
            let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
            s / n.max(1) as f64
        };
        let describe = |o: OutView<'_>, kind: ExpertKind, coefficient: f64, weight: f64| {
            let v = o.var.iter().sum::<f64>() / p as f64;
            let ratio = mean_over(&mut informative.iter().map(|&e| o.var[e] / o.prior[e]));
            let local = mean_over(&mut informative.iter().map(|&e| 1.0 - o.local[e]));
            let g = gain(o);
            ExpertPrediction {
                kind,
                theta: s.invert(&with_trend(o.mean)),
                latent_variance: v,
                latent_variances: o.var.to_vec(),
                prior_variances: o.prior.to_vec(),
                variance_ratio: ratio,
                variance_reduction: 1.0 - ratio,
                local_reduction: local,
                interval_95: 1.96 * v.sqrt(),
                coefficient,
                information_share: if total_gain > 0.0 {
                    g / total_gain
                } else {
                    0.0
                },
                weight,
            }
        };
        let kind = if comm.is_some() {
            ExpertKind::Augmented
        } else {
            ExpertKind::Dataset
        };
        let experts_out: Vec<ExpertPrediction> = outs
            .par_iter()
            .enumerate()
            .with_min_len(EXPERTS_PER_TASK)
            .map(|(k, &o)| {
                let c = fusion.weights[k * p..(k + 1) * p].iter().sum::<f64>() / p as f64;
                describe(o, kind, c, fusion.expert_weight[k])
            })
            .collect();
        // The base's coefficient: the prior's (BCM, rBCM) or the communication expert's (GRBCM).
        let base_coefficient = fusion.base_weight.iter().sum::<f64>() / p as f64;
        let communication = comm_pred.as_ref().map(|o| {
            describe(
                o.view(),
                ExpertKind::Communication,
                base_coefficient,
                base_coefficient,
            )
        });
        let mut nearest: Vec<NearestDataset> = parts
            .iter()
            .flat_map(|s| s.nearest.iter().cloned())
            .collect();
        sort_nearest(&mut nearest);
        let competence = competence(nearest, &experts_out, communication.as_ref());
        let band = match &opts.band {
            None => None,
            Some(method) => Some(self.band(
                &fusion,
                &times,
                method,
                (task.as_ref(), origin.as_deref()),
                &trajectory,
                &mean_var,
            )?),
        };
        let diagnostics = Diagnostics {
            n_decode_clamped: n_decode_clamped + band.as_ref().map_or(0, |b| b.n_decode_clamped),
            n_variance_floored,
            n_fallback: fusion.n_fallback(),
            n_clamped_beta: fusion.n_clamped_beta,
        };
        let mut trajectory = trajectory;
        trajectory.times = out_times;
        let mut band = band;
        if self.orientation.is_some() {
            let yaw = self.query_yaw(q_star)?;
            self.split_orientation(&mut trajectory, yaw, &times)?;
            if let Some(b) = &mut band {
                let mut t = Trajectory {
                    times: Vec::new(),
                    mean: std::mem::replace(&mut b.mean, DMatrix::zeros(0, 0)),
                    cov: std::mem::take(&mut b.cov),
                    orientation: None,
                };
                self.split_orientation(&mut t, yaw, &times)?;
                b.mean = t.mean;
                b.cov = t.cov;
                b.orientation = t.orientation;
            }
        }
        Ok(Prediction {
            theta,
            theta_var,
            fusion,
            gmm,
            n_decode_clamped,
            trajectory,
            experts: experts_out,
            communication,
            band,
            n_variance_floored,
            base_coefficient,
            diagnostics,
            competence,
        })
    }

    /// Every dataset with its demonstration nearest to `q_star` (scaled task space), nearest
    /// first (ties by index).
    pub fn nearest_datasets(&self, q_star: &[f64]) -> Vec<NearestDataset> {
        let experts: Vec<&Expert> = self.experts.iter().collect();
        self.nearest_among(&experts, q_star)
    }

    /// [`Library::nearest_datasets`] among `experts` (the datasets' own, in order).
    fn nearest_among(&self, experts: &[&Expert], q_star: &[f64]) -> Vec<NearestDataset> {
        let q = self.task_scaler.apply(q_star);
        let mut out: Vec<NearestDataset> = experts
            .iter()
            .enumerate()
            .filter_map(|(k, e)| {
                let x = e.gps().first()?.training_inputs();
                let (i, d2) = (0..x.nrows())
                    .map(|i| {
                        let d2: f64 = x.row(i).iter().zip(&q).map(|(a, b)| (a - b).powi(2)).sum();
                        (i, d2)
                    })
                    .min_by(|a, b| a.1.total_cmp(&b.1))?;
                let row: Vec<f64> = x.row(i).iter().copied().collect();
                let task = self.task_scaler.invert(&row);
                let raw: f64 = task
                    .iter()
                    .zip(q_star)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
                    .sqrt();
                Some(NearestDataset {
                    dataset: k,
                    distance: d2.sqrt(),
                    distance_raw: raw,
                    task,
                })
            })
            .collect();
        sort_nearest(&mut out);
        out
    }

    /// Fused standardised Θ at many task parameters at once (rows of `queries`, `n × task_dim`):
    /// the queries are fused independently in parallel (rayon over queries; each query's
    /// experts and fusion as in [`Library::predict`], since the prior at a query depends on it
    /// with a linear basis). No decoding or GMR: the result is in standardised Θ units, in the
    /// components' frames (see [`Library::standardisation`]). Identical for any thread count.
    ///
    /// # Errors
    /// As [`Library::predict`]; for several failing queries, the error of the first.
    pub fn fuse_theta_batch(
        &self,
        queries: &DMatrix<f64>,
        rule: FusionRule,
    ) -> Result<mp_bcm::FusedBatch> {
        let nq = queries.nrows();
        let p = self.theta_len();
        let rows: Vec<Vec<f64>> = (0..nq)
            .map(|i| queries.row(i).iter().copied().collect())
            .collect();
        for r in &rows {
            self.check_query(r)?;
        }
        let (experts, comm) = self.committee(rule)?;
        let bcm = Bcm::new(BcmParams::new(rule).parallel(false))?;
        let fused = rows
            .par_iter()
            .map(|r| {
                let q = self.task_scaler.apply(r);
                let one = |k: usize, e: &Expert| -> Result<ExpertOut> {
                    let mut o = e
                        .predict(&q, p, false)
                        .map_err(|source| FrameworkError::Gp { expert: k, source })?;
                    for (v, pr) in o.var.iter_mut().zip(&o.prior) {
                        *v = v.max(MIN_REL_VARIANCE * pr);
                    }
                    Ok(o)
                };
                let outs = experts
                    .iter()
                    .enumerate()
                    .map(|(k, e)| one(k, e))
                    .collect::<Result<Vec<_>>>()?;
                let c = comm.map(|e| one(COMMUNICATION_EXPERT, e)).transpose()?;
                let mean: Vec<f64> = outs.iter().flat_map(|o| o.mean.iter().copied()).collect();
                let var: Vec<f64> = outs.iter().flat_map(|o| o.var.iter().copied()).collect();
                let mut f = bcm.fuse(
                    &mean,
                    &var,
                    &Prior::zero_mean(&outs[0].prior),
                    c.as_ref().map(|o| (o.mean.as_slice(), o.var.as_slice())),
                )?;
                add_trend(self.trend_at(&q).as_deref(), &mut f.mean);
                Ok(f)
            })
            .collect::<Result<Vec<Fused>>>()?;
        Ok(mp_bcm::FusedBatch::from_queries(rule, p, &fused))
    }

    /// Expert `k`'s own retrieval for `q_star` (its predicted Θ decoded; the paper's Fig. 4).
    ///
    /// # Errors
    /// [`FrameworkError::NoSuchExpert`] for `k >= n_experts()`; otherwise as
    /// [`Library::predict`].
    pub fn predict_expert(
        &self,
        k: usize,
        q_star: &[f64],
        times: &TimeGrid,
    ) -> Result<(Gmm, Trajectory)> {
        self.check_query(q_star)?;
        let expert = self.experts.get(k).ok_or(FrameworkError::NoSuchExpert {
            index: k,
            n_experts: self.experts.len(),
        })?;
        let task = self.task_frame_of(q_star)?;
        let q = self.task_scaler.apply(q_star);
        let (times, out_times) = self.phase_times(&q, times)?;
        let pr = expert
            .predict(&q, self.theta_len(), false)
            .map_err(|source| FrameworkError::Gp { expert: k, source })?;
        let mut z = pr.mean.clone();
        add_trend(self.trend_at(&q).as_deref(), &mut z);
        let theta = self.standardisation.invert(&z);
        let noise = [noise_of(expert, pr.var.len())];
        let mean_var = self.mean_uncertainty(&pr.var, noise.iter(), 1);
        let (gmm, _) = self.decode_theta(&theta, &mean_var, task.as_ref())?;
        let origin = self.blend_origin(q_star)?;
        let mut traj =
            self.retrieve_theta(&gmm, &theta, &times, task.as_ref(), origin.as_deref())?;
        traj.times = out_times;
        if self.orientation.is_some() {
            let yaw = self.query_yaw(q_star)?;
            self.split_orientation(&mut traj, yaw, &times)?;
        }
        Ok((gmm, traj))
    }

    /// The yaw of the query's task frame (0 without one).
    fn query_yaw(&self, q_star: &[f64]) -> Result<f64> {
        match &self.params.task_frame {
            Some(map) => map.yaw(q_star),
            None => Ok(0.0),
        }
    }

    /// Cuts the orientation's tangent columns off `traj` (a trajectory of the encoded outputs)
    /// and decodes them into [`Trajectory::orientation`] ([`OrientationCodec::decode`](crate::OrientationCodec::decode): each
    /// view's exponential map, the views multiplied on S³).
    fn split_orientation(&self, traj: &mut Trajectory, yaw: f64, phases: &[f64]) -> Result<()> {
        let Some(codec) = &self.orientation else {
            return Ok(());
        };
        let n_all = traj.mean.ncols();
        let m = codec.n_dims();
        let d = n_all - m;
        let mut quats = Vec::with_capacity(traj.mean.nrows());
        let mut covs = Vec::with_capacity(traj.mean.nrows());
        for i in 0..traj.mean.nrows() {
            let w: Vec<f64> = (d..n_all).map(|j| traj.mean[(i, j)]).collect();
            let s = match traj.cov.get(i) {
                Some(c) => c.view((d, d), (m, m)).into_owned(),
                None => DMatrix::identity(m, m),
            };
            let (lo, hi) = self.time_range;
            let phase = match phases.get(i) {
                Some(t) if hi > lo => (t - lo) / (hi - lo),
                _ => 0.0,
            };
            let (q, c) = codec.decode(&w, &s, yaw, phase)?;
            quats.push(q.as_array());
            if !traj.cov.is_empty() {
                covs.push(c);
            }
        }
        traj.mean = traj.mean.columns(0, d).into_owned();
        for c in &mut traj.cov {
            *c = c.view((0, 0), (d, d)).into_owned();
        }
        traj.orientation = Some(OrientationTrajectory { quats, cov: covs });
        Ok(())
    }

    /// The task frame of `q_star` if the library writes components in it.
    ///
    /// # Errors
    /// As [`TaskFrameMap::frame`](crate::TaskFrameMap::frame).
    pub fn task_frame_of(&self, q_star: &[f64]) -> Result<Option<Frame>> {
        let uses_task = self.frames.uses_task();
        match &self.params.task_frame {
            Some(map) if uses_task => Ok(Some(map.frame(q_star, self.dims.n_outputs())?)),
            Some(map) => {
                // Still validate a declared orientation (a non-unit cos/sin is an input error).
                map.yaw(q_star)?;
                Ok(None)
            }
            None => Ok(None),
        }
    }

    /// Decodes a (raw, de-standardised) Θ into a GMM in the base frame, with the task frame
    /// of the query. With [`FramePolicy::Product`](crate::FramePolicy::Product), `mean_var`
    /// (original units, per Θ entry) is the uncertainty of each block's local means.
    fn decode_theta(
        &self,
        theta: &[f64],
        mean_var: &[f64],
        task: Option<&Frame>,
    ) -> Result<(Gmm, usize)> {
        let theta = &theta[..self.mixture_len()];
        let fa = &self.frames;
        if fa.product.is_empty() {
            let (local, n) = self.codec.decode(theta)?;
            let gmm = globalise(fa, &local, task)?;
            return Ok(match self.end_time() {
                Some(t) => (end_from_theta(&gmm, t)?, n),
                None => (gmm, n),
            });
        }
        let (b, d) = (self.codec.len(), self.dims.dim);
        let k = self.codec.n_components;
        let block_len = self.codec.block_len();
        let mut n_clamped = 0;
        let mut log_w = vec![0.0; k];
        let mut fused: Vec<Option<Gaussian>> = vec![None; k];
        for (f, &choice) in fa.product.iter().enumerate() {
            let (local, n) = self.codec.decode(&theta[f * b..(f + 1) * b])?;
            n_clamped += n;
            let frame = fa.resolve(choice, task);
            if choice != FrameChoice::Base && frame.is_none() {
                return Err(FrameworkError::InvalidFrame {
                    reason: "Θ has a task-frame block but no task frame is known".into(),
                });
            }
            for (c, comp) in local.components().iter().enumerate() {
                log_w[c] +=
                    local.weights()[c].max(f64::MIN_POSITIVE).ln() / fa.product.len() as f64;
                let at = f * b + c * block_len + 1;
                let widen = DMatrix::from_diagonal(&DVector::from_iterator(
                    d,
                    mean_var[at..at + d].iter().map(|v| v.max(0.0)),
                ));
                let cov = comp.cov() + widen;
                let (m, s) = match frame {
                    None => (comp.mean().clone(), cov),
                    Some(fr) => fr.transform(comp.mean(), &cov, true),
                };
                let g = Gaussian::new(m, s).map_err(FrameworkError::Decode)?;
                fused[c] = Some(match fused[c].take() {
                    None => g,
                    Some(prev) => prev.product(&g).map_err(FrameworkError::Decode)?,
                });
            }
        }
        let top = log_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let w: Vec<f64> = log_w.iter().map(|l| (l - top).exp()).collect();
        let total: f64 = w.iter().sum();
        let comps: Vec<Gaussian> = fused.into_iter().flatten().collect();
        let gmm = Gmm::new(w.iter().map(|v| v / total).collect(), comps)
            .map_err(FrameworkError::Decode)?;
        Ok((gmm, n_clamped))
    }

    /// GMR of the decoded `gmm` at `times` (the library's time axis), plus the path residual
    /// that the rest of `theta` (raw units) stores and the blended task offset (`origin`: the
    /// query's task origin), if the library has them.
    fn retrieve_theta(
        &self,
        gmm: &Gmm,
        theta: &[f64],
        times: &[f64],
        task: Option<&Frame>,
        origin: Option<&[f64]>,
    ) -> Result<Trajectory> {
        let mut traj = retrieve(gmm, times)?;
        if let Some(r) = &self.residual {
            r.add(&theta[self.mixture_len()..], &mut traj, task);
        }
        if let (Some(b), Some(o)) = (&self.blend, origin) {
            b.add(&mut traj, o);
        }
        Ok(traj)
    }

    /// The query's task origin if the library blends it over the movement ([`TaskBlend`](crate::TaskBlend)).
    fn blend_origin(&self, q_star: &[f64]) -> Result<Option<Vec<f64>>> {
        crate::blend::origin(
            self.blend.as_ref(),
            self.params.task_frame.as_ref(),
            q_star,
            self.dims.n_outputs(),
        )
    }

    /// Uncertainty of Θ's entries in original units for the product of frames: the (fused)
    /// latent variance plus the experts' mean noise variance per entry, times scale².
    fn mean_uncertainty<'a>(
        &self,
        latent: &[f64],
        noises: impl Iterator<Item = &'a Vec<f64>>,
        m: usize,
    ) -> Vec<f64> {
        if self.frames.product.is_empty() {
            return vec![0.0; latent.len()];
        }
        let p = latent.len();
        let mut noise = vec![0.0; p];
        for e in noises {
            for (n, v) in noise.iter_mut().zip(e) {
                *n += v;
            }
        }
        let m = m.max(1) as f64;
        latent
            .iter()
            .zip(&noise)
            .zip(&self.standardisation.scale)
            .map(|((l, n), s)| (l + n / m) * s * s)
            .collect()
    }

    /// The experts of `rule`, the communication expert and the informative entries.
    #[allow(clippy::type_complexity)]
    pub(crate) fn committee_entries(
        &self,
        rule: FusionRule,
    ) -> Result<(&[Expert], Option<&Expert>, Vec<usize>)> {
        let (experts, comm) = self.committee(rule)?;
        Ok((experts, comm, self.informative_entries(experts.first())))
    }

    /// Expert `k`'s prediction at the scaled query `q`, latent variances floored as in
    /// [`Library::predict`].
    pub(crate) fn expert_out(&self, k: usize, e: &Expert, q: &[f64]) -> Result<ExpertOut> {
        let mut o = e
            .predict(q, self.theta_len(), true)
            .map_err(|source| FrameworkError::Gp { expert: k, source })?;
        for (v, pr) in o.var.iter_mut().zip(&o.prior) {
            *v = v.max(MIN_REL_VARIANCE * pr);
        }
        Ok(o)
    }

    /// Θ entries that vary with `Q`: signal variance ≥ noise variance (all if none).
    fn informative_entries(&self, first: Option<&Expert>) -> Vec<usize> {
        let p = self.theta_len();
        let idx: Vec<usize> = match first {
            Some(Expert::PerEntry(gs)) => gs
                .iter()
                .enumerate()
                .filter(|(_, g)| {
                    let h = g.hyperparameters();
                    h.signal_variance >= h.noise_variance
                })
                .map(|(e, _)| e)
                .collect(),
            _ => (0..p).collect(),
        };
        if idx.is_empty() {
            (0..p).collect()
        } else {
            idx
        }
    }

    /// The times GMR runs at and the times reported: the grid itself on a given time axis; on
    /// [`TimeAxis::Phase`](crate::TimeAxis::Phase) a uniform grid is a grid of phases reported
    /// as `t₀ + s D̂(q)`, and given times `t` are read as phases `(t − t₀) / D̂(q)` clamped to
    /// `[0, 1]` and reported as given.
    fn phase_times(&self, q: &[f64], grid: &TimeGrid) -> Result<(Vec<f64>, Vec<f64>)> {
        let times = self.times(grid)?;
        let Some(timing) = &self.timing else {
            return Ok((times.clone(), times));
        };
        let d = timing.duration(q);
        if !(d.is_finite() && d > 0.0) {
            return Err(FrameworkError::NonFinite {
                what: "predicted duration",
                dataset: 0,
                demo: 0,
                index: 0,
                value: d,
            });
        }
        Ok(match grid {
            TimeGrid::Uniform { .. } => {
                let out = times.iter().map(|s| timing.t0 + s * d).collect();
                (times, out)
            }
            TimeGrid::Given(_) => {
                let phases = times
                    .iter()
                    .map(|t| ((t - timing.t0) / d).clamp(0.0, 1.0))
                    .collect();
                (phases, times)
            }
        })
    }

    /// The library trend at the scaled task `q` (standardised Θ), if the library has one.
    fn trend_at(&self, q: &[f64]) -> Option<Vec<f64>> {
        self.trend.as_ref().map(|t| t.at(q))
    }

    /// The resolved time grid (on phase: the grid of phases for a uniform grid).
    ///
    /// # Errors
    /// [`FrameworkError::InvalidParam`] for zero steps, [`FrameworkError::NonFinite`].
    pub fn times(&self, grid: &TimeGrid) -> Result<Vec<f64>> {
        let times = match grid {
            TimeGrid::Uniform { n_steps: 0 } => Vec::new(),
            TimeGrid::Uniform { n_steps: 1 } => vec![self.time_range.0],
            TimeGrid::Uniform { n_steps } => {
                let (lo, hi) = self.time_range;
                (0..*n_steps)
                    .map(|i| lo + (hi - lo) * i as f64 / (*n_steps - 1) as f64)
                    .collect()
            }
            TimeGrid::Given(t) => t.clone(),
        };
        if times.is_empty() {
            return Err(FrameworkError::InvalidParam {
                name: "times",
                value: 0.0,
                reason: "the time grid is empty",
            });
        }
        check_finite("time grid", 0, 0, &times)?;
        Ok(times)
    }

    /// The experts a rule fuses (GRBCM: the augmented ones) and the communication expert.
    fn committee(&self, rule: FusionRule) -> Result<(&[Expert], Option<&Expert>)> {
        let (experts, comm): (&[Expert], Option<&Expert>) = match rule {
            FusionRule::Grbcm => {
                let c = self
                    .communication
                    .as_ref()
                    .ok_or(FrameworkError::NoCommunicationExpert)?;
                (&c.augmented, Some(&c.gp))
            }
            _ => (&self.experts, None),
        };
        if experts.is_empty() {
            return Err(FrameworkError::EmptyLibrary);
        }
        Ok((experts, comm))
    }

    pub(crate) fn check_query(&self, q_star: &[f64]) -> Result<()> {
        if q_star.len() != self.dims.task_dim {
            return Err(FrameworkError::TaskLength {
                expected: self.dims.task_dim,
                got: q_star.len(),
            });
        }
        check_finite("query", 0, 0, q_star)
    }

    /// The band: Θ points around the fused mean (standardised), decoded, retrieved, combined.
    /// `(task, origin)`: the query's task frame and blended task origin.
    fn band(
        &self,
        fusion: &Fused,
        times: &[f64],
        method: &BandMethod,
        (task, origin): (Option<&Frame>, Option<&[f64]>),
        center: &Trajectory,
        mean_var: &[f64],
    ) -> Result<Band> {
        let p = self.theta_len();
        let sd: Vec<f64> = fusion.var.iter().map(|v| v.sqrt()).collect();
        let points: Vec<Vec<f64>> = match method {
            BandMethod::SigmaPoints => {
                let r = 1.0;
                (0..2 * p)
                    .map(|i| {
                        let mut z = fusion.mean.clone();
                        let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
                        z[i / 2] += sign * r * sd[i / 2];
                        z
                    })
                    .collect()
            }
            BandMethod::Sampling { n_samples, seed } => {
                if *n_samples < 2 {
                    return Err(FrameworkError::InvalidParam {
                        name: "band.n_samples",
                        value: *n_samples as f64,
                        reason: "at least 2 samples",
                    });
                }
                let mut rng = ChaCha8Rng::seed_from_u64(*seed);
                (0..*n_samples)
                    .map(|_| {
                        fusion
                            .mean
                            .iter()
                            .zip(&sd)
                            .map(|(m, s)| {
                                let e: f64 = StandardNormal.sample(&mut rng);
                                m + s * e
                            })
                            .collect()
                    })
                    .collect()
            }
        };
        let mut n_decode_clamped = 0;
        let trajs = points
            .iter()
            .map(|z| {
                let theta = self.standardisation.invert(z);
                let (gmm, n) = self.decode_theta(&theta, mean_var, task)?;
                n_decode_clamped += n;
                self.retrieve_theta(&gmm, &theta, times, task, origin)
            })
            .collect::<Result<Vec<_>>>()?;
        // Spread of the points' GMR means around the fused trajectory (whose mean the band keeps).
        // Sigma points: ±1σ per Θ entry, each pair weighted ½, summed over the entries (a
        // central-difference propagation: exact for a linear decode+GMR, and it probes the
        // non-linearity at 1σ, not at √P σ). Samples: the sample second moment about the
        // fused mean, plus the mean GMR covariance.
        let (steps, d) = center.mean.shape();
        let n = trajs.len() as f64;
        let mean = center.mean.clone();
        let cov = (0..steps)
            .map(|i| {
                let mi: DVector<f64> = mean.row(i).transpose();
                let spread = trajs.iter().fold(DMatrix::zeros(d, d), |acc, t| {
                    let dm = t.mean.row(i).transpose() - &mi;
                    acc + &dm * dm.transpose()
                });
                let c = match method {
                    BandMethod::SigmaPoints => &center.cov[i] + spread * 0.5,
                    BandMethod::Sampling { .. } => {
                        let gmr = trajs
                            .iter()
                            .fold(DMatrix::zeros(d, d), |acc, t| acc + &t.cov[i]);
                        (gmr + spread) / n
                    }
                };
                (&c + c.transpose()) * 0.5
            })
            .collect();
        Ok(Band {
            method: method.clone(),
            mean,
            cov,
            orientation: None,
            n_points: trajs.len(),
            n_decode_clamped,
        })
    }
}

/// `z += trend` (standardised Θ), with a trend.
fn add_trend(trend: Option<&[f64]>, z: &mut [f64]) {
    if let Some(t) = trend {
        for (m, v) in z.iter_mut().zip(t) {
            *m += v;
        }
    }
}

/// GMR (mp-gmm, exact mixture covariance) of `gmm` on its first dimension (time) at `times`.
///
/// # Errors
/// [`FrameworkError::Decode`] if GMR fails.
pub fn retrieve(gmm: &Gmm, times: &[f64]) -> Result<Trajectory> {
    let gmr = gmm.gmr(&[0]).map_err(FrameworkError::Decode)?;
    let input = DMatrix::from_column_slice(times.len(), 1, times);
    let batch = gmr.predict_batch(&input).map_err(FrameworkError::Decode)?;
    let cov = (0..batch.len()).map(|i| batch.cov(i)).collect();
    Ok(Trajectory {
        times: times.to_vec(),
        mean: batch.means_matrix(),
        cov,
        orientation: None,
    })
}

/// [`Competence`] from the experts' local reductions and the datasets' nearest demonstrations.
fn competence(
    nearest: Vec<NearestDataset>,
    experts: &[ExpertPrediction],
    communication: Option<&ExpertPrediction>,
) -> Competence {
    let mut best = (f64::NEG_INFINITY, None);
    for (k, e) in experts.iter().enumerate() {
        if e.local_reduction > best.0 {
            best = (e.local_reduction, Some(k));
        }
    }
    if let Some(c) = communication
        && c.local_reduction > best.0
    {
        best = (c.local_reduction, None);
    }
    let best_local_reduction = best.0.max(0.0);
    Competence {
        informed: best_local_reduction >= COMPETENCE_THRESHOLD,
        best_local_reduction,
        best_expert: best.1,
        threshold: COMPETENCE_THRESHOLD,
        nearest,
    }
}
