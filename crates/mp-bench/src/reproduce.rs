//! One call per scenario: generate, run every method, draw the figures, write the tables.
//!
//! This is what the `reproduce` binary and the integration test drive; it writes only into the
//! directory it is given and prints nothing (the binary prints [`summary`]).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::BenchError;
use crate::experiment::{self, RunConfig, Step};
use crate::outcome::{FUSION_RULES, Outcome, PAPER_BCM, TPGMM};
use crate::plot;
use crate::scenario::{Scenario, nutplates, rivets, sec51};
use crate::table::{self, Table};

/// The scenarios of the paper's section 5.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ScenarioName {
    /// Section 5.1, Figs. 3–7.
    Sec51,
    /// Rivet picking, Figs. 11 and 13.
    Rivets,
    /// Nutplate picking, Table 1 and Figs. 14–16.
    Nutplates,
}

impl ScenarioName {
    /// All scenarios, in the paper's order.
    pub const ALL: [ScenarioName; 3] = [Self::Sec51, Self::Rivets, Self::Nutplates];

    /// The scenario's identifier (also its output sub-directory).
    pub fn id(self) -> &'static str {
        match self {
            Self::Sec51 => "sec51",
            Self::Rivets => "rivets",
            Self::Nutplates => "nutplates",
        }
    }

    /// Parses `sec51`/`fig7`, `rivets`, `nutplates`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "sec51" | "fig7" | "fig3" | "fig4" | "fig5" | "fig6" => Some(Self::Sec51),
            "rivets" | "fig13" => Some(Self::Rivets),
            "nutplates" | "fig16" => Some(Self::Nutplates),
            _ => None,
        }
    }
}

/// What to run (default: full sizes, the generators' seeds, [`RunConfig::default`]).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Options {
    /// Reduced sizes (fewer datasets, demonstrations, steps and queries) for tests.
    pub quick: bool,
    /// Overrides the generators' default seeds (each scenario adds its own offset).
    pub seed: Option<u64>,
    /// The methods' settings.
    pub run: RunConfig,
}

/// The section 5.1 generator's config of a run (reduced when `opts.quick`).
pub fn sec51_config(opts: &Options) -> sec51::Sec51Config {
    let mut c = sec51::Sec51Config::default();
    if let Some(s) = opts.seed {
        c.seed = s;
    }
    if opts.quick {
        c.n_datasets = 4;
        c.n_demos = 3;
        c.n_steps = 40;
        c.n_tests = 2;
    }
    c
}

/// The rivet generator's config of a run (reduced when `opts.quick`; [`build`] then also keeps
/// only the first three holes as queries).
pub fn rivet_config(opts: &Options) -> rivets::RivetConfig {
    let mut c = rivets::RivetConfig::default();
    if let Some(s) = opts.seed {
        c.seed = s.wrapping_add(1);
    }
    if opts.quick {
        c.n_groups = 4;
        c.n_demos = 3;
        c.motion.n_steps = 40;
    }
    c
}

/// The nutplate generator's config of a run (reduced when `opts.quick`).
pub fn nutplate_config(opts: &Options) -> nutplates::NutplateConfig {
    let mut c = nutplates::NutplateConfig::default();
    if let Some(s) = opts.seed {
        c.seed = s.wrapping_add(2);
    }
    if opts.quick {
        c.n_groups = 3;
        c.n_demos = 3;
        c.n_trials = 2;
        c.motion.n_steps = 40;
    }
    c
}

/// The embedded default configuration of a scenario (reduced when `opts.quick`).
pub fn build(name: ScenarioName, opts: &Options) -> Scenario {
    match name {
        ScenarioName::Sec51 => sec51::generate(&sec51_config(opts)),
        ScenarioName::Rivets => {
            let mut s = rivets::generate(&rivet_config(opts));
            if opts.quick {
                s.tests.truncate(3);
            }
            s
        }
        ScenarioName::Nutplates => nutplates::generate(&nutplate_config(opts)),
    }
}

/// Everything one scenario run produced.
#[derive(Debug, Clone)]
pub struct ScenarioRun {
    /// The generated scenario.
    pub scenario: Scenario,
    /// The methods' results.
    pub outcome: Outcome,
    /// The tables written.
    pub tables: Vec<Table>,
    /// The figures written.
    pub figures: Vec<PathBuf>,
}

/// Number of progress steps of [`run_and_write`] for `name`.
pub fn n_steps(name: ScenarioName, opts: &Options) -> u64 {
    experiment::n_steps(&build(name, opts), &opts.run)
}

/// Generates `name`, runs every method, writes figures, tables and `outcome.json` into `dir`
/// (created if missing).
///
/// # Errors
/// [`BenchError::Io`] / [`BenchError::Plot`] on writing, [`BenchError::Method`] when a method fails.
pub fn run_and_write(
    name: ScenarioName,
    opts: &Options,
    dir: &Path,
    progress: &mut dyn FnMut(Step),
) -> Result<ScenarioRun, BenchError> {
    let io = |path: &Path, source| BenchError::Io {
        path: path.display().to_string(),
        source,
    };
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let scenario = build(name, opts);
    let outcome = experiment::run(&scenario, &opts.run, progress)?;
    let mut figures = Vec::new();
    let mut fig = |file: &str| {
        let p = dir.join(file);
        figures.push(p.clone());
        p
    };
    let target_of: Vec<usize> = scenario.tests.iter().map(|t| t.target_idx).collect();
    let n_targets = target_of.iter().map(|t| t + 1).max().unwrap_or(0);
    match name {
        ScenarioName::Sec51 => {
            plot::fig3_datasets(&scenario, &fig("fig3_datasets.svg"))?;
            if outcome.queries.iter().any(|q| !q.experts.is_empty()) {
                plot::fig4_retrieved(&scenario, &outcome, &fig("fig4_retrieved.svg"))?;
                plot::fig6_weights(&outcome, &fig("fig6_interval_weight.svg"))?;
            }
            plot::fig5_fused(&scenario, &outcome, &fig("fig5_fused.svg"))?;
            plot::fig7_errors(&outcome, &fig("fig7_errors.svg"))?;
        }
        ScenarioName::Rivets => {
            plot::fig_assembly_views(
                &scenario,
                &outcome,
                "Fig. 11: rivet picking — demonstrations (grey), fused BCM trajectories, holes (green), home (pink)",
                &fig("fig11_rivets.svg"),
            )?;
            plot::fig_target_errors(
                &outcome,
                n_targets,
                &target_of,
                "Fig. 13: rivet picking — error at the hole per hole and method (dashed: 0.2 and 0.35 mm)",
                &fig("fig13_rivet_errors.svg"),
            )?;
        }
        ScenarioName::Nutplates => {
            plot::fig_assembly_views(
                &scenario,
                &outcome,
                "Figs. 14–15: nutplate picking — demonstrations (grey), fused BCM trajectories, Table 1 nutplates (green), home (pink)",
                &fig("fig14_nutplates.svg"),
            )?;
            plot::fig_target_errors(
                &outcome,
                n_targets,
                &target_of,
                "Fig. 16: nutplate picking — error at the nutplate, mean ± std over camera trials (dashed: 0.2 and 0.35 mm)",
                &fig("fig16_nutplate_errors.svg"),
            )?;
        }
    }
    let mut tables = table::tables_for(&scenario, &outcome);
    if name == ScenarioName::Sec51 {
        tables.push(sensitivity(&scenario, &opts.run, &outcome)?);
    }
    table::write_all(dir, &tables)?;
    let json_path = dir.join("outcome.json");
    let json =
        serde_json::to_string(&outcome).map_err(|e| io(&json_path, std::io::Error::other(e)))?;
    std::fs::write(&json_path, json).map_err(|e| io(&json_path, e))?;
    Ok(ScenarioRun {
        scenario,
        outcome,
        tables,
        figures,
    })
}

/// The framework's variants compared in [`sensitivity`]: name and the run settings.
pub fn variants(base: &RunConfig) -> Vec<(&'static str, RunConfig)> {
    vec![
        (
            "framework defaults (θ per Θ entry shared by the library, length scales in [max(R/10, d_NN), max(R/2, 2 × lower)], R the library radius, d_NN the demos' spacing)",
            base.clone(),
        ),
        (
            "fixed length scales in [0.01, 100] (the old default)",
            RunConfig {
                length_scale_bounds: Some((0.01, 100.0)),
                ..base.clone()
            },
        ),
        (
            "fixed length scales in [0.01, 3] (≈ spacing of the dataset regions)",
            RunConfig {
                length_scale_bounds: Some((0.01, 3.0)),
                ..base.clone()
            },
        ),
        (
            "θ per expert (the paper's)",
            RunConfig {
                hyper_mode: Some(mpfuse::framework::HyperMode::PerExpert),
                ..base.clone()
            },
        ),
    ]
}

/// Mean RMS error over the queries of every fusion rule under each of [`variants`], with TP-GMM
/// and the best single dataset per query as references.
///
/// # Errors
/// [`BenchError::Method`] when a variant fails.
pub fn sensitivity(s: &Scenario, base: &RunConfig, main: &Outcome) -> Result<Table, BenchError> {
    let mut header = vec!["variant".to_string()];
    header.extend(FUSION_RULES.iter().map(|r| format!("{r} mean RMS")));
    header.push("best rule".into());
    let mut rows = Vec::new();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    for (label, cfg) in variants(base) {
        let (res, _, _) = experiment::run_framework(s, &cfg, &mut |_| {})?;
        let per_rule: Vec<f64> = (0..FUSION_RULES.len())
            .map(|r| mean(&res.iter().map(|(_, m)| m[r].error).collect::<Vec<_>>()))
            .collect();
        let best = per_rule
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map_or(0, |(i, _)| i);
        let mut row = vec![label.to_string()];
        row.extend(per_rule.iter().map(|v| format!("{v:.3}")));
        row.push(FUSION_RULES[best].to_string());
        rows.push(row);
    }
    let tp = mean(
        &main
            .queries
            .iter()
            .filter_map(|q| q.method(TPGMM))
            .map(|m| m.error)
            .collect::<Vec<_>>(),
    );
    let best_single = mean(
        &main
            .queries
            .iter()
            .map(|q| {
                q.experts
                    .iter()
                    .map(|e| e.error)
                    .fold(f64::INFINITY, f64::min)
            })
            .collect::<Vec<_>>(),
    );
    let mut r = vec![format!(
        "reference: TP-GMM {tp:.3}, best single dataset per query (oracle) {best_single:.3}"
    )];
    r.extend(std::iter::repeat_n(String::new(), FUSION_RULES.len() + 1));
    rows.push(r);
    Ok(Table {
        name: format!("{}_sensitivity", s.name),
        caption: format!(
            "{}: mean RMS error [{}] over the test frames of every rule, under each GP hyperparameter policy",
            s.name, s.unit
        ),
        header,
        rows,
    })
}

/// A short plain-text summary of a run: per query the error of TP-GMM, of every fusion rule and of
/// the paper preset's BCM, and where the single datasets stand.
pub fn summary(run: &ScenarioRun) -> String {
    use std::fmt::Write as _;
    let o = &run.outcome;
    let (scale, unit) = if o.unit == "m" {
        (1000.0, "mm")
    } else {
        (1.0, o.unit.as_str())
    };
    let metric = if o.unit == "m" {
        "horizontal error at the target"
    } else {
        "RMS error"
    };
    let mut s = format!(
        "== {} ({} queries, {metric} in {unit})\n",
        o.scenario,
        o.queries.len()
    );
    let mut names = vec![TPGMM];
    names.extend(FUSION_RULES);
    names.push(PAPER_BCM);
    let _ = write!(s, "{:<14}", "query");
    for n in &names {
        let short = if *n == PAPER_BCM { "BCM paper" } else { n };
        let _ = write!(s, "{short:>10}");
    }
    let _ = writeln!(s, "{:>16}", "best/median D");
    for q in &o.queries {
        let _ = write!(s, "{:<14}", q.label);
        for n in &names {
            let v = q.method(n).map(|m| {
                if o.unit == "m" {
                    m.lateral_error
                } else {
                    m.error
                }
            });
            let _ = write!(
                s,
                "{:>10}",
                v.map_or("—".into(), |v| format!("{:.3}", v * scale))
            );
        }
        let mut e: Vec<f64> = q.experts.iter().map(|e| e.error * scale).collect();
        e.sort_by(f64::total_cmp);
        if e.is_empty() {
            let _ = writeln!(s);
        } else {
            let _ = writeln!(s, "{:>16}", format!("{:.3}/{:.3}", e[0], e[e.len() / 2]));
        }
    }
    for t in &o.timings {
        let _ = writeln!(
            s,
            "time {:<8} train {:>9.2} ms, predict {:>8.3} ms/query",
            t.method, t.train_ms, t.predict_ms_per_query
        );
    }
    let feas: Vec<_> = o
        .queries
        .iter()
        .flat_map(|q| q.methods.iter())
        .filter_map(|m| m.feasibility.as_ref())
        .collect();
    if !feas.is_empty() {
        let _ = writeln!(
            s,
            "YuMi: {}/{} trajectories reachable, {}/{} collision-free",
            feas.iter().filter(|f| f.reachable).count(),
            feas.len(),
            feas.iter().filter(|f| f.collision_free).count(),
            feas.len()
        );
    }
    s
}

/// All tables of `runs` as one Markdown document, with the command, the commit and the wall time.
pub fn results_markdown(runs: &[ScenarioRun], command: &str, commit: &str, wall_s: f64) -> String {
    let mut s = format!(
        "# Reproduction results\n\nCommand: `{command}` · commit `{commit}` · wall time {wall_s:.2} s for everything below\n(generation, training, prediction, YuMi checks, figures, tables).\n\n"
    );
    for run in runs {
        s.push_str(&format!(
            "## {}\n\n```text\n{}```\n\n",
            run.outcome.scenario,
            summary(run)
        ));
        for t in &run.tables {
            if t.rows.len() > 60 {
                s.push_str(&format!(
                    "(`{}.csv`: {} rows, see the CSV)\n\n",
                    t.name,
                    t.rows.len()
                ));
                continue;
            }
            s.push_str(&t.to_markdown());
            s.push('\n');
        }
    }
    s
}
