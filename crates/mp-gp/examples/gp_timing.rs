//! Timing of GP fitting, LML+gradient and prediction (the figures in the closing note).
//!
//! Run: `cargo run --release -p mp-gp --example gp_timing [max_n]`, or `... gp_timing shared [reps]`
//! for only the shared fits of 1,000 experts (n = 4, d = 4, p = 1; zero mean and linear basis),
//! e.g. under a profiler.
//!
//! Times are on-CPU time of the (single) thread, read from `/proc/thread-self/schedstat`, so that a
//! machine shared with other jobs inflates them less than wall-clock time; wall time is printed too.

use std::time::Instant;

use chacha20::ChaCha8Rng;
use mp_gp::{
    Basis, GpParams, Hyperparameters, Kernel, Tuning, log_marginal_likelihood_and_gradient,
    pooled_standardization,
};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};

fn data(n: usize, d: usize, p: usize, seed: u64) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x = DMatrix::from_fn(n, d, |_, _| rng.random_range(0.0..1.0));
    let y = DMatrix::from_fn(n, p, |i, c| {
        let s: f64 = x
            .row(i)
            .iter()
            .enumerate()
            .map(|(k, v)| ((k + c + 1) as f64 * v).sin())
            .sum();
        s + 0.05 * rng.random_range(-1.0..1.0)
    });
    (x, y)
}

/// On-CPU seconds of this thread (Linux), or `None`.
fn cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Mean (cpu, wall) seconds per call; cpu falls back to wall off Linux.
fn time<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, f64) {
    let (c0, t) = (cpu_seconds(), Instant::now());
    for _ in 0..reps {
        std::hint::black_box(f());
    }
    let wall = t.elapsed().as_secs_f64() / reps as f64;
    let cpu = match (c0, cpu_seconds()) {
        (Some(a), Some(b)) => (b - a) / reps as f64,
        _ => wall,
    };
    (cpu, wall)
}

/// One `fit_shared` over 1,000 experts of 4 rows (d = 4, one output, pooled scaling), each
/// expert's inputs within ±0.05 of its own centre, per basis; `reps` times.
fn shared(reps: usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let sets: Vec<_> = (0..1000)
        .map(|_| {
            let c: Vec<f64> = (0..4).map(|_| rng.random_range(0.0..1.0)).collect();
            let x = DMatrix::from_fn(4, 4, |_, k| c[k] + rng.random_range(-0.05..0.05));
            let y = DMatrix::from_fn(4, 1, |i, _| {
                let r = x.row(i);
                0.3 + 1.5 * r[0] - 0.8 * r[1]
                    + (3.0 * r[2]).sin()
                    + 0.02 * rng.random_range(-1.0..1.0)
            });
            (x, y)
        })
        .collect();
    let refs: Vec<_> = sets.iter().map(|(x, y)| (x, y)).collect();
    let ys: Vec<_> = sets.iter().map(|(_, y)| y).collect();
    let scaling = pooled_standardization(&ys);
    let linear = Basis::Linear {
        bias: Tuning::default(),
        slope: Tuning::default(),
    };
    for (name, basis) in [("zero mean", Basis::None), ("linear basis", linear)] {
        let params = GpParams::default()
            .output_scaling(scaling.clone())
            .basis(basis);
        let mut evals = 0;
        let (cpu, wall) = time(reps, || {
            let gps = params.fit_shared(&refs).expect("shared fit");
            evals = gps[0].report().n_evaluations;
        });
        println!(
            "fit_shared 1000 experts n=4 d=4 p=1, {name} (3 starts, 1 thread): cpu {:.1} ms (wall {:.1} ms), {evals} evals, {:.0} ns per expert-evaluation",
            cpu * 1e3,
            wall * 1e3,
            cpu * 1e9 / (evals as f64 * 1000.0)
        );
    }
}

fn main() {
    let first = std::env::args().nth(1);
    if first.as_deref() == Some("shared") {
        let reps = std::env::args()
            .nth(2)
            .and_then(|s| s.parse().ok())
            .unwrap_or(3);
        shared(reps);
        return;
    }
    let max_n: usize = first.and_then(|s| s.parse().ok()).unwrap_or(2048);
    shared(1);
    let d = 3;
    // 1,000 experts at n = 4 (the paper's library size per primitive), p = 30.
    for p in [1, 30] {
        let sets: Vec<_> = (0..1000).map(|s| data(4, d, p, s)).collect();
        let params = GpParams::default();
        let mut evals = 0;
        let (cpu, wall) = time(1, || {
            for (x, y) in &sets {
                evals += params.fit(x, y).expect("fit").report().n_evaluations;
            }
        });
        println!(
            "fit 1000 experts n=4 d=3 p={p} (3 starts, 1 thread): cpu {cpu:.3} s (wall {wall:.3} s), {:.1} evals/fit",
            evals as f64 / 1000.0
        );
    }
    let hyp = Hyperparameters {
        signal_variance: 1.0,
        length_scales: vec![0.5; d],
        noise_variance: 0.01,
        bias_variance: 0.0,
        slope_variance: 0.0,
    };
    for n in [4usize, 16, 64, 256, 1024, 2048]
        .into_iter()
        .filter(|&n| n <= max_n)
    {
        for p in [1, 30] {
            let (x, y) = data(n, d, p, 7);
            let reps = (2_000_000 / (n * n)).clamp(5, 100_000);
            let t_lml = time(reps, || {
                log_marginal_likelihood_and_gradient(Kernel::SquaredExponential, &hyp, &x, &y)
                    .unwrap()
            });
            let fit_reps = if n <= 64 {
                50
            } else if n <= 256 {
                3
            } else {
                1
            };
            let params = GpParams::default().n_restarts(0);
            let mut gp = None;
            let t_fit = time(fit_reps, || gp = Some(params.fit(&x, &y).unwrap()));
            let gp = gp.unwrap();
            let iters = (gp.report().n_iter, gp.report().n_evaluations);
            let q = data(1000, d, 1, 99).0; // 1000 queries: ms per batch = us per point
            let t_pred = time(1, || gp.predict_batch(&q).unwrap());
            println!(
                "n={n:5} p={p:2}: lml+grad cpu {:9.3} ms (wall {:9.3}) | fit (1 start, {:3} it {:3} ev) cpu {:9.2} ms (wall {:9.2}) | predict wall {:7.2} us/pt",
                t_lml.0 * 1e3,
                t_lml.1 * 1e3,
                iters.0,
                iters.1,
                t_fit.0 * 1e3,
                t_fit.1 * 1e3,
                t_pred.1 * 1e3
            );
        }
    }
}
