//! One set of training options for every door: `mpfuse train`, Python's `Library.train` (arrays)
//! and `Library.from_manifest` all go through [`TrainOptions`], so the same data with the same
//! options gives the same model, bit for bit.
//!
//! The defaults are `mpfuse train`'s: the `default` preset ([`LibraryParams::new`]) with
//! `K = 3`, no communication expert ([`Communication::None`]: GRBCM is opt-in, because it costs
//! a second set of GP fits and the other four rules do not use it), seed 0, and the task frame
//! the manifest declares (arrays declare it with [`TrainOptions::task_frame`], the manifest's
//! `task_frame` table as data).

use mp_framework::{
    CommunicationParams, CovarianceEncoding, Dataset, GmrRefit, HyperMode, LibraryParams, ThetaEnd,
    TimePartition,
};
use mp_gp::Kernel;

use crate::error::{MpfuseError, Result};
use crate::io::{Manifest, TaskFrameSpec};
use crate::models::{LibraryMeta, LibraryModel};

/// Largest communication subset drawn for [`Communication::Auto`].
pub const MAX_AUTO_COMMUNICATION_DEMOS: usize = 8;

/// Fewest demonstrations in the library for [`Communication::Auto`].
pub const MIN_AUTO_COMMUNICATION_LIBRARY: usize = 4;

/// A modelling preset: a named [`LibraryParams`] constructor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Preset {
    /// [`LibraryParams::new`]: the library's default modelling choices.
    #[default]
    Default,
    /// [`LibraryParams::paper`]: the paper's framework as written (Sect. 4).
    Paper,
}

impl Preset {
    /// The preset called `name` (`"default"` or `"paper"`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "default" => Some(Self::Default),
            "paper" => Some(Self::Paper),
            _ => None,
        }
    }

    /// Its name (`"default"` or `"paper"`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Default => "default",
            Self::Paper => "paper",
        }
    }

    /// The preset's parameters with `K = n_components`.
    pub fn params(self, n_components: usize) -> LibraryParams {
        match self {
            Self::Default => LibraryParams::new(n_components),
            Self::Paper => LibraryParams::paper(n_components),
        }
    }
}

/// Whether to train GRBCM's communication expert (and the augmented experts).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Communication {
    /// None (the default everywhere): `predict --fusion grbcm` is then unavailable.
    #[default]
    None,
    /// Half the library's demonstrations, at most [`MAX_AUTO_COMMUNICATION_DEMOS`], drawn with
    /// the training seed (`mpfuse train --grbcm`, Python `communication="auto"`); needs at
    /// least [`MIN_AUTO_COMMUNICATION_LIBRARY`] demonstrations.
    Auto,
    /// This many demonstrations, drawn with the training seed.
    Demos(usize),
}

/// The options of training a library, whichever door the data came in by.
///
/// Build with [`TrainOptions::new`] and change fields; `None` in an override keeps the preset's
/// choice.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct TrainOptions {
    /// The preset the overrides start from (default [`Preset::Default`]).
    pub preset: Preset,
    /// GMM components `K` per demonstration (default 3, the paper's; the starting `K` with
    /// `select_k`).
    pub n_components: usize,
    /// Choose `K` by BIC in `[min, max]` (default `None`; `mpfuse train -k auto` is `(2, 10)`).
    pub select_k: Option<(usize, usize)>,
    /// Hyperparameter mode (default: the preset's).
    pub hyper_mode: Option<HyperMode>,
    /// GMR refit after EM (default: the preset's).
    pub gmr_refit: Option<GmrRefit>,
    /// What Θ stores for the last component (default: the preset's).
    pub theta_end: Option<ThetaEnd>,
    /// Whose time windows the components use (default: the preset's). `Shared` also selects
    /// [`CovarianceEncoding::Regression`], the only encoding that keeps the windows.
    pub time_partition: Option<TimePartition>,
    /// RBFs per output for the path residual (default: the preset's; 0 = none).
    pub path_residual: Option<usize>,
    /// Blend the task frame's offset over the movement (default: the preset's).
    pub task_blend: Option<bool>,
    /// GP kernel (default: the preset's, squared exponential).
    pub kernel: Option<Kernel>,
    /// GRBCM's communication expert (default [`Communication::None`]).
    pub communication: Communication,
    /// The task frame as a function of the task vector (default `None`: a manifest's own
    /// `task_frame`, else none). Given here, it overrides the manifest's.
    pub task_frame: Option<TaskFrameSpec>,
    /// Seed of every random choice (default 0).
    pub seed: u64,
    /// rayon threads for training (default 0: the global pool); results do not depend on it.
    pub n_threads: usize,
}

impl Default for TrainOptions {
    fn default() -> Self {
        Self::new(3)
    }
}

impl TrainOptions {
    /// The defaults (those of `mpfuse train`) with `K = n_components`.
    pub fn new(n_components: usize) -> Self {
        Self {
            preset: Preset::Default,
            n_components,
            select_k: None,
            hyper_mode: None,
            gmr_refit: None,
            theta_end: None,
            time_partition: None,
            path_residual: None,
            task_blend: None,
            kernel: None,
            communication: Communication::None,
            task_frame: None,
            seed: 0,
            n_threads: 0,
        }
    }

    /// The [`LibraryParams`] of these options for a library of `n_demos` demonstrations in
    /// total (the size of [`Communication::Auto`]'s set depends on it).
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] for [`Communication::Auto`] with fewer than
    /// [`MIN_AUTO_COMMUNICATION_LIBRARY`] demonstrations, or a `task_frame` that gives both
    /// `yaw` and `yaw_angle`.
    pub fn library_params(&self, n_demos: usize) -> Result<LibraryParams> {
        let mut p = self.preset.params(self.n_components);
        p.select_k = self.select_k;
        p.seed = self.seed;
        p.n_threads = self.n_threads;
        if let Some(h) = self.hyper_mode {
            p.hyper_mode = h;
        }
        if let Some(r) = self.gmr_refit {
            p.gmr_refit = r;
        }
        if let Some(e) = self.theta_end {
            p.theta_end = e;
        }
        if let Some(t) = self.time_partition {
            p.time_partition = t;
            if t == TimePartition::Shared {
                p.encoding = CovarianceEncoding::Regression;
            }
        }
        if let Some(r) = self.path_residual {
            p.path_residual = r;
        }
        if let Some(b) = self.task_blend {
            p.task_blend = b;
        }
        if let Some(k) = self.kernel {
            p.gp.kernel = k;
        }
        p.communication = match self.communication {
            Communication::None => None,
            Communication::Auto => {
                if n_demos < MIN_AUTO_COMMUNICATION_LIBRARY {
                    return Err(MpfuseError::Invalid {
                        message: format!(
                            "a communication expert (GRBCM) needs at least {MIN_AUTO_COMMUNICATION_LIBRARY} demonstrations for a communication set, the library has {n_demos}"
                        ),
                    });
                }
                Some(CommunicationParams::new(
                    (n_demos / 2).min(MAX_AUTO_COMMUNICATION_DEMOS),
                    self.seed,
                ))
            }
            Communication::Demos(n) => Some(CommunicationParams::new(n, self.seed)),
        };
        if let Some(tf) = &self.task_frame {
            p.task_frame = Some(tf.map().map_err(|e| MpfuseError::Invalid {
                message: format!("task_frame: {e}"),
            })?);
        }
        Ok(p)
    }

    /// Trains on a manifest's demonstrations (`mpfuse train`, Python `Library.from_manifest`).
    /// Without a `task_yaw` in the manifest, the task frame's cos/sin yaw (if it has one) gives
    /// the RAPID orientation.
    ///
    /// # Errors
    /// As [`TrainOptions::library_params`] and [`LibraryModel::train_with_progress`].
    pub fn train_manifest(
        &self,
        manifest: &Manifest,
        progress: &(dyn Fn(mp_framework::TrainProgress) + Sync),
    ) -> Result<LibraryModel> {
        let n_demos = manifest.datasets.iter().map(|d| d.demos.len()).sum();
        let mut model =
            LibraryModel::train_with_progress(manifest, &self.library_params(n_demos)?, progress)?;
        model.meta.task_yaw = self.manifest_meta(manifest).task_yaw;
        Ok(model)
    }

    /// The [`LibraryParams`] [`TrainOptions::train_manifest`] trains `manifest` with: these
    /// options', with the manifest's task frame unless the options give one.
    ///
    /// # Errors
    /// As [`TrainOptions::library_params`]; [`MpfuseError::Framework`] for an invalid
    /// manifest task frame.
    pub fn manifest_params(&self, manifest: &Manifest) -> Result<LibraryParams> {
        let n_demos = manifest.datasets.iter().map(|d| d.demos.len()).sum();
        crate::models::with_manifest_frame(&self.library_params(n_demos)?, manifest)
    }

    /// The metadata [`TrainOptions::train_manifest`] gives a library of `manifest` (dataset
    /// names and counts included; columns left empty: they come from the files). Without a
    /// `task_yaw` in the manifest, the task frame's cos/sin yaw (if it has one) gives the
    /// RAPID orientation.
    pub fn manifest_meta(&self, manifest: &Manifest) -> LibraryMeta {
        LibraryMeta {
            name: manifest.name.clone(),
            datasets: manifest.datasets.iter().map(|d| d.name.clone()).collect(),
            n_demos: manifest.datasets.iter().map(|d| d.demos.len()).collect(),
            task_names: manifest.task_names.clone(),
            task_dim: manifest.task_len(),
            task_yaw: manifest.task_yaw.or_else(|| {
                self.task_frame
                    .as_ref()
                    .or(manifest.task_frame.as_ref())
                    .and_then(|tf| tf.yaw)
            }),
            columns: Vec::new(),
        }
    }

    /// Trains on datasets given as arrays (Python `Library.train`), with the metadata `meta`
    /// (names, columns; its `n_demos` and `task_dim` are set from the data). Without a
    /// `task_yaw` in `meta`, a task frame whose yaw is a cos/sin pair also gives the RAPID
    /// orientation, as a manifest declaring both would.
    ///
    /// # Errors
    /// As [`TrainOptions::library_params`], the framework's training errors (an invalid task
    /// frame among them), and [`MpfuseError::Invalid`] for metadata that does not fit.
    pub fn train_datasets(
        &self,
        mut meta: LibraryMeta,
        datasets: &[Dataset],
    ) -> Result<LibraryModel> {
        let n_demos = datasets.iter().map(Dataset::n_demos).sum();
        let params = self.library_params(n_demos)?;
        let library = mp_framework::Library::train(&params, datasets)?;
        meta.n_demos = datasets.iter().map(Dataset::n_demos).collect();
        meta.task_dim = library.dims().task_dim;
        if meta.task_yaw.is_none()
            && let Some(tf) = &self.task_frame
        {
            meta.task_yaw = tf.yaw;
        }
        LibraryModel::with_meta(meta, library)
    }
}

#[cfg(test)]
mod tests;
