//! Parameters, demonstrations, the fitted model and its EM (Calinon 2016, TP-GMM learning).

use chacha20::ChaCha8Rng;
use nalgebra::{DMatrix, DVector};
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::linalg::{self, Dim, with_dim};
use crate::{Frame, TpGmmError};
use mp_gmm::Gaussian;

/// How EM is initialised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum TpGmmInit {
    /// Split the time range into K equal bins; each bin's samples give one component's
    /// per-frame mean and covariance, priors ∝ bin counts (pbdlib `init_tensorGMM_timeBased`).
    #[default]
    TimeBins,
    /// k-means (k-means++ seeding with [`TpGmmParams::seed`], Lloyd iterations) on the samples'
    /// concatenated frame coordinates (pbdlib `init_tensorGMM_kmeans`).
    KMeans,
    /// Split every demonstration into K runs of consecutive samples, at sample indices
    /// `round(i · n / K)` (ties to even), `i = 0..=K`, for a demonstration of `n` samples; bin
    /// i of every demonstration gives component i's moments, priors ∝ bin counts
    /// (pbdlib-python `GMM.init_hmm_kbins`, `pbdlib/gmm.py:374-424` at 4124b95). Unlike
    /// [`TpGmmInit::TimeBins`] it splits by sample index, not by time value, so each
    /// demonstration contributes to every bin whatever its time range.
    SampleBins,
}

/// Hyper-parameters of [`TpGmm`] (params-then-fit).
///
/// Two named settings: [`TpGmmParams::default`] follows pbdlib-matlab (`EM_tensorGMM.m`,
/// `init_tensorGMM_timeBased.m`: regularisation 1e-8 per M-step, 1e-4 at initialisation, at
/// most 100 iterations) with K = 3 as in the paper's Sec. 5.1; [`TpGmmParams::pbdlib`]
/// reproduces pbdlib-python's TP-GMM as issue 12 calls it (1e-5 at initialisation and every
/// M-step, at most 500 iterations, sample-index bins), cross-checked against pbdlib-python
/// (`src/tests_pbdlib.rs`). Both stop when the mean log-likelihood per sample gains less
/// than 1e-5.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct TpGmmParams {
    /// Number of components K. Default 3 (paper Sec. 5.1: "three GMM components").
    pub n_components: usize,
    /// `reg_covar · I` is added to every covariance after each M-step (finite, ≥ 0). Default
    /// 1e-8 (pbdlib-matlab `params_diagRegFact` of `EM_tensorGMM.m`).
    pub reg_covar: f64,
    /// `init_reg · I` is added to the initial covariances (finite, ≥ 0). Default 1e-4
    /// (pbdlib-matlab `diagRegularizationFactor` of the initialisers).
    pub init_reg: f64,
    /// Stop when the mean log-likelihood per sample rises by less than `tol` from one
    /// iteration to the next (a fall stops too), checked from iteration `min_iter + 1` on
    /// (finite, ≥ 0). Default 1e-5 (pbdlib `maxDiffLL` / `minstepsize`).
    pub tol: f64,
    /// The first `min_iter` iterations never stop: the `tol` test runs at 1-based iterations
    /// `it > min_iter`, as pbdlib-matlab's `nbIter > nbMinSteps`. Default 5 (pbdlib-matlab
    /// `nbMinSteps`). pbdlib-python's `nb_min_steps = 5` tests its 0-based iteration index
    /// (`it > nb_min_steps`, `pbdlib/gmm.py:360`), i.e. `min_iter = 6` here. `min_iter ≥
    /// max_iter` runs exactly `max_iter` iterations.
    pub min_iter: usize,
    /// Maximum number of EM iterations (≥ 1). Default 100 (pbdlib `nbMaxSteps` / `maxiter`).
    pub max_iter: usize,
    /// Initialisation. Default [`TpGmmInit::TimeBins`] (as pbdlib's time-driven TP-GMR demos).
    pub init: TpGmmInit,
    /// Seed of the k-means initialisation (unused by the bins). Default 0.
    pub seed: u64,
}

impl Default for TpGmmParams {
    fn default() -> Self {
        Self {
            n_components: 3,
            reg_covar: 1e-8,
            init_reg: 1e-4,
            tol: 1e-5,
            min_iter: 5,
            max_iter: 100,
            init: TpGmmInit::TimeBins,
            seed: 0,
        }
    }
}

impl TpGmmParams {
    /// The defaults with `n_components` components.
    ///
    /// ```
    /// let p = mp_tpgmm::TpGmmParams::new(5);
    /// assert_eq!(p.n_components, 5);
    /// ```
    pub fn new(n_components: usize) -> Self {
        Self {
            n_components,
            ..Self::default()
        }
    }

    /// pbdlib-python's TP-GMM (nag92/pbdlib-python at 4124b95) with issue 12's settings: K = 3,
    /// [`TpGmmInit::SampleBins`] (`GMM.init_hmm_kbins`, `pbdlib/gmm.py:374`) with `1e-5 · I`
    /// added to the initial covariances (`gmm.py:415`), EM (`GMM.em`, `gmm.py:275`) adding
    /// `1e-5 · I` after every M-step (`gmm.py:344`), stopping once the mean log-likelihood
    /// gains less than 1e-5 (`minstepsize`, its default, `gmm.py:275`; test at `gmm.py:358-361`)
    /// after `nb_min_steps = 5` (`gmm.py:300`, a 0-based index: `min_iter = 6` here), at most
    /// 500 iterations.
    ///
    /// The regularisation and the cap are arguments of pbdlib's calls, not its defaults: `em`
    /// defaults to `reg=1e-8, maxiter=100` (`gmm.py:275`), and a float `reg` is read as a
    /// standard deviation and squared (`pbdlib/model.py:82-83`), so 1e-5 is added only when
    /// passed as a matrix (`model.py:80-81`); `init_hmm_kbins` adds its `reg` unsquared
    /// (`gmm.py:415`).
    ///
    /// ```
    /// use mp_tpgmm::{TpGmmInit, TpGmmParams};
    /// let p = TpGmmParams::pbdlib();
    /// assert_eq!((p.reg_covar, p.init_reg, p.tol), (1e-5, 1e-5, 1e-5));
    /// assert_eq!((p.min_iter, p.max_iter, p.init), (6, 500, TpGmmInit::SampleBins));
    /// ```
    pub fn pbdlib() -> Self {
        Self {
            n_components: 3,
            reg_covar: 1e-5,
            init_reg: 1e-5,
            tol: 1e-5,
            min_iter: 6,
            max_iter: 500,
            init: TpGmmInit::SampleBins,
            seed: 0,
        }
    }
}

/// One demonstration: samples `[t, x…]` (one row per time step) and the P task frames in which
/// it was observed (constant over the demonstration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TpDemonstration {
    /// `n_samples × dim`, column 0 is time.
    pub samples: DMatrix<f64>,
    /// The P frames `{A_j, b_j}`.
    pub frames: Vec<Frame>,
}

impl TpDemonstration {
    /// A demonstration from its parts (validated by [`TpGmmParams::fit`]).
    pub fn new(samples: DMatrix<f64>, frames: Vec<Frame>) -> Self {
        Self { samples, frames }
    }
}

/// One TP-GMM component: its prior and one Gaussian per frame, in that frame's coordinates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TpComponent {
    /// Prior π_k.
    pub weight: f64,
    /// `local[j] = N(μ_k⁽ʲ⁾, Σ_k⁽ʲ⁾)` in frame j.
    pub local: Vec<Gaussian>,
}

/// What the fit did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TpGmmReport {
    /// EM iterations run.
    pub n_iter: usize,
    /// Whether the `tol` criterion was met before `max_iter`.
    pub converged: bool,
    /// Mean log-likelihood per sample at each iteration's E-step (the TP-GMM likelihood: the
    /// product of the per-frame densities, as pbdlib's).
    pub log_likelihood_trace: Vec<f64>,
    /// Mean log-likelihood per sample of the returned parameters.
    pub final_log_likelihood: f64,
    /// Initialisation used.
    pub init: TpGmmInit,
    /// Regularisation added to covariances after each M-step.
    pub reg_covar: f64,
    /// Regularisation added to the initial covariances.
    pub init_reg: f64,
    /// Largest Cholesky jitter added in an E-step (0 if never needed).
    pub max_jitter: f64,
    /// Number of E-step factorisations that needed jitter.
    pub n_jittered: usize,
    /// Demonstrations used.
    pub n_demos: usize,
    /// Samples over all demonstrations.
    pub n_samples: usize,
}

/// A fitted task-parametrised GMM: K components, each with a prior and P local Gaussians of
/// dimension `dim` (time first). Build with [`TpGmmParams::fit`]; reproduce with
/// [`TpGmm::reproduce`].
///
/// ```
/// use mp_tpgmm::synthetic::{PlanarTask, demos_of};
/// use mp_tpgmm::TpGmmParams;
/// // a unit-length straight move along the start frame's heading, ending in the end frame;
/// // four demonstrations at different placements
/// let task = |x: f64, y: f64, a: f64| PlanarTask {
///     start_xy: [x, y],
///     start_angle_rad: a,
///     end_xy: [x + a.cos(), y + a.sin()],
///     end_angle_rad: a,
/// };
/// let tasks = [task(0.0, 0.0, 0.0), task(1.0, 2.0, 1.0), task(-1.0, 0.5, 2.0), task(0.5, -1.0, -1.0)];
/// let demos = demos_of(&tasks, 100, 0.005, 1);
/// let model = TpGmmParams::default().fit(&demos).unwrap();
/// let new = task(3.0, 3.0, 2.5);
/// let r = model.reproduce(&new.frames(), &[0.0, 0.5, 1.0]).unwrap();
/// for (step, t) in [0.0, 0.5, 1.0].into_iter().enumerate() {
///     let p = new.path(t);
///     assert!((r.mean(step)[0] - p[0]).abs() < 0.02 && (r.mean(step)[1] - p[1]).abs() < 0.02);
/// }
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TpGmm {
    dim: usize,
    n_frames: usize,
    components: Vec<TpComponent>,
    report: TpGmmReport,
}

impl TpGmm {
    /// A model from given components (e.g. to evaluate a hand-built model); the report is empty.
    ///
    /// # Errors
    /// [`TpGmmError::InconsistentModel`] if there are no components or frames, the weights are
    /// not positive and finite, or the local Gaussians' sizes differ.
    pub fn from_components(components: Vec<TpComponent>) -> Result<Self, TpGmmError> {
        let dim = components
            .first()
            .and_then(|c| c.local.first())
            .map_or(0, Gaussian::dim);
        let n_frames = components.first().map_or(0, |c| c.local.len());
        let model = Self {
            dim,
            n_frames,
            components,
            report: TpGmmReport {
                n_iter: 0,
                converged: false,
                log_likelihood_trace: Vec::new(),
                final_log_likelihood: f64::NAN,
                init: TpGmmInit::TimeBins,
                reg_covar: 0.0,
                init_reg: 0.0,
                max_jitter: 0.0,
                n_jittered: 0,
                n_demos: 0,
                n_samples: 0,
            },
        };
        model.check_consistent()?;
        Ok(model)
    }

    /// Dimension of the samples (time + outputs).
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of frames P.
    pub fn n_frames(&self) -> usize {
        self.n_frames
    }

    /// Number of components K.
    pub fn n_components(&self) -> usize {
        self.components.len()
    }

    /// The components (prior and per-frame local Gaussians).
    pub fn components(&self) -> &[TpComponent] {
        &self.components
    }

    /// What the fit did (iterations, convergence, likelihood trace, regularisation, jitter).
    pub fn report(&self) -> &TpGmmReport {
        &self.report
    }

    /// Checks the invariants a deserialised model might break.
    pub(crate) fn check_consistent(&self) -> Result<(), TpGmmError> {
        let bad = |reason| Err(TpGmmError::InconsistentModel { reason });
        if self.components.is_empty() {
            return bad("no components");
        }
        if self.n_frames == 0 {
            return bad("no frames");
        }
        if self.dim < 2 {
            return bad("dimension below 2 (time + output)");
        }
        for c in &self.components {
            if !(c.weight.is_finite() && c.weight > 0.0) {
                return bad("component weight not positive and finite");
            }
            if c.local.len() != self.n_frames {
                return bad("components disagree on the number of frames");
            }
            if c.local.iter().any(|g| g.dim() != self.dim) {
                return bad("local Gaussians disagree on the dimension");
            }
        }
        Ok(())
    }
}

impl TpGmmParams {
    pub(crate) fn validate(&self) -> Result<(), TpGmmError> {
        let bad = |name, value| Err(TpGmmError::InvalidParam { name, value });
        if self.n_components == 0 {
            return bad("n_components", 0.0);
        }
        if !(self.reg_covar.is_finite() && self.reg_covar >= 0.0) {
            return bad("reg_covar", self.reg_covar);
        }
        if !(self.init_reg.is_finite() && self.init_reg >= 0.0) {
            return bad("init_reg", self.init_reg);
        }
        if !(self.tol.is_finite() && self.tol >= 0.0) {
            return bad("tol", self.tol);
        }
        if self.max_iter == 0 {
            return bad("max_iter", 0.0);
        }
        Ok(())
    }

    /// Fits a TP-GMM to demonstrations that each carry the same number P of frames: projects
    /// every sample into every frame (`ξ⁽ʲ⁾ = A_j⁻¹ (ξ − b_j)`), initialises (time bins or
    /// k-means), then runs EM over all frames at once in log space: the E-step multiplies the
    /// per-frame likelihoods, `γ_{n,k} ∝ π_k Π_j N(ξ_n⁽ʲ⁾ | μ_k⁽ʲ⁾, Σ_k⁽ʲ⁾)`; the M-step updates
    /// π_k and every frame's `μ_k⁽ʲ⁾`, `Σ_k⁽ʲ⁾ + reg_covar · I` (Calinon 2016).
    ///
    /// Cost: O(max_iter · N · K · P · dim²) time, O(N · (P · dim + K)) memory; no allocation
    /// inside the EM loop.
    ///
    /// # Errors
    /// Invalid parameters, no/empty demonstrations, mismatched dimensions or frame counts,
    /// non-finite samples or frames, singular or time-mixing frames, too few samples, an empty
    /// initial cluster, a collapsed component or a covariance that stays non-SPD after jitter:
    /// see [`TpGmmError`].
    pub fn fit(&self, demos: &[TpDemonstration]) -> Result<TpGmm, TpGmmError> {
        self.validate()?;
        let (dim, n_frames, n_samples) = validate_demos(demos)?;
        if n_samples < self.n_components {
            return Err(TpGmmError::TooFewSamples {
                n_samples,
                n_components: self.n_components,
            });
        }
        let data = project(demos, dim, n_frames, n_samples);
        let mut em = Em::new(dim, self.n_components, n_frames, &data, demo_lengths(demos));
        let report = with_dim!(dim, s => em.run(s, self, demos.len()))?;
        em.into_model(report)
    }
}

/// The initial components (after time bins / k-means, before any EM iteration), for tests.
#[cfg(test)]
pub(crate) fn initial_components(
    params: &TpGmmParams,
    demos: &[TpDemonstration],
) -> Result<Vec<TpComponent>, TpGmmError> {
    let (dim, n_frames, n_samples) = validate_demos(demos)?;
    let data = project(demos, dim, n_frames, n_samples);
    let mut em = Em::new(
        dim,
        params.n_components,
        n_frames,
        &data,
        demo_lengths(demos),
    );
    with_dim!(dim, s => em.init(s, params))?;
    em.components()
}

/// [`TpGmmParams::fit`] with the run-time-dimension kernels forced, for tests.
#[cfg(test)]
pub(crate) fn fit_dyn(
    params: &TpGmmParams,
    demos: &[TpDemonstration],
) -> Result<TpGmm, TpGmmError> {
    let (dim, n_frames, n_samples) = validate_demos(demos)?;
    let data = project(demos, dim, n_frames, n_samples);
    let mut em = Em::new(
        dim,
        params.n_components,
        n_frames,
        &data,
        demo_lengths(demos),
    );
    let report = em.run(linalg::Dyn(dim), params, demos.len())?;
    em.into_model(report)
}

/// Number of samples of each demonstration.
fn demo_lengths(demos: &[TpDemonstration]) -> Vec<usize> {
    demos.iter().map(|d| d.samples.nrows()).collect()
}

/// Validates the demonstrations; returns (dim, P, total samples).
fn validate_demos(demos: &[TpDemonstration]) -> Result<(usize, usize, usize), TpGmmError> {
    let first = demos.first().ok_or(TpGmmError::NoDemonstrations)?;
    let dim = first.samples.ncols();
    if dim < 2 {
        return Err(TpGmmError::TooFewColumns { found: dim });
    }
    let n_frames = first.frames.len();
    if n_frames == 0 {
        return Err(TpGmmError::NoFrames);
    }
    let mut n_samples = 0;
    for (d, demo) in demos.iter().enumerate() {
        let (rows, cols) = demo.samples.shape();
        if rows == 0 {
            return Err(TpGmmError::EmptyDemonstration { demo: d });
        }
        if cols != dim {
            return Err(TpGmmError::DimensionMismatch {
                demo: d,
                expected: dim,
                found: cols,
            });
        }
        if demo.frames.len() != n_frames {
            return Err(TpGmmError::FrameCountMismatch {
                demo: Some(d),
                expected: n_frames,
                found: demo.frames.len(),
            });
        }
        if let Some(pos) = demo.samples.iter().position(|v| !v.is_finite()) {
            return Err(TpGmmError::NonFiniteSample {
                demo: d,
                sample: pos % rows,
                column: pos / rows,
            });
        }
        for (j, f) in demo.frames.iter().enumerate() {
            f.validate(dim, Some(d), j)?;
        }
        n_samples += rows;
    }
    Ok((dim, n_frames, n_samples))
}

/// Samples in every frame, structure of arrays: `data[(j · dim + i) · N + n]` = coordinate i
/// of sample n in frame j (so the E- and M-step loops run over contiguous samples).
fn project(demos: &[TpDemonstration], dim: usize, n_frames: usize, n_samples: usize) -> Vec<f64> {
    let mut data = vec![0.0; n_frames * n_samples * dim];
    let mut offset = 0;
    for demo in demos {
        let rows = demo.samples.nrows();
        let global = demo.samples.transpose(); // dim × rows, one sample per column
        for (j, f) in demo.frames.iter().enumerate() {
            let mut rhs = global.clone();
            for mut col in rhs.column_iter_mut() {
                col -= &f.b;
            }
            // validated invertible (rcond >= 1e-12), so the LU solve succeeds
            let local = f.a.clone().lu().solve(&rhs).unwrap_or(rhs);
            for i in 0..dim {
                let dst = &mut data[(j * dim + i) * n_samples + offset..][..rows];
                for (v, x) in dst.iter_mut().zip(local.row(i).iter()) {
                    *v = *x;
                }
            }
        }
        offset += rows;
    }
    data
}

/// `Σ a_i` with four independent accumulators.
#[inline]
fn sum(a: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let c = a.chunks_exact(4);
    let tail: f64 = c.remainder().iter().sum();
    for x in c {
        for l in 0..4 {
            acc[l] += x[l];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Writes `resp[c · n + t] = base[c] − ½ Σ_j |L_cj⁻¹ (x_t⁽ʲ⁾ − μ_cj)|²` for all samples t.
/// `samples` is sample-major per frame (`[(j · n + t) · d + i]`); one pass per (component,
/// frame) over contiguous samples, which the compiler vectorises for fixed dimensions (the
/// whitened residual stays in registers). A free function over slices, so nothing aliases.
#[allow(clippy::too_many_arguments)]
fn log_densities<S: Dim>(
    s: S,
    samples: &[f64],
    n: usize,
    p: usize,
    mu: &[f64],
    chol: &[f64],
    inv_diag: &[f64],
    base: &[f64],
    resp: &mut [f64],
) {
    let d = s.get();
    let dd = d * d;
    let mut ybuf = s.buf(d);
    for (c, &b) in base.iter().enumerate() {
        let row = &mut resp[c * n..(c + 1) * n];
        row.fill(b);
        for j in 0..p {
            let kj = c * p + j;
            let l = &chol[kj * dd..(kj + 1) * dd];
            let m = &mu[kj * d..(kj + 1) * d];
            let inv = &inv_diag[kj * d..(kj + 1) * d];
            let x = &samples[j * n * d..(j + 1) * n * d];
            for (r, xt) in row.iter_mut().zip(x.chunks_exact(d)) {
                let y = ybuf.as_mut();
                let mut q = 0.0;
                for i in 0..d {
                    let mut z = xt[i] - m[i];
                    for k in 0..i {
                        z -= l[i + k * d] * y[k];
                    }
                    let v = z * inv[i];
                    y[i] = v;
                    q += v * v;
                }
                *r -= 0.5 * q;
            }
        }
    }
}

/// `Σ a_i b_i` with eight independent accumulators (vectorised, latency hidden; fixed
/// summation order, so results are deterministic).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (ca, ra) = a[..n].as_chunks::<8>();
    let (cb, rb) = b[..n].as_chunks::<8>();
    let mut acc = [0.0; 8];
    for (x, y) in ca.iter().zip(cb) {
        for l in 0..8 {
            acc[l] += x[l] * y[l];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

/// Per frame, the data's coordinate means `shift` (`p × d`) and the fixed per-sample moment
/// rows `[z_0 … z_{d−1}, z_a z_b (a ≥ b, column by column)]` of `z = x − shift`
/// (`moments[(j · n_mom + q) · n + t]`), so that every M-step is dot products with the
/// responsibilities.
fn sample_moments(data: &[f64], d: usize, p: usize, n: usize) -> (Vec<f64>, Vec<f64>) {
    let n_mom = d + d * (d + 1) / 2;
    let mut shift = vec![0.0; p * d];
    let mut moments = vec![0.0; p * n_mom * n];
    for j in 0..p {
        for i in 0..d {
            let x = &data[(j * d + i) * n..][..n];
            let m = sum(x) / n as f64;
            shift[j * d + i] = m;
            for (z, v) in moments[(j * n_mom + i) * n..][..n].iter_mut().zip(x) {
                *z = v - m;
            }
        }
        let mut q = d;
        for b in 0..d {
            for a in b..d {
                let (head, tail) = moments.split_at_mut((j * n_mom + q) * n);
                let za = &head[(j * n_mom + a) * n..][..n];
                let zb = &head[(j * n_mom + b) * n..][..n];
                for ((o, x), y) in tail[..n].iter_mut().zip(za).zip(zb) {
                    *o = x * y;
                }
                q += 1;
            }
        }
    }
    (shift, moments)
}

/// EM state: flat buffers, reused across iterations (nothing allocates inside the loop).
struct Em<'a> {
    d: usize,
    k: usize,
    p: usize,
    n: usize,
    /// Projected samples, see [`project`].
    data: &'a [f64],
    /// Samples per demonstration (consecutive in `data`).
    lengths: Vec<usize>,
    /// The same samples, sample-major per frame: `samples[(j · n + t) · d + i]` (E-step).
    samples: Vec<f64>,
    /// Per-frame coordinate means and fixed moment rows, see [`sample_moments`].
    shift: Vec<f64>,
    moments: Vec<f64>,
    log_w: Vec<f64>,
    /// `mu[(c · p + j) · d + i]`.
    mu: Vec<f64>,
    /// Column-major `d × d` blocks, same order as `mu`.
    cov: Vec<f64>,
    chol: Vec<f64>,
    log_norm: Vec<f64>,
    /// `resp[c · n + s]`: log-responsibilities during the E-step, then responsibilities.
    resp: Vec<f64>,
    /// Per-sample scratch (sums of exponentials).
    work: Vec<f64>,
    /// Per-sample scratch (max, then sum of exponentials); its first K entries hold the
    /// per-component constants at the start of the E-step (N ≥ K).
    col: Vec<f64>,
    /// `1 / L_ii` of the Cholesky factors, same order as `mu`.
    inv_diag: Vec<f64>,
    max_jitter: f64,
    n_jittered: usize,
}

impl<'a> Em<'a> {
    fn new(d: usize, k: usize, p: usize, data: &'a [f64], lengths: Vec<usize>) -> Self {
        let n = lengths.iter().sum();
        let (shift, moments) = sample_moments(data, d, p, n);
        let mut samples = vec![0.0; p * n * d];
        for j in 0..p {
            for i in 0..d {
                for (t, v) in data[(j * d + i) * n..][..n].iter().enumerate() {
                    samples[(j * n + t) * d + i] = *v;
                }
            }
        }
        Self {
            samples,
            d,
            k,
            p,
            n,
            data,
            lengths,
            shift,
            moments,
            log_w: vec![0.0; k],
            mu: vec![0.0; k * p * d],
            cov: vec![0.0; k * p * d * d],
            chol: vec![0.0; k * p * d * d],
            log_norm: vec![0.0; k * p],
            resp: vec![0.0; n * k],
            work: vec![0.0; n],
            col: vec![0.0; n],
            inv_diag: vec![0.0; k * p * d],
            max_jitter: 0.0,
            n_jittered: 0,
        }
    }

    fn run<S: Dim>(
        &mut self,
        s: S,
        params: &TpGmmParams,
        n_demos: usize,
    ) -> Result<TpGmmReport, TpGmmError> {
        self.init(s, params)?;
        let mut trace = Vec::with_capacity(params.max_iter);
        let mut converged = false;
        let mut n_iter = 0;
        for it in 1..=params.max_iter {
            let ll = self.e_step(s, it)?;
            trace.push(ll);
            self.m_step(s, params.reg_covar, 0.0, it)?;
            n_iter = it;
            if it > params.min_iter && it >= 2 && ll - trace[it - 2] < params.tol {
                converged = true;
                break;
            }
        }
        let final_log_likelihood = self.e_step(s, n_iter + 1)?;
        Ok(TpGmmReport {
            n_iter,
            converged,
            log_likelihood_trace: trace,
            final_log_likelihood,
            init: params.init,
            reg_covar: params.reg_covar,
            init_reg: params.init_reg,
            max_jitter: self.max_jitter,
            n_jittered: self.n_jittered,
            n_demos,
            n_samples: self.n,
        })
    }

    /// Initial parameters: hard labels, then their moments (`N_k − 1` divisor) + `init_reg · I`.
    fn init<S: Dim>(&mut self, s: S, params: &TpGmmParams) -> Result<(), TpGmmError> {
        let labels = match params.init {
            TpGmmInit::TimeBins => self.time_bin_labels(),
            TpGmmInit::KMeans => self.kmeans_labels(params.seed),
            TpGmmInit::SampleBins => self.sample_bin_labels(),
        };
        self.resp.fill(0.0);
        for (i, &l) in labels.iter().enumerate() {
            self.resp[l * self.n + i] = 1.0;
        }
        self.m_step(s, params.init_reg, 1.0, 0)
    }

    /// Coordinate `i` of all samples in frame `j`.
    #[inline(always)]
    fn coord(&self, j: usize, i: usize) -> &'a [f64] {
        &self.data[(j * self.d + i) * self.n..][..self.n]
    }

    /// pbdlib's time-based initialisation, on this model's time column.
    fn time_bin_labels(&self) -> Vec<usize> {
        time_bin_labels(self.coord(0, 0), self.k)
    }

    /// pbdlib-python's k-bins over this model's demonstrations.
    fn sample_bin_labels(&self) -> Vec<usize> {
        sample_bin_labels(&self.lengths, self.k)
    }

    /// k-means on the concatenated frame coordinates.
    fn kmeans_labels(&self, seed: u64) -> Vec<usize> {
        let (n, p, d) = (self.n, self.p, self.d);
        let dz = p * d;
        let mut zs = vec![0.0; n * dz];
        for j in 0..p {
            for i in 0..d {
                for (t, v) in self.coord(j, i).iter().enumerate() {
                    zs[t * dz + j * d + i] = *v;
                }
            }
        }
        kmeans_labels(&zs, dz, self.k, seed)
    }

    /// E-step: `log γ_{n,c} = log π_c + Σ_j log N(ξ_n⁽ʲ⁾ | μ_c⁽ʲ⁾, Σ_c⁽ʲ⁾)` normalised by
    /// log-sum-exp over components; returns the mean log-likelihood per sample.
    fn e_step<S: Dim>(&mut self, s: S, n_iter: usize) -> Result<f64, TpGmmError> {
        let (d, k, p, n) = (s.get(), self.k, self.p, self.n);
        let dd = d * d;
        let c0 = -0.5 * d as f64 * (2.0 * std::f64::consts::PI).ln();
        for kj in 0..k * p {
            let block = kj * dd..(kj + 1) * dd;
            let jitter =
                linalg::cholesky_jitter(s, &self.cov[block.clone()], &mut self.chol[block.clone()])
                    .map_err(|pivot| TpGmmError::NotSpd {
                        component: kj / p,
                        frame: Some(kj % p),
                        min_pivot: pivot,
                    })?;
            if jitter > 0.0 {
                self.n_jittered += 1;
                self.max_jitter = self.max_jitter.max(jitter);
            }
            self.log_norm[kj] = c0 - linalg::half_log_det(s, &self.chol[block]);
        }
        for kj in 0..k * p {
            for i in 0..d {
                self.inv_diag[kj * d + i] = 1.0 / self.chol[kj * dd + i + i * d];
            }
        }
        for c in 0..k {
            self.col[c] = self.log_w[c] + (0..p).map(|j| self.log_norm[c * p + j]).sum::<f64>();
        }
        log_densities(
            s,
            &self.samples,
            n,
            p,
            &self.mu,
            &self.chol,
            &self.inv_diag,
            &self.col[..k],
            &mut self.resp,
        );
        // normalise per sample over components (log-sum-exp), column-wise passes
        let col = &mut self.col;
        col.copy_from_slice(&self.resp[..n]);
        for c in 1..k {
            for (m, r) in col.iter_mut().zip(&self.resp[c * n..(c + 1) * n]) {
                *m = m.max(*r);
            }
        }
        let work = &mut self.work[..n];
        work.fill(0.0);
        for c in 0..k {
            for ((r, m), acc) in self.resp[c * n..(c + 1) * n]
                .iter_mut()
                .zip(col.iter())
                .zip(work.iter_mut())
            {
                *r = linalg::exp_nonpos(*r - m);
                *acc += *r;
            }
        }
        // Σ_n (max_n + ln acc_n), with one logarithm per 16 samples (each acc_n ∈ [1, K], so
        // the products cannot overflow for K < 10¹⁹)
        let mut total: f64 = sum(col);
        for chunk in work.chunks(16) {
            total += chunk.iter().product::<f64>().ln();
        }
        for (m, acc) in col.iter_mut().zip(work.iter()) {
            *m = 1.0 / acc;
        }
        for c in 0..k {
            for (r, inv) in self.resp[c * n..(c + 1) * n].iter_mut().zip(col.iter()) {
                *r *= inv;
            }
        }
        if !total.is_finite() {
            return Err(TpGmmError::NonFiniteLikelihood {
                n_iter,
                value: total,
            });
        }
        Ok(total / n as f64)
    }

    /// M-step from the current responsibilities; covariances divided by `N_k − ddof` (ddof = 1
    /// for the unbiased initial covariances, as pbdlib's `cov`) plus `reg · I`.
    fn m_step<S: Dim>(
        &mut self,
        s: S,
        reg: f64,
        ddof: f64,
        n_iter: usize,
    ) -> Result<(), TpGmmError> {
        let (d, k, p, n) = (s.get(), self.k, self.p, self.n);
        let dd = d * d;
        let n_mom = d + d * (d + 1) / 2;
        let mut acc_buf = s.buf(n_mom);
        let acc = acc_buf.as_mut();
        for c in 0..k {
            let r = &self.resp[c * n..(c + 1) * n];
            let nk = sum(r);
            if nk.is_nan() || nk <= n as f64 * f64::EPSILON {
                return Err(if n_iter == 0 {
                    TpGmmError::EmptyInitCluster { component: c }
                } else {
                    TpGmmError::ComponentCollapsed {
                        component: c,
                        n_iter,
                        weight_sum: nk,
                    }
                });
            }
            self.log_w[c] = (nk / n as f64).ln();
            let denom = if nk - ddof > 0.0 { nk - ddof } else { nk };
            for j in 0..p {
                let kj = c * p + j;
                // Σ r (x−μ)(x−μ)ᵀ = Σ r z zᵀ − N_k δ δᵀ with z = x − shift, δ = μ − shift
                let rows = &self.moments[j * n_mom * n..(j + 1) * n_mom * n];
                for (q, a) in acc[..n_mom].iter_mut().enumerate() {
                    *a = dot(r, &rows[q * n..(q + 1) * n]);
                }
                let cov = &mut self.cov[kj * dd..(kj + 1) * dd];
                let mut q = d;
                for b in 0..d {
                    for a in b..d {
                        let (da, db) = (acc[a] / nk, acc[b] / nk);
                        let v = (acc[q] - nk * da * db) / denom;
                        cov[a + b * d] = v;
                        cov[b + a * d] = v;
                        q += 1;
                    }
                    cov[b + b * d] += reg;
                }
                let mu = &mut self.mu[kj * d..(kj + 1) * d];
                for ((m, sh), a) in mu
                    .iter_mut()
                    .zip(&self.shift[j * d..(j + 1) * d])
                    .zip(&acc[..d])
                {
                    *m = sh + a / nk;
                }
            }
        }
        Ok(())
    }

    /// The current parameters as (weights, per component the per-frame Gaussians).
    pub(crate) fn components(&self) -> Result<Vec<TpComponent>, TpGmmError> {
        let (d, p) = (self.d, self.p);
        (0..self.k)
            .map(|c| {
                let local = (0..p)
                    .map(|j| {
                        let kj = c * p + j;
                        Gaussian::new(
                            DVector::from_column_slice(&self.mu[kj * d..(kj + 1) * d]),
                            DMatrix::from_column_slice(
                                d,
                                d,
                                &self.cov[kj * d * d..(kj + 1) * d * d],
                            ),
                        )
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                Ok(TpComponent {
                    weight: self.log_w[c].exp(),
                    local,
                })
            })
            .collect()
    }

    fn into_model(self, report: TpGmmReport) -> Result<TpGmm, TpGmmError> {
        Ok(TpGmm {
            dim: self.d,
            n_frames: self.p,
            components: self.components()?,
            report,
        })
    }
}

/// pbdlib's time-based initialisation: K equal bins over [t_min, t_max] (the last bin
/// closed, so t_max is used).
pub(crate) fn time_bin_labels(time: &[f64], k: usize) -> Vec<usize> {
    let (lo, hi) = time
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &t| {
            (lo.min(t), hi.max(t))
        });
    let sep: Vec<f64> = (0..=k)
        .map(|i| lo + (hi - lo) * i as f64 / k as f64)
        .collect();
    time.iter()
        .map(|&t| {
            (0..k)
                .find(|&i| t >= sep[i] && t < sep[i + 1])
                .unwrap_or(k - 1)
        })
        .collect()
}

/// pbdlib-python's k-bins: per demonstration of `n` samples, bin i holds the samples
/// `round(i · n / K) .. round((i + 1) · n / K)` (numpy's `round(linspace(0, n, K + 1))`:
/// `i · (n / K)`, ties to even, the last edge exactly `n`).
pub(crate) fn sample_bin_labels(lengths: &[usize], k: usize) -> Vec<usize> {
    let mut labels = Vec::with_capacity(lengths.iter().sum());
    for &len in lengths {
        let step = len as f64 / k as f64;
        let edge = |i: usize| {
            if i == k {
                len
            } else {
                (i as f64 * step).round_ties_even() as usize
            }
        };
        for i in 0..k {
            let (lo, hi) = (edge(i), edge(i + 1));
            labels.extend(std::iter::repeat_n(i, hi.saturating_sub(lo)));
        }
    }
    labels
}

/// k-means++ seeding (seeded ChaCha8) then Lloyd iterations (at most 100) on `n` rows of
/// `dz` features (`zs`, row-major).
pub(crate) fn kmeans_labels(zs: &[f64], dz: usize, k: usize, seed: u64) -> Vec<usize> {
    let n = zs.len() / dz;
    let dist2 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f64>();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut centres = vec![0.0; k * dz];
    let first = rng.random_range(0..n);
    centres[..dz].copy_from_slice(&zs[first * dz..(first + 1) * dz]);
    let mut best = vec![f64::INFINITY; n];
    for c in 1..k {
        let prev = &centres[(c - 1) * dz..c * dz];
        for i in 0..n {
            best[i] = best[i].min(dist2(&zs[i * dz..(i + 1) * dz], prev));
        }
        let total: f64 = best.iter().sum();
        let pick = if total > 0.0 {
            let mut u = rng.random_range(0.0..total);
            let mut chosen = n - 1;
            for (i, b) in best.iter().enumerate() {
                if u < *b {
                    chosen = i;
                    break;
                }
                u -= b;
            }
            chosen
        } else {
            rng.random_range(0..n)
        };
        centres[c * dz..(c + 1) * dz].copy_from_slice(&zs[pick * dz..(pick + 1) * dz]);
    }
    let mut labels = vec![usize::MAX; n];
    let mut counts = vec![0usize; k];
    let mut sums = vec![0.0; k * dz];
    for _ in 0..100 {
        let mut changed = false;
        for i in 0..n {
            let zi = &zs[i * dz..(i + 1) * dz];
            let l = (0..k)
                .map(|c| (c, dist2(zi, &centres[c * dz..(c + 1) * dz])))
                .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a })
                .0;
            if labels[i] != l {
                labels[i] = l;
                changed = true;
            }
        }
        if !changed {
            break;
        }
        counts.fill(0);
        sums.fill(0.0);
        for i in 0..n {
            counts[labels[i]] += 1;
            let dst = &mut sums[labels[i] * dz..(labels[i] + 1) * dz];
            for (s, v) in dst.iter_mut().zip(&zs[i * dz..(i + 1) * dz]) {
                *s += v;
            }
        }
        for c in 0..k {
            if counts[c] > 0 {
                for q in 0..dz {
                    centres[c * dz + q] = sums[c * dz + q] / counts[c] as f64;
                }
            }
        }
    }
    labels
}
