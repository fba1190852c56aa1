//! The paper's experiments (section 5) on synthetic data: scenario generators, the runs of every
//! method on them, SVG figures and CSV/Markdown tables.
//!
//! The paper's data are not public, so [`scenario`] rebuilds each experiment from a seeded,
//! documented generator (`docs/experiments.md`): section 5.1's twelve planar datasets and four test
//! frames (Figs. 3–7), rivet picking on a twelve-hole block (Figs. 11, 13) and nutplate picking from
//! the camera coordinates of Table 1 (Figs. 14–16), plus two generators of a different character
//! (issue 12): clustered approach-and-insert datasets with test frames at and between cluster
//! centres, and test frames outside every cluster. [`experiment`] runs the TP-GMM baseline
//! (mp-tpgmm), the framework (mp-framework) with every fusion rule (PoE, gPoE, BCM, rBCM, GRBCM)
//! and the YuMi check (yumi-kin) into an [`outcome::Outcome`]; [`plot`] draws SVG figures with
//! plotters (SVG backend only, text as `<text>`, no system fonts), [`table`] writes CSV and
//! Markdown; [`reproduce::run_and_write`] does all of it for one scenario (the `reproduce` binary
//! and `cargo xtask reproduce-*` drive it). [`accuracy`] is the accuracy harness of issue 12: every
//! scenario × an ablation of the framework's configurations, TP-GMM on all demonstrations and per
//! dataset, leave-one-out and PASS/MISS per target (the `accuracy` binary, `cargo xtask accuracy`).
//!
//! Deliberately left out: no IO beyond writing the files a caller asks for ([`table::write_all`],
//! the plot functions), no printing (the `reproduce` binary prints the summary and draws the
//! progress bar), no wall-clock time in anything a test compares.
//!
//! Main types: [`scenario::Scenario`] (datasets + queries + work cell), [`scenario::Trajectory`],
//! [`geom::Frame`], [`outcome::Outcome`], [`table::Table`]. Cross-checks: the integration test
//! `tests/reduced.rs` runs every scenario at reduced size and checks finite errors, the weight
//! identities of every rule, the YuMi check of every assembly trajectory and determinism.
//! Cost: generation is microseconds; a full `reproduce all` takes about 2 s in release.
//!
//! ```
//! use mp_bench::scenario::sec51::{Sec51Config, generate};
//! let s = generate(&Sec51Config::default());
//! assert_eq!((s.datasets.len(), s.tests.len(), s.n_demos()), (12, 4, 48));
//! // The ground truth of a test frame ends on that frame.
//! let t = &s.tests[0];
//! assert!(mp_bench::geom::dist(t.truth.end(), &t.target.position) < 1e-12);
//! ```

pub mod accuracy;
pub mod experiment;
pub mod geom;
pub mod orientation;
pub mod outcome;
pub mod plot;
pub mod real;
pub mod reproduce;
pub mod scale;
pub mod scenario;
pub mod table;

/// Errors of the experiment runs.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BenchError {
    /// Writing an output file failed.
    #[error("writing {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Drawing a figure failed.
    #[error("drawing {figure}: {message}")]
    Plot {
        /// The figure's file name.
        figure: String,
        /// plotters' message.
        message: String,
    },
    /// A method failed on a scenario.
    #[error("{method} failed on {scenario}: {message}")]
    Method {
        /// The method (`framework`, `tpgmm`, `yumi`).
        method: String,
        /// The scenario.
        scenario: String,
        /// The underlying error, rendered.
        message: String,
    },
}
