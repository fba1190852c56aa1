//! Times fit + reproduce for issue 5's workload: 4 demos × 200 points, 2 frames, K = 3,
//! 4 new frame pairs (pbdlib-python: ~72 ms). Run with
//! `cargo run --release -p mp-tpgmm --example fit_reproduce_timing`.
//!
//! Prints wall-clock medians and, on Linux, the mean CPU time of this thread (from
//! `/proc/thread-self/stat`), which is less sensitive to other processes on a loaded machine.

use std::time::Instant;

use mp_tpgmm::synthetic::{planar_demos, random_tasks};
use mp_tpgmm::{ReproductionMethod, TpGmmParams};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// CPU time (user + system) of this thread in ms, at clock-tick resolution.
fn cpu_ms() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks * 10.0) // USER_HZ = 100 on Linux
}

/// Runs `f` `reps` times; returns (median wall ms, mean CPU ms).
fn time(reps: usize, mut f: impl FnMut()) -> (f64, f64) {
    let c0 = cpu_ms();
    let walls = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    let cpu = match (c0, cpu_ms()) {
        (Some(a), Some(b)) => (b - a) / reps as f64,
        _ => f64::NAN,
    };
    (median(walls), cpu)
}

fn main() {
    let demos = planar_demos(4, 200, 0.01, 7);
    let targets: Vec<_> = random_tasks(4, 1.0, 99)
        .iter()
        .map(|t| t.frames())
        .collect();
    let times: Vec<f64> = (0..200).map(|i| i as f64 / 199.0).collect();
    let params = TpGmmParams::default();
    let reps = 400;
    let model = params.fit(&demos).expect("fit");
    println!(
        "EM iterations with pbdlib's stopping rule: {}",
        model.report().n_iter
    );
    let show = |what: &str, (wall, cpu): (f64, f64)| {
        println!("{what:<52} wall median {wall:8.4} ms   cpu mean {cpu:8.4} ms");
    };
    show(
        "fit (4 demos x 200 pts, P = 2, K = 3)",
        time(reps, || {
            std::hint::black_box(params.fit(&demos).expect("fit"));
        }),
    );
    for method in [
        ReproductionMethod::ProductThenGmr,
        ReproductionMethod::GmrThenProduct,
    ] {
        show(
            &format!("4 x reproduce {method:?} (200 steps)"),
            time(reps, || {
                for f in &targets {
                    std::hint::black_box(
                        model.reproduce_with(f, &times, method).expect("reproduce"),
                    );
                }
            }),
        );
    }
    let total = time(reps, || {
        let m = params.fit(&demos).expect("fit");
        for f in &targets {
            std::hint::black_box(m.reproduce(f, &times).expect("reproduce"));
        }
    });
    show("fit + 4 reproductions (the issue's workload)", total);
    println!(
        "  speed-up vs pbdlib-python's 72 ms: {:.0}x (wall), {:.0}x (cpu)",
        72.0 / total.0,
        72.0 / total.1
    );
    let fixed = |iters: usize| {
        let p = {
            let mut p = TpGmmParams::default();
            p.tol = 0.0;
            p.min_iter = iters;
            p.max_iter = iters;
            p
        };
        time(reps, || {
            std::hint::black_box(p.fit(&demos).expect("fit"));
        })
    };
    let (a, b) = (fixed(1), fixed(100));
    show("fit with exactly 1 EM iteration", a);
    show("fit with exactly 100 EM iterations", b);
    println!(
        "  per EM iteration: {:.2} us (wall), {:.2} us (cpu)",
        (b.0 - a.0) / 99.0 * 1e3,
        (b.1 - a.1) / 99.0 * 1e3
    );
}
