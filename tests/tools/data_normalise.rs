//! The seed's pre-processing: a raw scan made from a known BTDF and beam flux gives that BTDF
//! back; the flux of a scanned beam is its integral.

use crate::support;
use radcal::data::{self, Kind, Sample, Scan};

/// A scan named "synthetic" (its sample too).
fn scan(kind: Kind, theta_in: f64, samples: Vec<Sample>) -> Scan {
    Scan {
        sample_name: Some("synthetic".into()),
        ..support::scan("synthetic", kind, theta_in, samples)
    }
}

/// A Phong-like BTDF of the outgoing angle, for light at normal incidence.
fn btdf(theta_out: f64) -> f64 {
    0.8 * 47.0 / (2.0 * std::f64::consts::PI) * (-theta_out.to_radians().cos()).max(0.0).powi(45)
        + 0.05
}

#[test]
fn normalising_a_synthetic_raw_scan_gives_the_btdf_back() {
    let flux = 3.7e-2;
    let mut samples = Vec::new();
    for t in (91..=180).map(f64::from) {
        for p in (0..360).step_by(15).map(f64::from) {
            // What the detector reads: BTDF * flux * |cos theta_out|.
            let signal = btdf(t) * flux * t.to_radians().cos().abs();
            samples.push(Sample {
                theta: t,
                phi: p,
                value: signal,
                line: 0,
            });
        }
    }
    let raw = scan(Kind::Raw { unit: "uA".into() }, 0.0, samples);
    let dsf = data::normalise(&raw, flux).unwrap();
    let table = data::write_table(&dsf).unwrap();
    let mut n = 0;
    for line in table.lines().skip(1) {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect();
        let want = btdf(v[2]);
        assert!(
            ((v[4] - want) / want).abs() < 1e-9,
            "theta {}: {} vs {want}",
            v[2],
            v[4]
        );
        n += 1;
    }
    assert_eq!(n, 90 * 24);
    assert!(
        data::normalise(&dsf, flux).is_err(),
        "calibrated data is not normalised twice"
    );
    assert!(data::normalise(&raw, 0.0).is_err());
}

#[test]
fn the_flux_of_a_beam_is_its_integral() {
    // A beam of uniform radiance-like signal s over a cone of half-angle 2 degrees around
    // theta = 0, scanned densely: its flux is s * 2 pi (1 - cos 2 deg).
    let s = 5.0;
    let mut samples = Vec::new();
    let mut k = 0;
    while k < 199 {
        let t = 0.01 + f64::from(k) * 0.01;
        for p in (0..360).map(f64::from) {
            samples.push(Sample {
                theta: t,
                phi: p,
                value: s,
                line: 0,
            });
        }
        k += 1;
    }
    let beam = scan(Kind::Raw { unit: "uA".into() }, 0.0, samples);
    let flux = data::beam_flux(&beam).unwrap();
    let want = s * 2.0 * std::f64::consts::PI * (1.0 - 2.0_f64.to_radians().cos());
    assert!(((flux - want) / want).abs() < 0.02, "{flux} vs {want}");
}
