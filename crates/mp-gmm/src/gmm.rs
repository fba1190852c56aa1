//! The Gaussian mixture model `p(ξ) = Σ_k π_k N(ξ; μ_k, Σ_k)` (Sect. 3.1).

use nalgebra::{DMatrix, DVector};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::error::{GmmError, Result};
use crate::gaussian::Gaussian;
use crate::gmr::Gmr;
use crate::kernel::{self, Mode, Packed};
use crate::linalg;

/// Tolerance on `|Σ π_k − 1|` accepted by [`Gmm::new`] (the weights are then renormalised).
const WEIGHT_SUM_TOL: f64 = 1e-8;

/// A Gaussian mixture model: weights `π_k` (priors, summing to one) and components
/// `N(μ_k, Σ_k)` of one common dimension `D` (Sect. 3.1, Eq. (1)).
///
/// ```
/// use mp_gmm::{Gaussian, Gmm};
/// use nalgebra::{dmatrix, dvector};
/// let a = Gaussian::new(dvector![0.0], dmatrix![1.0])?;
/// let b = Gaussian::new(dvector![4.0], dmatrix![1.0])?;
/// let gmm = Gmm::new(vec![0.5, 0.5], vec![a, b])?;
/// assert_eq!((gmm.n_components(), gmm.dim()), (2, 1));
/// // By symmetry the midpoint is equally explained by both components.
/// let r = gmm.responsibilities(&dmatrix![2.0])?;
/// assert!((r[(0, 0)] - 0.5).abs() < 1e-15);
/// # Ok::<(), mp_gmm::GmmError>(())
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GmmParts", into = "GmmParts")]
pub struct Gmm {
    weights: Vec<f64>,
    components: Vec<Gaussian>,
}

/// Mixture weights checked (finite, non-negative, summing to one within 1e-8) and renormalised;
/// weights already normalised to rounding are kept bit for bit, so that a stored model decodes
/// to exactly the model that was written.
///
/// # Errors
/// [`GmmError::BadWeights`].
pub(crate) fn checked_weights(weights: Vec<f64>) -> Result<Vec<f64>> {
    let sum: f64 = weights.iter().sum();
    if weights.iter().any(|w| !w.is_finite() || *w < 0.0) {
        return Err(GmmError::BadWeights {
            sum,
            reason: "weights must be finite and non-negative",
        });
    }
    if (sum - 1.0).abs() > WEIGHT_SUM_TOL {
        return Err(GmmError::BadWeights {
            sum,
            reason: "weights must sum to one",
        });
    }
    Ok(if (sum - 1.0).abs() <= 8.0 * f64::EPSILON {
        weights
    } else {
        weights.into_iter().map(|w| w / sum).collect()
    })
}

/// Serialised form of a [`Gmm`] (re-validated on deserialisation).
#[derive(Clone, Debug, Serialize, Deserialize)]
struct GmmParts {
    weights: Vec<f64>,
    components: Vec<Gaussian>,
}

impl TryFrom<GmmParts> for Gmm {
    type Error = GmmError;
    fn try_from(p: GmmParts) -> Result<Self> {
        Gmm::new(p.weights, p.components)
    }
}

impl From<Gmm> for GmmParts {
    fn from(g: Gmm) -> Self {
        GmmParts {
            weights: g.weights,
            components: g.components,
        }
    }
}

impl Gmm {
    /// Builds a mixture from weights and components.
    ///
    /// The weights must be finite, non-negative and sum to one within 1e-8 (they are then
    /// renormalised, unless they already sum to one within rounding: then they are kept bit for
    /// bit, so that a decoded model equals the one that was encoded).
    ///
    /// # Errors
    /// [`GmmError::EmptyData`] for no components, [`GmmError::DimMismatch`] if the lengths or
    /// the components' dimensions differ, [`GmmError::BadWeights`] for invalid weights.
    pub fn new(weights: Vec<f64>, components: Vec<Gaussian>) -> Result<Self> {
        if components.is_empty() {
            return Err(GmmError::EmptyData {
                n_samples: 0,
                dim: 0,
            });
        }
        if weights.len() != components.len() {
            return Err(GmmError::DimMismatch {
                what: "number of weights vs components",
                expected: components.len(),
                got: weights.len(),
            });
        }
        let d = components[0].dim();
        if let Some(c) = components.iter().find(|c| c.dim() != d) {
            return Err(GmmError::DimMismatch {
                what: "component dimension",
                expected: d,
                got: c.dim(),
            });
        }
        let weights = checked_weights(weights)?;
        Ok(Gmm {
            weights,
            components,
        })
    }

    /// Internal constructor for trusted parts (weights already normalised).
    pub(crate) fn from_parts(weights: Vec<f64>, components: Vec<Gaussian>) -> Self {
        Gmm {
            weights,
            components,
        }
    }

    /// The weights `π_k`.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// The components `N(μ_k, Σ_k)`.
    pub fn components(&self) -> &[Gaussian] {
        &self.components
    }

    /// Component `k`.
    ///
    /// # Panics
    /// If `k >= n_components()`.
    pub fn component(&self, k: usize) -> &Gaussian {
        &self.components[k]
    }

    /// The number of components `K`.
    pub fn n_components(&self) -> usize {
        self.components.len()
    }

    /// The dimension `D`.
    pub fn dim(&self) -> usize {
        self.components[0].dim()
    }

    /// The number of free parameters of a full-covariance mixture:
    /// `(K − 1) + K D + K D (D + 1) / 2`.
    pub fn n_parameters(&self) -> usize {
        let (k, d) = (self.n_components(), self.dim());
        (k - 1) + k * d + k * d * (d + 1) / 2
    }

    /// `ln p(x)` for one point (log-sum-exp over components).
    ///
    /// # Panics
    /// If `x.len() != self.dim()`.
    pub fn log_density(&self, x: &[f64]) -> f64 {
        let v: Vec<f64> = self
            .weights
            .iter()
            .zip(&self.components)
            .map(|(w, c)| w.ln() + c.log_density(x))
            .collect();
        linalg::log_sum_exp(&v)
    }

    /// Total log-likelihood `Σ_i ln p(x_i)` of the samples (rows of `data`, `N×D`).
    ///
    /// # Errors
    /// [`GmmError::EmptyData`], [`GmmError::DimMismatch`] (columns ≠ `D`),
    /// [`GmmError::NonFinite`].
    pub fn log_likelihood(&self, data: &DMatrix<f64>) -> Result<f64> {
        let rows = pack_rows(data, Some(self.dim()))?;
        let parallel = data.nrows() >= kernel::DEFAULT_PARALLEL_THRESHOLD;
        Ok(kernel::pass(&Packed::from_gmm(self), &rows, Mode::LogLik, parallel).ll)
    }

    /// Mean log-likelihood per sample, `(1/N) Σ_i ln p(x_i)` (scikit-learn's `score`).
    ///
    /// # Errors
    /// As [`Gmm::log_likelihood`].
    pub fn mean_log_likelihood(&self, data: &DMatrix<f64>) -> Result<f64> {
        Ok(self.log_likelihood(data)? / data.nrows() as f64)
    }

    /// Bayesian information criterion `−2 ln L + p ln N` (lower is better).
    ///
    /// # Errors
    /// As [`Gmm::log_likelihood`].
    pub fn bic(&self, data: &DMatrix<f64>) -> Result<f64> {
        let ll = self.log_likelihood(data)?;
        Ok(-2.0 * ll + self.n_parameters() as f64 * (data.nrows() as f64).ln())
    }

    /// Akaike information criterion `−2 ln L + 2 p` (lower is better).
    ///
    /// # Errors
    /// As [`Gmm::log_likelihood`].
    pub fn aic(&self, data: &DMatrix<f64>) -> Result<f64> {
        let ll = self.log_likelihood(data)?;
        Ok(-2.0 * ll + 2.0 * self.n_parameters() as f64)
    }

    /// Posterior responsibilities `p(k | x_i)` (`N×K`, rows sum to one), computed in log space
    /// with log-sum-exp (the E-step of Sect. 3.2).
    ///
    /// # Errors
    /// As [`Gmm::log_likelihood`].
    pub fn responsibilities(&self, data: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        let rows = pack_rows(data, Some(self.dim()))?;
        let parallel = data.nrows() >= kernel::DEFAULT_PARALLEL_THRESHOLD;
        let (resp, _) = kernel::responsibilities(&Packed::from_gmm(self), &rows, parallel);
        Ok(DMatrix::from_row_slice(
            data.nrows(),
            self.n_components(),
            &resp,
        ))
    }

    /// Reorders the components by increasing mean along `dim` (stable; e.g. the time input),
    /// so that component `k` is the same phase across models fitted on different
    /// demonstrations. Returns the permutation: entry `k` is the old index of new component `k`.
    ///
    /// # Errors
    /// [`GmmError::BadDims`] if `dim >= self.dim()`.
    pub fn sort_components_by(&mut self, dim: usize) -> Result<Vec<usize>> {
        crate::gaussian::check_dims(&[dim], self.dim(), false)?;
        let mut order: Vec<usize> = (0..self.n_components()).collect();
        order.sort_by(|&a, &b| {
            self.components[a].mean()[dim].total_cmp(&self.components[b].mean()[dim])
        });
        self.weights = order.iter().map(|&k| self.weights[k]).collect();
        self.components = order.iter().map(|&k| self.components[k].clone()).collect();
        Ok(order)
    }

    /// Gaussian mixture regression on `input_dims` (Sect. 3.1, Eqs. (1)–(3)); the outputs are
    /// the remaining dims in increasing order.
    ///
    /// # Errors
    /// [`GmmError::BadDims`] for an invalid input list, [`GmmError::NotSpd`] if a conditional
    /// covariance is not SPD through round-off.
    pub fn gmr(&self, input_dims: &[usize]) -> Result<Gmr> {
        Gmr::new(self.clone(), input_dims)
    }

    /// The marginal mixture over `dims` (same weights, marginal components).
    ///
    /// # Errors
    /// [`GmmError::BadDims`] for an invalid list.
    pub fn marginal(&self, dims: &[usize]) -> Result<Gmm> {
        let comps = self
            .components
            .iter()
            .map(|c| c.marginal(dims))
            .collect::<Result<Vec<_>>>()?;
        Ok(Gmm::from_parts(self.weights.clone(), comps))
    }

    /// Draws `n` samples (rows of the `n×D` result): a component by its weight, then a point
    /// from it.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R, n: usize) -> DMatrix<f64> {
        let d = self.dim();
        let mut out = DMatrix::zeros(n, d);
        for i in 0..n {
            let u: f64 = rng.random();
            let mut acc = 0.0;
            let mut k = self.n_components() - 1;
            for (c, w) in self.weights.iter().enumerate() {
                acc += w;
                if u < acc {
                    k = c;
                    break;
                }
            }
            let x: DVector<f64> = self.components[k].sample(rng);
            out.row_mut(i).copy_from(&x.transpose());
        }
        out
    }
}

/// Validates an `N×D` data matrix (rows are samples) and copies it to a row-major buffer.
pub(crate) fn pack_rows(data: &DMatrix<f64>, dim: Option<usize>) -> Result<Vec<f64>> {
    let (n, d) = data.shape();
    if n == 0 || d == 0 {
        return Err(GmmError::EmptyData {
            n_samples: n,
            dim: d,
        });
    }
    if let Some(want) = dim
        && want != d
    {
        return Err(GmmError::DimMismatch {
            what: "data columns vs model dimension",
            expected: want,
            got: d,
        });
    }
    if let Some((row, col, value)) = linalg::first_non_finite(data) {
        return Err(GmmError::NonFinite {
            what: "data",
            row,
            col,
            value,
        });
    }
    Ok(linalg::to_row_major(data))
}

mod partition;
#[cfg(test)]
mod tests;
