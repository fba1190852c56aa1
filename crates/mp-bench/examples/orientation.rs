//! Issue 21's orientation scenarios ([`mp_bench::orientation`]), printed for one data seed.
//!
//! `cargo run --release -p mp-bench --example orientation [SEED] [SCENARIO…]`, scenarios by
//! id (`orient`, `orient-rivets`, `orient-nutplates`, `orient-clustered`; all by default).

use mp_bench::orientation::{OrientationScenario, run_scenario};

fn main() {
    let mut args = std::env::args().skip(1);
    let seed: u64 = args.next().and_then(|s| s.parse().ok()).unwrap_or(0);
    let mut kinds = Vec::new();
    for a in args {
        match OrientationScenario::parse(&a) {
            Some(k) => kinds.push(k),
            None => {
                eprintln!("error: unknown scenario `{a}`");
                std::process::exit(2);
            }
        }
    }
    if kinds.is_empty() {
        kinds.extend(OrientationScenario::ALL);
    }
    for kind in kinds {
        match run_scenario(kind, seed) {
            Ok(r) => {
                print!("{}", r.markdown());
                for c in r.checks() {
                    println!("{}", c.line());
                }
                println!();
            }
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(1);
            }
        }
    }
}
