//! Cross-validation on a user's own library: `mpfuse evaluate` as a library function.
//!
//! [`evaluate`] holds out one demonstration ([`Folds::Demo`], the default) or one whole dataset
//! ([`Folds::Dataset`]) at a time, retrains on the rest, predicts every held-out
//! demonstration's task vector on its own time stamps ([`TimeGrid::Given`]) and compares the
//! prediction with the demonstration itself: the RMS over time of the Euclidean distance of the
//! positions, and the distance at the last time step (end-point error), both in the
//! demonstrations' units. Methods: every fusion rule (`"bcm"`, `"rbcm"`, `"gpoe"`, `"poe"`,
//! `"grbcm"`), every single dataset's expert alone (`"expert:<name>"`) and the TP-GMM baseline
//! (`"tpgmm"`) when the demonstrations carry frames.
//!
//! What is retrained: everything. Every library-wide quantity (`K` by BIC, the frame
//! assignment, the Θ standardisation, the task scaling, the length-scale bounds, shared
//! hyperparameters, the communication subset) depends on every demonstration, so a fold that
//! kept them from the full library would leak the held-out demonstration into its own
//! prediction. Each fold trains a fresh [`Library`] (and a fresh TP-GMM) on exactly the
//! demonstrations it keeps. Folds run in parallel with rayon; every fold is seeded, so the
//! result, in fold order, is identical for any thread count.
//!
//! Failures are data, not silence: a fold whose training or prediction fails records
//! [`Outcome::Failed`] with the message for each method concerned, and a method that cannot
//! run (an expert whose dataset kept fewer than 2 demonstrations, TP-GMM for a demonstration
//! without frames) records [`Outcome::Skipped`] with the reason; [`MethodSummary`] counts both.
//! Only a plan that cannot train at all is an [`EvaluateError`].
//!
//! Cost: one library training (and one TP-GMM fit) per fold: `n_demos` trainings for
//! [`Folds::Demo`], `n_datasets` for [`Folds::Dataset`].

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use mp_framework::{
    CommunicationParams, Dataset, Demonstration, FusionRule, Library, LibraryParams,
    PredictOptions, TaskFrameMap, TimeGrid,
};
use mp_tpgmm::{TpDemonstration, TpGmmParams};
use nalgebra::DMatrix;
use rayon::prelude::*;
use serde::Serialize;

use crate::error::{MpfuseError, Result};
use crate::io::Manifest;

/// Largest communication subset drawn for GRBCM when [`evaluate`] trains one per fold (as
/// `mpfuse train`).
pub const MAX_COMMUNICATION_DEMOS: usize = 8;

/// What a fold holds out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Folds {
    /// Leave one demonstration out: one fold per demonstration (the default).
    #[default]
    Demo,
    /// Leave one dataset out: one fold per dataset, its demonstrations predicted by the other
    /// datasets' experts (there is no `expert:<held-out>` for them).
    Dataset,
}

/// Whether the TP-GMM baseline runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TpGmmMode {
    /// When the demonstrations carry frames (the default).
    #[default]
    Auto,
    /// Always; [`EvaluateError::NoFrames`] if no demonstration has frames.
    On,
    /// Never.
    Off,
}

/// The options of [`evaluate`]: build with [`EvaluateOptions::new`], then assign fields.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub struct EvaluateOptions {
    /// What a fold holds out (default [`Folds::Demo`]).
    pub folds: Folds,
    /// Fusion rules to score, in this order; `None` (the default): BCM, rBCM, gPoE, PoE, and
    /// GRBCM when [`LibraryParams::communication`] asks for a communication expert. Asking for
    /// GRBCM without one trains one per fold (at most [`MAX_COMMUNICATION_DEMOS`] demonstrations,
    /// half the fold's), noted in [`Evaluation::notes`].
    pub rules: Option<Vec<FusionRule>>,
    /// Score every dataset's expert alone (default `true`).
    pub experts: bool,
    /// The TP-GMM baseline (default [`TpGmmMode::Auto`]).
    pub tpgmm: TpGmmMode,
    /// The library's parameters for every fold (so a preset and `K` carry over);
    /// `seed` and `n_threads` are replaced by [`EvaluateOptions::seed`] and the fold pool.
    pub library: LibraryParams,
    /// The TP-GMM's parameters (its `seed` is replaced by [`EvaluateOptions::seed`]).
    pub tpgmm_params: TpGmmParams,
    /// Seed of every fold's library (GP restarts, communication subset) and TP-GMM (default 0).
    pub seed: u64,
    /// rayon threads over folds (0, the default: the current pool). Results do not depend on it.
    pub threads: usize,
    /// Keep each held-out demonstration's times and positions and every method's predicted
    /// positions in the result (for plots; default `false`, as they dominate the JSON).
    pub keep_trajectories: bool,
    /// Score the sanity baselines [`AVERAGE`] and [`AVERAGE_OFFSET`] (default `true`): a method
    /// that loses to them has learned nothing from the task.
    pub baselines: bool,
    /// Score the contextual ProMP baseline [`PROMP`] (default `true`; see [`promp_predict`]).
    pub promp: bool,
    /// Its parameters (default: [`PROMP_WEIGHTS_PER_DIM`] weights per dimension, with the
    /// duration learned from the task; otherwise movement_primitives' defaults).
    pub promp_params: mp_promp::ProMpParams,
}

/// RBF weights per dimension of the contextual ProMP baseline: 20, twice movement_primitives'
/// default of 10 and the stronger of the two on every scenario of the accuracy harness
/// (docs/results.md), so the baseline is not weakened by its default. 30, as many as the
/// framework's path residual ([`mp_framework::DEFAULT_PATH_RESIDUAL`]), changes no mean RMS of
/// the harness by more than 0.3 % (issue 20, fourth round).
pub const PROMP_WEIGHTS_PER_DIM: usize = 20;

impl Default for EvaluateOptions {
    fn default() -> Self {
        Self::new(LibraryParams::default())
    }
}

impl EvaluateOptions {
    /// Leave-one-demonstration-out with `library` parameters, default rules, experts on,
    /// TP-GMM automatic (mp-tpgmm's default parameters with the library's `K`), seed 0.
    pub fn new(library: LibraryParams) -> Self {
        let tpgmm_params = TpGmmParams::new(library.n_components);
        Self {
            folds: Folds::Demo,
            rules: None,
            experts: true,
            tpgmm: TpGmmMode::Auto,
            library,
            tpgmm_params,
            seed: 0,
            threads: 0,
            keep_trajectories: false,
            baselines: true,
            promp: true,
            promp_params: {
                let mut p = mp_promp::ProMpParams::new(PROMP_WEIGHTS_PER_DIM);
                p.learn_duration = true;
                p
            },
        }
    }

    /// The rules that [`evaluate`] scores with these options.
    pub fn resolved_rules(&self) -> Vec<FusionRule> {
        match &self.rules {
            Some(r) => r.clone(),
            None => {
                let mut r = vec![
                    FusionRule::Bcm,
                    FusionRule::Rbcm,
                    FusionRule::Gpoe,
                    FusionRule::Poe,
                ];
                if self.library.communication.is_some() {
                    r.push(FusionRule::Grbcm);
                }
                r
            }
        }
    }
}

/// A plan that cannot be evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EvaluateError {
    /// Leave-one-dataset-out on a library of fewer than two datasets.
    #[error(
        "leave-one-dataset-out needs at least 2 datasets; the library has {n_datasets} (use leave-one-demonstration-out)"
    )]
    TooFewDatasets {
        /// Datasets in the library.
        n_datasets: usize,
    },
    /// A fold keeps no dataset of at least 2 demonstrations, so no library can be trained.
    #[error("holding out {held_out} leaves no dataset with at least 2 demonstrations to train on")]
    TooFewToTrain {
        /// What the fold holds out (`dataset `a`, demo 2`).
        held_out: String,
    },
    /// No fusion rule, no single expert and no TP-GMM to score.
    #[error("nothing to evaluate: no fusion rule, single experts off and TP-GMM off")]
    NoMethods,
    /// TP-GMM was required ([`TpGmmMode::On`]) but no demonstration has frames.
    #[error("TP-GMM needs frames, but no demonstration of the library has them")]
    NoFrames,
    /// The input is inconsistent (no datasets, duplicate names, a rule given twice…).
    #[error("cannot evaluate: {reason}")]
    Invalid {
        /// What is wrong.
        reason: String,
    },
    /// The worker pool could not be started.
    #[error("cannot start a pool of {threads} threads: {message}")]
    ThreadPool {
        /// Threads asked for.
        threads: usize,
        /// rayon's message.
        message: String,
    },
}

/// One demonstration as [`evaluate`] sees it.
#[derive(Debug, Clone, PartialEq)]
struct EvalDemo {
    demo: Demonstration,
    /// TP-GMM frames (time embedded), or why there are none.
    tp_frames: std::result::Result<Vec<mp_tpgmm::Frame>, String>,
    file: Option<PathBuf>,
}

/// A library to cross-validate: named datasets of demonstrations, with TP-GMM frames where
/// known. Build it from a manifest ([`EvalData::from_manifest`]) or from framework datasets
/// ([`EvalData::from_datasets`]).
#[derive(Debug, Clone, PartialEq)]
pub struct EvalData {
    name: Option<String>,
    names: Vec<String>,
    datasets: Vec<Vec<EvalDemo>>,
    columns: Vec<String>,
    task_names: Vec<String>,
    task_frame: Option<TaskFrameMap>,
}

impl EvalData {
    /// Loads the manifest's demonstrations: datasets, task vectors, the framework's explicit
    /// frames (as [`crate::models::LibraryModel::train`]), the manifest's `task_frame` (used when
    /// the library parameters give none) and every demonstration's TP-GMM frames
    /// ([`crate::models::tp_frame`]).
    ///
    /// # Errors
    /// As [`Manifest::load_demos`]; [`MpfuseError::Framework`] for a bad `task_frame`.
    pub fn from_manifest(manifest: &Manifest) -> Result<Self> {
        let loaded = manifest.load_demos()?;
        let framework = crate::models::framework_datasets(&loaded);
        let task_frame = match &manifest.task_frame {
            None => None,
            Some(tf) => {
                Some(
                    tf.map()
                        .map_err(|reason| mp_framework::FrameworkError::InvalidFrame {
                            reason: format!("manifest task_frame: {reason}"),
                        })?,
                )
            }
        };
        let datasets = loaded
            .iter()
            .zip(framework)
            .map(|(ds, fw)| {
                ds.demos
                    .iter()
                    .zip(fw.demos)
                    .map(|(d, demo)| {
                        let dim = d.table.n_cols();
                        let tp_frames = if d.spec.frames.is_empty() {
                            Err("the demonstration has no frames".to_string())
                        } else {
                            d.spec
                                .frames
                                .iter()
                                .map(|f| crate::models::tp_frame(f, dim))
                                .collect::<Result<Vec<_>>>()
                                .map_err(|e| format!("its frames cannot be used: {e}"))
                        };
                        EvalDemo {
                            demo,
                            tp_frames,
                            file: Some(d.spec.file.clone()),
                        }
                    })
                    .collect()
            })
            .collect();
        Ok(Self {
            name: manifest.name.clone(),
            names: loaded.iter().map(|d| d.name.clone()).collect(),
            datasets,
            columns: loaded
                .first()
                .and_then(|d| d.demos.first())
                .map(|d| d.table.columns.clone())
                .unwrap_or_default(),
            task_names: manifest.task_names.clone(),
            task_frame,
        })
    }

    /// Named framework datasets. A demonstration's TP-GMM frames are its explicit
    /// [`Demonstration::frames`] with time embedded (`A = blockdiag(1, R)`, `b = [0, origin]`);
    /// columns are named `t, x, y, z` (or `t, y1 … yn` for more than 3 outputs).
    ///
    /// # Errors
    /// [`EvaluateError::Invalid`] if `names` and `datasets` differ in length.
    pub fn from_datasets(names: Vec<String>, datasets: Vec<Dataset>) -> Result<Self> {
        if names.len() != datasets.len() {
            return Err(invalid(format!(
                "{} names for {} datasets",
                names.len(),
                datasets.len()
            )));
        }
        let n_out = datasets
            .iter()
            .flat_map(|d| &d.demos)
            .map(|d| d.samples.ncols().saturating_sub(1))
            .next()
            .unwrap_or(0);
        let mut columns = vec!["t".to_string()];
        if n_out <= 3 {
            columns.extend(["x", "y", "z"][..n_out].iter().map(|s| s.to_string()));
        } else {
            columns.extend((1..=n_out).map(|i| format!("y{i}")));
        }
        let datasets = datasets
            .into_iter()
            .map(|ds| {
                ds.demos
                    .into_iter()
                    .map(|demo| {
                        let tp_frames = if demo.frames.is_empty() {
                            Err("the demonstration has no frames".to_string())
                        } else {
                            demo.frames
                                .iter()
                                .map(|f| time_embedded(f, demo.samples.ncols()))
                                .collect()
                        };
                        EvalDemo {
                            demo,
                            tp_frames,
                            file: None,
                        }
                    })
                    .collect()
            })
            .collect();
        Ok(Self {
            name: None,
            names,
            datasets,
            columns,
            task_names: Vec::new(),
            task_frame: None,
        })
    }

    /// Sets the library's name (shown in reports).
    pub fn with_name(mut self, name: impl Into<String>) -> Self {
        self.name = Some(name.into());
        self
    }

    /// Sets the task frame used when the library parameters give none (a manifest's
    /// `task_frame`).
    pub fn with_task_frame(mut self, map: TaskFrameMap) -> Self {
        self.task_frame = Some(map);
        self
    }

    /// Every demonstration's time mapped to `[0, 1]`, `(t − t₀) / (t_end − t₀)`: the protocol
    /// "normalised time", in which the duration of a movement is not part of the answer.
    ///
    /// # Errors
    /// [`EvaluateError::Invalid`] for a demonstration with fewer than 2 samples or without a
    /// positive, finite duration.
    pub fn with_normalised_time(mut self) -> Result<Self> {
        for (k, ds) in self.datasets.iter_mut().enumerate() {
            for (i, d) in ds.iter_mut().enumerate() {
                let s = &mut d.demo.samples;
                let n = s.nrows();
                let (t0, t1) = if n >= 2 {
                    (s[(0, 0)], s[(n - 1, 0)])
                } else {
                    (0.0, 0.0)
                };
                let span = t1 - t0;
                if !(span.is_finite() && span > 0.0) {
                    return Err(invalid(format!(
                        "dataset `{}`, demo {}: time cannot be normalised (from {t0} to {t1})",
                        self.names[k],
                        i + 1
                    )));
                }
                for r in 0..n {
                    s[(r, 0)] = (s[(r, 0)] - t0) / span;
                }
                s[(n - 1, 0)] = 1.0;
            }
        }
        Ok(self)
    }

    /// Dataset names, in order.
    pub fn dataset_names(&self) -> &[String] {
        &self.names
    }

    /// Number of demonstrations of the whole library.
    pub fn n_demos(&self) -> usize {
        self.datasets.iter().map(Vec::len).sum()
    }

    /// Whether any demonstration has TP-GMM frames.
    pub fn has_frames(&self) -> bool {
        self.datasets.iter().flatten().any(|d| d.tp_frames.is_ok())
    }
}

/// A rigid framework frame as a time-driven TP-GMM frame.
fn time_embedded(
    f: &mp_framework::Frame,
    dim: usize,
) -> std::result::Result<mp_tpgmm::Frame, String> {
    let n = f.origin.len();
    if n + 1 != dim || f.rotation.shape() != (n, n) {
        return Err(format!(
            "a frame of {n} positions for demonstrations of {} positions",
            dim.saturating_sub(1)
        ));
    }
    let mut a = DMatrix::identity(dim, dim);
    let mut b = nalgebra::DVector::zeros(dim);
    for i in 0..n {
        b[i + 1] = f.origin[i];
        for j in 0..n {
            a[(i + 1, j + 1)] = f.rotation[(i, j)];
        }
    }
    Ok(mp_tpgmm::Frame::new(a, b))
}

fn invalid(reason: String) -> MpfuseError {
    EvaluateError::Invalid { reason }.into()
}

/// How one method did on one held-out demonstration.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Outcome {
    /// Scored.
    Ok {
        /// RMS over the demonstration's time stamps of the Euclidean position error.
        rms: f64,
        /// Euclidean position error at the last time stamp.
        end: f64,
        /// Path error, blind to timing: the mean distance from each predicted position to the
        /// demonstration's polyline and from each demonstrated position to the prediction's,
        /// averaged (symmetric mean closest-point distance).
        path: f64,
        /// Θ entries where the fusion rule fell back to its fallback rule (0 for a single
        /// expert and TP-GMM).
        n_fallback: usize,
        /// The tool orientation's errors, for a library that learned it (the framework's
        /// rules and experts; `None` for the position baselines).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        orientation: Option<AngleScore>,
    },
    /// Training or prediction failed.
    Failed {
        /// The error.
        message: String,
    },
    /// The method does not apply to this fold.
    Skipped {
        /// Why.
        reason: String,
    },
}

/// The orientation errors of one prediction against a held-out demonstration's recorded
/// orientations, degrees (the rotation angle between the two, `q` and `−q` alike).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct AngleScore {
    /// RMS over the demonstration's time stamps.
    pub rms_deg: f64,
    /// At the last time stamp.
    pub end_deg: f64,
}

/// `outcome` with the orientation errors of `pred` (per-step quaternions) against `truth`
/// (the demonstration's), when both exist and have one quaternion per step.
fn with_angles(
    (mut outcome, trajectory): (Outcome, Option<Vec<Vec<f64>>>),
    pred: Option<&[[f64; 4]]>,
    truth: Option<&[[f64; 4]]>,
) -> (Outcome, Option<Vec<Vec<f64>>>) {
    if let (Outcome::Ok { orientation, .. }, Some(p), Some(t)) = (&mut outcome, pred, truth)
        && p.len() == t.len()
        && !t.is_empty()
    {
        let angles: Option<Vec<f64>> = p
            .iter()
            .zip(t)
            .map(|(a, b)| {
                let (a, b) = (
                    mp_gmm::manifold::Quat::try_new(*a).ok()?,
                    mp_gmm::manifold::Quat::try_new(*b).ok()?,
                );
                Some(a.angle_to(&b).to_degrees())
            })
            .collect();
        if let Some(a) = angles.filter(|a| a.iter().all(|v| v.is_finite())) {
            let n = a.len() as f64;
            *orientation = Some(AngleScore {
                rms_deg: (a.iter().map(|v| v * v).sum::<f64>() / n).sqrt(),
                end_deg: a[a.len() - 1],
            });
        }
    }
    (outcome, trajectory)
}

/// One method's result on one held-out demonstration.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct MethodScore {
    /// `"bcm"`, …, `"expert:<name>"`, `"tpgmm"`.
    pub method: String,
    /// The scores, or why there are none.
    #[serde(flatten)]
    pub outcome: Outcome,
    /// Predicted positions at the demonstration's time stamps (rows), with
    /// [`EvaluateOptions::keep_trajectories`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<Vec<Vec<f64>>>,
    /// For a fusion rule: each expert's part in the prediction (the paper's Fig. 6 view), in the
    /// fold library's expert order; empty for single experts and TP-GMM.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub committee: Vec<CommitteeMember>,
}

/// One expert's part in a committee prediction (see
/// [`ExpertPrediction`](mp_framework::ExpertPrediction)).
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
#[non_exhaustive]
pub struct CommitteeMember {
    /// The expert's dataset.
    pub expert: String,
    /// The coefficient the rule applies to it (mean over Θ entries; BCM's sum to more than 1).
    pub coefficient: f64,
    /// Half-width of its 95 % interval (standardised Θ units).
    pub interval_95: f64,
    /// Its share of the information the committee adds over the prior (0 at its prior).
    pub information_share: f64,
}

/// A held-out demonstration and every method's result on it.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct HeldOut {
    /// Its dataset's name.
    pub dataset: String,
    /// Its dataset's index.
    pub dataset_index: usize,
    /// Its index in the dataset (0-based).
    pub demo: usize,
    /// Its file, when loaded from a manifest.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub file: Option<PathBuf>,
    /// Its task vector.
    pub task: Vec<f64>,
    /// Its number of time stamps.
    pub n_samples: usize,
    /// Its time stamps, with [`EvaluateOptions::keep_trajectories`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub times: Option<Vec<f64>>,
    /// Its positions (rows), with [`EvaluateOptions::keep_trajectories`].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub positions: Option<Vec<Vec<f64>>>,
    /// One per method of [`Evaluation::methods`] that exists for this fold, in that order.
    pub scores: Vec<MethodScore>,
}

impl HeldOut {
    /// The outcome of `method`, if it exists for this fold.
    pub fn outcome(&self, method: &str) -> Option<&Outcome> {
        self.scores
            .iter()
            .find(|s| s.method == method)
            .map(|s| &s.outcome)
    }
}

/// An expert left out of a fold.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct DroppedExpert {
    /// The dataset.
    pub dataset: String,
    /// Why.
    pub reason: String,
}

/// One fold: what it held out, what it trained, and the held-out demonstrations' results.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Fold {
    /// Fold index (0-based, in dataset then demonstration order).
    pub index: usize,
    /// The held-out dataset (the held-out demonstration's dataset for [`Folds::Demo`]).
    pub dataset: String,
    /// The held-out demonstration's index in its dataset ([`Folds::Demo`] only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub demo: Option<usize>,
    /// Datasets whose experts this fold trained, in expert order.
    pub experts: Vec<String>,
    /// Datasets left out of the fold's library besides a held-out dataset.
    pub dropped: Vec<DroppedExpert>,
    /// `K` of the fold's library (chosen by BIC with [`LibraryParams::select_k`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub n_components: Option<usize>,
    /// The library's training error, if it failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub training_error: Option<String>,
    /// The held-out demonstrations.
    pub held_out: Vec<HeldOut>,
}

/// Order statistics of one error measure over the scored demonstrations.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stats {
    /// Median.
    pub median: f64,
    /// Mean.
    pub mean: f64,
    /// 95th percentile (linear interpolation between order statistics, numpy's default).
    pub p95: f64,
    /// Largest.
    pub worst: f64,
    /// Where the largest is: `(fold, dataset, demo)`.
    pub worst_at: (usize, String, usize),
}

/// One method's results over all folds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MethodSummary {
    /// The method.
    pub method: String,
    /// Demonstrations scored.
    pub n: usize,
    /// Demonstrations where training or prediction failed.
    pub n_failed: usize,
    /// Demonstrations where the method did not apply (see each [`Outcome::Skipped`]).
    pub n_skipped: usize,
    /// The first failure's message.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_failure: Option<String>,
    /// RMS over time (`None` if nothing was scored).
    pub rms: Option<Stats>,
    /// End-point error (`None` if nothing was scored).
    pub end: Option<Stats>,
    /// Path error (`None` if nothing was scored; see [`Outcome::Ok`]).
    pub path: Option<Stats>,
    /// Θ entries that fell back to the fallback rule, summed over the scored demonstrations.
    pub n_fallback: usize,
    /// Orientation RMS over time, degrees (`None` unless the library learned the orientation
    /// and the method predicts it; see [`AngleScore`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub angle_rms_deg: Option<Stats>,
    /// Orientation error at the end, degrees (as [`MethodSummary::angle_rms_deg`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub angle_end_deg: Option<Stats>,
}

/// The result of [`evaluate`]: every fold with its held-out demonstrations' scores per method,
/// and a summary per method. Holds what a report or a plot needs (task vectors, file names,
/// per-demonstration errors; trajectories with [`EvaluateOptions::keep_trajectories`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Evaluation {
    /// The library's name, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// What a fold held out.
    pub folds_kind: Folds,
    /// The datasets.
    pub datasets: Vec<String>,
    /// Position columns (the errors are in their units).
    pub columns: Vec<String>,
    /// Names of the task parameters (may be empty).
    pub task_names: Vec<String>,
    /// Methods in report order: rules, then experts, then `tpgmm`.
    pub methods: Vec<String>,
    /// The seed.
    pub seed: u64,
    /// `K` asked for (`None` with BIC selection; see [`Fold::n_components`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub n_components: Option<usize>,
    /// Remarks on how the evaluation ran (a communication expert trained per fold, dropped
    /// experts, TP-GMM skipped…).
    pub notes: Vec<String>,
    /// The folds, in order.
    pub folds: Vec<Fold>,
    /// One per method, in [`Evaluation::methods`] order.
    pub summary: Vec<MethodSummary>,
}

impl Evaluation {
    /// The summary of `method`.
    pub fn method(&self, method: &str) -> Option<&MethodSummary> {
        self.summary.iter().find(|s| s.method == method)
    }

    /// Every held-out demonstration, in fold order.
    pub fn held_out(&self) -> impl Iterator<Item = (&Fold, &HeldOut)> {
        self.folds
            .iter()
            .flat_map(|f| f.held_out.iter().map(move |h| (f, h)))
    }

    /// One CSV row per held-out demonstration and method: `fold, dataset, demo, file`, the task
    /// parameters (named after the task names, else `q1 …`), `method, status, rms, end, path,
    /// n_fallback, message`.
    ///
    /// # Errors
    /// [`MpfuseError::Invalid`] if the CSV writer fails (it writes to memory).
    pub fn to_csv(&self) -> Result<String> {
        let task_dim = self
            .held_out()
            .map(|(_, h)| h.task.len())
            .next()
            .unwrap_or(0);
        let task_cols: Vec<String> = if self.task_names.len() == task_dim {
            self.task_names.clone()
        } else {
            (1..=task_dim).map(|i| format!("q{i}")).collect()
        };
        let mut w = csv::Writer::from_writer(Vec::new());
        let err = |e: csv::Error| MpfuseError::Invalid {
            message: format!("CSV: {e}"),
        };
        let mut header: Vec<String> = ["fold", "dataset", "demo", "file"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        header.extend(task_cols);
        header.extend(
            [
                "method",
                "status",
                "rms",
                "end",
                "path",
                "n_fallback",
                "message",
                "angle_rms_deg",
                "angle_end_deg",
            ]
            .iter()
            .map(|s| s.to_string()),
        );
        w.write_record(&header).map_err(err)?;
        for (f, h) in self.held_out() {
            for s in &h.scores {
                let mut row = vec![
                    f.index.to_string(),
                    h.dataset.clone(),
                    h.demo.to_string(),
                    h.file
                        .as_ref()
                        .map(|p| p.display().to_string())
                        .unwrap_or_default(),
                ];
                row.extend(h.task.iter().map(|v| v.to_string()));
                row.push(s.method.clone());
                match &s.outcome {
                    Outcome::Ok {
                        rms,
                        end,
                        path,
                        n_fallback,
                        orientation,
                    } => row.extend([
                        "ok".into(),
                        rms.to_string(),
                        end.to_string(),
                        path.to_string(),
                        n_fallback.to_string(),
                        String::new(),
                        orientation.map_or(String::new(), |a| a.rms_deg.to_string()),
                        orientation.map_or(String::new(), |a| a.end_deg.to_string()),
                    ]),
                    Outcome::Failed { message } => row.extend([
                        "failed".into(),
                        String::new(),
                        String::new(),
                        String::new(),
                        String::new(),
                        message.clone(),
                        String::new(),
                        String::new(),
                    ]),
                    Outcome::Skipped { reason } => row.extend([
                        "skipped".into(),
                        String::new(),
                        String::new(),
                        String::new(),
                        String::new(),
                        reason.clone(),
                        String::new(),
                        String::new(),
                    ]),
                }
                w.write_record(&row).map_err(err)?;
            }
        }
        let bytes = w.into_inner().map_err(|e| MpfuseError::Invalid {
            message: format!("CSV: {e}"),
        })?;
        String::from_utf8(bytes).map_err(|e| MpfuseError::Invalid {
            message: format!("CSV: {e}"),
        })
    }
}

/// The name of a fusion rule in reports: `"bcm"`, `"rbcm"`, `"gpoe"`, `"poe"`, `"grbcm"`.
pub fn rule_name(rule: FusionRule) -> &'static str {
    match rule {
        FusionRule::Bcm => "bcm",
        FusionRule::Rbcm => "rbcm",
        FusionRule::Gpoe => "gpoe",
        FusionRule::Poe => "poe",
        FusionRule::Grbcm => "grbcm",
    }
}

/// The method name of dataset `name`'s expert alone: `"expert:<name>"`.
pub fn expert_method(name: &str) -> String {
    format!("expert:{name}")
}

/// The TP-GMM baseline's method name.
pub const TPGMM: &str = "tpgmm";

/// The contextual ProMP baseline (see [`promp_predict`]).
pub const PROMP: &str = "promp";

/// The contextual ProMP baseline (mp-promp, the recipe of movement_primitives): ProMP weights
/// of every training demonstration `demos` (rows `[t, x…]`) and one joint Gaussian over
/// `[task, weights, duration]`, conditioned on `task`; the mean positions at the query `times`,
/// read at phase `(t − times[0]) / T̂` clipped to `[0, 1]`, `T̂` the duration predicted from the
/// task (with [`ProMpParams::learn_duration`](mp_promp::ProMpParams::learn_duration); else the
/// query's own span, as on normalised time).
///
/// # Errors
/// mp-promp's, rendered (too few demonstrations, a singular task covariance, …).
pub fn promp_predict(
    params: &mp_promp::ProMpParams,
    demos: &[&DMatrix<f64>],
    tasks: &[Vec<f64>],
    task: &[f64],
    times: &[f64],
) -> std::result::Result<DMatrix<f64>, String> {
    let model = mp_promp::ContextualProMp::fit(params, demos.iter().copied(), tasks)
        .map_err(|e| format!("contextual ProMP fit: {e}"))?;
    let t0 = times.first().copied().unwrap_or(0.0);
    let duration = if params.learn_duration {
        model
            .predict_duration(task)
            .map_err(|e| format!("contextual ProMP duration: {e}"))?
            .0
    } else {
        times.last().copied().unwrap_or(1.0) - t0
    };
    if !(duration.is_finite() && duration > 0.0) {
        return Err(format!(
            "contextual ProMP predicts a duration of {duration}"
        ));
    }
    let phases: Vec<f64> = times
        .iter()
        .map(|t| ((t - t0) / duration).clamp(0.0, 1.0))
        .collect();
    let traj = model
        .predict(task, &phases)
        .map_err(|e| format!("contextual ProMP prediction: {e}"))?;
    let dim = traj.means.first().map_or(0, |m| m.len());
    Ok(DMatrix::from_fn(times.len(), dim, |r, c| traj.means[r][c]))
}

/// The plain average of the fold's training demonstrations (see [`average_demonstration`]).
pub const AVERAGE: &str = "average";

/// The average shifted by the held-out start's offset, fading linearly to zero (see
/// [`average_demonstration`]).
pub const AVERAGE_OFFSET: &str = "average+offset";

/// The sanity baselines of [`evaluate`]: the average of `demos` (rows `[t, x…]`) on a phase
/// axis, evaluated at the query times `times`, and the same shifted by `start − mean start`
/// with a weight fading linearly from 1 at the start to 0 at the end.
///
/// Every demonstration is read on its own phase `s = (t − t₀) / (t_end − t₀)` (linear
/// interpolation between samples); the query's phase is `(t − times[0]) / T̄`, `T̄` the mean
/// duration of `demos`, clipped to `[0, 1]` — so on normalised time the average is the
/// pointwise mean, and on own time stamps it moves at the demonstrations' mean speed. `start`
/// is where the query starts (the held-out demonstration's first position: where the robot
/// stands when it executes the movement). Returns `(average, shifted)`, one row per query time;
/// `None` without demonstrations or for a demonstration of zero duration.
pub fn average_demonstration(
    demos: &[&DMatrix<f64>],
    times: &[f64],
    start: &[f64],
) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
    let first = demos.first()?;
    let dim = first.ncols().checked_sub(1)?;
    if dim == 0 || start.len() != dim || times.is_empty() {
        return None;
    }
    let mut mean_duration = 0.0;
    for d in demos {
        let n = d.nrows();
        if n < 2 || d.ncols() != dim + 1 {
            return None;
        }
        let span = d[(n - 1, 0)] - d[(0, 0)];
        if !(span.is_finite() && span > 0.0) {
            return None;
        }
        mean_duration += span / demos.len() as f64;
    }
    let at = |d: &DMatrix<f64>, s: f64, c: usize| -> f64 {
        let n = d.nrows();
        let (t0, t1) = (d[(0, 0)], d[(n - 1, 0)]);
        let t = t0 + s * (t1 - t0);
        // First sample at or after t.
        let j = (1..n).find(|&j| d[(j, 0)] >= t).unwrap_or(n - 1);
        let (ta, tb) = (d[(j - 1, 0)], d[(j, 0)]);
        let w = if tb > ta {
            ((t - ta) / (tb - ta)).clamp(0.0, 1.0)
        } else {
            1.0
        };
        d[(j - 1, c + 1)] * (1.0 - w) + d[(j, c + 1)] * w
    };
    let n_d = demos.len() as f64;
    let mean_start: Vec<f64> = (0..dim)
        .map(|c| demos.iter().map(|d| d[(0, c + 1)]).sum::<f64>() / n_d)
        .collect();
    let mut avg = DMatrix::zeros(times.len(), dim);
    let mut shifted = DMatrix::zeros(times.len(), dim);
    for (r, &t) in times.iter().enumerate() {
        let s = ((t - times[0]) / mean_duration).clamp(0.0, 1.0);
        for c in 0..dim {
            let m = demos.iter().map(|d| at(d, s, c)).sum::<f64>() / n_d;
            avg[(r, c)] = m;
            shifted[(r, c)] = m + (start[c] - mean_start[c]) * (1.0 - s);
        }
    }
    Some((avg, shifted))
}

/// One fold's plan: what it holds out and which demonstrations train it.
#[derive(Debug, Clone, PartialEq)]
struct Plan {
    /// Held-out dataset and, for demo folds, demonstration.
    dataset: usize,
    demo: Option<usize>,
    /// Per dataset: the demonstrations kept (indices), empty for a held-out dataset.
    keep: Vec<Vec<usize>>,
}

impl Plan {
    fn held_out(&self, data: &EvalData) -> Vec<(usize, usize)> {
        match self.demo {
            Some(i) => vec![(self.dataset, i)],
            None => (0..data.datasets[self.dataset].len())
                .map(|i| (self.dataset, i))
                .collect(),
        }
    }

    fn describe(&self, data: &EvalData) -> String {
        match self.demo {
            Some(i) => format!(
                "dataset `{}`, demo {} (of {})",
                data.names[self.dataset],
                i + 1,
                data.datasets[self.dataset].len()
            ),
            None => format!("dataset `{}`", data.names[self.dataset]),
        }
    }
}

/// Cross-validates the library `data` (see the [module documentation](self)); `progress`, if
/// given, is called with `(folds done, folds in all)` from the worker threads as folds finish
/// (and once with `(0, n)` before the first).
///
/// # Errors
/// [`EvaluateError::TooFewDatasets`] for [`Folds::Dataset`] on fewer than 2 datasets,
/// [`EvaluateError::TooFewToTrain`] when a fold would keep no dataset of 2 demonstrations,
/// [`EvaluateError::NoMethods`], [`EvaluateError::NoFrames`], [`EvaluateError::Invalid`] (no
/// datasets, duplicate dataset names or rules), [`EvaluateError::ThreadPool`];
/// [`MpfuseError::Framework`] for invalid library parameters. Failures inside a fold are not
/// errors: they are recorded in the result.
pub fn evaluate(
    data: &EvalData,
    opts: &EvaluateOptions,
    progress: Option<&(dyn Fn(usize, usize) + Sync)>,
) -> Result<Evaluation> {
    let plan = EvalPlan::new(data, opts)?;
    let total = plan.n_folds();
    let done = AtomicUsize::new(0);
    if let Some(p) = progress {
        p(0, total);
    }
    let run = || -> Vec<Fold> {
        (0..total)
            .into_par_iter()
            .map(|index| {
                let fold = plan.fold(data, opts, index);
                let n = done.fetch_add(1, Ordering::SeqCst) + 1;
                if let Some(p) = progress {
                    p(n, total);
                }
                fold
            })
            .collect()
    };
    let folds = if opts.threads == 0 {
        run()
    } else {
        rayon::ThreadPoolBuilder::new()
            .num_threads(opts.threads)
            .build()
            .map_err(|e| EvaluateError::ThreadPool {
                threads: opts.threads,
                message: e.to_string(),
            })?
            .install(run)
    };
    plan.assemble(data, opts, folds)
}

/// What [`evaluate`] decided before running any fold: the checked options, the methods, the
/// folds. [`EvalPlan::fold`] runs one fold (anywhere: a distributed engine runs them as
/// tasks, each on the same data and options) and [`EvalPlan::assemble`] puts the folds, in
/// any completion order, into the [`Evaluation`] that [`evaluate`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalPlan {
    rules: Vec<FusionRule>,
    library: LibraryParams,
    per_fold_communication: bool,
    tp_params: Option<TpGmmParams>,
    plans: Vec<Plan>,
    methods: Vec<String>,
    notes: Vec<String>,
}

impl EvalPlan {
    /// The plan of [`evaluate`] for `data` with `opts`.
    ///
    /// # Errors
    /// As [`evaluate`], for everything that is wrong before a fold runs.
    pub fn new(data: &EvalData, opts: &EvaluateOptions) -> Result<Self> {
        opts.library.validate()?;
        if data.datasets.is_empty() || data.n_demos() == 0 {
            return Err(invalid("the library has no demonstrations".into()));
        }
        for (i, n) in data.names.iter().enumerate() {
            if data.names[..i].contains(n) {
                return Err(invalid(format!("duplicate dataset name `{n}`")));
            }
        }
        let rules = opts.resolved_rules();
        for (i, r) in rules.iter().enumerate() {
            if rules[..i].contains(r) {
                return Err(invalid(format!("rule `{}` given twice", rule_name(*r))));
            }
        }
        let use_tpgmm = match opts.tpgmm {
            TpGmmMode::Off => false,
            TpGmmMode::Auto => data.has_frames(),
            TpGmmMode::On if data.has_frames() => true,
            TpGmmMode::On => return Err(EvaluateError::NoFrames.into()),
        };
        if rules.is_empty() && !opts.experts && !use_tpgmm && !opts.baselines && !opts.promp {
            return Err(EvaluateError::NoMethods.into());
        }
        let mut notes = Vec::new();
        let mut library = opts.library.clone();
        library.seed = opts.seed;
        library.n_threads = 0;
        if library.task_frame.is_none() {
            library.task_frame.clone_from(&data.task_frame);
        }
        let per_fold_communication =
            rules.contains(&FusionRule::Grbcm) && library.communication.is_none();
        if let Some(c) = library.communication.as_mut() {
            c.seed = opts.seed;
        }
        if per_fold_communication {
            notes.push(format!(
                "grbcm: a communication expert of half the fold's demonstrations (at most {MAX_COMMUNICATION_DEMOS}) is trained in every fold"
            ));
        }
        if opts.tpgmm == TpGmmMode::Auto && !use_tpgmm {
            notes.push("tpgmm: not run, the demonstrations have no frames".into());
        }
        let plans = plan(data, opts.folds)?;
        let mut methods: Vec<String> = rules.iter().map(|r| rule_name(*r).to_string()).collect();
        if opts.experts {
            methods.extend(data.names.iter().map(|n| expert_method(n)));
        }
        if use_tpgmm {
            methods.push(TPGMM.into());
        }
        if opts.promp {
            methods.push(PROMP.into());
        }
        if opts.baselines {
            methods.push(AVERAGE.into());
            methods.push(AVERAGE_OFFSET.into());
        }
        let mut tp_params = opts.tpgmm_params.clone();
        tp_params.seed = opts.seed;
        Ok(Self {
            rules,
            library,
            per_fold_communication,
            tp_params: use_tpgmm.then_some(tp_params),
            plans,
            methods,
            notes,
        })
    }

    /// Number of folds.
    pub fn n_folds(&self) -> usize {
        self.plans.len()
    }

    /// Fold `index` (`< n_folds`) on `data` with `opts` (those of [`EvalPlan::new`]); a fold
    /// out of range is a fold that records the error.
    pub fn fold(&self, data: &EvalData, opts: &EvaluateOptions, index: usize) -> Fold {
        let ctx = Ctx {
            data,
            opts,
            rules: &self.rules,
            library: &self.library,
            per_fold_communication: self.per_fold_communication,
            tp_params: self.tp_params.as_ref(),
        };
        match self.plans.get(index) {
            Some(plan) => ctx.run_fold(index, plan),
            None => Fold {
                index,
                dataset: String::new(),
                demo: None,
                experts: Vec::new(),
                dropped: Vec::new(),
                n_components: None,
                training_error: Some(format!(
                    "fold {index} of a plan of {} folds",
                    self.plans.len()
                )),
                held_out: Vec::new(),
            },
        }
    }

    /// The [`Evaluation`] of every fold, given in any order.
    ///
    /// # Errors
    /// [`EvaluateError::Invalid`] unless `folds` holds each fold of the plan exactly once.
    pub fn assemble(
        self,
        data: &EvalData,
        opts: &EvaluateOptions,
        mut folds: Vec<Fold>,
    ) -> Result<Evaluation> {
        folds.sort_by_key(|f| f.index);
        if folds.len() != self.plans.len() || folds.iter().enumerate().any(|(i, f)| f.index != i) {
            return Err(invalid(format!(
                "{} folds for a plan of {} (each exactly once)",
                folds.len(),
                self.plans.len()
            )));
        }
        let mut notes = self.notes;
        let mut dropped: Vec<String> = Vec::new();
        for f in &folds {
            for d in &f.dropped {
                if !dropped.contains(&d.dataset) {
                    dropped.push(d.dataset.clone());
                }
            }
        }
        for d in dropped {
            let n = folds
                .iter()
                .filter(|f| f.dropped.iter().any(|x| x.dataset == d))
                .count();
            notes.push(format!(
                "expert:{d}: dropped from {n} fold(s), its dataset kept fewer than 2 demonstrations"
            ));
        }
        let summary = self.methods.iter().map(|m| summarise(m, &folds)).collect();
        Ok(Evaluation {
            name: data.name.clone(),
            folds_kind: opts.folds,
            datasets: data.names.clone(),
            columns: data.columns.iter().skip(1).cloned().collect(),
            task_names: data.task_names.clone(),
            methods: self.methods,
            seed: opts.seed,
            n_components: opts
                .library
                .select_k
                .is_none()
                .then_some(opts.library.n_components),
            notes,
            folds,
            summary,
        })
    }
}

/// The folds of `data`, checked to be trainable.
fn plan(data: &EvalData, folds: Folds) -> Result<Vec<Plan>> {
    let all: Vec<Vec<usize>> = data
        .datasets
        .iter()
        .map(|d| (0..d.len()).collect())
        .collect();
    let plans: Vec<Plan> = match folds {
        Folds::Demo => data
            .datasets
            .iter()
            .enumerate()
            .flat_map(|(k, d)| (0..d.len()).map(move |i| (k, i)))
            .map(|(k, i)| {
                let mut keep = all.clone();
                keep[k].retain(|&j| j != i);
                Plan {
                    dataset: k,
                    demo: Some(i),
                    keep,
                }
            })
            .collect(),
        Folds::Dataset => {
            if data.datasets.len() < 2 {
                return Err(EvaluateError::TooFewDatasets {
                    n_datasets: data.datasets.len(),
                }
                .into());
            }
            (0..data.datasets.len())
                .map(|k| {
                    let mut keep = all.clone();
                    keep[k].clear();
                    Plan {
                        dataset: k,
                        demo: None,
                        keep,
                    }
                })
                .collect()
        }
    };
    for p in &plans {
        if !p.keep.iter().any(|k| k.len() >= 2) {
            return Err(EvaluateError::TooFewToTrain {
                held_out: p.describe(data),
            }
            .into());
        }
    }
    Ok(plans)
}

/// What every fold shares.
struct Ctx<'a> {
    data: &'a EvalData,
    opts: &'a EvaluateOptions,
    rules: &'a [FusionRule],
    library: &'a LibraryParams,
    per_fold_communication: bool,
    tp_params: Option<&'a TpGmmParams>,
}

impl Ctx<'_> {
    fn run_fold(&self, index: usize, plan: &Plan) -> Fold {
        let data = self.data;
        // The fold's library: datasets that kept at least 2 demonstrations.
        let mut experts = Vec::new();
        let mut dropped = Vec::new();
        let mut train = Vec::new();
        for (k, keep) in plan.keep.iter().enumerate() {
            if plan.demo.is_none() && k == plan.dataset {
                continue;
            }
            if keep.len() < 2 {
                dropped.push(DroppedExpert {
                    dataset: data.names[k].clone(),
                    reason: format!(
                        "dataset `{}` keeps {} demonstration(s) in this fold; an expert needs 2",
                        data.names[k],
                        keep.len()
                    ),
                });
                continue;
            }
            experts.push(k);
            train.push(Dataset::new(
                keep.iter()
                    .map(|&i| data.datasets[k][i].demo.clone())
                    .collect(),
            ));
        }
        let mut params = self.library.clone();
        if self.per_fold_communication {
            let n: usize = train.iter().map(Dataset::n_demos).sum();
            if n >= 4 {
                let mut c = CommunicationParams::default();
                c.n_demos = (n / 2).min(MAX_COMMUNICATION_DEMOS);
                c.seed = self.opts.seed;
                params.communication = Some(c);
            }
        }
        let lib = Library::train(&params, &train);
        let training_error = lib.as_ref().err().map(|e| format!("training: {e}"));
        // TP-GMM on every kept demonstration with frames (a single pooled model).
        let tp = self.tp_params.map(|tp| {
            let demos: Vec<TpDemonstration> = plan
                .keep
                .iter()
                .enumerate()
                .flat_map(|(k, keep)| keep.iter().map(move |&i| &data.datasets[k][i]))
                .filter_map(|d| {
                    d.tp_frames
                        .as_ref()
                        .ok()
                        .map(|f| TpDemonstration::new(d.demo.samples.clone(), f.clone()))
                })
                .collect();
            tp.fit(&demos).map_err(|e| format!("TP-GMM fit: {e}"))
        });
        let lib_ref = match (&lib, &training_error) {
            (Ok(l), _) => Ok(l),
            (Err(_), e) => Err(e.as_deref().unwrap_or("training failed")),
        };
        let kept_demos: Vec<&Demonstration> = plan
            .keep
            .iter()
            .enumerate()
            .flat_map(|(k, keep)| keep.iter().map(move |&i| &data.datasets[k][i].demo))
            .collect();
        let held_out = plan
            .held_out(data)
            .into_iter()
            .map(|(k, i)| self.score((k, i), lib_ref, &experts, &dropped, &tp, &kept_demos))
            .collect();
        Fold {
            index,
            dataset: data.names[plan.dataset].clone(),
            demo: plan.demo,
            experts: experts.iter().map(|&k| data.names[k].clone()).collect(),
            dropped,
            n_components: lib.as_ref().ok().map(|l| l.params().n_components),
            training_error,
            held_out,
        }
    }

    /// Every method on held-out demonstration `i` of dataset `k`; `kept_demos` are the fold's
    /// training demonstrations (for the baselines).
    fn score(
        &self,
        (k, i): (usize, usize),
        lib: std::result::Result<&Library, &str>,
        experts: &[usize],
        dropped: &[DroppedExpert],
        tp: &Option<std::result::Result<mp_tpgmm::TpGmm, String>>,
        kept_demos: &[&Demonstration],
    ) -> HeldOut {
        let kept: Vec<&DMatrix<f64>> = kept_demos.iter().map(|d| &d.samples).collect();
        let data = self.data;
        let d = &data.datasets[k][i];
        let samples = &d.demo.samples;
        let times: Vec<f64> = samples.column(0).iter().copied().collect();
        let truth = samples.columns(1, samples.ncols() - 1).into_owned();
        let keep = self.opts.keep_trajectories;
        let mut scores = Vec::new();
        let untrained = |message: &str| Outcome::Failed {
            message: message.to_string(),
        };
        for &rule in self.rules {
            let mut committee = Vec::new();
            let (outcome, trajectory) = match lib {
                Err(m) => (untrained(m), None),
                Ok(lib) => {
                    let mut po = PredictOptions::new(rule);
                    po.times = TimeGrid::Given(times.clone());
                    match lib.predict(&d.demo.task, &po) {
                        Ok(p) => {
                            committee = p
                                .experts
                                .iter()
                                .zip(experts)
                                .map(|(e, &j)| CommitteeMember {
                                    expert: data.names[j].clone(),
                                    coefficient: e.coefficient,
                                    interval_95: e.interval_95,
                                    information_share: e.information_share,
                                })
                                .collect();
                            with_angles(
                                compare(&p.trajectory.mean, &truth, p.fusion.n_fallback(), keep),
                                p.trajectory
                                    .orientation
                                    .as_ref()
                                    .map(|o| o.quats.as_slice()),
                                d.demo.orientation.as_deref(),
                            )
                        }
                        Err(e) => (
                            Outcome::Failed {
                                message: format!("prediction: {e}"),
                            },
                            None,
                        ),
                    }
                }
            };
            scores.push(MethodScore {
                method: rule_name(rule).into(),
                outcome,
                trajectory,
                committee,
            });
        }
        if self.opts.experts {
            for (j, name) in data.names.iter().enumerate() {
                let (outcome, trajectory) = match experts.iter().position(|&e| e == j) {
                    Some(e) => match lib {
                        Err(m) => (untrained(m), None),
                        Ok(lib) => {
                            match lib.predict_expert(
                                e,
                                &d.demo.task,
                                &TimeGrid::Given(times.clone()),
                            ) {
                                Ok((_, t)) => with_angles(
                                    compare(&t.mean, &truth, 0, keep),
                                    t.orientation.as_ref().map(|o| o.quats.as_slice()),
                                    d.demo.orientation.as_deref(),
                                ),
                                Err(err) => (
                                    Outcome::Failed {
                                        message: format!("prediction: {err}"),
                                    },
                                    None,
                                ),
                            }
                        }
                    },
                    None => match dropped.iter().find(|x| &x.dataset == name) {
                        Some(x) => (
                            Outcome::Skipped {
                                reason: x.reason.clone(),
                            },
                            None,
                        ),
                        // The held-out dataset of a dataset fold: no such column.
                        None => continue,
                    },
                };
                scores.push(MethodScore {
                    method: expert_method(name),
                    outcome,
                    trajectory,
                    committee: Vec::new(),
                });
            }
        }
        if let Some(tp) = tp {
            let (outcome, trajectory) = match (&d.tp_frames, tp) {
                (Err(reason), _) => (
                    Outcome::Skipped {
                        reason: reason.clone(),
                    },
                    None,
                ),
                (Ok(_), Err(message)) => (
                    Outcome::Failed {
                        message: message.clone(),
                    },
                    None,
                ),
                (Ok(frames), Ok(model)) => match model.reproduce(frames, &times) {
                    Ok(r) => {
                        let mean = DMatrix::from_fn(r.n_steps(), r.n_out(), |s, c| r.mean(s)[c]);
                        compare(&mean, &truth, 0, keep)
                    }
                    Err(e) => (
                        Outcome::Failed {
                            message: format!("TP-GMM reproduction: {e}"),
                        },
                        None,
                    ),
                },
            };
            scores.push(MethodScore {
                method: TPGMM.into(),
                outcome,
                trajectory,
                committee: Vec::new(),
            });
        }
        if self.opts.promp {
            let tasks: Vec<Vec<f64>> = kept_demos.iter().map(|d| d.task.clone()).collect();
            let (outcome, trajectory) =
                match promp_predict(&self.opts.promp_params, &kept, &tasks, &d.demo.task, &times) {
                    Ok(mean) => compare(&mean, &truth, 0, keep),
                    Err(message) => (Outcome::Failed { message }, None),
                };
            scores.push(MethodScore {
                method: PROMP.into(),
                outcome,
                trajectory,
                committee: Vec::new(),
            });
        }
        if self.opts.baselines {
            let start: Vec<f64> = truth.row(0).iter().copied().collect();
            let both = average_demonstration(&kept, &times, &start);
            for (name, pick) in [(AVERAGE, 0), (AVERAGE_OFFSET, 1)] {
                let (outcome, trajectory) = match &both {
                    Some(b) => compare(if pick == 0 { &b.0 } else { &b.1 }, &truth, 0, keep),
                    None => (
                        Outcome::Failed {
                            message: "no training demonstration of positive duration".into(),
                        },
                        None,
                    ),
                };
                scores.push(MethodScore {
                    method: name.into(),
                    outcome,
                    trajectory,
                    committee: Vec::new(),
                });
            }
        }
        HeldOut {
            dataset: data.names[k].clone(),
            dataset_index: k,
            demo: i,
            file: d.file.clone(),
            task: d.demo.task.clone(),
            n_samples: times.len(),
            times: keep.then(|| times.clone()),
            positions: keep.then(|| rows(&truth)),
            scores,
        }
    }
}

/// Rows of a matrix.
fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

/// RMS over time and end-point error of `pred` against `truth` (same shape; a shape mismatch or
/// a non-finite error is a failure, never a NaN score).
fn compare(
    pred: &DMatrix<f64>,
    truth: &DMatrix<f64>,
    n_fallback: usize,
    keep: bool,
) -> (Outcome, Option<Vec<Vec<f64>>>) {
    let trajectory = keep.then(|| rows(pred));
    if pred.shape() != truth.shape() || pred.nrows() == 0 {
        return (
            Outcome::Failed {
                message: format!(
                    "prediction of shape {:?} for a demonstration of shape {:?}",
                    pred.shape(),
                    truth.shape()
                ),
            },
            trajectory,
        );
    }
    let n = pred.nrows();
    let sq: Vec<f64> = (0..n)
        .map(|s| (pred.row(s) - truth.row(s)).norm_squared())
        .collect();
    let rms = (sq.iter().sum::<f64>() / n as f64).sqrt();
    let end = sq[n - 1].sqrt();
    let path =
        0.5 * (mean_distance_to_polyline(pred, truth) + mean_distance_to_polyline(truth, pred));
    if !(rms.is_finite() && end.is_finite() && path.is_finite()) {
        return (
            Outcome::Failed {
                message: "the prediction is not finite".into(),
            },
            trajectory,
        );
    }
    (
        Outcome::Ok {
            rms,
            end,
            path,
            n_fallback,
            orientation: None,
        },
        trajectory,
    )
}

/// The mean over the rows of `points` of the distance to the polyline through the rows of
/// `line` (point-to-segment distances; a one-row line is a point).
pub fn mean_distance_to_polyline(points: &DMatrix<f64>, line: &DMatrix<f64>) -> f64 {
    let (n, m) = (points.nrows(), line.nrows());
    if n == 0 || m == 0 {
        return f64::NAN;
    }
    let dim = points.ncols();
    let mut total = 0.0;
    for i in 0..n {
        let mut best = f64::INFINITY;
        for j in 0..m {
            let seg_end = if j + 1 < m { j + 1 } else { j };
            // Project point i on the segment [line_j, line_{j+1}].
            let (mut dd, mut dp) = (0.0, 0.0);
            for c in 0..dim {
                let d = line[(seg_end, c)] - line[(j, c)];
                dd += d * d;
                dp += d * (points[(i, c)] - line[(j, c)]);
            }
            let u = if dd > 0.0 {
                (dp / dd).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut d2 = 0.0;
            for c in 0..dim {
                let q = line[(j, c)] + u * (line[(seg_end, c)] - line[(j, c)]);
                d2 += (points[(i, c)] - q).powi(2);
            }
            best = best.min(d2);
        }
        total += best.sqrt();
    }
    total / n as f64
}

/// The `p`-quantile of sorted `s` with linear interpolation (numpy's default).
fn quantile(s: &[f64], p: f64) -> f64 {
    let x = p * (s.len() - 1) as f64;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    s[lo] + (x - lo as f64) * (s[hi] - s[lo])
}

fn stats(v: &[(f64, (usize, String, usize))]) -> Option<Stats> {
    if v.is_empty() {
        return None;
    }
    let mut s: Vec<f64> = v.iter().map(|x| x.0).collect();
    s.sort_by(f64::total_cmp);
    // The first of the largest, in fold order.
    let worst = v
        .iter()
        .fold(None::<&(f64, (usize, String, usize))>, |b, x| match b {
            Some(b) if b.0 >= x.0 => Some(b),
            _ => Some(x),
        })?;
    Some(Stats {
        median: quantile(&s, 0.5),
        mean: s.iter().sum::<f64>() / s.len() as f64,
        p95: quantile(&s, 0.95),
        worst: worst.0,
        worst_at: worst.1.clone(),
    })
}

fn summarise(method: &str, folds: &[Fold]) -> MethodSummary {
    let mut rms = Vec::new();
    let mut end = Vec::new();
    let mut path = Vec::new();
    let (mut angle_rms, mut angle_end) = (Vec::new(), Vec::new());
    let (mut n_failed, mut n_skipped, mut n_fallback) = (0, 0, 0);
    let mut first_failure = None;
    for f in folds {
        for h in &f.held_out {
            let at = (f.index, h.dataset.clone(), h.demo);
            match h.outcome(method) {
                Some(Outcome::Ok {
                    rms: r,
                    end: e,
                    path: pe,
                    n_fallback: nf,
                    orientation,
                }) => {
                    if let Some(a) = orientation {
                        angle_rms.push((a.rms_deg, at.clone()));
                        angle_end.push((a.end_deg, at.clone()));
                    }
                    rms.push((*r, at.clone()));
                    path.push((*pe, at.clone()));
                    end.push((*e, at));
                    n_fallback += nf;
                }
                Some(Outcome::Failed { message }) => {
                    n_failed += 1;
                    first_failure.get_or_insert_with(|| message.clone());
                }
                Some(Outcome::Skipped { .. }) => n_skipped += 1,
                None => {}
            }
        }
    }
    MethodSummary {
        method: method.into(),
        n: rms.len(),
        n_failed,
        n_skipped,
        first_failure,
        rms: stats(&rms),
        end: stats(&end),
        path: stats(&path),
        n_fallback,
        angle_rms_deg: stats(&angle_rms),
        angle_end_deg: stats(&angle_end),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_like_numpy() {
        let s = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&s, 0.5), 2.5);
        assert!((quantile(&s, 0.95) - 3.85).abs() < 1e-12);
        assert_eq!(quantile(&[7.0], 0.95), 7.0);
    }

    #[test]
    fn average_demonstration_reads_each_demo_on_its_phase() {
        // Two straight demos of durations 1 and 3, from (0, 0) and (2, 0) to (1, 1): on the
        // mean duration 2 the average at t = 1 is each demo's midpoint.
        let a = DMatrix::from_row_slice(3, 3, &[0.0, 0.0, 0.0, 0.5, 0.5, 0.5, 1.0, 1.0, 1.0]);
        let b = DMatrix::from_row_slice(2, 3, &[0.0, 2.0, 0.0, 3.0, 1.0, 1.0]);
        let (avg, shifted) =
            average_demonstration(&[&a, &b], &[0.0, 1.0, 2.0, 5.0], &[3.0, 0.0]).expect("ok");
        let mid = [(0.5 + 1.5) / 2.0, 0.5];
        for c in 0..2 {
            assert!((avg[(0, c)] - [1.0, 0.0][c]).abs() < 1e-15);
            assert!((avg[(1, c)] - mid[c]).abs() < 1e-15);
            assert!((avg[(2, c)] - 1.0).abs() < 1e-15);
            // Past the mean duration: the end.
            assert!((avg[(3, c)] - 1.0).abs() < 1e-15);
        }
        // The start offset (3, 0) − (1, 0) = (2, 0), in full at the start, half at phase 1/2,
        // gone at the end.
        assert!((shifted[(0, 0)] - 3.0).abs() < 1e-15);
        assert!((shifted[(1, 0)] - (mid[0] + 1.0)).abs() < 1e-15);
        assert!((shifted[(2, 0)] - 1.0).abs() < 1e-15);
        // No demo, a zero-duration demo, a start of the wrong length: None.
        assert!(average_demonstration(&[], &[0.0], &[0.0, 0.0]).is_none());
        let flat = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
        assert!(average_demonstration(&[&a, &flat], &[0.0], &[0.0, 0.0]).is_none());
        assert!(average_demonstration(&[&a], &[0.0], &[0.0]).is_none());
    }

    #[test]
    fn contextual_promp_regresses_on_the_task_and_ignores_identical_tasks() {
        let demo = |k: f64| {
            DMatrix::from_fn(20, 2, |r, c| {
                let t = r as f64 / 19.0;
                if c == 0 { t } else { k * t }
            })
        };
        let (a, b) = (demo(1.0), demo(2.0));
        let params = mp_promp::ProMpParams::new(8);
        let times: Vec<f64> = (0..5).map(|i| f64::from(i) / 4.0).collect();
        let between = promp_predict(&params, &[&a, &b], &[vec![1.0], vec![2.0]], &[1.5], &times)
            .expect("two tasks");
        let beyond = promp_predict(&params, &[&a, &b], &[vec![1.0], vec![2.0]], &[3.0], &times)
            .expect("two tasks");
        // Identical tasks carry no information: the prediction is the demonstrations' mean
        // (the singular task covariance is jittered and reported by mp-promp, not an error).
        let same = promp_predict(&params, &[&a, &b], &[vec![1.0], vec![1.0]], &[3.0], &times)
            .expect("identical tasks");
        for (r, t) in times.iter().enumerate() {
            assert!((between[(r, 0)] - 1.5 * t).abs() < 0.02, "{between}");
            assert!((beyond[(r, 0)] - 3.0 * t).abs() < 0.04, "{beyond}");
            assert!((same[(r, 0)] - between[(r, 0)]).abs() < 1e-9, "{same}");
        }
        // A duration that cannot be read: an error naming the ProMP.
        let mut timed = params.clone();
        timed.learn_duration = true;
        let err = promp_predict(&timed, &[&a], &[vec![1.0]], &[1.5], &times).expect_err("one demo");
        assert!(err.contains("contextual ProMP"), "{err}");
    }

    #[test]
    fn path_error_ignores_timing_and_uses_segments() {
        // A straight line sampled at 3 points and the same line sampled at 5 points at other
        // times: no path error at all, though the RMS over time is not 0.
        let a = DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 1.0, 0.0, 2.0, 0.0]);
        let b = DMatrix::from_row_slice(5, 2, &[0.0, 0.0, 0.1, 0.0, 0.3, 0.0, 1.7, 0.0, 2.0, 0.0]);
        assert_eq!(mean_distance_to_polyline(&b, &a), 0.0);
        assert_eq!(mean_distance_to_polyline(&a, &b), 0.0);
        // A parallel line 0.5 above: every point is 0.5 from the other polyline.
        let c = DMatrix::from_row_slice(2, 2, &[0.0, 0.5, 2.0, 0.5]);
        assert!((mean_distance_to_polyline(&c, &a) - 0.5).abs() < 1e-15);
        assert!((mean_distance_to_polyline(&a, &c) - 0.5).abs() < 1e-15);
    }

    #[test]
    fn angles_are_rotation_angles_whatever_the_sign() {
        // Truth: identity twice. Prediction: 10° about z, then the identity written as −q.
        let (s, c) = 5f64.to_radians().sin_cos();
        let pred = [[c, 0.0, 0.0, s], [-1.0, 0.0, 0.0, 0.0]];
        let truth = [[1.0, 0.0, 0.0, 0.0]; 2];
        let m = DMatrix::from_row_slice(2, 1, &[0.0, 0.0]);
        let (o, _) = with_angles(compare(&m, &m, 0, false), Some(&pred[..]), Some(&truth[..]));
        let Outcome::Ok {
            orientation: Some(a),
            ..
        } = o
        else {
            panic!("{o:?}");
        };
        assert!((a.rms_deg - (100.0f64 / 2.0).sqrt()).abs() < 1e-9, "{a:?}");
        assert!(a.end_deg.abs() < 1e-9, "{a:?}");
        // A count mismatch or no truth: no score, never a wrong one.
        let (o, _) = with_angles(
            compare(&m, &m, 0, false),
            Some(&pred[..]),
            Some(&truth[..1]),
        );
        assert!(matches!(
            o,
            Outcome::Ok {
                orientation: None,
                ..
            }
        ));
        let (o, _) = with_angles(compare(&m, &m, 0, false), Some(&pred[..]), None);
        assert!(matches!(
            o,
            Outcome::Ok {
                orientation: None,
                ..
            }
        ));
    }

    #[test]
    fn compare_is_rms_over_time_and_end_distance() {
        let truth = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.0, 0.0]);
        let pred = DMatrix::from_row_slice(2, 2, &[3.0, 4.0, 0.0, 1.0]);
        let (o, _) = compare(&pred, &truth, 0, false);
        // Distances 5 and 1: RMS sqrt((25 + 1) / 2), end 1.
        assert_eq!(
            o,
            Outcome::Ok {
                rms: 13f64.sqrt(),
                end: 1.0,
                // Prediction to the truth (a point): 5 and 1; the truth to the segment
                // (3,4)–(0,1): 1 at its end (the foot of the perpendicular is off the segment).
                path: 0.5 * (3.0 + 1.0),
                n_fallback: 0,
                orientation: None,
            }
        );
        let bad = DMatrix::from_row_slice(2, 2, &[f64::NAN, 0.0, 0.0, 0.0]);
        assert!(matches!(
            compare(&bad, &truth, 0, false).0,
            Outcome::Failed { .. }
        ));
    }
}
