//! Gaussian mixture regression with Euclidean input and an R^m × S³ output.

use nalgebra::{DMatrix, DVector, Vector3};

use super::em::RdS3Gmm;
use super::gaussian::{GaussNewton, block_transport};
use super::quat::{self, Quat};
use crate::error::{GmmError, Result};
use crate::gaussian::{Gaussian, check_dims, complement};
use crate::linalg;

/// GMR on R^d × S³ (Zeestraten et al. 2017, Sect. III-C; Calinon 2020, "Gaussian mixture
/// regression"; pbdlib's `demo_Riemannian_S3_GMR02`): input the Euclidean coordinates `I`
/// (e.g. time), output the other Euclidean coordinates `O_e` and the orientation.
///
/// For a query `x_I` the responsibilities `h_k ∝ π_k N(x_I; μ_I,k, Σ_I,k)` are computed in log
/// space; then the output mean `x̂` is found by the fixed-point iteration
/// `û = Σ_k h_k (log_x̂(μ_O,k) + T_k Σ_OI,k Σ_I,k⁻¹ (x_I − μ_I,k))`, `x̂ ← exp_x̂(û)` until
/// `|û| < tol`, where `T_k = blkdiag(I, transport(μ_q,k, q̂))` carries component `k`'s tangent
/// quantities to the current estimate. The covariance (tangent space at `x̂`, Euclidean outputs
/// first) is the law of total covariance of the transported conditionals,
/// `Σ_k h_k (T_k Σ_O|I,k T_kᵀ + u_k u_kᵀ) − ûûᵀ`, evaluated at the final estimate.
///
/// ```
/// use mp_gmm::manifold::{Quat, RdS3Gaussian, RdS3Gmm, RdS3Point};
/// use nalgebra::{DMatrix, dvector};
/// // One component: the output at the input mean is the component's mean.
/// let q = Quat::try_new([0.0, 1.0, 0.0, 0.0])?;
/// let mean = RdS3Point { euclid: dvector![0.5, 2.0], quat: q };
/// let g = RdS3Gaussian::new(mean, DMatrix::identity(5, 5) * 0.01)?;
/// let gmr = RdS3Gmm::new(vec![1.0], vec![g])?.gmr(&[0])?;
/// let p = gmr.predict(&[0.5])?;
/// assert!((p.euclid[0] - 2.0).abs() < 1e-14);
/// assert!(p.quat.angle_to(&q) < 1e-14);
/// # Ok::<(), mp_gmm::GmmError>(())
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct RdS3Gmr {
    gmm: RdS3Gmm,
    gauss_newton: GaussNewton,
    input_dims: Vec<usize>,
    out_euclid_dims: Vec<usize>,
    comps: Vec<Cond>,
}

/// Per-component precomputation (untransported, in the tangent space at the component mean).
#[derive(Clone, Debug, PartialEq)]
struct Cond {
    log_prior: f64,
    /// Input marginal `N(μ_I, Σ_I)`.
    input: Gaussian,
    /// `Σ_OI Σ_I⁻¹`, `(m+3)×|I|`.
    regression: DMatrix<f64>,
    /// `Σ_O − Σ_OI Σ_I⁻¹ Σ_IO`, `(m+3)×(m+3)`.
    cov: DMatrix<f64>,
    /// `μ_Oe`.
    mu_out: DVector<f64>,
    mu_q: Quat,
}

/// One GMR prediction on R^m × S³.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct RdS3Prediction {
    /// The Euclidean outputs `O_e` (in increasing coordinate order).
    pub euclid: DVector<f64>,
    /// The orientation.
    pub quat: Quat,
    /// Covariance in the tangent space at `(euclid, quat)`, `(m+3)×(m+3)`, Euclidean first.
    pub cov: DMatrix<f64>,
    /// Responsibilities `h_k` (log space, sum to one).
    pub h: Vec<f64>,
    /// Fixed-point iterations used.
    pub n_iter: usize,
}

impl RdS3Gmr {
    /// Conditions `gmm` on its Euclidean coordinates `input_dims`, with the Gauss–Newton
    /// settings `gauss_newton` for the output iteration.
    ///
    /// # Errors
    /// [`GmmError::BadDims`] if `input_dims` is empty, repeats or exceeds `d`;
    /// [`GmmError::NotSpd`] (with the component) if a conditional is not SPD through round-off;
    /// [`GaussNewton::validate`] errors.
    pub fn new(gmm: RdS3Gmm, input_dims: &[usize], gauss_newton: GaussNewton) -> Result<Self> {
        gauss_newton.validate()?;
        let d = gmm.euclid_dim();
        check_dims(input_dims, d, false)?;
        let out_euclid_dims = complement(input_dims, d);
        let comps = gmm
            .components()
            .iter()
            .zip(gmm.weights())
            .enumerate()
            .map(|(c, (g, w))| {
                let cond = crate::gaussian::Conditional::new(g.tangent(), input_dims, Some(c))?;
                let input = Gaussian::new_in(
                    linalg::select_vec(&g.mean().euclid, input_dims),
                    cond.input_marginal().cov().clone(),
                    Some(c),
                )?;
                Ok(Cond {
                    log_prior: w.ln(),
                    input,
                    regression: cond.regression_matrix().clone(),
                    cov: cond.cov().clone(),
                    mu_out: linalg::select_vec(&g.mean().euclid, &out_euclid_dims),
                    mu_q: g.mean().quat,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(RdS3Gmr {
            gmm,
            gauss_newton,
            input_dims: input_dims.to_vec(),
            out_euclid_dims,
            comps,
        })
    }

    /// The conditioned mixture.
    pub fn gmm(&self) -> &RdS3Gmm {
        &self.gmm
    }

    /// The input coordinates `I`.
    pub fn input_dims(&self) -> &[usize] {
        &self.input_dims
    }

    /// The Euclidean output coordinates `O_e` (increasing).
    pub fn output_euclid_dims(&self) -> &[usize] {
        &self.out_euclid_dims
    }

    /// The prediction at `x_in`, starting the iteration at the mean of the component with the
    /// largest responsibility.
    ///
    /// # Errors
    /// [`GmmError::DimMismatch`] / [`GmmError::NonFinite`] for a bad query (or one so far out
    /// that every input density underflows);
    /// [`GmmError::NotConverged`] if the output iteration does not converge.
    pub fn predict(&self, x_in: &[f64]) -> Result<RdS3Prediction> {
        self.predict_from(x_in, None)
    }

    /// Predictions at the rows of `inputs` (`N×|I|`), each iteration warm-started at the
    /// previous output (pbdlib's order; the first starts as [`RdS3Gmr::predict`]).
    ///
    /// # Errors
    /// As [`RdS3Gmr::predict`], for the first failing row.
    pub fn predict_trajectory(&self, inputs: &DMatrix<f64>) -> Result<Vec<RdS3Prediction>> {
        let mut out: Vec<RdS3Prediction> = Vec::with_capacity(inputs.nrows());
        for i in 0..inputs.nrows() {
            let x: Vec<f64> = inputs.row(i).iter().copied().collect();
            let start = out.last().map(|p| (p.euclid.clone(), p.quat));
            out.push(self.predict_from(&x, start)?);
        }
        Ok(out)
    }

    fn predict_from(
        &self,
        x_in: &[f64],
        start: Option<(DVector<f64>, Quat)>,
    ) -> Result<RdS3Prediction> {
        let ni = self.input_dims.len();
        if x_in.len() != ni {
            return Err(GmmError::DimMismatch {
                what: "GMR query vs input dims",
                expected: ni,
                got: x_in.len(),
            });
        }
        if let Some((i, v)) = linalg::first_non_finite_slice(x_in) {
            return Err(GmmError::NonFinite {
                what: "query",
                row: i,
                col: 0,
                value: v,
            });
        }
        let lp: Vec<f64> = self
            .comps
            .iter()
            .map(|c| c.log_prior + c.input.log_density(x_in))
            .collect();
        let lse = linalg::log_sum_exp(&lp);
        if !lse.is_finite() {
            return Err(GmmError::NonFinite {
                what: "GMR input log-density",
                row: 0,
                col: 0,
                value: lse,
            });
        }
        let h: Vec<f64> = lp.iter().map(|l| (l - lse).exp()).collect();
        let (mut e_hat, mut q_hat) = match start {
            Some(s) => s,
            None => {
                let mut best = 0;
                for (k, v) in h.iter().enumerate() {
                    if *v > h[best] {
                        best = k;
                    }
                }
                (self.comps[best].mu_out.clone(), self.comps[best].mu_q)
            }
        };
        let m = self.out_euclid_dims.len();
        let x = DVector::from_column_slice(x_in);
        let mut last = f64::INFINITY;
        let mut n_iter = 0;
        for it in 1..=self.gauss_newton.max_iter {
            let (u_hat, _) = self.tangent_terms(&h, &x, &e_hat, &q_hat);
            last = u_hat.norm();
            for a in 0..m {
                e_hat[a] += u_hat[a];
            }
            q_hat = quat::exp_map(&q_hat, &Vector3::new(u_hat[m], u_hat[m + 1], u_hat[m + 2]));
            n_iter = it;
            if last < self.gauss_newton.tol {
                break;
            }
        }
        if last >= self.gauss_newton.tol {
            return Err(GmmError::NotConverged {
                what: "GMR output mean on R^m x S3",
                component: None,
                n_iter,
                last_change: last,
            });
        }
        let (u_hat, us) = self.tangent_terms(&h, &x, &e_hat, &q_hat);
        let mut cov = -(&u_hat * u_hat.transpose());
        for (c, (k, (u, t))) in self.comps.iter().zip(&us).enumerate() {
            if h[c] == 0.0 {
                continue;
            }
            cov += (t * &k.cov * t.transpose() + u * u.transpose()) * h[c];
        }
        linalg::symmetrise(&mut cov);
        Ok(RdS3Prediction {
            euclid: e_hat,
            quat: q_hat,
            cov,
            h,
            n_iter,
        })
    }

    /// `û = Σ h_k u_k` at the estimate `(e, q)` and the per-component `(u_k, T_k)`.
    #[allow(clippy::type_complexity)]
    fn tangent_terms(
        &self,
        h: &[f64],
        x: &DVector<f64>,
        e: &DVector<f64>,
        q: &Quat,
    ) -> (DVector<f64>, Vec<(DVector<f64>, DMatrix<f64>)>) {
        let m = self.out_euclid_dims.len();
        let mut u_hat = DVector::zeros(m + 3);
        let mut terms = Vec::with_capacity(self.comps.len());
        for (c, k) in self.comps.iter().enumerate() {
            let t = block_transport(m, &quat::transport(&k.mu_q, q));
            let dx = x - k.input.mean();
            let mut u = &t * (&k.regression * dx);
            for a in 0..m {
                u[a] += k.mu_out[a] - e[a];
            }
            let l = quat::log_map(q, &k.mu_q);
            for a in 0..3 {
                u[m + a] += l[a];
            }
            u_hat += &u * h[c];
            terms.push((u, t));
        }
        (u_hat, terms)
    }
}
