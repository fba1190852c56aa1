//! The large-n path (n > SMALL_N): the fused column sweep against the previous gradient code and
//! finite differences, the blocked inverse against a solve, and thread-count independence.

use chacha20::ChaCha8Rng;
use nalgebra::DMatrix;
use rand::{RngExt, SeedableRng};

use super::KERNELS;
use crate::lml::{Data, SCALAR_ONLY, SMALL_N, Workspace, sq_dist};
use crate::{Hyperparameters, Kernel, log_marginal_likelihood_and_gradient};

/// Random inputs in [−1, 1]^d (a few rows repeated: coincident inputs), smooth outputs + noise.
fn problem(n: usize, d: usize, p: usize, seed: u64) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = DMatrix::from_fn(n, d, |_, _| rng.random_range(-1.0..1.0));
    if n > 3 {
        let src = x.row(0).into_owned();
        x.row_mut(n - 1).copy_from(&src);
    }
    let y = DMatrix::from_fn(n, p, |i, c| {
        let s: f64 = (0..d).map(|k| ((k + c + 1) as f64 * x[(i, k)]).sin()).sum();
        s + 0.1 * rng.random_range(-1.0..1.0)
    });
    (x, y)
}

fn random_hyp(d: usize, basis: bool, rng: &mut ChaCha8Rng) -> Hyperparameters {
    Hyperparameters {
        signal_variance: rng.random_range(0.3..3.0),
        length_scales: (0..d).map(|_| rng.random_range(0.2..2.0)).collect(),
        noise_variance: rng.random_range(0.01..0.3),
        bias_variance: if basis {
            rng.random_range(0.1..2.0)
        } else {
            0.0
        },
        slope_variance: if basis {
            rng.random_range(0.1..2.0)
        } else {
            0.0
        },
    }
}

/// (LML, gradient) of the current code and of the previous gradient code (one running sum).
fn both(
    kernel: Kernel,
    h: &Hyperparameters,
    x: &DMatrix<f64>,
    y: &DMatrix<f64>,
    parallel: bool,
) -> ((f64, Vec<f64>), (f64, Vec<f64>)) {
    let data = Data::new(x, y);
    let mut work = Workspace::with_parallel(data.n, data.d, data.p, parallel);
    let mut g_new = vec![0.0; h.n_packed()];
    let l_new = work.evaluate(kernel, h, &data, Some(&mut g_new)).unwrap();
    let mut g_old = vec![0.0; h.n_packed()];
    let l_old = work
        .evaluate_reference(kernel, h, &data, &mut g_old)
        .unwrap();
    ((l_new, g_new), (l_old, g_old))
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1.0)
}

/// The fused sweep against the previous implementation on random problems, every kernel, with
/// and without the basis, one and several outputs, small and large n. Measured: ≤ 3e-15.
#[test]
fn column_sweep_matches_previous_gradient() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut worst: f64 = 0.0;
    for (case, &(n, d, p)) in [
        (1, 1, 1),
        (2, 3, 1),
        (SMALL_N + 1, 2, 1),
        (40, 3, 2),
        (150, 4, 1),
        (300, 3, 3),
    ]
    .iter()
    .enumerate()
    {
        let (x, y) = problem(n, d, p, case as u64);
        for kernel in KERNELS {
            for basis in [false, true] {
                let h = random_hyp(d, basis, &mut rng);
                let ((l_new, g_new), (l_old, g_old)) = both(kernel, &h, &x, &y, false);
                assert_eq!(l_new, l_old, "the LML is computed as before");
                for (i, (a, b)) in g_new.iter().zip(&g_old).enumerate() {
                    let e = rel(*a, *b);
                    assert!(
                        e < 1e-10,
                        "n={n} {kernel:?} basis={basis} entry {i}: {a} vs {b}"
                    );
                    worst = worst.max(e);
                }
            }
        }
    }
    assert!(worst < 1e-10);
}

/// Central differences (step 1e-5 in log space) on the large path, one point, two points and a
/// noise-dominated problem (σ_f² at its lower bound), relative error below 1e-6.
#[test]
fn large_path_gradient_matches_central_differences() {
    let cases: [(usize, f64); 4] = [(1, 1.0), (2, 1.0), (80, 1.0), (80, 1e-5)];
    for (n, sf2) in cases {
        let (x, y) = problem(n, 2, 1, 40 + n as u64);
        for kernel in KERNELS {
            let h = Hyperparameters {
                signal_variance: sf2,
                length_scales: vec![0.7, 0.4],
                noise_variance: 0.05,
                bias_variance: 0.0,
                slope_variance: 0.0,
            };
            let (_, g) = log_marginal_likelihood_and_gradient(kernel, &h, &x, &y).unwrap();
            let v = h.to_log();
            for i in 0..v.len() {
                let at = |delta: f64| {
                    let mut w = v.clone();
                    w[i] += delta;
                    let h = Hyperparameters::from_log(&w);
                    log_marginal_likelihood_and_gradient(kernel, &h, &x, &y)
                        .unwrap()
                        .0
                };
                let fd = (at(1e-5) - at(-1e-5)) / 2e-5;
                let err = (g[i] - fd).abs() / g[i].abs().max(1.0);
                assert!(
                    err < 1e-6,
                    "n={n} σ_f²={sf2} {kernel:?} entry {i}: {} vs {fd}",
                    g[i]
                );
            }
        }
    }
}

/// The lower triangle of K⁻¹ (the small path's `L⁻ᵀL⁻¹`; the large path's blocked backward
/// recurrence, at n = 300 over three blocks, the last one short) against a Cholesky solve of
/// `K X = I`, to faer's tolerance `eps · 8 · n` times the condition estimate `‖K‖ ‖X‖`.
#[test]
fn symmetric_inverse_matches_solve() {
    for (n, seed) in [(SMALL_N + 3, 1), (200, 2), (300, 4)] {
        let (x, y) = problem(n, 3, 1, seed);
        let h = Hyperparameters::new(1.2, vec![0.6, 0.8, 1.1], 0.05);
        let data = Data::new(&x, &y);
        let mut work = Workspace::with_parallel(n, 3, 1, false);
        let mut g = vec![0.0; h.n_packed()];
        work.evaluate(Kernel::SquaredExponential, &h, &data, Some(&mut g))
            .unwrap();
        let k = DMatrix::from_fn(n, n, |i, j| {
            let r2: f64 = (0..3)
                .map(|c| ((x[(i, c)] - x[(j, c)]) / h.length_scales[c]).powi(2))
                .sum();
            h.signal_variance * (-0.5 * r2).exp() + if i == j { h.noise_variance } else { 0.0 }
        });
        let solved = k
            .clone()
            .cholesky()
            .expect("SPD")
            .solve(&DMatrix::identity(n, n));
        let tol = f64::EPSILON * 8.0 * n as f64 * k.norm() * solved.norm();
        let lower = work.kinv_lower();
        for j in 0..n {
            for i in j..n {
                let e = (lower[j * n + i] - solved[(i, j)]).abs();
                assert!(
                    e <= tol,
                    "n={n} ({i}, {j}): {} vs {} (tol {tol:e})",
                    lower[j * n + i],
                    solved[(i, j)]
                );
            }
        }
    }
}

/// The fill, the blocked Cholesky and inverse and the sweep on rayon's pool give the same bits
/// as the sequential code, with one and with two threads (n = 400: four column blocks).
#[test]
fn one_and_two_threads_identical() {
    let (x, y) = problem(400, 3, 2, 9);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for kernel in KERNELS {
        let h = random_hyp(3, kernel == Kernel::Matern52, &mut rng);
        let (seq, _) = both(kernel, &h, &x, &y, false);
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("a thread pool");
            let (par, _) = pool.install(|| both(kernel, &h, &x, &y, true));
            assert_eq!(
                seq.0.to_bits(),
                par.0.to_bits(),
                "{kernel:?} {threads} threads: LML"
            );
            for (a, b) in seq.1.iter().zip(&par.1) {
                assert_eq!(
                    a.to_bits(),
                    b.to_bits(),
                    "{kernel:?} {threads} threads: gradient"
                );
            }
        }
    }
}

/// A whole fit at n > PAR_MIN_N from a plain thread (rayon's global pool) and from inside a
/// two-thread pool (sequential GPs) gives the same model.
#[test]
fn fit_is_the_same_inside_and_outside_a_pool() {
    let (x, y) = problem(300, 2, 1, 21);
    let params = crate::GpParams::default().n_restarts(1);
    let outside = params.fit(&x, &y).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("a thread pool");
    let inside = pool.install(|| params.fit(&x, &y).unwrap());
    assert_eq!(outside, inside);
}

/// The fitted model reuses the optimiser's last factor when that evaluation was the optimum:
/// its factor, α and LML are those of a model built afresh at the fitted hyperparameters, to the
/// bit (also with restarts, where the best start may not be the last one evaluated).
#[test]
fn the_fitted_model_is_the_model_built_at_its_hyperparameters() {
    let (x, y) = problem(80, 2, 2, 5);
    for restarts in [0, 2] {
        let gp = crate::GpParams::default()
            .n_restarts(restarts)
            .fit(&x, &y)
            .unwrap();
        let fresh = crate::Gp::with_hyperparameters(
            gp.kernel(),
            gp.hyperparameters().clone(),
            &x,
            &y,
            &crate::OutputScaling::Standardize,
        )
        .unwrap();
        let bits = |m: &DMatrix<f64>| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&gp.chol), bits(&fresh.chol), "restarts {restarts}");
        assert_eq!(bits(&gp.alpha), bits(&fresh.alpha), "restarts {restarts}");
        assert_eq!(
            gp.log_marginal_likelihood().to_bits(),
            fresh.log_marginal_likelihood().to_bits()
        );
    }
}

/// A GP with more than `SMALL_N` rows is fitted by projected L-BFGS on the box itself: the
/// length scale of an input the outputs do not depend on runs to its upper bound and sits
/// exactly on it (the `tanh` reparametrisation of small problems only approaches a bound, one
/// evaluation after another: issue 23's problem B, 49 evaluations and ℓ₃ = 97,500 before), and
/// the result is a KKT point of the box-constrained problem, reached in a few dozen evaluations.
#[test]
fn an_irrelevant_input_ends_exactly_on_its_bound() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = 60;
    assert!(n > SMALL_N);
    let x: DMatrix<f64> = DMatrix::from_fn(n, 3, |_, _| rng.random_range(-3.0..3.0));
    let y = DMatrix::from_fn(n, 1, |i, _| {
        x[(i, 0)].sin() * x[(i, 1)].cos() + 0.1 * rng.random_range(-1.0..1.0)
    });
    // Tolerances tight enough that only a KKT point stops the fit.
    let gp = crate::GpParams::default()
        .n_restarts(0)
        .tol_cost(0.0)
        .tol_grad(1e-9)
        .fit(&x, &y)
        .unwrap();
    let h = gp.hyperparameters();
    assert_eq!(h.length_scales[2], crate::DEFAULT_BOUNDS.1, "{h:?}");
    let r = gp.report();
    assert!(r.converged && r.n_evaluations < 100, "{r:?}");
    // KKT: the free log-hyperparameters' gradient vanishes, the bound one points out of the box.
    let ys = gp.scaling().apply(&y);
    let (_, grad) =
        log_marginal_likelihood_and_gradient(Kernel::SquaredExponential, h, &x, &ys).unwrap();
    for (i, g) in grad.iter().enumerate() {
        if i == 3 {
            assert!(*g > -1e-6, "ln ℓ₃ gradient {g}: the bound is not optimal");
        } else {
            assert!(g.abs() < 1e-3, "gradient {i}: {g} ({grad:?})");
        }
    }
}

/// The projected L-BFGS of large problems on every configuration the tanh path of small ones
/// serves: the three kernels, a linear basis, a fixed hyperparameter, a hyperparameter prior,
/// restarts and a shared fit of two datasets. Each result lies in its bounds, reports
/// convergence, and is a KKT point (projected gradient small).
#[test]
fn large_fits_converge_to_kkt_points_in_every_configuration() {
    use crate::{Basis, GpParams, HyperPrior, Tuning};
    let (x1, y1) = problem(40, 2, 2, 11);
    let (x2, y2) = problem(30, 2, 2, 12);
    let bounds = Tuning::Optimised {
        lower: 1e-5,
        upper: 1e5,
    };
    let configs: Vec<(&str, GpParams)> = vec![
        ("se", GpParams::new(Kernel::SquaredExponential)),
        ("m32", GpParams::new(Kernel::Matern32)),
        (
            "m52 + restarts",
            GpParams::new(Kernel::Matern52).n_restarts(3),
        ),
        (
            "basis",
            GpParams::default().basis(Basis::Linear {
                bias: bounds,
                slope: bounds,
            }),
        ),
        (
            "fixed signal",
            GpParams::default().signal_variance(Tuning::Fixed(1.5)),
        ),
        (
            "prior",
            GpParams::default().hyper_prior(Some(HyperPrior {
                log_mean: vec![0.0, 0.0, 0.0, -3.0],
                log_sd: 1.0,
            })),
        ),
    ];
    for (name, params) in configs {
        for shared in [false, true] {
            let pairs: Vec<(&DMatrix<f64>, &DMatrix<f64>)> = if shared {
                vec![(&x1, &y1), (&x2, &y2)]
            } else {
                vec![(&x1, &y1)]
            };
            let gps = params.fit_shared(&pairs).unwrap();
            let r = gps[0].report();
            assert!(r.converged, "{name} shared={shared}: {r:?}");
            assert!(
                r.gradient_norm < 1e-2,
                "{name} shared={shared}: projected gradient {}",
                r.gradient_norm
            );
            let h = gps[0].hyperparameters();
            let values = [h.signal_variance, h.noise_variance]
                .into_iter()
                .chain(h.length_scales.iter().copied());
            for v in values {
                assert!((1e-5..=1e5).contains(&v), "{name}: {h:?}");
            }
            if name == "fixed signal" {
                assert_eq!(h.signal_variance, 1.5);
            }
            // A finite objective, and the line searches' trials counted as evaluations.
            assert!(r.objective.is_finite() && r.n_evaluations > r.n_iter as usize);
        }
    }
}

/// The squared exponential's vector fill and sweep (AVX2 + FMA where the CPU has them) give the
/// bits of the scalar code, and every unit kernel value is `mp_simd::exp_nonpos(−½ r²)` of the
/// scaled squared distance, at sizes around the 16-row blocks and for 1–6 inputs.
#[test]
fn vector_fill_and_sweep_equal_the_scalar_code_to_the_bit() {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    for (n, d, p) in [
        (13, 1, 1),
        (16, 2, 1),
        (17, 3, 2),
        (31, 3, 1),
        (33, 4, 1),
        (64, 5, 3),
        (101, 6, 1),
        (257, 3, 1),
    ] {
        let (x, y) = problem(n, d, p, n as u64);
        let h = random_hyp(d, false, &mut rng);
        let data = Data::new(&x, &y);
        let run = |scalar: bool| {
            SCALAR_ONLY.with(|s| s.set(scalar));
            let mut work = Workspace::with_parallel(n, d, p, false);
            let mut g = vec![0.0; h.n_packed()];
            let l = work
                .evaluate(Kernel::SquaredExponential, &h, &data, Some(&mut g))
                .unwrap();
            SCALAR_ONLY.with(|s| s.set(false));
            (l, g, work.unit_kernel_lower().to_vec())
        };
        let (fast, scalar) = (run(false), run(true));
        assert_eq!(fast.0.to_bits(), scalar.0.to_bits(), "n={n} d={d}: LML");
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&fast.1), bits(&scalar.1), "n={n} d={d}: gradient");
        let scaled: Vec<f64> = (0..n)
            .flat_map(|i| (0..d).map(move |a| (i, a)))
            .map(|(i, a)| x[(i, a)] / h.length_scales[a])
            .collect();
        for j in 0..n {
            for i in j + 1..n {
                let r2 = sq_dist(&scaled[i * d..(i + 1) * d], &scaled[j * d..(j + 1) * d]);
                let want = mp_simd::exp_nonpos(-0.5 * r2);
                for (which, kf) in [("vector", &fast.2), ("scalar", &scalar.2)] {
                    assert_eq!(
                        kf[j * n + i].to_bits(),
                        want.to_bits(),
                        "n={n} d={d} ({i}, {j}) {which}"
                    );
                }
            }
        }
    }
}
