//! Project automation for mpfuse, run as `cargo xtask <task>` (matklad's cargo-xtask pattern).
//!
//! Tasks:
//! - `reproduce-fig7` — the paper's section 5.1 experiment (Figs. 3–7) on the embedded default
//!   configuration; `reproduce-rivets`, `reproduce-nutplates`, `reproduce-all` for the others.
//!   Builds `mp-bench` in release mode and writes to `target/reproduce/` (or `--out DIR`);
//!   `reproduce-all` then also runs `accuracy`.
//! - `accuracy` — the accuracy harness of issue 12 (every scenario × every framework
//!   configuration, TP-GMM, leave-one-out, PASS/MISS per target) → `target/accuracy/`.
//! - `bench` — runs the divan benchmarks of `mp-bench` and summarises them in one Markdown table.
//! - `fuzz --seconds N` — runs every cargo-fuzz target for N seconds each (needs cargo-fuzz and a
//!   stable toolchain with `RUSTC_BOOTSTRAP=1`, which the task sets; not part of CI).
//! - `tidy` — project-hygiene checks (also run by `cargo test -p xtask`).
//!
//! The xtask deliberately depends on nothing of ours: it drives cargo as a subprocess, so it stays
//! quick to build.

mod accuracy;
mod bench;
mod fuzz;
mod reproduce;
mod tidy;

use std::process::ExitCode;

const USAGE: &str = "usage: cargo xtask <task> [args]

tasks:
  reproduce-fig7       section 5.1 experiment (Figs. 3-7) -> target/reproduce/ [--out DIR]
  reproduce-rivets     rivet picking (Figs. 11, 13)
  reproduce-nutplates  nutplate picking (Table 1, Figs. 14-16)
  reproduce-all        all of the above, then accuracy
  accuracy             accuracy harness: every scenario x configuration, TP-GMM, LOO,
                       PASS/MISS per target -> target/accuracy/ [--quick] [--no-loo]
  bench                run the divan benchmarks and write one Markdown table
  fuzz --seconds N     run every fuzz target N seconds (needs cargo-fuzz)
  tidy                 project-hygiene checks";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(task) = args.first() else {
        eprintln!("{USAGE}");
        return ExitCode::from(2);
    };
    let rest = &args[1..];
    let result = match task.as_str() {
        "reproduce-fig7" | "reproduce-rivets" | "reproduce-nutplates" | "reproduce-all" => {
            reproduce::run(&args)
        }
        "accuracy" => accuracy::run(rest),
        "bench" => bench::run(rest),
        "fuzz" => fuzz::run(rest),
        "tidy" => tidy::run(),
        "-h" | "--help" | "help" => {
            println!("{USAGE}");
            Ok(())
        }
        other => Err(format!("unknown task `{other}`\n\n{USAGE}")),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("xtask {task}: {msg}");
            ExitCode::FAILURE
        }
    }
}

/// The workspace root (the parent of this crate's folder).
pub(crate) fn workspace_root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask lives one level below the workspace root")
        .to_path_buf()
}

/// The cargo binary that runs us (falls back to `cargo` on the PATH).
pub(crate) fn cargo() -> String {
    std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned())
}
