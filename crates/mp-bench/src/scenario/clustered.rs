//! Clustered approach-and-insert (issue 12's new-user trial): eight clustered datasets of five
//! noisy planar demonstrations, test frames at cluster centres and between clusters
//! ([`generate`]), or outside every cluster ([`generate_outside`]).
//!
//! **Model** (metres, planar). The start frame is fixed: the origin, pointing along +y. A task
//! frame `T = (p, θ)` is an insert pose: the part goes into a hole at `p` along the frame's x axis
//! `x̂(θ) = (cos θ, sin θ)`. In the first `1 − insert_frac` of the time the hand moves from the
//! start to the pre-insert point `p − d x̂(θ)` (`d = insert_depth`) along the cubic Hermite curve of
//! section 5.1 (leaving along the start frame's x axis, arriving along `x̂(θ)`, tangent length =
//! the chord) with a minimum-jerk timing, then it inserts straight along `x̂(θ)` by `d`
//! (minimum-jerk). That is the noise-free ground truth of a frame.
//! **Noise** of a demonstration: a time warp `t ↦ t^γ`, `γ ~ U(1 − w, 1 + w)`; a smooth wobble
//! `Σ_{j≤3} a_j sin(jπτ)` per axis over the approach phase only (`τ` its own time, `a_j ~
//! N(0, (σ_w/j)²)`, zero at the start and at the pre-insert point, so the insertion stays straight
//! along the task axis); an end-point error `e ~ N(0, σ_e² I)` that fades in with `minjerk(t)`
//! (the hand never ends exactly in the hole: this is the demonstrations' stated end-point noise,
//! RMS distance `σ_e √2`); tremor `N(0, σ_t²)` on every interior sample.
//! **Clusters.** `n_clusters` centres on a 4-column grid in front of the start (`cluster_centre`);
//! each dataset draws its insert positions within `±cluster_half_width` of its centre and its yaws
//! `heading + offset_k ± yaw_jitter` (`heading` from the start to the centre, `offset_k ~
//! U(±max_yaw_offset)` once per cluster).
//! **Tests** of [`generate`]: `n_centre_tests` frames at the exact centre of one dataset's
//! demonstrations (mean position, circular-mean yaw; the datasets spread evenly over the
//! library), then `n_between_tests` frames halfway between the centres of two neighbouring
//! clusters (yaw: circular mean of the two). [`generate_outside`]: `n_outside_tests` frames, each
//! `outside_distance` from the demonstration centre of one cluster, away from the library's
//! centroid, with the yaw `outside_yaw_offset` beyond that cluster's mean yaw (extrapolation in
//! position and orientation).

use chacha20::ChaCha8Rng;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use super::{
    Dataset, Demo, Scenario, TaskEncoding, TestCase, Trajectory, Wobble, min_jerk, normal,
    time_grid, uniform,
};
use crate::geom::Frame;

/// Parameters of the clustered and outside generators (defaults: the trial).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClusteredConfig {
    /// RNG seed.
    pub seed: u64,
    /// Number of clusters = datasets (default 8, two rows of four).
    pub n_clusters: usize,
    /// Demonstrations per dataset (default 5).
    pub n_demos: usize,
    /// Samples per trajectory (default 100).
    pub n_steps: usize,
    /// Half width of a cluster's square of insert positions (m, default 0.02).
    pub cluster_half_width: f64,
    /// Largest per-cluster yaw offset from the heading (rad, default 30°).
    pub max_yaw_offset: f64,
    /// Yaw jitter of a demonstration around its cluster's yaw (rad, default 5°).
    pub yaw_jitter: f64,
    /// Insertion depth `d` (m, default 0.04).
    pub insert_depth: f64,
    /// Fraction of the time spent inserting (default 0.25).
    pub insert_frac: f64,
    /// Half width `w` of the time-warp exponent interval (default 0.05).
    pub time_warp: f64,
    /// Approach wobble `σ_w` (m, default 0.012).
    pub wobble_sigma: f64,
    /// End-point noise `σ_e` per axis (m, default 0.0005).
    pub end_sigma: f64,
    /// Tremor `σ_t` (m, default 0.0002).
    pub tremor_sigma: f64,
    /// Test frames at the centre of a dataset's demonstrations ([`generate`], default 3).
    pub n_centre_tests: usize,
    /// Test frames between two neighbouring clusters ([`generate`], default 3).
    pub n_between_tests: usize,
    /// Test frames outside every cluster ([`generate_outside`], default 6).
    pub n_outside_tests: usize,
    /// Distance of an outside test frame from its cluster's demonstration centre (m, default 0.1:
    /// at least 0.07 m from every demonstrated insert position of that cluster).
    pub outside_distance: f64,
    /// Yaw of an outside frame beyond its cluster's mean yaw (rad, default 15°).
    pub outside_yaw_offset: f64,
}

impl Default for ClusteredConfig {
    fn default() -> Self {
        Self {
            seed: 12,
            n_clusters: 8,
            n_demos: 5,
            n_steps: 100,
            cluster_half_width: 0.02,
            max_yaw_offset: 30f64.to_radians(),
            yaw_jitter: 5f64.to_radians(),
            insert_depth: 0.04,
            insert_frac: 0.25,
            time_warp: 0.05,
            wobble_sigma: 0.012,
            end_sigma: 0.0005,
            tremor_sigma: 0.0002,
            n_centre_tests: 3,
            n_between_tests: 3,
            n_outside_tests: 6,
            outside_distance: 0.1,
            outside_yaw_offset: 15f64.to_radians(),
        }
    }
}

/// The fixed start frame: the origin, pointing along +y.
pub fn start_frame() -> Frame {
    Frame::planar(0.0, 0.0, std::f64::consts::FRAC_PI_2)
}

/// Centre of cluster `k`: 4 columns `x ∈ {−0.24, −0.08, 0.08, 0.24}` m, rows `y = 0.40 + 0.15 r`
/// m (`r = k / 4`).
pub fn cluster_centre(k: usize) -> [f64; 2] {
    let col = (k % 4) as f64;
    let row = (k / 4) as f64;
    [-0.24 + 0.16 * col, 0.40 + 0.15 * row]
}

/// Position at normalised time `t` of the noise-free approach-and-insert motion.
fn point(cfg: &ClusteredConfig, start: &Frame, target: &Frame, t: f64) -> [f64; 2] {
    let ax = target.x_axis();
    let d = cfg.insert_depth;
    let pre = [
        target.position[0] - d * ax[0],
        target.position[1] - d * ax[1],
    ];
    let t_a = 1.0 - cfg.insert_frac;
    if t <= t_a {
        let s = min_jerk(t / t_a);
        let p0 = &start.position;
        let len = crate::geom::dist(p0, &pre);
        let m0 = start.x_axis();
        let (s2, s3) = (s * s, s * s * s);
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        [0, 1].map(|a| h00 * p0[a] + h10 * len * m0[a] + h01 * pre[a] + h11 * len * ax[a])
    } else {
        let s = min_jerk((t - t_a) / cfg.insert_frac);
        [0, 1].map(|a| pre[a] + s * d * ax[a])
    }
}

/// The noise-free trajectory from `start` to the insert pose `target` (the ground truth).
pub fn approach_insert(cfg: &ClusteredConfig, start: &Frame, target: &Frame) -> Trajectory {
    let t = time_grid(cfg.n_steps);
    let points = t
        .iter()
        .map(|&s| point(cfg, start, target, s).to_vec())
        .collect();
    Trajectory { t, points }
}

/// One noisy demonstration to `target` (see the module docs for the noise model).
fn demonstrate(
    rng: &mut ChaCha8Rng,
    cfg: &ClusteredConfig,
    start: &Frame,
    target: &Frame,
) -> Trajectory {
    let gamma = uniform(rng, 1.0 - cfg.time_warp, 1.0 + cfg.time_warp);
    let wobble = Wobble::draw(rng, 2, 3, cfg.wobble_sigma);
    let end = [cfg.end_sigma * normal(rng), cfg.end_sigma * normal(rng)];
    let t = time_grid(cfg.n_steps);
    let t_a = 1.0 - cfg.insert_frac;
    let n = t.len();
    let points = t
        .iter()
        .enumerate()
        .map(|(i, &s)| {
            let p = point(cfg, start, target, s.powf(gamma));
            let fade = min_jerk(s);
            let interior = i > 0 && i + 1 < n;
            (0..2)
                .map(|a| {
                    let w = if s < t_a { wobble.at(a, s / t_a) } else { 0.0 };
                    let tremor = if interior {
                        cfg.tremor_sigma * normal(rng)
                    } else {
                        0.0
                    };
                    p[a] + w + fade * end[a] + tremor
                })
                .collect()
        })
        .collect();
    Trajectory { t, points }
}

/// Mean position and circular-mean yaw of a set of frames.
pub fn mean_frame(frames: &[&Frame]) -> Frame {
    let n = frames.len().max(1) as f64;
    let dim = frames.first().map_or(2, |f| f.dim());
    let position = (0..dim)
        .map(|a| frames.iter().map(|f| f.position[a]).sum::<f64>() / n)
        .collect();
    let (s, c) = frames.iter().fold((0.0, 0.0), |(s, c), f| {
        (s + f.yaw_rad.sin(), c + f.yaw_rad.cos())
    });
    Frame {
        position,
        yaw_rad: s.atan2(c),
    }
}

/// The exact centre of a dataset's demonstrations (mean insert position, circular-mean yaw).
pub fn dataset_centre(d: &Dataset) -> Frame {
    mean_frame(&d.demos.iter().map(|x| &x.target).collect::<Vec<_>>())
}

fn datasets(cfg: &ClusteredConfig, rng: &mut ChaCha8Rng) -> Vec<Dataset> {
    let start = start_frame();
    (0..cfg.n_clusters)
        .map(|k| {
            let c = cluster_centre(k);
            let heading = c[1].atan2(c[0]);
            let offset = uniform(rng, -cfg.max_yaw_offset, cfg.max_yaw_offset);
            let w = cfg.cluster_half_width;
            let demos = (0..cfg.n_demos)
                .map(|_| {
                    let target = Frame::planar(
                        c[0] + uniform(rng, -w, w),
                        c[1] + uniform(rng, -w, w),
                        heading + offset + uniform(rng, -cfg.yaw_jitter, cfg.yaw_jitter),
                    );
                    Demo {
                        traj: demonstrate(rng, cfg, &start, &target),
                        start: start.clone(),
                        target,
                    }
                })
                .collect();
            Dataset {
                name: format!("C{}", k + 1),
                demos,
            }
        })
        .collect()
}

fn test_case(cfg: &ClusteredConfig, label: String, idx: usize, target: Frame) -> TestCase {
    let start = start_frame();
    TestCase {
        label,
        target_idx: idx,
        truth: approach_insert(cfg, &start, &target),
        start,
        true_target: target.clone(),
        tool_yaw_rad: target.yaw_rad,
        target,
    }
}

fn scenario(name: &str, datasets: Vec<Dataset>, tests: Vec<TestCase>) -> Scenario {
    Scenario {
        name: name.into(),
        dim: 2,
        unit: "m".into(),
        encoding: TaskEncoding::PlanarPose,
        frames_have_orientation: true,
        datasets,
        tests,
        workcell: None,
    }
}

/// Dataset indices spread evenly over `0..n` (`m` of them, distinct while `m ≤ n`).
fn spread(m: usize, n: usize) -> impl Iterator<Item = usize> {
    (0..m).map(move |i| (i * n / m.max(1) + (n / m.max(1)) / 2) % n.max(1))
}

/// The clustered scenario: tests at cluster centres (labels `centre C3`), then between
/// neighbouring clusters (`between C1–C2`).
pub fn generate(cfg: &ClusteredConfig) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let ds = datasets(cfg, &mut rng);
    let mut tests = Vec::new();
    for k in spread(cfg.n_centre_tests, ds.len()) {
        let f = dataset_centre(&ds[k]);
        tests.push(test_case(
            cfg,
            format!("centre {}", ds[k].name),
            tests.len(),
            f,
        ));
    }
    // Neighbouring pairs: along the rows first (k, k + 1 within a row), then across rows.
    let mut pairs: Vec<(usize, usize)> = (0..ds.len())
        .filter(|k| k % 4 != 3 && k + 1 < ds.len())
        .map(|k| (k, k + 1))
        .collect();
    pairs.extend(
        (0..ds.len())
            .filter(|k| k + 4 < ds.len())
            .map(|k| (k, k + 4)),
    );
    if !pairs.is_empty() {
        for i in spread(cfg.n_between_tests, pairs.len()) {
            let (a, b) = pairs[i];
            let (ca, cb) = (dataset_centre(&ds[a]), dataset_centre(&ds[b]));
            let f = mean_frame(&[&ca, &cb]);
            tests.push(test_case(
                cfg,
                format!("between {}–{}", ds[a].name, ds[b].name),
                tests.len(),
                f,
            ));
        }
    }
    scenario("clustered", ds, tests)
}

/// The outside scenario: the same datasets as [`generate`] for the same config, tests outside
/// every cluster (labels `outside C1`).
pub fn generate_outside(cfg: &ClusteredConfig) -> Scenario {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let ds = datasets(cfg, &mut rng);
    let all: Vec<&Frame> = ds
        .iter()
        .flat_map(|d| d.demos.iter().map(|x| &x.target))
        .collect();
    let centroid = mean_frame(&all);
    let mut tests = Vec::new();
    for k in spread(cfg.n_outside_tests, ds.len()) {
        let c = dataset_centre(&ds[k]);
        let dir = [
            c.position[0] - centroid.position[0],
            c.position[1] - centroid.position[1],
        ];
        let norm = (dir[0] * dir[0] + dir[1] * dir[1]).sqrt().max(1e-12);
        let r = cfg.outside_distance / norm;
        // Turn the yaw further away from the library's mean yaw (extrapolate, not interpolate).
        let sign = if crate::geom::wrap_angle(c.yaw_rad - centroid.yaw_rad) >= 0.0 {
            1.0
        } else {
            -1.0
        };
        let f = Frame::planar(
            c.position[0] + r * dir[0],
            c.position[1] + r * dir[1],
            c.yaw_rad + sign * cfg.outside_yaw_offset,
        );
        tests.push(test_case(
            cfg,
            format!("outside {}", ds[k].name),
            tests.len(),
            f,
        ));
    }
    scenario("outside", ds, tests)
}
