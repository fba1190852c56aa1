//! Scaling of training and prediction with the number of experts (issue 22, docs/results.md
//! "Scale-out"): `cargo run --release -p mp-bench --example scale -- [M ...]` (default
//! 1000 10000 100000).
//!
//! For each M (datasets of 4 demonstrations of 50 samples, the benchmarks' library,
//! `mp_bench::scale`), with the default configuration:
//! - training on one thread, on rayon's pool (2 threads here), and staged in 4 shards in this
//!   process (the stages `mpfuse.distributed` runs on Dask; the libraries are checked equal);
//! - one BCM prediction (100 steps) over one library, and over 4 shards (rayon over shards);
//!   the median of 5 after one warm-up;
//! - memory: the model files' bytes per expert (shards of ≤ 5,000 experts) and the growth of
//!   the resident set from before to after training, per expert.
//!
//! Wall-clock times of a loaded 2-core machine: figures to report, not to assert.

use std::time::Instant;

use mp_bench::scale::library_data;
use mpfuse::framework::{
    FusionRule, Library, LibraryParams, PlanStep, PredictOptions, ShardTraining, ShardedLibrary,
    TimeGrid, TrainPlan,
};

/// Resident set size in bytes (Linux `/proc/self/statm`), or 0.
fn rss() -> usize {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1)?.parse::<usize>().ok())
        .map_or(0, |pages| pages * 4096)
}

fn seconds(f: impl FnOnce()) -> f64 {
    let t = Instant::now();
    f();
    t.elapsed().as_secs_f64()
}

fn median_of(n: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut v: Vec<f64> = (0..n).map(|_| seconds(&mut f)).collect();
    v.sort_by(f64::total_cmp);
    v[n / 2]
}

fn staged(params: &LibraryParams, data: &[mpfuse::framework::Dataset], n: usize) -> Vec<Library> {
    let m = data.len();
    let mut shards: Vec<ShardTraining> = Vec::new();
    let mut at = 0;
    for i in 0..n {
        let len = m / n + usize::from(i < m % n);
        shards.push(ShardTraining::new(params, data[at..at + len].to_vec(), at, i).unwrap());
        at += len;
    }
    let mut plan = TrainPlan::new(params);
    loop {
        let sums: Vec<_> = shards.iter().map(|s| s.summary().unwrap()).collect();
        match plan.step(&sums).unwrap() {
            PlanStep::Apply(d) => shards = shards.iter().map(|s| s.apply(&d).unwrap()).collect(),
            PlanStep::Finish(t) => return shards.iter().map(|s| s.finish(&t).unwrap()).collect(),
        }
    }
}

fn main() {
    let ms: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("M: a number of experts"))
        .collect();
    let ms = if ms.is_empty() {
        vec![1_000, 10_000, 100_000]
    } else {
        ms
    };
    println!(
        "| M | train 1 thread (s) | train rayon (s) | train staged, 4 shards (s) | predict 1 library (ms) | predict 4 shards (ms) | per expert (µs) | model bytes / expert | RSS growth / expert (bytes) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for m in ms {
        let data = library_data(m, 4, 50);
        let mut one_thread = LibraryParams::new(3);
        one_thread.n_threads = 1;
        let params = LibraryParams::new(3);
        let t_one = seconds(|| {
            Library::train(&one_thread, &data).unwrap();
        });
        let before = rss();
        let mut lib = None;
        let t_rayon = seconds(|| lib = Some(Library::train(&params, &data).unwrap()));
        let lib = lib.unwrap();
        let grown = rss().saturating_sub(before);
        let opts =
            PredictOptions::new(FusionRule::Bcm).with_times(TimeGrid::Uniform { n_steps: 100 });
        let q = [1.9, 1.4];
        // For a profiler: MPFUSE_SCALE_LOOP=n predictions before the measured ones.
        if let Some(n) = std::env::var("MPFUSE_SCALE_LOOP")
            .ok()
            .and_then(|v| v.parse().ok())
        {
            for _ in 0..n {
                if std::env::var("MPFUSE_SCALE_SPLIT").is_ok() {
                    lib.shard_outputs(0, &q, &opts).unwrap();
                } else {
                    lib.predict(&q, &opts).unwrap();
                }
            }
        }
        let p_one = median_of(5, || {
            lib.predict(&q, &opts).unwrap();
        });
        if std::env::var("MPFUSE_SCALE_SPLIT").is_ok() {
            let mut parts = None;
            let t_out = median_of(5, || {
                parts = Some(vec![lib.shard_outputs(0, &q, &opts).unwrap()])
            });
            let parts = parts.unwrap();
            // For a profiler: MPFUSE_SCALE_FROM=n fusions of the same outputs.
            if let Some(n) = std::env::var("MPFUSE_SCALE_FROM")
                .ok()
                .and_then(|v| v.parse().ok())
            {
                for _ in 0..n {
                    lib.predict_from(&parts, &q, &opts).unwrap();
                }
            }
            let t_from = median_of(5, || {
                lib.predict_from(&parts, &q, &opts).unwrap();
            });
            eprintln!(
                "M = {m}: shard_outputs {:.1} ms, predict_from {:.1} ms",
                t_out * 1e3,
                t_from * 1e3
            );
        }
        // The model files' size and checksums (to compare with the staged library without
        // holding two copies: 10⁵ experts are a third of this machine's memory), in shards of
        // at most 5,000 experts (a model file holds at most 256 MiB, about 10⁴ experts).
        let digest = |lib: Library| {
            let n = lib.n_experts().div_ceil(5_000);
            let mut total = 0;
            let mut crcs = Vec::new();
            for s in lib.into_shards(n).unwrap() {
                let bytes = mpfuse::io::encode(&mpfuse::models::LibraryModel::new(s)).unwrap();
                total += bytes.len();
                crcs.push(crc32fast::hash(&bytes));
            }
            (total, crcs)
        };
        let sharded = ShardedLibrary::new(lib.into_shards(4).unwrap()).unwrap();
        let p_sharded = median_of(5, || {
            sharded.predict(&q, &opts).unwrap();
        });
        let (bytes, crcs) = digest(sharded.into_library());
        // Staged in 4 shards: the same model file.
        let mut shards = None;
        let t_staged = seconds(|| shards = Some(staged(&params, &data, 4)));
        let joined = ShardedLibrary::new(shards.unwrap()).unwrap().into_library();
        assert_eq!(digest(joined), (bytes, crcs), "staged = one machine");
        println!(
            "| {m} | {t_one:.2} | {t_rayon:.2} | {t_staged:.2} | {:.1} | {:.1} | {:.1} | {} | {} |",
            p_one * 1e3,
            p_sharded * 1e3,
            p_sharded * 1e6 / m as f64,
            bytes / m,
            grown / m
        );
    }
}
