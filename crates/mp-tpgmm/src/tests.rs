//! Crate-level tests: cross-checks against mp-gmm, invariants, closed forms, error paths.

use mp_gmm::{Gaussian, Gmm, GmmParams, Init};
use nalgebra::{DMatrix, DVector, Matrix3, UnitQuaternion, Vector3, dmatrix, dvector};
use proptest::prelude::*;

use crate::model::{fit_dyn, initial_components};
use crate::synthetic::{PlanarTask, demos_of, planar_demos, random_tasks};
use crate::*;

fn grid(n: usize) -> Vec<f64> {
    (0..n).map(|i| i as f64 / (n - 1) as f64).collect()
}

/// RMS distance between a reproduction's means and the task's noise-free path.
fn rms_to_path(r: &Reproduction, task: &PlanarTask) -> f64 {
    let s: f64 = r
        .times
        .iter()
        .enumerate()
        .map(|(i, &t)| {
            let p = task.path(t);
            (r.mean(i)[0] - p[0]).powi(2) + (r.mean(i)[1] - p[1]).powi(2)
        })
        .sum();
    (s / r.n_steps() as f64).sqrt()
}

/// Asserts two Gaussians agree entry-wise within `tol`.
fn assert_gaussians_close(a: &Gaussian, b: &Gaussian, tol: f64) {
    assert!(
        (a.mean() - b.mean()).amax() < tol,
        "means {} vs {}",
        a.mean(),
        b.mean()
    );
    assert!(
        (a.cov() - b.cov()).amax() < tol,
        "covariances {} vs {}",
        a.cov(),
        b.cov()
    );
}

fn proptest_config() -> ProptestConfig {
    ProptestConfig {
        cases: std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(24),
        ..ProptestConfig::default()
    }
}

/// The rigid motion (rotation `angle` about the output origin, then translation) as a frame.
fn rigid(dim: usize, angle: f64, shift: [f64; 2]) -> Frame {
    if dim == 3 {
        Frame::planar(shift, angle)
    } else {
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle);
        Frame::spatial([shift[0], shift[1], 0.0], &q)
    }
}

fn moved(demo: &TpDemonstration, m: &Frame) -> TpDemonstration {
    let mut samples = demo.samples.clone();
    for mut row in samples.row_iter_mut() {
        let x = m.to_global(&row.transpose());
        row.copy_from(&x.transpose());
    }
    TpDemonstration::new(samples, demo.frames.iter().map(|f| m.compose(f)).collect())
}

// --- cross-check with mp-gmm ---------------------------------------------------------------

#[test]
fn one_identity_frame_equals_plain_gmm_em() {
    // One identity frame: the TP-GMM likelihood is the plain GMM likelihood, so EM from the
    // same initial mixture must give the same mixture as mp-gmm's EM.
    let demos: Vec<TpDemonstration> = planar_demos(4, 100, 0.02, 3)
        .into_iter()
        .map(|d| TpDemonstration::new(d.samples, vec![Frame::identity(3)]))
        .collect();
    let n_iter = 25;
    let params = TpGmmParams {
        reg_covar: 1e-6,
        tol: 0.0,
        min_iter: n_iter,
        max_iter: n_iter,
        ..TpGmmParams::default()
    };
    let tp = params.fit(&demos).unwrap();
    assert_eq!(tp.report().n_iter, n_iter);

    let init = initial_components(&params, &demos).unwrap();
    let init_gmm = Gmm::new(
        init.iter().map(|c| c.weight).collect(),
        init.iter().map(|c| c.local[0].clone()).collect(),
    )
    .unwrap();
    let rows: Vec<DMatrix<f64>> = demos.iter().map(|d| d.samples.clone()).collect();
    let n: usize = rows.iter().map(|r| r.nrows()).sum();
    let mut all = DMatrix::zeros(n, 3);
    let mut off = 0;
    for r in &rows {
        all.view_mut((off, 0), (r.nrows(), 3)).copy_from(r);
        off += r.nrows();
    }
    let plain = GmmParams::new(3)
        .reg_covar(1e-6)
        .tol(0.0)
        .max_iter(n_iter)
        .init(Init::Given(init_gmm))
        .fit(&all)
        .unwrap();
    assert_eq!(plain.report().n_iter, n_iter);
    for ((c, g), &w) in tp
        .components()
        .iter()
        .zip(plain.gmm().components())
        .zip(plain.gmm().weights())
    {
        assert!((c.weight - w).abs() < 1e-9, "weight {} vs {w}", c.weight);
        assert_gaussians_close(&c.local[0], g, 1e-9);
    }
    let ll_plain = plain.report().final_log_likelihood;
    assert!((tp.report().final_log_likelihood - ll_plain).abs() < 1e-9);
}

#[test]
fn fixed_and_runtime_dimension_kernels_agree() {
    let demos = planar_demos(4, 80, 0.01, 21);
    for init in [TpGmmInit::TimeBins, TpGmmInit::KMeans] {
        let p = TpGmmParams {
            init,
            ..TpGmmParams::default()
        };
        let (a, b) = (p.fit(&demos).unwrap(), fit_dyn(&p, &demos).unwrap());
        assert_eq!(a.report().n_iter, b.report().n_iter);
        for (x, y) in a.components().iter().zip(b.components()) {
            assert!((x.weight - y.weight).abs() < 1e-12);
            for (g, h) in x.local.iter().zip(&y.local) {
                assert_gaussians_close(g, h, 1e-12);
            }
        }
    }
}

#[test]
fn high_dimensional_demos_use_the_runtime_kernels() {
    // dim 6 (t + 5 outputs) is above the fixed-size kernels (2..=4): fit and reproduction run
    // on the run-time-dimension path and give finite results of the right shape
    let demos: Vec<TpDemonstration> = planar_demos(4, 60, 0.005, 31)
        .into_iter()
        .map(|d| {
            let n = d.samples.nrows();
            let s = DMatrix::from_fn(n, 6, |i, c| match c {
                0..=2 => d.samples[(i, c)],
                _ => (c as f64 * d.samples[(i, 0)]).sin(),
            });
            let lift = |f: &Frame| {
                let mut a = DMatrix::identity(6, 6);
                a.view_mut((0, 0), (3, 3)).copy_from(&f.a);
                let mut b = DVector::zeros(6);
                b.rows_mut(0, 3).copy_from(&f.b);
                Frame::new(a, b)
            };
            TpDemonstration::new(s, d.frames.iter().map(lift).collect())
        })
        .collect();
    let m = TpGmmParams::default().fit(&demos).unwrap();
    assert_eq!(m.dim(), 6);
    let r = m.reproduce(&demos[0].frames, &grid(20)).unwrap();
    assert_eq!(r.n_out(), 5);
    assert!(r.means.iter().all(|v| v.is_finite()));
}

// --- invariances ---------------------------------------------------------------------------

proptest! {
    #![proptest_config(proptest_config())]

    /// Moving every demonstration and all its frames by one rigid motion M leaves the local
    /// data, hence the model, unchanged; reproducing with M-moved frames gives M · trajectory
    /// (means moved, covariances rotated), in 2-D and in 3-D.
    #[test]
    fn common_rigid_motion_moves_the_reproduction(
        angle in -3.0f64..3.0, dx in -5.0f64..5.0, dy in -5.0f64..5.0, seed in 0u64..1000,
        spatial in any::<bool>(),
        method in prop_oneof![Just(ReproductionMethod::ProductThenGmr), Just(ReproductionMethod::GmrThenProduct)],
    ) {
        let mut demos = planar_demos(4, 40, 0.01, seed);
        let mut targets = random_tasks(1, 1.0, seed + 1)[0].frames();
        let dim = if spatial { 4 } else { 3 };
        if spatial {
            // lift [t, x, y] to [t, x, y, z] with z = small wiggle, frames rotated about z
            let lift = |f: &Frame| {
                let r = f.a.view((1, 1), (2, 2));
                let m = Matrix3::new(r[(0, 0)], r[(0, 1)], 0.0, r[(1, 0)], r[(1, 1)], 0.0, 0.0, 0.0, 1.0);
                Frame::spatial_from_matrix([f.b[1], f.b[2], 0.0], &m)
            };
            for d in &mut demos {
                let n = d.samples.nrows();
                d.samples = DMatrix::from_fn(n, 4, |i, c| if c < 3 { d.samples[(i, c)] } else { 0.05 * (7.0 * d.samples[(i, 0)]).sin() });
                d.frames = d.frames.iter().map(lift).collect();
            }
            targets = targets.iter().map(lift).collect();
        }
        let params = TpGmmParams::default();
        let m = rigid(dim, angle, [dx, dy]);
        let base = params.fit(&demos).unwrap();
        let moved_demos: Vec<_> = demos.iter().map(|d| moved(d, &m)).collect();
        let moved_model = params.fit(&moved_demos).unwrap();
        let times = grid(30);
        let r0 = base.reproduce_with(&targets, &times, method).unwrap();
        let moved_targets: Vec<Frame> = targets.iter().map(|f| m.compose(f)).collect();
        let r1 = moved_model.reproduce_with(&moved_targets, &times, method).unwrap();
        let rot = m.a.view((1, 1), (dim - 1, dim - 1)).into_owned();
        let shift = m.b.rows(1, dim - 1).into_owned();
        for s in 0..times.len() {
            let expect = &rot * r0.mean(s) + &shift;
            prop_assert!((r1.mean(s) - &expect).amax() < 1e-6, "mean step {}: {} vs {}", s, r1.mean(s), expect);
            let cov = &rot * r0.cov(s) * rot.transpose();
            prop_assert!((r1.cov(s) - &cov).amax() < 1e-6 * (1.0 + cov.amax()));
        }
    }

    /// The product of Gaussians matches the closed form with explicit inverses (test oracle).
    #[test]
    fn product_matches_closed_form(
        a in prop::collection::vec(-1.0f64..1.0, 9), b in prop::collection::vec(-1.0f64..1.0, 9),
        ma in prop::collection::vec(-3.0f64..3.0, 3), mb in prop::collection::vec(-3.0f64..3.0, 3),
    ) {
        // well-conditioned SPD: M Mᵀ + 0.5 I
        let spd = |v: &[f64]| { let m = DMatrix::from_column_slice(3, 3, v); &m * m.transpose() + DMatrix::identity(3, 3) * 0.5 };
        let (sa, sb) = (spd(&a), spd(&b));
        let (ga, gb) = (Gaussian::new(DVector::from_column_slice(&ma), sa.clone()).unwrap(), Gaussian::new(DVector::from_column_slice(&mb), sb.clone()).unwrap());
        let p = product(&[ga.clone(), gb.clone()]).unwrap();
        let (ia, ib) = (sa.clone().try_inverse().unwrap(), sb.clone().try_inverse().unwrap());
        let cov = (&ia + &ib).try_inverse().unwrap();
        let mean = &cov * (&ia * DVector::from_column_slice(&ma) + &ib * DVector::from_column_slice(&mb));
        prop_assert!((p.cov() - &cov).amax() < 1e-10);
        prop_assert!((p.mean() - &mean).amax() < 1e-10);
        // and mp-gmm's pairwise product agrees
        let q = ga.product(&gb).unwrap();
        prop_assert!((q.mean() - p.mean()).amax() < 1e-10);
        prop_assert!((q.cov() - p.cov()).amax() < 1e-10);
    }

    /// EM never decreases the TP-GMM likelihood, for both initialisations, up to what the
    /// covariance floor costs: `reg_covar · I` added after each M-step moves the covariances
    /// off the M-step's optimum, so at convergence the likelihood can drop by a few parts in
    /// 10⁹ (seed 643: 10.38019182 → 10.38019180, in proptest-regressions/tests.txt).
    /// The bound, 1e-7 relative, is still far below any real EM step.
    #[test]
    fn em_likelihood_is_monotone(seed in 0u64..1000, kmeans in any::<bool>()) {
        let demos = planar_demos(3, 40, 0.01, seed);
        let init = if kmeans { TpGmmInit::KMeans } else { TpGmmInit::TimeBins };
        let m = TpGmmParams { init, seed, ..TpGmmParams::default() }.fit(&demos).unwrap();
        let tr = &m.report().log_likelihood_trace;
        for w in tr.windows(2) {
            prop_assert!(w[1] >= w[0] - 1e-7 * w[0].abs().max(1.0), "{:?}", tr);
        }
        let w: f64 = m.components().iter().map(|c| c.weight).sum();
        prop_assert!((w - 1.0).abs() < 1e-12);
    }
}

// --- reproduction quality and closed forms --------------------------------------------------

#[test]
fn reproducing_training_frames_follows_the_demonstrations() {
    // Tolerance: RMS distance to the noise-free path ≤ 0.08 (paths are ~1.1 long, demo noise
    // ±0.01, K = 3 on a cubic curve) for every training demonstration and both methods.
    let tasks = random_tasks(4, 0.5, 11);
    let demos = demos_of(&tasks, 200, 0.01, 11);
    let model = TpGmmParams::default().fit(&demos).unwrap();
    for method in [
        ReproductionMethod::ProductThenGmr,
        ReproductionMethod::GmrThenProduct,
    ] {
        for task in &tasks {
            let r = model
                .reproduce_with(&task.frames(), &grid(100), method)
                .unwrap();
            let e = rms_to_path(&r, task);
            assert!(e < 0.08, "{method:?}: rms {e}");
        }
    }
}

#[test]
fn rigidly_related_demos_reproduce_like_plain_gmr() {
    // All demos are one task moved rigidly: TP-GMM must generalise to any rigid placement as
    // well as GMR fits one demo (RMS ≤ 0.02 for K = 3 on this curve).
    let base = PlanarTask {
        start_xy: [0.0, 0.0],
        start_angle_rad: 0.3,
        end_xy: [1.0, 0.5],
        end_angle_rad: -0.4,
    };
    let tasks: Vec<PlanarTask> = [
        (0.0, [0.0, 0.0]),
        (0.5, [1.0, 0.0]),
        (-0.7, [0.0, 2.0]),
        (1.5, [-1.0, 0.3]),
    ]
    .iter()
    .map(|&(a, d)| move_task(&base, a, d))
    .collect();
    let demos = demos_of(&tasks, 200, 0.01, 5);
    let model = TpGmmParams::default().fit(&demos).unwrap();
    let new = move_task(&base, 2.5, [3.0, -3.0]);
    let r = model.reproduce(&new.frames(), &grid(100)).unwrap();
    assert!(rms_to_path(&r, &new) < 0.02, "{}", rms_to_path(&r, &new));
}

fn move_task(t: &PlanarTask, angle: f64, d: [f64; 2]) -> PlanarTask {
    let (s, c) = angle.sin_cos();
    let r = |p: [f64; 2]| [c * p[0] - s * p[1] + d[0], s * p[0] + c * p[1] + d[1]];
    PlanarTask {
        start_xy: r(t.start_xy),
        start_angle_rad: t.start_angle_rad + angle,
        end_xy: r(t.end_xy),
        end_angle_rad: t.end_angle_rad + angle,
    }
}

#[test]
fn product_of_two_scalars_matches_textbook_formula() {
    let a = Gaussian::new(dvector![1.0], dmatrix![4.0]).unwrap();
    let b = Gaussian::new(dvector![3.0], dmatrix![1.0]).unwrap();
    let p = product(&[a, b]).unwrap();
    // μ = (μ1 σ2² + μ2 σ1²) / (σ1² + σ2²) = (1 + 12) / 5, σ² = σ1² σ2² / (σ1² + σ2²) = 4/5
    assert!((p.mean()[0] - 13.0 / 5.0).abs() < 1e-14);
    assert!((p.cov()[(0, 0)] - 0.8).abs() < 1e-14);
}

#[test]
fn reproduction_components_are_products_of_transformed_locals() {
    let demos = planar_demos(4, 60, 0.01, 2);
    let model = TpGmmParams::default().fit(&demos).unwrap();
    let frames = random_tasks(1, 1.0, 77)[0].frames();
    let r = model.reproduce(&frames, &grid(5)).unwrap();
    for (c, g) in model.components().iter().zip(r.gmm.components()) {
        let moved: Vec<Gaussian> = c
            .local
            .iter()
            .zip(&frames)
            .map(|(l, f)| f.transform_gaussian(l).unwrap())
            .collect();
        assert_gaussians_close(&product(&moved).unwrap(), g, 1e-10);
    }
}

#[test]
fn both_methods_agree_with_one_frame() {
    // With P = 1 the frame's affine map commutes with GMR on time: both orders are exact.
    let demos: Vec<TpDemonstration> = planar_demos(4, 60, 0.01, 8)
        .into_iter()
        .map(|d| {
            let f = d.frames[0].clone();
            TpDemonstration::new(d.samples, vec![f])
        })
        .collect();
    let model = TpGmmParams::default().fit(&demos).unwrap();
    let frames = [Frame::planar([0.3, -0.2], 0.7)];
    let a = model
        .reproduce_with(&frames, &grid(50), ReproductionMethod::ProductThenGmr)
        .unwrap();
    let b = model
        .reproduce_with(&frames, &grid(50), ReproductionMethod::GmrThenProduct)
        .unwrap();
    assert!((&a.means - &b.means).amax() < 1e-9);
    assert!((&a.covs - &b.covs).amax() < 1e-9);
}

#[test]
fn reproduction_covariances_are_spd_and_shapes_match() {
    let demos = planar_demos(4, 80, 0.01, 4);
    let model = TpGmmParams::default().fit(&demos).unwrap();
    let frames = random_tasks(1, 1.0, 5)[0].frames();
    for method in [
        ReproductionMethod::ProductThenGmr,
        ReproductionMethod::GmrThenProduct,
    ] {
        let r = model.reproduce_with(&frames, &grid(17), method).unwrap();
        assert_eq!((r.n_steps(), r.n_out()), (17, 2));
        for s in 0..17 {
            let c = r.cov(s).into_owned();
            assert!((&c - c.transpose()).amax() < 1e-12);
            assert!(c.cholesky().is_some());
        }
    }
}

// --- frames ----------------------------------------------------------------------------------

#[test]
fn spatial_frame_from_quaternion_matches_matrix_and_keeps_time() {
    let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
    let f = Frame::spatial([1.0, 2.0, 3.0], &q);
    let g = Frame::spatial_from_matrix([1.0, 2.0, 3.0], q.to_rotation_matrix().matrix());
    assert!((&f.a - &g.a).amax() < 1e-15);
    let x = f.to_global(&dvector![0.25, 1.0, 0.0, 0.0]);
    assert_eq!(x[0], 0.25);
    let rx = q * Vector3::x();
    assert!((x.rows(1, 3) - (rx + Vector3::new(1.0, 2.0, 3.0))).amax() < 1e-14);
    // compose: (M ∘ F)(x) = M(F(x))
    let m = Frame::spatial(
        [0.0, -1.0, 0.5],
        &UnitQuaternion::from_euler_angles(0.0, 0.4, 0.0),
    );
    let y = dvector![0.5, 0.1, 0.2, 0.3];
    assert!((m.compose(&f).to_global(&y) - m.to_global(&f.to_global(&y))).amax() < 1e-14);
}

#[test]
fn spatial_model_reproduces_planar_model_in_the_plane() {
    // A 3-D TP-GMM of planar data (z = 0, frames rotating about z) gives the planar
    // model's trajectory with z = 0.
    let demos = planar_demos(4, 60, 0.01, 9);
    let lift_f = |f: &Frame| {
        Frame::spatial(
            [f.b[1], f.b[2], 0.0],
            &UnitQuaternion::from_axis_angle(&Vector3::z_axis(), f.a[(2, 1)].atan2(f.a[(1, 1)])),
        )
    };
    let demos3: Vec<TpDemonstration> = demos
        .iter()
        .map(|d| {
            let n = d.samples.nrows();
            // z is tiny noise-free wiggle so its variance is not only the regulariser
            TpDemonstration::new(
                DMatrix::from_fn(n, 4, |i, c| if c < 3 { d.samples[(i, c)] } else { 0.0 }),
                d.frames.iter().map(lift_f).collect(),
            )
        })
        .collect();
    let params = TpGmmParams {
        reg_covar: 1e-6,
        ..TpGmmParams::default()
    };
    let m2 = params.fit(&demos).unwrap();
    let m3 = params.fit(&demos3).unwrap();
    let frames = random_tasks(1, 1.0, 3)[0].frames();
    let frames3: Vec<Frame> = frames.iter().map(lift_f).collect();
    let r2 = m2.reproduce(&frames, &grid(20)).unwrap();
    let r3 = m3.reproduce(&frames3, &grid(20)).unwrap();
    for s in 0..20 {
        assert!((r3.mean(s).rows(0, 2) - r2.mean(s)).amax() < 1e-6);
        assert!(r3.mean(s)[2].abs() < 1e-9);
    }
}

// --- determinism and serde -------------------------------------------------------------------

#[test]
fn kmeans_init_is_deterministic_per_seed() {
    let demos = planar_demos(4, 60, 0.01, 12);
    let p = TpGmmParams {
        init: TpGmmInit::KMeans,
        seed: 42,
        ..TpGmmParams::default()
    };
    assert_eq!(p.fit(&demos).unwrap(), p.fit(&demos).unwrap());
}

#[test]
fn model_round_trips_through_bincode_serde() {
    let demos = planar_demos(4, 60, 0.01, 13);
    let model = TpGmmParams::default().fit(&demos).unwrap();
    let cfg = bincode::config::standard().with_limit::<{ 1 << 20 }>();
    let bytes = bincode::serde::encode_to_vec(&model, cfg).unwrap();
    let (back, used): (TpGmm, usize) = bincode::serde::decode_from_slice(&bytes, cfg).unwrap();
    assert_eq!(used, bytes.len());
    assert_eq!(back, model);
    let frames = random_tasks(1, 1.0, 1)[0].frames();
    let r = model.reproduce(&frames, &grid(10)).unwrap();
    let bytes = bincode::serde::encode_to_vec(&r, cfg).unwrap();
    let (back, _): (Reproduction, usize) = bincode::serde::decode_from_slice(&bytes, cfg).unwrap();
    assert_eq!(
        (&back.times, &back.means, &back.covs, back.method),
        (&r.times, &r.means, &r.covs, r.method)
    );
    // mp-gmm re-normalises weights on decoding (w / Σw), which may move them by an ulp
    for (a, b) in back.gmm.weights().iter().zip(r.gmm.weights()) {
        assert!((a - b).abs() <= 4.0 * f64::EPSILON);
    }
    assert_eq!(back.gmm.components(), r.gmm.components());
}

// --- errors ----------------------------------------------------------------------------------

#[test]
fn invalid_inputs_give_typed_errors() {
    let demos = planar_demos(2, 20, 0.01, 1);
    let fit = |d: &[TpDemonstration]| TpGmmParams::default().fit(d);
    assert!(matches!(fit(&[]), Err(TpGmmError::NoDemonstrations)));

    let mut d = demos.clone();
    d[1].frames.pop();
    assert!(matches!(
        fit(&d),
        Err(TpGmmError::FrameCountMismatch {
            demo: Some(1),
            expected: 2,
            found: 1
        })
    ));

    let mut d = demos.clone();
    d[0].samples[(5, 2)] = f64::NAN;
    assert!(matches!(
        fit(&d),
        Err(TpGmmError::NonFiniteSample {
            demo: 0,
            sample: 5,
            column: 2
        })
    ));

    let mut d = demos.clone();
    d[1].frames[0].a[(1, 1)] = 0.0;
    d[1].frames[0].a[(1, 2)] = 0.0;
    assert!(matches!(
        fit(&d),
        Err(TpGmmError::FrameNotInvertible {
            demo: Some(1),
            frame: 0,
            ..
        })
    ));

    let mut d = demos.clone();
    d[0].frames[1].b[0] = 0.5;
    assert!(matches!(
        fit(&d),
        Err(TpGmmError::TimeNotPreserved {
            demo: Some(0),
            frame: 1
        })
    ));

    let mut d = demos.clone();
    d[0].frames[1].a[(1, 1)] = f64::INFINITY;
    assert!(matches!(
        fit(&d),
        Err(TpGmmError::NonFiniteFrame {
            demo: Some(0),
            frame: 1
        })
    ));

    let mut d = demos.clone();
    d[1].frames[1] = Frame::identity(4);
    assert!(matches!(
        fit(&d),
        Err(TpGmmError::FrameShape {
            demo: Some(1),
            frame: 1,
            dim: 3,
            ..
        })
    ));

    let mut d = demos.clone();
    d[1].samples = DMatrix::zeros(5, 4);
    assert!(matches!(
        fit(&d),
        Err(TpGmmError::DimensionMismatch {
            demo: 1,
            expected: 3,
            found: 4
        })
    ));

    let mut d = demos.clone();
    d[1].samples = DMatrix::zeros(0, 3);
    assert!(matches!(
        fit(&d),
        Err(TpGmmError::EmptyDemonstration { demo: 1 })
    ));

    let d = vec![TpDemonstration::new(
        DMatrix::zeros(2, 3),
        vec![Frame::identity(3)],
    )];
    assert!(matches!(
        fit(&d),
        Err(TpGmmError::TooFewSamples {
            n_samples: 2,
            n_components: 3
        })
    ));

    let d = vec![TpDemonstration::new(DMatrix::zeros(5, 3), vec![])];
    assert!(matches!(fit(&d), Err(TpGmmError::NoFrames)));

    let d = vec![TpDemonstration::new(
        DMatrix::zeros(5, 1),
        vec![Frame::identity(1)],
    )];
    assert!(matches!(
        fit(&d),
        Err(TpGmmError::TooFewColumns { found: 1 })
    ));

    for (p, name) in [
        (
            TpGmmParams {
                n_components: 0,
                ..TpGmmParams::default()
            },
            "n_components",
        ),
        (
            TpGmmParams {
                reg_covar: -1.0,
                ..TpGmmParams::default()
            },
            "reg_covar",
        ),
        (
            TpGmmParams {
                init_reg: f64::NAN,
                ..TpGmmParams::default()
            },
            "init_reg",
        ),
        (
            TpGmmParams {
                tol: f64::INFINITY,
                ..TpGmmParams::default()
            },
            "tol",
        ),
        (
            TpGmmParams {
                max_iter: 0,
                ..TpGmmParams::default()
            },
            "max_iter",
        ),
    ] {
        assert!(
            matches!(p.fit(&demos), Err(TpGmmError::InvalidParam { name: n, .. }) if n == name)
        );
    }
}

#[test]
fn empty_time_bin_is_reported() {
    // samples only at t = 0 and t = 1: the middle bin of three is empty
    let samples = DMatrix::from_row_slice(
        4,
        3,
        &[0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 1.0, 1.0, 0.0, 1.0, 1.1, 0.1],
    );
    let d = [TpDemonstration::new(samples, vec![Frame::identity(3)])];
    assert!(matches!(
        TpGmmParams::default().fit(&d),
        Err(TpGmmError::EmptyInitCluster { component: 1 })
    ));
}

#[test]
fn reproduction_errors_are_typed() {
    let model = TpGmmParams::default()
        .fit(&planar_demos(3, 30, 0.01, 1))
        .unwrap();
    let frames = random_tasks(1, 1.0, 2)[0].frames();
    assert!(matches!(
        model.reproduce(&frames[..1], &[0.0]),
        Err(TpGmmError::FrameCountMismatch {
            demo: None,
            expected: 2,
            found: 1
        })
    ));
    assert!(matches!(
        model.reproduce(&frames, &[]),
        Err(TpGmmError::EmptyTimeGrid)
    ));
    assert!(matches!(
        model.reproduce(&frames, &[0.0, f64::NAN]),
        Err(TpGmmError::NonFiniteTime { step: 1 })
    ));
    let singular = [
        frames[0].clone(),
        Frame::new(
            DMatrix::from_diagonal(&dvector![1.0, 1.0, 0.0]),
            DVector::zeros(3),
        ),
    ];
    assert!(matches!(
        model.reproduce(&singular, &[0.0]),
        Err(TpGmmError::FrameNotInvertible {
            demo: None,
            frame: 1,
            ..
        })
    ));
    assert!(matches!(product(&[]), Err(TpGmmError::EmptyProduct)));
    let a = Gaussian::new(dvector![0.0], dmatrix![1.0]).unwrap();
    let b = Gaussian::new(dvector![0.0, 0.0], DMatrix::identity(2, 2)).unwrap();
    assert!(matches!(
        product(&[a, b]),
        Err(TpGmmError::ProductDimMismatch {
            index: 1,
            expected: 1,
            found: 2
        })
    ));
    assert!(matches!(
        TpGmm::from_components(vec![]),
        Err(TpGmmError::InconsistentModel { .. })
    ));
}

#[test]
fn sample_bins_split_each_demo_by_index_with_ties_to_even() {
    // 6 samples, K = 4: edges round([0, 1.5, 3, 4.5, 6]) = [0, 2, 3, 4, 6] (numpy rounds
    // halves to even) → bins of 2, 1, 1, 2; 5 samples: [0, 1, 2, 4, 5] → 1, 1, 2, 1.
    // Time values are irrelevant: the 5-sample demo only spans t ∈ [0, 0.4].
    let demo = |n: usize, t_end: f64| {
        let rows: Vec<f64> = (0..n)
            .flat_map(|i| {
                let t = t_end * i as f64 / (n - 1) as f64;
                [t, t * t, (3.0 * t).sin()]
            })
            .collect();
        TpDemonstration::new(
            DMatrix::from_row_slice(n, 3, &rows),
            vec![Frame::identity(3)],
        )
    };
    let params = TpGmmParams {
        n_components: 4,
        init: TpGmmInit::SampleBins,
        ..TpGmmParams::default()
    };
    let init = initial_components(&params, &[demo(6, 1.0), demo(5, 0.4)]).unwrap();
    let weights: Vec<f64> = init.iter().map(|c| c.weight * 11.0).collect();
    for (w, expected) in weights.iter().zip([3.0, 2.0, 3.0, 3.0]) {
        assert!((w - expected).abs() < 1e-12, "bin counts {weights:?}");
    }
    // component 1 holds sample 2 of the first demo (t = 0.4) and sample 1 of the second
    // (t = 0.1): mean time 0.25
    assert!((init[1].local[0].mean()[0] - 0.25).abs() < 1e-12);
}

#[test]
fn per_dataset_fits_and_reproductions_are_the_single_ones() {
    let datasets = vec![
        planar_demos(3, 40, 0.01, 1),
        planar_demos(4, 30, 0.01, 2),
        planar_demos(3, 35, 0.02, 3),
    ];
    let params = TpGmmParams::pbdlib();
    let models = params.fit_per_dataset(&datasets).unwrap();
    assert_eq!(models.len(), 3);
    let frames = random_tasks(1, 1.0, 7)[0].frames();
    let times = grid(15);
    let repros = reproduce_per_dataset(&models, &frames, &times).unwrap();
    for ((m, r), d) in models.iter().zip(&repros).zip(&datasets) {
        let single = params.fit(d).unwrap();
        assert_eq!(m, &single);
        assert_eq!(r, &single.reproduce(&frames, &times).unwrap());
    }
    // the datasets differ, so do their models
    assert_ne!(models[0], models[1]);
}

#[test]
fn per_dataset_errors_name_the_dataset() {
    let params = TpGmmParams::default();
    let none: [Vec<TpDemonstration>; 0] = [];
    assert!(matches!(
        params.fit_per_dataset(&none),
        Err(TpGmmError::NoDatasets)
    ));
    let datasets = vec![planar_demos(3, 30, 0.01, 1), Vec::new()];
    match params.fit_per_dataset(&datasets) {
        Err(TpGmmError::InDataset { dataset: 1, source }) => {
            assert!(matches!(*source, TpGmmError::NoDemonstrations));
        }
        other => panic!("expected InDataset(1, NoDemonstrations), got {other:?}"),
    }
    let models = params.fit_per_dataset(&datasets[..1]).unwrap();
    assert!(matches!(
        reproduce_per_dataset(&[], &[], &[0.0]),
        Err(TpGmmError::NoDatasets)
    ));
    let frames = random_tasks(1, 1.0, 2)[0].frames();
    match reproduce_per_dataset(&models, &frames[..1], &[0.0]) {
        Err(TpGmmError::InDataset { dataset: 0, source }) => assert!(matches!(
            *source,
            TpGmmError::FrameCountMismatch {
                demo: None,
                expected: 2,
                found: 1
            }
        )),
        other => panic!("expected InDataset(0, FrameCountMismatch), got {other:?}"),
    }
    let e = params.fit_per_dataset(&datasets).unwrap_err();
    assert_eq!(e.to_string(), "dataset 1: no demonstrations");
}

/// `min_iter = 0` (the tolerance tested from the second iteration on) runs without panicking.
#[test]
fn min_iter_zero_tests_the_tolerance_from_the_second_iteration() {
    let demos = planar_demos(3, 40, 0.01, 5);
    let params = TpGmmParams {
        min_iter: 0,
        ..TpGmmParams::default()
    };
    let m = params.fit(&demos).unwrap();
    assert!(m.report().log_likelihood_trace.len() >= 2);
}
