use super::*;
use crate::geom::dist;

#[test]
fn generators_are_deterministic_for_a_seed() {
    assert_eq!(
        sec51::generate(&Default::default()),
        sec51::generate(&Default::default())
    );
    assert_eq!(
        rivets::generate(&Default::default()),
        rivets::generate(&Default::default())
    );
    assert_eq!(
        nutplates::generate(&Default::default()),
        nutplates::generate(&Default::default())
    );
    let other = sec51::Sec51Config {
        seed: 52,
        ..Default::default()
    };
    assert_ne!(
        sec51::generate(&Default::default()),
        sec51::generate(&other)
    );
}

#[test]
fn sec51_has_the_papers_sizes_and_truth_ends_on_the_task_frame() {
    let s = sec51::generate(&Default::default());
    assert_eq!(s.datasets.len(), 12);
    assert!(s.datasets.iter().all(|d| d.demos.len() == 4));
    assert_eq!(s.tests.len(), 4);
    for t in &s.tests {
        assert!(dist(t.truth.end(), &t.target.position) < 1e-12);
        assert!(dist(&t.truth.points[0], &t.start.position) < 1e-12);
    }
}

#[test]
fn sec51_demos_start_and_end_on_their_frames_and_stay_in_their_region() {
    let cfg = sec51::Sec51Config::default();
    let s = sec51::generate(&cfg);
    for (k, d) in s.datasets.iter().enumerate() {
        let c = sec51::region_centre(k);
        for demo in &d.demos {
            // The drift vanishes at both ends and white noise is only added inside.
            assert!(dist(demo.traj.end(), &demo.target.position) < 1e-12);
            let off = [
                demo.target.position[0] - c[0],
                demo.target.position[1] - c[1],
            ];
            assert!(off.iter().all(|o| o.abs() <= cfg.region_half_width));
        }
    }
}

#[test]
fn noise_free_sec51_demo_equals_the_ground_truth() {
    let cfg = sec51::Sec51Config {
        wobble_sigma: 0.0,
        white_sigma: 0.0,
        ..Default::default()
    };
    let s = sec51::generate(&cfg);
    let demo = &s.datasets[3].demos[2];
    assert_eq!(
        demo.traj,
        sec51::hermite(&demo.start, &demo.target, cfg.n_steps)
    );
}

#[test]
fn rivet_holes_lie_in_the_left_arm_pick_box_and_groups_are_local() {
    let cfg = rivets::RivetConfig::default();
    for i in 0..rivets::N_HOLES {
        let h = rivets::hole(&cfg, i);
        assert!(
            (0.20..=0.45).contains(&h[0]) && (-0.15..=0.40).contains(&h[1]),
            "{h:?}"
        );
        assert!((-0.08..=0.05).contains(&h[2]));
    }
    let g = rivets::group_holes(5, 4);
    assert_eq!(g[0], 5);
    assert_eq!(g.len(), 4);
    // Neighbours on the grid are one pitch away.
    for h in &g[1..] {
        let d = dist(&rivets::hole(&cfg, 5), &rivets::hole(&cfg, *h));
        assert!((d - cfg.pitch).abs() < 1e-12);
    }
}

#[test]
fn noise_free_pick_demo_hits_the_hole_exactly() {
    let cfg = rivets::RivetConfig {
        noise: pick::HandNoise {
            time_warp: 0.0,
            start: 0.0,
            drift: 0.0,
            group_bias: 0.0,
            placement: 0.0,
            tremor: 0.0,
        },
        ..Default::default()
    };
    let s = rivets::generate(&cfg);
    for (d, t) in s.datasets[0].demos.iter().zip(&s.tests) {
        let _ = t;
        assert!(dist(d.traj.end(), &d.target.position) < 1e-12);
    }
    assert_eq!(s.datasets[0].demos[0].traj, s.tests[0].truth);
}

#[test]
fn calibration_maps_table1_into_the_right_arm_pick_box() {
    let cfg = nutplates::NutplateConfig::default();
    let det = {
        let r = cfg.calibration.rotation;
        r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
            - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0])
    };
    assert!((det - 1.0).abs() < 1e-12, "proper rotation");
    for uva in nutplates::TABLE1 {
        let f = nutplates::camera_to_robot(&cfg.calibration, uva);
        let p = &f.position;
        assert!(
            (0.20..=0.45).contains(&p[0]) && (-0.40..=0.15).contains(&p[1]),
            "{p:?}"
        );
        assert!((p[2] + 0.070).abs() < 1e-12);
    }
    // Distances between nutplates are preserved (rigid calibration).
    let a = nutplates::camera_to_robot(&cfg.calibration, nutplates::TABLE1[0]);
    let b = nutplates::camera_to_robot(&cfg.calibration, nutplates::TABLE1[1]);
    let duv = ((-34.465f64 + 71.713).powi(2) + (12.137f64 + 1.833).powi(2)).sqrt() / 1000.0;
    assert!((dist(&a.position, &b.position) - duv).abs() < 1e-12);
}

#[test]
fn nutplate_queries_are_six_points_times_trials() {
    let cfg = nutplates::NutplateConfig::default();
    let s = nutplates::generate(&cfg);
    assert_eq!(s.tests.len(), 6 * cfg.n_trials);
    for t in &s.tests {
        // Measured within 6 σ of the truth.
        assert!(
            dist(&t.target.position, &t.true_target.position)
                < 6.0 * 1.5 * cfg.vision_sigma_mm / 1000.0
        );
    }
}

#[test]
fn clustered_is_deterministic_and_demos_end_near_their_frames() {
    let cfg = clustered::ClusteredConfig::default();
    let s = clustered::generate(&cfg);
    assert_eq!(s, clustered::generate(&cfg));
    assert_eq!((s.datasets.len(), s.n_demos(), s.tests.len()), (8, 40, 6));
    for (k, d) in s.datasets.iter().enumerate() {
        let c = clustered::cluster_centre(k);
        for demo in &d.demos {
            let off = [
                demo.target.position[0] - c[0],
                demo.target.position[1] - c[1],
            ];
            assert!(off.iter().all(|o| o.abs() <= cfg.cluster_half_width));
            // The start is exact; the end is off by the end-point noise only (< 6 σ_e per axis).
            assert!(dist(&demo.traj.points[0], &demo.start.position) < 1e-12);
            let e = dist(demo.traj.end(), &demo.target.position);
            assert!(e < 6.0 * cfg.end_sigma * 2f64.sqrt(), "{e}");
        }
    }
    // The noise-free truth ends in the hole, arriving straight along the task frame's axis.
    for t in &s.tests {
        assert!(dist(t.truth.end(), &t.target.position) < 1e-12);
        let n = t.truth.len();
        let (a, b) = (&t.truth.points[n - 10], t.truth.end());
        let dir = [b[0] - a[0], b[1] - a[1]];
        let ax = t.target.x_axis();
        let cross = dir[0] * ax[1] - dir[1] * ax[0];
        assert!(cross.abs() < 1e-12 && dir[0] * ax[0] + dir[1] * ax[1] > 0.0);
    }
}

#[test]
fn noise_free_clustered_demo_equals_the_ground_truth() {
    let cfg = clustered::ClusteredConfig {
        time_warp: 0.0,
        wobble_sigma: 0.0,
        end_sigma: 0.0,
        tremor_sigma: 0.0,
        ..Default::default()
    };
    let s = clustered::generate(&cfg);
    let demo = &s.datasets[5].demos[1];
    assert_eq!(
        demo.traj,
        clustered::approach_insert(&cfg, &demo.start, &demo.target)
    );
}

#[test]
fn clustered_centre_tests_sit_at_the_exact_centre_of_their_dataset() {
    let s = clustered::generate(&Default::default());
    let centres: Vec<_> = s
        .tests
        .iter()
        .filter(|t| t.label.starts_with("centre"))
        .collect();
    assert_eq!(centres.len(), 3);
    for t in centres {
        let name = t.label.trim_start_matches("centre ");
        let d = s.datasets.iter().find(|d| d.name == name).unwrap();
        let n = d.demos.len() as f64;
        for a in 0..2 {
            let m = d.demos.iter().map(|x| x.target.position[a]).sum::<f64>() / n;
            assert!((t.target.position[a] - m).abs() < 1e-15);
        }
    }
}

#[test]
fn outside_tests_are_outside_every_cluster() {
    let cfg = clustered::ClusteredConfig::default();
    let s = clustered::generate_outside(&cfg);
    // Same library as the clustered scenario.
    assert_eq!(s.datasets, clustered::generate(&cfg).datasets);
    assert_eq!(s.tests.len(), cfg.n_outside_tests);
    for t in &s.tests {
        let nearest = s
            .datasets
            .iter()
            .flat_map(|d| d.demos.iter())
            .map(|d| dist(&d.target.position, &t.target.position))
            .fold(f64::INFINITY, f64::min);
        // 0.1 m from its cluster's centre, every cluster's demos within ±0.02 m of theirs.
        assert!(
            nearest > cfg.outside_distance - 0.02 * 2f64.sqrt(),
            "{nearest}"
        );
    }
}

#[test]
fn pickplace_varies_start_and_goal_and_lifts_more_on_longer_moves() {
    let cfg = pickplace::PickPlaceConfig::default();
    let s = pickplace::generate(&cfg);
    assert_eq!(s, pickplace::generate(&cfg), "deterministic for a seed");
    assert_eq!((s.dim, s.datasets.len(), s.tests.len()), (3, 4, 5));
    assert_eq!(s.encoding, TaskEncoding::StartAndGoal);
    let mut starts = Vec::new();
    for (k, d) in s.datasets.iter().enumerate() {
        let c = pickplace::goal_centre(k);
        for demo in &d.demos {
            let g = &demo.target.position;
            assert!((g[0] - c[0]).abs() <= cfg.goal_half_width);
            assert!((g[1] - c[1]).abs() <= cfg.goal_half_width);
            // Starts exactly on the start frame (wobble, tremor and end noise vanish there).
            assert!(dist(&demo.traj.points[0], &demo.start.position) < 1e-12);
            starts.push(demo.start.position[0]);
            let q = s.encoding.encode_pair(&demo.start, &demo.target);
            assert_eq!(
                q,
                vec![g[0], g[1], demo.start.position[0], demo.start.position[1]]
            );
        }
    }
    assert!(
        starts.iter().any(|&x| (x - starts[0]).abs() > 0.01),
        "the start varies"
    );
    // The truth: from start to goal, with its highest point at the middle, higher for a longer
    // move (the shape changes with the task, not only its placement).
    let at = |x: f64, y: f64| crate::geom::Frame {
        position: vec![x, y, 0.0],
        yaw_rad: 0.0,
    };
    let peak = |goal: &crate::geom::Frame| {
        let t = pickplace::truth(&cfg, &at(0.35, -0.25), goal);
        assert!(dist(t.end(), &goal.position) < 1e-12);
        t.points.iter().map(|p| p[2]).fold(0.0, f64::max)
    };
    let (near, far) = (peak(&at(0.35, 0.0)), peak(&at(0.35, 0.25)));
    assert!(
        (near - (cfg.lift_base + cfg.lift_gain * 0.25)).abs() < 1e-3,
        "{near}"
    );
    assert!(
        (far - (cfg.lift_base + cfg.lift_gain * 0.5)).abs() < 1e-3,
        "{far}"
    );
}
