//! [`ProMpParams`] and the normalised RBF basis over phase.

use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::ProMpError;

/// Settings of a (contextual) ProMP. Every default is movement_primitives 0.9.1's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct ProMpParams {
    /// Number of RBF basis functions per dimension, centred on `linspace(0, 1, n)` (default 10,
    /// `ProMP.__init__(n_weights_per_dim=10)`; centres `self.centers`).
    pub n_weights_per_dim: usize,
    /// How much neighbouring RBFs overlap, in (0, 1); it sets the squared width
    /// `h = −1 / (8 n² ln overlap)` (default 0.7, the `overlap` of `ProMP._rbfs_1d_sequence`).
    pub overlap: f64,
    /// Ridge coefficient λ of the per-demonstration weight fit `(ΦᵀΦ + λI) w = Φᵀy`
    /// (default 1e-12, `lmbda` of `ProMP.weights`).
    pub ridge: f64,
    /// Added to the diagonal of the weight covariance ([`ProMp`](crate::ProMp)) or of the joint
    /// [context, weights] covariance ([`ContextualProMp`](crate::ContextualProMp)) after the
    /// fit (default 0: movement_primitives and gmr's one-component `GMM` add nothing).
    pub covariance_regularizer: f64,
    /// Our extension, not in movement_primitives: append each demonstration's duration
    /// `t_end − t0` after the weights in the contextual joint Gaussian, so that
    /// [`ContextualProMp::predict_duration`](crate::ContextualProMp::predict_duration) can
    /// regress it from the context (default false; it does not change the weight predictions).
    pub learn_duration: bool,
}

impl Default for ProMpParams {
    fn default() -> Self {
        Self::new(10)
    }
}

impl ProMpParams {
    /// The defaults with `n_weights_per_dim` basis functions per dimension.
    pub fn new(n_weights_per_dim: usize) -> Self {
        Self {
            n_weights_per_dim,
            overlap: 0.7,
            ridge: 1e-12,
            covariance_regularizer: 0.0,
            learn_duration: false,
        }
    }

    /// Squared width `h = −1 / (8 n² ln overlap)` of every RBF (`h` in
    /// `ProMP._rbfs_1d_sequence`); an RBF is `exp(−(s − c)² / (2h))`.
    pub fn rbf_width(&self) -> f64 {
        let n = self.n_weights_per_dim as f64;
        -1.0 / (8.0 * n * n * self.overlap.ln())
    }

    /// Checks every field's range.
    ///
    /// # Errors
    /// [`ProMpError::InvalidParameter`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), ProMpError> {
        let bad = |name, value| Err(ProMpError::InvalidParameter { name, value });
        if self.n_weights_per_dim == 0 {
            return bad("n_weights_per_dim", 0.0);
        }
        if !(self.overlap > 0.0 && self.overlap < 1.0) {
            return bad("overlap", self.overlap);
        }
        if !(self.ridge >= 0.0 && self.ridge.is_finite()) {
            return bad("ridge", self.ridge);
        }
        if !(self.covariance_regularizer >= 0.0 && self.covariance_regularizer.is_finite()) {
            return bad("covariance_regularizer", self.covariance_regularizer);
        }
        Ok(())
    }

    /// The `n_weights_per_dim` normalised RBF activations at `phase` (they sum to 1), as
    /// `ProMP._rbfs_1d_point(t, t_max=1)`. Unlike movement_primitives the exponents are shifted
    /// by their maximum before `exp`, so phases far outside [0, 1] give finite activations
    /// instead of 0/0; inside, the values agree to rounding.
    pub fn basis(&self, phase: f64) -> DVector<f64> {
        let n = self.n_weights_per_dim;
        let two_h = 2.0 * self.rbf_width();
        let exponents = DVector::from_fn(n, |k, _| {
            let d = phase - center(k, n);
            -d * d / two_h
        });
        let top = exponents.max();
        let mut a = exponents.map(|e| (e - top).exp());
        let sum = a.sum();
        a /= sum;
        a
    }
}

/// Centre `k` of `n`: numpy's `linspace(0, 1, n)[k]` (`[0.0]` for n = 1).
fn center(k: usize, n: usize) -> f64 {
    if n == 1 {
        0.0
    } else if k == n - 1 {
        1.0
    } else {
        k as f64 * (1.0 / (n - 1) as f64)
    }
}
