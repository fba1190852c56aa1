//! Library manifests: which datasets, which demonstration files, each demonstration's task
//! parameters and (for the TP-GMM baseline) its frames. TOML or JSON; see `docs/formats.md`.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::table::{Table, read_table};
use crate::error::{MpfuseError, Result};

/// The newest manifest format version this build reads.
pub const MANIFEST_VERSION: u32 = 1;

/// A task frame for the TP-GMM baseline: an affine transform `x ↦ A x + b` of positions.
///
/// `position` is `b` (2 or 3 values). The rotation `A` is given by exactly one of `yaw` (radians,
/// about z), `quaternion` (`[w, x, y, z]`, 3-D only, normalised on use) or `matrix` (row-major,
/// any invertible matrix); none means the identity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[non_exhaustive]
pub struct FrameSpec {
    /// Origin of the frame (`b`), in the demonstrations' units.
    pub position: Vec<f64>,
    /// Rotation about z in radians.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw: Option<f64>,
    /// Rotation as a unit quaternion `[w, x, y, z]` (3-D).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quaternion: Option<[f64; 4]>,
    /// A general matrix `A`, row-major (`dim` rows of `dim` values).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub matrix: Option<Vec<Vec<f64>>>,
}

impl FrameSpec {
    /// A frame at `position` without rotation.
    pub fn at(position: Vec<f64>) -> Self {
        Self {
            position,
            yaw: None,
            quaternion: None,
            matrix: None,
        }
    }

    /// A frame at `position` rotated by `yaw` radians about z.
    pub fn with_yaw(position: Vec<f64>, yaw: f64) -> Self {
        Self {
            yaw: Some(yaw),
            ..Self::at(position)
        }
    }

    /// A frame with a general matrix `A` (row-major) at `position`.
    pub fn with_matrix(position: Vec<f64>, matrix: Vec<Vec<f64>>) -> Self {
        Self {
            matrix: Some(matrix),
            ..Self::at(position)
        }
    }

    /// The frame's `(A, b)` with `A` row-major `dim × dim`.
    ///
    /// # Errors
    /// A message if the parts are inconsistent (wrong lengths, a zero quaternion, two rotations).
    pub fn affine(&self) -> std::result::Result<(Vec<Vec<f64>>, Vec<f64>), String> {
        let dim = self.position.len();
        if !(2..=3).contains(&dim) {
            return Err(format!("frame position has {dim} values, expected 2 or 3"));
        }
        let given = [
            self.yaw.is_some(),
            self.quaternion.is_some(),
            self.matrix.is_some(),
        ];
        if given.iter().filter(|g| **g).count() > 1 {
            return Err("give at most one of `yaw`, `quaternion`, `matrix`".into());
        }
        let mut a: Vec<Vec<f64>> = (0..dim)
            .map(|i| (0..dim).map(|j| f64::from(u8::from(i == j))).collect())
            .collect();
        if let Some(yaw) = self.yaw {
            let (s, c) = yaw.sin_cos();
            a[0][0] = c;
            a[0][1] = -s;
            a[1][0] = s;
            a[1][1] = c;
        } else if let Some(q) = self.quaternion {
            if dim != 3 {
                return Err("`quaternion` needs a 3-D `position`".into());
            }
            a = super::trajectory::quat_to_matrix(q).ok_or("quaternion has zero norm")?;
        } else if let Some(m) = &self.matrix {
            if m.len() != dim || m.iter().any(|r| r.len() != dim) {
                return Err(format!("`matrix` must be {dim}×{dim}"));
            }
            a = m.clone();
        }
        if a.iter()
            .flatten()
            .chain(&self.position)
            .any(|v| !v.is_finite())
        {
            return Err("frame has a non-finite value".into());
        }
        Ok((a, self.position.clone()))
    }
}

/// The declared mapping from a task vector to its task frame (the framework's
/// [`TaskFrameMap`](mp_framework::TaskFrameMap)), e.g.
/// `task_frame = { position = [0, 1], yaw = [2, 3] }`: the frame's origin is
/// `(Q[0], Q[1], 0) × position_scale`, its yaw `atan2(Q[3], Q[2])`. With it, Θ is written in task
/// frames and `predict --task` needs nothing else.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskFrameSpec {
    /// Index in `task` of each origin coordinate (at most the number of positions).
    pub position: Vec<usize>,
    /// `[cos_index, sin_index]` of the yaw, if it is given as a unit vector.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw: Option<[usize; 2]>,
    /// Index of the yaw if it is given as an angle (exclusive with `yaw`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_angle: Option<usize>,
    /// Whether `yaw_angle` is in degrees (default radians).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub yaw_degrees: bool,
    /// Factor from the task's position units to the demonstrations' (default 1; 0.001 for a
    /// task in mm and trajectories in m).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub position_scale: f64,
}

fn one() -> f64 {
    1.0
}

fn is_one(v: &f64) -> bool {
    *v == 1.0
}

impl TaskFrameSpec {
    /// The framework's map.
    ///
    /// # Errors
    /// A message if both `yaw` and `yaw_angle` are given.
    pub fn map(&self) -> std::result::Result<mp_framework::TaskFrameMap, String> {
        use mp_framework::Orientation;
        let orientation = match (self.yaw, self.yaw_angle) {
            (Some(_), Some(_)) => return Err("give `yaw` or `yaw_angle`, not both".into()),
            (Some([cos, sin]), None) => Orientation::CosSin { cos, sin },
            (None, Some(index)) => Orientation::Angle {
                index,
                degrees: self.yaw_degrees,
            },
            (None, None) => Orientation::None,
        };
        Ok(
            mp_framework::TaskFrameMap::new(self.position.clone(), orientation)
                .with_position_scale(self.position_scale),
        )
    }
}

/// One demonstration in a manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[non_exhaustive]
pub struct DemoSpec {
    /// The demonstration file (CSV or `.npy`); relative paths resolve against the manifest's folder.
    pub file: PathBuf,
    /// The demonstration's task parameters Q (same length in the whole library).
    pub task: Vec<f64>,
    /// Its frames for the TP-GMM baseline (same count in the whole library; may be omitted).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub frames: Vec<FrameSpec>,
}

/// One movement-primitive dataset: a name and its demonstrations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[non_exhaustive]
pub struct DatasetSpec {
    /// A name unique in the library.
    pub name: String,
    /// Its demonstrations.
    pub demos: Vec<DemoSpec>,
}

/// A library manifest, as parsed (paths already resolved against the manifest's folder).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[non_exhaustive]
pub struct Manifest {
    /// Format version (currently 1).
    pub format: u32,
    /// An optional library name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Optional names of the task parameters (documentation; its length must match every `task`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub task_names: Vec<String>,
    /// Column names for `.npy` files, which have none (default `t, x, y[, z]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub npy_columns: Option<Vec<String>>,
    /// Which task parameters form the task frame's yaw as `[cos_index, sin_index]` (0-based), used
    /// for the orientation of exported RAPID targets.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task_yaw: Option<[usize; 2]>,
    /// The task frame as a function of the task vector (see [`TaskFrameSpec`]); used to write
    /// Θ in task frames. `task_yaw` alone still works for RAPID export.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task_frame: Option<TaskFrameSpec>,
    /// Names of the tool-orientation columns, a unit quaternion `w, x, y, z` (default
    /// `qw, qx, qy, qz`, found by name); checked, normalised and made sign-continuous on load
    /// ([`super::Orientations`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation_columns: Option<[String; 4]>,
    /// The datasets.
    pub datasets: Vec<DatasetSpec>,
}

/// A demonstration with its data loaded.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct ManifestDemo {
    /// What the manifest says about it.
    pub spec: DemoSpec,
    /// Its `t, x, y[, z]` columns.
    pub table: Table,
    /// Its tool orientation, if the file has orientation columns.
    pub orientation: Option<super::Orientations>,
}

/// A dataset with its demonstrations loaded.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct ManifestDataset {
    /// The dataset's name.
    pub name: String,
    /// Its demonstrations, in manifest order.
    pub demos: Vec<ManifestDemo>,
}

impl Manifest {
    /// Parses a manifest from text (`json = true` for JSON, else TOML) and validates it; relative
    /// demonstration paths are resolved against `base_dir`.
    ///
    /// # Errors
    /// [`MpfuseError::Manifest`] (with `path` in the message) for syntax errors, unknown fields, a
    /// newer format, an empty library or dataset, duplicate names, task vectors or frame lists of
    /// inconsistent lengths, or non-finite numbers.
    pub fn parse(text: &str, json: bool, path: &Path, base_dir: &Path) -> Result<Manifest> {
        let bad = |message: String| MpfuseError::Manifest {
            path: path.to_path_buf(),
            message,
        };
        let mut m: Manifest = if json {
            serde_json::from_str(text).map_err(|e| bad(e.to_string()))?
        } else {
            toml::from_str(text).map_err(|e| bad(e.to_string().trim_end().to_string()))?
        };
        if m.format == 0 || m.format > MANIFEST_VERSION {
            return Err(bad(format!(
                "format {} is not supported (this build reads format {MANIFEST_VERSION})",
                m.format
            )));
        }
        if m.datasets.is_empty() {
            return Err(bad("the library has no datasets".into()));
        }
        let n_task = m
            .datasets
            .iter()
            .flat_map(|d| &d.demos)
            .map(|d| d.task.len())
            .next();
        let n_frames = m
            .datasets
            .iter()
            .flat_map(|d| &d.demos)
            .map(|d| d.frames.len())
            .next();
        if !m.task_names.is_empty() && n_task.is_some_and(|n| n != m.task_names.len()) {
            return Err(bad(format!(
                "`task_names` has {} names but tasks have {} values",
                m.task_names.len(),
                n_task.unwrap_or(0)
            )));
        }
        for (i, ds) in m.datasets.iter_mut().enumerate() {
            if ds.name.is_empty() {
                return Err(bad(format!("dataset {} has an empty name", i + 1)));
            }
            if ds.demos.is_empty() {
                return Err(bad(format!("dataset `{}` has no demonstrations", ds.name)));
            }
            for (j, demo) in ds.demos.iter_mut().enumerate() {
                let at = format!(
                    "dataset `{}`, demo {} ({})",
                    ds.name,
                    j + 1,
                    demo.file.display()
                );
                if demo.task.is_empty() {
                    return Err(bad(format!("{at}: `task` is empty")));
                }
                if Some(demo.task.len()) != n_task {
                    return Err(bad(format!(
                        "{at}: `task` has {} values, the first demonstration has {}",
                        demo.task.len(),
                        n_task.unwrap_or(0)
                    )));
                }
                if demo.task.iter().any(|v| !v.is_finite()) {
                    return Err(bad(format!("{at}: `task` has a non-finite value")));
                }
                if Some(demo.frames.len()) != n_frames {
                    return Err(bad(format!(
                        "{at}: {} frames, the first demonstration has {}",
                        demo.frames.len(),
                        n_frames.unwrap_or(0)
                    )));
                }
                for (f, frame) in demo.frames.iter().enumerate() {
                    frame
                        .affine()
                        .map_err(|e| bad(format!("{at}: frame {}: {e}", f + 1)))?;
                }
                if demo.file.is_relative() {
                    demo.file = base_dir.join(&demo.file);
                }
            }
        }
        for (i, ds) in m.datasets.iter().enumerate() {
            if m.datasets[..i].iter().any(|o| o.name == ds.name) {
                return Err(bad(format!("duplicate dataset name `{}`", ds.name)));
            }
        }
        if let Some(yaw) = m.task_yaw
            && yaw.iter().any(|&i| n_task.is_some_and(|n| i >= n))
        {
            return Err(bad(format!(
                "`task_yaw` {yaw:?} is out of range for tasks of {} values",
                n_task.unwrap_or(0)
            )));
        }
        if let Some(tf) = &m.task_frame {
            let map = tf.map().map_err(|e| bad(format!("task_frame: {e}")))?;
            let n_out = 3; // outputs are known once the files are read; the framework re-checks
            map.validate(n_task.unwrap_or(0), n_out)
                .map_err(|e| bad(format!("task_frame: {e}")))?;
        }
        Ok(m)
    }

    /// Reads and validates the manifest at `path` (`.json` → JSON, anything else → TOML).
    ///
    /// # Errors
    /// [`MpfuseError::Io`] or as [`Manifest::parse`].
    pub fn load(path: impl AsRef<Path>) -> Result<Manifest> {
        let path = path.as_ref();
        let text = super::read_text(path)?;
        let json = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("json"));
        let base = path.parent().unwrap_or(Path::new("."));
        Self::parse(&text, json, path, base)
    }

    /// The length of every task vector.
    pub fn task_len(&self) -> usize {
        self.datasets[0].demos[0].task.len()
    }

    /// The number of frames per demonstration (0 if the manifest gives none).
    pub fn n_frames(&self) -> usize {
        self.datasets[0].demos[0].frames.len()
    }

    /// The demonstration files that have the orientation columns (read from their headers
    /// only; `.npy` files by [`Manifest::npy_columns`]).
    ///
    /// # Errors
    /// [`MpfuseError::Io`] or [`MpfuseError::Csv`] for a file whose header cannot be read.
    pub fn orientation_files(&self) -> Result<Vec<std::path::PathBuf>> {
        let names: Vec<String> = match &self.orientation_columns {
            Some(n) => n.to_vec(),
            None => super::ORIENTATION_COLUMNS.map(String::from).to_vec(),
        };
        let mut out = Vec::new();
        for spec in self.datasets.iter().flat_map(|d| &d.demos) {
            let columns: Vec<String> = if spec
                .file
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("npy"))
            {
                self.npy_columns.clone().unwrap_or_default()
            } else {
                let file =
                    std::fs::File::open(&spec.file).map_err(|e| MpfuseError::io(&spec.file, e))?;
                let mut r = csv::ReaderBuilder::new()
                    .has_headers(true)
                    .trim(csv::Trim::All)
                    .comment(Some(b'#'))
                    .from_reader(file);
                r.headers()
                    .map_err(|e| MpfuseError::Csv {
                        path: spec.file.clone(),
                        line: 1,
                        message: e.to_string(),
                    })?
                    .iter()
                    .map(str::to_string)
                    .collect()
            };
            if names.iter().any(|n| columns.contains(n)) {
                out.push(spec.file.clone());
            }
        }
        Ok(out)
    }

    /// Loads every demonstration's `t, x, y[, z]` columns.
    ///
    /// # Errors
    /// As [`read_table`], plus [`MpfuseError::Columns`] if the columns are missing, time does not
    /// increase, or demonstrations of the library differ in dimension.
    pub fn load_demos(&self) -> Result<Vec<ManifestDataset>> {
        self.load_datasets(0..self.datasets.len())
    }

    /// [`Manifest::load_demos`] for the datasets `range` only (a shard's, read where it
    /// trains).
    ///
    /// # Errors
    /// As [`Manifest::load_demos`]; [`MpfuseError::Invalid`] for a range outside the manifest.
    pub fn load_datasets(&self, range: std::ops::Range<usize>) -> Result<Vec<ManifestDataset>> {
        let Some(specs) = self.datasets.get(range.clone()) else {
            return Err(MpfuseError::Invalid {
                message: format!(
                    "datasets {range:?} of a manifest of {}",
                    self.datasets.len()
                ),
            });
        };
        let mut dim = None;
        specs
            .iter()
            .map(|ds| {
                let demos = ds
                    .demos
                    .iter()
                    .map(|spec| {
                        let full = read_table(&spec.file, self.npy_columns.as_deref())?;
                        let table = full.demonstration()?;
                        table.check_time_increasing()?;
                        let orientation = full.orientation(self.orientation_columns.as_ref())?;
                        match dim {
                            None => dim = Some(table.n_cols()),
                            Some(d) if d != table.n_cols() => {
                                return Err(MpfuseError::Columns {
                                    path: spec.file.clone(),
                                    message: format!(
                                        "{} columns ({}), but earlier demonstrations have {d}",
                                        table.n_cols(),
                                        table.columns.join(",")
                                    ),
                                });
                            }
                            Some(_) => {}
                        }
                        Ok(ManifestDemo {
                            spec: spec.clone(),
                            table,
                            orientation,
                        })
                    })
                    .collect::<Result<Vec<_>>>()?;
                Ok(ManifestDataset {
                    name: ds.name.clone(),
                    demos,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests;
