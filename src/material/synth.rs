//! `radcal synth`: synthetic goniophotometer scans from a model, for tests and examples.
//!
//! Its checks and its grid of outgoing directions are also `radcal eval`'s
//! ([`super::eval`]).

use crate::calc::Fatal;
use crate::data::{Kind, Sample, Scan, Side};
use crate::material::{Geometry, Model, Source, direction};

/// What to sample and how.
pub struct Plan {
    /// The model that makes the values.
    pub source: Source,
    /// The material's real arguments.
    pub params: Vec<f64>,
    /// Angles of incidence, degrees.
    pub thetas: Vec<f64>,
    /// Azimuths of incidence, degrees: each angle at each (none: 0 alone).
    pub phis: Vec<f64>,
    /// Grid step of the outgoing directions, degrees.
    pub grid: f64,
    /// Relative Gaussian noise on each value (0: none).
    pub noise: f64,
    /// The noise generator's seed (the same seed, the same scans).
    pub seed: u64,
    /// Solid angle of the source, sr.
    pub omega: f64,
    /// Whether to sample the reflection hemisphere too (after the transmission one).
    pub reflection: bool,
}

/// splitmix64, for reproducible noise.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        #[allow(clippy::cast_precision_loss)] // 53 bits and 2^53: both exact
        let u = ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64;
        u
    }

    /// A standard normal deviate (Box-Muller).
    fn gauss(&mut self) -> f64 {
        let u = self.next().max(f64::MIN_POSITIVE);
        let v = self.next();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// The source's solid angle and the grid step: (0, 2π] sr and (0, 90] degrees.
pub(crate) fn check_omega_grid(omega: f64, grid: f64) -> Result<(), Fatal> {
    if !(omega > 0.0 && omega <= std::f64::consts::TAU) {
        return Err(Fatal::runtime(format!(
            "--omega {omega}: a source's solid angle is in (0, 2 pi] sr"
        )));
    }
    if !(grid > 0.0 && grid <= 90.0) {
        return Err(Fatal::runtime(format!(
            "--grid {grid}: it must be in (0, 90] degrees"
        )));
    }
    Ok(())
}

/// The samples of `hemispheres` hemispheres of `grid`-degree cells (its rings times its
/// azimuths), counted before a sample is made: at most [`crate::data::MAX_GRID`].
pub(crate) fn check_samples(grid: f64, hemispheres: usize) -> Result<(), Fatal> {
    let samples = crate::data::cells(90.0, grid)
        .saturating_mul(crate::data::cells(360.0, grid))
        .saturating_mul(hemispheres);
    if samples > crate::data::MAX_GRID {
        return Err(Fatal::runtime(format!(
            "--grid {grid}: {samples} samples, more than the {} a synthetic scan may have",
            crate::data::MAX_GRID
        )));
    }
    Ok(())
}

/// A built-in takes exactly as many reals as its type does.
pub(crate) fn check_reals(source: &Source, params: &[f64]) -> Result<(), Fatal> {
    let wants = match source {
        Source::Builtin(b) => Some(b.nreals()),
        Source::Aniso { kind, .. } => Some(kind.nreals()),
        Source::Cal { .. } => None,
    };
    if let Some(n) = wants.filter(|&n| n != params.len()) {
        return Err(Fatal::runtime(format!(
            "{} takes {n} real arguments, not {}",
            source.rad_type(),
            params.len()
        )));
    }
    match source {
        Source::Builtin(b) => b.check(params),
        Source::Aniso { kind, .. } => kind.check(params),
        Source::Cal { .. } => Ok(()),
    }
    .map_err(Fatal::runtime)
}

/// An angle of incidence is on the front, in [0, 90) degrees.
pub(crate) fn check_incidence(theta: f64) -> Result<(), Fatal> {
    if (0.0..90.0).contains(&theta) {
        Ok(())
    } else {
        Err(Fatal::runtime(format!(
            "angle of incidence {theta}: it must be in [0, 90)"
        )))
    }
}

/// An azimuth of incidence is finite and in [−360, 360], as data files take it.
pub(crate) fn check_azimuth(phi: f64) -> Result<(), Fatal> {
    if (-360.0..=360.0).contains(&phi) {
        Ok(())
    } else {
        Err(Fatal::runtime(format!(
            "azimuth of incidence {phi}: it must be a number in [-360, 360]"
        )))
    }
}

/// The polar angles of the outgoing rings on one side, at the centres of `grid`-degree
/// cells: reflection in (0, 90), transmission in (90, 180].
pub(crate) fn rings(grid: f64, side: Side) -> Vec<f64> {
    let mut polar = Vec::new();
    match side {
        Side::Transmission => {
            let mut to = 90.0 + grid / 2.0;
            while to <= 180.0 {
                polar.push(to);
                to += grid;
            }
        }
        Side::Reflection => {
            let mut to = grid / 2.0;
            while to < 90.0 {
                polar.push(to);
                to += grid;
            }
        }
        Side::Grazing => {}
    }
    polar
}

/// The outgoing azimuths of a ring: 0, `grid`, ... below 360 degrees.
pub(crate) fn azimuths(grid: f64) -> Vec<f64> {
    let mut phis = Vec::new();
    let mut po = 0.0;
    while po < 360.0 {
        phis.push(po);
        po += grid;
    }
    phis
}

/// The grey (channel mean) BSDF `model` applies (its reals `params`) to light from `light`
/// seen from the outgoing direction (`theta`, `phi`), for a source of `omega` sr.
pub(crate) fn grey_bsdf(
    model: &mut Model,
    params: &[f64],
    light: [f64; 3],
    (theta, phi): (f64, f64),
    omega: f64,
) -> Result<f64, Fatal> {
    let out = direction(theta, phi);
    let g = Geometry {
        normal: [0.0, 0.0, 1.0],
        light,
        view: out.map(|c| -c),
        omega,
    };
    let bsdf = match model {
        Model::Builtin(b) => b.bsdf(params, &g),
        Model::Aniso(m) => m.bsdf(params, &g)?,
        Model::Cal(m) => m.bsdf(&g)?,
    };
    Ok((bsdf[0] + bsdf[1] + bsdf[2]) / 3.0)
}

/// One DSF scan per angle of incidence: the transmission hemisphere, and with
/// `plan.reflection` the reflection hemisphere after it (a material that does not transmit:
/// the reflection hemisphere alone).
pub fn synth(plan: &Plan) -> Result<Vec<Scan>, Fatal> {
    if !(plan.noise >= 0.0 && plan.noise.is_finite()) {
        return Err(Fatal::runtime(format!(
            "--noise {}: a relative deviation, 0 or more",
            plan.noise
        )));
    }
    check_omega_grid(plan.omega, plan.grid)?;
    // A material that does not transmit is sampled in reflection alone.
    let transmits = plan.source.transmits();
    let halves = if plan.reflection && transmits { 2 } else { 1 };
    check_samples(
        plan.grid,
        halves * plan.thetas.len().max(1) * plan.phis.len().max(1),
    )?;
    check_reals(&plan.source, &plan.params)?;
    let mut model = plan.source.load(plan.params.clone())?;
    let mut rng = Rng(plan.seed);
    let mut sides = Vec::new();
    if transmits {
        sides.push(Side::Transmission);
    }
    if plan.reflection || !transmits {
        sides.push(Side::Reflection);
    }
    let mut scans = Vec::new();
    let phis = if plan.phis.is_empty() {
        &[0.0][..]
    } else {
        &plan.phis[..]
    };
    for &pi in phis {
        check_azimuth(pi)?;
    }
    let incidences = phis
        .iter()
        .flat_map(|&pi| plan.thetas.iter().map(move |&ti| (ti, pi)));
    for (ti, pi) in incidences {
        check_incidence(ti)?;
        let light = direction(ti, pi);
        let mut samples = Vec::new();
        for &side in &sides {
            for to in rings(plan.grid, side) {
                for po in azimuths(plan.grid) {
                    let grey = grey_bsdf(&mut model, &plan.params, light, (to, po), plan.omega)?;
                    let mut dsf = grey * to.to_radians().cos().abs();
                    if plan.noise > 0.0 {
                        dsf *= 1.0 + plan.noise * rng.gauss();
                    }
                    samples.push(Sample {
                        theta: to,
                        phi: po,
                        value: dsf,
                        line: 0,
                    });
                }
            }
        }
        let name = plan.source.label();
        let params: Vec<String> = plan.params.iter().map(f64::to_string).collect();
        scans.push(Scan {
            file: format!("{name} at {ti}"),
            kind: Kind::Dsf,
            theta_in: ti,
            phi_in: pi,
            up_phi: 0.0,
            sample_name: Some(format!("radcal synth {name} {}", params.join(" "))),
            metadata: Vec::new(),
            samples,
        });
    }
    Ok(scans)
}
