//! Inverse kinematics of a serial chain: Levenberg–Marquardt damped least squares with joint
//! limits, a nullspace bias toward a preferred posture, and seeded random restarts.
//!
//! Step (one iteration): with task error `e` (position, and weighted rotation vector for pose
//! targets) and Jacobian `J`, `A = J Jᵀ + λ I`, `dq = Jᵀ A⁻¹ e + (I − Jᵀ A⁻¹ J) k (q_pref − q)`,
//! scaled to a maximum joint step and projected onto the limits; joints at a limit that the
//! step pushes outward are locked (their column zeroed) and the step recomputed. A step is
//! accepted only if the task error decreases (then `λ` shrinks), otherwise `λ` grows.

use nalgebra::{Isometry3, Matrix6, Matrix6xX, Vector3, Vector6};
use rand::{RngExt, SeedableRng};

use crate::chain::SerialChain;
use crate::error::{Result, YumiError};

/// What the tip should reach, in the chain's base frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum IkTarget {
    /// Tip position only (orientation free: 4 redundant dof on a 7-dof arm).
    Position(Vector3<f64>),
    /// Full tip pose.
    Pose(Isometry3<f64>),
}

impl IkTarget {
    /// The target position.
    pub fn position(&self) -> Vector3<f64> {
        match self {
            Self::Position(p) => *p,
            Self::Pose(t) => t.translation.vector,
        }
    }

    fn is_finite(&self) -> bool {
        match self {
            Self::Position(p) => p.iter().all(|x| x.is_finite()),
            Self::Pose(t) => {
                t.translation.vector.iter().all(|x| x.is_finite())
                    && t.rotation.coords.iter().all(|x| x.is_finite())
            }
        }
    }
}

/// IK parameters. Defaults are documented per field; start from `IkParams::default()` and set
/// fields (the struct is `#[non_exhaustive]`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub struct IkParams {
    /// Iteration cap per seed (default 100).
    pub max_iter: usize,
    /// Position tolerance, metres (default 1e-5: half the YuMi's 0.02 mm repeatability).
    pub position_tol_m: f64,
    /// Rotation tolerance, radians (default 1e-4).
    pub rotation_tol_rad: f64,
    /// Weight of rotation errors against position errors, metres per radian (default 0.1:
    /// one radian counts like 10 cm, about a forearm's lever).
    pub rotation_weight_m_per_rad: f64,
    /// Initial LM damping λ, m² (default 1e-4); adapted ×0.5 / ×10 on accept / reject.
    pub initial_damping: f64,
    /// Largest joint change per iteration, rad (default 0.3).
    pub max_step_rad: f64,
    /// Nullspace gain toward the preferred posture per iteration (default 0.1).
    pub nullspace_gain: f64,
    /// The nullspace bias is applied only while the task error exceeds this, metres
    /// (default 1e-3), and only in the first quarter of `max_iter`, so that it never fights
    /// the final Gauss–Newton polishing steps.
    pub nullspace_until_m: f64,
    /// Random restarts for cold solves after the first seed (default 30).
    pub n_restarts: usize,
    /// Seed of the restart generator (default 0).
    pub rng_seed: u64,
}

impl Default for IkParams {
    fn default() -> Self {
        Self {
            max_iter: 100,
            position_tol_m: 1e-5,
            rotation_tol_rad: 1e-4,
            rotation_weight_m_per_rad: 0.1,
            initial_damping: 1e-4,
            max_step_rad: 0.3,
            nullspace_gain: 0.1,
            nullspace_until_m: 1e-3,
            n_restarts: 30,
            rng_seed: 0,
        }
    }
}

impl IkParams {
    /// Checks that every parameter is finite and positive where it must be.
    ///
    /// # Errors
    /// [`YumiError::InvalidParam`] naming the first bad field.
    pub fn validate(&self) -> Result<()> {
        let pos = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(YumiError::InvalidParam {
                    name,
                    reason: format!("must be finite and > 0, got {v}"),
                })
            }
        };
        pos("position_tol_m", self.position_tol_m)?;
        pos("rotation_tol_rad", self.rotation_tol_rad)?;
        pos("rotation_weight_m_per_rad", self.rotation_weight_m_per_rad)?;
        pos("initial_damping", self.initial_damping)?;
        pos("max_step_rad", self.max_step_rad)?;
        if !(self.nullspace_gain.is_finite() && self.nullspace_gain >= 0.0) {
            return Err(YumiError::InvalidParam {
                name: "nullspace_gain",
                reason: format!("must be finite and >= 0, got {}", self.nullspace_gain),
            });
        }
        if self.max_iter == 0 {
            return Err(YumiError::InvalidParam {
                name: "max_iter",
                reason: "must be at least 1".to_owned(),
            });
        }
        Ok(())
    }
}

/// The result of an IK solve. `joints` are in the order of the API that produced it (ABB
/// axis order 1–7 for [`crate::Yumi`], chain order for [`SerialChain`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub struct IkSolution {
    /// Joint values, radians (metres for prismatic joints); always within the limits.
    pub joints: Vec<f64>,
    /// True if both residuals are within tolerance.
    pub converged: bool,
    /// Iterations used, over all seeds.
    pub iterations: usize,
    /// Seeds tried after the first (0 for a warm solve).
    pub restarts: usize,
    /// `|p_target − p|`, metres.
    pub position_error_m: f64,
    /// Angle of `R_target Rᵀ`, radians (0 for position-only targets).
    pub rotation_error_rad: f64,
}

impl IkSolution {
    /// `Ok(self)` if converged, else [`YumiError::IkNotConverged`] with the residuals.
    ///
    /// # Errors
    /// [`YumiError::IkNotConverged`].
    pub fn into_result(self) -> Result<Self> {
        if self.converged {
            Ok(self)
        } else {
            Err(YumiError::IkNotConverged {
                n_iter: self.iterations,
                position_err: self.position_error_m,
                rotation_err: self.rotation_error_rad,
            })
        }
    }
}

struct Residual {
    e: Vector6<f64>,
    pos: f64,
    rot: f64,
    norm: f64,
}

fn residual(target: &IkTarget, t: &Isometry3<f64>, w: f64) -> Residual {
    let mut e = Vector6::zeros();
    let dp = target.position() - t.translation.vector;
    e.fixed_rows_mut::<3>(0).copy_from(&dp);
    let mut rot = 0.0;
    if let IkTarget::Pose(tt) = target {
        let r = (tt.rotation * t.rotation.inverse()).scaled_axis();
        rot = r.norm();
        e.fixed_rows_mut::<3>(3).copy_from(&(r * w));
    }
    let pos = dp.norm();
    Residual {
        e,
        pos,
        rot,
        norm: e.norm(),
    }
}

/// Reusable buffers for repeated solves on one chain (the low-level, allocation-free path).
#[derive(Debug, Clone)]
pub struct IkWorkspace {
    jac0: Matrix6xX<f64>,
    jac: Matrix6xX<f64>,
    q: Vec<f64>,
    q_new: Vec<f64>,
    dq: Vec<f64>,
    z: Vec<f64>,
    locked: Vec<bool>,
}

impl IkWorkspace {
    /// Buffers for a chain with `n_dof` joints.
    pub fn new(n_dof: usize) -> Self {
        Self {
            jac0: Matrix6xX::zeros(n_dof),
            jac: Matrix6xX::zeros(n_dof),
            q: vec![0.0; n_dof],
            q_new: vec![0.0; n_dof],
            dq: vec![0.0; n_dof],
            z: vec![0.0; n_dof],
            locked: vec![false; n_dof],
        }
    }
}

impl SerialChain {
    pub(crate) fn validate_ik(
        &self,
        target: &IkTarget,
        seed: &[f64],
        preferred: Option<&[f64]>,
        params: &IkParams,
    ) -> Result<()> {
        params.validate()?;
        let n = self.n_dof();
        for (what, v) in [("IK seed", Some(seed)), ("preferred posture", preferred)] {
            let Some(v) = v else { continue };
            if v.len() != n {
                return Err(YumiError::LengthMismatch {
                    what: what.to_owned(),
                    expected: n,
                    got: v.len(),
                });
            }
            if !v.iter().all(|x| x.is_finite()) {
                return Err(YumiError::NonFinite {
                    what: what.to_owned(),
                });
            }
        }
        if !target.is_finite() {
            return Err(YumiError::NonFinite {
                what: "IK target".to_owned(),
            });
        }
        Ok(())
    }

    /// Solves IK from one seed (warm start). Returns the best iterate, converged or not;
    /// nothing is modified on failure (the chain is immutable, the seed is copied).
    ///
    /// # Errors
    /// Invalid parameters, a seed or preferred posture of the wrong length, or NaN inputs.
    pub fn ik(
        &self,
        target: &IkTarget,
        seed: &[f64],
        preferred: Option<&[f64]>,
        params: &IkParams,
    ) -> Result<IkSolution> {
        self.validate_ik(target, seed, preferred, params)?;
        let mut ws = IkWorkspace::new(self.n_dof());
        Ok(self.ik_with(target, seed, preferred, params, &mut ws))
    }

    /// Cold IK: the seed first, then up to `params.n_restarts` seeds drawn uniformly within
    /// the limits from `ChaCha8Rng::seed_from_u64(params.rng_seed)`; returns the first converged
    /// solution or, failing that, the one with the smallest residual.
    ///
    /// # Errors
    /// As [`SerialChain::ik`].
    pub fn ik_cold(
        &self,
        target: &IkTarget,
        seed: &[f64],
        preferred: Option<&[f64]>,
        params: &IkParams,
    ) -> Result<IkSolution> {
        self.validate_ik(target, seed, preferred, params)?;
        let mut ws = IkWorkspace::new(self.n_dof());
        Ok(self.ik_cold_with(target, seed, preferred, params, &mut ws))
    }

    pub(crate) fn ik_cold_with(
        &self,
        target: &IkTarget,
        seed: &[f64],
        preferred: Option<&[f64]>,
        params: &IkParams,
        ws: &mut IkWorkspace,
    ) -> IkSolution {
        let mut best = self.ik_with(target, seed, preferred, params, ws);
        if best.converged {
            return best;
        }
        let mut rng = chacha20::ChaCha8Rng::seed_from_u64(params.rng_seed);
        let mut s = vec![0.0; self.n_dof()];
        let mut iterations = best.iterations;
        for r in 1..=params.n_restarts {
            for (i, si) in s.iter_mut().enumerate() {
                let (lo, hi) = (
                    self.lower()[i].max(-std::f64::consts::PI),
                    self.upper()[i].min(std::f64::consts::PI),
                );
                *si = if lo < hi {
                    rng.random_range(lo..hi)
                } else {
                    lo
                };
            }
            let sol = self.ik_with(target, &s, preferred, params, ws);
            iterations += sol.iterations;
            let better = sol.converged
                || sol.position_error_m + params.rotation_weight_m_per_rad * sol.rotation_error_rad
                    < best.position_error_m
                        + params.rotation_weight_m_per_rad * best.rotation_error_rad;
            if better {
                best = IkSolution { restarts: r, ..sol };
            }
            if best.converged {
                break;
            }
        }
        best.iterations = iterations;
        best
    }

    /// One-seed solve with caller-provided buffers; inputs must be validated.
    pub(crate) fn ik_with(
        &self,
        target: &IkTarget,
        seed: &[f64],
        preferred: Option<&[f64]>,
        params: &IkParams,
        ws: &mut IkWorkspace,
    ) -> IkSolution {
        let (lo, hi) = (self.lower(), self.upper());
        let w = params.rotation_weight_m_per_rad;
        let is_pose = matches!(target, IkTarget::Pose(_));
        for (qi, (s, (l, h))) in ws.q.iter_mut().zip(seed.iter().zip(lo.iter().zip(hi))) {
            *qi = s.clamp(*l, *h);
        }
        let mut lambda = params.initial_damping;
        let t = self.fk_jacobian(&ws.q, &mut ws.jac0);
        let mut res = residual(target, &t, w);
        let mut rejects = 0usize;
        let mut iterations = 0usize;
        let done = |r: &Residual| {
            r.pos <= params.position_tol_m && (!is_pose || r.rot <= params.rotation_tol_rad)
        };
        while !done(&res) && iterations < params.max_iter {
            iterations += 1;
            let use_null = rejects == 0
                && res.norm > params.nullspace_until_m
                && params.nullspace_gain > 0.0
                && 4 * iterations <= params.max_iter;
            let pref = preferred.filter(|_| use_null);
            let stepped = self.lm_step(ws, &res.e, lambda, is_pose, pref, params);
            if stepped {
                for (qn, (q, (dq, (l, h)))) in ws
                    .q_new
                    .iter_mut()
                    .zip(ws.q.iter().zip(ws.dq.iter().zip(lo.iter().zip(hi))))
                {
                    *qn = (q + dq).clamp(*l, *h);
                }
                let r_new = residual(target, &self.fk(&ws.q_new), w);
                if r_new.norm < res.norm {
                    std::mem::swap(&mut ws.q, &mut ws.q_new);
                    self.fk_jacobian(&ws.q, &mut ws.jac0);
                    res = r_new;
                    lambda = (lambda * 0.5).max(1e-12);
                    rejects = 0;
                    continue;
                }
            }
            lambda *= 10.0;
            rejects += 1;
            if lambda > 1e6 {
                break;
            }
        }
        IkSolution {
            joints: ws.q.clone(),
            converged: done(&res),
            iterations,
            restarts: 0,
            position_error_m: res.pos,
            rotation_error_rad: res.rot,
        }
    }

    /// One damped least-squares step into `ws.dq` from the Jacobian `ws.jac0` at `ws.q`:
    /// `dq = Jᵀ A⁻¹ e + (z − Jᵀ A⁻¹ J z)` with `A = J Jᵀ + λ I` and `z = k (q_pref − q)`,
    /// scaled to `max_step_rad`; joints at a limit that the step pushes outward are locked
    /// (column zeroed) and the step recomputed, at most three times. False if `A` is not SPD.
    fn lm_step(
        &self,
        ws: &mut IkWorkspace,
        e: &Vector6<f64>,
        lambda: f64,
        is_pose: bool,
        pref: Option<&[f64]>,
        params: &IkParams,
    ) -> bool {
        let (lo, hi) = (self.lower(), self.upper());
        ws.jac.copy_from(&ws.jac0);
        if is_pose {
            ws.jac
                .fixed_rows_mut::<3>(3)
                .scale_mut(params.rotation_weight_m_per_rad);
        } else {
            ws.jac.fixed_rows_mut::<3>(3).fill(0.0);
        }
        ws.locked.iter_mut().for_each(|l| *l = false);
        for _pass in 0..3 {
            for (i, &l) in ws.locked.iter().enumerate() {
                if l {
                    ws.jac.column_mut(i).fill(0.0);
                }
            }
            let mut a = Matrix6::<f64>::identity() * lambda;
            for col in ws.jac.column_iter() {
                for r in 0..6 {
                    for k in 0..=r {
                        a[(r, k)] += col[r] * col[k];
                    }
                }
            }
            for r in 0..6 {
                for k in 0..r {
                    a[(k, r)] = a[(r, k)];
                }
            }
            let Some(chol) = nalgebra::Cholesky::new(a) else {
                return false;
            };
            let y = chol.solve(e);
            for (d, col) in ws.dq.iter_mut().zip(ws.jac.column_iter()) {
                *d = col.dot(&y);
            }
            if let Some(pref) = pref {
                let mut jz = Vector6::zeros();
                for (i, col) in ws.jac.column_iter().enumerate() {
                    ws.z[i] = if ws.locked[i] {
                        0.0
                    } else {
                        params.nullspace_gain * (pref[i] - ws.q[i])
                    };
                    jz += col * ws.z[i];
                }
                let v = chol.solve(&jz);
                for (i, col) in ws.jac.column_iter().enumerate() {
                    if !ws.locked[i] {
                        ws.dq[i] += ws.z[i] - col.dot(&v);
                    }
                }
            }
            let max = ws.dq.iter().fold(0.0f64, |m, d| m.max(d.abs()));
            if max > params.max_step_rad {
                let s = params.max_step_rad / max;
                ws.dq.iter_mut().for_each(|d| *d *= s);
            }
            let mut newly_locked = false;
            for (i, lk) in ws.locked.iter_mut().enumerate() {
                let v = ws.q[i] + ws.dq[i];
                let out = (v < lo[i] && ws.q[i] <= lo[i] + 1e-12)
                    || (v > hi[i] && ws.q[i] >= hi[i] - 1e-12);
                if !*lk && out {
                    *lk = true;
                    newly_locked = true;
                }
            }
            if !newly_locked {
                break;
            }
        }
        true
    }
}
