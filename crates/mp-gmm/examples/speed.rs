//! Rough timings of EM and GMR (the divan benchmark in mp-bench is the reference):
//! `cargo run --release -p mp-gmm --example speed [-- N K]`.

use std::time::Instant;

use chacha20::ChaCha8Rng;
use mp_gmm::{Gaussian, Gmm, GmmParams, Init};
use nalgebra::{DMatrix, DVector, dmatrix, dvector};
use rand::SeedableRng;

/// `n` samples of a 3-D trajectory-like mixture with `k` phases (time in column 0).
fn data(n: usize, k: usize) -> DMatrix<f64> {
    let comps: Vec<Gaussian> = (0..k)
        .map(|c| {
            let t = (c as f64 + 0.5) / k as f64;
            Gaussian::new(
                dvector![t, (6.0 * t).sin(), (4.0 * t).cos()],
                dmatrix![0.01 / (k * k) as f64, 0.0, 0.0; 0.0, 0.02, 0.005; 0.0, 0.005, 0.03],
            )
            .unwrap()
        })
        .collect();
    let gmm = Gmm::new(vec![1.0 / k as f64; k], comps).unwrap();
    gmm.sample(&mut ChaCha8Rng::seed_from_u64(1), n)
}

/// CPU time of the calling thread in ns (Linux `schedstat`; 0 elsewhere).
fn thread_cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(0)
}

/// Mean wall time and mean CPU time of the calling thread per call, in ms. On a loaded
/// machine the CPU time of a single-threaded run is the better estimate of the unloaded time.
fn time<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, f64) {
    let (t0, c0) = (Instant::now(), thread_cpu_ns());
    for _ in 0..reps {
        std::hint::black_box(f());
    }
    let cpu = (thread_cpu_ns() - c0) as f64 * 1e-6 / reps as f64;
    (t0.elapsed().as_secs_f64() * 1e3 / reps as f64, cpu)
}

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let gmr_only = std::env::args().any(|a| a == "gmr");
    let sizes: Vec<(usize, usize)> = if gmr_only {
        vec![]
    } else if args.len() == 2 {
        vec![(args[0], args[1])]
    } else {
        vec![
            (2_000, 3),
            (2_000, 7),
            (20_000, 3),
            (20_000, 7),
            (200_000, 3),
            (200_000, 7),
        ]
    };
    for (n, k) in sizes {
        let x = data(n, k);
        let params = GmmParams::new(k)
            .tol(0.0)
            .max_iter(100)
            .parallel_threshold(0);
        let reps = (200_000 / n).clamp(1, 20);
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let (ms, cpu) = pool.install(|| time(reps, || params.fit(&x).unwrap()));
            println!(
                "em/k{k}-d3-n{n} threads={threads}: {ms:.2} ms wall, {cpu:.2} ms CPU of the calling thread (100 iterations)"
            );
        }
    }
    let x = data(20_000, 7);
    let gmm = GmmParams::new(7)
        .init(Init::TimeBins { dim: 0 })
        .fit(&x)
        .unwrap()
        .into_gmm();
    let gmr = gmm.gmr(&[0]).unwrap().with_parallel_threshold(0);
    let t = DMatrix::from_fn(10_000, 1, |i, _| i as f64 / 9_999.0);
    let times: Vec<f64> = t.as_slice().to_vec();
    let mut out = mp_gmm::GmrBatch::default();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let (ms, cpu) =
            pool.install(|| time(2000, || gmr.predict_batch_into(&times, &mut out).unwrap()));
        println!(
            "gmr/k7-d3-q10000 threads={threads}: {ms:.4} ms wall, {cpu:.4} ms CPU of the calling thread"
        );
    }
    let one = gmr.predict(&[0.5]).unwrap();
    let _: &DVector<f64> = &one.mean;
}
