//! Feasibility of a trajectory for one arm: IK per waypoint (warm-started), residuals,
//! joint-limit margin, manipulability, joint steps, and collisions — one call, one report.

use std::fmt;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::collision::Clearance;
use crate::error::{Result, YumiError};
use crate::ik::{IkParams, IkSolution, IkTarget, IkWorkspace};
use crate::scene::Scene;
use crate::yumi::{Arm, ArmJoints, Yumi};

/// One waypoint: a TCP position in `yumi_body`, optionally with an orientation.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub struct Waypoint {
    /// TCP position, metres, `yumi_body`.
    pub position: Vector3<f64>,
    /// TCP orientation in `yumi_body`; `None` leaves it free (position-only IK).
    pub orientation: Option<UnitQuaternion<f64>>,
}

impl Waypoint {
    /// A waypoint at `position` with an optional orientation.
    pub fn new(position: Vector3<f64>, orientation: Option<UnitQuaternion<f64>>) -> Self {
        Self {
            position,
            orientation,
        }
    }

    /// A position-only waypoint.
    pub fn position(p: Vector3<f64>) -> Self {
        Self {
            position: p,
            orientation: None,
        }
    }

    /// A full-pose waypoint.
    pub fn pose(t: &Isometry3<f64>) -> Self {
        Self {
            position: t.translation.vector,
            orientation: Some(t.rotation),
        }
    }

    /// The IK target of this waypoint.
    pub fn target(&self) -> IkTarget {
        match self.orientation {
            None => IkTarget::Position(self.position),
            Some(r) => IkTarget::Pose(Isometry3::from_parts(Translation3::from(self.position), r)),
        }
    }
}

/// Options of [`Yumi::check_trajectory`].
///
/// Start from `CheckOptions::default()` and set fields (the struct is `#[non_exhaustive]`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub struct CheckOptions {
    /// IK parameters (defaults of [`IkParams`]).
    pub ik: IkParams,
    /// Joints to start from (ABB order); `None`: cold IK for the first waypoint.
    pub start: Option<ArmJoints>,
    /// Pose of the idle arm (ABB order); `None`: its [`Yumi::park_posture`].
    pub other_arm: Option<ArmJoints>,
    /// A waypoint collides if its minimum signed distance is below this, metres (default 0).
    pub collision_margin_m: f64,
    /// Largest acceptable joint change between consecutive waypoints, rad (default 0.5:
    /// more means the IK switched branch rather than followed the path).
    pub max_joint_step_rad: f64,
    /// Whether to check collisions at all (default true).
    pub check_collisions: bool,
    /// A joint closer than this to a limit (radians, default 2° = [`LIMIT_WARNING_RAD`]) counts
    /// as near its limit at that waypoint, for [`JointMargin::warning`].
    pub limit_warning_rad: f64,
    /// A joint warns when it is near its limit at least at this fraction of the waypoints
    /// (default 0.05 = [`LIMIT_WARNING_FRACTION`]; at least one waypoint), e.g. pinned at a
    /// limit through the final approach. Warnings do not make a trajectory infeasible.
    pub limit_warning_fraction: f64,
    /// A joint-limit margin smaller than this anywhere makes the trajectory infeasible
    /// (radians; default `None`: only the IK's own limits count).
    pub min_limit_margin_rad: Option<f64>,
}

/// Default [`CheckOptions::limit_warning_rad`]: 2°.
pub const LIMIT_WARNING_RAD: f64 = 2.0 * std::f64::consts::PI / 180.0;
/// Default [`CheckOptions::limit_warning_fraction`]: 5 % of the waypoints.
pub const LIMIT_WARNING_FRACTION: f64 = 0.05;

impl Default for CheckOptions {
    fn default() -> Self {
        Self {
            ik: IkParams::default(),
            start: None,
            other_arm: None,
            collision_margin_m: 0.0,
            max_joint_step_rad: 0.5,
            check_collisions: true,
            limit_warning_rad: LIMIT_WARNING_RAD,
            limit_warning_fraction: LIMIT_WARNING_FRACTION,
            min_limit_margin_rad: None,
        }
    }
}

/// Per-waypoint results.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub struct WaypointReport {
    /// Index in the trajectory.
    pub index: usize,
    /// IK converged within tolerance.
    pub reached: bool,
    /// Cold IK was used: the first waypoint without a start, or a failed warm solve.
    pub cold_restart: bool,
    /// Joint values (ABB order, radians), converged or best effort.
    pub joints: ArmJoints,
    /// IK iterations.
    pub iterations: usize,
    /// Position residual, metres.
    pub position_error_m: f64,
    /// Rotation residual, radians (0 for position-only waypoints).
    pub rotation_error_rad: f64,
    /// Smallest distance to a joint limit, radians.
    pub joint_limit_margin_rad: f64,
    /// ABB axis (1–7) closest to its limit.
    pub joint_limit_axis: usize,
    /// `sqrt(det(J Jᵀ))` of the TCP Jacobian.
    pub manipulability: f64,
    /// Largest joint change from the previous waypoint, radians (0 for the first).
    pub joint_step_rad: f64,
    /// Closest body pair and signed distance (`None` if collisions are not checked).
    pub clearance: Option<Clearance>,
    /// The clearance is below the collision margin.
    pub in_collision: bool,
}

/// Which limit of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LimitSide {
    /// The lower limit.
    Lower,
    /// The upper limit.
    Upper,
}

impl fmt::Display for LimitSide {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            LimitSide::Lower => "lower",
            LimitSide::Upper => "upper",
        })
    }
}

/// One joint's distance to its limits over a trajectory.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub struct JointMargin {
    /// ABB axis, 1–7.
    pub axis: usize,
    /// Smallest distance to a limit over the waypoints, radians (negative: violated).
    pub min_margin_rad: f64,
    /// `min_margin_rad` as a fraction of the joint's range `upper − lower`.
    pub min_margin_fraction: f64,
    /// First waypoint where the smallest margin occurs.
    pub waypoint: usize,
    /// The limit it is closest to there.
    pub side: LimitSide,
    /// The near-limit threshold, [`CheckOptions::limit_warning_rad`].
    pub near_limit_rad: f64,
    /// Waypoints where the margin is below `near_limit_rad`.
    pub n_near_limit: usize,
    /// First and last of those waypoints (`None` if there are none).
    pub near_limit_span: Option<(usize, usize)>,
    /// Near its limit at a notable part of the trajectory (at least
    /// [`CheckOptions::limit_warning_fraction`] of the waypoints).
    pub warning: bool,
}

/// The feasibility of a whole trajectory for one arm.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[non_exhaustive]
pub struct FeasibilityReport {
    /// The arm that follows the trajectory.
    pub arm: Arm,
    /// The idle arm's joints (ABB order).
    pub other_arm_joints: ArmJoints,
    /// Name of the scene checked against.
    pub scene: String,
    /// Every waypoint reached, collision-free, with joint steps within the threshold (and
    /// joint-limit margins of at least [`CheckOptions::min_limit_margin_rad`] if set).
    pub feasible: bool,
    /// Number of waypoints.
    pub n_waypoints: usize,
    /// Waypoints where IK converged.
    pub n_reached: usize,
    /// Waypoints in collision.
    pub n_in_collision: usize,
    /// Waypoints solved by cold IK (see [`WaypointReport::cold_restart`]).
    pub n_cold_restarts: usize,
    /// Largest position residual, metres.
    pub max_position_error_m: f64,
    /// Largest rotation residual, radians.
    pub max_rotation_error_rad: f64,
    /// Smallest joint-limit margin over the trajectory, radians.
    pub min_joint_limit_margin_rad: f64,
    /// Per joint (ABB order): smallest margin, where, and the near-limit warning.
    pub joint_margins: Vec<JointMargin>,
    /// The required margin ([`CheckOptions::min_limit_margin_rad`]), radians, if any.
    pub min_limit_margin_required_rad: Option<f64>,
    /// A margin is below the required one (the trajectory is then not feasible).
    pub limit_margin_violated: bool,
    /// Smallest manipulability over the trajectory.
    pub min_manipulability: f64,
    /// Largest joint change between consecutive waypoints, radians.
    pub max_joint_step_rad: f64,
    /// Waypoint index where the largest joint step ends.
    pub max_joint_step_index: usize,
    /// Threshold the joint steps were compared with, radians.
    pub joint_step_threshold_rad: f64,
    /// Closest approach over the trajectory and the waypoint where it occurs.
    pub min_clearance: Option<(usize, Clearance)>,
    /// Per-waypoint details.
    pub waypoints: Vec<WaypointReport>,
}

impl Yumi {
    /// Checks that `arm` can follow `waypoints` (TCP in `yumi_body`): IK per waypoint,
    /// warm-started from the previous solution (cold restarts only if that fails), joint-limit
    /// margin, manipulability, joint steps, and collisions (self, other arm parked, `scene`).
    ///
    /// # Errors
    /// [`YumiError::EmptyTrajectory`], non-finite waypoints or joints, invalid options or
    /// scene. Unreachable waypoints are not errors: they are reported.
    pub fn check_trajectory(
        &self,
        arm: Arm,
        waypoints: &[Waypoint],
        scene: &Scene,
        options: &CheckOptions,
    ) -> Result<FeasibilityReport> {
        if waypoints.is_empty() {
            return Err(YumiError::EmptyTrajectory);
        }
        options.ik.validate()?;
        for (k, w) in waypoints.iter().enumerate() {
            let ok = w.position.iter().all(|x| x.is_finite())
                && w.orientation
                    .is_none_or(|r| r.coords.iter().all(|x| x.is_finite()));
            if !ok {
                return Err(YumiError::NonFinite {
                    what: format!("waypoint {k}"),
                });
            }
        }
        for (what, q) in [
            ("start joints", options.start),
            ("other arm joints", options.other_arm),
        ] {
            if q.is_some_and(|q| !q.iter().all(|x| x.is_finite())) {
                return Err(YumiError::NonFinite {
                    what: what.to_owned(),
                });
            }
        }
        for (name, v) in [
            ("collision_margin_m", options.collision_margin_m),
            ("max_joint_step_rad", options.max_joint_step_rad),
            ("limit_warning_rad", options.limit_warning_rad),
            ("limit_warning_fraction", options.limit_warning_fraction),
            (
                "min_limit_margin_rad",
                options.min_limit_margin_rad.unwrap_or(0.0),
            ),
        ] {
            if !v.is_finite() {
                return Err(YumiError::InvalidParam {
                    name,
                    reason: format!("must be finite, got {v}"),
                });
            }
        }
        if !(0.0..=1.0).contains(&options.limit_warning_fraction) {
            return Err(YumiError::InvalidParam {
                name: "limit_warning_fraction",
                reason: format!("must be in [0, 1], got {}", options.limit_warning_fraction),
            });
        }
        let other = options
            .other_arm
            .unwrap_or_else(|| self.park_posture(arm.other()));
        let checker = if options.check_collisions {
            Some(self.arm_checker(arm, scene)?)
        } else {
            None
        };
        let mut ws = IkWorkspace::new(7);
        let mut poses = Vec::new();
        let mut prev: Option<ArmJoints> = options.start;
        let mut reports = Vec::with_capacity(waypoints.len());
        for (k, w) in waypoints.iter().enumerate() {
            let target = w.target();
            let mut sol = self.ik_internal(arm, &target, prev.as_ref(), &options.ik, &mut ws);
            let mut cold = prev.is_none();
            if !sol.converged && prev.is_some() {
                let c = self.ik_internal(arm, &target, None, &options.ik, &mut ws);
                cold = true;
                if c.converged || c.position_error_m < sol.position_error_m {
                    sol = IkSolution {
                        iterations: sol.iterations + c.iterations,
                        ..c
                    };
                }
            }
            let q: ArmJoints = std::array::from_fn(|a| sol.joints[a]);
            let (margin, axis) = self.joint_limit_margin(arm, &q);
            let step = prev.map_or(0.0, |p| {
                (0..7).map(|a| (q[a] - p[a]).abs()).fold(0.0, f64::max)
            });
            let clearance = match &checker {
                Some(c) => {
                    let (qr, ql) = match arm {
                        Arm::Right => (q, other),
                        Arm::Left => (other, q),
                    };
                    self.tree().fk_all(&self.tree_q(&qr, &ql), &mut poses)?;
                    c.min_distance(&poses)?
                }
                None => None,
            };
            let in_collision = clearance
                .as_ref()
                .is_some_and(|c| c.distance_m < options.collision_margin_m);
            reports.push(WaypointReport {
                index: k,
                reached: sol.converged,
                cold_restart: cold,
                joints: q,
                iterations: sol.iterations,
                position_error_m: sol.position_error_m,
                rotation_error_rad: sol.rotation_error_rad,
                joint_limit_margin_rad: margin,
                joint_limit_axis: axis,
                manipulability: self.manipulability(arm, &q),
                joint_step_rad: step,
                clearance,
                in_collision,
            });
            prev = Some(q);
        }
        let limits = (self.lower(arm), self.upper(arm));
        Ok(summarise(arm, other, scene, options, limits, reports))
    }
}

/// Per joint: the smallest margin to `lower` / `upper` over the waypoints' joints, where it
/// occurs and how many waypoints are within `options.limit_warning_rad`.
pub(crate) fn joint_margins(
    (lower, upper): (ArmJoints, ArmJoints),
    joints: &[ArmJoints],
    options: &CheckOptions,
) -> Vec<JointMargin> {
    let n = joints.len();
    let needed = ((options.limit_warning_fraction * n as f64).ceil() as usize).max(1);
    (0..7)
        .map(|a| {
            let mut best = (f64::INFINITY, 0, LimitSide::Lower);
            let mut near = Vec::new();
            for (k, q) in joints.iter().enumerate() {
                let (lo, hi) = (q[a] - lower[a], upper[a] - q[a]);
                let (m, side) = if lo <= hi {
                    (lo, LimitSide::Lower)
                } else {
                    (hi, LimitSide::Upper)
                };
                if m < best.0 {
                    best = (m, k, side);
                }
                if m < options.limit_warning_rad {
                    near.push(k);
                }
            }
            let range = upper[a] - lower[a];
            JointMargin {
                axis: a + 1,
                min_margin_rad: best.0,
                min_margin_fraction: if range > 0.0 { best.0 / range } else { 0.0 },
                waypoint: best.1,
                side: best.2,
                near_limit_rad: options.limit_warning_rad,
                n_near_limit: near.len(),
                near_limit_span: near.first().zip(near.last()).map(|(a, b)| (*a, *b)),
                warning: near.len() >= needed,
            }
        })
        .collect()
}

fn summarise(
    arm: Arm,
    other: ArmJoints,
    scene: &Scene,
    options: &CheckOptions,
    limits: (ArmJoints, ArmJoints),
    waypoints: Vec<WaypointReport>,
) -> FeasibilityReport {
    let fold_max = |f: fn(&WaypointReport) -> f64| waypoints.iter().map(f).fold(0.0, f64::max);
    let fold_min =
        |f: fn(&WaypointReport) -> f64| waypoints.iter().map(f).fold(f64::INFINITY, f64::min);
    let (max_step_idx, max_step) = waypoints
        .iter()
        .map(|w| (w.index, w.joint_step_rad))
        .fold((0, 0.0), |b, x| if x.1 > b.1 { x } else { b });
    let min_clearance = waypoints
        .iter()
        .filter_map(|w| w.clearance.as_ref().map(|c| (w.index, c)))
        .min_by(|a, b| a.1.distance_m.total_cmp(&b.1.distance_m))
        .map(|(i, c)| (i, c.clone()));
    let n_reached = waypoints.iter().filter(|w| w.reached).count();
    let n_in_collision = waypoints.iter().filter(|w| w.in_collision).count();
    let joints: Vec<ArmJoints> = waypoints.iter().map(|w| w.joints).collect();
    let joint_margins = joint_margins(limits, &joints, options);
    let min_margin = joint_margins
        .iter()
        .map(|m| m.min_margin_rad)
        .fold(f64::INFINITY, f64::min);
    let limit_margin_violated = options
        .min_limit_margin_rad
        .is_some_and(|req| min_margin < req);
    FeasibilityReport {
        arm,
        other_arm_joints: other,
        scene: scene.name.clone(),
        feasible: n_reached == waypoints.len()
            && n_in_collision == 0
            && max_step <= options.max_joint_step_rad
            && !limit_margin_violated,
        n_waypoints: waypoints.len(),
        n_reached,
        n_in_collision,
        n_cold_restarts: waypoints.iter().filter(|w| w.cold_restart).count(),
        max_position_error_m: fold_max(|w| w.position_error_m),
        max_rotation_error_rad: fold_max(|w| w.rotation_error_rad),
        min_joint_limit_margin_rad: fold_min(|w| w.joint_limit_margin_rad),
        joint_margins,
        min_limit_margin_required_rad: options.min_limit_margin_rad,
        limit_margin_violated,
        min_manipulability: fold_min(|w| w.manipulability),
        max_joint_step_rad: max_step,
        max_joint_step_index: max_step_idx,
        joint_step_threshold_rad: options.max_joint_step_rad,
        min_clearance,
        waypoints,
    }
}

impl JointMargin {
    /// One line for a near-limit warning, e.g. `axis 7 is within 2.0° of its upper limit at
    /// 34 waypoints (66–99); closest 0.00° (0.0 % of its range) at waypoint 80`.
    pub fn warning_text(&self) -> String {
        let span = self
            .near_limit_span
            .map(|(a, b)| format!(" ({a}–{b})"))
            .unwrap_or_default();
        format!(
            "axis {} is within {:.1}° of its {} limit at {} waypoints{span}; closest {:.2}° ({:.1} % of its range) at waypoint {}",
            self.axis,
            self.near_limit_rad.to_degrees(),
            self.side,
            self.n_near_limit,
            self.min_margin_rad.to_degrees(),
            100.0 * self.min_margin_fraction,
            self.waypoint
        )
    }
}

impl fmt::Display for FeasibilityReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{} arm, {} waypoints, scene {:?}: {}",
            self.arm,
            self.n_waypoints,
            self.scene,
            if self.feasible {
                "FEASIBLE"
            } else {
                "NOT feasible"
            }
        )?;
        writeln!(
            f,
            "  reached {}/{} (cold restarts {}), max residual {:.3e} m / {:.3e} rad",
            self.n_reached,
            self.n_waypoints,
            self.n_cold_restarts,
            self.max_position_error_m,
            self.max_rotation_error_rad
        )?;
        writeln!(
            f,
            "  min joint-limit margin {:.1} deg, min manipulability {:.3e}, max joint step {:.1} deg at waypoint {} (threshold {:.1} deg)",
            self.min_joint_limit_margin_rad.to_degrees(),
            self.min_manipulability,
            self.max_joint_step_rad.to_degrees(),
            self.max_joint_step_index,
            self.joint_step_threshold_rad.to_degrees()
        )?;
        for m in self.joint_margins.iter().filter(|m| m.warning) {
            writeln!(f, "  warning: {}", m.warning_text())?;
        }
        if let (true, Some(req)) = (
            self.limit_margin_violated,
            self.min_limit_margin_required_rad,
        ) {
            writeln!(
                f,
                "  joint-limit margin {:.2} deg is below the required {:.2} deg",
                self.min_joint_limit_margin_rad.to_degrees(),
                req.to_degrees()
            )?;
        }
        match &self.min_clearance {
            Some((i, c)) => writeln!(
                f,
                "  collisions at {} waypoints; min clearance {:.1} mm ({} – {}) at waypoint {}",
                self.n_in_collision,
                c.distance_m * 1e3,
                c.body_a,
                c.body_b,
                i
            )?,
            None => writeln!(f, "  collisions not checked")?,
        }
        for w in self
            .waypoints
            .iter()
            .filter(|w| !w.reached || w.in_collision)
            .take(10)
        {
            writeln!(
                f,
                "  waypoint {:>4}: {}{} residual {:.2e} m{}",
                w.index,
                if w.reached { "" } else { "UNREACHED " },
                if w.in_collision { "COLLISION" } else { "" },
                w.position_error_m,
                w.clearance
                    .as_ref()
                    .map(|c| format!(", {:.1} mm {} – {}", c.distance_m * 1e3, c.body_a, c.body_b))
                    .unwrap_or_default()
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
