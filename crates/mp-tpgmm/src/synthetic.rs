//! Seeded synthetic planar tasks for tests, examples and benchmarks: a path leaves a start frame
//! along its x-axis and reaches an end frame along its x-axis (a cubic Hermite curve), the
//! structure TP-GMM is designed to capture (Calinon 2016's two-frame examples).

use chacha20::ChaCha8Rng;
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};

use crate::{Frame, TpDemonstration};

/// A 2-D task: start and end frames (position, orientation).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarTask {
    /// Start frame origin.
    pub start_xy: [f64; 2],
    /// Start frame orientation (rad).
    pub start_angle_rad: f64,
    /// End frame origin.
    pub end_xy: [f64; 2],
    /// End frame orientation (rad).
    pub end_angle_rad: f64,
}

impl PlanarTask {
    /// The two task frames `[start, end]`.
    pub fn frames(&self) -> Vec<Frame> {
        vec![
            Frame::planar(self.start_xy, self.start_angle_rad),
            Frame::planar(self.end_xy, self.end_angle_rad),
        ]
    }

    /// The noise-free path at phase `t ∈ [0, 1]`: the cubic Hermite curve from `start_xy` to
    /// `end_xy` with tangents along each frame's x-axis, of length `|end − start|`.
    pub fn path(&self, t: f64) -> [f64; 2] {
        let (p0, p1) = (self.start_xy, self.end_xy);
        let len = ((p1[0] - p0[0]).powi(2) + (p1[1] - p0[1]).powi(2)).sqrt();
        let t0 = [
            len * self.start_angle_rad.cos(),
            len * self.start_angle_rad.sin(),
        ];
        let t1 = [
            len * self.end_angle_rad.cos(),
            len * self.end_angle_rad.sin(),
        ];
        let (t2, t3) = (t * t, t * t * t);
        let h00 = 2.0 * t3 - 3.0 * t2 + 1.0;
        let h10 = t3 - 2.0 * t2 + t;
        let h01 = -2.0 * t3 + 3.0 * t2;
        let h11 = t3 - t2;
        [0, 1].map(|i| h00 * p0[i] + h10 * t0[i] + h01 * p1[i] + h11 * t1[i])
    }

    /// A demonstration of `n_points ≥ 2` samples `[t, x, y]` at `t = i / (n_points − 1)`, with
    /// uniform noise in `±noise` on x and y.
    pub fn demonstration(
        &self,
        n_points: usize,
        noise: f64,
        rng: &mut ChaCha8Rng,
    ) -> TpDemonstration {
        let mut samples = DMatrix::zeros(n_points, 3);
        for i in 0..n_points {
            let t = i as f64 / (n_points.max(2) - 1) as f64;
            let p = self.path(t);
            samples[(i, 0)] = t;
            for c in 0..2 {
                let e = if noise > 0.0 {
                    rng.random_range(-noise..noise)
                } else {
                    0.0
                };
                samples[(i, c + 1)] = p[c] + e;
            }
        }
        TpDemonstration::new(samples, self.frames())
    }
}

/// `n` random tasks: start near the origin (±0.2·spread, angle ±0.5·spread rad), end near
/// (1, 0.5) (±0.2·spread, angle ±0.5·spread rad). `spread > 0`.
pub fn random_tasks(n: usize, spread: f64, seed: u64) -> Vec<PlanarTask> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (p, a) = (0.2 * spread, 0.5 * spread);
    (0..n)
        .map(|_| PlanarTask {
            start_xy: [rng.random_range(-p..p), rng.random_range(-p..p)],
            start_angle_rad: rng.random_range(-a..a),
            end_xy: [1.0 + rng.random_range(-p..p), 0.5 + rng.random_range(-p..p)],
            end_angle_rad: rng.random_range(-a..a),
        })
        .collect()
}

/// `n_demos` demonstrations of `random_tasks(n_demos, 1.0, seed)`, `n_points` samples each,
/// noise `±noise`.
pub fn planar_demos(
    n_demos: usize,
    n_points: usize,
    noise: f64,
    seed: u64,
) -> Vec<TpDemonstration> {
    demos_of(&random_tasks(n_demos, 1.0, seed), n_points, noise, seed)
}

/// One demonstration per task, `n_points` samples each, noise `±noise` (seeded).
pub fn demos_of(
    tasks: &[PlanarTask],
    n_points: usize,
    noise: f64,
    seed: u64,
) -> Vec<TpDemonstration> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9E37_79B9_7F4A_7C15);
    tasks
        .iter()
        .map(|t| t.demonstration(n_points, noise, &mut rng))
        .collect()
}
