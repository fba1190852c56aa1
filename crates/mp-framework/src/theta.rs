//! The GMM parameter vector Θ: an unconstrained encoding that always decodes to a valid GMM,
//! and the library-wide standardisation of Θ.

use mp_gmm::{Gaussian, Gmm};
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use serde::{Deserialize, Serialize};

use crate::error::{FrameworkError, Result};

/// How a component covariance `Σ_k` is written into Θ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum CovarianceEncoding {
    /// Matrix logarithm (log-Euclidean, Arsigny et al. 2006): the lower triangle of `log Σ`,
    /// off-diagonals times √2 so that the vector's Euclidean norm is the Frobenius norm.
    /// Decodes through `exp` of a symmetric matrix (SPD for any vector); rotating a task frame
    /// by `R` maps `log Σ` to `R log Σ Rᵀ`, which keeps Θ smooth in orientation parameters. The
    /// paper preset's (the type's `Default`; [`LibraryParams::new`](crate::LibraryParams::new)
    /// uses [`CovarianceEncoding::Regression`]).
    #[default]
    MatrixLog,
    /// Log-Cholesky (Lin 2019): `Σ = L Lᵀ`, the diagonal of `L` stored as logarithms, the strict
    /// lower triangle raw. Cheaper (no eigen-decomposition), but depends on the order of the
    /// variables.
    LogCholesky,
    /// The regression form of a `[t, x]` component (input: the first variable): `ln Σ^tt`, the
    /// regression matrix `A = Σ^xt (Σ^tt)⁻¹` raw, and the matrix logarithm of the conditional
    /// covariance `Σ̂ = Σ^xx − A Σ^tx` (as [`CovarianceEncoding::MatrixLog`]); decoded as
    /// `Σ^xt = A Σ^tt`, `Σ^xx = Σ̂ + A Σ^tt Aᵀ`, SPD for any vector. The time window
    /// (`π`, `μ^t`, `Σ^tt`) is then a set of entries of its own, and GMR's mean path is linear in
    /// the other ones (means and slopes); with shared time windows
    /// ([`TimePartition::Shared`](crate::TimePartition::Shared)) the fused mixture keeps the
    /// windows exactly and an average of Θs retrieves the average of their paths.
    /// [`LibraryParams::new`](crate::LibraryParams::new)'s choice.
    Regression,
}

/// Exponents are clamped into `±LOG_CLAMP` when decoding (e^40 ≈ 2·10¹⁷).
const LOG_CLAMP: f64 = 40.0;
/// Decoded covariance eigenvalues are floored at this fraction of the largest one, so that a
/// decoded covariance is always numerically SPD (condition number ≤ 10¹²).
const MIN_EIG_RATIO: f64 = 1e-12;

/// Encodes and decodes a `K`-component, `D`-dimensional GMM as a flat vector Θ.
///
/// Layout, per component `k` (blocks of `1 + D + D(D+1)/2`): the centred log-ratio weight
/// `ln π_k − (1/K) Σ_j ln π_j`, the mean `μ_k` (raw), then the covariance block
/// ([`CovarianceEncoding`], lower triangle row by row). Decoding takes the softmax of the weight
/// logits (any vector) and always yields a valid GMM: exponents are clamped into ±40 and
/// covariance eigenvalues floored at 10⁻¹² times the largest, and how often that happened is
/// returned by [`ThetaCodec::decode`].
///
/// ```
/// use mp_framework::{CovarianceEncoding, ThetaCodec};
/// let codec = ThetaCodec::new(2, 3, CovarianceEncoding::MatrixLog);
/// assert_eq!(codec.len(), 2 * (1 + 3 + 6));
/// let (gmm, n_clamped) = codec.decode(&vec![0.3; codec.len()]).unwrap();
/// assert_eq!((gmm.n_components(), n_clamped), (2, 0));
/// let back = codec.encode(&gmm).unwrap();
/// assert!(back.iter().zip(codec.encode(&codec.decode(&back).unwrap().0).unwrap())
///     .all(|(a, b)| (a - b).abs() < 1e-9));
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ThetaCodec {
    /// Number of components `K`.
    pub n_components: usize,
    /// Dimension `D` of a sample `[t, x…]`.
    pub dim: usize,
    /// Covariance encoding.
    pub encoding: CovarianceEncoding,
}

impl ThetaCodec {
    /// A codec for `K = n_components` components of dimension `dim`.
    pub fn new(n_components: usize, dim: usize, encoding: CovarianceEncoding) -> Self {
        Self {
            n_components,
            dim,
            encoding,
        }
    }

    /// Entries per component, `1 + D + D(D+1)/2`.
    pub fn block_len(&self) -> usize {
        1 + self.dim + self.dim * (self.dim + 1) / 2
    }

    /// Length of Θ, `K (1 + D + D(D+1)/2)`.
    pub fn len(&self) -> usize {
        self.n_components * self.block_len()
    }

    /// Whether Θ is empty (`K = 0` or `D = 0`).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The entries of Θ ([`ThetaCodec::len`]) that involve the sample dimensions `dims` (e.g. an
    /// orientation's tangent columns): `(means, all)`, the components' means in those
    /// dimensions and every entry touching them (those means and each covariance entry with a
    /// row or a column among them), in increasing order.
    pub fn entries_of(&self, dims: std::ops::Range<usize>) -> (Vec<usize>, Vec<usize>) {
        let d = self.dim;
        let of = |i: usize| dims.contains(&i);
        // One component's block: the log-weight, the mean, then the covariance's entries.
        let mut cov: Vec<bool> = Vec::with_capacity(d * (d + 1) / 2);
        match self.encoding {
            CovarianceEncoding::MatrixLog | CovarianceEncoding::LogCholesky => {
                for i in 0..d {
                    for j in 0..=i {
                        cov.push(of(i) || of(j));
                    }
                }
            }
            CovarianceEncoding::Regression => {
                // ln σ_tt, the slopes a_i (i ≥ 1), the conditional covariance of dims 1..d.
                cov.push(of(0));
                cov.extend((1..d).map(|i| of(i) || of(0)));
                for i in 1..d {
                    for j in 1..=i {
                        cov.push(of(i) || of(j));
                    }
                }
            }
        }
        let (mut means, mut all) = (Vec::new(), Vec::new());
        for c in 0..self.n_components {
            let at = c * self.block_len();
            let first = means.len();
            means.extend((0..d).filter(|&i| of(i)).map(|i| at + 1 + i));
            all.extend_from_slice(&means[first..]);
            all.extend(
                cov.iter()
                    .enumerate()
                    .filter(|(_, t)| **t)
                    .map(|(e, _)| at + 1 + d + e),
            );
        }
        (means, all)
    }

    /// Flattens a GMM into Θ.
    ///
    /// # Errors
    /// [`FrameworkError::Decode`] wrapping [`mp_gmm::GmmError::DimMismatch`] if the GMM's `K` or
    /// `D` differ from the codec's.
    pub fn encode(&self, gmm: &Gmm) -> Result<Vec<f64>> {
        for (what, expected, got) in [
            ("codec components", self.n_components, gmm.n_components()),
            ("codec dimension", self.dim, gmm.dim()),
        ] {
            if expected != got {
                return Err(FrameworkError::Decode(mp_gmm::GmmError::DimMismatch {
                    what,
                    expected,
                    got,
                }));
            }
        }
        let d = self.dim;
        let logs: Vec<f64> = gmm
            .weights()
            .iter()
            .map(|w| w.max(f64::MIN_POSITIVE).ln())
            .collect();
        let mean_log = logs.iter().sum::<f64>() / logs.len() as f64;
        let mut theta = Vec::with_capacity(self.len());
        for (c, comp) in gmm.components().iter().enumerate() {
            theta.push(logs[c] - mean_log);
            theta.extend_from_slice(comp.mean().as_slice());
            let cov = comp.cov();
            match self.encoding {
                CovarianceEncoding::MatrixLog => {
                    let eig = SymmetricEigen::new(cov.clone());
                    let logm = spectral_map(&eig, |l| l.max(f64::MIN_POSITIVE).ln());
                    push_lower(&mut theta, &logm, d, std::f64::consts::SQRT_2, false);
                }
                CovarianceEncoding::LogCholesky => {
                    let l = comp.cholesky_l();
                    push_lower(&mut theta, &l, d, 1.0, true);
                }
                CovarianceEncoding::Regression => {
                    let stt = cov[(0, 0)];
                    theta.push(stt.max(f64::MIN_POSITIVE).ln());
                    let a: Vec<f64> = (1..d).map(|i| cov[(i, 0)] / stt).collect();
                    theta.extend_from_slice(&a);
                    let cond = DMatrix::from_fn(d - 1, d - 1, |i, j| {
                        cov[(i + 1, j + 1)] - a[i] * stt * a[j]
                    });
                    let eig = SymmetricEigen::new((&cond + cond.transpose()) * 0.5);
                    let logm = spectral_map(&eig, |l| l.max(f64::MIN_POSITIVE).ln());
                    push_lower(&mut theta, &logm, d - 1, std::f64::consts::SQRT_2, false);
                }
            }
        }
        Ok(theta)
    }

    /// Rebuilds a valid GMM from any finite Θ; also returns how many exponents or eigenvalues
    /// were clamped (0 for a Θ produced by [`ThetaCodec::encode`] of a well-conditioned GMM).
    ///
    /// # Errors
    /// [`FrameworkError::Inconsistent`] if `theta.len() != self.len()`;
    /// [`FrameworkError::NonFinite`] for a NaN/inf entry; [`FrameworkError::Decode`] only if
    /// mp-gmm rejects the (SPD by construction) result.
    pub fn decode(&self, theta: &[f64]) -> Result<(Gmm, usize)> {
        if theta.len() != self.len() || self.is_empty() {
            return Err(FrameworkError::Inconsistent {
                reason: format!("Θ has {} entries, the codec {}", theta.len(), self.len()),
            });
        }
        crate::data::check_finite("theta", 0, 0, theta)?;
        let (d, b) = (self.dim, self.block_len());
        let mut n_clamped = 0usize;
        let logits: Vec<f64> = (0..self.n_components).map(|c| theta[c * b]).collect();
        let max = logits.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let exps: Vec<f64> = logits
            .iter()
            .map(|l| clamp_log(l - max, &mut n_clamped).exp())
            .collect();
        let total: f64 = exps.iter().sum();
        let weights: Vec<f64> = exps.iter().map(|e| e / total).collect();
        let mut comps = Vec::with_capacity(self.n_components);
        for c in 0..self.n_components {
            let block = &theta[c * b..(c + 1) * b];
            let mean = DVector::from_column_slice(&block[1..1 + d]);
            let tri = &block[1 + d..];
            let cov = match self.encoding {
                CovarianceEncoding::MatrixLog => exp_sym(tri, d, &mut n_clamped),
                CovarianceEncoding::Regression => {
                    let stt = clamp_log(tri[0], &mut n_clamped).exp();
                    let a = DVector::from_column_slice(&tri[1..d]);
                    let cond = exp_sym(&tri[d..], d - 1, &mut n_clamped);
                    let sxx = cond + &a * a.transpose() * stt;
                    let mut cov = DMatrix::zeros(d, d);
                    cov[(0, 0)] = stt;
                    for i in 1..d {
                        cov[(i, 0)] = a[i - 1] * stt;
                        cov[(0, i)] = a[i - 1] * stt;
                        for j in 1..d {
                            cov[(i, j)] = sxx[(i - 1, j - 1)];
                        }
                    }
                    // SPD in exact arithmetic; for extreme slopes the conditional part can sink
                    // below round-off of `A Σ^tt Aᵀ`: floor the spectrum as for LogCholesky.
                    floor_spectrum(cov, &mut n_clamped)
                }
                CovarianceEncoding::LogCholesky => {
                    let mut l = read_lower(tri, d, 1.0, true);
                    for i in 0..d {
                        l[(i, i)] = clamp_log(l[(i, i)], &mut n_clamped).exp();
                    }
                    // Floor the spectrum as for MatrixLog: L Lᵀ is SPD in exact arithmetic but
                    // can be numerically singular for extreme off-diagonals.
                    floor_spectrum(&l * l.transpose(), &mut n_clamped)
                }
            };
            let cov = (&cov + cov.transpose()) * 0.5;
            comps.push(Gaussian::new(mean, cov).map_err(FrameworkError::Decode)?);
        }
        let gmm = Gmm::new(weights, comps).map_err(FrameworkError::Decode)?;
        Ok((gmm, n_clamped))
    }
}

/// `exp` of the symmetric `d × d` matrix stored by [`push_lower`] (off-diagonals × √2), its
/// log-eigenvalues clamped into ±40 and floored at `ln 10⁻¹²` below the largest (each counted
/// in `n`).
fn exp_sym(tri: &[f64], d: usize, n: &mut usize) -> DMatrix<f64> {
    let s = read_lower(tri, d, 1.0 / std::f64::consts::SQRT_2, false);
    let mut eig = SymmetricEigen::new(s);
    let top = eig
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max)
        .clamp(-LOG_CLAMP, LOG_CLAMP);
    let floor = top + MIN_EIG_RATIO.ln();
    for l in eig.eigenvalues.iter_mut() {
        let v = clamp_log(*l, n);
        if v < floor {
            *n += 1;
        }
        *l = v.max(floor);
    }
    spectral_map(&eig, f64::exp)
}

/// `sigma` with its eigenvalues floored at 10⁻¹² times the largest (one clamp counted in `n`
/// if any was), unchanged if none is below.
fn floor_spectrum(sigma: DMatrix<f64>, n: &mut usize) -> DMatrix<f64> {
    let eig = SymmetricEigen::new(sigma.clone());
    let top = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
    let floor = top * MIN_EIG_RATIO;
    if eig.eigenvalues.iter().any(|&v| v < floor) {
        *n += 1;
        let mut eig = eig;
        eig.eigenvalues.iter_mut().for_each(|v| *v = v.max(floor));
        spectral_map(&eig, |v| v)
    } else {
        sigma
    }
}

/// `x` clamped into `±LOG_CLAMP`, counting a clamp in `n`.
fn clamp_log(x: f64, n: &mut usize) -> f64 {
    if x.abs() > LOG_CLAMP {
        *n += 1;
        x.clamp(-LOG_CLAMP, LOG_CLAMP)
    } else {
        x
    }
}

/// `V f(Λ) Vᵀ`.
fn spectral_map(eig: &SymmetricEigen<f64, nalgebra::Dyn>, f: impl Fn(f64) -> f64) -> DMatrix<f64> {
    let v = &eig.eigenvectors;
    let fl = DMatrix::from_diagonal(&eig.eigenvalues.map(f));
    let m = v * fl * v.transpose();
    (&m + m.transpose()) * 0.5
}

/// Appends the lower triangle of `m` row by row; off-diagonals times `off`, the diagonal as
/// `ln` if `log_diag`.
fn push_lower(out: &mut Vec<f64>, m: &DMatrix<f64>, d: usize, off: f64, log_diag: bool) {
    for i in 0..d {
        for j in 0..=i {
            let v = m[(i, j)];
            out.push(if i != j {
                v * off
            } else if log_diag {
                v.max(f64::MIN_POSITIVE).ln()
            } else {
                v
            });
        }
    }
}

/// Inverse of [`push_lower`] up to the diagonal's `ln` (left for the caller): a symmetric matrix
/// (`symmetric = !lower_only`) or a lower-triangular one.
fn read_lower(tri: &[f64], d: usize, off: f64, lower_only: bool) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(d, d);
    let mut idx = 0;
    for i in 0..d {
        for j in 0..=i {
            let v = if i == j { tri[idx] } else { tri[idx] * off };
            m[(i, j)] = v;
            if !lower_only {
                m[(j, i)] = v;
            }
            idx += 1;
        }
    }
    m
}

/// Relative floor of [`Standardisation::fit_theta`]'s scales.
const SCALE_FLOOR: f64 = 1e-6;

/// Per-column mean and population standard deviation of `rows`.
fn moments(rows: &[Vec<f64>]) -> (Vec<f64>, Vec<f64>) {
    let p = rows.first().map_or(0, Vec::len);
    let n = rows.len().max(1) as f64;
    let mut mean = vec![0.0; p];
    for t in rows {
        mean.iter_mut().zip(t).for_each(|(m, v)| *m += v / n);
    }
    let mut var = vec![0.0; p];
    for t in rows {
        for ((s, v), m) in var.iter_mut().zip(t).zip(&mean) {
            *s += (v - m) * (v - m) / n;
        }
    }
    (mean, var.into_iter().map(f64::sqrt).collect())
}

/// The library-wide centring and scaling of Θ, shared by every expert so that all experts share
/// one GP prior `N(0, σ_f²)` in standardised units (the committee's Eqs. (20)-(21) assume it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Standardisation {
    /// Per-entry mean of Θ over all training demonstrations.
    pub mean: Vec<f64>,
    /// Per-entry population standard deviation (for a numerically constant entry: 1 with
    /// [`Standardisation::fit`], `1e-6 (1 + |mean|)` with [`Standardisation::fit_theta`]).
    pub scale: Vec<f64>,
}

impl Standardisation {
    /// Mean and population deviation of every column of `thetas` (rows are demonstrations).
    pub fn fit(thetas: &[Vec<f64>]) -> Self {
        let (mean, sd) = moments(thetas);
        let scale = sd
            .into_iter()
            .zip(&mean)
            .map(|(s, m)| if s > 1e-12 * (1.0 + m.abs()) { s } else { 1.0 })
            .collect();
        Self { mean, scale }
    }

    /// As [`Standardisation::fit`] with every scale floored at `1e-6 (1 + |mean|)` instead, for
    /// Θ: an entry that every demonstration shares (e.g. the end point in its task frame when
    /// the demonstrations end exactly on it) then keeps a prior variance of that size in its own
    /// units, not of 1 (a square metre for a position). Task parameters keep
    /// [`Standardisation::fit`]: a task dimension constant in training must not turn a new
    /// value into a huge input.
    pub fn fit_theta(thetas: &[Vec<f64>]) -> Self {
        let (mean, sd) = moments(thetas);
        let scale = sd
            .into_iter()
            .zip(&mean)
            .map(|(s, m)| s.max(SCALE_FLOOR * (1.0 + m.abs())))
            .collect();
        Self { mean, scale }
    }

    /// The identity (mean 0, scale 1) for `n` entries.
    pub fn identity(n: usize) -> Self {
        Self {
            mean: vec![0.0; n],
            scale: vec![1.0; n],
        }
    }

    /// Checks `n` entries, finite means and finite positive scales (`what` names it in the
    /// error).
    ///
    /// # Errors
    /// [`FrameworkError::Inconsistent`].
    pub fn check(&self, n: usize, what: &str) -> Result<()> {
        if self.mean.len() != n || self.scale.len() != n {
            return Err(FrameworkError::Inconsistent {
                reason: format!(
                    "{what}: {} means and {} scales for {n} entries",
                    self.mean.len(),
                    self.scale.len()
                ),
            });
        }
        if !(self.mean.iter().all(|v| v.is_finite())
            && self.scale.iter().all(|v| v.is_finite() && *v > 0.0))
        {
            return Err(FrameworkError::Inconsistent {
                reason: format!("{what}: non-finite mean or non-positive scale"),
            });
        }
        Ok(())
    }

    /// `(θ − mean) / scale` (entries beyond the standardisation's length are dropped; lengths
    /// are checked where a standardisation is built or decoded).
    pub fn apply(&self, theta: &[f64]) -> Vec<f64> {
        theta
            .iter()
            .zip(&self.mean)
            .zip(&self.scale)
            .map(|((t, m), s)| (t - m) / s)
            .collect()
    }

    /// `mean + scale · z`.
    pub fn invert(&self, z: &[f64]) -> Vec<f64> {
        z.iter()
            .zip(&self.mean)
            .zip(&self.scale)
            .map(|((z, m), s)| m + s * z)
            .collect()
    }
}
