//! Section 5.1 (Figs. 3–7): twelve planar movement-primitive datasets, four test task frames.
//!
//! **Model.** A trajectory from origin frame `O = (p₀, θ₀)` to task frame `T = (p₁, θ₁)` is the
//! cubic Hermite curve `p(t) = h₀₀(t)p₀ + h₁₀(t)m₀ + h₀₁(t)p₁ + h₁₁(t)m₁` with tangents
//! `m₀ = L(cos θ₀, sin θ₀)`, `m₁ = L(cos θ₁, sin θ₁)`, `L = |p₁ − p₀|`: it leaves the origin along
//! the origin frame's x axis and arrives along the task frame's x axis. This is the noise-free
//! ground truth of a frame. **Noise** of a demonstration: a smooth drift `Σ_{j≤3} a_j sin(jπt)` per
//! axis with `a_j ~ N(0, (σ_w/j)²)` (zero at both ends) plus white noise `N(0, σ_n²)` on every
//! interior sample. **Regions.** Dataset `k` draws its four task frames within `±region_half_width`
//! of a centre on a 4 × 3 grid in front of the origin, with an orientation `heading + offset_k ±
//! orient_jitter`, where `heading` points from the origin to the centre and `offset_k` is drawn once
//! per dataset; alone it generalises poorly outside its region. The test frames are drawn uniformly
//! over the grid, one per quadrant in turn (left/right × near/far) so that the four queries
//! probe different regions.

use chacha20::ChaCha8Rng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use super::{
    Dataset, Demo, Scenario, TaskEncoding, TestCase, Trajectory, Wobble, normal, time_grid, uniform,
};
use crate::geom::Frame;

/// Parameters of the section 5.1 generator (defaults: the paper's sizes, our noise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sec51Config {
    /// RNG seed; everything below is drawn from `ChaCha8Rng::seed_from_u64(seed)`.
    pub seed: u64,
    /// Number of datasets (paper: 12). At most 12 use distinct grid cells; more wrap around.
    pub n_datasets: usize,
    /// Demonstrations per dataset (paper: 4).
    pub n_demos: usize,
    /// Samples per trajectory.
    pub n_steps: usize,
    /// Number of test task frames (paper: 4).
    pub n_tests: usize,
    /// Half width of a dataset's square region of task-frame positions (units).
    pub region_half_width: f64,
    /// Largest per-dataset orientation offset from the heading (rad).
    pub max_orient_offset: f64,
    /// Orientation jitter of a demonstration around its dataset's orientation (rad).
    pub orient_jitter: f64,
    /// Drift amplitude `σ_w` (units).
    pub wobble_sigma: f64,
    /// White noise `σ_n` (units).
    pub white_sigma: f64,
}

impl Default for Sec51Config {
    fn default() -> Self {
        Self {
            seed: 51,
            n_datasets: 12,
            n_demos: 4,
            n_steps: 100,
            n_tests: 4,
            region_half_width: 1.25,
            max_orient_offset: 35f64.to_radians(),
            orient_jitter: 10f64.to_radians(),
            wobble_sigma: 0.15,
            white_sigma: 0.02,
        }
    }
}

/// The common origin frame: at the world origin, pointing along +y.
pub fn origin_frame() -> Frame {
    Frame::planar(0.0, 0.0, std::f64::consts::FRAC_PI_2)
}

/// Centre of grid cell `k` (4 columns × 3 rows in front of the origin).
pub fn region_centre(k: usize) -> [f64; 2] {
    let col = k % 4;
    let row = (k / 4) % 3;
    [-7.5 + 5.0 * col as f64, 6.0 + 4.0 * row as f64]
}

/// The noise-free trajectory from `start` to `target` (the ground truth), `n_steps` samples.
pub fn hermite(start: &Frame, target: &Frame, n_steps: usize) -> Trajectory {
    let t = time_grid(n_steps);
    let (p0, p1) = (&start.position, &target.position);
    let len = crate::geom::dist(p0, p1);
    let m0 = start.x_axis().iter().map(|v| v * len).collect::<Vec<_>>();
    let m1 = target.x_axis().iter().map(|v| v * len).collect::<Vec<_>>();
    let points = t
        .iter()
        .map(|&s| {
            let (s2, s3) = (s * s, s * s * s);
            let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
            let h10 = s3 - 2.0 * s2 + s;
            let h01 = -2.0 * s3 + 3.0 * s2;
            let h11 = s3 - s2;
            (0..2)
                .map(|a| h00 * p0[a] + h10 * m0[a] + h01 * p1[a] + h11 * m1[a])
                .collect()
        })
        .collect();
    Trajectory { t, points }
}

/// Generates the section 5.1 scenario.
pub fn generate(cfg: &Sec51Config) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let start = origin_frame();
    let heading = |c: [f64; 2]| c[1].atan2(c[0]);
    let datasets = (0..cfg.n_datasets)
        .map(|k| {
            let c = region_centre(k);
            let offset = uniform(&mut rng, -cfg.max_orient_offset, cfg.max_orient_offset);
            let demos = (0..cfg.n_demos)
                .map(|_| {
                    let w = cfg.region_half_width;
                    let target = Frame::planar(
                        c[0] + uniform(&mut rng, -w, w),
                        c[1] + uniform(&mut rng, -w, w),
                        heading(c)
                            + offset
                            + uniform(&mut rng, -cfg.orient_jitter, cfg.orient_jitter),
                    );
                    let mut traj = hermite(&start, &target, cfg.n_steps);
                    let wobble = Wobble::draw(&mut rng, 2, 3, cfg.wobble_sigma);
                    let n = traj.len();
                    for (i, (t, p)) in traj.t.iter().zip(traj.points.iter_mut()).enumerate() {
                        let interior = i > 0 && i + 1 < n;
                        for (a, v) in p.iter_mut().enumerate() {
                            *v += wobble.at(a, *t);
                            if interior {
                                *v += cfg.white_sigma * normal(&mut rng);
                            }
                        }
                    }
                    Demo {
                        traj,
                        start: start.clone(),
                        target,
                    }
                })
                .collect();
            Dataset {
                name: format!("D{}", k + 1),
                demos,
            }
        })
        .collect();
    let tests = (0..cfg.n_tests)
        .map(|i| {
            // One test frame per quadrant of the grid (left/right × near/far), in turn.
            let (xl, yl) = if i % 2 == 0 { (-8.5, -1.0) } else { (1.0, 8.5) };
            let (y0, y1) = if (i / 2) % 2 == 0 {
                (5.5, 9.5)
            } else {
                (10.0, 14.0)
            };
            let p = [uniform(&mut rng, xl, yl), uniform(&mut rng, y0, y1)];
            let th = heading(p) + uniform(&mut rng, -cfg.max_orient_offset, cfg.max_orient_offset);
            let target = Frame::planar(p[0], p[1], th);
            TestCase {
                label: format!("T{}", i + 1),
                target_idx: i,
                start: start.clone(),
                truth: hermite(&start, &target, cfg.n_steps),
                true_target: target.clone(),
                target,
                tool_yaw_rad: th,
            }
        })
        .collect();
    Scenario {
        name: "sec51".into(),
        dim: 2,
        unit: "unit".into(),
        encoding: TaskEncoding::PlanarPose,
        frames_have_orientation: true,
        datasets,
        tests,
        workcell: None,
    }
}
