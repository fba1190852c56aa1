use super::*;

fn limits() -> (ArmJoints, ArmJoints) {
    ([-1.0; 7], [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 3.0])
}

#[test]
fn margins_are_per_joint_with_their_waypoint_side_and_fraction() {
    // Axis 7 (range −1…3) sits at its upper limit at waypoints 6–9 of 10; axis 1 comes to 0.1
    // of its lower limit at waypoint 2 and is 0.5 from it elsewhere.
    let joints: Vec<ArmJoints> = (0..10)
        .map(|k| {
            let mut q = [0.0; 7];
            q[0] = if k == 2 { -0.9 } else { -0.5 };
            q[6] = if k >= 6 { 3.0 } else { 2.0 };
            q
        })
        .collect();
    let m = joint_margins(limits(), &joints, &CheckOptions::default());
    assert_eq!(m.len(), 7);
    let a1 = &m[0];
    assert_eq!((a1.axis, a1.waypoint, a1.side), (1, 2, LimitSide::Lower));
    assert!((a1.min_margin_rad - 0.1).abs() < 1e-12);
    assert!((a1.min_margin_fraction - 0.05).abs() < 1e-12);
    assert_eq!((a1.n_near_limit, a1.warning), (0, false));
    let a7 = &m[6];
    assert_eq!((a7.axis, a7.waypoint, a7.side), (7, 6, LimitSide::Upper));
    assert_eq!(a7.min_margin_rad, 0.0);
    assert_eq!((a7.n_near_limit, a7.near_limit_span), (4, Some((6, 9))));
    assert!(a7.warning);
    assert!(
        a7.warning_text()
            .contains("axis 7 is within 2.0° of its upper limit at 4 waypoints (6–9)")
    );
    // Axes 2–6 stay at the middle of their range.
    for j in &m[1..6] {
        assert!(
            (j.min_margin_rad - 1.0).abs() < 1e-12 && (j.min_margin_fraction - 0.5).abs() < 1e-12
        );
    }
    // A warning needs the fraction of the waypoints: 4 of 10 is below 50 %.
    let mut o = CheckOptions {
        limit_warning_fraction: 0.5,
        ..CheckOptions::default()
    };
    assert!(!joint_margins(limits(), &joints, &o)[6].warning);
    // A wider near-limit threshold catches axis 1's dip too (one waypoint = 10 % ≥ 5 %).
    o.limit_warning_fraction = LIMIT_WARNING_FRACTION;
    o.limit_warning_rad = 0.2;
    let m = joint_margins(limits(), &joints, &o);
    assert_eq!((m[0].n_near_limit, m[0].warning), (1, true));
}

/// A trajectory whose every waypoint is the TCP pose of `q` (the preferred posture with axis 7
/// at its upper limit), warm-started at `q`: IK stays at `q`, so the margins are known exactly.
fn pinned_report(yumi: &Yumi, options: &mut CheckOptions) -> (ArmJoints, FeasibilityReport) {
    let arm = Arm::Right;
    let mut q = yumi.preferred_posture(arm);
    q[6] = yumi.upper(arm)[6];
    let wps = vec![Waypoint::pose(&yumi.fk_tcp(arm, &q)); 20];
    options.start = Some(q);
    let r = yumi
        .check_trajectory(arm, &wps, &Scene::empty(), options)
        .unwrap();
    (q, r)
}

#[test]
fn a_joint_pinned_at_its_limit_warns_and_fails_a_required_margin() {
    let yumi = Yumi::new().unwrap();
    let (lo, hi) = (yumi.lower(Arm::Right), yumi.upper(Arm::Right));
    let mut o = CheckOptions::default();
    let (q, r) = pinned_report(&yumi, &mut o);
    assert_eq!(r.n_reached, 20);
    assert!(r.feasible, "warnings alone keep it feasible: {r}");
    let a7 = &r.joint_margins[6];
    assert!(a7.min_margin_rad.abs() < 1e-9, "{a7:?}");
    assert_eq!((a7.side, a7.n_near_limit), (LimitSide::Upper, 20));
    assert!(a7.warning);
    for a in 0..6 {
        let want = (q[a] - lo[a]).min(hi[a] - q[a]);
        let m = &r.joint_margins[a];
        assert!(
            (m.min_margin_rad - want).abs() < 1e-6,
            "axis {}: {m:?} vs {want}",
            a + 1
        );
        assert!((m.min_margin_fraction - want / (hi[a] - lo[a])).abs() < 1e-6);
    }
    assert!(r.to_string().contains("warning: axis 7"), "{r}");
    // Requiring 1° of margin makes it infeasible.
    let mut o = CheckOptions {
        min_limit_margin_rad: Some(1f64.to_radians()),
        ..CheckOptions::default()
    };
    let (_, r) = pinned_report(&yumi, &mut o);
    assert!(!r.feasible && r.limit_margin_violated, "{r}");
    assert!(r.to_string().contains("below the required 1.00 deg"), "{r}");
    let json = serde_json::to_value(&r).unwrap();
    assert_eq!(json["joint_margins"][6]["side"], "upper");
    assert_eq!(json["joint_margins"][6]["warning"], true);
}

#[test]
fn bad_margin_options_are_typed_errors() {
    let yumi = Yumi::new().unwrap();
    let wps = [Waypoint::position(nalgebra::Vector3::new(0.35, -0.2, 0.1))];
    for (frac, warn, req) in [
        (1.5, LIMIT_WARNING_RAD, None),
        (0.05, f64::NAN, None),
        (0.05, LIMIT_WARNING_RAD, Some(f64::INFINITY)),
    ] {
        let o = CheckOptions {
            limit_warning_fraction: frac,
            limit_warning_rad: warn,
            min_limit_margin_rad: req,
            ..CheckOptions::default()
        };
        assert!(matches!(
            yumi.check_trajectory(Arm::Right, &wps, &Scene::empty(), &o),
            Err(YumiError::InvalidParam { .. })
        ));
    }
}
