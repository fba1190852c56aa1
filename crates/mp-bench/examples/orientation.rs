//! Issue 21's orientation scenario ([`mp_bench::orientation`]), printed for one data seed.
//!
//! `cargo run --release -p mp-bench --example orientation [SEED]`

fn main() {
    let seed: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    match mp_bench::orientation::run(seed) {
        Ok(r) => {
            print!("{}", r.markdown());
            for c in r.checks() {
                println!("{}", c.line());
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
