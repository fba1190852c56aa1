//! Libraries in shards: one model file per shard, predicted together through the committee's
//! mergeable statistics (issue 22; [`mp_framework::ShardedLibrary`]).
//!
//! [`LibraryModel::into_shards`] splits a trained library (and its dataset names) into shard
//! models, each a complete library file that `mpfuse inspect` reads; [`ShardedModel`] puts
//! shards back together — from memory or from files ([`ShardedModel::load`]) — checks that
//! they come from one training (a shard of another, or with other metadata, is an error that
//! names it) and predicts as the whole library does, up to the order of the additions.
//!
//! Not here: shipping shards to other machines (the Python package's `mpfuse.distributed`).

use std::path::{Path, PathBuf};

use crate::error::{MpfuseError, Result};
use crate::models::{LibraryMeta, LibraryModel};
use mp_framework::{FrameworkError, PredictOptions, Prediction, ShardedLibrary};

impl LibraryModel {
    /// Splits the model into `n` shard models of contiguous datasets
    /// ([`mp_framework::Library::into_shards`]), each with its datasets' names and counts.
    ///
    /// # Errors
    /// [`MpfuseError::Framework`] unless `1 ≤ n ≤` the number of experts.
    pub fn into_shards(self, n: usize) -> Result<Vec<LibraryModel>> {
        let LibraryModel { meta, library } = self;
        let shards = library.into_shards(n)?;
        let mut at = 0;
        shards
            .into_iter()
            .map(|library| {
                let m = library.n_experts();
                let shard_meta = LibraryMeta {
                    datasets: meta.datasets[at..at + m].to_vec(),
                    n_demos: meta.n_demos[at..at + m].to_vec(),
                    ..meta.clone()
                };
                at += m;
                LibraryModel::with_meta(shard_meta, library)
            })
            .collect()
    }
}

impl LibraryModel {
    /// The model with its first expert only ([`mp_framework::Library::head`]): what a machine
    /// that fuses the shards' outputs ([`crate::distributed::ShardedHead`]) needs of shard 0.
    pub fn head(&self) -> Result<LibraryModel> {
        let meta = LibraryMeta {
            datasets: self.meta.datasets.iter().take(1).cloned().collect(),
            n_demos: self.meta.n_demos.iter().take(1).copied().collect(),
            ..self.meta.clone()
        };
        LibraryModel::with_meta(meta, self.library.head())
    }
}

/// Shard models that predict as one library.
#[derive(Debug, Clone, PartialEq)]
pub struct ShardedModel {
    /// The joined metadata (datasets in shard order).
    meta: LibraryMeta,
    /// The first shard's model without its experts' names: names, columns, task frame.
    first: LibraryModel,
    library: ShardedLibrary,
}

impl ShardedModel {
    /// Shards that predict together, in this order.
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] for no shards or a shard whose name, task names, task length,
    /// yaw or columns differ from the first's; [`MpfuseError::Framework`] with
    /// [`FrameworkError::ShardMismatch`] for a shard of another training.
    pub fn new(shards: Vec<LibraryModel>) -> Result<Self> {
        Self::named(shards, &[])
    }

    /// Loads shard model files ([`crate::io::load_model`]: a corrupt or foreign file is a model
    /// file error naming it) and joins them as [`ShardedModel::new`] does, naming the file of
    /// a shard that does not fit.
    ///
    /// # Errors
    /// As [`crate::io::load_model`] and [`ShardedModel::new`].
    pub fn load(paths: &[impl AsRef<Path>]) -> Result<Self> {
        let shards = paths
            .iter()
            .map(crate::io::load_model::<LibraryModel>)
            .collect::<Result<Vec<_>>>()?;
        let names: Vec<PathBuf> = paths.iter().map(|p| p.as_ref().to_path_buf()).collect();
        Self::named(shards, &names)
    }

    fn named(shards: Vec<LibraryModel>, paths: &[PathBuf]) -> Result<Self> {
        let which = |i: usize| match paths.get(i) {
            Some(p) => format!("shard {i} ({})", p.display()),
            None => format!("shard {i}"),
        };
        let first = shards.first().ok_or_else(|| MpfuseError::Invalid {
            message: "no shards".into(),
        })?;
        let mut meta = LibraryMeta {
            datasets: Vec::new(),
            n_demos: Vec::new(),
            ..first.meta.clone()
        };
        for (i, s) in shards.iter().enumerate() {
            let m = &s.meta;
            let f = &first.meta;
            let differs = [
                ("library name", m.name != f.name),
                ("task names", m.task_names != f.task_names),
                ("task length", m.task_dim != f.task_dim),
                ("task yaw", m.task_yaw != f.task_yaw),
                ("columns", m.columns != f.columns),
            ]
            .into_iter()
            .find(|(_, d)| *d);
            if let Some((what, _)) = differs {
                return Err(MpfuseError::Invalid {
                    message: format!(
                        "{}: its {what} differ from shard 0's (shards must come from one training)",
                        which(i)
                    ),
                });
            }
            meta.datasets.extend(m.datasets.iter().cloned());
            meta.n_demos.extend(m.n_demos.iter().copied());
        }
        let first = first.clone();
        let library = ShardedLibrary::new(shards.into_iter().map(|s| s.library).collect())
            .map_err(|e| match e {
                FrameworkError::ShardMismatch { shard, .. } if !paths.is_empty() => {
                    MpfuseError::Invalid {
                        message: format!("{}: {e}", which(shard)),
                    }
                }
                e => e.into(),
            })?;
        Ok(Self {
            meta,
            first,
            library,
        })
    }

    /// The joined metadata: the datasets of every shard, in shard order.
    pub fn meta(&self) -> &LibraryMeta {
        &self.meta
    }

    /// The sharded library.
    pub fn library(&self) -> &ShardedLibrary {
        &self.library
    }

    /// The fused prediction at `task` over the shards (experts listed in shard order).
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] for a task of the wrong length; the framework's errors.
    pub fn predict(&self, task: &[f64], opts: &PredictOptions) -> Result<Prediction> {
        self.first.check_task(task)?;
        Ok(self.library.predict(task, opts)?)
    }

    /// [`LibraryModel::predict_trajectory`] over the shards: the experts listed in shard order.
    ///
    /// # Errors
    /// As [`LibraryModel::predict_trajectory`].
    pub fn predict_trajectory(
        &self,
        task: &[f64],
        opts: &PredictOptions,
    ) -> Result<(Prediction, crate::io::Trajectory)> {
        let pred = self.predict(task, opts)?;
        let traj = self.first.trajectory_of(task, &pred)?;
        Ok((pred, traj))
    }

    /// The shards joined into one model (the inverse of [`LibraryModel::into_shards`]).
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] if the joined metadata does not fit the joined library (it
    /// always does for shards [`ShardedModel::new`] accepted).
    pub fn into_model(self) -> Result<LibraryModel> {
        LibraryModel::with_meta(self.meta, self.library.into_library())
    }
}
