//! Libraries of any size for the scaling measurements (issue 22): `M` datasets of `n`
//! demonstrations around a circle of task frames, each a smooth reach with a bend that
//! turns with the task and small seeded noise (the benchmarks' library, `benches/bcm.rs`, and
//! the `scale` example's).

use chacha20::ChaCha8Rng;
use mpfuse::framework::{Dataset, Demonstration};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};

/// `m` datasets of `n` demonstrations of `samples` samples `[t, x, y]`, task `(x, y)` of the
/// goal on a unit circle around (1, 1) (dataset `k` at angle 2πk/m, ±0.25 jitter), seeded.
pub fn library_data(m: usize, n: usize, samples: usize) -> Vec<Dataset> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    (0..m)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / m as f64;
            let demos = (0..n)
                .map(|_| {
                    let q = [
                        1.0 + a.cos() + rng.random_range(-0.25..0.25),
                        1.0 + a.sin() + rng.random_range(-0.25..0.25),
                    ];
                    let samples = DMatrix::from_fn(samples, 3, |i, c| {
                        let t = i as f64 / (samples - 1) as f64;
                        let s = t * t * (3.0 - 2.0 * t);
                        let b = 0.3 * (std::f64::consts::PI * t).sin();
                        match c {
                            0 => t,
                            1 => q[0] * s - b * q[1] + rng.random_range(-0.005..0.005),
                            _ => q[1] * s + b * q[0] + rng.random_range(-0.005..0.005),
                        }
                    });
                    Demonstration::new(samples, q.to_vec())
                })
                .collect();
            Dataset::new(demos)
        })
        .collect()
}
