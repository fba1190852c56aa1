//! Seeded generators of the paper's three experiments (section 5), of two scenarios of a different
//! character (clustered datasets, test frames outside every cluster; issue 12) and the data types
//! they share.
//!
//! Every generator is a pure function of its config (which holds the seed): the same config gives
//! bit-identical demonstrations. The models, the noise and the constants are documented in
//! `docs/experiments.md` and on each config field.

pub mod clustered;
pub mod nutplates;
pub mod pick;
pub mod pickplace;
pub mod rivets;
pub mod sec51;

use serde::{Deserialize, Serialize};

use crate::geom::Frame;

/// A sampled trajectory: time stamps and one position per time stamp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Time stamps, increasing, normalised to `[0, 1]`.
    pub t: Vec<f64>,
    /// Positions, one row per time stamp, each of the scenario's dimension.
    pub points: Vec<Vec<f64>>,
}

impl Trajectory {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True when the trajectory has no samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// The last position.
    ///
    /// # Panics
    /// If the trajectory is empty.
    pub fn end(&self) -> &[f64] {
        self.points.last().expect("non-empty trajectory")
    }

    /// Rows `[t, x, y(, z)]`, the layout the GMM crates fit.
    pub fn rows(&self) -> Vec<Vec<f64>> {
        self.t
            .iter()
            .zip(&self.points)
            .map(|(t, p)| std::iter::once(*t).chain(p.iter().copied()).collect())
            .collect()
    }
}

/// One demonstration: a trajectory from the start (origin) frame to the task frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Demo {
    /// The recorded (noisy) trajectory.
    pub traj: Trajectory,
    /// The origin frame (the paper's pink frame).
    pub start: Frame,
    /// The task frame (the paper's green frame).
    pub target: Frame,
}

/// A movement-primitive dataset: a few demonstrations in one region of task space.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    /// Short name used in tables and legends (`D1` … `D12`).
    pub name: String,
    /// The demonstrations.
    pub demos: Vec<Demo>,
}

/// A query: a desired task frame and the generator's noise-free trajectory for it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TestCase {
    /// Label used in tables (`T1`, `hole 3`, `P2 trial 1`).
    pub label: String,
    /// Index of the physical target this query belongs to (trials of one nutplate share it).
    pub target_idx: usize,
    /// Origin frame of the query.
    pub start: Frame,
    /// The task frame given to the methods (for nutplates: as measured by the camera).
    pub target: Frame,
    /// Where the target really is (differs from `target` only by the camera's measurement error).
    pub true_target: Frame,
    /// Noise-free trajectory of the generator for `true_target`.
    pub truth: Trajectory,
    /// Tool yaw about the vertical used for the YuMi check (rad, robot frame).
    pub tool_yaw_rad: f64,
}

/// How a task frame becomes the task-parameter vector `Q` of the GP experts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum TaskEncoding {
    /// `Q = (x, y, cos θ, sin θ)`: position and orientation of a planar frame (section 5.1).
    PlanarPose,
    /// `Q = (x, y)`: position on a horizontal work surface (rivet block, nutplate board); the
    /// height is fixed by the surface and orientation is not learned (as in the paper, §5.2).
    SurfacePosition,
    /// `Q = (g_x, g_y, s_x, s_y)`: the goal's and the start's positions on the work surface (the
    /// pick-and-place scenario of issue 20, where both vary); [`TaskEncoding::encode`] gives the
    /// goal part, [`TaskEncoding::encode_pair`] all of it.
    StartAndGoal,
}

impl TaskEncoding {
    /// The task-parameter vector of a query from `start` to `target`.
    pub fn encode_pair(self, start: &Frame, target: &Frame) -> Vec<f64> {
        let mut q = self.encode(target);
        if self == Self::StartAndGoal {
            q.extend([start.position[0], start.position[1]]);
        }
        q
    }

    /// The task-parameter vector of `frame` (for [`TaskEncoding::StartAndGoal`] its goal part).
    pub fn encode(self, frame: &Frame) -> Vec<f64> {
        match self {
            Self::PlanarPose => vec![
                frame.position[0],
                frame.position[1],
                frame.yaw_rad.cos(),
                frame.yaw_rad.sin(),
            ],
            Self::SurfacePosition | Self::StartAndGoal => {
                vec![frame.position[0], frame.position[1]]
            }
        }
    }
}

/// Which arm of the YuMi executes a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ArmSide {
    /// The left arm (+y): rivet block.
    Left,
    /// The right arm (−y): nutplate board.
    Right,
}

/// An axis-aligned box obstacle in the robot base frame (`yumi_body`), metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoxObstacle {
    /// Name shown in the collision report.
    pub name: String,
    /// Centre (m).
    pub centre: [f64; 3],
    /// Half extents (m).
    pub half_extents: [f64; 3],
    /// Robot links allowed to touch this box (the fingers on a fixture they pick from).
    pub touch_links: Vec<String>,
}

/// The finger links of both grippers (yumi-kin's names), allowed to touch part fixtures.
pub fn finger_links() -> Vec<String> {
    vec!["gripper_l_fingers".into(), "gripper_r_fingers".into()]
}

/// The table of yumi-kin's default cell: top at `z = −0.100` (FACTS.md §2).
pub fn table_box() -> BoxObstacle {
    BoxObstacle {
        name: "table".into(),
        centre: [0.2, 0.0, -0.115],
        half_extents: [0.6, 0.7, 0.015],
        touch_links: Vec::new(),
    }
}

/// The robot work cell of an assembly scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Workcell {
    /// Arm that executes the trajectories.
    pub arm: ArmSide,
    /// Obstacles besides the robot itself (the table is `z < -0.100`, given as a box too).
    pub obstacles: Vec<BoxObstacle>,
}

/// A complete experiment: datasets, queries, and how to read them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// Identifier (`sec51`, `rivets`, `nutplates`).
    pub name: String,
    /// Spatial dimension of the trajectories (2 or 3).
    pub dim: usize,
    /// Length unit of positions (`unit` for §5.1, `m` for the assembly tasks).
    pub unit: String,
    /// Task-parameter encoding used by the GP experts.
    pub encoding: TaskEncoding,
    /// Whether TP-GMM's task frame carries the orientation (false: position-only frames).
    pub frames_have_orientation: bool,
    /// The movement-primitive datasets.
    pub datasets: Vec<Dataset>,
    /// The queries.
    pub tests: Vec<TestCase>,
    /// The robot work cell, for the assembly scenarios.
    pub workcell: Option<Workcell>,
}

impl Scenario {
    /// Total number of demonstrations.
    pub fn n_demos(&self) -> usize {
        self.datasets.iter().map(|d| d.demos.len()).sum()
    }
}

/// Uniform time grid of `n` samples on `[0, 1]`.
pub fn time_grid(n: usize) -> Vec<f64> {
    let d = (n.max(2) - 1) as f64;
    (0..n).map(|i| i as f64 / d).collect()
}

/// Minimum-jerk profile `10s³ − 15s⁴ + 6s⁵` on `[0, 1]` (clamped outside).
pub fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// A smooth random perturbation `Σ_j a_j sin(jπt)` per axis that vanishes at `t = 0` and `t = 1`:
/// the slow drift of a hand-guided or sketched demonstration.
#[derive(Debug, Clone)]
pub struct Wobble {
    /// `coef[axis][j]`: amplitude of harmonic `j + 1`.
    coef: Vec<Vec<f64>>,
}

impl Wobble {
    /// Draws `n_harmonics` amplitudes per axis, harmonic `j` with standard deviation `sigma / j`.
    pub fn draw<R: rand::Rng>(rng: &mut R, dim: usize, n_harmonics: usize, sigma: f64) -> Self {
        let coef = (0..dim)
            .map(|_| {
                (1..=n_harmonics)
                    .map(|j| sigma / j as f64 * normal(rng))
                    .collect()
            })
            .collect();
        Self { coef }
    }

    /// The perturbation at time `t`, axis `axis`.
    pub fn at(&self, axis: usize, t: f64) -> f64 {
        self.coef[axis]
            .iter()
            .enumerate()
            .map(|(j, a)| a * ((j + 1) as f64 * std::f64::consts::PI * t).sin())
            .sum()
    }
}

/// One standard-normal draw.
pub fn normal<R: rand::Rng>(rng: &mut R) -> f64 {
    use rand::RngExt;
    rng.sample::<f64, _>(rand_distr::StandardNormal)
}

/// One uniform draw from `[lo, hi)`; `lo` when the interval is empty (a zero noise setting).
/// A draw is consumed either way, so zeroing one noise term does not shift the others.
pub fn uniform<R: rand::Rng>(rng: &mut R, lo: f64, hi: f64) -> f64 {
    use rand::RngExt;
    let u: f64 = rng.random_range(0.0..1.0);
    if hi > lo { lo + u * (hi - lo) } else { lo }
}

#[cfg(test)]
mod tests;
