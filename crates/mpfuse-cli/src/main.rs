//! The mpfuse command-line tool: from demonstration files to a checked YuMi trajectory without
//! writing Rust.
//!
//! Subcommands: `gmm fit|regress`, `gp fit`, `train`, `predict`, `evaluate`, `suggest`,
//! `tpgmm fit|reproduce`, `check`, `yumi fk|ik`, `inspect`. `--json` gives machine-readable output on stdout; messages go to
//! stderr. Exit codes (see `docs/cli.md`): 0 ok, 1 check failed / not feasible / IK not converged,
//! 2 usage error, 3 input or data error, 4 model-file error, 5 output could not be written.

/// `println!` that ignores a closed stdout (e.g. `mpfuse … | head`) instead of panicking.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

mod cli;
mod cmd;
mod out;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    let json = args.json;
    match cmd::run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("mpfuse: error: {}", e.message());
            if json {
                out::print_json(&serde_json::json!({
                    "error": { "message": e.message(), "exit_code": e.exit_code() }
                }));
            }
            ExitCode::from(e.exit_code())
        }
    }
}
