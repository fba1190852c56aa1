//! End-to-end: every scenario at reduced size, through generation, every method, the YuMi check,
//! figures and tables; checks the invariants the issue asks for.

use mp_bench::experiment::{self, Step};
use mp_bench::outcome::{FUSION_RULES, Outcome, PAPER_BCM, TPGMM};
use mp_bench::reproduce::{Options, ScenarioName, build, run_and_write};

fn quick() -> Options {
    Options {
        quick: true,
        ..Options::default()
    }
}

/// The outcome without the wall-clock timings (the only non-deterministic part).
fn comparable(o: &Outcome) -> String {
    serde_json::to_string(&(&o.queries, &o.expert_fits)).unwrap()
}

#[test]
fn every_reduced_scenario_runs_and_keeps_its_invariants() {
    let dir = tempfile::tempdir().unwrap();
    for name in ScenarioName::ALL {
        let mut n_progress = 0;
        let run = run_and_write(
            name,
            &quick(),
            &dir.path().join(name.id()),
            &mut |_: Step| n_progress += 1,
        )
        .unwrap();
        let s = &run.scenario;
        assert_eq!(
            n_progress,
            experiment::n_steps(s, &quick().run),
            "{}",
            s.name
        );
        assert_eq!(run.outcome.queries.len(), s.tests.len());
        for q in &run.outcome.queries {
            let names: Vec<&str> = q.methods.iter().map(|m| m.method.as_str()).collect();
            assert_eq!(names[0], TPGMM);
            assert_eq!(&names[1..=FUSION_RULES.len()], &FUSION_RULES[..]);
            assert_eq!(names[FUSION_RULES.len() + 1..], [PAPER_BCM]);
            assert_eq!(q.experts.len(), s.datasets.len());
            for m in &q.methods {
                assert!(
                    m.error.is_finite() && m.end_error.is_finite() && m.lateral_error.is_finite(),
                    "{} {}",
                    q.label,
                    m.method
                );
                assert!(m.lateral_error <= m.end_error + 1e-15);
                assert_eq!(m.traj.len(), s.tests[q.test_idx].truth.len());
                if m.method != TPGMM {
                    // Every rule: expert weights plus the base weight sum to one per Θ entry.
                    // `weights` are the coefficients the rule applies (mean over Θ): they sum to
                    // one without a base (PoE, gPoE), to more than one for BCM (the prior's
                    // coefficient is negative), to anything for rBCM/GRBCM.
                    assert!(
                        m.weight_identity_err < 1e-9,
                        "{} {}: {}",
                        q.label,
                        m.method,
                        m.weight_identity_err
                    );
                    assert_eq!(m.weights.len(), s.datasets.len());
                    let total: f64 = m.weights.iter().sum();
                    match m.method.as_str() {
                        "PoE" | "gPoE" => assert!(
                            (total - 1.0).abs() < 1e-9,
                            "{} {} coefficients sum {total}",
                            q.label,
                            m.method
                        ),
                        "BCM" => assert!(
                            total > 1.0 - 1e-9,
                            "{} BCM coefficients sum {total}",
                            q.label
                        ),
                        _ => {}
                    }
                    assert!(m.weights.iter().all(|w| *w >= -1e-12));
                }
                // PoE and gPoE apply the same coefficients (β_k constant cancels): only the
                // variance differs.
                if m.method == "gPoE" {
                    let poe = q.method("PoE").unwrap();
                    for (a, b) in m.weights.iter().zip(&poe.weights) {
                        assert!((a - b).abs() < 1e-9);
                    }
                }
                assert_eq!(
                    m.feasibility.is_some(),
                    s.workcell.is_some(),
                    "YuMi check of every assembly trajectory"
                );
            }
            for e in &q.experts {
                assert!(e.error.is_finite() && e.interval.is_finite() && e.weight.is_finite());
                // Latent variance ≤ prior variance per Θ entry, so the mean is too.
                assert!(
                    e.interval > 0.0 && e.interval <= e.prior_interval * (1.0 + 1e-9),
                    "interval {} within the prior's {}",
                    e.interval,
                    e.prior_interval
                );
            }
        }
        for f in &run.figures {
            let svg = std::fs::read_to_string(f).unwrap();
            assert!(
                svg.starts_with("<svg") && svg.contains("<text"),
                "{}",
                f.display()
            );
        }
        for t in &run.tables {
            assert!(
                t.rows.iter().all(|r| r.len() == t.header.len()),
                "{}",
                t.name
            );
            let csv =
                std::fs::read_to_string(dir.path().join(name.id()).join(format!("{}.csv", t.name)))
                    .unwrap();
            assert_eq!(csv.lines().count(), t.rows.len() + 1, "{}", t.name);
        }
    }
}

#[test]
fn runs_are_deterministic_for_a_seed_and_change_with_it() {
    for name in [ScenarioName::Sec51, ScenarioName::Rivets] {
        let opts = Options {
            run: experiment::RunConfig {
                check_yumi: false,
                ..Default::default()
            },
            ..quick()
        };
        let s = build(name, &opts);
        let a = experiment::run(&s, &opts.run, &mut |_| {}).unwrap();
        let b = experiment::run(&build(name, &opts), &opts.run, &mut |_| {}).unwrap();
        assert_eq!(comparable(&a), comparable(&b), "{}", name.id());
        let other = Options {
            seed: Some(99),
            ..opts.clone()
        };
        let c = experiment::run(&build(name, &other), &other.run, &mut |_| {}).unwrap();
        assert_ne!(comparable(&a), comparable(&c), "{}", name.id());
    }
}
