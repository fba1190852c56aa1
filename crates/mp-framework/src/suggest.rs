//! Where one more demonstration would help most: [`Library::suggest`].

use chacha20::ChaCha8Rng;
use mp_bcm::{Bcm, BcmParams, FusionRule, Prior};
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{COMMUNICATION_EXPERT, FrameworkError, Result};
use crate::frames::Orientation;
use crate::library::Library;
use crate::predict::NearestDataset;

/// An axis-aligned box of task vectors, in the task's own units (`lo[i] <= hi[i]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskBox {
    /// Lower corner.
    pub lo: Vec<f64>,
    /// Upper corner.
    pub hi: Vec<f64>,
}

/// Options of [`Library::suggest`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuggestOptions {
    /// Search box (default `None`: the bounding box of the training task vectors).
    pub within: Option<TaskBox>,
    /// Number of suggestions returned (default 5, ≥ 1).
    pub n: usize,
    /// Seeded uniform candidates scored (default 512, ≥ 1).
    pub n_candidates: usize,
    /// Pattern-search steps refining each of the best `4 n` candidates (default 12).
    pub refine_steps: usize,
    /// Seed of the candidates (default 0).
    pub seed: u64,
    /// Fusion rule whose uncertainty is scored (default BCM; GRBCM needs a communication expert).
    pub rule: FusionRule,
}

impl Default for SuggestOptions {
    fn default() -> Self {
        Self {
            within: None,
            n: 5,
            n_candidates: 512,
            refine_steps: 12,
            seed: 0,
            rule: FusionRule::Bcm,
        }
    }
}

impl SuggestOptions {
    /// Default options returning `n` suggestions.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            ..Self::default()
        }
    }
}

/// One suggested task vector, ranked by [`Suggestion::score`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Suggestion {
    /// The task vector (the user's units; a declared cos/sin pair is on the unit circle).
    pub task: Vec<f64>,
    /// The committee's uncertainty there: mean over the informative Θ entries of the fused
    /// variance over the prior variance at that task vector, `σ_*² / σ_**²`, where `σ_**²` is
    /// the GP prior's predictive variance there, the linear basis' term included (the prior
    /// the committee fuses with). In `[0, 1]`: ≈ 0 at well covered task vectors, 1 where the
    /// committee knows no more than the prior (the experts share their prior, so BCM's fused
    /// variance does not exceed it).
    pub score: f64,
    /// The best expert's [`local_reduction`](crate::ExpertPrediction::local_reduction) there.
    pub best_local_reduction: f64,
    /// The nearest dataset (its nearest demonstration).
    pub nearest: Option<NearestDataset>,
}

/// The search space: per task dimension an interval, with a cos/sin pair searched by its angle.
struct Space {
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// `(cos index, sin index, allowed angles)`: the angles on a 0.1° grid whose (cos, sin)
    /// lies in the box.
    yaw: Option<(usize, usize, Vec<f64>)>,
}

/// Angles on the grid for the yaw search.
const ANGLE_GRID: usize = 3600;

impl Space {
    /// Coordinates `u` (the angle at the cos index for a yaw pair) → task vector.
    fn task(&self, u: &[f64]) -> Vec<f64> {
        let mut q = u.to_vec();
        if let Some((c, s, _)) = &self.yaw {
            let (sn, cs) = u[*c].sin_cos();
            q[*c] = cs;
            q[*s] = sn;
        }
        q
    }

    /// A coordinate's interval (the yaw: its allowed angles' range).
    fn range(&self, i: usize) -> (f64, f64) {
        match &self.yaw {
            Some((c, _, a)) if i == *c => (a[0], a[a.len() - 1]),
            _ => (self.lo[i], self.hi[i]),
        }
    }

    fn is_sin(&self, i: usize) -> bool {
        matches!(&self.yaw, Some((_, s, _)) if *s == i)
    }

    /// Whether `u` is inside the space.
    fn contains(&self, u: &[f64]) -> bool {
        (0..u.len()).all(|i| {
            if self.is_sin(i) {
                return true;
            }
            let (lo, hi) = self.range(i);
            let inside = u[i] >= lo && u[i] <= hi;
            match &self.yaw {
                Some((c, s, _)) if i == *c => {
                    let (sn, cs) = u[i].sin_cos();
                    inside
                        && cs >= self.lo[*c] - 1e-12
                        && cs <= self.hi[*c] + 1e-12
                        && sn >= self.lo[*s] - 1e-12
                        && sn <= self.hi[*s] + 1e-12
                }
                _ => inside,
            }
        })
    }

    fn sample(&self, rng: &mut ChaCha8Rng) -> Vec<f64> {
        (0..self.lo.len())
            .map(|i| match &self.yaw {
                Some((c, _, a)) if i == *c => a[rng.random_range(0..a.len())],
                _ if self.is_sin(i) => 0.0,
                _ => {
                    let (lo, hi) = self.range(i);
                    lo + (hi - lo) * rng.random::<f64>()
                }
            })
            .collect()
    }
}

impl Library {
    /// Task vectors where the committee is least certain — where one more demonstration would
    /// help most — ranked by [`Suggestion::score`], most uncertain first.
    ///
    /// The search space is `opts.within` or the bounding box of the training task vectors; a
    /// cos/sin yaw pair declared by [`TaskFrameMap`](crate::TaskFrameMap) is searched by its
    /// angle, so every candidate is on the unit circle (the default range: the training yaws'
    /// range, without wrap-around). `n_candidates` seeded uniform candidates
    /// ([`ChaCha8Rng`], drawn sequentially) are scored in parallel; the best `4 n` are refined
    /// by a pattern search (`refine_steps` steps of 1 % of the box, halving on no improvement,
    /// within 2.5 % of the starting point) — the best `4 n` that are at least 10 % of the box
    /// apart; the refined points are ranked and the best `n` returned (fewer only if fewer
    /// than `n` candidates are 10 % apart). Identical for any thread count.
    ///
    /// # Errors
    /// [`FrameworkError::TaskLength`] for a box of the wrong length,
    /// [`FrameworkError::InvalidParam`] for `n` or `n_candidates` of 0, a non-finite or inverted
    /// box, or a box that no unit cos/sin pair fits; GP/BCM errors.
    pub fn suggest(&self, opts: &SuggestOptions) -> Result<Vec<Suggestion>> {
        if opts.n == 0 || opts.n_candidates == 0 {
            return Err(FrameworkError::InvalidParam {
                name: "suggest.n",
                value: 0.0,
                reason: "n and n_candidates must be at least 1",
            });
        }
        let space = self.search_space(opts.within.as_ref())?;
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
        let candidates: Vec<Vec<f64>> = (0..opts.n_candidates)
            .map(|_| space.sample(&mut rng))
            .collect();
        let score = |u: &[f64]| self.uncertainty_at(&space.task(u), opts.rule);
        let scored = candidates
            .par_iter()
            .map(|u| score(u).map(|s| (u.clone(), s.0)))
            .collect::<Result<Vec<_>>>()?;
        let width: Vec<f64> = (0..space.lo.len())
            .map(|i| {
                let (lo, hi) = space.range(i);
                hi - lo
            })
            .collect();
        // Relative squared distance in the box (the sin of a yaw pair is not a coordinate).
        let dist2 = |a: &[f64], b: &[f64]| -> f64 {
            (0..width.len())
                .filter(|&c| width[c] > 0.0 && !space.is_sin(c))
                .map(|c| ((a[c] - b[c]) / width[c]).powi(2))
                .sum()
        };
        // The best candidates, at least 10 % of the box apart, are refined.
        let mut order: Vec<usize> = (0..scored.len()).collect();
        order.sort_by(|&a, &b| scored[b].1.total_cmp(&scored[a].1).then(a.cmp(&b)));
        let mut seeds: Vec<(Vec<f64>, f64)> = Vec::new();
        for i in order {
            if seeds.len() == 4 * opts.n {
                break;
            }
            if seeds
                .iter()
                .all(|(u, _)| dist2(u, &scored[i].0) >= 0.1 * 0.1)
            {
                seeds.push(scored[i].clone());
            }
        }
        let scored = seeds;
        let refined = scored
            .par_iter()
            .map(|(u0, s0)| {
                let (mut u, mut s) = (u0.clone(), *s0);
                // A trust region of 2.5 % of the box around the seed keeps the refined points of
                // seeds ≥ 10 % apart at least 5 % apart.
                let mut step = 0.01;
                for _ in 0..opts.refine_steps {
                    let mut best: Option<(Vec<f64>, f64)> = None;
                    for i in (0..u.len()).filter(|&i| width[i] > 0.0 && !space.is_sin(i)) {
                        for sign in [1.0, -1.0] {
                            let mut v = u.clone();
                            v[i] += sign * step * width[i];
                            if !space.contains(&v) || dist2(&v, u0) > 0.025 * 0.025 {
                                continue;
                            }
                            let sv = score(&v)?.0;
                            if sv > best.as_ref().map_or(s, |b| b.1) {
                                best = Some((v, sv));
                            }
                        }
                    }
                    match best {
                        Some((v, sv)) => (u, s) = (v, sv),
                        None => step *= 0.5,
                    }
                }
                Ok((u, s))
            })
            .collect::<Result<Vec<_>>>()?;
        let mut order: Vec<usize> = (0..refined.len()).collect();
        order.sort_by(|&a, &b| refined[b].1.total_cmp(&refined[a].1).then(a.cmp(&b)));
        let mut kept: Vec<usize> = Vec::new();
        for i in order {
            let close = kept
                .iter()
                .any(|&j| dist2(&refined[i].0, &refined[j].0) < 0.05 * 0.05);
            if !close {
                kept.push(i);
            }
            if kept.len() == opts.n {
                break;
            }
        }
        kept.iter()
            .map(|&i| {
                let task = space.task(&refined[i].0);
                let (score, best) = self.uncertainty_at(&task, opts.rule)?;
                let nearest = self.nearest_datasets(&task).into_iter().next();
                Ok(Suggestion {
                    task,
                    score,
                    best_local_reduction: best,
                    nearest,
                })
            })
            .collect()
    }

    /// The [`Suggestion::score`] at one task vector (BCM).
    ///
    /// # Errors
    /// As [`Library::predict`].
    pub fn suggest_score(&self, q_star: &[f64]) -> Result<f64> {
        self.check_query(q_star)?;
        Ok(self.uncertainty_at(q_star, FusionRule::Bcm)?.0)
    }

    /// The bounding box of the training task vectors (the user's units).
    pub fn task_range(&self) -> TaskBox {
        let d = self.dims.task_dim;
        let mut lo = vec![f64::INFINITY; d];
        let mut hi = vec![f64::NEG_INFINITY; d];
        for e in &self.experts {
            if let Some(g) = e.gps().first() {
                let x = g.training_inputs();
                for r in 0..x.nrows() {
                    let row: Vec<f64> = x.row(r).iter().copied().collect();
                    for (j, v) in self.task_scaler.invert(&row).into_iter().enumerate() {
                        lo[j] = lo[j].min(v);
                        hi[j] = hi[j].max(v);
                    }
                }
            }
        }
        TaskBox { lo, hi }
    }

    fn search_space(&self, within: Option<&TaskBox>) -> Result<Space> {
        let d = self.dims.task_dim;
        let yaw_pair = match self.params.task_frame.as_ref().map(|m| m.orientation) {
            Some(Orientation::CosSin { cos, sin }) => Some((cos, sin)),
            _ => None,
        };
        let b = match within {
            Some(b) => {
                for v in [&b.lo, &b.hi] {
                    if v.len() != d {
                        return Err(FrameworkError::TaskLength {
                            expected: d,
                            got: v.len(),
                        });
                    }
                }
                if let Some(i) = (0..d)
                    .find(|&i| !(b.lo[i].is_finite() && b.hi[i].is_finite() && b.lo[i] <= b.hi[i]))
                {
                    return Err(FrameworkError::InvalidParam {
                        name: "suggest.within",
                        value: b.lo[i],
                        reason: "every interval must be finite with lo <= hi",
                    });
                }
                b.clone()
            }
            None => self.task_range(),
        };
        let yaw = match yaw_pair {
            None => None,
            Some((c, s)) => {
                let grid = |a: f64| {
                    let (sn, cs) = a.sin_cos();
                    cs >= b.lo[c] - 1e-12
                        && cs <= b.hi[c] + 1e-12
                        && sn >= b.lo[s] - 1e-12
                        && sn <= b.hi[s] + 1e-12
                };
                let allowed: Vec<f64> = match within {
                    // The training yaws' range (their bounding box in cos/sin would also admit
                    // angles between other pairs).
                    None => {
                        let angles = self.training_yaws(c, s);
                        let lo = angles.iter().copied().fold(f64::INFINITY, f64::min);
                        let hi = angles.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                        (0..=ANGLE_GRID)
                            .map(|i| lo + (hi - lo) * i as f64 / ANGLE_GRID as f64)
                            .collect()
                    }
                    Some(_) => (0..ANGLE_GRID)
                        .map(|i| {
                            -std::f64::consts::PI
                                + 2.0 * std::f64::consts::PI * i as f64 / ANGLE_GRID as f64
                        })
                        .filter(|&a| grid(a))
                        .collect(),
                };
                if allowed.is_empty() {
                    return Err(FrameworkError::InvalidParam {
                        name: "suggest.within",
                        value: b.lo[c],
                        reason: "no unit (cos, sin) pair lies in the box",
                    });
                }
                Some((c, s, allowed))
            }
        };
        let (mut lo, mut hi) = (b.lo, b.hi);
        if let Some((c, s, _)) = &yaw
            && within.is_none()
        {
            // Let `contains` accept the whole training arc.
            for i in [*c, *s] {
                lo[i] = -1.0;
                hi[i] = 1.0;
            }
        }
        Ok(Space { lo, hi, yaw })
    }

    /// The yaw (`atan2(sin, cos)`) of every training task vector.
    fn training_yaws(&self, c: usize, s: usize) -> Vec<f64> {
        let mut out = Vec::new();
        for e in &self.experts {
            if let Some(g) = e.gps().first() {
                let x = g.training_inputs();
                for r in 0..x.nrows() {
                    let row: Vec<f64> = x.row(r).iter().copied().collect();
                    let q = self.task_scaler.invert(&row);
                    out.push(q[s].atan2(q[c]));
                }
            }
        }
        out
    }

    /// `(score, best local reduction)` at a task vector: the fused over the prior variance
    /// (σ_f² plus the basis term at `q_star`, as fused), mean over the informative entries, and
    /// the best expert's stationary variance reduction.
    fn uncertainty_at(&self, q_star: &[f64], rule: FusionRule) -> Result<(f64, f64)> {
        let (experts, comm, informative) = self.committee_entries(rule)?;
        let q = self.task_scaler.apply(q_star);
        let p = self.theta_len();
        let outs = experts
            .iter()
            .enumerate()
            .map(|(k, e)| self.expert_out(k, e, &q))
            .collect::<Result<Vec<_>>>()?;
        let c = comm
            .map(|e| self.expert_out(COMMUNICATION_EXPERT, e, &q))
            .transpose()?;
        let mean: Vec<f64> = outs.iter().flat_map(|o| o.mean.iter().copied()).collect();
        let var: Vec<f64> = outs.iter().flat_map(|o| o.var.iter().copied()).collect();
        let fused = Bcm::new(BcmParams::new(rule).parallel(false))?.fuse(
            &mean,
            &var,
            &Prior::zero_mean(&outs[0].prior),
            c.as_ref().map(|o| (o.mean.as_slice(), o.var.as_slice())),
        )?;
        debug_assert_eq!(fused.var.len(), p);
        let n = informative.len().max(1) as f64;
        let score = informative
            .iter()
            .map(|&e| fused.var[e] / outs[0].prior[e])
            .sum::<f64>()
            / n;
        let best = outs
            .iter()
            .chain(c.as_ref())
            .map(|o| informative.iter().map(|&e| 1.0 - o.local[e]).sum::<f64>() / n)
            .fold(0.0, f64::max);
        Ok((score, best))
    }
}
