//! `radcal eval`: the BSDF a material applies, as rtrace renders it, tabulated over a grid of
//! outgoing directions for each incidence asked, so that a material made anywhere can be
//! tabulated, compared and snapshot-tested.
//!
//! The grid, the geometry and the checks are `radcal synth`'s ([`super::synth`]); eval adds
//! the incidence azimuths and the choice of hemisphere, and gives the BSDF itself (no noise).

use super::synth::{
    azimuths, check_azimuth, check_incidence, check_omega_grid, check_reals, check_samples,
    grey_bsdf, rings,
};
use crate::calc::Fatal;
use crate::data::{Kind, Sample, Scan, Side};
use crate::material::{Source, direction};

/// Which outgoing hemispheres to tabulate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hemisphere {
    /// The light's side, θo in (0, 90).
    Reflection,
    /// The far side, θo in (90, 180].
    Transmission,
    /// Both: reflection, then transmission.
    Both,
}

impl Hemisphere {
    /// The hemisphere `--hemisphere` names (`reflection`, `transmission` or `both`).
    pub fn parse(name: &str) -> Option<Hemisphere> {
        match name {
            "reflection" => Some(Hemisphere::Reflection),
            "transmission" => Some(Hemisphere::Transmission),
            "both" => Some(Hemisphere::Both),
            _ => None,
        }
    }

    /// The default for a material: both for one that transmits, reflection otherwise.
    pub fn of(source: &Source) -> Hemisphere {
        if source.transmits() {
            Hemisphere::Both
        } else {
            Hemisphere::Reflection
        }
    }

    /// Its sides, in the order they are tabulated.
    pub fn sides(self) -> &'static [Side] {
        match self {
            Hemisphere::Reflection => &[Side::Reflection],
            Hemisphere::Transmission => &[Side::Transmission],
            Hemisphere::Both => &[Side::Reflection, Side::Transmission],
        }
    }
}

/// What to tabulate.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The material's model.
    pub source: Source,
    /// The material's real arguments.
    pub params: Vec<f64>,
    /// Polar angles of incidence, degrees, in [0, 90).
    pub thetas: Vec<f64>,
    /// Azimuths of incidence, degrees, finite and in [−360, 360] (every θ at each φ).
    pub phis: Vec<f64>,
    /// Grid step of the outgoing directions, degrees (synth's grid: polar angles at the
    /// centres of the cells, azimuths 0, step, ... below 360).
    pub grid: f64,
    /// Solid angle of the source, sr.
    pub omega: f64,
    /// The outgoing hemispheres.
    pub hemisphere: Hemisphere,
}

/// The incidences of `plan`, θ by θ and each at every φ, checked: each angle in range, and
/// none given twice.
fn incidences(plan: &Plan) -> Result<Vec<(f64, f64)>, Fatal> {
    if plan.thetas.is_empty() || plan.phis.is_empty() {
        return Err(Fatal::runtime("no incidence: give --thetas (and --phis)"));
    }
    let mut all: Vec<(f64, f64)> = Vec::new();
    for &ti in &plan.thetas {
        check_incidence(ti)?;
        for &pi in &plan.phis {
            check_azimuth(pi)?;
            if all.contains(&(ti, pi)) {
                return Err(Fatal::runtime(format!(
                    "incidence ({ti}, {pi}) is given twice"
                )));
            }
            all.push((ti, pi));
        }
    }
    Ok(all)
}

/// The BSDF (1/sr, the grey mean of the channels) the material of `plan` applies: one scan of
/// [`Kind::Bsdf`] per incidence and hemisphere, θi by θi, each at every φi, each
/// incidence's hemispheres in [`Hemisphere::sides`]'s order. Light comes from
/// [`direction`]`(θi, φi)`; the outgoing directions are synth's grid over the full circle
/// of azimuths. A hemisphere a material does not send light into is tabulated as zeros.
pub fn eval(plan: &Plan) -> Result<Vec<Scan>, Fatal> {
    check_omega_grid(plan.omega, plan.grid)?;
    let incidences = incidences(plan)?;
    let sides = plan.hemisphere.sides();
    check_samples(plan.grid, sides.len().saturating_mul(incidences.len()))?;
    check_reals(&plan.source, &plan.params)?;
    let mut model = plan.source.load(plan.params.clone())?;
    let name = plan.source.label();
    let params: Vec<String> = plan.params.iter().map(f64::to_string).collect();
    let phis = azimuths(plan.grid);
    let mut scans = Vec::new();
    for (ti, pi) in incidences {
        let light = direction(ti, pi);
        for &side in sides {
            let mut samples = Vec::new();
            for to in rings(plan.grid, side) {
                for &po in &phis {
                    let value = grey_bsdf(&mut model, &plan.params, light, (to, po), plan.omega)?;
                    samples.push(Sample {
                        theta: to,
                        phi: po,
                        value,
                        line: 0,
                    });
                }
            }
            scans.push(Scan {
                file: format!("{name} at ({ti}, {pi})"),
                kind: Kind::Bsdf,
                theta_in: ti,
                phi_in: pi,
                up_phi: 0.0,
                sample_name: Some(format!("radcal eval {name} {}", params.join(" "))),
                metadata: Vec::new(),
                samples,
            });
        }
    }
    Ok(scans)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::Builtin;

    fn plastic(thetas: &[f64], phis: &[f64], grid: f64) -> Plan {
        Plan {
            source: Source::Builtin(Builtin::Plastic),
            params: vec![0.5, 0.5, 0.5, 0.05, 0.1],
            thetas: thetas.to_vec(),
            phis: phis.to_vec(),
            grid,
            omega: 1e-5,
            hemisphere: Hemisphere::Reflection,
        }
    }

    #[test]
    fn the_peak_follows_the_azimuth_of_incidence() {
        let scans = eval(&plastic(&[30.0], &[0.0, 60.0], 20.0)).unwrap();
        assert_eq!(scans.len(), 2);
        for (scan, phi) in scans.iter().zip([0.0, 60.0]) {
            assert_eq!((scan.theta_in, scan.phi_in), (30.0, phi));
            assert_eq!(scan.samples.len(), 4 * 18);
            let peak = scan
                .samples
                .iter()
                .max_by(|a, b| a.value.total_cmp(&b.value))
                .unwrap();
            // The mirror direction: θo = θi, φo = φi + 180.
            assert_eq!((peak.theta, peak.phi), (30.0, phi + 180.0), "{peak:?}");
        }
    }

    #[test]
    fn an_opaque_material_transmits_zeros_and_bad_plans_are_refused() {
        let both = Plan {
            hemisphere: Hemisphere::Both,
            ..plastic(&[0.0], &[0.0], 30.0)
        };
        let scans = eval(&both).unwrap();
        assert_eq!(scans.len(), 2);
        assert!(
            scans[1]
                .samples
                .iter()
                .all(|s| s.value == 0.0 && s.theta > 90.0)
        );
        assert!(
            scans[0]
                .samples
                .iter()
                .all(|s| s.value > 0.0 && s.theta < 90.0)
        );
        let message = |p: &Plan| eval(p).unwrap_err().to_string();
        assert!(message(&plastic(&[90.0], &[0.0], 30.0)).contains("it must be in [0, 90)"));
        assert!(message(&plastic(&[0.0], &[f64::NAN], 30.0)).contains("azimuth of incidence"));
        assert!(message(&plastic(&[0.0, 0.0], &[0.0], 30.0)).contains("given twice"));
        assert!(message(&plastic(&[0.0], &[0.0], 0.0)).contains("--grid 0"));
        assert!(message(&plastic(&[0.0], &[0.0], 0.01)).contains("samples, more than"));
        assert!(message(&plastic(&[], &[0.0], 30.0)).contains("no incidence"));
        let short = Plan {
            params: vec![0.5; 4],
            ..plastic(&[0.0], &[0.0], 30.0)
        };
        assert!(message(&short).contains("takes 5 real arguments, not 4"));
    }
}
