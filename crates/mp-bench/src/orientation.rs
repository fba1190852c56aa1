//! Issue 21's orientation scenario: a picking library whose tool tilts on the approach by an
//! angle that grows with the move's length and arrives turned to the part's yaw (half of the
//! recorded quaternions with the opposite sign, 0.3° orientation noise, 0.5 mm position noise).
//! The default framework (BCM) against TP-GMM with orientation (`mp_tpgmm::PoseTpGmm`, start
//! and goal frames, K = 5) and contextual ProMP over position + quaternion
//! (`mp_promp::ContextualPoseProMp`, 20 weights per output), on test frames nobody
//! demonstrated: position RMS (mm), angular RMS over time and end orientation error (degrees).
//! What it leaves out: the YuMi's reach (the `check` command's job) and real recordings.

use std::f64::consts::PI;

use chacha20::ChaCha8Rng;
use mpfuse::framework::{
    Dataset, Demonstration, FusionRule, Library, LibraryParams, Orientation, PredictOptions,
    TaskFrameMap, TimeGrid,
};
use mpfuse::gmm::manifold::Quat;
use nalgebra::{DMatrix, Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::BenchError;

const START: [f64; 3] = [0.20, 0.0, 0.30];
const N: usize = 50;

fn axis_angle(axis: [f64; 3], angle: f64) -> Quat {
    let a = Vector3::from(axis).normalize();
    let (s, c) = (0.5 * angle).sin_cos();
    Quat::try_new([c, s * a[0], s * a[1], s * a[2]]).unwrap()
}

fn yaw(psi: f64) -> Quat {
    axis_angle([0.0, 0.0, 1.0], psi)
}

fn down() -> Quat {
    axis_angle([1.0, 0.0, 0.0], PI)
}

/// The true pose at phase `s` of the pick at `(x, y)` with part yaw `psi`.
fn truth(x: f64, y: f64, psi: f64, s: f64) -> ([f64; 3], Quat) {
    let m = s * s * (3.0 - 2.0 * s);
    let pos = [
        START[0] + (x - START[0]) * m,
        START[1] + (y - START[1]) * m,
        START[2] + (0.05 - START[2]) * m + 0.04 * (PI * s).sin(),
    ];
    let dist = ((x - START[0]).powi(2) + (y - START[1]).powi(2)).sqrt();
    let tilt = 1.5 * dist * (PI * s).sin();
    (
        pos,
        yaw(psi * m) * down() * axis_angle([0.0, 1.0, 0.0], tilt),
    )
}

fn demo(x: f64, y: f64, psi: f64, rng: &mut ChaCha8Rng) -> (DMatrix<f64>, Vec<[f64; 4]>) {
    let mut samples = DMatrix::zeros(N, 4);
    let mut quats = Vec::with_capacity(N);
    for i in 0..N {
        let s = i as f64 / (N - 1) as f64;
        let (p, q) = truth(x, y, psi, s);
        samples[(i, 0)] = s;
        for j in 0..3 {
            samples[(i, j + 1)] = p[j] + rng.random_range(-5e-4..5e-4);
        }
        let ax = [
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
        ];
        let noisy = q * axis_angle(ax, rng.random_range(0.0..0.3f64).to_radians());
        // Half of the samples with the opposite sign, as a recorder may write them.
        let q = if rng.random_range(0.0..1.0) < 0.5 {
            noisy.neg()
        } else {
            noisy
        };
        quats.push(q.as_array());
    }
    (samples, quats)
}

/// One method's errors per test frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    /// The method.
    pub name: String,
    /// Position RMS over time per test frame, mm.
    pub pos_mm: Vec<f64>,
    /// Angular RMS over time per test frame, degrees.
    pub ang_deg: Vec<f64>,
    /// End orientation error per test frame, degrees.
    pub end_deg: Vec<f64>,
    /// Test frames the method failed on (with the first error).
    pub failed: Option<String>,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn worst(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, f64::max)
}

impl Scores {
    fn new(name: &str) -> Self {
        Self {
            name: name.into(),
            pos_mm: Vec::new(),
            ang_deg: Vec::new(),
            end_deg: Vec::new(),
            failed: None,
        }
    }

    /// Mean angular RMS, degrees.
    pub fn mean_angle(&self) -> f64 {
        mean(&self.ang_deg)
    }

    /// Mean end orientation error, degrees.
    pub fn mean_end(&self) -> f64 {
        mean(&self.end_deg)
    }

    /// Worst end orientation error, degrees.
    pub fn worst_end(&self) -> f64 {
        worst(&self.end_deg)
    }

    fn push(&mut self, task: (f64, f64, f64), pos: &[[f64; 3]], quats: &[Quat]) {
        let (x, y, psi) = task;
        let (mut p2, mut a2) = (0.0, 0.0);
        for i in 0..N {
            let (p, q) = truth(x, y, psi, i as f64 / (N - 1) as f64);
            p2 += (0..3).map(|j| (pos[i][j] - p[j]).powi(2)).sum::<f64>();
            a2 += quats[i].angle_to(&q).powi(2);
        }
        self.pos_mm.push((p2 / N as f64).sqrt() * 1e3);
        self.ang_deg.push((a2 / N as f64).sqrt().to_degrees());
        self.end_deg
            .push(quats[N - 1].angle_to(&truth(x, y, psi, 1.0).1).to_degrees());
    }

    fn line(&self) -> String {
        match &self.failed {
            Some(e) => format!("| {} | failed: {e} | | |", self.name),
            None => format!(
                "| {} | {:.2} | {:.3} / {:.3} | {:.3} / {:.3} |",
                self.name,
                mean(&self.pos_mm),
                mean(&self.ang_deg),
                worst(&self.ang_deg),
                mean(&self.end_deg),
                worst(&self.end_deg)
            ),
        }
    }
}

/// The scenario's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrientationReport {
    /// The seed of the data.
    pub seed: u64,
    /// Test frames.
    pub n_tests: usize,
    /// Training time of the default, ms.
    pub train_ms: f64,
    /// Largest `|‖q‖ − 1|` of the default's predicted quaternions.
    pub max_unit_error: f64,
    /// The default, TP-GMM, contextual ProMP.
    pub methods: Vec<Scores>,
    /// The tangent-space fusion's approximation, per test frame and view: the angle (degrees)
    /// between the committee's fused end orientation (BCM in the tangent space at the view's
    /// reference, what the framework does) and the same experts' orientations fused on S³
    /// with the same per-entry weights (iterated to a fixed point, [`manifold_fusion`]).
    pub fusion_gap_deg: Vec<f64>,
}

/// Row names.
pub const DEFAULT: &str = "default (BCM)";
/// TP-GMM's row.
pub const TPGMM: &str = "TP-GMM with orientation, K = 5";
/// Contextual ProMP's row.
pub const PROMP: &str = "contextual ProMP, 20 weights";

impl OrientationReport {
    /// A method's scores.
    pub fn method(&self, name: &str) -> Option<&Scores> {
        self.methods.iter().find(|m| m.name == name)
    }

    /// The Markdown table.
    pub fn markdown(&self) -> String {
        let mut s = format!(
            "**Orientation (issue 21): tilting picks, 6 datasets × 4 demonstrations, {} test frames, seed {}; the default trained in {:.1} ms**\n\n",
            self.n_tests, self.seed, self.train_ms
        );
        s.push_str("| method | position RMS [mm] | angular RMS mean / worst [°] | end orientation mean / worst [°] |\n|---|---|---|---|\n");
        for m in &self.methods {
            s.push_str(&m.line());
            s.push('\n');
        }
        s.push_str(&format!(
            "\nTangent-space fusion against fusion on S³ (end orientation, both views, every test frame): mean {:.2e}°, largest {:.2e}°.\n",
            mean(&self.fusion_gap_deg),
            worst(&self.fusion_gap_deg)
        ));
        s
    }

    /// Issue 21's targets on this scenario.
    pub fn checks(&self) -> Vec<crate::accuracy::Check> {
        let scenario = "orient".to_string();
        let mut out = Vec::new();
        let Some(d) = self.method(DEFAULT) else {
            return out;
        };
        for other in [TPGMM, PROMP] {
            let Some(o) = self.method(other) else {
                continue;
            };
            let ok = o.failed.is_none();
            out.push(crate::accuracy::Check {
                scenario: scenario.clone(),
                target: format!("mean angular RMS better than {other}"),
                measured: format!("{:.3}° vs {:.3}°", d.mean_angle(), o.mean_angle()),
                pass: Some(ok && d.mean_angle() < o.mean_angle()),
            });
            out.push(crate::accuracy::Check {
                scenario: scenario.clone(),
                target: format!("mean end orientation error better than {other}"),
                measured: format!("{:.3}° vs {:.3}°", d.mean_end(), o.mean_end()),
                pass: Some(ok && d.mean_end() < o.mean_end()),
            });
        }
        out.push(crate::accuracy::Check {
            scenario: scenario.clone(),
            target: "mean end orientation error ≤ 0.5°, worst ≤ 1°".into(),
            measured: format!("{:.3}° / {:.3}°", d.mean_end(), d.worst_end()),
            pass: Some(d.mean_end() <= 0.5 && d.worst_end() <= 1.0),
        });
        out.push(crate::accuracy::Check {
            scenario,
            target: "every predicted quaternion unit to 1e-12".into(),
            measured: format!("largest |‖q‖ − 1| {:.1e}", self.max_unit_error),
            pass: Some(self.max_unit_error <= 1e-12),
        });
        out
    }
}

fn tp_frame(p: [f64; 3], psi: f64) -> mpfuse::tpgmm::Frame {
    let r = Matrix3::new(
        psi.cos(),
        -psi.sin(),
        0.0,
        psi.sin(),
        psi.cos(),
        0.0,
        0.0,
        0.0,
        1.0,
    );
    mpfuse::tpgmm::Frame::spatial_from_matrix(p, &r)
}

/// Runs the scenario with data seed `seed`.
///
/// # Errors
/// [`BenchError::Method`] if the default framework fails (the baselines' failures are
/// recorded in their rows).
pub fn run(seed: u64) -> Result<OrientationReport, BenchError> {
    let fail = |e: String| BenchError::Method {
        method: DEFAULT.into(),
        scenario: "orient".into(),
        message: e,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Six pick locations, four demonstrations each around its centre.
    let centres = [
        (0.30, -0.20, 0.3),
        (0.45, -0.10, -0.4),
        (0.50, 0.10, 0.9),
        (0.35, 0.20, 1.4),
        (0.40, 0.0, 0.1),
        (0.55, -0.25, -0.9),
    ];
    let mut datasets = Vec::new();
    let mut flat = Vec::new();
    for &(cx, cy, cpsi) in &centres {
        let mut demos = Vec::new();
        for _ in 0..4 {
            let (x, y, psi): (f64, f64, f64) = (
                cx + rng.random_range(-0.03..0.03),
                cy + rng.random_range(-0.03..0.03),
                cpsi + rng.random_range(-0.2..0.2),
            );
            let (samples, quats) = demo(x, y, psi, &mut rng);
            flat.push((samples.clone(), quats.clone(), (x, y, psi)));
            demos.push(
                Demonstration::new(samples, vec![x, y, psi.cos(), psi.sin()])
                    .with_orientation(quats),
            );
        }
        datasets.push(Dataset::new(demos));
    }
    // Test frames: between the pick locations, part yaws within the demonstrated range.
    let tests: Vec<(f64, f64, f64)> = (0..12)
        .map(|_| {
            (
                rng.random_range(0.32..0.52),
                rng.random_range(-0.18..0.15),
                rng.random_range(-0.6..1.2),
            )
        })
        .collect();
    let times: Vec<f64> = (0..N).map(|i| i as f64 / (N - 1) as f64).collect();

    // The default framework.
    let mut params = LibraryParams::new(3);
    params.task_frame = Some(TaskFrameMap::new(
        vec![0, 1],
        Orientation::CosSin { cos: 2, sin: 3 },
    ));
    let t0 = std::time::Instant::now();
    let lib = Library::train(&params, &datasets).map_err(|e| fail(e.to_string()))?;
    let train_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut fw = Scores::new(DEFAULT);
    let mut fusion_gap_deg = Vec::new();
    let mut max_unit_error: f64 = 0.0;
    let opts = PredictOptions::new(FusionRule::Bcm).with_times(TimeGrid::Given(times.clone()));
    for &(x, y, psi) in &tests {
        let p = lib
            .predict(&[x, y, psi.cos(), psi.sin()], &opts)
            .map_err(|e| fail(e.to_string()))?;
        let pos: Vec<[f64; 3]> = (0..N)
            .map(|i| {
                let r = p.trajectory.mean.row(i);
                [r[0], r[1], r[2]]
            })
            .collect();
        fusion_gap_deg.extend(fusion_gaps(&lib, &p).map_err(fail)?);
        let o = p
            .trajectory
            .orientation
            .as_ref()
            .ok_or_else(|| fail("no orientation in the prediction".into()))?;
        let q: Vec<Quat> = o
            .quats
            .iter()
            .map(|q| Quat::try_new(*q).map_err(|e| fail(e.to_string())))
            .collect::<Result<_, _>>()?;
        for qq in &o.quats {
            let n: f64 = qq.iter().map(|v| v * v).sum::<f64>().sqrt();
            max_unit_error = max_unit_error.max((n - 1.0).abs());
        }
        fw.push((x, y, psi), &pos, &q);
    }

    // TP-GMM with orientation: a start frame and the part's frame.
    let demos: Vec<mpfuse::tpgmm::PoseDemonstration> = flat
        .iter()
        .map(|(s, q, (x, y, psi))| {
            mpfuse::tpgmm::PoseDemonstration::new(
                s.clone(),
                q.clone(),
                vec![tp_frame(START, 0.0), tp_frame([*x, *y, 0.05], *psi)],
            )
        })
        .collect();
    let mut tp = Scores::new(TPGMM);
    match mpfuse::tpgmm::PoseTpGmmParams::new(5).fit(&demos) {
        Ok(model) => {
            for &(x, y, psi) in &tests {
                let frames = [tp_frame(START, 0.0), tp_frame([x, y, 0.05], psi)];
                match model.reproduce(&frames, &times) {
                    Ok(r) => {
                        let pos: Vec<[f64; 3]> = (0..N)
                            .map(|i| {
                                let p = r.position(i);
                                [p[0], p[1], p[2]]
                            })
                            .collect();
                        let q: Vec<Quat> = (0..N).map(|i| r.quat(i)).collect();
                        tp.push((x, y, psi), &pos, &q);
                    }
                    Err(e) => {
                        tp.failed.get_or_insert(e.to_string());
                    }
                }
            }
        }
        Err(e) => tp.failed = Some(e.to_string()),
    }

    // Contextual ProMP over position + quaternion.
    let samples: Vec<DMatrix<f64>> = flat.iter().map(|f| f.0.clone()).collect();
    let quats: Vec<DMatrix<f64>> = flat
        .iter()
        .map(|f| DMatrix::from_fn(N, 4, |i, j| f.1[i][j]))
        .collect();
    let contexts: Vec<Vec<f64>> = flat
        .iter()
        .map(|f| vec![f.2.0, f.2.1, f.2.2.cos(), f.2.2.sin()])
        .collect();
    let mut pm = Scores::new(PROMP);
    let pp = mpfuse::promp::ProMpParams::new(20);
    match mpfuse::promp::ContextualPoseProMp::fit(&pp, &samples, &quats, &contexts) {
        Ok(model) => {
            for &(x, y, psi) in &tests {
                let p = model
                    .predict(&[x, y, psi.cos(), psi.sin()], &times)
                    .expect("ProMP predict");
                let pos: Vec<[f64; 3]> = p.positions.iter().map(|v| [v[0], v[1], v[2]]).collect();
                let q: Vec<Quat> = p
                    .quaternions
                    .iter()
                    .map(|q| Quat::try_new(*q).unwrap())
                    .collect();
                pm.push((x, y, psi), &pos, &q);
            }
        }
        Err(e) => pm.failed = Some(e.to_string()),
    }

    Ok(OrientationReport {
        seed,
        n_tests: tests.len(),
        train_ms,
        max_unit_error,
        methods: vec![fw, tp, pm],
        fusion_gap_deg,
    })
}

/// The committee's fusion of the end orientation, in the tangent space (as predicted) and on
/// S³ ([`manifold_fusion`] with the same weights), per view: the angle between the two, degrees.
fn fusion_gaps(lib: &Library, p: &mpfuse::framework::Prediction) -> Result<Vec<f64>, String> {
    let codec = lib.orientation().ok_or("no orientation codec")?;
    let tc = lib.codec();
    let (k, dim, block) = (tc.n_components, tc.dim, tc.block_len());
    let plen = lib.theta_len();
    let n_views = codec.n_dims() / 3;
    let refs: Vec<[f64; 4]> = std::iter::once(codec.reference)
        .chain(codec.task_reference)
        .collect();
    let mut out = Vec::new();
    for (v, r) in refs.iter().enumerate().take(n_views) {
        let reference = Quat::try_new(*r).map_err(|e| e.to_string())?;
        // The last component's mean: entries `1 + t, positions…, ω…` of its block.
        let at = (k - 1) * block + 1 + dim - codec.n_dims() + 3 * v;
        let omega = |theta: &[f64]| Vector3::new(theta[at], theta[at + 1], theta[at + 2]);
        let fused = exp_at(&reference, &omega(&p.theta));
        let mut qs = Vec::new();
        let mut ws = Vec::new();
        let mut wsum = Vector3::zeros();
        for (e, ex) in p.experts.iter().enumerate() {
            let w = Vector3::from_fn(|j, _| p.fusion.weights[e * plen + at + j]);
            qs.push(exp_at(&reference, &omega(&ex.theta)));
            ws.push(w);
            wsum += w;
        }
        // The base (the prior: the trend at Q*), recovered from the fused mean.
        let wb = Vector3::from_fn(|j, _| p.fusion.base_weight[at + j]);
        if wb.abs().max() > 1e-12 {
            let mut m = omega(&p.theta);
            for (ex, w) in p.experts.iter().zip(&ws) {
                m -= w.component_mul(&omega(&ex.theta));
            }
            qs.push(exp_at(&reference, &m.component_div(&wb)));
            ws.push(wb);
        }
        let on_manifold = manifold_fusion(&qs, &ws, fused)?;
        out.push(fused.angle_to(&on_manifold).to_degrees());
    }
    Ok(out)
}

fn exp_at(r: &Quat, u: &Vector3<f64>) -> Quat {
    mpfuse::gmm::manifold::exp_map(r, u)
}

/// The fixed point `m = exp_m(Σ_i W_i log_m(q_i))` of per-axis weights `W_i` (summing to one per
/// axis, possibly negative, as BCM's), from `start`: the committee's fusion carried out on S³.
///
/// # Errors
/// When it does not converge in 100 iterations.
pub fn manifold_fusion(qs: &[Quat], ws: &[Vector3<f64>], start: Quat) -> Result<Quat, String> {
    let mut m = start;
    for _ in 0..100 {
        let mut step = Vector3::zeros();
        for (q, w) in qs.iter().zip(ws) {
            step += w.component_mul(&mpfuse::gmm::manifold::log_map(&m, q));
        }
        m = exp_at(&m, &step);
        if step.norm() < 1e-14 {
            return Ok(m);
        }
    }
    Err("the fusion on S³ did not converge".into())
}
