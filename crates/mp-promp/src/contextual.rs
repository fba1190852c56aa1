//! [`ContextualProMp`]: one joint Gaussian over [context, weights], conditioned on a context.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::linalg::{cholesky_jittered, symmetrize};
use crate::promp::{demo_phases, mean_and_ml_cov, weights_of_all};
use crate::{ProMp, ProMpError, ProMpParams, ProMpReport, ProMpTrajectory};

/// A contextual ProMP, the recipe of movement_primitives' `test/test_contextual_promps.py` and
/// `examples/external_dependencies/plot_contextual_promp_distribution.py` with one mixture
/// component: ProMP weights per demonstration (`ProMP.weights`), one Gaussian over
/// `[context, weights]` (gmr `GMM(n_components=1).from_samples`: sample mean and
/// maximum-likelihood covariance), conditioned on a context (`GMM.condition(...).to_mvn()`),
/// then `ProMP.from_weight_distribution`.
///
/// With [`ProMpParams::learn_duration`] (our extension) the duration `t_end − t0` of each
/// demonstration is appended after the weights, so [`ContextualProMp::predict_duration`] maps
/// a phase trajectory back to absolute time.
///
/// The conditioning does not depend on the context value except through the mean, so the
/// regression gain `Σ_oc Σ_cc⁻¹` and the conditional covariance are computed once, at fit time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContextualProMp {
    marginal: ProMp,
    n_context: usize,
    joint_mean: DVector<f64>,
    joint_cov: DMatrix<f64>,
    gain: DMatrix<f64>,
    conditional_cov: DMatrix<f64>,
    report: ProMpReport,
}

impl ContextualProMp {
    /// Fits the joint Gaussian of `[context, weights(, duration)]` over the demonstrations
    /// (rows `[t, x1..xd]`; one context vector per demonstration, all of the same length ≥ 1).
    /// [`ProMpParams::covariance_regularizer`] is added to the joint covariance's diagonal.
    ///
    /// # Errors
    /// Those of [`ProMp::fit`]; [`ProMpError::TooFewDemonstrations`] (fewer than 2),
    /// [`ProMpError::ContextCountMismatch`], [`ProMpError::ContextLengthMismatch`],
    /// [`ProMpError::NonFiniteInput`] (contexts), [`ProMpError::SingularCovariance`] (Gram
    /// matrix or context covariance). A rank-deficient context covariance (constant or
    /// collinear contexts) is made definite by jitter, recorded in the report, which acts like
    /// gmr's `pinvh`; set a `covariance_regularizer` to choose the regularisation yourself.
    ///
    /// # Example
    /// ```
    /// use mp_promp::{ContextualProMp, ProMpParams};
    /// use nalgebra::DMatrix;
    ///
    /// let demo = |a: f64| DMatrix::from_fn(20, 2, |r, c| {
    ///     let t = r as f64 / 19.0;
    ///     if c == 0 { t } else { a * t * t }
    /// });
    /// let demos = [demo(1.0), demo(2.0), demo(3.0)];
    /// let contexts = [vec![1.0], vec![2.0], vec![3.0]];
    /// let model = ContextualProMp::fit(&ProMpParams::new(5), &demos, &contexts)?;
    /// // Weights linear in the context: the prediction interpolates linearly.
    /// let at = |c: f64| model.predict(&[c], &[0.7]).map(|t| t.means[0][0]);
    /// assert!((at(2.5)? - 0.5 * (at(2.0)? + at(3.0)?)).abs() < 1e-9);
    /// # Ok::<(), mp_promp::ProMpError>(())
    /// ```
    pub fn fit<'a>(
        params: &ProMpParams,
        demos: impl IntoIterator<Item = &'a DMatrix<f64>>,
        contexts: &[Vec<f64>],
    ) -> Result<Self, ProMpError> {
        params.validate()?;
        let demos: Vec<&DMatrix<f64>> = demos.into_iter().collect();
        if demos.len() < 2 {
            return Err(ProMpError::TooFewDemonstrations {
                n_demos: demos.len(),
                min: 2,
            });
        }
        if contexts.len() != demos.len() {
            return Err(ProMpError::ContextCountMismatch {
                n_demos: demos.len(),
                n_contexts: contexts.len(),
            });
        }
        let n_context = contexts[0].len();
        for c in contexts {
            if c.len() != n_context || n_context == 0 {
                return Err(ProMpError::ContextLengthMismatch {
                    expected: n_context.max(1),
                    found: c.len(),
                });
            }
            if c.iter().any(|v| !v.is_finite()) {
                return Err(ProMpError::NonFiniteInput { what: "contexts" });
            }
        }
        let (weights, n_dims, jitters) = weights_of_all(params, &demos)?;
        let n_w = weights.ncols();
        let n_out = n_w + usize::from(params.learn_duration);
        let mut x = DMatrix::zeros(demos.len(), n_context + n_out);
        for (i, demo) in demos.iter().enumerate() {
            x.view_mut((i, 0), (1, n_context))
                .copy_from_slice(&contexts[i]);
            x.view_mut((i, n_context), (1, n_w))
                .copy_from(&weights.row(i));
            if params.learn_duration {
                let (_, duration) = demo_phases(i, demo, Some(n_dims))?;
                x[(i, n_context + n_w)] = duration;
            }
        }
        let (joint_mean, joint_cov) = mean_and_ml_cov(&x, params.covariance_regularizer);
        let mut report = ProMpReport::new(demos.len(), params.covariance_regularizer, jitters);
        let s_cc = joint_cov.view((0, 0), (n_context, n_context)).into_owned();
        let s_co = joint_cov
            .view((0, n_context), (n_context, n_out))
            .into_owned();
        let (chol, jitter) = cholesky_jittered(&s_cc, "context covariance")?;
        report.note_jitter(jitter);
        let gain_t = chol.solve(&s_co); // Σ_cc⁻¹ Σ_co
        // `tr_mul`: one dot product per entry, so adding outputs leaves the others' bits alone.
        let mut conditional_cov =
            joint_cov.view((n_context, n_context), (n_out, n_out)) - s_co.tr_mul(&gain_t);
        symmetrize(&mut conditional_cov);
        let marginal = ProMp::from_weight_distribution(
            params,
            n_dims,
            joint_mean.rows(n_context, n_w).into_owned(),
            joint_cov
                .view((n_context, n_context), (n_w, n_w))
                .into_owned(),
        )?;
        Ok(Self {
            marginal: with_report(marginal, report.clone()),
            n_context,
            joint_mean,
            joint_cov,
            gain: gain_t.transpose(),
            conditional_cov,
            report,
        })
    }

    /// The ProMP of the weights given `context`: `μ_w + Σ_wc Σ_cc⁻¹ (c − μ_c)`,
    /// `Σ_ww − Σ_wc Σ_cc⁻¹ Σ_cw` (gmr's `MVN.condition`, which uses `pinvh` where we solve by
    /// Cholesky). Its [`ProMp::weight_mean`] / [`ProMp::weight_cov`] are the conditional
    /// weight distribution; it can be conditioned further on via points.
    ///
    /// # Errors
    /// [`ProMpError::ContextLengthMismatch`], [`ProMpError::NonFiniteInput`].
    pub fn condition_on_context(&self, context: &[f64]) -> Result<ProMp, ProMpError> {
        let (mean, cov) = self.conditional(context)?;
        let n_w = self.marginal.n_weights();
        let promp = ProMp::from_weight_distribution(
            self.marginal.params(),
            self.marginal.n_dims(),
            mean.rows(0, n_w).into_owned(),
            cov.view((0, 0), (n_w, n_w)).into_owned(),
        )?;
        Ok(with_report(promp, self.report.clone()))
    }

    /// Trajectory means and covariances at `phases` for a new context (the conditional ProMP's
    /// [`ProMp::trajectory`]).
    ///
    /// # Errors
    /// Those of [`ContextualProMp::condition_on_context`] and [`ProMp::trajectory`].
    pub fn predict(&self, context: &[f64], phases: &[f64]) -> Result<ProMpTrajectory, ProMpError> {
        self.condition_on_context(context)?.trajectory(phases)
    }

    /// Our extension: mean and variance of the duration `t_end − t0` given `context`, from the
    /// same joint Gaussian (only with [`ProMpParams::learn_duration`]). Absolute time of phase
    /// `s` is then `t0 + s · duration`.
    ///
    /// # Errors
    /// [`ProMpError::DurationNotLearned`], [`ProMpError::ContextLengthMismatch`],
    /// [`ProMpError::NonFiniteInput`].
    pub fn predict_duration(&self, context: &[f64]) -> Result<(f64, f64), ProMpError> {
        if !self.marginal.params().learn_duration {
            return Err(ProMpError::DurationNotLearned);
        }
        let (mean, cov) = self.conditional(context)?;
        let last = mean.len() - 1;
        Ok((mean[last], cov[(last, last)]))
    }

    fn conditional(&self, context: &[f64]) -> Result<(DVector<f64>, &DMatrix<f64>), ProMpError> {
        if context.len() != self.n_context {
            return Err(ProMpError::ContextLengthMismatch {
                expected: self.n_context,
                found: context.len(),
            });
        }
        if context.iter().any(|v| !v.is_finite()) {
            return Err(ProMpError::NonFiniteInput { what: "context" });
        }
        let nc = self.n_context;
        let n_out = self.joint_mean.len() - nc;
        let dc = DVector::from_column_slice(context) - self.joint_mean.rows(0, nc);
        let mean = self.joint_mean.rows(nc, n_out) + &self.gain * dc;
        Ok((mean, &self.conditional_cov))
    }

    /// The ProMP of all demonstrations regardless of context (the weights' marginal).
    pub fn marginal(&self) -> &ProMp {
        &self.marginal
    }

    /// Length of the context vector.
    pub fn n_context(&self) -> usize {
        self.n_context
    }

    /// Mean of the joint Gaussian over `[context, weights(, duration)]`.
    pub fn joint_mean(&self) -> &DVector<f64> {
        &self.joint_mean
    }

    /// Covariance of the joint Gaussian (ML estimate plus the regulariser on the diagonal).
    pub fn joint_cov(&self) -> &DMatrix<f64> {
        &self.joint_cov
    }

    /// What the fit did to the numbers (weight-fit and context-covariance jitter).
    pub fn report(&self) -> &ProMpReport {
        &self.report
    }
}

fn with_report(mut promp: ProMp, report: ProMpReport) -> ProMp {
    promp.set_report(report);
    promp
}
