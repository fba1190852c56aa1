//! Fitting a [`Gmm`] by expectation–maximisation (Sect. 3.2, Eqs. (4)–(7)).

use chacha20::ChaCha8Rng;
use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::error::{GmmError, Result};
use crate::gaussian::Gaussian;
use crate::gmm::{Gmm, pack_rows};
use crate::kernel::{self, ChunkStats, Mode, Packed};
use crate::linalg;

/// A component whose responsibilities sum to less than this many samples has collapsed and is
/// re-seeded (budget: `K` re-seeds per run).
pub const MIN_COMPONENT_MASS: f64 = 1.0;

/// Jitter steps tried when a covariance is not SPD after `reg_covar`: `scale · 10^(−10+j)`,
/// `j = 0..JITTER_STEPS`, with `scale = tr(Σ)/D`.
const JITTER_STEPS: i32 = 6;

/// Lloyd iterations after the k-means++ seeding (stops early when no label changes).
const DEFAULT_KMEANS_ITER: usize = 10;

/// Added to every `N_k` before dividing, as scikit-learn does (`10 ε`), so that an empty
/// component never produces 0/0.
const NK_EPS: f64 = 10.0 * f64::EPSILON;

/// How the EM iterations are started.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Init {
    /// k-means++ seeding (Arthur & Vassilvitskii 2007) from the seeded RNG, a few Lloyd
    /// iterations, then each cluster's weight, mean and covariance. The paper uses plain
    /// k-means (Sect. 3.2); scikit-learn's default is k-means too.
    KMeansPlusPlus,
    /// Equal-width bins of the range of data column `dim` (pbdlib's "time-based"
    /// initialisation, for a time input); the samples of bin `k` give component `k`.
    TimeBins {
        /// The (time) column to split.
        dim: usize,
    },
    /// Start from the given mixture (its `K` and `D` must match).
    Given(Gmm),
}

/// Parameters of the EM fit; `GmmParams::new(k)` gives scikit-learn's `GaussianMixture`
/// defaults (`reg_covar = 1e-6`, `tol = 1e-3`, `max_iter = 100`, `n_init = 1`, k-means-type
/// initialisation).
///
/// ```
/// use mp_gmm::{GmmParams, Init};
/// use nalgebra::DMatrix;
/// // Two well-separated 1-D clusters, samples as rows.
/// let data = DMatrix::from_fn(200, 1, |i, _| if i % 2 == 0 { -5.0 } else { 5.0 } + (i as f64 * 0.37).sin());
/// let fit = GmmParams::new(2).init(Init::TimeBins { dim: 0 }).fit(&data)?;
/// let mut gmm = fit.gmm().clone();
/// gmm.sort_components_by(0)?;
/// assert!((gmm.component(0).mean()[0] + 5.0).abs() < 0.2);
/// assert!(fit.report().converged);
/// # Ok::<(), mp_gmm::GmmError>(())
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct GmmParams {
    /// Number of components `K` (≥ 1).
    pub n_components: usize,
    /// Added to the diagonal of every covariance at each M-step and at a k-means++ or time-bin
    /// initialisation (a [`Init::Given`] mixture is used as is); scikit-learn's `reg_covar`,
    /// default 1e-6; pbdlib's regularisation is the same `+ reg·I`.
    pub reg_covar: f64,
    /// Stop when the mean log-likelihood per sample changes by less than `tol` between two
    /// iterations (absolute; scikit-learn's `tol`, default 1e-3). `0` runs exactly `max_iter`.
    pub tol: f64,
    /// Maximum number of EM iterations (M-steps), default 100 as scikit-learn.
    pub max_iter: usize,
    /// Number of k-means++ restarts; the fit with the highest final log-likelihood is kept
    /// (default 1 as scikit-learn). Deterministic initialisations run once.
    pub n_init: usize,
    /// Initialisation (default [`Init::KMeansPlusPlus`]).
    pub init: Init,
    /// Seed of the initialisation RNG (default 0); restart `r` uses `seed + r`.
    pub seed: u64,
    /// Passes over the data use rayon from this many samples on (default 4096). Results do
    /// not depend on it: the reduction is over fixed chunks in a fixed order.
    pub parallel_threshold: usize,
    /// Lloyd iterations after k-means++ seeding (default 10).
    pub kmeans_iter: usize,
}

impl Default for GmmParams {
    /// One component with the defaults of [`GmmParams::new`] (scikit-learn's default `K = 1`).
    fn default() -> Self {
        Self::new(1)
    }
}

/// The settings every EM checks: `K ≥ 1`, finite non-negative `reg_covar` and `tol`,
/// `max_iter ≥ 1`.
///
/// # Errors
/// [`GmmError::BadParam`] naming the first bad one.
pub(crate) fn check_em_settings(
    n_components: usize,
    reg_covar: f64,
    tol: f64,
    max_iter: usize,
) -> Result<()> {
    let bad = |name, value: f64, reason| {
        Err(GmmError::BadParam {
            name,
            value,
            reason,
        })
    };
    if n_components == 0 {
        return bad("n_components", 0.0, "must be at least 1");
    }
    if !(reg_covar >= 0.0 && reg_covar.is_finite()) {
        return bad("reg_covar", reg_covar, "must be finite and non-negative");
    }
    if !(tol >= 0.0 && tol.is_finite()) {
        return bad("tol", tol, "must be finite and non-negative");
    }
    if max_iter == 0 {
        return bad("max_iter", 0.0, "must be at least 1");
    }
    Ok(())
}

impl GmmParams {
    /// Parameters for `n_components` components with the defaults listed on [`GmmParams`].
    pub fn new(n_components: usize) -> Self {
        GmmParams {
            n_components,
            reg_covar: 1e-6,
            tol: 1e-3,
            max_iter: 100,
            n_init: 1,
            init: Init::KMeansPlusPlus,
            seed: 0,
            parallel_threshold: kernel::DEFAULT_PARALLEL_THRESHOLD,
            kmeans_iter: DEFAULT_KMEANS_ITER,
        }
    }

    /// Sets [`GmmParams::n_components`].
    pub fn n_components(mut self, v: usize) -> Self {
        self.n_components = v;
        self
    }

    /// Sets [`GmmParams::reg_covar`].
    pub fn reg_covar(mut self, v: f64) -> Self {
        self.reg_covar = v;
        self
    }

    /// Sets [`GmmParams::tol`].
    pub fn tol(mut self, v: f64) -> Self {
        self.tol = v;
        self
    }

    /// Sets [`GmmParams::max_iter`].
    pub fn max_iter(mut self, v: usize) -> Self {
        self.max_iter = v;
        self
    }

    /// Sets [`GmmParams::n_init`].
    pub fn n_init(mut self, v: usize) -> Self {
        self.n_init = v;
        self
    }

    /// Sets [`GmmParams::init`].
    pub fn init(mut self, v: Init) -> Self {
        self.init = v;
        self
    }

    /// Sets [`GmmParams::seed`].
    pub fn seed(mut self, v: u64) -> Self {
        self.seed = v;
        self
    }

    /// Sets [`GmmParams::parallel_threshold`].
    pub fn parallel_threshold(mut self, v: usize) -> Self {
        self.parallel_threshold = v;
        self
    }

    /// Sets [`GmmParams::kmeans_iter`].
    pub fn kmeans_iter(mut self, v: usize) -> Self {
        self.kmeans_iter = v;
        self
    }

    /// Checks the parameters against data of dimension `dim`.
    ///
    /// # Errors
    /// [`GmmError::BadParam`] for `K = 0`, negative or non-finite `reg_covar` / `tol`,
    /// `max_iter = 0`, `n_init = 0`; [`GmmError::BadDims`] for a time-bin column out of range;
    /// [`GmmError::DimMismatch`] for a given initial mixture of the wrong `K` or `D`.
    pub fn validate(&self, dim: usize) -> Result<()> {
        let bad = |name, value: f64, reason| {
            Err(GmmError::BadParam {
                name,
                value,
                reason,
            })
        };
        check_em_settings(self.n_components, self.reg_covar, self.tol, self.max_iter)?;
        if self.n_init == 0 {
            return bad("n_init", 0.0, "must be at least 1");
        }
        match &self.init {
            Init::KMeansPlusPlus => {}
            Init::TimeBins { dim: t } => crate::gaussian::check_dims(&[*t], dim, false)?,
            Init::Given(g) => {
                if g.dim() != dim {
                    return Err(GmmError::DimMismatch {
                        what: "initial mixture dimension vs data",
                        expected: dim,
                        got: g.dim(),
                    });
                }
                if g.n_components() != self.n_components {
                    return Err(GmmError::DimMismatch {
                        what: "initial mixture components vs n_components",
                        expected: self.n_components,
                        got: g.n_components(),
                    });
                }
            }
        }
        Ok(())
    }

    /// Fits a mixture to `data` (`N×D`, rows are samples) by EM.
    ///
    /// Each iteration is one fused pass over the samples: the E-step (responsibilities in log
    /// space, Eq. (4)) and the sufficient statistics of the M-step (Eqs. (5)–(7)), then
    /// `reg_covar` is added to each covariance. Cost `O(N K D²)` per iteration, memory
    /// `O(N D)` for a row-major copy of the data plus `O(K D²)` per chunk of samples.
    ///
    /// # Errors
    /// [`GmmError::EmptyData`], [`GmmError::NonFinite`], [`GmmError::TooFewSamples`] (`N < K`),
    /// parameter errors from [`GmmParams::validate`], [`GmmError::ConstantDimension`] for time
    /// bins on a constant column, and [`GmmError::SingularCovariance`] if a covariance stays
    /// singular after regularisation and jitter.
    pub fn fit(&self, data: &DMatrix<f64>) -> Result<FittedGmm> {
        let rows = pack_rows(data, None)?;
        self.fit_packed(&rows, data.ncols())
    }

    /// As [`GmmParams::fit`] for samples stored row-major in one slice (`len = N·dim`), the
    /// layout used internally (no copy of the data is made).
    ///
    /// # Errors
    /// As [`GmmParams::fit`]; [`GmmError::DimMismatch`] if `rows.len()` is not a multiple of
    /// `dim`.
    pub fn fit_row_major(&self, rows: &[f64], dim: usize) -> Result<FittedGmm> {
        if dim == 0 || rows.is_empty() {
            return Err(GmmError::EmptyData {
                n_samples: rows.len() / dim.max(1),
                dim,
            });
        }
        if !rows.len().is_multiple_of(dim) {
            return Err(GmmError::DimMismatch {
                what: "row-major data length vs dim",
                expected: rows.len().div_ceil(dim) * dim,
                got: rows.len(),
            });
        }
        if let Some((p, value)) = linalg::first_non_finite_slice(rows) {
            return Err(GmmError::NonFinite {
                what: "data",
                row: p / dim,
                col: p % dim,
                value,
            });
        }
        self.fit_packed(rows, dim)
    }

    fn fit_packed(&self, rows: &[f64], d: usize) -> Result<FittedGmm> {
        self.validate(d)?;
        let n = rows.len() / d;
        if n < self.n_components {
            return Err(GmmError::TooFewSamples {
                n_samples: n,
                n_components: self.n_components,
            });
        }
        let runs = match self.init {
            Init::KMeansPlusPlus => self.n_init,
            _ => 1,
        };
        let global_var = column_variances(rows, d);
        let mut best: Option<(Gmm, FitReport, bool)> = None;
        let mut finals = Vec::with_capacity(runs);
        let mut best_init = 0;
        for r in 0..runs {
            let (gmm, report, exact) = self.run_once(rows, d, r, &global_var)?;
            let ll = report.final_log_likelihood;
            finals.push(ll);
            let better = best
                .as_ref()
                .is_none_or(|(_, b, _)| ll > b.final_log_likelihood);
            if better {
                best_init = r;
                best = Some((gmm, report, exact));
            }
        }
        let (gmm, mut report, exact) = best.expect("n_init >= 1 runs at least once");
        report.n_init = runs;
        report.best_init = best_init;
        report.init_log_likelihoods = finals;
        let data_mean_ll = exact.then_some(report.final_log_likelihood);
        Ok(FittedGmm {
            gmm,
            report,
            data_mean_ll,
        })
    }

    /// One initialisation followed by EM; the flag tells whether the returned mixture packs
    /// to the final pass's parameters bit for bit (then the final log-likelihood is the
    /// returned mixture's on `rows`, to the bit).
    fn run_once(
        &self,
        rows: &[f64],
        d: usize,
        run: usize,
        global_var: &[f64],
    ) -> Result<(Gmm, FitReport, bool)> {
        let n = rows.len() / d;
        let k = self.n_components;
        let parallel = n >= self.parallel_threshold;
        let mut st = EmState {
            d,
            k,
            reg: self.reg_covar,
            packed: Packed::new(d, k),
            weights: vec![0.0; k],
            covs: vec![0.0; k * d * d],
            jitter: Vec::new(),
            reseeded: Vec::new(),
        };
        match &self.init {
            Init::Given(g) => {
                for (c, (w, comp)) in g.weights().iter().zip(g.components()).enumerate() {
                    st.packed
                        .set_component(c, *w, comp.mean().as_slice(), comp.chol_row_major());
                    st.weights[c] = *w;
                    st.covs[c * d * d..(c + 1) * d * d]
                        .copy_from_slice(&linalg::to_row_major(comp.cov()));
                }
            }
            Init::TimeBins { dim } => {
                let labels = time_bin_labels(rows, d, k, *dim)?;
                st.init_from_labels(rows, &labels, global_var)?;
            }
            Init::KMeansPlusPlus => {
                let mut rng = ChaCha8Rng::seed_from_u64(self.seed.wrapping_add(run as u64));
                let labels = kmeans_labels(rows, d, k, self.kmeans_iter, &mut rng, parallel);
                st.init_from_labels(rows, &labels, global_var)?;
            }
        }
        let mut trace = Vec::with_capacity(self.max_iter + 1);
        let mut converged = false;
        let mut n_iter = 0;
        let mut reseeds_left = k;
        for g in 1..=self.max_iter {
            let stats = kernel::pass(&st.packed, rows, Mode::Stats, parallel);
            let ll = check_ll(stats.ll / n as f64, g - 1)?;
            trace.push(ll);
            st.m_step(&stats, rows, g, global_var, &mut reseeds_left)?;
            n_iter = g;
            if g >= 2 && (trace[g - 1] - trace[g - 2]).abs() < self.tol {
                converged = true;
                break;
            }
        }
        let final_ll = check_ll(
            kernel::pass(&st.packed, rows, Mode::LogLik, parallel).ll / n as f64,
            n_iter,
        )?;
        trace.push(final_ll);
        let gmm = st.to_gmm();
        let exact = Packed::from_gmm(&gmm).same_bits(&st.packed);
        let report = FitReport {
            n_samples: n,
            n_iter,
            converged,
            log_likelihood_trace: trace,
            final_log_likelihood: final_ll,
            reg_covar: self.reg_covar,
            jitter: st.jitter,
            reseeded: st.reseeded,
            n_init: 1,
            best_init: 0,
            init_log_likelihoods: Vec::new(),
        };
        Ok((gmm, report, exact))
    }
}

fn check_ll(ll: f64, iteration: usize) -> Result<f64> {
    if ll.is_finite() {
        Ok(ll)
    } else {
        Err(GmmError::NonFinite {
            what: "log-likelihood",
            row: iteration,
            col: 0,
            value: ll,
        })
    }
}

/// A fitted mixture and the report of its fit.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FittedGmm {
    gmm: Gmm,
    report: FitReport,
    /// The final pass's mean log-likelihood if it is the returned mixture's, to the bit.
    #[serde(skip)]
    data_mean_ll: Option<f64>,
}

/// Equal mixtures and reports (the cached likelihood is not compared: it is derived from
/// them, and not serialised).
impl PartialEq for FittedGmm {
    fn eq(&self, other: &Self) -> bool {
        self.gmm == other.gmm && self.report == other.report
    }
}

impl FittedGmm {
    /// The fitted mixture.
    pub fn gmm(&self) -> &Gmm {
        &self.gmm
    }

    /// The returned mixture's mean log-likelihood on the fitted samples without another pass:
    /// `Some` when the fit's final pass ran on exactly the returned mixture's parameters, and
    /// then it equals [`Gmm::mean_log_likelihood`] on those samples to the bit (for any
    /// thread count); `None` when they differ in the last bits (the returned weights are
    /// renormalised to sum to one) or after deserialisation.
    pub fn mean_log_likelihood_on_fitted(&self) -> Option<f64> {
        self.data_mean_ll
    }

    /// What the fit did: iterations, convergence, likelihood trace, regularisation.
    pub fn report(&self) -> &FitReport {
        &self.report
    }

    /// The mixture, dropping the report.
    pub fn into_gmm(self) -> Gmm {
        self.gmm
    }

    /// Both parts.
    pub fn into_parts(self) -> (Gmm, FitReport) {
        (self.gmm, self.report)
    }
}

/// What an EM fit did (of the kept restart, except the `n_init` fields).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct FitReport {
    /// Number of samples `N`.
    pub n_samples: usize,
    /// EM iterations (M-steps) performed.
    pub n_iter: usize,
    /// Whether the change of the mean log-likelihood fell below `tol` before `max_iter`.
    pub converged: bool,
    /// Mean log-likelihood per sample of the parameters before M-step 1, 2, …, `n_iter`, and
    /// finally of the returned model (`n_iter + 1` entries). Non-decreasing up to round-off,
    /// except after an iteration listed in `reseeded`.
    pub log_likelihood_trace: Vec<f64>,
    /// Mean log-likelihood per sample of the returned model (last entry of the trace).
    pub final_log_likelihood: f64,
    /// The `reg_covar` added to every covariance diagonal at every M-step and at init.
    pub reg_covar: f64,
    /// Extra diagonal jitter that was needed on top of `reg_covar`, and where.
    pub jitter: Vec<JitterEvent>,
    /// Components re-seeded because they were empty or collapsed.
    pub reseeded: Vec<ReseedEvent>,
    /// Number of initialisations run.
    pub n_init: usize,
    /// Index of the kept initialisation.
    pub best_init: usize,
    /// Final mean log-likelihood of every initialisation.
    pub init_log_likelihoods: Vec<f64>,
}

/// Jitter added to one covariance's diagonal (on top of `reg_covar`) to make it SPD.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct JitterEvent {
    /// EM iteration (0 = initialisation).
    pub iteration: usize,
    /// Component index.
    pub component: usize,
    /// The jitter added.
    pub jitter: f64,
}

/// A component re-seeded at the worst-explained sample (the lowest
/// `max_k ln π_k N(x_i; μ_k, Σ_k)`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct ReseedEvent {
    /// EM iteration (0 = initialisation).
    pub iteration: usize,
    /// Component index.
    pub component: usize,
    /// Its responsibility mass `N_k` before re-seeding.
    pub mass: f64,
    /// The sample (row) that became its new mean.
    pub sample: usize,
}

/// The parameters during EM, row-major.
struct EmState {
    d: usize,
    k: usize,
    reg: f64,
    packed: Packed,
    /// `K` weights.
    weights: Vec<f64>,
    /// `K×D×D` covariances, row-major, symmetric, including `reg`.
    covs: Vec<f64>,
    jitter: Vec<JitterEvent>,
    reseeded: Vec<ReseedEvent>,
}

impl EmState {
    /// Factorises component `c`'s covariance (adding jitter if needed) and installs it.
    fn install(&mut self, c: usize, weight: f64, mean: &[f64], iteration: usize) -> Result<()> {
        let d = self.d;
        let cov = &mut self.covs[c * d * d..(c + 1) * d * d];
        let (chol, jitter) = factor_with_jitter(cov, d, c, iteration, &mut self.jitter)?;
        // Keep Σ consistent with its factor.
        for a in 0..d {
            cov[a * d + a] += jitter;
        }
        self.packed.set_component(c, weight, mean, &chol);
        self.weights[c] = weight;
        Ok(())
    }

    /// Re-seeded covariance: the data's per-column variances over `K²` (a component about
    /// `1/K` of the data's extent wide), plus `reg`.
    fn set_reseed_cov(&mut self, c: usize, global_var: &[f64]) {
        let d = self.d;
        let kk = (self.k * self.k) as f64;
        let cov = &mut self.covs[c * d * d..(c + 1) * d * d];
        cov.fill(0.0);
        for a in 0..d {
            cov[a * d + a] = global_var[a] / kk + self.reg;
        }
    }

    /// Initial parameters from hard labels (`labels[i] < K`).
    fn init_from_labels(
        &mut self,
        rows: &[f64],
        labels: &[usize],
        global_var: &[f64],
    ) -> Result<()> {
        let (d, k) = (self.d, self.k);
        let n = labels.len();
        let mut counts = vec![0usize; k];
        let mut means = vec![0.0; k * d];
        self.covs.fill(0.0);
        match d {
            1 => label_moments::<1>(rows, labels, d, &mut counts, &mut means, &mut self.covs),
            2 => label_moments::<2>(rows, labels, d, &mut counts, &mut means, &mut self.covs),
            3 => label_moments::<3>(rows, labels, d, &mut counts, &mut means, &mut self.covs),
            4 => label_moments::<4>(rows, labels, d, &mut counts, &mut means, &mut self.covs),
            _ => label_moments::<0>(rows, labels, d, &mut counts, &mut means, &mut self.covs),
        }
        let mut mass = vec![0.0; k];
        for c in 0..k {
            if counts[c] == 0 {
                // Empty cluster (duplicate samples, or a time bin without data): re-seed it at
                // sample c·N/K, which is deterministic and spreads the seeds over the data.
                let sample = (c * n) / k;
                means[c * d..(c + 1) * d].copy_from_slice(&rows[sample * d..(sample + 1) * d]);
                self.set_reseed_cov(c, global_var);
                self.reseeded.push(ReseedEvent {
                    iteration: 0,
                    component: c,
                    mass: 0.0,
                    sample,
                });
                mass[c] = MIN_COMPONENT_MASS;
                continue;
            }
            mass[c] = counts[c] as f64;
            let inv = 1.0 / counts[c] as f64;
            let cov = &mut self.covs[c * d * d..(c + 1) * d * d];
            for a in 0..d {
                for b in a..d {
                    let v = cov[a * d + b] * inv;
                    cov[a * d + b] = v;
                    cov[b * d + a] = v;
                }
                cov[a * d + a] += self.reg;
            }
        }
        let total: f64 = mass.iter().sum();
        for c in 0..k {
            let mean = means[c * d..(c + 1) * d].to_vec();
            self.install(c, mass[c] / total, &mean, 0)?;
        }
        Ok(())
    }

    /// M-step (Eqs. (5)–(7)) from the statistics of the current parameters, plus `reg_covar`.
    ///
    /// The statistics are centred on the current means `μ_k`, so the new mean is
    /// `μ_k + δ`, `δ = Σ r (x − μ_k) / N_k`, and the covariance `Σ r (x−μ_k)(x−μ_k)ᵀ / N_k − δδᵀ`:
    /// the shift keeps the one-pass formula free of cancellation.
    fn m_step(
        &mut self,
        s: &ChunkStats,
        rows: &[f64],
        iteration: usize,
        global_var: &[f64],
        reseeds_left: &mut usize,
    ) -> Result<()> {
        let (d, k) = (self.d, self.k);
        let mut mass = vec![0.0; k];
        let mut means = vec![0.0; k * d];
        let mut reseeded_now = false;
        for c in 0..k {
            let nk_raw = s.nk[c];
            if nk_raw < MIN_COMPONENT_MASS
                && *reseeds_left > 0
                && !reseeded_now
                && s.worst.1 < rows.len() / d
            {
                let sample = s.worst.1;
                means[c * d..(c + 1) * d].copy_from_slice(&rows[sample * d..(sample + 1) * d]);
                self.set_reseed_cov(c, global_var);
                self.reseeded.push(ReseedEvent {
                    iteration,
                    component: c,
                    mass: nk_raw,
                    sample,
                });
                mass[c] = MIN_COMPONENT_MASS;
                *reseeds_left -= 1;
                reseeded_now = true;
                continue;
            }
            let nk = nk_raw + NK_EPS;
            mass[c] = nk;
            let inv = 1.0 / nk;
            let s1 = &s.s1[c * d..(c + 1) * d];
            let s2 = &s.s2[c * d * d..(c + 1) * d * d];
            let old = &self.packed.means[c * d..(c + 1) * d];
            let cov = &mut self.covs[c * d * d..(c + 1) * d * d];
            for a in 0..d {
                let da = s1[a] * inv;
                means[c * d + a] = old[a] + da;
                for b in a..d {
                    let v = s2[a * d + b] * inv - da * (s1[b] * inv);
                    cov[a * d + b] = v;
                    cov[b * d + a] = v;
                }
                cov[a * d + a] += self.reg;
            }
        }
        let total: f64 = mass.iter().sum();
        for c in 0..k {
            let mean = means[c * d..(c + 1) * d].to_vec();
            self.install(c, mass[c] / total, &mean, iteration)?;
        }
        Ok(())
    }

    fn to_gmm(&self) -> Gmm {
        let (d, k) = (self.d, self.k);
        let p = &self.packed;
        let weights = &self.weights;
        let comps = (0..k)
            .map(|c| {
                Gaussian::from_factor(
                    DVector::from_column_slice(&p.means[c * d..(c + 1) * d]),
                    DMatrix::from_row_slice(d, d, &self.covs[c * d * d..(c + 1) * d * d]),
                    p.chol[c * d * d..(c + 1) * d * d].to_vec(),
                )
            })
            .collect();
        let sum: f64 = weights.iter().sum();
        Gmm::from_parts(weights.iter().map(|w| w / sum).collect(), comps)
    }
}

/// Per-label counts, means and (upper-triangle) scatter sums `Σ (x − m)(x − m)ᵀ` of hard-labelled
/// rows, in sample order; `DC > 0` fixes the dimension at compile time (`DC = 0`: any `d`).
fn label_moments<const DC: usize>(
    rows: &[f64],
    labels: &[usize],
    d: usize,
    counts: &mut [usize],
    means: &mut [f64],
    covs: &mut [f64],
) {
    let d = if DC > 0 { DC } else { d };
    for (x, &l) in rows.chunks_exact(d).zip(labels) {
        counts[l] += 1;
        let m = &mut means[l * d..(l + 1) * d];
        for a in 0..d {
            m[a] += x[a];
        }
    }
    for (c, &count) in counts.iter().enumerate() {
        if count > 0 {
            for a in 0..d {
                means[c * d + a] /= count as f64;
            }
        }
    }
    for (x, &l) in rows.chunks_exact(d).zip(labels) {
        let cov = &mut covs[l * d * d..(l + 1) * d * d];
        let m = &means[l * d..(l + 1) * d];
        for a in 0..d {
            let da = x[a] - m[a];
            for b in a..d {
                cov[a * d + b] += da * (x[b] - m[b]);
            }
        }
    }
}

/// Cholesky of `cov` (row-major), adding the smallest jitter `tr(Σ)/D · 10^(−10+j)` that makes
/// it SPD and recording it.
pub(crate) fn factor_with_jitter(
    cov: &[f64],
    d: usize,
    component: usize,
    iteration: usize,
    events: &mut Vec<JitterEvent>,
) -> Result<(Vec<f64>, f64)> {
    let mut l = cov.to_vec();
    let Err((_, mut min_pivot)) = linalg::cholesky_in_place(&mut l, d) else {
        return Ok((l, 0.0));
    };
    let scale = (0..d).map(|a| cov[a * d + a]).sum::<f64>() / d as f64;
    let mut jitter = 0.0;
    if scale > 0.0 && scale.is_finite() {
        for j in 0..JITTER_STEPS {
            jitter = scale * 10f64.powi(-10 + j);
            l.copy_from_slice(cov);
            for a in 0..d {
                l[a * d + a] += jitter;
            }
            match linalg::cholesky_in_place(&mut l, d) {
                Ok(()) => {
                    events.push(JitterEvent {
                        iteration,
                        component,
                        jitter,
                    });
                    return Ok((l, jitter));
                }
                Err((_, p)) => min_pivot = p,
            }
        }
    }
    Err(GmmError::SingularCovariance {
        component,
        iteration,
        jitter,
        min_pivot,
    })
}

/// Per-column variances (two-pass).
fn column_variances(rows: &[f64], d: usize) -> Vec<f64> {
    let n = (rows.len() / d) as f64;
    let mut mean = vec![0.0; d];
    for x in rows.chunks_exact(d) {
        for a in 0..d {
            mean[a] += x[a];
        }
    }
    mean.iter_mut().for_each(|m| *m /= n);
    let mut var = vec![0.0; d];
    for x in rows.chunks_exact(d) {
        for a in 0..d {
            var[a] += (x[a] - mean[a]).powi(2);
        }
    }
    var.iter_mut().for_each(|v| *v /= n);
    var
}

/// Equal-width bins of column `t` over its range.
pub(crate) fn time_bin_labels(rows: &[f64], d: usize, k: usize, t: usize) -> Result<Vec<usize>> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for x in rows.chunks_exact(d) {
        lo = lo.min(x[t]);
        hi = hi.max(x[t]);
    }
    if hi <= lo {
        return Err(GmmError::ConstantDimension { dim: t, value: lo });
    }
    let scale = k as f64 / (hi - lo);
    Ok(rows
        .chunks_exact(d)
        .map(|x| (((x[t] - lo) * scale) as usize).min(k - 1))
        .collect())
}

fn dist2(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// `d2_i = min(d2_i, |x_i − c|²)` over the rows, with fixed-size loops for `D ≤ 4` (the same
/// sums in the same order as [`dist2`]).
fn min_dist2(rows: &[f64], d: usize, c: &[f64], d2: &mut [f64]) {
    fn fixed<const D: usize>(rows: &[f64], c: &[f64], d2: &mut [f64]) {
        let c: [f64; D] = std::array::from_fn(|a| c[a]);
        for (x, v) in rows.chunks_exact(D).zip(d2.iter_mut()) {
            let mut s = (x[0] - c[0]) * (x[0] - c[0]);
            for a in 1..D {
                s += (x[a] - c[a]) * (x[a] - c[a]);
            }
            *v = v.min(s);
        }
    }
    match d {
        1 => fixed::<1>(rows, c, d2),
        2 => fixed::<2>(rows, c, d2),
        3 => fixed::<3>(rows, c, d2),
        4 => fixed::<4>(rows, c, d2),
        _ => {
            for (x, v) in rows.chunks_exact(d).zip(d2.iter_mut()) {
                *v = v.min(dist2(x, c));
            }
        }
    }
}

/// Lloyd's sums of one chunk: per row, its cluster's count and coordinate sums, in row
/// order; unrolled for `d ≤ 4` with the same additions in the same order as
/// [`lloyd_sums_any`].
fn lloyd_sums(chunk: &[f64], labels: &[usize], sums: &mut [f64], counts: &mut [usize], d: usize) {
    match d {
        1 => lloyd_sums_fixed::<1>(chunk, labels, sums, counts),
        2 => lloyd_sums_fixed::<2>(chunk, labels, sums, counts),
        3 => lloyd_sums_fixed::<3>(chunk, labels, sums, counts),
        4 => lloyd_sums_fixed::<4>(chunk, labels, sums, counts),
        _ => lloyd_sums_any(chunk, labels, sums, counts, d),
    }
}

/// [`lloyd_sums`] for any `d`.
fn lloyd_sums_any(
    chunk: &[f64],
    labels: &[usize],
    sums: &mut [f64],
    counts: &mut [usize],
    d: usize,
) {
    for (x, &c) in chunk.chunks_exact(d).zip(labels) {
        counts[c] += 1;
        for a in 0..d {
            sums[c * d + a] += x[a];
        }
    }
}

/// [`lloyd_sums`] for fixed `D`.
fn lloyd_sums_fixed<const D: usize>(
    chunk: &[f64],
    labels: &[usize],
    sums: &mut [f64],
    counts: &mut [usize],
) {
    for (x, &c) in chunk.chunks_exact(D).zip(labels) {
        counts[c] += 1;
        let s: &mut [f64; D] = (&mut sums[c * D..(c + 1) * D])
            .try_into()
            .expect("D sums per cluster");
        for a in 0..D {
            s[a] += x[a];
        }
    }
}

/// k-means++ seeding (Arthur & Vassilvitskii 2007): `k` centres (`k × d` row-major) drawn
/// from `rng`, each with probability proportional to the squared distance to the nearest
/// centre drawn so far.
fn kmeans_pp_centres(rows: &[f64], d: usize, k: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let n = rows.len() / d;
    let row = |i: usize| &rows[i * d..(i + 1) * d];
    let mut centres = Vec::with_capacity(k * d);
    let first = rng.random_range(0..n);
    centres.extend_from_slice(row(first));
    let mut d2 = vec![f64::INFINITY; n];
    min_dist2(rows, d, row(first), &mut d2);
    for _ in 1..k {
        let total: f64 = d2.iter().sum();
        let pick = if total > 0.0 {
            let u = rng.random::<f64>() * total;
            let mut acc = 0.0;
            let mut pick = n - 1;
            for (i, v) in d2.iter().enumerate() {
                acc += v;
                if acc > u && *v > 0.0 {
                    pick = i;
                    break;
                }
            }
            pick
        } else {
            rng.random_range(0..n)
        };
        let c = row(pick).to_vec();
        min_dist2(rows, d, &c, &mut d2);
        centres.extend_from_slice(&c);
    }
    centres
}

/// Lloyd's update: every cluster with members moves to its members' mean (`sums / counts`);
/// an empty one stays where it is.
fn lloyd_centres(centres: &mut [f64], sums: &[f64], counts: &[usize], d: usize) {
    for (c, &count) in counts.iter().enumerate() {
        if count > 0 {
            for a in 0..d {
                centres[c * d + a] = sums[c * d + a] / count as f64;
            }
        }
    }
}

/// k-means++ seeding then up to `iters` Lloyd iterations; returns the final labels.
fn kmeans_labels(
    rows: &[f64],
    d: usize,
    k: usize,
    iters: usize,
    rng: &mut ChaCha8Rng,
    parallel: bool,
) -> Vec<usize> {
    let n = rows.len() / d;
    let mut centres = kmeans_pp_centres(rows, d, k, rng);
    let mut labels = vec![usize::MAX; n];
    for it in 0..=iters {
        let parts = kernel::map_chunks(rows, d, parallel, |sc, first, chunk| {
            let mut sums = vec![0.0; k * d];
            let mut counts = vec![0usize; k];
            let mut lab = vec![0usize; chunk.len() / d];
            kernel::nearest_centres(kernel::Simd::Auto, &centres, d, chunk, &mut lab, sc);
            lloyd_sums(chunk, &lab, &mut sums, &mut counts, d);
            (first, lab, sums, counts)
        });
        let mut changed = false;
        let mut sums = vec![0.0; k * d];
        let mut counts = vec![0usize; k];
        for (first, lab, s, c) in parts {
            for (j, l) in lab.into_iter().enumerate() {
                changed |= labels[first + j] != l;
                labels[first + j] = l;
            }
            sums.iter_mut().zip(&s).for_each(|(a, b)| *a += b);
            counts.iter_mut().zip(&c).for_each(|(a, b)| *a += b);
        }
        if !changed || it == iters {
            break;
        }
        lloyd_centres(&mut centres, &sums, &counts, d);
    }
    labels
}

#[cfg(test)]
mod tests;
