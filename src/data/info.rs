//! Summary of a scan and a direct-hemispherical transmittance estimate.

use crate::util::json;
use std::f64::consts::PI;
use std::fmt::Write as _;

use super::{HemisphereCounts, Kind, Scan, Side, cell, cells, num};
use crate::util::num::count_f64;

/// Direct-hemispherical transmittance estimated from the transmission-hemisphere samples.
///
/// The hemisphere is partitioned into cells of `theta_step`×`phi_step` degrees (θ measured
/// from the transmission-side normal, φ taken modulo 360); τ = Σ over cells holding samples
/// of (mean DSF of the cell's samples)·(cell solid angle). Empty cells contribute nothing:
/// `uncovered_sr` and `uncovered_projected` say how much of the hemisphere that is.
#[derive(Debug, Clone, PartialEq)]
pub struct Transmittance {
    /// The estimate τ (a fraction of the incident flux).
    pub tau: f64,
    /// The cells' height in θ, degrees.
    pub theta_step: f64,
    /// The cells' width in φ, degrees.
    pub phi_step: f64,
    /// Whether the cells are the data's own (see [`own_transmittance`]): their steps the
    /// samples' spacing, centred on the samples; else a fixed grid from θ = 0 and φ = 0.
    pub from_data: bool,
    /// Samples that went into the estimate (all transmission samples).
    pub samples: usize,
    /// Cells holding at least one sample.
    pub cells_used: usize,
    /// Cells of the hemisphere's grid.
    pub cells_total: usize,
    /// Solid angle of the empty cells (sr; the hemisphere is 2π).
    pub uncovered_sr: f64,
    /// Projected solid angle (∫cos θ dω) of the empty cells as a fraction of π: the share of
    /// a Lambertian transmittance the estimate misses.
    pub uncovered_projected: f64,
}

/// Grids finer than this many cells are refused (about 0.01°×0.1°).
const MAX_CELLS: usize = 40_000_000;

/// A grid of cells: steps in θ and φ (degrees) and where a cell boundary lies on each axis.
#[derive(Debug, Clone, Copy)]
struct Grid {
    theta_step: f64,
    phi_step: f64,
    theta_edge: f64,
    phi_edge: f64,
    from_data: bool,
}

/// [`Transmittance`] of `scan` on a `theta_step`×`phi_step` (degrees) grid from θ = 0 and
/// φ = 0; `None` for raw data, for a scan without transmission samples, or for non-positive
/// or absurdly fine steps (more than 4·10⁷ cells). Negative values are averaged in as they
/// are (offset noise).
pub fn transmittance(scan: &Scan, theta_step: f64, phi_step: f64) -> Option<Transmittance> {
    estimate(
        scan,
        Grid {
            theta_step,
            phi_step,
            theta_edge: 0.0,
            phi_edge: 0.0,
            from_data: false,
        },
    )
}

/// [`Transmittance`] of `scan` on cells of the data's own spacing ([`spacing`]), each centred
/// on a sample's θ and φ, so that a scan every 5° has 5° cells and none of them empty.
/// `None` as for [`transmittance`].
pub fn own_transmittance(scan: &Scan) -> Option<Transmittance> {
    let thetas = transmission_thetas(scan);
    let phis: Vec<f64> = scan
        .hemisphere(Side::Transmission)
        .map(|s| s.phi.rem_euclid(360.0))
        .collect();
    let (theta_step, phi_step) = spacing(scan);
    let origin = |xs: &[f64], step: f64| {
        xs.iter()
            .copied()
            .min_by(f64::total_cmp)
            .map_or(0.0, |m| m.rem_euclid(step))
    };
    estimate(
        scan,
        Grid {
            theta_step,
            phi_step,
            theta_edge: origin(&thetas, theta_step) - theta_step / 2.0,
            phi_edge: origin(&phis, phi_step) - phi_step / 2.0,
            from_data: true,
        },
    )
}

/// θ of the transmission samples from the transmission-side normal, degrees.
fn transmission_thetas(scan: &Scan) -> Vec<f64> {
    scan.hemisphere(Side::Transmission)
        .map(|s| {
            if scan.front_incidence() {
                180.0 - s.theta
            } else {
                s.theta
            }
        })
        .collect()
}

/// The most common positive difference between successive distinct values of `xs` (values
/// and differences equal within 10⁻⁶ degree count as one; a tie goes to the smaller); `None`
/// with fewer than two distinct values.
fn common_step(mut xs: Vec<f64>) -> Option<f64> {
    const TOL: f64 = 1e-6;
    xs.sort_by(f64::total_cmp);
    xs.dedup_by(|b, a| (*b - *a).abs() <= TOL);
    let mut diffs: Vec<f64> = xs.windows(2).map(|w| w[1] - w[0]).collect();
    diffs.sort_by(f64::total_cmp);
    let (mut best, mut best_n) = (None, 0);
    let mut i = 0;
    while i < diffs.len() {
        let mut j = i;
        while j < diffs.len() && diffs[j] - diffs[i] <= TOL {
            j += 1;
        }
        if j - i > best_n {
            let run = &diffs[i..j];
            // The run's mean, to a millionth of a degree (5, not 4.999999999999).
            let mean = run.iter().sum::<f64>() / count_f64(run.len());
            best = Some((mean * 1e6).round() / 1e6);
            best_n = j - i;
        }
        i = j;
    }
    best
}

/// The data's own spacing (degrees) of its transmission samples in θ and in φ: the most
/// common positive difference between successive distinct values on each axis. An axis
/// with a single value is one cell: 90° in θ, 360° in φ.
pub fn spacing(scan: &Scan) -> (f64, f64) {
    let phis = scan
        .hemisphere(Side::Transmission)
        .map(|s| s.phi.rem_euclid(360.0))
        .collect();
    (
        common_step(transmission_thetas(scan)).map_or(90.0, |s| s.min(90.0)),
        common_step(phis).map_or(360.0, |s| s.min(360.0)),
    )
}

/// The estimate on `grid`: θ cells bounded by 0, 90 and the grid's θ boundaries between,
/// φ cells of `phi_step` from the grid's φ boundary (the last one narrower where 360 is not
/// a multiple of the step).
fn estimate(scan: &Scan, grid: Grid) -> Option<Transmittance> {
    let (theta_step, phi_step) = (grid.theta_step, grid.phi_step);
    if scan.kind.is_raw() || !(theta_step > 0.0 && phi_step > 0.0) {
        return None;
    }
    // At most this many θ cells, and φ cells as many as fit in 360°.
    let nt = cells(90.0, theta_step).saturating_add(1);
    let np = cells(360.0, phi_step);
    if nt.saturating_mul(np) > MAX_CELLS {
        return None;
    }
    // θ boundaries: 0, then every boundary of the grid inside (0, 90), then 90.
    let mut edges = vec![0.0];
    let first = grid.theta_edge - (grid.theta_edge / theta_step).floor() * theta_step;
    let mut k = 0usize;
    loop {
        let e = first + count_f64(k) * theta_step;
        if e >= 90.0 {
            break;
        }
        if e > 0.0 {
            edges.push(e);
        }
        k += 1;
    }
    edges.push(90.0);
    let nt = edges.len() - 1;
    let mut sum = vec![0.0f64; nt * np];
    let mut count = vec![0usize; nt * np];
    let mut samples = 0;
    for s in scan.hemisphere(Side::Transmission) {
        let dsf = scan.dsf_of(s)?;
        let t = if scan.front_incidence() {
            180.0 - s.theta
        } else {
            s.theta
        };
        let p = (s.phi - grid.phi_edge).rem_euclid(360.0);
        let i = edges[1..nt].partition_point(|&e| e <= t);
        let j = cell(p, phi_step, np);
        sum[i * np + j] += dsf;
        count[i * np + j] += 1;
        samples += 1;
    }
    if samples == 0 {
        return None;
    }
    let (mut tau, mut uncovered_sr, mut uncovered_proj, mut used) = (0.0, 0.0, 0.0, 0);
    for i in 0..nt {
        let a = edges[i].to_radians();
        let b = edges[i + 1].to_radians();
        for j in 0..np {
            let dp =
                ((count_f64(j + 1) * phi_step).min(360.0) - count_f64(j) * phi_step).to_radians();
            let omega = dp * (a.cos() - b.cos());
            let k = i * np + j;
            if count[k] > 0 {
                used += 1;
                tau += sum[k] / count_f64(count[k]) * omega;
            } else {
                uncovered_sr += omega;
                uncovered_proj += dp * (b.sin().powi(2) - a.sin().powi(2)) / 2.0;
            }
        }
    }
    Some(Transmittance {
        tau,
        theta_step,
        phi_step,
        from_data: grid.from_data,
        samples,
        cells_used: used,
        cells_total: nt * np,
        uncovered_sr,
        uncovered_projected: uncovered_proj / PI,
    })
}

/// Summary of one scan; see [`info`].
#[derive(Debug, Clone, PartialEq)]
pub struct Info {
    /// The file name, as [`Scan::file`].
    pub file: String,
    /// `#sample_name`, if the file gives one.
    pub sample_name: Option<String>,
    /// What the values are.
    pub kind: Kind,
    /// θin in degrees.
    pub theta_in: f64,
    /// φin in degrees.
    pub phi_in: f64,
    /// `#upphi` in degrees.
    pub up_phi: f64,
    /// Whether the light arrives on the front side ([`Scan::front_incidence`]).
    pub front_incidence: bool,
    /// Number of samples.
    pub points: usize,
    /// Number of samples with a negative value.
    pub negatives: usize,
    /// Samples per hemisphere.
    pub hemispheres: HemisphereCounts,
    /// (min, max) of θout, in degrees.
    pub theta_range: (f64, f64),
    /// (min, max) of φout, in degrees.
    pub phi_range: (f64, f64),
    /// (min, max) of the values as written.
    pub value_range: (f64, f64),
    /// Number of header keywords not interpreted ([`Scan::metadata`]).
    pub metadata_keywords: usize,
    /// On the data's own grid ([`own_transmittance`]); `None` for raw data or without
    /// transmission samples.
    pub transmittance: Option<Transmittance>,
}

fn range(it: impl Iterator<Item = f64>) -> (f64, f64) {
    it.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    })
}

/// Counts, ranges and the transmittance estimate of `scan`.
pub fn info(scan: &Scan) -> Info {
    Info {
        file: scan.file.clone(),
        sample_name: scan.sample_name.clone(),
        kind: scan.kind.clone(),
        theta_in: scan.theta_in,
        phi_in: scan.phi_in,
        up_phi: scan.up_phi,
        front_incidence: scan.front_incidence(),
        points: scan.samples.len(),
        negatives: scan.negatives(),
        hemispheres: scan.hemisphere_counts(),
        theta_range: range(scan.samples.iter().map(|s| s.theta)),
        phi_range: range(scan.samples.iter().map(|s| s.phi)),
        value_range: range(scan.samples.iter().map(|s| s.value)),
        metadata_keywords: scan.metadata.len(),
        transmittance: own_transmittance(scan),
    }
}

/// `x` to 6 significant digits, for estimates.
fn sig6(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 {
        "0".to_string()
    } else if (1e-4..1e6).contains(&a) {
        // 1e-4 <= a < 1e6: a small exponent (a negative count of decimals means none).
        #[allow(clippy::cast_possible_truncation)]
        let e = a.log10().floor() as i32;
        let decimals = usize::try_from(5 - e).unwrap_or(0);
        format!("{x:.decimals$}")
    } else {
        format!("{x:.5e}")
    }
}

impl Info {
    fn side(&self) -> &'static str {
        if self.front_incidence {
            "front"
        } else {
            "back"
        }
    }

    /// Human-readable summary, one `key: value` per line.
    pub fn to_text(&self) -> String {
        let mut o = String::new();
        let _ = writeln!(o, "file: {}", self.file);
        match &self.sample_name {
            Some(n) => {
                let _ = writeln!(o, "sample: \"{n}\"");
            }
            None => o.push_str("sample: (unnamed)\n"),
        }
        let _ = writeln!(o, "kind: {}", self.kind);
        let _ = writeln!(
            o,
            "incidence: theta {} phi {} ({} side)",
            num(self.theta_in),
            num(self.phi_in),
            self.side()
        );
        let _ = writeln!(o, "upphi: {}", num(self.up_phi));
        let _ = writeln!(o, "points: {} ({} negative)", self.points, self.negatives);
        let h = &self.hemispheres;
        let _ = writeln!(
            o,
            "hemispheres: reflection {}, transmission {}, grazing (theta = 90) {}",
            h.reflection, h.transmission, h.grazing
        );
        let _ = writeln!(
            o,
            "theta out: {} .. {}",
            num(self.theta_range.0),
            num(self.theta_range.1)
        );
        let _ = writeln!(
            o,
            "phi out: {} .. {}",
            num(self.phi_range.0),
            num(self.phi_range.1)
        );
        let _ = writeln!(
            o,
            "values: {} .. {}",
            num(self.value_range.0),
            num(self.value_range.1)
        );
        let _ = writeln!(o, "other header keywords: {}", self.metadata_keywords);
        match &self.transmittance {
            Some(t) => {
                let _ = writeln!(
                    o,
                    "transmittance: {} ({} samples, {}x{} deg {}, {}/{} cells, uncovered \
                     {} sr = {}% of the projected solid angle)",
                    sig6(t.tau),
                    t.samples,
                    num(t.theta_step),
                    num(t.phi_step),
                    if t.from_data {
                        "cells (the data's spacing)"
                    } else {
                        "grid"
                    },
                    t.cells_used,
                    t.cells_total,
                    sig6(t.uncovered_sr),
                    sig6(100.0 * t.uncovered_projected)
                );
            }
            None if self.kind.is_raw() => {
                o.push_str("transmittance: n/a (raw data needs a beam-flux normalisation)\n");
            }
            None => o.push_str("transmittance: n/a (no transmission samples)\n"),
        }
        o
    }

    /// The summary as a JSON object (hand-written; non-finite numbers become `null`).
    pub fn to_json(&self) -> String {
        let mut o = String::from("{");
        let _ = write!(o, "\"file\":{}", json::string(&self.file));
        let _ = write!(
            o,
            ",\"sample_name\":{}",
            self.sample_name
                .as_deref()
                .map_or("null".to_string(), json::string)
        );
        let _ = write!(o, ",\"kind\":{}", json::string(&self.kind.to_string()));
        let _ = write!(
            o,
            ",\"incidence\":{{\"theta\":{},\"phi\":{},\"side\":\"{}\"}}",
            json::number(self.theta_in),
            json::number(self.phi_in),
            self.side()
        );
        let _ = write!(o, ",\"upphi\":{}", json::number(self.up_phi));
        let _ = write!(
            o,
            ",\"points\":{},\"negatives\":{}",
            self.points, self.negatives
        );
        let h = &self.hemispheres;
        let _ = write!(
            o,
            ",\"reflection\":{},\"transmission\":{},\"grazing\":{}",
            h.reflection, h.transmission, h.grazing
        );
        for (name, (lo, hi)) in [
            ("theta_range", self.theta_range),
            ("phi_range", self.phi_range),
            ("value_range", self.value_range),
        ] {
            let _ = write!(o, ",\"{name}\":[{},{}]", json::number(lo), json::number(hi));
        }
        let _ = write!(o, ",\"metadata_keywords\":{}", self.metadata_keywords);
        match &self.transmittance {
            Some(t) => {
                let _ = write!(
                    o,
                    ",\"transmittance\":{{\"tau\":{},\"theta_step\":{},\"phi_step\":{},\
                     \"samples\":{},\"cells_used\":{},\"cells_total\":{},\"uncovered_sr\":{},\
                     \"uncovered_projected\":{}}}",
                    json::number(t.tau),
                    json::number(t.theta_step),
                    json::number(t.phi_step),
                    t.samples,
                    t.cells_used,
                    t.cells_total,
                    json::number(t.uncovered_sr),
                    json::number(t.uncovered_projected)
                );
            }
            None => o.push_str(",\"transmittance\":null"),
        }
        o.push('}');
        o
    }
}
