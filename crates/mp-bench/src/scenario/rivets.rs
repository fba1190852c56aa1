//! Rivet picking (section 5.2, Figs. 10, 11 and 13): a rivet block with twelve 3 mm holes in front
//! of the YuMi's left arm, twelve groups of hand-guided demonstrations.
//!
//! **Geometry** (robot base frame `yumi_body`, metres; the table top is `z = −0.100`, see
//! `shared/reference/yumi/FACTS.md` §2 and §7): yumi-kin's default cell's 100 × 120 × 30 mm block centred at
//! `block_centre`, its holes on a 4 × 3 grid with `pitch` spacing; the pick point of a hole is the
//! rivet head, `pick_above_top` above the block's top face. The whole block lies inside the
//! left-arm pick box `x ∈ [0.20, 0.45]`, `y ∈ [−0.15, 0.40]`, `z ∈ [−0.08, 0.05]` of FACTS.md §7.
//! **Demonstrations**: group `g` has `n_demos` lead-through demonstrations from the home point, one
//! to each of the `n_demos` holes nearest to hole `g` (hole `g` first, ties by index), with the
//! hand-guiding noise of [`super::pick`] and one placement bias per group. So each group (dataset)
//! covers its own neighbourhood of the block. **Queries**: every hole, with the noise-free pick
//! motion to it as ground truth; the error that matters is at the end of the trajectory.

use chacha20::ChaCha8Rng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use super::pick::{
    HandNoise, PickMotion, assembly_scenario, demonstrate, draw_bias, pick_trajectory,
};
use super::{
    ArmSide, BoxObstacle, Dataset, Demo, Scenario, TestCase, Workcell, finger_links, table_box,
};
use crate::geom::Frame;

/// Parameters of the rivet scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RivetConfig {
    /// RNG seed.
    pub seed: u64,
    /// Centre of the block's top face (m, `yumi_body`).
    pub block_centre: [f64; 3],
    /// Hole spacing (m).
    pub pitch: f64,
    /// Height of the pick point above the top face (m).
    pub pick_above_top: f64,
    /// Home point of the tool centre point (m).
    pub home: [f64; 3],
    /// Number of demonstration groups (≤ 12, one per hole).
    pub n_groups: usize,
    /// Demonstrations per group (≤ 12).
    pub n_demos: usize,
    /// The pick motion.
    pub motion: PickMotion,
    /// The hand-guiding noise.
    pub noise: HandNoise,
}

impl Default for RivetConfig {
    fn default() -> Self {
        Self {
            seed: 11,
            block_centre: [0.35, 0.20, -0.07],
            pitch: 0.018,
            pick_above_top: 0.030,
            home: [0.30, 0.06, 0.05],
            n_groups: 12,
            n_demos: 4,
            motion: PickMotion::default(),
            noise: HandNoise::default(),
        }
    }
}

/// Number of holes in the block.
pub const N_HOLES: usize = 12;
/// Hole diameter (m), as in the paper's Fig. 10.
pub const HOLE_DIAMETER: f64 = 0.003;

/// Pick point of hole `i` (row-major over 4 columns in x, 3 rows in y).
pub fn hole(cfg: &RivetConfig, i: usize) -> [f64; 3] {
    let col = (i % 4) as f64 - 1.5;
    let row = (i / 4) as f64 - 1.0;
    [
        cfg.block_centre[0] + col * cfg.pitch,
        cfg.block_centre[1] + row * cfg.pitch,
        cfg.block_centre[2] + cfg.pick_above_top,
    ]
}

/// The `n` holes nearest to hole `g`, hole `g` first, ties broken by index.
pub fn group_holes(g: usize, n: usize) -> Vec<usize> {
    let pos = |i: usize| ((i % 4) as i64, (i / 4) as i64);
    let (cg, rg) = pos(g);
    let mut idx: Vec<usize> = (0..N_HOLES).collect();
    idx.sort_by_key(|&i| {
        let (c, r) = pos(i);
        ((c - cg).pow(2) + (r - rg).pow(2), i)
    });
    idx.truncate(n.min(N_HOLES));
    idx
}

/// The rivet block and the table as obstacles (the block is 30 mm tall, standing on the table).
pub fn workcell(cfg: &RivetConfig) -> Workcell {
    let c = cfg.block_centre;
    Workcell {
        arm: ArmSide::Left,
        obstacles: vec![
            table_box(),
            BoxObstacle {
                name: "rivet_block".into(),
                centre: [c[0], c[1], c[2] - 0.015],
                half_extents: [0.05, 0.06, 0.015],
                touch_links: finger_links(),
            },
        ],
    }
}

/// Generates the rivet scenario.
pub fn generate(cfg: &RivetConfig) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let start = Frame::spatial(cfg.home[0], cfg.home[1], cfg.home[2], 0.0);
    let frame_of = |p: [f64; 3]| Frame::spatial(p[0], p[1], p[2], 0.0);
    let datasets = (0..cfg.n_groups.min(N_HOLES))
        .map(|g| {
            let bias = draw_bias(&mut rng, &cfg.noise);
            let demos = group_holes(g, cfg.n_demos)
                .into_iter()
                .map(|h| {
                    let goal = hole(cfg, h);
                    let traj = demonstrate(&mut rng, &cfg.motion, &cfg.noise, cfg.home, goal, bias);
                    Demo {
                        traj,
                        start: start.clone(),
                        target: frame_of(goal),
                    }
                })
                .collect();
            Dataset {
                name: format!("G{}", g + 1),
                demos,
            }
        })
        .collect();
    let tests = (0..N_HOLES)
        .map(|h| {
            let goal = hole(cfg, h);
            TestCase {
                label: format!("hole {}", h + 1),
                target_idx: h,
                start: start.clone(),
                target: frame_of(goal),
                true_target: frame_of(goal),
                truth: pick_trajectory(&cfg.motion, cfg.home, goal),
                tool_yaw_rad: 0.0,
            }
        })
        .collect();
    assembly_scenario("rivets", datasets, tests, workcell(cfg))
}
