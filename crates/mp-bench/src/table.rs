//! CSV and Markdown tables of every number the figures plot.
//!
//! A [`Table`] is a header and rows of already formatted cells; [`tables_for`] builds the tables
//! of one scenario run (errors per method and per query, expert intervals and weights, timings, and
//! for the assembly tasks the YuMi check), [`write_all`] writes `<name>.csv` and `<name>.md`.

use std::fmt::Write as _;
use std::path::Path;

use crate::BenchError;
use crate::outcome::{Outcome, TPGMM};
use crate::plot::{end_errors_mm, mean_std};
use crate::scenario::Scenario;

/// A table of formatted cells.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Table {
    /// File stem (`sec51_errors`).
    pub name: String,
    /// One-line caption (used as the Markdown heading).
    pub caption: String,
    /// Column names.
    pub header: Vec<String>,
    /// Rows, each as long as the header.
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// The table as CSV (RFC 4180 quoting).
    pub fn to_csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        // Writing to a Vec cannot fail; a row of the wrong length is a bug caught by the tests.
        let _ = w.write_record(&self.header);
        for r in &self.rows {
            let _ = w.write_record(r);
        }
        String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default()
    }

    /// The table as GitHub Markdown, with the caption as a bold line above it.
    pub fn to_markdown(&self) -> String {
        let mut s = format!("**{}**\n\n", self.caption);
        let _ = writeln!(s, "| {} |", self.header.join(" | "));
        let _ = writeln!(s, "|{}", "---|".repeat(self.header.len()));
        for r in &self.rows {
            let _ = writeln!(s, "| {} |", r.join(" | "));
        }
        s
    }
}

fn f(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "—".into()
    }
}

/// Errors of every method per query (and of every single dataset for §5.1): RMS error over the
/// trajectory, and the end error; plus the mean over queries.
fn error_table(s: &Scenario, out: &Outcome) -> Table {
    let mm = s.unit == "m";
    let (scale, unit) = if mm {
        (1000.0, "mm")
    } else {
        (1.0, s.unit.as_str())
    };
    let labels: Vec<String> = out.queries.iter().map(|q| q.label.clone()).collect();
    let mut header = vec!["method".to_string()];
    header.extend(labels.iter().map(|l| format!("{l} RMS")));
    header.push("mean RMS".into());
    header.push("mean end".into());
    header.push("max end".into());
    let mut rows = Vec::new();
    let mut push = |name: String, rms: Vec<f64>, end: Vec<f64>| {
        let mut r = vec![name];
        r.extend(rms.iter().map(|v| f(v * scale, 3)));
        r.push(f(mean_std(&rms).0 * scale, 3));
        r.push(f(mean_std(&end).0 * scale, 3));
        r.push(f(end.iter().copied().fold(0.0, f64::max) * scale, 3));
        rows.push(r);
    };
    if let Some(first) = out.queries.first() {
        for m in &first.methods {
            let rms = out
                .queries
                .iter()
                .map(|q| q.method(&m.method).map_or(f64::NAN, |r| r.error))
                .collect();
            let end = out
                .queries
                .iter()
                .map(|q| q.method(&m.method).map_or(f64::NAN, |r| r.end_error))
                .collect();
            push(m.method.clone(), rms, end);
        }
        if !mm {
            for (k, e) in first.experts.iter().enumerate() {
                let rms = out.queries.iter().map(|q| q.experts[k].error).collect();
                let end = out
                    .queries
                    .iter()
                    .map(|q| end_of_expert(s, q.test_idx, &q.experts[k].traj))
                    .collect();
                push(format!("{} alone", e.dataset), rms, end);
            }
        }
    }
    Table {
        name: format!("{}_errors", s.name),
        caption: format!(
            "{}: trajectory error (RMS over time against the noise-free truth) and error at the end [{unit}]",
            s.name
        ),
        header,
        rows,
    }
}

fn end_of_expert(s: &Scenario, test_idx: usize, traj: &crate::scenario::Trajectory) -> f64 {
    if traj.is_empty() {
        return f64::NAN;
    }
    crate::geom::dist(traj.end(), &s.tests[test_idx].true_target.position)
}

/// Per query and expert: confidence interval, error alone, and the coefficient every rule
/// really applies to the expert's mean.
fn weight_table(s: &Scenario, out: &Outcome) -> Table {
    let rules: Vec<String> = out
        .queries
        .first()
        .map(|q| {
            q.methods
                .iter()
                .filter(|m| !m.weights.is_empty())
                .map(|m| m.method.clone())
                .collect()
        })
        .unwrap_or_default();
    let mut header: Vec<String> = ["query", "dataset", "interval", "error"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    header.extend(rules.iter().map(|r| format!("coef {r}")));
    let mut rows = Vec::new();
    let scale = if s.unit == "m" { 1000.0 } else { 1.0 };
    for q in &out.queries {
        for (k, e) in q.experts.iter().enumerate() {
            let mut r = vec![
                q.label.clone(),
                e.dataset.clone(),
                f(e.interval, 4),
                f(e.error * scale, 3),
            ];
            for rule in &rules {
                r.push(
                    q.method(rule)
                        .and_then(|m| m.weights.get(k))
                        .map_or("—".into(), |w| f(*w, 4)),
                );
            }
            rows.push(r);
        }
    }
    Table {
        name: format!("{}_weights", s.name),
        caption: format!(
            "{}: each expert's confidence interval (mean 1.96σ_k over Θ, standardised units), its error alone, and the coefficient each rule applies to its mean (β_k σ_k⁻² σ_*², mean over Θ; with the base's it sums to 1, so BCM's exceed 1 in sum)",
            s.name
        ),
        header,
        rows,
    }
}

fn timing_table(s: &Scenario, out: &Outcome) -> Table {
    let header = ["method", "train [ms]", "predict per query [ms]"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let rows = out
        .timings
        .iter()
        .map(|t| {
            vec![
                t.method.clone(),
                f(t.train_ms, 2),
                f(t.predict_ms_per_query, 3),
            ]
        })
        .collect();
    Table {
        name: format!("{}_timing", s.name),
        caption: format!(
            "{}: computation time on this machine (release build; training = GMM encoding + GP experts with evidence maximisation, shared by every fusion rule; TP-GMM = EM)",
            s.name
        ),
        header,
        rows,
    }
}

/// Per target: mean ± std of the end error (mm) for every method, and the YuMi check of BCM's
/// trajectories (all trials).
fn target_table(s: &Scenario, out: &Outcome) -> Table {
    let n_targets = s.tests.iter().map(|t| t.target_idx + 1).max().unwrap_or(0);
    let target_of: Vec<usize> = s.tests.iter().map(|t| t.target_idx).collect();
    let series = end_errors_mm(out, n_targets, &target_of, false);
    let lateral = end_errors_mm(out, n_targets, &target_of, true);
    let mut header = vec!["target".to_string(), "trials".into()];
    header.extend(lateral.iter().map(|(m, _)| format!("{m} x–y [mm]")));
    header.extend(series.iter().map(|(m, _)| format!("{m} 3-D [mm]")));
    header.push("BCM reachable".into());
    header.push("BCM collision-free".into());
    header.push("BCM min clearance [mm]".into());
    let mut rows = Vec::new();
    for t in 0..n_targets {
        let trials = s.tests.iter().filter(|x| x.target_idx == t).count();
        let mut r = vec![format!("{}", t + 1), trials.to_string()];
        for (_, per) in lateral.iter().chain(&series) {
            let (m, sd) = mean_std(&per[t]);
            r.push(if per[t].len() > 1 {
                format!("{} ± {}", f(m, 3), f(sd, 3))
            } else {
                f(m, 3)
            });
        }
        let feas: Vec<_> = out
            .queries
            .iter()
            .filter(|q| s.tests[q.test_idx].target_idx == t)
            .filter_map(|q| q.method("BCM").and_then(|m| m.feasibility.clone()))
            .collect();
        if feas.is_empty() {
            r.extend(["—".to_string(), "—".into(), "—".into()]);
        } else {
            r.push(format!(
                "{}/{}",
                feas.iter().filter(|x| x.reachable).count(),
                feas.len()
            ));
            r.push(format!(
                "{}/{}",
                feas.iter().filter(|x| x.collision_free).count(),
                feas.len()
            ));
            r.push(f(
                feas.iter()
                    .map(|x| x.min_clearance_m)
                    .fold(f64::INFINITY, f64::min)
                    * 1000.0,
                1,
            ));
        }
        rows.push(r);
    }
    Table {
        name: format!("{}_targets", s.name),
        caption: format!(
            "{}: error at the target per target [mm], horizontal (x–y) and 3-D (mean ± std over the trials), and the YuMi check of the fused (BCM) trajectories",
            s.name
        ),
        header,
        rows,
    }
}

/// Every trajectory's YuMi check (assembly scenarios).
fn feasibility_table(s: &Scenario, out: &Outcome) -> Table {
    let header = [
        "query",
        "method",
        "reachable",
        "collision-free",
        "unreachable waypoints",
        "max IK residual [mm]",
        "min clearance [mm]",
        "closest pair",
        "max joint step [deg]",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let mut rows = Vec::new();
    for q in &out.queries {
        for m in &q.methods {
            if let Some(x) = &m.feasibility {
                rows.push(vec![
                    q.label.clone(),
                    m.method.clone(),
                    x.reachable.to_string(),
                    x.collision_free.to_string(),
                    x.n_unreachable.to_string(),
                    f(x.max_position_err_m * 1000.0, 3),
                    f(x.min_clearance_m * 1000.0, 1),
                    x.closest_pair.clone(),
                    f(x.max_joint_step_rad.to_degrees(), 2),
                ]);
            }
        }
    }
    Table {
        name: format!("{}_yumi", s.name),
        caption: format!(
            "{}: YuMi reachability and collision check of every trajectory",
            s.name
        ),
        header,
        rows,
    }
}

/// Spearman rank correlation of two samples (average ranks for ties); NaN for fewer than 2.
pub fn spearman(x: &[f64], y: &[f64]) -> f64 {
    fn ranks(v: &[f64]) -> Vec<f64> {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
        let mut r = vec![0.0; v.len()];
        let mut i = 0;
        while i < idx.len() {
            let mut j = i;
            while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
                j += 1;
            }
            for &k in &idx[i..=j] {
                r[k] = (i + j) as f64 / 2.0;
            }
            i = j + 1;
        }
        r
    }
    if x.len() < 2 || x.len() != y.len() {
        return f64::NAN;
    }
    let (rx, ry) = (ranks(x), ranks(y));
    let (mx, my) = (mean_std(&rx).0, mean_std(&ry).0);
    let cov: f64 = rx.iter().zip(&ry).map(|(a, b)| (a - mx) * (b - my)).sum();
    let vx: f64 = rx.iter().map(|a| (a - mx).powi(2)).sum();
    let vy: f64 = ry.iter().map(|b| (b - my).powi(2)).sum();
    if vx == 0.0 || vy == 0.0 {
        f64::NAN
    } else {
        cov / (vx * vy).sqrt()
    }
}

/// Per query: how the experts' intervals relate to their weights and their errors (the paper's
/// Figs. 6–7 claims), and where BCM ranks among the single experts.
fn correlation_table(s: &Scenario, out: &Outcome) -> Table {
    let header = [
        "query",
        "ρ(interval, error)",
        "ρ(information share, error)",
        "BCM error",
        "best expert (error)",
        "experts better than BCM",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let rows = out
        .queries
        .iter()
        .map(|q| {
            let iv: Vec<f64> = q.experts.iter().map(|e| e.interval).collect();
            let share: Vec<f64> = q.experts.iter().map(|e| e.information_share).collect();
            let er: Vec<f64> = q.experts.iter().map(|e| e.error).collect();
            let bcm = q.method("BCM").map_or(f64::NAN, |m| m.error);
            let best = q.experts.iter().min_by(|a, b| a.error.total_cmp(&b.error));
            vec![
                q.label.clone(),
                f(spearman(&iv, &er), 2),
                f(spearman(&share, &er), 2),
                f(bcm, 3),
                best.map_or("—".into(), |b| {
                    format!("{} ({})", b.dataset, f(b.error, 3))
                }),
                format!("{}/{}", er.iter().filter(|e| **e < bcm).count(), er.len()),
            ]
        })
        .collect();
    Table {
        name: format!("{}_correlations", s.name),
        caption: format!(
            "{}: Spearman rank correlation over the experts of the expert's own error with its confidence interval (paper: error ∝ interval → +1) and with its share of the information over the prior (an informed expert errs less → −1). The normalised weight is not shown: it is a monotone function of the interval, so ρ(interval, weight) = −1 by construction",
            s.name
        ),
        header,
        rows,
    }
}

/// The experts' fitted GP hyperparameters.
fn expert_table(s: &Scenario, out: &Outcome) -> Table {
    let header = [
        "dataset",
        "length scales",
        "σ_f²",
        "σ_ω²",
        "log marginal likelihood",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let rows = out
        .expert_fits
        .iter()
        .map(|e| {
            let ls: Vec<String> = e.length_scales.iter().map(|l| format!("{l:.3}")).collect();
            vec![
                e.dataset.clone(),
                ls.join(" "),
                f(e.signal_variance, 3),
                format!("{:.2e}", e.noise_variance),
                f(e.log_marginal_likelihood, 2),
            ]
        })
        .collect();
    Table {
        name: format!("{}_experts", s.name),
        caption: format!(
            "{}: GP hyperparameters of every expert (task-parameter units; Θ standardised)",
            s.name
        ),
        header,
        rows,
    }
}

/// All tables of one scenario run.
pub fn tables_for(s: &Scenario, out: &Outcome) -> Vec<Table> {
    let mut v = vec![
        error_table(s, out),
        correlation_table(s, out),
        weight_table(s, out),
        timing_table(s, out),
        expert_table(s, out),
    ];
    if s.workcell.is_some() {
        v.push(target_table(s, out));
        v.push(feasibility_table(s, out));
    }
    v
}

/// Writes `<dir>/<name>.csv` and `<dir>/<name>.md` for every table.
///
/// # Errors
/// [`BenchError::Io`] when a file cannot be written.
pub fn write_all(dir: &Path, tables: &[Table]) -> Result<(), BenchError> {
    for t in tables {
        for (ext, body) in [("csv", t.to_csv()), ("md", t.to_markdown())] {
            let path = dir.join(format!("{}.{ext}", t.name));
            std::fs::write(&path, body).map_err(|source| BenchError::Io {
                path: path.display().to_string(),
                source,
            })?;
        }
    }
    Ok(())
}

/// Name of the TP-GMM row (re-exported for the summary).
pub const BASELINE: &str = TPGMM;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spearman_of_monotone_samples_is_plus_or_minus_one() {
        let x = [1.0, 2.0, 3.0, 4.0];
        assert!((spearman(&x, &[10.0, 20.0, 25.0, 99.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&x, &[4.0, 3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
        assert!(spearman(&x, &[1.0, 1.0, 1.0, 1.0]).is_nan());
    }

    #[test]
    fn markdown_and_csv_have_one_line_per_row() {
        let t = Table {
            name: "t".into(),
            caption: "c".into(),
            header: vec!["a".into(), "b,c".into()],
            rows: vec![vec!["1".into(), "2".into()]],
        };
        assert_eq!(t.to_csv(), "a,\"b,c\"\n1,2\n");
        assert_eq!(
            t.to_markdown(),
            "**c**\n\n| a | b,c |\n|---|---|\n| 1 | 2 |\n"
        );
    }
}
