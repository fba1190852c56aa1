//! Golden (snapshot) tests of the headline tables of every reduced scenario: §5.1 (errors of
//! every method, expert weights, correlations, expert hyperparameters, sensitivity to the GP
//! hyperparameter policy), rivets and nutplates (plus errors at the targets and the YuMi
//! check). Any change of an accuracy figure shows up as a snapshot diff that has to be reviewed
//! and explained in its commit (`cargo insta review`, or `INSTA_UPDATE=always cargo test -p
//! mp-bench --test snapshots` and read the diff of `tests/snapshots/`). The wall-clock timing
//! tables are left out: they are the only non-deterministic output.
//!
//! CI runs the tests with `CI=true` (see `.ci/run`): insta then writes no new snapshot and a
//! missing or different one fails the test.

use mp_bench::experiment;
use mp_bench::reproduce::{Options, ScenarioName, build, sensitivity};
use mp_bench::table::tables_for;

fn quick() -> Options {
    Options {
        quick: true,
        ..Options::default()
    }
}

/// Every deterministic table of one reduced scenario, as Markdown, in a fixed order.
fn tables(name: ScenarioName) -> String {
    let opts = quick();
    let scenario = build(name, &opts);
    let outcome = experiment::run(&scenario, &opts.run, &mut |_| {}).expect("reduced run");
    let mut tables = tables_for(&scenario, &outcome);
    if name == ScenarioName::Sec51 {
        tables.push(sensitivity(&scenario, &opts.run, &outcome).expect("sensitivity"));
    }
    tables
        .iter()
        .filter(|t| !t.name.ends_with("_timing"))
        .map(|t| format!("<!-- {} -->\n{}", t.name, t.to_markdown()))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn sec51_tables() {
    insta::assert_snapshot!(tables(ScenarioName::Sec51));
}

#[test]
fn rivets_tables() {
    insta::assert_snapshot!(tables(ScenarioName::Rivets));
}

#[test]
fn nutplates_tables() {
    insta::assert_snapshot!(tables(ScenarioName::Nutplates));
}
