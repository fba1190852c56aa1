//! Tests of the pose TP-GMM: the one-identity-frame cross-check against
//! `mp_gmm::manifold`, equivariance, sign invariance, the product's closed forms, invariants
//! under proptest and every error path.

use mp_gmm::manifold::{RdS3GmmParams, RdS3Init, exp_map, geodesic};
use nalgebra::{Vector3, dmatrix, dvector};
use proptest::prelude::*;

use super::*;

fn quat_aa(axis: [f64; 3], angle_rad: f64) -> Quat {
    let a = Vector3::from(axis).normalize();
    exp_map(&Quat::IDENTITY, &(a * (0.5 * angle_rad)))
}

/// Deterministic pseudo-noise in `[-amp, amp]³` (a hash of the sample index and the phase).
fn jitter(i: usize, phase: f64, amp: f64) -> Vector3<f64> {
    let h = |a: f64| {
        let v = ((i as f64 + 1.0) * 12.9898 + a * 78.233 + phase * 37.719).sin() * 43758.5453;
        2.0 * (v - v.floor()) - 1.0
    };
    Vector3::new(h(1.0), h(2.0), h(3.0)) * amp
}

fn pose_frame(origin: [f64; 3], q: &Quat) -> Frame {
    Frame::spatial_from_matrix(origin, &q.to_rotation_matrix())
}

/// A 3-D reaching demo between two frames: the path and the orientation are defined relative
/// to the frames (with a demo-specific wobble), so the frames explain the data.
fn demo3(
    start: ([f64; 3], Quat),
    end: ([f64; 3], Quat),
    n: usize,
    phase: f64,
) -> PoseDemonstration {
    let (f1, f2) = (pose_frame(start.0, &start.1), pose_frame(end.0, &end.1));
    let (o1, o2) = (Vector3::from(start.0), Vector3::from(end.0));
    let r1 = start.1.to_rotation_matrix();
    let qa = start.1 * quat_aa([0.0, 1.0, 0.2], 0.4);
    let qb = end.1 * quat_aa([1.0, 0.0, 0.3], -0.5);
    let mut samples = DMatrix::zeros(n, 4);
    let mut quats = Vec::with_capacity(n);
    for i in 0..n {
        let s = i as f64 / (n - 1) as f64;
        let pi = std::f64::consts::PI;
        let bump = Vector3::new(
            0.2 * (pi * s).sin(),
            0.05 * (2.0 * pi * s + phase).sin(),
            0.1 * (pi * s).sin() * (1.0 + 0.1 * phase),
        );
        let x = o1 * (1.0 - s) + o2 * s + r1 * (bump + jitter(i, phase, 0.01));
        samples[(i, 0)] = s;
        for a in 0..3 {
            samples[(i, a + 1)] = x[a];
        }
        let wobble = exp_map(&Quat::IDENTITY, &jitter(i + 1000, phase, 0.02));
        quats.push((geodesic(&qa, &qb, s) * wobble).as_array());
    }
    PoseDemonstration::new(samples, quats, vec![f1, f2])
}

/// A planar demo (positions in the plane, full 3-D orientation) between two planar frames.
fn demo2(start: ([f64; 2], f64), end: ([f64; 2], f64), n: usize, phase: f64) -> PoseDemonstration {
    let (f1, f2) = (Frame::planar(start.0, start.1), Frame::planar(end.0, end.1));
    let (s1, c1) = start.1.sin_cos();
    let qa = quat_aa([0.0, 0.0, 1.0], start.1) * quat_aa([1.0, 0.0, 0.0], 0.3);
    let qb = quat_aa([0.0, 0.0, 1.0], end.1) * quat_aa([0.0, 1.0, 0.0], -0.4);
    let mut samples = DMatrix::zeros(n, 3);
    let mut quats = Vec::with_capacity(n);
    for i in 0..n {
        let s = i as f64 / (n - 1) as f64;
        let bump = [
            0.1 * (std::f64::consts::PI * s).sin(),
            0.2 * (std::f64::consts::PI * s + 0.2 * phase).sin(),
        ];
        samples[(i, 0)] = s;
        samples[(i, 1)] = start.0[0] * (1.0 - s) + end.0[0] * s + c1 * bump[0] - s1 * bump[1];
        samples[(i, 2)] = start.0[1] * (1.0 - s) + end.0[1] * s + s1 * bump[0] + c1 * bump[1];
        let wobble = quat_aa([1.0, 1.0, 0.0], 0.04 * (2.0 * s + phase).sin());
        quats.push((geodesic(&qa, &qb, s) * wobble).as_array());
    }
    PoseDemonstration::new(samples, quats, vec![f1, f2])
}

fn demos3(n: usize) -> Vec<PoseDemonstration> {
    vec![
        demo3(
            ([0.0, 0.0, 0.0], Quat::IDENTITY),
            ([1.0, 0.5, 0.2], quat_aa([0.0, 0.0, 1.0], 0.8)),
            n,
            0.0,
        ),
        demo3(
            ([0.5, -0.3, 0.1], quat_aa([1.0, 0.0, 0.0], 0.5)),
            ([0.8, 1.0, -0.2], quat_aa([0.0, 1.0, 1.0], -0.6)),
            n,
            1.0,
        ),
        demo3(
            ([-0.4, 0.2, 0.3], quat_aa([0.2, 1.0, 0.0], -0.7)),
            ([0.6, 0.1, 0.9], quat_aa([1.0, 1.0, 1.0], 1.1)),
            n,
            2.0,
        ),
    ]
}

fn demos2(n: usize) -> Vec<PoseDemonstration> {
    vec![
        demo2(([0.0, 0.0], 0.0), ([1.0, 0.5], 0.8), n, 0.0),
        demo2(([0.5, -0.3], 0.5), ([0.8, 1.0], -0.6), n, 1.0),
        demo2(([-0.4, 0.2], -0.7), ([0.6, 0.1], 1.1), n, 2.0),
    ]
}

fn grid(n: usize) -> Vec<f64> {
    (0..n).map(|i| i as f64 / (n - 1) as f64).collect()
}

/// Quaternions equal up to sign within `tol` (rotation angle).
fn assert_same_rotation(a: &Quat, b: &Quat, tol: f64) {
    assert!(a.angle_to(b) < tol, "{a:?} vs {b:?}");
}

fn assert_close(a: &DMatrix<f64>, b: &DMatrix<f64>, tol: f64, what: &str) {
    let d = (a - b).amax();
    assert!(d < tol, "{what}: max difference {d:e}\n{a}\nvs\n{b}");
}

fn assert_models_close(a: &PoseTpGmm, b: &PoseTpGmm, tol: f64) {
    assert_eq!(a.n_components(), b.n_components());
    for (ca, cb) in a.components().iter().zip(b.components()) {
        assert!(
            (ca.weight - cb.weight).abs() < tol,
            "{} vs {}",
            ca.weight,
            cb.weight
        );
        for (ga, gb) in ca.local.iter().zip(&cb.local) {
            assert!((&ga.mean().euclid - &gb.mean().euclid).amax() < tol);
            assert_same_rotation(&ga.mean().quat, &gb.mean().quat, tol);
            assert_close(ga.cov(), gb.cov(), tol, "local covariance");
        }
    }
}

/// A new 3-D task (frames for retrieval).
fn new_frames3() -> Vec<Frame> {
    vec![
        pose_frame([0.2, 0.1, -0.1], &quat_aa([0.0, 1.0, 0.0], 0.3)),
        pose_frame([1.1, 0.6, 0.4], &quat_aa([1.0, 0.0, 1.0], 0.4)),
    ]
}

/// A rigid motion as a frame of dimension `1 + d` and its rotation.
fn motion3() -> (Frame, Quat) {
    let q = quat_aa([0.3, -0.5, 0.8], 2.1);
    (pose_frame([0.7, -1.2, 0.4], &q), q)
}

#[test]
fn frame_rotation_matches_matrix() {
    for (axis, angle) in [
        ([1.0, 0.0, 0.0], 0.3),
        ([0.2, -1.0, 0.5], 2.9),
        ([0.0, 0.0, 1.0], -3.1),
    ] {
        let q = quat_aa(axis, angle);
        let r = frame_rotation(&pose_frame([0.0; 3], &q), None, 0).unwrap();
        assert_same_rotation(&r, &q, 1e-14);
    }
    let r = frame_rotation(&Frame::planar([1.0, 2.0], 2.5), None, 0).unwrap();
    assert_same_rotation(&r, &quat_aa([0.0, 0.0, 1.0], 2.5), 1e-14);
    let planar = Frame::planar([0.0, 0.0], 0.7)
        .a
        .view((1, 1), (2, 2))
        .clone_owned();
    let rm = r.to_rotation_matrix();
    assert!((rm.view((0, 0), (2, 2)) - planar).amax() > 0.1); // different angle: sanity
}

/// (1) One identity frame: the model is the R^d × S³ GMM of mp_gmm::manifold from the same
/// initialisation, and the retrieval is its GMR.
#[test]
fn one_identity_frame_equals_manifold_gmm() {
    let demos: Vec<PoseDemonstration> = demos3(40)
        .into_iter()
        .map(|mut d| {
            d.frames = vec![Frame::identity(4)];
            d
        })
        .collect();
    let n_iter = 25;
    let params = PoseTpGmmParams::new(3)
        .reg_covar(1e-6)
        .init_reg(1e-6)
        .tol(0.0)
        .min_iter(n_iter)
        .max_iter(n_iter);
    let model = params.fit(&demos).unwrap();
    assert_eq!(model.report().n_iter, n_iter);

    let rows: usize = demos.iter().map(|d| d.samples.nrows()).sum();
    let mut euclid = DMatrix::zeros(rows, 4);
    let mut quats = Vec::new();
    let mut o = 0;
    for d in &demos {
        euclid
            .view_mut((o, 0), (d.samples.nrows(), 4))
            .copy_from(&d.samples);
        quats.extend(d.quats.iter().copied());
        o += d.samples.nrows();
    }
    let samples = RdS3Samples::new(&euclid, &quats).unwrap();

    // the initialisation is the manifold Gaussian of each time bin (same start sample)
    let init = initial_components(&params, &demos).unwrap();
    let time: Vec<f64> = (0..rows).map(|i| euclid[(i, 0)]).collect();
    let labels = crate::model::time_bin_labels(&time, 3);
    for (c, comp) in init.iter().enumerate() {
        let w: Vec<f64> = labels
            .iter()
            .map(|&l| f64::from(u8::from(l == c)))
            .collect();
        let (g, _) =
            RdS3Gaussian::from_weighted(&samples, &w, &GaussNewton::default(), 1e-6).unwrap();
        assert!((&g.mean().euclid - &comp.local[0].mean().euclid).amax() < 1e-12);
        assert_same_rotation(&g.mean().quat, &comp.local[0].mean().quat, 1e-12);
        assert_close(g.cov(), comp.local[0].cov(), 1e-12, "initial covariance");
    }

    let given = RdS3Gmm::new(
        init.iter().map(|c| c.weight).collect(),
        init.iter().map(|c| c.local[0].clone()).collect(),
    )
    .unwrap();
    let reference = RdS3GmmParams::new(3)
        .reg_covar(1e-6)
        .tol(0.0)
        .max_iter(n_iter)
        .init(RdS3Init::Given(given))
        .fit(&samples)
        .unwrap();
    assert_eq!(reference.report().n_iter, n_iter);
    let rg = reference.gmm();
    for (c, comp) in model.components().iter().enumerate() {
        let g = rg.component(c);
        assert!((rg.weights()[c] - comp.weight).abs() < 1e-9);
        assert!((&g.mean().euclid - &comp.local[0].mean().euclid).amax() < 1e-9);
        assert_same_rotation(&g.mean().quat, &comp.local[0].mean().quat, 1e-9);
        assert_close(g.cov(), comp.local[0].cov(), 1e-9, "fitted covariance");
    }
    let ll = reference.report().final_log_likelihood;
    assert!((model.report().final_log_likelihood - ll).abs() < 1e-9 * ll.abs().max(1.0));

    let times = grid(21);
    let r = model.reproduce(&[Frame::identity(4)], &times).unwrap();
    assert!(r.products.iter().all(|p| p.n_iter == 1 && p.converged));
    let gmr = rg.gmr(&[0]).unwrap();
    let expected = gmr
        .predict_trajectory(&DMatrix::from_column_slice(times.len(), 1, &times))
        .unwrap();
    for (s, e) in expected.iter().enumerate() {
        assert!((r.position(s) - &e.euclid).amax() < 1e-9);
        assert_same_rotation(&r.quat(s), &e.quat, 1e-9);
        assert_close(r.cov(s), &e.cov, 1e-9, "GMR covariance");
    }
}

/// The reproduction of `r` seen after the rigid motion `(g, q)`, against `moved`.
fn assert_moved(r: &PoseReproduction, moved: &PoseReproduction, g: &Frame, q: &Quat, tol: f64) {
    let d = g.dim() - 1;
    let rot = g.a.view((1, 1), (d, d)).clone_owned();
    let b = g.b.rows(1, d).clone_owned();
    let mut t = DMatrix::identity(d + 3, d + 3);
    t.view_mut((0, 0), (d, d)).copy_from(&rot);
    for s in 0..r.n_steps() {
        let p = &rot * r.position(s) + &b;
        assert!(
            (moved.position(s) - &p).amax() < tol,
            "position at step {s}"
        );
        assert_same_rotation(&moved.quat(s), &(*q * r.quat(s)), tol);
        assert_close(
            moved.cov(s),
            &(&t * r.cov(s) * t.transpose()),
            tol,
            "covariance",
        );
    }
}

fn move_demo(demo: &PoseDemonstration, g: &Frame, q: &Quat) -> PoseDemonstration {
    let mut samples = demo.samples.clone();
    for mut row in samples.row_iter_mut() {
        let x = g.to_global(&row.transpose());
        row.copy_from(&x.transpose());
    }
    let quats = demo
        .quats
        .iter()
        .map(|x| (*q * Quat::try_new(*x).unwrap()).as_array())
        .collect();
    let frames = demo.frames.iter().map(|f| g.compose(f)).collect();
    PoseDemonstration::new(samples, quats, frames)
}

/// (2) Equivariance, d = 3: moving every demonstration and its frames by one rigid motion and
/// retrieving at moved frames moves the outputs.
#[test]
fn equivariant_under_global_rotation_3d() {
    let demos = demos3(30);
    let (g, q) = motion3();
    let moved: Vec<_> = demos.iter().map(|d| move_demo(d, &g, &q)).collect();
    let params = PoseTpGmmParams::new(3)
        .reg_covar(1e-6)
        .tol(0.0)
        .min_iter(15)
        .max_iter(15);
    let a = params.fit(&demos).unwrap();
    let b = params.fit(&moved).unwrap();
    assert_models_close(&a, &b, 1e-8);
    let frames = new_frames3();
    let moved_frames: Vec<_> = frames.iter().map(|f| g.compose(f)).collect();
    let times = grid(15);
    let ra = a.reproduce(&frames, &times).unwrap();
    let rb = b.reproduce(&moved_frames, &times).unwrap();
    assert!(ra.products.iter().all(|p| p.n_iter > 1 && p.converged)); // frames disagree
    assert_moved(&ra, &rb, &g, &q, 1e-8);
}

/// (2) Equivariance, d = 2: a planar rotation about z moves positions and orientations.
#[test]
fn equivariant_under_global_rotation_2d() {
    let demos = demos2(30);
    let g = Frame::planar([0.3, -0.8], 1.9);
    let q = quat_aa([0.0, 0.0, 1.0], 1.9);
    let moved: Vec<_> = demos.iter().map(|d| move_demo(d, &g, &q)).collect();
    let params = PoseTpGmmParams::new(3)
        .reg_covar(1e-6)
        .tol(0.0)
        .min_iter(15)
        .max_iter(15);
    let a = params.fit(&demos).unwrap();
    let b = params.fit(&moved).unwrap();
    assert_models_close(&a, &b, 1e-8);
    let frames = vec![
        Frame::planar([0.1, 0.2], 0.4),
        Frame::planar([1.0, 0.8], -0.3),
    ];
    let moved_frames: Vec<_> = frames.iter().map(|f| g.compose(f)).collect();
    let times = grid(15);
    let ra = a.reproduce(&frames, &times).unwrap();
    let rb = b.reproduce(&moved_frames, &times).unwrap();
    assert_moved(&ra, &rb, &g, &q, 1e-8);
}

/// The retrieval follows the demonstrations: reproducing at a training demo's own frames
/// stays near that demo.
#[test]
fn reproduction_tracks_a_training_demo() {
    let demos = demos3(50);
    let model = PoseTpGmmParams::new(4).reg_covar(1e-6).fit(&demos).unwrap();
    let times = grid(50);
    for d in &demos {
        let r = model.reproduce(&d.frames, &times).unwrap();
        for s in (0..50).step_by(7) {
            let x = d.samples.row(s).columns(1, 3).transpose();
            let err = (r.position(s) - x).norm();
            let q = Quat::try_new(d.quats[s]).unwrap();
            let ang = r.quat(s).angle_to(&q);
            assert!(err < 0.1, "position error {err} at step {s}");
            assert!(ang < 0.15, "orientation error {ang} at step {s}");
        }
    }
}

/// (3) Flipping the sign of half the quaternions changes nothing.
#[test]
fn flipped_quaternion_signs_give_the_same_model() {
    let demos = demos3(30);
    let flipped: Vec<_> = demos
        .iter()
        .map(|d| {
            let mut d = d.clone();
            for (i, q) in d.quats.iter_mut().enumerate() {
                if i % 2 == 0 {
                    *q = q.map(|v| -v);
                }
            }
            d
        })
        .collect();
    for init in [TpGmmInit::TimeBins, TpGmmInit::KMeans] {
        let params = PoseTpGmmParams::new(3).reg_covar(1e-6).init(init);
        let a = params.fit(&demos).unwrap();
        let b = params.fit(&flipped).unwrap();
        assert_eq!(a.report().n_sign_flips, 0);
        assert!(b.report().n_sign_flips > 0);
        assert_eq!(a.report().n_iter, b.report().n_iter);
        assert_models_close(&a, &b, 1e-9);
        let times = grid(11);
        let ra = a.reproduce(&new_frames3(), &times).unwrap();
        let rb = b.reproduce(&new_frames3(), &times).unwrap();
        for s in 0..times.len() {
            assert!((ra.position(s) - rb.position(s)).amax() < 1e-9);
            assert_same_rotation(&ra.quat(s), &rb.quat(s), 1e-9);
            assert_close(ra.cov(s), rb.cov(s), 1e-9, "covariance");
        }
    }
}

fn test_gaussian(quat: Quat) -> RdS3Gaussian {
    let l = dmatrix![
        0.3, 0.0, 0.0, 0.0, 0.0, 0.0;
        0.1, 0.4, 0.0, 0.0, 0.0, 0.0;
        -0.05, 0.2, 0.5, 0.0, 0.0, 0.0;
        0.02, -0.1, 0.1, 0.2, 0.0, 0.0;
        0.0, 0.05, -0.02, 0.03, 0.15, 0.0;
        0.01, 0.0, 0.04, -0.06, 0.02, 0.25
    ];
    let mean = RdS3Point {
        euclid: dvector![0.5, -1.0, 2.0],
        quat,
    };
    RdS3Gaussian::new(mean, &l * l.transpose()).unwrap()
}

/// (5) The product of two identical Gaussians is that Gaussian with half the covariance.
#[test]
fn product_of_identical_gaussians_halves_the_covariance() {
    let g = test_gaussian(quat_aa([0.4, -1.0, 0.3], 2.2));
    let p = manifold_product(&[g.clone(), g.clone()], &GaussNewton::new(50, 1e-12)).unwrap();
    assert_eq!((p.report.n_iter, p.report.converged), (1, true));
    assert!((&p.gaussian.mean().euclid - &g.mean().euclid).amax() < 1e-14);
    assert_same_rotation(&p.gaussian.mean().quat, &g.mean().quat, 1e-14);
    assert_close(
        p.gaussian.cov(),
        &(g.cov() * 0.5),
        1e-14,
        "halved covariance",
    );
}

/// Two isotropic orientation Gaussians of equal spread: the product's orientation is the
/// geodesic midpoint (by symmetry), reached by several Gauss–Newton steps.
#[test]
fn product_of_two_orientations_is_the_midpoint() {
    let (q1, q2) = (quat_aa([1.0, 0.0, 0.0], 0.2), quat_aa([0.0, 1.0, 1.0], 1.6));
    let g = |q: Quat, x: f64| {
        let mean = RdS3Point {
            euclid: dvector![x],
            quat: q,
        };
        RdS3Gaussian::new(mean, DMatrix::identity(4, 4) * 0.04).unwrap()
    };
    // the second one's sign flipped: the product must not care
    let p = manifold_product(
        &[g(q1, 0.0), g(q2.neg(), 1.0)],
        &GaussNewton::new(50, 1e-12),
    )
    .unwrap();
    assert!(p.report.n_iter >= 2 && p.report.converged, "{:?}", p.report);
    assert!((p.gaussian.mean().euclid[0] - 0.5).abs() < 1e-12);
    assert_same_rotation(&p.gaussian.mean().quat, &geodesic(&q1, &q2, 0.5), 1e-12);
    assert_close(
        p.gaussian.cov(),
        &(DMatrix::identity(4, 4) * 0.02),
        1e-12,
        "cov",
    );
}

/// With block-diagonal covariances and a common orientation, the Euclidean block of the
/// product is the closed-form Euclidean product.
#[test]
fn product_matches_the_euclidean_closed_form() {
    let q = quat_aa([0.0, 0.0, 1.0], 0.7);
    let mk = |m: DVector<f64>, c: DMatrix<f64>| {
        let mut cov = DMatrix::identity(5, 5) * 0.01;
        cov.view_mut((0, 0), (2, 2)).copy_from(&c);
        RdS3Gaussian::new(RdS3Point { euclid: m, quat: q }, cov).unwrap()
    };
    let (m1, c1) = (dvector![0.0, 1.0], dmatrix![1.0, 0.3; 0.3, 0.5]);
    let (m2, c2) = (dvector![2.0, -1.0], dmatrix![0.4, -0.1; -0.1, 2.0]);
    let p = manifold_product(
        &[mk(m1.clone(), c1.clone()), mk(m2.clone(), c2.clone())],
        &GaussNewton::new(50, 1e-12),
    )
    .unwrap();
    let e = crate::product(&[
        mp_gmm::Gaussian::new(m1, c1).unwrap(),
        mp_gmm::Gaussian::new(m2, c2).unwrap(),
    ])
    .unwrap();
    assert!((&p.gaussian.mean().euclid - e.mean()).amax() < 1e-12);
    assert_close(
        &p.gaussian.cov().view((0, 0), (2, 2)).clone_owned(),
        e.cov(),
        1e-12,
        "position block",
    );
    assert_same_rotation(&p.gaussian.mean().quat, &q, 1e-14);
}

fn arb_quat() -> impl Strategy<Value = Quat> {
    (prop::array::uniform3(-1.0..1.0f64), -3.1..3.1f64)
        .prop_filter("axis not too short", |(a, _)| {
            Vector3::from(*a).norm() > 0.1
        })
        .prop_map(|(a, angle)| quat_aa(a, angle))
}

fn arb_pose() -> impl Strategy<Value = ([f64; 3], Quat)> {
    (prop::array::uniform3(-1.0..1.0f64), arb_quat())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]

    /// (4) Retrieved quaternions are unit to 1e-12 and covariances symmetric positive definite,
    /// for random demonstrations, frames and retrieval frames.
    #[test]
    fn retrieval_is_unit_and_spd(
        tasks in prop::collection::vec((arb_pose(), arb_pose()), 2..4),
        nudge in (prop::array::uniform3(-0.2..0.2f64), arb_quat()),
        k in 1usize..4,
    ) {
        let demos: Vec<_> = tasks
            .iter()
            .enumerate()
            .map(|(i, (a, b))| demo3(*a, *b, 20, i as f64))
            .collect();
        let model = PoseTpGmmParams::new(k).reg_covar(1e-6).fit(&demos).unwrap();
        // new frames: demo 0's, each moved by a small rigid motion (within the tangent
        // approximation of the product; far-apart frames may not converge, see the docs)
        let small = geodesic(&Quat::IDENTITY, &nudge.1, 0.1);
        let g = pose_frame(nudge.0, &small);
        let frames: Vec<_> = demos[0].frames.iter().map(|f| g.compose(f)).collect();
        let r = model.reproduce(&frames, &grid(9)).unwrap();
        for s in 0..r.n_steps() {
            let norm = r.quat(s).as_array().iter().map(|v| v * v).sum::<f64>().sqrt();
            prop_assert!((norm - 1.0).abs() <= 1e-12, "norm {norm}");
            let c = r.cov(s);
            prop_assert!((c - c.transpose()).amax() <= 1e-15 * c.amax());
            let min_eig = c.clone().symmetric_eigen().eigenvalues.min();
            prop_assert!(min_eig > 0.0, "min eigenvalue {min_eig:e}");
            prop_assert!(cholesky(c).is_ok());
        }
        for g in r.gmm.components() {
            let norm = g.mean().quat.as_array().iter().map(|v| v * v).sum::<f64>().sqrt();
            prop_assert!((norm - 1.0).abs() <= 1e-12);
        }
    }
}

/// (6) Every error path of the fit.
#[test]
fn fit_errors() {
    let p = PoseTpGmmParams::new(2);
    let good = demos3(12);
    let with = |f: &dyn Fn(&mut Vec<PoseDemonstration>)| {
        let mut d = good.clone();
        f(&mut d);
        p.fit(&d).unwrap_err()
    };
    assert!(matches!(p.fit(&[]), Err(TpGmmError::NoDemonstrations)));
    let e = with(&|d| d[0].samples = DMatrix::zeros(12, 2));
    assert!(matches!(e, TpGmmError::PoseDimension { found: 2 }), "{e}");
    let e = with(&|d| d[0].samples = DMatrix::zeros(12, 5));
    assert!(matches!(e, TpGmmError::PoseDimension { found: 5 }), "{e}");
    let e = with(&|d| d[1].samples = DMatrix::zeros(12, 3));
    assert!(
        matches!(
            e,
            TpGmmError::DimensionMismatch {
                demo: 1,
                expected: 4,
                found: 3
            }
        ),
        "{e}"
    );
    let e = with(&|d| {
        d[1].samples = DMatrix::zeros(0, 4);
        d[1].quats.clear();
    });
    assert!(
        matches!(e, TpGmmError::EmptyDemonstration { demo: 1 }),
        "{e}"
    );
    let e = with(&|d| {
        d[2].quats.pop();
    });
    assert!(
        matches!(
            e,
            TpGmmError::QuaternionCountMismatch {
                demo: 2,
                samples: 12,
                quats: 11
            }
        ),
        "{e}"
    );
    let e = with(&|d| {
        d[1].frames.pop();
    });
    assert!(
        matches!(
            e,
            TpGmmError::FrameCountMismatch {
                demo: Some(1),
                expected: 2,
                found: 1
            }
        ),
        "{e}"
    );
    let e = with(&|d| d.iter_mut().for_each(|d| d.frames.clear()));
    assert!(matches!(e, TpGmmError::NoFrames), "{e}");
    let e = with(&|d| d[1].samples[(5, 2)] = f64::NAN);
    assert!(
        matches!(
            e,
            TpGmmError::NonFiniteSample {
                demo: 1,
                sample: 5,
                column: 2
            }
        ),
        "{e}"
    );
    let e = with(&|d| d[1].quats[3][2] = f64::NAN);
    assert!(
        matches!(
            e,
            TpGmmError::NonFiniteQuaternion {
                demo: 1,
                row: 3,
                column: 2
            }
        ),
        "{e}"
    );
    let e = with(&|d| d[1].quats[4] = d[1].quats[4].map(|v| v * 1.01));
    assert!(
        matches!(e, TpGmmError::NotUnitQuaternion { demo: 1, row: 4, norm, .. } if (norm - 1.01).abs() < 1e-12),
        "{e}"
    );
    // within the tolerance: accepted and normalised
    let mut ok = good.clone();
    ok[1].quats[4] = ok[1].quats[4].map(|v| v * (1.0 + 0.5 * UNIT_NORM_TOL));
    assert!(p.fit(&ok).is_ok());
    let e = with(&|d| d[2].frames[1].a[(2, 2)] += 0.1);
    assert!(
        matches!(
            e,
            TpGmmError::FrameNotRotation {
                demo: Some(2),
                frame: 1,
                ..
            }
        ),
        "{e}"
    );
    let e = with(&|d| {
        for i in 1..4 {
            d[0].frames[0].a[(1, i)] *= -1.0; // a reflection
        }
    });
    assert!(
        matches!(e, TpGmmError::FrameNotRotation { demo: Some(0), frame: 0, det, .. } if det < 0.0),
        "{e}"
    );
    let e = with(&|d| d[0].frames[1].b[0] = 1.0);
    assert!(
        matches!(
            e,
            TpGmmError::TimeNotPreserved {
                demo: Some(0),
                frame: 1
            }
        ),
        "{e}"
    );
    let e = with(&|d| d[0].frames[1].b[1] = f64::INFINITY);
    assert!(
        matches!(
            e,
            TpGmmError::NonFiniteFrame {
                demo: Some(0),
                frame: 1
            }
        ),
        "{e}"
    );
    let e = PoseTpGmmParams::new(40).fit(&good[..1]).unwrap_err();
    assert!(
        matches!(
            e,
            TpGmmError::TooFewSamples {
                n_samples: 12,
                n_components: 40
            }
        ),
        "{e}"
    );
    let e = PoseTpGmmParams::new(0).fit(&good).unwrap_err();
    assert!(
        matches!(
            e,
            TpGmmError::InvalidParam {
                name: "n_components",
                ..
            }
        ),
        "{e}"
    );
    for (params, name) in [
        (p.clone().reg_covar(-1.0), "reg_covar"),
        (p.clone().init_reg(f64::NAN), "init_reg"),
        (p.clone().tol(-1.0), "tol"),
        (p.clone().max_iter(0), "max_iter"),
        (
            p.clone().gauss_newton(GaussNewton::new(0, 1e-12)),
            "gauss_newton.max_iter",
        ),
        (p.clone().product(GaussNewton::new(50, 0.0)), "product.tol"),
    ] {
        let e = params.fit(&good).unwrap_err();
        assert!(
            matches!(e, TpGmmError::InvalidParam { name: n, .. } if n == name),
            "{e}"
        );
    }
    // times only at the ends: the middle time bin is empty
    let mut two_times = good.clone();
    for d in two_times.iter_mut() {
        for i in 0..12 {
            d.samples[(i, 0)] = if i < 6 { 0.0 } else { 1.0 };
        }
    }
    assert!(p.fit(&two_times).is_ok()); // K = 2: both bins used
    let e = PoseTpGmmParams::new(3).fit(&two_times).unwrap_err();
    assert!(
        matches!(e, TpGmmError::EmptyInitCluster { component: 1 }),
        "{e}"
    );
    // one Gauss–Newton step cannot reach 1e-12
    let e = p
        .clone()
        .gauss_newton(GaussNewton::new(1, 1e-12))
        .fit(&good)
        .unwrap_err();
    assert!(
        matches!(
            e,
            TpGmmError::MeanNotConverged {
                component: 0,
                frame: 0,
                n_iter: 1,
                ..
            }
        ),
        "{e}"
    );
    // constant data, no regularisation: the initial covariance is singular
    let e = {
        let mut d = good.clone();
        for d in d.iter_mut() {
            let row0 = d.samples.row(0).clone_owned();
            for i in 0..12 {
                d.samples.set_row(i, &row0);
                d.samples[(i, 0)] = i as f64;
            }
            d.quats = vec![[1.0, 0.0, 0.0, 0.0]; 12];
        }
        p.clone().init_reg(0.0).fit(&d).unwrap_err()
    };
    assert!(
        matches!(
            e,
            TpGmmError::NotSpd {
                component: 0,
                frame: Some(0),
                ..
            }
        ),
        "{e}"
    );
}

/// (6) Every error path of the retrieval and of the product.
#[test]
fn retrieval_and_product_errors() {
    let model = PoseTpGmmParams::new(2)
        .reg_covar(1e-6)
        .fit(&demos3(15))
        .unwrap();
    let frames = new_frames3();
    let e = model.reproduce(&frames[..1], &[0.5]).unwrap_err();
    assert!(
        matches!(
            e,
            TpGmmError::FrameCountMismatch {
                demo: None,
                expected: 2,
                found: 1
            }
        ),
        "{e}"
    );
    let mut bad = frames.clone();
    bad[1].a[(1, 2)] += 0.01;
    let e = model.reproduce(&bad, &[0.5]).unwrap_err();
    assert!(
        matches!(
            e,
            TpGmmError::FrameNotRotation {
                demo: None,
                frame: 1,
                ..
            }
        ),
        "{e}"
    );
    let mut bad = frames.clone();
    bad[0] = Frame::identity(3);
    let e = model.reproduce(&bad, &[0.5]).unwrap_err();
    assert!(
        matches!(
            e,
            TpGmmError::FrameShape {
                demo: None,
                frame: 0,
                dim: 4,
                ..
            }
        ),
        "{e}"
    );
    assert!(matches!(
        model.reproduce(&frames, &[]),
        Err(TpGmmError::EmptyTimeGrid)
    ));
    let e = model.reproduce(&frames, &[0.0, f64::NAN]).unwrap_err();
    assert!(matches!(e, TpGmmError::NonFiniteTime { step: 1 }), "{e}");
    let mut broken = model.clone();
    broken.components[1].local.pop();
    let e = broken.reproduce(&frames, &[0.5]).unwrap_err();
    assert!(matches!(e, TpGmmError::InconsistentModel { .. }), "{e}");
    let mut slow = model.clone();
    slow.product = GaussNewton::new(1, 1e-12);
    let e = slow.reproduce(&frames, &[0.5]).unwrap_err();
    assert!(
        matches!(
            e,
            TpGmmError::ProductNotConverged {
                component: Some(0),
                n_iter: 1,
                ..
            }
        ),
        "{e}"
    );

    let gn = GaussNewton::new(50, 1e-12);
    assert!(matches!(
        manifold_product(&[], &gn),
        Err(TpGmmError::EmptyProduct)
    ));
    let g6 = test_gaussian(Quat::IDENTITY);
    let g4 = RdS3Gaussian::new(
        RdS3Point {
            euclid: dvector![0.0],
            quat: Quat::IDENTITY,
        },
        DMatrix::identity(4, 4),
    )
    .unwrap();
    let e = manifold_product(&[g6.clone(), g4], &gn).unwrap_err();
    assert!(
        matches!(
            e,
            TpGmmError::ProductDimMismatch {
                index: 1,
                expected: 6,
                found: 4
            }
        ),
        "{e}"
    );
    let e = manifold_product(std::slice::from_ref(&g6), &GaussNewton::new(0, 1e-12)).unwrap_err();
    assert!(matches!(e, TpGmmError::InvalidParam { .. }), "{e}");
    let far = test_gaussian(quat_aa([0.0, 1.0, 0.0], 1.5));
    let e = manifold_product(&[g6, far], &GaussNewton::new(1, 1e-12)).unwrap_err();
    assert!(
        matches!(
            e,
            TpGmmError::ProductNotConverged {
                component: None,
                n_iter: 1,
                ..
            }
        ),
        "{e}"
    );
}

/// The model survives a serde round trip (JSON-free: bincode, as the crate's other tests).
#[test]
fn serde_round_trip() {
    let model = PoseTpGmmParams::new(2)
        .reg_covar(1e-6)
        .fit(&demos2(15))
        .unwrap();
    let bytes = bincode::serde::encode_to_vec(&model, bincode::config::standard()).unwrap();
    let (back, _): (PoseTpGmm, usize) =
        bincode::serde::decode_from_slice(&bytes, bincode::config::standard()).unwrap();
    assert_eq!(back, model);
}
