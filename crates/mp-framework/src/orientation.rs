//! The tool's orientation in the framework (issue 21): demonstrations that record a unit
//! quaternion per sample are encoded as three extra output coordinates, the tangent vector
//! `ω = log_{q_ref}(r)` of the orientation `r` in the library's orientation frame at one
//! library-wide reference `q_ref` (mp-gmm's body-frame maps, [`mp_gmm::manifold`]).
//!
//! Everything the framework does to outputs then applies to orientation: the mixtures hold its
//! tangent-space means and covariances, Θ stores them (the last component's as the
//! demonstrations' end orientation, exactly as the end point), every Θ entry has its GP, the
//! committee fuses them by the chosen rule in the common tangent space at `q_ref`, and a
//! prediction decodes `ω` with the exponential map and its tangent covariance as the band.
//!
//! With a task frame that has a yaw, every orientation is written twice, in the base frame and
//! relative to the task frame (`r = q_yaw(ψ)⁻¹ ⊗ q`, the tool turning with the part), and a
//! prediction multiplies the two views' Gaussians on S³ (TP-GMM's product of frames, per time
//! step): each view's Gaussian carries, besides its own covariance, how much the library's
//! demonstrations disagree in that view at that phase (`OrientationCodec::profile`, a sample
//! covariance shrunk towards isotropy by Ledoit & Wolf's rule), so the view in which they agree
//! decides. The orientation's Θ entries take their own trend ridge,
//! chosen on their means ([`crate::LibraryTrend::refit_group`]).
//!
//! The approximation: fusing in one tangent space is exact for the means only when the
//! experts agree; the error grows with the spread of the orientations around `q_ref` (about
//! `θ³/12` for a spread `θ` in radians, and it vanishes for rotations about one axis through
//! `q_ref`). [`fuse_on_manifold`] is the iterative alternative it is measured against.
//! Left out: frames other than the base and the task frame for orientations, orientations
//! without positions, and a tangent space that moves with time.

use mp_gmm::manifold::{GaussNewton, Quat, RdS3Samples, exp_map, log_map, weighted_mean};
use nalgebra::{DMatrix, Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{FrameworkError, Result};

/// Tangent coordinates of one view of an orientation.
pub const ORIENTATION_DIMS: usize = 3;

/// What the coordinator needs of one demonstration's orientation to fit the codec
/// ([`OrientationCodec::fit`]): its mean orientation, its end orientation (base frame) and
/// the yaw of its task frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrientationPoints {
    /// The Fréchet mean of the demonstration's orientations, `[w, x, y, z]`.
    pub mean: [f64; 4],
    /// The last sample's orientation.
    pub end: [f64; 4],
    /// The yaw of the demonstration's task frame (0 without one), radians.
    pub yaw: f64,
    /// Its orientations at [`PROFILE_BINS`] equally spaced phases (the sample nearest in time).
    pub profile: Vec<[f64; 4]>,
}

/// Phases at which [`OrientationPoints::profile`] samples a demonstration.
pub const PROFILE_BINS: usize = 21;

impl OrientationPoints {
    /// The points of one demonstration's (unit, sign-continuous) orientations.
    ///
    /// # Errors
    /// [`FrameworkError::Orientation`] for no orientations or a mean that does not converge.
    pub fn of(
        quats: &[Quat],
        times: &[f64],
        yaw: f64,
        dataset: usize,
        demo: usize,
    ) -> Result<Self> {
        let end = quats.last().ok_or_else(|| FrameworkError::Orientation {
            dataset,
            demo,
            reason: "no orientation samples".into(),
        })?;
        let mean = karcher_mean(quats).map_err(|reason| FrameworkError::Orientation {
            dataset,
            demo,
            reason,
        })?;
        let (t0, t1) = (times[0], times[times.len() - 1]);
        let profile = (0..PROFILE_BINS)
            .map(|b| {
                let t = t0 + (t1 - t0) * b as f64 / (PROFILE_BINS - 1) as f64;
                let i = times
                    .iter()
                    .enumerate()
                    .min_by(|a, b| (a.1 - t).abs().total_cmp(&(b.1 - t).abs()))
                    .map_or(0, |(i, _)| i);
                quats[i].as_array()
            })
            .collect();
        Ok(Self {
            mean: mean.as_array(),
            end: end.as_array(),
            yaw,
            profile,
        })
    }
}

/// The library's orientation encoding: the views orientations are written in and the
/// reference of each view's tangent space.
///
/// Every orientation is written in the base frame, and — when the library's task frame has a
/// yaw — also relative to the task frame (`r = q_yaw(ψ)⁻¹ ⊗ q`): two views of one rotation, as
/// TP-GMM writes every point in each frame. Each view is learned, fused and retrieved as any
/// output; a prediction multiplies the two views' Gaussians on S³ ([`fuse_on_manifold`]), so
/// that the view in which the demonstrations agree — the base at a common start, the task
/// frame where the tool arrives turned to the part — decides, step by step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrientationCodec {
    /// The base view's reference `[w, x, y, z]`: the Fréchet mean of the demonstrations' mean
    /// orientations.
    pub reference: [f64; 4],
    /// The task view's reference (the same in the task frame), if the task frame has a yaw.
    pub task_reference: Option<[f64; 4]>,
    /// Spread (mean squared angle, rad²) of the demonstrations' end orientations around their
    /// mean: in the base view, and in the task view (`None` without one).
    pub spread: (f64, Option<f64>),
    /// Per view, per phase bin ([`PROFILE_BINS`]): the covariance (3 × 3, row-major, rad²) of
    /// the demonstrations' orientations around their mean in that view — how much the library
    /// disagrees there —, shrunk towards isotropy by Ledoit & Wolf's rule. Added to each view's
    /// covariance before the views are multiplied, as TP-GMM's components carry the spread over
    /// all demonstrations in each frame.
    pub profile: Vec<Vec<[f64; 9]>>,
}

impl OrientationCodec {
    /// Fits the codec on every demonstration's [`OrientationPoints`]; `has_yaw`: the library's
    /// task frame has an orientation (only then is there a task view).
    ///
    /// # Errors
    /// [`FrameworkError::Orientation`] for no points or means that do not converge (orientations
    /// spread over more than a quarter turn from each other have no unique mean on S³).
    pub fn fit(points: &[OrientationPoints], has_yaw: bool) -> Result<Self> {
        let err = |reason: String| FrameworkError::Orientation {
            dataset: 0,
            demo: 0,
            reason,
        };
        if points.is_empty() {
            return Err(err("no demonstration has orientations".into()));
        }
        let quat = |q: [f64; 4]| Quat::try_new(q).map_err(|e| err(e.to_string()));
        let in_view = |q: [f64; 4], yaw: f64, task: bool| -> Result<Quat> {
            let q = quat(q)?;
            Ok(if task { yaw_quat(yaw).conj() * q } else { q })
        };
        let view = |task: bool| -> Result<(Quat, f64)> {
            let ends: Vec<Quat> = points
                .iter()
                .map(|p| in_view(p.end, p.yaw, task))
                .collect::<Result<_>>()?;
            let mean = karcher_mean(&ends).map_err(err)?;
            let spread =
                ends.iter().map(|e| mean.angle_to(e).powi(2)).sum::<f64>() / ends.len() as f64;
            let means: Vec<Quat> = points
                .iter()
                .map(|p| in_view(p.mean, p.yaw, task))
                .collect::<Result<_>>()?;
            Ok((karcher_mean(&means).map_err(err)?, spread))
        };
        let profile_of = |task: bool| -> Result<Vec<[f64; 9]>> {
            (0..PROFILE_BINS)
                .map(|b| {
                    let qs: Vec<Quat> = points
                        .iter()
                        .map(|p| {
                            let q = p.profile.get(b).copied().ok_or_else(|| {
                                err(format!("a profile of {} phases", p.profile.len()))
                            })?;
                            in_view(q, p.yaw, task)
                        })
                        .collect::<Result<_>>()?;
                    let m = karcher_mean(&qs).map_err(err)?;
                    let us: Vec<Vector3<f64>> = qs.iter().map(|q| log_map(&m, q)).collect();
                    let c = ledoit_wolf(&us);
                    let mut out = [0.0; 9];
                    for i in 0..3 {
                        for j in 0..3 {
                            out[3 * i + j] = c[(i, j)];
                        }
                    }
                    Ok(out)
                })
                .collect()
        };
        let (reference, base_spread) = view(false)?;
        let task = if has_yaw { Some(view(true)?) } else { None };
        let mut profile = vec![profile_of(false)?];
        if has_yaw {
            profile.push(profile_of(true)?);
        }
        Ok(Self {
            reference: reference.as_array(),
            task_reference: task.map(|t| t.0.as_array()),
            spread: (base_spread, task.map(|t| t.1)),
            profile,
        })
    }

    /// Tangent columns per sample: 3 per view.
    pub fn n_dims(&self) -> usize {
        ORIENTATION_DIMS * if self.task_reference.is_some() { 2 } else { 1 }
    }

    /// Checks the stored values (a model file edited by hand).
    ///
    /// # Errors
    /// [`FrameworkError::Inconsistent`].
    pub fn check(&self) -> Result<()> {
        let finite = |v: f64| v.is_finite() && v >= 0.0;
        if Quat::try_new(self.reference).is_err()
            || self
                .task_reference
                .is_some_and(|q| Quat::try_new(q).is_err())
            || !finite(self.spread.0)
            || !self.spread.1.is_none_or(finite)
            || self.task_reference.is_some() != self.spread.1.is_some()
            || self.profile.len() != self.n_dims() / ORIENTATION_DIMS
            || self
                .profile
                .iter()
                .any(|p| p.len() != PROFILE_BINS || p.iter().flatten().any(|v| !v.is_finite()))
        {
            return Err(FrameworkError::Inconsistent {
                reason: format!("orientation codec {self:?}"),
            });
        }
        Ok(())
    }

    /// The views: (reference, whether relative to the task frame).
    fn views(&self) -> Vec<(Quat, bool)> {
        let q = |a: [f64; 4]| Quat::try_new(a).expect("checked on fit and decode");
        let mut v = vec![(q(self.reference), false)];
        if let Some(t) = self.task_reference {
            v.push((q(t), true));
        }
        v
    }

    /// View `v`'s library spread at `phase` (clamped to [0, 1]), linear between the bins.
    fn profile_at(&self, v: usize, phase: f64) -> Matrix3<f64> {
        let Some(p) = self.profile.get(v) else {
            return Matrix3::zeros();
        };
        let x = phase.clamp(0.0, 1.0) * (PROFILE_BINS - 1) as f64;
        let i = (x.floor() as usize).min(PROFILE_BINS - 2);
        let f = x - i as f64;
        Matrix3::from_fn(|r, c| (1.0 - f) * p[i][3 * r + c] + f * p[i + 1][3 * r + c])
    }

    /// The tangent coordinates (`n × n_dims`) of a demonstration's orientations, its task
    /// frame's yaw `yaw`.
    pub fn encode(&self, quats: &[Quat], yaw: f64) -> DMatrix<f64> {
        let views = self.views();
        let mut out = DMatrix::zeros(quats.len(), self.n_dims());
        for (v, (r, task)) in views.iter().enumerate() {
            let inv = if *task {
                yaw_quat(yaw).conj()
            } else {
                yaw_quat(0.0)
            };
            for (i, q) in quats.iter().enumerate() {
                let w = log_map(r, &(inv * *q));
                for j in 0..ORIENTATION_DIMS {
                    out[(i, v * ORIENTATION_DIMS + j)] = w[j];
                }
            }
        }
        out
    }

    /// The orientation (base frame) and its tangent covariance at it, from tangent coordinates
    /// `omega` (`n_dims`) and their covariance `cov` (`n_dims × n_dims`), for a task frame of
    /// yaw `yaw`: each view's Gaussian mapped to S³ (covariance transported from its reference
    /// to its mean), the views multiplied on the manifold (their cross-covariance left out, as
    /// TP-GMM's product of frames does).
    ///
    /// # Errors
    /// [`FrameworkError::Orientation`] for a singular view covariance.
    pub fn decode(
        &self,
        omega: &[f64],
        cov: &DMatrix<f64>,
        yaw: f64,
        phase: f64,
    ) -> Result<(Quat, Matrix3<f64>)> {
        let views = self.views();
        let mut means = Vec::with_capacity(views.len());
        let mut covs = Vec::with_capacity(views.len());
        for (v, (r, task)) in views.iter().enumerate() {
            let o = v * ORIENTATION_DIMS;
            let u = Vector3::new(omega[o], omega[o + 1], omega[o + 2]);
            let local = exp_map(r, &u);
            let frame = if *task { yaw_quat(yaw) } else { yaw_quat(0.0) };
            let a = mp_gmm::manifold::transport(r, &local);
            let s = Matrix3::from_fn(|i, j| cov[(o + i, o + j)]);
            means.push(frame * local);
            covs.push(a * s * a.transpose());
        }
        if means.len() == 1 {
            return Ok((means[0], covs[0]));
        }
        for (v, c) in covs.iter_mut().enumerate() {
            *c += self.profile_at(v, phase);
        }
        let w = vec![1.0; means.len()];
        let (q, c, _) = fuse_on_manifold(&means, &covs, &w)?;
        Ok((q, c))
    }
}

/// The covariance of the tangent vectors `us` (taken at their mean, so not centred again),
/// shrunk towards `tr/3 · I` with Ledoit & Wolf's (2004) estimate of the optimal intensity
/// `ρ = min(b², δ²) / δ²`: `δ² = ‖S − (tr S/3) I‖²_F` how anisotropic the sample covariance `S`
/// is, `b² = Σ_k ‖u_k u_kᵀ − S‖²_F / N²` how noisy it is as an estimate. The trace is kept.
///
/// Why: a view's covariance decides, direction by direction, how much it weighs in the
/// product of the two views ([`OrientationCodec::decode`]), and a 3 × 3 covariance from the
/// 20–50 demonstrations of a library has small eigenvalues that are mostly its own noise. With
/// the sample covariance the product leant on them: on the nutplates (near-isotropic recording
/// noise) each view alone beat the product, and contextual ProMP beat the default at 7 of 10
/// seeds. Shrunk, a spread that is truly anisotropic (a tool tilting about one axis) keeps its
/// shape and a near-isotropic one becomes isotropic (docs/results.md, issue 21, sixth round).
fn ledoit_wolf(us: &[Vector3<f64>]) -> Matrix3<f64> {
    let n = us.len() as f64;
    let mut s = Matrix3::zeros();
    for u in us {
        s += u * u.transpose();
    }
    s /= n;
    let target = Matrix3::identity() * (s.trace() / 3.0);
    let delta = (s - target).norm_squared();
    if delta <= 0.0 || !delta.is_finite() {
        return s;
    }
    let b = us
        .iter()
        .map(|u| (u * u.transpose() - s).norm_squared())
        .sum::<f64>()
        / (n * n);
    let rho = b.min(delta) / delta;
    target * rho + s * (1.0 - rho)
}

/// A predicted orientation per time step, with its tangent-space covariance (at the predicted
/// orientation, in its body frame: the reference's tangent covariance, transported).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct OrientationTrajectory {
    /// Unit quaternions `[w, x, y, z]` (base frame), one per step.
    pub quats: Vec<[f64; 4]>,
    /// Tangent covariance (rad², 3 × 3) per step.
    pub cov: Vec<Matrix3<f64>>,
}

impl OrientationTrajectory {
    /// Angular standard deviation per step, `√tr(Σ)` (rad): the RMS rotation angle of the
    /// band (the tangent vector is half the rotation vector in mp-gmm's maps, hence the 2).
    pub fn angle_std(&self) -> Vec<f64> {
        self.cov
            .iter()
            .map(|c| 2.0 * c.trace().max(0.0).sqrt())
            .collect()
    }
}

/// The rotation by `yaw` about the vertical `z`.
pub fn yaw_quat(yaw: f64) -> Quat {
    let (s, c) = (0.5 * yaw).sin_cos();
    Quat::try_new([c, 0.0, 0.0, s]).expect("unit by construction")
}

/// The Fréchet mean of unit quaternions (Gauss–Newton from the first).
fn karcher_mean(quats: &[Quat]) -> std::result::Result<Quat, String> {
    let samples = RdS3Samples::from_quats(&DMatrix::zeros(quats.len(), 0), quats.to_vec())
        .map_err(|e| e.to_string())?;
    let w = vec![1.0; quats.len()];
    let est = weighted_mean(&samples, &w, None, &GaussNewton::new(100, 1e-12))
        .map_err(|e| format!("mean orientation: {e}"))?;
    Ok(est.mean.quat)
}

/// The product of Gaussians on S³ (BCM-style precision weighting with `weights`), iterated on
/// the manifold: at the current base every expert's mean orientation is written in the base's
/// tangent space, its covariance parallel-transported there, the precision-weighted mean taken,
/// and the base moved by the exponential map until the step is below 1e-12 (at most 50
/// iterations). `means`: orientations; `covs`: their tangent covariances at their own means.
/// Returns the fused orientation, its covariance and the iterations used.
///
/// # Errors
/// [`FrameworkError::Orientation`] for no experts, mismatched lengths, a singular precision
/// or no convergence.
pub fn fuse_on_manifold(
    means: &[Quat],
    covs: &[Matrix3<f64>],
    weights: &[f64],
) -> Result<(Quat, Matrix3<f64>, usize)> {
    let err = |reason: String| FrameworkError::Orientation {
        dataset: 0,
        demo: 0,
        reason,
    };
    if means.is_empty() || means.len() != covs.len() || means.len() != weights.len() {
        return Err(err(format!(
            "{} means, {} covariances and {} weights",
            means.len(),
            covs.len(),
            weights.len()
        )));
    }
    let mut base = means[0];
    for it in 1..=50 {
        let mut prec = Matrix3::zeros();
        let mut info = Vector3::zeros();
        for ((m, c), &w) in means.iter().zip(covs).zip(weights) {
            let a = mp_gmm::manifold::transport(m, &base);
            let s = a * c * a.transpose();
            let p = s
                .try_inverse()
                .ok_or_else(|| err("singular covariance".into()))?;
            prec += w * p;
            info += w * p * log_map(&base, m);
        }
        let cov = prec
            .try_inverse()
            .ok_or_else(|| err("singular fused precision".into()))?;
        let step = cov * info;
        base = exp_map(&base, &step);
        if step.norm() < 1e-12 {
            return Ok((base, cov, it));
        }
    }
    Err(err(
        "the product on S³ did not converge in 50 iterations".into()
    ))
}

#[cfg(test)]
mod tests;

/// `dataset` with its orientations written as tangent columns after the positions (samples
/// `[t, x…, ω]`) and its explicit frames extended by the identity on them (the orientation is
/// already in its frame): what the framework fits once a library has an
/// [`OrientationCodec`]. `index`: the dataset's index in the library, for errors.
pub(crate) fn augment_dataset(
    codec: &OrientationCodec,
    map: Option<&crate::TaskFrameMap>,
    dataset: &crate::Dataset,
    index: usize,
) -> Result<crate::Dataset> {
    let demos = dataset
        .demos
        .iter()
        .enumerate()
        .map(|(j, d)| {
            let quats = d
                .orientation
                .as_deref()
                .ok_or_else(|| FrameworkError::Orientation {
                    dataset: index,
                    demo: j,
                    reason: "has no orientations where the library has them".into(),
                })?;
            let quats = crate::data::unit_orientations(quats, d.samples.nrows(), index, j)?;
            let yaw = match map {
                Some(m) => m.yaw(&d.task)?,
                None => 0.0,
            };
            let omega = codec.encode(&quats, yaw);
            let (n, c) = d.samples.shape();
            let extra = codec.n_dims();
            let mut samples = DMatrix::zeros(n, c + extra);
            samples.columns_mut(0, c).copy_from(&d.samples);
            samples.columns_mut(c, extra).copy_from(&omega);
            let frames = d.frames.iter().map(|f| pad_frame(f, extra)).collect();
            let mut out = crate::Demonstration::with_frames(samples, d.task.clone(), frames);
            out.orientation = Some(quats.iter().map(Quat::as_array).collect());
            Ok(out)
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(crate::Dataset::new(demos))
}

/// A frame of the positions extended by the identity on the orientation's tangent columns.
fn pad_frame(f: &crate::Frame, extra: usize) -> crate::Frame {
    let n = f.dim();
    let mut rotation = DMatrix::identity(n + extra, n + extra);
    rotation.view_mut((0, 0), (n, n)).copy_from(&f.rotation);
    let mut origin = f.origin.clone();
    origin.extend(std::iter::repeat_n(0.0, extra));
    crate::Frame::new(rotation, origin)
}

/// The library's orientation points of `datasets` (empty if they have no orientations);
/// `first`: the index of `datasets[0]` in the library.
pub(crate) fn points_of(
    datasets: &[crate::Dataset],
    map: Option<&crate::TaskFrameMap>,
    first: usize,
) -> Result<Vec<OrientationPoints>> {
    let mut out = Vec::new();
    for (i, set) in datasets.iter().enumerate() {
        for (j, d) in set.demos.iter().enumerate() {
            let Some(q) = &d.orientation else { continue };
            let quats = crate::data::unit_orientations(q, d.samples.nrows(), first + i, j)?;
            let yaw = match map {
                Some(m) => m.yaw(&d.task)?,
                None => 0.0,
            };
            let times: Vec<f64> = d.samples.column(0).iter().copied().collect();
            out.push(OrientationPoints::of(&quats, &times, yaw, first + i, j)?);
        }
    }
    Ok(out)
}
