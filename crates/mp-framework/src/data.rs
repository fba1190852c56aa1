//! Demonstrations and datasets.

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::{FrameworkError, Result};
use crate::frames::Frame;

/// One demonstration: a sampled trajectory and the task parameters it was recorded for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Demonstration {
    /// Samples as rows `[t, x_1, …, x_d]` (time first; 2-D or 3-D positions, or any outputs).
    #[serde(with = "mp_gmm::serde_matrix::one")]
    pub samples: DMatrix<f64>,
    /// Task parameters `Q` (e.g. a frame's position and orientation; encode an angle as
    /// `cos, sin`, never raw, so that the GP's stationary kernel sees no wrap-around).
    pub task: Vec<f64>,
    /// Explicit frames of this demonstration (optional; the same number in the whole library),
    /// e.g. the manifest's TP-GMM frames. A frame that is the same in every demonstration (a
    /// fixed start frame) is a candidate for Θ ([`FramePolicy`](crate::FramePolicy)); the task
    /// frame itself comes from [`LibraryParams::task_frame`](crate::LibraryParams::task_frame).
    #[serde(default)]
    pub frames: Vec<Frame>,
    /// The tool's orientation per sample, unit quaternions `[w, x, y, z]` in the base frame
    /// (optional; all or none of a library's demonstrations): learned, fused and predicted with
    /// the positions ([`OrientationCodec`](crate::OrientationCodec)). Normalised and made
    /// sign-continuous when the library is trained (`q` and `−q` are one rotation).
    #[serde(default)]
    pub orientation: Option<Vec<[f64; 4]>>,
}

impl Demonstration {
    /// A demonstration from its samples (rows `[t, x…]`) and task parameters.
    pub fn new(samples: DMatrix<f64>, task: Vec<f64>) -> Self {
        Self {
            samples,
            task,
            frames: Vec::new(),
            orientation: None,
        }
    }

    /// A demonstration with explicit frames.
    pub fn with_frames(samples: DMatrix<f64>, task: Vec<f64>, frames: Vec<Frame>) -> Self {
        Self {
            samples,
            task,
            frames,
            orientation: None,
        }
    }

    /// With the tool's orientation per sample (`[w, x, y, z]`, one per sample row).
    pub fn with_orientation(mut self, quats: Vec<[f64; 4]>) -> Self {
        self.orientation = Some(quats);
        self
    }
}

/// A movement-primitive dataset: a few demonstrations of one primitive; one GP expert each.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    /// The demonstrations (at least 2 for training).
    pub demos: Vec<Demonstration>,
}

impl Dataset {
    /// A dataset from its demonstrations (validated when the library is trained).
    pub fn new(demos: Vec<Demonstration>) -> Self {
        Self { demos }
    }

    /// Number of demonstrations.
    pub fn n_demos(&self) -> usize {
        self.demos.len()
    }
}

/// Shapes every demonstration of a library must share.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Dims {
    /// Columns of a sample row, `1 + n_outputs` (time first).
    pub dim: usize,
    /// Length of the task-parameter vector `Q`.
    pub task_dim: usize,
}

impl Dims {
    /// Trajectory outputs per time step (`dim − 1`).
    pub fn n_outputs(&self) -> usize {
        self.dim - 1
    }
}

/// Checks one dataset against `dims` (or fixes `dims` from its first demonstration).
pub(crate) fn validate_dataset(
    index: usize,
    dataset: &Dataset,
    dims: &mut Option<Dims>,
    n_components: usize,
) -> Result<()> {
    if dataset.demos.len() < 2 {
        return Err(FrameworkError::TooFewDemos {
            dataset: index,
            n_demos: dataset.demos.len(),
        });
    }
    for (demo, d) in dataset.demos.iter().enumerate() {
        let (n_rows, n_cols) = d.samples.shape();
        if n_cols < 2 || n_rows < n_components.max(2) {
            return Err(FrameworkError::DemoTooSmall {
                dataset: index,
                demo,
                n_rows,
                n_cols,
                n_components,
            });
        }
        let here = Dims {
            dim: n_cols,
            task_dim: d.task.len(),
        };
        let expected = *dims.get_or_insert(here);
        for (what, e, g) in [
            ("sample columns", expected.dim, here.dim),
            ("task parameters", expected.task_dim, here.task_dim),
        ] {
            if e != g {
                return Err(FrameworkError::DimMismatch {
                    what,
                    dataset: index,
                    demo,
                    expected: e,
                    got: g,
                });
            }
        }
        if here.task_dim == 0 {
            return Err(FrameworkError::DimMismatch {
                what: "task parameters",
                dataset: index,
                demo,
                expected: 1,
                got: 0,
            });
        }
        check_finite("samples", index, demo, d.samples.as_slice())?;
        check_finite("task", index, demo, &d.task)?;
        if let Some(q) = &d.orientation {
            unit_orientations(q, n_rows, index, demo)?;
        }
    }
    Ok(())
}

/// The demonstration's orientations as unit quaternions (normalised, made sign-continuous):
/// one per sample row, each finite and unit within [`mp_gmm::manifold::UNIT_NORM_TOL`].
pub(crate) fn unit_orientations(
    quats: &[[f64; 4]],
    n_rows: usize,
    dataset: usize,
    demo: usize,
) -> Result<Vec<mp_gmm::manifold::Quat>> {
    let err = |reason: String| FrameworkError::Orientation {
        dataset,
        demo,
        reason,
    };
    if quats.len() != n_rows {
        return Err(err(format!(
            "{} orientations for {n_rows} samples",
            quats.len()
        )));
    }
    let mut qs = mp_gmm::manifold::normalize_quats(quats, mp_gmm::manifold::UNIT_NORM_TOL)
        .map_err(|e| err(format!("sample {e}")))?;
    mp_gmm::manifold::make_continuous(&mut qs);
    Ok(qs)
}

/// All or none of the datasets' demonstrations have orientations: `Some(true)` if all do,
/// `Some(false)` if none does, or [`FrameworkError::Orientation`] naming the first one that
/// differs from the first demonstration (`first`: index of `datasets[0]` in the library).
pub(crate) fn orientation_presence(datasets: &[Dataset], first: usize) -> Result<bool> {
    let mut want = None;
    for (i, set) in datasets.iter().enumerate() {
        for (j, d) in set.demos.iter().enumerate() {
            let has = d.orientation.is_some();
            if *want.get_or_insert(has) != has {
                return Err(FrameworkError::Orientation {
                    dataset: first + i,
                    demo: j,
                    reason: if has {
                        "has orientations where the first demonstration has none".into()
                    } else {
                        "has no orientations where the first demonstration has them".into()
                    },
                });
            }
        }
    }
    Ok(want.unwrap_or(false))
}

/// [`FrameworkError::NonFinite`] for the first NaN/inf in `values`.
pub(crate) fn check_finite(
    what: &'static str,
    dataset: usize,
    demo: usize,
    values: &[f64],
) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(FrameworkError::NonFinite {
            what,
            dataset,
            demo,
            index,
            value: values[index],
        }),
    }
}
