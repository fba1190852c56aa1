//! The fast passes against the reference: the AVX-512 and AVX2 dispatches against the baseline build of the
//! same code, the fixed-`D` kernels against the generic one, and the log-likelihood against a
//! naive log-sum-exp with `f64::exp` / `f64::ln`.

use super::*;
use chacha20::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

/// A random mixture: means in `[-spread, spread]`, covariances `A Aᵀ + 0.1 I` with `A`
/// uniform in `[-1, 1]`, weights uniform in `[0.1, 1]` (normalised).
fn random_packed(d: usize, k: usize, spread: f64, rng: &mut ChaCha8Rng) -> Packed {
    let mut p = Packed::new(d, k);
    let w: Vec<f64> = (0..k).map(|_| rng.random_range(0.1..1.0)).collect();
    let total: f64 = w.iter().sum();
    for c in 0..k {
        let mean: Vec<f64> = (0..d).map(|_| rng.random_range(-spread..spread)).collect();
        let a: Vec<f64> = (0..d * d).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut cov = vec![0.0; d * d];
        for i in 0..d {
            for j in 0..d {
                cov[i * d + j] = (0..d).map(|t| a[i * d + t] * a[j * d + t]).sum::<f64>()
                    + if i == j { 0.1 } else { 0.0 };
            }
        }
        linalg::cholesky_in_place(&mut cov, d).unwrap();
        p.set_component(c, w[c] / total, &mean, &cov);
    }
    p
}

fn random_rows(n: usize, d: usize, spread: f64, rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..n * d)
        .map(|_| rng.random_range(-spread..spread))
        .collect()
}

/// `|a − b| ≤ tol · max(1, |b|)`.
fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

fn assert_stats_close(a: &ChunkStats, b: &ChunkStats, tol: f64, what: &str) {
    assert!(close(a.ll, b.ll, tol), "{what}: ll {} vs {}", a.ll, b.ll);
    assert_eq!(a.worst.1, b.worst.1, "{what}: worst sample");
    for (name, x, y) in [
        ("nk", &a.nk, &b.nk),
        ("s1", &a.s1, &b.s1),
        ("s2", &a.s2, &b.s2),
    ] {
        assert_eq!(x.len(), y.len());
        for (i, (u, v)) in x.iter().zip(y).enumerate() {
            assert!(close(*u, *v, tol), "{what}: {name}[{i}] {u} vs {v}");
        }
    }
}

/// `ln π_c N(x; μ_c, Σ_c)` for every component, by the definitions.
fn log_weighted_densities(p: &Packed, x: &[f64]) -> Vec<f64> {
    let d = p.d;
    (0..p.k)
        .map(|c| {
            let mut y = vec![0.0; d];
            let m = linalg::whitened_sq(
                d,
                |a| x[a],
                &p.means[c * d..(c + 1) * d],
                &p.chol[c * d * d..(c + 1) * d * d],
                &p.inv_diag[c * d..(c + 1) * d],
                &mut y,
            );
            p.log_c[c] - 0.5 * m
        })
        .collect()
}

/// Σ_i ln Σ_c π_c N(x_i; μ_c, Σ_c) with the standard library's `exp` and `ln`.
fn naive_ll(p: &Packed, rows: &[f64]) -> f64 {
    rows.chunks_exact(p.d)
        .map(|x| linalg::log_sum_exp(&log_weighted_densities(p, x)))
        .sum()
}

/// The first row with the smallest `max_c ln π_c N(x_i)`, by a strict `<` scan over rows (the
/// kernel's re-seeding candidate), and that value.
fn naive_worst(p: &Packed, rows: &[f64]) -> (f64, usize) {
    let mut worst = (f64::INFINITY, usize::MAX);
    for (i, x) in rows.chunks_exact(p.d).enumerate() {
        let best = log_weighted_densities(p, x)
            .into_iter()
            .fold(f64::NEG_INFINITY, f64::max);
        if best < worst.0 {
            worst = (best, i);
        }
    }
    worst
}

/// Dimensions with and without a fixed-size kernel, `K = 1` and more, sizes below, at and
/// above one chunk (and not multiples of the 4 lanes).
const DIMS: [usize; 7] = [1, 2, 3, 4, 5, 7, 9];
const KS: [usize; 3] = [1, 3, 7];
// 12 and 31 end an eight-lane loop with one four-lane block (4 mod 8), 31 then with a scalar
// remainder; 845 ends its last chunk so too (77 = 9 · 8 + 4 + 1).
const NS: [usize; 8] = [
    1,
    3,
    12,
    17,
    31,
    CHUNK_ROWS,
    CHUNK_ROWS + 1,
    3 * CHUNK_ROWS + 77,
];

#[test]
fn fast_path_equals_scalar_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    for d in DIMS {
        for k in KS {
            let p = random_packed(d, k, 3.0, &mut rng);
            for n in NS {
                let rows = random_rows(n, d, 5.0, &mut rng);
                let what = format!("d={d} k={k} n={n}");
                // The same operations in the same order on both paths: the same bits.
                // Auto is the widest level (AVX-512 where the CPU has it), Avx2 the four-lane
                // kernel: both against the baseline.
                for simd in [Simd::Auto, Simd::Avx2] {
                    let what = format!("{what} {simd:?}");
                    for mode in [Mode::Stats, Mode::LogLik] {
                        let fast = pass_with(simd, &p, &rows, mode, false);
                        let slow = pass_with(Simd::Scalar, &p, &rows, mode, false);
                        assert_stats_close(&fast, &slow, 0.0, &what);
                    }
                    let (rf, lf) = responsibilities_with(simd, &p, &rows, false);
                    let (rs, ls) = responsibilities_with(Simd::Scalar, &p, &rows, false);
                    assert_eq!(lf.to_bits(), ls.to_bits(), "{what}: {lf} vs {ls}");
                    for (a, b) in rf.iter().zip(&rs) {
                        assert_eq!(
                            a.to_bits(),
                            b.to_bits(),
                            "{what}: responsibility {a} vs {b}"
                        );
                    }
                    let naive = naive_ll(&p, &rows);
                    assert!(close(lf, naive, 1e-12), "{what}: ll {lf} vs naive {naive}");
                    let fast = pass_with(simd, &p, &rows, Mode::Stats, false);
                    let want = naive_worst(&p, &rows);
                    assert_eq!(fast.worst.1, want.1, "{what}: worst row");
                    assert!(
                        close(fast.worst.0, want.0, 1e-12),
                        "{what}: worst {:?} vs {want:?}",
                        fast.worst
                    );
                }
            }
        }
    }
}

#[test]
fn fixed_dimension_kernels_equal_the_generic_kernel() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for d in [1, 2, 3, 4] {
        for k in KS {
            let p = random_packed(d, k, 2.0, &mut rng);
            for n in [1, 6, CHUNK_ROWS - 1, CHUNK_ROWS] {
                let rows = random_rows(n, d, 4.0, &mut rng);
                let mut sc = Scratch::default();
                let generic = chunk_pass::<0, pulp::Scalar>(
                    pulp::Scalar,
                    &p,
                    &rows,
                    0,
                    Mode::Stats,
                    None,
                    &mut sc,
                );
                let fast = pass_with(Simd::Auto, &p, &rows, Mode::Stats, false);
                // Same operations in the same order: equal to the last bit.
                assert_eq!(generic.ll.to_bits(), fast.ll.to_bits(), "d={d} k={k} n={n}");
                assert_stats_close(&generic, &fast, 0.0, &format!("d={d} k={k} n={n}"));
            }
        }
    }
}

#[test]
fn extreme_log_densities_are_summed_stably() {
    // Samples hundreds of standard deviations from every component: ln N ≈ −10^5, where a
    // plain Σ exp underflows to 0 and only the log-sum-exp form is finite.
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    for d in [2, 3, 6] {
        for k in [1, 2, 7] {
            let p = random_packed(d, k, 1.0, &mut rng);
            let mut rows = random_rows(300, d, 1.0, &mut rng);
            for (i, v) in rows.iter_mut().enumerate() {
                *v += if i % 3 == 0 { 400.0 } else { -250.0 };
            }
            let fast = pass_with(Simd::Auto, &p, &rows, Mode::Stats, false);
            let slow = pass_with(Simd::Scalar, &p, &rows, Mode::Stats, false);
            assert!(
                fast.ll.is_finite() && fast.ll < -1e4,
                "d={d} k={k}: {}",
                fast.ll
            );
            assert_stats_close(&fast, &slow, 1e-12, &format!("extreme d={d} k={k}"));
            let naive = naive_ll(&p, &rows);
            assert!(close(fast.ll, naive, 1e-12), "{} vs {naive}", fast.ll);
            let total: f64 = fast.nk.iter().sum();
            assert!(
                close(total, 300.0, 1e-12),
                "responsibilities sum to {total}"
            );
        }
    }
}

#[test]
fn parallel_and_serial_passes_are_bit_identical() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let p = random_packed(3, 7, 2.0, &mut rng);
    let rows = random_rows(20 * CHUNK_ROWS + 9, 3, 4.0, &mut rng);
    let serial = pass(&p, &rows, Mode::Stats, false);
    let parallel = pass(&p, &rows, Mode::Stats, true);
    assert_eq!(serial.ll.to_bits(), parallel.ll.to_bits());
    assert_stats_close(&serial, &parallel, 0.0, "serial vs parallel");
}

#[test]
fn nearest_centres_match_a_row_by_row_scan() {
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    for d in DIMS {
        for k in KS {
            let mut centres = random_rows(k, d, 2.0, &mut rng);
            if k > 1 {
                // A duplicate centre: the first of the two must win every tie.
                let first: Vec<f64> = centres[..d].to_vec();
                centres[(k - 1) * d..].copy_from_slice(&first);
            }
            for n in NS {
                let rows = random_rows(n, d, 3.0, &mut rng);
                let want: Vec<usize> = rows
                    .chunks_exact(d)
                    .map(|x| {
                        let mut best = (0, f64::INFINITY);
                        for (c, m) in centres.chunks_exact(d).enumerate() {
                            let v: f64 = x.iter().zip(m).map(|(a, b)| (a - b) * (a - b)).sum();
                            if v < best.1 {
                                best = (c, v);
                            }
                        }
                        best.0
                    })
                    .collect();
                for simd in [Simd::Auto, Simd::Scalar] {
                    let mut got = vec![usize::MAX; n];
                    nearest_centres(simd, &centres, d, &rows, &mut got, &mut Scratch::default());
                    assert_eq!(got, want, "d={d} k={k} n={n} {simd:?}");
                }
            }
        }
    }
}

/// Arguments for the vector exponentials: the special values, 4,000 over the whole range,
/// 1,000 near 0, padded with −1 to a multiple of `multiple`.
fn exp_arguments(seed: u64, multiple: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut xs = vec![
        0.0,
        -0.0,
        -1e-300,
        -f64::MIN_POSITIVE,
        -0.5,
        -708.0,
        -707.999_999_999,
        -708.000_000_001,
        -709.0,
        -1e300,
        f64::NEG_INFINITY,
        f64::NAN,
        -f64::NAN,
    ];
    xs.extend((0..4000).map(|_| -rng.random_range(0.0..720.0_f64)));
    xs.extend((0..1000).map(|_| -rng.random_range(0.0..1e-3_f64)));
    while !xs.len().is_multiple_of(multiple) {
        xs.push(-1.0);
    }
    xs
}

/// `got[l]` against `exp_nonpos(x[l])`, to the bit.
fn assert_exp_bits(x: &[f64], got: &[f64]) {
    for (xl, g) in x.iter().zip(got) {
        assert_eq!(g.to_bits(), exp_nonpos(*xl).to_bits(), "exp({xl:e})");
    }
}

#[cfg(target_arch = "x86_64")]
#[test]
fn avx2_exponential_equals_the_scalar_one_to_the_bit() {
    let Some(v3) = pulp::x86::V3::try_new() else {
        return;
    };
    let k = ExpV3::new(v3);
    for x in exp_arguments(3, 8).chunks_exact(8) {
        let a: pulp::f64x4 = bytemuck::cast(<[f64; 4]>::try_from(&x[..4]).expect("4"));
        let b: pulp::f64x4 = bytemuck::cast(<[f64; 4]>::try_from(&x[4..]).expect("4"));
        let got = v3.vectorize(|| exp_nonpos_v3::<2>(v3, [a, b], &k));
        let got: [f64; 8] = bytemuck::cast(got);
        assert_exp_bits(x, &got);
    }
}

#[cfg(target_arch = "x86_64")]
#[test]
fn avx512_exponential_equals_the_scalar_one_to_the_bit() {
    let Some(v4) = pulp::x86::V4::try_new() else {
        return;
    };
    let k = ExpV4::new(v4);
    for x in exp_arguments(4, 16).chunks_exact(16) {
        let a: pulp::f64x8 = bytemuck::cast(<[f64; 8]>::try_from(&x[..8]).expect("8"));
        let b: pulp::f64x8 = bytemuck::cast(<[f64; 8]>::try_from(&x[8..]).expect("8"));
        let got = v4.vectorize(|| exp_nonpos_v4::<2>(v4, [a, b], &k));
        let got: [f64; 16] = bytemuck::cast(got);
        assert_exp_bits(x, &got);
    }
}
