//! Pick-and-place where the start **and** the goal vary and the shape changes with the task
//! (issue 20): four datasets of five 3-D demonstrations, each dataset placing into its own region
//! of the table from starts spread over a pick area.
//!
//! **Model** (metres, 3-D, the table top at `z = 0`). A task is a start `s = (s_x, s_y, 0)` and a
//! goal `g = (g_x, g_y, 0)`. The hand moves horizontally from `s` to `g` with a minimum-jerk
//! timing `m(t)` and lifts on the way: `z(t) = h · sin(π m(t))` with the lift `h = lift_base +
//! lift_gain · ‖g − s‖` growing with the length of the move — so the path is not a rigid copy of
//! one demonstration moved by a frame, in either frame. That is the noise-free truth.
//! **Noise** of a demonstration (as the clustered scenario's): a time warp `t ↦ t^γ`, `γ ~ U(1 −
//! w, 1 + w)`; a smooth wobble `Σ_{j≤3} a_j sin(jπt)` per axis (zero at both ends); an end-point
//! error `N(0, σ_e² I)` in x and y fading in with `m(t)`; tremor `N(0, σ_t²)` on interior
//! samples.
//! **Datasets.** Dataset `k` draws its goals within `±goal_half_width` of `goal_centre(k)` (a
//! 2 × 2 grid) and its starts within `±start_half_width` of the pick area's centre.
//! **Tests**: goals halfway between two neighbouring goal regions and at the grid's centre, with
//! starts drawn in the pick area (interpolation in both frames at once).
//! The task vector is `(g_x, g_y, s_x, s_y)`; the goal is the declared task frame, the start a
//! second frame of every demonstration (TP-GMM uses both; the framework's task frame is one frame
//! only, so it sees the start through the task vector).

use chacha20::ChaCha8Rng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use super::{
    Dataset, Demo, Scenario, TaskEncoding, TestCase, Trajectory, Wobble, min_jerk, normal,
    time_grid, uniform,
};
use crate::geom::Frame;

/// Parameters of the pick-and-place generator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PickPlaceConfig {
    /// RNG seed.
    pub seed: u64,
    /// Datasets (goal regions, default 4, a 2 × 2 grid).
    pub n_datasets: usize,
    /// Demonstrations per dataset (default 5).
    pub n_demos: usize,
    /// Samples per trajectory (default 100).
    pub n_steps: usize,
    /// Centre of the pick area (m, default (0.35, −0.25)).
    pub start_centre: [f64; 2],
    /// Half width of the pick area (m, default 0.05).
    pub start_half_width: f64,
    /// Half width of a goal region (m, default 0.02).
    pub goal_half_width: f64,
    /// Lift at zero distance (m, default 0.03).
    pub lift_base: f64,
    /// Lift per metre of horizontal move (default 0.25).
    pub lift_gain: f64,
    /// Half width `w` of the time-warp exponent interval (default 0.05).
    pub time_warp: f64,
    /// Wobble `σ_w` (m, default 0.006).
    pub wobble_sigma: f64,
    /// End-point noise `σ_e` per horizontal axis (m, default 0.0005).
    pub end_sigma: f64,
    /// Tremor `σ_t` (m, default 0.0002).
    pub tremor_sigma: f64,
    /// Test queries (default 5: four between neighbouring regions, one at the grid's centre).
    pub n_tests: usize,
}

impl Default for PickPlaceConfig {
    fn default() -> Self {
        Self {
            seed: 20,
            n_datasets: 4,
            n_demos: 5,
            n_steps: 100,
            start_centre: [0.35, -0.25],
            start_half_width: 0.05,
            goal_half_width: 0.02,
            lift_base: 0.03,
            lift_gain: 0.25,
            time_warp: 0.05,
            wobble_sigma: 0.006,
            end_sigma: 0.0005,
            tremor_sigma: 0.0002,
            n_tests: 5,
        }
    }
}

/// Centre of goal region `k`: a 2 × 2 grid, `x ∈ {0.30, 0.45}`, `y ∈ {0.05, 0.20}` (m), then
/// further rows for more datasets.
pub fn goal_centre(k: usize) -> [f64; 2] {
    let col = (k % 2) as f64;
    let row = (k / 2) as f64;
    [0.30 + 0.15 * col, 0.05 + 0.15 * row]
}

fn frame(x: f64, y: f64) -> Frame {
    Frame {
        position: vec![x, y, 0.0],
        yaw_rad: 0.0,
    }
}

/// Position at normalised time `t` of the noise-free move from `start` to `goal`.
pub fn point(cfg: &PickPlaceConfig, start: &Frame, goal: &Frame, t: f64) -> [f64; 3] {
    let (s, g) = (&start.position, &goal.position);
    let m = min_jerk(t);
    let len = ((g[0] - s[0]).powi(2) + (g[1] - s[1]).powi(2)).sqrt();
    let lift = cfg.lift_base + cfg.lift_gain * len;
    [
        s[0] + m * (g[0] - s[0]),
        s[1] + m * (g[1] - s[1]),
        lift * (std::f64::consts::PI * m).sin(),
    ]
}

/// The noise-free trajectory from `start` to `goal` (the ground truth).
pub fn truth(cfg: &PickPlaceConfig, start: &Frame, goal: &Frame) -> Trajectory {
    let t = time_grid(cfg.n_steps);
    let points = t
        .iter()
        .map(|&s| point(cfg, start, goal, s).to_vec())
        .collect();
    Trajectory { t, points }
}

fn demonstrate(
    rng: &mut ChaCha8Rng,
    cfg: &PickPlaceConfig,
    start: &Frame,
    goal: &Frame,
) -> Trajectory {
    let gamma = uniform(rng, 1.0 - cfg.time_warp, 1.0 + cfg.time_warp);
    let wobble = Wobble::draw(rng, 3, 3, cfg.wobble_sigma);
    let end = [
        cfg.end_sigma * normal(rng),
        cfg.end_sigma * normal(rng),
        0.0,
    ];
    let t = time_grid(cfg.n_steps);
    let n = t.len();
    let points = t
        .iter()
        .enumerate()
        .map(|(i, &s)| {
            let p = point(cfg, start, goal, s.powf(gamma));
            let fade = min_jerk(s);
            let interior = i > 0 && i + 1 < n;
            (0..3)
                .map(|a| {
                    let tremor = if interior {
                        cfg.tremor_sigma * normal(rng)
                    } else {
                        0.0
                    };
                    p[a] + wobble.at(a, s) + fade * end[a] + tremor
                })
                .collect()
        })
        .collect();
    Trajectory { t, points }
}

fn draw_start(rng: &mut ChaCha8Rng, cfg: &PickPlaceConfig) -> Frame {
    let [cx, cy] = cfg.start_centre;
    let w = cfg.start_half_width;
    frame(uniform(rng, cx - w, cx + w), uniform(rng, cy - w, cy + w))
}

/// The scenario (deterministic for a config).
pub fn generate(cfg: &PickPlaceConfig) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let datasets = (0..cfg.n_datasets)
        .map(|k| {
            let [gx, gy] = goal_centre(k);
            let w = cfg.goal_half_width;
            let demos = (0..cfg.n_demos)
                .map(|_| {
                    let start = draw_start(&mut rng, cfg);
                    let goal = frame(
                        uniform(&mut rng, gx - w, gx + w),
                        uniform(&mut rng, gy - w, gy + w),
                    );
                    Demo {
                        traj: demonstrate(&mut rng, cfg, &start, &goal),
                        start,
                        target: goal,
                    }
                })
                .collect();
            Dataset {
                name: format!("G{}", k + 1),
                demos,
            }
        })
        .collect();
    // Tests: between neighbouring regions (k, k+1 in a row; k, k+2 in a column), then the centre.
    let mut goals: Vec<[f64; 2]> = Vec::new();
    for k in 0..cfg.n_datasets {
        for j in [k + 1, k + 2] {
            let same_row = j == k + 1 && k % 2 == 0;
            let same_col = j == k + 2;
            if j < cfg.n_datasets && (same_row || same_col) {
                let (a, b) = (goal_centre(k), goal_centre(j));
                goals.push([(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0]);
            }
        }
    }
    let n = cfg.n_datasets.max(1) as f64;
    goals.push([
        (0..cfg.n_datasets).map(|k| goal_centre(k)[0]).sum::<f64>() / n,
        (0..cfg.n_datasets).map(|k| goal_centre(k)[1]).sum::<f64>() / n,
    ]);
    let tests = goals
        .into_iter()
        .take(cfg.n_tests)
        .enumerate()
        .map(|(i, [x, y])| {
            let start = draw_start(&mut rng, cfg);
            let goal = frame(x, y);
            TestCase {
                label: format!("T{}", i + 1),
                target_idx: i,
                truth: truth(cfg, &start, &goal),
                start,
                target: goal.clone(),
                true_target: goal,
                tool_yaw_rad: 0.0,
            }
        })
        .collect();
    Scenario {
        name: "pickplace".into(),
        dim: 3,
        unit: "m".into(),
        encoding: TaskEncoding::StartAndGoal,
        frames_have_orientation: false,
        datasets,
        tests,
        workcell: None,
    }
}
