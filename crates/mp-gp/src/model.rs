//! The trained model: cached Cholesky factor and α, predictions (Eqs. (10)-(11)).

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{DataKind, GpError};
use crate::kernel::{Hyperparameters, Kernel};
use crate::lml::{self, Data, Workspace};
use crate::scaling::{OutputScaling, Scaling};

/// What fitting did: optimiser effort, failures, and the numerical repair applied.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct FitReport {
    /// Whether any hyperparameter was optimised (false for all-fixed hyperparameters).
    pub optimised: bool,
    /// L-BFGS iterations summed over all starts.
    pub n_iter: u64,
    /// Restarts run after the first start.
    pub n_restarts: usize,
    /// Objective evaluations summed over all starts: each a cost with its gradient, except that
    /// for more than 12 rows a trial the line search rejects costs only its Cholesky.
    pub n_evaluations: usize,
    /// Evaluations rejected because the kernel matrix was not positive definite.
    pub n_rejected: usize,
    /// Best objective value (LML, summed over datasets for a shared fit) of every start;
    /// `None` for a start whose every evaluation was rejected.
    pub start_objectives: Vec<Option<f64>>,
    /// Index of the start that gave the result.
    pub best_start: usize,
    /// Whether L-BFGS reported convergence for the best start.
    pub converged: bool,
    /// The optimised objective (equals `log_marginal_likelihood` for a single-dataset fit).
    pub objective: f64,
    /// Final log marginal likelihood of this model's data (Eq. (12), scaled units).
    pub log_marginal_likelihood: f64,
    /// L2 norm of the objective's gradient w.r.t. the optimised log-hyperparameters at the result,
    /// projected on the bounds: a coordinate within 1e-3 (log units) of a bound whose gradient
    /// points outwards is left out, as in L-BFGS-B. 0 when nothing was optimised.
    pub gradient_norm: f64,
    /// Absolute jitter added to the diagonal of `K + σ_ω² I` for the final factorisation (0 if none).
    pub jitter: f64,
}

/// A Gaussian prediction at one query point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct Prediction {
    /// Predictive mean per output column, original units (Eq. (10), unscaled).
    pub mean: Vec<f64>,
    /// Latent variance `k** − k*ᵀ (K + σ_ω² I)⁻¹ k*` (Eq. (11)), scaled units, shared by all outputs.
    pub latent_variance: f64,
    /// Latent variance per output column in original units (`latent_variance · scale_c²`).
    pub variance: Vec<f64>,
    /// Noisy variance per output column in original units (`(latent + σ_ω²) · scale_c²`).
    pub noisy_variance: Vec<f64>,
    /// True if rounding made the latent variance negative and it was clipped to 0.
    pub clipped: bool,
}

/// One output's prediction at one query ([`Gp::predict_output`]).
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct OutputPrediction {
    /// Predictive mean, original units.
    pub mean: f64,
    /// Latent variance, scaled units ([`Prediction::latent_variance`]).
    pub latent_variance: f64,
    /// Prior variance `k(x, x)` at the query ([`Gp::prior_variance_at`]).
    pub prior_variance: f64,
}

/// Joint prediction at a batch of m query points.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct PredictiveCovariance {
    /// Predictive means, m × p, original units.
    pub mean: DMatrix<f64>,
    /// Latent covariance `K** − K*ᵀ (K + σ_ω² I)⁻¹ K*`, m × m, scaled units.
    pub latent: DMatrix<f64>,
    /// Diagonal entries that rounding made negative and that were clipped to 0.
    pub n_clipped: usize,
    /// Output scales (length p): column c's covariance is `latent · scale_c²`.
    pub scale: Vec<f64>,
    /// Noise variance σ_ω² in scaled units.
    pub noise_variance: f64,
}

impl PredictiveCovariance {
    /// Covariance of output column `column` in original units, latent or noisy (`+ σ_ω² I`).
    ///
    /// # Panics
    /// If `column >= p`.
    pub fn output_covariance(&self, column: usize, noisy: bool) -> DMatrix<f64> {
        let s2 = self.scale[column] * self.scale[column];
        let mut c = &self.latent * s2;
        if noisy {
            for i in 0..c.nrows() {
                c[(i, i)] += self.noise_variance * s2;
            }
        }
        c
    }
}

/// A trained Gaussian-process regressor with p outputs sharing one kernel (Sect. 4.1).
///
/// Stores the training inputs, the lower Cholesky factor `L` of `K + σ_ω² I` (+ jitter) and
/// `α = (K + σ_ω² I)⁻¹ y_scaled`, so that a prediction costs O(n d + n p) for the mean and O(n²)
/// for the variance.
///
/// # Example
/// ```
/// use mp_gp::{GpParams, Kernel};
/// use nalgebra::DMatrix;
/// // Four demonstrations (one task parameter → two outputs), the paper's library size.
/// let x = DMatrix::from_row_slice(4, 1, &[0.0, 0.3, 0.6, 1.0]);
/// let y = DMatrix::from_row_slice(4, 2, &[0.0, 1.0, 0.3, 0.9, 0.55, 0.8, 0.85, 0.5]);
/// let gp = GpParams::new(Kernel::Matern52).fit(&x, &y)?;
/// let near = gp.predict(&[0.45])?;
/// let far = gp.predict(&[50.0])?;
/// assert!(near.latent_variance < far.latent_variance);
/// // Far from the data the latent variance returns to the prior σ_f² (scaled units) ...
/// assert!((far.latent_variance - gp.prior_variance()).abs() < 1e-9);
/// // ... and per output, in original units, to σ_f² · scale².
/// let prior = gp.prior_variance_per_output();
/// assert!((far.variance[1] - prior[1]).abs() < 1e-9 * prior[1]);
/// assert_eq!(gp.report().n_rejected, 0);
/// # Ok::<(), mp_gp::GpError>(())
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GpParts")]
pub struct Gp {
    kernel: Kernel,
    hyperparameters: Hyperparameters,
    scaling: Scaling,
    #[serde(with = "crate::serde_matrix")]
    x: DMatrix<f64>,
    #[serde(with = "crate::serde_matrix")]
    pub(crate) chol: DMatrix<f64>,
    #[serde(with = "crate::serde_matrix")]
    pub(crate) alpha: DMatrix<f64>,
    log_marginal_likelihood: f64,
    report: FitReport,
}

/// The serialised fields of a [`Gp`], checked for consistency before a `Gp` is built from them
/// (a model file from elsewhere must not yield a `Gp` whose parts disagree in shape).
#[derive(Deserialize)]
struct GpParts {
    kernel: Kernel,
    hyperparameters: Hyperparameters,
    scaling: Scaling,
    #[serde(with = "crate::serde_matrix")]
    x: DMatrix<f64>,
    #[serde(with = "crate::serde_matrix")]
    chol: DMatrix<f64>,
    #[serde(with = "crate::serde_matrix")]
    alpha: DMatrix<f64>,
    log_marginal_likelihood: f64,
    report: FitReport,
}

impl TryFrom<GpParts> for Gp {
    type Error = GpError;

    fn try_from(p: GpParts) -> Result<Self, GpError> {
        let (n, d, q) = (p.x.nrows(), p.x.ncols(), p.alpha.ncols());
        let shape = |what, expected, found| {
            if expected == found {
                Ok(())
            } else {
                Err(GpError::DimensionMismatch {
                    what,
                    expected,
                    found,
                })
            }
        };
        if n == 0 || d == 0 || q == 0 {
            return Err(GpError::EmptyData {
                n_rows: n,
                n_inputs: d,
                n_outputs: q,
            });
        }
        shape("rows of the Cholesky factor", n, p.chol.nrows())?;
        shape("columns of the Cholesky factor", n, p.chol.ncols())?;
        shape("rows of alpha", n, p.alpha.nrows())?;
        shape("length of the scaling mean", q, p.scaling.mean.len())?;
        shape("length of the scaling scale", q, p.scaling.scale.len())?;
        p.hyperparameters.validate(d)?;
        let finite = |m: &DMatrix<f64>, kind| match m.iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(i) => Err(GpError::NonFinite {
                kind,
                row: i % m.nrows(),
                col: i / m.nrows(),
                value: m[i],
            }),
        };
        finite(&p.x, crate::DataKind::Inputs)?;
        finite(&p.chol, crate::DataKind::Outputs)?;
        finite(&p.alpha, crate::DataKind::Outputs)?;
        // A Cholesky factor has a positive diagonal (NaN was rejected above).
        if let Some(pivot) = (0..n).find(|&i| p.chol[(i, i)] <= 0.0) {
            return Err(GpError::NotSpd {
                pivot,
                max_jitter: 0.0,
            });
        }
        for (column, (&mean, &scale)) in p.scaling.mean.iter().zip(&p.scaling.scale).enumerate() {
            if !(mean.is_finite() && scale.is_finite() && scale > 0.0) {
                return Err(GpError::InvalidScaling {
                    column,
                    mean,
                    scale,
                });
            }
        }
        Ok(Gp {
            kernel: p.kernel,
            hyperparameters: p.hyperparameters,
            scaling: p.scaling,
            x: p.x,
            chol: p.chol,
            alpha: p.alpha,
            log_marginal_likelihood: p.log_marginal_likelihood,
            report: p.report,
        })
    }
}

/// Largest relative jitter (× mean diagonal) tried for the final factorisation.
pub(crate) const MAX_REL_JITTER: f64 = 1e-6;

impl Gp {
    /// Builds a GP at given hyperparameters without optimising.
    ///
    /// If `K + σ_ω² I` is numerically not positive definite, jitter from 1e-12 up to 1e-6 times
    /// its mean diagonal is added and recorded in [`FitReport::jitter`].
    ///
    /// # Errors
    /// Data errors as [`crate::GpParams::fit`], invalid hyperparameters or scaling,
    /// [`GpError::DuplicateInputs`] (zero noise) and [`GpError::NotSpd`].
    pub fn with_hyperparameters(
        kernel: Kernel,
        hyperparameters: Hyperparameters,
        x: &DMatrix<f64>,
        y: &DMatrix<f64>,
        scaling: &OutputScaling,
    ) -> Result<Self, GpError> {
        lml::check_data(x, y)?;
        hyperparameters.validate(x.ncols())?;
        let scaling = scaling.resolve(y)?;
        let data = Data::new(x, &scaling.apply(y));
        Self::from_data(
            kernel,
            hyperparameters,
            scaling,
            x.clone(),
            &data,
            FitReport::default(),
            None,
        )
    }

    /// The model at `hyperparameters`: the factor (with jitter if needed), α and the LML,
    /// computed in `work` if given (the optimiser's workspace for `data`, whose factor buffer
    /// then becomes the model's: no second n × n allocation, no copy), else in a new one.
    pub(crate) fn from_data(
        kernel: Kernel,
        hyperparameters: Hyperparameters,
        scaling: Scaling,
        x: DMatrix<f64>,
        data: &Data,
        mut report: FitReport,
        work: Option<Workspace>,
    ) -> Result<Self, GpError> {
        if hyperparameters.noise_variance == 0.0
            && let Some((first, second)) = lml::find_duplicate(data)
        {
            return Err(GpError::DuplicateInputs { first, second });
        }
        let mut work = work.unwrap_or_else(|| Workspace::for_data(data));
        let mut mean_diag = hyperparameters.signal_variance + hyperparameters.noise_variance;
        if hyperparameters.has_basis() {
            let basis: f64 = data
                .x_rows
                .chunks_exact(data.d)
                .map(|r| hyperparameters.basis_variance_at(r))
                .sum();
            mean_diag += basis / data.n as f64;
        }
        let mut jitter = 0.0;
        // The optimiser's last evaluation is usually the optimum: its factor is reused.
        while !work.is_factor_of(kernel, &hyperparameters, jitter) {
            match work.factor(kernel, &hyperparameters, &data.x_rows, jitter) {
                Ok(()) => break,
                Err(pivot) => {
                    let next = if jitter == 0.0 {
                        1e-12 * mean_diag
                    } else {
                        jitter * 10.0
                    };
                    if next > MAX_REL_JITTER * mean_diag * (1.0 + 1e-9) {
                        return Err(GpError::NotSpd {
                            pivot,
                            max_jitter: jitter,
                        });
                    }
                    jitter = next;
                }
            }
        }
        let lml = work.solve_and_lml(&data.y);
        let (n, p) = (data.n, data.p);
        let mut chol = DMatrix::from_vec(n, n, std::mem::take(&mut work.l));
        chol.fill_upper_triangle(0.0, 1);
        let alpha = DMatrix::from_column_slice(n, p, &work.alpha);
        report.jitter = jitter;
        report.log_marginal_likelihood = lml;
        if !report.optimised {
            report.objective = lml;
        }
        Ok(Self {
            kernel,
            hyperparameters,
            scaling,
            x,
            chol,
            alpha,
            log_marginal_likelihood: lml,
            report,
        })
    }

    /// The kernel.
    pub fn kernel(&self) -> Kernel {
        self.kernel
    }

    /// The (fitted or given) hyperparameters, in scaled output units.
    pub fn hyperparameters(&self) -> &Hyperparameters {
        &self.hyperparameters
    }

    /// The output scaling applied to `y`.
    pub fn scaling(&self) -> &Scaling {
        &self.scaling
    }

    /// What fitting did.
    pub fn report(&self) -> &FitReport {
        &self.report
    }

    /// Log marginal likelihood of the training data (Eq. (12), summed over outputs, scaled units,
    /// at the jitter actually used).
    pub fn log_marginal_likelihood(&self) -> f64 {
        self.log_marginal_likelihood
    }

    /// Training inputs, n × d.
    pub fn training_inputs(&self) -> &DMatrix<f64> {
        &self.x
    }

    /// Number of training rows n.
    pub fn n_samples(&self) -> usize {
        self.x.nrows()
    }

    /// Input dimension d.
    pub fn n_inputs(&self) -> usize {
        self.x.ncols()
    }

    /// Output dimension p.
    pub fn n_outputs(&self) -> usize {
        self.alpha.ncols()
    }

    /// Leave-one-out residuals `y_i − μ_{−i}(x_i)` of every training sample and output (n × p,
    /// original units), in closed form from the fitted factor (Rasmussen & Williams 2006,
    /// Eq. (5.12)): `r_i = α_i / [C⁻¹]_ii` with `C = K + σ_ω² I` (any basis term is part of `K`,
    /// so it is marginalised too), the hyperparameters held at their fitted values. Costs
    /// `O(n³)` (the diagonal of `C⁻¹` from the Cholesky factor): meant for the small `n` of a
    /// movement-primitive dataset.
    pub fn loo_residuals(&self) -> DMatrix<f64> {
        let n = self.n_samples();
        let l = self.chol.as_slice();
        let mut diag = vec![0.0; n];
        let mut e = vec![0.0; n];
        for (i, d) in diag.iter_mut().enumerate() {
            // C⁻¹ = L⁻ᵀ L⁻¹, so [C⁻¹]_ii is the squared norm of column i of L⁻¹ = L⁻¹ e_i.
            e.iter_mut().for_each(|v| *v = 0.0);
            e[i] = 1.0;
            lml::forward_substitute(l, n, &mut e);
            *d = e.iter().map(|v| v * v).sum();
        }
        DMatrix::from_fn(n, self.n_outputs(), |i, c| {
            self.scaling.scale[c] * self.alpha[(i, c)] / diag[i]
        })
    }

    /// Prior variance `σ_f²` of the stationary kernel part, in scaled units. Without a basis
    /// term this is `k(x, x)` at every `x` (the BCM's `σ_**²`); with one, the prior variance at a
    /// query is [`Gp::prior_variance_at`].
    pub fn prior_variance(&self) -> f64 {
        self.hyperparameters.signal_variance
    }

    /// Prior latent variance `k(x, x) = σ_f² + σ_b² + σ_l² |x|²` at a query `x` (length d), in
    /// scaled units as [`Gp::prior_variance`] and [`Prediction::latent_variance`] (the BCM's
    /// `σ_**²` at `x`). Equals [`Gp::prior_variance`] without a basis term.
    ///
    /// # Errors
    /// As [`Gp::predict`].
    pub fn prior_variance_at(&self, x: &[f64]) -> Result<f64, GpError> {
        self.check_query(x)?;
        let v = self.prior_at(x);
        check_finite_output(&[], &[v])?;
        Ok(v)
    }

    /// Posterior variance at a query `x` (length d, scaled units) of a zero-mean GP with this
    /// GP's stationary kernel and noise on the same training inputs — the linear basis dropped:
    /// `σ_f² − k_gᵀ (K_g + σ_ω² I)⁻¹ k_g`, `k_g = σ_f² κ(X, x)`. A measure of how well the
    /// training inputs cover `x` at the fitted length scales (`≤ σ_f² σ_ω² / (σ_f² + σ_ω²)` at
    /// a training input, → `σ_f²` far from all of them), unlike
    /// [`Prediction::latent_variance`], which with a basis stays low wherever the trend is well
    /// determined. Equal to the latent variance without a basis. Cost `O(n³)` (one Cholesky).
    ///
    /// # Errors
    /// As [`Gp::predict`]; [`GpError::NonFinite`] if the factorisation fails.
    pub fn coverage_variance_at(&self, x: &[f64]) -> Result<f64, GpError> {
        self.check_query(x)?;
        let n = self.n_samples();
        let hyp = &self.hyperparameters;
        let sf = hyp.signal_variance;
        let scaled = |a: usize, q: &mut dyn FnMut(usize) -> f64| -> f64 {
            let r2: f64 = hyp
                .length_scales
                .iter()
                .enumerate()
                .map(|(dim, &l)| ((self.x[(a, dim)] - q(dim)) / l).powi(2))
                .sum();
            sf * self.kernel.unit(r2)
        };
        let jitter = self.report.jitter.max(1e-10 * sf);
        let k = DMatrix::from_fn(n, n, |i, j| {
            scaled(i, &mut |dim| self.x[(j, dim)])
                + if i == j {
                    hyp.noise_variance + jitter
                } else {
                    0.0
                }
        });
        let ks = nalgebra::DVector::from_fn(n, |i, _| scaled(i, &mut |dim| x[dim]));
        let v = match k.cholesky() {
            Some(c) => {
                let w = c
                    .l()
                    .solve_lower_triangular(&ks)
                    .unwrap_or_else(|| ks.clone() * 0.0);
                (sf - w.norm_squared()).clamp(0.0, sf)
            }
            None => sf,
        };
        check_finite_output(&[], &[v])?;
        Ok(v)
    }

    /// `k(x, x)` at a checked query.
    fn prior_at(&self, x: &[f64]) -> f64 {
        let h = &self.hyperparameters;
        if h.has_basis() {
            h.signal_variance + h.basis_variance_at(x)
        } else {
            h.signal_variance
        }
    }

    /// Prior latent variance per output column in original units, `σ_f² · scale_c²`
    /// (the same units as [`Prediction::variance`]).
    pub fn prior_variance_per_output(&self) -> Vec<f64> {
        self.scaling
            .scale
            .iter()
            .map(|s| self.hyperparameters.signal_variance * s * s)
            .collect()
    }

    fn check_query(&self, x_star: &[f64]) -> Result<(), GpError> {
        if x_star.len() != self.n_inputs() {
            return Err(GpError::DimensionMismatch {
                what: "query dimension",
                expected: self.n_inputs(),
                found: x_star.len(),
            });
        }
        if let Some(col) = x_star.iter().position(|v| !v.is_finite()) {
            return Err(GpError::NonFinite {
                kind: DataKind::Query,
                row: 0,
                col,
                value: x_star[col],
            });
        }
        Ok(())
    }

    /// `k* = σ_f² κ(x_i, x_*)` (`+ σ_b² + σ_l² x_iᵀx_*` with a basis) for every training row into
    /// `out` (length n).
    fn cross_covariance(&self, x_star: &[f64], out: &mut [f64]) {
        let hyp = &self.hyperparameters;
        out.iter_mut().for_each(|v| *v = 0.0);
        for (dim, (col, &l)) in self.x.column_iter().zip(&hyp.length_scales).enumerate() {
            let xs = x_star[dim];
            for (o, &xi) in out.iter_mut().zip(col.iter()) {
                let t = (xi - xs) / l;
                *o += t * t;
            }
        }
        for o in out.iter_mut() {
            *o = hyp.signal_variance * self.kernel.unit(*o);
        }
        if hyp.has_basis() {
            let (n, x) = (out.len(), self.x.as_slice());
            for (i, o) in out.iter_mut().enumerate() {
                let lin: f64 = x_star
                    .iter()
                    .enumerate()
                    .map(|(dim, &xs)| x[dim * n + i] * xs)
                    .sum();
                *o += hyp.bias_variance + hyp.slope_variance * lin;
            }
        }
    }

    /// Predicts at one query point (length d): mean (Eq. (10)) and variances (Eq. (11)).
    ///
    /// Costs O(n d + n p) for the mean plus O(n²) for the variance (one triangular solve).
    ///
    /// # Errors
    /// [`GpError::DimensionMismatch`] for a wrong query length, [`GpError::NonFinite`].
    pub fn predict(&self, x_star: &[f64]) -> Result<Prediction, GpError> {
        self.check_query(x_star)?;
        let n = self.n_samples();
        let mut k = vec![0.0; n];
        self.cross_covariance(x_star, &mut k);
        let mean = self.scaled_mean_to_original(&k);
        lml::forward_substitute(self.chol.as_slice(), n, &mut k);
        let raw = self.prior_at(x_star) - k.iter().map(|v| v * v).sum::<f64>();
        check_finite_output(&mean, &[raw])?;
        let p = self.finish(mean, raw);
        // The variance in original units is scaled by the output scale²: a stored model with a
        // huge finite scale overflows it (found by the fuzzer, seed `crash-gp-inf-variance.mpf`).
        check_finite_output(&p.mean, &p.variance)?;
        check_finite_output(&p.mean, &p.noisy_variance)?;
        Ok(p)
    }

    /// [`Gp::predict`] of output column `c` only, with the scratch buffer `buf` (resized to
    /// `n`) instead of allocations: the same mean, latent variance and prior variance
    /// ([`Gp::prior_variance_at`]), bit for bit, and the same checks. For many small GPs
    /// predicted at one query (a committee's per-entry experts).
    ///
    /// # Errors
    /// As [`Gp::predict`]; [`GpError::DimensionMismatch`] for `c` outside the outputs.
    pub fn predict_output(
        &self,
        x_star: &[f64],
        c: usize,
        buf: &mut Vec<f64>,
    ) -> Result<OutputPrediction, GpError> {
        self.check_query(x_star)?;
        if c >= self.n_outputs() {
            return Err(GpError::DimensionMismatch {
                what: "output column",
                expected: self.n_outputs(),
                found: c,
            });
        }
        let n = self.n_samples();
        buf.clear();
        buf.resize(n, 0.0);
        self.cross_covariance(x_star, buf);
        let m: f64 = self
            .alpha
            .column(c)
            .iter()
            .zip(buf.iter())
            .map(|(a, k)| a * k)
            .sum();
        let mean = self.scaling.mean[c] + self.scaling.scale[c] * m;
        lml::forward_substitute(self.chol.as_slice(), n, buf);
        let prior = self.prior_at(x_star);
        let raw = prior - buf.iter().map(|v| v * v).sum::<f64>();
        check_finite_output(&[mean], &[raw])?;
        let latent = raw.max(0.0);
        let noise = self.hyperparameters.noise_variance;
        let s2 = self.scaling.scale[c] * self.scaling.scale[c];
        check_finite_output(&[mean], &[latent * s2, (latent + noise) * s2])?;
        check_finite_output(&[], &[prior])?;
        Ok(OutputPrediction {
            mean,
            latent_variance: latent,
            prior_variance: prior,
        })
    }

    fn scaled_mean_to_original(&self, k: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.n_outputs()];
        self.mean_into(k, &mut out);
        out
    }

    /// `mean_c + scale_c · αᵀ_c k*` for every output column into `out` (length p).
    fn mean_into(&self, k: &[f64], out: &mut [f64]) {
        for (c, (o, a)) in out.iter_mut().zip(self.alpha.column_iter()).enumerate() {
            let m: f64 = a.iter().zip(k).map(|(a, k)| a * k).sum();
            *o = self.scaling.mean[c] + self.scaling.scale[c] * m;
        }
    }

    fn finish(&self, mean: Vec<f64>, raw: f64) -> Prediction {
        let clipped = raw < 0.0;
        let latent_variance = raw.max(0.0);
        let noise = self.hyperparameters.noise_variance;
        let s2 = self.scaling.scale.iter().map(|s| s * s);
        let variance = s2.clone().map(|s2| latent_variance * s2).collect();
        let noisy_variance = s2.map(|s2| (latent_variance + noise) * s2).collect();
        Prediction {
            mean,
            latent_variance,
            variance,
            noisy_variance,
            clipped,
        }
    }

    /// Predictive means only (Eq. (10)), original units: O(n (d + p)), no triangular solve.
    ///
    /// # Errors
    /// As [`Gp::predict`].
    pub fn predict_mean(&self, x_star: &[f64]) -> Result<Vec<f64>, GpError> {
        self.check_query(x_star)?;
        let mut k = vec![0.0; self.n_samples()];
        self.cross_covariance(x_star, &mut k);
        let mean = self.scaled_mean_to_original(&k);
        check_finite_output(&mean, &[])?;
        Ok(mean)
    }

    /// Predicts at every row of `x_star` (m × d), marginally (as [`Gp::predict`] per row).
    ///
    /// Queries are processed in blocks of 128 whose cross-covariances are solved against the
    /// Cholesky factor in one blocked triangular solve (faer), so large n is compute-bound
    /// rather than bound by streaming the factor once per query.
    ///
    /// # Errors
    /// As [`Gp::predict`] (the first failing row).
    pub fn predict_batch(&self, x_star: &DMatrix<f64>) -> Result<Vec<Prediction>, GpError> {
        let (m, p) = (x_star.nrows(), self.n_outputs());
        let mut mean = vec![0.0; m * p];
        let mut raw = vec![0.0; m];
        self.batch_core(x_star, &mut mean, &mut raw)?;
        let out: Vec<Prediction> = mean
            .chunks_exact(p.max(1))
            .zip(raw)
            .map(|(mu, v)| self.finish(mu.to_vec(), v))
            .collect();
        for pred in &out {
            check_finite_output(&pred.mean, &pred.variance)?;
            check_finite_output(&pred.mean, &pred.noisy_variance)?;
        }
        Ok(out)
    }

    /// Allocation-light batch prediction for hot loops: means (original units, row-major m × p)
    /// into `mean` and latent variances (scaled units, clipped at 0) into `latent_variance`.
    /// Returns how many variances were clipped. One n × 128 buffer is allocated per call.
    ///
    /// # Errors
    /// As [`Gp::predict`] (the first failing row; the outputs are then partly written).
    ///
    /// # Panics
    /// If `mean.len() != m · p` or `latent_variance.len() != m`.
    pub fn predict_batch_into(
        &self,
        x_star: &DMatrix<f64>,
        mean: &mut [f64],
        latent_variance: &mut [f64],
    ) -> Result<usize, GpError> {
        let m = x_star.nrows();
        assert_eq!(mean.len(), m * self.n_outputs(), "mean needs m · p entries");
        assert_eq!(latent_variance.len(), m, "latent_variance needs m entries");
        self.batch_core(x_star, mean, latent_variance)?;
        let mut n_clipped = 0;
        for v in latent_variance.iter_mut() {
            if *v < 0.0 {
                *v = 0.0;
                n_clipped += 1;
            }
        }
        Ok(n_clipped)
    }

    /// Means (original units, row-major m × p) and raw (unclipped) latent variances.
    fn batch_core(
        &self,
        x_star: &DMatrix<f64>,
        mean: &mut [f64],
        raw: &mut [f64],
    ) -> Result<(), GpError> {
        const BLOCK: usize = 128;
        let (n, m, p) = (self.n_samples(), x_star.nrows(), self.n_outputs());
        let mut row = vec![0.0; x_star.ncols()];
        let mut ks = vec![0.0; n * BLOCK.min(m)];
        for start in (0..m).step_by(BLOCK) {
            let b = BLOCK.min(m - start);
            for j in 0..b {
                row.iter_mut()
                    .zip(x_star.row(start + j).iter())
                    .for_each(|(r, v)| *r = *v);
                self.check_query(&row)?;
                let col = &mut ks[j * n..(j + 1) * n];
                self.cross_covariance(&row, col);
                self.mean_into(col, &mut mean[(start + j) * p..(start + j + 1) * p]);
                raw[start + j] = self.prior_at(&row);
            }
            self.solve_lower_block(&mut ks[..n * b], b);
            for j in 0..b {
                let v = &ks[j * n..(j + 1) * n];
                raw[start + j] -= v.iter().map(|x| x * x).sum::<f64>();
            }
        }
        check_finite_output(mean, raw)
    }

    /// `L⁻¹ B` in place for a column-major n × b block.
    fn solve_lower_block(&self, block: &mut [f64], b: usize) {
        let n = self.n_samples();
        if n <= lml::SMALL_N {
            for col in block.chunks_exact_mut(n) {
                lml::forward_substitute(self.chol.as_slice(), n, col);
            }
        } else {
            let l = faer::MatRef::from_column_major_slice(self.chol.as_slice(), n, n);
            let rhs = faer::MatMut::from_column_major_slice_mut(block, n, b);
            faer::linalg::triangular_solve::solve_lower_triangular_in_place(l, rhs, faer::Par::Seq);
        }
    }

    /// Joint predictive distribution of a batch `x_star` (m × d): means and the full m × m latent
    /// covariance. O(n² m + n m²).
    ///
    /// # Errors
    /// As [`Gp::predict`].
    pub fn predict_covariance(
        &self,
        x_star: &DMatrix<f64>,
    ) -> Result<PredictiveCovariance, GpError> {
        let (n, m) = (self.n_samples(), x_star.nrows());
        let mut ks = DMatrix::zeros(n, m);
        let mut row = vec![0.0; x_star.ncols()];
        let mut mean = DMatrix::zeros(m, self.n_outputs());
        for j in 0..m {
            row.iter_mut()
                .zip(x_star.row(j).iter())
                .for_each(|(r, v)| *r = *v);
            self.check_query(&row)?;
            let mut col = ks.column_mut(j);
            self.cross_covariance(&row, col.as_mut_slice());
            let mu = self.scaled_mean_to_original(col.as_slice());
            mean.row_mut(j).iter_mut().zip(mu).for_each(|(o, v)| *o = v);
        }
        self.solve_lower_block(ks.as_mut_slice(), m);
        let hyp = &self.hyperparameters;
        let mut latent = -(ks.transpose() * &ks);
        let mut a = vec![0.0; x_star.ncols()];
        for j in 0..m {
            for i in 0..=j {
                a.iter_mut()
                    .zip(x_star.row(i).iter().zip(x_star.row(j).iter()))
                    .zip(&hyp.length_scales)
                    .for_each(|((o, (p, q)), l)| *o = (p - q) / l);
                let mut kij = hyp.signal_variance * self.kernel.unit(a.iter().map(|v| v * v).sum());
                if hyp.has_basis() {
                    let xx: f64 = x_star
                        .row(i)
                        .iter()
                        .zip(x_star.row(j).iter())
                        .map(|(p, q)| p * q)
                        .sum();
                    kij += hyp.bias_variance + hyp.slope_variance * xx;
                }
                let v = 0.5 * (latent[(i, j)] + latent[(j, i)]) + kij;
                latent[(i, j)] = v;
                latent[(j, i)] = v;
            }
        }
        let mut n_clipped = 0;
        for i in 0..m {
            if latent[(i, i)] < 0.0 {
                latent[(i, i)] = 0.0;
                n_clipped += 1;
            }
        }
        Ok(PredictiveCovariance {
            mean,
            latent,
            n_clipped,
            scale: self.scaling.scale.clone(),
            noise_variance: hyp.noise_variance,
        })
    }
}

/// Predictions from a valid model are finite; only a stored model with huge finite `α` can
/// overflow, and that is reported instead of returned.
fn check_finite_output(mean: &[f64], variance: &[f64]) -> Result<(), GpError> {
    if !mean.iter().all(|v| v.is_finite()) {
        return Err(GpError::NonFiniteResult { what: "mean" });
    }
    if !variance.iter().all(|v| v.is_finite()) {
        return Err(GpError::NonFiniteResult { what: "variance" });
    }
    Ok(())
}
