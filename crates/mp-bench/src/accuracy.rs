//! The accuracy harness (issue 12, item 6): every scenario × every framework configuration
//! (an ablation) plus TP-GMM on all demonstrations and TP-GMM per dataset, scored against the
//! generators' noise-free truth, with leave-one-demonstration-out and PASS/MISS lines for the
//! issue's targets.
//!
//! [`cases`] builds the five scenarios ([`Case`]: sec51, rivets, nutplates, clustered, outside)
//! with their probes at the centre of a dataset's demonstrations; [`configurations`] is the
//! ablation list (the paper preset, each switch on its own, the default); [`evaluate`] runs every
//! method on a case into a [`CaseReport`]; [`checks`] turns a report into target lines;
//! [`tables`] and [`markdown`] format them. The `accuracy` binary (`cargo xtask accuracy`) drives
//! it and writes `target/accuracy/`. Every framework configuration is predicted with BCM (the
//! paper's rule).
//!
//! Deliberately left out: printing and IO (the binary does both), figures, the YuMi check
//! (`reproduce` does those). Results are deterministic for a seed except the training times,
//! which no test compares. Cost: the full harness is a few seconds in release, most of it the
//! leave-one-out retraining (one library per demonstration and configuration).

use std::time::Instant;

use mpfuse::framework::{
    self as fw, CovarianceEncoding, FramePolicy, FusionRule, GmrRefit, GpStructure, HyperMode,
    LengthScaleBounds, Library, LibraryParams, MeanFunction, Orientation, PredictOptions,
    TaskFrameMap, TaskScaling, ThetaEnd, TimeAxis, TimeGrid, TimePartition, Trend,
};
use mpfuse::tpgmm::{
    Frame as TpFrame, Reproduction, TpDemonstration, TpGmm, TpGmmParams, reproduce_per_dataset,
};
use serde::{Deserialize, Serialize};

use crate::BenchError;
use crate::experiment::{fw_frame, samples, tp_frame};
use crate::geom::dist;
use crate::outcome::rms_error;
use crate::reproduce::{self, Options};
use crate::scenario::{
    Demo, Scenario, TaskEncoding, TestCase, Trajectory, clustered, pick, pickplace, sec51,
};

/// Name of the TP-GMM row trained on every demonstration.
pub const TPGMM_ALL: &str = "TP-GMM (all demos)";
/// The same with the `K` that [`DEFAULT_BIC`] chose (a comparison at equal `K`).
pub const TPGMM_ALL_BIC_K: &str = "TP-GMM (all demos), K of default + BIC";
/// Name of the row with the mean over the per-dataset TP-GMMs' errors.
pub const TPGMM_PER_DATASET_MEAN: &str = "TP-GMM per dataset (mean)";
/// Name of the row with the best per-dataset TP-GMM per query (an oracle: it knows the truth).
pub const TPGMM_PER_DATASET_BEST: &str = "TP-GMM per dataset (best, oracle)";
/// Name of the paper-faithful configuration.
pub const PAPER: &str = "paper preset";
/// Name of the default configuration.
pub const DEFAULT: &str = "default";
/// Name of the default configuration with `K` chosen by BIC.
pub const DEFAULT_BIC: &str = "default + K by BIC in [2, 8]";
/// Row name of [`eval_floor`].
pub const FLOOR: &str = "floor: GMM of the noise-free truth (no learning)";
/// Row name of the default as it was before issue 20: no library trend, a linear basis per
/// expert, the demonstrations' own time.
pub const BEFORE_TREND: &str =
    "default before issue 20 (per-expert linear basis, no library trend, given time)";
/// Row name of contextual ProMP (mp-promp; issue 20).
pub const PROMP: &str = "contextual ProMP (all demos)";
/// Row name of the average demonstration (issue 20's sanity row).
pub const AVERAGE: &str = "average demonstration (all demos)";
/// Row name of the average shifted by the start offset (issue 20's sanity row).
pub const AVERAGE_OFFSET: &str = "average + start offset (all demos)";

/// The scenarios of the harness.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum CaseName {
    /// Section 5.1 (Figs. 3–7).
    Sec51,
    /// Rivet picking.
    Rivets,
    /// Nutplate picking.
    Nutplates,
    /// Eight clustered datasets, tests at cluster centres and between clusters.
    Clustered,
    /// The same library, tests outside every cluster.
    Outside,
    /// 3-D pick-and-place, start and goal both varying, the lift growing with the move (issue 20).
    PickPlace,
}

impl CaseName {
    /// Every scenario, in table order.
    pub const ALL: [CaseName; 6] = [
        Self::Sec51,
        Self::Rivets,
        Self::Nutplates,
        Self::Clustered,
        Self::Outside,
        Self::PickPlace,
    ];

    /// Identifier (file stems, labels).
    pub fn id(self) -> &'static str {
        match self {
            Self::Sec51 => "sec51",
            Self::Rivets => "rivets",
            Self::Nutplates => "nutplates",
            Self::Clustered => "clustered",
            Self::Outside => "outside",
            Self::PickPlace => "pickplace",
        }
    }

    /// Parses an identifier.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.id() == s)
    }
}

/// A query at the exact centre of one dataset's demonstrations (mean task frame), with the
/// generator's noise-free truth: where that dataset's own expert must be confident.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Probe {
    /// Index of the dataset.
    pub dataset: usize,
    /// The query and its truth.
    pub test: TestCase,
}

/// One scenario as the harness sees it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Case {
    /// Which scenario.
    pub name: CaseName,
    /// The generated scenario (datasets and test frames).
    pub scenario: Scenario,
    /// GMM components `K` of every method (the paper's 3 for its scenarios, 5 for the new ones
    /// as in the issue's trial).
    pub n_components: usize,
    /// Queries at dataset centres.
    pub probes: Vec<Probe>,
    /// The demonstrations' own end-point noise: RMS distance of their last sample from their
    /// task frame's origin (scenario units).
    pub end_noise: f64,
    /// Units of the framework's task vector (positions in cm on the assembly tasks, as
    /// `reproduce`; scenario units and cos/sin of the yaw otherwise).
    pub units: TaskUnits,
}

/// How the task vector encodes a frame's yaw (planar-pose scenarios; ignored on the surfaces).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum YawAs {
    /// `(cos θ, sin θ)`.
    CosSin,
    /// `θ` in radians.
    Radians,
    /// `θ` in degrees.
    Degrees,
}

/// Units of the framework's task vector, declared to the framework through
/// [`LibraryParams::task_frame`] ([`task_frame_map`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TaskUnits {
    /// Task units per scenario length unit (100: positions in cm for trajectories in m).
    pub per_unit: f64,
    /// The yaw's encoding.
    pub yaw: YawAs,
}

impl TaskUnits {
    /// The same yaw encoding with positions in units `factor` times smaller (m → mm: 1000).
    pub fn scaled(self, factor: f64) -> Self {
        Self {
            per_unit: self.per_unit * factor,
            ..self
        }
    }
}

impl Case {
    /// Length unit of the tables and its factor from scenario units (`mm`, 1000 for scenarios in
    /// metres).
    pub fn display_unit(&self) -> (&'static str, f64) {
        if self.scenario.unit == "m" {
            ("mm", 1000.0)
        } else {
            ("unit", 1.0)
        }
    }
}

/// The config of the clustered / outside generators for a run (reduced when `opts.quick`).
pub fn clustered_config(opts: &Options) -> clustered::ClusteredConfig {
    let mut c = clustered::ClusteredConfig::default();
    if let Some(s) = opts.seed {
        c.seed = s.wrapping_add(3);
    }
    if opts.quick {
        c.n_clusters = 4;
        c.n_demos = 4;
        c.n_steps = 40;
        c.n_centre_tests = 2;
        c.n_between_tests = 2;
        c.n_outside_tests = 3;
    }
    c
}

fn end_noise(s: &Scenario) -> f64 {
    let e: Vec<f64> = s
        .datasets
        .iter()
        .flat_map(|d| d.demos.iter())
        .map(|d| dist(d.traj.end(), &d.target.position).powi(2))
        .collect();
    (e.iter().sum::<f64>() / e.len().max(1) as f64).sqrt()
}

/// Datasets probed at their centre in the scenarios without built-in centre tests: the first
/// and the middle one.
fn probe_datasets(n: usize) -> Vec<usize> {
    let mut v = vec![0];
    if n / 2 > 0 {
        v.push(n / 2);
    }
    v
}

fn centre_probe(
    s: &Scenario,
    dataset: usize,
    truth: impl Fn(&crate::geom::Frame) -> Trajectory,
) -> Probe {
    let d = &s.datasets[dataset];
    let centre = clustered::dataset_centre(d);
    let start = d.demos[0].start.clone();
    Probe {
        dataset,
        test: TestCase {
            label: format!("centre {}", d.name),
            target_idx: usize::MAX,
            start,
            target: centre.clone(),
            true_target: centre.clone(),
            truth: truth(&centre),
            tool_yaw_rad: centre.yaw_rad,
        },
    }
}

/// Builds one scenario of the harness (reduced when `opts.quick`).
pub fn case(name: CaseName, opts: &Options) -> Case {
    let pos3 = |f: &crate::geom::Frame| [f.position[0], f.position[1], f.position[2]];
    let (scenario, n_components, probes, per_unit) = match name {
        CaseName::Sec51 => {
            let c = reproduce::sec51_config(opts);
            let s = sec51::generate(&c);
            let probes = probe_datasets(s.datasets.len())
                .into_iter()
                .map(|k| {
                    centre_probe(&s, k, |f| {
                        sec51::hermite(&sec51::origin_frame(), f, c.n_steps)
                    })
                })
                .collect();
            (s, 3, probes, 1.0)
        }
        CaseName::Rivets => {
            let c = reproduce::rivet_config(opts);
            let s = reproduce::build(reproduce::ScenarioName::Rivets, opts);
            let probes = probe_datasets(s.datasets.len())
                .into_iter()
                .map(|k| centre_probe(&s, k, |f| pick::pick_trajectory(&c.motion, c.home, pos3(f))))
                .collect();
            (s, 3, probes, 100.0)
        }
        CaseName::Nutplates => {
            let c = reproduce::nutplate_config(opts);
            let s = reproduce::build(reproduce::ScenarioName::Nutplates, opts);
            let probes = probe_datasets(s.datasets.len())
                .into_iter()
                .map(|k| centre_probe(&s, k, |f| pick::pick_trajectory(&c.motion, c.home, pos3(f))))
                .collect();
            (s, 3, probes, 100.0)
        }
        CaseName::Clustered | CaseName::Outside => {
            let c = clustered_config(opts);
            let s = if name == CaseName::Clustered {
                clustered::generate(&c)
            } else {
                clustered::generate_outside(&c)
            };
            // The clustered scenario's centre tests are its probes; the outside scenario probes
            // the same datasets' centres.
            let centre_tests = clustered::generate(&c).tests;
            let probes = centre_tests
                .into_iter()
                .filter_map(|t| {
                    let name = t.label.strip_prefix("centre ")?.to_string();
                    let dataset = s.datasets.iter().position(|d| d.name == name)?;
                    Some(Probe { dataset, test: t })
                })
                .collect();
            (s, 5, probes, 1.0)
        }
        CaseName::PickPlace => {
            let mut c = pickplace::PickPlaceConfig::default();
            if let Some(seed) = opts.seed {
                c.seed = seed;
            }
            if opts.quick {
                c.n_demos = 4;
                c.n_steps = 50;
                c.n_tests = 3;
            }
            let s = pickplace::generate(&c);
            // Probes: the mean start and the mean goal of a dataset's demonstrations.
            let probes = probe_datasets(s.datasets.len())
                .into_iter()
                .map(|k| {
                    let d = &s.datasets[k];
                    let n = d.demos.len() as f64;
                    let mean = |f: &dyn Fn(&Demo) -> &crate::geom::Frame| {
                        let p: Vec<f64> = (0..3)
                            .map(|a| d.demos.iter().map(|x| f(x).position[a]).sum::<f64>() / n)
                            .collect();
                        crate::geom::Frame {
                            position: p,
                            yaw_rad: 0.0,
                        }
                    };
                    let (start, goal) = (mean(&|x| &x.start), mean(&|x| &x.target));
                    Probe {
                        dataset: k,
                        test: TestCase {
                            label: format!("centre {}", d.name),
                            target_idx: usize::MAX,
                            truth: pickplace::truth(&c, &start, &goal),
                            start,
                            target: goal.clone(),
                            true_target: goal,
                            tool_yaw_rad: 0.0,
                        },
                    }
                })
                .collect();
            (s, 5, probes, 100.0)
        }
    };
    Case {
        name,
        end_noise: end_noise(&scenario),
        scenario,
        n_components,
        probes,
        units: TaskUnits {
            per_unit,
            yaw: YawAs::CosSin,
        },
    }
}

/// Every scenario of the harness.
pub fn cases(opts: &Options) -> Vec<Case> {
    CaseName::ALL.iter().map(|n| case(*n, opts)).collect()
}

/// A named framework configuration of the ablation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Configuration {
    /// Row name.
    pub name: String,
    /// The library parameters (`n_components` and `seed` set by [`configurations`]).
    pub params: LibraryParams,
    /// The committee's fusion rule at prediction (BCM, the paper's, for every row but the
    /// fusion ablation).
    pub rule: FusionRule,
}

/// The ablation: the paper preset ([`LibraryParams::paper`]), then each of the framework's
/// switches turned on alone, then the default ([`LibraryParams::new`]), the default with `K`
/// by BIC, the default with each other GMR refit ([`GmrRefit`]), the default with the frames
/// combined by a product ([`FramePolicy::Product`]) and the default fused by gPoE and rBCM.
pub fn configurations(k: usize, seed: u64) -> Vec<Configuration> {
    let c = |name: &str, p: LibraryParams| Configuration {
        rule: FusionRule::Bcm,
        name: name.into(),
        params: {
            let mut p = p;
            p.seed = seed;
            p
        },
    };
    let paper = LibraryParams::paper(k);
    let bic = Some((2, 8));
    vec![
        c(PAPER, paper.clone()),
        c("paper + Θ in frames (per component)", {
            let mut p = paper.clone();
            p.frames = FramePolicy::PerComponent;
            p
        }),
        c("paper + one GP per Θ entry", {
            let mut p = paper.clone();
            p.gp_structure = GpStructure::PerEntry;
            p
        }),
        c("paper + linear mean (basis [1, Q])", {
            let mut p = paper.clone();
            p.mean = MeanFunction::Linear;
            p
        }),
        c("paper + standardised task", {
            let mut p = paper.clone();
            p.task_scaling = TaskScaling::Standardise;
            p
        }),
        c("paper + shared hyperparameters (Eq. 14)", {
            let mut p = paper.clone();
            p.hyper_mode = HyperMode::Shared;
            p
        }),
        c("paper + K by BIC in [2, 8]", {
            let mut p = paper.clone();
            p.select_k = bic;
            p
        }),
        c("paper + GMR refit, end anchored", {
            let mut p = paper.clone();
            p.gmr_refit = GmrRefit::AnchorEnd;
            p
        }),
        c("paper + end point in Θ", {
            let mut p = paper.clone();
            p.theta_end = ThetaEnd::EndPoint;
            p
        }),
        c("paper + length-scale floor at the demos' spacing", {
            let mut p = paper.clone();
            p.gp.length_scale_policy = LengthScaleBounds::default();
            p
        }),
        c(
            "paper + shared time windows (Θ's covariances in regression form)",
            {
                let mut p = paper;
                p.time_partition = TimePartition::Shared;
                p.encoding = CovarianceEncoding::Regression;
                p
            },
        ),
        c(DEFAULT, LibraryParams::new(k)),
        c(DEFAULT_BIC, {
            let mut p = LibraryParams::new(k);
            p.select_k = bic;
            p
        }),
        c("default, last component's mean in Θ (not the end point)", {
            let mut p = LibraryParams::new(k);
            p.theta_end = ThetaEnd::ComponentMean;
            p
        }),
        c(
            "default, per-demo time windows (EM's own; matrix-log covariances)",
            {
                let mut p = LibraryParams::new(k);
                p.time_partition = TimePartition::PerDemo;
                p.encoding = CovarianceEncoding::MatrixLog;
                p
            },
        ),
        c(
            "default, per-demo time windows, regression-form covariances",
            {
                let mut p = LibraryParams::new(k);
                p.time_partition = TimePartition::PerDemo;
                p
            },
        ),
        c(
            "default, length scales down to R/10 (no floor at the demos' spacing)",
            {
                let mut p = LibraryParams::new(k);
                p.gp.length_scale_policy = LengthScaleBounds::LibrarySpread {
                    upper_factor: 0.5,
                    lower_factor: 0.1,
                    spacing_factor: 0.0,
                };
                p
            },
        ),
        c("default, EM mixture (no GMR refit)", {
            let mut p = LibraryParams::new(k);
            p.gmr_refit = GmrRefit::None;
            p
        }),
        c("default, GMR refit of means only (end anchored)", {
            let mut p = LibraryParams::new(k);
            p.gmr_refit = GmrRefit::AnchorEndMeansOnly;
            p
        }),
        c("default, GMR refit without anchor", {
            let mut p = LibraryParams::new(k);
            p.gmr_refit = GmrRefit::LeastSquares;
            p
        }),
        c("default, GMR refit, both ends anchored", {
            let mut p = LibraryParams::new(k);
            p.gmr_refit = GmrRefit::AnchorBothEnds;
            p
        }),
        c(BEFORE_TREND, {
            let mut p = LibraryParams::new(k);
            p.trend = Trend::None;
            p.mean = MeanFunction::Linear;
            p.time_axis = TimeAxis::Given;
            p.path_residual = 0;
            p.task_blend = false;
            p.time_partition = TimePartition::PerDemo;
            p.encoding = CovarianceEncoding::MatrixLog;
            p
        }),
        c(
            "default, no library trend (zero mean around the library mean)",
            {
                let mut p = LibraryParams::new(k);
                p.trend = Trend::None;
                p
            },
        ),
        c("default + per-expert linear basis on top of the trend", {
            let mut p = LibraryParams::new(k);
            p.mean = MeanFunction::Linear;
            p
        }),
        c("default, no path residual", {
            let mut p = LibraryParams::new(k);
            p.path_residual = 0;
            p
        }),
        c("default, no task blend", {
            let mut p = LibraryParams::new(k);
            p.task_blend = false;
            p
        }),
        c("default, K = 8", LibraryParams::new(8)),
        c("default, frames combined by product (TP-GMM's rule)", {
            let mut p = LibraryParams::new(k);
            p.frames = FramePolicy::Product;
            p
        }),
        Configuration {
            rule: FusionRule::Gpoe,
            ..c("default, fused by gPoE", LibraryParams::new(k))
        },
        Configuration {
            rule: FusionRule::Rbcm,
            ..c("default, fused by rBCM", LibraryParams::new(k))
        },
    ]
}

/// The declared map from the task vector of [`task_vector`] to the task frame.
pub fn task_frame_map(s: &Scenario, units: TaskUnits) -> TaskFrameMap {
    let orientation = match (s.encoding, units.yaw) {
        (TaskEncoding::SurfacePosition | TaskEncoding::StartAndGoal, _) => Orientation::None,
        (TaskEncoding::PlanarPose, YawAs::CosSin) => Orientation::CosSin { cos: 2, sin: 3 },
        (TaskEncoding::PlanarPose, YawAs::Radians) => Orientation::Angle {
            index: 2,
            degrees: false,
        },
        (TaskEncoding::PlanarPose, YawAs::Degrees) => Orientation::Angle {
            index: 2,
            degrees: true,
        },
    };
    TaskFrameMap::new(vec![0, 1], orientation).with_position_scale(1.0 / units.per_unit)
}

/// The framework's task vector of a query from `start` to the frame `f`: positions in
/// `units.per_unit` task units per scenario unit, then (planar poses) the yaw as `units.yaw`
/// says, or (start and goal) the start's position.
pub fn task_vector(
    s: &Scenario,
    start: &crate::geom::Frame,
    f: &crate::geom::Frame,
    units: TaskUnits,
) -> Vec<f64> {
    let p = &f.position;
    let mut q = vec![p[0] * units.per_unit, p[1] * units.per_unit];
    if s.encoding == TaskEncoding::StartAndGoal {
        q.extend([
            start.position[0] * units.per_unit,
            start.position[1] * units.per_unit,
        ]);
    }
    if s.encoding == TaskEncoding::PlanarPose {
        match units.yaw {
            YawAs::CosSin => q.extend([f.yaw_rad.cos(), f.yaw_rad.sin()]),
            YawAs::Radians => q.push(f.yaw_rad),
            YawAs::Degrees => q.push(f.yaw_rad.to_degrees()),
        }
    }
    q
}

fn framework_demo(s: &Scenario, d: &Demo, units: TaskUnits) -> fw::Demonstration {
    fw::Demonstration::with_frames(
        samples(&d.traj),
        task_vector(s, &d.start, &d.target, units),
        vec![fw_frame(&d.start)],
    )
}

/// The framework's parameters of a configuration for a case whose task vector is in `units`:
/// the configuration with the declared task-frame map.
pub fn params_for(case: &Case, cfg: &Configuration, units: TaskUnits) -> LibraryParams {
    {
        let mut p = cfg.params.clone();
        p.task_frame = Some(task_frame_map(&case.scenario, units));
        p
    }
}

/// The scenario's datasets for the framework, without demonstration `skip` (`(dataset, demo)`).
pub fn framework_datasets(
    case: &Case,
    units: TaskUnits,
    skip: Option<(usize, usize)>,
) -> Vec<fw::Dataset> {
    let s = &case.scenario;
    s.datasets
        .iter()
        .enumerate()
        .map(|(k, d)| {
            fw::Dataset::new(
                d.demos
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| skip != Some((k, *i)))
                    .map(|(_, x)| framework_demo(s, x, units))
                    .collect(),
            )
        })
        .collect()
}

/// Errors of one query against its truth (scenario units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Score {
    /// RMS over time of the distance to the truth.
    pub rms: f64,
    /// Distance of the end point from the true end.
    pub end: f64,
    /// Its horizontal (first two coordinates) part.
    pub lateral: f64,
}

impl Score {
    /// Scores `traj` against `truth`, whose end is `end`.
    pub fn of(traj: &Trajectory, truth: &Trajectory, end: &[f64]) -> Self {
        Self {
            rms: rms_error(traj, truth),
            end: dist(traj.end(), end),
            lateral: dist(&traj.end()[..2], &end[..2]),
        }
    }

    fn mean(v: &[Score]) -> Self {
        let n = v.len().max(1) as f64;
        Self {
            rms: v.iter().map(|s| s.rms).sum::<f64>() / n,
            end: v.iter().map(|s| s.end).sum::<f64>() / n,
            lateral: v.iter().map(|s| s.lateral).sum::<f64>() / n,
        }
    }

    fn best(v: &[Score]) -> Self {
        v.iter()
            .copied()
            .min_by(|a, b| a.rms.total_cmp(&b.rms))
            .unwrap_or(Self {
                rms: f64::NAN,
                end: f64::NAN,
                lateral: f64::NAN,
            })
    }
}

/// A probe's result: the score and, for the framework, the probed dataset's expert's latent
/// variance relative to its prior.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProbeScore {
    /// Errors against the probe's truth.
    pub score: Score,
    /// The probed dataset's expert's latent variance / prior variance (framework only).
    pub variance_ratio: Option<f64>,
    /// The probed dataset's expert alone at the probe (framework only; issue 20: the fused
    /// prediction at a dataset's centre must be at least as good).
    #[serde(default)]
    pub expert_alone: Option<Score>,
}

/// Everything one method produced on one case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodEval {
    /// Row name.
    pub method: String,
    /// One score per test frame of the scenario.
    pub tests: Vec<Score>,
    /// One per probe.
    pub probes: Vec<ProbeScore>,
    /// Leave-one-demonstration-out: one score per demonstration, against the demonstration
    /// itself (empty when not run).
    pub loo: Vec<Score>,
    /// Training time on the whole library (ms; the only non-deterministic number).
    pub train_ms: f64,
    /// Components per GMM of the model trained on the whole library (the framework's may be
    /// chosen by BIC).
    pub k: usize,
    /// Largest relative change of any prediction when the positions of the task vector are
    /// rescaled ([`unit_change`]); framework default only.
    pub unit_change: Option<f64>,
}

impl MethodEval {
    /// Mean of the test scores.
    pub fn mean(&self) -> Score {
        Score::mean(&self.tests)
    }

    /// The 95th percentile of the end errors (linear interpolation between order statistics).
    pub fn p95_end(&self) -> f64 {
        percentile(&self.tests.iter().map(|s| s.end).collect::<Vec<_>>(), 0.95)
    }
}

/// The `p`-quantile of `v` with linear interpolation between order statistics (numpy's
/// default); NaN for an empty sample.
pub fn percentile(v: &[f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let x = p.clamp(0.0, 1.0) * (s.len() - 1) as f64;
    let (lo, hi) = (x.floor() as usize, x.ceil() as usize);
    s[lo] + (x - lo as f64) * (s[hi] - s[lo])
}

fn method_err(method: &str, case: &Case, e: impl std::fmt::Display) -> BenchError {
    BenchError::Method {
        method: method.into(),
        scenario: case.scenario.name.clone(),
        message: e.to_string(),
    }
}

fn traj_of(t: &fw::Trajectory) -> Trajectory {
    Trajectory {
        t: t.times.clone(),
        points: (0..t.mean.nrows())
            .map(|i| t.mean.row(i).iter().copied().collect())
            .collect(),
    }
}

fn fused(rule: FusionRule, times: &[f64]) -> PredictOptions {
    PredictOptions::new(rule).with_times(TimeGrid::Given(times.to_vec()))
}

/// The probed expert's latent variance relative to its prior (mean over the Θ entries that
/// vary with `Q`, [`fw::ExpertPrediction::variance_ratio`]).
fn variance_ratio(pred: &fw::Prediction, k: usize) -> Option<f64> {
    pred.experts.get(k).map(|e| e.variance_ratio)
}

/// Trains `cfg` on the case and predicts every test and probe (BCM); with `loo`, also every
/// leave-one-demonstration-out retraining.
///
/// # Errors
/// [`BenchError::Method`] when training or a prediction fails.
pub fn eval_framework(
    case: &Case,
    cfg: &Configuration,
    loo: bool,
) -> Result<MethodEval, BenchError> {
    let s = &case.scenario;
    let units = case.units;
    let params = params_for(case, cfg, units);
    let err = |e: fw::FrameworkError| method_err(&cfg.name, case, e);
    let data = framework_datasets(case, units, None);
    let t0 = Instant::now();
    let lib = Library::train(&params, &data).map_err(err)?;
    let train_ms = t0.elapsed().as_secs_f64() * 1e3;
    let predict =
        |lib: &Library, start: &crate::geom::Frame, f: &crate::geom::Frame, times: &[f64]| {
            lib.predict(&task_vector(s, start, f, units), &fused(cfg.rule, times))
                .map_err(err)
        };
    let tests = s
        .tests
        .iter()
        .map(|t| {
            let p = predict(&lib, &t.start, &t.target, &t.truth.t)?;
            Ok(Score::of(
                &traj_of(&p.trajectory),
                &t.truth,
                &t.true_target.position,
            ))
        })
        .collect::<Result<Vec<_>, BenchError>>()?;
    let probes = case
        .probes
        .iter()
        .map(|pr| {
            let t = &pr.test;
            let p = predict(&lib, &t.start, &t.target, &t.truth.t)?;
            let (_, alone) = lib
                .predict_expert(
                    pr.dataset,
                    &task_vector(s, &t.start, &t.target, units),
                    &TimeGrid::Given(t.truth.t.clone()),
                )
                .map_err(err)?;
            Ok(ProbeScore {
                score: Score::of(&traj_of(&p.trajectory), &t.truth, &t.true_target.position),
                variance_ratio: variance_ratio(&p, pr.dataset),
                expert_alone: Some(Score::of(
                    &traj_of(&alone),
                    &t.truth,
                    &t.true_target.position,
                )),
            })
        })
        .collect::<Result<Vec<_>, BenchError>>()?;
    let mut loo_scores = Vec::new();
    if loo {
        for (k, d) in s.datasets.iter().enumerate() {
            for (i, demo) in d.demos.iter().enumerate() {
                let data = framework_datasets(case, units, Some((k, i)));
                let lib = Library::train(&params, &data).map_err(err)?;
                let p = predict(&lib, &demo.start, &demo.target, &demo.traj.t)?;
                loo_scores.push(Score::of(
                    &traj_of(&p.trajectory),
                    &demo.traj,
                    demo.traj.end(),
                ));
            }
        }
    }
    Ok(MethodEval {
        method: cfg.name.clone(),
        tests,
        probes,
        loo: loo_scores,
        train_ms,
        k: lib.params().n_components,
        unit_change: None,
    })
}

/// Largest relative change of the predictions of `cfg` over the case's tests when the task
/// vector is given in `other` units instead of the case's (declared to the framework by
/// [`params_for`]): `max_t |a_t − b_t|_∞ / max_t |a_t|_∞` over every test.
///
/// # Errors
/// [`BenchError::Method`] when training or a prediction fails.
pub fn unit_change(
    case: &Case,
    cfg: &Configuration,
    base: TaskUnits,
    other: TaskUnits,
) -> Result<f64, BenchError> {
    let s = &case.scenario;
    let err = |e: fw::FrameworkError| method_err(&cfg.name, case, e);
    let mut libs = Vec::new();
    for units in [base, other] {
        let data = framework_datasets(case, units, None);
        let params = params_for(case, cfg, units);
        libs.push((units, Library::train(&params, &data).map_err(err)?));
    }
    let mut worst: f64 = 0.0;
    for t in &s.tests {
        let mut preds = Vec::new();
        for (units, lib) in &libs {
            let p = lib
                .predict(
                    &task_vector(s, &t.start, &t.target, *units),
                    &fused(cfg.rule, &t.truth.t),
                )
                .map_err(err)?;
            preds.push(p.trajectory.mean);
        }
        let diff = (&preds[0] - &preds[1]).amax();
        let size = preds[0].amax().max(f64::MIN_POSITIVE);
        worst = worst.max(diff / size);
    }
    Ok(worst)
}

fn tp_demo(d: &Demo, with_o: bool) -> TpDemonstration {
    TpDemonstration::new(
        samples(&d.traj),
        vec![tp_frame(&d.start, with_o), tp_frame(&d.target, with_o)],
    )
}

fn tp_frames(case: &Case, start: &crate::geom::Frame, target: &crate::geom::Frame) -> Vec<TpFrame> {
    let with_o = case.scenario.frames_have_orientation;
    vec![tp_frame(start, with_o), tp_frame(target, with_o)]
}

fn traj_of_reproduction(r: &Reproduction) -> Trajectory {
    Trajectory {
        t: r.times.clone(),
        points: (0..r.n_steps())
            .map(|k| r.mean(k).iter().copied().collect())
            .collect(),
    }
}

fn tp_reproduce(
    model: &TpGmm,
    case: &Case,
    start: &crate::geom::Frame,
    target: &crate::geom::Frame,
    times: &[f64],
) -> Result<Trajectory, BenchError> {
    let r = model
        .reproduce(&tp_frames(case, start, target), times)
        .map_err(|e| method_err("TP-GMM", case, e))?;
    Ok(traj_of_reproduction(&r))
}

/// mp-tpgmm's default parameters (pbdlib-matlab's) with the case's `K`.
fn tp_params(case: &Case, seed: u64) -> TpGmmParams {
    {
        let mut p = TpGmmParams::default();
        p.n_components = case.n_components;
        p.seed = seed;
        p
    }
}

fn tp_fit(case: &Case, demos: &[&Demo], seed: u64) -> Result<TpGmm, BenchError> {
    let with_o = case.scenario.frames_have_orientation;
    let demos: Vec<TpDemonstration> = demos.iter().map(|d| tp_demo(d, with_o)).collect();
    tp_params(case, seed)
        .fit(&demos)
        .map_err(|e| method_err("TP-GMM", case, e))
}

/// Scores of `model` on every test and probe of the case.
fn tp_queries(model: &TpGmm, case: &Case) -> Result<(Vec<Score>, Vec<Score>), BenchError> {
    let tests = case
        .scenario
        .tests
        .iter()
        .map(|t| {
            let tr = tp_reproduce(model, case, &t.start, &t.target, &t.truth.t)?;
            Ok(Score::of(&tr, &t.truth, &t.true_target.position))
        })
        .collect::<Result<Vec<_>, BenchError>>()?;
    let probes = case
        .probes
        .iter()
        .map(|p| {
            let t = &p.test;
            let tr = tp_reproduce(model, case, &t.start, &t.target, &t.truth.t)?;
            Ok(Score::of(&tr, &t.truth, &t.true_target.position))
        })
        .collect::<Result<Vec<_>, BenchError>>()?;
    Ok((tests, probes))
}

fn loo_score(model: &TpGmm, case: &Case, demo: &Demo) -> Result<Score, BenchError> {
    let tr = tp_reproduce(model, case, &demo.start, &demo.target, &demo.traj.t)?;
    Ok(Score::of(&tr, &demo.traj, demo.traj.end()))
}

/// TP-GMM (mp-tpgmm's pbdlib defaults, two frames: start and task frame, `K` of the case)
/// trained on every demonstration of every dataset.
///
/// # Errors
/// [`BenchError::Method`] when a fit or a reproduction fails.
pub fn eval_tpgmm_all(case: &Case, seed: u64, loo: bool) -> Result<MethodEval, BenchError> {
    let s = &case.scenario;
    let all: Vec<&Demo> = s.datasets.iter().flat_map(|d| d.demos.iter()).collect();
    let t0 = Instant::now();
    let model = tp_fit(case, &all, seed)?;
    let train_ms = t0.elapsed().as_secs_f64() * 1e3;
    let (tests, probes) = tp_queries(&model, case)?;
    let mut loo_scores = Vec::new();
    if loo {
        for j in 0..all.len() {
            let rest: Vec<&Demo> = all
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != j)
                .map(|(_, d)| *d)
                .collect();
            let m = tp_fit(case, &rest, seed)?;
            loo_scores.push(loo_score(&m, case, all[j])?);
        }
    }
    Ok(MethodEval {
        method: TPGMM_ALL.into(),
        tests,
        probes: probes
            .into_iter()
            .map(|score| ProbeScore {
                score,
                variance_ratio: None,
                expert_alone: None,
            })
            .collect(),
        loo: loo_scores,
        train_ms,
        k: case.n_components,
        unit_change: None,
    })
}

/// The baselines of issue 20 trained on every demonstration of every dataset, exactly as
/// `mpfuse evaluate` scores them ([`mpfuse::evaluate::promp_predict`],
/// [`mpfuse::evaluate::average_demonstration`]): contextual ProMP on the task vector (mp-promp's
/// defaults, the duration learned), the average demonstration, and the average shifted by the
/// query's start offset (its start frame's origin), fading linearly to zero; on every test and
/// probe. With `loo`, each is also refitted without every demonstration in turn and scored on
/// it.
///
/// # Errors
/// [`BenchError::Method`] when ProMP fails on a query.
pub fn eval_baselines(case: &Case, loo: bool) -> Result<Vec<MethodEval>, BenchError> {
    use mpfuse::evaluate::{average_demonstration, promp_predict};
    let s = &case.scenario;
    let all: Vec<&Demo> = s.datasets.iter().flat_map(|d| d.demos.iter()).collect();
    let mats: Vec<nalgebra::DMatrix<f64>> = all.iter().map(|d| samples(&d.traj)).collect();
    let tasks: Vec<Vec<f64>> = all
        .iter()
        .map(|d| task_vector(s, &d.start, &d.target, case.units))
        .collect();
    let mut params = mpfuse::promp::ProMpParams::new(mpfuse::evaluate::PROMP_WEIGHTS_PER_DIM);
    params.learn_duration = true;
    let dim = s.dim;
    let to_traj = |t: &[f64], m: &nalgebra::DMatrix<f64>| Trajectory {
        t: t.to_vec(),
        points: (0..m.nrows())
            .map(|i| m.row(i).iter().copied().collect())
            .collect(),
    };
    // The three predictions of one query from the demonstrations `keep`.
    let predict = |keep: &[usize],
                   task: &[f64],
                   start: &[f64],
                   times: &[f64]|
     -> Result<[Trajectory; 3], BenchError> {
        let m: Vec<&nalgebra::DMatrix<f64>> = keep.iter().map(|&i| &mats[i]).collect();
        let q: Vec<Vec<f64>> = keep.iter().map(|&i| tasks[i].clone()).collect();
        let pm =
            promp_predict(&params, &m, &q, task, times).map_err(|e| method_err(PROMP, case, e))?;
        let (avg, shifted) = average_demonstration(&m, times, &start[..dim])
            .ok_or_else(|| method_err(AVERAGE, case, "no demonstration of positive duration"))?;
        Ok([
            to_traj(times, &pm),
            to_traj(times, &avg),
            to_traj(times, &shifted),
        ])
    };
    let every: Vec<usize> = (0..all.len()).collect();
    let mut rows: [Vec<Score>; 3] = Default::default();
    for t in &s.tests {
        let task = task_vector(s, &t.start, &t.target, case.units);
        let p = predict(&every, &task, &t.start.position, &t.truth.t)?;
        for (row, tr) in rows.iter_mut().zip(&p) {
            row.push(Score::of(tr, &t.truth, &t.true_target.position));
        }
    }
    let mut probe_rows: [Vec<ProbeScore>; 3] = Default::default();
    for pr in &case.probes {
        let t = &pr.test;
        let task = task_vector(s, &t.start, &t.target, case.units);
        let p = predict(&every, &task, &t.start.position, &t.truth.t)?;
        for (row, tr) in probe_rows.iter_mut().zip(&p) {
            row.push(ProbeScore {
                score: Score::of(tr, &t.truth, &t.true_target.position),
                variance_ratio: None,
                expert_alone: None,
            });
        }
    }
    let mut loo_rows: [Vec<Score>; 3] = Default::default();
    if loo {
        for j in 0..all.len() {
            let rest: Vec<usize> = every.iter().copied().filter(|&i| i != j).collect();
            let d = all[j];
            let p = predict(&rest, &tasks[j], &d.traj.points[0], &d.traj.t)?;
            for (row, tr) in loo_rows.iter_mut().zip(&p) {
                row.push(Score::of(tr, &d.traj, d.traj.end()));
            }
        }
    }
    Ok([PROMP, AVERAGE, AVERAGE_OFFSET]
        .into_iter()
        .zip(rows.into_iter().zip(loo_rows).zip(probe_rows))
        .map(|(name, ((tests, loo), probes))| MethodEval {
            method: name.into(),
            tests,
            probes,
            loo,
            train_ms: f64::NAN,
            k: case.n_components,
            unit_change: None,
        })
        .collect())
}

/// The representation floor: per test frame, the `K`-component GMM of the *noise-free truth*
/// itself (EM with time-bin initialisation, refitted with the last sample anchored, as the
/// default encodes a demonstration) retrieved by GMR. No method that encodes a path in `K`
/// components can be expected below it; the gap to it is what learning from noisy
/// demonstrations costs.
///
/// # Errors
/// [`BenchError::Method`] when EM or the refit fails.
pub fn eval_floor(case: &Case) -> Result<MethodEval, BenchError> {
    use mpfuse::gmm::{GmmParams, Init, RefitTerms};
    let err = |e: mpfuse::gmm::GmmError| BenchError::Method {
        method: FLOOR.into(),
        scenario: case.scenario.name.clone(),
        message: e.to_string(),
    };
    let fit = |tr: &Trajectory| -> Result<Trajectory, BenchError> {
        let d = tr.points.first().map_or(0, Vec::len);
        let m = nalgebra::DMatrix::from_fn(tr.len(), d + 1, |i, j| {
            if j == 0 { tr.t[i] } else { tr.points[i][j - 1] }
        });
        let mut g = GmmParams::new(case.n_components)
            .init(Init::TimeBins { dim: 0 })
            .fit(&m)
            .map_err(err)?
            .into_gmm();
        g.sort_components_by(0).map_err(err)?;
        let g = g
            .gmr(&[0])
            .and_then(|r| r.refit(&m, &[tr.len() - 1], RefitTerms::MeansAndSlopes))
            .map_err(err)?;
        let gmr = g.gmr(&[0]).map_err(err)?;
        let points =
            tr.t.iter()
                .map(|&t| gmr.predict(&[t]).map(|p| p.mean.iter().copied().collect()))
                .collect::<Result<Vec<Vec<f64>>, _>>()
                .map_err(err)?;
        Ok(Trajectory {
            t: tr.t.clone(),
            points,
        })
    };
    let tests = case
        .scenario
        .tests
        .iter()
        .map(|t| Ok(Score::of(&fit(&t.truth)?, &t.truth, t.truth.end())))
        .collect::<Result<Vec<_>, BenchError>>()?;
    Ok(MethodEval {
        method: FLOOR.into(),
        tests,
        probes: Vec::new(),
        loo: Vec::new(),
        train_ms: f64::NAN,
        k: case.n_components,
        unit_change: None,
    })
}

/// One TP-GMM per dataset (the paper's "each dataset is a TP-GMM"; mp-tpgmm's
/// `fit_per_dataset` / `reproduce_per_dataset`), every one reproduced for every query: the mean of their errors and the best per query (an oracle). Leave-one-out
/// refits the left-out demonstration's own dataset and takes the mean / best over all datasets'
/// models for it.
///
/// # Errors
/// [`BenchError::Method`] when a fit or a reproduction fails.
pub fn eval_tpgmm_per_dataset(
    case: &Case,
    seed: u64,
    loo: bool,
) -> Result<[MethodEval; 2], BenchError> {
    let s = &case.scenario;
    let with_o = s.frames_have_orientation;
    let sets: Vec<Vec<TpDemonstration>> = s
        .datasets
        .iter()
        .map(|d| d.demos.iter().map(|x| tp_demo(x, with_o)).collect())
        .collect();
    let err = |e| method_err(TPGMM_PER_DATASET_MEAN, case, e);
    let t0 = Instant::now();
    let models = tp_params(case, seed).fit_per_dataset(&sets).map_err(err)?;
    let train_ms = t0.elapsed().as_secs_f64() * 1e3;
    // Per query, one score per dataset's model (mp-tpgmm's reproduce_per_dataset).
    let per_query = |t: &TestCase| -> Result<Vec<Score>, BenchError> {
        let frames = tp_frames(case, &t.start, &t.target);
        Ok(reproduce_per_dataset(&models, &frames, &t.truth.t)
            .map_err(err)?
            .iter()
            .map(|r| Score::of(&traj_of_reproduction(r), &t.truth, &t.true_target.position))
            .collect())
    };
    let tests = s
        .tests
        .iter()
        .map(per_query)
        .collect::<Result<Vec<_>, BenchError>>()?;
    let probes = case
        .probes
        .iter()
        .map(|p| per_query(&p.test))
        .collect::<Result<Vec<_>, BenchError>>()?;
    let combine = |v: &[Vec<Score>], f: fn(&[Score]) -> Score| -> Vec<Score> {
        v.iter().map(|x| f(x)).collect()
    };
    let (mut loo_mean, mut loo_best) = (Vec::new(), Vec::new());
    if loo {
        for (k, d) in s.datasets.iter().enumerate() {
            for (i, demo) in d.demos.iter().enumerate() {
                let rest: Vec<&Demo> = d
                    .demos
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .map(|(_, x)| x)
                    .collect();
                let own = tp_fit(case, &rest, seed)?;
                let v = models
                    .iter()
                    .enumerate()
                    .map(|(j, m)| loo_score(if j == k { &own } else { m }, case, demo))
                    .collect::<Result<Vec<_>, BenchError>>()?;
                loo_mean.push(Score::mean(&v));
                loo_best.push(Score::best(&v));
            }
        }
    }
    let probe_scores = |v: Vec<Score>| {
        v.into_iter()
            .map(|score| ProbeScore {
                score,
                variance_ratio: None,
                expert_alone: None,
            })
            .collect()
    };
    Ok([
        MethodEval {
            method: TPGMM_PER_DATASET_MEAN.into(),
            tests: combine(&tests, Score::mean),
            probes: probe_scores(combine(&probes, Score::mean)),
            loo: loo_mean,
            train_ms,
            k: case.n_components,
            unit_change: None,
        },
        MethodEval {
            method: TPGMM_PER_DATASET_BEST.into(),
            tests: combine(&tests, Score::best),
            probes: probe_scores(combine(&probes, Score::best)),
            loo: loo_best,
            train_ms,
            k: case.n_components,
            unit_change: None,
        },
    ])
}

/// What the harness measured on one case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseReport {
    /// The case (scenario, probes, end-point noise).
    pub case: Case,
    /// One row per method: the configurations in ablation order, then the TP-GMM rows.
    pub methods: Vec<MethodEval>,
}

impl CaseReport {
    /// The row of `method`.
    pub fn method(&self, method: &str) -> Option<&MethodEval> {
        self.methods.iter().find(|m| m.method == method)
    }
}

/// Settings of a harness run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HarnessOptions {
    /// Scenario sizes and seeds.
    pub scenario: Options,
    /// Seed of the methods' randomised steps (GP restarts, k-means).
    pub seed: u64,
    /// Run leave-one-demonstration-out (for the paper preset, the default configurations and
    /// TP-GMM; for every configuration with `loo_all`).
    pub loo: bool,
    /// Leave-one-out for every configuration of the ablation, not only the presets.
    pub loo_all: bool,
    /// Factor of the unit-invariance check (positions given in units this much smaller).
    pub unit_scale: f64,
}

impl Default for HarnessOptions {
    fn default() -> Self {
        Self {
            scenario: Options::default(),
            seed: 7,
            loo: true,
            loo_all: false,
            unit_scale: 1000.0,
        }
    }
}

/// Trainings timed for the default row (the median is reported: one run on a shared machine
/// is at the mercy of whatever else runs; the divan benchmarks remain authoritative).
pub const DEFAULT_TIMING_RUNS: usize = 5;

/// The median wall time of `runs` trainings of `cfg` on the case (ms).
///
/// # Errors
/// [`BenchError::Method`] when training fails.
pub fn median_train_ms(case: &Case, cfg: &Configuration, runs: usize) -> Result<f64, BenchError> {
    let params = params_for(case, cfg, case.units);
    let data = framework_datasets(case, case.units, None);
    let mut t = Vec::with_capacity(runs);
    for _ in 0..runs.max(1) {
        let t0 = Instant::now();
        Library::train(&params, &data).map_err(|e| method_err(&cfg.name, case, e))?;
        t.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    t.sort_by(f64::total_cmp);
    Ok(t[t.len() / 2])
}

/// Runs every method on `case`.
///
/// # Errors
/// [`BenchError::Method`] when a method fails.
pub fn evaluate(case: Case, opts: &HarnessOptions) -> Result<CaseReport, BenchError> {
    let mut methods = Vec::new();
    for cfg in configurations(case.n_components, opts.seed) {
        let preset = [PAPER, DEFAULT, DEFAULT_BIC].contains(&cfg.name.as_str());
        let mut e = eval_framework(&case, &cfg, opts.loo && (preset || opts.loo_all))?;
        if cfg.name == DEFAULT {
            let u = case.units;
            e.unit_change = Some(unit_change(&case, &cfg, u, u.scaled(opts.unit_scale))?);
            e.train_ms = median_train_ms(&case, &cfg, DEFAULT_TIMING_RUNS)?;
        }
        methods.push(e);
    }
    methods.push(eval_tpgmm_all(&case, opts.seed, opts.loo)?);
    if let Some(bic) = methods.iter().find(|m| m.method == DEFAULT_BIC)
        && bic.k != case.n_components
    {
        let mut same_k = case.clone();
        same_k.n_components = bic.k;
        let mut e = eval_tpgmm_all(&same_k, opts.seed, opts.loo)?;
        e.method = TPGMM_ALL_BIC_K.into();
        methods.push(e);
    }
    methods.extend(eval_tpgmm_per_dataset(&case, opts.seed, opts.loo)?);
    methods.extend(eval_baselines(&case, opts.loo)?);
    methods.push(eval_floor(&case)?);
    Ok(CaseReport { case, methods })
}

/// Runs the harness on the cases `names`, in order. The outside scenario shares the clustered
/// scenario's library, so its leave-one-out rows are copied from the clustered report when both
/// run (leave-one-out never looks at the test frames).
///
/// # Errors
/// [`BenchError::Method`] when a method fails.
pub fn run_cases(names: &[CaseName], opts: &HarnessOptions) -> Result<Vec<CaseReport>, BenchError> {
    let mut out: Vec<CaseReport> = Vec::new();
    for &name in names {
        let c = case(name, &opts.scenario);
        let shared = name == CaseName::Outside && names.contains(&CaseName::Clustered);
        let local = HarnessOptions {
            loo: opts.loo && !shared,
            ..opts.clone()
        };
        let mut r = evaluate(c, &local)?;
        if shared
            && opts.loo
            && let Some(cl) = out.iter().find(|x| x.case.name == CaseName::Clustered)
        {
            for m in &mut r.methods {
                if let Some(src) = cl.method(&m.method) {
                    m.loo = src.loo.clone();
                }
            }
        }
        out.push(r);
    }
    Ok(out)
}

/// Runs the harness on every case.
///
/// # Errors
/// [`BenchError::Method`] when a method fails.
pub fn run(opts: &HarnessOptions) -> Result<Vec<CaseReport>, BenchError> {
    run_cases(&CaseName::ALL, opts)
}

/// One of the issue's targets on one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Check {
    /// Scenario identifier.
    pub scenario: String,
    /// The target, in words.
    pub target: String,
    /// What was measured.
    pub measured: String,
    /// `Some(true)` PASS, `Some(false)` MISS, `None` not applicable.
    pub pass: Option<bool>,
}

impl Check {
    /// `PASS`, `MISS` or `n/a`.
    pub fn verdict(&self) -> &'static str {
        match self.pass {
            Some(true) => "PASS",
            Some(false) => "MISS",
            None => "n/a",
        }
    }

    /// One line: `PASS sec51: target — measured`.
    pub fn line(&self) -> String {
        format!(
            "{:<4} {:<10} {} — {}",
            self.verdict(),
            self.scenario,
            self.target,
            self.measured
        )
    }
}

/// The issue's targets for the default configuration on one case.
pub fn checks(r: &CaseReport) -> Vec<Check> {
    let c = &r.case;
    let id = c.name.id().to_string();
    let (unit, scale) = c.display_unit();
    let mut out = Vec::new();
    let mut push = |target: String, measured: String, pass: Option<bool>| {
        out.push(Check {
            scenario: id.clone(),
            target,
            measured,
            pass,
        });
    };
    let (Some(d), Some(tp)) = (r.method(DEFAULT), r.method(TPGMM_ALL)) else {
        return out;
    };
    let (md, mt) = (d.mean(), tp.mean());
    push(
        "mean RMS better than TP-GMM (all demos)".into(),
        format!("{:.3} vs {:.3} {unit}", md.rms * scale, mt.rms * scale),
        Some(md.rms < mt.rms),
    );
    push(
        "mean end error better than TP-GMM (all demos)".into(),
        format!("{:.3} vs {:.3} {unit}", md.end * scale, mt.end * scale),
        Some(md.end < mt.end),
    );
    // Issue 20: the strongest simple peers.
    for name in [PROMP, AVERAGE, AVERAGE_OFFSET] {
        if let Some(o) = r.method(name) {
            let mo = o.mean();
            push(
                format!("mean RMS better than {name}"),
                format!("{:.3} vs {:.3} {unit}", md.rms * scale, mo.rms * scale),
                Some(md.rms < mo.rms),
            );
        }
    }
    let worst_end = d
        .probes
        .iter()
        .map(|p| p.score.end)
        .fold(f64::NAN, f64::max);
    let bound = 2.0 * c.end_noise;
    push(
        "at dataset centres: end error ≤ 2× the demos' end-point noise".into(),
        if c.end_noise > 0.0 {
            format!(
                "worst {:.3} vs 2 × {:.3} = {:.3} {unit} over {} probes",
                worst_end * scale,
                c.end_noise * scale,
                bound * scale,
                d.probes.len()
            )
        } else {
            format!(
                "worst {:.3} {unit}; the demos end exactly on their frames (noise 0), no bound",
                worst_end * scale
            )
        },
        (c.end_noise > 0.0 && !d.probes.is_empty()).then_some(worst_end <= bound),
    );
    let worst_ratio = d
        .probes
        .iter()
        .filter_map(|p| p.variance_ratio)
        .fold(f64::NAN, f64::max);
    push(
        "at dataset centres: that expert's latent variance ≤ 0.1 prior".into(),
        format!("worst ratio {worst_ratio:.3}"),
        (!d.probes.is_empty()).then_some(worst_ratio <= 0.1),
    );
    // Issue 20: fusion must not dilute a dataset's own expert at its centre.
    let pairs: Vec<(f64, f64)> = d
        .probes
        .iter()
        .filter_map(|p| p.expert_alone.map(|a| (p.score.rms, a.rms)))
        .collect();
    if !pairs.is_empty() {
        let worst = pairs.iter().map(|(f, a)| f / a).fold(0.0_f64, f64::max);
        push(
            "at dataset centres: fused RMS ≤ that dataset's expert alone".into(),
            format!(
                "worst fused / alone {worst:.3} over {} probes ({})",
                pairs.len(),
                pairs
                    .iter()
                    .map(|(f, a)| format!("{:.3} vs {:.3} {unit}", f * scale, a * scale))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            Some(worst <= 1.0),
        );
    }
    if let Some(u) = d.unit_change {
        push(
            "unit invariance: positions in units 1000× smaller change no prediction > 1e-6 rel."
                .into(),
            format!("largest relative change {u:.2e}"),
            Some(u <= 1e-6),
        );
    }
    match c.name {
        CaseName::Rivets => {
            let lat: Vec<f64> = d.tests.iter().map(|s| s.lateral * 1e3).collect();
            let max = lat.iter().copied().fold(f64::NAN, f64::max);
            let mean = lat.iter().sum::<f64>() / lat.len().max(1) as f64;
            push(
                "rivets: horizontal error at the hole < 0.35 mm on every hole".into(),
                format!("max {max:.3} mm"),
                Some(max < 0.35),
            );
            push(
                "rivets: mean horizontal error at the hole < 0.2 mm".into(),
                format!("mean {mean:.3} mm"),
                Some(mean < 0.2),
            );
            let e3: Vec<f64> = d.tests.iter().map(|s| s.end * 1e3).collect();
            let max3 = e3.iter().copied().fold(f64::NAN, f64::max);
            push(
                "rivets: 3-D error at the hole < 0.5 mm on every hole".into(),
                format!("max {max3:.3} mm"),
                Some(max3 < 0.5),
            );
        }
        CaseName::Nutplates => {
            let mean = d.mean().lateral * 1e3;
            push(
                "nutplates: mean horizontal error < 0.3 mm incl. vision noise".into(),
                format!("mean {mean:.3} mm"),
                Some(mean < 0.3),
            );
        }
        CaseName::Sec51 => {
            let paper_size = c.scenario.datasets.len() == 12
                && c.scenario.datasets.iter().all(|x| x.demos.len() == 4);
            push(
                "training the paper-size library (12 × 4) < 20 ms (benchmark is authoritative)"
                    .into(),
                format!(
                    "{:.2} ms, median of {DEFAULT_TIMING_RUNS} runs in the harness",
                    d.train_ms
                ),
                paper_size.then_some(d.train_ms < 20.0),
            );
        }
        CaseName::Clustered | CaseName::Outside | CaseName::PickPlace => {}
    }
    out
}

fn fmt(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "—".into()
    }
}

/// The ablation table of one case (every method, errors in the case's display unit).
pub fn table(r: &CaseReport) -> crate::table::Table {
    let c = &r.case;
    let (unit, scale) = c.display_unit();
    let mut header: Vec<String> = ["method", "mean RMS", "mean end", "p95 end"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    match c.name {
        CaseName::Rivets => header
            .extend(["mean x–y at hole", "max x–y at hole", "max 3-D at hole"].map(String::from)),
        CaseName::Nutplates => header.extend(["mean x–y", "max x–y"].map(String::from)),
        _ => {}
    }
    header.extend(
        [
            "centre end (worst)",
            "centre var. ratio (worst)",
            "LOO RMS",
            "LOO end",
            "train [ms]",
        ]
        .map(String::from),
    );
    let rows = r
        .methods
        .iter()
        .map(|m| {
            let mean = m.mean();
            let mut row = vec![
                m.method.clone(),
                fmt(mean.rms * scale, 3),
                fmt(mean.end * scale, 3),
                fmt(m.p95_end() * scale, 3),
            ];
            let max_of = |f: fn(&Score) -> f64| m.tests.iter().map(f).fold(f64::NAN, f64::max);
            match c.name {
                CaseName::Rivets => {
                    row.push(fmt(mean.lateral * scale, 3));
                    row.push(fmt(max_of(|s| s.lateral) * scale, 3));
                    row.push(fmt(max_of(|s| s.end) * scale, 3));
                }
                CaseName::Nutplates => {
                    row.push(fmt(mean.lateral * scale, 3));
                    row.push(fmt(max_of(|s| s.lateral) * scale, 3));
                }
                _ => {}
            }
            row.push(fmt(
                m.probes
                    .iter()
                    .map(|p| p.score.end)
                    .fold(f64::NAN, f64::max)
                    * scale,
                3,
            ));
            row.push(
                m.probes
                    .iter()
                    .filter_map(|p| p.variance_ratio)
                    .reduce(f64::max)
                    .map_or("—".into(), |v| fmt(v, 3)),
            );
            let loo = Score::mean(&m.loo);
            let has_loo = !m.loo.is_empty();
            row.push(if has_loo {
                fmt(loo.rms * scale, 3)
            } else {
                "—".into()
            });
            row.push(if has_loo {
                fmt(loo.end * scale, 3)
            } else {
                "—".into()
            });
            row.push(fmt(m.train_ms, 2));
            row
        })
        .collect();
    let s = &c.scenario;
    crate::table::Table {
        name: format!("{}_accuracy", c.name.id()),
        caption: format!(
            "{}: {} datasets, {} demos, {} test frames, K = {}; errors in {unit} against the noise-free truth (RMS over time, end = distance at the last sample), BCM for every framework configuration but the two fused by gPoE and rBCM; centre = {} probes at the exact centre of a dataset's demos (demos' end-point noise {} {unit}); LOO = leave one demonstration out, scored against that demonstration{}",
            c.name.id(),
            s.datasets.len(),
            s.n_demos(),
            s.tests.len(),
            c.n_components,
            c.probes.len(),
            fmt(c.end_noise * scale, 3),
            if c.name == CaseName::Outside {
                " (the clustered scenario's library and leave-one-out)"
            } else {
                ""
            },
        ),
        header,
        rows,
    }
}

/// Default vs paper preset vs TP-GMM on every case: mean RMS and mean end error.
pub fn summary_table(reports: &[CaseReport]) -> crate::table::Table {
    let names = [
        DEFAULT,
        PAPER,
        TPGMM_ALL,
        TPGMM_PER_DATASET_MEAN,
        TPGMM_PER_DATASET_BEST,
    ];
    let mut header = vec!["scenario".to_string(), "unit".into()];
    for n in names {
        header.push(format!("{n} RMS"));
        header.push(format!("{n} end"));
    }
    let rows = reports
        .iter()
        .map(|r| {
            let (unit, scale) = r.case.display_unit();
            let mut row = vec![r.case.name.id().to_string(), unit.to_string()];
            for n in names {
                let m = r.method(n).map(MethodEval::mean);
                row.push(m.map_or("—".into(), |m| fmt(m.rms * scale, 3)));
                row.push(m.map_or("—".into(), |m| fmt(m.end * scale, 3)));
            }
            row
        })
        .collect();
    crate::table::Table {
        name: "summary".into(),
        caption: "Mean RMS over time and mean end-point error over the test frames: the default configuration, the paper preset and TP-GMM".into(),
        header,
        rows,
    }
}

/// Every check as a table.
pub fn checks_table(reports: &[CaseReport]) -> crate::table::Table {
    let rows = reports
        .iter()
        .flat_map(checks)
        .map(|c| {
            vec![
                c.scenario.clone(),
                c.target.clone(),
                c.verdict().to_string(),
                c.measured.clone(),
            ]
        })
        .collect();
    crate::table::Table {
        name: "checks".into(),
        caption: "The issue's targets for the default configuration".into(),
        header: ["scenario", "target", "verdict", "measured"]
            .map(String::from)
            .to_vec(),
        rows,
    }
}

/// Every table of a run: the summary, the checks, one ablation table per case.
pub fn tables(reports: &[CaseReport]) -> Vec<crate::table::Table> {
    let mut v = vec![summary_table(reports), checks_table(reports)];
    v.extend(reports.iter().map(table));
    v
}

/// The whole run as one Markdown document.
pub fn markdown(reports: &[CaseReport], command: &str, commit: &str, wall_s: f64) -> String {
    let mut s = format!(
        "# Accuracy harness\n\nCommand: `{command}` · commit `{commit}` · wall time {wall_s:.2} s\n\n## Targets (default configuration)\n\n```text\n"
    );
    for c in reports.iter().flat_map(checks) {
        s.push_str(&c.line());
        s.push('\n');
    }
    s.push_str("```\n\n");
    for t in tables(reports) {
        s.push_str(&t.to_markdown());
        s.push('\n');
    }
    s
}
