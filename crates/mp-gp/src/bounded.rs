//! Projected L-BFGS for box constraints, the optimiser of GPs with more than
//! [`SMALL_N`](crate::lml::SMALL_N) rows (issue 23).
//!
//! The outer structure of L-BFGS-B (Byrd, Lu, Nocedal & Zhu 1995) without its generalised
//! Cauchy point and subspace minimisation: at every iterate the coordinates sitting on a bound
//! whose gradient points out of the box are held there (the active set), the L-BFGS two-loop
//! recursion runs on the others, and the trial point `P(x + α d)` is projected back into the box,
//! so a coordinate that wants to leave it lands exactly on its bound in one step. Why not the
//! `tanh` reparametrisation the small problems use: a length scale whose optimum is the bound
//! (an irrelevant input) is then approached only asymptotically, one evaluation after another
//! (issue 23's problem B: 49 evaluations, 32 of them moving one length scale from e⁷ towards
//! e^11.5 for +0.07 in LML, against scikit-learn's 38). Each evaluation is an O(n³) Cholesky, so
//! for large problems the count is the cost.
//!
//! The line search is a projected backtracking with the Armijo condition on the projected step
//! (Bertsekas 1982), a safeguarded quadratic interpolation between trials, the first step of a
//! start `min(1, 1/‖d‖)` as in L-BFGS-B and 1 afterwards. Curvature pairs with `sᵀy ≤ ε yᵀy`
//! are skipped (L-BFGS-B's rule), which keeps the inverse Hessian approximation positive
//! definite without a Wolfe condition. Stops: the projected gradient's L2 norm below
//! `tol_grad`, or a cost decrease below `tol_cost` (argmin's rules for the unconstrained
//! problems, so both optimisers answer to the same settings). The gradient is asked for only at
//! the start and at accepted trials ([`Problem`]): for a GP a rejected trial then costs its
//! Cholesky and not the inverse the gradient needs.
//!
//! Deliberately left out: the generalised Cauchy point and the subspace minimisation of
//! L-BFGS-B (with the few hyperparameters of a GP, the active set rarely changes more than once
//! or twice), general linear constraints.

use std::collections::VecDeque;

/// Settings of [`minimise`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct Settings {
    /// Curvature pairs kept.
    pub memory: usize,
    /// Iterations at most.
    pub max_iters: u64,
    /// Stop when the projected gradient's L2 norm is below this.
    pub tol_grad: f64,
    /// Stop when an iteration lowers the cost by less than this.
    pub tol_cost: f64,
    /// Costs at or above this are rejected points (a non-SPD kernel matrix): the line search
    /// backs off from them.
    pub rejected: f64,
}

/// What [`minimise`] reached.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Outcome {
    /// Iterations taken.
    pub n_iter: u64,
    /// Whether a stopping rule was met (not the iteration limit or a failed line search).
    pub converged: bool,
}

/// Armijo's sufficient-decrease constant.
const ARMIJO: f64 = 1e-4;
/// Trials of one line search.
const MAX_TRIALS: usize = 30;

fn project(x: &[f64], lo: &[f64], hi: &[f64]) -> Vec<f64> {
    x.iter()
        .zip(lo.iter().zip(hi))
        .map(|(&v, (&l, &h))| v.clamp(l, h))
        .collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// L2 norm of the projected gradient `P(x − g) − x`.
pub(crate) fn projected_gradient_norm(x: &[f64], g: &[f64], lo: &[f64], hi: &[f64]) -> f64 {
    x.iter()
        .zip(g)
        .zip(lo.iter().zip(hi))
        .map(|((&x, &g), (&l, &h))| ((x - g).clamp(l, h) - x).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// What [`minimise`] minimises. The gradient is asked for only at the start and at the trials
/// the line search accepts, so a problem whose gradient costs more than its value (a GP: the
/// inverse after the Cholesky) can compute it on request.
pub(crate) trait Problem {
    /// The cost at `x`; the next [`Problem::gradient`] call is at this point.
    fn cost(&mut self, x: &[f64]) -> f64;
    /// The gradient at the point of the last [`Problem::cost`] call, or `None` if that point is
    /// to be treated as rejected after all (as a cost at or above [`Settings::rejected`]).
    fn gradient(&mut self) -> Option<Vec<f64>>;
}

/// A [`Problem`] from a function giving the cost and the gradient together.
#[cfg(test)]
pub(crate) struct Joint<F> {
    f: F,
    gradient: Vec<f64>,
}

#[cfg(test)]
impl<F: FnMut(&[f64]) -> (f64, Vec<f64>)> Joint<F> {
    pub(crate) fn new(f: F) -> Self {
        Self {
            f,
            gradient: Vec::new(),
        }
    }
}

#[cfg(test)]
impl<F: FnMut(&[f64]) -> (f64, Vec<f64>)> Problem for Joint<F> {
    fn cost(&mut self, x: &[f64]) -> f64 {
        let (c, g) = (self.f)(x);
        self.gradient = g;
        c
    }

    fn gradient(&mut self) -> Option<Vec<f64>> {
        Some(self.gradient.clone())
    }
}

/// Minimises `f` (cost and gradient) over the box `[lo, hi]` from `x0` (projected into it first).
/// The caller keeps the best point it was asked to evaluate; the outcome reports how it stopped.
pub(crate) fn minimise(
    f: &mut impl Problem,
    x0: &[f64],
    lo: &[f64],
    hi: &[f64],
    s: &Settings,
) -> Outcome {
    let n = x0.len();
    let mut x = project(x0, lo, hi);
    let mut fx = f.cost(&x);
    let mut outcome = Outcome {
        n_iter: 0,
        converged: false,
    };
    let start = (fx.is_finite() && fx < s.rejected)
        .then(|| f.gradient())
        .flatten();
    let Some(mut g) = start else {
        return outcome;
    };
    // Newest pair last: (s, y, 1 / sᵀy).
    let mut pairs: VecDeque<(Vec<f64>, Vec<f64>, f64)> = VecDeque::with_capacity(s.memory);
    while outcome.n_iter < s.max_iters {
        if projected_gradient_norm(&x, &g, lo, hi) < s.tol_grad {
            outcome.converged = true;
            break;
        }
        // Held at a bound: the gradient pushes the coordinate out of the box.
        let free: Vec<bool> = (0..n)
            .map(|i| !((x[i] <= lo[i] && g[i] > 0.0) || (x[i] >= hi[i] && g[i] < 0.0)))
            .collect();
        let mask = |v: &[f64]| -> Vec<f64> {
            v.iter()
                .zip(&free)
                .map(|(&v, &f)| if f { v } else { 0.0 })
                .collect()
        };
        // Two-loop recursion on the free coordinates.
        let mut q = mask(&g);
        let mut alphas = Vec::with_capacity(pairs.len());
        for (sv, yv, rho) in pairs.iter().rev() {
            let a = rho * dot(&mask(sv), &q);
            let ym = mask(yv);
            q.iter_mut().zip(&ym).for_each(|(q, y)| *q -= a * y);
            alphas.push(a);
        }
        if let Some((sv, yv, _)) = pairs.back() {
            let (sm, ym) = (mask(sv), mask(yv));
            let yy = dot(&ym, &ym);
            let gamma = if yy > 0.0 { dot(&sm, &ym) / yy } else { 1.0 };
            if gamma.is_finite() && gamma > 0.0 {
                q.iter_mut().for_each(|v| *v *= gamma);
            }
        }
        for ((sv, yv, rho), a) in pairs.iter().zip(alphas.iter().rev()) {
            let b = rho * dot(&mask(yv), &q);
            let sm = mask(sv);
            q.iter_mut().zip(&sm).for_each(|(q, s)| *q += (a - b) * s);
        }
        let mut d: Vec<f64> = q.iter().map(|v| -v).collect();
        let mut slope = dot(&g, &d);
        if !(slope < 0.0 && slope.is_finite()) {
            // Not a descent direction on the free coordinates: forget the curvature.
            pairs.clear();
            d = mask(&g).iter().map(|v| -v).collect();
            slope = dot(&g, &d);
            if slope.is_nan() || slope >= 0.0 {
                // Every coordinate is held: a KKT point within rounding.
                outcome.converged = true;
                break;
            }
        }
        let norm = dot(&d, &d).sqrt();
        let mut step = if pairs.is_empty() && norm > 1.0 {
            1.0 / norm
        } else {
            1.0
        };
        let mut accepted = None;
        for _ in 0..MAX_TRIALS {
            let xt: Vec<f64> = project(
                &x.iter()
                    .zip(&d)
                    .map(|(x, d)| x + step * d)
                    .collect::<Vec<_>>(),
                lo,
                hi,
            );
            let moved: Vec<f64> = xt.iter().zip(&x).map(|(a, b)| a - b).collect();
            if moved.iter().all(|&m| m == 0.0) {
                break;
            }
            let mut ft = f.cost(&xt);
            let decrease = dot(&g, &moved);
            if ft.is_finite() && ft < s.rejected && ft <= fx + ARMIJO * decrease {
                match f.gradient() {
                    Some(gt) => {
                        accepted = Some((xt, ft, gt, moved));
                        break;
                    }
                    None => ft = s.rejected,
                }
            }
            // Safeguarded quadratic interpolation along the unprojected line.
            let next = if ft.is_finite() && ft < s.rejected {
                let curv = ft - fx - slope * step;
                if curv > 0.0 {
                    -slope * step * step / (2.0 * curv)
                } else {
                    0.5 * step
                }
            } else {
                0.1 * step
            };
            step = next.clamp(0.1 * step, 0.5 * step);
        }
        outcome.n_iter += 1;
        let Some((xt, ft, gt, sv)) = accepted else {
            // No decrease along the direction: with curvature, try again as steepest descent.
            if pairs.is_empty() {
                break;
            }
            pairs.clear();
            continue;
        };
        let yv: Vec<f64> = gt.iter().zip(&g).map(|(a, b)| a - b).collect();
        let sy = dot(&sv, &yv);
        if sy > f64::EPSILON * dot(&yv, &yv) {
            if pairs.len() == s.memory {
                pairs.pop_front();
            }
            pairs.push_back((sv, yv, 1.0 / sy));
        }
        let drop = fx - ft;
        x = xt;
        fx = ft;
        g = gt;
        if drop.abs() < s.tol_cost {
            outcome.converged = true;
            break;
        }
    }
    outcome
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> Settings {
        Settings {
            memory: 10,
            max_iters: 200,
            tol_grad: 1e-10,
            tol_cost: 0.0,
            rejected: 1e100,
        }
    }

    /// A convex quadratic whose unconstrained minimum lies outside the box in two coordinates:
    /// the solution is the projection for a diagonal Hessian, reached with those two exactly on
    /// their bounds.
    #[test]
    fn a_quadratic_with_its_minimum_outside_the_box_ends_on_the_bounds() {
        let centre = [3.0, -2.0, 0.25, 0.5];
        let scale = [1.0, 10.0, 0.5, 2.0];
        let mut evals = 0;
        let mut f = |x: &[f64]| {
            evals += 1;
            let c = x
                .iter()
                .zip(centre.iter().zip(&scale))
                .map(|(x, (c, s))| 0.5 * s * (x - c).powi(2))
                .sum();
            let g = x
                .iter()
                .zip(centre.iter().zip(&scale))
                .map(|(x, (c, s))| s * (x - c))
                .collect();
            (c, g)
        };
        let (lo, hi) = ([-1.0; 4], [1.0; 4]);
        let mut best = vec![0.0; 4];
        let mut g = |x: &[f64]| {
            best = x.to_vec();
            f(x)
        };
        let out = minimise(&mut Joint::new(&mut g), &[0.0; 4], &lo, &hi, &settings());
        assert!(out.converged, "{out:?}");
        let want = [1.0, -1.0, 0.25, 0.5];
        for (b, w) in best.iter().zip(&want) {
            assert!((b - w).abs() < 1e-9, "{best:?} vs {want:?}");
        }
        // The bound coordinates sit exactly on their bounds, not near them.
        assert_eq!((best[0], best[1]), (1.0, -1.0));
        assert!(evals < 30, "{evals} evaluations");
    }

    /// Rosenbrock's valley with the unconstrained minimum (1, 1) inside the box: the projected
    /// method is then plain L-BFGS and finds it.
    #[test]
    fn rosenbrock_inside_the_box_is_solved() {
        let mut last = vec![];
        let mut f = |x: &[f64]| {
            last = x.to_vec();
            let (a, b) = (x[0], x[1]);
            let c = (1.0 - a).powi(2) + 100.0 * (b - a * a).powi(2);
            let g = vec![
                -2.0 * (1.0 - a) - 400.0 * a * (b - a * a),
                200.0 * (b - a * a),
            ];
            (c, g)
        };
        let out = minimise(
            &mut Joint::new(&mut f),
            &[-1.2, 1.0],
            &[-5.0, -5.0],
            &[5.0, 5.0],
            &settings(),
        );
        assert!(out.converged, "{out:?}");
        assert!(
            (last[0] - 1.0).abs() < 1e-6 && (last[1] - 1.0).abs() < 1e-6,
            "{last:?}"
        );
    }

    /// Rosenbrock's cost and gradient, and the points `minimise` evaluated it at.
    struct Counted {
        costs: Vec<Vec<f64>>,
        gradients: usize,
    }

    impl Problem for Counted {
        fn cost(&mut self, x: &[f64]) -> f64 {
            self.costs.push(x.to_vec());
            (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2)
        }

        fn gradient(&mut self) -> Option<Vec<f64>> {
            self.gradients += 1;
            let x = self.costs.last().expect("a cost first");
            let (a, b) = (x[0], x[1]);
            Some(vec![
                -2.0 * (1.0 - a) - 400.0 * a * (b - a * a),
                200.0 * (b - a * a),
            ])
        }
    }

    /// The gradient is asked for only at the start and at accepted trials (one per iteration
    /// when every line search succeeds); the trials the line search rejects cost only their
    /// value, and the path is the one of a problem that computes both every time.
    #[test]
    fn the_gradient_is_asked_for_only_where_a_trial_is_accepted() {
        let (lo, hi) = ([-5.0, -5.0], [5.0, 5.0]);
        let mut lazy = Counted {
            costs: Vec::new(),
            gradients: 0,
        };
        let out = minimise(&mut lazy, &[-1.2, 1.0], &lo, &hi, &settings());
        assert!(out.converged, "{out:?}");
        assert_eq!(lazy.gradients as u64, out.n_iter + 1);
        assert!(lazy.costs.len() > lazy.gradients, "no trial was rejected");
        let mut joint_points = Vec::new();
        let mut joint = Joint::new(|x: &[f64]| {
            joint_points.push(x.to_vec());
            let mut c = Counted {
                costs: vec![x.to_vec()],
                gradients: 0,
            };
            (c.cost(x), c.gradient().expect("a gradient"))
        });
        let joint_out = minimise(&mut joint, &[-1.2, 1.0], &lo, &hi, &settings());
        assert_eq!(out, joint_out);
        assert_eq!(lazy.costs, joint_points);
    }

    /// Rejected points (the cost a non-SPD kernel matrix returns) make the line search back
    /// off instead of stopping; a rejected start stops at once, unconverged.
    #[test]
    fn rejected_points_are_backed_off_from() {
        let rejected = 1e100;
        let mut f = |x: &[f64]| {
            if x[0] > 0.5 {
                (rejected, vec![0.0])
            } else {
                ((x[0] - 0.4).powi(2), vec![2.0 * (x[0] - 0.4)])
            }
        };
        let s = settings();
        let out = minimise(&mut Joint::new(&mut f), &[-3.0], &[-10.0], &[10.0], &s);
        assert!(out.converged, "{out:?}");
        let out = minimise(&mut Joint::new(&mut f), &[1.0], &[-10.0], &[10.0], &s);
        assert_eq!(
            out,
            Outcome {
                n_iter: 0,
                converged: false
            }
        );
    }
}
