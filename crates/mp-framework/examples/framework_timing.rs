//! Training and prediction timings (release: `cargo run --release -p mp-framework --example framework_timing`).
use std::time::Instant;

use chacha20::ChaCha8Rng;
use mp_framework::{
    Dataset, Demonstration, FusionRule, Library, LibraryParams, PredictOptions, TimeGrid,
};
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};

fn datasets(m: usize, n: usize) -> Vec<Dataset> {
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
                    let samples = DMatrix::from_fn(50, 3, |i, c| {
                        let t = i as f64 / 49.0;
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

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let sizes: Vec<(usize, usize)> = if args.len() > 1 {
        args[1..]
            .iter()
            .map(|s| {
                let (m, n) = s.split_once('x').unwrap();
                (m.parse().unwrap(), n.parse().unwrap())
            })
            .collect()
    } else {
        vec![(12, 4), (100, 4), (1000, 4), (12, 50), (100, 50)]
    };
    for (m, n) in sizes {
        let data = datasets(m, n);
        let mut times = Vec::new();
        let mut lib = None;
        let only: Option<usize> = std::env::var("THREADS").ok().and_then(|s| s.parse().ok());
        for threads in [1, 2].into_iter().filter(|t| only.is_none_or(|o| o == *t)) {
            let preset = std::env::var("PRESET").unwrap_or_else(|_| "default".into());
            let params = {
                let mut p = LibraryParams::preset(&preset, 3).expect("PRESET is default or paper");
                p.n_threads = threads;
                p
            };
            let t = Instant::now();
            let l = Library::train(&params, &data).unwrap();
            times.push(t.elapsed().as_secs_f64());
            lib = Some(l);
        }
        if let [t1, t2] = times[..] {
            println!(
                "train M={m} n={n}: 1 thread {t1:.3} s, 2 threads {t2:.3} s, speed-up {:.2}",
                t1 / t2
            );
        } else {
            println!("train M={m} n={n}: {:.3} s ({only:?} threads)", times[0]);
        }
        let lib = lib.unwrap();
        let q = [1.9, 1.4];
        for rule in [FusionRule::Bcm, FusionRule::Rbcm] {
            let opts = PredictOptions::new(rule).with_times(TimeGrid::Uniform { n_steps: 100 });
            let reps = 20;
            let t = Instant::now();
            for _ in 0..reps {
                std::hint::black_box(lib.predict(&q, &opts).unwrap());
            }
            println!(
                "  predict {} (M GP predictions + fusion + decode + GMR 100 steps): {:.1} us",
                rule.name(),
                t.elapsed().as_secs_f64() / reps as f64 * 1e6
            );
        }
        let queries = DMatrix::from_fn(1000, 2, |i, c| {
            1.0 + (i as f64 * if c == 0 { 0.013 } else { 0.029 }).sin()
        });
        let t = Instant::now();
        let b = lib.fuse_theta_batch(&queries, FusionRule::Bcm).unwrap();
        std::hint::black_box(b);
        println!(
            "  fuse_theta_batch 1000 queries (GP predictions + BCM, P=30): {:.1} ms",
            t.elapsed().as_secs_f64() * 1e3
        );
    }
}
