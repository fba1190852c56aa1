//! A task-frame offset that blends linearly over the movement
//! ([`LibraryParams::task_blend`](crate::LibraryParams::task_blend)).
//!
//! One frame per component (the least-variance rule of [`FrameAssignment`](crate::FrameAssignment))
//! switches a component fully into the task frame or leaves it in the base frame. Human
//! demonstrations that start where the task says and end at a fixed goal (LASA) need the
//! task's offset to fade over the movement instead: the demonstration `x(t)` is written as
//! `x(t) − b(s) o`, `o` the task frame's origin and `b(s) = b₀ + (b₁ − b₀) s` linear in the
//! normalised time `s`, before any mixture is fitted, and a prediction adds `b(s) o*` back.
//! `b₀` and `b₁` are fitted once per library: the least-squares coefficient of the
//! demonstrations' start (end) points on their origins, clamped into `[0, 1]` (0: the point
//! does not move with the task; 1: it moves with it). A translation only: with a rotating task
//! frame, what is left at the end is the frame's rotation of a fixed local offset, `R(ψ) v`,
//! which is linear in the task's `(cos ψ, sin ψ)` and so what the library trend of Θ in the task
//! carries (and the per-component frames still rotate a component where its spread says so).
//!
//! Not here: blends that are not linear in time, or per output dimension.

use serde::{Deserialize, Serialize};

use crate::data::{Dataset, Demonstration};
use crate::error::{FrameworkError, Result};
use crate::frames::TaskFrameMap;
use crate::predict::Trajectory;

/// The blend of a library, frozen at the first training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskBlend {
    /// Weight `b₀` of the task origin at the start.
    pub start: f64,
    /// Weight `b₁` of the task origin at the end.
    pub end: f64,
    /// The time range mapped to `s ∈ [0, 1]` (the library's).
    pub time_range: (f64, f64),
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
        let coefficient = |point: &dyn Fn(&BlendPoints) -> &[f64]| -> Option<f64> {
            let m = points.len() as f64;
            let mean = |v: &dyn Fn(&BlendPoints) -> &[f64], j: usize| {
                points.iter().map(|p| v(p)[j]).sum::<f64>() / m
            };
            let (mut num, mut den) = (0.0, 0.0);
            for j in 0..n_out {
                let (mo, mp) = (mean(&|p| &p.origin, j), mean(point, j));
                for p in points {
                    num += (p.origin[j] - mo) * (point(p)[j] - mp);
                    den += (p.origin[j] - mo).powi(2);
                }
            }
            (den > 0.0 && den.is_finite()).then(|| (num / den).clamp(0.0, 1.0))
        };
        let (Some(start), Some(end)) = (coefficient(&|p| &p.start), coefficient(&|p| &p.end))
        else {
            return None;
        };
        (start > 0.0 || end > 0.0).then_some(Self {
            start,
            end,
            time_range,
        })
    }

    /// Checks the weights and the time range.
    ///
    /// # Errors
    /// [`FrameworkError::Inconsistent`].
    pub fn check(&self) -> Result<()> {
        let (t0, t1) = self.time_range;
        let unit = |b: f64| (0.0..=1.0).contains(&b);
        if !(unit(self.start) && unit(self.end) && t0.is_finite() && t1.is_finite() && t1 > t0) {
            return Err(FrameworkError::Inconsistent {
                reason: format!("task blend {} → {} over [{t0}, {t1}]", self.start, self.end),
            });
        }
        Ok(())
    }

    /// `b(t)`, the normalised time clamped into `[0, 1]`.
    pub fn weight(&self, t: f64) -> f64 {
        let (t0, t1) = self.time_range;
        let s = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        self.start + (self.end - self.start) * s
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

/// What [`TaskBlend::fit`] needs of one demonstration: its task origin and its first and last
/// points (by time).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlendPoints {
    /// The task frame's origin.
    pub origin: Vec<f64>,
    /// The output at the earliest sample.
    pub start: Vec<f64>,
    /// The output at the latest sample.
    pub end: Vec<f64>,
}

impl BlendPoints {
    /// The points of `demo` under the task-frame map `map`.
    ///
    /// # Errors
    /// As [`TaskFrameMap::frame`].
    pub fn of(demo: &Demonstration, map: &TaskFrameMap, n_out: usize) -> Result<Self> {
        let t = demo.samples.column(0);
        let (first, last) = (t.imin(), t.imax());
        let row = |r: usize| (0..n_out).map(|j| demo.samples[(r, j + 1)]).collect();
        Ok(Self {
            origin: map.frame(&demo.task, n_out)?.origin,
            start: row(first),
            end: row(last),
        })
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
