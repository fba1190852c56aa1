//! Mixtures of Gaussians on R^d × S³ and their EM fit.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::gaussian::{
    GaussNewton, RdS3Gaussian, RdS3Point, RdS3Samples, gauss_newton_mean, tangent_scatter,
};
use super::gmr::RdS3Gmr;
use crate::em::{JitterEvent, MIN_COMPONENT_MASS, factor_with_jitter, time_bin_labels};
use crate::error::{GmmError, Result};
use crate::linalg;

/// A mixture `Σ_k π_k N_M(x; μ_k, Σ_k)` of [`RdS3Gaussian`]s of one Euclidean dimension `d`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RdS3GmmParts", into = "RdS3GmmParts")]
pub struct RdS3Gmm {
    weights: Vec<f64>,
    components: Vec<RdS3Gaussian>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct RdS3GmmParts {
    weights: Vec<f64>,
    components: Vec<RdS3Gaussian>,
}

impl TryFrom<RdS3GmmParts> for RdS3Gmm {
    type Error = GmmError;
    fn try_from(p: RdS3GmmParts) -> Result<Self> {
        RdS3Gmm::new(p.weights, p.components)
    }
}

impl From<RdS3Gmm> for RdS3GmmParts {
    fn from(g: RdS3Gmm) -> Self {
        RdS3GmmParts {
            weights: g.weights,
            components: g.components,
        }
    }
}

impl RdS3Gmm {
    /// Builds a mixture; the weights must be finite, non-negative and sum to one within 1e-8
    /// (they are then renormalised).
    ///
    /// # Errors
    /// [`GmmError::EmptyData`] for no components, [`GmmError::DimMismatch`] for unequal lengths
    /// or Euclidean dimensions, [`GmmError::BadWeights`].
    pub fn new(weights: Vec<f64>, components: Vec<RdS3Gaussian>) -> Result<Self> {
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
        let d = components[0].euclid_dim();
        if let Some(c) = components.iter().find(|c| c.euclid_dim() != d) {
            return Err(GmmError::DimMismatch {
                what: "component Euclidean dimension",
                expected: d,
                got: c.euclid_dim(),
            });
        }
        let weights = crate::gmm::checked_weights(weights)?;
        Ok(RdS3Gmm {
            weights,
            components,
        })
    }

    /// The weights `π_k`.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// The components.
    pub fn components(&self) -> &[RdS3Gaussian] {
        &self.components
    }

    /// Component `k`.
    ///
    /// # Panics
    /// If `k >= n_components()`.
    pub fn component(&self, k: usize) -> &RdS3Gaussian {
        &self.components[k]
    }

    /// Number of components `K`.
    pub fn n_components(&self) -> usize {
        self.components.len()
    }

    /// Euclidean dimension `d`.
    pub fn euclid_dim(&self) -> usize {
        self.components[0].euclid_dim()
    }

    /// Mean log-likelihood per sample (tangent-space densities, log-sum-exp over components).
    ///
    /// # Errors
    /// [`GmmError::DimMismatch`] if the samples' `d` differs.
    pub fn mean_log_likelihood(&self, samples: &RdS3Samples) -> Result<f64> {
        self.check(samples)?;
        Ok(self.e_step(samples, None) / samples.len() as f64)
    }

    /// Responsibilities `γ_ik` (`N×K`, rows sum to one), computed in log space.
    ///
    /// # Errors
    /// [`GmmError::DimMismatch`] if the samples' `d` differs.
    pub fn responsibilities(&self, samples: &RdS3Samples) -> Result<DMatrix<f64>> {
        self.check(samples)?;
        let mut r = DMatrix::zeros(samples.len(), self.n_components());
        self.e_step(samples, Some(&mut r));
        Ok(r)
    }

    /// GMR with the Euclidean coordinates `input_dims` as input (e.g. `[0]`, time) and the other
    /// Euclidean coordinates plus the orientation as output; see [`RdS3Gmr`].
    ///
    /// # Errors
    /// As [`RdS3Gmr::new`].
    pub fn gmr(&self, input_dims: &[usize]) -> Result<RdS3Gmr> {
        RdS3Gmr::new(self.clone(), input_dims, GaussNewton::default())
    }

    fn check(&self, samples: &RdS3Samples) -> Result<()> {
        if samples.euclid_dim() != self.euclid_dim() {
            return Err(GmmError::DimMismatch {
                what: "samples' Euclidean dimension vs mixture",
                expected: self.euclid_dim(),
                got: samples.euclid_dim(),
            });
        }
        Ok(())
    }

    /// Total log-likelihood; writes responsibilities into `resp` if given.
    fn e_step(&self, samples: &RdS3Samples, mut resp: Option<&mut DMatrix<f64>>) -> f64 {
        let k = self.n_components();
        let e = self.euclid_dim() + 3;
        let log_w: Vec<f64> = self.weights.iter().map(|w| w.ln()).collect();
        let mut lp = vec![0.0; k];
        let mut t = vec![0.0; e];
        let mut total = 0.0;
        for i in 0..samples.len() {
            let (x, q) = (samples.euclid(i), samples.quat(i));
            for (c, comp) in self.components.iter().enumerate() {
                comp.mean().log_into(x, &q, &mut t);
                lp[c] = log_w[c] + comp.tangent().log_density(&t);
            }
            let lse = linalg::log_sum_exp(&lp);
            total += lse;
            if let Some(r) = resp.as_deref_mut() {
                for c in 0..k {
                    r[(i, c)] = (lp[c] - lse).exp();
                }
            }
        }
        total
    }
}

/// How the manifold EM is started.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum RdS3Init {
    /// Equal-width bins of the range of Euclidean coordinate `dim` (time), as
    /// [`Init::TimeBins`](crate::Init::TimeBins): bin `k`'s samples give component `k` (its
    /// Gauss–Newton mean, started at the bin's first sample, and tangent covariance plus
    /// `reg_covar`), weights the bin counts.
    TimeBins {
        /// The (time) coordinate to split.
        dim: usize,
    },
    /// Start from the given mixture (its `K` and `d` must match); used as is.
    Given(RdS3Gmm),
}

/// Parameters of the EM fit of a [`RdS3Gmm`]; `RdS3GmmParams::new(k)` gives the defaults of the
/// Euclidean [`GmmParams`](crate::GmmParams) (`reg_covar = 1e-6`, `tol = 1e-3`,
/// `max_iter = 100`), time bins on coordinate 0, and [`GaussNewton::default`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct RdS3GmmParams {
    /// Number of components `K` (≥ 1).
    pub n_components: usize,
    /// Added to the diagonal of every tangent covariance at each M-step and at a time-bin
    /// initialisation (pbdlib's `params_diagRegFact`, which its demos set to 1e-4).
    pub reg_covar: f64,
    /// Stop when the mean log-likelihood per sample changes by less than `tol` (absolute);
    /// `0` runs exactly `max_iter` iterations (as pbdlib's fixed `nbIterEM`).
    pub tol: f64,
    /// Maximum number of EM iterations (M-steps).
    pub max_iter: usize,
    /// Initialisation (default `TimeBins { dim: 0 }`).
    pub init: RdS3Init,
    /// Gauss–Newton cap and tolerance of each M-step mean (warm-started at the previous mean).
    pub gauss_newton: GaussNewton,
}

impl RdS3GmmParams {
    /// `n_components` components with the defaults listed on [`RdS3GmmParams`].
    pub fn new(n_components: usize) -> Self {
        RdS3GmmParams {
            n_components,
            reg_covar: 1e-6,
            tol: 1e-3,
            max_iter: 100,
            init: RdS3Init::TimeBins { dim: 0 },
            gauss_newton: GaussNewton::default(),
        }
    }

    /// Sets [`RdS3GmmParams::reg_covar`].
    pub fn reg_covar(mut self, v: f64) -> Self {
        self.reg_covar = v;
        self
    }

    /// Sets [`RdS3GmmParams::tol`].
    pub fn tol(mut self, v: f64) -> Self {
        self.tol = v;
        self
    }

    /// Sets [`RdS3GmmParams::max_iter`].
    pub fn max_iter(mut self, v: usize) -> Self {
        self.max_iter = v;
        self
    }

    /// Sets [`RdS3GmmParams::init`].
    pub fn init(mut self, v: RdS3Init) -> Self {
        self.init = v;
        self
    }

    /// Sets [`RdS3GmmParams::gauss_newton`].
    pub fn gauss_newton(mut self, v: GaussNewton) -> Self {
        self.gauss_newton = v;
        self
    }

    /// Checks the parameters against samples of Euclidean dimension `d`.
    ///
    /// # Errors
    /// [`GmmError::BadParam`] for `K = 0`, negative or non-finite `reg_covar` / `tol`,
    /// `max_iter = 0` or bad Gauss–Newton settings; [`GmmError::BadDims`] for a time-bin
    /// coordinate out of range; [`GmmError::DimMismatch`] for a given mixture of the wrong
    /// `K` or `d`.
    pub fn validate(&self, d: usize) -> Result<()> {
        crate::em::check_em_settings(self.n_components, self.reg_covar, self.tol, self.max_iter)?;
        self.gauss_newton.validate()?;
        match &self.init {
            RdS3Init::TimeBins { dim } => crate::gaussian::check_dims(&[*dim], d, false)?,
            RdS3Init::Given(g) => {
                if g.euclid_dim() != d {
                    return Err(GmmError::DimMismatch {
                        what: "initial mixture Euclidean dimension vs samples",
                        expected: d,
                        got: g.euclid_dim(),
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

    /// Fits the mixture by EM on the manifold (Zeestraten et al. 2017, Sect. III; Calinon 2020,
    /// "Gaussian mixture model"; pbdlib's `demo_Riemannian_S3_GMR02` /
    /// `demo_Riemannian_pose_GMM01`): E-step with the tangent-space densities in log space, then
    /// per component `π_k = N_k / N`, the weighted Gauss–Newton mean (warm-started at `μ_k`) and
    /// the weighted tangent covariance at the new mean plus `reg_covar · I`.
    ///
    /// Deterministic and serial. Cost per iteration `O(N K (d+3)²)` for the E-step plus
    /// `O(N K (d+3))` per Gauss–Newton iteration.
    ///
    /// # Errors
    /// Parameter errors of [`RdS3GmmParams::validate`]; [`GmmError::TooFewSamples`] (`N < K`);
    /// [`GmmError::ConstantDimension`] for time bins on a constant coordinate;
    /// [`GmmError::CollapsedComponent`] for an empty time bin or a component below
    /// [`MIN_COMPONENT_MASS`] (no re-seeding here); [`GmmError::NotConverged`] from a
    /// Gauss–Newton mean; [`GmmError::SingularCovariance`] if a covariance stays singular after
    /// jitter; [`GmmError::NonFinite`] for a non-finite log-likelihood.
    pub fn fit(&self, samples: &RdS3Samples) -> Result<FittedRdS3Gmm> {
        let d = samples.euclid_dim();
        self.validate(d)?;
        let (n, k) = (samples.len(), self.n_components);
        if n < k {
            return Err(GmmError::TooFewSamples {
                n_samples: n,
                n_components: k,
            });
        }
        let mut jitter = Vec::new();
        let mut gn_max = 0;
        let mut gmm = match &self.init {
            RdS3Init::Given(g) => g.clone(),
            RdS3Init::TimeBins { dim } => {
                let labels = time_bin_labels(samples.euclid_rows(), d, k, *dim)?;
                let mut weights = vec![0.0; k];
                let mut comps = Vec::with_capacity(k);
                for c in 0..k {
                    let w: Vec<f64> = labels
                        .iter()
                        .map(|&l| if l == c { 1.0 } else { 0.0 })
                        .collect();
                    let count: f64 = w.iter().sum();
                    let Some(first) = labels.iter().position(|&l| l == c) else {
                        return Err(GmmError::CollapsedComponent {
                            component: c,
                            iteration: 0,
                            mass: 0.0,
                        });
                    };
                    let start = RdS3Point {
                        euclid: DVector::from_column_slice(samples.euclid(first)),
                        quat: samples.quat(first),
                    };
                    let (comp, it) =
                        self.component(samples, &w, count, start, c, 0, &mut jitter)?;
                    gn_max = gn_max.max(it);
                    weights[c] = count / n as f64;
                    comps.push(comp);
                }
                RdS3Gmm {
                    weights,
                    components: comps,
                }
            }
        };
        let mut trace = Vec::with_capacity(self.max_iter + 1);
        let mut converged = false;
        let mut n_iter = 0;
        let mut resp = DMatrix::zeros(n, k);
        let mut w = vec![0.0; n];
        for g in 1..=self.max_iter {
            let ll = check_ll(gmm.e_step(samples, Some(&mut resp)) / n as f64, g - 1)?;
            trace.push(ll);
            let mut weights = vec![0.0; k];
            let mut comps = Vec::with_capacity(k);
            for c in 0..k {
                w.iter_mut()
                    .zip(resp.column(c).iter())
                    .for_each(|(a, b)| *a = *b);
                let nk: f64 = w.iter().sum();
                if nk < MIN_COMPONENT_MASS {
                    return Err(GmmError::CollapsedComponent {
                        component: c,
                        iteration: g,
                        mass: nk,
                    });
                }
                let start = gmm.components[c].mean().clone();
                let (comp, it) = self.component(samples, &w, nk, start, c, g, &mut jitter)?;
                gn_max = gn_max.max(it);
                weights[c] = nk / n as f64;
                comps.push(comp);
            }
            let s: f64 = weights.iter().sum();
            weights.iter_mut().for_each(|v| *v /= s);
            gmm = RdS3Gmm {
                weights,
                components: comps,
            };
            n_iter = g;
            if g >= 2 && (trace[g - 1] - trace[g - 2]).abs() < self.tol {
                converged = true;
                break;
            }
        }
        let final_ll = check_ll(gmm.e_step(samples, None) / n as f64, n_iter)?;
        trace.push(final_ll);
        Ok(FittedRdS3Gmm {
            gmm,
            report: RdS3FitReport {
                n_samples: n,
                n_iter,
                converged,
                log_likelihood_trace: trace,
                final_log_likelihood: final_ll,
                reg_covar: self.reg_covar,
                jitter,
                max_gauss_newton_iter: gn_max,
            },
        })
    }

    /// One component from weights `w` (sum `sum`): Gauss–Newton mean from `start`, tangent
    /// covariance plus `reg_covar` (plus recorded jitter if needed).
    #[allow(clippy::too_many_arguments)]
    fn component(
        &self,
        samples: &RdS3Samples,
        w: &[f64],
        sum: f64,
        start: RdS3Point,
        c: usize,
        iteration: usize,
        jitter: &mut Vec<JitterEvent>,
    ) -> Result<(RdS3Gaussian, usize)> {
        let est = gauss_newton_mean(samples, w, sum, start, &self.gauss_newton, Some(c))?;
        let e = samples.euclid_dim() + 3;
        let mut cov = tangent_scatter(samples, w, sum, &est.mean, self.reg_covar);
        let (chol, j) = factor_with_jitter(&cov, e, c, iteration, jitter)?;
        for a in 0..e {
            cov[a * e + a] += j;
        }
        Ok((
            RdS3Gaussian::from_factor(est.mean, DMatrix::from_row_slice(e, e, &cov), chol),
            est.n_iter,
        ))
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

/// A fitted [`RdS3Gmm`] and the report of its fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FittedRdS3Gmm {
    gmm: RdS3Gmm,
    report: RdS3FitReport,
}

impl FittedRdS3Gmm {
    /// The fitted mixture.
    pub fn gmm(&self) -> &RdS3Gmm {
        &self.gmm
    }

    /// What the fit did.
    pub fn report(&self) -> &RdS3FitReport {
        &self.report
    }

    /// The mixture, dropping the report.
    pub fn into_gmm(self) -> RdS3Gmm {
        self.gmm
    }
}

/// What a manifold EM fit did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct RdS3FitReport {
    /// Number of samples `N`.
    pub n_samples: usize,
    /// EM iterations (M-steps) performed.
    pub n_iter: usize,
    /// Whether the change of the mean log-likelihood fell below `tol` before `max_iter`.
    pub converged: bool,
    /// Mean log-likelihood per sample before M-step 1, …, `n_iter`, then of the returned model.
    /// On a manifold the M-step is not an exact maximiser (the Fréchet mean is not the
    /// Mahalanobis-weighted mean that would maximise the tangent-space likelihood), so the trace
    /// is monotone only up to a small drift after convergence (measured ≤ 6e-8 relative per
    /// iteration in the tests; pbdlib's algorithm behaves the same).
    pub log_likelihood_trace: Vec<f64>,
    /// Mean log-likelihood per sample of the returned model.
    pub final_log_likelihood: f64,
    /// The `reg_covar` added at every M-step (and at a time-bin initialisation).
    pub reg_covar: f64,
    /// Extra jitter needed on top of `reg_covar`, and where.
    pub jitter: Vec<JitterEvent>,
    /// Largest number of Gauss–Newton iterations any mean needed.
    pub max_gauss_newton_iter: usize,
}
