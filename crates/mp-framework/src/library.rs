//! Training: demonstrations → GMMs → frames → Θ → standardisation → GP experts.

use mp_gmm::{Gaussian, Gmm, GmmParams, Init, RefitTerms};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::blend::TaskBlend;
use crate::data::{Dataset, Dims, validate_dataset};
use crate::error::{FrameworkError, Result};
use crate::experts::{Expert, Fitter, SharedHyper};
use crate::frames::{Frame, FrameAssignment, FrameChoice};
use crate::orientation::OrientationCodec;
use crate::params::{FramePolicy, GmrRefit, LibraryParams, ThetaEnd, TimePartition};
use crate::residual::ResidualBasis;
use crate::staged::{PlanStep, ShardTraining, TrainPlan};
use crate::theta::{Standardisation, ThetaCodec};

/// What training did, per expert and overall.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct TrainReport {
    /// EM iterations per demonstration, per dataset.
    pub gmm_iters: Vec<Vec<usize>>,
    /// Demonstrations whose EM stopped at the iteration cap, as (dataset, demo).
    pub gmm_not_converged: Vec<(usize, usize)>,
    /// Log marginal likelihood (Eq. (12), standardised units) of every expert (summed over its
    /// GPs for [`GpStructure::PerEntry`](crate::GpStructure::PerEntry)).
    pub log_marginal_likelihood: Vec<f64>,
    /// Largest jitter added to each expert's `K + σ_ω² I`.
    pub gp_jitter: Vec<f64>,
    /// Demonstrations of the communication expert, as (dataset, demo).
    pub communication_demos: Vec<(usize, usize)>,
    /// With [`LibraryParams::select_k`]: `(K, summed BIC over all demonstrations)` for every
    /// candidate `K`; the smallest BIC was chosen.
    #[serde(default)]
    pub k_selection: Vec<(usize, f64)>,
    /// Fitted GP hyperparameters that ended on a bound of their search range.
    #[serde(default)]
    pub at_bound: BoundCounts,
}

/// How many fitted GP hyperparameters sit on a bound (relative tolerance
/// [`BOUND_TOLERANCE`] in log space). Counted over the distinct fits: the shared sets in
/// [`HyperMode::Shared`](crate::HyperMode::Shared) (one per Θ entry, or one), every expert's
/// GPs in per-expert mode; the communication and augmented experts are not counted. Fixed
/// hyperparameters (σ_f² in per-expert mode) are not counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct BoundCounts {
    /// Fitted length scales.
    pub n_length_scales: usize,
    /// Length scales at their lower or upper bound ([`Library::length_scale_bounds`]).
    pub n_length_scales_at_bound: usize,
    /// Fitted noise variances.
    pub n_noise: usize,
    /// Noise variances at the floor of [`GpSettings::noise_bounds`](crate::GpSettings::noise_bounds).
    pub n_noise_at_floor: usize,
}

impl BoundCounts {
    /// All fitted hyperparameters counted.
    pub fn n_fitted(&self) -> usize {
        self.n_length_scales + self.n_noise
    }

    /// Those on a bound.
    pub fn n_at_bound(&self) -> usize {
        self.n_length_scales_at_bound + self.n_noise_at_floor
    }

    /// Whether more than half of the fitted hyperparameters sit on a bound (the evidence did
    /// not determine them: too few or too similar demonstrations).
    pub fn mostly_at_bound(&self) -> bool {
        2 * self.n_at_bound() > self.n_fitted()
    }
}

/// A hyperparameter within this relative distance of a bound (`|ln v − ln b| ≤ 1e-3`) counts as
/// on it ([`BoundCounts`]).
pub const BOUND_TOLERANCE: f64 = 1e-3;

/// The stage [`Library::train_with_progress`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum TrainStage {
    /// EM on the demonstrations (one step per dataset and candidate `K`).
    Gmm,
    /// The GP experts (one step per expert).
    Experts,
    /// GRBCM's communication expert and the augmented experts (one step each).
    Communication,
}

/// One progress report of [`Library::train_with_progress`]: `done` of `total` steps of `stage`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct TrainProgress {
    /// The stage.
    pub stage: TrainStage,
    /// Steps finished (1..=total).
    pub done: usize,
    /// Steps of the stage.
    pub total: usize,
}

/// Counts finished steps of one stage and reports each.
struct Ticker<'a> {
    f: &'a (dyn Fn(TrainProgress) + Sync),
    stage: TrainStage,
    total: usize,
    done: std::sync::atomic::AtomicUsize,
}

impl<'a> Ticker<'a> {
    fn new(f: &'a (dyn Fn(TrainProgress) + Sync), stage: TrainStage, total: usize) -> Self {
        Self {
            f,
            stage,
            total,
            done: std::sync::atomic::AtomicUsize::new(0),
        }
    }

    fn tick(&self) {
        let done = self.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        (self.f)(TrainProgress {
            stage: self.stage,
            done,
            total: self.total,
        });
    }
}

/// The communication expert of GRBCM and the experts augmented with its data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Communication {
    /// GP on the communication subset `D_c`.
    pub gp: Expert,
    /// Per dataset, a GP on `D_k ∪ D_c`.
    pub augmented: Vec<Expert>,
    /// `D_c` as (dataset, demo).
    pub members: Vec<(usize, usize)>,
    /// Scaled task parameters of `D_c` (rows).
    #[serde(with = "mp_gmm::serde_matrix::one")]
    pub x: DMatrix<f64>,
    /// Standardised Θ of `D_c` (rows).
    #[serde(with = "mp_gmm::serde_matrix::one")]
    pub y: DMatrix<f64>,
}

/// A trained library of movement primitives: one GP expert per dataset mapping task parameters
/// `Q` to the standardised GMM parameters Θ (Sect. 4.1), fused by a committee (Sect. 4.2).
///
/// ```
/// use mp_framework::{Dataset, Demonstration, FusionRule, Library, LibraryParams, PredictOptions};
/// use nalgebra::DMatrix;
/// // Demonstrations [t, x, y] reaching the goal (q, 1): two datasets, q in [0, 0.3] and [0.6, 0.9].
/// let demo = |q: f64| {
///     let s = DMatrix::from_fn(30, 3, |i, c| {
///         let t = i as f64 / 29.0;
///         [t, q * t, t * t + 0.02 * (9.0 * t).sin()][c]
///     });
///     Demonstration::new(s, vec![q])
/// };
/// let sets: Vec<Dataset> = [0.0, 0.6]
///     .iter()
///     .map(|&a| Dataset::new((0..4).map(|i| demo(a + 0.1 * i as f64)).collect()))
///     .collect();
/// let lib = Library::train(&LibraryParams::new(3), &sets)?;
/// let pred = lib.predict(&[0.45], &PredictOptions::new(FusionRule::Bcm))?;
/// let end = pred.trajectory.mean.row(pred.trajectory.mean.nrows() - 1);
/// assert!((end[0] - 0.45).abs() < 0.1, "x at the end: {}", end[0]);
/// assert_eq!(pred.experts.len(), 2);
/// assert_eq!(pred.fusion.n_fallback(), 0);
/// # Ok::<(), mp_framework::FrameworkError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LibraryData", into = "LibraryData")]
pub struct Library {
    pub(crate) params: LibraryParams,
    pub(crate) dims: Dims,
    pub(crate) codec: ThetaCodec,
    pub(crate) standardisation: Standardisation,
    /// Scaling of the task parameters ([`TaskScaling`](crate::TaskScaling); identity for `Raw`), frozen.
    pub(crate) task_scaler: Standardisation,
    /// Where each component is written into Θ.
    pub(crate) frames: FrameAssignment,
    pub(crate) time_range: (f64, f64),
    /// The shared time windows ([`TimePartition::Shared`]): a mixture over time, frozen.
    pub(crate) partition: Option<Gmm>,
    pub(crate) experts: Vec<Expert>,
    /// Length-scale bounds per (scaled) task dimension, resolved once at the first training
    /// ([`LengthScaleBounds`](crate::LengthScaleBounds)) and reused for every later fit.
    pub(crate) length_scale_bounds: Vec<(f64, f64)>,
    /// σ_f² of the experts (standardised units; per-entry fits: the mean over entries).
    pub(crate) prior_variance: f64,
    /// The shared hyperparameters ([`HyperMode::Shared`](crate::HyperMode::Shared)), reused for
    /// added datasets.
    pub(crate) shared: Option<SharedHyper>,
    pub(crate) communication: Option<Communication>,
    pub(crate) report: TrainReport,
    /// The library-wide linear trend of the standardised Θ in the scaled task
    /// ([`crate::trend::LibraryTrend`]); the experts model what it leaves.
    pub(crate) trend: Option<crate::trend::LibraryTrend>,
    /// The duration model of [`TimeAxis::Phase`](crate::TimeAxis::Phase).
    pub(crate) timing: Option<crate::trend::Timing>,
    /// The path residual's basis ([`LibraryParams::path_residual`]), frozen.
    pub(crate) residual: Option<ResidualBasis>,
    /// The task-frame offset blended over the movement ([`LibraryParams::task_blend`]), frozen.
    pub(crate) blend: Option<TaskBlend>,
    /// The orientation's encoding, if the demonstrations have orientations (issue 21): `dims`
    /// then counts its three tangent columns after the positions.
    pub(crate) orientation: Option<OrientationCodec>,
}

/// The stored form of a [`Library`]; decoding goes through [`Library::validate`], so an edited
/// or crafted model file cannot produce an inconsistent library.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct LibraryData {
    params: LibraryParams,
    dims: Dims,
    codec: ThetaCodec,
    standardisation: Standardisation,
    task_scaler: Standardisation,
    frames: FrameAssignment,
    time_range: (f64, f64),
    partition: Option<Gmm>,
    experts: Vec<Expert>,
    length_scale_bounds: Vec<(f64, f64)>,
    prior_variance: f64,
    shared: Option<SharedHyper>,
    communication: Option<Communication>,
    report: TrainReport,
    /// Absent in a hand-written JSON library: no trend.
    #[serde(default)]
    trend: Option<crate::trend::LibraryTrend>,
    /// Absent in a hand-written JSON library: given time.
    #[serde(default)]
    timing: Option<crate::trend::Timing>,
    /// Absent in a hand-written JSON library: no path residual.
    #[serde(default)]
    residual: Option<ResidualBasis>,
    /// Absent in a hand-written JSON library: no task blend.
    #[serde(default)]
    blend: Option<TaskBlend>,
    /// Absent in a hand-written JSON library: no orientation.
    #[serde(default)]
    orientation: Option<OrientationCodec>,
}

impl TryFrom<LibraryData> for Library {
    type Error = FrameworkError;
    fn try_from(d: LibraryData) -> Result<Self> {
        let lib = Library {
            params: d.params,
            dims: d.dims,
            codec: d.codec,
            standardisation: d.standardisation,
            task_scaler: d.task_scaler,
            frames: d.frames,
            time_range: d.time_range,
            partition: d.partition,
            experts: d.experts,
            length_scale_bounds: d.length_scale_bounds,
            prior_variance: d.prior_variance,
            shared: d.shared,
            communication: d.communication,
            report: d.report,
            trend: d.trend,
            timing: d.timing,
            residual: d.residual,
            blend: d.blend,
            orientation: d.orientation,
        };
        lib.validate()?;
        Ok(lib)
    }
}

impl From<Library> for LibraryData {
    fn from(l: Library) -> Self {
        LibraryData {
            params: l.params,
            dims: l.dims,
            codec: l.codec,
            standardisation: l.standardisation,
            task_scaler: l.task_scaler,
            frames: l.frames,
            time_range: l.time_range,
            partition: l.partition,
            experts: l.experts,
            length_scale_bounds: l.length_scale_bounds,
            prior_variance: l.prior_variance,
            shared: l.shared,
            communication: l.communication,
            report: l.report,
            trend: l.trend,
            timing: l.timing,
            residual: l.residual,
            blend: l.blend,
            orientation: l.orientation,
        }
    }
}

/// GMMs of one dataset's demonstrations (base frame, components sorted by time).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Fitted {
    pub gmms: Vec<Gmm>,
    pub iters: Vec<usize>,
    pub converged: Vec<bool>,
}

impl Library {
    /// Trains a library on `datasets` (each ≥ 2 demonstrations).
    ///
    /// 1. Every demonstration gets a `K`-component GMM by EM with time-based initialisation
    ///    (equal time bins, deterministic), components sorted by time mean (mp-gmm), so that
    ///    component `k` is the same phase in every demonstration of the library. With
    ///    [`LibraryParams::select_k`], `K` is the one with the smallest BIC of EM's mixtures
    ///    summed over all demonstrations ([`TrainReport::k_selection`]). With
    ///    [`TimePartition::Shared`] the time windows are then averaged over the library and
    ///    every mixture re-estimated on them ([`LibraryParams::time_partition`]); then each
    ///    mixture is refitted to its demonstration's path ([`LibraryParams::gmr_refit`]).
    /// 2. Each component is expressed in its frame ([`FramePolicy`], [`FrameAssignment`]), the
    ///    GMM encoded as Θ ([`ThetaCodec`]); Θ is standardised with one mean and scale over
    ///    all demonstrations ([`Standardisation`], frozen afterwards); the task parameters are
    ///    scaled ([`TaskScaling`](crate::TaskScaling), frozen).
    /// 3. One expert per dataset maps `Q → Θ` ([`GpStructure`](crate::GpStructure),
    ///    [`HyperMode`](crate::HyperMode), [`MeanFunction`](crate::MeanFunction)); experts are
    ///    fitted in parallel with rayon and are identical for any thread count (each fit is
    ///    independent and seeded). The length scales are bounded per task dimension by
    ///    [`GpSettings::length_scale_policy`](crate::GpSettings::length_scale_policy), resolved
    ///    here once from the scaled task parameters of all datasets
    ///    ([`Library::length_scale_bounds`]).
    /// 4. With [`LibraryParams::communication`], a communication expert on a seeded random
    ///    subset of all demonstrations and one augmented expert per dataset (`D_k ∪ D_c`).
    ///
    /// # Errors
    /// [`FrameworkError::EmptyLibrary`], [`FrameworkError::TooFewDemos`],
    /// [`FrameworkError::DimMismatch`], [`FrameworkError::DemoTooSmall`],
    /// [`FrameworkError::NonFinite`], [`FrameworkError::InvalidParam`],
    /// [`FrameworkError::InvalidFrame`], [`FrameworkError::NotUnitOrientation`],
    /// [`FrameworkError::Gmm`], [`FrameworkError::Gp`].
    pub fn train(params: &LibraryParams, datasets: &[Dataset]) -> Result<Library> {
        Self::train_with_progress(params, datasets, &|_| {})
    }

    /// [`Library::train`], calling `progress` after every step ([`TrainProgress`]: each
    /// dataset's EM, each expert, each communication/augmented expert). Steps finish on rayon's
    /// threads, so calls may come from any thread and `done` counts in completion order; the
    /// library is identical to [`Library::train`]'s.
    ///
    /// # Errors
    /// As [`Library::train`].
    pub fn train_with_progress(
        params: &LibraryParams,
        datasets: &[Dataset],
        progress: &(dyn Fn(TrainProgress) + Sync),
    ) -> Result<Library> {
        params.validate()?;
        if datasets.is_empty() {
            return Err(FrameworkError::EmptyLibrary);
        }
        crate::staged::in_pool(params.n_threads, || {
            // The stages of a distributed training (crate::staged), with one shard.
            let mut shard = ShardTraining::load(params, datasets.to_vec(), 0, None)?;
            let mut plan = TrainPlan::with_prior(params, false);
            let n_k = params
                .select_k
                .map_or(1, |(lo, hi)| hi.saturating_sub(lo) + 1);
            let gmm_ticks = Ticker::new(progress, TrainStage::Gmm, n_k * datasets.len());
            loop {
                match plan.step(&[shard.summary()?])? {
                    PlanStep::Apply(d) => shard = shard.advance(&d, &|| gmm_ticks.tick())?,
                    PlanStep::Finish(template) => {
                        let expert_ticks =
                            Ticker::new(progress, TrainStage::Experts, datasets.len());
                        let comm_ticks = template.has_communication().then(|| {
                            let t = Ticker::new(
                                progress,
                                TrainStage::Communication,
                                datasets.len() + 1,
                            );
                            t.tick();
                            t
                        });
                        return shard.fit_experts(&template, &|| expert_ticks.tick(), &|| {
                            if let Some(t) = &comm_ticks {
                                t.tick();
                            }
                        });
                    }
                }
            }
        })
    }

    /// Adds one dataset as a new expert without retraining the others.
    ///
    /// Everything library-wide is *frozen* at the first training and reused: `K`, the frame
    /// assignment, the Θ standardisation (so the shared prior stays valid for all experts), the
    /// task scaling, the length-scale bounds and the retrieval time range. In
    /// [`HyperMode::Shared`](crate::HyperMode::Shared) the new expert reuses the shared
    /// hyperparameters (no refit); in per-expert mode it fits its own. With a communication
    /// expert, the new dataset gets its augmented expert (`D_new ∪ D_c`); `D_c` itself is
    /// unchanged. Returns the new expert's index.
    ///
    /// # Errors
    /// As [`Library::train`] for the one dataset (dimensions must match the library's).
    pub fn add_dataset(&mut self, dataset: &Dataset) -> Result<usize> {
        self.add_dataset_seeded(dataset, self.experts.len())
    }

    /// [`Library::add_dataset`] with the expert seeded as expert `seed_index` (`seed +
    /// seed_index`: its index in the whole library when this one is a shard).
    pub(crate) fn add_dataset_seeded(
        &mut self,
        dataset: &Dataset,
        seed_index: usize,
    ) -> Result<usize> {
        let k = self.experts.len();
        let mut dims = Some(self.dims());
        validate_dataset(k, dataset, &mut dims, self.params.n_components)?;
        let has = crate::data::orientation_presence(std::slice::from_ref(dataset), k)?;
        if has != self.orientation.is_some() {
            return Err(FrameworkError::Orientation {
                dataset: k,
                demo: 0,
                reason: if has {
                    "has orientations, the library was trained without".into()
                } else {
                    "has no orientations, the library was trained with them".into()
                },
            });
        }
        let augmented = match &self.orientation {
            Some(c) => Some(crate::orientation::augment_dataset(
                c,
                self.params.task_frame.as_ref(),
                dataset,
                k,
            )?),
            None => None,
        };
        let dataset = augmented.as_ref().unwrap_or(dataset);
        // On phase like the library (the timing model stays frozen).
        let phased = match self.timing {
            Some(_) => Some(phase_dataset(dataset)?.0),
            None => None,
        };
        let dataset = phased.as_ref().unwrap_or(dataset);
        let blended = match (&self.blend, &self.params.task_frame) {
            (Some(b), Some(map)) => Some(b.remove(dataset, map, self.dims.n_outputs())?),
            _ => None,
        };
        let dataset = blended.as_ref().unwrap_or(dataset);
        check_explicit_frames(std::slice::from_ref(dataset), self.dims.n_outputs())?;
        let mut fitted = fit_dataset(&self.params, self.params.n_components, k, dataset)?;
        finish_dataset(
            &self.params,
            self.partition.as_ref(),
            k,
            dataset,
            &mut fitted,
        )?;
        let tasks: Vec<&[f64]> = dataset.demos.iter().map(|d| d.task.as_slice()).collect();
        let task_frames = task_frames(&self.params, &tasks, self.dims.n_outputs())?;
        let thetas = fitted
            .gmms
            .iter()
            .zip(&dataset.demos)
            .enumerate()
            .map(|(i, (g, demo))| {
                let tf = task_frames.as_ref().map(|t| &t[i]);
                let path = self.residual.as_ref().map(|r| (r, &demo.samples));
                encode_demo(&self.frames, &self.codec, g, tf, self.end_time(), path)
            })
            .collect::<Result<Vec<_>>>()?;
        let x = task_matrix(
            &self.task_scaler,
            dataset.demos.iter().map(|d| d.task.as_slice()),
        );
        let mut y = theta_matrix(&self.standardisation, &thetas);
        if let Some(t) = &self.trend {
            t.subtract(&x, &mut y);
        }
        let gp = self.fit_expert(seed_index, &x, &y)?;
        let augmented = match &self.communication {
            Some(c) => Some(self.fit_expert(seed_index, &vstack(&x, &c.x), &vstack(&y, &c.y))?),
            None => None,
        };
        self.report.gmm_iters.push(fitted.iters.clone());
        self.report.gmm_not_converged.extend(
            fitted
                .converged
                .iter()
                .enumerate()
                .filter(|(_, c)| !**c)
                .map(|(j, _)| (k, j)),
        );
        self.report
            .log_marginal_likelihood
            .push(gp.log_marginal_likelihood());
        self.report.gp_jitter.push(gp.jitter());
        self.experts.push(gp);
        if let (Some(c), Some(a)) = (self.communication.as_mut(), augmented) {
            c.augmented.push(a);
        }
        self.report.at_bound = self.bound_counts();
        Ok(k)
    }

    /// Counts the fitted hyperparameters on a bound ([`BoundCounts`]; also in
    /// [`TrainReport::at_bound`]).
    pub fn bound_counts(&self) -> BoundCounts {
        let on = |v: f64, b: f64| (v.ln() - b.ln()).abs() <= BOUND_TOLERANCE;
        let noise_floor = self.params.gp.noise_bounds.0;
        let hyps: Vec<&mp_gp::Hyperparameters> = match &self.shared {
            Some(SharedHyper::Joint(h)) => vec![h],
            Some(SharedHyper::PerEntry(hs)) => hs.iter().collect(),
            None => self
                .experts
                .iter()
                .flat_map(|e| e.hyperparameters())
                .collect(),
        };
        let mut c = BoundCounts::default();
        for h in hyps {
            for (l, &(lo, hi)) in h.length_scales.iter().zip(&self.length_scale_bounds) {
                c.n_length_scales += 1;
                if on(*l, lo) || on(*l, hi) {
                    c.n_length_scales_at_bound += 1;
                }
            }
            c.n_noise += 1;
            if on(h.noise_variance, noise_floor) || h.noise_variance < noise_floor {
                c.n_noise_at_floor += 1;
            }
        }
        c
    }

    /// Fits one expert with the library's policy (shared hyperparameters are kept fixed).
    fn fit_expert(&self, expert: usize, x: &DMatrix<f64>, y: &DMatrix<f64>) -> Result<Expert> {
        Fitter {
            params: &self.params,
            bounds: &self.length_scale_bounds,
        }
        .fit_one(self.shared.as_ref(), expert, x, y)
    }

    /// Checks every cross-field invariant (run when a library is decoded from a file).
    ///
    /// # Errors
    /// [`FrameworkError::Inconsistent`] naming the first mismatch.
    pub fn validate(&self) -> Result<()> {
        let bad = |reason: String| Err(FrameworkError::Inconsistent { reason });
        let (d, q, p) = (self.dims.dim, self.dims.task_dim, self.theta_len());
        if d < 2 || q == 0 {
            return bad(format!("dimensions {d} columns, {q} task parameters"));
        }
        if self.codec.dim != d || self.codec.n_components != self.params.n_components {
            return bad(format!(
                "Θ codec for K = {}, D = {}; library K = {}, D = {d}",
                self.codec.n_components, self.codec.dim, self.params.n_components
            ));
        }
        if self.codec.n_components == 0 || p == 0 {
            return bad("Θ is empty".into());
        }
        if let Some(o) = &self.orientation {
            o.check()?;
            if d < 2 + o.n_dims() {
                return bad(format!(
                    "an orientation codec with {d} sample columns (time, positions and 3 tangent columns needed)"
                ));
            }
        }
        match &self.residual {
            None if self.params.path_residual != 0 => {
                return bad(format!(
                    "path_residual = {} but no residual basis",
                    self.params.path_residual
                ));
            }
            None => {}
            Some(r) => {
                if r.n_basis != self.params.path_residual {
                    return bad(format!(
                        "residual basis of {} RBFs, path_residual = {}",
                        r.n_basis, self.params.path_residual
                    ));
                }
                r.check(self.dims.n_outputs())?;
            }
        }
        if let Some(b) = &self.blend {
            if self.params.task_frame.is_none() || !self.params.task_blend {
                return bad("a task blend without a task frame or task_blend".into());
            }
            b.check()?;
        }
        self.standardisation.check(p, "Θ standardisation")?;
        self.task_scaler.check(q, "task scaling")?;
        if let Some(t) = &self.timing
            && (t.log_duration.coef.shape() != (q + 1, 1)
                || !t.t0.is_finite()
                || t.log_duration.coef.iter().any(|v| !v.is_finite())
                || !(t.duration_range.0 > 0.0
                    && t.duration_range.0 <= t.duration_range.1
                    && t.duration_range.1.is_finite()))
        {
            return bad("timing model (phase time axis)".into());
        }
        if let Some(t) = &self.trend
            && (t.coef.shape() != (q + 1, p) || t.coef.iter().any(|v| !v.is_finite()))
        {
            return bad(format!(
                "trend of shape {:?} for {q} task parameters and {p} Θ entries, or not finite",
                t.coef.shape()
            ));
        }
        if self.length_scale_bounds.len() != q
            || self
                .length_scale_bounds
                .iter()
                .any(|&(lo, hi)| !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi >= lo))
        {
            return bad("length-scale bounds".into());
        }
        if self.frames.per_component.len() != self.codec.n_components {
            return bad(format!(
                "{} frame choices for K = {}",
                self.frames.per_component.len(),
                self.codec.n_components
            ));
        }
        for f in &self.frames.constant_frames {
            f.validate(self.dims.n_outputs())
                .or_else(|e| bad(format!("constant frame: {e}")))?;
        }
        for c in self.frames.per_component.iter().chain(&self.frames.product) {
            match c {
                FrameChoice::Task if self.params.task_frame.is_none() => {
                    return bad("a component in the task frame, but no task-frame map".into());
                }
                FrameChoice::Constant(i) if *i >= self.frames.constant_frames.len() => {
                    return bad(format!("constant frame {i} does not exist"));
                }
                _ => {}
            }
        }
        if let Some(map) = &self.params.task_frame {
            map.validate(q, self.dims.n_outputs())
                .or_else(|e| bad(format!("task-frame map: {e}")))?;
        }
        if !(self.time_range.0.is_finite() && self.time_range.1 >= self.time_range.0) {
            return bad("time range".into());
        }
        match (self.params.time_partition, &self.partition) {
            (TimePartition::PerDemo, None) => {}
            (TimePartition::Shared, Some(p))
                if p.dim() == 1 && p.n_components() == self.codec.n_components => {}
            (policy, p) => {
                return bad(format!(
                    "time partition {policy:?} with {} stored windows",
                    p.as_ref().map_or(0, Gmm::n_components)
                ));
            }
        }
        if !(self.prior_variance.is_finite() && self.prior_variance > 0.0) {
            return bad("prior variance".into());
        }
        if self.experts.is_empty() {
            return bad("no experts".into());
        }
        for (k, e) in self.experts.iter().enumerate() {
            e.check(p, q)
                .or_else(|err| bad(format!("expert {k}: {err}")))?;
        }
        if let Some(c) = &self.communication {
            if c.augmented.len() != self.experts.len() {
                return bad(format!(
                    "{} augmented experts for {} experts",
                    c.augmented.len(),
                    self.experts.len()
                ));
            }
            c.gp.check(p, q)
                .or_else(|err| bad(format!("communication expert: {err}")))?;
            for (k, e) in c.augmented.iter().enumerate() {
                e.check(p, q)
                    .or_else(|err| bad(format!("augmented expert {k}: {err}")))?;
            }
        }
        if let Some(SharedHyper::PerEntry(h)) = &self.shared
            && h.len() != p
        {
            return bad(format!(
                "{} shared hyperparameter sets for {p} Θ entries",
                h.len()
            ));
        }
        Ok(())
    }

    /// Length of (standardised) Θ: the codec's length times the number of frame blocks, plus
    /// the path residual's weights ([`ResidualBasis`]).
    pub fn theta_len(&self) -> usize {
        self.mixture_len() + self.residual.as_ref().map_or(0, ResidualBasis::len)
    }

    /// Θ entries of the mixture (the codec's length times the number of frame blocks); the
    /// path residual's weights follow.
    pub fn mixture_len(&self) -> usize {
        self.codec.len() * self.frames.n_blocks()
    }

    /// The path residual's basis, if Θ has one ([`LibraryParams::path_residual`]).
    pub fn residual(&self) -> Option<&ResidualBasis> {
        self.residual.as_ref()
    }

    /// The task offset blended over the movement, if the library has one
    /// ([`LibraryParams::task_blend`]).
    pub fn blend(&self) -> Option<&TaskBlend> {
        self.blend.as_ref()
    }

    /// Number of experts `M` (datasets).
    pub fn n_experts(&self) -> usize {
        self.experts.len()
    }

    /// The parameters it was trained with.
    pub fn params(&self) -> &LibraryParams {
        &self.params
    }

    /// Shapes of the demonstrations: sample columns `[t, positions…]` (without the
    /// orientation, which [`Library::orientation`] describes) and the task length.
    pub fn dims(&self) -> Dims {
        let mut d = self.dims;
        if let Some(o) = &self.orientation {
            d.dim -= o.n_dims();
        }
        d
    }

    /// The orientation's encoding, if the library learned orientations (issue 21).
    pub fn orientation(&self) -> Option<&OrientationCodec> {
        self.orientation.as_ref()
    }

    /// The Θ codec.
    pub fn codec(&self) -> &ThetaCodec {
        &self.codec
    }

    /// The library-wide trend of the standardised Θ in the scaled task ([`Trend`](crate::Trend)),
    /// if it has one.
    pub fn trend(&self) -> Option<&crate::trend::LibraryTrend> {
        self.trend.as_ref()
    }

    /// The duration model of [`TimeAxis::Phase`](crate::TimeAxis::Phase), if the library is on
    /// phase.
    pub fn timing(&self) -> Option<&crate::trend::Timing> {
        self.timing.as_ref()
    }

    /// The frozen library-wide Θ standardisation.
    pub fn standardisation(&self) -> &Standardisation {
        &self.standardisation
    }

    /// Expert `k` (`None` if `k >= n_experts()`).
    pub fn expert(&self, k: usize) -> Option<&Expert> {
        self.experts.get(k)
    }

    /// All experts, in dataset order.
    pub fn experts(&self) -> &[Expert] {
        &self.experts
    }

    /// Where each component is written into Θ (chosen at the first training).
    pub fn frames(&self) -> &FrameAssignment {
        &self.frames
    }

    /// The frozen scaling of the task parameters (identity for [`TaskScaling::Raw`](crate::TaskScaling::Raw)).
    pub fn task_scaling(&self) -> &Standardisation {
        &self.task_scaler
    }

    /// The length-scale bounds `(lower, upper)` per task dimension that every expert was fitted
    /// under ([`LengthScaleBounds`](crate::LengthScaleBounds)); resolved from the task
    /// parameters of the first training and kept for [`Library::add_dataset`].
    pub fn length_scale_bounds(&self) -> &[(f64, f64)] {
        &self.length_scale_bounds
    }

    /// The experts' σ_f² in standardised units: the common prior variance σ_**² for
    /// [`GpStructure::Joint`](crate::GpStructure::Joint); the mean over Θ entries for per-entry
    /// GPs (each entry has its own, common to all experts; with a linear basis the prior at a
    /// query adds the basis term, see [`ExpertPrediction`](crate::ExpertPrediction)).
    pub fn prior_variance(&self) -> f64 {
        self.prior_variance
    }

    /// Time range `[t_min, t_max]` of the training demonstrations (default retrieval grid).
    ///
    /// On [`TimeAxis::Phase`](crate::TimeAxis::Phase) this is the phase range `[0, 1]`; a
    /// prediction reports absolute times `t₀ + s D̂` ([`Library::timing`]).
    pub fn time_range(&self) -> (f64, f64) {
        self.time_range
    }

    /// The time `T` at which Θ stores the retrieved end point instead of the last component's
    /// mean ([`ThetaEnd::EndPoint`]), or `None`.
    pub fn end_time(&self) -> Option<f64> {
        end_time(&self.params, &self.frames, self.time_range)
    }

    /// Whether GRBCM can run (a communication expert was trained).
    pub fn has_communication(&self) -> bool {
        self.communication.is_some()
    }

    /// What training did.
    pub fn report(&self) -> &TrainReport {
        &self.report
    }
}

/// Runs `f` in a pool of `n_threads` (0: the current/global pool).
/// EM for every demonstration of dataset `index` with `k` components (time-bin
/// initialisation), components sorted by time mean: EM's maximum-likelihood mixtures, before
/// [`finish_dataset`].
pub(crate) fn fit_dataset(
    params: &LibraryParams,
    k: usize,
    index: usize,
    dataset: &Dataset,
) -> Result<Fitted> {
    let gmm_params = GmmParams::new(k)
        .init(Init::TimeBins { dim: 0 })
        .reg_covar(params.gmm_reg_covar)
        .max_iter(params.gmm_max_iter)
        .tol(params.gmm_tol);
    let n = dataset.demos.len();
    let mut out = Fitted {
        gmms: Vec::with_capacity(n),
        iters: Vec::with_capacity(n),
        converged: Vec::with_capacity(n),
    };
    for (demo, d) in dataset.demos.iter().enumerate() {
        let err = |source| FrameworkError::Gmm {
            dataset: index,
            demo,
            source,
        };
        let (mut gmm, report) = gmm_params.fit(&d.samples).map_err(err)?.into_parts();
        gmm.sort_components_by(0).map_err(err)?;
        out.gmms.push(gmm);
        out.iters.push(report.n_iter);
        out.converged.push(report.converged);
    }
    Ok(out)
}

/// The library's shared time windows ([`TimePartition::Shared`]): the mean of EM's time
/// marginals over all demonstrations, component by component.
pub(crate) fn shared_partition(params: &LibraryParams, all: &[&Gmm]) -> Result<Option<Gmm>> {
    if params.time_partition == TimePartition::PerDemo {
        return Ok(None);
    }
    Gmm::mean_marginal(all, &[0])
        .map(Some)
        .map_err(|source| FrameworkError::Gmm {
            dataset: 0,
            demo: 0,
            source,
        })
}

/// Turns EM's mixtures of dataset `index` into the ones Θ encodes: re-estimated on the shared
/// time windows, if any ([`Gmm::on_partition`]), then refitted ([`GmrRefit`]).
pub(crate) fn finish_dataset(
    params: &LibraryParams,
    partition: Option<&Gmm>,
    index: usize,
    dataset: &Dataset,
    fitted: &mut Fitted,
) -> Result<()> {
    for (demo, (g, d)) in fitted.gmms.iter_mut().zip(&dataset.demos).enumerate() {
        let err = |source| FrameworkError::Gmm {
            dataset: index,
            demo,
            source,
        };
        if let Some(p) = partition {
            *g = Gmm::on_partition(p, &d.samples, &[0], params.gmm_reg_covar).map_err(err)?;
        }
        *g = refit(params.gmr_refit, g.clone(), &d.samples).map_err(err)?;
    }
    Ok(())
}

/// `gmm` with its regression terms refitted to its demonstration as `how` says
/// ([`GmrRefit`]).
fn refit(how: GmrRefit, gmm: Gmm, samples: &DMatrix<f64>) -> mp_gmm::Result<Gmm> {
    let t = samples.column(0);
    let (first, last) = (t.imin(), t.imax());
    let (anchors, terms): (&[usize], _) = match how {
        GmrRefit::None => return Ok(gmm),
        GmrRefit::LeastSquares => (&[], RefitTerms::MeansAndSlopes),
        GmrRefit::AnchorEnd => (&[last], RefitTerms::MeansAndSlopes),
        GmrRefit::AnchorEndMeansOnly => (&[last], RefitTerms::Means),
        GmrRefit::AnchorBothEnds => (&[first, last], RefitTerms::MeansAndSlopes),
    };
    gmm.gmr(&[0])?.refit(samples, anchors, terms)
}

/// EM for every dataset (`first`: the index in the library of the first), in parallel.
pub(crate) fn fit_gmms(
    params: &LibraryParams,
    k: usize,
    first: usize,
    datasets: &[Dataset],
    tick: &(dyn Fn() + Sync),
) -> Result<Vec<Fitted>> {
    datasets
        .par_iter()
        .enumerate()
        .map(|(i, d)| {
            let f = fit_dataset(params, k, first + i, d);
            tick();
            f
        })
        .collect()
}

/// Mean σ_f² over an expert's GPs.
pub(crate) fn mean_signal(e: &Expert) -> f64 {
    let h = e.hyperparameters();
    h.iter().map(|h| h.signal_variance).sum::<f64>() / h.len().max(1) as f64
}

/// Explicit frames: same count in every demonstration, valid rigid frames.
pub(crate) fn check_explicit_frames(datasets: &[Dataset], n_out: usize) -> Result<()> {
    let n = datasets
        .first()
        .and_then(|d| d.demos.first())
        .map_or(0, |d| d.frames.len());
    for d in datasets.iter().flat_map(|d| &d.demos) {
        if d.frames.len() != n {
            return Err(FrameworkError::InvalidFrame {
                reason: format!(
                    "{} explicit frames in one demonstration, {n} in the first",
                    d.frames.len()
                ),
            });
        }
        for f in &d.frames {
            f.validate(n_out)?;
        }
    }
    Ok(())
}

/// The task frame of every demonstration (in `demos` order), if the library uses frames.
pub(crate) fn task_frames(
    params: &LibraryParams,
    tasks: &[&[f64]],
    n_out: usize,
) -> Result<Option<Vec<Frame>>> {
    match (&params.task_frame, params.frames) {
        (Some(map), FramePolicy::PerComponent | FramePolicy::Product) => tasks
            .iter()
            .map(|q| map.frame(q, n_out))
            .collect::<Result<Vec<_>>>()
            .map(Some),
        _ => Ok(None),
    }
}

/// Chooses each component's frame: the candidate in which its local mean varies least.
/// Chooses each component's frame from every demonstration's mixture (`gmms`, `K`
/// components) and explicit frames, in library order.
pub(crate) fn assign_frames(
    params: &LibraryParams,
    k: usize,
    gmms: &[&Gmm],
    explicit: &[&[Frame]],
    task: Option<&[Frame]>,
    n_out: usize,
) -> FrameAssignment {
    if params.frames == FramePolicy::Global {
        return FrameAssignment::base(k);
    }
    // Constant explicit frames.
    let n_explicit = explicit.first().map_or(0, |f| f.len());
    let constant_frames: Vec<Frame> = (0..n_explicit)
        .filter(|&j| {
            explicit
                .iter()
                .all(|f| f[j].approx_eq(&explicit[0][j], 1e-9))
        })
        .map(|j| explicit[0][j].clone())
        .collect();
    let mut fa = FrameAssignment {
        constant_frames,
        per_component: Vec::with_capacity(k),
        spread: Vec::with_capacity(k),
        product: Vec::new(),
    };
    let candidates = fa.candidates(task.is_some());
    for c in 0..k {
        let spreads: Vec<f64> = candidates
            .iter()
            .map(|&choice| {
                let locals: Vec<Vec<f64>> = gmms
                    .iter()
                    .enumerate()
                    .map(|(i, g)| {
                        let x = &g.components()[c].mean().as_slice()[1..];
                        match fa.resolve(choice, task.map(|t| &t[i])) {
                            None => x.to_vec(),
                            Some(f) => f.to_local(x),
                        }
                    })
                    .collect();
                spread(&locals, n_out)
            })
            .collect();
        let best =
            spreads.iter().enumerate().fold(
                0,
                |b, (i, v)| if *v < spreads[b] * (1.0 - 1e-9) { i } else { b },
            );
        fa.per_component.push(candidates[best]);
        fa.spread.push(spreads);
    }
    if params.frames == FramePolicy::Product && candidates.len() > 1 {
        fa.per_component = vec![FrameChoice::Base; k];
        fa.product = candidates;
    }
    fa
}

/// Θ of one demonstration: its GMM in each block's frame(s), encoded and concatenated; with
/// `end` ([`ThetaEnd::EndPoint`]), the last component's output mean replaced by the
/// retrieved end point at time `end`; with `path` (the residual basis and the demonstration's
/// samples), the path residual's weights appended, in the task frame's axes where Θ uses it.
pub(crate) fn encode_demo(
    fa: &FrameAssignment,
    codec: &ThetaCodec,
    gmm: &Gmm,
    task: Option<&Frame>,
    end: Option<f64>,
    path: Option<(&ResidualBasis, &DMatrix<f64>)>,
) -> Result<Vec<f64>> {
    let mut theta = encode_mixture(fa, codec, gmm, task, end)?;
    if let Some((r, samples)) = path {
        theta.extend(r.encode(samples, gmm, task.filter(|_| fa.uses_task()))?);
    }
    Ok(theta)
}

/// The mixture part of [`encode_demo`].
fn encode_mixture(
    fa: &FrameAssignment,
    codec: &ThetaCodec,
    gmm: &Gmm,
    task: Option<&Frame>,
    end: Option<f64>,
) -> Result<Vec<f64>> {
    if fa.product.is_empty() {
        let gmm = match end {
            Some(t) => end_to_theta(gmm, t)?,
            None => gmm.clone(),
        };
        return codec.encode(&localise(fa, &gmm, task)?);
    }
    let mut theta = Vec::with_capacity(codec.len() * fa.product.len());
    for &choice in &fa.product {
        let one = FrameAssignment {
            per_component: vec![choice; gmm.n_components()],
            product: Vec::new(),
            ..fa.clone()
        };
        theta.extend(codec.encode(&localise(&one, gmm, task)?)?);
    }
    Ok(theta)
}

/// Responsibility floor of the last component when decoding its mean from the end point.
const END_H_FLOOR: f64 = 0.5;

/// The time at which Θ stores the end point, if it does ([`ThetaEnd::EndPoint`], not with the
/// product of frames): the library's last time.
pub(crate) fn end_time(
    params: &LibraryParams,
    fa: &FrameAssignment,
    time_range: (f64, f64),
) -> Option<f64> {
    (params.theta_end == ThetaEnd::EndPoint && fa.product.is_empty()).then_some(time_range.1)
}

/// `gmm` (base frame) with the last component's output mean replaced by the value `e` that
/// [`end_from_theta`] maps back to it: the retrieved end point `x̂(t)` when `h_K(t)` is above
/// the floor, `(x̂(t) + (h̃ − h) μ_K) / (1 + h̃ − h)` with `h̃ = max(h, floor)` otherwise
/// (so the round trip is exact either way).
pub(crate) fn end_to_theta(gmm: &Gmm, t: f64) -> Result<Gmm> {
    let p = gmm.gmr(&[0]).and_then(|g| g.predict(&[t]));
    let p = p.map_err(FrameworkError::Decode)?;
    let last = gmm.n_components() - 1;
    let h = p.h[last];
    let hf = h.max(END_H_FLOOR);
    let mu = gmm.components()[last].mean();
    let e = DVector::from_fn(p.mean.len(), |j, _| {
        (p.mean[j] + (hf - h) * mu[j + 1]) / (1.0 + hf - h)
    });
    with_last_output_mean(gmm, &e)
}

/// The inverse of [`end_to_theta`]: `gmm` (base frame) whose last component's output "mean"
/// is the stored end point `e`, with the mean that makes GMR retrieve `e` at `t`
/// (`μ_K = e + (e − x̂_e(t)) / h̃`, `x̂_e` the retrieval with `e` in place of the mean).
pub(crate) fn end_from_theta(gmm: &Gmm, t: f64) -> Result<Gmm> {
    let p = gmm.gmr(&[0]).and_then(|g| g.predict(&[t]));
    let p = p.map_err(FrameworkError::Decode)?;
    let last = gmm.n_components() - 1;
    let hf = p.h[last].max(END_H_FLOOR);
    let e = gmm.components()[last].mean();
    let mu = DVector::from_fn(p.mean.len(), |j, _| e[j + 1] + (e[j + 1] - p.mean[j]) / hf);
    with_last_output_mean(gmm, &mu)
}

/// `gmm` with the output part (all but time) of the last component's mean set to `x`.
fn with_last_output_mean(gmm: &Gmm, x: &DVector<f64>) -> Result<Gmm> {
    let last = gmm.n_components() - 1;
    let mut comps = gmm.components().to_vec();
    let mut mean = comps[last].mean().clone();
    for j in 0..x.len() {
        mean[j + 1] = x[j];
    }
    comps[last] = Gaussian::new(mean, comps[last].cov().clone()).map_err(FrameworkError::Decode)?;
    Gmm::new(gmm.weights().to_vec(), comps).map_err(FrameworkError::Decode)
}

/// Summed population variance of the rows' coordinates.
fn spread(rows: &[Vec<f64>], n: usize) -> f64 {
    let m = rows.len().max(1) as f64;
    (0..n)
        .map(|j| {
            let mean = rows.iter().map(|r| r[j]).sum::<f64>() / m;
            rows.iter().map(|r| (r[j] - mean).powi(2)).sum::<f64>() / m
        })
        .sum()
}

/// `gmm` (base frame) with each component in its assigned frame's local coordinates.
pub(crate) fn localise(fa: &FrameAssignment, gmm: &Gmm, task: Option<&Frame>) -> Result<Gmm> {
    move_components(fa, gmm, task, false)
}

/// `gmm` (local coordinates) with each component mapped to the base frame.
pub(crate) fn globalise(fa: &FrameAssignment, gmm: &Gmm, task: Option<&Frame>) -> Result<Gmm> {
    move_components(fa, gmm, task, true)
}

fn move_components(
    fa: &FrameAssignment,
    gmm: &Gmm,
    task: Option<&Frame>,
    to_global: bool,
) -> Result<Gmm> {
    if !fa.is_relative() {
        return Ok(gmm.clone());
    }
    let mut comps = Vec::with_capacity(gmm.n_components());
    for (c, comp) in gmm.components().iter().enumerate() {
        let choice = fa
            .per_component
            .get(c)
            .copied()
            .unwrap_or(FrameChoice::Base);
        match fa.resolve(choice, task) {
            None if choice != FrameChoice::Base => {
                return Err(FrameworkError::InvalidFrame {
                    reason: "a component is in the task frame but no task frame is known".into(),
                });
            }
            None => comps.push(comp.clone()),
            Some(f) => {
                let (m, s) = f.transform(comp.mean(), comp.cov(), to_global);
                comps.push(Gaussian::new(m, s).map_err(FrameworkError::Decode)?);
            }
        }
    }
    Gmm::new(gmm.weights().to_vec(), comps).map_err(FrameworkError::Decode)
}

/// Scaled task parameters of `demos` as rows.
pub(crate) fn task_matrix<'a>(
    scaler: &Standardisation,
    tasks: impl Iterator<Item = &'a [f64]>,
) -> DMatrix<f64> {
    let rows: Vec<Vec<f64>> = tasks.map(|q| scaler.apply(q)).collect();
    DMatrix::from_fn(rows.len(), scaler.mean.len(), |r, c| rows[r][c])
}

/// Standardised Θ rows as an `n × P` matrix.
pub(crate) fn theta_matrix(s: &Standardisation, thetas: &[Vec<f64>]) -> DMatrix<f64> {
    let p = s.mean.len();
    let z: Vec<Vec<f64>> = thetas.iter().map(|t| s.apply(t)).collect();
    DMatrix::from_fn(thetas.len(), p, |r, c| z[r][c])
}

/// `d` with every demonstration's time mapped to its phase `(t − t₀) / (t_end − t₀)`, and the
/// demonstrations' durations and start times.
pub(crate) fn phase_dataset(d: &Dataset) -> Result<(Dataset, Vec<f64>, Vec<f64>)> {
    let mut demos = Vec::with_capacity(d.demos.len());
    let (mut durations, mut starts) = (Vec::new(), Vec::new());
    for demo in &d.demos {
        let s = &demo.samples;
        let n = s.nrows();
        let (t0, t1) = (s[(0, 0)], s[(n - 1, 0)]);
        let span = t1 - t0;
        if !(span.is_finite() && span > 0.0) {
            return Err(FrameworkError::InvalidParam {
                name: "time",
                value: span,
                reason: "a demonstration of zero duration has no phase (TimeAxis::Phase)",
            });
        }
        let mut p = demo.clone();
        for r in 0..n {
            p.samples[(r, 0)] = (s[(r, 0)] - t0) / span;
        }
        p.samples[(n - 1, 0)] = 1.0;
        demos.push(p);
        durations.push(span);
        starts.push(t0);
    }
    Ok((Dataset::new(demos), durations, starts))
}

pub(crate) fn time_range(datasets: &[Dataset]) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for d in datasets.iter().flat_map(|d| &d.demos) {
        for &t in d.samples.column(0).iter() {
            lo = lo.min(t);
            hi = hi.max(t);
        }
    }
    (lo, hi)
}

/// `D_k ∪ D_c` without the demonstrations of dataset `k` that are already in `D_c`.
pub(crate) fn augment(
    x: &DMatrix<f64>,
    y: &DMatrix<f64>,
    cx: &DMatrix<f64>,
    cy: &DMatrix<f64>,
    k: usize,
    members: &[(usize, usize)],
) -> (DMatrix<f64>, DMatrix<f64>) {
    let keep: Vec<usize> = (0..x.nrows())
        .filter(|&j| !members.contains(&(k, j)))
        .collect();
    let xs = x.select_rows(&keep);
    let ys = y.select_rows(&keep);
    (vstack(&xs, cx), vstack(&ys, cy))
}

/// The rows `members` (dataset, row) of the matrices `ms`, stacked in that order.
pub(crate) fn vstack_rows(ms: &[DMatrix<f64>], members: &[(usize, usize)]) -> DMatrix<f64> {
    let cols = ms.first().map_or(0, DMatrix::ncols);
    DMatrix::from_fn(members.len(), cols, |r, c| {
        ms[members[r].0][(members[r].1, c)]
    })
}

fn vstack(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    let mut out = DMatrix::zeros(a.nrows() + b.nrows(), a.ncols());
    out.rows_mut(0, a.nrows()).copy_from(a);
    out.rows_mut(a.nrows(), b.nrows()).copy_from(b);
    out
}
