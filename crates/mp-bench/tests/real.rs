//! The real-data part of the accuracy harness (issue 20) on the reduced LASA set, and the
//! committed conversion itself.

use mp_bench::real::{self, DEFAULT, LASA_K, LASA_REDUCED, LASA_SHAPES, Protocol};
use mpfuse::io::Manifest;

/// The committed CSVs are what assets/lasa/README.md says: 7 demonstrations per shape, 201
/// samples, own time stamps from 0, the goal at the origin, the start as the task vector and
/// the first frame.
#[test]
fn lasa_conversion_is_what_its_readme_says() {
    let dir = real::lasa_dir();
    for shape in LASA_SHAPES {
        let m = Manifest::load(dir.join(shape).join("library.toml")).expect("manifest");
        let loaded = m.load_demos().expect("demos");
        assert_eq!(loaded.len(), 1, "{shape}: one dataset");
        let demos = &loaded[0].demos;
        assert_eq!(demos.len(), 7, "{shape}");
        let mut durations = Vec::new();
        for d in demos {
            let t = &d.table;
            assert_eq!(t.n_rows(), 201, "{shape}");
            assert_eq!(t.columns, ["t", "x", "y"], "{shape}");
            let row = |r: usize| t.row(r);
            assert_eq!(row(0)[0], 0.0, "{shape}: time starts at 0");
            let last = row(200);
            assert_eq!(
                (last[1], last[2]),
                (0.0, 0.0),
                "{shape}: ends at the origin"
            );
            assert_eq!(
                d.spec.task,
                vec![row(0)[1], row(0)[2]],
                "{shape}: task = start"
            );
            durations.push(last[0]);
        }
        let (lo, hi) = durations
            .iter()
            .fold((f64::INFINITY, 0.0_f64), |(a, b), &x| (a.min(x), b.max(x)));
        assert!(hi > lo, "{shape}: the durations differ");
    }
}

/// Every method scores every fold of the reduced set under both protocols, and what the issue
/// reports holds: the default's end point stays far better than TP-GMM's, and the start
/// offset is information (the shifted average beats the plain one). The targets that are
/// missed (the default's RMS and path error against TP-GMM, ProMP and the baselines) are
/// reported by `cargo xtask accuracy`, not asserted here (docs/results.md).
#[test]
fn reduced_lasa_scores_every_method_and_keeps_the_end_point() {
    let reports = real::run(&real::lasa_dir(), &LASA_REDUCED, LASA_K, 7).expect("harness");
    assert_eq!(reports.len(), 2 * LASA_REDUCED.len());
    for r in &reports {
        assert_eq!(r.methods.len(), 7, "{}: {:?}", r.shape, r.methods);
        for (name, m) in &r.methods {
            assert_eq!((m.n, m.n_failed), (7, 0), "{} {name}", r.shape);
            assert!(m.rms.is_finite() && m.path.is_finite() && m.end.is_finite());
            // The path error never exceeds the RMS error over time (each closest point is at
            // most as far as the point at the same time; mean ≤ RMS).
            assert!(m.path <= m.rms + 1e-12, "{} {name}: {m:?}", r.shape);
        }
    }
    let all = real::overall(&reports, Protocol::NormalisedTime);
    let get = |name: &str| all.iter().find(|m| m.0.starts_with(name)).expect(name).1;
    let (def, tp) = (get(DEFAULT), get("TP-GMM"));
    // 0.18 vs 0.45 mm on these three shapes (over all 12: 0.04 vs 0.56, docs/results.md).
    assert!(
        def.end < 0.5 * tp.end,
        "default end {} vs TP-GMM {}",
        def.end,
        tp.end
    );
    let (avg, shifted) = (get("average demonstration"), get("average + start offset"));
    assert!(shifted.rms < avg.rms, "{} vs {}", shifted.rms, avg.rms);
    // The checks exist for both protocols and every competitor.
    let checks = real::checks(&reports);
    assert_eq!(checks.len(), 2 * (4 * 2 + 1));
}

/// Normalised time maps every demonstration onto [0, 1] exactly.
#[test]
fn normalised_protocol_maps_time_to_the_unit_interval() {
    let data = real::load_shape(&real::lasa_dir(), "Line", Protocol::NormalisedTime).expect("load");
    let own = real::load_shape(&real::lasa_dir(), "Line", Protocol::OwnTime).expect("load");
    assert_eq!(data.n_demos(), own.n_demos());
    let mut opts = mpfuse::evaluate::EvaluateOptions::new(mpfuse::framework::LibraryParams::new(3));
    opts.keep_trajectories = true;
    opts.rules = Some(vec![mpfuse::framework::FusionRule::Bcm]);
    opts.experts = false;
    opts.promp = false;
    let ev = mpfuse::evaluate::evaluate(&data, &opts, None).expect("evaluate");
    for (_, h) in ev.held_out() {
        let t = h.times.as_ref().expect("kept");
        assert_eq!((t[0], t[t.len() - 1]), (0.0, 1.0));
        assert!(t.windows(2).all(|w| w[1] > w[0]));
    }
}
