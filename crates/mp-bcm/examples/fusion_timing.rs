//! Timing of single and batch fusion (release build: `cargo run --release -p mp-bcm --example fusion_timing`).
use std::time::Instant;

use mp_bcm::{Bcm, BcmParams, ExpertPredictions, FusionRule, Prior};

fn inputs(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mean = (0..n)
        .map(|i| ((i * 37 % 101) as f64 - 50.0) / 10.0)
        .collect();
    let var = (0..n).map(|i| 0.05 + (i * 13 % 17) as f64 / 20.0).collect();
    (mean, var)
}

fn time<T>(reps: usize, mut f: impl FnMut() -> T) -> f64 {
    let t = Instant::now();
    for _ in 0..reps {
        std::hint::black_box(f());
    }
    t.elapsed().as_secs_f64() / reps as f64
}

fn main() {
    for &(m, no) in &[(12usize, 30usize), (1000, 30), (10_000, 30), (12, 1)] {
        let (mean, var) = inputs(m * no);
        let prior = vec![1.0; no];
        for rule in [FusionRule::Bcm, FusionRule::Rbcm] {
            let b = Bcm::new(BcmParams::new(rule)).unwrap();
            let reps = (200_000 / m).max(10);
            let s = time(reps, || {
                b.fuse(&mean, &var, &Prior::zero_mean(&prior), None)
                    .unwrap()
            });
            println!(
                "single {} M={m} outputs={no}: {:.2} us",
                rule.name(),
                s * 1e6
            );
        }
    }
    for &(m, nq, no) in &[
        (1000usize, 1000usize, 1usize),
        (10_000, 1000, 1),
        (1000, 1000, 30),
    ] {
        let (mean, var) = inputs(m * nq * no);
        let prior = vec![1.0; no];
        let e = ExpertPredictions::new(&mean, &var, m, nq, no).unwrap();
        for rule in [FusionRule::Gpoe, FusionRule::Bcm, FusionRule::Rbcm] {
            for parallel in [false, true] {
                let b = Bcm::new(BcmParams::new(rule).parallel(parallel)).unwrap();
                let s = time(5, || {
                    b.fuse_batch(&e, &Prior::zero_mean(&prior), None, false)
                        .unwrap()
                });
                println!(
                    "batch {} M={m} queries={nq} outputs={no} parallel={parallel}: {:.2} ms",
                    rule.name(),
                    s * 1e3
                );
            }
        }
    }
}
