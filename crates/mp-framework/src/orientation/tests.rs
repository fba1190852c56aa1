//! The orientation codec, the manifold fusion, and libraries that learn orientations.

use mp_gmm::manifold::Quat;
use nalgebra::{DMatrix, Matrix3, Vector3};
use rand::{RngExt, SeedableRng};

use super::*;
use crate::{
    Dataset, Demonstration, FusionRule, Library, LibraryParams, Orientation, PredictOptions,
    TaskFrameMap, TimeGrid,
};

fn axis_angle(axis: [f64; 3], angle: f64) -> Quat {
    let a = Vector3::from(axis).normalize();
    let (s, c) = (0.5 * angle).sin_cos();
    Quat::try_new([c, s * a[0], s * a[1], s * a[2]]).unwrap()
}

/// Gripper pointing down (180° about x).
fn down() -> Quat {
    axis_angle([1.0, 0.0, 0.0], std::f64::consts::PI)
}

#[test]
fn encode_then_decode_is_the_identity_with_one_or_two_views() {
    let mut rng = chacha20::ChaCha8Rng::seed_from_u64(3);
    let quats: Vec<Quat> = (0..50)
        .map(|_| {
            let ax = [
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                1.0,
            ];
            down() * axis_angle(ax, rng.random_range(-1.2..1.2))
        })
        .collect();
    for task_view in [false, true] {
        let codec = OrientationCodec {
            reference: down().as_array(),
            task_reference: task_view
                .then(|| (axis_angle([0.0, 0.0, 1.0], -0.3) * down()).as_array()),
            spread: (0.1, task_view.then_some(0.1)),
            profile: vec![vec![[0.0; 9]; PROFILE_BINS]; if task_view { 2 } else { 1 }],
        };
        codec.check().unwrap();
        let yaw = 0.7;
        let w = codec.encode(&quats, yaw);
        assert_eq!(w.ncols(), if task_view { 6 } else { 3 });
        let cov = DMatrix::identity(w.ncols(), w.ncols()) * 1e-3;
        for (i, q) in quats.iter().enumerate() {
            let row: Vec<f64> = w.row(i).iter().copied().collect();
            let (back, c) = codec.decode(&row, &cov, yaw, 0.5).unwrap();
            assert!(
                back.angle_to(q) < 1e-11,
                "{task_view}: {}",
                back.angle_to(q)
            );
            let n: f64 = back.as_array().iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!((n - 1.0).abs() < 1e-12);
            // Two equal views halve the covariance.
            let want = if task_view { 0.5e-3 } else { 1e-3 };
            assert!((c.trace() / 3.0 - want).abs() < 1e-12, "{}", c.trace());
        }
    }
}

#[test]
fn the_views_and_their_spreads() {
    // Ends turned with the task's yaw: no spread in the task view; fixed in the base: none there.
    let yaws = [0.0, 0.8, -0.6, 1.5, 2.4];
    let turned: Vec<OrientationPoints> = yaws
        .iter()
        .map(|&y| OrientationPoints {
            mean: (yaw_quat(y) * down()).as_array(),
            end: (yaw_quat(y) * down()).as_array(),
            yaw: y,
            profile: vec![(yaw_quat(y) * down()).as_array(); PROFILE_BINS],
        })
        .collect();
    let c = OrientationCodec::fit(&turned, true).unwrap();
    assert!(
        c.spread.1.unwrap() < 1e-20 && c.spread.0 > 0.1,
        "{:?}",
        c.spread
    );
    assert!(
        Quat::try_new(c.task_reference.unwrap())
            .unwrap()
            .angle_to(&down())
            < 1e-9
    );
    assert_eq!(c.n_dims(), 6);
    // Without a yaw in the task frame there is no task view.
    let c = OrientationCodec::fit(&turned, false).unwrap();
    assert!(c.task_reference.is_none() && c.spread.1.is_none());
    assert_eq!(c.n_dims(), 3);
    assert!(OrientationCodec::fit(&[], true).is_err());
    // A hand-edited codec: a task view without its spread, a non-unit reference.
    let mut bad = OrientationCodec::fit(&turned, true).unwrap();
    bad.spread.1 = None;
    assert!(bad.check().is_err());
    let mut bad = OrientationCodec::fit(&turned, true).unwrap();
    bad.reference = [2.0, 0.0, 0.0, 0.0];
    assert!(bad.check().is_err());
}

/// Ledoit–Wolf shrinkage of a view's spread, on cases worked by hand: two orthogonal tangent
/// vectors of length a give `S = diag(a²/2, a²/2, 0)`, `δ² = a⁴/6`, `b² = min(a⁴/4, δ²) = δ²`,
/// so `ρ = 1` and the result is `a²/3 · I`; two opposite vectors give `u uᵀ = S` for both,
/// `b² = 0` and `S` itself; an isotropic `S` is its own target; many samples close to one axis
/// keep the spread's shape. The trace is always kept.
#[test]
fn a_views_spread_is_shrunk_towards_isotropy_by_its_own_noise() {
    let a = 0.02;
    let orthogonal = ledoit_wolf(&[Vector3::new(a, 0.0, 0.0), Vector3::new(0.0, a, 0.0)]);
    let want = Matrix3::identity() * (a * a / 3.0);
    assert!((orthogonal - want).norm() < 1e-18, "{orthogonal}");

    let opposite = ledoit_wolf(&[Vector3::new(a, 0.0, 0.0), Vector3::new(-a, 0.0, 0.0)]);
    let want = Matrix3::from_diagonal(&Vector3::new(a * a, 0.0, 0.0));
    assert!((opposite - want).norm() < 1e-18, "{opposite}");

    let axes = [
        Vector3::new(a, 0.0, 0.0),
        Vector3::new(0.0, a, 0.0),
        Vector3::new(0.0, 0.0, a),
    ];
    let iso = ledoit_wolf(&axes.iter().flat_map(|u| [*u, -u]).collect::<Vec<_>>());
    assert!(
        (iso - Matrix3::identity() * (a * a / 3.0)).norm() < 1e-18,
        "{iso}"
    );

    let mut rng = chacha20::ChaCha8Rng::seed_from_u64(4);
    let tilted: Vec<Vector3<f64>> = (0..40)
        .map(|_| {
            Vector3::new(
                rng.random_range(-a..a),
                rng.random_range(-a..a) * 0.05,
                rng.random_range(-a..a) * 0.05,
            )
        })
        .collect();
    let mut sample = Matrix3::zeros();
    for u in &tilted {
        sample += u * u.transpose();
    }
    sample /= tilted.len() as f64;
    let shrunk = ledoit_wolf(&tilted);
    assert!((shrunk.trace() - sample.trace()).abs() < 1e-18);
    // Little shrinkage: the first axis keeps nearly all of the spread.
    assert!(
        shrunk[(0, 0)] > 0.95 * sample[(0, 0)],
        "{shrunk} vs {sample}"
    );
    assert!(shrunk[(1, 1)] < 0.1 * shrunk[(0, 0)], "{shrunk}");
}

#[test]
fn fusing_on_the_manifold_of_one_or_two_equal_experts() {
    let m = down() * axis_angle([0.0, 1.0, 0.0], 0.4);
    let c = Matrix3::from_diagonal(&Vector3::new(0.01, 0.02, 0.03));
    let (q, cov, _) = fuse_on_manifold(&[m], &[c], &[1.0]).unwrap();
    assert!(q.angle_to(&m) < 1e-12);
    assert!((cov - c).abs().max() < 1e-15);
    let (q, cov, _) = fuse_on_manifold(&[m, m], &[c, c], &[1.0, 1.0]).unwrap();
    assert!(q.angle_to(&m) < 1e-12);
    assert!((cov - c / 2.0).abs().max() < 1e-15);
    // Two experts either side of the middle: the precision-weighted geodesic point.
    let (a, b) = (
        axis_angle([0.0, 0.0, 1.0], 0.2),
        axis_angle([0.0, 0.0, 1.0], 0.6),
    );
    let (q, _, it) = fuse_on_manifold(&[a, b], &[c, c * 3.0], &[1.0, 1.0]).unwrap();
    assert!(
        q.angle_to(&axis_angle([0.0, 0.0, 1.0], 0.3)) < 1e-9,
        "{it} iterations"
    );
    assert!(fuse_on_manifold(&[a], &[c, c], &[1.0]).is_err());
}

/// A pick library: each dataset a pick location (task `[x, y, cos ψ, sin ψ]`, frame yaw ψ);
/// the tool starts pointing down, tilts on the way by an angle that grows with the move's
/// length, and arrives pointing down, turned to the part's yaw.
fn tilting_library(seed: u64, flip: bool) -> Vec<Dataset> {
    let mut rng = chacha20::ChaCha8Rng::seed_from_u64(seed);
    let centres = [(0.3, -0.2, 0.3), (0.45, 0.0, -0.4), (0.35, 0.2, 0.9)];
    centres
        .iter()
        .map(|&(cx, cy, cpsi)| {
            let demos = (0..4)
                .map(|_| {
                    let (x, y, psi): (f64, f64, f64) = (
                        cx + rng.random_range(-0.02..0.02),
                        cy + rng.random_range(-0.02..0.02),
                        cpsi + rng.random_range(-0.15..0.15),
                    );
                    demo_for(x, y, psi, &mut rng, flip)
                })
                .collect();
            Dataset::new(demos)
        })
        .collect()
}

fn truth(x: f64, y: f64, psi: f64, s: f64) -> ([f64; 3], Quat) {
    let smooth = s * s * (3.0 - 2.0 * s);
    let (x0, y0, z0) = (0.2, 0.0, 0.3);
    let pos = [
        x0 + (x - x0) * smooth,
        y0 + (y - y0) * smooth,
        z0 + (0.05 - z0) * smooth,
    ];
    let dist = ((x - x0).powi(2) + (y - y0).powi(2)).sqrt();
    let tilt = 2.0 * dist * (std::f64::consts::PI * s).sin();
    let q = yaw_quat(psi * smooth) * down() * axis_angle([0.0, 1.0, 0.0], tilt);
    (pos, q)
}

fn demo_for(x: f64, y: f64, psi: f64, rng: &mut impl RngExt, flip: bool) -> Demonstration {
    let n = 40;
    let mut samples = DMatrix::zeros(n, 4);
    let mut quats = Vec::with_capacity(n);
    for i in 0..n {
        let s = i as f64 / (n - 1) as f64;
        let (p, q) = truth(x, y, psi, s);
        samples[(i, 0)] = s;
        for j in 0..3 {
            samples[(i, j + 1)] = p[j] + rng.random_range(-5e-4..5e-4);
        }
        let q = if flip && i % 7 == 3 { q.neg() } else { q };
        quats.push(q.as_array());
    }
    Demonstration::new(samples, vec![x, y, psi.cos(), psi.sin()]).with_orientation(quats)
}

fn params() -> LibraryParams {
    let mut p = LibraryParams::new(3);
    p.task_frame = Some(TaskFrameMap::new(
        vec![0, 1],
        Orientation::CosSin { cos: 2, sin: 3 },
    ));
    p
}

#[test]
fn a_library_learns_fuses_and_predicts_the_orientation() {
    let data = tilting_library(1, false);
    let lib = Library::train(&params(), &data).unwrap();
    let codec = lib.orientation().expect("an orientation codec");
    assert!(codec.task_reference.is_some(), "a task view");
    assert_eq!(lib.dims().dim, 4, "positions: t, x, y, z");
    let (x, y, psi): (f64, f64, f64) = (0.31, -0.19, 0.35);
    let q_star = [x, y, psi.cos(), psi.sin()];
    let opts = PredictOptions::new(FusionRule::Bcm)
        .with_times(TimeGrid::Uniform { n_steps: 50 })
        .with_band(Some(crate::BandMethod::SigmaPoints));
    let pred = lib.predict(&q_star, &opts).unwrap();
    assert_eq!(pred.trajectory.mean.ncols(), 3);
    assert!(pred.trajectory.cov.iter().all(|c| c.shape() == (3, 3)));
    let o = pred.trajectory.orientation.as_ref().expect("orientations");
    assert_eq!(o.quats.len(), 50);
    let mut worst: f64 = 0.0;
    for (i, q) in o.quats.iter().enumerate() {
        let n: f64 = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((n - 1.0).abs() < 1e-12, "step {i}: norm {n}");
        let s = i as f64 / 49.0;
        let want = truth(x, y, psi, s).1;
        worst = worst.max(Quat::try_new(*q).unwrap().angle_to(&want));
    }
    assert!(
        worst.to_degrees() < 2.0,
        "worst angular error {}°",
        worst.to_degrees()
    );
    let end = Quat::try_new(*o.quats.last().unwrap()).unwrap();
    let end_err = end.angle_to(&truth(x, y, psi, 1.0).1).to_degrees();
    assert!(end_err < 0.5, "end orientation error {end_err}°");
    // The band covers the orientation, and is no narrower than the GMR's own covariance.
    let band = pred.band.as_ref().unwrap().orientation.as_ref().unwrap();
    for (b, g) in band.cov.iter().zip(&o.cov) {
        assert!(b.trace() >= g.trace() - 1e-15);
    }
    // The same for one and two threads.
    let mut p1 = params();
    p1.n_threads = 1;
    let mut p2 = params();
    p2.n_threads = 2;
    let a = Library::train(&p1, &data)
        .unwrap()
        .predict(&q_star, &opts)
        .unwrap();
    let b = Library::train(&p2, &data)
        .unwrap()
        .predict(&q_star, &opts)
        .unwrap();
    assert_eq!(a.trajectory, b.trajectory);
}

#[test]
fn flipped_signs_change_nothing_and_bad_orientations_are_errors() {
    let a = Library::train(&params(), &tilting_library(2, false)).unwrap();
    let b = Library::train(&params(), &tilting_library(2, true)).unwrap();
    assert_eq!(a, b);
    // A demonstration without orientations in a library that has them.
    let mut data = tilting_library(2, false);
    data[1].demos[2].orientation = None;
    let e = Library::train(&params(), &data).unwrap_err();
    assert!(
        matches!(
            e,
            FrameworkError::Orientation {
                dataset: 1,
                demo: 2,
                ..
            }
        ),
        "{e}"
    );
    // A non-unit quaternion, named by its sample.
    let mut data = tilting_library(2, false);
    data[2].demos[0].orientation.as_mut().unwrap()[5] = [0.5, 0.5, 0.5, 0.6];
    let e = Library::train(&params(), &data).unwrap_err();
    assert!(
        matches!(
            e,
            FrameworkError::Orientation {
                dataset: 2,
                demo: 0,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("quaternion 5"), "{e}");
    // NaN.
    let mut data = tilting_library(2, false);
    data[0].demos[1].orientation.as_mut().unwrap()[0][2] = f64::NAN;
    assert!(matches!(
        Library::train(&params(), &data).unwrap_err(),
        FrameworkError::Orientation {
            dataset: 0,
            demo: 1,
            ..
        }
    ));
    // One orientation too few.
    let mut data = tilting_library(2, false);
    data[0].demos[0].orientation.as_mut().unwrap().pop();
    assert!(Library::train(&params(), &data).is_err());
    // Adding a dataset without orientations to a library with them.
    let mut lib = a.clone();
    let mut extra = tilting_library(5, false).remove(0);
    for d in &mut extra.demos {
        d.orientation = None;
    }
    assert!(matches!(
        lib.add_dataset(&extra).unwrap_err(),
        FrameworkError::Orientation { .. }
    ));
    let extra = tilting_library(5, false).remove(0);
    assert_eq!(lib.add_dataset(&extra).unwrap(), 3);
}
