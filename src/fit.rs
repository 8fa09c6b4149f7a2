//! Fitting a BTDF model to measured samples (issue 6, first version): the seed's objective
//! Σ((data − model)·cos θi)², a bounded Levenberg–Marquardt on nalgebra with a central
//! finite-difference Jacobian, standard errors and correlations from JᵀJ, and the warning the
//! seed's data calls for: parameters the data cannot tell apart.

use crate::calc::Fatal;
use crate::data::{Scan, Side};
use crate::model::{CalModel, Geometry, TransVersion, direction, trans_btdf};
use nalgebra::{DMatrix, DVector};

/// One measured direction: incidence and outgoing angles in degrees, the BTDF (1/sr).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub theta_in: f64,
    pub phi_in: f64,
    pub theta_out: f64,
    pub phi_out: f64,
    pub btdf: f64,
}

/// The transmission samples of calibrated scans as BTDF points (samples at exactly 90° have
/// no BTDF and are left out; raw scans are refused).
pub fn points(scans: &[Scan]) -> Result<Vec<Point>, Fatal> {
    let mut out = Vec::new();
    for s in scans {
        let dsf = s.to_dsf().map_err(|e| Fatal::runtime(e.to_string()))?;
        for p in dsf.hemisphere(Side::Transmission) {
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

impl Model {
    /// The grey BTDF for a point with real arguments `a` (the mean of the three channels).
    pub fn eval(&mut self, a: &[f64], p: &Point, omega: f64) -> Result<f64, Fatal> {
        let g = Geometry {
            normal: [0.0, 0.0, 1.0],
            light: direction(p.theta_in, p.phi_in),
            view: direction(p.theta_out, p.phi_out).map(|c| -c),
            omega,
        };
        let v = match self {
            Model::Trans(version) => {
                let args: [f64; 7] =
                    a.get(..7).and_then(|s| s.try_into().ok()).ok_or_else(|| {
                        Fatal::runtime(format!("trans takes 7 real arguments, not {}", a.len()))
                    })?;
                trans_btdf(&args, *version, &g)
            }
            Model::Cal(m) => {
                m.reals_mut().clone_from(&a.to_vec());
                m.btdf(&g)?
            }
        };
        Ok((v[0] + v[1] + v[2]) / 3.0)
    }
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

    /// The weight of each point.
    pub fn weights(self, pts: &[Point]) -> Vec<f64> {
        let cos_in = |p: &Point| p.theta_in.to_radians().cos();
        match self {
            Objective::Seed => pts.iter().map(cos_in).collect(),
            Objective::Ngan => {
                let omega = solid_angles(pts);
                pts.iter()
                    .zip(omega)
                    .map(|(p, w)| cos_in(p) * w.sqrt())
                    .collect()
            }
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
    v.sort_by(f64::total_cmp);
    v.dedup();
    let mut gaps: Vec<f64> = v.windows(2).map(|w| w[1] - w[0]).collect();
    gaps.sort_by(f64::total_cmp);
    gaps.get(gaps.len() / 2).copied()
}

/// The solid angle (sr) each sample stands for: per incidence, a cell of sin θ·Δθ·Δφ, with Δθ
/// the median gap between the outgoing polar angles and Δφ the ring's share of its azimuths
/// (a cap of radius Δθ/2 at the pole).
pub fn solid_angles(pts: &[Point]) -> Vec<f64> {
    let mut out = vec![0.0; pts.len()];
    let mut incidences: Vec<(f64, f64)> = Vec::new();
    for p in pts {
        if !incidences.contains(&(p.theta_in, p.phi_in)) {
            incidences.push((p.theta_in, p.phi_in));
        }
    }
    for inc in incidences {
        let idx: Vec<usize> = (0..pts.len())
            .filter(|&k| (pts[k].theta_in, pts[k].phi_in) == inc)
            .collect();
        let dtheta = median_gap(idx.iter().map(|&k| pts[k].theta_out).collect())
            .unwrap_or(1.0)
            .to_radians();
        for &k in &idx {
            let t = pts[k].theta_out;
            let ring: Vec<f64> = idx
                .iter()
                .filter(|&&j| pts[j].theta_out == t)
                .map(|&j| pts[j].phi_out)
                .collect();
            let sin = t.to_radians().sin().abs();
            out[k] = if sin < 1e-9 {
                std::f64::consts::PI * (dtheta / 2.0).powi(2) / ring.len() as f64
            } else {
                let span = ring.iter().copied().fold(f64::NEG_INFINITY, f64::max)
                    - ring.iter().copied().fold(f64::INFINITY, f64::min);
                let dphi = if span > 300.0 || ring.len() < 2 {
                    std::f64::consts::TAU / ring.len() as f64
                } else {
                    median_gap(ring).unwrap_or(1.0).to_radians()
                };
                sin * dtheta * dphi
            };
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
    /// Per angle of incidence: (θi, number of points, RMS).
    pub per_incidence: Vec<(f64, usize, f64)>,
    /// Correlations between free parameters (indices into `params`).
    pub correlations: Vec<(usize, usize, f64)>,
    /// Free parameters the data cannot separate, with why.
    pub unidentified: Vec<String>,
    pub iterations: usize,
    pub points: usize,
}

/// The weighted residuals w_k·(data_k − model_k).
fn residuals(
    model: &mut Model,
    a: &[f64],
    pts: &[Point],
    (weights, omega): (&[f64], f64),
) -> Result<DVector<f64>, Fatal> {
    let mut r = DVector::zeros(pts.len());
    for (k, p) in pts.iter().enumerate() {
        r[k] = (p.btdf - model.eval(a, p, omega)?) * weights[k];
    }
    Ok(r)
}

/// Fits by bounded Levenberg–Marquardt (values are clamped into their bounds at each step).
pub fn fit(model: &mut Model, pts: &[Point], setup: &Setup) -> Result<Outcome, Fatal> {
    if pts.is_empty() {
        return Err(Fatal::runtime("no transmission samples to fit"));
    }
    let free: Vec<usize> = (0..setup.start.len()).filter(|&i| setup.free[i]).collect();
    let weights = setup.objective.weights(pts);
    let w = (&weights[..], setup.omega);
    let mut a = setup.start.clone();
    let clamp = |a: &mut Vec<f64>| {
        for (x, (lo, hi)) in a.iter_mut().zip(setup.lower.iter().zip(&setup.upper)) {
            *x = x.clamp(*lo, *hi);
        }
    };
    clamp(&mut a);
    let jacobian = |model: &mut Model, a: &[f64]| -> Result<DMatrix<f64>, Fatal> {
        let mut j = DMatrix::zeros(pts.len(), free.len());
        for (c, &i) in free.iter().enumerate() {
            let h = 1e-6 * a[i].abs().max(1e-3);
            let (mut up, mut dn) = (a.to_vec(), a.to_vec());
            up[i] = (a[i] + h).min(setup.upper[i]);
            dn[i] = (a[i] - h).max(setup.lower[i]);
            let (ru, rd) = (
                residuals(model, &up, pts, w)?,
                residuals(model, &dn, pts, w)?,
            );
            j.set_column(c, &((ru - rd) / (up[i] - dn[i])));
        }
        Ok(j)
    };
    let mut r = residuals(model, &a, pts, w)?;
    let mut cost = r.norm_squared();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    while iterations < setup.max_iterations && !free.is_empty() {
        iterations += 1;
        let j = jacobian(model, &a)?;
        let jtj = j.transpose() * &j;
        let g = j.transpose() * &r;
        let mut improved = false;
        for _ in 0..12 {
            let mut m = jtj.clone();
            for d in 0..free.len() {
                m[(d, d)] += lambda * jtj[(d, d)].max(1e-12);
            }
            let Some(step) = m.lu().solve(&g) else { break };
            let mut trial = a.clone();
            for (c, &i) in free.iter().enumerate() {
                trial[i] -= step[c];
            }
            clamp(&mut trial);
            let rt = residuals(model, &trial, pts, w)?;
            let ct = rt.norm_squared();
            if ct < cost {
                let gain = (cost - ct) / cost.max(f64::MIN_POSITIVE);
                a = trial;
                r = rt;
                cost = ct;
                lambda = (lambda / 3.0).max(1e-12);
                improved = gain > 1e-12;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    let (params, correlations, unidentified) =
        statistics(model, &a, pts, setup, &free, cost, &jacobian)?;
    // The seed's error measure, whatever was minimised.
    let seed = Objective::Seed.weights(pts);
    let r = residuals(model, &a, pts, (&seed, setup.omega))?;
    #[allow(clippy::cast_precision_loss)]
    let rms = (r.norm_squared() / pts.len() as f64).sqrt();
    let mut per_incidence: Vec<(f64, usize, f64)> = Vec::new();
    for (k, p) in pts.iter().enumerate() {
        match per_incidence.iter_mut().find(|e| e.0 == p.theta_in) {
            Some(e) => {
                e.1 += 1;
                e.2 += r[k] * r[k];
            }
            None => per_incidence.push((p.theta_in, 1, r[k] * r[k])),
        }
    }
    for e in &mut per_incidence {
        #[allow(clippy::cast_precision_loss)]
        let m = e.1 as f64;
        e.2 = (e.2 / m).sqrt();
    }
    Ok(Outcome {
        params,
        rms_per_point: rms,
        cost,
        per_incidence,
        correlations,
        unidentified,
        iterations,
        points: pts.len(),
    })
}

type Stats = (Vec<Param>, Vec<(usize, usize, f64)>, Vec<String>);

/// The Jacobian of the residuals in the free parameters, at given reals.
type JacobianFn<'a> = dyn Fn(&mut Model, &[f64]) -> Result<DMatrix<f64>, Fatal> + 'a;

/// Standard errors and correlations from (JᵀJ)⁻¹·s², and what the data cannot determine.
fn statistics(
    model: &mut Model,
    a: &[f64],
    pts: &[Point],
    setup: &Setup,
    free: &[usize],
    cost: f64,
    jacobian: &JacobianFn<'_>,
) -> Result<Stats, Fatal> {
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
        return Ok((params, correlations, unidentified));
    }
    let j = jacobian(model, a)?;
    let jtj = j.transpose() * &j;
    let dof = pts.len().saturating_sub(free.len()).max(1);
    #[allow(clippy::cast_precision_loss)]
    let s2 = cost / dof as f64;
    let svd = jtj.clone().svd(false, false);
    let (smax, smin) = (svd.singular_values.max(), svd.singular_values.min());
    let singular = smin.is_nan() || smin <= smax * 1e-10;
    let inverse = if singular { None } else { jtj.try_inverse() };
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
    Ok((params, correlations, unidentified))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{Plan, Source, synth};

    #[test]
    fn recovers_trans_parameters_from_clean_synthetic_data() {
        let truth = vec![1.0, 1.0, 1.0, 0.0348859, 0.2070709, 0.8385432, 0.6247525];
        let plan = Plan {
            source: Source::Trans(TransVersion::Head),
            params: truth.clone(),
            thetas: vec![0.0, 20.0, 40.0],
            grid: 5.0,
            noise: 0.0,
            seed: 1,
            omega: 1e-5,
        };
        let pts = points(&synth(&plan).unwrap()).unwrap();
        // rspec is fixed: from transmission alone only trans*(1-rspec) is determined.
        let setup = Setup {
            start: vec![1.0, 1.0, 1.0, 0.0348859, 0.3, 0.6, 0.4],
            free: vec![false, false, false, false, true, true, true],
            lower: vec![0.0, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0],
            upper: vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0],
            omega: 1e-5,
            max_iterations: 100,
            objective: Objective::Seed,
        };
        let out = fit(&mut Model::Trans(TransVersion::Head), &pts, &setup).unwrap();
        for (i, (p, t)) in out.params.iter().zip(&truth).enumerate().skip(4) {
            let rel = (p.value - t).abs() / t;
            assert!(rel < 1e-4, "A{}: {} vs {t}", i + 1, p.value);
        }
        assert!(out.rms_per_point < 1e-6);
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
        };
        let out = fit(&mut Model::Trans(TransVersion::Head), &pts, &setup).unwrap();
        assert!(
            !out.unidentified.is_empty(),
            "A4 and A6 only appear as A6*(1-A4)"
        );
    }
}
