//! mpfuse: learn assembly movements from a few demonstrations and generalise them to new task
//! frames — the facade of the workspace and its file formats.
//!
//! One dependency gives the whole pipeline of the paper (Sects. 3–5): [`gmm`] (GMMs by EM and
//! GMR, Eqs. (1)–(7)), [`gp`] (GP regression with evidence maximisation, Eqs. (8)–(13)), [`bcm`]
//! (committee fusion, Eqs. (20)–(21)), [`framework`] (library of datasets → GMM → Θ → GP experts →
//! fused trajectory), [`tpgmm`] (the TP-GMM baseline of Sect. 5.1) and [`yumi`] (ABB YuMi
//! kinematics, reachability and collisions). This crate adds what the algorithm crates
//! deliberately leave out: [`io`] (demonstrations from CSV / NumPy `.npy`, library manifests,
//! versioned checksummed model files, trajectory export to CSV, JSON and ABB RAPID), [`models`]
//! (what model files hold), [`train`] (the one set of training options and defaults that
//! `mpfuse train`, Python's `Library.train` and `Library.from_manifest` share), [`evaluate`] (cross-validation of a library on its own
//! demonstrations, `mpfuse evaluate`) and one error type, [`MpfuseError`], wrapping every crate's error.
//! With the cargo feature `plot`, `mpfuse::plot` draws SVG pictures (plotters): a prediction
//! with its band and experts, errors per method, the paper's Fig. 6 view; mp-bench's figures
//! use its primitives.
//! The `mpfuse` command-line tool (crate `mpfuse-cli`) is a thin layer over this crate.
//!
//! Formats are specified in `docs/formats.md`. Costs are the algorithm crates'; IO is linear in
//! the file size and never allocates more than the file's real length justifies.
//!
//! ```
//! use mpfuse::prelude::*;
//! // Four demonstrations [t, x, y] of one primitive, task parameter q = end point's y.
//! let demo = |q: f64| {
//!     let rows: Vec<f64> = (0..20)
//!         .flat_map(|i| { let t = i as f64 / 19.0; [t, t, q * t * t + 0.01 * (7.0 * t).sin()] })
//!         .collect();
//!     Demonstration::new(DMatrix::from_row_slice(20, 3, &rows), vec![q])
//! };
//! let data = [Dataset::new(vec![demo(-0.2), demo(0.0), demo(0.2), demo(0.4)])];
//! let library = Library::train(&LibraryParams::new(2), &data)?;
//! let pred = library.predict(&[0.1], &PredictOptions::new(FusionRule::Bcm))?;
//! let end = pred.trajectory.mean.row(pred.trajectory.mean.nrows() - 1);
//! assert!((end[1] - 0.1).abs() < 0.05, "end point {end}");
//! // Save as a versioned, checksummed model file and load it back.
//! // `LibraryModel::new` names the columns `t, x, y`; decoding checks names against shapes.
//! let bytes = mpfuse::io::encode(&LibraryModel::new(library))?;
//! let back: LibraryModel = mpfuse::io::decode(&bytes)?;
//! assert_eq!(back.library.n_experts(), 1);
//! assert_eq!(back.meta.columns, ["t", "x", "y"]);
//! # Ok::<(), MpfuseError>(())
//! ```

pub mod distributed;
pub mod error;
pub mod evaluate;
pub mod io;
pub mod models;
#[cfg(feature = "plot")]
pub mod plot;
pub mod shards;
pub mod train;

pub use mp_bcm as bcm;
pub use mp_framework as framework;
pub use mp_gmm as gmm;
pub use mp_gp as gp;
pub use mp_promp as promp;
pub use mp_tpgmm as tpgmm;
pub use yumi_kin as yumi;

pub use error::{MpfuseError, Result};
pub use nalgebra;

/// The names most programs need: `use mpfuse::prelude::*;`.
pub mod prelude {
    pub use crate::error::{MpfuseError, Result};
    pub use crate::io::{Manifest, Trajectory, load_model, read_table, save_model};
    pub use crate::models::{GmmModel, LibraryMeta, LibraryModel};
    pub use mp_bcm::FusionRule;
    pub use mp_framework::{Dataset, Demonstration, Library, LibraryParams, PredictOptions};
    pub use mp_gmm::{Gmm, GmmParams, Init};
    pub use mp_gp::{Gp, GpParams, Kernel};
    pub use mp_tpgmm::{Frame, TpGmm, TpGmmParams};
    pub use nalgebra::{DMatrix, DVector};
    pub use yumi_kin::{Arm, Yumi};
}
