//! Benchmarks of mp-bcm (fusion) and mp-framework (training, prediction).
//!
//! `cargo bench -p mp-bench --bench bcm`. Ids encode the sizes: `fuse_single/bcm-m1000-p30`,
//! `fuse_batch/rbcm-m10000-q1000-p1`, `train/m1000-n4-t2`, `predict/bcm-m12-n4`. Sizes are in
//! `common/sizes.rs`. Training runs one sample per case (M = 1,000 with n = 50 takes tens of
//! seconds); t1 = a 1-thread rayon pool, t2 = 2 threads (identical libraries).
#![allow(missing_docs)]

#[path = "common/sizes.rs"]
mod sizes;

use std::fmt;

use divan::Bencher;
use mpfuse::bcm::{Bcm, BcmParams, ExpertPredictions, FusionRule, Prior};
use mpfuse::framework::{
    Dataset, Library, LibraryParams, PredictOptions, ShardedLibrary, TimeGrid,
};

fn main() {
    divan::main();
}

/// Deterministic, well-conditioned expert predictions (variances below the prior's 1).
fn predictions(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mean = (0..n)
        .map(|i| ((i * 37 % 101) as f64 - 50.0) / 10.0)
        .collect();
    let var = (0..n).map(|i| 0.05 + (i * 13 % 17) as f64 / 20.0).collect();
    (mean, var)
}

const RULES: [FusionRule; 3] = [FusionRule::Gpoe, FusionRule::Bcm, FusionRule::Rbcm];

/// A benchmark case; its `Display` is the id suffix.
#[derive(Clone, Copy)]
struct Case {
    rule: FusionRule,
    m: usize,
    /// Queries (batch), demos per dataset (train/predict) or 0.
    n: usize,
    p: usize,
    threads: usize,
    kind: Kind,
}

#[derive(Clone, Copy)]
enum Kind {
    Single,
    Batch,
    Train,
    Predict,
}

impl fmt::Display for Case {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.kind {
            Kind::Single => write!(f, "{}-m{}-p{}", self.rule.name(), self.m, self.p),
            Kind::Batch => write!(
                f,
                "{}-m{}-q{}-p{}",
                self.rule.name(),
                self.m,
                self.n,
                self.p
            ),
            Kind::Train => write!(f, "m{}-n{}-t{}", self.m, self.n, self.threads),
            Kind::Predict => write!(f, "{}-m{}-n{}", self.rule.name(), self.m, self.n),
        }
    }
}

impl fmt::Debug for Case {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

fn case(kind: Kind, rule: FusionRule, m: usize, n: usize, p: usize, threads: usize) -> Case {
    Case {
        rule,
        m,
        n,
        p,
        threads,
        kind,
    }
}

fn single_cases() -> Vec<Case> {
    let mut v = Vec::new();
    for m in sizes::BCM_FUSE_M {
        for rule in RULES {
            v.push(case(Kind::Single, rule, m, 0, sizes::BCM_P, 0));
        }
    }
    v
}

fn batch_cases() -> Vec<Case> {
    let mut v = Vec::new();
    for m in sizes::BCM_BATCH_M {
        for rule in RULES {
            v.push(case(Kind::Batch, rule, m, sizes::BCM_BATCH_QUERIES, 1, 0));
        }
    }
    v
}

fn train_cases() -> Vec<Case> {
    let mut v = Vec::new();
    for n in sizes::FRAMEWORK_TRAIN_N {
        for m in sizes::FRAMEWORK_TRAIN_M {
            for t in sizes::FRAMEWORK_THREADS {
                v.push(case(Kind::Train, FusionRule::Bcm, m, n, 0, t));
            }
        }
    }
    v
}

fn predict_cases() -> Vec<Case> {
    let mut v = Vec::new();
    for m in sizes::FRAMEWORK_TRAIN_M {
        for rule in RULES {
            v.push(case(Kind::Predict, rule, m, 4, 0, 0));
        }
    }
    v
}

/// One fusion of `m` experts at one query, `p = 30` Θ entries.
#[divan::bench(args = single_cases())]
fn fuse_single(bencher: Bencher, c: &Case) {
    let (mean, var) = predictions(c.m * c.p);
    let prior = vec![1.0; c.p];
    let bcm = Bcm::new(BcmParams::new(c.rule)).unwrap();
    bencher.bench_local(|| {
        bcm.fuse(&mean, &var, &Prior::zero_mean(&prior), None)
            .unwrap()
    });
}

/// Batch fusion: `m` experts × 1,000 queries × 1 output in one flat buffer (rayon over queries).
#[divan::bench(args = batch_cases(), sample_count = 10, sample_size = 1)]
fn fuse_batch(bencher: Bencher, c: &Case) {
    let (mean, var) = predictions(c.m * c.n * c.p);
    let experts = ExpertPredictions::new(&mean, &var, c.m, c.n, c.p).unwrap();
    let prior = vec![1.0; c.p];
    let bcm = Bcm::new(BcmParams::new(c.rule)).unwrap();
    bencher.bench_local(|| {
        bcm.fuse_batch(&experts, &Prior::zero_mean(&prior), None, false)
            .unwrap()
    });
}

/// `m` datasets of `n` demonstrations `[t, x, y]`, task parameter = goal (2-D), each dataset
/// covering one region of task space.
fn library_data(m: usize, n: usize) -> Vec<Dataset> {
    mp_bench::scale::library_data(m, n, sizes::FRAMEWORK_SAMPLES)
}

/// Training a library of `m` datasets of `n` demonstrations with the default configuration
/// (EM per demo, one GP per Θ entry, hyperparameters shared by the library and fitted on at most
/// 64 experts, linear basis), on a pool of 1 or 2 threads.
#[divan::bench(args = train_cases(), sample_count = 1, sample_size = 1)]
fn train(bencher: Bencher, c: &Case) {
    let data = library_data(c.m, c.n);
    let params = {
        let mut p = LibraryParams::new(3);
        p.n_threads = c.threads;
        p
    };
    bencher.bench_local(|| Library::train(&params, &data).unwrap());
}

/// Training as [`train`] with the paper preset (one GP per expert for all of Θ, per-expert
/// hyperparameters).
#[divan::bench(args = train_cases(), sample_count = 1, sample_size = 1)]
fn train_paper(bencher: Bencher, c: &Case) {
    let data = library_data(c.m, c.n);
    let params = {
        let mut p = LibraryParams::paper(3);
        p.n_threads = c.threads;
        p
    };
    bencher.bench_local(|| Library::train(&params, &data).unwrap());
}

/// One prediction: `m` GP predictions, fusion of 30 Θ entries, decode, GMR at 100 steps.
#[divan::bench(args = predict_cases(), sample_count = 20)]
fn predict(bencher: Bencher, c: &Case) {
    let lib = Library::train(&LibraryParams::new(3), &library_data(c.m, c.n)).unwrap();
    let opts = PredictOptions::new(c.rule).with_times(TimeGrid::Uniform { n_steps: 100 });
    bencher.bench_local(|| lib.predict(&[1.9, 1.4], &opts).unwrap());
}

/// Shard counts of [`predict_sharded`].
const SHARDS: [usize; 3] = [1, 4, 16];

/// One BCM prediction over M = 1,000 experts (n = 4) split into `shards` shards
/// (`ShardedLibrary`: statistics per shard, merged in order, finished; rayon over shards).
#[divan::bench(args = SHARDS, sample_count = 20)]
fn predict_sharded(bencher: Bencher, shards: usize) {
    let lib = Library::train(&LibraryParams::new(3), &library_data(1000, 4)).unwrap();
    let sharded = ShardedLibrary::new(lib.into_shards(shards).unwrap()).unwrap();
    let opts = PredictOptions::new(FusionRule::Bcm).with_times(TimeGrid::Uniform { n_steps: 100 });
    bencher.bench_local(|| sharded.predict(&[1.9, 1.4], &opts).unwrap());
}
