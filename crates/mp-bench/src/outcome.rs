//! What a run of every method on one scenario produced: the numbers behind every figure and table.

use serde::{Deserialize, Serialize};

use crate::scenario::Trajectory;

/// Fusion rules of the framework, in the order of the tables (BCM is the paper's).
pub const FUSION_RULES: [&str; 5] = ["PoE", "gPoE", "BCM", "rBCM", "GRBCM"];
/// Name of the baseline row.
pub const TPGMM: &str = "TP-GMM";
/// Name of the row of the paper-faithful preset (BCM), kept next to the default's rules.
pub const PAPER_BCM: &str = "BCM (paper preset)";

/// One expert's (dataset's) own prediction for a query, as the paper's Figs. 4 and 6 show it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExpertView {
    /// Dataset name.
    pub dataset: String,
    /// The trajectory retrieved from this expert's Θ alone.
    pub traj: Trajectory,
    /// Its confidence interval: the mean over Θ entries of the 95 % half width `1.96 σ_k`
    /// (in the shared standardised Θ units).
    pub interval: f64,
    /// The same half width of the expert's prior at the query, `1.96 √(mean prior variance)`
    /// (σ_f² plus the linear basis term): the interval of an expert that knows nothing there.
    pub prior_interval: f64,
    /// Its normalised share of the BCM fused mean, `w_k / Σ_j w_j` averaged over Θ entries
    /// (sums to 1 over the experts; a monotone function of σ_k⁻², so of the interval, by
    /// construction).
    pub weight: f64,
    /// The coefficient BCM really applies to its mean, `σ_k⁻² σ_*²`, mean over Θ
    /// ([`ExpertPrediction::coefficient`](mpfuse::framework::ExpertPrediction::coefficient); the
    /// experts' sum exceeds 1, the prior's is negative).
    #[serde(default)]
    pub coefficient: f64,
    /// Its share of the committee's information over the prior
    /// ([`ExpertPrediction::information_share`](mpfuse::framework::ExpertPrediction::information_share)):
    /// 0 for an expert at its prior.
    #[serde(default)]
    pub information_share: f64,
    /// The trajectory error of this expert alone (see [`MethodResult::error`]).
    pub error: f64,
}

/// YuMi feasibility of one trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Feasibility {
    /// Every waypoint reached within tolerance, inside the joint limits.
    pub reachable: bool,
    /// No waypoint in collision (self or work cell).
    pub collision_free: bool,
    /// Waypoints whose IK failed.
    pub n_unreachable: usize,
    /// Largest IK position residual over the waypoints (m).
    pub max_position_err_m: f64,
    /// Smallest signed distance to any obstacle or between checked links (m).
    pub min_clearance_m: f64,
    /// The pair of bodies at the smallest distance.
    pub closest_pair: String,
    /// Largest joint step between consecutive waypoints (rad).
    pub max_joint_step_rad: f64,
}

/// One method's answer to one query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodResult {
    /// Method name: one of [`FUSION_RULES`], [`TPGMM`] or [`PAPER_BCM`].
    pub method: String,
    /// Retrieved mean trajectory (on the ground truth's time grid).
    pub traj: Trajectory,
    /// Standard deviation per time step and axis of the retrieved trajectory (GMR covariance).
    pub std: Vec<Vec<f64>>,
    /// RMS over time of the distance to the ground truth (scenario units).
    pub error: f64,
    /// Distance of the trajectory's end to the true target (scenario units).
    pub end_error: f64,
    /// Horizontal (x–y) part of the end error: what decides whether a pick lands on a 3 mm
    /// hole or a nutplate (the vertical part is taken up by the gripper's compliant approach).
    pub lateral_error: f64,
    /// Whether the fusion had to fall back (non-positive fused precision).
    pub fallback: bool,
    /// The coefficient this rule applies to each expert's mean, `β_k σ_k⁻² σ_*²` averaged over Θ
    /// entries ([`ExpertPrediction::coefficient`](mpfuse::framework::ExpertPrediction::coefficient):
    /// with the base's it sums to 1, so BCM's sum to more than 1); empty for TP-GMM.
    pub weights: Vec<f64>,
    /// Largest violation over Θ entries of `Σ_k w_k + w_b = 1` (0 for TP-GMM).
    pub weight_identity_err: f64,
    /// YuMi check, for the assembly scenarios.
    pub feasibility: Option<Feasibility>,
}

/// Every method's answer to one query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QueryResult {
    /// Index into the scenario's tests.
    pub test_idx: usize,
    /// The test's label.
    pub label: String,
    /// Per-expert predictions.
    pub experts: Vec<ExpertView>,
    /// One entry per method, in the order TP-GMM, then [`FUSION_RULES`] (the default
    /// configuration), then [`PAPER_BCM`].
    pub methods: Vec<MethodResult>,
}

impl QueryResult {
    /// The result of `method`, if it ran.
    pub fn method(&self, method: &str) -> Option<&MethodResult> {
        self.methods.iter().find(|m| m.method == method)
    }
}

/// The fitted GP hyperparameters of one expert (standardised Θ units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExpertFit {
    /// Dataset name.
    pub dataset: String,
    /// Length scale per task parameter.
    pub length_scales: Vec<f64>,
    /// Signal variance σ_f² (the shared prior variance).
    pub signal_variance: f64,
    /// Noise variance σ_ω².
    pub noise_variance: f64,
    /// Log marginal likelihood, Eq. (12).
    pub log_marginal_likelihood: f64,
}

/// Computation time of one method on the whole scenario (not compared by any test).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Method name.
    pub method: String,
    /// Training time (ms): GMM encoding + GP experts (shared by every fusion rule), or TP-GMM EM.
    pub train_ms: f64,
    /// Prediction time per query (ms).
    pub predict_ms_per_query: f64,
}

/// Everything one scenario run produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// Scenario name.
    pub scenario: String,
    /// Length unit of the errors.
    pub unit: String,
    /// One entry per query.
    pub queries: Vec<QueryResult>,
    /// Computation times.
    pub timings: Vec<Timing>,
    /// The experts' fitted hyperparameters.
    pub expert_fits: Vec<ExpertFit>,
}

/// RMS over time of the point-wise distance between two trajectories of equal length.
///
/// # Panics
/// If the lengths differ.
pub fn rms_error(a: &Trajectory, b: &Trajectory) -> f64 {
    assert_eq!(a.len(), b.len(), "trajectories on different grids");
    let n = a.len().max(1) as f64;
    (a.points
        .iter()
        .zip(&b.points)
        .map(|(p, q)| crate::geom::dist(p, q).powi(2))
        .sum::<f64>()
        / n)
        .sqrt()
}
