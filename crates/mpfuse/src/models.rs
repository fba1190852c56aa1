//! What the model files hold: each algorithm crate's model plus the little metadata the command
//! line needs (column names, time range), and conversions from the file types of [`crate::io`].

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{MpfuseError, Result};
use crate::io::{FrameSpec, ModelPayload, PayloadKind, Table};

/// A fitted GMM with the names of its data columns and the range of its first (time) column.
///
/// Decoding (from a model file or a JSON export) checks [`GmmModel::validate`]: a file whose
/// names do not fit the mixture is a decode error, not a model that panics later.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GmmModelRaw")]
pub struct GmmModel {
    /// Column names of the data it was fitted on (`t, x, y…`).
    pub columns: Vec<String>,
    /// Minimum and maximum of column 0 in the data: the default GMR time range.
    pub input_range: [f64; 2],
    /// The mixture.
    pub gmm: mp_gmm::Gmm,
}

impl ModelPayload for GmmModel {
    const KIND: PayloadKind = PayloadKind::Gmm;
}

/// What a `GmmModel` decodes from, before its cross-field check.
#[derive(Deserialize)]
struct GmmModelRaw {
    columns: Vec<String>,
    input_range: [f64; 2],
    gmm: mp_gmm::Gmm,
}

impl TryFrom<GmmModelRaw> for GmmModel {
    type Error = String;
    fn try_from(r: GmmModelRaw) -> std::result::Result<Self, String> {
        let m = GmmModel {
            columns: r.columns,
            input_range: r.input_range,
            gmm: r.gmm,
        };
        m.validate()?;
        Ok(m)
    }
}

impl GmmModel {
    /// Checks the cross-field invariants: one valid column name per mixture dimension (see
    /// [`crate::io::Trajectory::validate`] for the naming rules) and a finite, ordered
    /// `input_range`.
    ///
    /// # Errors
    /// A message naming the first inconsistency.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let what = "inconsistent GMM model";
        check_names(what, &self.columns, self.gmm.dim(), "mixture dimensions")?;
        check_range(what, self.input_range)
    }

    /// GMR of dimensions `1..` on dimension 0 (time) at `n_steps` times from `from` to `to`
    /// (default: the model's `input_range`): what `mpfuse gmm regress` writes.
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] for `n_steps = 0`, non-finite bounds or a one-dimensional
    /// mixture; GMR errors of [`mp_gmm::Gmr::predict_batch`].
    pub fn regress(
        &self,
        from: Option<f64>,
        to: Option<f64>,
        n_steps: usize,
    ) -> Result<crate::io::Trajectory> {
        let lo = from.unwrap_or(self.input_range[0]);
        let hi = to.unwrap_or(self.input_range[1]);
        if n_steps == 0 || !lo.is_finite() || !hi.is_finite() {
            return Err(MpfuseError::Invalid {
                message: format!(
                    "GMR needs at least one step and finite bounds, got {n_steps} steps from {lo} to {hi}"
                ),
            });
        }
        if self.gmm.dim() < 2 {
            return Err(MpfuseError::Invalid {
                message:
                    "GMR on time needs a mixture of at least 2 dimensions (time and a position)"
                        .into(),
            });
        }
        let t = linspace(lo, hi, n_steps);
        let gmr = self.gmm.gmr(&[0])?;
        let inputs = DMatrix::from_column_slice(t.len(), 1, &t);
        let batch = gmr.predict_batch(&inputs)?;
        crate::io::Trajectory::from_row_major(
            self.columns[1..].to_vec(),
            t,
            batch.means_row_major(),
            batch.covs_row_major(),
        )
    }

    /// A JSON summary (for `mpfuse inspect`).
    pub fn summary(&self) -> serde_json::Value {
        serde_json::json!({
            "columns": self.columns, "n_components": self.gmm.n_components(), "dim": self.gmm.dim(),
            "weights": self.gmm.weights(), "input_range": self.input_range,
        })
    }
}

/// A fitted GP with the names of its input and output columns.
///
/// Decoding checks [`GpModel::validate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GpModelRaw")]
pub struct GpModel {
    /// Names of the input columns.
    pub input_columns: Vec<String>,
    /// Names of the output columns.
    pub output_columns: Vec<String>,
    /// The GP.
    pub gp: mp_gp::Gp,
}

impl ModelPayload for GpModel {
    const KIND: PayloadKind = PayloadKind::Gp;
}

/// What a `GpModel` decodes from, before its cross-field check.
#[derive(Deserialize)]
struct GpModelRaw {
    input_columns: Vec<String>,
    output_columns: Vec<String>,
    gp: mp_gp::Gp,
}

impl TryFrom<GpModelRaw> for GpModel {
    type Error = String;
    fn try_from(r: GpModelRaw) -> std::result::Result<Self, String> {
        let m = GpModel {
            input_columns: r.input_columns,
            output_columns: r.output_columns,
            gp: r.gp,
        };
        m.validate()?;
        Ok(m)
    }
}

impl GpModel {
    /// Checks the cross-field invariants: one valid name per GP input and per GP output.
    ///
    /// # Errors
    /// A message naming the first inconsistency.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let what = "inconsistent GP model";
        check_names(what, &self.input_columns, self.gp.n_inputs(), "GP inputs")?;
        check_names(
            what,
            &self.output_columns,
            self.gp.n_outputs(),
            "GP outputs",
        )
    }

    /// A JSON summary (for `mpfuse inspect`).
    pub fn summary(&self) -> serde_json::Value {
        serde_json::json!({
            "inputs": self.input_columns, "outputs": self.output_columns,
            "n_samples": self.gp.n_samples(), "kernel": format!("{:?}", self.gp.kernel()),
            "log_marginal_likelihood": self.gp.log_marginal_likelihood(),
        })
    }
}

/// A fitted TP-GMM with its column names and time range.
///
/// Decoding checks [`TpGmmModel::validate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TpGmmModelRaw")]
pub struct TpGmmModel {
    /// Column names (`t, x, y[, z]`).
    pub columns: Vec<String>,
    /// Time range of the demonstrations.
    pub input_range: [f64; 2],
    /// The model.
    pub model: mp_tpgmm::TpGmm,
}

impl ModelPayload for TpGmmModel {
    const KIND: PayloadKind = PayloadKind::TpGmm;
}

/// What a `TpGmmModel` decodes from, before its cross-field check.
#[derive(Deserialize)]
struct TpGmmModelRaw {
    columns: Vec<String>,
    input_range: [f64; 2],
    model: mp_tpgmm::TpGmm,
}

impl TryFrom<TpGmmModelRaw> for TpGmmModel {
    type Error = String;
    fn try_from(r: TpGmmModelRaw) -> std::result::Result<Self, String> {
        let m = TpGmmModel {
            columns: r.columns,
            input_range: r.input_range,
            model: r.model,
        };
        m.validate()?;
        Ok(m)
    }
}

impl TpGmmModel {
    /// Checks the cross-field invariants: one valid column name per model dimension (time and
    /// at least one position) and a finite, ordered `input_range`.
    ///
    /// # Errors
    /// A message naming the first inconsistency.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let what = "inconsistent TP-GMM model";
        if self.model.dim() < 2 {
            return Err(format!(
                "{what}: dimension {} (time and at least one position needed)",
                self.model.dim()
            ));
        }
        check_names(what, &self.columns, self.model.dim(), "model dimensions")?;
        check_range(what, self.input_range)
    }

    /// A task frame for this model from command-line values: `x, y, yaw` for a planar model
    /// (dimension 3: time, x, y) or `x, y, z, qw, qx, qy, qz` for a spatial one (dimension 4).
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] for the wrong number of values, a non-finite value, a zero
    /// quaternion or a model that is neither planar nor spatial.
    pub fn frame(&self, v: &[f64]) -> Result<mp_tpgmm::Frame> {
        let invalid = |message: String| MpfuseError::Invalid { message };
        if v.iter().any(|x| !x.is_finite()) {
            return Err(invalid(format!("frame values {v:?} are not all finite")));
        }
        match (v.len(), self.model.dim()) {
            (3, 3) => Ok(mp_tpgmm::Frame::planar([v[0], v[1]], v[2])),
            (7, 4) => {
                let q = nalgebra::Quaternion::new(v[3], v[4], v[5], v[6]);
                if q.norm().is_nan() || q.norm() <= 1e-12 {
                    return Err(invalid("frame quaternion has zero norm".into()));
                }
                let r = nalgebra::UnitQuaternion::from_quaternion(q)
                    .to_rotation_matrix()
                    .into_inner();
                Ok(mp_tpgmm::Frame::spatial_from_matrix([v[0], v[1], v[2]], &r))
            }
            (n, 3) => Err(invalid(format!(
                "{n} values; this model is 2-D and needs x,y,yaw"
            ))),
            (n, 4) => Err(invalid(format!(
                "{n} values; this model is 3-D and needs x,y,z,qw,qx,qy,qz"
            ))),
            (_, d) => Err(invalid(format!(
                "frames from x,y,yaw or x,y,z,qw,qx,qy,qz need a 2-D or 3-D model, this one has {} positions",
                d - 1
            ))),
        }
    }

    /// Reproduction for `frames` at `n_steps` times over the model's `input_range`: what
    /// `mpfuse tpgmm reproduce` writes.
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] for `n_steps = 0`; the TP-GMM's reproduction errors (e.g. a
    /// wrong number of frames).
    pub fn reproduce_trajectory(
        &self,
        frames: &[mp_tpgmm::Frame],
        n_steps: usize,
    ) -> Result<crate::io::Trajectory> {
        if n_steps == 0 {
            return Err(MpfuseError::Invalid {
                message: "reproduction needs at least one step".into(),
            });
        }
        let t = linspace(self.input_range[0], self.input_range[1], n_steps);
        let rep = self.model.reproduce(frames, &t)?;
        let n_out = rep.n_out();
        let mut means = Vec::with_capacity(rep.n_steps() * n_out);
        let mut covs = Vec::with_capacity(rep.n_steps() * n_out * n_out);
        for s in 0..rep.n_steps() {
            means.extend(rep.mean(s).iter());
            let c = rep.cov(s);
            for i in 0..n_out {
                covs.extend((0..n_out).map(|j| c[(i, j)]));
            }
        }
        crate::io::Trajectory::from_row_major(self.columns[1..].to_vec(), t, &means, &covs)
    }

    /// A JSON summary (for `mpfuse inspect`).
    pub fn summary(&self) -> serde_json::Value {
        serde_json::json!({
            "columns": self.columns, "n_components": self.model.n_components(),
            "n_frames": self.model.n_frames(), "dim": self.model.dim(), "input_range": self.input_range,
        })
    }
}

/// Checks that `names` has `n` valid, distinct CSV column names.
fn check_names(
    what: &str,
    names: &[String],
    n: usize,
    of: &str,
) -> std::result::Result<(), String> {
    if names.len() != n {
        return Err(format!("{what}: {} column names for {n} {of}", names.len()));
    }
    crate::io::check_column_names(names).map_err(|e| format!("{what}: {e}"))
}

/// Checks that a time range is finite and ordered.
fn check_range(what: &str, r: [f64; 2]) -> std::result::Result<(), String> {
    if r.iter().all(|v| v.is_finite()) && r[0] <= r[1] {
        Ok(())
    } else {
        Err(format!(
            "{what}: input range {r:?} is not finite and ordered"
        ))
    }
}

/// A table as an `n_rows × n_cols` matrix (one sample per row), the layout the algorithm crates take.
pub fn table_matrix(table: &Table) -> DMatrix<f64> {
    DMatrix::from_row_slice(table.n_rows(), table.n_cols(), &table.data)
}

/// Minimum and maximum of column `col` of a table.
pub fn column_range(table: &Table, col: usize) -> [f64; 2] {
    (0..table.n_rows())
        .map(|r| table.row(r)[col])
        .fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], v| {
            [lo.min(v), hi.max(v)]
        })
}

/// A manifest frame as a time-driven TP-GMM frame (`A = blockdiag(1, A_x)`, `b = [0, b_x]`).
///
/// # Errors
/// [`MpfuseError::Invalid`] if the frame is inconsistent or its dimension is not `dim - 1`.
pub fn tp_frame(spec: &FrameSpec, dim: usize) -> Result<mp_tpgmm::Frame> {
    let (a_x, b_x) = spec
        .affine()
        .map_err(|message| MpfuseError::Invalid { message })?;
    if b_x.len() + 1 != dim {
        return Err(MpfuseError::Invalid {
            message: format!(
                "a frame of dimension {} for demonstrations with {} position columns",
                b_x.len(),
                dim - 1
            ),
        });
    }
    let mut a = DMatrix::identity(dim, dim);
    let mut b = DVector::zeros(dim);
    for i in 0..dim - 1 {
        b[i + 1] = b_x[i];
        for j in 0..dim - 1 {
            a[(i + 1, j + 1)] = a_x[i][j];
        }
    }
    Ok(mp_tpgmm::Frame::new(a, b))
}

/// `n` equally spaced values from `lo` to `hi` inclusive (`[lo]` for `n = 1`).
pub fn linspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    match n {
        0 => Vec::new(),
        1 => vec![lo],
        _ => (0..n)
            .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
            .collect(),
    }
}

/// `params` with the manifest's task frame, unless they give one.
///
/// # Errors
/// [`mp_framework::FrameworkError::InvalidFrame`] for an invalid manifest task frame.
pub fn with_manifest_frame(
    params: &mp_framework::LibraryParams,
    manifest: &crate::io::Manifest,
) -> Result<mp_framework::LibraryParams> {
    let mut params = params.clone();
    if params.task_frame.is_none()
        && let Some(tf) = &manifest.task_frame
    {
        params.task_frame =
            Some(
                tf.map()
                    .map_err(|reason| mp_framework::FrameworkError::InvalidFrame {
                        reason: format!("manifest task_frame: {reason}"),
                    })?,
            );
    }
    Ok(params)
}

/// The loaded demonstrations as arrays ([`DemoArrays`]), per dataset.
pub fn manifest_arrays(loaded: &[crate::io::ManifestDataset]) -> Vec<Vec<DemoArrays>> {
    loaded
        .iter()
        .map(|ds| {
            ds.demos
                .iter()
                .map(|d| {
                    (
                        table_matrix(&d.table),
                        d.spec.task.clone(),
                        d.spec.frames.clone(),
                    )
                })
                .collect()
        })
        .collect()
}

/// The manifest's demonstrations as the framework's datasets, with their explicit frames where
/// they are rigid (a frame given as a general matrix serves TP-GMM only; if any demonstration's
/// frame `j` is not rigid, frame `j` is left out for all of them).
pub fn framework_datasets(loaded: &[crate::io::ManifestDataset]) -> Vec<mp_framework::Dataset> {
    with_orientations(framework_datasets_of(manifest_arrays(loaded)), loaded)
}

/// `datasets` (built from `loaded`, in its order) with each demonstration's tool orientation
/// from its file's orientation columns, where it has them (issue 21).
pub fn with_orientations(
    mut datasets: Vec<mp_framework::Dataset>,
    loaded: &[crate::io::ManifestDataset],
) -> Vec<mp_framework::Dataset> {
    for (set, l) in datasets.iter_mut().zip(loaded) {
        for (demo, m) in set.demos.iter_mut().zip(&l.demos) {
            demo.orientation = m.orientation.as_ref().map(|o| o.quats.clone());
        }
    }
    datasets
}

/// One demonstration as arrays: samples `[t, x…]`, task parameters Q and its frames as a
/// manifest writes them.
pub type DemoArrays = (DMatrix<f64>, Vec<f64>, Vec<FrameSpec>);

/// Demonstrations `(samples, task, frames)` per dataset as the framework's datasets, the frames
/// kept as [`framework_datasets`] keeps a manifest's (the rigid ones), so that arrays and a
/// manifest with the same numbers train the same library.
pub fn framework_datasets_of(datasets: Vec<Vec<DemoArrays>>) -> Vec<mp_framework::Dataset> {
    let rigid = rigid_frames(
        datasets
            .iter()
            .map(|ds| ds.iter().map(|d| d.2.as_slice()).collect::<Vec<_>>()),
    );
    framework_datasets_masked(datasets, &rigid)
}

/// A manifest frame as the framework's rigid frame, if it is one.
fn rigid_frame(f: &FrameSpec) -> Option<mp_framework::Frame> {
    let (a, b) = f.affine().ok()?;
    let n = b.len();
    let r = nalgebra::DMatrix::from_fn(n, n, |i, j| a[i][j]);
    let fr = mp_framework::Frame::new(r, b);
    fr.validate(n).ok().map(|_| fr)
}

/// Which explicit frames a library keeps: frame `j` if it is rigid in every demonstration
/// (given per dataset, per demonstration; the first demonstration's count of frames).
pub fn rigid_frames<'a, D>(datasets: impl IntoIterator<Item = D>) -> Vec<bool>
where
    D: AsRef<[&'a [FrameSpec]]>,
{
    let mut rigid: Option<Vec<bool>> = None;
    for ds in datasets {
        for frames in ds.as_ref() {
            let r = rigid.get_or_insert_with(|| vec![true; frames.len()]);
            for (j, keep) in r.iter_mut().enumerate() {
                *keep = *keep && frames.get(j).and_then(rigid_frame).is_some();
            }
        }
    }
    rigid.unwrap_or_default()
}

/// [`framework_datasets_of`] keeping the frames `rigid` says ([`rigid_frames`] over the whole
/// library: a shard of it keeps the library's frames).
pub fn framework_datasets_masked(
    datasets: Vec<Vec<DemoArrays>>,
    rigid: &[bool],
) -> Vec<mp_framework::Dataset> {
    datasets
        .into_iter()
        .map(|ds| {
            mp_framework::Dataset::new(
                ds.into_iter()
                    .map(|(samples, task, specs)| {
                        let frames = (0..rigid.len())
                            .filter(|&j| rigid[j])
                            .filter_map(|j| specs.get(j).and_then(rigid_frame))
                            .collect();
                        mp_framework::Demonstration::with_frames(samples, task, frames)
                    })
                    .collect(),
            )
        })
        .collect()
}

/// What a trained library file records besides the library itself.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LibraryMeta {
    /// The manifest's library name, if any.
    pub name: Option<String>,
    /// Dataset names, in expert order.
    pub datasets: Vec<String>,
    /// Demonstrations per dataset.
    pub n_demos: Vec<usize>,
    /// Names of the task parameters (may be empty).
    pub task_names: Vec<String>,
    /// Length of the task vector Q.
    pub task_dim: usize,
    /// Indices `[cos, sin]` of the task frame's yaw in Q, if declared.
    pub task_yaw: Option<[usize; 2]>,
    /// Demonstration columns (`t, x, y[, z]`).
    pub columns: Vec<String>,
}

/// A trained library with its metadata: the payload of `PayloadKind::Library` files.
///
/// Decoding checks [`LibraryModel::validate`] (the metadata against the library); build one
/// with [`LibraryModel::new`] (generated names) or [`LibraryModel::with_meta`] (checked).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LibraryModelRaw")]
pub struct LibraryModel {
    /// Names and shapes from the manifest.
    pub meta: LibraryMeta,
    /// The trained experts.
    pub library: mp_framework::Library,
}

impl ModelPayload for LibraryModel {
    const KIND: PayloadKind = PayloadKind::Library;
}

/// What a `LibraryModel` decodes from, before its cross-field check.
#[derive(Deserialize)]
struct LibraryModelRaw {
    meta: LibraryMeta,
    library: mp_framework::Library,
}

impl TryFrom<LibraryModelRaw> for LibraryModel {
    type Error = String;
    fn try_from(r: LibraryModelRaw) -> std::result::Result<Self, String> {
        let m = LibraryModel {
            meta: r.meta,
            library: r.library,
        };
        m.validate()?;
        Ok(m)
    }
}

/// Default position names for `n` outputs: `x, y, z` up to 3, else `y1 … yn`.
fn default_position_names(n: usize) -> Vec<String> {
    if n <= 3 {
        ["x", "y", "z"][..n].iter().map(|s| s.to_string()).collect()
    } else {
        (1..=n).map(|i| format!("y{i}")).collect()
    }
}

impl LibraryModel {
    /// A library with generated metadata: datasets `dataset0 …`, each expert's number of
    /// training demonstrations, no task names, columns `t, x, y[, z]` (or `t, y1 … yn`).
    pub fn new(library: mp_framework::Library) -> Self {
        let dims = library.dims();
        let n_out = dims.dim.saturating_sub(1);
        let mut columns = vec!["t".to_string()];
        columns.extend(default_position_names(n_out));
        let n = library.n_experts();
        LibraryModel {
            meta: LibraryMeta {
                name: None,
                datasets: (0..n).map(|k| format!("dataset{k}")).collect(),
                n_demos: (0..n).map(|k| library.experts()[k].n_samples()).collect(),
                task_names: Vec::new(),
                task_dim: dims.task_dim,
                task_yaw: None,
                columns,
            },
            library,
        }
    }

    /// A library with the given metadata, checked by [`LibraryModel::validate`].
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] naming the first inconsistency.
    pub fn with_meta(meta: LibraryMeta, library: mp_framework::Library) -> Result<Self> {
        let m = LibraryModel { meta, library };
        m.validate()
            .map_err(|message| MpfuseError::Invalid { message })?;
        Ok(m)
    }

    /// Checks the metadata against the library: one valid column name per sample dimension
    /// (time and at least one position), the task length, one dataset name and one
    /// demonstration count per expert, task names (if any) and `task_yaw` within the task.
    ///
    /// # Errors
    /// A message naming the first inconsistency.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let what = "inconsistent library model";
        let (meta, lib) = (&self.meta, &self.library);
        // The library's own invariants (Θ codec vs standardisation, frames, experts vs
        // dimensions) are checked when it is decoded (`Library`'s `TryFrom`); again here so that
        // a library built in memory is held to the same rules.
        lib.validate().map_err(|e| format!("{what}: {e}"))?;
        let dims = lib.dims();
        if dims.dim < 2 {
            return Err(format!(
                "{what}: sample dimension {} (time and at least one position needed)",
                dims.dim
            ));
        }
        check_names(what, &meta.columns, dims.dim, "sample dimensions")?;
        if meta.task_dim != dims.task_dim {
            return Err(format!(
                "{what}: metadata says task vectors of {}, the library was trained on {}",
                meta.task_dim, dims.task_dim
            ));
        }
        let n = lib.n_experts();
        if meta.datasets.len() != n || meta.n_demos.len() != n {
            return Err(format!(
                "{what}: {} dataset names and {} demonstration counts for {n} experts",
                meta.datasets.len(),
                meta.n_demos.len()
            ));
        }
        if !meta.task_names.is_empty() && meta.task_names.len() != meta.task_dim {
            return Err(format!(
                "{what}: {} task names for task vectors of {}",
                meta.task_names.len(),
                meta.task_dim
            ));
        }
        if let Some([c, s]) = meta.task_yaw
            && (c >= meta.task_dim || s >= meta.task_dim || c == s)
        {
            return Err(format!(
                "{what}: task_yaw [{c}, {s}] is not two distinct indices below {}",
                meta.task_dim
            ));
        }
        Ok(())
    }

    /// Fused prediction for task parameters `task` and the trajectory `mpfuse predict` writes:
    /// the band's (when requested) or else the fused GMR trajectory, named after the model's
    /// columns, with the task frame's tool orientation when `task_yaw` is declared.
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] if `task` has the wrong length; the framework's prediction
    /// errors.
    pub fn predict_trajectory(
        &self,
        task: &[f64],
        opts: &mp_framework::PredictOptions,
    ) -> Result<(mp_framework::Prediction, crate::io::Trajectory)> {
        self.check_task(task)?;
        let pred = self.library.predict(task, opts)?;
        let traj = self.trajectory_of(task, &pred)?;
        Ok((pred, traj))
    }

    /// [`MpfuseError::Invalid`] unless `task` has the library's task length.
    pub(crate) fn check_task(&self, task: &[f64]) -> Result<()> {
        if task.len() != self.meta.task_dim {
            return Err(MpfuseError::Invalid {
                message: format!(
                    "the task has {} values, but the library was trained on task vectors of {}{}",
                    task.len(),
                    self.meta.task_dim,
                    if self.meta.task_names.is_empty() {
                        String::new()
                    } else {
                        format!(" ({})", self.meta.task_names.join(", "))
                    }
                ),
            });
        }
        Ok(())
    }

    /// The trajectory `mpfuse predict` writes for the prediction `pred` at `task` (the band's
    /// when requested, else the fused one), named after the model's columns, with the task
    /// frame's tool orientation when `task_yaw` is declared.
    ///
    /// # Errors
    /// A trajectory error if the prediction's dimensions do not match the columns.
    pub fn trajectory_of(
        &self,
        task: &[f64],
        pred: &mp_framework::Prediction,
    ) -> Result<crate::io::Trajectory> {
        let names = &self.meta.columns[1..];
        let (mut traj, learned) = match &pred.band {
            Some(band) => (
                io_trajectory(
                    &mp_framework::Trajectory {
                        times: pred.trajectory.times.clone(),
                        mean: band.mean.clone(),
                        cov: band.cov.clone(),
                        orientation: None,
                    },
                    names,
                )?,
                band.orientation.as_ref(),
            ),
            None => (
                io_trajectory(&pred.trajectory, names)?,
                pred.trajectory.orientation.as_ref(),
            ),
        };
        traj.orientation = self.yaw_of(task).map(crate::io::quat_from_yaw);
        if let Some(o) = learned {
            traj.orientations = o.quats.clone();
            traj.orientation_std = o.angle_std();
        }
        Ok(traj)
    }

    /// Loads the manifest's demonstrations and trains a library on them (one expert per dataset).
    ///
    /// # Errors
    /// IO and format errors of [`crate::io::Manifest::load_demos`], and the framework's errors
    /// (e.g. a dataset with fewer than 2 demonstrations).
    pub fn train(
        manifest: &crate::io::Manifest,
        params: &mp_framework::LibraryParams,
    ) -> Result<Self> {
        Self::train_with_progress(manifest, params, &|_| {})
    }

    /// [`LibraryModel::train`] reporting progress ([`mp_framework::Library::train_with_progress`]).
    ///
    /// # Errors
    /// As [`LibraryModel::train`].
    pub fn train_with_progress(
        manifest: &crate::io::Manifest,
        params: &mp_framework::LibraryParams,
        progress: &(dyn Fn(mp_framework::TrainProgress) + Sync),
    ) -> Result<Self> {
        let loaded = manifest.load_demos()?;
        let datasets = framework_datasets(&loaded);
        let params = with_manifest_frame(params, manifest)?;
        let library = mp_framework::Library::train_with_progress(&params, &datasets, progress)?;
        Ok(LibraryModel {
            meta: LibraryMeta {
                name: manifest.name.clone(),
                datasets: loaded.iter().map(|d| d.name.clone()).collect(),
                n_demos: loaded.iter().map(|d| d.demos.len()).collect(),
                task_names: manifest.task_names.clone(),
                task_dim: manifest.task_len(),
                task_yaw: manifest.task_yaw,
                columns: loaded[0].demos[0].table.columns.clone(),
            },
            library,
        })
    }

    /// The task frame's yaw for task parameters `q`, if the manifest declared `task_yaw`.
    pub fn yaw_of(&self, q: &[f64]) -> Option<f64> {
        let [c, s] = self.meta.task_yaw?;
        Some(q.get(s)?.atan2(*q.get(c)?))
    }

    /// A JSON summary (for `mpfuse inspect`).
    pub fn summary(&self) -> serde_json::Value {
        let lib = &self.library;
        let hyp: Vec<serde_json::Value> = (0..lib.n_experts())
            .map(|k| {
                let hs = lib
                    .expert(k)
                    .map(|e| e.hyperparameters())
                    .unwrap_or_default();
                let gps: Vec<serde_json::Value> = hs
                    .iter()
                    .map(|h| {
                        serde_json::json!({
                            "signal_variance": h.signal_variance,
                            "length_scales": h.length_scales,
                            "noise_variance": h.noise_variance,
                        })
                    })
                    .collect();
                serde_json::json!({
                    "dataset": self.meta.datasets.get(k),
                    "n_demos": self.meta.n_demos.get(k),
                    "gps": gps,
                    "log_marginal_likelihood": lib.report().log_marginal_likelihood.get(k),
                })
            })
            .collect();
        serde_json::json!({
            "name": self.meta.name,
            "n_experts": lib.n_experts(),
            "n_components": lib.params().n_components,
            "k_selection": lib.report().k_selection,
            "frames": lib.frames().per_component,
            "gp_structure": lib.params().gp_structure,
            "hyper_mode": lib.params().hyper_mode,
            "mean": lib.params().mean,
            "task_scaling": lib.params().task_scaling,
            "gmr_refit": lib.params().gmr_refit,
            "theta_end": lib.params().theta_end,
            "time_partition": lib.params().time_partition,
            "path_residual": lib.residual().map(|r| r.n_basis),
            "task_blend": lib.blend(),
            "end_time": lib.end_time(),
            "columns": self.meta.columns,
            "task_dim": self.meta.task_dim,
            "task_names": self.meta.task_names,
            "time_range": [lib.time_range().0, lib.time_range().1],
            "grbcm_available": lib.has_communication(),
            "experts": hyp,
        })
    }
}

/// A framework trajectory in the file-format type of [`crate::io`], with the given position names.
///
/// # Errors
/// [`MpfuseError::Invalid`] if `columns` does not name every output, or as
/// [`crate::io::Trajectory::new`].
pub fn io_trajectory(
    t: &mp_framework::Trajectory,
    columns: &[String],
) -> Result<crate::io::Trajectory> {
    crate::io::Trajectory::new(
        columns.to_vec(),
        t.times.clone(),
        (0..t.mean.nrows())
            .map(|i| t.mean.row(i).iter().copied().collect())
            .collect(),
        t.cov
            .iter()
            .map(|c| {
                (0..c.nrows())
                    .map(|i| c.row(i).iter().copied().collect())
                    .collect()
            })
            .collect(),
    )
}

/// The waypoints of a 2-D or 3-D trajectory for [`yumi_kin::Yumi::check_trajectory`]: a 2-D
/// path lies in the plane `z = plane_z_m`; every waypoint gets its learned orientation
/// ([`crate::io::Trajectory::orientations`]) if the trajectory has them, else `orientation`
/// (`[w, x, y, z]`, normalised); with `orientation = None`, none (position-only IK). What
/// `mpfuse check` and the RAPID export solve.
///
/// # Errors
/// [`MpfuseError::Invalid`] for an invalid trajectory, more than 3 position columns, a
/// non-finite plane height or a zero or non-finite quaternion.
pub fn waypoints(
    traj: &crate::io::Trajectory,
    plane_z_m: f64,
    orientation: Option<[f64; 4]>,
) -> Result<Vec<yumi_kin::Waypoint>> {
    let invalid = |message: String| MpfuseError::Invalid { message };
    traj.validate()
        .map_err(|e| invalid(format!("trajectory: {e}")))?;
    if traj.columns.len() > 3 {
        return Err(invalid(format!(
            "{} position columns; a YuMi path needs 2 or 3",
            traj.columns.len()
        )));
    }
    if !plane_z_m.is_finite() {
        return Err(invalid(format!("plane height {plane_z_m} is not finite")));
    }
    let unit = |q: [f64; 4]| -> Result<nalgebra::UnitQuaternion<f64>> {
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(n.is_finite() && n > 1e-12) {
            return Err(invalid(format!(
                "orientation {q:?} has zero or non-finite norm"
            )));
        }
        Ok(nalgebra::UnitQuaternion::from_quaternion(
            nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]),
        ))
    };
    let fixed = orientation.map(unit).transpose()?;
    traj.points_3d(plane_z_m)
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let o = match (fixed, traj.orientations.get(i)) {
                (None, _) => None,
                (Some(_), Some(q)) => Some(unit(*q)?),
                (Some(f), None) => Some(f),
            };
            Ok(yumi_kin::Waypoint::new(
                nalgebra::Vector3::new(p[0], p[1], p[2]),
                o,
            ))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tp_frame_embeds_time() {
        let spec = FrameSpec {
            position: vec![1.0, 2.0, 3.0],
            yaw: Some(std::f64::consts::FRAC_PI_2),
            quaternion: None,
            matrix: None,
        };
        let f = tp_frame(&spec, 4).unwrap();
        let g = f.to_global(&DVector::from_column_slice(&[0.5, 1.0, 0.0, 0.0]));
        let want = [0.5, 1.0, 3.0, 3.0];
        assert!(
            g.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12),
            "{g}"
        );
        assert!(
            tp_frame(&spec, 3).is_err(),
            "a 3-D frame for 2-D demonstrations"
        );
    }

    #[test]
    fn linspace_ends_and_counts() {
        assert_eq!(linspace(0.0, 1.0, 3), [0.0, 0.5, 1.0]);
        assert_eq!(linspace(2.0, 5.0, 1), [2.0]);
        assert!(linspace(0.0, 1.0, 0).is_empty());
    }
}
