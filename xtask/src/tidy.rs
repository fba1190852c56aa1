//! `cargo xtask tidy`: project-hygiene checks, also run as a unit test by `cargo test -p xtask`.
//!
//! Each check reads the source tree as text (or `cargo metadata`) and returns a list of problems:
//! - the crate-to-crate dependency edges match [`ALLOWED_EDGES`] (the picture in ARCHITECTURE.md);
//! - every crate root starts with a module doc (`//!`);
//! - library crates never print (`println!`, `eprintln!`, `print!`, `eprint!`, `dbg!`);
//! - no unseeded randomness anywhere (`thread_rng`, `rand::rng()`, `from_entropy`, `OsRng`, …);
//! - no RNG without a value-stable stream (`StdRng`, `SmallRng`): seeded code uses `ChaCha8Rng`;
//! - no `#[ignore]`d tests;
//! - member manifests take every third-party version from `[workspace.dependencies]` (the root's, or
//!   for the separately built Python bindings their own workspace's).

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Allowed dependency edges between our own crates (normal, dev and build dependencies alike).
/// A crate missing from this list may depend on none of ours.
pub const ALLOWED_EDGES: &[(&str, &[&str])] = &[
    ("mp-simd", &[]),
    ("mp-gmm", &["mp-simd"]),
    ("mp-gp", &["mp-simd"]),
    ("mp-bcm", &[]),
    ("yumi-kin", &[]),
    ("mp-tpgmm", &["mp-gmm"]),
    ("mp-promp", &[]),
    ("mp-framework", &["mp-gmm", "mp-gp", "mp-bcm", "mp-promp"]),
    (
        "mpfuse",
        &[
            "mp-gmm",
            "mp-gp",
            "mp-bcm",
            "mp-tpgmm",
            "mp-promp",
            "mp-framework",
            "yumi-kin",
        ],
    ),
    ("mpfuse-cli", &["mpfuse"]),
    // Excluded from the workspace (its own, built by maturin): `cargo metadata` does not see it,
    // so this edge is declared for the allow-list and ARCHITECTURE.md, not checked.
    ("mpfuse-py", &["mpfuse"]),
    (
        "mp-bench",
        &[
            "mpfuse",
            "mp-gmm",
            "mp-gp",
            "mp-bcm",
            "mp-tpgmm",
            "mp-promp",
            "mp-framework",
            "yumi-kin",
        ],
    ),
    ("xtask", &[]),
];

/// Library crates: they do no IO of their own and never print.
const LIBRARY_CRATES: &[&str] = &[
    "mp-simd",
    "mp-gmm",
    "mp-gp",
    "mp-bcm",
    "mp-tpgmm",
    "mp-promp",
    "mp-framework",
    "yumi-kin",
    "mpfuse",
];

const PRINT_MACROS: &[&str] = &["println!", "eprintln!", "print!", "eprint!", "dbg!"];

const UNSEEDED: &[&str] = &[
    "thread_rng",
    "rand::rng()",
    "from_entropy",
    "from_os_rng",
    "OsRng",
    "rand::random",
    "ThreadRng",
];

/// RNGs whose stream may change with a `rand` release (`StdRng` is documented as not
/// value-stable); a `cargo update` would silently change every seeded result.
const UNSTABLE_RNG: &[&str] = &["StdRng", "SmallRng"];

/// Runs every check and prints the problems found.
pub fn run() -> Result<(), String> {
    let problems = check_all(&crate::workspace_root());
    if problems.is_empty() {
        println!("tidy: all checks pass");
        Ok(())
    } else {
        for p in &problems {
            eprintln!("tidy: {p}");
        }
        Err(format!("{} problem(s)", problems.len()))
    }
}

/// Runs every check on the workspace at `root`, returning the problems found.
pub fn check_all(root: &Path) -> Vec<String> {
    let mut problems = Vec::new();
    problems.extend(check_dependency_edges(root));
    problems.extend(check_sources(root));
    problems.extend(check_member_manifests(root));
    problems
}

/// Compares the workspace's crate-to-crate edges from `cargo metadata` with [`ALLOWED_EDGES`].
fn check_dependency_edges(root: &Path) -> Vec<String> {
    let output = Command::new(crate::cargo())
        .current_dir(root)
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .output();
    let output = match output {
        Ok(o) if o.status.success() => o,
        Ok(o) => {
            return vec![format!(
                "cargo metadata failed: {}",
                String::from_utf8_lossy(&o.stderr)
            )];
        }
        Err(e) => return vec![format!("could not run cargo metadata: {e}")],
    };
    let meta: serde_json::Value = match serde_json::from_slice(&output.stdout) {
        Ok(v) => v,
        Err(e) => return vec![format!("cargo metadata printed invalid JSON: {e}")],
    };
    let packages = meta["packages"].as_array().cloned().unwrap_or_default();
    let ours: Vec<String> = packages
        .iter()
        .filter_map(|p| p["name"].as_str().map(str::to_owned))
        .collect();
    let mut problems = Vec::new();
    for pkg in &packages {
        let name = pkg["name"].as_str().unwrap_or_default();
        let Some((_, allowed)) = ALLOWED_EDGES.iter().find(|(n, _)| *n == name) else {
            problems.push(format!(
                "crate `{name}` is not in tidy's ALLOWED_EDGES (add it, and to ARCHITECTURE.md)"
            ));
            continue;
        };
        for dep in pkg["dependencies"].as_array().into_iter().flatten() {
            let dep_name = dep["name"].as_str().unwrap_or_default();
            if ours.iter().any(|o| o == dep_name) && !allowed.contains(&dep_name) {
                problems.push(format!(
                    "forbidden dependency edge `{name}` -> `{dep_name}` (see ARCHITECTURE.md)"
                ));
            }
        }
    }
    problems
}

/// Every `.rs` file below `dir`, sorted for a deterministic report.
fn rust_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = fs::read_dir(&d) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            let file_name = entry.file_name();
            let name = file_name.to_string_lossy();
            if path.is_dir() {
                if name != "target" && !name.starts_with('.') {
                    stack.push(path);
                }
            } else if name.ends_with(".rs") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// The crate folders: `crates/*` and `xtask`.
fn crate_dirs(root: &Path) -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = fs::read_dir(root.join("crates"))
        .map(|rd| {
            rd.flatten()
                .map(|e| e.path())
                .filter(|p| p.join("Cargo.toml").is_file())
                .collect()
        })
        .unwrap_or_default();
    dirs.push(root.join("xtask"));
    dirs.sort();
    dirs
}

/// Strips a line's `//` comment (roughly: outside string literals is not tracked, which errs on
/// the side of reporting).
fn code_part(line: &str) -> &str {
    match line.find("//") {
        Some(i) => &line[..i],
        None => line,
    }
}

fn check_sources(root: &Path) -> Vec<String> {
    let mut problems = Vec::new();
    for dir in crate_dirs(root) {
        let crate_name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        // Module doc on the crate root(s).
        for root_file in ["src/lib.rs", "src/main.rs"] {
            let path = dir.join(root_file);
            if let Ok(text) = fs::read_to_string(&path) {
                let first = text
                    .lines()
                    .find(|l| !l.trim().is_empty() && !l.trim_start().starts_with("#!["));
                if !first.is_some_and(|l| l.trim_start().starts_with("//!")) {
                    problems.push(format!(
                        "{}: the crate root must start with a module doc (`//!`)",
                        rel(root, &path)
                    ));
                }
            }
        }
        let is_library = LIBRARY_CRATES.contains(&crate_name.as_str());
        for path in rust_files(&dir) {
            let Ok(text) = fs::read_to_string(&path) else {
                continue;
            };
            let relp = rel(root, &path);
            let in_lib_src = is_library
                && relp.contains("/src/")
                && !relp.contains("/src/bin/")
                && !relp.ends_with("tests.rs");
            // Lines after `#[cfg(test)]` at the start of a line are test code.
            let mut in_test_mod = false;
            for (i, line) in text.lines().enumerate() {
                if line.trim_start().starts_with("#[cfg(test)]") {
                    in_test_mod = true;
                }
                let code = code_part(line);
                if in_lib_src && !in_test_mod {
                    for m in PRINT_MACROS {
                        if contains_macro(code, m) {
                            problems.push(format!(
                                "{relp}:{}: library code must not print (`{m}`)",
                                i + 1
                            ));
                        }
                    }
                }
                for pat in UNSEEDED {
                    if code.contains(pat) && !relp.ends_with("xtask/src/tidy.rs") {
                        problems.push(format!(
                            "{relp}:{}: unseeded randomness (`{pat}`): seed every RNG explicitly",
                            i + 1
                        ));
                    }
                }
                for pat in UNSTABLE_RNG {
                    if code.contains(pat) && !relp.ends_with("xtask/src/tidy.rs") {
                        problems.push(format!(
                            "{relp}:{}: `{pat}` has no value-stable stream across rand releases: \
                             use chacha20::ChaCha8Rng",
                            i + 1
                        ));
                    }
                }
                if code.trim_start().starts_with("#[ignore") {
                    problems.push(format!("{relp}:{}: no #[ignore]d tests", i + 1));
                }
            }
        }
    }
    problems
}

/// Whether `code` invokes macro `m` (e.g. `print!`) as a whole word (`eprintln!` is not `println!`).
fn contains_macro(code: &str, m: &str) -> bool {
    code.match_indices(m).any(|(i, _)| {
        let before = code[..i].chars().next_back();
        !before.is_some_and(|c| c.is_alphanumeric() || c == '_')
    })
}

/// Member manifests must take third-party versions from `[workspace.dependencies]`.
fn check_member_manifests(root: &Path) -> Vec<String> {
    let mut problems = Vec::new();
    for dir in crate_dirs(root) {
        let path = dir.join("Cargo.toml");
        let Ok(text) = fs::read_to_string(&path) else {
            continue;
        };
        let mut in_deps = false;
        for (i, line) in text.lines().enumerate() {
            let t = line.trim();
            if t.starts_with('[') {
                // A crate that is its own workspace (mpfuse-py) declares versions once in its own
                // `[workspace.dependencies]`, like the root.
                in_deps = t.ends_with("dependencies]") && t != "[workspace.dependencies]";
                continue;
            }
            if in_deps && !t.is_empty() && !t.starts_with('#') && !t.contains("workspace = true") {
                problems.push(format!(
                    "{}:{}: declare the version in the root [workspace.dependencies] and use \
                     `workspace = true` here",
                    rel(root, &path),
                    i + 1
                ));
            }
        }
    }
    problems
}

fn rel(root: &Path, path: &Path) -> String {
    path.strip_prefix(root)
        .unwrap_or(path)
        .to_string_lossy()
        .into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_workspace_is_tidy() {
        let problems = check_all(&crate::workspace_root());
        assert!(
            problems.is_empty(),
            "tidy problems:\n{}",
            problems.join("\n")
        );
    }

    #[test]
    fn macro_detection_is_whole_word() {
        assert!(contains_macro("    println!(\"x\")", "println!"));
        assert!(!contains_macro("eprintln!(\"x\")", "println!"));
        assert!(!contains_macro("my_print!(\"x\")", "print!"));
    }

    #[test]
    fn every_member_is_in_the_allow_list() {
        for dir in crate_dirs(&crate::workspace_root()) {
            let name = dir.file_name().unwrap().to_string_lossy().into_owned();
            assert!(
                ALLOWED_EDGES.iter().any(|(n, _)| *n == name),
                "{name} missing from ALLOWED_EDGES"
            );
        }
    }
}
