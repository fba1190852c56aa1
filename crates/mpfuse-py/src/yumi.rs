//! `Yumi`'s native half: forward and inverse kinematics, trajectory feasibility checks.

use mpfuse::nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use mpfuse::yumi::{Arm, ArmJoints, CheckOptions, IkParams, IkTarget, Scene, Waypoint, Yumi};
use numpy::{PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{array1, array2, rows};
use crate::errors::{Context, input, quick, run};

type Res<T> = Result<T, mpfuse::MpfuseError>;

/// The ABB YuMi model (embedded URDF).
#[pyclass(module = "mpfuse._native", name = "NativeYumi", frozen)]
pub(crate) struct NativeYumi {
    yumi: Yumi,
}

fn arm_of(name: &str) -> Res<Arm> {
    match name {
        "right" | "r" => Ok(Arm::Right),
        "left" | "l" => Ok(Arm::Left),
        other => Err(input(format!(
            "arm must be \"right\" or \"left\", got {other:?}"
        ))),
    }
}

fn joints_of(q: &[f64], what: &str) -> Res<ArmJoints> {
    if q.len() != 7 {
        return Err(input(format!(
            "{what} needs 7 joint angles (radians, ABB axis order 1..7), got {}",
            q.len()
        )));
    }
    if let Some(v) = q.iter().find(|v| !v.is_finite()) {
        return Err(input(format!("{what}: non-finite joint angle {v}")));
    }
    Ok(std::array::from_fn(|i| q[i]))
}

fn unit_quat(q: [f64; 4], what: &str) -> Res<UnitQuaternion<f64>> {
    let quat = Quaternion::new(q[0], q[1], q[2], q[3]);
    let n = quat.norm();
    if !n.is_finite() || n <= 1e-12 {
        return Err(input(format!(
            "{what}: quaternion has zero or non-finite norm"
        )));
    }
    Ok(UnitQuaternion::from_quaternion(quat))
}

fn homogeneous(t: &Isometry3<f64>) -> Vec<f64> {
    let h = t.to_homogeneous();
    (0..4)
        .flat_map(|i| (0..4).map(move |j| h[(i, j)]))
        .collect()
}

#[pymethods]
impl NativeYumi {
    /// Loads the embedded YuMi model.
    #[new]
    fn new() -> PyResult<Self> {
        quick(Context::Input, || Ok(NativeYumi { yumi: Yumi::new()? }))
    }

    /// The 4 × 4 pose of `link` (`"tcp"`, `"flange"` or any URDF link) in `yumi_body`.
    fn fk<'py>(
        &self,
        py: Python<'py>,
        q: Vec<f64>,
        arm: &str,
        link: &str,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let t = quick(Context::Input, || {
            let arm = arm_of(arm)?;
            let q = joints_of(&q, "q")?;
            Ok(match link {
                "tcp" => self.yumi.fk_tcp(arm, &q),
                "flange" | "tool0" => self.yumi.fk_flange(arm, &q),
                link => {
                    let other = self.yumi.park_posture(arm.other());
                    let (qr, ql) = if arm == Arm::Right {
                        (q, other)
                    } else {
                        (other, q)
                    };
                    self.yumi.fk_link(&qr, &ql, link)?
                }
            })
        })?;
        Ok(array2(py, 4, 4, homogeneous(&t)))
    }

    /// IK of the TCP to `position` (and `quaternion` `[w, x, y, z]` if given).
    #[pyo3(signature = (position, quaternion, arm, seed=None, must_converge=true))]
    fn ik<'py>(
        &self,
        py: Python<'py>,
        position: [f64; 3],
        quaternion: Option<[f64; 4]>,
        arm: &str,
        seed: Option<Vec<f64>>,
        must_converge: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let sol = run(py, Context::Input, || {
            let arm = arm_of(arm)?;
            let p = Vector3::from(position);
            let target = match quaternion {
                Some(q) => IkTarget::Pose(Isometry3::from_parts(
                    Translation3::from(p),
                    unit_quat(q, "quaternion")?,
                )),
                None => IkTarget::Position(p),
            };
            let params = IkParams::default();
            let seed = seed.map(|s| joints_of(&s, "seed")).transpose()?;
            if must_converge {
                Ok(match seed {
                    Some(s) => self.yumi.ik(arm, &target, &s, &params)?,
                    None => self.yumi.ik_cold(arm, &target, &params)?,
                })
            } else {
                let start = seed.unwrap_or_else(|| self.yumi.preferred_posture(arm));
                let sol = match seed {
                    Some(_) => None,
                    None => self.yumi.ik_cold(arm, &target, &params).ok(),
                };
                match sol {
                    Some(s) => Ok(s),
                    None => Ok(self.yumi.ik_attempt(arm, &target, &start, &params)?),
                }
            }
        })?;
        let d = PyDict::new(py);
        d.set_item("joints", array1(py, sol.joints.clone()))?;
        d.set_item("converged", sol.converged)?;
        d.set_item("position_error", sol.position_error_m)?;
        d.set_item("rotation_error", sol.rotation_error_rad)?;
        d.set_item("n_iter", sol.iterations)?;
        d.set_item("restarts", sol.restarts)?;
        Ok(d)
    }

    /// Checks that `arm` can follow the TCP positions `points` (n × 3, metres, `yumi_body`) with
    /// orientation `quaternion` (`[w, x, y, z]`; None: position only), or one orientation per
    /// waypoint (`orientations`, n × 4, which takes precedence). Returns the feasibility report
    /// as JSON.
    #[pyo3(signature = (points, arm, quaternion=None, scene_json=None, check_collisions=true, orientations=None))]
    #[allow(clippy::too_many_arguments)]
    fn check(
        &self,
        py: Python<'_>,
        points: PyReadonlyArray2<'_, f64>,
        arm: &str,
        quaternion: Option<[f64; 4]>,
        scene_json: Option<String>,
        check_collisions: bool,
        orientations: Option<PyReadonlyArray2<'_, f64>>,
    ) -> PyResult<String> {
        let (data, n, d) = rows(&points);
        let data: &[f64] = &data;
        let per_waypoint = orientations.as_ref().map(rows);
        run(py, Context::Input, || {
            let arm = arm_of(arm)?;
            if d != 3 {
                return Err(input(format!(
                    "points must have 3 columns (x, y, z), got {d}"
                )));
            }
            let orientation = quaternion
                .map(|q| unit_quat(q, "orientation"))
                .transpose()?;
            let scene = match &scene_json {
                Some(s) => Scene::from_json_str(s)?,
                None => Scene::default_cell(),
            };
            let waypoints: Vec<Waypoint> = match &per_waypoint {
                Some((q, m, c)) => {
                    if *c != 4 || *m != n {
                        return Err(input(format!(
                            "orientations must be {n} × 4 (w, x, y, z per waypoint), got {m} × {c}"
                        )));
                    }
                    data.chunks_exact(3)
                        .zip(q.chunks_exact(4))
                        .enumerate()
                        .map(|(i, (p, q))| {
                            let o = unit_quat(
                                [q[0], q[1], q[2], q[3]],
                                &format!("orientation of waypoint {i}"),
                            )?;
                            Ok(Waypoint::new(Vector3::new(p[0], p[1], p[2]), Some(o)))
                        })
                        .collect::<Res<_>>()?
                }
                None => data
                    .chunks_exact(3)
                    .map(|p| Waypoint::new(Vector3::new(p[0], p[1], p[2]), orientation))
                    .collect(),
            };
            let mut options = CheckOptions::default();
            options.check_collisions = check_collisions;
            let report = self
                .yumi
                .check_trajectory(arm, &waypoints, &scene, &options)?;
            serde_json::to_string(&report).map_err(|e| input(e.to_string()))
        })
    }

    /// Joint limits `(lower, upper)` of `arm`, radians, ABB order.
    fn limits(&self, arm: &str) -> PyResult<(Vec<f64>, Vec<f64>)> {
        quick(Context::Input, || {
            let arm = arm_of(arm)?;
            Ok((self.yumi.lower(arm).to_vec(), self.yumi.upper(arm).to_vec()))
        })
    }

    /// The preferred (IK bias) posture of `arm`, radians.
    fn preferred_posture(&self, arm: &str) -> PyResult<Vec<f64>> {
        quick(Context::Input, || {
            Ok(self.yumi.preferred_posture(arm_of(arm)?).to_vec())
        })
    }

    /// The quaternion `[w, x, y, z]` of the tool pointing down, rotated by `yaw` about z.
    #[staticmethod]
    fn quat_from_yaw(yaw: f64) -> [f64; 4] {
        mpfuse::io::quat_from_yaw(yaw)
    }
}
