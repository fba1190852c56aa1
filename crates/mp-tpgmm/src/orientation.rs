//! TP-GMM over time, position and orientation: the frames rotate the orientation as well
//! (issue 21, item 4; Zeestraten et al. 2017, "An approach for imitation learning on Riemannian
//! manifolds", Sect. IV, task-parametrised models on R^d × S³; Calinon 2020, "Gaussians on
//! Riemannian manifolds").
//!
//! Samples are `[t, x_1..x_d]` (d = 2 or 3) with one unit quaternion `q` (`[w, x, y, z]`,
//! Hamilton, as [`mp_gmm::manifold`]) each. A task frame is a [`Frame`] whose spatial block is a
//! rotation `R_j` (for d = 2 a rotation about z); it moves positions by `(R_j, b_j)` and
//! orientations by `quat(R_j)`. In frame j a sample is `[t, R_j⁻¹ (x − b_j)]` with
//! `q_j = quat(R_j)⁻¹ ⊗ q`. [`PoseTpGmmParams::fit`] runs the TP-GMM EM with one Gaussian on
//! R^{1+d} × S³ per (component, frame) ([`RdS3Gaussian`]: Gauss–Newton mean, tangent covariance
//! at it); the E-step multiplies the frames' tangent-space likelihoods.
//! [`PoseTpGmm::reproduce`] moves every local Gaussian to the global frame (mean by `(R_j, b_j)`
//! and `quat(R_j) ⊗ μ_q`; covariance `T Σ Tᵀ` with `T = blkdiag(A_j, I₃)`, since the body-frame
//! log map is left-invariant), takes per component the product over frames on the manifold
//! ([`manifold_product`]) and runs GMR on time ([`RdS3Gmr`]).
//!
//! Approximation of the product: at the current estimate `μ̂` every frame's Gaussian is
//! replaced by the Euclidean Gaussian `N(log_μ̂(μ_j), Γ_j Σ_j Γ_jᵀ)` of the tangent space at
//! `μ̂` (`Γ_j` the parallel transport from `μ_j` to `μ̂`); their product gives a step, and
//! `μ̂ ← exp_μ̂(step)` until the step is below the tolerance. This ignores the curvature
//! between `μ_j` and `μ̂` (exact in the Euclidean block and when all orientation means agree),
//! as Zeestraten et al. 2017 and pbdlib do; densities are the tangent-space ones.
//!
//! Left out: frames that change during a demonstration, frames that scale or shear (the
//! spatial block must be a rotation within [`ROTATION_TOL`]), several quaternions per sample,
//! GMR-then-product reproduction, HSMM variants, jitter (a covariance that is not SPD is an
//! error; `reg_covar > 0` prevents it). Quaternions are normalised and made sign-continuous
//! along each demonstration; the model is invariant under `q → −q` of any sample.
//!
//! Cost: an EM iteration is `O(N K P (d+4)²)` plus `O(N K P)` map evaluations per
//! Gauss–Newton step; a reproduction `O(K P (d+4)³)` per product iteration plus the GMR.

use mp_gmm::GmmError;
use mp_gmm::manifold::{
    GaussNewton, Quat, RdS3Gaussian, RdS3Gmm, RdS3Gmr, RdS3Point, RdS3Prediction, RdS3Samples,
    UNIT_NORM_TOL, make_continuous, weighted_mean,
};
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::model::{kmeans_labels, sample_bin_labels, time_bin_labels};
use crate::{Frame, TpGmmError, TpGmmInit, TpGmmParams};

/// Accepted `max |AᵀA − I|` of a pose frame's spatial block (it must also have `det > 0`).
pub const ROTATION_TOL: f64 = 1e-6;

/// One demonstration of a pose task: samples `[t, x…]`, one quaternion per sample, and the P
/// task frames (constant over the demonstration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseDemonstration {
    /// `n_samples × (1 + d)`, column 0 is time, d = 2 or 3.
    pub samples: DMatrix<f64>,
    /// `n_samples` orientations `[w, x, y, z]` (unit within [`UNIT_NORM_TOL`]).
    pub quats: Vec<[f64; 4]>,
    /// The P frames: `A = blkdiag(1, R)` with `R` a rotation, `b = [0, origin]`.
    pub frames: Vec<Frame>,
}

impl PoseDemonstration {
    /// A demonstration from its parts (validated by [`PoseTpGmmParams::fit`]).
    pub fn new(samples: DMatrix<f64>, quats: Vec<[f64; 4]>, frames: Vec<Frame>) -> Self {
        Self {
            samples,
            quats,
            frames,
        }
    }
}

/// Hyper-parameters of [`PoseTpGmm`]: the fields and defaults of [`crate::TpGmmParams`]
/// (pbdlib-matlab's), plus the Gauss–Newton settings of the means and of the product.
///
/// Unlike [`crate::TpGmmParams`], the initial covariances divide by `N_k` (the scatter about a
/// Fréchet mean, as [`mp_gmm::manifold::RdS3GmmParams`]), not `N_k − 1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct PoseTpGmmParams {
    /// EM's settings, as the Euclidean TP-GMM's ([`TpGmmParams`]: `K`, `reg_covar`, `init_reg`,
    /// `tol`, `min_iter`, `max_iter`, `init`, `seed`; the same defaults). With
    /// [`TpGmmInit::KMeans`] the per-frame `[t, x, q]` are clustered with `q` sign-aligned to
    /// the frame's first local quaternion; the tolerance is tested from iteration
    /// `max(2, min_iter + 1)` on.
    pub em: TpGmmParams,
    /// Gauss–Newton settings of the per-frame means (warm-started) and of GMR's output.
    /// Default [`GaussNewton::default`] (100 iterations, step < 1e-12).
    pub gauss_newton: GaussNewton,
    /// Gauss–Newton settings of the product over frames. Default 500 iterations, step < 1e-12:
    /// the iteration converges linearly, and frames whose anisotropic covariances turn with the
    /// base can take a few hundred steps (seen: a step shrinking by 0.93 per iteration, still
    /// 1.5e-4 after 50); a product that converges costs only the steps it takes.
    pub product: GaussNewton,
}

impl Default for PoseTpGmmParams {
    fn default() -> Self {
        Self {
            em: TpGmmParams::default(),
            gauss_newton: GaussNewton::default(),
            product: GaussNewton::new(500, 1e-12),
        }
    }
}

impl PoseTpGmmParams {
    /// The defaults with `n_components` components.
    pub fn new(n_components: usize) -> Self {
        let mut p = Self::default();
        p.em.n_components = n_components;
        p
    }

    /// Sets EM's [`TpGmmParams::reg_covar`].
    pub fn reg_covar(mut self, v: f64) -> Self {
        self.em.reg_covar = v;
        self
    }

    /// Sets EM's [`TpGmmParams::init_reg`].
    pub fn init_reg(mut self, v: f64) -> Self {
        self.em.init_reg = v;
        self
    }

    /// Sets EM's [`TpGmmParams::tol`].
    pub fn tol(mut self, v: f64) -> Self {
        self.em.tol = v;
        self
    }

    /// Sets EM's [`TpGmmParams::min_iter`].
    pub fn min_iter(mut self, v: usize) -> Self {
        self.em.min_iter = v;
        self
    }

    /// Sets EM's [`TpGmmParams::max_iter`].
    pub fn max_iter(mut self, v: usize) -> Self {
        self.em.max_iter = v;
        self
    }

    /// Sets EM's [`TpGmmParams::init`].
    pub fn init(mut self, v: TpGmmInit) -> Self {
        self.em.init = v;
        self
    }

    /// Sets EM's [`TpGmmParams::seed`].
    pub fn seed(mut self, v: u64) -> Self {
        self.em.seed = v;
        self
    }

    /// Sets [`PoseTpGmmParams::gauss_newton`].
    pub fn gauss_newton(mut self, v: GaussNewton) -> Self {
        self.gauss_newton = v;
        self
    }

    /// Sets [`PoseTpGmmParams::product`].
    pub fn product(mut self, v: GaussNewton) -> Self {
        self.product = v;
        self
    }

    fn validate(&self) -> Result<(), TpGmmError> {
        self.em.validate()?;
        check_gauss_newton(
            &self.gauss_newton,
            "gauss_newton.max_iter",
            "gauss_newton.tol",
        )?;
        check_gauss_newton(&self.product, "product.max_iter", "product.tol")
    }

    /// Fits a pose TP-GMM: normalises the quaternions and makes them sign-continuous along
    /// each demonstration, projects every sample into every frame
    /// (`[t, R_j⁻¹ (x − b_j)]`, `quat(R_j)⁻¹ ⊗ q`), initialises (hard labels, then per frame the
    /// Gauss–Newton mean started at the label's first sample and the tangent scatter
    /// `/ N_k + init_reg · I`), then runs EM: `γ_{n,k} ∝ π_k Π_j N_M(ξ_n⁽ʲ⁾; μ_k⁽ʲ⁾, Σ_k⁽ʲ⁾)` in
    /// log space; per component `π_k = N_k / N`, per frame the weighted Gauss–Newton mean
    /// (warm-started) and tangent covariance `+ reg_covar · I`.
    ///
    /// # Errors
    /// Invalid parameters; no or empty demonstrations; [`TpGmmError::PoseDimension`],
    /// [`TpGmmError::DimensionMismatch`], [`TpGmmError::QuaternionCountMismatch`],
    /// [`TpGmmError::FrameCountMismatch`], [`TpGmmError::NoFrames`];
    /// [`TpGmmError::NonFiniteSample`], [`TpGmmError::NonFiniteQuaternion`],
    /// [`TpGmmError::NotUnitQuaternion`] (naming demo and row); frame errors (shape,
    /// finiteness, time, [`TpGmmError::FrameNotRotation`]); too few samples, an empty initial
    /// cluster, a collapsed component, [`TpGmmError::MeanNotConverged`],
    /// [`TpGmmError::NotSpd`], [`TpGmmError::NonFiniteLikelihood`].
    pub fn fit(&self, demos: &[PoseDemonstration]) -> Result<PoseTpGmm, TpGmmError> {
        self.validate()?;
        let data = prepare(demos)?;
        if data.n < self.em.n_components {
            return Err(TpGmmError::TooFewSamples {
                n_samples: data.n,
                n_components: self.em.n_components,
            });
        }
        let mut em = PoseEm::init(self, &data)?;
        let mut trace = Vec::with_capacity(self.em.max_iter);
        let mut converged = false;
        let mut n_iter = 0;
        for it in 1..=self.em.max_iter {
            let ll = em.e_step(it)?;
            trace.push(ll);
            em.m_step(self.em.reg_covar, it)?;
            n_iter = it;
            if it >= 2 && it > self.em.min_iter && ll - trace[it - 2] < self.em.tol {
                converged = true;
                break;
            }
        }
        let final_log_likelihood = em.e_step(n_iter + 1)?;
        let report = PoseTpGmmReport {
            n_iter,
            converged,
            log_likelihood_trace: trace,
            final_log_likelihood,
            init: self.em.init,
            reg_covar: self.em.reg_covar,
            init_reg: self.em.init_reg,
            max_gauss_newton_iter: em.gn_max,
            n_sign_flips: data.n_flipped,
            n_demos: demos.len(),
            n_samples: data.n,
        };
        Ok(PoseTpGmm {
            dim: data.dim,
            n_frames: data.p,
            components: em.into_components(),
            gauss_newton: self.gauss_newton,
            product: self.product,
            report,
        })
    }
}

fn check_gauss_newton(
    gn: &GaussNewton,
    name_iter: &'static str,
    name_tol: &'static str,
) -> Result<(), TpGmmError> {
    if gn.max_iter == 0 {
        return Err(TpGmmError::InvalidParam {
            name: name_iter,
            value: 0.0,
        });
    }
    if !(gn.tol.is_finite() && gn.tol > 0.0) {
        return Err(TpGmmError::InvalidParam {
            name: name_tol,
            value: gn.tol,
        });
    }
    Ok(())
}

/// One pose component: its prior and one Gaussian on R^{1+d} × S³ per frame, in that frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseComponent {
    /// Prior π_k.
    pub weight: f64,
    /// `local[j]`: mean `([t, x], q)` and tangent covariance (`(d+4)²`) in frame j.
    pub local: Vec<RdS3Gaussian>,
}

/// What a pose TP-GMM fit did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct PoseTpGmmReport {
    /// EM iterations run.
    pub n_iter: usize,
    /// Whether the `tol` criterion was met before `max_iter`.
    pub converged: bool,
    /// Mean log-likelihood per sample at each iteration's E-step (tangent-space densities,
    /// product over frames). Not exactly monotone on the manifold (see
    /// [`mp_gmm::manifold::RdS3FitReport::log_likelihood_trace`]).
    pub log_likelihood_trace: Vec<f64>,
    /// Mean log-likelihood per sample of the returned parameters.
    pub final_log_likelihood: f64,
    /// Initialisation used.
    pub init: TpGmmInit,
    /// Regularisation added after each M-step.
    pub reg_covar: f64,
    /// Regularisation added to the initial covariances.
    pub init_reg: f64,
    /// Largest number of Gauss–Newton iterations any mean needed.
    pub max_gauss_newton_iter: usize,
    /// Quaternions negated to make the demonstrations sign-continuous.
    pub n_sign_flips: usize,
    /// Demonstrations used.
    pub n_demos: usize,
    /// Samples over all demonstrations.
    pub n_samples: usize,
}

/// A fitted TP-GMM over time, position and orientation; build with [`PoseTpGmmParams::fit`],
/// retrieve with [`PoseTpGmm::reproduce`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseTpGmm {
    /// Euclidean dimension `1 + d`.
    dim: usize,
    n_frames: usize,
    components: Vec<PoseComponent>,
    gauss_newton: GaussNewton,
    product: GaussNewton,
    report: PoseTpGmmReport,
}

/// Largest last step accepted when the product iteration reaches its cap: a stall between
/// the tolerance and this (round-off of an ill-conditioned precision, slow linear convergence)
/// is returned with `converged = false`; a larger step means the iteration oscillates or
/// diverges and is [`TpGmmError::ProductNotConverged`].
pub const PRODUCT_MAX_FINAL_STEP: f64 = 1e-6;

/// How the iterative product on the manifold went.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct ProductReport {
    /// Gauss–Newton iterations.
    pub n_iter: usize,
    /// Norm of the last tangent step.
    pub last_step: f64,
    /// Whether `last_step` fell below the tolerance (else it is at most
    /// [`PRODUCT_MAX_FINAL_STEP`]).
    pub converged: bool,
}

/// The product over frames of one component's global Gaussians, and how it was found.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct ManifoldProduct {
    /// The product: mean point and tangent covariance at it.
    pub gaussian: RdS3Gaussian,
    /// Iterations and last step.
    pub report: ProductReport,
}

/// A retrieved pose trajectory: per time step the GMR output (position, quaternion, tangent
/// covariance), plus the global mixture it came from.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct PoseReproduction {
    /// The time grid.
    pub times: Vec<f64>,
    /// Per time step: `euclid` = position (d), `quat`, `cov` in the tangent space at the output
    /// (`(d+3)²`, position first), responsibilities and GMR iterations.
    pub steps: Vec<RdS3Prediction>,
    /// The mixture adapted to the new frames (global coordinates, time included).
    pub gmm: RdS3Gmm,
    /// How each component's product over frames went.
    pub products: Vec<ProductReport>,
}

impl PoseReproduction {
    /// Number of time steps.
    pub fn n_steps(&self) -> usize {
        self.steps.len()
    }

    /// Position at time step `step`.
    ///
    /// # Panics
    /// If `step >= n_steps()`.
    pub fn position(&self, step: usize) -> &DVector<f64> {
        &self.steps[step].euclid
    }

    /// Orientation at time step `step`.
    ///
    /// # Panics
    /// If `step >= n_steps()`.
    pub fn quat(&self, step: usize) -> Quat {
        self.steps[step].quat
    }

    /// Tangent covariance at time step `step` (`(d+3)²`, position first).
    ///
    /// # Panics
    /// If `step >= n_steps()`.
    pub fn cov(&self, step: usize) -> &DMatrix<f64> {
        &self.steps[step].cov
    }
}

impl PoseTpGmm {
    /// Position dimension d (2 or 3).
    pub fn pos_dim(&self) -> usize {
        self.dim - 1
    }

    /// Number of frames P.
    pub fn n_frames(&self) -> usize {
        self.n_frames
    }

    /// Number of components K.
    pub fn n_components(&self) -> usize {
        self.components.len()
    }

    /// The components (prior and per-frame local Gaussians).
    pub fn components(&self) -> &[PoseComponent] {
        &self.components
    }

    /// What the fit did.
    pub fn report(&self) -> &PoseTpGmmReport {
        &self.report
    }

    /// The mixture for new frames (one per model frame, same order): per component the
    /// product on the manifold ([`manifold_product`], this model's
    /// [`PoseTpGmmParams::product`] settings) of the local Gaussians moved to the global frame;
    /// also returns how each product went.
    ///
    /// # Errors
    /// [`TpGmmError::FrameCountMismatch`] (`demo: None`), frame errors (shape, finiteness,
    /// time, [`TpGmmError::FrameNotRotation`]), [`TpGmmError::InconsistentModel`],
    /// [`TpGmmError::NotSpd`], [`TpGmmError::ProductNotConverged`].
    pub fn global_gmm(
        &self,
        frames: &[Frame],
    ) -> Result<(RdS3Gmm, Vec<ProductReport>), TpGmmError> {
        self.check_consistent()?;
        if frames.len() != self.n_frames {
            return Err(TpGmmError::FrameCountMismatch {
                demo: None,
                expected: self.n_frames,
                found: frames.len(),
            });
        }
        let rots = frames
            .iter()
            .enumerate()
            .map(|(j, f)| {
                f.validate(self.dim, None, j)?;
                frame_rotation(f, None, j)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut comps = Vec::with_capacity(self.components.len());
        let mut iters = Vec::with_capacity(self.components.len());
        for (k, c) in self.components.iter().enumerate() {
            let global = c
                .local
                .iter()
                .zip(frames.iter().zip(&rots))
                .enumerate()
                .map(|(j, (g, (f, r)))| to_global(f, r, g, k, j))
                .collect::<Result<Vec<_>, _>>()?;
            let p = product_in(&global, &self.product, Some(k))?;
            comps.push(p.gaussian);
            iters.push(p.report);
        }
        let weights = self.components.iter().map(|c| c.weight).collect();
        Ok((RdS3Gmm::new(weights, comps)?, iters))
    }

    /// Retrieves a pose trajectory for new frames over `times`: [`PoseTpGmm::global_gmm`],
    /// then GMR with time in and position + orientation out ([`RdS3Gmr`], each step
    /// warm-started at the previous output).
    ///
    /// # Errors
    /// As [`PoseTpGmm::global_gmm`]; [`TpGmmError::EmptyTimeGrid`],
    /// [`TpGmmError::NonFiniteTime`]; GMR errors ([`TpGmmError::Gmm`]).
    pub fn reproduce(
        &self,
        frames: &[Frame],
        times: &[f64],
    ) -> Result<PoseReproduction, TpGmmError> {
        if times.is_empty() {
            return Err(TpGmmError::EmptyTimeGrid);
        }
        if let Some(step) = times.iter().position(|t| !t.is_finite()) {
            return Err(TpGmmError::NonFiniteTime { step });
        }
        let (gmm, products) = self.global_gmm(frames)?;
        let gmr = RdS3Gmr::new(gmm.clone(), &[0], self.gauss_newton)?;
        let steps = gmr.predict_trajectory(&DMatrix::from_column_slice(times.len(), 1, times))?;
        Ok(PoseReproduction {
            times: times.to_vec(),
            steps,
            gmm,
            products,
        })
    }

    fn check_consistent(&self) -> Result<(), TpGmmError> {
        let bad = |reason| Err(TpGmmError::InconsistentModel { reason });
        if self.components.is_empty() {
            return bad("no components");
        }
        if self.n_frames == 0 {
            return bad("no frames");
        }
        if self.dim != 3 && self.dim != 4 {
            return bad("Euclidean dimension not 3 or 4 ([t, x, y(, z)])");
        }
        for c in &self.components {
            if !(c.weight.is_finite() && c.weight > 0.0) {
                return bad("component weight not positive and finite");
            }
            if c.local.len() != self.n_frames {
                return bad("components disagree on the number of frames");
            }
            if c.local.iter().any(|g| g.euclid_dim() != self.dim) {
                return bad("local Gaussians disagree on the dimension");
            }
        }
        Ok(())
    }
}

/// The product of Gaussians on R^n × S³ by Gauss–Newton (Zeestraten et al. 2017, Sect. IV-B):
/// start at the first mean; at the base `μ̂`, with `u_j = log_μ̂(μ_j)` and
/// `Σ̃_j = Γ_j Σ_j Γ_jᵀ` (parallel transport from `μ_j` to `μ̂`), take
/// `Λ = Σ_j Σ̃_j⁻¹`, `step = Λ⁻¹ Σ_j Σ̃_j⁻¹ u_j`, `μ̂ ← exp_μ̂(step)`, until `|step| < gn.tol`;
/// the covariance is `Λ⁻¹` at the final base. See the module docs for the approximation.
/// At the cap `gn.max_iter` a last step up to [`PRODUCT_MAX_FINAL_STEP`] is accepted
/// (reported as not converged).
///
/// # Errors
/// [`TpGmmError::EmptyProduct`], [`TpGmmError::ProductDimMismatch`] (dimension `n + 3`),
/// [`TpGmmError::InvalidParam`] for bad `gn`, [`TpGmmError::NotSpd`] (`component` = the
/// index of the failing Gaussian, or the list's length for `Λ`),
/// [`TpGmmError::ProductNotConverged`] if the last of `gn.max_iter` steps exceeds
/// [`PRODUCT_MAX_FINAL_STEP`] (frames that disagree beyond the tangent approximation).
///
/// ```
/// use mp_gmm::manifold::{GaussNewton, Quat, RdS3Gaussian, RdS3Point};
/// use mp_tpgmm::manifold_product;
/// use nalgebra::{DMatrix, dvector};
/// let mean = RdS3Point { euclid: dvector![1.0], quat: Quat::try_new([0.0, 0.0, 1.0, 0.0])? };
/// let g = RdS3Gaussian::new(mean, DMatrix::identity(4, 4) * 0.1)?;
/// let p = manifold_product(&[g.clone(), g], &GaussNewton::new(50, 1e-12))?;
/// assert!((p.gaussian.cov() - DMatrix::identity(4, 4) * 0.05).amax() < 1e-14);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn manifold_product(
    gaussians: &[RdS3Gaussian],
    gn: &GaussNewton,
) -> Result<ManifoldProduct, TpGmmError> {
    check_gauss_newton(gn, "gauss_newton.max_iter", "gauss_newton.tol")?;
    let first = gaussians.first().ok_or(TpGmmError::EmptyProduct)?;
    let n = first.euclid_dim();
    if let Some((index, g)) = gaussians
        .iter()
        .enumerate()
        .find(|(_, g)| g.euclid_dim() != n)
    {
        return Err(TpGmmError::ProductDimMismatch {
            index,
            expected: n + 3,
            found: g.euclid_dim() + 3,
        });
    }
    product_in(gaussians, gn, None)
}

/// The product loop; `component` is `Some(k)` inside a reproduction (errors then name the
/// component and the frame).
fn product_in(
    gs: &[RdS3Gaussian],
    gn: &GaussNewton,
    component: Option<usize>,
) -> Result<ManifoldProduct, TpGmmError> {
    let mut base = gs[0].mean().clone();
    let mut last = f64::INFINITY;
    let mut n_iter = 0;
    for it in 1..=gn.max_iter {
        let (lambda, eta) = information(gs, &base, component)?;
        let l = cholesky(&lambda).map_err(|p| sum_not_spd(gs.len(), component, p))?;
        let step = chol_solve(
            &l,
            &DMatrix::from_column_slice(eta.len(), 1, eta.as_slice()),
        );
        last = step.norm();
        base = base.exp(step.as_slice());
        n_iter = it;
        if last < gn.tol {
            break;
        }
    }
    if last.is_nan() || last > PRODUCT_MAX_FINAL_STEP {
        return Err(TpGmmError::ProductNotConverged {
            component,
            n_iter,
            last_step: last,
        });
    }
    let (lambda, _) = information(gs, &base, component)?;
    let l = cholesky(&lambda).map_err(|p| sum_not_spd(gs.len(), component, p))?;
    let e = lambda.nrows();
    let mut cov = chol_solve(&l, &DMatrix::identity(e, e));
    symmetrise(&mut cov);
    let gaussian = RdS3Gaussian::new(base, cov).map_err(|e| spd_err(e, component, None))?;
    Ok(ManifoldProduct {
        gaussian,
        report: ProductReport {
            n_iter,
            last_step: last,
            converged: last < gn.tol,
        },
    })
}

fn sum_not_spd(len: usize, component: Option<usize>, min_pivot: f64) -> TpGmmError {
    TpGmmError::NotSpd {
        component: component.unwrap_or(len),
        frame: None,
        min_pivot,
    }
}

/// `Λ = Σ_j Σ̃_j⁻¹` and `η = Σ_j Σ̃_j⁻¹ log_base(μ_j)` at `base`.
fn information(
    gs: &[RdS3Gaussian],
    base: &RdS3Point,
    component: Option<usize>,
) -> Result<(DMatrix<f64>, DVector<f64>), TpGmmError> {
    let e = base.euclid.len() + 3;
    let mut lambda = DMatrix::zeros(e, e);
    let mut eta = DVector::zeros(e);
    for (j, g) in gs.iter().enumerate() {
        let u = base.log(g.mean().euclid.as_slice(), &g.mean().quat);
        let c = g.transported_cov(&base.quat);
        let l = cholesky(&c).map_err(|min_pivot| TpGmmError::NotSpd {
            component: component.unwrap_or(j),
            frame: component.map(|_| j),
            min_pivot,
        })?;
        let prec = chol_solve(&l, &DMatrix::identity(e, e));
        eta += &prec * u;
        lambda += prec;
    }
    symmetrise(&mut lambda);
    Ok((lambda, eta))
}

/// Lower Cholesky factor, or the first non-positive (or NaN) pivot.
fn cholesky(m: &DMatrix<f64>) -> Result<DMatrix<f64>, f64> {
    let n = m.nrows();
    let mut l = DMatrix::zeros(n, n);
    for j in 0..n {
        let mut s = m[(j, j)];
        for k in 0..j {
            s -= l[(j, k)] * l[(j, k)];
        }
        if !(s > 0.0 && s.is_finite()) {
            return Err(s);
        }
        let d = s.sqrt();
        l[(j, j)] = d;
        for i in j + 1..n {
            let mut v = m[(i, j)];
            for k in 0..j {
                v -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = v / d;
        }
    }
    Ok(l)
}

/// `(L Lᵀ)⁻¹ b` by two triangular solves (the diagonal of `L` is positive).
fn chol_solve(l: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    let y = l.solve_lower_triangular(b).unwrap_or_else(|| b.clone());
    l.transpose().solve_upper_triangular(&y).unwrap_or(y)
}

fn symmetrise(m: &mut DMatrix<f64>) {
    let t = m.transpose();
    *m += t;
    *m *= 0.5;
}

/// Maps an mp-gmm SPD failure to [`TpGmmError::NotSpd`] with the component and frame.
fn spd_err(e: GmmError, component: Option<usize>, frame: Option<usize>) -> TpGmmError {
    match e {
        GmmError::NotSpd { min_pivot, .. } => TpGmmError::NotSpd {
            component: component.unwrap_or(0),
            frame,
            min_pivot,
        },
        other => other.into(),
    }
}

/// The rotation of a pose frame as a quaternion (`R` about z for d = 2); checks that the
/// spatial block is a rotation within [`ROTATION_TOL`]. The frame is otherwise validated.
pub(crate) fn frame_rotation(
    f: &Frame,
    demo: Option<usize>,
    frame: usize,
) -> Result<Quat, TpGmmError> {
    let m = f.a.nrows() - 1;
    let r = f.a.view((1, 1), (m, m)).clone_owned();
    let orthonormality_err = (r.transpose() * &r - DMatrix::identity(m, m)).amax();
    let det = r.determinant();
    if !(orthonormality_err <= ROTATION_TOL && det > 0.0) {
        return Err(TpGmmError::FrameNotRotation {
            demo,
            frame,
            orthonormality_err,
            det,
        });
    }
    let q = if m == 2 {
        let half = 0.5 * r[(1, 0)].atan2(r[(0, 0)]);
        [half.cos(), 0.0, 0.0, half.sin()]
    } else {
        let m3 = Matrix3::from_iterator(r.iter().copied());
        let uq = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m3));
        let c = uq.quaternion().coords;
        [c[3], c[0], c[1], c[2]]
    };
    Ok(Quat::try_new(q)?)
}

/// A local Gaussian seen from the global frame: mean `(A e + b, quat(R) ⊗ μ_q)`, covariance
/// `T Σ Tᵀ` with `T = blkdiag(A, I₃)` (the body-frame log map is left-invariant).
fn to_global(
    f: &Frame,
    rot: &Quat,
    g: &RdS3Gaussian,
    component: usize,
    frame: usize,
) -> Result<RdS3Gaussian, TpGmmError> {
    let n = f.dim();
    let mut t = DMatrix::identity(n + 3, n + 3);
    t.view_mut((0, 0), (n, n)).copy_from(&f.a);
    let mut cov = &t * g.cov() * t.transpose();
    symmetrise(&mut cov);
    let mean = RdS3Point {
        euclid: f.to_global(&g.mean().euclid),
        quat: *rot * g.mean().quat,
    };
    RdS3Gaussian::new(mean, cov).map_err(|e| spd_err(e, Some(component), Some(frame)))
}

/// Validated, projected training data.
struct Prepared {
    /// Euclidean dimension `1 + d`.
    dim: usize,
    p: usize,
    n: usize,
    lengths: Vec<usize>,
    /// Per frame, all samples in that frame.
    local: Vec<RdS3Samples>,
    n_flipped: usize,
}

fn prepare(demos: &[PoseDemonstration]) -> Result<Prepared, TpGmmError> {
    let first = demos.first().ok_or(TpGmmError::NoDemonstrations)?;
    let dim = first.samples.ncols();
    if dim != 3 && dim != 4 {
        return Err(TpGmmError::PoseDimension { found: dim });
    }
    let p = first.frames.len();
    if p == 0 {
        return Err(TpGmmError::NoFrames);
    }
    let n: usize = demos.iter().map(|d| d.samples.nrows()).sum();
    let mut euclid: Vec<DMatrix<f64>> = vec![DMatrix::zeros(n, dim); p];
    let mut quats: Vec<Vec<Quat>> = vec![Vec::with_capacity(n); p];
    let mut lengths = Vec::with_capacity(demos.len());
    let mut n_flipped = 0;
    let mut offset = 0;
    for (di, demo) in demos.iter().enumerate() {
        let (rows, cols) = demo.samples.shape();
        if rows == 0 {
            return Err(TpGmmError::EmptyDemonstration { demo: di });
        }
        if cols != dim {
            return Err(TpGmmError::DimensionMismatch {
                demo: di,
                expected: dim,
                found: cols,
            });
        }
        if demo.quats.len() != rows {
            return Err(TpGmmError::QuaternionCountMismatch {
                demo: di,
                samples: rows,
                quats: demo.quats.len(),
            });
        }
        if demo.frames.len() != p {
            return Err(TpGmmError::FrameCountMismatch {
                demo: Some(di),
                expected: p,
                found: demo.frames.len(),
            });
        }
        if let Some(pos) = demo.samples.iter().position(|v| !v.is_finite()) {
            return Err(TpGmmError::NonFiniteSample {
                demo: di,
                sample: pos % rows,
                column: pos / rows,
            });
        }
        let mut qs = demo
            .quats
            .iter()
            .enumerate()
            .map(|(row, q)| checked_quat(q, di, row))
            .collect::<Result<Vec<_>, _>>()?;
        n_flipped += make_continuous(&mut qs);
        let global = demo.samples.transpose();
        for (j, f) in demo.frames.iter().enumerate() {
            f.validate(dim, Some(di), j)?;
            let rot = frame_rotation(f, Some(di), j)?;
            let mut rhs = global.clone();
            for mut col in rhs.column_iter_mut() {
                col -= &f.b;
            }
            // validated invertible, so the LU solve succeeds
            let local = f.a.clone().lu().solve(&rhs).unwrap_or(rhs);
            euclid[j]
                .view_mut((offset, 0), (rows, dim))
                .copy_from(&local.transpose());
            let inv = rot.conj();
            quats[j].extend(qs.iter().map(|q| inv * *q));
        }
        lengths.push(rows);
        offset += rows;
    }
    let local = euclid
        .iter()
        .zip(quats)
        .map(|(e, q)| RdS3Samples::from_quats(e, q))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Prepared {
        dim,
        p,
        n,
        lengths,
        local,
        n_flipped,
    })
}

fn checked_quat(q: &[f64; 4], demo: usize, row: usize) -> Result<Quat, TpGmmError> {
    if let Some(column) = q.iter().position(|v| !v.is_finite()) {
        return Err(TpGmmError::NonFiniteQuaternion { demo, row, column });
    }
    Quat::try_new_with_tol(*q, UNIT_NORM_TOL, row).map_err(|e| match e {
        GmmError::NotUnitQuaternion { norm, tol, .. } => TpGmmError::NotUnitQuaternion {
            demo,
            row,
            norm,
            tol,
        },
        other => other.into(),
    })
}

/// EM state: `comps[c][j]` is component c's Gaussian in frame j.
struct PoseEm<'a> {
    params: &'a PoseTpGmmParams,
    data: &'a Prepared,
    weights: Vec<f64>,
    comps: Vec<Vec<RdS3Gaussian>>,
    /// `N × K` responsibilities.
    resp: DMatrix<f64>,
    gn_max: usize,
}

impl<'a> PoseEm<'a> {
    /// Hard labels, then per component and frame the Gauss–Newton mean (started at the
    /// label's first sample) and the tangent scatter `/ N_k + init_reg · I`.
    fn init(params: &'a PoseTpGmmParams, data: &'a Prepared) -> Result<Self, TpGmmError> {
        let (n, k) = (data.n, params.em.n_components);
        let labels = match params.em.init {
            TpGmmInit::TimeBins => {
                let time: Vec<f64> = (0..n).map(|i| data.local[0].euclid(i)[0]).collect();
                time_bin_labels(&time, k)
            }
            TpGmmInit::SampleBins => sample_bin_labels(&data.lengths, k),
            TpGmmInit::KMeans => {
                let (zs, dz) = kmeans_features(data);
                kmeans_labels(&zs, dz, k, params.em.seed)
            }
        };
        let mut em = PoseEm {
            params,
            data,
            weights: vec![0.0; k],
            comps: Vec::with_capacity(k),
            resp: DMatrix::zeros(n, k),
            gn_max: 0,
        };
        for c in 0..k {
            let w: Vec<f64> = labels
                .iter()
                .map(|&l| if l == c { 1.0 } else { 0.0 })
                .collect();
            let Some(first) = labels.iter().position(|&l| l == c) else {
                return Err(TpGmmError::EmptyInitCluster { component: c });
            };
            let count: f64 = w.iter().sum();
            let local = (0..data.p)
                .map(|j| {
                    let s = &data.local[j];
                    let start = RdS3Point {
                        euclid: DVector::from_column_slice(s.euclid(first)),
                        quat: s.quat(first),
                    };
                    em.local_gaussian(j, &w, count, &start, params.em.init_reg, c)
                })
                .collect::<Result<Vec<_>, _>>()?;
            em.weights[c] = count / n as f64;
            em.comps.push(local);
        }
        Ok(em)
    }

    /// Weighted Gauss–Newton mean in frame j (from `start`) and tangent scatter + `reg · I`.
    fn local_gaussian(
        &mut self,
        j: usize,
        w: &[f64],
        sum: f64,
        start: &RdS3Point,
        reg: f64,
        c: usize,
    ) -> Result<RdS3Gaussian, TpGmmError> {
        let s = &self.data.local[j];
        let est =
            weighted_mean(s, w, Some(start), &self.params.gauss_newton).map_err(|e| match e {
                GmmError::NotConverged {
                    n_iter,
                    last_change,
                    ..
                } => TpGmmError::MeanNotConverged {
                    component: c,
                    frame: j,
                    n_iter,
                    last_step: last_change,
                },
                other => other.into(),
            })?;
        self.gn_max = self.gn_max.max(est.n_iter);
        let e = s.euclid_dim() + 3;
        let mut cov = DMatrix::zeros(e, e);
        for (i, &wi) in w.iter().enumerate() {
            if wi == 0.0 {
                continue;
            }
            let t = est.mean.log(s.euclid(i), &s.quat(i));
            for a in 0..e {
                let wa = wi * t[a];
                for b in a..e {
                    cov[(a, b)] += wa * t[b];
                }
            }
        }
        for a in 0..e {
            for b in a..e {
                let v = cov[(a, b)] / sum;
                cov[(a, b)] = v;
                cov[(b, a)] = v;
            }
            cov[(a, a)] += reg;
        }
        RdS3Gaussian::new(est.mean, cov).map_err(|e| spd_err(e, Some(c), Some(j)))
    }

    /// E-step: `log γ_{n,c} = log π_c + Σ_j log N_M(ξ_n⁽ʲ⁾; μ_c⁽ʲ⁾, Σ_c⁽ʲ⁾)`, normalised by
    /// log-sum-exp; returns the mean log-likelihood per sample.
    fn e_step(&mut self, n_iter: usize) -> Result<f64, TpGmmError> {
        let k = self.comps.len();
        let log_w: Vec<f64> = self.weights.iter().map(|w| w.ln()).collect();
        let mut lp = vec![0.0; k];
        let mut total = 0.0;
        for i in 0..self.data.n {
            for c in 0..k {
                lp[c] = log_w[c]
                    + self.comps[c]
                        .iter()
                        .zip(&self.data.local)
                        .map(|(g, s)| g.log_density(s.euclid(i), &s.quat(i)))
                        .sum::<f64>();
            }
            let m = lp.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let lse = if m.is_finite() {
                m + lp.iter().map(|l| (l - m).exp()).sum::<f64>().ln()
            } else {
                m
            };
            total += lse;
            for (c, l) in lp.iter().enumerate() {
                self.resp[(i, c)] = (l - lse).exp();
            }
        }
        if !total.is_finite() {
            return Err(TpGmmError::NonFiniteLikelihood {
                n_iter,
                value: total,
            });
        }
        Ok(total / self.data.n as f64)
    }

    /// M-step from the responsibilities: `π_k = N_k / N`, per frame the warm-started mean and
    /// the tangent covariance `+ reg · I`.
    fn m_step(&mut self, reg: f64, n_iter: usize) -> Result<(), TpGmmError> {
        let (n, k) = (self.data.n, self.comps.len());
        let mut w = vec![0.0; n];
        for c in 0..k {
            w.iter_mut()
                .zip(self.resp.column(c).iter())
                .for_each(|(a, b)| *a = *b);
            let nk: f64 = w.iter().sum();
            if nk.is_nan() || nk <= n as f64 * f64::EPSILON {
                return Err(TpGmmError::ComponentCollapsed {
                    component: c,
                    n_iter,
                    weight_sum: nk,
                });
            }
            for j in 0..self.data.p {
                let start = self.comps[c][j].mean().clone();
                self.comps[c][j] = self.local_gaussian(j, &w, nk, &start, reg, c)?;
            }
            self.weights[c] = nk / n as f64;
        }
        let s: f64 = self.weights.iter().sum();
        self.weights.iter_mut().for_each(|v| *v /= s);
        Ok(())
    }

    fn into_components(self) -> Vec<PoseComponent> {
        self.weights
            .into_iter()
            .zip(self.comps)
            .map(|(weight, local)| PoseComponent { weight, local })
            .collect()
    }
}

/// k-means features: per sample and frame `[t, x…, q]`, `q` sign-aligned to the frame's first
/// local quaternion (so `q ≡ −q` lands on one point).
fn kmeans_features(data: &Prepared) -> (Vec<f64>, usize) {
    let per = data.dim + 4;
    let dz = data.p * per;
    let mut zs = vec![0.0; data.n * dz];
    for (j, s) in data.local.iter().enumerate() {
        let reference = s.quat(0);
        for i in 0..data.n {
            let row = &mut zs[i * dz + j * per..i * dz + (j + 1) * per];
            row[..data.dim].copy_from_slice(s.euclid(i));
            let q = s.quat(i);
            let q = if q.dot(&reference) < 0.0 { q.neg() } else { q };
            row[data.dim..].copy_from_slice(&q.as_array());
        }
    }
    (zs, dz)
}

/// The initial components (after the labels, before any EM iteration), for tests.
#[cfg(test)]
pub(crate) fn initial_components(
    params: &PoseTpGmmParams,
    demos: &[PoseDemonstration],
) -> Result<Vec<PoseComponent>, TpGmmError> {
    let data = prepare(demos)?;
    Ok(PoseEm::init(params, &data)?.into_components())
}

#[cfg(test)]
mod tests;
