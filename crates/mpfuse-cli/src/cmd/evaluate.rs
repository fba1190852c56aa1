//! `mpfuse evaluate`: cross-validation of a library on its own demonstrations.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use mpfuse::evaluate::{EvalData, EvaluateOptions, Evaluation, Folds, MethodSummary, TpGmmMode};
use mpfuse::io::Manifest;

use super::{communication, library_params, rule_of};
use crate::cli::{EvaluateArgs, FoldsArg, PresetArg};
use crate::out::{CliError, CliResult, print_json, write_output};

fn preset_name(p: PresetArg) -> &'static str {
    match p {
        PresetArg::Default => "default",
        PresetArg::Paper => "paper",
    }
}

pub fn evaluate(a: &EvaluateArgs, json: bool) -> CliResult<ExitCode> {
    let manifest = Manifest::load(&a.manifest)?;
    let mut data = EvalData::from_manifest(&manifest)?;
    if a.normalise_time {
        data = data.with_normalised_time()?;
    }
    let n_demos = data.n_demos();
    let mut params = library_params(&a.model);
    // A communication expert (as `mpfuse train --grbcm`) when there are demonstrations to spare,
    // so that GRBCM is scored too.
    if n_demos >= 4 {
        params.communication = Some(communication(n_demos, a.seed));
    }
    let mut opts = EvaluateOptions::new(params);
    opts.folds = match a.folds {
        FoldsArg::Demo => Folds::Demo,
        FoldsArg::Dataset => Folds::Dataset,
    };
    opts.rules = a
        .fusion
        .as_ref()
        .map(|v| v.iter().map(|f| rule_of(*f)).collect());
    opts.experts = !a.no_experts;
    opts.baselines = !a.no_baselines;
    if a.no_tpgmm {
        opts.tpgmm = TpGmmMode::Off;
    }
    opts.seed = a.seed;
    opts.threads = a.threads;
    let bar = (!json && std::io::stderr().is_terminal()).then(|| {
        let n_folds = match a.folds {
            FoldsArg::Demo => n_demos,
            FoldsArg::Dataset => data.dataset_names().len(),
        };
        let pb = indicatif::ProgressBar::new(n_folds as u64);
        if let Ok(style) =
            indicatif::ProgressStyle::with_template("{msg} [{bar:20}] {pos}/{len} folds")
        {
            pb.set_style(style.progress_chars("=> "));
        }
        pb.set_message(format!("evaluating {}", a.manifest.display()));
        pb
    });
    let report = |done: usize, total: usize| {
        if let Some(pb) = &bar {
            pb.set_length(total as u64);
            pb.set_position(done as u64);
        }
    };
    let ev = mpfuse::evaluate::evaluate(&data, &opts, Some(&report));
    if let Some(pb) = &bar {
        pb.finish_and_clear();
    }
    let ev = ev?;
    if let Some(path) = &a.csv {
        write_output(Some(path), &ev.to_csv()?)?;
    }
    if let Some(path) = &a.plot {
        plot(&ev, path)?;
    }
    if json {
        let mut doc = serde_json::to_value(&ev).unwrap_or_default();
        if let Some(m) = doc.as_object_mut() {
            m.insert("manifest".into(), a.manifest.display().to_string().into());
            m.insert("preset".into(), preset_name(a.model.preset).into());
        }
        print_json(&doc);
    } else {
        print_table(&ev, a, n_demos);
    }
    Ok(ExitCode::SUCCESS)
}

/// Decimals that show about 3 significant digits of the typical error.
fn decimals(ev: &Evaluation) -> usize {
    let typical = ev
        .summary
        .iter()
        .filter_map(|s| s.rms.as_ref().map(|r| r.median))
        .fold(0.0_f64, f64::max);
    if typical > 0.0 && typical.is_finite() {
        (2.0 - typical.log10().floor()).clamp(0.0, 8.0) as usize
    } else {
        3
    }
}

fn print_table(ev: &Evaluation, a: &EvaluateArgs, n_demos: usize) {
    let kind = match ev.folds_kind {
        Folds::Demo => "leave-one-demonstration-out",
        Folds::Dataset => "leave-one-dataset-out",
    };
    let k = match ev.n_components {
        Some(k) => k.to_string(),
        None => {
            let mut ks: Vec<usize> = ev.folds.iter().filter_map(|f| f.n_components).collect();
            ks.sort_unstable();
            ks.dedup();
            format!(
                "auto (chosen per fold: {})",
                ks.iter()
                    .map(|k| k.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    };
    outln!(
        "{kind} on {}: {} folds, {} datasets, {n_demos} demonstrations, K = {k}, preset {}, seed {}",
        ev.name
            .as_deref()
            .map_or_else(|| a.manifest.display().to_string(), |n| format!("`{n}`")),
        ev.folds.len(),
        ev.datasets.len(),
        preset_name(a.model.preset),
        ev.seed,
    );
    outln!(
        "errors in the units of the demonstrations' columns {}: RMS over each held-out demonstration's time stamps{}, the distance at its last one, and the path error (mean closest-point distance, both ways)",
        ev.columns.join(", "),
        if a.normalise_time {
            " (normalised to [0, 1])"
        } else {
            ""
        }
    );
    let d = decimals(ev);
    let w = (d + 4).max(6);
    let name_w = ev.methods.iter().map(String::len).max().unwrap_or(6).max(6);
    let stat_head = |label: &str| {
        format!(
            "{label:>w$} {:>w$} {:>w$} {:>w$}",
            "mean",
            "p95",
            "worst",
            w = w
        )
    };
    outln!(
        "{:<name_w$} {:>3} {:>4} {:>4} | {} | {} | {}",
        "method",
        "n",
        "fail",
        "skip",
        stat_head("RMS med"),
        stat_head("end med"),
        stat_head("path med"),
    );
    let cells = |s: &Option<mpfuse::evaluate::Stats>| match s {
        Some(s) => format!(
            "{:>w$.d$} {:>w$.d$} {:>w$.d$} {:>w$.d$}",
            s.median,
            s.mean,
            s.p95,
            s.worst,
            w = w,
            d = d
        ),
        None => format!("{:>w$} {:>w$} {:>w$} {:>w$}", "-", "-", "-", "-", w = w),
    };
    for s in &ev.summary {
        outln!(
            "{:<name_w$} {:>3} {:>4} {:>4} | {} | {} | {}",
            s.method,
            s.n,
            s.n_failed,
            s.n_skipped,
            cells(&s.rms),
            cells(&s.end),
            cells(&s.path)
        );
    }
    // The tool orientation, for the methods that predict it (a library that learned it).
    if ev.summary.iter().any(|s| s.angle_rms_deg.is_some()) {
        outln!(
            "tool orientation, degrees (rotation angle to the held-out demonstration's; the framework's rules and experts; the baselines are position-only):"
        );
        let cells = |s: &Option<mpfuse::evaluate::Stats>| match s {
            Some(s) => format!(
                "{:>8.3} {:>8.3} {:>8.3} {:>8.3}",
                s.median, s.mean, s.p95, s.worst
            ),
            None => format!("{:>8} {:>8} {:>8} {:>8}", "-", "-", "-", "-"),
        };
        outln!(
            "{:<name_w$} {:>3} | {:>8} {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8} {:>8}",
            "method",
            "n",
            "ang. med",
            "mean",
            "p95",
            "worst",
            "end med",
            "mean",
            "p95",
            "worst"
        );
        for s in ev.summary.iter().filter(|s| s.angle_rms_deg.is_some()) {
            outln!(
                "{:<name_w$} {:>3} | {} | {}",
                s.method,
                s.angle_rms_deg.as_ref().map_or(0, |_| s.n),
                cells(&s.angle_rms_deg),
                cells(&s.angle_end_deg)
            );
        }
    }
    // The verdict: which method is best on each mean (single experts aside, they are not
    // alternatives to the library).
    let best = |f: &dyn Fn(&MethodSummary) -> Option<f64>| {
        ev.summary
            .iter()
            .filter(|s| !s.method.starts_with("expert:"))
            .filter_map(|s| f(s).map(|v| (v, s.method.as_str())))
            .min_by(|a, b| a.0.total_cmp(&b.0))
    };
    let mean = |s: &Option<mpfuse::evaluate::Stats>| s.as_ref().map(|s| s.mean);
    if let (Some(r), Some(e), Some(p)) = (
        best(&|s| mean(&s.rms)),
        best(&|s| mean(&s.end)),
        best(&|s| mean(&s.path)),
    ) {
        outln!(
            "verdict (lowest mean): RMS {} ({:.d$}), end {} ({:.d$}), path {} ({:.d$})",
            r.1,
            r.0,
            e.1,
            e.0,
            p.1,
            p.0
        );
    }
    if let Some(r) = ev.summary.first().and_then(|s| s.rms.as_ref()) {
        let (_, ds, demo) = &r.worst_at;
        outln!(
            "worst {} RMS: dataset `{ds}`, demo {} ({:.d$})",
            ev.summary[0].method,
            demo + 1,
            r.worst
        );
    }
    for s in &ev.summary {
        notes_of(s);
    }
    for n in &ev.notes {
        outln!("note: {n}");
    }
}

/// Failures and fallbacks of one method, below the table.
fn notes_of(s: &MethodSummary) {
    if let Some(m) = &s.first_failure {
        outln!("note: {}: {} failed, first: {m}", s.method, s.n_failed);
    }
    if s.n_fallback > 0 {
        outln!(
            "note: {}: the fusion fell back to its fallback rule for {} Θ entries in all",
            s.method,
            s.n_fallback
        );
    }
}

/// `path` with `suffix` before its extension (`out.svg` → `out-end.svg`).
fn sibling(path: &Path, suffix: &str) -> PathBuf {
    let stem = path
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let ext = path
        .extension()
        .map_or_else(|| "svg".to_string(), |e| e.to_string_lossy().into_owned());
    path.with_file_name(format!("{stem}{suffix}.{ext}"))
}

/// `evaluate --plot`: the errors per held-out demonstration (RMS and end point; methods scored
/// on every held-out demonstration) and the Fig. 6 view of BCM's committee over all folds.
fn plot(ev: &Evaluation, path: &Path) -> CliResult<()> {
    use mpfuse::evaluate::Outcome;
    use mpfuse::plot::{CoefficientPoint, MethodErrors};
    let held: Vec<_> = ev.held_out().map(|(_, h)| h).collect();
    let items: Vec<String> = held
        .iter()
        .map(|h| format!("{} #{}", h.dataset, h.demo + 1))
        .collect();
    let unit = ev.columns.join(", ");
    let mut omitted = Vec::new();
    let errors = |end: bool, omitted: &mut Vec<String>| -> Vec<MethodErrors> {
        ev.methods
            .iter()
            .filter_map(|m| {
                let v: Option<Vec<f64>> = held
                    .iter()
                    .map(|h| match h.outcome(m) {
                        Some(Outcome::Ok { rms, end: e, .. }) => Some(if end { *e } else { *rms }),
                        _ => None,
                    })
                    .collect();
                if v.is_none() && !end {
                    omitted.push(m.clone());
                }
                v.map(|v| MethodErrors::new(m.clone(), v))
            })
            .collect()
    };
    let rms = errors(false, &mut omitted);
    let end = errors(true, &mut Vec::new());
    if !omitted.is_empty() {
        eprintln!(
            "note: not drawn (no score on every held-out demonstration): {}",
            omitted.join(", ")
        );
    }
    if rms.is_empty() {
        return Err(CliError::Usage(
            "--plot: no method was scored on every held-out demonstration".into(),
        ));
    }
    let end_path = sibling(path, "-end");
    mpfuse::plot::errors_svg(path, &items, &rms, &format!("RMS over time, {unit}"))
        .map_err(CliError::Output)?;
    mpfuse::plot::errors_svg(&end_path, &items, &end, &format!("end point, {unit}"))
        .map_err(CliError::Output)?;
    let points: Vec<CoefficientPoint> = held
        .iter()
        .flat_map(|h| h.scores.iter().filter(|s| s.method == "bcm"))
        .flat_map(|s| s.committee.iter())
        .filter(|c| c.coefficient.is_finite() && c.interval_95.is_finite())
        .map(|c| CoefficientPoint::new(c.expert.clone(), c.interval_95, c.coefficient))
        .collect();
    let mut written = vec![path.display().to_string(), end_path.display().to_string()];
    if !points.is_empty() {
        let fig6 = sibling(path, "-fig6");
        mpfuse::plot::coefficients_svg(&fig6, &points).map_err(CliError::Output)?;
        written.push(fig6.display().to_string());
    }
    eprintln!("wrote {}", written.join(", "));
    Ok(())
}
