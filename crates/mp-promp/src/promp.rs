//! [`ProMp`]: the weight distribution of one movement and what it predicts.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::linalg::{cholesky_jittered, symmetrize};
use crate::{ProMpError, ProMpParams};

/// What a fit (or a conditioning) did to the numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct ProMpReport {
    /// Number of demonstrations fitted.
    pub n_demos: usize,
    /// The largest jitter added to the diagonal of any matrix factorised so far (Gram matrices
    /// of the weight fit, the context covariance, via-point innovation covariances); 0 if none.
    pub max_jitter: f64,
    /// How many factorisations needed jitter.
    pub n_jittered: usize,
    /// The regulariser added to the diagonal of the fitted covariance
    /// ([`ProMpParams::covariance_regularizer`]).
    pub covariance_regularizer: f64,
}

impl ProMpReport {
    /// The report of a fit on `n_demos` demonstrations with `covariance_regularizer`, after the
    /// factorisations that needed `jitters` (0 for none).
    pub(crate) fn new(
        n_demos: usize,
        covariance_regularizer: f64,
        jitters: impl IntoIterator<Item = f64>,
    ) -> Self {
        let mut report = Self {
            n_demos,
            max_jitter: 0.0,
            n_jittered: 0,
            covariance_regularizer,
        };
        for j in jitters {
            report.note_jitter(j);
        }
        report
    }

    pub(crate) fn note_jitter(&mut self, jitter: f64) {
        if jitter > 0.0 {
            self.n_jittered += 1;
            self.max_jitter = self.max_jitter.max(jitter);
        }
    }
}

/// A trajectory distribution at given phases: per phase the mean position and its covariance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct ProMpTrajectory {
    /// The phases queried.
    pub phases: Vec<f64>,
    /// Mean position (length `n_dims`) per phase.
    pub means: Vec<DVector<f64>>,
    /// Position covariance `Ψ(s)ᵀ Σ_w Ψ(s)` (`n_dims × n_dims`) per phase.
    pub covs: Vec<DMatrix<f64>>,
}

/// A probabilistic movement primitive: a Gaussian over the RBF weights of all dimensions,
/// `w ~ N(μ_w, Σ_w)`, `y(s) = Ψ(s)ᵀ w`, as movement_primitives' `ProMP`.
///
/// Weights are stored dimension-major, `w[d · n_weights_per_dim + k]` (movement_primitives'
/// layout), and `Ψ(s)` is block-diagonal with [`ProMpParams::basis`] in every block.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProMp {
    params: ProMpParams,
    n_dims: usize,
    weight_mean: DVector<f64>,
    weight_cov: DMatrix<f64>,
    report: ProMpReport,
}

/// Checks a demonstration `[t, x1..xd]` and returns its phases `(t − t0) / (t_end − t0)` and
/// its duration.
pub(crate) fn demo_phases(
    demo_idx: usize,
    demo: &DMatrix<f64>,
    n_dims: Option<usize>,
) -> Result<(Vec<f64>, f64), ProMpError> {
    let (n_rows, n_cols) = demo.shape();
    if n_rows < 2 || n_cols < 2 {
        return Err(ProMpError::EmptyDemonstration {
            demo_idx,
            n_rows,
            n_cols,
        });
    }
    if let Some(d) = n_dims
        && d != n_cols - 1
    {
        return Err(ProMpError::DimensionMismatch {
            what: "demonstration dimensions",
            expected: d,
            found: n_cols - 1,
        });
    }
    for col in 0..n_cols {
        for row in 0..n_rows {
            if !demo[(row, col)].is_finite() {
                return Err(ProMpError::NonFinite { demo_idx, row, col });
            }
        }
    }
    for row in 1..n_rows {
        if demo[(row, 0)] <= demo[(row - 1, 0)] {
            return Err(ProMpError::NonIncreasingTime { demo_idx, row });
        }
    }
    let t0 = demo[(0, 0)];
    let duration = demo[(n_rows - 1, 0)] - t0;
    let phases = (0..n_rows)
        .map(|r| (demo[(r, 0)] - t0) / duration)
        .collect();
    Ok((phases, duration))
}

/// Ridge weights of one checked demonstration (`ProMP.weights`); returns them and the jitter.
pub(crate) fn fit_weights(
    params: &ProMpParams,
    demo: &DMatrix<f64>,
    phases: &[f64],
) -> Result<(DVector<f64>, f64), ProMpError> {
    let n_w = params.n_weights_per_dim;
    let n_dims = demo.ncols() - 1;
    // Φ: n_steps × n_w, the same for every dimension (the 1-D block of movement_primitives'
    // block-diagonal activations).
    let mut phi = DMatrix::zeros(phases.len(), n_w);
    for (r, &s) in phases.iter().enumerate() {
        phi.row_mut(r).copy_from(&params.basis(s).transpose());
    }
    let mut gram = phi.transpose() * &phi;
    for k in 0..n_w {
        gram[(k, k)] += params.ridge;
    }
    let (chol, jitter) = cholesky_jittered(&gram, "weight-fit Gram matrix ΦᵀΦ + λI")?;
    // Φᵀ y_d entry by entry (`tr_mul` takes one dot product per entry, whatever the shape), so
    // the weights of one dimension do not depend on which other dimensions are fitted with it.
    let rhs = phi.tr_mul(&demo.columns(1, n_dims));
    let sol = chol.solve(&rhs);
    let mut w = DVector::zeros(n_dims * n_w);
    for d in 0..n_dims {
        w.rows_mut(d * n_w, n_w).copy_from(&sol.column(d));
    }
    Ok((w, jitter))
}

/// Sample mean and maximum-likelihood covariance (divide by n) of the rows of `x`, as gmr
/// 2.0.3's `GMM(n_components=1).from_samples` (one EM step; gmr divides by `n + 10 eps`).
pub(crate) fn mean_and_ml_cov(x: &DMatrix<f64>, regularizer: f64) -> (DVector<f64>, DMatrix<f64>) {
    let n = x.nrows() as f64;
    let mean = x.row_sum().transpose() / n;
    let mut centred = x.clone();
    for mut row in centred.row_iter_mut() {
        row -= mean.transpose();
    }
    // One dot product of two columns per entry (not a blocked product whose rounding depends on
    // the matrix size), so adding columns to `x` leaves the other entries bit-identical.
    let mut cov = centred.tr_mul(&centred) / n;
    symmetrize(&mut cov);
    for i in 0..cov.nrows() {
        cov[(i, i)] += regularizer;
    }
    (mean, cov)
}

fn check_phases(phases: &[f64]) -> Result<(), ProMpError> {
    if phases.iter().all(|s| s.is_finite()) {
        Ok(())
    } else {
        Err(ProMpError::NonFiniteInput { what: "phases" })
    }
}

impl ProMp {
    /// Fits a ProMP to demonstrations with rows `[t, x1..xd]`: each one's time becomes the
    /// phase `(t − t0) / (t_end − t0)`, its weights are the ridge fit of [`ProMp::weights_of`],
    /// and the weight distribution is their mean and maximum-likelihood covariance (divide by
    /// the number of demonstrations) plus [`ProMpParams::covariance_regularizer`] on the
    /// diagonal — the marginal of the one-component gmr `GMM` of the contextual recipe.
    ///
    /// movement_primitives' `ProMP.imitate` (an EM with a smoothness prior, Lazaric and
    /// Ghavamzadeh 2010) is not mirrored; its examples of contextual ProMPs all use
    /// `ProMP.weights` per demonstration as here.
    ///
    /// # Errors
    /// [`ProMpError::InvalidParameter`], [`ProMpError::NoDemonstrations`],
    /// [`ProMpError::EmptyDemonstration`], [`ProMpError::NonFinite`],
    /// [`ProMpError::NonIncreasingTime`], [`ProMpError::DimensionMismatch`] (demonstrations
    /// of different dimensions), [`ProMpError::SingularCovariance`] (Gram matrix).
    ///
    /// # Example
    /// ```
    /// use mp_promp::{ProMp, ProMpParams};
    /// use nalgebra::DMatrix;
    ///
    /// let demo = |a: f64| DMatrix::from_fn(20, 2, |r, c| {
    ///     let t = r as f64 / 19.0;
    ///     if c == 0 { t } else { a * (3.0 * t).sin() }
    /// });
    /// let demos = [demo(1.0), demo(1.2), demo(0.9)];
    /// let promp = ProMp::fit(&ProMpParams::new(6), &demos)?;
    /// let traj = promp.trajectory(&[0.0, 0.5, 1.0])?;
    /// assert!((traj.means[2][0] - 1.0333 * 3f64.sin()).abs() < 0.05);
    /// # Ok::<(), mp_promp::ProMpError>(())
    /// ```
    pub fn fit<'a>(
        params: &ProMpParams,
        demos: impl IntoIterator<Item = &'a DMatrix<f64>>,
    ) -> Result<Self, ProMpError> {
        params.validate()?;
        let demos: Vec<&DMatrix<f64>> = demos.into_iter().collect();
        let (weights, n_dims, jitters) = weights_of_all(params, &demos)?;
        let (weight_mean, weight_cov) = mean_and_ml_cov(&weights, params.covariance_regularizer);
        let report = ProMpReport::new(demos.len(), params.covariance_regularizer, jitters);
        Ok(Self {
            params: params.clone(),
            n_dims,
            weight_mean,
            weight_cov,
            report,
        })
    }

    /// A ProMP with a given weight distribution (`ProMP.from_weight_distribution`); the
    /// covariance is symmetrised.
    ///
    /// # Errors
    /// [`ProMpError::InvalidParameter`]; [`ProMpError::DimensionMismatch`] unless the mean has
    /// `n_dims · n_weights_per_dim` entries and the covariance is square of that size;
    /// [`ProMpError::NonFiniteInput`].
    pub fn from_weight_distribution(
        params: &ProMpParams,
        n_dims: usize,
        weight_mean: DVector<f64>,
        weight_cov: DMatrix<f64>,
    ) -> Result<Self, ProMpError> {
        params.validate()?;
        let n = n_dims * params.n_weights_per_dim;
        for (what, found) in [
            ("weight mean", weight_mean.len()),
            ("weight covariance rows", weight_cov.nrows()),
            ("weight covariance columns", weight_cov.ncols()),
        ] {
            if found != n || n == 0 {
                return Err(ProMpError::DimensionMismatch {
                    what,
                    expected: n,
                    found,
                });
            }
        }
        if weight_mean
            .iter()
            .chain(weight_cov.iter())
            .any(|v| !v.is_finite())
        {
            return Err(ProMpError::NonFiniteInput {
                what: "weight distribution",
            });
        }
        let mut weight_cov = weight_cov;
        symmetrize(&mut weight_cov);
        let report = ProMpReport {
            n_demos: 0,
            max_jitter: 0.0,
            n_jittered: 0,
            covariance_regularizer: 0.0,
        };
        Ok(Self {
            params: params.clone(),
            n_dims,
            weight_mean,
            weight_cov,
            report,
        })
    }

    /// The ridge weights of one demonstration `[t, x1..xd]` on this model's basis:
    /// `(ΦᵀΦ + λI) w_d = Φᵀ y_d` per dimension, solved by Cholesky (`ProMP.weights`, which uses
    /// `pinv`; the two agree whenever the system is nonsingular, which λ > 0 ensures).
    ///
    /// # Errors
    /// As [`ProMp::fit`] for one demonstration; its dimension must be [`ProMp::n_dims`].
    pub fn weights_of(&self, demo: &DMatrix<f64>) -> Result<DVector<f64>, ProMpError> {
        let (phases, _) = demo_phases(0, demo, Some(self.n_dims))?;
        Ok(fit_weights(&self.params, demo, &phases)?.0)
    }

    /// Mean positions at the given phases (`ProMP.mean_trajectory`, without its division of
    /// the query times by their maximum: phases are used as given; 0 and 1 are the ends of the
    /// demonstrations).
    ///
    /// # Errors
    /// [`ProMpError::NonFiniteInput`] for a NaN or infinite phase.
    pub fn mean_trajectory(&self, phases: &[f64]) -> Result<Vec<DVector<f64>>, ProMpError> {
        check_phases(phases)?;
        Ok(phases
            .iter()
            .map(|&s| self.mean_at(&self.params.basis(s)))
            .collect())
    }

    /// Means and position covariances `Ψ(s)ᵀ Σ_w Ψ(s)` at the given phases: the per-phase
    /// diagonal blocks of `ProMP.cov_trajectory` (whose entry `(d·n_steps + i, e·n_steps + i)`
    /// is our `covs[i][(d, e)]`).
    ///
    /// # Errors
    /// [`ProMpError::NonFiniteInput`] for a NaN or infinite phase.
    pub fn trajectory(&self, phases: &[f64]) -> Result<ProMpTrajectory, ProMpError> {
        check_phases(phases)?;
        let mut means = Vec::with_capacity(phases.len());
        let mut covs = Vec::with_capacity(phases.len());
        for &s in phases {
            let phi = self.params.basis(s);
            means.push(self.mean_at(&phi));
            covs.push(self.cov_at(&phi));
        }
        Ok(ProMpTrajectory {
            phases: phases.to_vec(),
            means,
            covs,
        })
    }

    /// Position variances at the given phases, clipped at 0 (`ProMP.var_trajectory`).
    ///
    /// # Errors
    /// [`ProMpError::NonFiniteInput`] for a NaN or infinite phase.
    pub fn var_trajectory(&self, phases: &[f64]) -> Result<Vec<DVector<f64>>, ProMpError> {
        let traj = self.trajectory(phases)?;
        Ok(traj
            .covs
            .iter()
            .map(|c| c.diagonal().map(|v| v.max(0.0)))
            .collect())
    }

    /// Conditions the ProMP on passing through `y` (covariance `y_cov`) at `phase`, Eqs. (5)–(6)
    /// of Paraschos et al. 2013 (`ProMP.condition_position(y, y_cov, t=phase, t_max=1)`):
    /// `S = y_cov + Ψᵀ Σ_w Ψ`, `μ' = μ + Σ_w Ψ S⁻¹ (y − Ψᵀ μ)`, `Σ' = Σ_w − Σ_w Ψ S⁻¹ Ψᵀ Σ_w`,
    /// by a Cholesky solve with `S` (jitter, if needed, is recorded in the new model's report).
    /// A zero `y_cov` is allowed when `Ψᵀ Σ_w Ψ` is positive definite.
    ///
    /// # Errors
    /// [`ProMpError::DimensionMismatch`] (`y` not of length `n_dims` or `y_cov` not
    /// `n_dims × n_dims`), [`ProMpError::NonFiniteInput`], [`ProMpError::SingularCovariance`].
    pub fn condition_via_point(
        &self,
        phase: f64,
        y: &DVector<f64>,
        y_cov: &DMatrix<f64>,
    ) -> Result<ProMp, ProMpError> {
        let d = self.n_dims;
        for (what, found) in [
            ("via-point position", y.len()),
            ("via-point covariance rows", y_cov.nrows()),
            ("via-point covariance columns", y_cov.ncols()),
        ] {
            if found != d {
                return Err(ProMpError::DimensionMismatch {
                    what,
                    expected: d,
                    found,
                });
            }
        }
        if !phase.is_finite() || y.iter().chain(y_cov.iter()).any(|v| !v.is_finite()) {
            return Err(ProMpError::NonFiniteInput { what: "via point" });
        }
        let n_w = self.params.n_weights_per_dim;
        let phi = self.params.basis(phase);
        // B = Σ_w Ψ (n_weights × d), Ψ block-diagonal with φ in every block.
        let mut b = DMatrix::zeros(self.n_weights(), d);
        for e in 0..d {
            let col = self.weight_cov.columns(e * n_w, n_w) * &phi;
            b.column_mut(e).copy_from(&col);
        }
        let mut s = y_cov.clone();
        for i in 0..d {
            for e in 0..d {
                s[(i, e)] += phi.dot(&b.rows(i * n_w, n_w).column(e));
            }
        }
        symmetrize(&mut s);
        let (chol, jitter) = cholesky_jittered(&s, "via-point innovation covariance")?;
        let x = chol.solve(&b.transpose()); // S⁻¹ Bᵀ, d × n_weights
        let innovation = y - self.mean_at(&phi);
        let weight_mean = &self.weight_mean + x.transpose() * innovation;
        let mut weight_cov = &self.weight_cov - &b * &x;
        symmetrize(&mut weight_cov);
        let mut report = self.report.clone();
        report.note_jitter(jitter);
        Ok(ProMp {
            params: self.params.clone(),
            n_dims: d,
            weight_mean,
            weight_cov,
            report,
        })
    }

    fn mean_at(&self, phi: &DVector<f64>) -> DVector<f64> {
        let n_w = self.params.n_weights_per_dim;
        DVector::from_fn(self.n_dims, |d, _| {
            phi.dot(&self.weight_mean.rows(d * n_w, n_w))
        })
    }

    fn cov_at(&self, phi: &DVector<f64>) -> DMatrix<f64> {
        let n_w = self.params.n_weights_per_dim;
        let d = self.n_dims;
        let mut c = DMatrix::zeros(d, d);
        for i in 0..d {
            for e in 0..=i {
                let block = self.weight_cov.view((i * n_w, e * n_w), (n_w, n_w));
                let v = phi.dot(&(block * phi));
                c[(i, e)] = v;
                c[(e, i)] = v;
            }
        }
        c
    }

    pub(crate) fn set_report(&mut self, report: ProMpReport) {
        self.report = report;
    }

    /// The settings it was fitted with.
    pub fn params(&self) -> &ProMpParams {
        &self.params
    }

    /// Number of position dimensions d.
    pub fn n_dims(&self) -> usize {
        self.n_dims
    }

    /// Number of weights, `n_dims · n_weights_per_dim`.
    pub fn n_weights(&self) -> usize {
        self.n_dims * self.params.n_weights_per_dim
    }

    /// Mean of the weight distribution (dimension-major).
    pub fn weight_mean(&self) -> &DVector<f64> {
        &self.weight_mean
    }

    /// Covariance of the weight distribution (symmetric).
    pub fn weight_cov(&self) -> &DMatrix<f64> {
        &self.weight_cov
    }

    /// What the fit and any conditioning did to the numbers.
    pub fn report(&self) -> &ProMpReport {
        &self.report
    }
}

/// Checks all demonstrations and fits their weights: rows of the returned matrix, the number
/// of dimensions, and each fit's jitter.
pub(crate) fn weights_of_all(
    params: &ProMpParams,
    demos: &[&DMatrix<f64>],
) -> Result<(DMatrix<f64>, usize, Vec<f64>), ProMpError> {
    let first = demos.first().ok_or(ProMpError::NoDemonstrations)?;
    let n_dims = first.ncols().saturating_sub(1);
    let n_weights = n_dims * params.n_weights_per_dim;
    let mut weights = DMatrix::zeros(demos.len(), n_weights);
    let mut jitters = Vec::with_capacity(demos.len());
    for (i, demo) in demos.iter().enumerate() {
        let (phases, _) = demo_phases(i, demo, if i == 0 { None } else { Some(n_dims) })?;
        let (w, jitter) = fit_weights(params, demo, &phases)?;
        weights.row_mut(i).copy_from(&w.transpose());
        jitters.push(jitter);
    }
    Ok((weights, n_dims, jitters))
}
