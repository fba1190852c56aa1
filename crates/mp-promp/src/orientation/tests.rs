//! Tests of the contextual pose ProMP: constant and context-linear orientations, sign
//! invariance, positions unchanged by the quaternion outputs, unit predictions (proptest),
//! typed errors.

use nalgebra::DMatrix;
use proptest::prelude::*;

use crate::{
    ContextualPoseProMp, ContextualProMp, ProMpError, ProMpParams, UNIT_QUATERNION_TOLERANCE,
    align_quaternion_signs,
};

type Quat = [f64; 4];

/// Hamilton product `a ⊗ b` of `[w, x, y, z]` quaternions.
fn mul(a: &Quat, b: &Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

fn axis_angle(axis: [f64; 3], angle: f64) -> Quat {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let (s, c) = (0.5 * angle).sin_cos();
    [c, s * axis[0] / n, s * axis[1] / n, s * axis[2] / n]
}

fn rot_z(angle: f64) -> Quat {
    axis_angle([0.0, 0.0, 1.0], angle)
}

/// Rotation angle between two unit quaternions, sign-blind: `2 atan2(‖v‖, |w|)` of `a* ⊗ b`.
fn rotation_distance(a: &Quat, b: &Quat) -> f64 {
    let r = mul(&[a[0], -a[1], -a[2], -a[3]], b);
    2.0 * (r[1] * r[1] + r[2] * r[2] + r[3] * r[3])
        .sqrt()
        .atan2(r[0].abs())
}

/// Positions `[t, x1, x2]` and quaternions (`n × 4`) of one demonstration of `n` samples.
fn pose_demo(
    n: usize,
    t0: f64,
    duration: f64,
    pos: impl Fn(f64) -> [f64; 2],
    quat: impl Fn(f64) -> Quat,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let s = |r: usize| r as f64 / (n - 1) as f64;
    let p = DMatrix::from_fn(n, 3, |r, c| {
        if c == 0 {
            t0 + duration * s(r)
        } else {
            pos(s(r))[c - 1]
        }
    });
    let q = DMatrix::from_fn(n, 4, |r, c| quat(s(r))[c]);
    (p, q)
}

fn wave(a: f64, b: f64) -> impl Fn(f64) -> [f64; 2] {
    move |s| [a * (3.0 * s).sin() + b, (1.0 + b) * (5.0 * s).cos() - a * s]
}

/// A small deterministic generator (xorshift64*), for sign flips.
struct Rng(u64);

impl Rng {
    fn coin(&mut self) -> bool {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 63) == 1
    }
}

/// Negates the rows of `q` where `flip(demo_idx, row)`.
fn flipped(qs: &[DMatrix<f64>], mut flip: impl FnMut(usize, usize) -> bool) -> Vec<DMatrix<f64>> {
    qs.iter()
        .enumerate()
        .map(|(i, q)| {
            let mut q = q.clone();
            for r in 0..q.nrows() {
                if flip(i, r) {
                    q.row_mut(r).neg_mut();
                }
            }
            q
        })
        .collect()
}

fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| a + (b - a) * i as f64 / (n - 1) as f64)
        .collect()
}

/// Demonstrations whose orientation turns about a tilted axis by an amount that depends on
/// the phase and on the context `(a, b)`, from a fixed tilted start.
/// Positions, quaternions and contexts of several demonstrations.
type PoseDemos = (Vec<DMatrix<f64>>, Vec<DMatrix<f64>>, Vec<Vec<f64>>);

fn turning_demos(ab: &[(f64, f64)]) -> PoseDemos {
    let start = axis_angle([1.0, -0.4, 0.2], 0.9);
    let (p, q) = ab
        .iter()
        .map(|&(a, b)| {
            pose_demo(25, 0.2 * a, 1.0 + b, wave(a, b), move |s| {
                mul(
                    &axis_angle([0.3, 0.5, 1.0], 0.8 * a * s + b),
                    &mul(&rot_z(0.4 * s * s), &start),
                )
            })
        })
        .unzip();
    let contexts = ab.iter().map(|&(a, b)| vec![a, b]).collect();
    (p, q, contexts)
}

#[test]
fn constant_orientation_is_predicted_at_every_step() {
    let q_c = {
        let q = [0.3, -0.5, 0.7, 0.2];
        let n = (0.09f64 + 0.25 + 0.49 + 0.04).sqrt();
        q.map(|c| c / n)
    };
    let cs = [0.0, 0.5, 1.3, 2.0];
    let (p, q): (Vec<_>, Vec<_>) = cs
        .iter()
        .map(|&c| pose_demo(30, 0.0, 1.0 + c, wave(1.0 + c, 0.2 * c), |_| q_c))
        .unzip();
    // Whole demonstrations and single samples given as −q: the same rotation.
    let q = flipped(&q, |i, r| {
        i == 1 || (i == 2 && r % 3 == 0) || (i == 0 && r == 0)
    });
    let contexts: Vec<Vec<f64>> = cs.iter().map(|&c| vec![c]).collect();
    let model = ContextualPoseProMp::fit(&ProMpParams::new(8), &p, &q, &contexts).unwrap();
    for c in [0.7, 1.9, -1.0, 4.0] {
        let pred = model.predict(&[c], &linspace(-0.1, 1.1, 25)).unwrap();
        for (k, (qp, n)) in pred
            .quaternions
            .iter()
            .zip(&pred.quaternion_norms)
            .enumerate()
        {
            let err = (0..4).map(|i| (qp[i] - q_c[i]).abs()).fold(0.0, f64::max);
            assert!(err < 1e-9, "context {c}, step {k}: {qp:?} vs {q_c:?}");
            assert!((n - 1.0).abs() < 1e-9, "norm {n}");
        }
    }
}

#[test]
fn random_sign_flips_give_the_same_model() {
    let ab = [(1.0, 0.0), (1.3, 0.2), (0.8, -0.1), (1.6, 0.3), (0.5, 0.15)];
    let (p, q, contexts) = turning_demos(&ab);
    let params = ProMpParams::new(7);
    let base = ContextualPoseProMp::fit(&params, &p, &q, &contexts).unwrap();
    let aligned = align_quaternion_signs(&q).unwrap();
    for seed in 1..=8u64 {
        let mut rng = Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let qf = flipped(&q, |i, r| (seed == 3 && i == 0 && r == 0) || rng.coin());
        assert_ne!(qf, q, "seed {seed} flipped nothing");
        assert_eq!(align_quaternion_signs(&qf).unwrap(), aligned, "seed {seed}");
        let model = ContextualPoseProMp::fit(&params, &p, &qf, &contexts).unwrap();
        assert_eq!(model, base, "seed {seed}");
    }
    // The aligned trajectories are continuous and start in one hemisphere.
    let first = |q: &DMatrix<f64>, r: usize| [q[(r, 0)], q[(r, 1)], q[(r, 2)], q[(r, 3)]];
    for q in &aligned {
        let q0 = first(&aligned[0], 0);
        let d0: f64 = (0..4).map(|c| q[(0, c)] * q0[c]).sum();
        assert!(d0 >= 0.0);
        for r in 1..q.nrows() {
            let d: f64 = (0..4).map(|c| q[(r, c)] * q[(r - 1, c)]).sum();
            assert!(d >= 0.0);
        }
    }
}

/// Worst rotation error over phases 0..1 at three unseen contexts, for orientations
/// `R_z(0.1 + 0.2 c + rate · s) · tilt` from five demonstrations at c ∈ {−1, −0.5, 0, 0.5, 1}.
fn worst_error_about_z(rate: f64, n_weights_per_dim: usize) -> (f64, f64) {
    let tilt = axis_angle([1.0, 1.0, 0.0], 0.5);
    let truth = move |c: f64, s: f64| mul(&rot_z(0.1 + 0.2 * c + rate * s), &tilt);
    let cs = [-1.0, -0.5, 0.0, 0.5, 1.0];
    let (p, q): (Vec<_>, Vec<_>) = cs
        .iter()
        .map(|&c| {
            pose_demo(60, 0.0, 2.0, wave(1.0 + 0.3 * c, 0.1 * c), move |s| {
                truth(c, s)
            })
        })
        .unzip();
    let contexts: Vec<Vec<f64>> = cs.iter().map(|&c| vec![c]).collect();
    let params = ProMpParams::new(n_weights_per_dim);
    let model = ContextualPoseProMp::fit(&params, &p, &q, &contexts).unwrap();
    let phases = linspace(0.0, 1.0, 41);
    let (mut worst, mut ignoring_context): (f64, f64) = (0.0, 0.0);
    for c in [0.3, -0.7, 0.85] {
        let pred = model.predict(&[c], &phases).unwrap();
        let mean_context = model.predict(&[0.0], &phases).unwrap();
        for (k, &s) in phases.iter().enumerate() {
            worst = worst.max(rotation_distance(&pred.quaternions[k], &truth(c, s)));
            ignoring_context = ignoring_context.max(rotation_distance(
                &mean_context.quaternions[k],
                &truth(c, s),
            ));
        }
    }
    (worst, ignoring_context)
}

#[test]
fn rotation_about_z_linear_in_the_context_is_interpolated() {
    // Constant in time: only the context regression (Euclidean on the components) errs.
    let (worst, ignoring_context) = worst_error_about_z(0.0, 10);
    assert!(worst < 1e-3, "{worst} rad");
    assert!(ignoring_context > 0.1, "{ignoring_context} rad");
    // Turning by 0.6 rad over the movement: the normalised RBFs' ripple adds to it (about
    // 3e-3 rad with 10 weights per dimension, mostly at the ends; 6e-4 with 30).
    let (worst, ignoring_context) = worst_error_about_z(0.6, 30);
    assert!(worst < 1e-3, "{worst} rad");
    assert!(ignoring_context > 0.1, "{ignoring_context} rad");
}

/// The positions (means, covariances), the duration and the position rows of the joint
/// Gaussian equal, bit for bit, those of a [`ContextualProMp`] fitted on the positions alone.
fn check_positions_unchanged(ab: &[(f64, f64)], n_context: usize) {
    let (p, q, ab_contexts) = turning_demos(ab);
    // Contexts of any length: (a, b) and smooth functions of them.
    let extend = |c: &[f64]| -> Vec<f64> {
        let (a, b) = (c[0], c[1]);
        [a, b, a * a, (2.0 * b).sin(), a * b, (0.5 * a).exp()][..n_context].to_vec()
    };
    let contexts: Vec<Vec<f64>> = ab_contexts.iter().map(|c| extend(c)).collect();
    let mut params = ProMpParams::new(6);
    params.learn_duration = true;
    let pose = ContextualPoseProMp::fit(&params, &p, &q, &contexts).unwrap();
    let plain = ContextualProMp::fit(&params, &p, &contexts).unwrap();
    let phases = linspace(-0.2, 1.2, 15);
    for ctx in [[1.1, 0.05], [0.3, -0.4], [2.5, 0.6]] {
        let ctx = extend(&ctx);
        let a = pose.predict(&ctx, &phases).unwrap();
        let b = plain.predict(&ctx, &phases).unwrap();
        for (k, s) in phases.iter().enumerate() {
            assert_eq!(a.positions[k], b.means[k], "phase {s}");
            assert_eq!(a.trajectory.covs[k].view((0, 0), (2, 2)), b.covs[k]);
        }
        assert_eq!(a.duration, Some(plain.predict_duration(&ctx).unwrap()));
    }
    let n = n_context + 2 * 6;
    let (ja, jb) = (pose.contextual(), &plain);
    assert_eq!(ja.joint_mean().rows(0, n), jb.joint_mean().rows(0, n));
    assert_eq!(
        ja.joint_cov().view((0, 0), (n, n)),
        jb.joint_cov().view((0, 0), (n, n))
    );
    let last = |m: &nalgebra::DVector<f64>| m[m.len() - 1];
    assert_eq!(last(ja.joint_mean()), last(jb.joint_mean()));
}

#[test]
fn positions_are_those_of_the_position_only_model() {
    let ab = [(1.0, 0.0), (1.3, 0.2), (0.8, -0.1), (1.6, 0.3), (0.5, 0.15)];
    check_positions_unchanged(&ab, 2);
    // More than 5 demonstrations and context entries (where nalgebra switches to blocked
    // matrix products, whose rounding depends on the matrix size).
    let ab = [
        (1.0, 0.0),
        (1.3, 0.2),
        (0.8, -0.1),
        (1.6, 0.3),
        (0.5, 0.15),
        (1.1, -0.3),
        (0.7, 0.4),
        (1.9, -0.2),
    ];
    check_positions_unchanged(&ab, 6);
}

#[test]
fn orientation_only_demonstrations_work() {
    let cs = [0.0, 1.0, 2.0];
    let (p, q): (Vec<_>, Vec<_>) = cs
        .iter()
        .map(|&c| pose_demo(20, 0.0, 1.0, wave(1.0, 0.0), move |s| rot_z(0.1 * c + s)))
        .unzip();
    let p: Vec<_> = p.iter().map(|d| d.columns(0, 1).into_owned()).collect();
    let contexts: Vec<Vec<f64>> = cs.iter().map(|&c| vec![c]).collect();
    let model = ContextualPoseProMp::fit(&ProMpParams::new(8), &p, &q, &contexts).unwrap();
    assert_eq!(model.n_pos_dims(), 0);
    assert_eq!(model.n_context(), 1);
    let pred = model.predict(&[1.5], &[0.5]).unwrap();
    assert_eq!(pred.positions[0].len(), 0);
    assert!(rotation_distance(&pred.quaternions[0], &rot_z(0.65)) < 1e-3);
    assert_eq!(pred.duration, None);
}

#[test]
fn serde_round_trip() {
    let (p, q, contexts) = turning_demos(&[(1.0, 0.0), (1.3, 0.2), (0.8, -0.1)]);
    let model = ContextualPoseProMp::fit(&ProMpParams::new(5), &p, &q, &contexts).unwrap();
    let json = serde_json::to_string(&model).unwrap();
    let back: ContextualPoseProMp = serde_json::from_str(&json).unwrap();
    let (a, b) = (
        model.predict(&[1.1, 0.0], &[0.3]).unwrap(),
        back.predict(&[1.1, 0.0], &[0.3]).unwrap(),
    );
    assert!((0..4).all(|i| (a.quaternions[0][i] - b.quaternions[0][i]).abs() < 1e-14));
}

#[test]
fn typed_errors_for_bad_input() {
    let (p, q, ctx) = turning_demos(&[(1.0, 0.0), (1.3, 0.2), (0.8, -0.1)]);
    let params = ProMpParams::new(5);
    let fit = |p: &[DMatrix<f64>], q: &[DMatrix<f64>], c: &[Vec<f64>]| {
        ContextualPoseProMp::fit(&params, p, q, c)
    };
    assert_eq!(
        fit(&p[..1], &q[..1], &ctx[..1]).unwrap_err(),
        ProMpError::TooFewDemonstrations { n_demos: 1, min: 2 }
    );
    assert_eq!(
        fit(&p, &q[..2], &ctx).unwrap_err(),
        ProMpError::QuaternionCountMismatch {
            n_demos: 3,
            n_quaternions: 2
        }
    );
    let mut short = q.clone();
    short[1] = q[1].rows(0, 24).into_owned();
    assert_eq!(
        fit(&p, &short, &ctx).unwrap_err(),
        ProMpError::QuaternionShape {
            demo_idx: 1,
            expected_rows: 25,
            n_rows: 24,
            n_cols: 4
        }
    );
    let mut narrow = q.clone();
    narrow[2] = q[2].columns(0, 3).into_owned();
    assert_eq!(
        fit(&p, &narrow, &ctx).unwrap_err(),
        ProMpError::QuaternionShape {
            demo_idx: 2,
            expected_rows: 25,
            n_rows: 25,
            n_cols: 3
        }
    );
    assert_eq!(
        align_quaternion_signs(&[DMatrix::zeros(0, 4)]).unwrap_err(),
        ProMpError::QuaternionShape {
            demo_idx: 0,
            expected_rows: 1,
            n_rows: 0,
            n_cols: 4
        }
    );
    let mut nan = q.clone();
    nan[1][(3, 2)] = f64::NAN;
    assert_eq!(
        fit(&p, &nan, &ctx).unwrap_err(),
        ProMpError::NonFiniteQuaternion {
            demo_idx: 1,
            row: 3,
            component: 2
        }
    );
    nan[1][(3, 2)] = f64::NEG_INFINITY;
    assert!(matches!(
        fit(&p, &nan, &ctx),
        Err(ProMpError::NonFiniteQuaternion { row: 3, .. })
    ));
    let mut long = q.clone();
    long[2]
        .row_mut(7)
        .scale_mut(1.0 + 2.0 * UNIT_QUATERNION_TOLERANCE);
    match fit(&p, &long, &ctx).unwrap_err() {
        ProMpError::NonUnitQuaternion {
            demo_idx: 2,
            row: 7,
            norm,
        } => assert!((norm - 1.002).abs() < 1e-12, "{norm}"),
        e => panic!("{e:?}"),
    }
    let mut zero = q.clone();
    zero[0].row_mut(0).fill(0.0);
    assert!(matches!(
        fit(&p, &zero, &ctx),
        Err(ProMpError::NonUnitQuaternion {
            demo_idx: 0,
            row: 0,
            ..
        })
    ));
    // Within the tolerance: accepted, and renormalised (the same model as exact input).
    let mut near = q.clone();
    near[2]
        .row_mut(7)
        .scale_mut(1.0 + 0.5 * UNIT_QUATERNION_TOLERANCE);
    let (a, b) = (fit(&p, &near, &ctx).unwrap(), fit(&p, &q, &ctx).unwrap());
    assert!((a.contextual().joint_mean() - b.contextual().joint_mean()).amax() < 1e-14);

    let mut one_row = p.clone();
    one_row[1] = p[1].rows(0, 1).into_owned();
    assert_eq!(
        fit(&one_row, &q, &ctx).unwrap_err(),
        ProMpError::EmptyDemonstration {
            demo_idx: 1,
            n_rows: 1,
            n_cols: 3
        }
    );
    let mut no_time = p.clone();
    no_time[0] = DMatrix::zeros(25, 0);
    assert!(matches!(
        fit(&no_time, &q, &ctx),
        Err(ProMpError::EmptyDemonstration { demo_idx: 0, .. })
    ));
    let mut one_dim = p.clone();
    one_dim[2] = p[2].columns(0, 2).into_owned();
    assert_eq!(
        fit(&one_dim, &q, &ctx).unwrap_err(),
        ProMpError::DimensionMismatch {
            what: "demonstration position dimensions",
            expected: 2,
            found: 1
        }
    );
    // Errors of the underlying contextual ProMP pass through unchanged.
    let mut pos_nan = p.clone();
    pos_nan[1][(4, 2)] = f64::NAN;
    assert_eq!(
        fit(&pos_nan, &q, &ctx).unwrap_err(),
        ProMpError::NonFinite {
            demo_idx: 1,
            row: 4,
            col: 2
        }
    );
    assert_eq!(
        fit(&p, &q, &ctx[..2]).unwrap_err(),
        ProMpError::ContextCountMismatch {
            n_demos: 3,
            n_contexts: 2
        }
    );
    assert!(matches!(
        ContextualPoseProMp::fit(&ProMpParams::new(0), &p, &q, &ctx),
        Err(ProMpError::InvalidParameter {
            name: "n_weights_per_dim",
            ..
        })
    ));

    let model = fit(&p, &q, &ctx).unwrap();
    assert_eq!(
        model.predict(&[1.0], &[0.5]).unwrap_err(),
        ProMpError::ContextLengthMismatch {
            expected: 2,
            found: 1
        }
    );
    assert_eq!(
        model.predict(&[1.0, f64::NAN], &[0.5]).unwrap_err(),
        ProMpError::NonFiniteInput { what: "context" }
    );
    assert_eq!(
        model.predict(&[1.0, 0.0], &[0.5, f64::NAN]).unwrap_err(),
        ProMpError::NonFiniteInput { what: "phases" }
    );
}

/// Two demonstrations that end in the same rotation with opposite signs — one keeps the
/// identity, the other turns by 432° about z, passing the identity as −1 at s = 5/6 — average
/// to the zero quaternion halfway between their contexts.
#[test]
fn a_predicted_quaternion_of_zero_norm_is_an_error() {
    let (pa, qa) = pose_demo(40, 0.0, 1.0, wave(1.0, 0.0), |_| [1.0, 0.0, 0.0, 0.0]);
    let (pb, qb) = pose_demo(40, 0.0, 1.0, wave(1.0, 0.0), |s| {
        rot_z(2.4 * std::f64::consts::PI * s)
    });
    let model = ContextualPoseProMp::fit(
        &ProMpParams::new(12),
        &[pa, pb],
        &[qa, qb],
        &[vec![0.0], vec![1.0]],
    )
    .unwrap();
    let raw = |c: f64, s: f64| model.contextual().predict(&[c], &[s]).unwrap().means[0].clone();
    // The zero of z at context 1 (z is 0 at context 0), by bisection.
    let (mut lo, mut hi) = (0.7, 0.95);
    assert!(raw(1.0, lo)[5] > 0.0 && raw(1.0, hi)[5] < 0.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if raw(1.0, mid)[5] > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let s = lo;
    let (wa, wb) = (raw(0.0, s)[2], raw(1.0, s)[2]);
    let c = wa / (wa - wb);
    assert!((c - 0.5).abs() < 1e-2, "{c}");
    match model.predict(&[c], &[0.0, s]).unwrap_err() {
        ProMpError::DegenerateQuaternion { phase_idx: 1, norm } => assert!(norm < 1e-9, "{norm}"),
        e => panic!("{e:?}"),
    }
    // Both demonstrations show the identity there: as rotations they agree, which the
    // Euclidean mean of the components cannot see.
    let ok = model.predict(&[0.0], &[s]).unwrap();
    assert!(rotation_distance(&ok.quaternions[0], &[1.0, 0.0, 0.0, 0.0]) < 1e-3);
}

fn arb_pose_demos() -> impl Strategy<Value = Vec<(f64, f64, [f64; 3], f64, u64)>> {
    prop::collection::vec(
        (
            0.2f64..2.0,
            -0.5f64..0.5,
            prop::array::uniform3(-1.0f64..1.0),
            -1.5f64..1.5,
            any::<u64>(),
        ),
        2..6,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn predicted_quaternions_are_unit(
        demos in arb_pose_demos(),
        n_w in 2usize..10,
        query in (-3.0f64..6.0, -1.0f64..1.0),
        phases in prop::collection::vec(-0.3f64..1.3, 1..12),
        stretch in -5e-4f64..5e-4,
    ) {
        let start = axis_angle([0.2, -0.7, 0.4], 1.1);
        let mut p = Vec::new();
        let mut q = Vec::new();
        let mut contexts = Vec::new();
        for (i, &(a, b, axis, angle, seed)) in demos.iter().enumerate() {
            let axis = [axis[0], axis[1], axis[2] + 1.5];
            let (pi, qi) = pose_demo(20, 0.0, 1.0 + b, wave(a, b), move |s| {
                mul(&axis_angle(axis, angle * s + 0.3 * b), &start)
            });
            let mut rng = Rng(seed | 1);
            let qi = flipped(&[qi], |_, _| rng.coin()).remove(0) * (1.0 + stretch);
            p.push(pi);
            q.push(qi);
            contexts.push(vec![i as f64 + 0.5 * a, b]);
        }
        let model = ContextualPoseProMp::fit(&ProMpParams::new(n_w), &p, &q, &contexts).unwrap();
        let pred = model.predict(&[query.0, query.1], &phases).unwrap();
        prop_assert_eq!(pred.quaternions.len(), phases.len());
        for qp in &pred.quaternions {
            let n = qp.iter().map(|c| c * c).sum::<f64>().sqrt();
            prop_assert!((n - 1.0).abs() <= 1e-12, "norm {}", n);
        }
    }
}
