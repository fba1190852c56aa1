//! One GP evidence maximisation on the issue-23 comparison problem, for whole-process timing
//! against scikit-learn (`crates/mpfuse-py/bench/compare_gp_fit.py` runs both).
//!
//! Run: `cargo run --release -p mp-gp --example gp_fit_problem -- [n] [--seed S] [--csv PATH]`
//! or `... -- --input PATH` to fit a CSV written elsewhere (a header line, then rows of d inputs
//! and one output).
//! The problem is the benches' `data(n, d = 3, p = 1, seed = 7)` (or seed S): inputs uniform in [0, 1]³,
//! `y = Σ_k sin((k + 1) x_k) + 0.05 U(−1, 1)`; ARD squared exponential + white noise,
//! standardised outputs, no restarts. `--csv PATH` also writes the data (columns x0, x1, x2, y,
//! 17 significant digits) for the Python side. Prints one JSON line: the fit's wall time, the
//! evaluations and iterations, the LML and the hyperparameters.

use std::fmt::Write as _;
use std::time::Instant;

use chacha20::ChaCha8Rng;
use mp_gp::GpParams;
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

/// Rows of `x_0, …, x_{d−1}, y` after one header line.
fn read_csv(path: &str) -> (DMatrix<f64>, DMatrix<f64>) {
    let text = std::fs::read_to_string(path).expect("read the CSV");
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            l.split(',')
                .map(|v| v.trim().parse().expect("a number"))
                .collect()
        })
        .collect();
    let d = rows[0].len() - 1;
    let x = DMatrix::from_fn(rows.len(), d, |i, k| rows[i][k]);
    let y = DMatrix::from_fn(rows.len(), 1, |i, _| rows[i][d]);
    (x, y)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut n = 1024;
    let mut csv = None;
    let mut seed = 7;
    let mut input = None;
    let mut i = 0;
    while i < args.len() {
        if args[i] == "--csv" {
            csv = args.get(i + 1).cloned();
            i += 2;
        } else if args[i] == "--input" {
            input = args.get(i + 1).cloned();
            i += 2;
        } else if args[i] == "--seed" {
            seed = args[i + 1].parse().expect("seed must be an integer");
            i += 2;
        } else {
            n = args[i].parse().expect("n must be an integer");
            i += 1;
        }
    }
    let (x, y) = match &input {
        Some(path) => read_csv(path),
        None => data(n, 3, 1, seed),
    };
    let n = x.nrows();
    if let Some(path) = csv {
        let mut s = String::from("x0,x1,x2,y\n");
        for r in 0..n {
            writeln!(
                s,
                "{:.17e},{:.17e},{:.17e},{:.17e}",
                x[(r, 0)],
                x[(r, 1)],
                x[(r, 2)],
                y[(r, 0)]
            )
            .expect("write to a String");
        }
        std::fs::write(&path, s).expect("write the CSV");
    }
    let params = GpParams::default().n_restarts(0);
    let t = Instant::now();
    let gp = params.fit(&x, &y).expect("fit");
    let secs = t.elapsed().as_secs_f64();
    let r = gp.report();
    let h = gp.hyperparameters();
    println!(
        "{{\"n\": {n}, \"seed\": {seed}, \"fit_s\": {secs:.6}, \"n_evaluations\": {}, \"n_iter\": {}, \"lml\": {:.10}, \"converged\": {}, \"gradient_norm\": {:.3e}, \"signal_variance\": {:.8}, \"length_scales\": {:?}, \"noise_variance\": {:.8e}, \"jitter\": {:e}}}",
        r.n_evaluations,
        r.n_iter,
        gp.log_marginal_likelihood(),
        r.converged,
        r.gradient_norm,
        h.signal_variance,
        h.length_scales,
        h.noise_variance,
        r.jitter
    );
}
