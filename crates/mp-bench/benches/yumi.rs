//! Benchmarks of yumi-kin: FK of one arm, IK cold (random reachable targets, seeded restarts)
//! and warm (one step along a trajectory), and the full feasibility check of a trajectory.
//!
//! `cargo bench -p mp-bench --bench yumi`. Ids encode the sizes (`check_trajectory/n200`).
//! Sizes: `common/sizes.rs`. Figures without the workspace: `cargo run --release -p yumi-kin
//! --example ik_figures`.
#![allow(missing_docs)]

#[path = "common/sizes.rs"]
mod sizes;

use chacha20::ChaCha8Rng;
use divan::Bencher;
use mpfuse::nalgebra::Vector3;
use mpfuse::yumi::{
    Arm, CheckOptions, IkParams, IkTarget, Scene, Waypoint, Yumi, tcp_pointing_down,
};
use rand::{RngExt, SeedableRng};

fn main() {
    divan::main();
}

fn yumi() -> Yumi {
    Yumi::new().expect("embedded model")
}

/// A picking sweep inside FACTS.md §7's box: x 0.22→0.42, y −0.35→0.05, the TCP from 15 cm
/// above the table dipping to 3 cm and back, gripper down, yaw turning by 0.5 rad.
fn pick_sweep(n: usize) -> Vec<Waypoint> {
    (0..n)
        .map(|k| {
            let t = k as f64 / (n - 1) as f64;
            let p = Vector3::new(
                0.22 + 0.2 * t,
                -0.35 + 0.4 * t,
                0.05 - 0.12 * (std::f64::consts::PI * t).sin(),
            );
            Waypoint::pose(&tcp_pointing_down(p, 0.5 * t))
        })
        .collect()
}

#[divan::bench]
fn fk_tcp_one_arm(bencher: Bencher) {
    let y = yumi();
    let q = y.preferred_posture(Arm::Right);
    bencher.bench_local(|| y.fk_tcp(Arm::Right, divan::black_box(&q)));
}

#[divan::bench(name = "ik_cold_pose/targets64")]
fn ik_cold(bencher: Bencher) {
    let y = yumi();
    let (lo, hi) = (y.lower(Arm::Right), y.upper(Arm::Right));
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let targets: Vec<IkTarget> = (0..sizes::YUMI_IK_TARGETS)
        .map(|_| {
            let q: [f64; 7] =
                std::array::from_fn(|a| lo[a] + rng.random_range(0.1..0.9) * (hi[a] - lo[a]));
            IkTarget::Pose(y.fk_tcp(Arm::Right, &q))
        })
        .collect();
    let params = IkParams::default();
    let mut k = 0;
    bencher.bench_local(|| {
        k = (k + 1) % targets.len();
        y.ik_cold(Arm::Right, &targets[k], &params).ok()
    });
}

#[divan::bench(name = "ik_warm_pose/step")]
fn ik_warm(bencher: Bencher) {
    let y = yumi();
    let wps = pick_sweep(sizes::YUMI_TRAJ_WAYPOINTS);
    let params = IkParams::default();
    // solutions along the sweep; each sample solves waypoint k+1 from the solution at k
    let mut tr = y.tracker(Arm::Right, y.preferred_posture(Arm::Right));
    let seeds: Vec<[f64; 7]> = wps
        .iter()
        .map(|w| {
            tr.track(&w.target(), &params).expect("sweep is reachable");
            tr.joints()
        })
        .collect();
    let mut k = 0;
    bencher.bench_local(|| {
        k = (k + 1) % (wps.len() - 1);
        y.ik(Arm::Right, &wps[k + 1].target(), &seeds[k], &params)
            .ok()
    });
}

#[divan::bench(name = "check_trajectory/n200")]
fn check_trajectory(bencher: Bencher) {
    let y = yumi();
    let wps = pick_sweep(sizes::YUMI_TRAJ_WAYPOINTS);
    let scene = Scene::default_cell();
    let opts = CheckOptions::default();
    bencher.bench_local(|| {
        y.check_trajectory(Arm::Right, &wps, &scene, &opts)
            .expect("check")
    });
}
