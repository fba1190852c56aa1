//! `mpfuse suggest`: where one more demonstration would help the library most.

use std::process::ExitCode;

use mpfuse::framework::{SuggestOptions, TaskBox};
use mpfuse::models::LibraryModel;
use serde_json::json;

use crate::cli::SuggestArgs;
use crate::out::{CliError, CliResult, print_json};

pub fn suggest(a: &SuggestArgs, json: bool) -> CliResult<ExitCode> {
    let model: LibraryModel = mpfuse::io::load_model(&a.model)?;
    let lib = &model.library;
    let mut opts = SuggestOptions::new(a.n);
    opts.n_candidates = a.candidates;
    opts.seed = a.seed;
    if let Some(w) = &a.within {
        if w.0.len() != model.meta.task_dim {
            return Err(CliError::Usage(format!(
                "--within has {} intervals, but {} was trained on task vectors of {}",
                w.0.len(),
                a.model.display(),
                model.meta.task_dim
            )));
        }
        opts.within = Some(TaskBox {
            lo: w.0.iter().map(|p| p.0).collect(),
            hi: w.0.iter().map(|p| p.1).collect(),
        });
    }
    let range = opts.within.clone().unwrap_or_else(|| lib.task_range());
    let list = lib.suggest(&opts)?;
    let name_of = |k: usize| model.meta.datasets.get(k).map_or("?", String::as_str);
    if json {
        let items: Vec<serde_json::Value> = list
            .iter()
            .enumerate()
            .map(|(i, s)| {
                json!({
                    "rank": i + 1,
                    "task": s.task,
                    "score": s.score,
                    "best_local_reduction": s.best_local_reduction,
                    "nearest_dataset": s.nearest.as_ref().map(|n| name_of(n.dataset)),
                    "nearest_distance_task_units": s.nearest.as_ref().map(|n| n.distance_raw),
                })
            })
            .collect();
        print_json(&json!({
            "within": { "lo": range.lo, "hi": range.hi },
            "task_names": model.meta.task_names,
            "score": "mean fused variance / prior variance (basis term included) over the informative Θ entries (BCM): 0 = certain, 1 = knows no more than the prior",
            "suggestions": items,
        }));
    } else {
        outln!(
            "most uncertain task vectors in [{}] (score: fused / prior variance of Θ, BCM; 0 = certain, 1 = knows no more than the prior):",
            range
                .lo
                .iter()
                .zip(&range.hi)
                .map(|(l, h)| format!("{l:.3}:{h:.3}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        for (i, s) in list.iter().enumerate() {
            outln!(
                "  {}. task {}  score {:.3}  best local reduction {:.3}  nearest `{}` at {:.3}",
                i + 1,
                s.task
                    .iter()
                    .map(|v| format!("{v:.4}"))
                    .collect::<Vec<_>>()
                    .join(","),
                s.score,
                s.best_local_reduction,
                s.nearest.as_ref().map_or("?", |n| name_of(n.dataset)),
                s.nearest.as_ref().map_or(f64::NAN, |n| n.distance_raw)
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
