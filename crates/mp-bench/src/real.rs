//! Real human demonstrations in the accuracy harness (issue 20): the 12 LASA handwriting shapes
//! converted under `assets/lasa/`, scored by leave-one-demonstration-out with the start point as
//! the task, under two protocols: time normalised to `[0, 1]`, and the demonstrations' own time
//! stamps (their durations differ by up to 30 %, so the prediction's timing is part of the
//! answer). Every method is scored by [`mpfuse::evaluate`] (the same code as `mpfuse evaluate`):
//! the framework's configurations (BCM), TP-GMM with start and goal frames, contextual ProMP,
//! and the two sanity baselines (the average demonstration, and the average shifted by the start
//! offset fading to zero). What it leaves out: the other 14 LASA shapes, held out for an
//! independent check, and any per-shape tuning — every method runs with one setting on all.

use std::path::{Path, PathBuf};

use mpfuse::evaluate::{self, EvalData, EvaluateOptions, Evaluation, TpGmmMode};
use mpfuse::framework::{FusionRule, LibraryParams};
use mpfuse::io::Manifest;
use serde::{Deserialize, Serialize};

use crate::BenchError;

/// The shapes issue 20 names (the only LASA shapes the project may use).
pub const LASA_SHAPES: [&str; 12] = [
    "BendedLine",
    "DoubleBendedLine",
    "heee",
    "JShape_2",
    "Leaf_1",
    "Leaf_2",
    "Line",
    "Saeghe",
    "Sharpc",
    "Sine",
    "Snake",
    "Spoon",
];

/// The reduced set of the CI accuracy test (three shapes of different character: a smooth
/// bend, a multi-turn curve, an almost straight line).
pub const LASA_REDUCED: [&str; 3] = ["BendedLine", "Snake", "Line"];

/// `K` of every method on LASA (issue 20's protocol).
pub const LASA_K: usize = 8;

/// The time axis of a protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Protocol {
    /// Every demonstration's time mapped to `[0, 1]`.
    NormalisedTime,
    /// The demonstrations' own time stamps (seconds).
    OwnTime,
}

impl Protocol {
    /// Both protocols.
    pub const ALL: [Protocol; 2] = [Protocol::NormalisedTime, Protocol::OwnTime];

    /// Short identifier (`normalised`, `own-time`).
    pub fn id(self) -> &'static str {
        match self {
            Protocol::NormalisedTime => "normalised",
            Protocol::OwnTime => "own-time",
        }
    }
}

/// The default configuration's row.
pub const DEFAULT: &str = "default";
/// The paper preset's row.
pub const PAPER: &str = "paper preset";

/// The framework configurations scored on real data: the default, the paper preset and the
/// default as it was before the library trend.
pub fn configurations(k: usize) -> Vec<(String, LibraryParams)> {
    let mut before = LibraryParams::new(k);
    before.trend = mpfuse::framework::Trend::None;
    before.mean = mpfuse::framework::MeanFunction::Linear;
    before.time_axis = mpfuse::framework::TimeAxis::Given;
    before.path_residual = 0;
    before.task_blend = false;
    before.time_partition = mpfuse::framework::TimePartition::PerDemo;
    before.encoding = mpfuse::framework::CovarianceEncoding::MatrixLog;
    vec![
        (DEFAULT.into(), LibraryParams::new(k)),
        (PAPER.into(), LibraryParams::paper(k)),
        (BEFORE_TREND.into(), before),
    ]
}

/// The row of the default as it was before issue 20's library trend.
pub const BEFORE_TREND: &str = "default before issue 20";

/// Mean errors of one method over the folds of one shape (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeanErrors {
    /// Mean RMS over time.
    pub rms: f64,
    /// Mean path error (symmetric mean closest-point distance).
    pub path: f64,
    /// Mean end-point error.
    pub end: f64,
    /// Folds scored.
    pub n: usize,
    /// Folds that failed.
    pub n_failed: usize,
}

/// Every method on one shape under one protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShapeReport {
    /// The shape.
    pub shape: String,
    /// The protocol.
    pub protocol: Protocol,
    /// `(method, errors)` in report order.
    pub methods: Vec<(String, MeanErrors)>,
}

impl ShapeReport {
    /// The errors of `method`.
    pub fn method(&self, method: &str) -> Option<&MeanErrors> {
        self.methods.iter().find(|m| m.0 == method).map(|m| &m.1)
    }
}

/// The folder of the converted LASA shapes (`assets/lasa/` of the workspace).
pub fn lasa_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/lasa")
}

fn err(shape: &str, e: impl std::fmt::Display) -> BenchError {
    BenchError::Method {
        method: "evaluate".into(),
        scenario: format!("lasa/{shape}"),
        message: e.to_string(),
    }
}

fn means(ev: &Evaluation, method: &str) -> Option<MeanErrors> {
    let s = ev.method(method)?;
    Some(MeanErrors {
        rms: s.rms.as_ref()?.mean,
        path: s.path.as_ref()?.mean,
        end: s.end.as_ref()?.mean,
        n: s.n,
        n_failed: s.n_failed,
    })
}

/// Loads one shape's manifest for `protocol`.
///
/// # Errors
/// [`BenchError::Method`] when the manifest or its demonstrations cannot be read.
pub fn load_shape(dir: &Path, shape: &str, protocol: Protocol) -> Result<EvalData, BenchError> {
    let manifest =
        Manifest::load(dir.join(shape).join("library.toml")).map_err(|e| err(shape, e))?;
    let data = EvalData::from_manifest(&manifest).map_err(|e| err(shape, e))?;
    match protocol {
        Protocol::NormalisedTime => data.with_normalised_time().map_err(|e| err(shape, e)),
        Protocol::OwnTime => Ok(data),
    }
}

/// Every method on one shape: each configuration of `configs` fused by BCM, then (with the
/// first configuration's run) TP-GMM, contextual ProMP and the two baselines.
///
/// # Errors
/// [`BenchError::Method`] when the data cannot be read, the evaluation cannot run, or a method
/// fails on a fold (a failure is a finding, not a number to average away).
pub fn eval_shape(
    dir: &Path,
    shape: &str,
    protocol: Protocol,
    configs: &[(String, LibraryParams)],
    seed: u64,
) -> Result<ShapeReport, BenchError> {
    let data = load_shape(dir, shape, protocol)?;
    let mut methods = Vec::new();
    for (i, (name, params)) in configs.iter().enumerate() {
        let mut opts = EvaluateOptions::new(params.clone());
        opts.rules = Some(vec![FusionRule::Bcm]);
        opts.experts = false;
        opts.seed = seed;
        let first = i == 0;
        opts.tpgmm = if first { TpGmmMode::On } else { TpGmmMode::Off };
        opts.baselines = first;
        opts.promp = first;
        let ev = evaluate::evaluate(&data, &opts, None).map_err(|e| err(shape, e))?;
        let mut push = |label: &str, method: &str| -> Result<(), BenchError> {
            let m = means(&ev, method)
                .ok_or_else(|| err(shape, format!("{method}: nothing scored")))?;
            if m.n_failed > 0 {
                let why = ev
                    .method(method)
                    .and_then(|s| s.first_failure.clone())
                    .unwrap_or_default();
                return Err(err(
                    shape,
                    format!("{label}: {} fold(s) failed: {why}", m.n_failed),
                ));
            }
            methods.push((label.to_string(), m));
            Ok(())
        };
        push(name, "bcm")?;
        if first {
            push("TP-GMM (start + goal frames)", evaluate::TPGMM)?;
            push("contextual ProMP", evaluate::PROMP)?;
            push("average demonstration", evaluate::AVERAGE)?;
            push("average + start offset", evaluate::AVERAGE_OFFSET)?;
        }
    }
    Ok(ShapeReport {
        shape: shape.into(),
        protocol,
        methods,
    })
}

/// Every shape of `shapes` under every protocol, with [`configurations`] at `k`.
///
/// # Errors
/// As [`eval_shape`].
pub fn run(
    dir: &Path,
    shapes: &[&str],
    k: usize,
    seed: u64,
) -> Result<Vec<ShapeReport>, BenchError> {
    let configs = configurations(k);
    let mut out = Vec::new();
    for protocol in Protocol::ALL {
        for shape in shapes {
            out.push(eval_shape(dir, shape, protocol, &configs, seed)?);
        }
    }
    Ok(out)
}

/// The mean over the shapes of `reports` with `protocol` of each method's mean errors (every
/// shape has the same number of folds, so this is also the mean over all folds).
pub fn overall(reports: &[ShapeReport], protocol: Protocol) -> Vec<(String, MeanErrors)> {
    let of: Vec<&ShapeReport> = reports.iter().filter(|r| r.protocol == protocol).collect();
    let Some(first) = of.first() else {
        return Vec::new();
    };
    first
        .methods
        .iter()
        .map(|(name, _)| {
            let v: Vec<&MeanErrors> = of.iter().filter_map(|r| r.method(name)).collect();
            let n = v.len() as f64;
            (
                name.clone(),
                MeanErrors {
                    rms: v.iter().map(|m| m.rms).sum::<f64>() / n,
                    path: v.iter().map(|m| m.path).sum::<f64>() / n,
                    end: v.iter().map(|m| m.end).sum::<f64>() / n,
                    n: v.iter().map(|m| m.n).sum(),
                    n_failed: v.iter().map(|m| m.n_failed).sum(),
                },
            )
        })
        .collect()
}

/// The targets on real data, per protocol: the default's mean RMS and mean path error
/// below every other method's (TP-GMM, contextual ProMP, both baselines; the paper preset is
/// reported, not a target), its mean end error below TP-GMM's; and how many shapes it wins.
pub fn checks(reports: &[ShapeReport]) -> Vec<crate::accuracy::Check> {
    let mut out = Vec::new();
    for protocol in Protocol::ALL {
        let all = overall(reports, protocol);
        let Some(def) = all.iter().find(|m| m.0 == DEFAULT).map(|m| m.1) else {
            continue;
        };
        let scenario = format!("lasa/{}", protocol.id());
        for (name, m) in all
            .iter()
            .filter(|m| ![DEFAULT, PAPER, BEFORE_TREND].contains(&m.0.as_str()))
        {
            let wins = reports
                .iter()
                .filter(|r| r.protocol == protocol)
                .filter(|r| match (r.method(DEFAULT), r.method(name)) {
                    (Some(d), Some(o)) => d.rms < o.rms,
                    _ => false,
                })
                .count();
            let n_shapes = reports.iter().filter(|r| r.protocol == protocol).count();
            out.push(crate::accuracy::Check {
                scenario: scenario.clone(),
                target: format!("mean RMS better than {name}"),
                measured: format!(
                    "{:.3} vs {:.3} mm (default better on {wins} of {n_shapes} shapes)",
                    def.rms, m.rms
                ),
                pass: Some(def.rms < m.rms),
            });
            out.push(crate::accuracy::Check {
                scenario: scenario.clone(),
                target: format!("mean path error better than {name}"),
                measured: format!("{:.3} vs {:.3} mm", def.path, m.path),
                pass: Some(def.path < m.path),
            });
            if name.starts_with("TP-GMM") {
                out.push(crate::accuracy::Check {
                    scenario: scenario.clone(),
                    target: format!("mean end error better than {name}"),
                    measured: format!("{:.3} vs {:.3} mm", def.end, m.end),
                    pass: Some(def.end < m.end),
                });
            }
        }
    }
    out
}

/// One table per protocol: every shape's mean RMS / path / end per method, then the overall row.
pub fn tables(reports: &[ShapeReport]) -> Vec<crate::table::Table> {
    let mut v = Vec::new();
    for protocol in Protocol::ALL {
        let of: Vec<&ShapeReport> = reports.iter().filter(|r| r.protocol == protocol).collect();
        let Some(first) = of.first() else { continue };
        let names: Vec<String> = first.methods.iter().map(|m| m.0.clone()).collect();
        let mut header = vec!["shape".to_string()];
        header.extend(names.iter().map(|n| format!("{n} RMS / path / end")));
        let cell = |m: Option<&MeanErrors>| match m {
            Some(m) => format!("{:.2} / {:.2} / {:.2}", m.rms, m.path, m.end),
            None => "-".into(),
        };
        let mut rows: Vec<Vec<String>> = of
            .iter()
            .map(|r| {
                let mut row = vec![r.shape.clone()];
                row.extend(names.iter().map(|n| cell(r.method(n))));
                row
            })
            .collect();
        let all = overall(reports, protocol);
        let mut row = vec![format!("**mean of {} shapes**", of.len())];
        row.extend(
            names
                .iter()
                .map(|n| cell(all.iter().find(|m| &m.0 == n).map(|m| &m.1))),
        );
        rows.push(row);
        v.push(crate::table::Table {
            name: format!("lasa_{}", protocol.id().replace('-', "_")),
            caption: format!(
                "LASA handwriting, leave one demonstration out, start as the task, K = {LASA_K}, {}: mean RMS / path / end error (mm)",
                match protocol {
                    Protocol::NormalisedTime => "time normalised to [0, 1]",
                    Protocol::OwnTime => "own time stamps",
                }
            ),
            header,
            rows,
        });
    }
    v
}
