//! `reproduce <sec51|fig7|rivets|nutplates|all> [--out DIR] [--seed N] [--quick] [--no-yumi]`:
//! re-runs the paper's section 5 experiments on the embedded default configuration and writes
//! SVG figures, CSV/Markdown tables and `outcome.json` to `DIR/<scenario>/` (default
//! `target/reproduce`). Prints a summary to stdout; a progress bar on stderr when it is a terminal.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use mp_bench::reproduce::{self, Options, ScenarioName};

const USAGE: &str = "usage: reproduce <sec51|fig7|rivets|nutplates|all> [--out DIR] [--seed N] [--quick] [--no-yumi] [--per-expert] [--ls-bounds LO,HI] [--commit SHA]";

fn main() {
    if let Err(e) = real_main() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn real_main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut out = PathBuf::from("target/reproduce");
    let mut opts = Options::default();
    let mut which: Vec<ScenarioName> = Vec::new();
    let mut commit = String::from("unknown");
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = PathBuf::from(it.next().ok_or("--out needs a directory")?),
            "--seed" => {
                let v = it.next().ok_or("--seed needs a number")?;
                opts.seed = Some(v.parse().map_err(|_| format!("bad seed {v}"))?);
            }
            "--quick" => opts.quick = true,
            "--commit" => commit = it.next().ok_or("--commit needs a value")?.clone(),
            "--no-yumi" => opts.run.check_yumi = false,
            "--per-expert" => opts.run.hyper_mode = Some(mpfuse::framework::HyperMode::PerExpert),
            "--ls-bounds" => {
                let v = it.next().ok_or("--ls-bounds needs LO,HI")?;
                let (lo, hi) = v.split_once(',').ok_or("--ls-bounds needs LO,HI")?;
                let p = |x: &str| x.parse::<f64>().map_err(|_| format!("bad bound {x}"));
                opts.run.length_scale_bounds = Some((p(lo)?, p(hi)?));
            }
            "-h" | "--help" => {
                println!("{USAGE}");
                return Ok(());
            }
            "all" => which.extend(ScenarioName::ALL),
            other => which.push(
                ScenarioName::parse(other)
                    .ok_or_else(|| format!("unknown scenario `{other}`\n{USAGE}"))?,
            ),
        }
    }
    if which.is_empty() {
        which.push(ScenarioName::Sec51);
    }
    let total: u64 = which.iter().map(|n| reproduce::n_steps(*n, &opts)).sum();
    let bar = if std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    if let Ok(style) =
        ProgressStyle::with_template("{spinner} {msg:<10} [{bar:30}] {pos}/{len} {elapsed}")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    let t0 = Instant::now();
    let mut summaries = Vec::new();
    let mut runs = Vec::new();
    for name in which {
        bar.set_message(name.id());
        let dir = out.join(name.id());
        let run = reproduce::run_and_write(name, &opts, &dir, &mut |_| bar.inc(1))
            .map_err(|e| e.to_string())?;
        summaries.push((
            reproduce::summary(&run),
            dir,
            run.figures.len(),
            run.tables.len(),
        ));
        runs.push(run);
    }
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    let command = format!(
        "reproduce {}",
        args.iter()
            .filter(|a| *a != "--commit" && **a != commit)
            .cloned()
            .collect::<Vec<_>>()
            .join(" ")
    );
    let md = reproduce::results_markdown(&runs, &command, &commit, wall);
    let md_path = out.join("results.md");
    std::fs::write(&md_path, md).map_err(|e| format!("writing {}: {e}", md_path.display()))?;
    for (s, dir, n_fig, n_tab) in &summaries {
        println!(
            "{s}-> {} ({n_fig} figures, {n_tab} tables)\n",
            dir.display()
        );
    }
    println!(
        "total wall time {wall:.2} s (generation, training, prediction, YuMi checks, figures); tables in {}",
        md_path.display()
    );
    Ok(())
}
