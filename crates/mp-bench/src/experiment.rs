//! Runs every method on a scenario: the TP-GMM baseline, the framework with each fusion rule, and
//! the YuMi check of the assembly trajectories; collects an [`Outcome`].

use std::time::Instant;

use mpfuse::framework::{
    self as fw, CommunicationParams, FusionRule, Library, LibraryParams, PredictOptions, TimeGrid,
};
use mpfuse::tpgmm::{Frame as TpFrame, TpDemonstration, TpGmmParams};
use mpfuse::yumi::{self, Arm, CheckOptions, Scene, SceneBox, Waypoint, Yumi};
use nalgebra::{DMatrix, Matrix3};
use serde::{Deserialize, Serialize};

use crate::BenchError;
use crate::geom::{Frame, dist};
use crate::outcome::{
    ExpertFit, ExpertView, FUSION_RULES, Feasibility, MethodResult, Outcome, PAPER_BCM,
    QueryResult, TPGMM, Timing, rms_error,
};
use crate::scenario::{ArmSide, Scenario, TaskEncoding, Trajectory, Workcell};

/// Settings shared by every method of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunConfig {
    /// GMM components per demonstration and of TP-GMM (paper: 3).
    pub n_components: usize,
    /// Seed of every randomised step of the methods (GP restarts, GRBCM's communication subset).
    pub seed: u64,
    /// Whether to check every trajectory on the YuMi (assembly scenarios only).
    pub check_yumi: bool,
    /// Fixed GP length-scale bounds in task-parameter units (`None`: the framework's default,
    /// bounds from the library-wide task-parameter spread).
    pub length_scale_bounds: Option<(f64, f64)>,
    /// The GP hyperparameter mode (`None`: the framework's default, one set per Θ entry shared
    /// by the library, Eq. (14)).
    pub hyper_mode: Option<fw::HyperMode>,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            n_components: 3,
            seed: 7,
            check_yumi: true,
            length_scale_bounds: None,
            hyper_mode: None,
        }
    }
}

/// Progress events of a run (the binary turns them into a progress bar).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// A method finished training.
    Trained,
    /// One query was answered by every method.
    Query,
    /// The YuMi check of one query's trajectories finished.
    Checked,
}

/// Number of progress steps [`run`] reports for `s`.
pub fn n_steps(s: &Scenario, cfg: &RunConfig) -> u64 {
    let yumi = if cfg.check_yumi && s.workcell.is_some() {
        s.tests.len()
    } else {
        0
    };
    (2 + s.tests.len() + yumi) as u64
}

fn method_err(method: &str, s: &Scenario, e: impl std::fmt::Display) -> BenchError {
    BenchError::Method {
        method: method.into(),
        scenario: s.name.clone(),
        message: e.to_string(),
    }
}

/// Samples as an `n × (1 + dim)` matrix `[t, x…]`.
pub fn samples(traj: &Trajectory) -> DMatrix<f64> {
    let rows = traj.rows();
    let cols = rows.first().map_or(0, Vec::len);
    DMatrix::from_fn(rows.len(), cols, |i, j| rows[i][j])
}

/// The TP-GMM frame of one of our frames (time passes through unchanged).
pub fn tp_frame(f: &Frame, with_orientation: bool) -> TpFrame {
    let yaw = if with_orientation { f.yaw_rad } else { 0.0 };
    let p = &f.position;
    if p.len() == 2 {
        TpFrame::planar([p[0], p[1]], yaw)
    } else {
        let r =
            Matrix3::from_row_slice(&crate::geom::Frame::spatial(0.0, 0.0, 0.0, yaw).rotation());
        TpFrame::spatial_from_matrix([p[0], p[1], p[2]], &r)
    }
}

/// A result scored against the test's ground truth.
pub fn scored(
    method: &str,
    s: &Scenario,
    test_idx: usize,
    traj: Trajectory,
    std: Vec<Vec<f64>>,
) -> MethodResult {
    let test = &s.tests[test_idx];
    let error = rms_error(&traj, &test.truth);
    let end_error = dist(traj.end(), &test.true_target.position);
    let lateral_error = dist(&traj.end()[..2], &test.true_target.position[..2]);
    MethodResult {
        method: method.into(),
        traj,
        std,
        error,
        end_error,
        lateral_error,
        fallback: false,
        weights: Vec::new(),
        weight_identity_err: 0.0,
        feasibility: None,
    }
}

/// The TP-GMM baseline trained on every demonstration of every dataset (two frames: origin and
/// task frame), reproduced for each query. Returns one result per test and the timing.
///
/// # Errors
/// [`BenchError::Method`] if the fit or a reproduction fails.
pub fn run_tpgmm(s: &Scenario, cfg: &RunConfig) -> Result<(Vec<MethodResult>, Timing), BenchError> {
    let with_o = s.frames_have_orientation;
    let demos: Vec<TpDemonstration> = s
        .datasets
        .iter()
        .flat_map(|d| d.demos.iter())
        .map(|d| {
            TpDemonstration::new(
                samples(&d.traj),
                vec![tp_frame(&d.start, with_o), tp_frame(&d.target, with_o)],
            )
        })
        .collect();
    let params = {
        let mut p = TpGmmParams::default();
        p.n_components = cfg.n_components;
        p.seed = cfg.seed;
        p
    };
    let t0 = Instant::now();
    let model = params.fit(&demos).map_err(|e| method_err(TPGMM, s, e))?;
    let train_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t1 = Instant::now();
    let mut out = Vec::with_capacity(s.tests.len());
    for (i, test) in s.tests.iter().enumerate() {
        let frames = [
            tp_frame(&test.start, with_o),
            tp_frame(&test.target, with_o),
        ];
        let r = model
            .reproduce(&frames, &test.truth.t)
            .map_err(|e| method_err(TPGMM, s, e))?;
        let points = (0..r.n_steps())
            .map(|k| r.mean(k).iter().copied().collect())
            .collect();
        let std = (0..r.n_steps())
            .map(|k| {
                r.cov(k)
                    .diagonal()
                    .iter()
                    .map(|v| v.max(0.0).sqrt())
                    .collect()
            })
            .collect();
        out.push(scored(
            TPGMM,
            s,
            i,
            Trajectory {
                t: test.truth.t.clone(),
                points,
            },
            std,
        ));
    }
    let predict_ms_per_query = t1.elapsed().as_secs_f64() * 1e3 / s.tests.len().max(1) as f64;
    Ok((
        out,
        Timing {
            method: TPGMM.into(),
            train_ms,
            predict_ms_per_query,
        },
    ))
}

/// The framework's task-parameter vector `Q` of a frame: [`TaskEncoding::encode`], with positions
/// on a work surface expressed in centimetres so that `Q` is O(1–10) like the GP's length-scale
/// bounds expect (section 5.1's units are already O(1–10)).
pub fn task_params(s: &Scenario, f: &Frame) -> Vec<f64> {
    let q = s.encoding.encode(f);
    match s.encoding {
        TaskEncoding::PlanarPose => q,
        TaskEncoding::SurfacePosition | TaskEncoding::StartAndGoal => {
            q.into_iter().map(|v| 100.0 * v).collect()
        }
    }
}

/// The declared map from [`task_params`] to the task frame: origin `(Q₀, Q₁)` (for the
/// assembly tasks in cm, so scaled by 0.01 to metres; z is 0: the frames only translate), the
/// yaw from `(Q₂, Q₃) = (cos θ, sin θ)` on section 5.1 and none on the assembly tasks (their
/// orientation is not learned).
pub fn task_frame_map(s: &Scenario) -> fw::TaskFrameMap {
    match s.encoding {
        TaskEncoding::PlanarPose => {
            fw::TaskFrameMap::new(vec![0, 1], fw::Orientation::CosSin { cos: 2, sin: 3 })
        }
        TaskEncoding::SurfacePosition | TaskEncoding::StartAndGoal => {
            fw::TaskFrameMap::new(vec![0, 1], fw::Orientation::None).with_position_scale(0.01)
        }
    }
}

/// The framework's frame of one of our frames (yaw about the vertical).
pub fn fw_frame(f: &Frame) -> fw::Frame {
    fw::Frame::from_yaw(&f.position, f.yaw_rad)
}

/// The scenario's datasets as the framework's datasets, each demonstration with its start frame
/// as an explicit frame (the same in every demonstration: a candidate for Θ).
pub fn framework_datasets(s: &Scenario) -> Vec<fw::Dataset> {
    s.datasets
        .iter()
        .map(|d| {
            fw::Dataset::new(
                d.demos
                    .iter()
                    .map(|demo| {
                        fw::Demonstration::with_frames(
                            samples(&demo.traj),
                            task_params(s, &demo.target),
                            vec![fw_frame(&demo.start)],
                        )
                    })
                    .collect(),
            )
        })
        .collect()
}

/// The mp-bcm rule of one of our rule names.
pub fn rule_of(name: &str) -> FusionRule {
    match name {
        "PoE" => FusionRule::Poe,
        "gPoE" => FusionRule::Gpoe,
        "rBCM" => FusionRule::Rbcm,
        "GRBCM" => FusionRule::Grbcm,
        _ => FusionRule::Bcm,
    }
}

fn traj_of(t: &fw::Trajectory) -> (Trajectory, Vec<Vec<f64>>) {
    let n = t.mean.nrows();
    let points = (0..n)
        .map(|i| t.mean.row(i).iter().copied().collect())
        .collect();
    let std = t
        .cov
        .iter()
        .map(|c| c.diagonal().iter().map(|v| v.max(0.0).sqrt()).collect())
        .collect();
    (
        Trajectory {
            t: t.times.clone(),
            points,
        },
        std,
    )
}

/// Largest violation over the Θ entries of `Σ_k w_k + w_b = 1` (the weights of every rule,
/// including the base's, sum to one; see [`mpfuse::bcm::Fused::weights`]).
pub fn weight_identity_error(f: &mpfuse::bcm::Fused) -> f64 {
    let (m, p) = (f.n_experts(), f.n_outputs());
    (0..p)
        .map(|o| ((0..m).map(|k| f.weights[k * p + o]).sum::<f64>() + f.base_weight[o] - 1.0).abs())
        .fold(0.0, f64::max)
}

/// The framework's answers for every test: per test the experts' own predictions and one result
/// per fusion rule; plus one timing per rule.
///
/// # Errors
/// [`BenchError::Method`] when training or a prediction fails.
#[allow(clippy::type_complexity)]
pub fn run_framework(
    s: &Scenario,
    cfg: &RunConfig,
    progress: &mut dyn FnMut(Step),
) -> Result<
    (
        Vec<(Vec<ExpertView>, Vec<MethodResult>)>,
        Vec<Timing>,
        Vec<ExpertFit>,
    ),
    BenchError,
> {
    let datasets = framework_datasets(s);
    let mut params = {
        let mut p = LibraryParams::new(cfg.n_components);
        p.seed = cfg.seed;
        p.task_frame = Some(task_frame_map(s));
        p
    };
    if let Some(b) = cfg.length_scale_bounds {
        params.gp.length_scale_bounds = b;
        params.gp.length_scale_policy = fw::LengthScaleBounds::Fixed;
    }
    if let Some(h) = cfg.hyper_mode {
        params.hyper_mode = h;
    }
    let t0 = Instant::now();
    let lib = Library::train(&params, &datasets).map_err(|e| method_err("framework", s, e))?;
    let train_ms = t0.elapsed().as_secs_f64() * 1e3;
    let comm_params = {
        let mut p = params;
        p.communication = Some(CommunicationParams::new(
            CommunicationParams::default().n_demos,
            cfg.seed,
        ));
        p
    };
    let t0 = Instant::now();
    let lib_comm =
        Library::train(&comm_params, &datasets).map_err(|e| method_err("GRBCM", s, e))?;
    let train_comm_ms = t0.elapsed().as_secs_f64() * 1e3;
    progress(Step::Trained);
    let mut predict_ms = [0.0; FUSION_RULES.len()];
    let mut out = Vec::with_capacity(s.tests.len());
    for (i, test) in s.tests.iter().enumerate() {
        let q = task_params(s, &test.target);
        let grid = TimeGrid::Given(test.truth.t.clone());
        let mut methods = Vec::with_capacity(FUSION_RULES.len());
        let mut bcm_experts = Vec::new();
        for (r, name) in FUSION_RULES.iter().enumerate() {
            let rule = rule_of(name);
            let l = if rule == FusionRule::Grbcm {
                &lib_comm
            } else {
                &lib
            };
            let opts = PredictOptions::new(rule).with_times(grid.clone());
            let t1 = Instant::now();
            let pred = l.predict(&q, &opts).map_err(|e| method_err(name, s, e))?;
            predict_ms[r] += t1.elapsed().as_secs_f64() * 1e3;
            let (traj, std) = traj_of(&pred.trajectory);
            let mut m = scored(name, s, i, traj, std);
            m.fallback = pred.fusion.n_fallback() > 0;
            m.weights = pred.experts.iter().map(|e| e.coefficient).collect();
            m.weight_identity_err = weight_identity_error(&pred.fusion);
            if rule == FusionRule::Bcm {
                bcm_experts = pred.experts.clone();
            }
            methods.push(m);
        }
        let experts = (0..lib.n_experts())
            .map(|k| {
                let (_, t) = lib
                    .predict_expert(k, &q, &grid)
                    .map_err(|e| method_err("expert", s, e))?;
                let (traj, _) = traj_of(&t);
                let error = rms_error(&traj, &test.truth);
                Ok(ExpertView {
                    dataset: s.datasets[k].name.clone(),
                    traj,
                    interval: bcm_experts.get(k).map_or(f64::NAN, |e| e.interval_95),
                    prior_interval: bcm_experts.get(k).map_or(f64::NAN, |e| {
                        let n = e.prior_variances.len().max(1) as f64;
                        1.96 * (e.prior_variances.iter().sum::<f64>() / n).sqrt()
                    }),
                    weight: bcm_experts.get(k).map_or(f64::NAN, |e| e.weight),
                    coefficient: bcm_experts.get(k).map_or(f64::NAN, |e| e.coefficient),
                    information_share: bcm_experts.get(k).map_or(f64::NAN, |e| e.information_share),
                    error,
                })
            })
            .collect::<Result<Vec<_>, BenchError>>()?;
        out.push((experts, methods));
        progress(Step::Query);
    }
    let n = s.tests.len().max(1) as f64;
    let timings = FUSION_RULES
        .iter()
        .enumerate()
        .map(|(r, name)| Timing {
            method: (*name).into(),
            train_ms: if *name == "GRBCM" {
                train_comm_ms
            } else {
                train_ms
            },
            predict_ms_per_query: predict_ms[r] / n,
        })
        .collect();
    let fits = (0..lib.n_experts())
        .map(|k| {
            // The first GP's (the only one for the paper's joint GP; Θ entry 0 per entry).
            let h = lib.experts()[k].hyperparameters()[0];
            ExpertFit {
                dataset: s.datasets[k].name.clone(),
                length_scales: h.length_scales.clone(),
                signal_variance: h.signal_variance,
                noise_variance: h.noise_variance,
                log_marginal_likelihood: lib
                    .report()
                    .log_marginal_likelihood
                    .get(k)
                    .copied()
                    .unwrap_or(f64::NAN),
            }
        })
        .collect();
    Ok((out, timings, fits))
}

/// The paper-faithful preset ([`LibraryParams::paper`], BCM) on every test: the row
/// kept next to the default configuration's rules in every table.
///
/// # Errors
/// [`BenchError::Method`] when training or a prediction fails.
pub fn run_paper_bcm(
    s: &Scenario,
    cfg: &RunConfig,
) -> Result<(Vec<MethodResult>, Timing), BenchError> {
    let datasets = framework_datasets(s);
    let params = {
        let mut p = LibraryParams::paper(cfg.n_components);
        p.seed = cfg.seed;
        p.task_frame = Some(task_frame_map(s));
        p
    };
    let t0 = Instant::now();
    let lib = Library::train(&params, &datasets).map_err(|e| method_err(PAPER_BCM, s, e))?;
    let train_ms = t0.elapsed().as_secs_f64() * 1e3;
    let t1 = Instant::now();
    let mut out = Vec::with_capacity(s.tests.len());
    for (i, test) in s.tests.iter().enumerate() {
        let opts =
            PredictOptions::new(FusionRule::Bcm).with_times(TimeGrid::Given(test.truth.t.clone()));
        let pred = lib
            .predict(&task_params(s, &test.target), &opts)
            .map_err(|e| method_err(PAPER_BCM, s, e))?;
        let (traj, std) = traj_of(&pred.trajectory);
        let mut m = scored(PAPER_BCM, s, i, traj, std);
        m.fallback = pred.fusion.n_fallback() > 0;
        m.weights = pred.experts.iter().map(|e| e.coefficient).collect();
        m.weight_identity_err = weight_identity_error(&pred.fusion);
        out.push(m);
    }
    let predict_ms_per_query = t1.elapsed().as_secs_f64() * 1e3 / s.tests.len().max(1) as f64;
    Ok((
        out,
        Timing {
            method: PAPER_BCM.into(),
            train_ms,
            predict_ms_per_query,
        },
    ))
}

/// The work cell as a yumi-kin scene (boxes in `yumi_body`).
pub fn scene_of(w: &Workcell) -> Scene {
    Scene {
        name: "mp-bench work cell".into(),
        frame: yumi::SCENE_FRAME.into(),
        boxes: w
            .obstacles
            .iter()
            .map(|b| SceneBox {
                name: b.name.clone(),
                center_m: b.centre,
                size_m: b.half_extents.map(|h| 2.0 * h),
                rpy_rad: [0.0; 3],
                touch_links: b.touch_links.clone(),
            })
            .collect(),
    }
}

/// Checks one trajectory on the YuMi: TCP pointing down with yaw `tool_yaw_rad` at every
/// waypoint, warm-started IK, self- and work-cell collisions (yumi-kin's `check_trajectory`).
///
/// # Errors
/// [`BenchError::Method`] when the check itself fails (non-finite waypoints, invalid scene).
pub fn check_on_yumi(
    y: &Yumi,
    arm: Arm,
    scene: &Scene,
    traj: &Trajectory,
    tool_yaw_rad: f64,
) -> Result<Feasibility, BenchError> {
    let wps: Vec<Waypoint> = traj
        .points
        .iter()
        .map(|p| {
            Waypoint::pose(&yumi::tcp_pointing_down(
                nalgebra::Vector3::new(p[0], p[1], p[2]),
                tool_yaw_rad,
            ))
        })
        .collect();
    let r = y
        .check_trajectory(arm, &wps, scene, &CheckOptions::default())
        .map_err(|e| BenchError::Method {
            method: "yumi".into(),
            scenario: scene.name.clone(),
            message: e.to_string(),
        })?;
    let (min_clearance_m, closest_pair) = r
        .min_clearance
        .as_ref()
        .map_or((f64::INFINITY, String::new()), |(_, c)| {
            (c.distance_m, format!("{}–{}", c.body_a, c.body_b))
        });
    Ok(Feasibility {
        reachable: r.n_reached == r.n_waypoints
            && r.max_joint_step_rad <= r.joint_step_threshold_rad,
        collision_free: r.n_in_collision == 0,
        n_unreachable: r.n_waypoints - r.n_reached,
        max_position_err_m: r.max_position_error_m,
        min_clearance_m,
        closest_pair,
        max_joint_step_rad: r.max_joint_step_rad,
    })
}

/// Checks every method's trajectory of every query of an assembly scenario on the YuMi.
///
/// # Errors
/// [`BenchError::Method`] if the YuMi model cannot be loaded or a check fails.
pub fn check_all(
    s: &Scenario,
    queries: &mut [QueryResult],
    progress: &mut dyn FnMut(Step),
) -> Result<(), BenchError> {
    let Some(w) = &s.workcell else { return Ok(()) };
    let y = Yumi::new().map_err(|e| method_err("yumi", s, e))?;
    let arm = match w.arm {
        ArmSide::Left => Arm::Left,
        ArmSide::Right => Arm::Right,
    };
    let scene = scene_of(w);
    for q in queries.iter_mut() {
        let yaw = s.tests[q.test_idx].tool_yaw_rad;
        for m in &mut q.methods {
            m.feasibility = Some(check_on_yumi(&y, arm, &scene, &m.traj, yaw)?);
        }
        progress(Step::Checked);
    }
    Ok(())
}

/// Runs every method on `s` and collects the outcome; `progress` is called after each [`Step`].
///
/// # Errors
/// [`BenchError::Method`] when a method fails on the scenario.
pub fn run(
    s: &Scenario,
    cfg: &RunConfig,
    progress: &mut dyn FnMut(Step),
) -> Result<Outcome, BenchError> {
    let (tp, tp_time) = run_tpgmm(s, cfg)?;
    progress(Step::Trained);
    let (fw, fw_times, expert_fits) = run_framework(s, cfg, progress)?;
    let (paper, paper_time) = run_paper_bcm(s, cfg)?;
    let mut timings = vec![tp_time];
    timings.extend(fw_times);
    timings.push(paper_time);
    let mut queries: Vec<QueryResult> = s
        .tests
        .iter()
        .zip(tp)
        .zip(fw)
        .zip(paper)
        .enumerate()
        .map(|(i, (((test, tpr), (experts, rules)), paper))| {
            let mut methods = vec![tpr];
            methods.extend(rules);
            methods.push(paper);
            QueryResult {
                test_idx: i,
                label: test.label.clone(),
                experts,
                methods,
            }
        })
        .collect();
    if cfg.check_yumi {
        check_all(s, &mut queries, progress)?;
    }
    Ok(Outcome {
        scenario: s.name.clone(),
        unit: s.unit.clone(),
        queries,
        timings,
        expert_fits,
    })
}
