//! Shared helpers of the CLI's end-to-end tests: run the built `mpfuse` binary, the example
//! library's paths, temporary files. Each test binary uses a subset.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

/// The binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_mpfuse");

/// `assets/example/`.
pub fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/example")
}

/// The example library's manifest.
pub fn manifest() -> String {
    assets().join("library.toml").display().to_string()
}

/// One demonstration CSV of the example.
pub fn demo() -> String {
    assets().join("near/demo-1.csv").display().to_string()
}

/// Exit code and output of one run.
pub struct Out {
    pub code: i32,
    pub stdout: String,
    pub stderr: String,
}

impl Out {
    /// stdout parsed as JSON (panics with both streams if it is not).
    pub fn json(&self) -> Value {
        serde_json::from_str(&self.stdout).unwrap_or_else(|e| {
            panic!(
                "stdout is not JSON ({e}):\n{}\nstderr:\n{}",
                self.stdout, self.stderr
            )
        })
    }
}

/// Runs `mpfuse args…`.
pub fn run(args: &[&str]) -> Out {
    let out = Command::new(BIN).args(args).output().expect("run mpfuse");
    Out {
        code: out.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Runs and asserts success.
pub fn ok(args: &[&str]) -> Out {
    let o = run(args);
    assert_eq!(
        o.code, 0,
        "mpfuse {args:?} failed:\nstdout:\n{}\nstderr:\n{}",
        o.stdout, o.stderr
    );
    o
}

/// Runs and asserts the exit code and that stderr contains `needle`.
pub fn fails(args: &[&str], code: i32, needle: &str) -> Out {
    let o = run(args);
    assert_eq!(
        o.code, code,
        "mpfuse {args:?}: exit code\nstdout:\n{}\nstderr:\n{}",
        o.stdout, o.stderr
    );
    assert!(
        o.stderr.contains(needle),
        "mpfuse {args:?}: stderr lacks `{needle}`:\n{}",
        o.stderr
    );
    o
}

/// A fresh temporary directory.
pub fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

/// `name` inside `dir`, as a string argument.
pub fn p(dir: &tempfile::TempDir, name: &str) -> String {
    dir.path().join(name).display().to_string()
}
