//! `cargo xtask fuzz --seconds N [--target NAME]`: runs every cargo-fuzz target (or one) for N
//! seconds each, one after the other, and prints a summary parsed from libFuzzer's last lines.
//!
//! The fuzz crate is `tests/fuzz` (its own workspace; target bodies in `tests/fuzz/targets.rs`,
//! shared with the replay test `crates/mpfuse/tests/fuzz_corpus.rs`). Each target runs as
//! `RUSTC_BOOTSTRAP=1 cargo fuzz run --fuzz-dir tests/fuzz -s none -a <target>
//! target/fuzz-corpus/<target> tests/fuzz/seeds/<target> -- -max_total_time=N -timeout=30`
//! (an input running over 30 s is reported as a hang): the working
//! corpus grows under `target/fuzz-corpus/` (not committed), the curated seeds are read from
//! `tests/fuzz/seeds/`, crash inputs land in `tests/fuzz/artifacts/<target>/` (git-ignored) and
//! libFuzzer's output in `target/fuzz-logs/<target>.log`. `RUSTC_BOOTSTRAP=1` lets the stable
//! toolchain accept the `-Z` flags cargo-fuzz passes; `-s none` skips AddressSanitizer (our
//! crates forbid `unsafe`), `-a` keeps debug assertions and overflow checks on. The summary is
//! also written to `target/fuzz-summary.md`. Fails if any target crashed.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The fuzz targets, in the order they run.
pub(crate) const TARGETS: [&str; 7] = [
    "model_decode",
    "model_use",
    "manifest_parse",
    "csv_load",
    "npy_load",
    "urdf_load",
    "bcm_fuse",
];

const USAGE: &str = "usage: cargo xtask fuzz --seconds N [--target NAME]\n\ntargets: model_decode, model_use, manifest_parse, csv_load, npy_load, urdf_load, bcm_fuse";

/// What libFuzzer reported at the end of one run.
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Stats {
    /// Executions (from `Done N runs` or the last status line).
    pub(crate) executions: Option<u64>,
    /// Covered edges (`cov:`) on the last status line.
    pub(crate) cov: Option<u64>,
    /// Features (`ft:`) on the last status line.
    pub(crate) ft: Option<u64>,
    /// Corpus size (`corp:`, units) on the last status line.
    pub(crate) corpus: Option<u64>,
    /// Executions per second on the last status line.
    pub(crate) exec_per_s: Option<u64>,
    /// Peak RSS in MB on the last status line.
    pub(crate) rss_mb: Option<u64>,
    /// Seconds run (from `Done N runs in S second(s)`).
    pub(crate) seconds: Option<u64>,
    /// The crash or leak artifact, if libFuzzer wrote one.
    pub(crate) artifact: Option<String>,
}

/// The number after `key` in a libFuzzer status line (`cov: 123`, `corp: 45/6789b`).
fn field(line: &str, key: &str) -> Option<u64> {
    let rest = &line[line.find(key)? + key.len()..];
    let digits: String = rest
        .trim_start()
        .chars()
        .take_while(char::is_ascii_digit)
        .collect();
    digits.parse().ok()
}

/// Parses libFuzzer's output: the last status line (`#N DONE|pulse|NEW… cov: … ft: …`), the
/// `Done N runs in S second(s)` line and any `Test unit written to …` artifact.
pub(crate) fn parse_stats(log: &str) -> Stats {
    let mut s = Stats::default();
    for line in log.lines() {
        let line = line.trim();
        if line.starts_with('#') && line.contains("cov:") {
            s.executions = field(line, "#");
            s.cov = field(line, "cov:");
            s.ft = field(line, "ft:");
            s.corpus = field(line, "corp:");
            s.exec_per_s = field(line, "exec/s:");
            s.rss_mb = field(line, "rss:");
        } else if let Some(rest) = line.strip_prefix("Done ") {
            s.executions = field(rest, "").or(s.executions);
            s.seconds = field(rest, "runs in");
        } else if let Some(rest) = line.split("Test unit written to ").nth(1) {
            s.artifact = Some(rest.trim().to_owned());
        }
    }
    s
}

fn show(v: Option<u64>) -> String {
    v.map_or_else(|| "?".to_owned(), |v| v.to_string())
}

/// The summary table, one row per target.
pub(crate) fn summary(rows: &[(String, u64, Stats, bool)]) -> String {
    let mut out = String::from(
        "| target | seconds | executions | exec/s | cov | ft | corpus | rss MB | result |\n|---|---:|---:|---:|---:|---:|---:|---:|---|\n",
    );
    for (name, asked, s, ok) in rows {
        let result = match (&s.artifact, ok) {
            (Some(a), _) => format!("CRASH/HANG: {a}"),
            (None, true) => "ok, no crash".to_owned(),
            (None, false) => "FAILED (see log)".to_owned(),
        };
        out.push_str(&format!(
            "| {name} | {} | {} | {} | {} | {} | {} | {} | {result} |\n",
            s.seconds
                .map_or_else(|| format!("? (of {asked})"), |v| v.to_string()),
            show(s.executions),
            show(s.exec_per_s),
            show(s.cov),
            show(s.ft),
            show(s.corpus),
            show(s.rss_mb),
        ));
    }
    out
}

fn parse_args(args: &[String]) -> Result<(u64, Vec<&'static str>), String> {
    let mut seconds = None;
    let mut targets: Vec<&'static str> = TARGETS.to_vec();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--seconds" => {
                let v = it.next().ok_or(USAGE)?;
                seconds =
                    Some(v.parse::<u64>().map_err(|_| {
                        format!("--seconds: `{v}` is not a whole number\n\n{USAGE}")
                    })?);
            }
            "--target" => {
                let v = it.next().ok_or(USAGE)?;
                let t = TARGETS
                    .iter()
                    .find(|t| **t == v.as_str())
                    .ok_or_else(|| format!("unknown fuzz target `{v}`\n\n{USAGE}"))?;
                targets = vec![*t];
            }
            "-h" | "--help" => return Err(USAGE.to_owned()),
            other => return Err(format!("unknown argument `{other}`\n\n{USAGE}")),
        }
    }
    let seconds = seconds
        .filter(|s| *s > 0)
        .ok_or_else(|| format!("--seconds N (N > 0) is required\n\n{USAGE}"))?;
    Ok((seconds, targets))
}

fn cargo_fuzz(root: &Path) -> Command {
    let mut cmd = Command::new(crate::cargo());
    cmd.current_dir(root)
        .env("RUSTC_BOOTSTRAP", "1")
        .args(["fuzz"])
        .arg("run")
        .args(["--fuzz-dir", "tests/fuzz", "-s", "none", "-a"]);
    cmd
}

fn run_target(root: &Path, target: &str, seconds: u64) -> Result<(Stats, bool), String> {
    let corpus = PathBuf::from("target/fuzz-corpus").join(target);
    let seeds = PathBuf::from("tests/fuzz/seeds").join(target);
    let logs = root.join("target/fuzz-logs");
    for dir in [&root.join(&corpus), &logs] {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    let log_path = logs.join(format!("{target}.log"));
    let log = std::fs::File::create(&log_path)
        .map_err(|e| format!("cannot create {}: {e}", log_path.display()))?;
    let log_err = log.try_clone().map_err(|e| e.to_string())?;
    eprintln!(
        "fuzz: {target} for {seconds} s (log: {})",
        log_path.display()
    );
    let status = cargo_fuzz(root)
        .arg(target)
        .arg(&corpus)
        .arg(&seeds)
        .arg("--")
        .arg(format!("-max_total_time={seconds}"))
        // A single input running longer than this is a hang: libFuzzer writes it as a
        // `timeout-…` artifact (its default would wait 20 minutes).
        .arg("-timeout=30")
        .arg("-print_final_stats=1")
        .stdout(log)
        .stderr(log_err)
        .status()
        .map_err(|e| {
            format!("cannot run `cargo fuzz` (install it with `cargo install cargo-fuzz`): {e}")
        })?;
    let text = std::fs::read_to_string(&log_path).map_err(|e| e.to_string())?;
    Ok((parse_stats(&text), status.success()))
}

/// Runs the fuzz targets; see the module docs.
pub fn run(args: &[String]) -> Result<(), String> {
    let (seconds, targets) = parse_args(args)?;
    let root = crate::workspace_root();
    eprintln!(
        "fuzz: {} target(s), {seconds} s each (cargo fuzz builds tests/fuzz first)",
        targets.len()
    );
    let built = cargo_fuzz(&root).arg("--help").output().map_err(|e| {
        format!("cannot run `cargo fuzz` (install it with `cargo install cargo-fuzz`): {e}")
    })?;
    if !built.status.success() {
        return Err("`cargo fuzz` is not installed: `cargo install cargo-fuzz`".to_owned());
    }
    let mut rows = Vec::new();
    for t in targets {
        let (stats, ok) = run_target(&root, t, seconds)?;
        rows.push((t.to_owned(), seconds, stats, ok));
    }
    let table = summary(&rows);
    println!("{table}");
    let path = root.join("target/fuzz-summary.md");
    std::fs::write(&path, &table).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    let failed: Vec<&str> = rows
        .iter()
        .filter(|r| !r.3 || r.2.artifact.is_some())
        .map(|r| r.0.as_str())
        .collect();
    if failed.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "fuzz targets failed: {} (logs in target/fuzz-logs/; minimise with `RUSTC_BOOTSTRAP=1 cargo fuzz tmin --fuzz-dir tests/fuzz -s none -a <target> <artifact>` and add the result to tests/fuzz/seeds/<target>/)",
            failed.join(", ")
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LOG: &str = "INFO: Seed: 42\n\
#2\tINITED cov: 10 ft: 11 corp: 1/1b exec/s: 0 rss: 30Mb\n\
#4096\tpulse  cov: 120 ft: 300 corp: 20/500b lim: 40 exec/s: 2048 rss: 40Mb\n\
#123456\tDONE   cov: 345 ft: 1200 corp: 87/4321b lim: 4096 exec/s: 205 rss: 61Mb\n\
Done 123456 runs in 601 second(s)\n\
stat::number_of_executed_units: 123456\n";

    #[test]
    fn parses_the_done_line() {
        let s = parse_stats(LOG);
        assert_eq!(s.executions, Some(123_456));
        assert_eq!((s.cov, s.ft, s.corpus), (Some(345), Some(1200), Some(87)));
        assert_eq!(
            (s.exec_per_s, s.rss_mb, s.seconds),
            (Some(205), Some(61), Some(601))
        );
        assert_eq!(s.artifact, None);
    }

    #[test]
    fn finds_the_crash_artifact() {
        let log = "#77\tNEW    cov: 9 ft: 9 corp: 2/3b exec/s: 0 rss: 30Mb\n==1== ERROR: libFuzzer: deadly signal\nartifact_prefix='x/'; Test unit written to tests/fuzz/artifacts/csv_load/crash-abc\n";
        let s = parse_stats(log);
        assert_eq!(
            s.artifact.as_deref(),
            Some("tests/fuzz/artifacts/csv_load/crash-abc")
        );
        assert_eq!(s.executions, Some(77));
        assert!(summary(&[("csv_load".into(), 5, s, false)]).contains("CRASH"));
    }

    #[test]
    fn arguments() {
        let a = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            parse_args(&a(&["--seconds", "5"])).unwrap(),
            (5, TARGETS.to_vec())
        );
        assert_eq!(
            parse_args(&a(&["--seconds", "5", "--target", "bcm_fuse"]))
                .unwrap()
                .1,
            vec!["bcm_fuse"]
        );
        assert!(parse_args(&a(&["--target", "bcm_fuse"])).is_err());
        assert!(parse_args(&a(&["--seconds", "5", "--target", "nope"])).is_err());
        assert!(parse_args(&a(&["--seconds", "0"])).is_err());
    }
}
