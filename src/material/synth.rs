//! `radcal synth`: synthetic goniophotometer scans from a model, for tests and examples.

use crate::calc::Fatal;
use crate::data::{Kind, Sample, Scan};
use crate::material::{Geometry, Model, Source, direction};

/// What to sample and how.
pub struct Plan {
    /// The model that makes the values.
    pub source: Source,
    /// The material's real arguments.
    pub params: Vec<f64>,
    /// Angles of incidence, degrees.
    pub thetas: Vec<f64>,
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
    if !(plan.omega > 0.0 && plan.omega <= std::f64::consts::TAU) {
        return Err(Fatal::runtime(format!(
            "--omega {}: a source's solid angle is in (0, 2 pi] sr",
            plan.omega
        )));
    }
    if !(plan.grid > 0.0 && plan.grid <= 90.0) {
        return Err(Fatal::runtime(format!(
            "--grid {}: it must be in (0, 90] degrees",
            plan.grid
        )));
    }
    // Counted before a sample is made: the rings of one hemisphere (two with reflection)
    // times the azimuths, for each incidence.
    // A material that does not transmit is sampled in reflection alone.
    let transmits = plan.source.transmits();
    let halves = if plan.reflection && transmits { 2 } else { 1 };
    let samples = crate::data::cells(90.0, plan.grid)
        .saturating_mul(crate::data::cells(360.0, plan.grid))
        .saturating_mul(halves)
        .saturating_mul(plan.thetas.len());
    if samples > crate::data::MAX_GRID {
        return Err(Fatal::runtime(format!(
            "--grid {}: {samples} samples, more than the {} a synthetic scan may have",
            plan.grid,
            crate::data::MAX_GRID
        )));
    }
    let wants = match &plan.source {
        Source::Builtin(b) => Some(b.nreals()),
        Source::Aniso { kind, .. } => Some(kind.nreals()),
        Source::Cal { .. } => None,
    };
    if let Some(n) = wants.filter(|&n| n != plan.params.len()) {
        return Err(Fatal::runtime(format!(
            "{} takes {n} real arguments, not {}",
            plan.source.rad_type(),
            plan.params.len()
        )));
    }
    let mut model = plan.source.load(plan.params.clone())?;
    let mut rng = Rng(plan.seed);
    let mut scans = Vec::new();
    for &ti in &plan.thetas {
        if !(0.0..90.0).contains(&ti) {
            return Err(Fatal::runtime(format!(
                "angle of incidence {ti}: it must be in [0, 90)"
            )));
        }
        let light = direction(ti, 0.0);
        let mut samples = Vec::new();
        let mut polar = Vec::new();
        let mut to = 90.0 + plan.grid / 2.0;
        while to <= 180.0 && transmits {
            polar.push(to);
            to += plan.grid;
        }
        if plan.reflection || !transmits {
            let mut to = plan.grid / 2.0;
            while to < 90.0 {
                polar.push(to);
                to += plan.grid;
            }
        }
        for to in polar {
            let mut po = 0.0;
            while po < 360.0 {
                let out = direction(to, po);
                let g = Geometry {
                    normal: [0.0, 0.0, 1.0],
                    light,
                    view: out.map(|c| -c),
                    omega: plan.omega,
                };
                let btdf = match &mut model {
                    Model::Builtin(b) => b.bsdf(&plan.params, &g),
                    Model::Aniso(m) => m.bsdf(&plan.params, &g)?,
                    Model::Cal(m) => m.bsdf(&g)?,
                };
                let grey = (btdf[0] + btdf[1] + btdf[2]) / 3.0;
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
                po += plan.grid;
            }
        }
        let name = plan.source.label();
        let params: Vec<String> = plan.params.iter().map(f64::to_string).collect();
        scans.push(Scan {
            file: format!("{name} at {ti}"),
            kind: Kind::Dsf,
            theta_in: ti,
            phi_in: 0.0,
            up_phi: 0.0,
            sample_name: Some(format!("radcal synth {name} {}", params.join(" "))),
            metadata: Vec::new(),
            samples,
        });
    }
    Ok(scans)
}
