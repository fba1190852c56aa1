//! Issue 21's targets on the orientation scenario (the CI accuracy test for orientation): the
//! default beats TP-GMM and contextual ProMP with orientation on angular RMS and end error, its
//! end orientation is within 0.5° on average and 1° at worst, every quaternion is unit.

#[test]
fn the_default_meets_the_orientation_targets() {
    let r = mp_bench::orientation::run(0).expect("the scenario runs");
    let checks = r.checks();
    assert_eq!(checks.len(), 6, "{checks:?}");
    for c in &checks {
        assert_eq!(c.pass, Some(true), "{}", c.line());
    }
    for m in &r.methods {
        assert!(m.failed.is_none(), "{}: {:?}", m.name, m.failed);
        assert_eq!(m.ang_deg.len(), r.n_tests);
    }
    // The tangent-space fusion is close to the fusion on S³ (measured 0.009° mean, 0.036° max).
    assert_eq!(r.fusion_gap_deg.len(), 2 * r.n_tests);
    let worst = r.fusion_gap_deg.iter().copied().fold(0.0, f64::max);
    assert!(worst < 0.5, "tangent vs manifold fusion {worst}°");
    assert!(
        worst > 0.0,
        "the two fusions cannot agree to the bit on rotated views"
    );
    // The data and every method are deterministic for a seed.
    let again = mp_bench::orientation::run(0).unwrap();
    for (a, b) in r.methods.iter().zip(&again.methods) {
        assert_eq!(a.ang_deg, b.ang_deg, "{}", a.name);
    }
}
