//! Issue 21's orientation scenarios: picking libraries whose tool tilts on the approach by an
//! angle that grows with the move's horizontal length and arrives turned to the part's yaw (half
//! of the recorded quaternions with the opposite sign, 0.3° orientation noise, 0.5 mm position
//! noise). Four geometries ([`OrientationScenario`]):
//! - **tilting picks**: six pick locations on a plane, the part's yaw in the task;
//! - **rivets**: the rivet block of section 5.2 (twelve holes, twelve groups of four
//!   demonstrations to the four nearest holes, from the left arm's home); the tool turns to face
//!   along its approach, so the orientation is a function of the hole's position alone, which is
//!   the whole task (`[x, y, z]`);
//! - **nutplates**: the six nutplates of Table 1 through the stated camera calibration, six cells
//!   of demonstrations with nutplate angles within ±25°, the part's yaw in the task;
//! - **clustered 3-D**: eight clusters of five demonstrations at the corners of a box of goals
//!   (they differ in height too), tests inside the box between the clusters.
//!
//! The default framework (BCM) against TP-GMM with orientation (`mp_tpgmm::PoseTpGmm`, start
//! and goal frames, K = 5) and contextual ProMP over position + quaternion
//! (`mp_promp::ContextualPoseProMp`, 20 weights per output), on test frames nobody
//! demonstrated (the rivets: every hole, as section 5.2): position RMS (mm), angular RMS over
//! time and end orientation error (degrees).
//! What it leaves out: the YuMi's reach (the `check` command's job) and real recordings.

use std::f64::consts::PI;

use chacha20::ChaCha8Rng;
use mpfuse::framework::{
    Dataset, Demonstration, FusionRule, Library, LibraryParams, Orientation, PredictOptions,
    TaskFrameMap, TimeGrid,
};
use mpfuse::gmm::manifold::Quat;
use nalgebra::{DMatrix, Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::BenchError;
use crate::scenario::{nutplates, rivets};

const N: usize = 50;

/// The geometry of an orientation scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum OrientationScenario {
    /// Six pick locations on a plane, the part's yaw in the task.
    TiltingPicks,
    /// The rivet block: the tool faces along its approach (no yaw in the task).
    Rivets,
    /// The six nutplates of Table 1, the part's yaw in the task.
    Nutplates,
    /// Eight clusters of goals at the corners of a 3-D box.
    Clustered,
}

impl OrientationScenario {
    /// Every scenario, in the order of the tables.
    pub const ALL: [OrientationScenario; 4] = [
        OrientationScenario::TiltingPicks,
        OrientationScenario::Rivets,
        OrientationScenario::Nutplates,
        OrientationScenario::Clustered,
    ];

    /// The scenario's identifier in the checks (`orient`, `orient-rivets`, …).
    pub fn id(self) -> &'static str {
        match self {
            OrientationScenario::TiltingPicks => "orient",
            OrientationScenario::Rivets => "orient-rivets",
            OrientationScenario::Nutplates => "orient-nutplates",
            OrientationScenario::Clustered => "orient-clustered",
        }
    }

    /// A title for tables and figures.
    pub fn title(self) -> &'static str {
        match self {
            OrientationScenario::TiltingPicks => "tilting picks, 6 datasets × 4 demonstrations",
            OrientationScenario::Rivets => {
                "rivets, 12 groups × 4 demonstrations, the tool facing its approach"
            }
            OrientationScenario::Nutplates => "nutplates, 6 cells × 4 demonstrations",
            OrientationScenario::Clustered => "clustered 3-D, 8 clusters × 5 demonstrations",
        }
    }

    /// Parses an identifier of [`OrientationScenario::id`].
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.id() == s)
    }
}

/// A pick: where the tool goes and the part's yaw there.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pick {
    goal: [f64; 3],
    psi: f64,
}

/// A scenario's motion: the start of every pick, the lift on the way, the tilt per metre.
#[derive(Debug, Clone, Copy)]
struct Motion {
    start: [f64; 3],
    lift: f64,
    tilt_per_m: f64,
}

fn axis_angle(axis: [f64; 3], angle: f64) -> Quat {
    let a = Vector3::from(axis).normalize();
    let (s, c) = (0.5 * angle).sin_cos();
    Quat::try_new([c, s * a[0], s * a[1], s * a[2]]).expect("a unit axis gives a unit quaternion")
}

fn yaw(psi: f64) -> Quat {
    axis_angle([0.0, 0.0, 1.0], psi)
}

fn down() -> Quat {
    axis_angle([1.0, 0.0, 0.0], PI)
}

impl Motion {
    /// The true pose at phase `s` of the pick `k`.
    fn truth(&self, k: &Pick, s: f64) -> ([f64; 3], Quat) {
        let m = s * s * (3.0 - 2.0 * s);
        let st = self.start;
        let pos = [
            st[0] + (k.goal[0] - st[0]) * m,
            st[1] + (k.goal[1] - st[1]) * m,
            st[2] + (k.goal[2] - st[2]) * m + self.lift * (PI * s).sin(),
        ];
        let dist = ((k.goal[0] - st[0]).powi(2) + (k.goal[1] - st[1]).powi(2)).sqrt();
        let tilt = self.tilt_per_m * dist * (PI * s).sin();
        (
            pos,
            yaw(k.psi * m) * down() * axis_angle([0.0, 1.0, 0.0], tilt),
        )
    }

    fn demo(&self, k: &Pick, rng: &mut ChaCha8Rng) -> Recording {
        let mut samples = DMatrix::zeros(N, 4);
        let mut quats = Vec::with_capacity(N);
        for i in 0..N {
            let s = i as f64 / (N - 1) as f64;
            let (p, q) = self.truth(k, s);
            samples[(i, 0)] = s;
            for j in 0..3 {
                samples[(i, j + 1)] = p[j] + rng.random_range(-5e-4..5e-4);
            }
            let ax = [
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ];
            let noisy = q * axis_angle(ax, rng.random_range(0.0..0.3f64).to_radians());
            // Half of the samples with the opposite sign, as a recorder may write them.
            let q = if rng.random_range(0.0..1.0) < 0.5 {
                noisy.neg()
            } else {
                noisy
            };
            quats.push(q.as_array());
        }
        (samples, quats)
    }
}

/// A recorded demonstration: samples `[t, x, y, z]` and one quaternion per sample.
type Recording = (DMatrix<f64>, Vec<[f64; 4]>);

/// A scenario laid out: its motion, the demonstrated picks per dataset, the test picks, and how
/// a pick becomes the task vector `Q`.
struct Layout {
    motion: Motion,
    groups: Vec<Vec<(Pick, Recording)>>,
    tests: Vec<Pick>,
    /// `Q = [x, y, (z,) (cos ψ, sin ψ)]`.
    with_z: bool,
    with_yaw: bool,
}

impl Layout {
    fn task(&self, k: &Pick) -> Vec<f64> {
        let mut q = vec![k.goal[0], k.goal[1]];
        if self.with_z {
            q.push(k.goal[2]);
        }
        if self.with_yaw {
            q.extend([k.psi.cos(), k.psi.sin()]);
        }
        q
    }

    fn frame_map(&self) -> TaskFrameMap {
        let (position, next) = if self.with_z {
            (vec![0, 1, 2], 3)
        } else {
            (vec![0, 1], 2)
        };
        let orientation = if self.with_yaw {
            Orientation::CosSin {
                cos: next,
                sin: next + 1,
            }
        } else {
            Orientation::None
        };
        TaskFrameMap::new(position, orientation)
    }
}

fn layout(kind: OrientationScenario, rng: &mut ChaCha8Rng) -> Layout {
    match kind {
        OrientationScenario::TiltingPicks => {
            let motion = Motion {
                start: [0.20, 0.0, 0.30],
                lift: 0.04,
                tilt_per_m: 1.5,
            };
            let centres = [
                (0.30, -0.20, 0.3),
                (0.45, -0.10, -0.4),
                (0.50, 0.10, 0.9),
                (0.35, 0.20, 1.4),
                (0.40, 0.0, 0.1),
                (0.55, -0.25, -0.9),
            ];
            let groups = centres
                .iter()
                .map(|&(cx, cy, cpsi)| {
                    (0..4)
                        .map(|_| {
                            let k = Pick {
                                goal: [
                                    cx + rng.random_range(-0.03..0.03),
                                    cy + rng.random_range(-0.03..0.03),
                                    0.05,
                                ],
                                psi: cpsi + rng.random_range(-0.2..0.2),
                            };
                            (k, motion.demo(&k, rng))
                        })
                        .collect()
                })
                .collect();
            let tests = (0..12)
                .map(|_| Pick {
                    goal: [
                        rng.random_range(0.32..0.52),
                        rng.random_range(-0.18..0.15),
                        0.05,
                    ],
                    psi: rng.random_range(-0.6..1.2),
                })
                .collect();
            Layout {
                motion,
                groups,
                tests,
                with_z: false,
                with_yaw: true,
            }
        }
        OrientationScenario::Rivets => {
            let cfg = rivets::RivetConfig::default();
            let motion = Motion {
                start: cfg.home,
                lift: 0.03,
                tilt_per_m: 1.5,
            };
            // The tool faces along its approach: the yaw follows from where the hole is.
            let pick = |h: usize| {
                let goal = rivets::hole(&cfg, h);
                let psi = (goal[1] - cfg.home[1]).atan2(goal[0] - cfg.home[0]);
                Pick { goal, psi }
            };
            let groups = (0..rivets::N_HOLES)
                .map(|g| {
                    rivets::group_holes(g, 4)
                        .into_iter()
                        .map(|h| {
                            let k = pick(h);
                            (k, motion.demo(&k, rng))
                        })
                        .collect()
                })
                .collect();
            Layout {
                motion,
                groups,
                tests: (0..rivets::N_HOLES).map(pick).collect(),
                with_z: true,
                with_yaw: false,
            }
        }
        OrientationScenario::Nutplates => {
            let cfg = nutplates::NutplateConfig::default();
            let motion = Motion {
                start: cfg.home,
                lift: 0.03,
                tilt_per_m: 1.5,
            };
            let pick = |uva: [f64; 3]| {
                let f = nutplates::camera_to_robot(&cfg.calibration, uva);
                Pick {
                    goal: [f.position[0], f.position[1], f.position[2]],
                    psi: f.yaw_rad,
                }
            };
            let w = cfg.cell_half_width_mm;
            let groups = (0..6)
                .map(|g| {
                    let c = nutplates::cell_centre_mm(g);
                    (0..4)
                        .map(|_| {
                            let k = pick([
                                c[0] + rng.random_range(-w..w),
                                c[1] + rng.random_range(-w..w),
                                rng.random_range(-25.0..25.0),
                            ]);
                            (k, motion.demo(&k, rng))
                        })
                        .collect()
                })
                .collect();
            Layout {
                motion,
                groups,
                tests: nutplates::TABLE1.iter().map(|&uva| pick(uva)).collect(),
                with_z: true,
                with_yaw: true,
            }
        }
        OrientationScenario::Clustered => {
            let motion = Motion {
                start: [0.25, 0.0, 0.25],
                lift: 0.04,
                tilt_per_m: 1.2,
            };
            let groups = (0..8)
                .map(|c| {
                    let centre = [
                        if c & 1 == 0 { 0.35 } else { 0.50 },
                        if c & 2 == 0 { -0.20 } else { 0.20 },
                        if c & 4 == 0 { -0.05 } else { 0.05 },
                    ];
                    let cpsi = -0.8 + 0.25 * c as f64;
                    (0..5)
                        .map(|_| {
                            let k = Pick {
                                goal: [
                                    centre[0] + rng.random_range(-0.03..0.03),
                                    centre[1] + rng.random_range(-0.03..0.03),
                                    centre[2] + rng.random_range(-0.02..0.02),
                                ],
                                psi: cpsi + rng.random_range(-0.25..0.25),
                            };
                            (k, motion.demo(&k, rng))
                        })
                        .collect()
                })
                .collect();
            let tests = (0..12)
                .map(|_| Pick {
                    goal: [
                        rng.random_range(0.37..0.48),
                        rng.random_range(-0.17..0.17),
                        rng.random_range(-0.04..0.04),
                    ],
                    psi: rng.random_range(-0.7..0.9),
                })
                .collect();
            Layout {
                motion,
                groups,
                tests,
                with_z: true,
                with_yaw: true,
            }
        }
    }
}

/// One method's errors per test frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    /// The method.
    pub name: String,
    /// Position RMS over time per test frame, mm.
    pub pos_mm: Vec<f64>,
    /// Angular RMS over time per test frame, degrees.
    pub ang_deg: Vec<f64>,
    /// End orientation error per test frame, degrees.
    pub end_deg: Vec<f64>,
    /// Angular error at each of the 50 phases, mean over the test frames, degrees.
    pub phase_deg: Vec<f64>,
    /// Test frames the method failed on (with the first error).
    pub failed: Option<String>,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn worst(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, f64::max)
}

impl Scores {
    fn new(name: &str) -> Self {
        Self {
            name: name.into(),
            pos_mm: Vec::new(),
            ang_deg: Vec::new(),
            end_deg: Vec::new(),
            phase_deg: vec![0.0; N],
            failed: None,
        }
    }

    /// Mean angular RMS, degrees.
    pub fn mean_angle(&self) -> f64 {
        mean(&self.ang_deg)
    }

    /// Mean end orientation error, degrees.
    pub fn mean_end(&self) -> f64 {
        mean(&self.end_deg)
    }

    /// Worst end orientation error, degrees.
    pub fn worst_end(&self) -> f64 {
        worst(&self.end_deg)
    }

    fn push(&mut self, motion: &Motion, k: &Pick, pos: &[[f64; 3]], quats: &[Quat]) {
        let (mut p2, mut a2) = (0.0, 0.0);
        let n_before = self.ang_deg.len() as f64;
        for i in 0..N {
            let (p, q) = motion.truth(k, i as f64 / (N - 1) as f64);
            p2 += (0..3).map(|j| (pos[i][j] - p[j]).powi(2)).sum::<f64>();
            let a = quats[i].angle_to(&q);
            a2 += a * a;
            // The running mean over the test frames pushed so far.
            self.phase_deg[i] = (self.phase_deg[i] * n_before + a.to_degrees()) / (n_before + 1.0);
        }
        self.pos_mm.push((p2 / N as f64).sqrt() * 1e3);
        self.ang_deg.push((a2 / N as f64).sqrt().to_degrees());
        self.end_deg
            .push(quats[N - 1].angle_to(&motion.truth(k, 1.0).1).to_degrees());
    }

    fn line(&self) -> String {
        match &self.failed {
            Some(e) => format!("| {} | failed: {e} | | |", self.name),
            None => format!(
                "| {} | {:.2} | {:.3} / {:.3} | {:.3} / {:.3} |",
                self.name,
                mean(&self.pos_mm),
                mean(&self.ang_deg),
                worst(&self.ang_deg),
                mean(&self.end_deg),
                worst(&self.end_deg)
            ),
        }
    }
}

/// The scenario's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrientationReport {
    /// The scenario.
    pub scenario: OrientationScenario,
    /// The seed of the data.
    pub seed: u64,
    /// Test frames.
    pub n_tests: usize,
    /// Training time of the default, ms.
    pub train_ms: f64,
    /// Largest `|‖q‖ − 1|` of the default's predicted quaternions.
    pub max_unit_error: f64,
    /// The default, TP-GMM, contextual ProMP.
    pub methods: Vec<Scores>,
    /// The tangent-space fusion's approximation, per test frame and view: the angle (degrees)
    /// between the committee's fused end orientation (BCM in the tangent space at the view's
    /// reference, what the framework does) and the same experts' orientations fused on S³
    /// with the same per-entry weights (iterated to a fixed point, [`manifold_fusion`]).
    pub fusion_gap_deg: Vec<f64>,
}

/// Row names.
pub const DEFAULT: &str = "default (BCM)";
/// TP-GMM's row.
pub const TPGMM: &str = "TP-GMM with orientation, K = 5";
/// Contextual ProMP's row.
pub const PROMP: &str = "contextual ProMP, 20 weights";

impl OrientationReport {
    /// A method's scores.
    pub fn method(&self, name: &str) -> Option<&Scores> {
        self.methods.iter().find(|m| m.name == name)
    }

    /// The Markdown table.
    pub fn markdown(&self) -> String {
        let mut s = format!(
            "**Orientation (issue 21): {}, {} test frames, seed {}; the default trained in {:.1} ms**\n\n",
            self.scenario.title(),
            self.n_tests,
            self.seed,
            self.train_ms
        );
        s.push_str("| method | position RMS [mm] | angular RMS mean / worst [°] | end orientation mean / worst [°] |\n|---|---|---|---|\n");
        for m in &self.methods {
            s.push_str(&m.line());
            s.push('\n');
        }
        s.push_str(&format!(
            "\nTangent-space fusion against fusion on S³ (end orientation, both views, every test frame): mean {:.2e}°, largest {:.2e}°.\n",
            mean(&self.fusion_gap_deg),
            worst(&self.fusion_gap_deg)
        ));
        s
    }

    /// Issue 21's targets on this scenario.
    pub fn checks(&self) -> Vec<crate::accuracy::Check> {
        let scenario = self.scenario.id().to_string();
        let mut out = Vec::new();
        let Some(d) = self.method(DEFAULT) else {
            return out;
        };
        for other in [TPGMM, PROMP] {
            let Some(o) = self.method(other) else {
                continue;
            };
            let ok = o.failed.is_none();
            out.push(crate::accuracy::Check {
                scenario: scenario.clone(),
                target: format!("mean angular RMS better than {other}"),
                measured: format!("{:.3}° vs {:.3}°", d.mean_angle(), o.mean_angle()),
                pass: Some(ok && d.mean_angle() < o.mean_angle()),
            });
            out.push(crate::accuracy::Check {
                scenario: scenario.clone(),
                target: format!("mean end orientation error better than {other}"),
                measured: format!("{:.3}° vs {:.3}°", d.mean_end(), o.mean_end()),
                pass: Some(ok && d.mean_end() < o.mean_end()),
            });
        }
        out.push(crate::accuracy::Check {
            scenario: scenario.clone(),
            target: "mean end orientation error ≤ 0.5°, worst ≤ 1°".into(),
            measured: format!("{:.3}° / {:.3}°", d.mean_end(), d.worst_end()),
            pass: Some(d.mean_end() <= 0.5 && d.worst_end() <= 1.0),
        });
        out.push(crate::accuracy::Check {
            scenario,
            target: "every predicted quaternion unit to 1e-12".into(),
            measured: format!("largest |‖q‖ − 1| {:.1e}", self.max_unit_error),
            pass: Some(self.max_unit_error <= 1e-12),
        });
        out
    }
}

fn tp_frame(p: [f64; 3], psi: f64) -> mpfuse::tpgmm::Frame {
    let r = Matrix3::new(
        psi.cos(),
        -psi.sin(),
        0.0,
        psi.sin(),
        psi.cos(),
        0.0,
        0.0,
        0.0,
        1.0,
    );
    mpfuse::tpgmm::Frame::spatial_from_matrix(p, &r)
}

/// Runs the tilting picks with data seed `seed` ([`run_scenario`]).
///
/// # Errors
/// As [`run_scenario`].
pub fn run(seed: u64) -> Result<OrientationReport, BenchError> {
    run_scenario(OrientationScenario::TiltingPicks, seed)
}

/// Runs every scenario of [`OrientationScenario::ALL`] with data seed `seed`.
///
/// # Errors
/// As [`run_scenario`].
pub fn run_all(seed: u64) -> Result<Vec<OrientationReport>, BenchError> {
    OrientationScenario::ALL
        .into_iter()
        .map(|k| run_scenario(k, seed))
        .collect()
}

/// Runs scenario `kind` with data seed `seed`.
///
/// # Errors
/// [`BenchError::Method`] if the default framework fails (the baselines' failures are
/// recorded in their rows).
pub fn run_scenario(kind: OrientationScenario, seed: u64) -> Result<OrientationReport, BenchError> {
    let fail = |e: String| BenchError::Method {
        method: DEFAULT.into(),
        scenario: kind.id().into(),
        message: e,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let lay = layout(kind, &mut rng);
    let motion = lay.motion;
    let mut datasets = Vec::new();
    let mut flat = Vec::new();
    for group in &lay.groups {
        let mut demos = Vec::new();
        for (k, (samples, quats)) in group {
            flat.push((samples.clone(), quats.clone(), *k));
            demos.push(
                Demonstration::new(samples.clone(), lay.task(k)).with_orientation(quats.clone()),
            );
        }
        datasets.push(Dataset::new(demos));
    }
    let tests = &lay.tests;
    let times: Vec<f64> = (0..N).map(|i| i as f64 / (N - 1) as f64).collect();

    // The default framework.
    let mut params = LibraryParams::new(3);
    params.task_frame = Some(lay.frame_map());
    let t0 = std::time::Instant::now();
    let lib = Library::train(&params, &datasets).map_err(|e| fail(e.to_string()))?;
    let train_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut fw = Scores::new(DEFAULT);
    let mut fusion_gap_deg = Vec::new();
    let mut max_unit_error: f64 = 0.0;
    let opts = PredictOptions::new(FusionRule::Bcm).with_times(TimeGrid::Given(times.clone()));
    for k in tests {
        let p = lib
            .predict(&lay.task(k), &opts)
            .map_err(|e| fail(e.to_string()))?;
        let pos: Vec<[f64; 3]> = (0..N)
            .map(|i| {
                let r = p.trajectory.mean.row(i);
                [r[0], r[1], r[2]]
            })
            .collect();
        fusion_gap_deg.extend(fusion_gaps(&lib, &p).map_err(fail)?);
        let o = p
            .trajectory
            .orientation
            .as_ref()
            .ok_or_else(|| fail("no orientation in the prediction".into()))?;
        let q: Vec<Quat> = o
            .quats
            .iter()
            .map(|q| Quat::try_new(*q).map_err(|e| fail(e.to_string())))
            .collect::<Result<_, _>>()?;
        for qq in &o.quats {
            let n: f64 = qq.iter().map(|v| v * v).sum::<f64>().sqrt();
            max_unit_error = max_unit_error.max((n - 1.0).abs());
        }
        fw.push(&motion, k, &pos, &q);
    }

    // TP-GMM with orientation: a start frame and the part's frame.
    let demos: Vec<mpfuse::tpgmm::PoseDemonstration> = flat
        .iter()
        .map(|(s, q, k)| {
            mpfuse::tpgmm::PoseDemonstration::new(
                s.clone(),
                q.clone(),
                vec![tp_frame(motion.start, 0.0), tp_frame(k.goal, k.psi)],
            )
        })
        .collect();
    let mut tp = Scores::new(TPGMM);
    match mpfuse::tpgmm::PoseTpGmmParams::new(5).fit(&demos) {
        Ok(model) => {
            for k in tests {
                let frames = [tp_frame(motion.start, 0.0), tp_frame(k.goal, k.psi)];
                match model.reproduce(&frames, &times) {
                    Ok(r) => {
                        let pos: Vec<[f64; 3]> = (0..N)
                            .map(|i| {
                                let p = r.position(i);
                                [p[0], p[1], p[2]]
                            })
                            .collect();
                        let q: Vec<Quat> = (0..N).map(|i| r.quat(i)).collect();
                        tp.push(&motion, k, &pos, &q);
                    }
                    Err(e) => {
                        tp.failed.get_or_insert(e.to_string());
                    }
                }
            }
        }
        Err(e) => tp.failed = Some(e.to_string()),
    }

    // Contextual ProMP over position + quaternion.
    let samples: Vec<DMatrix<f64>> = flat.iter().map(|f| f.0.clone()).collect();
    let quats: Vec<DMatrix<f64>> = flat
        .iter()
        .map(|f| DMatrix::from_fn(N, 4, |i, j| f.1[i][j]))
        .collect();
    let contexts: Vec<Vec<f64>> = flat.iter().map(|f| lay.task(&f.2)).collect();
    let mut pm = Scores::new(PROMP);
    let pp = mpfuse::promp::ProMpParams::new(20);
    match mpfuse::promp::ContextualPoseProMp::fit(&pp, &samples, &quats, &contexts) {
        Ok(model) => {
            for k in tests {
                let p = match model.predict(&lay.task(k), &times) {
                    Ok(p) => p,
                    Err(e) => {
                        pm.failed.get_or_insert(e.to_string());
                        continue;
                    }
                };
                let pos: Vec<[f64; 3]> = p.positions.iter().map(|v| [v[0], v[1], v[2]]).collect();
                match p
                    .quaternions
                    .iter()
                    .map(|q| Quat::try_new(*q))
                    .collect::<Result<Vec<Quat>, _>>()
                {
                    Ok(q) => pm.push(&motion, k, &pos, &q),
                    Err(e) => {
                        pm.failed.get_or_insert(e.to_string());
                    }
                }
            }
        }
        Err(e) => pm.failed = Some(e.to_string()),
    }

    Ok(OrientationReport {
        scenario: kind,
        seed,
        n_tests: tests.len(),
        train_ms,
        max_unit_error,
        methods: vec![fw, tp, pm],
        fusion_gap_deg,
    })
}

/// The committee's fusion of the end orientation, in the tangent space (as predicted) and on
/// S³ ([`manifold_fusion`] with the same weights), per view: the angle between the two, degrees.
fn fusion_gaps(lib: &Library, p: &mpfuse::framework::Prediction) -> Result<Vec<f64>, String> {
    let codec = lib.orientation().ok_or("no orientation codec")?;
    let tc = lib.codec();
    let (k, dim, block) = (tc.n_components, tc.dim, tc.block_len());
    let plen = lib.theta_len();
    let n_views = codec.n_dims() / 3;
    let refs: Vec<[f64; 4]> = std::iter::once(codec.reference)
        .chain(codec.task_reference)
        .collect();
    let mut out = Vec::new();
    for (v, r) in refs.iter().enumerate().take(n_views) {
        let reference = Quat::try_new(*r).map_err(|e| e.to_string())?;
        // The last component's mean: entries `1 + t, positions…, ω…` of its block.
        let at = (k - 1) * block + 1 + dim - codec.n_dims() + 3 * v;
        let omega = |theta: &[f64]| Vector3::new(theta[at], theta[at + 1], theta[at + 2]);
        let fused = exp_at(&reference, &omega(&p.theta));
        let mut qs = Vec::new();
        let mut ws = Vec::new();
        let mut wsum = Vector3::zeros();
        for (e, ex) in p.experts.iter().enumerate() {
            let w = Vector3::from_fn(|j, _| p.fusion.weights[e * plen + at + j]);
            qs.push(exp_at(&reference, &omega(&ex.theta)));
            ws.push(w);
            wsum += w;
        }
        // The base (the prior: the trend at Q*), recovered from the fused mean.
        let wb = Vector3::from_fn(|j, _| p.fusion.base_weight[at + j]);
        if wb.abs().max() > 1e-12 {
            let mut m = omega(&p.theta);
            for (ex, w) in p.experts.iter().zip(&ws) {
                m -= w.component_mul(&omega(&ex.theta));
            }
            qs.push(exp_at(&reference, &m.component_div(&wb)));
            ws.push(wb);
        }
        let on_manifold = manifold_fusion(&qs, &ws, fused)?;
        out.push(fused.angle_to(&on_manifold).to_degrees());
    }
    Ok(out)
}

fn exp_at(r: &Quat, u: &Vector3<f64>) -> Quat {
    mpfuse::gmm::manifold::exp_map(r, u)
}

/// The fixed point `m = exp_m(Σ_i W_i log_m(q_i))` of per-axis weights `W_i` (summing to one per
/// axis, possibly negative, as BCM's), from `start`: the committee's fusion carried out on S³.
///
/// # Errors
/// When it does not converge in 100 iterations.
pub fn manifold_fusion(qs: &[Quat], ws: &[Vector3<f64>], start: Quat) -> Result<Quat, String> {
    let mut m = start;
    for _ in 0..100 {
        let mut step = Vector3::zeros();
        for (q, w) in qs.iter().zip(ws) {
            step += w.component_mul(&mpfuse::gmm::manifold::log_map(&m, q));
        }
        m = exp_at(&m, &step);
        if step.norm() < 1e-14 {
            return Ok(m);
        }
    }
    Err("the fusion on S³ did not converge".into())
}

/// The figure of the orientation scenarios: per scenario, the angular error (degrees, mean over
/// the test frames) at each phase, for the default (green), TP-GMM (grey) and contextual ProMP
/// (blue); one panel per scenario, written as SVG.
///
/// # Errors
/// [`BenchError::Plot`] when the file cannot be drawn or written.
pub fn plot_phase_errors(
    reports: &[OrientationReport],
    path: &std::path::Path,
) -> Result<(), BenchError> {
    phase_inner(reports, path).map_err(|e| BenchError::Plot {
        figure: "orientation".into(),
        message: e.to_string(),
    })
}

fn phase_inner(
    reports: &[OrientationReport],
    path: &std::path::Path,
) -> Result<(), Box<dyn std::error::Error>> {
    use mpfuse::plot::{BLUE_BAR, GREEN, GREY};
    use plotters::prelude::*;
    let rows = reports.len().div_ceil(2).max(1) as u32;
    let root = SVGBackend::new(path, (1100, 320 * rows + 40)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, body) = root.split_vertically(40);
    top.draw(&Text::new(
        "Orientation: angular error over the phase [°], mean over the test frames: default (green), TP-GMM (grey), contextual ProMP (blue)",
        (10, 12),
        ("sans-serif", 16),
    ))?;
    let panels = body.split_evenly((rows as usize, 2));
    for (r, area) in reports.iter().zip(panels) {
        let ymax = r
            .methods
            .iter()
            .flat_map(|m| m.phase_deg.iter().copied())
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max)
            .max(1e-3)
            * 1.05;
        let mut chart = ChartBuilder::on(&area)
            .caption(r.scenario.title(), ("sans-serif", 14))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(45)
            .build_cartesian_2d(0.0..1.0, 0.0..ymax)?;
        chart
            .configure_mesh()
            .x_desc("phase")
            .y_desc("angle [°]")
            .draw()?;
        for m in &r.methods {
            if m.failed.is_some() {
                continue;
            }
            let colour = match m.name.as_str() {
                DEFAULT => GREEN,
                TPGMM => GREY,
                _ => BLUE_BAR,
            };
            let n = m.phase_deg.len().max(2);
            chart.draw_series(LineSeries::new(
                m.phase_deg
                    .iter()
                    .enumerate()
                    .map(|(i, v)| (i as f64 / (n - 1) as f64, *v)),
                colour.stroke_width(2),
            ))?;
        }
    }
    root.present()?;
    Ok(())
}
