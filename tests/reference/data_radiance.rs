//! The DSF files radcal writes are accepted by Radiance's own `pabopto2bsdf` (the wheel's
//! binary), which builds its BSDF from them.

use crate::support;

use radcal::data::{self, Kind, Sample, Scan};

/// A Lambertian transmitter of transmittance `tau`, as a DSF scan of the back hemisphere.
fn lambertian(theta_in: f64, tau: f64) -> Scan {
    let mut samples = Vec::new();
    for t in (91..181).step_by(2) {
        for p in (0..360).step_by(10) {
            let th = f64::from(t);
            let dsf = tau / std::f64::consts::PI * th.to_radians().cos().abs();
            samples.push(Sample {
                theta: th,
                phi: f64::from(p),
                value: dsf,
                line: 0,
            });
        }
    }
    Scan {
        file: format!("lambert{theta_in}.dsf"),
        kind: Kind::Dsf,
        theta_in,
        phi_in: 0.0,
        up_phi: 0.0,
        sample_name: Some("radcal lambert".into()),
        metadata: Vec::new(),
        samples,
    }
}

#[test]
fn pabopto2bsdf_accepts_what_radcal_writes() {
    let r = support::radiance();
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("pabopto");
    std::fs::create_dir_all(&dir).unwrap();
    let mut files = Vec::new();
    for ti in [0.0, 30.0, 60.0] {
        let path = dir.join(format!("lambert{ti}.dsf"));
        data::write_dsf_file(&lambertian(ti, 0.3), &path).unwrap();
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
