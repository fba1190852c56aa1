//! Parameters of a library.

use mp_gp::Kernel;
use serde::{Deserialize, Serialize};

use crate::error::{FrameworkError, Result};
use crate::frames::TaskFrameMap;
use crate::theta::CovarianceEncoding;

/// Where the GMM components are written into Θ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum FramePolicy {
    /// Every component in the base frame: raw Θ, as in the paper.
    Global,
    /// Each component in the frame where its local mean varies least across the library's
    /// demonstrations: the base frame, the task frame ([`LibraryParams::task_frame`]) or a frame
    /// shared by all demonstrations ([`Demonstration::frames`](crate::Demonstration::frames)).
    /// Without any frame to choose from it is [`FramePolicy::Global`]. The default.
    #[default]
    PerComponent,
    /// Every component in every candidate frame (base, task, constant frames): Θ holds one GMM
    /// block per frame. At `Q*` each frame's prediction of a component is mapped to the base
    /// frame with its covariance widened by the committee's uncertainty about the component's
    /// local mean (fused latent variance plus the GP's noise variance: how much the local mean
    /// varies across demonstrations in that frame), and the frames are combined by a product of
    /// Gaussians — TP-GMM's rule (Calinon 2016), with GP-predicted local models instead of one
    /// library-wide average. Without a frame besides the base it is [`FramePolicy::Global`].
    /// Measured worse than [`FramePolicy::PerComponent`] at the end point (section 5.1: 0.60 vs
    /// 0.15 at K = 3): the base frame's GP is confident about the global end and pulls the
    /// product off the task frame; kept as an ablation.
    Product,
}

/// How each demonstration's GMM regression terms are set after EM (mp-gmm's
/// [`Gmr::refit`](mp_gmm::Gmr::refit)).
///
/// EM maximises the likelihood of `[t, x]`, not the error of the path GMR retrieves from the
/// mixture; with a few components that path misses the demonstration, most at its end (the
/// hole). The retrieved mean is linear in the components' output means and regression slopes,
/// so the terms that retrieve the demonstration best are a small least-squares problem;
/// anchors are met exactly. Weights, time marginals and conditional covariances stay EM's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum GmrRefit {
    /// EM's mixture as it is (the paper).
    #[default]
    None,
    /// Means and slopes by least squares over the demonstration's samples, no anchor.
    LeastSquares,
    /// Means and slopes by least squares, the demonstration's last sample (latest time)
    /// retrieved exactly. [`LibraryParams::new`]'s choice.
    AnchorEnd,
    /// Means only (slopes stay EM's), the last sample retrieved exactly (an ablation).
    AnchorEndMeansOnly,
    /// Means and slopes, the first and the last samples retrieved exactly.
    AnchorBothEnds,
}

/// What Θ stores for the last component's output mean.
///
/// The end of a movement (the hole) is what an assembly primitive must hit, but with the
/// component mean in Θ the end is an emergent sum `Σ_k h_k(T) ξ̂_k(T)` of entries that the GPs
/// predict independently, so small errors in the slopes and time means of the last components
/// add up at the end. Storing the retrieved end point instead makes it an entry of its own: the
/// GPs predict it directly (in the last component's frame, where it barely varies across the
/// library) and decoding solves for the mean that retrieves it. An exact reparametrisation: a
/// demonstration's Θ decodes to the same mixture either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ThetaEnd {
    /// The last component's output mean `μ_K` (the paper).
    #[default]
    ComponentMean,
    /// The path's retrieved end point `x̂(T)` at the library's last time `T`, in the last
    /// component's frame; decoding sets `μ_K` so that GMR retrieves it (`μ_K` enters `x̂(T)`
    /// linearly, through `h_K(T)`, floored at 0.5 with a matching encoding). Not used with [`FramePolicy::Product`].
    /// [`LibraryParams::new`]'s choice.
    EndPoint,
}

/// Where each demonstration's components sit in time.
///
/// EM fits every demonstration on its own and places the components' time windows (weights,
/// time means and variances) a little differently in each, so the other entries of Θ move with
/// the partition as well as with the task, and a GP's average of two Θs is not the average of
/// their paths. A shared partition fixes the windows once for the library: every
/// demonstration's responsibilities `h_k(t)` are the same, its retrieved path is linear in its
/// Θ, and what varies across Θ is what varies with the task (and noise).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum TimePartition {
    /// Each demonstration keeps its own EM windows, which the experts then predict like every
    /// other entry (the paper's, and the default's before issue 20's second round).
    #[default]
    PerDemo,
    /// The windows are the mean of EM's over the library's demonstrations (component by
    /// component, sorted by time); each demonstration's outputs are then re-estimated on them
    /// ([`mp_gmm::Gmm::on_partition`], the M-step with those responsibilities) before
    /// [`GmrRefit`]. Frozen at training: [`Library::add_dataset`](crate::Library::add_dataset)
    /// encodes on the same windows. Needs [`CovarianceEncoding::Regression`], in which the
    /// windows are entries of their own (so every expert predicts them exactly and the fused
    /// mixture keeps them). [`LibraryParams::new`]'s choice since issue 20's second round,
    /// where with the task blend and the path residual it was better or equal on every
    /// scenario of the harness (docs/results.md).
    Shared,
}

/// How the GP experts cover the entries of Θ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum GpStructure {
    /// One GP per expert for all Θ entries: one kernel, one noise variance (the paper).
    Joint,
    /// One GP per Θ entry (independent outputs, each with its own length scales, signal and
    /// noise variance). The default.
    #[default]
    PerEntry,
}

/// The GP's prior mean (of what the library-wide [`Trend`] leaves, when there is one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum MeanFunction {
    /// Zero mean in standardised Θ units: the library mean (the paper), or the library-wide
    /// trend with [`Trend::LibraryLinear`] (the default).
    #[default]
    Zero,
    /// An explicit linear basis `h(Q) = [1, Q]` with a common zero-mean Gaussian prior on its
    /// coefficients (Rasmussen & Williams §2.7), marginalised into the kernel; far from an
    /// expert's data it returns its own linear trend. The default before issue 20: fitted to an
    /// expert's 4–6 demonstrations the trend is noisy (measured worse than the library-wide
    /// [`Trend`] on every scenario, docs/results.md).
    Linear,
}

/// The time axis the GMMs are fitted on (issue 20).
///
/// Human demonstrations of one movement take different times (LASA: up to 30 % within a shape);
/// on absolute time the components of a slow and a fast demonstration sit at different times,
/// their Θ disagree for reasons the task does not explain, and a prediction has no duration of
/// its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum TimeAxis {
    /// The demonstrations' own time stamps (the paper).
    Given,
    /// Each demonstration's time mapped to its phase `s = (t − t₀) / (t_end − t₀)` before
    /// encoding; its duration `ln(t_end − t₀)` is regressed on the task by the library trend's
    /// leave-one-out ridge ([`crate::LibraryTrend`], the library mean when there are too few
    /// demonstrations). A prediction runs on phase and reports absolute times `t₀ + s D̂(Q*)`
    /// (`t₀`: the demonstrations' mean start); given times are read as phases `(t − t₀) / D̂`,
    /// clamped to `[0, 1]` (before the start the movement waits, after the end it stays). On
    /// demonstrations that all span `[0, 1]` it changes nothing. [`LibraryParams::new`]'s choice.
    #[default]
    Phase,
}

/// A library-wide trend of Θ in the task, fitted before the experts (issue 20).
///
/// The experts of a dataset see 4–6 demonstrations: too few to tell a trend of Θ in the task
/// from noise, and a per-expert linear basis ([`MeanFunction::Linear`]) fits and extrapolates
/// that noise. One linear trend over *all* the library's demonstrations is well determined; the
/// experts (and BCM's prior) then model what it leaves, locally.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Trend {
    /// No trend: the experts model Θ itself around the library mean (the paper).
    None,
    /// A ridge regression of the standardised Θ on `[1, Q]` (scaled task) over every
    /// demonstration, the ridge chosen from a fixed grid by closed-form leave-one-out over the
    /// mixture's entries and applied to the path residual's weights too
    /// ([`LibraryTrend::fit_selecting`](crate::LibraryTrend::fit_selecting); the intercept
    /// unpenalised; an infinite ridge, i.e. no trend, is on the grid, so a library whose Θ does
    /// not vary with the task gets none). Frozen at the first training
    /// ([`Library::add_dataset`](crate::Library::add_dataset) subtracts the same trend).
    /// [`LibraryParams::new`]'s choice.
    #[default]
    LibraryLinear,
}

/// How the task parameters are scaled before the GP sees them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum TaskScaling {
    /// As given (the paper). The kernel's distance then mixes the task dimensions' units.
    Raw,
    /// Each dimension centred and divided by its population standard deviation over the
    /// library's demonstrations (frozen at the first training): a change of unit of one task
    /// dimension changes no prediction. The default.
    #[default]
    Standardise,
}

/// How the experts' GP hyperparameters are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum HyperMode {
    /// Every expert maximises its own log marginal likelihood (Eq. (12); the paper's
    /// contribution 2). The signal variance `σ_f²` is *fixed* to
    /// [`LibraryParams::prior_variance`] so that all experts keep one prior; length scales and
    /// noise are per expert. The enum's default (the paper's); [`LibraryParams::new`] uses
    /// [`HyperMode::Shared`].
    #[default]
    PerExpert,
    /// One set of hyperparameters for all experts, maximising the summed log marginal likelihood
    /// of the factorised model, Eq. (14). `σ_f²` is optimised jointly (hence still common).
    Shared,
}

/// How the bounds of the experts' length scales (one per task-parameter dimension) are chosen.
///
/// With four demonstrations per dataset the evidence (Eq. (12)) cannot identify a length scale:
/// it often runs to the upper bound, and an expert then stays confident (small latent variance)
/// arbitrarily far from its own region of task space, so that BCM trusts it where it is wrong.
/// [`LengthScaleBounds::LibrarySpread`] (the default) ties the bounds to the spread of the
/// task parameters over the whole library, computed once by [`Library::train`](crate::Library::train)
/// and stored in the library ([`Library::length_scale_bounds`](crate::Library::length_scale_bounds)),
/// so that experts added later by [`Library::add_dataset`](crate::Library::add_dataset), the
/// communication expert and the augmented experts all use the same bounds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum LengthScaleBounds {
    /// [`GpSettings::length_scale_bounds`] for every dimension (the behaviour before the
    /// data-driven default).
    Fixed,
    /// `[lower_factor · R, upper_factor · R]` for every task dimension, where
    /// `R = sqrt(Σ_j Var(Q_j))` is the library's radius in task space: the RMS distance of the
    /// task parameters of all demonstrations of the first training from their mean (population
    /// variances) — with the lower bound raised to the demonstrations' spacing
    /// (`spacing_factor`, below). If the task parameters do not vary at all (`R = 0`), it falls
    /// back to [`GpSettings::length_scale_bounds`]. One radius for all dimensions, as the
    /// kernel's distance (Eq. (9)) already assumes commensurate task parameters.
    ///
    /// Defaults `upper_factor = 0.5`, `lower_factor = 0.1`, `spacing_factor = 1` (the paper
    /// preset: 0). *Upper:* an expert trained on one region must not claim to know the function
    /// a library-width away. Two demonstrations of the library are typically `√2 R` apart; with
    /// every `ℓ_j ≤ R/2` the squared-exponential correlation (Eq. (9)) over that distance is at
    /// most `exp(−4) ≈ 0.02`, so there the expert returns (nearly) the prior and BCM gives it
    /// (nearly) no weight, while points `R/2` apart can still correlate by `exp(−1/2) ≈ 0.6`.
    /// *Lower:* below `R/10` an expert's own demonstrations decorrelate, so the GP interpolates
    /// their noise and returns the prior between them. Measured with mp-bench (`reproduce all`,
    /// docs/results.md): on section 5.1 the old fixed `[0.01, 100]` leaves 11 of 12 experts with
    /// a length scale at 100 (two of them in every dimension) and BCM's mean RMS error is 2.11
    /// (TP-GMM 0.48); these defaults give 0.63 (`R ≈ 6.4`), a fixed cap at 3 gave 0.47;
    /// `upper_factor` 0.35 / 0.75 / 1 give 0.95 / 0.58 / 0.70. The defaults were set by the
    /// argument above, not tuned on the benchmark.
    ///
    /// *Spacing:* `R/10` is a statement about the library, not about how far apart one expert's
    /// demonstrations are. With a length scale below that spacing the kernel matrix of an
    /// expert's own demonstrations is nearly `σ_f² I`, which the evidence cannot tell from noise
    /// `σ_ω² I`: a Θ entry that varies by noise alone is then fitted as a noise-free "signal"
    /// with the shortest length scale (seen on the rivets: a third of the entries had `σ_ω²` at
    /// its floor and `ℓ` at `R/10`), every expert interpolates its own demonstrations' noise,
    /// and at a demonstrated task frame the committee returns those demonstrations instead of
    /// averaging the library. So the lower bound is at least `spacing_factor · d_NN`, `d_NN` the
    /// median over all demonstrations of the distance (scaled task space) to the nearest
    /// *other* task of its own dataset (identical tasks skipped): at `ℓ = d_NN` neighbours
    /// correlate by `exp(−1/2) ≈ 0.61`. The upper bound is then at least twice the lower, so
    /// the optimiser keeps a window (neighbours' correlation 0.61 to 0.88) when the spacing
    /// exceeds `R/2`.
    LibrarySpread {
        /// Upper bound as a multiple of the library radius `R` (> `lower_factor`).
        upper_factor: f64,
        /// Lower bound as a multiple of the library radius `R` (> 0).
        lower_factor: f64,
        /// Lower bound as a multiple of the median within-dataset nearest-neighbour distance
        /// of the tasks (≥ 0; 0 switches it off).
        spacing_factor: f64,
    },
}

impl Default for LengthScaleBounds {
    fn default() -> Self {
        Self::LibrarySpread {
            upper_factor: 0.5,
            lower_factor: 0.1,
            spacing_factor: 1.0,
        }
    }
}

impl LengthScaleBounds {
    /// The bounds `(lower, upper)` per task dimension for the task parameters of `datasets`
    /// (one slice per demonstration, each of length `d`, grouped by dataset); `fixed` for
    /// [`LengthScaleBounds::Fixed`], for no tasks and for tasks without spread.
    ///
    /// # Errors
    /// [`FrameworkError::DimMismatch`] if a task has fewer than `d` entries.
    pub fn resolve(
        &self,
        fixed: (f64, f64),
        d: usize,
        datasets: &[Vec<&[f64]>],
    ) -> Result<Vec<(f64, f64)>> {
        for (dataset, tasks) in datasets.iter().enumerate() {
            if let Some((demo, q)) = tasks.iter().enumerate().find(|(_, q)| q.len() < d) {
                return Err(FrameworkError::DimMismatch {
                    what: "task parameters",
                    dataset,
                    demo,
                    expected: d,
                    got: q.len(),
                });
            }
        }
        let Self::LibrarySpread {
            upper_factor,
            lower_factor,
            spacing_factor,
        } = *self
        else {
            return Ok(vec![fixed; d]);
        };
        let tasks: Vec<&[f64]> = datasets.iter().flatten().copied().collect();
        if tasks.is_empty() {
            return Ok(vec![fixed; d]);
        }
        let n = tasks.len() as f64;
        let radius2: f64 = (0..d)
            .map(|j| {
                let mean = tasks.iter().map(|q| q[j]).sum::<f64>() / n;
                tasks.iter().map(|q| (q[j] - mean).powi(2)).sum::<f64>() / n
            })
            .sum();
        let radius = radius2.sqrt();
        if !(radius.is_finite() && radius > 0.0) {
            return Ok(vec![fixed; d]);
        }
        let spacing = if spacing_factor > 0.0 {
            median_nearest_neighbour(datasets, d, 1e-12 * radius).unwrap_or(0.0)
        } else {
            0.0
        };
        let lower = (lower_factor * radius).max(spacing_factor * spacing);
        let upper = (upper_factor * radius).max(2.0 * lower);
        Ok(vec![(lower, upper); d])
    }
}

/// The median over all tasks of the distance (first `d` entries) to the nearest other task of
/// the same dataset farther than `min_dist`; `None` if no task has such a neighbour.
fn median_nearest_neighbour(datasets: &[Vec<&[f64]>], d: usize, min_dist: f64) -> Option<f64> {
    let mut nn: Vec<f64> = Vec::new();
    for tasks in datasets {
        for (i, a) in tasks.iter().enumerate() {
            let best = tasks
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(_, b)| (0..d).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt())
                .filter(|&dist| dist > min_dist)
                .fold(f64::INFINITY, f64::min);
            if best.is_finite() {
                nn.push(best);
            }
        }
    }
    if nn.is_empty() {
        return None;
    }
    nn.sort_by(f64::total_cmp);
    let m = nn.len();
    Some(if m % 2 == 1 {
        nn[m / 2]
    } else {
        0.5 * (nn[m / 2 - 1] + nn[m / 2])
    })
}

/// The GP experts' settings (mp-gp), in standardised Θ units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct GpSettings {
    /// Kernel (default the paper's squared exponential, Eq. (9)).
    pub kernel: Kernel,
    /// How the length-scale bounds are chosen (default [`LengthScaleBounds::LibrarySpread`]:
    /// from the library-wide task-parameter spread).
    pub length_scale_policy: LengthScaleBounds,
    /// Bounds of every length scale with [`LengthScaleBounds::Fixed`], and of a task dimension
    /// without spread otherwise (default `(1e-2, 1e2)`; task parameters should be O(1)).
    pub length_scale_bounds: (f64, f64),
    /// Bounds of the noise variance σ_ω² (default `(1e-6, 1.0)`: the lower bound keeps
    /// `K + σ_ω² I` well conditioned with a handful of demonstrations).
    pub noise_bounds: (f64, f64),
    /// Bounds of σ_f² in [`HyperMode::Shared`] (default `(1e-2, 1e2)`).
    pub signal_bounds: (f64, f64),
    /// L-BFGS restarts per fit (default 2, mp-gp's default).
    pub n_restarts: usize,
    /// L-BFGS iterations per start (default 100).
    pub max_iters: u64,
    /// With [`GpStructure::PerEntry`] in [`HyperMode::Shared`]: the prior standard deviation τ
    /// (natural-log units) of each entry's log-hyperparameters around the *pooled* ones — one
    /// kernel, signal and noise fitted to all entries at once — so that each entry's fit is a
    /// MAP estimate shrunk towards the pool ([`mp_gp::HyperPrior`]) and starts from it.
    /// Default 2 (a factor `e² ≈ 7` either way is a priori typical; measured on every scenario
    /// against 0.5, 1 and 3, docs/results.md); 0 switches it off (each entry's evidence alone,
    /// the behaviour before issue 20's third round, and the paper preset's). Why: an entry's evidence
    /// over a handful of demonstrations is flat in its hyperparameters and often peaks on a
    /// bound; 105 entries standardised to unit variance share one scale of noise and
    /// smoothness far better than each finds its own. The prior's weight is fixed while the
    /// evidence grows with the data, so large libraries are held less. The path residual's
    /// weights ([`LibraryParams::path_residual`]) take the pooled hyperparameters as they are:
    /// their own MAP fits changed no accuracy figure by more than 0.2 % and were most of the
    /// training time (docs/results.md, issue 20, fourth round).
    pub pooled_prior_sd: f64,
}

impl Default for GpSettings {
    fn default() -> Self {
        Self {
            kernel: Kernel::SquaredExponential,
            length_scale_policy: LengthScaleBounds::default(),
            length_scale_bounds: (1e-2, 1e2),
            noise_bounds: (1e-6, 1.0),
            signal_bounds: (1e-2, 1e2),
            n_restarts: 2,
            max_iters: 100,
            pooled_prior_sd: DEFAULT_POOLED_PRIOR_SD,
        }
    }
}

/// [`GpSettings::pooled_prior_sd`] of the default.
pub const DEFAULT_POOLED_PRIOR_SD: f64 = 2.0;

/// The communication expert of GRBCM (Liu et al. 2018).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct CommunicationParams {
    /// Demonstrations drawn (without replacement, seeded) from all datasets (default 8, capped at
    /// the library's total).
    pub n_demos: usize,
    /// Seed of the draw (default 0).
    pub seed: u64,
}

impl Default for CommunicationParams {
    fn default() -> Self {
        Self {
            n_demos: 8,
            seed: 0,
        }
    }
}

impl CommunicationParams {
    /// `n_demos` demonstrations drawn with `seed`.
    pub fn new(n_demos: usize, seed: u64) -> Self {
        Self { n_demos, seed }
    }
}

/// [`LibraryParams::path_residual`] of [`LibraryParams::new`]: 30, measured against 20, 25 and
/// 40 on every scenario of the accuracy harness (docs/results.md, issue 20, fourth round).
pub const DEFAULT_PATH_RESIDUAL: usize = 30;
/// The largest [`LibraryParams::path_residual`] accepted: every RBF weight is a Θ entry with a
/// GP of its own, so a larger count is a typo, not a model (and would exhaust memory).
pub const MAX_PATH_RESIDUAL: usize = 200;

/// Parameters of a [`Library`](crate::Library) (params first, then [`Library::train`](crate::Library::train)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct LibraryParams {
    /// GMM components `K` per demonstration (default 3, the paper's Sect. 5.1).
    pub n_components: usize,
    /// Covariance encoding of Θ (default [`CovarianceEncoding::Regression`], which shared time
    /// windows need; the paper preset's [`CovarianceEncoding::MatrixLog`]).
    pub encoding: CovarianceEncoding,
    /// EM regularisation added to every covariance (default 1e-6, as scikit-learn).
    pub gmm_reg_covar: f64,
    /// EM iterations cap (default 100) and tolerance (default 1e-3).
    pub gmm_max_iter: usize,
    /// EM tolerance on the mean log-likelihood (default 1e-3).
    pub gmm_tol: f64,
    /// How the output means are set after EM (default [`GmrRefit::AnchorEnd`]; the paper's is
    /// [`GmrRefit::None`]).
    pub gmr_refit: GmrRefit,
    /// What Θ stores for the last component's mean (default [`ThetaEnd::EndPoint`]; the
    /// paper's is [`ThetaEnd::ComponentMean`]).
    pub theta_end: ThetaEnd,
    /// Whose time windows the components use (default and the paper's:
    /// [`TimePartition::PerDemo`]).
    pub time_partition: TimePartition,
    /// GP settings.
    pub gp: GpSettings,
    /// Per-expert or shared hyperparameters (default [`HyperMode::Shared`]; the paper's is
    /// [`HyperMode::PerExpert`]).
    pub hyper_mode: HyperMode,
    /// The GP prior variance σ_f² = σ_**² in standardised Θ units, fixed in
    /// [`HyperMode::PerExpert`] (default 1: Θ is standardised to unit variance over the library).
    pub prior_variance: f64,
    /// Train a communication expert (and augmented experts) so that GRBCM can run
    /// (default `None`).
    pub communication: Option<CommunicationParams>,
    /// Where components are written into Θ (default [`FramePolicy::PerComponent`]).
    pub frames: FramePolicy,
    /// The declared mapping from a task vector to its task frame (default `None`: no task frame;
    /// the manifest's `task_frame`).
    pub task_frame: Option<TaskFrameMap>,
    /// GP structure over Θ (default [`GpStructure::PerEntry`]).
    pub gp_structure: GpStructure,
    /// Prior mean of the GPs (default [`MeanFunction::Zero`]: around the library-wide trend).
    pub mean: MeanFunction,
    /// The library-wide trend of Θ in the task, fitted before the experts (default
    /// [`Trend::LibraryLinear`]; the paper's is [`Trend::None`]).
    pub trend: Trend,
    /// The time axis of the encoding (default [`TimeAxis::Phase`]; the paper's is
    /// [`TimeAxis::Given`]).
    pub time_axis: TimeAxis,
    /// Variance of the linear basis' coefficients, `σ_b² = σ_l²`, in standardised Θ units per
    /// standardised task unit (default 1: a trend as large as the library's spread over one
    /// standard deviation of the task is a priori typical). Fixed, so every expert keeps the
    /// same prior.
    pub basis_variance: f64,
    /// Scaling of the task parameters (default [`TaskScaling::Standardise`]).
    pub task_scaling: TaskScaling,
    /// Choose `K` by BIC over the library's demonstrations in `[min, max]` instead of
    /// `n_components` (default `None`).
    pub select_k: Option<(usize, usize)>,
    /// Experts used to fit shared hyperparameters ([`HyperMode::Shared`]): a seeded,
    /// deterministic subset of at most this many datasets (default 64; the shared values are a
    /// library-wide statistic, and this keeps training of 1,000 experts linear in M).
    pub max_shared_fit_experts: usize,
    /// Seed of every random choice (GP restarts; expert `k` uses `seed + k`). Default 0.
    pub seed: u64,
    /// rayon threads for training (0 = the global pool). Results do not depend on it.
    pub n_threads: usize,
    /// RBFs per output dimension for the path detail the mixture cannot draw, appended to Θ
    /// ([`ResidualBasis`](crate::ResidualBasis); 0 = none, the paper's and a model file's
    /// without the field).
    #[serde(default)]
    pub path_residual: usize,
    /// Write every demonstration relative to a task-frame offset that blends linearly over the
    /// movement ([`TaskBlend`](crate::TaskBlend); needs [`LibraryParams::task_frame`]; default
    /// true, the paper's and a model file's without the field false).
    #[serde(default)]
    pub task_blend: bool,
}

impl Default for LibraryParams {
    fn default() -> Self {
        Self {
            n_components: 3,
            encoding: CovarianceEncoding::Regression,
            gmm_reg_covar: 1e-6,
            gmm_max_iter: 100,
            gmm_tol: 1e-3,
            gmr_refit: GmrRefit::AnchorEnd,
            theta_end: ThetaEnd::EndPoint,
            time_partition: TimePartition::Shared,
            gp: GpSettings::default(),
            hyper_mode: HyperMode::Shared,
            prior_variance: 1.0,
            communication: None,
            frames: FramePolicy::default(),
            task_frame: None,
            gp_structure: GpStructure::default(),
            mean: MeanFunction::Zero,
            trend: Trend::LibraryLinear,
            time_axis: TimeAxis::Phase,
            basis_variance: 1.0,
            task_scaling: TaskScaling::default(),
            select_k: None,
            max_shared_fit_experts: 64,
            seed: 0,
            n_threads: 0,
            path_residual: DEFAULT_PATH_RESIDUAL,
            task_blend: true,
        }
    }
}

impl LibraryParams {
    /// Default parameters with `K = n_components`.
    pub fn new(n_components: usize) -> Self {
        Self {
            n_components,
            ..Self::default()
        }
    }

    /// The paper-faithful configuration with `K = n_components` (Sect. 4 as written): raw Θ in
    /// the base frame, one GP per expert for all of Θ with zero mean, per-expert
    /// hyperparameters, task parameters as given; the length-scale bounds from the library's
    /// task-space radius (our earlier fix, [`LengthScaleBounds::LibrarySpread`], without the
    /// spacing floor of the default). Kept runnable
    /// and reported next to the default in every results table (`--preset paper`).
    pub fn paper(n_components: usize) -> Self {
        Self {
            n_components,
            frames: FramePolicy::Global,
            gmr_refit: GmrRefit::None,
            theta_end: ThetaEnd::ComponentMean,
            time_partition: TimePartition::PerDemo,
            encoding: CovarianceEncoding::MatrixLog,
            gp_structure: GpStructure::Joint,
            mean: MeanFunction::Zero,
            trend: Trend::None,
            time_axis: TimeAxis::Given,
            path_residual: 0,
            task_blend: false,
            task_scaling: TaskScaling::Raw,
            hyper_mode: HyperMode::PerExpert,
            gp: GpSettings {
                length_scale_policy: LengthScaleBounds::LibrarySpread {
                    upper_factor: 0.5,
                    lower_factor: 0.1,
                    spacing_factor: 0.0,
                },
                pooled_prior_sd: 0.0,
                ..GpSettings::default()
            },
            ..Self::default()
        }
    }

    /// A named preset: `"default"` ([`LibraryParams::new`]) or `"paper"` ([`LibraryParams::paper`]).
    pub fn preset(name: &str, n_components: usize) -> Option<Self> {
        match name {
            "default" => Some(Self::new(n_components)),
            "paper" => Some(Self::paper(n_components)),
            _ => None,
        }
    }

    /// Checks the parameters (the GP bounds are checked by mp-gp at fit time).
    ///
    /// # Errors
    /// [`FrameworkError::InvalidParam`].
    pub fn validate(&self) -> Result<()> {
        let bad = |name, value: f64, reason| {
            Err(FrameworkError::InvalidParam {
                name,
                value,
                reason,
            })
        };
        if self.n_components == 0 {
            return bad("n_components", 0.0, "must be at least 1");
        }
        if let Some((lo, hi)) = self.select_k
            && (lo == 0 || hi < lo)
        {
            return bad("select_k", hi as f64, "needs 1 <= min <= max components");
        }
        if !(self.basis_variance.is_finite() && self.basis_variance > 0.0) {
            return bad(
                "basis_variance",
                self.basis_variance,
                "must be finite and > 0",
            );
        }
        if self.max_shared_fit_experts == 0 {
            return bad("max_shared_fit_experts", 0.0, "must be at least 1");
        }
        if self.path_residual > MAX_PATH_RESIDUAL {
            return bad(
                "path_residual",
                self.path_residual as f64,
                "at most 200 RBFs per output (each is a Θ entry with a GP of its own)",
            );
        }
        if self.time_partition == TimePartition::Shared
            && self.encoding != CovarianceEncoding::Regression
        {
            return bad(
                "time_partition",
                1.0,
                "shared time windows need CovarianceEncoding::Regression (with the matrix logarithm or Cholesky factor of the joint covariance, the decoded windows' variances mix with the spatial entries and the windows are not kept)",
            );
        }
        if !(self.prior_variance.is_finite() && self.prior_variance > 0.0) {
            return bad(
                "prior_variance",
                self.prior_variance,
                "must be finite and > 0",
            );
        }
        if !(self.gp.pooled_prior_sd.is_finite() && self.gp.pooled_prior_sd >= 0.0) {
            return bad(
                "gp.pooled_prior_sd",
                self.gp.pooled_prior_sd,
                "must be finite and >= 0 (0 = no pooled prior)",
            );
        }
        if let LengthScaleBounds::LibrarySpread {
            upper_factor,
            lower_factor,
            spacing_factor,
        } = self.gp.length_scale_policy
        {
            if !(spacing_factor.is_finite() && spacing_factor >= 0.0) {
                return bad(
                    "gp.length_scale_policy.spacing_factor",
                    spacing_factor,
                    "must be finite and >= 0",
                );
            }
            if !(lower_factor.is_finite() && lower_factor > 0.0) {
                return bad(
                    "gp.length_scale_policy.lower_factor",
                    lower_factor,
                    "must be finite and > 0",
                );
            }
            if !(upper_factor.is_finite() && upper_factor > lower_factor) {
                return bad(
                    "gp.length_scale_policy.upper_factor",
                    upper_factor,
                    "must be finite and > lower_factor",
                );
            }
        }
        if let Some(c) = &self.communication
            && c.n_demos < 2
        {
            return bad(
                "communication.n_demos",
                c.n_demos as f64,
                "must be at least 2",
            );
        }
        Ok(())
    }
}
