//! A raw pgII scan as a real one is: "mountain" V3.2.3's `[uA]` output of a glossy sample, with
//! the quirks of a real file (a golden glossy paper of 127,039 points): TAB-separated header
//! values and many keywords besides the incidence, `#format: theta<TAB>phi<TAB>[uA]`, φ in
//! [−180, 180], each sample its own azimuth along a spiral, samples up to θ 89.9998°, the
//! lamp's shadow unmeasured, and negative values (the detector's offset noise). A few thousand
//! points, the same on every run.

use std::fmt::Write as _;
use std::path::Path;

/// The incidence (θi, φi) of the scan, degrees: the real file's.
pub const INCIDENT: (f64, f64) = (26.8421, 0.0);

/// Turns of the spiral about the specular direction.
const TURNS: f64 = 47.0;

/// The spiral's step along its path, degrees.
const STEP: f64 = 2.0;

/// The farthest the spiral goes from the specular direction, degrees: to the horizon on the
/// lamp's side (90° + θi).
const REACH: f64 = 117.0;

/// The lamp's shadow: no samples within this angle (degrees) of the incident direction.
const SHADOW: f64 = 6.0;

/// The detector's gain (µA per unit of DSF) and offset noise (µA, either sign).
const GAIN: f64 = 0.04;
const NOISE: f64 = 5e-6;

/// The raw scan's samples (θ, φ, µA), in the order measured: from the horizon in to the
/// specular peak near (θi, φi + 180°) along a spiral about it.
pub fn pgii_samples() -> Vec<(f64, f64, f64)> {
    let (theta_i, phi_i) = (INCIDENT.0.to_radians(), INCIDENT.1.to_radians());
    // The incident direction (toward the lamp) and the specular one, as unit vectors.
    let lamp = [
        theta_i.sin() * phi_i.cos(),
        theta_i.sin() * phi_i.sin(),
        theta_i.cos(),
    ];
    let specular = [-lamp[0], -lamp[1], lamp[2]];
    // The spiral's frame: its axis the specular direction, `u` in the plane of incidence.
    let u = [
        theta_i.cos() * phi_i.cos(),
        theta_i.cos() * phi_i.sin(),
        theta_i.sin(),
    ];
    let v = cross(specular, u);
    let mut rng = 0x2018_0116_u64;
    let mut out = vec![(89.9998, 44.44809, noise(&mut rng))];
    let pitch = REACH / TURNS;
    let mut r = REACH;
    let mut psi = 0.0f64;
    while r > 0.2 {
        let (sr, cr) = r.to_radians().sin_cos();
        let (sp, cp) = psi.to_radians().sin_cos();
        let d: [f64; 3] = std::array::from_fn(|i| cr * specular[i] + sr * (cp * u[i] + sp * v[i]));
        let theta = d[2].clamp(-1.0, 1.0).acos().to_degrees();
        let from_lamp = dot(d, lamp).clamp(-1.0, 1.0).acos().to_degrees();
        if theta < 89.9998 && from_lamp > SHADOW {
            let phi = d[1].atan2(d[0]).to_degrees();
            out.push((theta, phi, brdf(r, theta) * GAIN + noise(&mut rng)));
        }
        // One step along the path: round the ring of radius r, and in by its share of a pitch.
        let dpsi = (STEP / sr.max(STEP.to_radians())).min(30.0);
        psi += dpsi;
        r -= pitch * dpsi / 360.0;
    }
    out
}

/// A glossy sample's DSF (BRDF × cos θ), seen at θ: a diffuse part dimming toward the
/// horizon (cos³ θ, as a real paper's falls below the offset noise there) and a Gaussian peak
/// `r` degrees from the specular direction.
fn brdf(r: f64, theta: f64) -> f64 {
    let cos = theta.to_radians().cos();
    0.3 / std::f64::consts::PI * cos.powi(3) + 2.0 * (-(r / 7.0).powi(2) / 2.0).exp() * cos
}

/// The detector's offset noise: uniform in ±[`NOISE`], from a linear congruential generator.
fn noise(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6_364_136_223_846_793_005)
        .wrapping_add(1_442_695_040_888_963_407);
    let unit = f64::from(u32::try_from(*state >> 32).unwrap_or(0)) / 4_294_967_296.0;
    (2.0 * unit - 1.0) * NOISE
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// `v` as C's `%.3e` writes it: `2.138e-06`.
fn c_exp(v: f64) -> String {
    let s = format!("{v:.3e}");
    let (mantissa, exp) = s.split_once('e').unwrap_or((&s, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let sign = if exp < 0 { '-' } else { '+' };
    format!("{mantissa}e{sign}{:02}", exp.abs())
}

/// The text of the raw scan of [`pgii_samples`], its header laid out as mountain's.
pub fn pgii_raw() -> String {
    let samples = pgii_samples();
    let n = samples.len();
    let (ti, pi) = INCIDENT;
    let mut s = String::new();
    s += "#pgII [uA] data read from database by pab Ltd \"mountain\"\n";
    s += "#see http://bsdf.pab.eu for pgII gonio-photometer and BSDF details\n";
    s += "#mountain-version\t\"pab mountain V3.2.3\"\n";
    s += "#database-host\tpgdb\n";
    s += "#database-name\tpabpg\n";
    s += "#measured_at\t\"2018-01-16 01:21:28\"\n";
    s += "#data_read_from_db\t\"2018-03-01 17:28:53\"\n";
    s += "#database_id\t1472\n";
    let _ = writeln!(s, "#datapoints_in_db\t{}", n + 1082);
    s += "#database_reference_id\t0\n";
    s += "#integrated_value\t0.026\t6.3\n";
    s += "#sample_label\t\"goldpaper0\"\n";
    s += "#sample_name\t\"Golden_glossy_paper\"\n";
    s += "#lamp\t\"xenon\"\n";
    s += "#beamshape\t\"det,f=300,a=1\"\n";
    s += "#filterlamp\t\"none\"\n";
    s += "#filterdet\t\"none\"\n";
    s += "#comment\t\"(null)\"\n";
    s += "#mcomment\t\"$Id: allmess.c,v 3.21 2017/10/21 18:12:11 apian Exp apian $daq \
          serial[0]=\"016\"(offn)|optfile=python-wjakob|cxtcounter=yes|bl_armB=0|daq_ss=100|\
          speedbend=(0,0)|pawait=30|minspacing=-1|lamp_cycles=17 poweron=8414 [h]\"\n";
    s += "#dbfilter\t\"\"\n";
    s += "#column\tdaq\n";
    s += "#dump-host\tpgII-epfl\n";
    let _ = writeln!(s, "#incident_angle\t{ti}\t{pi}");
    let _ = writeln!(s, "#intheta\t{ti}");
    let _ = writeln!(s, "#inphi\t{pi}");
    s += "#front_integral\t0.0263\n";
    let _ = writeln!(s, "#incident_and_front_integral\t{ti}\t{pi}\t0.0263");
    s += "#mountain_minimum_angle\t0.0014 [deg]\n";
    let _ = writeln!(s, "#datapoints_in_file\t{n}");
    s += "#format: theta\tphi\t[uA]\n";
    for (theta, phi, value) in samples {
        let _ = writeln!(s, "{theta:.5}\t{phi:.5}\t{}", c_exp(value));
    }
    s
}

/// Writes [`pgii_raw`] to `path`.
pub fn write_pgii_raw(path: &Path) {
    std::fs::write(path, pgii_raw())
        .unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
}
