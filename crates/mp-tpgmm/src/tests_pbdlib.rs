//! Cross-check against pbdlib-python's TP-GMM (nag92/pbdlib-python at 4124b95) on a
//! deterministic 2-frame planar case. The reference numbers come from
//! `tests/reference/pbdlib/make_reference.py` (which defines the same case in numpy and runs
//! pbdlib's `GMM.init_hmm_kbins`, `GMM.em`, `lintrans`, product and `condition`); they are
//! committed in `tests/data/pbdlib_reference.rs`.

use nalgebra::DMatrix;

use crate::model::initial_components;
use crate::synthetic::PlanarTask;
use crate::{Frame, TpDemonstration, TpGmmParams};

#[allow(clippy::unreadable_literal)]
mod reference {
    include!("../tests/data/pbdlib_reference.rs");
}

const LENGTHS: [usize; 5] = [40, 46, 52, 58, 64];

/// The new frame pairs of the script's `NEW_TASKS`: (start x, y, angle), (end x, y, angle).
const NEW_TASKS: [([f64; 3], [f64; 3]); 2] = [
    ([0.1, -0.1, 0.3], [1.2, 0.3, -0.2]),
    ([-0.2, 0.2, -0.5], [0.8, 0.8, 0.6]),
];

fn task(m: usize) -> PlanarTask {
    let m = m as f64;
    PlanarTask {
        start_xy: [0.2 * (1.3 * m).cos(), 0.2 * (1.3 * m).sin()],
        start_angle_rad: 0.5 * (0.9 * m + 0.3).sin(),
        end_xy: [
            1.0 + 0.15 * (2.1 * m + 0.5).cos(),
            0.5 + 0.15 * (2.1 * m + 0.5).sin(),
        ],
        end_angle_rad: 0.4 * (1.7 * m).cos(),
    }
}

/// The script's `demo(m)`: the Hermite path plus a deterministic wobble.
fn demos() -> Vec<TpDemonstration> {
    LENGTHS
        .iter()
        .enumerate()
        .map(|(m, &n)| {
            let task = task(m);
            let mf = m as f64;
            let mut samples = DMatrix::zeros(n, 3);
            for i in 0..n {
                let t = i as f64 / (n - 1) as f64;
                let p = task.path(t);
                samples[(i, 0)] = t;
                samples[(i, 1)] = p[0] + 0.01 * (7.0 * t + mf).sin();
                samples[(i, 2)] = p[1] + 0.01 * (5.0 * t + 2.0 * mf).cos();
            }
            TpDemonstration::new(samples, task.frames())
        })
        .collect()
}

/// Largest absolute difference between `means[k][j]` (component k, frame j, `[t, x, y]`) and
/// the reference's flat array in the same order.
fn max_mean_diff(components: &[crate::TpComponent], reference: &[f64]) -> f64 {
    let ours: Vec<f64> = components
        .iter()
        .flat_map(|c| c.local.iter().flat_map(|g| g.mean().iter().copied()))
        .collect();
    assert_eq!(ours.len(), reference.len());
    ours.iter()
        .zip(reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

#[test]
fn sample_bin_init_matches_pbdlib_kbins() {
    let init = initial_components(&TpGmmParams::pbdlib(), &demos()).unwrap();
    let diff = max_mean_diff(&init, &reference::INIT_MEANS);
    assert!(diff < 1e-12, "initial means differ by {diff:e}");
}

#[test]
fn pbdlib_preset_reproduces_pbdlib_python() {
    let model = TpGmmParams::pbdlib().fit(&demos()).unwrap();
    let report = model.report();
    assert!(report.converged);
    assert_eq!(report.n_iter, reference::N_ITER);
    let ll = report.final_log_likelihood;
    assert!(
        (ll - reference::MEAN_LOG_LIKELIHOOD).abs() < 1e-9 * reference::MEAN_LOG_LIKELIHOOD.abs(),
        "mean log-likelihood {ll} vs pbdlib {}",
        reference::MEAN_LOG_LIKELIHOOD
    );
    for (c, p) in model.components().iter().zip(reference::PRIORS) {
        assert!((c.weight - p).abs() < 1e-9, "prior {} vs {p}", c.weight);
    }
    let diff = max_mean_diff(model.components(), &reference::MEANS);
    assert!(diff < 1e-9, "fitted means differ by {diff:e}");

    let times: Vec<f64> = (0..21).map(|i| i as f64 / 20.0).collect();
    let expected_covs = [&reference::REPRO_COV_0[..], &reference::REPRO_COV_1[..]];
    for (((start, end), expected), expected_cov) in NEW_TASKS
        .iter()
        .zip([&reference::REPRO_0[..], &reference::REPRO_1[..]])
        .zip(expected_covs)
    {
        let frames = [
            Frame::planar([start[0], start[1]], start[2]),
            Frame::planar([end[0], end[1]], end[2]),
        ];
        let r = model.reproduce(&frames, &times).unwrap();
        // the path's extent: the diagonal of pbdlib's reproduction's bounding box
        let (xs, ys): (Vec<f64>, Vec<f64>) = expected.chunks(2).map(|p| (p[0], p[1])).unzip();
        let span = |v: &[f64]| {
            v.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                - v.iter().copied().fold(f64::INFINITY, f64::min)
        };
        let extent = span(&xs).hypot(span(&ys));
        let worst = (0..times.len())
            .map(|s| {
                let m = r.mean(s);
                (m[0] - expected[2 * s]).hypot(m[1] - expected[2 * s + 1])
            })
            .fold(0.0, f64::max);
        // issue 12's target: within 0.1 % of the path's extent
        assert!(
            worst <= 1e-3 * extent,
            "reproduction off by {worst:e} (extent {extent})"
        );
        // covariances (pbdlib's `condition` is the exact mixture covariance, as ours), relative
        // to the largest variance of the path
        let scale = expected_cov.iter().copied().fold(0.0, f64::max);
        let cov_diff = (0..times.len())
            .flat_map(|s| {
                let c = r.cov(s);
                (0..4).map(move |q| (c[(q / 2, q % 2)] - expected_cov[4 * s + q]).abs())
            })
            .fold(0.0, f64::max);
        assert!(
            cov_diff <= 1e-6 * scale,
            "covariances off by {cov_diff:e} (largest variance {scale:e})"
        );
    }
}
