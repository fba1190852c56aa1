//! Command-line definitions (clap derive). Every subcommand's `--help` ends with an example.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

/// A comma-separated list of finite numbers given as one argument.
#[derive(Clone, Debug, PartialEq)]
pub struct List(pub Vec<f64>);

/// Parses a comma-separated list of finite numbers.
pub fn parse_list(s: &str) -> Result<List, String> {
    s.split(',')
        .map(|p| {
            let p = p.trim();
            let v: f64 = p.parse().map_err(|_| format!("`{p}` is not a number"))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("`{p}` is not finite"))
            }
        })
        .collect::<Result<Vec<_>, _>>()
        .map(List)
}

/// Parses a finite number `>= 0` (regularisations, tolerances).
pub fn parse_nonneg(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if !v.is_finite() {
        Err(format!("`{s}` is not finite"))
    } else if v < 0.0 {
        Err(format!("`{s}` is negative; must be a finite number >= 0"))
    } else {
        Ok(v)
    }
}

/// Parses a whole number `>= 0`.
pub fn parse_count(s: &str) -> Result<usize, String> {
    s.trim()
        .parse::<usize>()
        .map_err(|_| format!("`{s}` is not a whole number >= 0"))
}

/// Parses a whole number `>= 1`.
pub fn parse_positive(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(v) => Ok(v),
        Err(_) => Err(format!("`{s}` is not a whole number >= 1")),
    }
}

#[derive(Parser, Debug)]
#[command(
    name = "mpfuse",
    version,
    about = "Learn movements from a few demonstrations, generalise them to new task frames, check them on an ABB YuMi.",
    after_help = "Examples:\n  mpfuse train assets/example/library.toml -o example.mpf\n  mpfuse predict example.mpf --task 0.38,-0.24,1,0 -o traj.csv\n  mpfuse check traj.csv --arm right\n\nExit codes: 0 ok, 1 not feasible / IK not converged, 2 usage, 3 input or data error, 4 model-file error, 5 output not written."
)]
pub struct Cli {
    /// Machine-readable JSON on stdout (messages still go to stderr).
    #[arg(long, global = true)]
    pub json: bool,
    #[command(subcommand)]
    pub cmd: Cmd,
}

#[derive(Subcommand, Debug)]
pub enum Cmd {
    /// Gaussian mixture models: fit with EM, regress with GMR.
    #[command(subcommand)]
    Gmm(GmmCmd),
    /// Gaussian-process regression.
    #[command(subcommand)]
    Gp(GpCmd),
    /// Train a library of GP experts from a manifest.
    #[command(
        after_help = "Example:\n  mpfuse train assets/example/library.toml -o example.mpf --components 3 --seed 7"
    )]
    Train(TrainArgs),
    /// Predict a trajectory for new task parameters by fusing the experts.
    #[command(
        after_help = "Examples:\n  mpfuse predict example.mpf --task 0.38,-0.24,1,0 --fusion rbcm -o traj.csv\n  mpfuse predict example.mpf --task 0.38,-0.24,1,0 --format rapid -o MpfuseTraj.mod\n  mpfuse predict example.mpf --task 0.32,-0.28,1,0 --expert near --json\n\nCompetence: when no expert's local variance reduction at the task reaches 0.2 (no\ndemonstration within about 1.3 length scales), a warning on stderr names the nearest datasets.\n\nExit codes: 0 ok (also when not informed), 3 input error, or not informed with --strict;\n4 model-file error, 5 output not written."
    )]
    Predict(PredictArgs),
    /// Task vectors where the committee is least certain: where one more demonstration would help most.
    #[command(
        after_help = "Examples:\n  mpfuse suggest example.mpf\n  mpfuse suggest example.mpf --within 0.25:0.5,-0.35:-0.1,0.9:1,-0.45:0.45 --n 3 --json\n\nWithout --within: the bounding box of the training task vectors (a declared cos/sin yaw\npair is searched by its angle over the training yaws' range, so it stays a unit vector)."
    )]
    Suggest(SuggestArgs),
    /// The TP-GMM baseline on the same manifest.
    #[command(subcommand)]
    Tpgmm(TpgmmCmd),
    /// Reachability and collision check of a trajectory on the YuMi (exit 1 if not feasible).
    #[command(after_help = "Example:\n  mpfuse check traj.csv --arm right --json")]
    Check(CheckArgs),
    /// YuMi forward and inverse kinematics (joints in degrees, ABB axis order 1..7).
    #[command(subcommand)]
    Yumi(YumiCmd),
    /// Show what a model file holds.
    #[command(after_help = "Example:\n  mpfuse inspect example.mpf --json")]
    Inspect(InspectArgs),
    /// Cross-validate a library on its own demonstrations: hold one out, retrain, predict it.
    #[command(
        after_help = "Examples:\n  mpfuse evaluate assets/example/library.toml\n  mpfuse evaluate assets/example/library.toml --folds dataset --fusion bcm,rbcm --preset paper --csv folds.csv"
    )]
    Evaluate(EvaluateArgs),
}

#[derive(Subcommand, Debug)]
pub enum GmmCmd {
    /// Fit a GMM to the columns of a CSV/.npy file with EM.
    #[command(
        after_help = "Example:\n  mpfuse gmm fit assets/example/near/demo-1.csv --components 3 --init time -o demo1.gmm --json"
    )]
    Fit(GmmFitArgs),
    /// GMR on time (column 0) of a fitted GMM: the trajectory with covariances.
    #[command(after_help = "Example:\n  mpfuse gmm regress demo1.gmm --steps 50 -o demo1-gmr.csv")]
    Regress(GmmRegressArgs),
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum InitArg {
    /// k-means++ seeding and Lloyd iterations.
    Kmeans,
    /// Equal time bins of column 0.
    Time,
}

#[derive(Args, Debug)]
pub struct GmmFitArgs {
    /// Data file (CSV with a header row, or .npy); one sample per row.
    pub data: PathBuf,
    /// Number of components K.
    #[arg(short = 'k', long)]
    pub components: usize,
    /// Initialisation.
    #[arg(long, value_enum, default_value = "kmeans")]
    pub init: InitArg,
    /// RNG seed (k-means++).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Columns to use, comma-separated (default: all but the orientation columns qw, qx, qy, qz).
    #[arg(long, value_delimiter = ',')]
    pub columns: Option<Vec<String>>,
    /// Maximum number of EM iterations.
    #[arg(long, default_value_t = 100)]
    pub max_iter: usize,
    /// Save the model (`.json` → JSON export, else the binary model file).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, ValueEnum, PartialEq)]
pub enum TrajFormat {
    /// CSV: t, positions, upper triangle of each covariance.
    Csv,
    /// JSON with covariances.
    Json,
    /// ABB RAPID module (robtargets + MoveL) for the YuMi.
    Rapid,
    /// NumPy `.npy` (float64, one row per step, the CSV's columns in order; needs `-o`).
    Npy,
}

#[derive(Args, Debug)]
pub struct GmmRegressArgs {
    /// Model file or JSON export written by `gmm fit`.
    pub model: PathBuf,
    /// Number of time steps.
    #[arg(long, default_value_t = 100)]
    pub steps: usize,
    /// First time (default: the fitted data's minimum).
    #[arg(long, allow_hyphen_values = true)]
    pub from: Option<f64>,
    /// Last time (default: the fitted data's maximum).
    #[arg(long, allow_hyphen_values = true)]
    pub to: Option<f64>,
    /// Output file (default stdout).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Output format (default: from the output's extension, else CSV; `--json` forces JSON on stdout).
    #[arg(long, value_enum)]
    pub format: Option<TrajFormat>,
}

#[derive(Subcommand, Debug)]
pub enum GpCmd {
    /// Fit a GP: the first D columns are inputs, the rest outputs.
    #[command(
        after_help = "Examples:\n  mpfuse gp fit assets/example/near/demo-1.csv --inputs 1 --kernel matern52 --restarts 4 --json\n  mpfuse gp fit assets/example/near/demo-1.csv --inputs 1 --signal-variance 1 --length-scales 0.3 --noise-variance 0.01   # evaluate, no optimisation"
    )]
    Fit(GpFitArgs),
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum KernelArg {
    /// Squared exponential (ARD), the paper's Eq. (9).
    Se,
    /// Matérn 3/2 (ARD).
    Matern32,
    /// Matérn 5/2 (ARD).
    Matern52,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum NormalizeArg {
    /// Raw outputs.
    None,
    /// Subtract column means.
    Center,
    /// Subtract means, divide by standard deviations.
    Standardize,
}

#[derive(Args, Debug)]
pub struct GpFitArgs {
    /// Data file (CSV with a header row, or .npy).
    pub data: PathBuf,
    /// Number of input columns D (the rest are outputs; orientation columns qw, qx, qy, qz are
    /// left out).
    #[arg(long)]
    pub inputs: usize,
    /// Kernel.
    #[arg(long, value_enum, default_value = "se")]
    pub kernel: KernelArg,
    /// Output normalisation.
    #[arg(long, value_enum, default_value = "standardize")]
    pub normalize: NormalizeArg,
    /// Extra optimiser restarts (seeded).
    #[arg(long, default_value_t = 2)]
    pub restarts: usize,
    /// RNG seed of the restarts.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Fix the signal variance σ_f² (not optimised).
    #[arg(long)]
    pub signal_variance: Option<f64>,
    /// Fix the length scales (one per input, comma-separated).
    #[arg(long, value_parser = parse_list)]
    pub length_scales: Option<List>,
    /// Fix the noise variance σ_ω².
    #[arg(long)]
    pub noise_variance: Option<f64>,
    /// Save the model (`.json` → JSON export).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum HyperArg {
    /// Each expert fits its own hyperparameters (the paper's contribution 2).
    PerExpert,
    /// One set shared by all experts, fitted on the summed LML (Eq. (14)).
    Shared,
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Library manifest (TOML or JSON).
    pub manifest: PathBuf,
    /// Output model file.
    #[arg(short, long)]
    pub output: PathBuf,
    /// The modelling choices.
    #[command(flatten)]
    pub model: ModelArgs,
    /// Worker threads (0 = all cores); results do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// RNG seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Hyperparameter mode (default: the preset's; `shared` for `default`, `per-expert` for
    /// `paper`).
    #[arg(long, value_enum)]
    pub hyper: Option<HyperArg>,
    /// Also train GRBCM's communication expert (half the demonstrations, at most 8, drawn with
    /// `--seed`) and the augmented experts, so that `predict --fusion grbcm` can run (needs at
    /// least 4 demonstrations).
    #[arg(long)]
    pub grbcm: bool,
    /// Also write the library as this many shard files of contiguous datasets,
    /// `<output stem>-<i>.<ext>` (each a complete library file; `predict MODEL --shard …`
    /// fuses them as the whole library through the committee's mergeable statistics).
    #[arg(long, value_name = "N")]
    pub shards: Option<usize>,
}

/// The modelling choices of `mpfuse train` and `mpfuse evaluate`.
#[derive(Args, Debug)]
pub struct ModelArgs {
    /// GMM components K per demonstration: a number, or `auto` (BIC over the library's
    /// demonstrations, K in 2..=10; the choice is printed).
    #[arg(short = 'k', long, default_value = "3", value_parser = parse_components)]
    pub components: Components,
    /// Modelling preset: `default` (demonstrations on their phase relative to a task offset
    /// blended over the movement, shared time windows, Θ in task frames with the path residual,
    /// a library-wide trend of Θ in the task, one zero-mean GP per Θ entry with library-shared
    /// hyperparameters, standardised task space) or `paper` (the paper's framework as written:
    /// raw Θ, one GP per expert, per-expert hyperparameters).
    #[arg(long, value_enum, default_value = "default")]
    pub preset: PresetArg,
    /// How each demonstration's GMM is refitted to its path after EM (default: the preset's;
    /// `end` for `default`, `none` for `paper`): least-squares GMR means and slopes with the
    /// last sample retrieved exactly.
    #[arg(long, value_enum)]
    pub gmr_refit: Option<RefitArg>,
    /// What Θ stores for the last component (default: the preset's; `end-point` for
    /// `default`, `component-mean` for `paper`): the retrieved end point, which the experts
    /// then predict directly, or the component's mean.
    #[arg(long, value_enum)]
    pub theta_end: Option<ThetaEndArg>,
    /// Whose time windows the components use (default: the preset's; `shared` for `default`,
    /// `per-demo` for `paper`): each demonstration's own EM windows, or one set averaged over
    /// the library on which every demonstration is re-estimated (`shared`; Θ then stores the
    /// covariances in regression form, time variance, slopes and conditional covariance, so
    /// that the windows are kept).
    #[arg(long, value_enum)]
    pub time_windows: Option<TimeWindowsArg>,
    /// RBFs per output dimension for the path detail the K components cannot draw, learned and
    /// fused with Θ (default: the preset's; 30 for `default`, 0 = none for `paper`).
    #[arg(long, value_name = "N")]
    pub path_residual: Option<usize>,
    /// Do not blend the task frame's offset over the movement (the default preset fits how
    /// much the start and the end move with the task frame and writes every demonstration
    /// relative to that blend; needs a task frame).
    #[arg(long)]
    pub no_task_blend: bool,
}

/// `-k`: a fixed number of components or `auto`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Components {
    /// This many components.
    Fixed(usize),
    /// Chosen by BIC in `2..=10`.
    Auto,
}

fn parse_components(s: &str) -> Result<Components, String> {
    if s.eq_ignore_ascii_case("auto") {
        return Ok(Components::Auto);
    }
    match s.parse::<usize>() {
        Ok(0) => Err("K must be at least 1".into()),
        Ok(k) => Ok(Components::Fixed(k)),
        Err(_) => Err(format!(
            "`{s}` is neither a number of components nor `auto`"
        )),
    }
}

/// `--gmr-refit` (mp-framework's `GmrRefit`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum RefitArg {
    /// EM's mixture as it is (the paper).
    None,
    /// Least-squares GMR means and slopes, no anchor.
    LeastSquares,
    /// Least squares with the last sample retrieved exactly.
    End,
    /// Means only, the last sample retrieved exactly.
    EndMeans,
    /// Least squares with the first and last samples retrieved exactly.
    BothEnds,
}

/// `--theta-end` (mp-framework's `ThetaEnd`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ThetaEndArg {
    /// The last component's mean (the paper).
    ComponentMean,
    /// The retrieved end point, in the last component's frame.
    EndPoint,
}

/// `--time-windows` (mp-framework's `TimePartition`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum TimeWindowsArg {
    /// Each demonstration's own EM windows (the paper).
    PerDemo,
    /// The library's mean windows, every demonstration re-estimated on them.
    Shared,
}

/// `--preset`.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum PresetArg {
    /// The library's default modelling choices (docs/paper-notes.md, "Accuracy").
    Default,
    /// The paper's framework as written (Sect. 4).
    Paper,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum FusionArg {
    /// Bayesian committee machine (Eqs. (20)-(21)), the paper's rule.
    Bcm,
    /// Robust BCM.
    Rbcm,
    /// Generalised product of experts (β = 1/M).
    Gpoe,
    /// Product of experts.
    Poe,
    /// Generalised robust BCM (needs a communication expert, trained with the library).
    Grbcm,
}

#[derive(Args, Debug)]
pub struct PredictArgs {
    /// Trained library (from `mpfuse train`), or its first shard (`train --shards`).
    pub model: PathBuf,
    /// Further shards of the same library (repeat the flag), fused with MODEL's experts by
    /// merging each shard's statistics: the prediction of the whole library.
    #[arg(long = "shard", value_name = "MODEL")]
    pub shards: Vec<PathBuf>,
    /// Task parameters Q*, comma-separated (as many as in the manifest's `task`).
    #[arg(long, value_parser = parse_list, allow_hyphen_values = true)]
    pub task: List,
    /// Fusion rule (`grbcm` needs a model trained with `--grbcm`).
    #[arg(long, value_enum, default_value = "bcm")]
    pub fusion: FusionArg,
    /// Retrieve this dataset's expert alone (its own Θ decoded, no fusion).
    #[arg(long, value_name = "NAME")]
    pub expert: Option<String>,
    /// Exit with code 3 (after writing the output) when no expert is informed at the task.
    #[arg(long)]
    pub strict: bool,
    /// Number of time steps.
    #[arg(long, default_value_t = 100)]
    pub steps: usize,
    /// The default: the output covariance is the band — the fused GMM's GMR covariance plus the
    /// committee's own uncertainty about Θ (sigma points through decode + GMR), which grows where
    /// the experts know nothing. Accepted for scripts written for older versions.
    #[arg(long, overrides_with = "no_band")]
    pub band: bool,
    /// Output the fused GMM's GMR covariance alone (the spread of the demonstrations around one
    /// GMM, ≈ constant however far the task is from the data; `2P` fewer decodes).
    #[arg(long)]
    pub no_band: bool,
    /// Output file (default stdout).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Output format (default: from the output's extension: .json, .mod/.modx → rapid, else CSV).
    #[arg(long, value_enum)]
    pub format: Option<TrajFormat>,
    #[command(flatten)]
    pub rapid: RapidArgs,
    /// Also draw the prediction as SVG: the fused trajectory with its ±2σ band, each expert's
    /// own retrieval, the task frame at Q* (docs/cli.md, "Pictures").
    #[arg(long, value_name = "SVG")]
    pub plot: Option<PathBuf>,
    /// The library's manifest, to draw the demonstrations of the 2–3 datasets with the largest
    /// fusion coefficient in `--plot` (the model file keeps no demonstrations).
    #[arg(long, value_name = "MANIFEST", requires = "plot")]
    pub plot_manifest: Option<PathBuf>,
}

/// `--within`: `lo:hi` per task dimension, comma-separated.
#[derive(Clone, Debug, PartialEq)]
pub struct Within(pub Vec<(f64, f64)>);

fn parse_within(s: &str) -> Result<Within, String> {
    s.split(',')
        .map(|part| {
            let (lo, hi) = part
                .split_once(':')
                .ok_or_else(|| format!("`{part}` is not lo:hi"))?;
            let num = |v: &str| -> Result<f64, String> {
                let x: f64 = v
                    .trim()
                    .parse()
                    .map_err(|_| format!("`{v}` is not a number"))?;
                if x.is_finite() {
                    Ok(x)
                } else {
                    Err(format!("`{v}` is not finite"))
                }
            };
            let (lo, hi) = (num(lo)?, num(hi)?);
            if lo > hi {
                return Err(format!("`{part}`: lo > hi"));
            }
            Ok((lo, hi))
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Within)
}

#[derive(Args, Debug)]
pub struct SuggestArgs {
    /// Trained library (from `mpfuse train`).
    pub model: PathBuf,
    /// Search box: `lo:hi` per task dimension, comma-separated (default: the training range).
    #[arg(long, value_parser = parse_within, allow_hyphen_values = true)]
    pub within: Option<Within>,
    /// Number of suggestions (fewer when the most uncertain points coincide).
    #[arg(long, default_value_t = 5, value_parser = parse_positive)]
    pub n: usize,
    /// Seeded candidates scored.
    #[arg(long, default_value_t = 512, value_parser = parse_positive)]
    pub candidates: usize,
    /// RNG seed of the candidates.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

#[derive(Args, Debug, Clone)]
pub struct RapidArgs {
    /// Arm that follows the trajectory (RAPID export: IK gives each target's arm angle).
    #[arg(long, value_enum, default_value = "right")]
    pub arm: ArmArg,
    /// Height (m) of a 2-D trajectory's plane in the YuMi base frame `yumi_body` (the table top is at z = -0.1).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub z: f64,
    /// Tool orientation quaternion qw,qx,qy,qz in the base frame (default: pointing down, turned
    /// by the task frame's yaw when the manifest declares `task_yaw`).
    #[arg(long, value_parser = parse_list, allow_hyphen_values = true)]
    pub orientation: Option<List>,
}

#[derive(Subcommand, Debug)]
pub enum TpgmmCmd {
    /// Fit the TP-GMM baseline on a manifest whose demonstrations carry frames.
    #[command(
        after_help = "Examples:\n  mpfuse tpgmm fit assets/example/library.toml -o example.tpgmm --components 3\n  mpfuse tpgmm fit assets/example/library.toml -o example.tpgmm --preset pbdlib --max-iter 200\n\nPresets (explicit flags override them):\n  default  reg-covar 1e-8, init-reg 1e-4, tol 1e-5, min-iter 5, max-iter 100, init time (pbdlib-matlab)\n  pbdlib   reg-covar 1e-5, init-reg 1e-5, tol 1e-5, min-iter 6, max-iter 500, init bins (pbdlib-python)"
    )]
    Fit(TpgmmFitArgs),
    /// Reproduce a trajectory for new frames (one --frame per model frame, in manifest order).
    #[command(
        after_help = "Example:\n  mpfuse tpgmm reproduce example.tpgmm --frame 0.25,-0.2,0.12,1,0,0,0 --frame 0.38,-0.24,-0.02,1,0,0,0 --steps 50 -o tp.csv\n\nA frame is x,y,yaw (2-D, yaw in radians) or x,y,z,qw,qx,qy,qz (3-D)."
    )]
    Reproduce(TpgmmReproduceArgs),
}

/// Named EM settings of `tpgmm fit`.
#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum TpPresetArg {
    /// pbdlib-matlab's settings (mp-tpgmm's defaults).
    Default,
    /// pbdlib-python's TP-GMM as cross-checked in mp-tpgmm (issue 12).
    Pbdlib,
}

/// Initialisation of `tpgmm fit`.
#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum TpInitArg {
    /// k-means++ seeding and Lloyd iterations on all frames' coordinates.
    Kmeans,
    /// Equal bins of the time values (column 0).
    Time,
    /// Each demonstration split into K equal runs of samples (pbdlib-python's k-bins).
    Bins,
}

#[derive(Args, Debug)]
pub struct TpgmmFitArgs {
    /// Library manifest; every demonstration of every dataset is used.
    pub manifest: PathBuf,
    /// Output model file.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Components K.
    #[arg(short = 'k', long, default_value_t = 3, value_parser = parse_positive)]
    pub components: usize,
    /// EM settings to start from; the flags below override single values.
    #[arg(long, value_enum, default_value = "default")]
    pub preset: TpPresetArg,
    /// Initialisation [default: the preset's: time, or bins for pbdlib].
    #[arg(long, value_enum)]
    pub init: Option<TpInitArg>,
    /// Added to every covariance's diagonal after each M-step (>= 0) [default: the preset's].
    #[arg(long, value_parser = parse_nonneg, allow_hyphen_values = true)]
    pub reg_covar: Option<f64>,
    /// Added to the initial covariances' diagonal (>= 0) [default: the preset's].
    #[arg(long, value_parser = parse_nonneg, allow_hyphen_values = true)]
    pub init_reg: Option<f64>,
    /// Stop when the mean log-likelihood per sample gains less than this (>= 0) [default: 1e-5].
    #[arg(long, value_parser = parse_nonneg, allow_hyphen_values = true)]
    pub tol: Option<f64>,
    /// Iterations that never stop on `--tol` [default: the preset's: 5, or 6 for pbdlib].
    #[arg(long, value_parser = parse_count, allow_hyphen_values = true)]
    pub min_iter: Option<usize>,
    /// Maximum number of EM iterations (>= 1) [default: the preset's: 100, or 500 for pbdlib].
    #[arg(long, value_parser = parse_positive, allow_hyphen_values = true)]
    pub max_iter: Option<usize>,
    /// Only this dataset (default: all demonstrations of the library).
    #[arg(long)]
    pub dataset: Option<String>,
    /// RNG seed (k-means).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

#[derive(Args, Debug)]
pub struct TpgmmReproduceArgs {
    /// Model from `tpgmm fit`.
    pub model: PathBuf,
    /// A frame: x,y,yaw or x,y,z,qw,qx,qy,qz; repeat once per model frame.
    #[arg(long = "frame", value_parser = parse_list, allow_hyphen_values = true)]
    pub frames: Vec<List>,
    /// Number of time steps.
    #[arg(long, default_value_t = 100)]
    pub steps: usize,
    /// Output file (default stdout).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Output format.
    #[arg(long, value_enum)]
    pub format: Option<TrajFormat>,
    #[command(flatten)]
    pub rapid: RapidArgs,
}

#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum ArmArg {
    /// The left arm (+y).
    Left,
    /// The right arm (−y).
    Right,
}

#[derive(Args, Debug)]
pub struct CheckArgs {
    /// Trajectory (CSV or JSON as written by `predict`; positions in metres in the base frame).
    pub trajectory: PathBuf,
    /// Scene file (JSON boxes; default: the built-in work cell).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Check position only (ignore orientation).
    #[arg(long)]
    pub position_only: bool,
    #[command(flatten)]
    pub rapid: RapidArgs,
    /// Treat a joint closer than this to a limit (degrees, >= 0) as infeasible (default: only
    /// warn, when a joint is within 2 deg of a limit at 5 % of the waypoints or more).
    #[arg(long, value_name = "DEG", value_parser = parse_nonneg)]
    pub min_limit_margin: Option<f64>,
}

#[derive(Subcommand, Debug)]
pub enum YumiCmd {
    /// Forward kinematics of one arm.
    #[command(
        after_help = "Example:\n  mpfuse yumi fk --arm right --joints 0,-130,30,0,40,0,-135 --link tcp --json"
    )]
    Fk(FkArgs),
    /// Inverse kinematics of one arm (exit 1 if it does not converge).
    #[command(
        after_help = "Examples:\n  mpfuse yumi ik --arm right --pose 0.4,-0.2,0.15 --json\n  mpfuse yumi ik --arm left --pose 0.4,0.2,0.15,0,1,0,0"
    )]
    Ik(IkArgs),
}

#[derive(Args, Debug)]
pub struct FkArgs {
    /// Arm.
    #[arg(long, value_enum)]
    pub arm: ArmArg,
    /// Joint angles a1..a7 in degrees, ABB axis numbering (axis 7 is between axes 2 and 3).
    #[arg(long, value_parser = parse_list, allow_hyphen_values = true)]
    pub joints: List,
    /// Link: any URDF link name, `flange` (tool0) or `tcp` (default).
    #[arg(long, default_value = "tcp")]
    pub link: String,
}

#[derive(Args, Debug)]
pub struct IkArgs {
    /// Arm.
    #[arg(long, value_enum)]
    pub arm: ArmArg,
    /// Target: x,y,z (m, base frame) and optionally qw,qx,qy,qz of the TCP.
    #[arg(long, value_parser = parse_list, allow_hyphen_values = true)]
    pub pose: List,
    /// Seed joints a1..a7 in degrees (default: the preferred posture).
    #[arg(long, value_parser = parse_list, allow_hyphen_values = true)]
    pub seed_joints: Option<List>,
}

#[derive(Args, Debug)]
pub struct InspectArgs {
    /// A model file (or its JSON export).
    pub model: PathBuf,
}

/// `evaluate --folds`.
#[derive(Clone, Copy, Debug, ValueEnum, PartialEq, Eq)]
pub enum FoldsArg {
    /// Leave one demonstration out.
    Demo,
    /// Leave one dataset out (its demonstrations are predicted by the other experts).
    Dataset,
}

#[derive(Args, Debug)]
pub struct EvaluateArgs {
    /// Library manifest (TOML or JSON).
    pub manifest: PathBuf,
    /// What a fold holds out.
    #[arg(long, value_enum, default_value = "demo")]
    pub folds: FoldsArg,
    /// Fusion rules to score, comma-separated [default: all five; GRBCM with a communication
    /// expert trained in every fold when the library has at least 4 demonstrations].
    #[arg(long, value_enum, value_delimiter = ',')]
    pub fusion: Option<Vec<FusionArg>>,
    /// The modelling choices (as `mpfuse train`; with `-k auto`, BIC runs in every fold).
    #[command(flatten)]
    pub model: ModelArgs,
    /// RNG seed of every fold.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads over folds (0 = all cores); results do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Also write one CSV row per held-out demonstration and method to this file.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Do not score every dataset's expert alone.
    #[arg(long)]
    pub no_experts: bool,
    /// Do not run the TP-GMM baseline (it runs when the manifest has frames).
    #[arg(long)]
    pub no_tpgmm: bool,
    /// Do not score the sanity baselines `average` (the training demonstrations' mean on a
    /// phase axis) and `average+offset` (shifted by the held-out start's offset, fading to 0).
    #[arg(long)]
    pub no_baselines: bool,
    /// Map every demonstration's time to [0, 1] before training and scoring (the duration is
    /// then not part of the answer).
    #[arg(long)]
    pub normalise_time: bool,
    /// Draw pictures (SVG): `FILE` the RMS error of each method per held-out demonstration,
    /// `FILE` with `-end` before the extension the end-point errors, with `-fig6` the paper's
    /// Fig. 6 view (each expert's BCM coefficient against its 95 % interval, every fold).
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}
