//! Benchmarks of mp-gmm: EM with a fixed iteration count and GMR batch prediction.
//!
//! `cargo bench -p mp-bench --bench gmm`. Ids encode the sizes (`em/k7-d3-n20000-t2`). "t1" runs
//! the serial path (`parallel_threshold = usize::MAX`), "t2" rayon's global pool (2 threads on
//! the 2-core CI machine); both compute bit-identical models. Sizes: `common/sizes.rs`.
//!
//! `estep/k7-d3-n200000-t1` (issue 23) times EM from a given start with `tol = 0`: 10
//! fused E+M passes and the final log-likelihood pass over 200,000 × 3 samples, K = 7, one
//! thread; the M-steps (K Cholesky factorisations of 3 × 3) are negligible. Before divan's
//! table it prints the cost per pass in ns per sample-component beside a roofline: the
//! kernel's vector instructions per sample-component at D = 3 (four-lane AVX2 kernel, or the
//! eight-lane one where pulp dispatches AVX-512) divided by this core's measured vector FMA
//! rate on the same width (`estep/fma-peak`).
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

mod estep {
    use super::*;
    use std::time::Instant;

    /// Vector operations per sample-component of the D = 3 E+M pass of the four-lane (AVX2)
    /// kernel, counted from the kernel (`mp-gmm/src/kernel.rs`): log-density 20 (3 sub, 3 mul +
    /// 3 sub for the forward substitution, 3 mul by 1/L_aa, 3 mul + 3 add for the square, 2 for
    /// the constant), max 1, exp 29 (13 of them FMAs), Σ exp 1, normalisation 1, M-step sums 22
    /// (3 sub, 3 mul, 3 add for Σ r v, 6 mul + 6 add for Σ r v vᵀ, 1 add for N_k).
    pub const OPS_PER_SAMPLE_COMPONENT: f64 = 74.0;
    /// The eight-lane (AVX-512) kernel's vector instructions per eight sample-components: the
    /// same 52 element-wise operations and the M-step's 13 products on eight lanes, but its 10
    /// sums stay four lanes wide to keep the four-lane kernel's order (each half added
    /// separately, 20 adds) and take 10 extractions of the upper halves: 52 + 13 + 20 + 10.
    pub const OPS_PER_8_SAMPLE_COMPONENTS_V4: f64 = 95.0;
    /// The same in flops, an FMA counting 2.
    pub const FLOPS_PER_SAMPLE_COMPONENT: f64 = 87.0;

    /// `iters` rounds of 12 independent FMA chains on full vectors (AVX2 + FMA when the CPU
    /// has them): returns a value so the work is not optimised away.
    struct FmaLoop {
        iters: usize,
    }

    impl pulp::WithSimd for FmaLoop {
        type Output = (f64, usize);

        #[inline(always)]
        fn with_simd<S: pulp::Simd>(self, simd: S) -> (f64, usize) {
            let a = simd.splat_f64s(0.999_999_9);
            let b = simd.splat_f64s(1e-9);
            let mut acc = [simd.splat_f64s(1.0); 12];
            for _ in 0..self.iters {
                for v in acc.iter_mut() {
                    *v = simd.mul_add_f64s(*v, a, b);
                }
            }
            let mut s = simd.splat_f64s(0.0);
            for v in acc {
                s = simd.add_f64s(s, v);
            }
            (simd.reduce_sum_f64s(s), S::F64_LANES)
        }
    }

    /// Measured peak of this core: FMA lane-operations per nanosecond (best of 5), and the
    /// lanes of the vectors the loop ran on (pulp's widest level: 8 with AVX-512).
    fn fma_ops_per_ns() -> (f64, usize) {
        let iters = 20_000_000;
        let mut best = f64::INFINITY;
        let mut lanes = 1;
        for _ in 0..5 {
            let t = Instant::now();
            let (v, l) = pulp::Arch::new().dispatch(FmaLoop { iters });
            divan::black_box(v);
            lanes = l;
            best = best.min(t.elapsed().as_secs_f64());
        }
        ((iters * 12 * lanes) as f64 / (best * 1e9), lanes)
    }

    /// The trajectory-like data of the EM benches and its true mixture as the start.
    fn case() -> (Vec<f64>, GmmParams, usize) {
        let (n, k, iters) = sizes::GMM_ESTEP;
        let data = trajectory_data(n, k);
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
        let start = Gmm::new(vec![1.0 / k as f64; k], comps).expect("valid mixture");
        let rows: Vec<f64> = (0..n)
            .flat_map(|i| (0..3).map(move |a| (i, a)))
            .map(|(i, a)| data[(i, a)])
            .collect();
        let params = GmmParams::new(k)
            .init(Init::Given(start))
            .tol(0.0)
            .max_iter(iters)
            .parallel_threshold(usize::MAX);
        (rows, params, iters + 1)
    }

    /// 10 EM iterations + the final likelihood pass, one thread; prints ns per
    /// sample-component per pass beside the roofline.
    #[divan::bench(name = "k7-d3-n200000-t1", sample_count = 10, sample_size = 1)]
    fn k7_d3_n200000_t1(bencher: Bencher) {
        let (rows, params, passes) = case();
        let (n, k, _) = sizes::GMM_ESTEP;
        let mut best = f64::INFINITY;
        let mut ll = 0.0;
        for _ in 0..3 {
            let t = Instant::now();
            let fit = params.fit_row_major(&rows, 3).expect("fit");
            best = best.min(t.elapsed().as_secs_f64());
            ll = fit.report().final_log_likelihood;
        }
        let ns = best * 1e9 / (passes * n * k) as f64;
        let (peak, fma_lanes) = fma_ops_per_ns();
        // FMA instructions per ns: the issue rate every vector operation is counted at.
        let rate = peak / fma_lanes as f64;
        // The kernel runs eight lanes where pulp dispatches AVX-512 (the FMA loop then does
        // too), else four.
        let (roof, what) = if fma_lanes >= 8 {
            (
                OPS_PER_8_SAMPLE_COMPONENTS_V4 / 8.0 / rate,
                format!(
                    "AVX-512 roofline {:.2} ns = {OPS_PER_8_SAMPLE_COMPONENTS_V4} vector instructions per 8 sample-components",
                    OPS_PER_8_SAMPLE_COMPONENTS_V4 / 8.0 / rate
                ),
            )
        } else {
            (
                OPS_PER_SAMPLE_COMPONENT / 4.0 / rate,
                format!(
                    "AVX2 roofline {:.2} ns = {OPS_PER_SAMPLE_COMPONENT} vector instructions per 4 sample-components",
                    OPS_PER_SAMPLE_COMPONENT / 4.0 / rate
                ),
            )
        };
        eprintln!(
            "estep k7-d3-n200000-t1: {ns:.2} ns per sample-component per pass (best of 3, {passes} passes; final mean ll {ll:.15e}); {what} at {rate:.2} vector FMAs per ns measured on this core ({FLOPS_PER_SAMPLE_COMPONENT} flops per sample-component; peak {:.1} GFLOP/s); {:.0} % of the roofline",
            2.0 * peak,
            100.0 * roof / ns
        );
        bencher.bench(|| {
            params
                .fit_row_major(divan::black_box(&rows), 3)
                .expect("fit")
        });
    }

    /// The FMA loop of the roofline: 20 M rounds of 12 independent vector FMAs.
    #[divan::bench(name = "fma-peak", sample_count = 5, sample_size = 1)]
    fn fma_peak(bencher: Bencher) {
        bencher.bench(|| pulp::Arch::new().dispatch(FmaLoop { iters: 20_000_000 }));
    }
}

/// The whole `mpfuse gmm fit` path on the issue-23 workload (200,000 × 3, K = 7, one thread):
/// reading the CSV, and the fit from k-means++ (seeding, up to 10 Lloyd passes, EM to
/// scikit-learn's `tol`).
mod whole {
    use std::path::PathBuf;
    use std::time::Instant;

    use super::*;

    /// The trajectory-like data written with 17 significant digits (as numpy's `%.17g`
    /// would), once per run, into the system's temporary directory.
    fn csv_file() -> (PathBuf, usize) {
        let (n, k, _) = sizes::GMM_ESTEP;
        let data = trajectory_data(n, k);
        let mut text = String::from("t,x,y\n");
        for i in 0..n {
            text.push_str(&format!(
                "{:.16e},{:.16e},{:.16e}\n",
                data[(i, 0)],
                data[(i, 1)],
                data[(i, 2)]
            ));
        }
        let path = std::env::temp_dir().join(format!("mpfuse-bench-{}.csv", std::process::id()));
        std::fs::write(&path, &text).expect("write the bench CSV");
        (path, text.len())
    }

    /// `mpfuse::io::read_csv` of 200,000 × 3; prints MB/s beside `std::fs::read` of the same
    /// file (the page cache's speed: the floor for any reader).
    #[divan::bench(name = "read-csv-n200000-d3", sample_count = 10, sample_size = 1)]
    fn read_csv(bencher: Bencher) {
        let (path, bytes) = csv_file();
        let best = |f: &dyn Fn()| {
            (0..5)
                .map(|_| {
                    let t = Instant::now();
                    f();
                    t.elapsed().as_secs_f64()
                })
                .fold(f64::INFINITY, f64::min)
        };
        let read = best(&|| {
            divan::black_box(std::fs::read(&path).expect("read"));
        });
        let parse = best(&|| {
            divan::black_box(mpfuse::io::read_csv(&path).expect("csv"));
        });
        let mb = bytes as f64 / 1e6;
        eprintln!(
            "whole read-csv-n200000-d3: {mb:.1} MB in {:.1} ms = {:.0} MB/s, {:.1} ns per field; std::fs::read alone {:.1} ms = {:.0} MB/s (best of 5)",
            parse * 1e3,
            mb / parse,
            parse * 1e9 / (3 * sizes::GMM_ESTEP.0) as f64,
            read * 1e3,
            mb / read
        );
        bencher.bench(|| mpfuse::io::read_csv(divan::black_box(&path)).expect("csv"));
        let _ = std::fs::remove_file(&path);
    }

    /// The default fit (k-means++ start, scikit-learn's `tol`), one thread, as `mpfuse gmm fit`
    /// runs it after reading the file.
    #[divan::bench(name = "fit-k7-d3-n200000-t1", sample_count = 10, sample_size = 1)]
    fn fit(bencher: Bencher) {
        let (n, k, _) = sizes::GMM_ESTEP;
        let data = trajectory_data(n, k);
        let rows: Vec<f64> = (0..n)
            .flat_map(|i| (0..3).map(move |a| (i, a)))
            .map(|(i, a)| data[(i, a)])
            .collect();
        let params = GmmParams::new(k)
            .init(Init::KMeansPlusPlus)
            .parallel_threshold(usize::MAX);
        bencher.bench(|| {
            params
                .fit_row_major(divan::black_box(&rows), 3)
                .expect("fit")
        });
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
