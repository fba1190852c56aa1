//! Benchmarks of mp-tpgmm on issue 5's workload: 4 demonstrations × 200 points, 2 frames,
//! K = 3, then 4 new frame pairs (pbdlib-python: ~72 ms for fit + reproductions).
//!
//! `cargo bench -p mp-bench --bench tpgmm`. Data: `mp_tpgmm::synthetic::planar_demos` (seeded
//! planar two-frame tasks). Ids encode sizes: `d3` = [t, x, y], `p2` frames, `n200` points per
//! demo, `k3`, `s200` time steps. Sizes: `common/sizes.rs`.
#![allow(missing_docs)]

#[path = "common/sizes.rs"]
mod sizes;

use divan::Bencher;
use mpfuse::tpgmm::synthetic::{planar_demos, random_tasks};
use mpfuse::tpgmm::{Frame, ReproductionMethod, TpDemonstration, TpGmm, TpGmmParams};

fn main() {
    divan::main();
}

struct Workload {
    demos: Vec<TpDemonstration>,
    targets: Vec<Vec<Frame>>,
    times: Vec<f64>,
}

fn workload() -> Workload {
    assert_eq!(
        sizes::TPGMM_FRAMES,
        2,
        "the synthetic tasks have a start and a task frame"
    );
    Workload {
        demos: planar_demos(sizes::TPGMM_DEMOS, sizes::TPGMM_POINTS, 0.01, 7),
        targets: random_tasks(sizes::TPGMM_NEW_FRAMES, 1.0, 99)
            .iter()
            .map(|t| t.frames())
            .collect(),
        times: (0..sizes::TPGMM_POINTS)
            .map(|i| i as f64 / (sizes::TPGMM_POINTS - 1) as f64)
            .collect(),
    }
}

fn params() -> TpGmmParams {
    {
        let mut p = TpGmmParams::default();
        p.n_components = sizes::TPGMM_K;
        p
    }
}

/// EM with pbdlib's stopping rule (defaults: tol 1e-5, 5..=100 iterations).
#[divan::bench(name = "fit/d3-p2-n200x4-k3")]
fn fit(b: Bencher) {
    let w = workload();
    let p = params();
    b.bench(|| p.fit(divan::black_box(&w.demos)).expect("fit"));
}

/// Exactly `TPGMM_FIXED_ITERS` EM iterations (tol = 0), for a per-iteration cost.
#[divan::bench(name = "fit_fixed/d3-p2-n200x4-k3-i100")]
fn fit_fixed(b: Bencher) {
    let w = workload();
    let p = {
        let mut p = params();
        p.tol = 0.0;
        p.min_iter = sizes::TPGMM_FIXED_ITERS;
        p.max_iter = sizes::TPGMM_FIXED_ITERS;
        p
    };
    b.bench(|| p.fit(divan::black_box(&w.demos)).expect("fit"));
}

fn model(w: &Workload) -> TpGmm {
    params().fit(&w.demos).expect("fit")
}

/// One reproduction (200 time steps) for a new frame pair, each method.
#[divan::bench(name = "reproduce/s200", args = [ReproductionMethod::ProductThenGmr, ReproductionMethod::GmrThenProduct])]
fn reproduce(b: Bencher, method: ReproductionMethod) {
    let w = workload();
    let m = model(&w);
    b.bench(|| {
        m.reproduce_with(divan::black_box(&w.targets[0]), &w.times, method)
            .expect("reproduce")
    });
}

/// The end-to-end workload: fit, then reproduce 4 new frame pairs.
#[divan::bench(name = "fit_and_reproduce/d3-p2-n200x4-k3-f4-s200")]
fn fit_and_reproduce(b: Bencher) {
    let w = workload();
    let p = params();
    b.bench(|| {
        let m = p.fit(divan::black_box(&w.demos)).expect("fit");
        w.targets
            .iter()
            .map(|f| m.reproduce(f, &w.times).expect("reproduce"))
            .collect::<Vec<_>>()
    });
}
