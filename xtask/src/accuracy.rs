//! `cargo xtask accuracy [--out DIR] [--quick] [--seed N] [--no-loo] [--only SCENARIO]`: builds
//! mp-bench's `accuracy` binary in release mode and runs the accuracy harness of issue 12 (every
//! scenario × every framework configuration, TP-GMM on all demonstrations and per dataset,
//! leave-one-out, PASS/MISS per target; then the real LASA demonstrations of issue 20 under both
//! time protocols), writing `target/accuracy/` (or `--out`). Flags pass
//! through to the binary; the commit is passed with `--commit`. Also run by `reproduce-all`.

use std::path::Path;
use std::process::Command;

/// The `cargo` arguments that run the harness with `rest` passed through.
pub(crate) fn cargo_args(rest: &[String], root: &Path, sha: &str) -> Vec<String> {
    crate::reproduce::bench_bin_args("accuracy", &[], rest, root, sha)
}

/// Runs the harness with `rest` passed through to the binary.
///
/// # Errors
/// When cargo cannot be started or the run fails (its exit status).
pub fn run(rest: &[String]) -> Result<(), String> {
    let root = crate::workspace_root();
    let sha = crate::reproduce::commit(&root);
    let args = cargo_args(rest, &root, &sha);
    eprintln!("$ cargo {}", args.join(" "));
    let status = Command::new(crate::cargo())
        .args(&args)
        .current_dir(&root)
        .status()
        .map_err(|e| format!("cannot run cargo: {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("accuracy failed: {status}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn flags_pass_through_and_the_default_output_is_target_accuracy() {
        let a = cargo_args(&s(&["--quick"]), Path::new("/ws"), "abc");
        assert_eq!(
            &a[..7],
            &s(&[
                "run",
                "--release",
                "-p",
                "mp-bench",
                "--bin",
                "accuracy",
                "--"
            ])[..]
        );
        assert!(
            a.windows(2)
                .any(|w| w[0] == "--out" && w[1] == "/ws/target/accuracy")
        );
        assert!(a.contains(&"--quick".to_string()));
        assert_eq!(&a[a.len() - 2..], &s(&["--commit", "abc"])[..]);
        let b = cargo_args(&s(&["--out", "x"]), Path::new("/ws"), "abc");
        assert_eq!(b.iter().filter(|x| *x == "--out").count(), 1);
    }
}
