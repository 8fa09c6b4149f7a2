//! Resampling of scattered samples onto a regular (θ, φ) grid, as the seed does before its
//! fits, with the warning it calls for: a coarse grid is wrong for a peaked sample.

use super::{DataError, Sample, Scan, cell, cells};
use crate::util::num::count_f64;

/// What resampling found besides the new samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Resampled {
    /// The scan with the cells' means as its samples (the header kept).
    pub scan: Scan,
    /// Cells with at least one sample (the others are not written).
    pub cells_used: usize,
    /// Cells of the grid.
    pub cells_total: usize,
    /// The full width at half maximum of the brightest peak, in degrees rounded to 0.01, when
    /// that figure is narrower than two cells (the grid cannot represent it).
    pub narrow_peak: Option<f64>,
}

/// Angle in degrees between two directions given by (θ, φ) in degrees.
fn angle(t1: f64, p1: f64, t2: f64, p2: f64) -> f64 {
    let (t1, p1, t2, p2) = (
        t1.to_radians(),
        p1.to_radians(),
        t2.to_radians(),
        p2.to_radians(),
    );
    let c = t1.sin() * t2.sin() * (p1 - p2).cos() + t1.cos() * t2.cos();
    c.clamp(-1.0, 1.0).acos().to_degrees()
}

/// Full width at half maximum of the brightest sample's peak: twice the distance from it to
/// the nearest sample below half its value.
fn fwhm(samples: &[Sample]) -> Option<f64> {
    let peak = samples.iter().max_by(|a, b| a.value.total_cmp(&b.value))?;
    if peak.value.is_nan() || peak.value <= 0.0 {
        return None;
    }
    samples
        .iter()
        .filter(|s| s.value < peak.value / 2.0)
        .map(|s| angle(peak.theta, peak.phi, s.theta, s.phi))
        .min_by(f64::total_cmp)
        .map(|d| 2.0 * d)
}

/// The scan's samples averaged on cells of `step` degrees in θ and φ, each written at its
/// cell's centre. With `isotropic`, φ is first folded about the plane of incidence, so that φ
/// runs over [0, 180] from the incidence azimuth.
pub fn resample(scan: &Scan, step: f64, isotropic: bool) -> Result<Resampled, DataError> {
    if !(step > 0.0 && step <= 90.0) {
        return Err(DataError::new(
            &scan.file,
            0,
            None,
            format!("grid step {step}: it must be in (0, 90] degrees"),
        ));
    }
    let span = if isotropic { 180.0 } else { 360.0 };
    let (nt, np) = (cells(180.0, step), cells(span, step));
    if nt.saturating_mul(np) > super::MAX_GRID {
        return Err(DataError::new(
            &scan.file,
            0,
            None,
            format!(
                "grid step {step}: {nt} x {np} cells, more than the {} a grid may have",
                super::MAX_GRID
            ),
        ));
    }
    let mut sum = vec![0.0f64; nt * np];
    let mut count = vec![0u32; nt * np];
    for s in &scan.samples {
        let mut phi = (s.phi - if isotropic { scan.phi_in } else { 0.0 }).rem_euclid(360.0);
        if isotropic && phi > 180.0 {
            phi = 360.0 - phi;
        }
        let (i, j) = (cell(s.theta, step, nt), cell(phi, step, np));
        sum[i * np + j] += s.value;
        count[i * np + j] += 1;
    }
    let mut samples = Vec::new();
    for i in 0..nt {
        for j in 0..np {
            let k = i * np + j;
            if count[k] == 0 {
                continue;
            }
            let theta = ((count_f64(i) + 0.5) * step).min(180.0);
            let mut phi = ((count_f64(j) + 0.5) * step).min(span);
            if isotropic {
                phi += scan.phi_in;
            }
            samples.push(Sample {
                theta,
                phi,
                value: sum[k] / f64::from(count[k]),
                line: 0,
            });
        }
    }
    let cells_used = samples.len();
    // Compared as it is shown (to 0.01°), so that the figure printed supports the warning.
    let narrow_peak = fwhm(&scan.samples)
        .map(|w| (w * 100.0).round() / 100.0)
        .filter(|w| *w < 2.0 * step);
    let mut out = scan.clone();
    out.samples = samples;
    Ok(Resampled {
        scan: out,
        cells_used,
        cells_total: nt * np,
        narrow_peak,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Kind;

    fn scan(samples: Vec<Sample>) -> Scan {
        Scan {
            file: "t".into(),
            kind: Kind::Dsf,
            theta_in: 0.0,
            phi_in: 0.0,
            up_phi: 0.0,
            sample_name: None,
            metadata: Vec::new(),
            samples,
        }
    }

    #[test]
    fn averages_per_cell_and_warns_of_narrow_peaks() {
        let mut s = Vec::new();
        for t in 0..180 {
            for p in (0..360).step_by(5) {
                let th = f64::from(t) + 0.5;
                // A peak 2 degrees wide around theta = 150.
                let v = if (th - 150.0).abs() < 1.0 { 10.0 } else { 0.1 };
                s.push(Sample {
                    theta: th,
                    phi: f64::from(p),
                    value: v,
                    line: 0,
                });
            }
        }
        let r = resample(&scan(s.clone()), 5.0, false).unwrap();
        assert_eq!(r.cells_total, 36 * 72);
        assert!(r.narrow_peak.is_some_and(|w| w < 10.0));
        let fine = resample(&scan(s), 0.5, true).unwrap();
        assert!(fine.narrow_peak.is_none());
        assert!(
            fine.scan
                .samples
                .iter()
                .all(|x| (0.0..=180.0).contains(&x.phi))
        );
    }
}
