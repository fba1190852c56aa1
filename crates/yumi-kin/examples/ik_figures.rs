//! Figures for the closing note: FK and IK timings, cold-IK success rate over random reachable
//! targets, and the full check of a 200-waypoint picking trajectory.
//!
//! Run in release: `cargo run --release -p yumi-kin --example ik_figures [n_targets]`.
#![allow(missing_docs)]

use std::hint::black_box;
use std::time::Instant;

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use yumi_kin::{Arm, CheckOptions, IkParams, IkTarget, Scene, Waypoint, Yumi, tcp_pointing_down};

fn per_call<F: FnMut()>(n: usize, mut f: F) -> f64 {
    let t = Instant::now();
    for _ in 0..n {
        f();
    }
    t.elapsed().as_secs_f64() / n as f64
}

fn main() {
    let n_targets: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(500);
    let y = Yumi::new().expect("model");
    let arm = Arm::Right;
    let (lo, hi) = (y.lower(arm), y.upper(arm));
    let mut rng = chacha20::ChaCha8Rng::seed_from_u64(7);
    let q0 = y.preferred_posture(arm);
    let fk = per_call(1_000_000, || {
        black_box(y.fk_tcp(arm, black_box(&q0)));
    });
    println!("fk_tcp (one arm): {:.1} ns", fk * 1e9);

    // cold IK over random reachable targets (FK of random configurations, 10-90 % of range)
    let params = IkParams::default();
    for (name, pose) in [("pose", true), ("position", false)] {
        let mut ok = 0;
        let mut iters = 0;
        let t = Instant::now();
        for _ in 0..n_targets {
            let q: [f64; 7] =
                std::array::from_fn(|a| lo[a] + rng.random_range(0.1..0.9) * (hi[a] - lo[a]));
            let tt = y.fk_tcp(arm, &q);
            let target = if pose {
                IkTarget::Pose(tt)
            } else {
                IkTarget::Position(tt.translation.vector)
            };
            match y.ik_cold(arm, &target, &params) {
                Ok(s) => {
                    ok += 1;
                    iters += s.iterations;
                }
                Err(e) => println!("  miss: {e}"),
            }
        }
        let dt = t.elapsed().as_secs_f64() / n_targets as f64;
        println!(
            "cold IK ({name}): success {ok}/{n_targets} = {:.1} %, {:.1} us per target, {:.1} iterations per success",
            100.0 * ok as f64 / n_targets as f64,
            dt * 1e6,
            iters as f64 / ok.max(1) as f64
        );
    }

    // a 200-waypoint pick trajectory in the FACTS.md §7 box, gripper down
    let n = 200;
    let wps: Vec<Waypoint> = (0..n)
        .map(|k| {
            let t = k as f64 / (n - 1) as f64;
            let p = Vector3::new(
                0.22 + 0.2 * t,
                -0.35 + 0.4 * t,
                0.05 - 0.12 * (std::f64::consts::PI * t).sin(),
            );
            Waypoint::pose(&tcp_pointing_down(p, 0.5 * t))
        })
        .collect();
    // warm IK per waypoint along it
    let mut tr = y.tracker(arm, q0);
    let t = Instant::now();
    let mut it = 0;
    for w in &wps {
        it += tr.track(&w.target(), &params).expect("tracked").iterations;
    }
    println!(
        "warm IK along {n} waypoints: {:.2} us per waypoint, {:.1} iterations per waypoint",
        t.elapsed().as_secs_f64() / n as f64 * 1e6,
        it as f64 / n as f64
    );
    let scene = Scene::default_cell();
    let opts = CheckOptions::default();
    let report = y.check_trajectory(arm, &wps, &scene, &opts).expect("check");
    let dt = per_call(20, || {
        black_box(y.check_trajectory(arm, &wps, &scene, &opts).expect("check"));
    });
    println!(
        "check_trajectory ({n} waypoints, default cell): {:.2} ms",
        dt * 1e3
    );
    print!("{report}");
}
