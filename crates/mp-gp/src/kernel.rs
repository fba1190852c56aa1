//! Stationary ARD kernels and their hyperparameters (the paper's Eq. (9)).

use serde::{Deserialize, Serialize};

use crate::error::{GpError, Hyperparameter};

const SQRT3: f64 = 1.732_050_807_568_877_2;
const SQRT5: f64 = 2.236_067_977_499_79;

/// A stationary covariance function with one length scale per input dimension (ARD).
///
/// With `r² = Σ_d (q_d − q'_d)² / l_d²` the covariances are
/// - `SquaredExponential`: `σ_f² exp(−r²/2)` (the paper's Eq. (9), the noise `σ_ω² δ_ij` added once
///   on the diagonal of the training covariance, see docs/paper-notes.md),
/// - `Matern32`: `σ_f² (1 + √3 r) exp(−√3 r)`,
/// - `Matern52`: `σ_f² (1 + √5 r + 5r²/3) exp(−√5 r)`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Kernel {
    /// ARD squared exponential (RBF), the paper's kernel.
    #[default]
    SquaredExponential,
    /// ARD Matérn with ν = 3/2 (once differentiable sample paths).
    Matern32,
    /// ARD Matérn with ν = 5/2 (twice differentiable sample paths).
    Matern52,
}

impl Kernel {
    /// Covariance at scaled squared distance `r2`, divided by `σ_f²`.
    #[inline]
    pub(crate) fn unit(self, r2: f64) -> f64 {
        match self {
            Self::SquaredExponential => (-0.5 * r2).exp(),
            Self::Matern32 => {
                let s = SQRT3 * r2.sqrt();
                (1.0 + s) * (-s).exp()
            }
            Self::Matern52 => {
                let s = SQRT5 * r2.sqrt();
                (1.0 + s + s * s / 3.0) * (-s).exp()
            }
        }
    }

    /// `g/σ_f²` from the unit covariance `k/σ_f²` at `r2`, where `∂k/∂ln l_d = g · (Δ_d / l_d)²`:
    /// `g = k` (SE), `3σ_f² e^{−√3 r}` (Matérn 3/2), `5/3 σ_f² (1 + √5 r) e^{−√5 r}` (Matérn 5/2),
    /// written without a second exponential.
    #[inline]
    pub(crate) fn slope_from_unit(self, unit: f64, r2: f64) -> f64 {
        match self {
            Self::SquaredExponential => unit,
            Self::Matern32 => 3.0 * unit / (1.0 + SQRT3 * r2.sqrt()),
            Self::Matern52 => {
                let s = SQRT5 * r2.sqrt();
                5.0 / 3.0 * (1.0 + s) * unit / (1.0 + s + s * s / 3.0)
            }
        }
    }
}

/// The GP hyperparameters `θ = {σ_f², l_1..l_d, σ_ω²}` of Eq. (9), in natural units, and the
/// prior variances `σ_b², σ_l²` of an optional explicit linear basis.
///
/// With a basis the covariance is `k(x, x') = σ_f² κ(r) + σ_b² + σ_l² xᵀx'`: the marginal of
/// `f(x) = g(x) + h(x)ᵀb` with `h(x) = [1, x_1..x_d]` and `b ~ N(0, diag(σ_b², σ_l², …, σ_l²))`
/// (Rasmussen & Williams §2.7 with `b̄ = 0`), `x` the inputs exactly as the GP is given them.
/// `σ_b² = σ_l² = 0` (the default when reading data written before the basis existed) is the
/// paper's zero-mean GP.
///
/// The optimiser works on [`Hyperparameters::to_log`]: `[ln σ_f², ln l_1, …, ln l_d, ln σ_ω²]`
/// (the same parametrisation as scikit-learn's `C * RBF + WhiteKernel`), followed by
/// `[ln σ_b², ln σ_l²]` when a basis term is present ([`Hyperparameters::has_basis`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Hyperparameters {
    /// Signal variance `σ_f²` (> 0), in scaled output units.
    pub signal_variance: f64,
    /// One length scale `l_d` (> 0) per input dimension.
    pub length_scales: Vec<f64>,
    /// White-noise variance `σ_ω²` (≥ 0), in scaled output units.
    pub noise_variance: f64,
    /// Prior variance `σ_b²` (≥ 0) of the basis's constant coefficient, in scaled output units
    /// (0: no constant term).
    #[serde(default)]
    pub bias_variance: f64,
    /// Prior variance `σ_l²` (≥ 0) of each slope coefficient, in scaled output units per squared
    /// input unit (0: no linear term).
    #[serde(default)]
    pub slope_variance: f64,
}

impl Hyperparameters {
    /// The zero-mean GP's hyperparameters (no basis term).
    pub fn new(signal_variance: f64, length_scales: Vec<f64>, noise_variance: f64) -> Self {
        Self {
            signal_variance,
            length_scales,
            noise_variance,
            bias_variance: 0.0,
            slope_variance: 0.0,
        }
    }

    /// Whether the explicit linear basis contributes (`σ_b² ≠ 0` or `σ_l² ≠ 0`).
    pub fn has_basis(&self) -> bool {
        self.bias_variance != 0.0 || self.slope_variance != 0.0
    }

    /// Number of packed values: `d + 2`, or `d + 4` with a basis term.
    pub fn n_packed(&self) -> usize {
        self.length_scales.len() + if self.has_basis() { 4 } else { 2 }
    }

    /// Log-space packing `[ln σ_f², ln l_1, …, ln l_d, ln σ_ω²]`, followed by `[ln σ_b², ln σ_l²]`
    /// if [`Hyperparameters::has_basis`] (`ln 0 = −∞` for a zero variance).
    pub fn to_log(&self) -> Vec<f64> {
        let mut v = Vec::with_capacity(self.n_packed());
        v.push(self.signal_variance.ln());
        v.extend(self.length_scales.iter().map(|l| l.ln()));
        v.push(self.noise_variance.ln());
        if self.has_basis() {
            v.push(self.bias_variance.ln());
            v.push(self.slope_variance.ln());
        }
        v
    }

    /// Inverse of [`Hyperparameters::to_log`] without a basis: `d = log.len() − 2`.
    ///
    /// # Panics
    /// If `log.len() < 2`.
    pub fn from_log(log: &[f64]) -> Self {
        assert!(
            log.len() >= 2,
            "packed hyperparameters need at least 2 values"
        );
        let m = log.len();
        Self::new(
            log[0].exp(),
            log[1..m - 1].iter().map(|v| v.exp()).collect(),
            log[m - 1].exp(),
        )
    }

    /// Inverse of [`Hyperparameters::to_log`] with a basis: `d = log.len() − 4`, the last two
    /// values are `ln σ_b², ln σ_l²`.
    ///
    /// # Panics
    /// If `log.len() < 4`.
    pub fn from_log_with_basis(log: &[f64]) -> Self {
        assert!(
            log.len() >= 4,
            "packed hyperparameters with a basis need at least 4 values"
        );
        let m = log.len();
        let mut h = Self::from_log(&log[..m - 2]);
        h.bias_variance = log[m - 2].exp();
        h.slope_variance = log[m - 1].exp();
        h
    }

    /// Overwrites every value from a packing of `d + 2` or `d + 4` entries (d = this `Self`'s
    /// number of length scales); a `d + 2` packing leaves the basis variances as they are.
    pub(crate) fn assign_log(&mut self, v: &[f64]) {
        let d = self.length_scales.len();
        debug_assert!(v.len() == d + 2 || v.len() == d + 4);
        self.signal_variance = v[0].exp();
        for (l, &lv) in self.length_scales.iter_mut().zip(&v[1..=d]) {
            *l = lv.exp();
        }
        self.noise_variance = v[d + 1].exp();
        if v.len() == d + 4 {
            self.bias_variance = v[d + 2].exp();
            self.slope_variance = v[d + 3].exp();
        }
    }

    /// Name of packed index `i` (for error messages and reports).
    pub fn name_of(&self, i: usize) -> Hyperparameter {
        name_of(self.length_scales.len(), i)
    }

    /// The explicit basis's prior variance at `x`, `σ_b² + σ_l² |x|²` (0 without a basis).
    pub(crate) fn basis_variance_at(&self, x: &[f64]) -> f64 {
        self.bias_variance + self.slope_variance * x.iter().map(|v| v * v).sum::<f64>()
    }

    /// Checks `σ_f² > 0`, `l_d > 0`, `σ_ω², σ_b², σ_l² ≥ 0`, all finite, and `d` length scales.
    ///
    /// # Errors
    /// [`GpError::InvalidHyperparameter`] or [`GpError::DimensionMismatch`].
    pub fn validate(&self, d: usize) -> Result<(), GpError> {
        if self.length_scales.len() != d {
            return Err(GpError::DimensionMismatch {
                what: "number of length scales",
                expected: d,
                found: self.length_scales.len(),
            });
        }
        let bad = |hyperparameter, value| GpError::InvalidHyperparameter {
            hyperparameter,
            value,
        };
        if !(self.signal_variance.is_finite() && self.signal_variance > 0.0) {
            return Err(bad(Hyperparameter::SignalVariance, self.signal_variance));
        }
        for (dim, &l) in self.length_scales.iter().enumerate() {
            if !(l.is_finite() && l > 0.0) {
                return Err(bad(Hyperparameter::LengthScale { dim }, l));
            }
        }
        for (name, value) in [
            (Hyperparameter::NoiseVariance, self.noise_variance),
            (Hyperparameter::BiasVariance, self.bias_variance),
            (Hyperparameter::SlopeVariance, self.slope_variance),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(bad(name, value));
            }
        }
        Ok(())
    }
}

/// Name of packed index `i` for `d` inputs: `[σ_f², l_1..l_d, σ_ω², σ_b², σ_l²]`.
pub(crate) fn name_of(d: usize, i: usize) -> Hyperparameter {
    if i == 0 {
        Hyperparameter::SignalVariance
    } else if i <= d {
        Hyperparameter::LengthScale { dim: i - 1 }
    } else if i == d + 1 {
        Hyperparameter::NoiseVariance
    } else if i == d + 2 {
        Hyperparameter::BiasVariance
    } else {
        Hyperparameter::SlopeVariance
    }
}
