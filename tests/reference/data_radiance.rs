//! The DSF files radcal writes are accepted by Radiance's own `pabopto2bsdf` (the wheel's
//! binary), which builds its BSDF from them.

use crate::support;
use radcal::data::{self, Kind, Scan};

/// A Lambertian transmitter of transmittance `tau`, as a DSF scan of the back hemisphere.
fn lambert_dsf(theta_in: f64, tau: f64) -> Scan {
    let thetas: Vec<f64> = (91..181).step_by(2).map(f64::from).collect();
    let phis: Vec<f64> = (0..360).step_by(10).map(f64::from).collect();
    Scan {
        sample_name: Some("radcal lambert".into()),
        ..support::lambertian(Kind::Dsf, theta_in, tau, &thetas, &phis)
    }
}

#[test]
fn pabopto2bsdf_accepts_what_radcal_writes() {
    let r = support::radiance();
    let dir = support::fresh_dir("pabopto");
    let mut files = Vec::new();
    for ti in [0.0, 30.0, 60.0] {
        let path = dir.join(format!("lambert{ti}.dsf"));
        data::write_dsf_file(&lambert_dsf(ti, 0.3), &path).unwrap();
        // What radcal writes, radcal reads back unchanged.
        let back = data::read(&path).unwrap();
        assert_eq!(back.samples.len(), 45 * 36);
        files.push(path);
    }
    let out = r
        .command("pabopto2bsdf")
        .args(&files)
        .output()
        .expect("pabopto2bsdf runs");
    assert!(
        out.status.success(),
        "pabopto2bsdf failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let header = String::from_utf8_lossy(&out.stdout[..out.stdout.len().min(2000)]).into_owned();
    assert!(header.contains("NAME=radcal lambert"), "{header}");
    assert!(header.contains("FORMAT=BSDF_RBFmesh"), "{header}");
    // Its minimum BSDF is the Lambertian value, tau/pi, to within its interpolation.
    let min: f64 = header
        .lines()
        .find_map(|l| l.strip_prefix("BSDFMIN="))
        .and_then(|v| v.trim().parse().ok())
        .expect("BSDFMIN in the header");
    let want = 0.3 / std::f64::consts::PI;
    assert!((min - want).abs() < 0.05 * want, "BSDFMIN {min} vs {want}");
}
