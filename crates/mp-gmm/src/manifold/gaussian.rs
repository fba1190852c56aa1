//! Points, samples and Gaussians on the product manifold R^d × S³, and the Gauss–Newton mean.

use nalgebra::{DMatrix, DVector, Vector3};
use serde::{Deserialize, Serialize};

use super::quat::{self, Quat, UNIT_NORM_TOL};
use crate::error::{GmmError, Result};
use crate::gaussian::Gaussian;
use crate::linalg;

/// A point of R^d × S³: `d` Euclidean coordinates (time, position, …) and one unit quaternion.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RdS3Point {
    /// The Euclidean part (`d` entries, possibly none).
    pub euclid: DVector<f64>,
    /// The orientation.
    pub quat: Quat,
}

impl RdS3Point {
    /// The tangent coordinates of `(euclid, q)` at this point: `[e − μ_e; log_μq(q)]`
    /// (`d + 3` entries; the rotation [`log_map`](quat::log_map), so `q` and `−q` agree).
    ///
    /// # Panics
    /// If `euclid.len()` differs from this point's `d`.
    pub fn log(&self, euclid: &[f64], q: &Quat) -> DVector<f64> {
        let mut out = DVector::zeros(self.euclid.len() + 3);
        self.log_into(euclid, q, out.as_mut_slice());
        out
    }

    /// As [`RdS3Point::log`] into a slice of length `d + 3` (internal, no allocation).
    pub(crate) fn log_into(&self, euclid: &[f64], q: &Quat, out: &mut [f64]) {
        let d = self.euclid.len();
        assert_eq!(euclid.len(), d, "Euclidean part of length {}", euclid.len());
        for a in 0..d {
            out[a] = euclid[a] - self.euclid[a];
        }
        let l = quat::log_map(&self.quat, q);
        out[d..d + 3].copy_from_slice(l.as_slice());
    }

    /// The point reached from here along the tangent vector `u = [u_e; u_q]`:
    /// `(μ_e + u_e, exp_μq(u_q))`.
    ///
    /// # Panics
    /// If `u.len() != d + 3`.
    pub fn exp(&self, u: &[f64]) -> RdS3Point {
        let d = self.euclid.len();
        assert_eq!(u.len(), d + 3, "tangent vector of length {}", u.len());
        RdS3Point {
            euclid: DVector::from_fn(d, |a, _| self.euclid[a] + u[a]),
            quat: quat::exp_map(&self.quat, &Vector3::new(u[d], u[d + 1], u[d + 2])),
        }
    }
}

/// Samples on R^d × S³: `N` rows of `d` Euclidean coordinates (row-major) and `N` unit
/// quaternions. Signs of the quaternions are kept as given: everything in this module is
/// invariant under `q → −q` (use [`make_continuous`](quat::make_continuous) for methods that are
/// not).
#[derive(Clone, Debug, PartialEq)]
pub struct RdS3Samples {
    d: usize,
    euclid: Vec<f64>,
    quats: Vec<Quat>,
}

impl RdS3Samples {
    /// Checks and packs `N×d` Euclidean coordinates (rows are samples; `d = 0` is allowed) and
    /// `N` quaternions `[w, x, y, z]`, normalised with the tolerance [`UNIT_NORM_TOL`].
    ///
    /// # Errors
    /// [`GmmError::EmptyData`] for no rows, [`GmmError::DimMismatch`] if the counts differ,
    /// [`GmmError::NonFinite`] (`what = "data"` or `"quaternion"`, with the row) and
    /// [`GmmError::NotUnitQuaternion`] (with the row).
    pub fn new(euclid: &DMatrix<f64>, quats: &[[f64; 4]]) -> Result<Self> {
        let quats = quat::normalize_quats(quats, UNIT_NORM_TOL)?;
        Self::from_quats(euclid, quats)
    }

    /// As [`RdS3Samples::new`] with quaternions already checked.
    ///
    /// # Errors
    /// As [`RdS3Samples::new`], except the quaternion checks.
    pub fn from_quats(euclid: &DMatrix<f64>, quats: Vec<Quat>) -> Result<Self> {
        let n = quats.len();
        if n == 0 {
            return Err(GmmError::EmptyData {
                n_samples: 0,
                dim: euclid.ncols() + 3,
            });
        }
        if euclid.nrows() != n {
            return Err(GmmError::DimMismatch {
                what: "Euclidean rows vs quaternions",
                expected: n,
                got: euclid.nrows(),
            });
        }
        if let Some((row, col, value)) = linalg::first_non_finite(euclid) {
            return Err(GmmError::NonFinite {
                what: "data",
                row,
                col,
                value,
            });
        }
        Ok(RdS3Samples {
            d: euclid.ncols(),
            euclid: linalg::to_row_major(euclid),
            quats,
        })
    }

    /// Number of samples `N`.
    pub fn len(&self) -> usize {
        self.quats.len()
    }

    /// Whether there are no samples (never true for a constructed value).
    pub fn is_empty(&self) -> bool {
        self.quats.is_empty()
    }

    /// Euclidean dimension `d`.
    pub fn euclid_dim(&self) -> usize {
        self.d
    }

    /// Euclidean coordinates of sample `i`.
    ///
    /// # Panics
    /// If `i >= len()`.
    pub fn euclid(&self, i: usize) -> &[f64] {
        &self.euclid[i * self.d..(i + 1) * self.d]
    }

    /// Quaternion of sample `i`.
    ///
    /// # Panics
    /// If `i >= len()`.
    pub fn quat(&self, i: usize) -> Quat {
        self.quats[i]
    }

    /// All quaternions.
    pub fn quats(&self) -> &[Quat] {
        &self.quats
    }

    /// The Euclidean part, row-major (internal).
    pub(crate) fn euclid_rows(&self) -> &[f64] {
        &self.euclid
    }
}

/// Iteration cap and tolerance of a Gauss–Newton estimate on the manifold (the weighted mean,
/// the GMR output). Defaults: `max_iter = 100`, `tol = 1e-12` on the norm of the tangent step
/// (pbdlib runs a fixed 10 iterations; on concentrated data the step is below 1e-12 by then).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct GaussNewton {
    /// Maximum number of iterations (≥ 1).
    pub max_iter: usize,
    /// Stop when the tangent step is shorter than this (> 0).
    pub tol: f64,
}

impl Default for GaussNewton {
    fn default() -> Self {
        GaussNewton {
            max_iter: 100,
            tol: 1e-12,
        }
    }
}

impl GaussNewton {
    /// Iteration cap `max_iter` and step tolerance `tol`.
    pub fn new(max_iter: usize, tol: f64) -> Self {
        GaussNewton { max_iter, tol }
    }

    /// # Errors
    /// [`GmmError::BadParam`] for `max_iter = 0` or a `tol` that is not finite and positive.
    pub fn validate(&self) -> Result<()> {
        if self.max_iter == 0 {
            return Err(GmmError::BadParam {
                name: "gauss_newton.max_iter",
                value: 0.0,
                reason: "must be at least 1",
            });
        }
        if !(self.tol > 0.0 && self.tol.is_finite()) {
            return Err(GmmError::BadParam {
                name: "gauss_newton.tol",
                value: self.tol,
                reason: "must be finite and positive",
            });
        }
        Ok(())
    }
}

/// A weighted mean on R^d × S³ and how the Gauss–Newton iteration got there.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct MeanEstimate {
    /// The mean.
    pub mean: RdS3Point,
    /// Iterations performed.
    pub n_iter: usize,
    /// Norm of the last tangent step (< `tol`).
    pub last_step: f64,
}

/// The weighted Fréchet mean `argmin_μ Σ_i w_i d(μ, x_i)²` by Gauss–Newton (Calinon 2020,
/// Eq. (6); pbdlib's `MuMan` update): `μ ← exp_μ(Σ_i w_i log_μ(x_i) / Σ_i w_i)` until the step
/// is shorter than `gn.tol`. The Euclidean part is the weighted average (exact after one step).
///
/// Starts at `start`, or at the sample of largest weight (the first on ties). Weights need not
/// be normalised.
///
/// # Errors
/// [`GmmError::BadWeights`] for weights of the wrong number, negative, non-finite or all zero;
/// [`GmmError::NotConverged`] after `gn.max_iter` iterations (data spread near the antipodal
/// ambiguity, `π/2` on S³, have no unique mean); [`GmmError::DimMismatch`] for a `start` of the
/// wrong dimension; parameter errors of [`GaussNewton::validate`].
pub fn weighted_mean(
    samples: &RdS3Samples,
    weights: &[f64],
    start: Option<&RdS3Point>,
    gn: &GaussNewton,
) -> Result<MeanEstimate> {
    gn.validate()?;
    let sum = check_weights(weights, samples.len())?;
    let start = match start {
        Some(p) => {
            if p.euclid.len() != samples.euclid_dim() {
                return Err(GmmError::DimMismatch {
                    what: "start point vs samples",
                    expected: samples.euclid_dim(),
                    got: p.euclid.len(),
                });
            }
            p.clone()
        }
        None => {
            let mut best = 0;
            for (i, w) in weights.iter().enumerate() {
                if *w > weights[best] {
                    best = i;
                }
            }
            RdS3Point {
                euclid: DVector::from_column_slice(samples.euclid(best)),
                quat: samples.quat(best),
            }
        }
    };
    gauss_newton_mean(samples, weights, sum, start, gn, None)
}

/// Checks weights and returns their sum.
pub(crate) fn check_weights(weights: &[f64], n: usize) -> Result<f64> {
    let sum: f64 = weights.iter().sum();
    if weights.len() != n {
        return Err(GmmError::DimMismatch {
            what: "number of weights vs samples",
            expected: n,
            got: weights.len(),
        });
    }
    if weights.iter().any(|w| !(w.is_finite() && *w >= 0.0)) {
        return Err(GmmError::BadWeights {
            sum,
            reason: "weights must be finite and non-negative",
        });
    }
    if !(sum > 0.0 && sum.is_finite()) {
        return Err(GmmError::BadWeights {
            sum,
            reason: "weights must have a positive finite sum",
        });
    }
    Ok(sum)
}

/// The Gauss–Newton loop (trusted inputs; `sum` = Σ w).
pub(crate) fn gauss_newton_mean(
    samples: &RdS3Samples,
    weights: &[f64],
    sum: f64,
    start: RdS3Point,
    gn: &GaussNewton,
    component: Option<usize>,
) -> Result<MeanEstimate> {
    let d = samples.euclid_dim();
    let mut mean = start;
    let mut step = vec![0.0; d + 3];
    let mut t = vec![0.0; d + 3];
    let mut last = f64::INFINITY;
    for it in 1..=gn.max_iter {
        step.fill(0.0);
        for (i, &w) in weights.iter().enumerate() {
            if w == 0.0 {
                continue;
            }
            mean.log_into(samples.euclid(i), &samples.quat(i), &mut t);
            for a in 0..d + 3 {
                step[a] += w * t[a];
            }
        }
        step.iter_mut().for_each(|s| *s /= sum);
        last = step.iter().map(|s| s * s).sum::<f64>().sqrt();
        mean = mean.exp(&step);
        if last < gn.tol {
            return Ok(MeanEstimate {
                mean,
                n_iter: it,
                last_step: last,
            });
        }
    }
    Err(GmmError::NotConverged {
        what: "Gauss-Newton mean on R^d x S3",
        component,
        n_iter: gn.max_iter,
        last_change: last,
    })
}

/// `Σ_i w_i log_μ(x_i) log_μ(x_i)ᵀ / Σ w + reg · I`, row-major `(d+3)²` (pbdlib's `Sigma` update:
/// at the Gauss–Newton fixed point the weighted mean of the tangent vectors is zero, so it is
/// not subtracted).
pub(crate) fn tangent_scatter(
    samples: &RdS3Samples,
    weights: &[f64],
    sum: f64,
    mean: &RdS3Point,
    reg: f64,
) -> Vec<f64> {
    let e = samples.euclid_dim() + 3;
    let mut cov = vec![0.0; e * e];
    let mut t = vec![0.0; e];
    for (i, &w) in weights.iter().enumerate() {
        if w == 0.0 {
            continue;
        }
        mean.log_into(samples.euclid(i), &samples.quat(i), &mut t);
        for a in 0..e {
            let wa = w * t[a];
            for b in a..e {
                cov[a * e + b] += wa * t[b];
            }
        }
    }
    for a in 0..e {
        for b in a..e {
            let v = cov[a * e + b] / sum;
            cov[a * e + b] = v;
            cov[b * e + a] = v;
        }
        cov[a * e + a] += reg;
    }
    cov
}

/// A Gaussian on R^d × S³ (Zeestraten et al. 2017; Calinon 2020): a mean point `μ` and a
/// covariance `Σ` of the tangent coordinates at `μ` (`(d+3)×(d+3)`, Euclidean block first, then
/// the 3 quaternion tangent coordinates). Its density is the tangent-space one,
/// `N(log_μ(x); 0, Σ)` with the normaliser `√((2π)^(d+3) |Σ|)` — the usual approximation for
/// concentrated distributions, not a density with respect to the volume of S³.
///
/// ```
/// use mp_gmm::manifold::{Quat, RdS3Gaussian, RdS3Point};
/// use nalgebra::{DMatrix, dvector};
/// let mean = RdS3Point { euclid: dvector![0.5], quat: Quat::try_new([0.0, 1.0, 0.0, 0.0])? };
/// let g = RdS3Gaussian::new(mean, DMatrix::identity(4, 4) * 0.01)?;
/// // At the mean (either sign of the quaternion): the log-normaliser.
/// let q = Quat::try_new([0.0, -1.0, 0.0, 0.0])?;
/// assert!((g.log_density(&[0.5], &q) - g.tangent().log_normaliser()).abs() < 1e-12);
/// # Ok::<(), mp_gmm::GmmError>(())
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RdS3GaussianParts", into = "RdS3GaussianParts")]
pub struct RdS3Gaussian {
    mean: RdS3Point,
    /// Zero-mean Gaussian of the tangent coordinates at `mean`.
    tangent: Gaussian,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct RdS3GaussianParts {
    mean: RdS3Point,
    #[serde(with = "crate::serde_matrix::one")]
    cov: DMatrix<f64>,
}

impl TryFrom<RdS3GaussianParts> for RdS3Gaussian {
    type Error = GmmError;
    fn try_from(p: RdS3GaussianParts) -> Result<Self> {
        RdS3Gaussian::new(p.mean, p.cov)
    }
}

impl From<RdS3Gaussian> for RdS3GaussianParts {
    fn from(g: RdS3Gaussian) -> Self {
        RdS3GaussianParts {
            cov: g.tangent.cov().clone(),
            mean: g.mean,
        }
    }
}

impl RdS3Gaussian {
    /// Builds the Gaussian with mean `mean` and tangent covariance `cov` (`(d+3)×(d+3)`,
    /// symmetric to 1e-10 relative, positive definite).
    ///
    /// # Errors
    /// [`GmmError::NonFinite`] for a non-finite mean, and the errors of
    /// [`Gaussian::new`] for `cov` (size, symmetry, SPD).
    pub fn new(mean: RdS3Point, cov: DMatrix<f64>) -> Result<Self> {
        Self::new_in(mean, cov, None)
    }

    pub(crate) fn new_in(
        mean: RdS3Point,
        cov: DMatrix<f64>,
        component: Option<usize>,
    ) -> Result<Self> {
        if let Some((i, v)) = linalg::first_non_finite_slice(mean.euclid.as_slice()) {
            return Err(GmmError::NonFinite {
                what: "mean",
                row: i,
                col: 0,
                value: v,
            });
        }
        let e = mean.euclid.len() + 3;
        let tangent = Gaussian::new_in(DVector::zeros(e), cov, component)?;
        Ok(RdS3Gaussian { mean, tangent })
    }

    /// Assembles from a trusted factor (internal).
    pub(crate) fn from_factor(mean: RdS3Point, cov: DMatrix<f64>, chol: Vec<f64>) -> Self {
        let e = mean.euclid.len() + 3;
        RdS3Gaussian {
            mean,
            tangent: Gaussian::from_factor(DVector::zeros(e), cov, chol),
        }
    }

    /// The weighted estimate of Sect. "Gaussians on manifolds" (Calinon 2020): the Gauss–Newton
    /// mean ([`weighted_mean`]) and `Σ = Σ_i w_i log_μ(x_i) log_μ(x_i)ᵀ / Σ w + reg_covar · I`.
    ///
    /// # Errors
    /// As [`weighted_mean`]; [`GmmError::BadParam`] for a negative or non-finite `reg_covar`;
    /// [`GmmError::NotSpd`] if `Σ` is singular (e.g. one point with `reg_covar = 0`).
    pub fn from_weighted(
        samples: &RdS3Samples,
        weights: &[f64],
        gn: &GaussNewton,
        reg_covar: f64,
    ) -> Result<(RdS3Gaussian, MeanEstimate)> {
        if !(reg_covar >= 0.0 && reg_covar.is_finite()) {
            return Err(GmmError::BadParam {
                name: "reg_covar",
                value: reg_covar,
                reason: "must be finite and non-negative",
            });
        }
        let est = weighted_mean(samples, weights, None, gn)?;
        let sum: f64 = weights.iter().sum();
        let e = samples.euclid_dim() + 3;
        let cov = tangent_scatter(samples, weights, sum, &est.mean, reg_covar);
        let g = RdS3Gaussian::new(est.mean.clone(), DMatrix::from_row_slice(e, e, &cov))?;
        Ok((g, est))
    }

    /// The mean point `μ`.
    pub fn mean(&self) -> &RdS3Point {
        &self.mean
    }

    /// The tangent covariance `Σ` at the mean.
    pub fn cov(&self) -> &DMatrix<f64> {
        self.tangent.cov()
    }

    /// The zero-mean Gaussian of the tangent coordinates (its Cholesky factor, log-normaliser).
    pub fn tangent(&self) -> &Gaussian {
        &self.tangent
    }

    /// Euclidean dimension `d`.
    pub fn euclid_dim(&self) -> usize {
        self.mean.euclid.len()
    }

    /// `ln N(log_μ(x); 0, Σ)` of the point `x = (euclid, q)`.
    ///
    /// # Panics
    /// If `euclid.len() != d`.
    pub fn log_density(&self, euclid: &[f64], q: &Quat) -> f64 {
        let t = self.mean.log(euclid, q);
        self.tangent.log_density(t.as_slice())
    }

    /// The covariance parallel-transported to the tangent space at the orientation `to`:
    /// `T Σ Tᵀ` with `T = blkdiag(I_d, transport(μ_q, to))` (pbdlib's `blkdiag(1, Ac)`).
    pub fn transported_cov(&self, to: &Quat) -> DMatrix<f64> {
        let t = block_transport(self.euclid_dim(), &quat::transport(&self.mean.quat, to));
        let mut c = &t * self.tangent.cov() * t.transpose();
        linalg::symmetrise(&mut c);
        c
    }
}

/// `blkdiag(I_n, A)` for a 3×3 transport `A`.
pub(crate) fn block_transport(n: usize, a: &nalgebra::Matrix3<f64>) -> DMatrix<f64> {
    let mut t = DMatrix::identity(n + 3, n + 3);
    for i in 0..3 {
        for j in 0..3 {
            t[(n + i, n + j)] = a[(i, j)];
        }
    }
    t
}
