//! [`ContextualPoseProMp`]: a contextual ProMP over positions and unit quaternions.
//!
//! movement_primitives' recipe for orientations (GitHub issue 21, item 4; its Kuka examples in
//! `examples/external_dependencies/` treat a pose as `[x, y, z, qw, qx, qy, qz]` after
//! pytransform3d's `batch_rotations.smooth_quaternion_trajectory`): each demonstration's
//! quaternions `[w, x, y, z]` are made sign-continuous along time (q and −q are the same
//! rotation: q_i is flipped when `q_i · q_{i−1} < 0`), appended to the positions as four more
//! output dimensions with RBF weights of their own (`d` positions give `d + 4` outputs), and
//! the contextual Gaussian over `[context, weights(, duration)]` is fitted and conditioned
//! exactly as [`ContextualProMp`] does for positions. Each predicted quaternion is then
//! normalised to unit length. Where pytransform3d starts every trajectory with a positive `x`
//! component, [`align_quaternion_signs`] aligns every demonstration's first quaternion with the
//! first demonstration's, so that the weights of the quaternion dimensions are comparable
//! across demonstrations even when their starts straddle `x = 0`.
//!
//! What it leaves out: this is a Euclidean approximation on the quaternion components, not a
//! Riemannian model (no log/exp maps, no tangent-space Gaussian, no transport; a covariance of
//! the four components is not a covariance of rotations). It is good when the demonstrations'
//! orientations at each phase lie within a small cap of S³; where they disagree by much, the
//! mean of the components shrinks towards 0 (its norm is returned in
//! [`PosePrediction::quaternion_norms`]) and at q against −q (same rotation, reached by turns
//! that differ by 360°) it names no rotation ([`ProMpError::DegenerateQuaternion`]). No via
//! points on orientations beyond what [`ContextualPoseProMp::contextual`] offers on the raw
//! components; no angular velocities.
//!
//! Position outputs: each output dimension's weights are fitted on their own, the conditional
//! mean of the position weights reads only their rows of the joint Gaussian, and every entry of
//! those rows is computed by dot products that do not depend on the number of outputs — so the
//! positions, their covariances and the duration are bit-identical to those of a
//! [`ContextualProMp`] fitted on the positions alone.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::{ContextualProMp, ProMpError, ProMpParams, ProMpTrajectory};

/// Largest accepted `|‖q‖ − 1|` of an input quaternion; inputs within it are renormalised.
pub const UNIT_QUATERNION_TOLERANCE: f64 = 1e-3;

/// Smallest norm of a predicted (unnormalised) quaternion that is normalised; below it the
/// direction is lost in rounding and [`ProMpError::DegenerateQuaternion`] is returned.
pub const MIN_PREDICTED_QUATERNION_NORM: f64 = 1e-6;

type Quat = [f64; 4];

fn dot(a: &Quat, b: &Quat) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
}

fn negate(q: &mut Quat) {
    for c in q.iter_mut() {
        *c = -*c;
    }
}

fn norm(q: &Quat) -> f64 {
    dot(q, q).sqrt()
}

fn normalise(q: &Quat, n: f64) -> Quat {
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// Flips `q` to the canonical hemisphere: its first nonzero component is positive.
fn canonical(q: &mut Quat) {
    if q.iter().find(|c| **c != 0.0).is_some_and(|c| *c < 0.0) {
        negate(q);
    }
}

/// Checks one demonstration's quaternions (`n × 4`, finite, unit within
/// [`UNIT_QUATERNION_TOLERANCE`]) and returns them renormalised.
fn checked_unit_rows(demo_idx: usize, q: &DMatrix<f64>) -> Result<Vec<Quat>, ProMpError> {
    let (n_rows, n_cols) = q.shape();
    if n_rows == 0 || n_cols != 4 {
        return Err(ProMpError::QuaternionShape {
            demo_idx,
            expected_rows: n_rows.max(1),
            n_rows,
            n_cols,
        });
    }
    (0..n_rows)
        .map(|row| {
            let r = [q[(row, 0)], q[(row, 1)], q[(row, 2)], q[(row, 3)]];
            if let Some(component) = r.iter().position(|c| !c.is_finite()) {
                return Err(ProMpError::NonFiniteQuaternion {
                    demo_idx,
                    row,
                    component,
                });
            }
            let n = norm(&r);
            if (n - 1.0).abs() > UNIT_QUATERNION_TOLERANCE {
                return Err(ProMpError::NonUnitQuaternion {
                    demo_idx,
                    row,
                    norm: n,
                });
            }
            Ok(normalise(&r, n))
        })
        .collect()
}

/// Chooses signs for every demonstration's quaternions (`n_samples × 4`, rows `[w, x, y, z]`),
/// as [`ContextualPoseProMp::fit`] does before fitting:
///
/// 1. each quaternion is checked (finite, `|‖q‖ − 1| ≤` [`UNIT_QUATERNION_TOLERANCE`]) and
///    renormalised;
/// 2. the first quaternion of the first demonstration is put in the canonical hemisphere (its
///    first nonzero component positive), so the result does not depend on its input sign;
/// 3. the first quaternion of every other demonstration is flipped if its dot product with that
///    reference is negative (so all demonstrations start in the same hemisphere and the
///    weights of the quaternion dimensions are comparable across demonstrations);
/// 4. along each demonstration q_i is flipped when `q_i · q_{i−1} < 0` (q_{i−1} already
///    chosen), pytransform3d's `smooth_quaternion_trajectory`.
///
/// Every step only negates whole quaternions, so the rotations are unchanged, and the output
/// is the same whatever signs the input quaternions had (unless some dot product is exactly 0,
/// a 180° step, where the choice is arbitrary). Step 3 aligns only the starts: demonstrations
/// that later turn by very different amounts (one by 360° more than another) can still end in
/// opposite hemispheres, which no choice of signs repairs.
///
/// # Errors
/// [`ProMpError::QuaternionShape`] (not `n × 4` with `n ≥ 1`),
/// [`ProMpError::NonFiniteQuaternion`], [`ProMpError::NonUnitQuaternion`], each naming the
/// demonstration and row.
pub fn align_quaternion_signs(
    quaternions: &[DMatrix<f64>],
) -> Result<Vec<DMatrix<f64>>, ProMpError> {
    let mut reference: Option<Quat> = None;
    quaternions
        .iter()
        .enumerate()
        .map(|(demo_idx, q)| {
            let mut rows = checked_unit_rows(demo_idx, q)?;
            match reference {
                None => {
                    canonical(&mut rows[0]);
                    reference = Some(rows[0]);
                }
                Some(r) if dot(&rows[0], &r) < 0.0 => negate(&mut rows[0]),
                Some(_) => {}
            }
            for i in 1..rows.len() {
                if dot(&rows[i], &rows[i - 1]) < 0.0 {
                    negate(&mut rows[i]);
                }
            }
            Ok(DMatrix::from_fn(rows.len(), 4, |r, c| rows[r][c]))
        })
        .collect()
}

/// What [`ContextualPoseProMp::predict`] returns for one context.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub struct PosePrediction {
    /// The phases queried.
    pub phases: Vec<f64>,
    /// Mean position (length `n_pos_dims`) per phase.
    pub positions: Vec<DVector<f64>>,
    /// Unit quaternion `[w, x, y, z]` per phase: the conditional mean of the four components,
    /// normalised.
    pub quaternions: Vec<[f64; 4]>,
    /// Norm of each conditional mean quaternion before normalisation (1 where the
    /// demonstrations agree; smaller where they spread).
    pub quaternion_norms: Vec<f64>,
    /// The raw trajectory of all `n_pos_dims + 4` outputs (positions, then unnormalised
    /// `w, x, y, z`): means and covariances per phase, as [`ContextualProMp::predict`].
    pub trajectory: ProMpTrajectory,
    /// Mean and variance of the duration `t_end − t0` given the context when fitted with
    /// [`ProMpParams::learn_duration`] (as [`ContextualProMp::predict_duration`]), else `None`.
    pub duration: Option<(f64, f64)>,
}

/// A contextual ProMP over positions and orientations (unit quaternions), movement_primitives'
/// recipe: sign-aligned quaternions ([`align_quaternion_signs`]) as four more outputs with
/// their own RBF weights, the joint Gaussian over `[context, weights(, duration)]` fitted and
/// conditioned as [`ContextualProMp`], each predicted quaternion normalised.
///
/// It wraps a [`ContextualProMp`] over `n_pos_dims + 4` outputs: positions first, then the
/// aligned components `w, x, y, z`. The positions, their covariances and the duration are
/// bit-identical to those of a [`ContextualProMp`] fitted on the positions alone.
///
/// Left out: it is a Euclidean approximation on the quaternion components, not a Riemannian
/// model (no log/exp maps or tangent-space Gaussian; the covariance of the four components in
/// [`PosePrediction::trajectory`] is not a covariance of rotations). It suits orientations that
/// lie in a small cap of S³ at each phase; where the demonstrations spread, the mean shrinks
/// ([`PosePrediction::quaternion_norms`]) and at q against −q it names no rotation
/// ([`ProMpError::DegenerateQuaternion`]).
///
/// # Example
/// ```
/// use mp_promp::{ContextualPoseProMp, ProMpParams};
/// use nalgebra::DMatrix;
///
/// // Rotation about z by an angle that grows with the phase and with the context c; the
/// // position is c.
/// let demo = |c: f64| {
///     let t = |r: usize| r as f64 / 19.0;
///     let positions = DMatrix::from_fn(20, 2, |r, col| if col == 0 { t(r) } else { c });
///     let quats = DMatrix::from_fn(20, 4, |r, col| {
///         let half = 0.5 * (0.3 * c + 0.5 * t(r));
///         [half.cos(), 0.0, 0.0, half.sin()][col]
///     });
///     (positions, quats)
/// };
/// let (p, q): (Vec<_>, Vec<_>) = [0.0, 0.5, 1.0].map(demo).into_iter().unzip();
/// let contexts = [vec![0.0], vec![0.5], vec![1.0]];
/// let model = ContextualPoseProMp::fit(&ProMpParams::new(8), &p, &q, &contexts)?;
/// let pred = model.predict(&[0.25], &[0.5, 1.0])?;
/// let angle = 2.0 * pred.quaternions[0][3].atan2(pred.quaternions[0][0]);
/// assert!((angle - (0.3 * 0.25 + 0.5 * 0.5)).abs() < 1e-3, "{angle}");
/// let q = pred.quaternions[1];
/// assert!((q.iter().map(|c| c * c).sum::<f64>() - 1.0).abs() < 1e-12);
/// assert!((pred.positions[1][0] - 0.25).abs() < 1e-9);
/// # Ok::<(), mp_promp::ProMpError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContextualPoseProMp {
    model: ContextualProMp,
    n_pos_dims: usize,
}

impl ContextualPoseProMp {
    /// Fits the contextual ProMP of `d + 4` outputs: positions from `demos` (rows
    /// `[t, x1..xd]`, `d ≥ 0`, the same `d` for all), quaternions from `quaternions` (one
    /// `n_samples × 4` matrix per demonstration, rows `[w, x, y, z]`, one row per sample,
    /// signs chosen by [`align_quaternion_signs`]), one context per demonstration.
    ///
    /// # Errors
    /// [`ProMpError::InvalidParameter`], [`ProMpError::TooFewDemonstrations`],
    /// [`ProMpError::QuaternionCountMismatch`], [`ProMpError::EmptyDemonstration`] (fewer than
    /// 2 rows or no time column), [`ProMpError::DimensionMismatch`] (demonstrations with
    /// different numbers of positions), [`ProMpError::QuaternionShape`],
    /// [`ProMpError::NonFiniteQuaternion`], [`ProMpError::NonUnitQuaternion`], then those of
    /// [`ContextualProMp::fit`] (contexts, non-finite positions or time, non-increasing time,
    /// singular covariances).
    pub fn fit(
        params: &ProMpParams,
        demos: &[DMatrix<f64>],
        quaternions: &[DMatrix<f64>],
        contexts: &[Vec<f64>],
    ) -> Result<Self, ProMpError> {
        params.validate()?;
        if demos.len() < 2 {
            return Err(ProMpError::TooFewDemonstrations {
                n_demos: demos.len(),
                min: 2,
            });
        }
        if quaternions.len() != demos.len() {
            return Err(ProMpError::QuaternionCountMismatch {
                n_demos: demos.len(),
                n_quaternions: quaternions.len(),
            });
        }
        let n_pos_dims = demos[0].ncols().saturating_sub(1);
        for (demo_idx, (demo, q)) in demos.iter().zip(quaternions).enumerate() {
            let (n_rows, n_cols) = demo.shape();
            if n_rows < 2 || n_cols < 1 {
                return Err(ProMpError::EmptyDemonstration {
                    demo_idx,
                    n_rows,
                    n_cols,
                });
            }
            if n_cols - 1 != n_pos_dims {
                return Err(ProMpError::DimensionMismatch {
                    what: "demonstration position dimensions",
                    expected: n_pos_dims,
                    found: n_cols - 1,
                });
            }
            if q.shape() != (n_rows, 4) {
                return Err(ProMpError::QuaternionShape {
                    demo_idx,
                    expected_rows: n_rows,
                    n_rows: q.nrows(),
                    n_cols: q.ncols(),
                });
            }
        }
        let aligned = align_quaternion_signs(quaternions)?;
        let augmented: Vec<DMatrix<f64>> = demos
            .iter()
            .zip(&aligned)
            .map(|(demo, q)| {
                let mut a = DMatrix::zeros(demo.nrows(), demo.ncols() + 4);
                a.columns_mut(0, demo.ncols()).copy_from(demo);
                a.columns_mut(demo.ncols(), 4).copy_from(q);
                a
            })
            .collect();
        let model = ContextualProMp::fit(params, &augmented, contexts)?;
        Ok(Self { model, n_pos_dims })
    }

    /// Positions, unit quaternions and (with [`ProMpParams::learn_duration`]) the duration
    /// at `phases` for a new `context`: the conditional mean of all outputs
    /// ([`ContextualProMp::predict`]), its quaternion part divided by its norm.
    ///
    /// # Errors
    /// [`ProMpError::ContextLengthMismatch`], [`ProMpError::NonFiniteInput`] (context or
    /// phases), [`ProMpError::DegenerateQuaternion`] (norm below
    /// [`MIN_PREDICTED_QUATERNION_NORM`] at some phase).
    pub fn predict(&self, context: &[f64], phases: &[f64]) -> Result<PosePrediction, ProMpError> {
        let trajectory = self.model.predict(context, phases)?;
        let duration = if self.model.marginal().params().learn_duration {
            Some(self.model.predict_duration(context)?)
        } else {
            None
        };
        let d = self.n_pos_dims;
        let mut positions = Vec::with_capacity(phases.len());
        let mut quaternions = Vec::with_capacity(phases.len());
        let mut quaternion_norms = Vec::with_capacity(phases.len());
        for (phase_idx, m) in trajectory.means.iter().enumerate() {
            let q = [m[d], m[d + 1], m[d + 2], m[d + 3]];
            let n = norm(&q);
            if n.is_nan() || n < MIN_PREDICTED_QUATERNION_NORM {
                return Err(ProMpError::DegenerateQuaternion { phase_idx, norm: n });
            }
            positions.push(m.rows(0, d).into_owned());
            quaternions.push(normalise(&q, n));
            quaternion_norms.push(n);
        }
        Ok(PosePrediction {
            phases: phases.to_vec(),
            positions,
            quaternions,
            quaternion_norms,
            trajectory,
            duration,
        })
    }

    /// The underlying contextual ProMP over `n_pos_dims + 4` outputs (positions, then the
    /// aligned `w, x, y, z`), e.g. to condition on a context and then on via points.
    pub fn contextual(&self) -> &ContextualProMp {
        &self.model
    }

    /// Number of position dimensions d (outputs are `d + 4`).
    pub fn n_pos_dims(&self) -> usize {
        self.n_pos_dims
    }

    /// Length of the context vector.
    pub fn n_context(&self) -> usize {
        self.model.n_context()
    }
}

#[cfg(test)]
mod tests;
