//! The seed's pre-processing of raw scans: the beam's flux as the integral of an
//! unobstructed-beam measurement, then DSF = signal / flux (so BSDF = signal / (flux·|cos θout|)).

use super::{DataError, Kind, Scan, cell, cells};
use crate::util::num::count_f64;

/// Grid of the flux integral: fine in θ, where a beam is narrow.
const THETA_STEP: f64 = 0.25;
const PHI_STEP: f64 = 2.0;

/// The flux of an unobstructed beam: its scan's signal integrated over the sphere, as the
/// mean signal of each θ/φ cell times the cell's solid angle (cells without samples count 0).
pub fn beam_flux(beam: &Scan) -> Result<f64, DataError> {
    if beam.samples.is_empty() {
        return Err(DataError::new(
            &beam.file,
            0,
            None,
            "the beam scan has no samples",
        ));
    }
    let (nt, np) = (cells(180.0, THETA_STEP), cells(360.0, PHI_STEP));
    let mut sum = vec![0.0f64; nt * np];
    let mut count = vec![0u32; nt * np];
    for s in &beam.samples {
        let i = cell(s.theta, THETA_STEP, nt);
        let j = cell(s.phi.rem_euclid(360.0), PHI_STEP, np);
        sum[i * np + j] += s.value;
        count[i * np + j] += 1;
    }
    let mut flux = 0.0;
    for i in 0..nt {
        let (a, b) = (
            (count_f64(i) * THETA_STEP).to_radians(),
            (count_f64(i + 1) * THETA_STEP).min(180.0).to_radians(),
        );
        let omega = PHI_STEP.to_radians() * (a.cos() - b.cos());
        for j in 0..np {
            let k = i * np + j;
            if count[k] > 0 {
                flux += sum[k] / f64::from(count[k]) * omega;
            }
        }
    }
    if !(flux > 0.0 && flux.is_finite()) {
        return Err(DataError::new(
            &beam.file,
            0,
            None,
            format!("the beam's flux is {flux}: not a positive number"),
        ));
    }
    Ok(flux)
}

/// A raw scan normalised by a beam flux, as DSF (the signal over the flux).
pub fn normalise(raw: &Scan, flux: f64) -> Result<Scan, DataError> {
    if !raw.kind.is_raw() {
        return Err(DataError::new(
            &raw.file,
            0,
            None,
            format!("{} data is already calibrated", raw.kind),
        ));
    }
    if !(flux > 0.0 && flux.is_finite()) {
        return Err(DataError::new(
            &raw.file,
            0,
            None,
            format!("beam flux {flux}: it must be a positive number"),
        ));
    }
    let mut out = raw.clone();
    for s in &mut out.samples {
        s.value /= flux;
    }
    out.kind = Kind::Dsf;
    Ok(out)
}
