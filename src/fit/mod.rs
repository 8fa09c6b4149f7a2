//! Fitting a BTDF model to measured samples (both hemispheres): the objectives (the seed's
//! Σ((data − model)·cos θi)², Ngan et al.'s solid-angle weights, relative error), the argmin
//! problem with the model compiled and differentiated exactly ([`crate::fit::compiled`]; `trans` by
//! its own formula; an interpreted model by central differences), bounded Levenberg–Marquardt
//! as an argmin solver, several starts (argmin's particle swarm, a Halton sequence), standard
//! errors and correlations, and the parameters the data cannot tell apart.

mod checks;
pub mod compiled;
mod layout;
mod lm;
pub(crate) mod plot;
mod points;
mod problem;
pub mod report;
pub mod setup;
mod starts;
mod stats;

use checks::{flag_note, negative_note, usable};
pub use lm::LevenbergMarquardt;
use lm::clamp;
use points::geometries;
pub use points::{Point, geometry, is_reflection, points, solid_angles};
use problem::Evaluator;
pub use problem::{Gain, NormalEquations, Objective, Problem};
use starts::{descend, search_box, starting_points};
use stats::{measures, statistics};

use crate::calc::{Errno, Fatal};
use crate::data::{Scan, Side};
use crate::fit::compiled::{BLOCK_SAMPLES, Lights, Staged};
use crate::material::{
    AnisoKind, Builtin, CalModel, FuncKind, Geometry, Model, aniso_bsdf, aniso_gradient, direction,
};
use argmin::core::{Executor, IterState, KV, Solver, State, TerminationReason, TerminationStatus};
use argmin::solver::particleswarm::ParticleSwarm;
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use std::cell::{Cell, RefCell};

/// What is fitted: the starting reals, which of them are free, and their bounds.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The starting value of every real argument, A1..An.
    pub start: Vec<f64>,
    /// Which reals are fitted (the others stay at their start).
    pub free: Vec<bool>,
    /// Each real's lower bound.
    pub lower: Vec<f64>,
    /// Each real's upper bound.
    pub upper: Vec<f64>,
    /// Solid angle of the light source (sr), as the model sees it.
    pub omega: f64,
    /// Levenberg–Marquardt iterations allowed to each start.
    pub max_iterations: usize,
    /// What is minimised.
    pub objective: Objective,
    /// How many starting points (the given one; then a particle swarm's best and a Halton
    /// sequence in the search box).
    pub starts: usize,
    /// Reals that take another's value, as (follower, leader), 0-based (the grey colour: A2
    /// and A3 follow A1); a follower is not free itself, its leader is.
    pub tied: Vec<(usize, usize)>,
    /// Notes of the setup for the report (parameters fixed because the data cannot see them).
    pub notes: Vec<String>,
    /// The calibration factor of the data (measured = gain × model): 1 for calibrated data,
    /// free for a raw scan of unknown beam flux.
    pub gain: Gain,
}

/// A fitted parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// The fitted value (the start, for a fixed parameter).
    pub value: f64,
    /// One standard error, for a free parameter the data determine.
    pub stderr: Option<f64>,
    /// Whether it was fitted.
    pub free: bool,
}

/// The outcome of a fit.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Every real argument, A1..An.
    pub params: Vec<Param>,
    /// sqrt(Σ ((data − model)·cos θi)² / N): the seed's "fitting error per data point",
    /// whatever the objective.
    pub rms_per_point: f64,
    /// The objective's value, Σ (w·(data − model))².
    pub cost: f64,
    /// Per angle of incidence: the seed's RMS of its points.
    pub per_incidence: Vec<Incidence>,
    /// Correlations between free parameters (indices into `params`).
    pub correlations: Vec<(usize, usize, f64)>,
    /// Free parameters the data cannot separate, with why.
    pub unidentified: Vec<String>,
    /// Levenberg–Marquardt iterations of the best start.
    pub iterations: usize,
    /// Evaluations of the model at every sample (values and derivatives together).
    pub evaluations: usize,
    /// Number of samples fitted.
    pub points: usize,
    /// How the derivatives were computed.
    pub derivatives: String,
    /// Each start (free values) and the cost it reached.
    pub starts: Vec<(Vec<f64>, f64)>,
    /// The fitted model's BTDF at each point, times the gain (what the data are compared
    /// with).
    pub model: Vec<f64>,
    /// The calibration factor (fitted, or as given).
    pub gain: Param,
}

/// One angle of incidence in a fit's report.
#[derive(Debug, Clone, PartialEq)]
pub struct Incidence {
    /// θin in degrees.
    pub theta_in: f64,
    /// φin in degrees.
    pub phi_in: f64,
    /// Number of its samples.
    pub points: usize,
    /// sqrt of the mean of ((data − model)·cos θi)².
    pub rms: f64,
    /// The direct-hemispherical transmittance Σ BTDF·|cos θo|·ω over the transmission
    /// samples, of the data and of the model (ω as in [`solid_angles`]; as complete as the
    /// scan is).
    pub tau_data: f64,
    /// The same of the fitted model.
    pub tau_model: f64,
    /// The same over the reflection samples (0 without any), of the data.
    pub rho_data: f64,
    /// The same over the reflection samples, of the model.
    pub rho_model: f64,
}

/// A fit's problem, and how its model is evaluated.
struct Prepared<'m> {
    problem: Problem<'m>,
    /// The model, to interpret it should the whole program be needed and fail to compile.
    spare: Option<&'m mut CalModel>,
    /// How the derivatives are computed (see [`Outcome::derivatives`]).
    derivatives: String,
    /// Each point's solid angle.
    omega: Vec<f64>,
    /// A `.cal` model's file name, text and function, and the type that calls it.
    source: Option<CalSource>,
}

/// A `.cal` model's file name, text and function, and the material type that calls it.
#[derive(Debug, Clone)]
struct CalSource {
    name: String,
    text: String,
    func: String,
    kind: FuncKind,
    /// The inverse of the material's transform.
    xf: crate::material::Xf,
}

impl CalSource {
    /// The model to compile, for `nreals` reals, with the derivatives in `derivs`;
    /// `stage`: what the reals do not change computed once per sample.
    fn spec<'a>(
        &'a self,
        nreals: usize,
        derivs: &'a [usize],
        stage: bool,
    ) -> crate::fit::compiled::Spec<'a> {
        crate::fit::compiled::Spec {
            name: &self.name,
            text: &self.text,
            func: &self.func,
            kind: self.kind,
            xf: self.xf,
            nreals,
            derivs,
            stage,
        }
    }

    /// The model loaded for interpretation, with the reals `reals`.
    fn load(&self, reals: Vec<f64>) -> Result<CalModel, Fatal> {
        Ok(CalModel::new(&self.name, &self.text, &self.func, reals)?
            .with_kind(self.kind)
            .with_transform(self.xf))
    }
}

/// The problem of fitting `model` to `pts`, with the model compiled where it can be.
fn prepare<'m>(
    model: &'m mut Model,
    pts: &[Point],
    setup: &Setup,
    free: &[usize],
) -> Result<Prepared<'m>, Fatal> {
    // The derivatives are taken in the free reals and in those that follow them.
    let derived = derived(setup, free);
    let source = match model {
        Model::Cal(m) => {
            let (name, text, func) = m.source();
            Some(CalSource {
                name: name.to_owned(),
                text: text.to_owned(),
                func: func.to_owned(),
                kind: m.kind(),
                xf: m.transform(),
            })
        }
        Model::Builtin(_) | Model::Aniso(_) => None,
    };
    // The model compiles while the samples' geometries are made on the other thread of the
    // compilation, and their solid angles (for the report) and weights on this one.
    let geometry = || {
        let geometry = geometries(pts, setup.omega);
        let lights = source.as_ref().map(|_| Lights::of(&geometry));
        (geometry, lights)
    };
    let weights = || {
        let omega = solid_angles(pts);
        let weights = setup.objective.weights(pts, &omega);
        (omega, weights)
    };
    let (prepared, (geometry, lights), (omega, weights)) = match &source {
        Some(cal) => {
            let model = cal.spec(setup.start.len(), &derived, true);
            let (p, g, w) = Staged::prepare_beside(&model, (geometry, weights));
            (Some(p), g, w)
        }
        None => (None, geometry(), weights()),
    };
    let (engine, derivatives, spare) = engine(model, prepared.zip(lights), &geometry)?;
    let problem = Problem {
        engine: RefCell::new(engine),
        geometry,
        data: DVector::from_iterator(pts.len(), pts.iter().map(|p| p.btdf)),
        weights: DVector::from_vec(weights),
        template: clamp(&setup.start, &setup.lower, &setup.upper),
        free: free.to_vec(),
        column: derived
            .iter()
            .map(|d| {
                let leader = setup.tied.iter().find(|t| t.0 == *d).map_or(*d, |t| t.1);
                free.iter().position(|&i| i == leader).unwrap_or(0)
            })
            .collect(),
        derived,
        tied: setup.tied.clone(),
        gain: Gain::Fixed(1.0),
        lower: setup.lower.clone(),
        upper: setup.upper.clone(),
        last: RefCell::new(None),
        evaluations: Cell::new(0),
    };
    Ok(Prepared {
        problem,
        spare,
        derivatives,
        omega,
        source,
    })
}

/// How the model is evaluated: compiled where its program is (`compiled`: the prepared
/// program and the samples' lights, for a `.cal` model), else interpreted; a built-in by its
/// formula. What the report says of the derivatives, and the model kept aside to interpret
/// it should the whole program be needed and fail to compile.
#[allow(clippy::type_complexity)]
fn engine<'m>(
    model: &'m mut Model,
    compiled: Option<(
        Result<crate::fit::compiled::Prepared, crate::fit::compiled::StageError>,
        Lights,
    )>,
    geometry: &[Geometry],
) -> Result<(Evaluator<'m>, String, Option<&'m mut CalModel>), Fatal> {
    // The model, to interpret it if the whole program cannot be compiled after all.
    let mut spare = None;
    // Both are there for a .cal model (and only then).
    let (engine, derivatives) = match (model, compiled) {
        (Model::Cal(m), Some((prepared, lights))) => {
            match prepared.and_then(|p| p.finish(geometry, lights)) {
                Ok(s) => {
                    spare = Some(&mut **m);
                    (
                        Evaluator::Compiled(Box::new(s)),
                        "exact (forward-mode derivatives of the .cal model, compiled by the JIT, \
                     what the parameters do not change computed once per sample)"
                            .to_owned(),
                    )
                }
                Err(why) => (
                    Evaluator::Interp(m),
                    format!("central differences, interpreted ({why})"),
                ),
            }
        }
        (Model::Builtin(b), _) => (
            Evaluator::Builtin(*b),
            format!("exact ({}'s own formula)", b.rad_type()),
        ),
        (Model::Aniso(m), _) => {
            // The lobe's u direction at each sample, once (the reals do not move it).
            let u = geometry
                .iter()
                .map(|g| m.u(g))
                .collect::<Result<Vec<_>, _>>()?;
            (
                Evaluator::Aniso(m.kind, u),
                format!("exact ({}'s own formula)", m.kind.name()),
            )
        }
        (Model::Cal(m), None) => (
            Evaluator::Interp(m),
            "central differences, interpreted".to_owned(),
        ),
    };
    Ok((engine, derivatives, spare))
}

/// The reals the derivatives are taken in: the free ones, then those that follow a free one.
fn derived(setup: &Setup, free: &[usize]) -> Vec<usize> {
    let mut d = free.to_vec();
    d.extend(
        setup
            .tied
            .iter()
            .filter(|t| free.contains(&t.1))
            .map(|t| t.0),
    );
    d
}

/// The evaluator of the whole program (no part computed once per sample) put in the
/// problem's place, where staging changed the model's error flags; what it says of the
/// derivatives.
fn whole_program<'m>(
    problem: &Problem<'m>,
    cal: &CalSource,
    setup: &Setup,
    free: &[usize],
    spare: Option<&'m mut CalModel>,
) -> Result<String, Fatal> {
    let derivs = derived(setup, free);
    let whole = Staged::of(
        &cal.spec(setup.start.len(), &derivs, false),
        &problem.geometry,
    );
    let derivatives;
    *problem.engine.borrow_mut() = match (whole, spare) {
        (Ok(s), _) => {
            derivatives = "exact (forward-mode derivatives of the .cal model, compiled by \
                           the JIT; computing the geometry once per sample changed the \
                           model's error flags here, so it runs whole at every evaluation)"
                .to_owned();
            Evaluator::Compiled(Box::new(s))
        }
        (Err(why), Some(m)) => {
            derivatives = format!("central differences, interpreted ({why})");
            Evaluator::Interp(m)
        }
        (Err(why), None) => return Err(Fatal::runtime(why.to_string())),
    };
    *problem.last.borrow_mut() = None;
    Ok(derivatives)
}

/// Fits by bounded Levenberg–Marquardt under argmin, from `setup.starts` starting points,
/// with exact derivatives where the model allows (see [`Outcome::derivatives`]);
/// `progress(done, of)` is called after each start.
pub fn fit(
    model: &mut Model,
    pts: &[Point],
    setup: &Setup,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Outcome, Fatal> {
    if pts.is_empty() {
        return Err(Fatal::runtime(
            "no samples to fit (the files hold none off the 90° ring)",
        ));
    }
    let free: Vec<usize> = (0..setup.start.len()).filter(|&i| setup.free[i]).collect();
    let gain = usize::from(setup.gain == Gain::Free);
    usable(pts, setup.objective, &free, gain)?;
    // A roughness that a free real cannot reach (its bound) but a fixed one can.
    match model {
        Model::Builtin(b) => b.check(&setup.start),
        Model::Aniso(m) => m.kind.check(&setup.start),
        Model::Cal(_) => Ok(()),
    }
    .map_err(Fatal::runtime)?;
    let Prepared {
        mut problem,
        mut spare,
        mut derivatives,
        omega,
        source,
    } = prepare(model, pts, setup, &free)?;
    // A model whose every evaluation fails at the start is refused rather than fitted to the
    // diffuse part alone (the model itself where the fit keeps it aside, else parsed anew).
    match (spare.as_deref_mut(), &source) {
        (Some(m), _) => {
            m.set_reals(&setup.start);
            flag_note(m, &problem.geometry, true)?;
        }
        (None, Some(cal)) => {
            let mut m = cal.load(setup.start.clone())?;
            flag_note(&mut m, &problem.geometry, true)?;
        }
        (None, None) => {}
    }
    let mut lower: Vec<f64> = free.iter().map(|&i| setup.lower[i]).collect();
    let mut upper: Vec<f64> = free.iter().map(|&i| setup.upper[i]).collect();
    let mut x0: Vec<f64> = free.iter().map(|&i| problem.template[i]).collect();
    if setup.gain == Gain::Free {
        let g0 = best_gain(&problem, &x0)?;
        x0.push(g0);
        lower.push(g0 * 1e-6);
        upper.push(g0 * 1e6);
    }
    problem.gain = setup.gain;
    let bounds = (&lower[..], &upper[..]);
    let (mut best, mut cost, mut iterations, starts) =
        descents(&problem, &x0, bounds, setup, progress)?;
    // The model and its derivatives at the result (where the fit evaluated last, as a rule).
    let (mut ne, mut f) = problem.at(&best, true)?;
    let mut a = problem.reals(&best);
    // Staging computes parts of the model where the program would not (the other side of an
    // `if`); where that changes the result (an error flag), fit again without it.
    let staged_ok = match &mut *problem.engine.borrow_mut() {
        // The model's own values (the gain's product is not what the program computes).
        Evaluator::Compiled(s) if problem.gain != Gain::Fixed(1.0) => {
            let own = s.values(&a)?;
            s.check_values(&a, &own, &problem.geometry)?
        }
        Evaluator::Compiled(s) => s.check_values(&a, f.as_slice(), &problem.geometry)?,
        _ => true,
    };
    if !staged_ok && let Some(source) = &source {
        derivatives = whole_program(&problem, source, setup, &free, spare.take())?;
        let start = best.clone();
        (best, cost, iterations) = descend(&problem, &start, bounds, setup.max_iterations)?;
        a = problem.reals(&best);
        (ne, f) = problem.at(&best, true)?;
    }
    let (mut params, correlations, mut unidentified, gain_stderr) =
        statistics(&a, pts, setup, &free, cost, &ne.jtj);
    let gain = Param {
        value: problem.gain_at(&best),
        stderr: gain_stderr,
        free: setup.gain == Gain::Free,
    };
    // A follower is what its leader is (the grey colour in A1..A3).
    for &(f, l) in &setup.tied {
        if let (Some(lead), true) = (params.get(l).cloned(), f < params.len()) {
            params[f] = lead;
        }
    }
    unidentified.splice(0..0, setup.notes.iter().cloned());
    let clean = match &*problem.engine.borrow() {
        Evaluator::Compiled(s) => s.clean_at(&a),
        _ => None,
    };
    if clean != Some(true)
        && let Some(cal) = &source
    {
        let mut m = cal.load(a.clone())?;
        if let Some(note) = flag_note(&mut m, &problem.geometry, false)? {
            unidentified.push(note);
        }
    }
    if let Some(note) = negative_note(pts) {
        unidentified.push(note);
    }
    let (rms, per_incidence) = measures(pts, f.as_slice(), &omega);
    Ok(Outcome {
        params,
        rms_per_point: rms,
        cost,
        per_incidence,
        correlations,
        unidentified,
        iterations,
        evaluations: problem.evaluations.get(),
        points: pts.len(),
        derivatives,
        starts,
        model: f.data.into(),
        gain,
    })
}

/// The descents from each starting point (the given `x0`, then those of
/// [`starting_points`]): the best point, its cost and iterations, and each start with the
/// cost it reached.
#[allow(clippy::type_complexity)]
fn descents(
    problem: &Problem<'_>,
    x0: &[f64],
    (lower, upper): (&[f64], &[f64]),
    setup: &Setup,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(Vec<f64>, f64, usize, Vec<(Vec<f64>, f64)>), Fatal> {
    let (mut best, mut cost, mut iterations) = (x0.to_vec(), f64::INFINITY, 0);
    let mut starts = Vec::new();
    if x0.is_empty() {
        cost = problem.normal(x0, false)?.cost;
        return Ok((best, cost, iterations, starts));
    }
    let (mut lo, mut hi) = search_box(x0, lower, upper);
    // A free gain (the last parameter, beyond the reals) is searched a decade either side
    // of its start, whatever its bounds' width.
    if setup.gain == Gain::Free
        && let (Some(l), Some(h), Some(&g)) = (lo.last_mut(), hi.last_mut(), x0.last())
    {
        *l = g / 10.0;
        *h = g * 10.0;
    }
    let points = starting_points(problem, x0, (&lo, &hi), setup.starts.max(1))?;
    let n = points.len();
    for (k, x) in points.into_iter().enumerate() {
        let (p, c, it) = descend(problem, &x, (lower, upper), setup.max_iterations)?;
        if c < cost {
            (best, cost, iterations) = (p, c, it);
        }
        starts.push((x, c));
        progress(k + 1, n);
    }
    Ok((best, cost, iterations, starts))
}

/// The gain that fits the data best to the model at the free values `x` (gain 1), in the
/// least-squares sense: Σ w²·d·f / Σ w²·f² (1 where the model gives nothing).
fn best_gain(problem: &Problem<'_>, x: &[f64]) -> Result<f64, Fatal> {
    let (_, f) = problem.at(x, false)?;
    let (mut num, mut den) = (0.0, 0.0);
    for ((d, w), f) in problem.data.iter().zip(&problem.weights).zip(f.iter()) {
        num += w * w * d * f;
        den += w * w * f * f;
    }
    let g = num / den;
    Ok(if g.is_finite() && g > 0.0 { g } else { 1.0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::synth::{Plan, synth};
    use crate::material::{Source, TransVersion};
    use crate::util::num::count_f64;

    #[test]
    fn normal_equations_are_those_of_the_residuals() {
        // More samples than a block, and a last block that is not full.
        let n = 2 * BLOCK_SAMPLES + 37;
        let x = |k: usize| count_f64(k) / count_f64(n);
        let data: Vec<f64> = (0..n).map(|k| (3.0 * x(k)).sin()).collect();
        let weights: Vec<f64> = (0..n).map(|k| 0.5 + x(k)).collect();
        let f: Vec<f64> = (0..n).map(|k| x(k) * x(k)).collect();
        let df = DMatrix::from_fn(n, 2, |k, c| if c == 0 { x(k) } else { (x(k)).exp() });
        let ne = NormalEquations::of(&data, &weights, &f, &df);
        let w = DVector::from_vec(weights.clone());
        let r = (DVector::from_vec(data.clone()) - DVector::from_vec(f.clone())).component_mul(&w);
        let mut j = df.clone();
        for mut col in j.column_iter_mut() {
            col.component_mul_assign(&(-&w));
        }
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1.0);
        assert!(close(ne.cost, r.norm_squared()));
        let (jtj, jtr) = (j.transpose() * &j, j.transpose() * &r);
        for c1 in 0..2 {
            assert!(close(ne.jtr[c1], jtr[c1]));
            for c2 in 0..2 {
                assert!(close(ne.jtj[(c1, c2)], jtj[(c1, c2)]), "JᵀJ[{c1},{c2}]");
            }
        }
        // Five parameters (the loop for any number) give the bits of the unrolled loops.
        let cols: Vec<Vec<f64>> = (0..5)
            .map(|c| (0..n).map(|k| (x(k) * f64::from(c + 1)).cos()).collect())
            .collect();
        let d: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
        let any = NormalEquations::block_any(&data, &weights, &f, &d[..4]);
        let four = NormalEquations::block(&data, &weights, &f, &d[..4]);
        assert_eq!(any.cost.to_bits(), four.cost.to_bits());
        assert_eq!(any.jtj, four.jtj);
        assert_eq!(any.jtr, four.jtr);
        let five = NormalEquations::block(&data, &weights, &f, &d);
        assert_eq!(five.jtj.view((0, 0), (4, 4)), four.jtj);
        // Without derivatives: the cost alone.
        let ne = NormalEquations::of(&weights, &weights, &weights, &DMatrix::zeros(0, 0));
        assert!(ne.cost == 0.0 && ne.jtj.is_empty() && !ne.has_jacobian());
    }

    #[test]
    fn geometries_are_each_samples_geometry() {
        let mut pts = Vec::new();
        for (ti, pi) in [(0.0, 0.0), (30.0, 90.0), (30.0, 90.0), (60.0, 45.0)] {
            for to in [0.0, 10.0, 10.0, 95.0, 170.0, 175.0] {
                // Rings whose azimuths repeat the ring before's, and some that do not.
                let phis: &[f64] = match to {
                    95.0 => &[359.0, 180.0, 7.5, 7.5, 0.0],
                    175.0 => &[7.5, 30.0],
                    _ => &[0.0, 7.5, 7.5, 180.0, 359.0],
                };
                for &po in phis {
                    pts.push(Point {
                        theta_in: ti,
                        phi_in: pi,
                        theta_out: to,
                        phi_out: po,
                        btdf: 1.0,
                    });
                }
            }
        }
        let bits = |g: &Geometry| {
            let mut v: Vec<u64> = g.light.iter().chain(&g.view).map(|x| x.to_bits()).collect();
            v.push(g.omega.to_bits());
            v
        };
        for (p, g) in pts.iter().zip(geometries(&pts, 1e-5)) {
            assert_eq!(bits(&g), bits(&geometry(p, 1e-5)), "{p:?}");
        }
    }

    #[test]
    fn recovers_trans_parameters_from_clean_synthetic_data() {
        let truth = [1.0, 1.0, 1.0, 0.0348859, 0.2070709, 0.8385432, 0.6247525];
        let out = fit_clean_trans(&truth, &[0.3, 0.6, 0.4], 1.0);
        for (i, (p, t)) in out.params.iter().zip(&truth).enumerate().skip(4) {
            let rel = (p.value - t).abs() / t;
            assert!(rel < 1e-4, "A{}: {} vs {t}", i + 1, p.value);
        }
        assert!(out.rms_per_point < 1e-6);
    }

    #[test]
    fn an_optimum_on_a_bound_is_reached() {
        // Data made with trans = 1, fitted under a bound of 0.9 on it: the optimum is on the
        // bound, and reached (not approached by halves).
        let truth = [1.0, 1.0, 1.0, 0.0348859, 0.2070709, 1.0, 0.6247525];
        let out = fit_clean_trans(&truth, &[0.3, 0.6, 0.4], 0.9);
        assert_eq!(out.params[5].value, 0.9, "{:?}", out.params);
        assert!(out.iterations < 30, "{} iterations", out.iterations);
    }

    /// A fit of trans (A5..A7 free, from `start`, trans at most `max_trans`) to noise-free
    /// samples made with `truth`.
    fn fit_clean_trans(truth: &[f64], start: &[f64], max_trans: f64) -> Outcome {
        let plan = Plan {
            source: Source::Builtin(Builtin::Trans(TransVersion::Head)),
            params: truth.to_vec(),
            thetas: vec![0.0, 20.0, 40.0],
            phis: Vec::new(),
            grid: 5.0,
            noise: 0.0,
            seed: 1,
            omega: 1e-5,
            reflection: false,
        };
        let pts = points(&synth(&plan).unwrap()).unwrap();
        // rspec is fixed: from transmission alone only trans*(1-rspec) is determined.
        let mut first = truth[..4].to_vec();
        first.extend_from_slice(start);
        let setup = Setup {
            start: first,
            free: vec![false, false, false, false, true, true, true],
            lower: vec![0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0],
            upper: vec![1.0, 1.0, 1.0, 1.0, 1.0, max_trans, 1.0],
            omega: 1e-5,
            max_iterations: 100,
            objective: Objective::Seed,
            starts: 1,
            tied: Vec::new(),
            notes: Vec::new(),
            gain: Gain::Fixed(1.0),
        };
        fit(
            &mut Model::Builtin(Builtin::Trans(TransVersion::Head)),
            &pts,
            &setup,
            &mut |_, _| {},
        )
        .unwrap()
    }

    #[test]
    fn says_when_the_data_cannot_separate_parameters() {
        let truth = vec![1.0, 1.0, 1.0, 0.05, 0.2, 0.8, 0.6];
        let plan = Plan {
            source: Source::Builtin(Builtin::Trans(TransVersion::Head)),
            params: truth,
            thetas: vec![0.0, 30.0],
            phis: Vec::new(),
            grid: 6.0,
            noise: 0.0,
            seed: 1,
            omega: 1e-5,
            reflection: false,
        };
        let pts = points(&synth(&plan).unwrap()).unwrap();
        let setup = Setup {
            start: vec![1.0, 1.0, 1.0, 0.1, 0.25, 0.7, 0.5],
            free: vec![false, false, false, true, true, true, true],
            lower: vec![0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0],
            upper: vec![1.0, 1.0, 1.0, 0.9, 1.0, 1.0, 1.0],
            omega: 1e-5,
            max_iterations: 60,
            objective: Objective::Seed,
            starts: 1,
            tied: Vec::new(),
            notes: Vec::new(),
            gain: Gain::Fixed(1.0),
        };
        let out = fit(
            &mut Model::Builtin(Builtin::Trans(TransVersion::Head)),
            &pts,
            &setup,
            &mut |_, _| {},
        )
        .unwrap();
        assert!(
            !out.unidentified.is_empty(),
            "A4 and A6 only appear as A6*(1-A4)"
        );
    }
}
