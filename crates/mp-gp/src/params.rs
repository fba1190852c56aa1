//! Hyperparameter policy and evidence maximisation (Eqs. (12)-(14)) with L-BFGS in log space.

use std::cell::RefCell;

use argmin::core::{
    CostFunction, Error as ArgminError, Executor, Gradient, TerminationReason, TerminationStatus,
};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;
use chacha20::ChaCha8Rng;
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::bounded;
use crate::error::{GpError, Hyperparameter};
use crate::kernel::{self, Hyperparameters, Kernel};
use crate::lml::{self, Data, Workspace};
use crate::model::{FitReport, Gp};
use crate::scaling::OutputScaling;

/// Default bounds of an optimised hyperparameter, as scikit-learn's kernels (1e-5 … 1e5).
pub const DEFAULT_BOUNDS: (f64, f64) = (1e-5, 1e5);

/// Policy for one hyperparameter: kept at a value, or optimised within bounds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Tuning {
    /// Kept at this value (> 0; the noise variance may be 0).
    Fixed(f64),
    /// Optimised (in log space) within `0 < lower < upper < ∞`.
    Optimised {
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
}

impl Default for Tuning {
    /// Optimised within [`DEFAULT_BOUNDS`].
    fn default() -> Self {
        Self::Optimised {
            lower: DEFAULT_BOUNDS.0,
            upper: DEFAULT_BOUNDS.1,
        }
    }
}

impl Tuning {
    fn validate(self, hyperparameter: Hyperparameter) -> Result<(), GpError> {
        match self {
            Self::Fixed(value) => {
                let may_be_zero = matches!(
                    hyperparameter,
                    Hyperparameter::NoiseVariance
                        | Hyperparameter::BiasVariance
                        | Hyperparameter::SlopeVariance
                );
                let ok = value.is_finite() && (value > 0.0 || (value == 0.0 && may_be_zero));
                if ok {
                    Ok(())
                } else {
                    Err(GpError::InvalidHyperparameter {
                        hyperparameter,
                        value,
                    })
                }
            }
            Self::Optimised { lower, upper } => {
                if lower > 0.0 && lower < upper && upper.is_finite() {
                    Ok(())
                } else {
                    Err(GpError::InvalidBounds {
                        hyperparameter,
                        lower,
                        upper,
                    })
                }
            }
        }
    }
}

/// An explicit basis `h(x)` whose coefficients `b ~ N(0, B)` are marginalised into the covariance
/// (Rasmussen & Williams §2.7 with `b̄ = 0`).
///
/// The paper's GP has zero mean, so far from an expert's data its prediction returns to the
/// (scaled) output mean; with a linear basis it follows the trend of the data instead.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Basis {
    /// No basis: the zero-mean GP of the paper (default).
    #[default]
    None,
    /// `h(x) = [1, x_1..x_d]` with `B = diag(σ_b², σ_l², …, σ_l²)`: the covariance gains
    /// `σ_b² + σ_l² xᵀx'`. Each variance is fixed (0 switches its part off) or optimised
    /// like the other hyperparameters. The inputs are used as given: centring them near the
    /// data keeps the bias and slope terms from being nearly collinear.
    Linear {
        /// Policy for the constant coefficient's variance `σ_b²`.
        bias: Tuning,
        /// Policy for each slope coefficient's variance `σ_l²`.
        slope: Tuning,
    },
}

/// Parameters of a GP fit (params first, then [`GpParams::fit`]).
///
/// Defaults: squared-exponential kernel; every hyperparameter optimised within [`DEFAULT_BOUNDS`];
/// [`OutputScaling::Standardize`]; 2 seeded restarts (seed 0); L-BFGS with memory 10 (More–Thuente
/// line search up to 12 rows, projected backtracking above), at most 200 iterations per start, gradient tolerance 1e-6 and cost-change tolerance
/// 1e-10, both on the negative LML per scalar observation (scikit-learn's L-BFGS-B uses
/// `pgtol = 1e-5` and `factr = 1e7` on the raw LML). Initial guess, unless [`GpParams::initial`] is set: each length scale the
/// standard deviation of its input column (1 if constant), `σ_f²` the mean square of the scaled
/// outputs (1 if zero), `σ_ω²` = [`GpParams::noise_fraction`] (0.1) × `σ_f²`, all clamped into their
/// bounds. With [`Basis::Linear`], the initial `σ_b²` is the initial `σ_f²` and the initial `σ_l²` is
/// `σ_f²` divided by the mean squared norm of the input rows (so that the linear term has the size
/// of the signal at the data; `σ_f²` if the inputs are all zero). Restart k draws every optimised log-hyperparameter uniformly within ±3 (a factor e³ ≈ 20)
/// of the initial guess, clamped into its bounds.
///
/// Bounds: for data of up to 12 rows by a smooth reparametrisation, the optimiser (argmin's
/// L-BFGS) moves `u` and the log-hyperparameter is `m + h tanh((u − m)/h)` with `m`, `h` the
/// centre and half-width of the log-bounds — the identity near the centre, strictly inside the
/// bounds everywhere; for larger data by a projected L-BFGS on the log-bounds themselves, where
/// a hyperparameter whose optimum is a bound lands on it exactly. A fitted value is always
/// within its bounds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct GpParams {
    kernel: Kernel,
    signal_variance: Tuning,
    length_scale: Tuning,
    length_scales: Option<Vec<Tuning>>,
    noise_variance: Tuning,
    initial: Option<Hyperparameters>,
    output_scaling: OutputScaling,
    noise_fraction: f64,
    n_restarts: usize,
    restart_spread: f64,
    seed: u64,
    max_iters: u64,
    tol_grad: f64,
    tol_cost: f64,
    lbfgs_memory: usize,
    #[serde(default)]
    basis: Basis,
    #[serde(default)]
    hyper_prior: Option<HyperPrior>,
}

/// A Gaussian prior on the optimised log-hyperparameters: the fit then maximises
/// `LML(θ) − ½ Σ_i ((ln θ_i − μ_i) / τ)²` (a MAP estimate) instead of the evidence alone.
///
/// `log_mean` is in the packing order of [`Hyperparameters::to_log`] (`[ln σ_f², ln ℓ_1..ℓ_d,
/// ln σ_ω²]`, + `[ln σ_b², ln σ_l²]` with a basis); fixed hyperparameters ignore their entry.
/// With few observations the prior holds the estimate near `μ`; as the data grow the evidence
/// (a sum over observations) outweighs it. A hierarchical use: `μ` the hyperparameters pooled
/// over many related outputs, each output's own fit shrunk towards them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HyperPrior {
    /// Prior means of the log-hyperparameters (packing order).
    pub log_mean: Vec<f64>,
    /// Prior standard deviation `τ > 0` in log units (the same for every hyperparameter).
    pub log_sd: f64,
}

impl Default for GpParams {
    fn default() -> Self {
        Self::new(Kernel::SquaredExponential)
    }
}

impl GpParams {
    /// Default parameters for `kernel` (see the type's docs).
    pub fn new(kernel: Kernel) -> Self {
        Self {
            kernel,
            signal_variance: Tuning::default(),
            length_scale: Tuning::default(),
            length_scales: None,
            noise_variance: Tuning::default(),
            initial: None,
            output_scaling: OutputScaling::default(),
            noise_fraction: 0.1,
            n_restarts: 2,
            restart_spread: 3.0,
            seed: 0,
            max_iters: 200,
            tol_grad: 1e-6,
            tol_cost: 1e-10,
            lbfgs_memory: 10,
            basis: Basis::None,
            hyper_prior: None,
        }
    }

    /// All hyperparameters fixed at `hyp` (with a [`Basis::Linear`] of fixed variances if `hyp`
    /// has a basis term): [`GpParams::fit`] then only factorises.
    pub fn fixed(kernel: Kernel, hyp: &Hyperparameters) -> Self {
        let basis = if hyp.has_basis() {
            Basis::Linear {
                bias: Tuning::Fixed(hyp.bias_variance),
                slope: Tuning::Fixed(hyp.slope_variance),
            }
        } else {
            Basis::None
        };
        Self::new(kernel)
            .basis(basis)
            .signal_variance(Tuning::Fixed(hyp.signal_variance))
            .length_scales(
                hyp.length_scales
                    .iter()
                    .map(|&l| Tuning::Fixed(l))
                    .collect(),
            )
            .noise_variance(Tuning::Fixed(hyp.noise_variance))
    }

    /// A Gaussian prior on the optimised log-hyperparameters ([`HyperPrior`]; default none: the
    /// evidence alone). The report's `objective` is then the log posterior (up to a constant);
    /// `log_marginal_likelihood` stays the evidence at the result.
    pub fn hyper_prior(mut self, prior: Option<HyperPrior>) -> Self {
        self.hyper_prior = prior;
        self
    }

    /// The kernel.
    pub fn kernel(mut self, kernel: Kernel) -> Self {
        self.kernel = kernel;
        self
    }

    /// Policy for `σ_f²`.
    pub fn signal_variance(mut self, tuning: Tuning) -> Self {
        self.signal_variance = tuning;
        self
    }

    /// One policy for every length scale (clears a per-dimension policy).
    pub fn length_scale(mut self, tuning: Tuning) -> Self {
        self.length_scale = tuning;
        self.length_scales = None;
        self
    }

    /// One policy per input dimension (its length must equal d at fit time).
    pub fn length_scales(mut self, tunings: Vec<Tuning>) -> Self {
        self.length_scales = Some(tunings);
        self
    }

    /// Policy for `σ_ω²` (`Tuning::Fixed(0.0)` for noise-free interpolation).
    pub fn noise_variance(mut self, tuning: Tuning) -> Self {
        self.noise_variance = tuning;
        self
    }

    /// Explicit basis marginalised into the covariance (default [`Basis::None`]).
    pub fn basis(mut self, basis: Basis) -> Self {
        self.basis = basis;
        self
    }

    /// Initial guess for the first start, replacing the data-driven one (clamped into the bounds;
    /// fixed values still win). Its basis variances are used only with a [`Basis::Linear`] and
    /// only if it has a basis term; otherwise the data-driven basis guess is kept.
    pub fn initial(mut self, hyp: Hyperparameters) -> Self {
        self.initial = Some(hyp);
        self
    }

    /// Output scaling (default [`OutputScaling::Standardize`]).
    pub fn output_scaling(mut self, scaling: OutputScaling) -> Self {
        self.output_scaling = scaling;
        self
    }

    /// Initial noise variance as a fraction of the initial signal variance (default 0.1).
    pub fn noise_fraction(mut self, fraction: f64) -> Self {
        self.noise_fraction = fraction;
        self
    }

    /// Restarts after the first start (default 2).
    pub fn n_restarts(mut self, n: usize) -> Self {
        self.n_restarts = n;
        self
    }

    /// Half-width in log units of the restart draws around the initial guess (default 3).
    pub fn restart_spread(mut self, spread: f64) -> Self {
        self.restart_spread = spread;
        self
    }

    /// Seed of the restart RNG (default 0).
    pub fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// L-BFGS iterations per start (default 200).
    pub fn max_iters(mut self, n: u64) -> Self {
        self.max_iters = n;
        self
    }

    /// L-BFGS gradient-norm tolerance (default 1e-6).
    pub fn tol_grad(mut self, tol: f64) -> Self {
        self.tol_grad = tol;
        self
    }

    /// L-BFGS stops when the objective (negative LML per scalar observation) changes by less than
    /// this between iterations (default 1e-10; 0 disables the test).
    pub fn tol_cost(mut self, tol: f64) -> Self {
        self.tol_cost = tol;
        self
    }

    /// The output scaling policy.
    pub fn get_output_scaling(&self) -> &OutputScaling {
        &self.output_scaling
    }

    /// The explicit basis.
    pub fn get_basis(&self) -> Basis {
        self.basis
    }

    /// Policies in packing order `[σ_f², l_1..l_d, σ_ω²]` (+ `[σ_b², σ_l²]` with a basis).
    fn tunings(&self, d: usize) -> Result<Vec<Tuning>, GpError> {
        let mut t = Vec::with_capacity(d + 4);
        t.push(self.signal_variance);
        match &self.length_scales {
            Some(each) if each.len() != d => {
                return Err(GpError::DimensionMismatch {
                    what: "number of length-scale policies",
                    expected: d,
                    found: each.len(),
                });
            }
            Some(each) => t.extend_from_slice(each),
            None => t.extend(std::iter::repeat_n(self.length_scale, d)),
        }
        t.push(self.noise_variance);
        if let Basis::Linear { bias, slope } = self.basis {
            t.push(bias);
            t.push(slope);
        }
        for (i, tuning) in t.iter().enumerate() {
            tuning.validate(kernel::name_of(d, i))?;
        }
        Ok(t)
    }

    fn validate_settings(&self) -> Result<(), GpError> {
        let bad = |name, value: f64| Err(GpError::InvalidSetting { name, value });
        if self.max_iters == 0 {
            return bad("max_iters", 0.0);
        }
        if !(self.tol_grad.is_finite() && self.tol_grad > 0.0) {
            return bad("tol_grad", self.tol_grad);
        }
        if !(self.tol_cost.is_finite() && self.tol_cost >= 0.0) {
            return bad("tol_cost", self.tol_cost);
        }
        if !(self.noise_fraction.is_finite() && self.noise_fraction > 0.0) {
            return bad("noise_fraction", self.noise_fraction);
        }
        if !(self.restart_spread.is_finite() && self.restart_spread >= 0.0) {
            return bad("restart_spread", self.restart_spread);
        }
        if let Some(prior) = &self.hyper_prior {
            if !(prior.log_sd.is_finite() && prior.log_sd > 0.0) {
                return bad("hyper_prior.log_sd", prior.log_sd);
            }
            if let Some(v) = prior.log_mean.iter().find(|v| !v.is_finite()) {
                return bad("hyper_prior.log_mean", *v);
            }
        }
        Ok(())
    }

    /// Fits a GP to inputs `x` (n × d) and outputs `y` (n × p) by maximising the log marginal
    /// likelihood (Eq. (12), summed over outputs) over the optimised hyperparameters.
    ///
    /// # Errors
    /// [`GpError::EmptyData`], [`GpError::NonFinite`], [`GpError::RowMismatch`], invalid policies
    /// ([`GpError::InvalidBounds`], [`GpError::InvalidHyperparameter`], [`GpError::InvalidSetting`],
    /// [`GpError::InvalidScaling`], [`GpError::DimensionMismatch`]), [`GpError::DuplicateInputs`]
    /// with zero noise, [`GpError::NotSpd`] at the result, [`GpError::OptimisationFailed`].
    ///
    /// # Example
    /// ```
    /// use mp_gp::GpParams;
    /// use nalgebra::DMatrix;
    /// let x = DMatrix::from_row_slice(5, 1, &[0.0, 1.0, 2.0, 3.0, 4.0]);
    /// let y = x.map(|v: f64| v.sin());
    /// let gp = GpParams::default().fit(&x, &y)?;
    /// let pred = gp.predict(&[2.0])?;
    /// assert!((pred.mean[0] - 2.0_f64.sin()).abs() < 0.1);
    /// let b = gp.report();
    /// assert!(b.n_evaluations > 0 && b.log_marginal_likelihood.is_finite());
    /// # Ok::<(), mp_gp::GpError>(())
    /// ```
    pub fn fit(&self, x: &DMatrix<f64>, y: &DMatrix<f64>) -> Result<Gp, GpError> {
        let mut gps = self.fit_shared(&[(x, y)])?;
        Ok(gps.pop().expect("one dataset gives one model"))
    }

    /// Fits one GP per dataset with SHARED hyperparameters, maximising the sum of their log
    /// marginal likelihoods (the factorised likelihood of Eq. (14)). Every dataset must have the
    /// same input dimension d; each gets its own scaling from [`GpParams::output_scaling`]
    /// (use [`OutputScaling::Given`] to share one prior).
    ///
    /// # Errors
    /// As [`GpParams::fit`]; [`GpError::EmptyData`] for no datasets, [`GpError::DimensionMismatch`]
    /// for datasets of different d.
    pub fn fit_shared(
        &self,
        datasets: &[(&DMatrix<f64>, &DMatrix<f64>)],
    ) -> Result<Vec<Gp>, GpError> {
        self.validate_settings()?;
        let Some(&(x0, _)) = datasets.first() else {
            return Err(GpError::EmptyData {
                n_rows: 0,
                n_inputs: 0,
                n_outputs: 0,
            });
        };
        let d = x0.ncols();
        let mut scalings = Vec::with_capacity(datasets.len());
        let mut data = Vec::with_capacity(datasets.len());
        for &(x, y) in datasets {
            lml::check_data(x, y)?;
            if x.ncols() != d {
                return Err(GpError::DimensionMismatch {
                    what: "input dimension",
                    expected: d,
                    found: x.ncols(),
                });
            }
            let s = self.output_scaling.resolve(y)?;
            data.push(Data::new(x, &s.apply(y)));
            scalings.push(s);
        }
        let tunings = self.tunings(d)?;
        if let Some(init) = &self.initial {
            init.validate(d)?;
        }
        if let Some(prior) = &self.hyper_prior
            && prior.log_mean.len() != tunings.len()
        {
            return Err(GpError::DimensionMismatch {
                what: "hyper_prior.log_mean entries",
                expected: tunings.len(),
                found: prior.log_mean.len(),
            });
        }
        if tunings[d + 1] == Tuning::Fixed(0.0) {
            for dt in &data {
                if let Some((first, second)) = lml::find_duplicate(dt) {
                    return Err(GpError::DuplicateInputs { first, second });
                }
            }
        }
        let guess = self.initial_guess(d, &tunings, datasets, &data);
        let free: Vec<usize> = (0..tunings.len())
            .filter(|&i| matches!(tunings[i], Tuning::Optimised { .. }))
            .collect();
        let (v, report, works) = if free.is_empty() {
            (guess, FitReport::default(), Vec::new())
        } else {
            self.optimise(&tunings, &free, &guess, &data)?
        };
        // Fixed values exactly as given (not through exp(ln(·))), and optimised ones within
        // their bounds (one on a bound is the bound, not exp(ln(bound)) a rounding below it).
        let mut hyp = if v.len() == d + 4 {
            Hyperparameters::from_log_with_basis(&v)
        } else {
            Hyperparameters::from_log(&v)
        };
        for (i, t) in tunings.iter().enumerate() {
            let slot = match i {
                0 => &mut hyp.signal_variance,
                i if i <= d => &mut hyp.length_scales[i - 1],
                i if i == d + 1 => &mut hyp.noise_variance,
                i if i == d + 2 => &mut hyp.bias_variance,
                _ => &mut hyp.slope_variance,
            };
            match *t {
                Tuning::Fixed(value) => *slot = value,
                Tuning::Optimised { lower, upper } => *slot = slot.clamp(lower, upper),
            }
        }
        let mut works = works.into_iter();
        data.iter()
            .zip(scalings)
            .zip(datasets)
            .map(|((data, scaling), &(x, _))| {
                Gp::from_data(
                    self.kernel,
                    hyp.clone(),
                    scaling,
                    x.clone(),
                    data,
                    report.clone(),
                    works.next(),
                )
            })
            .collect()
    }

    /// Data-driven initial guess in log space (fixed values in place).
    fn initial_guess(
        &self,
        d: usize,
        tunings: &[Tuning],
        raw: &[(&DMatrix<f64>, &DMatrix<f64>)],
        data: &[Data],
    ) -> Vec<f64> {
        let mut v = if let Some(init) = &self.initial {
            let mut v = init.to_log();
            v.truncate(d + 2);
            v
        } else {
            let mut v = Vec::with_capacity(d + 2);
            let sf2 = Self::signal_guess(data);
            v.push(sf2.ln());
            for dim in 0..d {
                let (mut s, mut s2, mut n) = (0.0, 0.0, 0usize);
                for (x, _) in raw {
                    for &xv in x.column(dim).iter() {
                        s += xv;
                        s2 += xv * xv;
                        n += 1;
                    }
                }
                let mean = s / n as f64;
                let sd = (s2 / n as f64 - mean * mean).max(0.0).sqrt();
                v.push(if sd > 1e-12 * mean.abs().max(1.0) {
                    sd.ln()
                } else {
                    0.0
                });
            }
            v.push((self.noise_fraction * sf2).ln());
            v
        };
        if tunings.len() == d + 4 {
            match &self.initial {
                Some(init) if init.has_basis() => {
                    v.push(init.bias_variance.ln());
                    v.push(init.slope_variance.ln());
                }
                _ => {
                    let sf2 = Self::signal_guess(data);
                    let (mut sum_sq, mut rows) = (0.0, 0usize);
                    for dt in data {
                        sum_sq += dt.x_rows.iter().map(|x| x * x).sum::<f64>();
                        rows += dt.n;
                    }
                    let mean_sq = sum_sq / rows.max(1) as f64;
                    let slope = if mean_sq > 0.0 && mean_sq.is_finite() {
                        sf2 / mean_sq
                    } else {
                        sf2
                    };
                    v.push(sf2.ln());
                    v.push(slope.ln());
                }
            }
        }
        for (vi, t) in v.iter_mut().zip(tunings) {
            match *t {
                Tuning::Fixed(val) => *vi = val.ln(),
                Tuning::Optimised { lower, upper } => *vi = vi.clamp(lower.ln(), upper.ln()),
            }
        }
        v
    }

    /// Mean square of all scaled outputs (1 if zero or not finite): the initial `σ_f²`.
    fn signal_guess(data: &[Data]) -> f64 {
        let (mut sum_sq, mut count) = (0.0, 0usize);
        for dt in data {
            sum_sq += dt.y.iter().map(|y| y * y).sum::<f64>();
            count += dt.y.len();
        }
        let sf2 = sum_sq / count.max(1) as f64;
        if sf2 > 0.0 && sf2.is_finite() {
            sf2
        } else {
            1.0
        }
    }

    fn optimise(
        &self,
        tunings: &[Tuning],
        free: &[usize],
        guess: &[f64],
        data: &[Data],
    ) -> Result<(Vec<f64>, FitReport, Vec<Workspace>), GpError> {
        let bounds: Vec<(f64, f64)> = free
            .iter()
            .map(|&i| match tunings[i] {
                Tuning::Optimised { lower, upper } => (lower.ln(), upper.ln()),
                Tuning::Fixed(_) => unreachable!("free indices are optimised"),
            })
            .collect();
        // Large problems: projected L-BFGS on the box itself, where a bound is reached in one
        // step (`bounded`); small ones keep argmin's L-BFGS on the `tanh` reparametrisation
        // that the library's figures were produced with.
        let bounded = data.iter().any(|dt| dt.n > lml::SMALL_N);
        let mut problem = Objective::new(
            self.kernel,
            guess.to_vec(),
            free.to_vec(),
            &bounds,
            data,
            !bounded,
        );
        problem.prior = self
            .hyper_prior
            .as_ref()
            .map(|p| (p.log_mean.clone(), p.log_sd));
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let mut report = FitReport {
            optimised: true,
            ..FitReport::default()
        };
        let mut best: Option<(f64, Vec<f64>, f64, bool)> = None; // (cost, v_free, grad norm, converged)
        for start in 0..=self.n_restarts {
            let v0: Vec<f64> = free
                .iter()
                .zip(&bounds)
                .map(|(&i, &(lo, hi))| {
                    let centre = guess[i];
                    if start == 0 || self.restart_spread == 0.0 {
                        centre
                    } else {
                        (centre + rng.random_range(-self.restart_spread..=self.restart_spread))
                            .clamp(lo, hi)
                    }
                })
                .collect();
            let u0 = problem.to_u(&v0);
            problem.begin_start();
            let (n_iter, converged) = if bounded {
                let (lo, hi): (Vec<f64>, Vec<f64>) = bounds.iter().copied().unzip();
                let settings = bounded::Settings {
                    memory: self.lbfgs_memory,
                    max_iters: self.max_iters,
                    tol_grad: self.tol_grad,
                    tol_cost: self.tol_cost,
                    rejected: REJECTED_COST,
                };
                let out = bounded::minimise(&mut &problem, &u0, &lo, &hi, &settings);
                (out.n_iter, out.converged)
            } else {
                let solver = LBFGS::new(MoreThuenteLineSearch::new(), self.lbfgs_memory)
                    .with_tolerance_grad(self.tol_grad)
                    .and_then(|s| s.with_tolerance_cost(self.tol_cost))
                    .expect("tolerances are validated");
                let result = Executor::new(&problem, solver)
                    .configure(|state| state.param(u0).max_iters(self.max_iters))
                    .timer(false)
                    .run();
                match &result {
                    Ok(res) => (
                        res.state.iter,
                        matches!(
                            res.state.termination_status,
                            TerminationStatus::Terminated(TerminationReason::SolverConverged)
                        ),
                    ),
                    Err(_) => (0, false),
                }
            };
            report.n_iter += n_iter;
            let start_best = problem.take_start_best();
            report
                .start_objectives
                .push(start_best.as_ref().map(|b| -b.0 / problem.cost_scale));
            if let Some((cost, u, grad_v_norm)) = start_best
                && best.as_ref().is_none_or(|b| cost < b.0)
            {
                best = Some((cost, problem.to_v(&u), grad_v_norm, converged));
                report.best_start = start;
            }
        }
        let stats = problem.stats();
        report.n_restarts = self.n_restarts;
        report.n_evaluations = stats.0;
        report.n_rejected = stats.1;
        let Some((cost, v_free, gnorm, converged)) = best else {
            return Err(GpError::OptimisationFailed {
                n_rejected: report.n_rejected,
            });
        };
        report.objective = -cost / problem.cost_scale;
        report.gradient_norm = gnorm;
        report.converged = converged;
        let mut v = guess.to_vec();
        for (&i, &vi) in free.iter().zip(&v_free) {
            v[i] = vi;
        }
        // The workspaces go on to the models (one per dataset, in order).
        Ok((v, report, problem.state.into_inner().work))
    }
}

/// The negative summed LML as a function of the unconstrained optimiser variable `u`.
struct Objective<'a> {
    kernel: Kernel,
    /// Full log-hyperparameter vector with fixed entries in place.
    template: Vec<f64>,
    free: Vec<usize>,
    centre: Vec<f64>,
    half: Vec<f64>,
    /// The `tanh` reparametrisation (`u` unbounded); without it `u` is the log-hyperparameter
    /// itself and the optimiser keeps it in the box.
    mapped: bool,
    data: &'a [Data],
    /// `1 / Σ n_k p_k`: the cost is the negative LML per scalar observation, so that gradient
    /// magnitudes (and L-BFGS's first step) do not grow with the data size.
    cost_scale: f64,
    /// [`HyperPrior`]: `(μ, τ)` over the full log vector.
    prior: Option<(Vec<f64>, f64)>,
    state: RefCell<ObjectiveState>,
}

struct ObjectiveState {
    work: Vec<Workspace>,
    hyp: Hyperparameters,
    grad_full: Vec<f64>,
    grad_tmp: Vec<f64>,
    /// Last evaluation: argmin asks for cost and gradient separately, the projected search for
    /// the gradient only where it accepts a trial.
    last: Option<LastPoint>,
    /// Best accepted evaluation of the current start: (cost, u, ‖grad_v‖).
    start_best: Option<(f64, Vec<f64>, f64)>,
    n_eval: usize,
    n_rejected: usize,
}

/// The point of the objective's last evaluation.
struct LastPoint {
    u: Vec<f64>,
    /// Its cost ([`REJECTED_COST`] if rejected).
    cost: f64,
    /// The full log-hyperparameter vector and `dv/du` of the free entries.
    v: Vec<f64>,
    dv_du: Vec<f64>,
    /// Its gradient in `u`, once computed (a zero vector if rejected).
    grad_u: Option<Vec<f64>>,
    /// Whether `grad_full` holds the datasets' summed gradients at this point.
    gradient_done: bool,
}

/// Distance in log units below which a hyperparameter counts as sitting at its bound.
const AT_BOUND: f64 = 1e-3;

/// Cost returned for a rejected (non-SPD) point: finite so that line searches back off.
const REJECTED_COST: f64 = 1e100;

impl<'a> Objective<'a> {
    fn new(
        kernel: Kernel,
        template: Vec<f64>,
        free: Vec<usize>,
        bounds: &[(f64, f64)],
        data: &'a [Data],
        mapped: bool,
    ) -> Self {
        let centre = bounds.iter().map(|(lo, hi)| 0.5 * (lo + hi)).collect();
        let half = bounds.iter().map(|(lo, hi)| 0.5 * (hi - lo)).collect();
        let m = template.len();
        let hyp = if data.first().is_some_and(|dt| m == dt.d + 4) {
            Hyperparameters::from_log_with_basis(&template)
        } else {
            Hyperparameters::from_log(&template)
        };
        let state = ObjectiveState {
            work: data.iter().map(Workspace::for_data).collect(),
            hyp,
            grad_full: vec![0.0; m],
            grad_tmp: vec![0.0; m],
            last: None,
            start_best: None,
            n_eval: 0,
            n_rejected: 0,
        };
        let n_obs: usize = data.iter().map(|d| d.n * d.p).sum();
        let cost_scale = 1.0 / n_obs.max(1) as f64;
        Self {
            kernel,
            template,
            free,
            centre,
            half,
            mapped,
            data,
            cost_scale,
            prior: None,
            state: RefCell::new(state),
        }
    }

    /// Log-hyperparameters (free part) → optimiser variable; strictly inside the bounds first.
    fn to_u(&self, v: &[f64]) -> Vec<f64> {
        if !self.mapped {
            return v.to_vec();
        }
        v.iter()
            .zip(self.centre.iter().zip(&self.half))
            .map(|(&v, (&m, &h))| m + h * ((v - m) / h).clamp(-1.0 + 1e-9, 1.0 - 1e-9).atanh())
            .collect()
    }

    fn to_v(&self, u: &[f64]) -> Vec<f64> {
        if !self.mapped {
            return u.to_vec();
        }
        u.iter()
            .zip(self.centre.iter().zip(&self.half))
            .map(|(&u, (&m, &h))| m + h * ((u - m) / h).tanh())
            .collect()
    }

    /// Norm of the LML gradient over the free log-hyperparameters, leaving out coordinates that
    /// sit within [`AT_BOUND`] of a bound and whose gradient points out of the box (KKT-projected).
    fn projected_norm(&self, v: &[f64], grad_v: &[f64]) -> f64 {
        let mut sum = 0.0;
        for (k, (&i, &g)) in self.free.iter().zip(grad_v).enumerate() {
            let (lo, hi) = (self.centre[k] - self.half[k], self.centre[k] + self.half[k]);
            let blocked = (v[i] - lo < AT_BOUND && g < 0.0) || (hi - v[i] < AT_BOUND && g > 0.0);
            if !blocked {
                sum += g * g;
            }
        }
        sum.sqrt()
    }

    fn begin_start(&self) {
        let mut s = self.state.borrow_mut();
        s.start_best = None;
        s.last = None;
    }

    fn take_start_best(&self) -> Option<(f64, Vec<f64>, f64)> {
        self.state.borrow_mut().start_best.take()
    }

    fn stats(&self) -> (usize, usize) {
        let s = self.state.borrow();
        (s.n_eval, s.n_rejected)
    }

    /// Cost and gradient at `u` (argmin's interface; the small problems).
    fn eval(&self, u: &[f64]) -> (f64, Vec<f64>) {
        let cost = self.cost(u, true);
        match self.gradient_of_last() {
            Some(g) => (cost, g),
            None => (REJECTED_COST, vec![0.0; u.len()]),
        }
    }

    /// The cost at `u`; its gradient follows from [`Objective::gradient_of_last`] while no
    /// other point has been evaluated. With `eager` (or when `u` improves on the start's best
    /// point, whose gradient norm is kept) the gradient is computed at once, in the same
    /// factorisation's workspace as the cost; otherwise only if asked for. A projected line
    /// search asks only at the trials it accepts, so a rejected trial of a large GP costs its
    /// Cholesky, not the inverse that the gradient needs (issue 23). Either way every value is
    /// the same to the bit.
    fn cost(&self, u: &[f64], eager: bool) -> f64 {
        let mut guard = self.state.borrow_mut();
        let s = &mut *guard;
        if let Some(last) = &s.last
            && last.u.as_slice() == u
        {
            return last.cost;
        }
        s.n_eval += 1;
        let mut v = self.template.clone();
        let mut dv_du = Vec::with_capacity(u.len());
        for (k, &i) in self.free.iter().enumerate() {
            if self.mapped {
                let t = ((u[k] - self.centre[k]) / self.half[k]).tanh();
                v[i] = self.centre[k] + self.half[k] * t;
                dv_du.push(1.0 - t * t);
            } else {
                v[i] = u[k];
                dv_du.push(1.0);
            }
        }
        s.hyp.assign_log(&v);
        let mut lml_sum = 0.0;
        let mut ok = true;
        if eager {
            // One pass per dataset (the small path's inlined evaluation).
            s.grad_full.iter_mut().for_each(|g| *g = 0.0);
            for (work, data) in s.work.iter_mut().zip(self.data) {
                match work.evaluate(self.kernel, &s.hyp, data, Some(&mut s.grad_tmp)) {
                    Ok(l) => {
                        lml_sum += l;
                        s.grad_full
                            .iter_mut()
                            .zip(&s.grad_tmp)
                            .for_each(|(a, b)| *a += b);
                    }
                    Err(_) => {
                        ok = false;
                        break;
                    }
                }
            }
        } else {
            for (work, data) in s.work.iter_mut().zip(self.data) {
                match work.evaluate_lml(self.kernel, &s.hyp, data) {
                    Ok(l) => lml_sum += l,
                    Err(_) => {
                        ok = false;
                        break;
                    }
                }
            }
        }
        let mut finite = ok && lml_sum.is_finite();
        if finite && let Some((mu, tau)) = &self.prior {
            // Log posterior: the evidence plus the Gaussian log prior on the free entries.
            for &i in &self.free {
                let z = (v[i] - mu[i]) / tau;
                lml_sum -= 0.5 * z * z;
            }
        }
        let cost = -lml_sum * self.cost_scale;
        s.last = Some(LastPoint {
            u: u.to_vec(),
            cost,
            v,
            dv_du,
            grad_u: None,
            gradient_done: eager,
        });
        if finite && (eager || s.start_best.as_ref().is_none_or(|b| cost < b.0)) {
            finite = self.finish_gradient(s).is_some();
        }
        if !finite {
            Self::reject(s);
        }
        s.last.as_ref().map_or(REJECTED_COST, |l| l.cost)
    }

    /// The gradient (in `u`) at the point of the last [`Objective::cost`] call, or `None` if
    /// that point is rejected (not SPD, or a non-finite value).
    fn gradient_of_last(&self) -> Option<Vec<f64>> {
        let mut guard = self.state.borrow_mut();
        let s = &mut *guard;
        let last = s.last.as_ref()?;
        if last.cost >= REJECTED_COST {
            return None;
        }
        if let Some(g) = &last.grad_u {
            return Some(g.clone());
        }
        let g = self.finish_gradient(s);
        if g.is_none() {
            Self::reject(s);
        }
        g
    }

    /// The last point's gradient: the datasets' gradients summed (unless the eager evaluation
    /// already did), the prior's added, the best point of the start updated. `None` if not finite.
    fn finish_gradient(&self, s: &mut ObjectiveState) -> Option<Vec<f64>> {
        let last = s.last.as_mut()?;
        if !last.gradient_done {
            s.grad_full.iter_mut().for_each(|g| *g = 0.0);
            for (work, data) in s.work.iter_mut().zip(self.data) {
                work.evaluate_gradient(self.kernel, &s.hyp, data, &mut s.grad_tmp);
                s.grad_full
                    .iter_mut()
                    .zip(&s.grad_tmp)
                    .for_each(|(a, b)| *a += b);
            }
            last.gradient_done = true;
        }
        if !s.grad_full.iter().all(|g| g.is_finite()) {
            return None;
        }
        if let Some((mu, tau)) = &self.prior {
            for &i in &self.free {
                let z = (last.v[i] - mu[i]) / tau;
                s.grad_full[i] -= z / tau;
            }
        }
        let grad_v: Vec<f64> = self.free.iter().map(|&i| s.grad_full[i]).collect();
        let gnorm = self.projected_norm(&last.v, &grad_v);
        let grad_u: Vec<f64> = grad_v
            .iter()
            .zip(&last.dv_du)
            .map(|(g, j)| -g * j * self.cost_scale)
            .collect();
        if s.start_best.as_ref().is_none_or(|b| last.cost < b.0) {
            s.start_best = Some((last.cost, last.u.clone(), gnorm));
        }
        last.grad_u = Some(grad_u.clone());
        Some(grad_u)
    }

    /// Marks the last point rejected: the cost [`REJECTED_COST`], a zero gradient.
    fn reject(s: &mut ObjectiveState) {
        s.n_rejected += 1;
        if let Some(last) = s.last.as_mut() {
            last.cost = REJECTED_COST;
            last.grad_u = Some(vec![0.0; last.u.len()]);
        }
    }
}

impl bounded::Problem for &Objective<'_> {
    fn cost(&mut self, x: &[f64]) -> f64 {
        Objective::cost(self, x, false)
    }

    fn gradient(&mut self) -> Option<Vec<f64>> {
        self.gradient_of_last()
    }
}

impl CostFunction for &Objective<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, u: &Self::Param) -> Result<f64, ArgminError> {
        Ok(self.eval(u).0)
    }
}

impl Gradient for &Objective<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;

    fn gradient(&self, u: &Self::Param) -> Result<Vec<f64>, ArgminError> {
        Ok(self.eval(u).1)
    }
}

/// Resolved output scaling helper for callers that want one prior for a whole library:
/// [`OutputScaling::Given`] with the column means and deviations of all `ys` stacked.
///
/// # Panics
/// If the `ys` have different numbers of columns.
pub fn pooled_standardization(ys: &[&DMatrix<f64>]) -> OutputScaling {
    let p = ys.first().map_or(0, |y| y.ncols());
    let rows: usize = ys.iter().map(|y| y.nrows()).sum();
    let mut stacked = DMatrix::zeros(rows, p);
    let mut r = 0;
    for y in ys {
        assert_eq!(
            y.ncols(),
            p,
            "all output matrices need the same number of columns"
        );
        stacked.rows_mut(r, y.nrows()).copy_from(*y);
        r += y.nrows();
    }
    OutputScaling::standardize_from(&stacked)
}
