//! What a distributed engine moves between machines to train and predict a library in shards
//! (issue 22; the engine itself is the Python package's `mpfuse.distributed` on Dask).
//!
//! - [`ShardTrainer`]: one shard's training where its data is, from arrays or from its part of
//!   a manifest (each worker reads only its datasets' files), around the framework's
//!   [`ShardTraining`]; a [`TrainPlan`] on the coordinating machine decides what is
//!   library-wide. The shard models that come out are, together, the library one machine
//!   trains, to the bit ([`mp_framework::ShardTraining`]).
//! - Prediction parts: a shard's [`Library::shard_outputs`](mp_framework::Library::shard_outputs) at a query, fused on the
//!   coordinating machine by [`ShardedHead::predict`] (merge of the committee's statistics,
//!   decoding, GMR) into what [`LibraryModel::predict_trajectory`] gives.
//! - [`encode`] / [`decode`]: every message as bytes (bincode with a decode limit, a tag
//!   naming the kind of message and a CRC32), so that a message of the wrong kind, a truncated
//!   or a corrupted one is a typed error naming what was expected, never a panic.
//!
//! Not here: scheduling, retries, or the network (the engine's).

use std::ops::Range;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::error::{MpfuseError, Result};
use crate::io::Manifest;
use crate::models::{
    DemoArrays, LibraryMeta, LibraryModel, framework_datasets_masked, rigid_frames,
};
use mp_framework::{
    Dataset, Directive, LibraryParams, PlanStep, PredictOptions, Prediction, ShardOutputs,
    ShardSummary, ShardTraining, TrainPlan, TrainTemplate,
};

/// Largest message [`decode`] accepts (2 GiB: the Θ rows of 10⁶ demonstrations).
pub const MAX_MESSAGE_BYTES: usize = 1 << 31;

const MAGIC: &[u8; 4] = b"MPFW";

/// The kinds of message, tagged in their bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
#[non_exhaustive]
pub enum MessageKind {
    /// [`LibraryParams`].
    Params = 1,
    /// [`ShardTrainer`].
    Trainer = 2,
    /// [`ShardSummary`].
    Summary = 3,
    /// [`Directive`].
    Directive = 4,
    /// [`TrainTemplate`].
    Template = 5,
    /// [`LibraryMeta`].
    Meta = 6,
    /// [`ShardOutputs`] (one or a batch).
    Outputs = 7,
}

impl MessageKind {
    fn name(self) -> &'static str {
        match self {
            Self::Params => "training parameters",
            Self::Trainer => "shard training state",
            Self::Summary => "shard summary",
            Self::Directive => "training directive",
            Self::Template => "training template",
            Self::Meta => "library metadata",
            Self::Outputs => "shard prediction outputs",
        }
    }

    fn of(b: u8) -> Option<Self> {
        [
            Self::Params,
            Self::Trainer,
            Self::Summary,
            Self::Directive,
            Self::Template,
            Self::Meta,
            Self::Outputs,
        ]
        .into_iter()
        .find(|k| *k as u8 == b)
    }
}

fn wire() -> impl bincode::config::Config {
    bincode::config::standard().with_limit::<MAX_MESSAGE_BYTES>()
}

/// `value` as the bytes of a message of `kind`: magic `MPFW`, the kind, the CRC32 of the
/// payload (little-endian), the bincode payload.
///
/// # Errors
/// [`MpfuseError::Invalid`] if the value does not encode (or exceeds [`MAX_MESSAGE_BYTES`]).
pub fn encode<T: Serialize>(kind: MessageKind, value: &T) -> Result<Vec<u8>> {
    let payload =
        bincode::serde::encode_to_vec(value, wire()).map_err(|e| MpfuseError::Invalid {
            message: format!("cannot encode the {}: {e}", kind.name()),
        })?;
    let mut out = Vec::with_capacity(payload.len() + 9);
    out.extend_from_slice(MAGIC);
    out.push(kind as u8);
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// The message of `kind` in `bytes` ([`encode`]'s).
///
/// # Errors
/// [`MpfuseError::Invalid`] naming the expected kind for bytes that are not a message, a
/// message of another kind, a CRC mismatch, a payload that does not decode (or decodes with
/// bytes left over), or one the framework refuses (an inconsistent library inside).
pub fn decode<T: DeserializeOwned>(kind: MessageKind, bytes: &[u8]) -> Result<T> {
    let bad = |why: String| MpfuseError::Invalid {
        message: format!("not a valid {} message: {why}", kind.name()),
    };
    if bytes.len() < 9 || &bytes[..4] != MAGIC {
        return Err(bad("no mpfuse message header".into()));
    }
    match MessageKind::of(bytes[4]) {
        Some(k) if k == kind => {}
        Some(k) => return Err(bad(format!("it is a {} message", k.name()))),
        None => return Err(bad(format!("unknown message kind {}", bytes[4]))),
    }
    let crc = u32::from_le_bytes([bytes[5], bytes[6], bytes[7], bytes[8]]);
    let payload = &bytes[9..];
    if crc32fast::hash(payload) != crc {
        return Err(bad("CRC mismatch (truncated or corrupted)".into()));
    }
    let (value, n) =
        bincode::serde::decode_from_slice(payload, wire()).map_err(|e| bad(e.to_string()))?;
    if n != payload.len() {
        return Err(bad(format!("{} bytes left over", payload.len() - n)));
    }
    Ok(value)
}

/// One shard's training with its datasets' names (see the module documentation).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ShardTrainer {
    training: ShardTraining,
    names: Vec<String>,
    /// The sample columns of the first demonstration (from a manifest's files).
    columns: Option<Vec<String>>,
}

impl ShardTrainer {
    /// Shard `shard` holding the library's datasets `first..first + datasets.len()`, named
    /// `names`, given as arrays; `rigid` says which explicit frames the library keeps (
    /// [`rigid_frames`] over all its demonstrations, so that every shard keeps the same ones).
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] for a name count that does not match; the framework's input
    /// errors, naming the shard ([`mp_framework::FrameworkError::InShard`]).
    pub fn new(
        params: &LibraryParams,
        names: Vec<String>,
        datasets: Vec<Vec<DemoArrays>>,
        rigid: &[bool],
        first: usize,
        shard: usize,
    ) -> Result<Self> {
        let sets: Vec<Dataset> = framework_datasets_masked(datasets, rigid);
        Self::from_datasets(params, names, sets, first, shard)
    }

    /// Shard `shard` holding the library's datasets `first..first + datasets.len()`, named
    /// `names`, given as the framework's datasets (explicit frames already masked with
    /// [`rigid_frames`] as [`ShardTrainer::new`] does; orientations where the demonstrations
    /// have them).
    ///
    /// # Errors
    /// As [`ShardTrainer::new`].
    pub fn from_datasets(
        params: &LibraryParams,
        names: Vec<String>,
        datasets: Vec<Dataset>,
        first: usize,
        shard: usize,
    ) -> Result<Self> {
        if names.len() != datasets.len() {
            return Err(MpfuseError::Invalid {
                message: format!(
                    "shard {shard}: {} dataset names for {} datasets",
                    names.len(),
                    datasets.len()
                ),
            });
        }
        Ok(Self {
            training: ShardTraining::new(params, datasets, first, shard)?,
            names,
            columns: None,
        })
    }

    /// Shard `shard` holding the manifest's datasets `range`, read from their files here
    /// (the manifest's paths must be readable where this runs).
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] for a range outside the manifest; the files' errors (with
    /// their paths) and the framework's input errors, naming the shard.
    pub fn from_manifest(
        params: &LibraryParams,
        manifest: &Manifest,
        range: Range<usize>,
        shard: usize,
    ) -> Result<Self> {
        if range.start >= range.end || range.end > manifest.datasets.len() {
            return Err(MpfuseError::Invalid {
                message: format!(
                    "shard {shard}: datasets {range:?} of a manifest of {}",
                    manifest.datasets.len()
                ),
            });
        }
        let loaded = manifest.load_datasets(range.clone())?;
        let columns = loaded
            .first()
            .and_then(|d| d.demos.first())
            .map(|d| d.table.columns.clone());
        let names = loaded.iter().map(|d| d.name.clone()).collect();
        let arrays = crate::models::manifest_arrays(&loaded);
        let rigid = rigid_frames(manifest.datasets.iter().map(|d| {
            d.demos
                .iter()
                .map(|demo| demo.frames.as_slice())
                .collect::<Vec<_>>()
        }));
        let sets =
            crate::models::with_orientations(framework_datasets_masked(arrays, &rigid), &loaded);
        Ok(Self {
            training: ShardTraining::new(params, sets, range.start, shard)?,
            names,
            columns,
        })
    }

    /// The shard's dataset names.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The sample columns its files declared (a manifest's shard only).
    pub fn columns(&self) -> Option<&[String]> {
        self.columns.as_deref()
    }

    /// The framework's shard state.
    pub fn training(&self) -> &ShardTraining {
        &self.training
    }

    /// [`ShardTraining::summary`].
    ///
    /// # Errors
    /// As [`ShardTraining::summary`].
    pub fn summary(&self) -> Result<ShardSummary> {
        Ok(self.training.summary()?)
    }

    /// [`ShardTraining::apply`] (the state itself is unchanged).
    ///
    /// # Errors
    /// As [`ShardTraining::apply`].
    pub fn apply(&self, directive: &Directive) -> Result<Self> {
        Ok(Self {
            training: self.training.apply(directive)?,
            ..self.clone()
        })
    }

    /// The shard model: its experts fitted with `template` ([`ShardTraining::finish`]), with
    /// the library's metadata `meta` (name, task names, yaw; `columns` if this shard did not
    /// read them from files), its own dataset names and counts.
    ///
    /// # Errors
    /// As [`ShardTraining::finish`]; [`MpfuseError::Invalid`] for metadata that does not fit.
    pub fn finish(&self, template: &TrainTemplate, meta: &LibraryMeta) -> Result<LibraryModel> {
        let library = self.training.finish(template)?;
        let meta = LibraryMeta {
            datasets: self.names.clone(),
            n_demos: (0..library.n_experts())
                .map(|k| library.report().gmm_iters[k].len())
                .collect(),
            task_dim: library.dims().task_dim,
            columns: self.columns.clone().unwrap_or_else(|| meta.columns.clone()),
            ..meta.clone()
        };
        LibraryModel::with_meta(meta, library)
    }
}

/// Runs a whole staged training in this process over `trainers` (in shard order): what a
/// distributed engine does across machines, here for tests and benchmarks.
///
/// # Errors
/// The first error of any stage.
pub fn train_in_process(
    params: &LibraryParams,
    mut trainers: Vec<ShardTrainer>,
    meta: &LibraryMeta,
) -> Result<Vec<LibraryModel>> {
    let mut plan = TrainPlan::new(params);
    loop {
        let summaries = trainers
            .iter()
            .map(ShardTrainer::summary)
            .collect::<Result<Vec<_>>>()?;
        match plan.step(&summaries)? {
            PlanStep::Apply(d) => {
                trainers = trainers
                    .iter()
                    .map(|t| t.apply(&d))
                    .collect::<Result<_>>()?
            }
            PlanStep::Finish(t) => {
                return trainers.iter().map(|s| s.finish(&t, meta)).collect();
            }
        }
    }
}

/// What the coordinating machine keeps of a sharded library to fuse the shards' outputs: one
/// shard model (everything library-wide, the communication expert, the metadata) and the
/// joined metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct ShardedHead {
    head: LibraryModel,
    meta: LibraryMeta,
}

impl ShardedHead {
    /// The head of shards whose joined metadata is `meta` (datasets of every shard, in order),
    /// from one of them.
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] if `meta` does not describe the head's library (task length,
    /// columns, name).
    pub fn new(head: LibraryModel, meta: LibraryMeta) -> Result<Self> {
        let h = &head.meta;
        if h.task_dim != meta.task_dim || h.columns != meta.columns || h.name != meta.name {
            return Err(MpfuseError::Invalid {
                message: "the head shard's metadata differs from the library's".into(),
            });
        }
        Ok(Self { head, meta })
    }

    /// The joined metadata.
    pub fn meta(&self) -> &LibraryMeta {
        &self.meta
    }

    /// The fused prediction at `task` from every shard's [`shard_outputs`] there, in shard
    /// order, and the trajectory `mpfuse predict` writes ([`LibraryModel::predict_trajectory`]).
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] for a task of the wrong length; as
    /// [`Library::predict_from`](mp_framework::Library::predict_from) (parts out of order are a staging error).
    pub fn predict(
        &self,
        parts: &[ShardOutputs],
        task: &[f64],
        opts: &PredictOptions,
    ) -> Result<(Prediction, crate::io::Trajectory)> {
        self.head.check_task(task)?;
        let n: usize = parts.iter().map(ShardOutputs::n_experts).sum();
        if n != self.meta.datasets.len() {
            return Err(MpfuseError::Invalid {
                message: format!(
                    "outputs of {n} experts for a library of {}",
                    self.meta.datasets.len()
                ),
            });
        }
        let pred = self.head.library.predict_from(parts, task, opts)?;
        let traj = self.head.trajectory_of(task, &pred)?;
        Ok((pred, traj))
    }
}

/// A shard's outputs at `task` ([`Library::shard_outputs`](mp_framework::Library::shard_outputs); `offset`: index of its first
/// expert in the library).
///
/// # Errors
/// [`MpfuseError::Invalid`] for a task of the wrong length; as [`Library::shard_outputs`](mp_framework::Library::shard_outputs).
pub fn shard_outputs(
    shard: &LibraryModel,
    offset: usize,
    task: &[f64],
    opts: &PredictOptions,
) -> Result<ShardOutputs> {
    shard.check_task(task)?;
    Ok(shard.library.shard_outputs(offset, task, opts)?)
}

#[cfg(test)]
mod tests;
