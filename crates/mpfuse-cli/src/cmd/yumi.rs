//! `mpfuse yumi fk`, `mpfuse yumi ik` and `mpfuse check`.

use std::process::ExitCode;

use mpfuse::nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use mpfuse::yumi::{Arm, ArmJoints, CheckOptions, IkParams, IkTarget, Scene, Yumi, YumiError};
use serde_json::json;

use crate::cli::{ArmArg, CheckArgs, FkArgs, IkArgs};
use crate::out::{CliError, CliResult, EXIT_INFEASIBLE, print_json};

fn arm_of(a: ArmArg) -> Arm {
    match a {
        ArmArg::Left => Arm::Left,
        ArmArg::Right => Arm::Right,
    }
}

fn joints_rad(v: &[f64], what: &str) -> CliResult<ArmJoints> {
    if v.len() != 7 {
        return Err(CliError::Usage(format!(
            "{what} needs 7 joint angles a1..a7 in degrees (ABB axis order), got {}",
            v.len()
        )));
    }
    Ok(std::array::from_fn(|i| v[i].to_radians()))
}

fn deg(q: &[f64]) -> Vec<f64> {
    q.iter().map(|v| v.to_degrees()).collect()
}

fn unit_quat(q: &[f64], what: &str) -> CliResult<UnitQuaternion<f64>> {
    let quat = Quaternion::new(q[0], q[1], q[2], q[3]);
    if quat.norm().is_nan() || quat.norm() <= 1e-12 {
        return Err(CliError::Usage(format!("{what}: quaternion has zero norm")));
    }
    Ok(UnitQuaternion::from_quaternion(quat))
}

fn row_major(t: &Isometry3<f64>) -> Vec<Vec<f64>> {
    let h = t.to_homogeneous();
    (0..4)
        .map(|i| (0..4).map(|j| h[(i, j)]).collect())
        .collect()
}

fn quat_wxyz(r: &UnitQuaternion<f64>) -> [f64; 4] {
    [r.w, r.i, r.j, r.k]
}

pub fn fk(a: &FkArgs, json: bool) -> CliResult<ExitCode> {
    let yumi = Yumi::new()?;
    let arm = arm_of(a.arm);
    let q = joints_rad(&a.joints.0, "--joints")?;
    let t = match a.link.as_str() {
        "tcp" => yumi.fk_tcp(arm, &q),
        "flange" | "tool0" => yumi.fk_flange(arm, &q),
        link => {
            let other = yumi.park_posture(arm.other());
            let (qr, ql) = if arm == Arm::Right {
                (q, other)
            } else {
                (other, q)
            };
            yumi.fk_link(&qr, &ql, link)?
        }
    };
    let p = t.translation.vector;
    if json {
        print_json(&json!({
            "link": a.link,
            "transform": row_major(&t),
            "arm": arm.to_string(),
            "joints": a.joints.0,
            "position": [p.x, p.y, p.z],
            "quaternion": quat_wxyz(&t.rotation),
        }));
    } else {
        let q = quat_wxyz(&t.rotation);
        outln!("{} arm, link `{}` in yumi_body:", arm, a.link);
        outln!("  position   [{:.6}, {:.6}, {:.6}] m", p.x, p.y, p.z);
        outln!(
            "  quaternion [{:.6}, {:.6}, {:.6}, {:.6}] (w, x, y, z)",
            q[0],
            q[1],
            q[2],
            q[3]
        );
    }
    Ok(ExitCode::SUCCESS)
}

pub fn ik(a: &IkArgs, json: bool) -> CliResult<ExitCode> {
    let yumi = Yumi::new()?;
    let arm = arm_of(a.arm);
    let v = &a.pose.0;
    let position = match v.len() {
        3 | 7 => Vector3::new(v[0], v[1], v[2]),
        n => {
            return Err(CliError::Usage(format!(
                "--pose needs x,y,z or x,y,z,qw,qx,qy,qz, got {n} values"
            )));
        }
    };
    let target = if v.len() == 7 {
        IkTarget::Pose(Isometry3::from_parts(
            Translation3::from(position),
            unit_quat(&v[3..], "--pose")?,
        ))
    } else {
        IkTarget::Position(position)
    };
    let params = IkParams::default();
    let seed = match &a.seed_joints {
        Some(s) => Some(joints_rad(&s.0, "--seed-joints")?),
        None => None,
    };
    let solved = match seed {
        Some(s) => yumi.ik(arm, &target, &s, &params),
        None => yumi.ik_cold(arm, &target, &params),
    };
    let sol = match solved {
        Ok(sol) => sol,
        Err(YumiError::IkNotConverged { .. }) => {
            let start = seed.unwrap_or_else(|| yumi.preferred_posture(arm));
            yumi.ik_attempt(arm, &target, &start, &params)?
        }
        Err(e) => return Err(e.into()),
    };
    if json {
        print_json(&json!({
            "joints": deg(&sol.joints),
            "converged": sol.converged,
            "position_error": sol.position_error_m,
            "rotation_error": sol.rotation_error_rad,
            "n_iter": sol.iterations,
            "restarts": sol.restarts,
            "arm": arm.to_string(),
        }));
    } else {
        let j: Vec<String> = deg(&sol.joints).iter().map(|v| format!("{v:.3}")).collect();
        outln!("{} arm: joints [{}] deg (ABB axes 1..7)", arm, j.join(", "));
        outln!(
            "  {}: position error {:.3e} m, rotation error {:.3e} rad, {} iterations",
            if sol.converged {
                "converged"
            } else {
                "NOT converged (pose unreachable?)"
            },
            sol.position_error_m,
            sol.rotation_error_rad,
            sol.iterations
        );
    }
    if sol.converged {
        Ok(ExitCode::SUCCESS)
    } else {
        eprintln!("mpfuse: IK did not converge: the pose is not reachable by the {arm} arm");
        Ok(ExitCode::from(EXIT_INFEASIBLE))
    }
}

pub fn check(a: &CheckArgs, json: bool) -> CliResult<ExitCode> {
    let mut traj = mpfuse::io::read_trajectory(&a.trajectory)?;
    if a.rapid.orientation.is_some() {
        // An explicit `--orientation` replaces a learned one.
        traj.orientations.clear();
        traj.orientation_std.clear();
    }
    if traj.columns.len() > 3 {
        return Err(mpfuse::MpfuseError::Trajectory {
            path: a.trajectory.clone(),
            message: format!(
                "{} position columns; check needs 2 or 3",
                traj.columns.len()
            ),
        }
        .into());
    }
    let scene = match &a.scene {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| mpfuse::MpfuseError::Io {
                path: p.clone(),
                source: e,
            })?;
            Scene::from_json_str(&text).map_err(|e| mpfuse::MpfuseError::Invalid {
                message: format!("{}: {e}", p.display()),
            })?
        }
        None => Scene::default_cell(),
    };
    let orientation = if a.position_only {
        None
    } else {
        let q = match &a.rapid.orientation {
            Some(q) if q.0.len() == 4 => [q.0[0], q.0[1], q.0[2], q.0[3]],
            Some(q) => {
                return Err(CliError::Usage(format!(
                    "--orientation needs 4 values, got {}",
                    q.0.len()
                )));
            }
            None => traj
                .orientation
                .unwrap_or_else(|| mpfuse::io::quat_from_yaw(0.0)),
        };
        unit_quat(&q, "--orientation")?;
        Some(q)
    };
    let waypoints = mpfuse::models::waypoints(&traj, a.rapid.z, orientation)?;
    let yumi = Yumi::new()?;
    let arm = arm_of(a.rapid.arm);
    let mut options = CheckOptions::default();
    options.min_limit_margin_rad = a.min_limit_margin.map(f64::to_radians);
    let report = yumi.check_trajectory(arm, &waypoints, &scene, &options)?;
    for m in report.joint_margins.iter().filter(|m| m.warning) {
        eprintln!("warning: {}", m.warning_text());
    }
    if json {
        let mut v = serde_json::to_value(&report).unwrap_or_default();
        v["arm"] = json!(arm.to_string());
        if let Some(ws) = v.get_mut("waypoints").and_then(|w| w.as_array_mut()) {
            for (w, r) in ws.iter_mut().zip(&report.waypoints) {
                w["joints_deg"] = json!(deg(&r.joints));
            }
        }
        print_json(&v);
    } else {
        outln!(
            "{}: {} for the {} arm ({} waypoints, scene `{}`)",
            a.trajectory.display(),
            if report.feasible {
                "FEASIBLE"
            } else {
                "NOT FEASIBLE"
            },
            arm,
            report.n_waypoints,
            report.scene
        );
        outln!(
            "  reached {}/{}, in collision {}, max position error {:.2e} m, max rotation error {:.2e} rad",
            report.n_reached,
            report.n_waypoints,
            report.n_in_collision,
            report.max_position_error_m,
            report.max_rotation_error_rad
        );
        outln!(
            "  min joint-limit margin {:.1} deg, min manipulability {:.2e}, max joint step {:.1} deg (limit {:.1}) at waypoint {}",
            report.min_joint_limit_margin_rad.to_degrees(),
            report.min_manipulability,
            report.max_joint_step_rad.to_degrees(),
            report.joint_step_threshold_rad.to_degrees(),
            report.max_joint_step_index
        );
        let margins: Vec<String> = report
            .joint_margins
            .iter()
            .map(|m| {
                format!(
                    "a{} {:.1}° ({:.0}%) @{}",
                    m.axis,
                    m.min_margin_rad.to_degrees(),
                    100.0 * m.min_margin_fraction,
                    m.waypoint
                )
            })
            .collect();
        outln!(
            "  joint-limit margins (deg, % of range, waypoint): {}",
            margins.join(", ")
        );
        if let (true, Some(req)) = (
            report.limit_margin_violated,
            report.min_limit_margin_required_rad,
        ) {
            outln!(
                "  joint-limit margin {:.2} deg is below --min-limit-margin {:.2} deg",
                report.min_joint_limit_margin_rad.to_degrees(),
                req.to_degrees()
            );
        }
        if let Some((i, c)) = &report.min_clearance {
            outln!(
                "  min clearance {:.4} m at waypoint {i}: {} ↔ {}",
                c.distance_m,
                c.body_a,
                c.body_b
            );
        }
        for w in report
            .waypoints
            .iter()
            .filter(|w| !w.reached || w.in_collision)
            .take(5)
        {
            outln!(
                "  waypoint {}: {}{}",
                w.index,
                if w.reached { "reached" } else { "NOT reached" },
                if w.in_collision { ", in collision" } else { "" }
            );
        }
    }
    if report.feasible {
        Ok(ExitCode::SUCCESS)
    } else {
        eprintln!("mpfuse: the trajectory is not feasible for the {arm} arm");
        Ok(ExitCode::from(EXIT_INFEASIBLE))
    }
}

/// Joint angles (degrees, ABB order) along a trajectory by warm-started IK, for the RAPID export's
/// arm angles and configurations; warns on stderr about waypoints IK does not reach.
pub fn ik_joints_deg(
    traj: &mpfuse::io::Trajectory,
    rapid: &mpfuse::io::RapidOptions,
    arm: ArmArg,
) -> CliResult<Option<Vec<[f64; 7]>>> {
    if traj.columns.len() > 3 {
        return Ok(None);
    }
    let yumi = Yumi::new()?;
    let arm = arm_of(arm);
    unit_quat(&rapid.orientation, "orientation")?;
    let waypoints = mpfuse::models::waypoints(traj, rapid.plane_z_m, Some(rapid.orientation))?;
    let mut options = CheckOptions::default();
    options.check_collisions = false;
    let report = yumi.check_trajectory(arm, &waypoints, &Scene::empty(), &options)?;
    if report.n_reached < report.n_waypoints {
        eprintln!(
            "warning: IK reaches only {}/{} waypoints for the {arm} arm; their arm angles are best effort (run `mpfuse check`)",
            report.n_reached, report.n_waypoints
        );
    }
    Ok(Some(
        report
            .waypoints
            .iter()
            .map(|w| std::array::from_fn(|i| w.joints[i].to_degrees()))
            .collect(),
    ))
}
