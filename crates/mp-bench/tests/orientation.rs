//! Issue 21's targets on the orientation scenarios at seeds 0, 1 and 3 (the CI accuracy test for
//! orientation): the default beats TP-GMM with orientation and contextual ProMP on angular RMS
//! over time and on end error everywhere, its end orientation is within 0.5° on average and 1°
//! at worst, every quaternion is unit. Seeds 1 and 3 are where the nutplates' angular RMS lost
//! to ProMP's before the views' spreads were shrunk (docs/results.md, issue 21, sixth round);
//! all ten seeds 0–9 meet every target (`cargo run --release -p mp-bench --example orientation
//! SEED`).

use mp_bench::orientation::{OrientationScenario, run_scenario};

#[test]
fn the_default_meets_the_orientation_targets() {
    for (kind, seed) in OrientationScenario::ALL
        .into_iter()
        .flat_map(|k| [0, 1, 3].map(|s| (k, s)))
    {
        let r = run_scenario(kind, seed).expect("the scenario runs");
        let checks = r.checks();
        assert_eq!(checks.len(), 6, "{checks:?}");
        for c in &checks {
            assert_eq!(c.pass, Some(true), "{}", c.line());
        }
        for m in &r.methods {
            assert!(m.failed.is_none(), "{}: {:?}", m.name, m.failed);
            assert_eq!(m.ang_deg.len(), r.n_tests);
        }
        // The tangent-space fusion is close to the fusion on S³ (measured ≤ 0.14°).
        // Two views (base and task yaw) where the task has a yaw; the rivets' has none.
        let views = if kind == OrientationScenario::Rivets {
            1
        } else {
            2
        };
        assert_eq!(r.fusion_gap_deg.len(), views * r.n_tests, "{}", kind.id());
        let worst = r.fusion_gap_deg.iter().copied().fold(0.0, f64::max);
        assert!(
            worst < 0.5,
            "{}: tangent vs manifold fusion {worst}°",
            kind.id()
        );
        assert!(
            worst > 0.0,
            "{}: the two fusions cannot agree to the bit",
            kind.id()
        );
    }
}

#[test]
fn the_scenarios_are_deterministic_for_a_seed() {
    let kind = OrientationScenario::Nutplates;
    let (a, b) = (
        run_scenario(kind, 0).unwrap(),
        run_scenario(kind, 0).unwrap(),
    );
    for (a, b) in a.methods.iter().zip(&b.methods) {
        assert_eq!(a.ang_deg, b.ang_deg, "{}", a.name);
        assert_eq!(a.phase_deg, b.phase_deg, "{}", a.name);
    }
}

#[test]
fn the_figure_is_written() {
    let r = vec![run_scenario(OrientationScenario::Rivets, 0).unwrap()];
    let dir = std::env::temp_dir().join(format!("mpfuse-orient-fig-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("orientation.svg");
    mp_bench::orientation::plot_phase_errors(&r, &path).unwrap();
    let svg = std::fs::read_to_string(&path).unwrap();
    assert!(
        svg.contains("<svg") && svg.contains("rivets"),
        "{}",
        &svg[..200.min(svg.len())]
    );
    std::fs::remove_dir_all(&dir).ok();
}
