//! Training in stages, for a library whose datasets live on several machines (issue 22).
//!
//! [`Library::train`] is a sequence of per-dataset work (phase, EM, shared time windows,
//! refits, Θ encoding, GP experts) and library-wide decisions that need every dataset (the
//! task blend, `K` by BIC, the shared windows, the frames, the Θ standardisation, the task
//! scaling, the trend, the duration model, the length-scale bounds, the shared
//! hyperparameters, GRBCM's communication expert). Here the two are apart:
//!
//! - a [`ShardTraining`] holds one shard's datasets and what has been computed on them, where
//!   the data is; [`ShardTraining::summary`] is the little the coordinator needs of it at each
//!   stage (start and end points, EM's mixtures, Θ rows: never the samples);
//!   [`ShardTraining::apply`] runs the next stage with the coordinator's [`Directive`];
//! - a [`TrainPlan`] takes every shard's summary, in shard order, and decides what is
//!   library-wide ([`TrainPlan::step`]): the next [`Directive`], or at the end the
//!   [`TrainTemplate`] with which every shard fits its own experts ([`ShardTraining::finish`])
//!   into a shard library (a [`Library`] of its experts, as [`Library::into_shards`] makes).
//!
//! [`Library::train`] itself runs exactly these stages with one shard, so a library trained in
//! any number of shards is the one-machine library to the bit (the reductions run in the same
//! order on the same values; `tests.rs` checks it for several presets and splits).
//!
//! Every type here is `serde`: a distributed engine ships states, summaries, directives and
//! templates between processes (the Python package's `mpfuse.distributed` on Dask). Every step
//! is a pure function of its inputs, so a stage recomputed after a lost worker gives the same
//! result.
//!
//! Cost: the coordinator gathers per demonstration its start and end points, its mixture
//! (`K (1 + D + D²)` numbers, twice) and its Θ row, and holds the Θ rows and task vectors of
//! the whole library for the library-wide fits: `O(N_demos · P)` memory on one machine.
//!
//! Not here: moving anything between machines, and the progress reports of
//! [`Library::train_with_progress`] (a distributed engine has its own).

use chacha20::ChaCha8Rng;
use mp_gmm::Gmm;
use nalgebra::DMatrix;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::blend::{BlendPoints, TaskBlend};
use crate::data::{Dataset, Dims, validate_dataset};
use crate::error::{COMMUNICATION_EXPERT, FrameworkError, Result};
use crate::experts::{Fitter, SharedHyper};
use crate::frames::{Frame, FrameAssignment};
use crate::library::{
    Communication, Fitted, Library, TrainReport, assign_frames, augment, check_explicit_frames,
    encode_demo, end_time, finish_dataset, fit_gmms, mean_signal, phase_dataset, shared_partition,
    task_frames, task_matrix, theta_matrix, time_range, vstack_rows,
};
use crate::orientation::{OrientationCodec, OrientationPoints};
use crate::params::{LibraryParams, TaskScaling, TimeAxis, TimePartition};
use crate::residual::ResidualBasis;
use crate::theta::{Standardisation, ThetaCodec};
use crate::trend::{LibraryTrend, Timing};

/// One shard's part of a training: its datasets and the stages run on them so far.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardTraining {
    params: LibraryParams,
    /// The shard's index (errors are wrapped in [`FrameworkError::InShard`]), or `None` for
    /// the whole library on one machine.
    shard: Option<usize>,
    /// Index in the library of the shard's first dataset.
    first: usize,
    /// The datasets: on phase ([`TimeAxis::Phase`]), without the task blend once it is known.
    datasets: Vec<Dataset>,
    /// Per dataset, the demonstrations' durations ([`TimeAxis::Phase`]).
    durations: Vec<Vec<f64>>,
    /// Per demonstration, its start time ([`TimeAxis::Phase`]).
    starts: Vec<f64>,
    stage: ShardStage,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
enum ShardStage {
    /// Checked and on phase.
    Loaded,
    /// EM's mixtures for every candidate `K`.
    Mixtures {
        candidates: Vec<(usize, Vec<Fitted>)>,
    },
    /// The mixtures Θ encodes (chosen `K`, shared windows, refits).
    Finished { fitted: Vec<Fitted> },
    /// Θ of every demonstration, per dataset.
    Encoded {
        fitted: Vec<Fitted>,
        thetas: Vec<Vec<Vec<f64>>>,
    },
}

impl ShardStage {
    fn name(&self) -> &'static str {
        match self {
            Self::Loaded => "loaded",
            Self::Mixtures { .. } => "mixtures",
            Self::Finished { .. } => "finished",
            Self::Encoded { .. } => "encoded",
        }
    }
}

/// What the coordinator needs of one shard at one stage ([`ShardTraining::summary`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardSummary {
    shard: Option<usize>,
    first: usize,
    n_datasets: usize,
    body: SummaryBody,
}

/// A candidate `K` of a shard: the BIC of every demonstration and EM's mixtures.
type Candidate = (usize, Vec<f64>, Vec<Gmm>);

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
enum SummaryBody {
    Loaded {
        dims: Dims,
        n_demos: Vec<usize>,
        min_rows: usize,
        time_range: (f64, f64),
        tasks: Vec<Vec<f64>>,
        blend: Vec<BlendPoints>,
        durations: Vec<Vec<f64>>,
        starts: Vec<f64>,
        n_explicit: usize,
        /// Per demonstration, its orientation points (none without orientations).
        orientation: Vec<OrientationPoints>,
    },
    Mixtures {
        /// Per candidate `K`: the BIC of every demonstration (with `select_k`) and EM's
        /// mixtures (with shared time windows).
        candidates: Vec<Candidate>,
    },
    Finished {
        gmms: Vec<Gmm>,
        explicit: Vec<Vec<Frame>>,
    },
    Encoded {
        thetas: Vec<Vec<f64>>,
    },
}

impl SummaryBody {
    fn name(&self) -> &'static str {
        match self {
            Self::Loaded { .. } => "loaded",
            Self::Mixtures { .. } => "mixtures",
            Self::Finished { .. } => "finished",
            Self::Encoded { .. } => "encoded",
        }
    }
}

/// The coordinator's decision for the next stage of every shard ([`TrainPlan::step`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Directive(DirectiveBody);

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
enum DirectiveBody {
    /// Remove the task blend, fit EM for every candidate `K`.
    Mixtures {
        blend: Option<TaskBlend>,
        ks: Vec<usize>,
        orientation: Option<OrientationCodec>,
    },
    /// Keep `K`'s mixtures, re-estimate on the shared windows, refit.
    Finish { k: usize, partition: Option<Gmm> },
    /// Encode Θ.
    Encode {
        codec: ThetaCodec,
        frames: FrameAssignment,
        end: Option<f64>,
        residual: Option<ResidualBasis>,
    },
}

impl DirectiveBody {
    fn name(&self) -> &'static str {
        match self {
            Self::Mixtures { .. } => "mixtures",
            Self::Finish { .. } => "finish",
            Self::Encode { .. } => "encode",
        }
    }
}

/// Everything library-wide of a training, with which each shard fits its own experts
/// ([`ShardTraining::finish`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainTemplate {
    params: LibraryParams,
    dims: Dims,
    codec: ThetaCodec,
    standardisation: Standardisation,
    task_scaler: Standardisation,
    frames: FrameAssignment,
    time_range: (f64, f64),
    partition: Option<Gmm>,
    length_scale_bounds: Vec<(f64, f64)>,
    /// Mean σ_f² of expert 0 (`None`: the shard holding expert 0 computes it, one machine).
    prior_variance: Option<f64>,
    shared: Option<SharedHyper>,
    /// GRBCM's communication expert, without augmented experts.
    communication: Option<Communication>,
    trend: Option<LibraryTrend>,
    timing: Option<Timing>,
    residual: Option<ResidualBasis>,
    blend: Option<TaskBlend>,
    orientation: Option<OrientationCodec>,
    k_selection: Vec<(usize, f64)>,
    n_experts: usize,
}

impl TrainTemplate {
    /// Number of experts of the whole library.
    pub fn n_experts(&self) -> usize {
        self.n_experts
    }

    /// Whether the library has GRBCM's communication expert.
    pub fn has_communication(&self) -> bool {
        self.communication.is_some()
    }
}

/// What [`TrainPlan::step`] decided.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum PlanStep {
    /// Run this on every shard ([`ShardTraining::apply`]), then summarise again.
    Apply(Directive),
    /// Fit every shard's experts with this ([`ShardTraining::finish`]).
    Finish(Box<TrainTemplate>),
}

/// The coordinator of a staged training: takes the shards' summaries, decides what is
/// library-wide.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainPlan {
    params: LibraryParams,
    /// Whether the template carries the prior variance (fitting expert 0 once more here); a
    /// single machine reads it from its experts instead.
    resolve_prior: bool,
    next: PlanStage,
    dims: Option<Dims>,
    /// Datasets per shard, and demonstrations per dataset (library order).
    shard_sizes: Vec<usize>,
    n_demos: Vec<usize>,
    min_rows: usize,
    time_range: (f64, f64),
    tasks: Vec<Vec<f64>>,
    durations: Vec<Vec<f64>>,
    starts: Vec<f64>,
    blend: Option<TaskBlend>,
    orientation: Option<OrientationCodec>,
    k: usize,
    k_selection: Vec<(usize, f64)>,
    partition: Option<Gmm>,
    codec: Option<ThetaCodec>,
    frames: Option<FrameAssignment>,
    residual: Option<ResidualBasis>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
enum PlanStage {
    Loaded,
    Mixtures,
    Finished,
    Encoded,
    Done,
}

impl PlanStage {
    fn name(self) -> &'static str {
        match self {
            Self::Loaded => "loaded",
            Self::Mixtures => "mixtures",
            Self::Finished => "finished",
            Self::Encoded => "encoded",
            Self::Done => "done",
        }
    }
}

/// The Θ entries of the orientation's tangent columns (the last [`OrientationCodec::n_dims`]
/// sample columns) over the mixture's `mixture_len` entries (one codec block per frame of a
/// product, each laid out alike): `(means, all)` as [`ThetaCodec::entries_of`].
fn orientation_entries(
    codec: &ThetaCodec,
    dim: usize,
    orientation: &OrientationCodec,
    mixture_len: usize,
) -> (Vec<usize>, Vec<usize>) {
    let (means, all) = codec.entries_of(dim - orientation.n_dims()..dim);
    let blocks = mixture_len / codec.len().max(1);
    let shift = |v: &[usize]| -> Vec<usize> {
        (0..blocks)
            .flat_map(|b| v.iter().map(move |e| b * codec.len() + e))
            .collect()
    };
    (shift(&means), shift(&all))
}

fn out_of_step(reason: String) -> FrameworkError {
    FrameworkError::Staging { reason }
}

impl ShardTraining {
    /// Shard `shard` of a training, holding the library's datasets `first..first +
    /// datasets.len()`: checks them (as [`Library::train`] does, datasets named by their index
    /// in the library) and puts them on phase.
    ///
    /// # Errors
    /// [`FrameworkError::InShard`] around [`Library::train`]'s input errors; an empty shard is
    /// [`FrameworkError::EmptyLibrary`].
    pub fn new(
        params: &LibraryParams,
        datasets: Vec<Dataset>,
        first: usize,
        shard: usize,
    ) -> Result<Self> {
        Self::load(params, datasets, first, Some(shard)).map_err(|e| in_shard(Some(shard), e))
    }

    pub(crate) fn load(
        params: &LibraryParams,
        datasets: Vec<Dataset>,
        first: usize,
        shard: Option<usize>,
    ) -> Result<Self> {
        params.validate()?;
        if datasets.is_empty() {
            return Err(FrameworkError::EmptyLibrary);
        }
        let k_min = params.select_k.map_or(params.n_components, |(lo, _)| lo);
        let mut dims = None;
        for (i, d) in datasets.iter().enumerate() {
            validate_dataset(first + i, d, &mut dims, k_min)?;
        }
        let dims = dims.ok_or(FrameworkError::EmptyLibrary)?;
        if let Some(map) = &params.task_frame {
            map.validate(dims.task_dim, dims.n_outputs())?;
        }
        let (datasets, durations, starts) = match params.time_axis {
            TimeAxis::Given => (datasets, Vec::new(), Vec::new()),
            TimeAxis::Phase => {
                let mut sets = Vec::with_capacity(datasets.len());
                let mut durations = Vec::with_capacity(datasets.len());
                let mut starts = Vec::new();
                for d in &datasets {
                    let (set, dur, st) = phase_dataset(d)?;
                    sets.push(set);
                    durations.push(dur);
                    starts.extend(st);
                }
                (sets, durations, starts)
            }
        };
        check_explicit_frames(&datasets, dims.n_outputs())?;
        crate::data::orientation_presence(&datasets, first)?;
        Ok(Self {
            params: params.clone(),
            shard,
            first,
            datasets,
            durations,
            starts,
            stage: ShardStage::Loaded,
        })
    }

    /// The shard's index.
    pub fn shard(&self) -> Option<usize> {
        self.shard
    }

    /// Index in the library of the shard's first dataset.
    pub fn first(&self) -> usize {
        self.first
    }

    /// Number of datasets (experts) of the shard.
    pub fn n_datasets(&self) -> usize {
        self.datasets.len()
    }

    /// What the coordinator needs of this stage.
    ///
    /// # Errors
    /// [`FrameworkError::InShard`] around an error of the task frame of a demonstration or of
    /// a mixture's BIC.
    pub fn summary(&self) -> Result<ShardSummary> {
        self.summarise().map_err(|e| in_shard(self.shard, e))
    }

    fn summarise(&self) -> Result<ShardSummary> {
        let p = &self.params;
        let demos = || self.datasets.iter().flat_map(|d| &d.demos);
        let body = match &self.stage {
            ShardStage::Loaded => {
                let first = &self.datasets[0].demos[0];
                let dims = Dims {
                    dim: first.samples.ncols(),
                    task_dim: first.task.len(),
                };
                let blend = match (&p.task_frame, p.task_blend) {
                    (Some(map), true) => demos()
                        .map(|d| BlendPoints::of(d, map, dims.n_outputs()))
                        .collect::<Result<_>>()?,
                    _ => Vec::new(),
                };
                SummaryBody::Loaded {
                    dims,
                    n_demos: self.datasets.iter().map(Dataset::n_demos).collect(),
                    min_rows: demos().map(|d| d.samples.nrows()).min().unwrap_or(0),
                    time_range: time_range(&self.datasets),
                    tasks: demos().map(|d| d.task.clone()).collect(),
                    blend,
                    durations: self.durations.clone(),
                    starts: self.starts.clone(),
                    n_explicit: first.frames.len(),
                    orientation: crate::orientation::points_of(
                        &self.datasets,
                        p.task_frame.as_ref(),
                        self.first,
                    )?,
                }
            }
            ShardStage::Mixtures { candidates } => {
                let mut out = Vec::with_capacity(candidates.len());
                for (k, fitted) in candidates {
                    let mut bic = Vec::new();
                    if p.select_k.is_some() {
                        for (i, (f, d)) in fitted.iter().zip(&self.datasets).enumerate() {
                            for (j, (g, demo)) in f.gmms.iter().zip(&d.demos).enumerate() {
                                bic.push(g.bic(&demo.samples).map_err(|source| {
                                    FrameworkError::Gmm {
                                        dataset: self.first + i,
                                        demo: j,
                                        source,
                                    }
                                })?);
                            }
                        }
                    }
                    let gmms = match p.time_partition {
                        TimePartition::Shared => {
                            fitted.iter().flat_map(|f| f.gmms.iter().cloned()).collect()
                        }
                        TimePartition::PerDemo => Vec::new(),
                    };
                    out.push((*k, bic, gmms));
                }
                SummaryBody::Mixtures { candidates: out }
            }
            ShardStage::Finished { fitted } => SummaryBody::Finished {
                gmms: fitted.iter().flat_map(|f| f.gmms.iter().cloned()).collect(),
                explicit: demos().map(|d| d.frames.clone()).collect(),
            },
            ShardStage::Encoded { thetas, .. } => SummaryBody::Encoded {
                thetas: thetas.iter().flatten().cloned().collect(),
            },
        };
        Ok(ShardSummary {
            shard: self.shard,
            first: self.first,
            n_datasets: self.datasets.len(),
            body,
        })
    }

    /// The next stage with the coordinator's directive; `self` is left as it was (a stage can
    /// be run again, e.g. after a lost worker, with the same result).
    ///
    /// # Errors
    /// [`FrameworkError::Staging`] for a directive of another stage; [`FrameworkError::InShard`]
    /// around the stage's errors (EM, the task frame, Θ encoding).
    pub fn apply(&self, directive: &Directive) -> Result<Self> {
        in_pool(self.params.n_threads, || {
            self.clone().advance(directive, &|| {})
        })
    }

    pub(crate) fn advance(
        mut self,
        directive: &Directive,
        tick: &(dyn Fn() + Sync),
    ) -> Result<Self> {
        let shard = self.shard;
        self.advance_in_place(directive, tick)
            .map_err(|e| in_shard(shard, e))?;
        Ok(self)
    }

    fn advance_in_place(&mut self, directive: &Directive, tick: &(dyn Fn() + Sync)) -> Result<()> {
        let p = &self.params;
        let n_out = self.datasets[0].demos[0].samples.ncols() - 1;
        let stage = std::mem::replace(&mut self.stage, ShardStage::Loaded);
        self.stage = match (stage, &directive.0) {
            (
                ShardStage::Loaded,
                DirectiveBody::Mixtures {
                    blend,
                    ks,
                    orientation,
                },
            ) => {
                let n_out = match orientation {
                    Some(codec) => {
                        let first = self.first;
                        self.datasets = self
                            .datasets
                            .iter()
                            .enumerate()
                            .map(|(i, d)| {
                                crate::orientation::augment_dataset(
                                    codec,
                                    p.task_frame.as_ref(),
                                    d,
                                    first + i,
                                )
                            })
                            .collect::<Result<_>>()?;
                        n_out + codec.n_dims()
                    }
                    None => n_out,
                };
                if let (Some(b), Some(map)) = (blend, &p.task_frame) {
                    self.datasets = self
                        .datasets
                        .iter()
                        .map(|d| b.remove(d, map, n_out))
                        .collect::<Result<_>>()?;
                }
                let mut candidates = Vec::with_capacity(ks.len());
                for &k in ks {
                    candidates.push((k, fit_gmms(p, k, self.first, &self.datasets, tick)?));
                }
                ShardStage::Mixtures { candidates }
            }
            (ShardStage::Mixtures { candidates }, DirectiveBody::Finish { k, partition }) => {
                let Some((_, mut fitted)) = candidates.into_iter().find(|(c, _)| c == k) else {
                    return Err(out_of_step(format!(
                        "K = {k} was not among the shard's candidates"
                    )));
                };
                let first = self.first;
                let datasets = &self.datasets;
                fitted
                    .par_iter_mut()
                    .zip(datasets)
                    .enumerate()
                    .try_for_each(|(i, (f, d))| {
                        finish_dataset(p, partition.as_ref(), first + i, d, f)
                    })?;
                ShardStage::Finished { fitted }
            }
            (
                ShardStage::Finished { fitted },
                DirectiveBody::Encode {
                    codec,
                    frames,
                    end,
                    residual,
                },
            ) => {
                let demos: Vec<&[f64]> = self
                    .datasets
                    .iter()
                    .flat_map(|d| &d.demos)
                    .map(|d| d.task.as_slice())
                    .collect();
                let task_frames = task_frames(p, &demos, n_out)?;
                let mut thetas = Vec::with_capacity(self.datasets.len());
                let mut at = 0;
                for (f, d) in fitted.iter().zip(&self.datasets) {
                    let mut rows = Vec::with_capacity(f.gmms.len());
                    for (g, demo) in f.gmms.iter().zip(&d.demos) {
                        let tf = task_frames.as_ref().map(|t| &t[at]);
                        let path = residual.as_ref().map(|r| (r, &demo.samples));
                        rows.push(encode_demo(frames, codec, g, tf, *end, path)?);
                        at += 1;
                    }
                    thetas.push(rows);
                }
                ShardStage::Encoded { fitted, thetas }
            }
            (stage, d) => {
                let got = stage.name();
                self.stage = stage;
                return Err(out_of_step(format!(
                    "a {} directive for a shard at stage {got}",
                    d.name()
                )));
            }
        };
        Ok(())
    }

    /// The shard's experts, fitted with the library-wide `template`: a shard library, as
    /// [`Library::into_shards`] cuts from the library [`Library::train`] gives.
    ///
    /// # Errors
    /// [`FrameworkError::Staging`] before Θ is encoded or with a template of another
    /// library's size; [`FrameworkError::InShard`] around the experts' GP errors.
    pub fn finish(&self, template: &TrainTemplate) -> Result<Library> {
        in_pool(self.params.n_threads, || {
            self.fit_experts(template, &|| {}, &|| {})
                .map_err(|e| in_shard(self.shard, e))
        })
    }

    pub(crate) fn fit_experts(
        &self,
        t: &TrainTemplate,
        expert_tick: &(dyn Fn() + Sync),
        comm_tick: &(dyn Fn() + Sync),
    ) -> Result<Library> {
        let ShardStage::Encoded { fitted, thetas } = &self.stage else {
            return Err(out_of_step(format!(
                "the experts of a shard at stage {}",
                self.stage.name()
            )));
        };
        if self.first + self.datasets.len() > t.n_experts {
            return Err(out_of_step(format!(
                "datasets {}..{} of a library of {} experts",
                self.first,
                self.first + self.datasets.len(),
                t.n_experts
            )));
        }
        let xs: Vec<DMatrix<f64>> = self
            .datasets
            .iter()
            .map(|d| task_matrix(&t.task_scaler, d.demos.iter().map(|d| d.task.as_slice())))
            .collect();
        let mut ys: Vec<DMatrix<f64>> = thetas
            .iter()
            .map(|r| theta_matrix(&t.standardisation, r))
            .collect();
        if let Some(tr) = &t.trend {
            for (x, y) in xs.iter().zip(ys.iter_mut()) {
                tr.subtract(x, y);
            }
        }
        let fitter = Fitter {
            params: &t.params,
            bounds: &t.length_scale_bounds,
        };
        let first = self.first;
        let experts = (0..xs.len())
            .into_par_iter()
            .map(|i| {
                let e = fitter.fit_one(t.shared.as_ref(), first + i, &xs[i], &ys[i]);
                expert_tick();
                e
            })
            .collect::<Result<Vec<_>>>()?;
        let prior_variance = match t.prior_variance {
            Some(v) => v,
            None if first == 0 => mean_signal(&experts[0]),
            None => {
                return Err(out_of_step(
                    "a template without the prior variance for a shard without expert 0".into(),
                ));
            }
        };
        let communication = match &t.communication {
            None => None,
            Some(c) => {
                let augmented = (0..xs.len())
                    .into_par_iter()
                    .map(|i| {
                        let (x, y) = augment(&xs[i], &ys[i], &c.x, &c.y, first + i, &c.members);
                        let e = fitter.fit_one(t.shared.as_ref(), first + i, &x, &y);
                        comm_tick();
                        e
                    })
                    .collect::<Result<Vec<_>>>()?;
                Some(Communication {
                    augmented,
                    ..c.clone()
                })
            }
        };
        let not_converged = fitted
            .iter()
            .enumerate()
            .flat_map(|(i, f)| {
                f.converged
                    .iter()
                    .enumerate()
                    .filter(|(_, c)| !**c)
                    .map(move |(j, _)| (i, j))
            })
            .collect();
        let mut lib = Library {
            params: t.params.clone(),
            dims: t.dims,
            codec: t.codec,
            standardisation: t.standardisation.clone(),
            task_scaler: t.task_scaler.clone(),
            frames: t.frames.clone(),
            time_range: t.time_range,
            partition: t.partition.clone(),
            report: TrainReport {
                gmm_iters: fitted.iter().map(|f| f.iters.clone()).collect(),
                gmm_not_converged: not_converged,
                log_marginal_likelihood: experts
                    .iter()
                    .map(|e| e.log_marginal_likelihood())
                    .collect(),
                gp_jitter: experts.iter().map(|e| e.jitter()).collect(),
                communication_demos: t
                    .communication
                    .as_ref()
                    .map_or_else(Vec::new, |c| c.members.clone()),
                k_selection: t.k_selection.clone(),
                at_bound: Default::default(),
            },
            experts,
            length_scale_bounds: t.length_scale_bounds.clone(),
            prior_variance,
            shared: t.shared.clone(),
            communication,
            trend: t.trend.clone(),
            timing: t.timing.clone(),
            residual: t.residual.clone(),
            blend: t.blend.clone(),
            orientation: t.orientation.clone(),
        };
        lib.report.at_bound = lib.bound_counts();
        Ok(lib)
    }
}

impl TrainPlan {
    /// The coordinator of a distributed training with `params` (the shards' own).
    pub fn new(params: &LibraryParams) -> Self {
        Self::with_prior(params, true)
    }

    pub(crate) fn with_prior(params: &LibraryParams, resolve_prior: bool) -> Self {
        Self {
            params: params.clone(),
            resolve_prior,
            next: PlanStage::Loaded,
            dims: None,
            shard_sizes: Vec::new(),
            n_demos: Vec::new(),
            min_rows: 0,
            time_range: (0.0, 0.0),
            tasks: Vec::new(),
            durations: Vec::new(),
            starts: Vec::new(),
            blend: None,
            orientation: None,
            k: params.n_components,
            k_selection: Vec::new(),
            partition: None,
            codec: None,
            frames: None,
            residual: None,
        }
    }

    /// Whether the plan has given its template.
    pub fn is_done(&self) -> bool {
        self.next == PlanStage::Done
    }

    /// Takes every shard's summary of the current stage, in shard order (shard `i` holding
    /// the datasets after shard `i − 1`'s), and decides the next step.
    ///
    /// # Errors
    /// [`FrameworkError::Staging`] for summaries of another stage, out of order, or after the
    /// template; [`FrameworkError::InShard`] for a shard that does not fit the others (sample
    /// columns, task length, explicit frames); the library-wide fits' errors (GP of the shared
    /// hyperparameters or of the communication expert, `select_k` without a candidate).
    pub fn step(&mut self, summaries: &[ShardSummary]) -> Result<PlanStep> {
        let at = self.next;
        if summaries.is_empty() {
            return Err(out_of_step("no shard summaries".into()));
        }
        let mut next_first = 0;
        for (i, s) in summaries.iter().enumerate() {
            if s.body.name() != at.name() {
                return Err(out_of_step(format!(
                    "a summary of stage {} from shard {i} where the plan is at stage {}",
                    s.body.name(),
                    at.name()
                )));
            }
            if s.first != next_first {
                return Err(out_of_step(format!(
                    "shard {i} starts at dataset {}, after {next_first} datasets in the shards before it",
                    s.first
                )));
            }
            next_first += s.n_datasets;
            if at != PlanStage::Loaded && self.shard_sizes.get(i) != Some(&s.n_datasets) {
                return Err(out_of_step(format!(
                    "shard {i} has {} datasets, it had {:?} at the first stage",
                    s.n_datasets,
                    self.shard_sizes.get(i)
                )));
            }
        }
        if at != PlanStage::Loaded && summaries.len() != self.shard_sizes.len() {
            return Err(out_of_step(format!(
                "{} shard summaries for {} shards",
                summaries.len(),
                self.shard_sizes.len()
            )));
        }
        let step = match at {
            PlanStage::Loaded => self.on_loaded(summaries)?,
            PlanStage::Mixtures => self.on_mixtures(summaries)?,
            PlanStage::Finished => self.on_finished(summaries)?,
            PlanStage::Encoded => self.on_encoded(summaries)?,
            PlanStage::Done => {
                return Err(out_of_step("a summary after the template".into()));
            }
        };
        self.next = match at {
            PlanStage::Loaded => PlanStage::Mixtures,
            PlanStage::Mixtures => PlanStage::Finished,
            PlanStage::Finished => PlanStage::Encoded,
            _ => PlanStage::Done,
        };
        Ok(step)
    }

    fn on_loaded(&mut self, summaries: &[ShardSummary]) -> Result<PlanStep> {
        let p = &self.params;
        let mut blend_points = Vec::new();
        let mut orientation_points = Vec::new();
        let mut with_orientation = None;
        let mut n_explicit = None;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut min_rows = usize::MAX;
        for (i, s) in summaries.iter().enumerate() {
            let SummaryBody::Loaded {
                dims,
                n_demos,
                min_rows: rows,
                time_range,
                tasks,
                blend,
                durations,
                starts,
                n_explicit: explicit,
                orientation,
            } = &s.body
            else {
                unreachable!("stage checked in step")
            };
            let n_here: usize = n_demos.iter().sum();
            if !orientation.is_empty() && orientation.len() != n_here {
                return Err(out_of_step(format!(
                    "shard {i} sent {} orientation summaries for {n_here} demonstrations",
                    orientation.len()
                )));
            }
            let has = !orientation.is_empty();
            if *with_orientation.get_or_insert(has) != has {
                return Err(in_shard(
                    Some(i),
                    FrameworkError::Orientation {
                        dataset: s.first,
                        demo: 0,
                        reason: if has {
                            "has orientations where the first shard's demonstrations have none"
                                .into()
                        } else {
                            "has no orientations where the first shard's demonstrations have them"
                                .into()
                        },
                    },
                ));
            }
            orientation_points.extend(orientation.iter().cloned());
            let expected = *self.dims.get_or_insert(*dims);
            for (what, e, g) in [
                ("sample columns", expected.dim, dims.dim),
                ("task parameters", expected.task_dim, dims.task_dim),
            ] {
                if e != g {
                    return Err(in_shard(
                        Some(i),
                        FrameworkError::DimMismatch {
                            what,
                            dataset: s.first,
                            demo: 0,
                            expected: e,
                            got: g,
                        },
                    ));
                }
            }
            let n = *n_explicit.get_or_insert(*explicit);
            if *explicit != n {
                return Err(in_shard(
                    Some(i),
                    FrameworkError::InvalidFrame {
                        reason: format!(
                            "{explicit} explicit frames in one demonstration, {n} in the first"
                        ),
                    },
                ));
            }
            self.shard_sizes.push(s.n_datasets);
            self.n_demos.extend(n_demos);
            self.tasks.extend(tasks.iter().cloned());
            blend_points.extend(blend.iter().cloned());
            self.durations.extend(durations.iter().cloned());
            self.starts.extend(starts);
            min_rows = min_rows.min(*rows);
            lo = lo.min(time_range.0);
            hi = hi.max(time_range.1);
        }
        self.min_rows = min_rows;
        self.time_range = (lo, hi);
        let n_out = self.dims.map_or(0, |d| d.n_outputs());
        self.blend = match (&p.task_frame, p.task_blend) {
            (Some(_), true) => TaskBlend::fit_points(&blend_points, n_out, self.time_range),
            _ => None,
        };
        let ks: Vec<usize> = match p.select_k {
            None => vec![p.n_components],
            Some((lo, hi)) => (lo..=hi.min(self.min_rows)).collect(),
        };
        if ks.is_empty() {
            return Err(FrameworkError::InvalidParam {
                name: "select_k",
                value: p.select_k.map_or(0, |(lo, _)| lo) as f64,
                reason: "no candidate K fits the shortest demonstration",
            });
        }
        self.orientation = if orientation_points.is_empty() {
            None
        } else {
            let has_yaw = p
                .task_frame
                .as_ref()
                .is_some_and(|m| m.orientation != crate::frames::Orientation::None);
            let codec = OrientationCodec::fit(&orientation_points, has_yaw)?;
            if let Some(d) = &mut self.dims {
                d.dim += codec.n_dims();
            }
            Some(codec)
        };
        Ok(PlanStep::Apply(Directive(DirectiveBody::Mixtures {
            blend: self.blend.clone(),
            ks,
            orientation: self.orientation.clone(),
        })))
    }

    fn on_mixtures(&mut self, summaries: &[ShardSummary]) -> Result<PlanStep> {
        let bodies: Vec<&Vec<Candidate>> = summaries
            .iter()
            .map(|s| match &s.body {
                SummaryBody::Mixtures { candidates } => candidates,
                _ => unreachable!("stage checked in step"),
            })
            .collect();
        let ks: Vec<usize> = bodies[0].iter().map(|c| c.0).collect();
        for (i, b) in bodies.iter().enumerate() {
            if b.iter().map(|c| c.0).ne(ks.iter().copied()) {
                return Err(out_of_step(format!(
                    "shard {i} fitted other candidate K than shard 0"
                )));
            }
        }
        // K: the smallest summed BIC, summed in library order as on one machine.
        let mut chosen = 0;
        if self.params.select_k.is_some() {
            let mut best: Option<f64> = None;
            for (c, &k) in ks.iter().enumerate() {
                let mut bic = 0.0;
                for b in &bodies {
                    for v in &b[c].1 {
                        bic += v;
                    }
                }
                self.k_selection.push((k, bic));
                if best.is_none_or(|b| bic < b) {
                    best = Some(bic);
                    chosen = c;
                }
            }
        }
        self.k = ks[chosen];
        let gmms: Vec<&Gmm> = bodies.iter().flat_map(|b| &b[chosen].2).collect();
        self.partition = shared_partition(&self.params, &gmms)?;
        Ok(PlanStep::Apply(Directive(DirectiveBody::Finish {
            k: self.k,
            partition: self.partition.clone(),
        })))
    }

    fn on_finished(&mut self, summaries: &[ShardSummary]) -> Result<PlanStep> {
        let mut gmms: Vec<&Gmm> = Vec::new();
        let mut explicit: Vec<&[Frame]> = Vec::new();
        for s in summaries {
            let SummaryBody::Finished {
                gmms: g,
                explicit: e,
            } = &s.body
            else {
                unreachable!("stage checked in step")
            };
            gmms.extend(g);
            explicit.extend(e.iter().map(Vec::as_slice));
        }
        self.params.n_components = self.k;
        let p = &self.params;
        let dims = self.dims.ok_or(FrameworkError::EmptyLibrary)?;
        let n_out = dims.n_outputs();
        let codec = ThetaCodec::new(self.k, dims.dim, p.encoding);
        let tasks: Vec<&[f64]> = self.tasks.iter().map(Vec::as_slice).collect();
        let task_frames = task_frames(p, &tasks, n_out)?;
        let frames = assign_frames(p, self.k, &gmms, &explicit, task_frames.as_deref(), n_out);
        let end = end_time(p, &frames, self.time_range);
        let residual = (p.path_residual > 0)
            .then(|| ResidualBasis::new(p.path_residual, n_out, self.time_range));
        self.codec = Some(codec);
        self.frames = Some(frames.clone());
        self.residual = residual.clone();
        Ok(PlanStep::Apply(Directive(DirectiveBody::Encode {
            codec,
            frames,
            end,
            residual,
        })))
    }

    fn on_encoded(&mut self, summaries: &[ShardSummary]) -> Result<PlanStep> {
        let p = &self.params;
        let dims = self.dims.ok_or(FrameworkError::EmptyLibrary)?;
        let mut all: Vec<Vec<f64>> = Vec::with_capacity(self.tasks.len());
        for s in summaries {
            let SummaryBody::Encoded { thetas } = &s.body else {
                unreachable!("stage checked in step")
            };
            all.extend(thetas.iter().cloned());
        }
        if all.len() != self.tasks.len() {
            return Err(out_of_step(format!(
                "{} Θ rows for {} demonstrations",
                all.len(),
                self.tasks.len()
            )));
        }
        let standardisation = Standardisation::fit_theta(&all);
        let task_scaler = match p.task_scaling {
            TaskScaling::Raw => Standardisation::identity(dims.task_dim),
            TaskScaling::Standardise => Standardisation::fit(&self.tasks),
        };
        let mut xs = Vec::with_capacity(self.n_demos.len());
        let mut ys = Vec::with_capacity(self.n_demos.len());
        let mut at = 0;
        for &n in &self.n_demos {
            let tasks = self.tasks[at..at + n].iter().map(Vec::as_slice);
            xs.push(task_matrix(&task_scaler, tasks));
            ys.push(theta_matrix(&standardisation, &all[at..at + n]));
            at += n;
        }
        // Θ is the mixture's entries, then the path residual's weights.
        let residual_len = self.residual.as_ref().map_or(0, ResidualBasis::len);
        let mixture_len = all.first().map_or(0, Vec::len).saturating_sub(residual_len);
        let trend = match p.trend {
            crate::params::Trend::None => None,
            crate::params::Trend::LibraryLinear => {
                let mut trend = LibraryTrend::fit_selecting(&xs, &ys, mixture_len);
                // The orientation's entries: their own ridge, chosen on their means.
                if let (Some(t), Some(o), Some(codec)) =
                    (trend.as_mut(), &self.orientation, self.codec)
                {
                    let (means, all) = orientation_entries(&codec, dims.dim, o, mixture_len);
                    t.refit_group(&xs, &ys, &means, &all);
                }
                trend
            }
        };
        if let Some(t) = &trend {
            for (x, y) in xs.iter().zip(ys.iter_mut()) {
                t.subtract(x, y);
            }
        }
        let timing = (p.time_axis == TimeAxis::Phase)
            .then(|| Timing::fit(&xs, &self.durations, &self.starts));
        let scaled: Vec<Vec<f64>> = self.tasks.iter().map(|q| task_scaler.apply(q)).collect();
        let mut grouped: Vec<Vec<&[f64]>> = Vec::with_capacity(self.n_demos.len());
        let mut next = scaled.iter();
        for &n in &self.n_demos {
            grouped.push(next.by_ref().take(n).map(Vec::as_slice).collect());
        }
        let bounds =
            p.gp.length_scale_policy
                .resolve(p.gp.length_scale_bounds, dims.task_dim, &grouped)?;
        let fitter = Fitter {
            params: p,
            bounds: &bounds,
        };
        let shared = fitter.fit_shared(&xs, &ys, residual_len)?;
        let prior_variance = if self.resolve_prior {
            Some(mean_signal(&fitter.fit_one(
                shared.as_ref(),
                0,
                &xs[0],
                &ys[0],
            )?))
        } else {
            None
        };
        let communication = match &p.communication {
            None => None,
            Some(cp) => {
                let mut members: Vec<(usize, usize)> = xs
                    .iter()
                    .enumerate()
                    .flat_map(|(i, x)| (0..x.nrows()).map(move |j| (i, j)))
                    .collect();
                members.shuffle(&mut ChaCha8Rng::seed_from_u64(cp.seed));
                members.truncate(cp.n_demos.min(members.len()));
                members.sort_unstable();
                let cx = vstack_rows(&xs, &members);
                let cy = vstack_rows(&ys, &members);
                let gp = fitter.fit_one(shared.as_ref(), COMMUNICATION_EXPERT, &cx, &cy)?;
                Some(Communication {
                    gp,
                    augmented: Vec::new(),
                    members,
                    x: cx,
                    y: cy,
                })
            }
        };
        let (Some(codec), Some(frames)) = (self.codec, self.frames.clone()) else {
            return Err(out_of_step("Θ before the frames".into()));
        };
        Ok(PlanStep::Finish(Box::new(TrainTemplate {
            params: p.clone(),
            dims,
            codec,
            standardisation,
            task_scaler,
            frames,
            time_range: self.time_range,
            partition: self.partition.clone(),
            length_scale_bounds: bounds,
            prior_variance,
            shared,
            communication,
            trend,
            timing,
            residual: self.residual.clone(),
            blend: self.blend.clone(),
            orientation: self.orientation.clone(),
            k_selection: self.k_selection.clone(),
            n_experts: self.n_demos.len(),
        })))
    }
}

/// `e` wrapped as shard `shard`'s error (unless it already is, or there is no shard).
fn in_shard(shard: Option<usize>, e: FrameworkError) -> FrameworkError {
    match (shard, e) {
        (_, e @ FrameworkError::InShard { .. }) => e,
        (Some(shard), e) => FrameworkError::InShard {
            shard,
            source: Box::new(e),
        },
        (None, e) => e,
    }
}

/// Runs `f` on a pool of `n_threads` threads (0: rayon's global pool).
pub(crate) fn in_pool<T: Send>(
    n_threads: usize,
    f: impl FnOnce() -> Result<T> + Send,
) -> Result<T> {
    if n_threads == 0 {
        return f();
    }
    match rayon::ThreadPoolBuilder::new()
        .num_threads(n_threads)
        .build()
    {
        Ok(pool) => pool.install(f),
        Err(_) => f(),
    }
}

#[cfg(test)]
mod tests;
