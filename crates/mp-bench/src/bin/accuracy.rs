//! `accuracy [--out DIR] [--quick] [--seed N] [--no-loo] [--loo-all] [--only SCENARIO] [--no-real] [--commit SHA]`: the
//! accuracy harness of issues 12 and 20 (every scenario × every framework configuration, TP-GMM on all
//! demonstrations and per dataset, leave-one-out, the targets' PASS/MISS lines). Writes
//! `accuracy.md`, `accuracy.json` and one CSV + Markdown per table to `DIR` (default
//! `target/accuracy`); prints the target lines and the summary table.

use std::path::PathBuf;
use std::time::Instant;

use mp_bench::accuracy::{self, CaseName, HarnessOptions};
use mp_bench::real;

const USAGE: &str = "usage: accuracy [--out DIR] [--quick] [--seed N] [--no-loo] [--loo-all] [--only SCENARIO] [--no-real] [--commit SHA]";

fn main() {
    if let Err(e) = real_main() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn real_main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut out = PathBuf::from("target/accuracy");
    let mut opts = HarnessOptions::default();
    let mut commit = String::from("unknown");
    let mut only: Vec<CaseName> = Vec::new();
    let mut with_real = true;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--out" => out = PathBuf::from(it.next().ok_or("--out needs a directory")?),
            "--quick" => opts.scenario.quick = true,
            "--no-loo" => opts.loo = false,
            "--no-real" => with_real = false,
            "--loo-all" => opts.loo_all = true,
            "--seed" => {
                let v = it.next().ok_or("--seed needs a number")?;
                opts.scenario.seed = Some(v.parse().map_err(|_| format!("bad seed {v}"))?);
            }
            "--only" => {
                let v = it.next().ok_or("--only needs a scenario")?;
                only.push(CaseName::parse(v).ok_or_else(|| format!("unknown scenario `{v}`"))?);
            }
            "--commit" => commit = it.next().ok_or("--commit needs a value")?.clone(),
            "-h" | "--help" => {
                println!("{USAGE}");
                return Ok(());
            }
            other => return Err(format!("unknown argument `{other}`\n{USAGE}")),
        }
    }
    if only.is_empty() {
        only.extend(CaseName::ALL);
    }
    let t0 = Instant::now();
    let reports = accuracy::run_cases(&only, &opts).map_err(|e| e.to_string())?;
    // Real demonstrations (issue 20): the LASA shapes, both time protocols.
    let real_reports = if with_real {
        let shapes: &[&str] = if opts.scenario.quick {
            &real::LASA_REDUCED
        } else {
            &real::LASA_SHAPES
        };
        real::run(&real::lasa_dir(), shapes, real::LASA_K, opts.seed).map_err(|e| e.to_string())?
    } else {
        Vec::new()
    };
    // The tool's orientation (issue 21): four picking geometries.
    let orient = mp_bench::orientation::run_all(opts.scenario.seed.unwrap_or(0))
        .map_err(|e| e.to_string())?;
    let orient_checks: Vec<_> = orient.iter().flat_map(|r| r.checks()).collect();
    let wall = t0.elapsed().as_secs_f64();
    std::fs::create_dir_all(&out).map_err(|e| format!("creating {}: {e}", out.display()))?;
    let tables = accuracy::tables(&reports);
    mp_bench::table::write_all(&out, &tables).map_err(|e| e.to_string())?;
    let real_tables = real::tables(&real_reports);
    mp_bench::table::write_all(&out, &real_tables).map_err(|e| e.to_string())?;
    let real_checks = real::checks(&real_reports);
    let command = format!(
        "accuracy {}",
        args.iter()
            .filter(|a| *a != "--commit" && **a != commit)
            .cloned()
            .collect::<Vec<_>>()
            .join(" ")
    );
    let write = |name: &str, body: String| {
        let p = out.join(name);
        std::fs::write(&p, body).map_err(|e| format!("writing {}: {e}", p.display()))
    };
    let mut md = accuracy::markdown(&reports, command.trim(), &commit, wall);
    if !real_reports.is_empty() {
        md.push_str("## Real demonstrations: LASA handwriting (issue 20)\n\n```text\n");
        for c in &real_checks {
            md.push_str(&c.line());
            md.push('\n');
        }
        md.push_str("```\n\n");
        for t in &real_tables {
            md.push_str(&t.to_markdown());
            md.push('\n');
        }
    }
    md.push_str(
        "## Orientation: tilting picks, rivets, nutplates, clustered 3-D (issue 21)\n\n```text\n",
    );
    for c in &orient_checks {
        md.push_str(&c.line());
        md.push('\n');
    }
    md.push_str("```\n\n");
    for r in &orient {
        md.push_str(&r.markdown());
        md.push('\n');
    }
    md.push_str("![angular error over the phase](orientation.svg)\n\n");
    mp_bench::orientation::plot_phase_errors(&orient, &out.join("orientation.svg"))
        .map_err(|e| e.to_string())?;
    write("accuracy.md", md)?;
    write(
        "orientation.json",
        serde_json::to_string(&orient).map_err(|e| e.to_string())?,
    )?;
    write(
        "accuracy.json",
        serde_json::to_string(&reports).map_err(|e| e.to_string())?,
    )?;
    write(
        "lasa.json",
        serde_json::to_string(&real_reports).map_err(|e| e.to_string())?,
    )?;
    for r in &reports {
        for c in accuracy::checks(r) {
            println!("{}", c.line());
        }
    }
    for c in &real_checks {
        println!("{}", c.line());
    }
    for c in &orient_checks {
        println!("{}", c.line());
    }
    println!();
    print!("{}", tables[0].to_markdown());
    println!(
        "\nwall time {wall:.2} s; tables in {}",
        out.join("accuracy.md").display()
    );
    Ok(())
}
