//! Nutplate picking (section 5.2, Table 1, Figs. 14–16): six nutplates located by a camera, picked
//! by the YuMi's right arm.
//!
//! **Camera calibration.** The paper's camera reports `(u, v)` in mm and `α` in degrees in its own
//! frame (Table 1). We state the checkerboard calibration as the rigid transform
//! `p_robot = R (u, v, 0)ᵀ/1000 + t` with `R = R₀ · R_z(δ)`, `R₀` the camera looking straight down
//! with its x axis along the robot's −y and its y axis along the robot's −x
//! (`R₀ = [[0, −1, 0], [−1, 0, 0], [0, 0, −1]]`), a residual calibration yaw `δ = 0.6°`, and
//! `t = (0.362, −0.235, −0.070)` m in `yumi_body`, which puts the Table 1 centroid at the centre
//! (0.35, −0.20) of yumi-kin's nutplate board; z is the pick height of the TCP, 20 mm above the
//! board's top face (−0.090), so that the fingertips (21.7 mm beyond the TCP) just reach it. A nutplate at angle `α` points along `R (cos α, sin α, 0)ᵀ` in the robot frame.
//! **Demonstrations**: `n_groups` groups (one per cell of a 3 × 2 grid over the board, in camera
//! coordinates), each `n_demos` hand-guided demonstrations to points drawn within ±`cell_half_width`
//! of the cell centre, with the hand-guiding noise of [`super::pick`]. **Queries**: the six Table 1
//! points, each measured `n_trials` times with camera noise (`vision_sigma_mm` on u and v,
//! `vision_sigma_deg` on α): the methods see the measurement, the error is taken against the true
//! point, so it includes the vision error as in the paper's Fig. 16.

use chacha20::ChaCha8Rng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use super::pick::{
    HandNoise, PickMotion, assembly_scenario, demonstrate, draw_bias, pick_trajectory,
};
use super::{
    ArmSide, BoxObstacle, Dataset, Demo, Scenario, TestCase, Workcell, finger_links, normal,
    table_box, uniform,
};
use crate::geom::{Frame, Rigid3};

/// The paper's Table 1: `(u mm, v mm, α deg)` of the six nutplates in the camera frame.
pub const TABLE1: [[f64; 3]; 6] = [
    [-34.465, 12.137, -4.035],
    [-71.713, -1.833, 6.909],
    [9.729, -1.043, -19.725],
    [-26.218, -27.360, 10.943],
    [-68.619, 40.482, -13.712],
    [-16.294, 52.771, -11.322],
];

/// Parameters of the nutplate scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NutplateConfig {
    /// RNG seed.
    pub seed: u64,
    /// Camera-to-robot calibration (see the module docs).
    pub calibration: Rigid3,
    /// Home point of the tool centre point (m).
    pub home: [f64; 3],
    /// Number of demonstration groups (≤ 6 distinct cells; more wrap around).
    pub n_groups: usize,
    /// Demonstrations per group.
    pub n_demos: usize,
    /// Half width of a group's cell (mm, camera frame).
    pub cell_half_width_mm: f64,
    /// Camera measurements per nutplate.
    pub n_trials: usize,
    /// Camera position noise (mm, per axis).
    pub vision_sigma_mm: f64,
    /// Camera angle noise (deg).
    pub vision_sigma_deg: f64,
    /// The pick motion.
    pub motion: PickMotion,
    /// The hand-guiding noise.
    pub noise: HandNoise,
}

/// The stated calibration `robot_from_camera` (module docs).
pub fn default_calibration() -> Rigid3 {
    let r0 = [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]];
    Rigid3 {
        rotation: Rigid3::mul(r0, Rigid3::rot_z(0.6f64.to_radians())),
        translation: [0.362, -0.235, -0.070],
    }
}

impl Default for NutplateConfig {
    fn default() -> Self {
        Self {
            seed: 16,
            calibration: default_calibration(),
            home: [0.30, -0.10, 0.05],
            n_groups: 6,
            n_demos: 4,
            cell_half_width_mm: 20.0,
            n_trials: 5,
            vision_sigma_mm: 0.05,
            vision_sigma_deg: 0.3,
            motion: PickMotion::default(),
            noise: HandNoise::default(),
        }
    }
}

/// Centre of demonstration cell `k` in camera coordinates (mm): 3 columns in u, 2 rows in v;
/// with the default half width of 20 mm the cells tile `u ∈ [−82, 22]`, `v ∈ [−30, 60]`, which
/// holds every Table 1 point.
pub fn cell_centre_mm(k: usize) -> [f64; 2] {
    let col = (k % 3) as f64;
    let row = ((k / 3) % 2) as f64;
    [-62.0 + 32.0 * col, -10.0 + 50.0 * row]
}

/// Maps a camera measurement `(u mm, v mm, α deg)` to a robot-frame pick frame.
pub fn camera_to_robot(cal: &Rigid3, uva: [f64; 3]) -> Frame {
    let p = cal.apply([uva[0] / 1000.0, uva[1] / 1000.0, 0.0]);
    let a = uva[2].to_radians();
    let d = cal.rotate([a.cos(), a.sin(), 0.0]);
    Frame::spatial(p[0], p[1], p[2], d[1].atan2(d[0]))
}

/// The nutplate board (160 × 120 × 10 mm on the table, as yumi-kin's default cell, centred
/// under the Table 1 points) and the table as obstacles.
pub fn workcell(cfg: &NutplateConfig) -> Workcell {
    let c = cfg.calibration.apply([-0.0346, 0.0125, 0.0]);
    Workcell {
        arm: ArmSide::Right,
        obstacles: vec![
            table_box(),
            BoxObstacle {
                name: "nutplate_board".into(),
                centre: [c[0], c[1], -0.095],
                half_extents: [0.08, 0.06, 0.005],
                touch_links: finger_links(),
            },
        ],
    }
}

/// Generates the nutplate scenario.
pub fn generate(cfg: &NutplateConfig) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let start = Frame::spatial(cfg.home[0], cfg.home[1], cfg.home[2], 0.0);
    let pos3 = |f: &Frame| [f.position[0], f.position[1], f.position[2]];
    let datasets = (0..cfg.n_groups)
        .map(|g| {
            let c = cell_centre_mm(g);
            let bias = draw_bias(&mut rng, &cfg.noise);
            let w = cfg.cell_half_width_mm;
            let demos = (0..cfg.n_demos)
                .map(|_| {
                    let uv = [
                        c[0] + uniform(&mut rng, -w, w),
                        c[1] + uniform(&mut rng, -w, w),
                    ];
                    let f = camera_to_robot(&cfg.calibration, [uv[0], uv[1], 0.0]);
                    let goal = pos3(&f);
                    let traj = demonstrate(&mut rng, &cfg.motion, &cfg.noise, cfg.home, goal, bias);
                    Demo {
                        traj,
                        start: start.clone(),
                        target: Frame::spatial(goal[0], goal[1], goal[2], 0.0),
                    }
                })
                .collect();
            Dataset {
                name: format!("G{}", g + 1),
                demos,
            }
        })
        .collect();
    let mut tests = Vec::new();
    for (i, uva) in TABLE1.iter().enumerate() {
        let truth_frame = camera_to_robot(&cfg.calibration, *uva);
        let goal = pos3(&truth_frame);
        for trial in 0..cfg.n_trials {
            let measured = [
                uva[0] + cfg.vision_sigma_mm * normal(&mut rng),
                uva[1] + cfg.vision_sigma_mm * normal(&mut rng),
                uva[2] + cfg.vision_sigma_deg * normal(&mut rng),
            ];
            let m = camera_to_robot(&cfg.calibration, measured);
            tests.push(TestCase {
                label: format!("P{} trial {}", i + 1, trial + 1),
                target_idx: i,
                start: start.clone(),
                target: Frame::spatial(m.position[0], m.position[1], m.position[2], 0.0),
                true_target: Frame::spatial(goal[0], goal[1], goal[2], 0.0),
                truth: pick_trajectory(&cfg.motion, cfg.home, goal),
                tool_yaw_rad: m.yaw_rad,
            });
        }
    }
    assembly_scenario("nutplates", datasets, tests, workcell(cfg))
}
