//! The samples of a fit: measured directions as BSDF points, their solid angles, and the
//! geometry the model is evaluated at.

use super::*;
use crate::util::num::count_f64;

/// One measured direction: incidence and outgoing angles in degrees, the BSDF (1/sr): the
/// BTDF for a viewer beyond the sample, the BRDF for one on the light's side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// θin, degrees.
    pub theta_in: f64,
    /// φin, degrees.
    pub phi_in: f64,
    /// θout, degrees.
    pub theta_out: f64,
    /// φout, degrees.
    pub phi_out: f64,
    /// The measured BSDF (1/sr): BTDF or BRDF, by the side of the outgoing direction.
    pub btdf: f64,
}

/// The samples of calibrated scans as BSDF points, the transmission hemisphere first, then
/// the reflection one (samples at exactly 90° have no BSDF and are left out; raw scans are
/// refused).
pub fn points(scans: &[Scan]) -> Result<Vec<Point>, Fatal> {
    let mut out = Vec::new();
    for s in scans {
        let dsf = s.to_dsf().map_err(|e| Fatal::runtime(e.to_string()))?;
        for p in dsf
            .hemisphere(Side::Transmission)
            .chain(dsf.hemisphere(Side::Reflection))
        {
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

/// The median of the gaps between sorted distinct values (`None` with fewer than two).
pub(super) fn median_gap(mut v: Vec<f64>) -> Option<f64> {
    // Values already in order (a ring's azimuths, as a rule) need no sort.
    if !v.is_sorted_by(|a, b| a.total_cmp(b).is_le()) {
        v.sort_by(f64::total_cmp);
    }
    v.dedup();
    let mut gaps: Vec<f64> = v.windows(2).map(|w| w[1] - w[0]).collect();
    let mid = gaps.len() / 2;
    (mid < gaps.len()).then(|| *gaps.select_nth_unstable_by(mid, f64::total_cmp).1)
}

/// The solid angle (sr) each sample stands for: per incidence, a cell of sin θ·Δθ·Δφ, with Δθ
/// the median gap between the outgoing polar angles and Δφ the ring's share of its azimuths
/// (a cap of radius Δθ/2 at the pole).
pub fn solid_angles(pts: &[Point]) -> Vec<f64> {
    use std::collections::HashMap;
    let mut out = vec![0.0; pts.len()];
    // Per incidence, the runs of points of equal θo (files hold a ring's points together, so
    // a ring is one run as a rule), with θo's bits.
    type Runs = Vec<(u64, std::ops::Range<usize>)>;
    let mut incidences: HashMap<(u64, u64), Runs> = HashMap::new();
    let key = |p: &Point| {
        (
            p.theta_in.to_bits(),
            p.phi_in.to_bits(),
            p.theta_out.to_bits(),
        )
    };
    let mut k = 0;
    while k < pts.len() {
        let (ti, pi, to) = key(&pts[k]);
        let end = pts[k..]
            .iter()
            .position(|p| key(p) != (ti, pi, to))
            .map_or(pts.len(), |e| k + e);
        incidences.entry((ti, pi)).or_default().push((to, k..end));
        k = end;
    }
    for runs in incidences.values_mut() {
        // A ring's runs side by side, in the order they came (a stable sort): one ring per
        // chunk, without a map and a list for each (a scan whose every sample has its own θo
        // has as many rings as samples).
        runs.sort_by_key(|r| r.0);
        let rings: Vec<&[(u64, std::ops::Range<usize>)]> =
            runs.chunk_by(|a, b| a.0 == b.0).collect();
        let dtheta = median_gap(rings.iter().map(|r| f64::from_bits(r[0].0)).collect())
            .unwrap_or(1.0)
            .to_radians();
        for ring in rings {
            let t = f64::from_bits(ring[0].0);
            let phis = || {
                ring.iter()
                    .flat_map(|(_, r)| pts[r.clone()].iter().map(|p| p.phi_out))
            };
            let count: usize = ring.iter().map(|(_, r)| r.len()).sum();
            let sin = t.to_radians().sin().abs();
            let n = count_f64(count);
            let w = if sin < 1e-9 {
                std::f64::consts::PI * (dtheta / 2.0).powi(2) / n
            } else {
                let span =
                    phis().fold(f64::NEG_INFINITY, f64::max) - phis().fold(f64::INFINITY, f64::min);
                let dphi = if span > 300.0 || count < 2 {
                    std::f64::consts::TAU / n
                } else {
                    median_gap(phis().collect()).unwrap_or(1.0).to_radians()
                };
                sin * dtheta * dphi
            };
            for (_, r) in ring {
                out[r.clone()].fill(w);
            }
        }
    }
    out
}

/// Whether a point is on the light's side of the sample (a reflection sample).
pub fn is_reflection(p: &Point) -> bool {
    (p.theta_out < 90.0) == (p.theta_in < 90.0)
}

/// cos of an angle (degrees), computed once for a run of equal angles (samples come grouped
/// by incidence and ring).
#[derive(Debug, Clone, Copy)]
pub(super) struct Cosine(u64, f64);

impl Cosine {
    pub(super) fn new() -> Cosine {
        Cosine(u64::MAX, 0.0)
    }

    pub(super) fn of(&mut self, deg: f64) -> f64 {
        if deg.to_bits() != self.0 {
            *self = Cosine(deg.to_bits(), deg.to_radians().cos());
        }
        self.1
    }
}

/// cos of each angle (degrees), as [`Cosine`] computes them.
pub(super) fn cosines(angles: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut c = Cosine::new();
    angles.map(|a| c.of(a)).collect()
}

/// The samples' geometries, as [`geometry`] makes them, reusing the sines and cosines of
/// the angles a sample shares with the one before (the same incidence, the same ring) and of
/// the azimuths a ring shares with the ring before (a scan's grid repeats them).
pub(super) fn geometries(pts: &[Point], omega: f64) -> Vec<Geometry> {
    let trig = |deg: f64| {
        let r = deg.to_radians();
        (r.sin(), r.cos())
    };
    let mut polar = (u64::MAX, (0.0, 0.0));
    // The azimuths of the ring before and of this one, by position: (bits, (sin, cos)).
    type Ring = Vec<(u64, (f64, f64))>;
    let (mut before, mut ring): (Ring, Ring) = (Vec::new(), Vec::new());
    let mut light = (u64::MAX, u64::MAX, [0.0; 3]);
    pts.iter()
        .map(|p| {
            if (p.theta_in.to_bits(), p.phi_in.to_bits()) != (light.0, light.1) {
                light = (
                    p.theta_in.to_bits(),
                    p.phi_in.to_bits(),
                    direction(p.theta_in, p.phi_in),
                );
                polar.0 = u64::MAX;
            }
            if p.theta_out.to_bits() != polar.0 {
                polar = (p.theta_out.to_bits(), trig(p.theta_out));
                std::mem::swap(&mut before, &mut ring);
                ring.clear();
            }
            let bits = p.phi_out.to_bits();
            let same = |e: &&(u64, (f64, f64))| e.0 == bits;
            let known = before
                .get(ring.len())
                .filter(same)
                .or_else(|| ring.last().filter(same))
                .map(|e| e.1);
            let (sp, cp) = known.unwrap_or_else(|| trig(p.phi_out));
            ring.push((bits, (sp, cp)));
            // As `direction`: (sin θ cos φ, sin θ sin φ, cos θ).
            let (st, ct) = polar.1;
            Geometry {
                normal: [0.0, 0.0, 1.0],
                light: light.2,
                view: [-(st * cp), -(st * sp), -ct],
                omega,
            }
        })
        .collect()
}

/// A sample's geometry: the light at (θi, φi), the viewer along (θo, φo).
pub fn geometry(p: &Point, omega: f64) -> Geometry {
    Geometry {
        normal: [0.0, 0.0, 1.0],
        light: direction(p.theta_in, p.phi_in),
        view: direction(p.theta_out, p.phi_out).map(|c| -c),
        omega,
    }
}
