//! A task-frame offset that blends over the movement
//! ([`LibraryParams::task_blend`](crate::LibraryParams::task_blend)).
//!
//! One frame per component (the least-variance rule of [`FrameAssignment`](crate::FrameAssignment))
//! switches a component fully into the task frame or leaves it in the base frame. Human
//! demonstrations that start where the task says and end at a fixed goal (LASA) need the
//! task's offset to fade over the movement instead, and a reach to a part moves with the part
//! only as it gets there: the demonstration `x(t)` is written as `x(t) − b(s) o`, `o` the task
//! frame's origin and `s` the normalised time, before any mixture is fitted, and a prediction
//! adds `b(s) o*` back.
//!
//! `b` is fitted once per library. Its ends `b₀`, `b₁` are the least-squares coefficients of the
//! demonstrations' start (end) points on their origins, clamped into `[0, 1]` (0: the point does
//! not move with the task; 1: it moves with it). Between them, `b(s)` is the linear fade
//! `b₀ + (b₁ − b₀) s` plus a shape: the same least-squares coefficient at each of [`PHASE_BINS`]
//! phases (the demonstrations' outputs interpolated there), smoothed by its least-squares fit on
//! `sin(kπs)`, `k = 1..`[`SHAPE_TERMS`] (zero at both ends, so `b₀` and `b₁` stay exact), and
//! scaled by a weight `w ∈ {0, ¼, ½, ¾, 1}` chosen by leave-one-demonstration-out: how well
//! each held-out demonstration's offset from the others' mean is explained by `b(s)` times its
//! origin's, with the one-standard-error rule (on the per-demonstration differences) towards
//! `w = 0`, the simpler model. With a handful of noisy demonstrations (LASA's folds of six) leave-one-out often
//! keeps the linear fade (`w = 0`, bit for bit the blend of before); with dozens it takes the
//! shape (a reach that follows the task frame's origin well before the end: rivets, nutplates).
//! `b(s)` is clamped into `[0, 1]`.
//!
//! A translation only: with a rotating task frame, what is left at the end is the frame's
//! rotation of a fixed local offset, `R(ψ) v`, which is linear in the task's `(cos ψ, sin ψ)` and
//! so what the library trend of Θ in the task carries (and the per-component frames still
//! rotate a component where its spread says so).
//!
//! Not here: blends per output dimension (measured: worse than one pooled over the dimensions,
//! docs/results.md, issue 20, fifth round), or a shape without the ends' weights (a movement that
//! follows the task in the middle and returns to a fixed start and goal gets no blend).

use serde::{Deserialize, Serialize};

use crate::data::{Dataset, Demonstration};
use crate::error::{FrameworkError, Result};
use crate::frames::TaskFrameMap;
use crate::predict::Trajectory;

/// Phases at which [`BlendPoints::phases`] samples a demonstration (both ends included).
pub const PHASE_BINS: usize = 51;

/// Sine terms of the blend's shape ([`TaskBlend::shape`]): features down to 1/16 of the
/// movement.
pub const SHAPE_TERMS: usize = 8;

/// The shape weights leave-one-out chooses from.
const SHAPE_WEIGHTS: [f64; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];

/// The blend of a library, frozen at the first training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskBlend {
    /// Weight `b₀` of the task origin at the start.
    pub start: f64,
    /// Weight `b₁` of the task origin at the end.
    pub end: f64,
    /// The time range mapped to `s ∈ [0, 1]` (the library's).
    pub time_range: (f64, f64),
    /// Coefficients `c_k` of `sin(kπs)`, `k = 1..`, added to the linear fade (already scaled by
    /// the leave-one-out weight); empty: the linear fade alone.
    pub shape: Vec<f64>,
}

impl TaskBlend {
    /// Fits `b₀`, `b₁` over all demonstrations of `datasets` (the library's time axis), or
    /// `None` if the task origins do not vary or both weights are 0.
    ///
    /// # Errors
    /// As [`TaskFrameMap::frame`].
    pub fn fit(
        datasets: &[Dataset],
        map: &TaskFrameMap,
        n_out: usize,
        time_range: (f64, f64),
    ) -> Result<Option<Self>> {
        let mut points = Vec::new();
        for demo in datasets.iter().flat_map(|d| &d.demos) {
            points.push(BlendPoints::of(demo, map, n_out)?);
        }
        Ok(Self::fit_points(&points, n_out, time_range))
    }

    /// [`TaskBlend::fit`] from every demonstration's [`BlendPoints`], in library order (what a
    /// distributed training gathers instead of the demonstrations).
    pub fn fit_points(
        points: &[BlendPoints],
        n_out: usize,
        time_range: (f64, f64),
    ) -> Option<Self> {
        let (Some(start), Some(end)) = (
            pooled_coefficient(points, n_out, |p| &p.start),
            pooled_coefficient(points, n_out, |p| &p.end),
        ) else {
            return None;
        };
        (start > 0.0 || end > 0.0).then(|| Self {
            start,
            end,
            time_range,
            shape: fit_shape(points, n_out, start, end),
        })
    }

    /// Checks the weights and the time range.
    ///
    /// # Errors
    /// [`FrameworkError::Inconsistent`].
    pub fn check(&self) -> Result<()> {
        let (t0, t1) = self.time_range;
        let unit = |b: f64| (0.0..=1.0).contains(&b);
        if !(unit(self.start)
            && unit(self.end)
            && t0.is_finite()
            && t1.is_finite()
            && t1 > t0
            && self.shape.len() <= SHAPE_TERMS
            && self.shape.iter().all(|c| c.is_finite()))
        {
            return Err(FrameworkError::Inconsistent {
                reason: format!(
                    "task blend {} → {} over [{t0}, {t1}], shape {:?}",
                    self.start, self.end, self.shape
                ),
            });
        }
        Ok(())
    }

    /// `b(t)`, the normalised time clamped into `[0, 1]`; with a shape, clamped into `[0, 1]`.
    pub fn weight(&self, t: f64) -> f64 {
        let (t0, t1) = self.time_range;
        let s = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        let linear = self.start + (self.end - self.start) * s;
        if self.shape.is_empty() {
            return linear;
        }
        (linear + sine_sum(&self.shape, s)).clamp(0.0, 1.0)
    }

    /// `dataset` with every demonstration written as `x(t) − b(t) o`.
    ///
    /// # Errors
    /// As [`TaskFrameMap::frame`].
    pub fn remove(&self, dataset: &Dataset, map: &TaskFrameMap, n_out: usize) -> Result<Dataset> {
        let mut out = dataset.clone();
        for demo in &mut out.demos {
            let o = map.frame(&demo.task, n_out)?.origin;
            for r in 0..demo.samples.nrows() {
                let b = self.weight(demo.samples[(r, 0)]);
                for (j, oj) in o.iter().enumerate() {
                    demo.samples[(r, j + 1)] -= b * oj;
                }
            }
        }
        Ok(out)
    }

    /// Adds `b(t) o` to `traj`'s mean (times on the library's axis).
    pub fn add(&self, traj: &mut Trajectory, origin: &[f64]) {
        for (i, &t) in traj.times.iter().enumerate() {
            let b = self.weight(t);
            for (j, oj) in origin.iter().enumerate() {
                traj.mean[(i, j)] += b * oj;
            }
        }
    }
}

/// What [`TaskBlend::fit`] needs of one demonstration: its task origin, its first and last
/// points (by time) and its outputs at [`PHASE_BINS`] phases.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlendPoints {
    /// The task frame's origin.
    pub origin: Vec<f64>,
    /// The output at the earliest sample.
    pub start: Vec<f64>,
    /// The output at the latest sample.
    pub end: Vec<f64>,
    /// The output at [`PHASE_BINS`] equally spaced times from the earliest sample to the latest,
    /// linearly interpolated between samples.
    pub phases: Vec<Vec<f64>>,
}

impl BlendPoints {
    /// The points of `demo` under the task-frame map `map`.
    ///
    /// # Errors
    /// As [`TaskFrameMap::frame`].
    pub fn of(demo: &Demonstration, map: &TaskFrameMap, n_out: usize) -> Result<Self> {
        let t = demo.samples.column(0);
        let (first, last) = (t.imin(), t.imax());
        let row = |r: usize| -> Vec<f64> { (0..n_out).map(|j| demo.samples[(r, j + 1)]).collect() };
        let mut order: Vec<usize> = (0..t.len()).collect();
        order.sort_by(|&a, &b| t[a].total_cmp(&t[b]));
        let (t0, t1) = (t[first], t[last]);
        let phases = (0..PHASE_BINS)
            .map(|b| {
                let at = t0 + (t1 - t0) * b as f64 / (PHASE_BINS - 1) as f64;
                // The last sample at or before `at`, and the next one.
                let k = order.partition_point(|&r| t[r] <= at);
                match (k.checked_sub(1).map(|i| order[i]), order.get(k)) {
                    (Some(a), Some(&b)) if t[b] > t[a] => {
                        let f = (at - t[a]) / (t[b] - t[a]);
                        row(a)
                            .iter()
                            .zip(row(b))
                            .map(|(xa, xb)| xa + f * (xb - xa))
                            .collect()
                    }
                    (Some(a), _) => row(a),
                    (None, _) => row(first),
                }
            })
            .collect();
        Ok(Self {
            origin: map.frame(&demo.task, n_out)?.origin,
            start: row(first),
            end: row(last),
            phases,
        })
    }
}

/// `Σ_k c_k sin(kπs)`, `k` from 1, by the recurrence `sin((k+1)x) = 2 cos x sin(kx) −
/// sin((k−1)x)` (one sine and one cosine per call; the terms are few, so its rounding stays at
/// a few ulps).
fn sine_sum(c: &[f64], s: f64) -> f64 {
    let x = std::f64::consts::PI * s;
    let (sin_x, cos_x) = x.sin_cos();
    let (mut previous, mut current) = (0.0, sin_x);
    let mut sum = 0.0;
    for &ck in c {
        sum += ck * current;
        let next = 2.0 * cos_x * current - previous;
        previous = current;
        current = next;
    }
    sum
}

/// The least-squares coefficient of `point` on the origins, pooled over the output dimensions
/// and clamped into `[0, 1]`; `None` if the origins do not vary.
fn pooled_coefficient(
    points: &[BlendPoints],
    n_out: usize,
    point: impl Fn(&BlendPoints) -> &[f64],
) -> Option<f64> {
    let m = points.len() as f64;
    let (mut num, mut den) = (0.0, 0.0);
    for j in 0..n_out {
        let mo = points.iter().map(|p| p.origin[j]).sum::<f64>() / m;
        let mp = points.iter().map(|p| point(p)[j]).sum::<f64>() / m;
        for p in points {
            num += (p.origin[j] - mo) * (point(p)[j] - mp);
            den += (p.origin[j] - mo).powi(2);
        }
    }
    (den > 0.0 && den.is_finite()).then(|| (num / den).clamp(0.0, 1.0))
}

/// The blend's shape ([`TaskBlend::shape`]): the per-phase coefficients minus the linear fade,
/// fitted on the sine terms, scaled by the leave-one-out weight. Empty when the weight is 0,
/// with fewer than three demonstrations, or when a demonstration has no phases (points from
/// elsewhere).
fn fit_shape(points: &[BlendPoints], n_out: usize, start: f64, end: f64) -> Vec<f64> {
    let m = points.len();
    if m < 3
        || points
            .iter()
            .any(|p| p.phases.len() != PHASE_BINS || p.phases.iter().any(|x| x.len() < n_out))
    {
        return Vec::new();
    }
    let phase = |b: usize| b as f64 / (PHASE_BINS - 1) as f64;
    let linear = |b: usize| start + (end - start) * phase(b);
    // Per interior phase: the outputs and origins centred on their library means (so that the
    // leave-one-out sums below do not cancel), the pooled coefficient, and each demonstration's
    // leave-one-out error for every candidate weight.
    let mut raw = vec![f64::NAN; PHASE_BINS];
    // Per candidate weight, per demonstration: its leave-one-out squared error over the phases.
    let mut loo = vec![vec![0.0; m]; SHAPE_WEIGHTS.len()];
    let mo: Vec<f64> = (0..n_out)
        .map(|j| points.iter().map(|p| p.origin[j]).sum::<f64>() / m as f64)
        .collect();
    for (b, raw_b) in raw.iter_mut().enumerate().take(PHASE_BINS - 1).skip(1) {
        let mx: Vec<f64> = (0..n_out)
            .map(|j| points.iter().map(|p| p.phases[b][j]).sum::<f64>() / m as f64)
            .collect();
        // Sums over demonstrations per dimension: Σo, Σx, Σox, Σo² (centred).
        let mut sums = vec![[0.0; 4]; n_out];
        for p in points {
            for (j, s) in sums.iter_mut().enumerate() {
                let (o, x) = (p.origin[j] - mo[j], p.phases[b][j] - mx[j]);
                s[0] += o;
                s[1] += x;
                s[2] += o * x;
                s[3] += o * o;
            }
        }
        // The origins' spread (Σ Σo²), for the degeneracy test.
        let spread: f64 = sums.iter().map(|s| s[3]).sum();
        let coefficient = |skip: Option<&BlendPoints>| -> Option<f64> {
            let n = m as f64 - f64::from(u8::from(skip.is_some()));
            let (mut num, mut den) = (0.0, 0.0);
            for (j, s) in sums.iter().enumerate() {
                let (mut so, mut sx, mut sox, mut soo) = (s[0], s[1], s[2], s[3]);
                if let Some(p) = skip {
                    let (o, x) = (p.origin[j] - mo[j], p.phases[b][j] - mx[j]);
                    so -= o;
                    sx -= x;
                    sox -= o * x;
                    soo -= o * o;
                }
                num += sox - so * sx / n;
                den += soo - so * so / n;
            }
            (den > 1e-12 * spread && den > 0.0 && den.is_finite())
                .then(|| (num / den).clamp(0.0, 1.0))
        };
        let Some(all) = coefficient(None) else {
            continue;
        };
        *raw_b = all;
        for (i, p) in points.iter().enumerate() {
            let Some(held) = coefficient(Some(p)) else {
                continue;
            };
            // The held-out demonstration's offset from the others' mean, explained by b(s) times
            // its origin's offset from theirs.
            let n = (m - 1) as f64;
            for (w, err) in SHAPE_WEIGHTS.iter().zip(loo.iter_mut()) {
                let bw = w * held + (1.0 - w) * linear(b);
                for (j, s) in sums.iter().enumerate() {
                    let (o, x) = (p.origin[j] - mo[j], p.phases[b][j] - mx[j]);
                    let (o_rest, x_rest) = ((s[0] - o) / n, (s[1] - x) / n);
                    let e = (x - x_rest) - bw * (o - o_rest);
                    err[i] += e * e;
                }
            }
        }
    }
    // The one-standard-error rule towards the linear fade, on paired differences: the smallest
    // weight whose leave-one-out error exceeds the best one's by at most one standard error of
    // the per-demonstration differences.
    let mean = |e: &[f64]| e.iter().sum::<f64>() / m as f64;
    let means: Vec<f64> = loo.iter().map(|e| mean(e)).collect();
    let best = (0..SHAPE_WEIGHTS.len())
        .min_by(|&a, &b| means[a].total_cmp(&means[b]))
        .unwrap_or(0);
    let within = |k: usize| {
        let d: Vec<f64> = loo[k].iter().zip(&loo[best]).map(|(a, b)| a - b).collect();
        let mu = mean(&d);
        let var = d.iter().map(|e| (e - mu).powi(2)).sum::<f64>() / (m - 1) as f64;
        mu <= (var / m as f64).sqrt()
    };
    let pick = (0..=best).find(|&k| within(k)).unwrap_or(best);
    let w = SHAPE_WEIGHTS[pick];
    if w == 0.0 {
        return Vec::new();
    }
    // Least squares of (coefficient − linear fade) on the sine terms over the interior phases.
    let mut a = nalgebra::DMatrix::<f64>::zeros(SHAPE_TERMS, SHAPE_TERMS);
    let mut r = nalgebra::DVector::<f64>::zeros(SHAPE_TERMS);
    for (b, &c) in raw.iter().enumerate() {
        if !c.is_finite() {
            continue;
        }
        let phi: Vec<f64> = (1..=SHAPE_TERMS)
            .map(|k| (k as f64 * std::f64::consts::PI * phase(b)).sin())
            .collect();
        for p in 0..SHAPE_TERMS {
            r[p] += phi[p] * (c - linear(b));
            for q in 0..SHAPE_TERMS {
                a[(p, q)] += phi[p] * phi[q];
            }
        }
    }
    match a.cholesky() {
        Some(chol) => chol.solve(&r).iter().map(|c| w * c).collect(),
        None => Vec::new(),
    }
}

/// The task origin of `q` for the blend, if there is one.
pub(crate) fn origin(
    blend: Option<&TaskBlend>,
    map: Option<&TaskFrameMap>,
    q: &[f64],
    n_out: usize,
) -> Result<Option<Vec<f64>>> {
    match (blend, map) {
        (Some(_), Some(m)) => Ok(Some(m.frame(q, n_out)?.origin)),
        (Some(_), None) => Err(FrameworkError::Inconsistent {
            reason: "a task blend without a task frame".into(),
        }),
        _ => Ok(None),
    }
}
