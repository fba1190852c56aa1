//! `cargo xtask reproduce-fig7 | reproduce-all | reproduce-rivets | reproduce-nutplates
//! [--out DIR] [--seed N] [--quick] [--no-yumi] [...]`: builds mp-bench's `reproduce` binary in
//! release mode and runs it on its embedded default configuration (no input files), writing
//! figures, tables and `results.md` to `target/reproduce/` (or `--out`). Every flag after the task
//! name is passed through to the binary; the commit (`git rev-parse`, read-only) is passed with
//! `--commit` so that `results.md` records what made it. `reproduce-all` then runs the accuracy
//! harness ([`crate::accuracy`]) with its default output, `target/accuracy/`.

use std::path::Path;
use std::process::Command;

/// The scenario argument of the `reproduce` binary for an xtask name.
fn scenario_of(task: &str) -> Option<&'static str> {
    match task {
        "reproduce-fig7" | "reproduce" => Some("sec51"),
        "reproduce-rivets" => Some("rivets"),
        "reproduce-nutplates" => Some("nutplates"),
        "reproduce-all" => Some("all"),
        _ => None,
    }
}

/// The current commit, `-dirty` when the work tree has changes; `unknown` without git.
pub(crate) fn commit(root: &Path) -> String {
    let out = |args: &[&str]| {
        Command::new("git")
            .args(args)
            .current_dir(root)
            .output()
            .ok()
            .filter(|o| o.status.success())
    };
    let Some(head) = out(&["rev-parse", "--short=12", "HEAD"]) else {
        return "unknown".into();
    };
    let mut sha = String::from_utf8_lossy(&head.stdout).trim().to_string();
    if out(&["status", "--porcelain", "--untracked-files=no"]).is_some_and(|o| !o.stdout.is_empty())
    {
        sha.push_str("-dirty");
    }
    sha
}

/// The `cargo` arguments that run the reproduction; `args[0]` may be the task name.
fn cargo_args(args: &[String], root: &Path, sha: &str) -> Result<Vec<String>, String> {
    let (scenario, rest) = match args.first().and_then(|a| scenario_of(a)) {
        Some(s) => (s, &args[1..]),
        None => ("sec51", args),
    };
    Ok(bench_bin_args("reproduce", &[scenario], rest, root, sha))
}

/// `cargo run --release -p mp-bench --bin <bin> -- <first…> [--out target/<bin>] <rest…>
/// --commit <sha>`: the default output folder is added unless `rest` names one.
pub(crate) fn bench_bin_args(
    bin: &str,
    first: &[&str],
    rest: &[String],
    root: &Path,
    sha: &str,
) -> Vec<String> {
    let mut v: Vec<String> = ["run", "--release", "-p", "mp-bench", "--bin", bin, "--"]
        .iter()
        .chain(first)
        .map(|s| s.to_string())
        .collect();
    if !rest.iter().any(|a| a == "--out") {
        v.push("--out".into());
        v.push(root.join("target").join(bin).display().to_string());
    }
    v.extend(rest.iter().cloned());
    v.push("--commit".into());
    v.push(sha.to_string());
    v
}

/// Runs the reproduction task named by `args[0]` (default `reproduce-fig7`) with the remaining
/// arguments passed through to the `reproduce` binary.
///
/// # Errors
/// When cargo cannot be started or the run fails (its exit status).
pub fn run(args: &[String]) -> Result<(), String> {
    let root = crate::workspace_root();
    let sha = commit(&root);
    let cargo = crate::cargo();
    let cargo_args = cargo_args(args, &root, &sha)?;
    eprintln!("$ cargo {}", cargo_args.join(" "));
    let status = Command::new(cargo)
        .args(&cargo_args)
        .current_dir(&root)
        .status()
        .map_err(|e| format!("cannot run cargo: {e}"))?;
    if !status.success() {
        return Err(format!("reproduce failed: {status}"));
    }
    if args.first().is_some_and(|a| a == "reproduce-all") {
        crate::accuracy::run(&accuracy_flags(&args[1..]))?;
    }
    Ok(())
}

/// The flags of a `reproduce-all` run that the accuracy harness understands too (`--quick`,
/// `--seed N`); the others (`--out`, `--no-yumi`, …) are the reproduction's own.
fn accuracy_flags(rest: &[String]) -> Vec<String> {
    let mut v = Vec::new();
    let mut it = rest.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--quick" => v.push(a.clone()),
            "--seed" => {
                v.push(a.clone());
                v.extend(it.next().cloned());
            }
            _ => {}
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn task_names_map_to_scenarios_and_flags_pass_through() {
        let root = Path::new("/ws");
        let a = cargo_args(&s(&["reproduce-rivets", "--seed", "3"]), root, "abc").unwrap();
        assert_eq!(
            &a[..8],
            &s(&[
                "run",
                "--release",
                "-p",
                "mp-bench",
                "--bin",
                "reproduce",
                "--",
                "rivets"
            ])[..]
        );
        assert!(a.windows(2).any(|w| w == s(&["--seed", "3"]).as_slice()));
        assert!(
            a.windows(2)
                .any(|w| w[0] == "--out" && w[1].ends_with("reproduce"))
        );
        assert_eq!(&a[a.len() - 2..], &s(&["--commit", "abc"])[..]);
        let b = cargo_args(&s(&["--out", "x"]), root, "abc").unwrap();
        assert_eq!(b[7], "sec51");
        assert_eq!(b.iter().filter(|x| *x == "--out").count(), 1);
        assert_eq!(
            cargo_args(&s(&["reproduce-all"]), root, "abc").unwrap()[7],
            "all"
        );
        assert_eq!(
            accuracy_flags(&s(&["--out", "x", "--seed", "3", "--no-yumi", "--quick"])),
            s(&["--seed", "3", "--quick"])
        );
    }
}
