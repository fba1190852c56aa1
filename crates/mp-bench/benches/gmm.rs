//! Benchmarks of mp-gmm: EM with a fixed iteration count and GMR batch prediction.
//!
//! `cargo bench -p mp-bench --bench gmm`. Ids encode the sizes (`em/k7-d3-n20000-t2`). "t1" runs
//! the serial path (`parallel_threshold = usize::MAX`), "t2" rayon's global pool (2 threads on
//! the 2-core CI machine); both compute bit-identical models. Sizes: `common/sizes.rs`.
#![allow(missing_docs)]

#[path = "common/sizes.rs"]
mod sizes;

use std::fmt;

use chacha20::ChaCha8Rng;
use divan::Bencher;
use mpfuse::gmm::{Gaussian, Gmm, GmmParams, GmrBatch, Init};
use mpfuse::nalgebra::{DMatrix, dmatrix, dvector};
use rand::SeedableRng;

fn main() {
    divan::main();
}

/// `n` samples of a trajectory-like 3-D mixture with `k` phases (time in column 0).
fn trajectory_data(n: usize, k: usize) -> DMatrix<f64> {
    let comps: Vec<Gaussian> = (0..k)
        .map(|c| {
            let t = (c as f64 + 0.5) / k as f64;
            Gaussian::new(
                dvector![t, (6.0 * t).sin(), (4.0 * t).cos()],
                dmatrix![0.01 / (k * k) as f64, 0.0, 0.0; 0.0, 0.02, 0.005; 0.0, 0.005, 0.03],
            )
            .expect("SPD")
        })
        .collect();
    let gmm = Gmm::new(vec![1.0 / k as f64; k], comps).expect("valid mixture");
    gmm.sample(&mut ChaCha8Rng::seed_from_u64(1), n)
}

#[derive(Clone, Copy)]
struct EmCase {
    n: usize,
    k: usize,
    threads: usize,
}

impl fmt::Display for EmCase {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "k{}-d{}-n{}-t{}",
            self.k,
            sizes::GMM_EM_D,
            self.n,
            self.threads
        )
    }
}

impl fmt::Debug for EmCase {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

fn em_cases(n: usize) -> Vec<EmCase> {
    let mut v = Vec::new();
    for k in sizes::GMM_EM_K {
        for threads in sizes::GMM_THREADS {
            v.push(EmCase { n, k, threads });
        }
    }
    v
}

fn run_em(bencher: Bencher, case: &EmCase) {
    let data = trajectory_data(case.n, case.k);
    let threshold = if case.threads == 1 { usize::MAX } else { 0 };
    let params = GmmParams::new(case.k)
        .tol(0.0)
        .max_iter(sizes::GMM_EM_ITERS)
        .parallel_threshold(threshold);
    bencher.bench(|| params.fit(divan::black_box(&data)).expect("fit"));
}

mod em {
    use super::*;

    #[divan::bench(args = em_cases(sizes::GMM_EM_N[0]), sample_count = 20, sample_size = 1)]
    fn n2000(bencher: Bencher, case: &EmCase) {
        run_em(bencher, case);
    }

    #[divan::bench(args = em_cases(sizes::GMM_EM_N[1]), sample_count = 5, sample_size = 1)]
    fn n20000(bencher: Bencher, case: &EmCase) {
        run_em(bencher, case);
    }

    #[divan::bench(args = em_cases(sizes::GMM_EM_N[2]), sample_count = 2, sample_size = 1)]
    fn n200000(bencher: Bencher, case: &EmCase) {
        run_em(bencher, case);
    }
}

mod gmr {
    use super::*;

    /// 10,000 query times swept over [0, 1] through a K = 7, D = 3 mixture (mean + covariance).
    #[divan::bench(args = sizes::GMM_THREADS, sample_count = 200)]
    fn q10000_k7_d3(bencher: Bencher, threads: usize) {
        let k = sizes::GMM_GMR_K;
        let data = trajectory_data(20_000, k);
        let gmm = GmmParams::new(k)
            .init(Init::TimeBins { dim: 0 })
            .fit(&data)
            .expect("fit")
            .into_gmm();
        let threshold = if threads == 1 { usize::MAX } else { 0 };
        let gmr = gmm
            .gmr(&[0])
            .expect("gmr")
            .with_parallel_threshold(threshold);
        let n = sizes::GMM_GMR_QUERIES;
        let times: Vec<f64> = (0..n).map(|i| i as f64 / (n - 1) as f64).collect();
        let mut out = GmrBatch::default();
        bencher.bench_local(|| {
            gmr.predict_batch_into(divan::black_box(&times), &mut out)
                .expect("gmr")
        });
    }
}

mod refit {
    use super::*;
    use mpfuse::gmm::RefitTerms;

    /// The GMR refit of one demonstration's mixture (the framework's per-demo step after EM):
    /// 100 samples `[t, x, y]`, K in {3, 5, 8}, means and slopes, last sample anchored.
    #[divan::bench(args = [3, 5, 8], sample_count = 200)]
    fn n100_d3(bencher: Bencher, k: usize) {
        let mut data = trajectory_data(100, k);
        let mut rows: Vec<usize> = (0..data.nrows()).collect();
        rows.sort_by(|&a, &b| data[(a, 0)].total_cmp(&data[(b, 0)]));
        data = data.select_rows(rows.iter());
        let gmm = GmmParams::new(k)
            .init(Init::TimeBins { dim: 0 })
            .fit(&data)
            .expect("fit")
            .into_gmm();
        let gmr = gmm.gmr(&[0]).expect("gmr");
        let last = data.nrows() - 1;
        bencher.bench_local(|| {
            gmr.refit(divan::black_box(&data), &[last], RefitTerms::MeansAndSlopes)
                .expect("refit")
        });
    }
}

mod on_partition {
    use super::*;
    use mpfuse::gmm::Gmm;

    /// One demonstration re-estimated on shared time windows (`Gmm::on_partition`, the
    /// framework's step with `TimePartition::Shared`): 100 samples `[t, x, y]`, K in {3, 5, 8}.
    #[divan::bench(args = [3, 5, 8], sample_count = 200)]
    fn n100_d3(bencher: Bencher, k: usize) {
        let data = trajectory_data(100, k);
        let gmm = GmmParams::new(k)
            .init(Init::TimeBins { dim: 0 })
            .fit(&data)
            .expect("fit")
            .into_gmm();
        let windows = gmm.marginal(&[0]).expect("marginal");
        bencher.bench_local(|| {
            Gmm::on_partition(&windows, divan::black_box(&data), &[0], 1e-6).expect("partition")
        });
    }
}
