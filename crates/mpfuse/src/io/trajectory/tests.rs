use super::*;

fn traj() -> Trajectory {
    Trajectory {
        columns: vec!["x".into(), "y".into()],
        t: vec![0.0, 0.5, 1.0],
        mean: vec![vec![0.3, -0.2], vec![0.35, -0.22], vec![0.4, -0.25]],
        covariance: vec![vec![vec![1e-4, 2e-5], vec![2e-5, 3e-4]]; 3],
        orientation: None,
        orientations: Vec::new(),
        orientation_std: Vec::new(),
    }
}

/// `traj()` with a learned orientation per step: the tool turns about z.
fn oriented() -> Trajectory {
    let mut t = traj();
    t.orientations = [0.0f64, 0.2, 0.4]
        .iter()
        .map(|h| [h.cos(), 0.0, 0.0, h.sin()])
        .collect();
    t.orientation_std = vec![0.01, 0.02, 0.03];
    t
}

#[test]
fn learned_orientations_round_trip_and_reach_every_robtarget() {
    let dir = std::env::temp_dir().join(format!("mpfuse-otraj-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("t.csv");
    let text = oriented().to_csv().unwrap();
    assert!(
        text.lines()
            .next()
            .unwrap()
            .ends_with(",qw,qx,qy,qz,angle_std"),
        "{text}"
    );
    std::fs::write(&csv, &text).unwrap();
    assert_eq!(read_trajectory(&csv).unwrap(), oriented());
    let json = dir.join("t.json");
    std::fs::write(&json, oriented().to_json()).unwrap();
    assert_eq!(read_trajectory(&json).unwrap(), oriented());
    // Each robtarget carries its own waypoint's orientation, not the options' one.
    let m = rapid_module(&oriented(), &RapidOptions::default()).unwrap();
    for (i, h) in [0.0f64, 0.2, 0.4].iter().enumerate() {
        let want = format!("[{:.6},0.000000,0.000000,{:.6}]", h.cos(), h.sin());
        let line = m
            .lines()
            .find(|l| l.contains(&format!("p{}:=", i + 1)))
            .unwrap();
        assert!(line.contains(&want), "{line} lacks {want}");
    }
    // A wrong count or a non-unit quaternion is refused, never written.
    let mut bad = oriented();
    bad.orientations.pop();
    assert!(bad.to_csv().is_err());
    let mut bad = oriented();
    bad.orientations[1] = [0.5, 0.0, 0.0, 0.0];
    assert!(bad.to_csv().is_err() && rapid_module(&bad, &RapidOptions::default()).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn csv_and_json_round_trip() {
    let dir = std::env::temp_dir().join(format!("mpfuse-traj-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("t.csv");
    std::fs::write(&csv, traj().to_csv().unwrap()).unwrap();
    assert_eq!(read_trajectory(&csv).unwrap(), traj());
    let json = dir.join("t.json");
    let mut with_q = traj();
    with_q.orientation = Some(quat_from_yaw(0.3));
    std::fs::write(&json, with_q.to_json()).unwrap();
    assert_eq!(read_trajectory(&json).unwrap(), with_q);
    std::fs::write(
        &json,
        "{\"columns\": [\"x\"], \"t\": [0], \"mean\": [[1, 2]]}",
    )
    .unwrap();
    assert!(matches!(
        read_trajectory(&json),
        Err(MpfuseError::Trajectory { .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn yaw_quaternion_points_down_and_turns() {
    let m = quat_to_matrix(quat_from_yaw(0.0)).unwrap();
    assert!((m[2][2] + 1.0).abs() < 1e-15, "tool z along base −z");
    let m = quat_to_matrix(quat_from_yaw(std::f64::consts::FRAC_PI_2)).unwrap();
    // tool x turned to base +y
    assert!((m[1][0] - 1.0).abs() < 1e-12, "{m:?}");
}

#[test]
fn rapid_module_is_complete() {
    let opts = RapidOptions {
        orientation: [0.0, 2.0, 0.0, 0.0],
        joints_deg: Some(vec![[100.0, -90.0, 30.0, 200.0, 40.0, -10.0, -135.0]; 3]),
        ..RapidOptions::default()
    };
    let m = rapid_module(&traj(), &opts).unwrap();
    assert!(m.starts_with("MODULE MpfuseTrajectory\n"));
    assert!(m.contains(RAPID_FINGER_TOOL));
    // mm, plane height 0 mm for a 2-D path, normalised quaternion, robconf from axes 1, 4, 6.
    assert!(m.contains(
        "CONST robtarget p1:=[[300.000,-200.000,0.000],[0.000000,1.000000,0.000000,0.000000],[1,2,-1,0],[-135.000,"
    ), "{m}");
    assert!(m.contains("MoveJ p1, v100, fine, tMpfuseFingers\\WObj:=wobjMpfuse;"));
    assert!(m.contains("MoveL p2, v100, z1,"));
    assert!(m.contains("MoveL p3, v100, fine,"));
    assert!(m.trim_end().ends_with("ENDMODULE"));
    let bad = RapidOptions {
        orientation: [0.0; 4],
        ..RapidOptions::default()
    };
    assert!(rapid_module(&traj(), &bad).is_err());
    let bad = RapidOptions {
        module_name: "1bad".into(),
        ..RapidOptions::default()
    };
    assert!(rapid_module(&traj(), &bad).is_err());
}

/// Issue 14: the CSV writer indexed the covariance by the column count (a panic when a model's
/// metadata named more columns than it had outputs) and wrote a header shorter than its rows
/// when it named fewer. Both are now errors, as are names that would split a header field.
#[test]
fn csv_writer_rejects_inconsistent_trajectories() {
    let mut extra = traj();
    extra.columns.push("z".into());
    assert!(matches!(extra.to_csv(), Err(MpfuseError::Invalid { .. })));
    let mut fewer = traj();
    fewer.columns.pop();
    assert!(matches!(fewer.to_csv(), Err(MpfuseError::Invalid { .. })));
    let mut ragged = traj();
    ragged.covariance[1] = vec![vec![1.0]];
    assert!(ragged.to_csv().is_err());
    for bad in ["x,y", "", "q\"", "t"] {
        let mut named = traj();
        named.columns[0] = bad.into();
        assert!(named.to_csv().is_err(), "column name {bad:?} accepted");
    }
    let mut dup = traj();
    dup.columns[1] = "x".into();
    assert!(dup.to_csv().is_err());
    let csv = traj().to_csv().unwrap();
    let widths: Vec<usize> = csv.lines().map(|l| l.split(',').count()).collect();
    assert_eq!(widths, [6; 4], "{csv}");
}

#[test]
fn constructors_check_shapes() {
    let t = traj();
    let flat_mean: Vec<f64> = t.mean.iter().flatten().copied().collect();
    let flat_cov: Vec<f64> = t.covariance.iter().flatten().flatten().copied().collect();
    let built =
        Trajectory::from_row_major(t.columns.clone(), t.t.clone(), &flat_mean, &flat_cov).unwrap();
    assert_eq!(built, t);
    assert!(
        Trajectory::from_row_major(t.columns.clone(), t.t.clone(), &flat_mean[1..], &[]).is_err()
    );
    assert!(
        Trajectory::from_row_major(t.columns.clone(), t.t.clone(), &flat_mean, &flat_cov[1..])
            .is_err()
    );
    assert!(Trajectory::from_row_major(Vec::new(), Vec::new(), &[], &[]).is_err());
    assert!(Trajectory::new(t.columns.clone(), t.t.clone(), t.mean.clone(), Vec::new()).is_ok());
    let mut nan = t.mean.clone();
    nan[0][0] = f64::NAN;
    assert!(Trajectory::new(t.columns, t.t, nan, Vec::new()).is_err());
}
