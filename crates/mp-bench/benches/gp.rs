//! mp-gp benchmarks: LML+gradient and fit time over n (d = 3, p = 1 and 30), a library of 1,000
//! small experts (n = 4, the paper's size), shared-hyperparameter fits (Eq. (14)) with and without
//! the linear basis, and prediction throughput; and the roofline of one evaluation (module
//! `roofline`): faer's DGEMM, Cholesky, triangular inverse and `L⁻ᵀL⁻¹` product on one thread
//! at n = 1024, each with its flop count as the divan counter (items/s = flop/s).
//!
//! Run: `cargo bench -p mp-bench --bench gp` (one thread: `RAYON_NUM_THREADS=1`; the roofline
//! kernels run with `Par::Seq` regardless).
#![allow(missing_docs)]

#[path = "common/sizes.rs"]
mod sizes;

use chacha20::ChaCha8Rng;
use mpfuse::gp::{
    Basis, Gp, GpParams, Hyperparameters, Kernel, Tuning, log_marginal_likelihood_and_gradient,
    pooled_standardization,
};
use mpfuse::nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};
use sizes::{
    GP_D, GP_FIT_N, GP_LML_N, GP_N_EXPERTS, GP_N_QUERIES, GP_SHARED_D, GP_SHARED_EXPERTS,
    GP_SHARED_N,
};

fn main() {
    divan::main();
}

/// Inputs uniform in [0, 1]^d, outputs smooth functions of them plus a little noise.
fn data(n: usize, p: usize, seed: u64) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x = DMatrix::from_fn(n, GP_D, |_, _| rng.random_range(0.0..1.0));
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

fn hyp() -> Hyperparameters {
    Hyperparameters {
        signal_variance: 1.0,
        length_scales: vec![0.5; GP_D],
        noise_variance: 0.01,
        bias_variance: 0.0,
        slope_variance: 0.0,
    }
}

/// One LML + analytic gradient evaluation (one Cholesky, one symmetric inverse, one
/// O(n² (d + p)) sweep), counted as n³ flops (Cholesky n³/3 + the inverse from the factor 2n³/3,
/// mp-gp's backward recurrence; the roofline module times faer's potri-style pieces): items/s is the evaluation's rate to compare with `roofline::dgemm_n1024`. From
/// n = 256 it runs on rayon's global pool (`RAYON_NUM_THREADS=1` for one thread).
#[divan::bench(consts = [1, 30], args = GP_LML_N, max_time = 5)]
fn lml_grad<const P: usize>(bencher: divan::Bencher, n: usize) {
    let (x, y) = data(n, P, 7);
    let h = hyp();
    let flops = (n as f64).powi(3) as u64;
    bencher
        .counter(divan::counter::ItemsCount::new(flops))
        .bench(|| {
            log_marginal_likelihood_and_gradient(Kernel::SquaredExponential, &h, &x, &y).unwrap()
        });
}

/// A full fit without restarts (the scikit-learn comparison: `n_restarts_optimizer = 0`).
#[divan::bench(consts = [1, 30], args = GP_FIT_N, sample_count = 3, sample_size = 1, max_time = 30)]
fn fit<const P: usize>(bencher: divan::Bencher, n: usize) {
    let (x, y) = data(n, P, 7);
    let params = GpParams::default().n_restarts(0);
    bencher.bench(|| params.fit(&x, &y).unwrap());
}

/// 1,000 experts at the paper's size (n = 4, p = 30) with the default 2 restarts, one thread.
#[divan::bench(sample_count = 5, sample_size = 1)]
fn library_1000_experts_n4_p30(bencher: divan::Bencher) {
    let sets: Vec<_> = (0..GP_N_EXPERTS as u64).map(|s| data(4, 30, s)).collect();
    let params = GpParams::default();
    bencher.bench(|| {
        sets.iter()
            .map(|(x, y)| params.fit(x, y).unwrap())
            .collect::<Vec<Gp>>()
    });
}

/// `experts` datasets of GP_SHARED_N rows, d = GP_SHARED_D, one output: each expert's inputs
/// scattered (±0.05) around its own centre in [0, 1]^d, outputs a common linear trend plus a
/// smooth term and noise (one Θ entry of a library).
fn shared_sets(experts: usize) -> Vec<(DMatrix<f64>, DMatrix<f64>)> {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    (0..experts)
        .map(|_| {
            let centre: Vec<f64> = (0..GP_SHARED_D)
                .map(|_| rng.random_range(0.0..1.0))
                .collect();
            let x = DMatrix::from_fn(GP_SHARED_N, GP_SHARED_D, |_, k| {
                centre[k] + rng.random_range(-0.05..0.05)
            });
            let y = DMatrix::from_fn(GP_SHARED_N, 1, |i, _| {
                let r = x.row(i);
                0.3 + 1.5 * r[0] - 0.8 * r[1]
                    + (3.0 * r[2]).sin()
                    + 0.02 * rng.random_range(-1.0..1.0)
            });
            (x, y)
        })
        .collect()
}

fn shared_params(sets: &[(DMatrix<f64>, DMatrix<f64>)], basis: Basis) -> GpParams {
    let ys: Vec<_> = sets.iter().map(|(_, y)| y).collect();
    GpParams::default()
        .output_scaling(pooled_standardization(&ys))
        .basis(basis)
}

/// One `fit_shared` (default 2 restarts, one thread) over `experts` experts, zero-mean GP.
#[divan::bench(args = GP_SHARED_EXPERTS, sample_count = 5, sample_size = 1)]
fn fit_shared_n4_d4_p1(bencher: divan::Bencher, experts: usize) {
    let sets = shared_sets(experts);
    let refs: Vec<_> = sets.iter().map(|(x, y)| (x, y)).collect();
    let params = shared_params(&sets, Basis::None);
    bencher.bench(|| params.fit_shared(&refs).unwrap());
}

/// As `fit_shared_n4_d4_p1` with the linear basis (σ_b², σ_l² optimised too).
#[divan::bench(args = GP_SHARED_EXPERTS, sample_count = 5, sample_size = 1)]
fn fit_shared_linear_basis_n4_d4_p1(bencher: divan::Bencher, experts: usize) {
    let sets = shared_sets(experts);
    let refs: Vec<_> = sets.iter().map(|(x, y)| (x, y)).collect();
    let basis = Basis::Linear {
        bias: Tuning::default(),
        slope: Tuning::default(),
    };
    let params = shared_params(&sets, basis);
    bencher.bench(|| params.fit_shared(&refs).unwrap());
}

/// Mean and variances at GP_N_QUERIES points (O(n²) each from the cached factor).
#[divan::bench(args = [4, 256, 2048], sample_count = 10)]
fn predict_1000(bencher: divan::Bencher, n: usize) {
    let (x, y) = data(n, 30, 7);
    let gp = GpParams::fixed(Kernel::SquaredExponential, &hyp())
        .fit(&x, &y)
        .unwrap();
    let (q, _) = data(GP_N_QUERIES, 1, 99);
    bencher.bench(|| gp.predict_batch(&q).unwrap());
}

/// The dense kernels of one LML + gradient evaluation at n = 1024 on one thread (`Par::Seq`),
/// each counted in flops, beside faer's DGEMM on the same core (the roofline).
///
/// Flops: DGEMM 2n³; Cholesky n³/3; triangular inverse n³/3; the lower half of `L⁻ᵀL⁻¹` n³/3
/// (faer's `llt::inverse::inverse` = the last two, 2n³/3). One evaluation does the Cholesky and
/// the inverse (n³ in all) plus O(n² d) for the kernel fill and the gradient sweep.
mod roofline {
    use divan::counter::ItemsCount;
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::llt;
    use faer::{Accum, Mat, Par};

    const N: usize = 1024;

    fn cube() -> f64 {
        (N as f64).powi(3)
    }

    /// A well-conditioned SPD matrix: the SE kernel of a 1-D grid plus 0.01 I.
    fn spd() -> Mat<f64> {
        Mat::from_fn(N, N, |i, j| {
            let d = (i as f64 - j as f64) / N as f64;
            (-0.5 * d * d / 0.01).exp() + if i == j { 0.01 } else { 0.0 }
        })
    }

    fn factor(a: &Mat<f64>) -> Mat<f64> {
        let mut l = a.clone();
        let req = llt::factor::cholesky_in_place_scratch::<f64>(N, Par::Seq, Default::default());
        let mut mem = MemBuffer::new(req);
        llt::factor::cholesky_in_place(
            l.as_mut(),
            Default::default(),
            Par::Seq,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .expect("SPD");
        l
    }

    /// C = A B, 2n³ flops: the single-core DGEMM rate the others are measured against.
    #[divan::bench(sample_count = 10)]
    fn dgemm_n1024(bencher: divan::Bencher) {
        let a = Mat::<f64>::from_fn(N, N, |i, j| ((i * 7 + j * 3) % 11) as f64 - 5.0);
        let b = Mat::<f64>::from_fn(N, N, |i, j| ((i * 5 + j) % 13) as f64 - 6.0);
        let mut c = Mat::<f64>::zeros(N, N);
        bencher
            .counter(ItemsCount::new((2.0 * cube()) as u64))
            .bench_local(|| {
                faer::linalg::matmul::matmul(c.as_mut(), Accum::Replace, &a, &b, 1.0, Par::Seq)
            });
    }

    /// Cholesky factor in place, n³/3 flops.
    #[divan::bench(sample_count = 10)]
    fn cholesky_n1024(bencher: divan::Bencher) {
        let a = spd();
        let req = llt::factor::cholesky_in_place_scratch::<f64>(N, Par::Seq, Default::default());
        let mut mem = MemBuffer::new(req);
        let mut l = a.clone();
        bencher
            .counter(ItemsCount::new((cube() / 3.0) as u64))
            .bench_local(|| {
                l.copy_from(&a);
                llt::factor::cholesky_in_place(
                    l.as_mut(),
                    Default::default(),
                    Par::Seq,
                    MemStack::new(&mut mem),
                    Default::default(),
                )
                .expect("SPD")
            });
    }

    /// L⁻¹ of a lower-triangular factor, n³/3 flops.
    #[divan::bench(sample_count = 10)]
    fn triangular_inverse_n1024(bencher: divan::Bencher) {
        let l = factor(&spd());
        let mut out = Mat::<f64>::zeros(N, N);
        bencher
            .counter(ItemsCount::new((cube() / 3.0) as u64))
            .bench_local(|| {
                faer::linalg::triangular_inverse::invert_lower_triangular(
                    out.as_mut(),
                    l.as_ref(),
                    Par::Seq,
                )
            });
    }

    /// Lower half of K⁻¹ = L⁻ᵀL⁻¹ from L (potri: triangular inverse + triangular product),
    /// 2n³/3 flops.
    #[divan::bench(sample_count = 10)]
    fn llt_inverse_n1024(bencher: divan::Bencher) {
        let l = factor(&spd());
        let mut out = Mat::<f64>::zeros(N, N);
        let mut mem = MemBuffer::new(llt::inverse::inverse_scratch::<f64>(N, Par::Seq));
        bencher
            .counter(ItemsCount::new((2.0 * cube() / 3.0) as u64))
            .bench_local(|| {
                llt::inverse::inverse(out.as_mut(), l.as_ref(), Par::Seq, MemStack::new(&mut mem))
            });
    }
}
