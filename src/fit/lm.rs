//! Bounded Levenberg–Marquardt as an argmin solver, on the normal equations.

use super::problem::{NormalEquations, error};
use super::*;

/// argmin's state for least squares: parameters, and the cost and normal equations (in
/// place of the residuals).
pub(super) type LsState = IterState<Vec<f64>, (), (), (), NormalEquations, f64>;

/// Bounded Levenberg–Marquardt as an argmin solver: a damped Gauss–Newton step on JᵀJ
/// (Marquardt's diagonal scaling), trial points clamped into the bounds, the damping
/// lowered after a step that reduces the cost (by Nielsen's rule) and raised until one does.
#[derive(Debug, Clone)]
pub struct LevenbergMarquardt {
    lower: Vec<f64>,
    upper: Vec<f64>,
    lambda: f64,
    /// How much the damping grows at the next rejected step (Nielsen's ν).
    nu: f64,
    /// Relative decrease of the cost below which a step counts as no progress.
    tolerance: f64,
    converged: bool,
    /// Whether the step last taken stopped half-way to a bound it would have crossed.
    halfway: bool,
}

impl LevenbergMarquardt {
    /// For a step from `x` to `full` that leaves the bounds: the fraction of it that goes
    /// half-way to the first bound it crosses (of those `x` is not on); none if it leaves
    /// them nowhere, or only where `x` is on a bound already.
    fn inside(&self, x: &[f64], full: &[f64]) -> Option<f64> {
        let mut alpha: Option<f64> = None;
        for ((&a, &t), (&lo, &hi)) in x.iter().zip(full).zip(self.lower.iter().zip(&self.upper)) {
            let room = if t < lo && a > lo {
                (a - lo) / (a - t)
            } else if t > hi && a < hi {
                (hi - a) / (t - a)
            } else {
                continue;
            };
            alpha = Some(alpha.map_or(room, |r: f64| r.min(room)));
        }
        alpha.map(|r| 0.5 * r).filter(|r| *r > 0.0 && *r < 1.0)
    }

    /// The solver for the free parameters' bounds, with Marquardt's initial damping 10⁻³.
    pub fn new(lower: Vec<f64>, upper: Vec<f64>) -> LevenbergMarquardt {
        LevenbergMarquardt {
            lower,
            upper,
            lambda: 1e-3,
            nu: 2.0,
            tolerance: 1e-12,
            converged: false,
            halfway: false,
        }
    }
}

impl<O> Solver<O, LsState> for LevenbergMarquardt
where
    O: argmin::core::Operator<Param = Vec<f64>, Output = NormalEquations>
        + argmin::core::Jacobian<Param = Vec<f64>, Jacobian = NormalEquations>,
{
    fn name(&self) -> &str {
        "Levenberg-Marquardt (bounded)"
    }

    fn init(
        &mut self,
        problem: &mut argmin::core::Problem<O>,
        mut state: LsState,
    ) -> Result<(LsState, Option<KV>), argmin::core::Error> {
        let x = state
            .take_param()
            .ok_or_else(|| error("Levenberg-Marquardt needs a starting point"))?;
        let x = clamp(&x, &self.lower, &self.upper);
        let ne = problem.apply(&x)?;
        let cost = ne.cost;
        Ok((state.param(x).residuals(ne).cost(cost), None))
    }

    fn next_iter(
        &mut self,
        problem: &mut argmin::core::Problem<O>,
        mut state: LsState,
    ) -> Result<(LsState, Option<KV>), argmin::core::Error> {
        let x = state.take_param().ok_or_else(|| error("no parameters"))?;
        let mut ne = state
            .take_residuals()
            .ok_or_else(|| error("no residuals"))?;
        if !ne.has_jacobian() {
            ne = problem.jacobian(&x)?;
        }
        let cost = ne.cost;
        let (jtj, g) = (&ne.jtj, &ne.jtr);
        // The parameters on a bound that the gradient pushes beyond it stay there: the step
        // is that of the others (else the clamp spoils every step and the fit crawls).
        let held: Vec<bool> = (0..x.len())
            .map(|d| (x[d] <= self.lower[d] && g[d] > 0.0) || (x[d] >= self.upper[d] && g[d] < 0.0))
            .collect();
        for attempt in 0..16 {
            let mut m = jtj.clone();
            let mut g = g.clone();
            for d in 0..x.len() {
                m[(d, d)] += self.lambda * jtj[(d, d)].max(1e-12);
            }
            for d in (0..x.len()).filter(|&d| held[d]) {
                m.row_mut(d).fill(0.0);
                m.column_mut(d).fill(0.0);
                m[(d, d)] = 1.0;
                g[d] = 0.0;
            }
            let g = &g;
            let Some(step) = m.lu().solve(g) else { break };
            // r = w(d − f) and J = ∂r/∂x: the Gauss–Newton step is −(JᵀJ)⁻¹Jᵀr, clamped into
            // the bounds. Where the step crosses a bound (with room to it), the point half-way
            // to it is tried first (a model often degenerates at its bounds: a lobe of width
            // 0), then the bound; right after a half-way step, the bound first (an optimum on
            // the bound is reached in two steps, not approached by halves).
            let full: Vec<f64> = x.iter().zip(step.iter()).map(|(a, s)| a - s).collect();
            let clamped = clamp(&full, &self.lower, &self.upper);
            // The cost the linear model predicts for a step taken.
            let predict = |trial: &[f64]| {
                let h = DVector::from_iterator(x.len(), trial.iter().zip(&x).map(|(t, a)| t - a));
                -(2.0 * h.dot(g) + h.dot(&(jtj * &h)))
            };
            if attempt == 0 && (0.0..=self.tolerance * cost).contains(&predict(&clamped)) {
                // Even the step from here that the linear model trusts most would gain
                // (next to) nothing: converged, without evaluating it.
                self.converged = true;
                return Ok((state.param(x).residuals(ne).cost(cost), None));
            }
            let mut trials = vec![(clamped, false)];
            if let Some(alpha) = self.inside(&x, &full) {
                let part: Vec<f64> = x
                    .iter()
                    .zip(step.iter())
                    .map(|(a, s)| a - alpha * s)
                    .collect();
                let part = (clamp(&part, &self.lower, &self.upper), true);
                if self.halfway || alpha < 0.05 {
                    trials.push(part);
                } else {
                    trials.insert(0, part);
                }
            }
            let mut accepted = None;
            for (trial, halfway) in trials {
                let nt = problem.apply(&trial)?;
                if nt.cost < cost {
                    accepted = Some((predict(&trial), trial, nt, halfway));
                    break;
                }
            }
            if let Some((predicted, trial, nt, halfway)) = accepted {
                self.halfway = halfway;
                let ct = nt.cost;
                let gain = (cost - ct) / cost.max(f64::MIN_POSITIVE);
                // Nielsen's rule: the better the linear model predicted the decrease, the
                // less damping.
                let rho = if predicted > 0.0 {
                    (cost - ct) / predicted
                } else {
                    0.0
                };
                let shrink = (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0);
                self.lambda = (self.lambda * shrink).max(1e-12);
                self.nu = 2.0;
                // A half-way step's small gain says nothing of the full step's.
                self.converged = !halfway && gain <= self.tolerance;
                return Ok((state.param(trial).residuals(nt).cost(ct), None));
            }
            self.lambda *= self.nu;
            self.nu *= 2.0;
        }
        self.converged = true;
        Ok((state.param(x).residuals(ne).cost(cost), None))
    }

    fn terminate(&mut self, _state: &LsState) -> TerminationStatus {
        if self.converged {
            TerminationStatus::Terminated(TerminationReason::SolverConverged)
        } else {
            TerminationStatus::NotTerminated
        }
    }
}

pub(super) fn clamp(x: &[f64], lower: &[f64], upper: &[f64]) -> Vec<f64> {
    x.iter()
        .zip(lower.iter().zip(upper))
        .map(|(v, (lo, hi))| v.clamp(*lo, *hi))
        .collect()
}
