//! Fitting a BTDF model to measured samples (both hemispheres): the objectives (the seed's
//! Σ((data − model)·cos θi)², Ngan et al.'s solid-angle weights, relative error), the argmin
//! problem with the model compiled and differentiated exactly ([`crate::fit::compiled`]; `trans` by
//! its own formula; an interpreted model by central differences), bounded Levenberg–Marquardt
//! as an argmin solver, several starts (argmin's particle swarm, a Halton sequence), standard
//! errors and correlations, and the parameters the data cannot tell apart.

pub mod compiled;
pub mod plot;

use crate::calc::Fatal;
use crate::data::{Scan, Side};
use crate::fit::compiled::{BLOCK, Lights, Staged};
use crate::material::{
    CalModel, Geometry, TransVersion, direction, trans_bsdf, trans_bsdf_gradient,
};
use argmin::core::{Executor, IterState, KV, Solver, State, TerminationReason, TerminationStatus};
use argmin::solver::particleswarm::ParticleSwarm;
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use std::cell::{Cell, RefCell};

/// One measured direction: incidence and outgoing angles in degrees, the BSDF (1/sr): the
/// BTDF for a viewer beyond the sample, the BRDF for one on the light's side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub theta_in: f64,
    pub phi_in: f64,
    pub theta_out: f64,
    pub phi_out: f64,
    pub btdf: f64,
}

/// The samples of calibrated scans as BSDF points, the transmission hemisphere first, then
/// the reflection one (samples at exactly 90° have no BSDF and are left out; raw scans are
/// refused).
pub fn points(scans: &[Scan]) -> Result<Vec<Point>, Fatal> {
    let mut out = Vec::new();
    for s in scans {
        let dsf = s.to_dsf().map_err(|e| Fatal::runtime(e.to_string()))?;
        for p in dsf
            .hemisphere(Side::Transmission)
            .chain(dsf.hemisphere(Side::Reflection))
        {
            out.push(Point {
                theta_in: s.theta_in,
                phi_in: s.phi_in,
                theta_out: p.theta,
                phi_out: p.phi,
                btdf: p.value / p.theta.to_radians().cos().abs(),
            });
        }
    }
    Ok(out)
}

/// A model under fit.
pub enum Model {
    Trans(TransVersion),
    Cal(Box<CalModel>),
}

/// What the fit minimises: Σ (w_k·(data_k − model_k))².
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Objective {
    /// The seed's: w = cos θi.
    #[default]
    Seed,
    /// Ngan et al. (2005): w = cos θi·√ω_k, ω_k the solid angle each sample stands for.
    Ngan,
    /// Relative error: w = 1 / max(data, 0.001·the incidence's peak).
    Relative,
}

impl Objective {
    pub fn parse(s: &str) -> Option<Objective> {
        match s {
            "seed" => Some(Objective::Seed),
            "ngan" => Some(Objective::Ngan),
            "relative" => Some(Objective::Relative),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Objective::Seed => "seed",
            Objective::Ngan => "ngan",
            Objective::Relative => "relative",
        }
    }

    /// The formula, for reports.
    pub fn formula(self) -> &'static str {
        match self {
            Objective::Seed => "sum of ((data - model) cos theta_in)^2",
            Objective::Ngan => {
                "sum of omega_k ((data - model) cos theta_in)^2, omega_k the solid angle of sample k (Ngan et al. 2005)"
            }
            Objective::Relative => {
                "sum of ((data - model) / max(data, 0.001 peak of its incidence))^2"
            }
        }
    }

    /// The weight of each point; `omega`: the points' [`solid_angles`].
    pub fn weights(self, pts: &[Point], omega: &[f64]) -> Vec<f64> {
        let cos_in = cosines(pts.iter().map(|p| p.theta_in));
        match self {
            Objective::Seed => cos_in,
            Objective::Ngan => cos_in
                .iter()
                .zip(omega)
                .map(|(c, w)| c * w.sqrt())
                .collect(),
            Objective::Relative => {
                let mut peak: Vec<(f64, f64, f64)> = Vec::new();
                for p in pts {
                    match peak
                        .iter_mut()
                        .find(|e| e.0 == p.theta_in && e.1 == p.phi_in)
                    {
                        Some(e) => e.2 = e.2.max(p.btdf),
                        None => peak.push((p.theta_in, p.phi_in, p.btdf)),
                    }
                }
                pts.iter()
                    .map(|p| {
                        let top = peak
                            .iter()
                            .find(|e| e.0 == p.theta_in && e.1 == p.phi_in)
                            .map_or(1.0, |e| e.2);
                        1.0 / p.btdf.max(1e-3 * top).max(f64::MIN_POSITIVE)
                    })
                    .collect()
            }
        }
    }
}

/// The median of the gaps between sorted distinct values (`None` with fewer than two).
fn median_gap(mut v: Vec<f64>) -> Option<f64> {
    // Values already in order (a ring's azimuths, as a rule) need no sort.
    if !v.is_sorted_by(|a, b| a.total_cmp(b).is_le()) {
        v.sort_by(f64::total_cmp);
    }
    v.dedup();
    let mut gaps: Vec<f64> = v.windows(2).map(|w| w[1] - w[0]).collect();
    let mid = gaps.len() / 2;
    (mid < gaps.len()).then(|| *gaps.select_nth_unstable_by(mid, f64::total_cmp).1)
}

/// The solid angle (sr) each sample stands for: per incidence, a cell of sin θ·Δθ·Δφ, with Δθ
/// the median gap between the outgoing polar angles and Δφ the ring's share of its azimuths
/// (a cap of radius Δθ/2 at the pole).
pub fn solid_angles(pts: &[Point]) -> Vec<f64> {
    use std::collections::HashMap;
    let mut out = vec![0.0; pts.len()];
    // Per incidence, each ring of equal θo as the runs of points it is made of (files hold a
    // ring's points together, so a ring is one run as a rule).
    type Rings = HashMap<u64, Vec<std::ops::Range<usize>>>;
    let mut incidences: HashMap<(u64, u64), Rings> = HashMap::new();
    let key = |p: &Point| {
        (
            p.theta_in.to_bits(),
            p.phi_in.to_bits(),
            p.theta_out.to_bits(),
        )
    };
    let mut k = 0;
    while k < pts.len() {
        let (ti, pi, to) = key(&pts[k]);
        let end = pts[k..]
            .iter()
            .position(|p| key(p) != (ti, pi, to))
            .map_or(pts.len(), |e| k + e);
        incidences
            .entry((ti, pi))
            .or_default()
            .entry(to)
            .or_default()
            .push(k..end);
        k = end;
    }
    for rings in incidences.values() {
        let dtheta = median_gap(rings.keys().map(|&t| f64::from_bits(t)).collect())
            .unwrap_or(1.0)
            .to_radians();
        for (&t, runs) in rings {
            let t = f64::from_bits(t);
            let phis: Vec<f64> = runs
                .iter()
                .flat_map(|r| pts[r.clone()].iter().map(|p| p.phi_out))
                .collect();
            let sin = t.to_radians().sin().abs();
            #[allow(clippy::cast_precision_loss)]
            let n = phis.len() as f64;
            let w = if sin < 1e-9 {
                std::f64::consts::PI * (dtheta / 2.0).powi(2) / n
            } else {
                let span = phis.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                    - phis.iter().copied().fold(f64::INFINITY, f64::min);
                let dphi = if span > 300.0 || phis.len() < 2 {
                    std::f64::consts::TAU / n
                } else {
                    median_gap(phis).unwrap_or(1.0).to_radians()
                };
                sin * dtheta * dphi
            };
            for r in runs {
                out[r.clone()].fill(w);
            }
        }
    }
    out
}

/// What is fitted: the starting reals, which of them are free, and their bounds.
#[derive(Debug, Clone)]
pub struct Setup {
    pub start: Vec<f64>,
    pub free: Vec<bool>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub omega: f64,
    pub max_iterations: usize,
    pub objective: Objective,
    /// How many starting points (the given one; then a particle swarm's best and a Halton
    /// sequence in the search box).
    pub starts: usize,
}

/// A fitted parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    pub value: f64,
    /// One standard error, for a free parameter the data determine.
    pub stderr: Option<f64>,
    pub free: bool,
}

/// The outcome of a fit.
#[derive(Debug, Clone)]
pub struct Outcome {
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
    pub points: usize,
    /// How the derivatives were computed.
    pub derivatives: String,
    /// Each start (free values) and the cost it reached.
    pub starts: Vec<(Vec<f64>, f64)>,
    /// The fitted model's BTDF at each point.
    pub model: Vec<f64>,
}

/// One angle of incidence in a fit's report.
#[derive(Debug, Clone, PartialEq)]
pub struct Incidence {
    pub theta_in: f64,
    pub phi_in: f64,
    pub points: usize,
    /// sqrt of the mean of ((data − model)·cos θi)².
    pub rms: f64,
    /// The direct-hemispherical transmittance Σ BTDF·|cos θo|·ω over the transmission
    /// samples, of the data and of the model (ω as in [`solid_angles`]; as complete as the
    /// scan is).
    pub tau_data: f64,
    pub tau_model: f64,
    /// The same over the reflection samples (0 without any).
    pub rho_data: f64,
    pub rho_model: f64,
}

/// How a fit evaluates the model: values at every sample and their derivatives in the reals.
enum Engine<'m> {
    Trans(TransVersion),
    /// Interpreted, derivatives by central differences (a model the JIT or the forward-mode
    /// differentiation cannot take).
    Interp(&'m mut CalModel),
    /// Compiled over the staged samples, with exact derivatives.
    Compiled(Box<Staged>),
}

/// The least-squares problem at a point, as the solver uses it: the cost Σ r_k² of the
/// residuals r_k = w_k·(data_k − model_k), and the normal equations of its linearisation,
/// JᵀJ and Jᵀr (J = ∂r/∂x in the free parameters; empty when not computed).
#[derive(Debug, Clone)]
pub struct Normal {
    pub cost: f64,
    pub jtj: DMatrix<f64>,
    pub jtr: DVector<f64>,
}

impl Normal {
    fn has_jacobian(&self) -> bool {
        self.jtj.nrows() > 0
    }

    /// The sums over one block of samples: `data`, `weights`, the model's values `f` and its
    /// derivatives in the free parameters `df` (one column each; none: no Jacobian). One
    /// pass over the samples, each sum taken in sample order.
    fn block(data: &[f64], weights: &[f64], f: &[f64], df: &[&[f64]]) -> Normal {
        match df.len() {
            0 => Normal::block_of::<0>(data, weights, f, df),
            1 => Normal::block_of::<1>(data, weights, f, df),
            2 => Normal::block_of::<2>(data, weights, f, df),
            3 => Normal::block_of::<3>(data, weights, f, df),
            4 => Normal::block_of::<4>(data, weights, f, df),
            _ => Normal::block_any(data, weights, f, df),
        }
    }

    /// [`Normal::block`] for `K` free parameters (the loops over them unrolled).
    fn block_of<const K: usize>(data: &[f64], weights: &[f64], f: &[f64], df: &[&[f64]]) -> Normal {
        let n = f.len();
        let (data, weights) = (&data[..n], &weights[..n]);
        let cols: [&[f64]; K] = std::array::from_fn(|c| &df[c][..n]);
        let mut cost = 0.0;
        let mut jtr = [0.0; K];
        let mut jtj = [[0.0; K]; K];
        for k in 0..n {
            let w = weights[k];
            let r = w * (data[k] - f[k]);
            cost += r * r;
            // ∂r/∂A = −w·∂f/∂A.
            let j: [f64; K] = std::array::from_fn(|c| -w * cols[c][k]);
            for c1 in 0..K {
                jtr[c1] += j[c1] * r;
                for c2 in 0..=c1 {
                    jtj[c1][c2] += j[c1] * j[c2];
                }
            }
        }
        Normal {
            cost,
            jtj: DMatrix::from_fn(K, K, |a, b| if b <= a { jtj[a][b] } else { 0.0 }),
            jtr: DVector::from_row_slice(&jtr),
        }
    }

    /// [`Normal::block`] for any number of free parameters: the same sums, in the same order.
    fn block_any(data: &[f64], weights: &[f64], f: &[f64], df: &[&[f64]]) -> Normal {
        let n = f.len();
        let nf = df.len();
        let mut cost = 0.0;
        let mut jtr = DVector::zeros(nf);
        let mut jtj = DMatrix::zeros(nf, nf);
        let mut j = vec![0.0; nf];
        for k in 0..n {
            let w = weights[k];
            let r = w * (data[k] - f[k]);
            cost += r * r;
            for (c, d) in df.iter().enumerate() {
                j[c] = -w * d[k];
            }
            for c1 in 0..nf {
                jtr[c1] += j[c1] * r;
                for c2 in 0..=c1 {
                    jtj[(c1, c2)] += j[c1] * j[c2];
                }
            }
        }
        Normal { cost, jtj, jtr }
    }

    /// The sums of blocks, in their order (JᵀJ made symmetric).
    fn sum(parts: impl IntoIterator<Item = Normal>, nf: usize) -> Normal {
        let mut total = Normal {
            cost: 0.0,
            jtj: DMatrix::zeros(nf, nf),
            jtr: DVector::zeros(nf),
        };
        for p in parts {
            total.cost += p.cost;
            if p.jtj.nrows() == nf {
                total.jtj += p.jtj;
                total.jtr += p.jtr;
            }
        }
        for c1 in 0..nf {
            for c2 in 0..c1 {
                total.jtj[(c2, c1)] = total.jtj[(c1, c2)];
            }
        }
        total
    }

    /// The sums over every sample, a [`BLOCK`] at a time (as the compiled engine takes them).
    fn of(data: &[f64], weights: &[f64], f: &[f64], df: &DMatrix<f64>) -> Normal {
        let n = f.len();
        let nf = if df.nrows() == n { df.ncols() } else { 0 };
        let cols: Vec<&[f64]> = (0..nf)
            .map(|c| &df.as_slice()[c * n..(c + 1) * n])
            .collect();
        let parts = (0..n.div_ceil(BLOCK)).map(|b| {
            let r = b * BLOCK..((b + 1) * BLOCK).min(n);
            let d: Vec<&[f64]> = cols.iter().map(|c| &c[r.clone()]).collect();
            Normal::block(&data[r.clone()], &weights[r.clone()], &f[r.clone()], &d)
        });
        let mut total = Normal::sum(parts, nf);
        if nf == 0 {
            total.jtj = DMatrix::zeros(0, 0);
            total.jtr = DVector::zeros(0);
        }
        total
    }
}

/// A point of the free parameters, the sums there and the model's values there.
type Evaluated = (Vec<f64>, Normal, DVector<f64>);

/// The least-squares problem argmin sees, in the free parameters: the residuals
/// w_k·(data_k − model_k), through their cost and normal equations ([`Normal`]).
pub struct Problem<'m> {
    engine: RefCell<Engine<'m>>,
    geometry: Vec<Geometry>,
    data: DVector<f64>,
    weights: DVector<f64>,
    /// All reals; the free ones are replaced by the parameter vector.
    template: Vec<f64>,
    free: Vec<usize>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// The last point evaluated, its sums and the model's values there (the solver asks for
    /// the cost, then the rest; the fit ends where it last evaluated, as a rule).
    last: RefCell<Option<Evaluated>>,
    evaluations: Cell<usize>,
}

impl std::fmt::Debug for Problem<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Problem")
            .field("samples", &self.geometry.len())
            .field("free", &self.free)
            .finish_non_exhaustive()
    }
}

fn error(e: impl std::fmt::Display) -> argmin::core::Error {
    argmin::core::Error::msg(e.to_string())
}

impl Problem<'_> {
    /// The reals for a vector of free values, clamped into their bounds.
    fn reals(&self, x: &[f64]) -> Vec<f64> {
        let mut a = self.template.clone();
        for (k, &i) in self.free.iter().enumerate() {
            a[i] = x[k].clamp(self.lower[i], self.upper[i]);
        }
        a
    }

    /// The model at every sample and its derivatives in the free reals (rows: samples).
    /// `jacobian: false` asks for the values only: the interpreted engine then skips its
    /// central differences (the others get derivatives at little cost and return them).
    fn model(&self, a: &[f64], jacobian: bool) -> Result<(DVector<f64>, DMatrix<f64>), Fatal> {
        self.evaluations.set(self.evaluations.get() + 1);
        let n = self.geometry.len();
        let mut f = DVector::zeros(n);
        let interp = matches!(&*self.engine.borrow(), Engine::Interp(_));
        let rows = if interp && !jacobian { 0 } else { n };
        let mut j = DMatrix::zeros(rows, self.free.len());
        match &mut *self.engine.borrow_mut() {
            Engine::Trans(version) => {
                let args: [f64; 7] =
                    a.get(..7).and_then(|s| s.try_into().ok()).ok_or_else(|| {
                        Fatal::runtime(format!("trans takes 7 real arguments, not {}", a.len()))
                    })?;
                for (k, g) in self.geometry.iter().enumerate() {
                    let v = trans_bsdf(&args, *version, g);
                    f[k] = (v[0] + v[1] + v[2]) / 3.0;
                    let grad = trans_bsdf_gradient(&args, *version, g);
                    for (c, &i) in self.free.iter().enumerate() {
                        j[(k, c)] = grad[i];
                    }
                }
            }
            Engine::Interp(m) => {
                let mut eval = |a: &[f64], out: &mut DVector<f64>| -> Result<(), Fatal> {
                    m.set_reals(a);
                    for (k, g) in self.geometry.iter().enumerate() {
                        let v = m.bsdf(g)?;
                        out[k] = (v[0] + v[1] + v[2]) / 3.0;
                    }
                    Ok(())
                };
                eval(a, &mut f)?;
                let (mut fu, mut fd) = (DVector::zeros(n), DVector::zeros(n));
                for (c, &i) in self.free.iter().enumerate().filter(|_| jacobian) {
                    let h = 1e-6 * a[i].abs().max(1e-3);
                    let (mut up, mut dn) = (a.to_vec(), a.to_vec());
                    up[i] = (a[i] + h).min(self.upper[i]);
                    dn[i] = (a[i] - h).max(self.lower[i]);
                    eval(&up, &mut fu)?;
                    eval(&dn, &mut fd)?;
                    j.set_column(c, &((&fu - &fd) / (up[i] - dn[i])));
                }
            }
            Engine::Compiled(s) => {
                // The Jacobian's storage is column-major: one column per free real.
                let mut cols: Vec<&mut [f64]> = j.as_mut_slice().chunks_mut(n.max(1)).collect();
                s.evaluate_into(a, &self.free, f.as_mut_slice(), &mut cols)?;
            }
        }
        Ok((f, j))
    }

    /// The cost and normal equations at `x` (cached for the last `x`); `jacobian: false`
    /// lets the interpreted engine skip its derivatives (the others compute them anyway).
    fn normal(&self, x: &[f64], jacobian: bool) -> Result<Normal, Fatal> {
        if let Some((at, ne, _)) = &*self.last.borrow()
            && at == x
            && (ne.has_jacobian() || !jacobian || self.free.is_empty())
        {
            return Ok(ne.clone());
        }
        let a = self.reals(x);
        let (data, weights) = (self.data.as_slice(), self.weights.as_slice());
        let compiled = match &mut *self.engine.borrow_mut() {
            Engine::Compiled(s) => {
                self.evaluations.set(self.evaluations.get() + 1);
                let nf = self.free.len();
                // The last evaluation's column takes this one's values (it is replaced).
                let mut values = self
                    .last
                    .borrow_mut()
                    .take()
                    .map(|l| l.2)
                    .filter(|f| f.len() == data.len())
                    .unwrap_or_else(|| DVector::zeros(data.len()));
                let sums =
                    match s.fold_sums(&a, &self.free, data, weights, values.as_mut_slice())? {
                        Some(sums) => vec![Normal {
                            cost: sums.cost,
                            jtj: DMatrix::from_row_slice(nf, nf, &sums.jtj),
                            jtr: DVector::from_vec(sums.jtr),
                        }],
                        None => {
                            let parts = s.fold_blocks(&a, &self.free, &|r, f, df| {
                                let d: Vec<&[f64]> = df.iter().map(|c| &c[..]).collect();
                                (
                                    Normal::block(&data[r.clone()], &weights[r], f, &d),
                                    f.to_vec(),
                                )
                            })?;
                            let mut sums = Vec::with_capacity(parts.len());
                            let mut k = 0;
                            for (ne, f) in parts {
                                sums.push(ne);
                                values.as_mut_slice()[k..k + f.len()].copy_from_slice(&f);
                                k += f.len();
                            }
                            sums
                        }
                    };
                Some((Normal::sum(sums, nf), values))
            }
            _ => None,
        };
        let (ne, f) = match compiled {
            Some(done) => done,
            // The other engines give whole columns.
            None => {
                let (f, j) = self.model(&a, jacobian)?;
                (Normal::of(data, weights, f.as_slice(), &j), f)
            }
        };
        *self.last.borrow_mut() = Some((x.to_vec(), ne.clone(), f));
        Ok(ne)
    }

    /// [`Problem::normal`] and the model's values at `x`.
    fn at(&self, x: &[f64], jacobian: bool) -> Result<(Normal, DVector<f64>), Fatal> {
        let ne = self.normal(x, jacobian)?;
        let f = self.last.borrow().as_ref().map(|l| l.2.clone());
        Ok((ne, f.unwrap_or_default()))
    }

    /// The cost at `x` from the model's values alone (for searches that need no derivatives).
    fn cost(&self, x: &[f64]) -> Result<f64, Fatal> {
        if let Some((at, ne, _)) = &*self.last.borrow()
            && at == x
        {
            return Ok(ne.cost);
        }
        let a = self.reals(x);
        let values = match &mut *self.engine.borrow_mut() {
            Engine::Compiled(s) => {
                self.evaluations.set(self.evaluations.get() + 1);
                Some(s.values(&a)?)
            }
            _ => None,
        };
        let f = match values {
            Some(v) => DVector::from_vec(v),
            None => self.model(&a, false)?.0,
        };
        Ok((&self.data - f).component_mul(&self.weights).norm_squared())
    }
}

/// The problem as argmin's executors take it (they own what they run).
struct Ls<'p, 'm>(&'p Problem<'m>);

impl argmin::core::Operator for Ls<'_, '_> {
    type Param = Vec<f64>;
    type Output = Normal;

    fn apply(&self, x: &Vec<f64>) -> Result<Normal, argmin::core::Error> {
        self.0.normal(x, false).map_err(error)
    }
}

impl argmin::core::Jacobian for Ls<'_, '_> {
    type Param = Vec<f64>;
    type Jacobian = Normal;

    fn jacobian(&self, x: &Vec<f64>) -> Result<Normal, argmin::core::Error> {
        self.0.normal(x, true).map_err(error)
    }
}

impl argmin::core::CostFunction for Ls<'_, '_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, x: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        self.0.cost(x).map_err(error)
    }
}

/// argmin's state for least squares: parameters, and the cost and normal equations (in
/// place of the residuals).
type LsState = IterState<Vec<f64>, (), (), (), Normal, f64>;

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
    O: argmin::core::Operator<Param = Vec<f64>, Output = Normal>
        + argmin::core::Jacobian<Param = Vec<f64>, Jacobian = Normal>,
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

fn clamp(x: &[f64], lower: &[f64], upper: &[f64]) -> Vec<f64> {
    x.iter()
        .zip(lower.iter().zip(upper))
        .map(|(v, (lo, hi))| v.clamp(*lo, *hi))
        .collect()
}

/// Starting points for `starts` runs: the given one, the best of a seeded particle swarm over
/// the search box (argmin's ParticleSwarm), then points of a Halton sequence in the box.
fn starting_points(
    problem: &Problem<'_>,
    x0: &[f64],
    (lo, hi): (&[f64], &[f64]),
    starts: usize,
) -> Result<Vec<Vec<f64>>, Fatal> {
    let mut out = vec![x0.to_vec()];
    if starts < 2 {
        return Ok(out);
    }
    let swarm = ParticleSwarm::new((lo.to_vec(), hi.to_vec()), 20)
        .with_rng_generator(rand::rngs::StdRng::seed_from_u64(2010));
    let run = Executor::new(Ls(problem), swarm)
        .configure(|s| s.max_iters(30))
        .run()
        .map_err(|e| Fatal::runtime(format!("particle swarm: {e}")))?;
    if let Some(best) = run.state().get_best_param() {
        out.push(best.position.clone());
    }
    let primes = [2u32, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37];
    let mut k = 1u32;
    while out.len() < starts {
        let x: Vec<f64> = (0..x0.len())
            .map(|d| {
                let (mut f, mut r, mut i) = (1.0, 0.0, k);
                let b = primes[d % primes.len()];
                while i > 0 {
                    f /= f64::from(b);
                    r += f * f64::from(i % b);
                    i /= b;
                }
                lo[d] + r * (hi[d] - lo[d])
            })
            .collect();
        out.push(x);
        k += 1;
    }
    Ok(out)
}

/// The box the global starts search: the bounds, narrowed to a decade either side of the
/// starting value where the bounds are wider.
fn search_box(x0: &[f64], lower: &[f64], upper: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let mut lo = Vec::new();
    let mut hi = Vec::new();
    for ((&x, &l), &u) in x0.iter().zip(lower).zip(upper) {
        if u - l <= 10.0 {
            lo.push(l);
            hi.push(u);
        } else {
            let s = x.abs().max(1e-3);
            lo.push((s / 10.0).max(l));
            hi.push((s * 10.0).min(u));
        }
    }
    (lo, hi)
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
    let source = match model {
        Model::Cal(m) => {
            let (name, text, func) = m.source();
            Some((name.to_owned(), text.to_owned(), func.to_owned()))
        }
        Model::Trans(_) => None,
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
        Some((name, text, func)) => {
            let model = crate::fit::compiled::Model {
                name,
                text,
                func,
                nreals: setup.start.len(),
                derivs: &free,
                stage: true,
            };
            let (p, g, w) = Staged::prepare_beside(&model, (geometry, weights));
            (Some(p), g, w)
        }
        None => (None, geometry(), weights()),
    };
    // The model, to interpret it if the whole program cannot be compiled after all.
    let mut spare = None;
    // Both are there for a .cal model (and only then).
    let (engine, mut derivatives) = match (model, prepared.zip(lights)) {
        (Model::Cal(m), Some((prepared, lights))) => {
            match prepared.and_then(|p| p.finish(&geometry, lights)) {
                Ok(s) => {
                    spare = Some(&mut **m);
                    (
                        Engine::Compiled(Box::new(s)),
                        "exact (forward-mode derivatives of the .cal model, compiled by the JIT, \
                     what the parameters do not change computed once per sample)"
                            .to_owned(),
                    )
                }
                Err(why) => (
                    Engine::Interp(m),
                    format!("central differences, interpreted ({why})"),
                ),
            }
        }
        (Model::Trans(v), _) => (Engine::Trans(*v), "exact (trans's own formula)".to_owned()),
        (Model::Cal(m), None) => (
            Engine::Interp(m),
            "central differences, interpreted".to_owned(),
        ),
    };
    let problem = Problem {
        engine: RefCell::new(engine),
        geometry,
        data: DVector::from_iterator(pts.len(), pts.iter().map(|p| p.btdf)),
        weights: DVector::from_vec(weights),
        template: clamp(&setup.start, &setup.lower, &setup.upper),
        free: free.clone(),
        lower: setup.lower.clone(),
        upper: setup.upper.clone(),
        last: RefCell::new(None),
        evaluations: Cell::new(0),
    };
    let lower: Vec<f64> = free.iter().map(|&i| setup.lower[i]).collect();
    let upper: Vec<f64> = free.iter().map(|&i| setup.upper[i]).collect();
    let x0: Vec<f64> = free.iter().map(|&i| problem.template[i]).collect();
    let (mut best, mut cost, mut iterations) = (x0.clone(), f64::INFINITY, 0);
    let mut starts = Vec::new();
    let bounds = (&lower[..], &upper[..]);
    if free.is_empty() {
        cost = problem.normal(&x0, false)?.cost;
    } else {
        let (lo, hi) = search_box(&x0, &lower, &upper);
        let points = starting_points(&problem, &x0, (&lo, &hi), setup.starts.max(1))?;
        let n = points.len();
        for (k, x) in points.into_iter().enumerate() {
            let (p, c, it) = descend(&problem, &x, bounds, setup.max_iterations)?;
            if c < cost {
                (best, cost, iterations) = (p, c, it);
            }
            starts.push((x, c));
            progress(k + 1, n);
        }
    }
    // The model and its derivatives at the result (where the fit evaluated last, as a rule).
    let (mut ne, mut f) = problem.at(&best, true)?;
    let mut a = problem.reals(&best);
    // Staging computes parts of the model where the program would not (the other side of an
    // `if`); where that changes the result (an error flag), fit again without it.
    let staged_ok = match &mut *problem.engine.borrow_mut() {
        Engine::Compiled(s) => s.check_values(&a, f.as_slice(), &problem.geometry)?,
        _ => true,
    };
    if !staged_ok && let Some((name, text, func)) = &source {
        let whole = Staged::new(
            name,
            text,
            func,
            setup.start.len(),
            &problem.geometry,
            &free,
            false,
        );
        *problem.engine.borrow_mut() = match (whole, spare.take()) {
            (Ok(s), _) => {
                derivatives = "exact (forward-mode derivatives of the .cal model, compiled by \
                               the JIT; computing the geometry once per sample changed the \
                               model's error flags here, so it runs whole at every evaluation)"
                    .to_owned();
                Engine::Compiled(Box::new(s))
            }
            (Err(why), Some(m)) => {
                derivatives = format!("central differences, interpreted ({why})");
                Engine::Interp(m)
            }
            (Err(why), None) => return Err(Fatal::runtime(why)),
        };
        *problem.last.borrow_mut() = None;
        let start = best.clone();
        (best, cost, iterations) = descend(&problem, &start, bounds, setup.max_iterations)?;
        a = problem.reals(&best);
        (ne, f) = problem.at(&best, true)?;
    }
    let (params, correlations, unidentified) = statistics(&a, pts, setup, &free, cost, &ne.jtj);
    // The seed's error measure, whatever was minimised, over all and per incidence, with the
    // direct-hemispherical transmittance and reflectance of data and model: one pass.
    let (mut cos_in, mut cos_out) = (Cosine::new(), Cosine::new());
    let mut total = 0.0;
    let mut per_incidence: Vec<Incidence> = Vec::new();
    let mut i = 0;
    for (k, p) in pts.iter().enumerate() {
        let same = |e: &Incidence| e.theta_in == p.theta_in && e.phi_in == p.phi_in;
        // Points come grouped by incidence: the one before's is the first guess.
        i = match per_incidence
            .get(i)
            .filter(|e| same(e))
            .map(|_| i)
            .or_else(|| per_incidence.iter().position(same))
        {
            Some(i) => i,
            None => {
                per_incidence.push(Incidence {
                    theta_in: p.theta_in,
                    phi_in: p.phi_in,
                    points: 0,
                    rms: 0.0,
                    tau_data: 0.0,
                    tau_model: 0.0,
                    rho_data: 0.0,
                    rho_model: 0.0,
                });
                per_incidence.len() - 1
            }
        };
        let r = (p.btdf - f[k]) * cos_in.of(p.theta_in);
        total += r * r;
        let e = &mut per_incidence[i];
        e.points += 1;
        e.rms += r * r;
        let w = cos_out.of(p.theta_out).abs() * omega[k];
        if is_reflection(p) {
            e.rho_data += p.btdf * w;
            e.rho_model += f[k] * w;
        } else {
            e.tau_data += p.btdf * w;
            e.tau_model += f[k] * w;
        }
    }
    #[allow(clippy::cast_precision_loss)]
    let rms = (total / pts.len() as f64).sqrt();
    for e in &mut per_incidence {
        #[allow(clippy::cast_precision_loss)]
        let m = e.points as f64;
        e.rms = (e.rms / m).sqrt();
    }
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
    })
}

/// Whether a point is on the light's side of the sample (a reflection sample).
pub fn is_reflection(p: &Point) -> bool {
    (p.theta_out < 90.0) == (p.theta_in < 90.0)
}

/// One Levenberg–Marquardt run from `x` under argmin: the best point, its cost, iterations.
fn descend(
    problem: &Problem<'_>,
    x: &[f64],
    (lower, upper): (&[f64], &[f64]),
    max_iterations: usize,
) -> Result<(Vec<f64>, f64, usize), Fatal> {
    let solver = LevenbergMarquardt::new(lower.to_vec(), upper.to_vec());
    let run = Executor::new(Ls(problem), solver)
        .configure(|s| s.param(x.to_vec()).max_iters(max_iterations as u64))
        .run()
        .map_err(|e| Fatal::runtime(e.to_string()))?;
    let state = run.state();
    let p = state
        .get_best_param()
        .cloned()
        .unwrap_or_else(|| x.to_vec());
    Ok((
        p,
        state.get_best_cost(),
        usize::try_from(state.get_iter()).unwrap_or(usize::MAX),
    ))
}

/// cos of an angle (degrees), computed once for a run of equal angles (samples come grouped
/// by incidence and ring).
#[derive(Debug, Clone, Copy)]
struct Cosine(u64, f64);

impl Cosine {
    fn new() -> Cosine {
        Cosine(u64::MAX, 0.0)
    }

    fn of(&mut self, deg: f64) -> f64 {
        if deg.to_bits() != self.0 {
            *self = Cosine(deg.to_bits(), deg.to_radians().cos());
        }
        self.1
    }
}

/// cos of each angle (degrees), as [`Cosine`] computes them.
fn cosines(angles: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut c = Cosine::new();
    angles.map(|a| c.of(a)).collect()
}

/// The samples' geometries, as [`geometry`] makes them, reusing the sines and cosines of
/// the angles a sample shares with the one before (the same incidence, the same ring) and of
/// the azimuths a ring shares with the ring before (a scan's grid repeats them).
fn geometries(pts: &[Point], omega: f64) -> Vec<Geometry> {
    let trig = |deg: f64| {
        let r = deg.to_radians();
        (r.sin(), r.cos())
    };
    let mut polar = (u64::MAX, (0.0, 0.0));
    // The azimuths of the ring before and of this one, by position: (bits, (sin, cos)).
    type Ring = Vec<(u64, (f64, f64))>;
    let (mut before, mut ring): (Ring, Ring) = (Vec::new(), Vec::new());
    let mut light = (u64::MAX, u64::MAX, [0.0; 3]);
    pts.iter()
        .map(|p| {
            if (p.theta_in.to_bits(), p.phi_in.to_bits()) != (light.0, light.1) {
                light = (
                    p.theta_in.to_bits(),
                    p.phi_in.to_bits(),
                    direction(p.theta_in, p.phi_in),
                );
                polar.0 = u64::MAX;
            }
            if p.theta_out.to_bits() != polar.0 {
                polar = (p.theta_out.to_bits(), trig(p.theta_out));
                std::mem::swap(&mut before, &mut ring);
                ring.clear();
            }
            let bits = p.phi_out.to_bits();
            let same = |e: &&(u64, (f64, f64))| e.0 == bits;
            let known = before
                .get(ring.len())
                .filter(same)
                .or_else(|| ring.last().filter(same))
                .map(|e| e.1);
            let (sp, cp) = known.unwrap_or_else(|| trig(p.phi_out));
            ring.push((bits, (sp, cp)));
            // As `direction`: (sin θ cos φ, sin θ sin φ, cos θ).
            let (st, ct) = polar.1;
            Geometry {
                normal: [0.0, 0.0, 1.0],
                light: light.2,
                view: [-(st * cp), -(st * sp), -ct],
                omega,
            }
        })
        .collect()
}

/// A sample's geometry: the light at (θi, φi), the viewer along (θo, φo).
pub fn geometry(p: &Point, omega: f64) -> Geometry {
    Geometry {
        normal: [0.0, 0.0, 1.0],
        light: direction(p.theta_in, p.phi_in),
        view: direction(p.theta_out, p.phi_out).map(|c| -c),
        omega,
    }
}

type Stats = (Vec<Param>, Vec<(usize, usize, f64)>, Vec<String>);

/// Standard errors and correlations from (JᵀJ)⁻¹·s², and what the data cannot determine.
fn statistics(
    a: &[f64],
    pts: &[Point],
    setup: &Setup,
    free: &[usize],
    cost: f64,
    jtj: &DMatrix<f64>,
) -> Stats {
    let mut params: Vec<Param> = a
        .iter()
        .zip(&setup.free)
        .map(|(&v, &f)| Param {
            value: v,
            stderr: None,
            free: f,
        })
        .collect();
    let mut correlations = Vec::new();
    let mut unidentified = Vec::new();
    if free.is_empty() {
        return (params, correlations, unidentified);
    }
    let dof = pts.len().saturating_sub(free.len()).max(1);
    #[allow(clippy::cast_precision_loss)]
    let s2 = cost / dof as f64;
    let svd = jtj.clone().svd(false, false);
    let (smax, smin) = (svd.singular_values.max(), svd.singular_values.min());
    let singular = smin.is_nan() || smin <= smax * 1e-10;
    let inverse = if singular {
        None
    } else {
        jtj.clone().try_inverse()
    };
    match inverse {
        Some(inv) => {
            for (c, &i) in free.iter().enumerate() {
                params[i].stderr = Some((inv[(c, c)] * s2).max(0.0).sqrt());
            }
            for (c1, &i1) in free.iter().enumerate() {
                for (c2, &i2) in free.iter().enumerate().skip(c1 + 1) {
                    let rho = inv[(c1, c2)] / (inv[(c1, c1)] * inv[(c2, c2)]).sqrt();
                    correlations.push((i1, i2, rho));
                    if rho.abs() > 0.999 {
                        unidentified.push(format!(
                            "A{} and A{} are correlated at {rho:.4}: the data determine a combination of them, not each",
                            i1 + 1,
                            i2 + 1
                        ));
                    }
                }
            }
        }
        None => unidentified.push(format!(
            "JᵀJ is singular (condition {:.3e}): the free parameters are not all determined by these data",
            smax / smin.max(f64::MIN_POSITIVE)
        )),
    }
    (params, correlations, unidentified)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::synth::{Plan, Source, synth};

    #[test]
    fn normal_equations_are_those_of_the_residuals() {
        // More samples than a block, and a last block that is not full.
        let n = 2 * BLOCK + 37;
        #[allow(clippy::cast_precision_loss)]
        let x = |k: usize| k as f64 / n as f64;
        let data: Vec<f64> = (0..n).map(|k| (3.0 * x(k)).sin()).collect();
        let weights: Vec<f64> = (0..n).map(|k| 0.5 + x(k)).collect();
        let f: Vec<f64> = (0..n).map(|k| x(k) * x(k)).collect();
        let df = DMatrix::from_fn(n, 2, |k, c| if c == 0 { x(k) } else { (x(k)).exp() });
        let ne = Normal::of(&data, &weights, &f, &df);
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
        let any = Normal::block_any(&data, &weights, &f, &d[..4]);
        let four = Normal::block(&data, &weights, &f, &d[..4]);
        assert_eq!(any.cost.to_bits(), four.cost.to_bits());
        assert_eq!(any.jtj, four.jtj);
        assert_eq!(any.jtr, four.jtr);
        let five = Normal::block(&data, &weights, &f, &d);
        assert_eq!(five.jtj.view((0, 0), (4, 4)), four.jtj);
        // Without derivatives: the cost alone.
        let ne = Normal::of(&weights, &weights, &weights, &DMatrix::zeros(0, 0));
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
            source: Source::Trans(TransVersion::Head),
            params: truth.to_vec(),
            thetas: vec![0.0, 20.0, 40.0],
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
        };
        fit(
            &mut Model::Trans(TransVersion::Head),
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
            source: Source::Trans(TransVersion::Head),
            params: truth,
            thetas: vec![0.0, 30.0],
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
        };
        let out = fit(
            &mut Model::Trans(TransVersion::Head),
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
