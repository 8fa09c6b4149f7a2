//! Plots of a fit as the seed shows them: measured against fitted BTDF in the plane of
//! incidence, one panel per incidence, on a log scale; PNG and SVG. The labels use a subset of
//! DejaVu Sans that ships with radcal (`DejaVuSans-LICENSE.txt`).
//!
//! "In the plane" is a band about it, stated on each chart: a regular grid has ring samples
//! on the plane, but a real scan (a pgII's spiral, each sample its own azimuth) has none, and
//! shows those within 0.25° to 5° of it, as its sampling allows ([`Cut::band`]). Anisotropic
//! data get the plane across the plane of incidence too.

use crate::fit::Point;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// The font of the labels.
const FONT: &[u8] = include_bytes!("DejaVuSans-subset.ttf");

/// The half-widths (degrees) a cut's band is chosen from, narrowest first. 0 is the plane
/// itself: a regular grid's ring samples at the plane's azimuths.
const BANDS: [f64; 6] = [0.0, 0.25, 0.5, 1.0, 2.0, 5.0];

/// How far from a plane (degrees) a sample "on" it may be: rounding only.
const ON_PLANE: f64 = 1e-6;

/// The width (degrees from the normal) of the rings whose coverage chooses a band.
const RING: f64 = 5.0;

/// The rings of one half of a plane (the last one closed at 90°).
const RINGS: usize = 18;

/// A band is chosen when at least `MOST.0 / MOST.1` of the rings that hold a sample within the
/// widest band hold one within it.
const MOST: (usize, usize) = (3, 4);

/// The most markers drawn per cut; beyond, every k-th sample along the abscissa is drawn.
const MAX_MARKERS: usize = 4000;

/// A cut through one side's hemisphere: the samples within `band` of a plane through the
/// normal, as (signed angle from the normal, BSDF).
#[derive(Debug, Clone, PartialEq)]
pub struct Cut {
    /// The band's half-width (degrees): the samples shown are at most this angle (along a
    /// great circle) from the plane; 0 is the samples on it. It is the narrowest of 0°, 0.25°,
    /// 0.5°, 1°, 2° and 5° within which at least three quarters of the rings of θ (5° wide, on
    /// each half of the plane) hold a sample, of the rings that hold one within 5°: a regular
    /// grid with ring samples on the plane gets 0, and exactly those.
    pub band: f64,
    /// The measured BSDF, by abscissa.
    pub measured: Vec<(f64, f64)>,
    /// The fitted BSDF at the same samples, by abscissa.
    pub fitted: Vec<(f64, f64)>,
}

/// One panel: an incidence and its samples in the plane of incidence and, for anisotropic
/// data, in the plane across it.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// θi, degrees.
    pub theta_in: f64,
    /// φi, degrees.
    pub phi_in: f64,
    /// Whether it shows the reflection side (an incidence with no transmission samples).
    pub reflection: bool,
    /// The plane of incidence (azimuths φi and φi + 180°), + toward φi + 180°: the
    /// straight-through direction, or the mirror one on the reflection side.
    pub plane: Cut,
    /// The plane across it (azimuths φi ± 90°), + toward φi + 90°: for anisotropic data, or
    /// when asked for.
    pub cross: Option<Cut>,
}

/// Whether the points hold more than one incidence azimuth φi.
pub fn anisotropic(pts: &[Point]) -> bool {
    pts.first()
        .is_some_and(|f| pts.iter().any(|p| key(p.phi_in) != key(f.phi_in)))
}

/// An angle as a key: its bits, with −0 as 0 (NaNs are one key).
fn key(v: f64) -> u64 {
    if v == 0.0 { 0 } else { v.to_bits() }
}

/// [`panels_with`], with the plane across the plane of incidence for anisotropic data (more
/// than one φi).
pub fn panels(pts: &[Point], model: &[f64]) -> Vec<Panel> {
    panels_with(pts, model, anisotropic(pts))
}

/// A sample seen in a plane through the normal: its signed angle from the normal and its
/// angular distance from the plane (degrees).
#[derive(Debug, Clone, Copy)]
struct Seen {
    x: f64,
    off: f64,
    /// The point's index.
    k: usize,
}

/// The samples in the plane of incidence, per incidence (in the order they first appear): the
/// transmission side, or the reflection side for an incidence measured only there; with
/// `cross`, the plane across it too. The abscissa is the angle from that side's normal, positive
/// toward the straight-through direction (θo = 180° − θi) or the mirror direction (θo = θi),
/// both on the azimuth φi + 180° (across: toward φi + 90°); `model` is the fitted BSDF at each
/// point. Each cut's band is chosen from the data, as [`Cut::band`] says.
pub fn panels_with(pts: &[Point], model: &[f64], cross: bool) -> Vec<Panel> {
    // The points of each incidence, in one pass.
    let mut index = std::collections::HashMap::new();
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for (k, p) in pts.iter().enumerate() {
        let g = *index
            .entry((key(p.theta_in), key(p.phi_in)))
            .or_insert_with(|| {
                groups.push(Vec::new());
                groups.len() - 1
            });
        groups[g].push(k);
    }
    groups
        .into_iter()
        .map(|idx| {
            let first = &pts[idx[0]];
            let (theta_in, phi_in) = (first.theta_in, first.phi_in);
            // The transmission side, or the reflection side where there is nothing else.
            let reflection = idx.iter().all(|&k| crate::fit::is_reflection(&pts[k]));
            let side: Vec<usize> = idx
                .into_iter()
                .filter(|&k| crate::fit::is_reflection(&pts[k]) == reflection)
                .collect();
            let cut = |axis: f64| seen_cut(pts, model, &side, reflection, axis);
            Panel {
                theta_in,
                phi_in,
                reflection,
                plane: cut(phi_in + 180.0),
                cross: cross.then(|| cut(phi_in + 90.0)),
            }
        })
        .collect()
}

/// The cut of the samples `side` (of one side, `reflection` or not) in the plane through the
/// normal and the azimuth `axis`, + toward `axis`.
fn seen_cut(pts: &[Point], model: &[f64], side: &[usize], reflection: bool, axis: f64) -> Cut {
    let mut pole = false;
    let seen: Vec<Seen> = side
        .iter()
        .filter_map(|&k| {
            let p = &pts[k];
            // From the normal of the side shown.
            let from_normal = if reflection {
                p.theta_out
            } else {
                180.0 - p.theta_out
            };
            if !(0.0..=90.0).contains(&from_normal) {
                return None; // Off the chart: an incidence of no side (NaN).
            }
            if from_normal < 1e-9 {
                // The pole is on every plane: one sample of it.
                if pole {
                    return None;
                }
                pole = true;
                return Some(Seen {
                    x: 0.0,
                    off: 0.0,
                    k,
                });
            }
            let (across, along) = (p.phi_out - axis).to_radians().sin_cos();
            let off = (from_normal.to_radians().sin() * across.abs())
                .min(1.0)
                .asin()
                .to_degrees();
            let x = if along >= 0.0 {
                from_normal
            } else {
                -from_normal
            };
            (off.is_finite() && x.is_finite()).then_some(Seen { x, off, k })
        })
        .collect();
    let band = band(&seen);
    let mut shown: Vec<Seen> = seen
        .into_iter()
        .filter(|s| s.off <= band + ON_PLANE)
        .collect();
    shown.sort_by(|a, b| a.x.total_cmp(&b.x));
    Cut {
        band,
        measured: shown.iter().map(|s| (s.x, pts[s.k].btdf)).collect(),
        fitted: shown
            .iter()
            .map(|s| (s.x, model.get(s.k).copied().unwrap_or(f64::NAN)))
            .collect(),
    }
}

/// The band of a cut ([`Cut::band`]): the narrowest of [`BANDS`] within which [`MOST`] of the
/// rings hold a sample, of those that hold one within the widest; the widest where none does.
fn band(seen: &[Seen]) -> f64 {
    // The least distance from the plane in each ring.
    let mut nearest = [f64::INFINITY; 2 * RINGS];
    for s in seen {
        // A finite angle in [−90, 90]: its ring is 0..=18, 18 (90° itself) closing the last.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let ring = ((s.x.abs() / RING) as usize).min(RINGS - 1);
        let r = if s.x < 0.0 { RINGS + ring } else { ring };
        nearest[r] = nearest[r].min(s.off);
    }
    let within = |w: f64| nearest.iter().filter(|&&d| d <= w + ON_PLANE).count();
    let widest = BANDS[BANDS.len() - 1];
    let reachable = within(widest);
    if reachable == 0 {
        return widest;
    }
    BANDS
        .into_iter()
        .find(|&w| within(w) * MOST.1 >= reachable * MOST.0)
        .unwrap_or(widest)
}

/// One chart of the plot: a panel's cut, and whether it is the plane across.
type Chart<'a> = (&'a Panel, &'a Cut, bool);

/// Writes the panels as `png` and `svg`: a chart per panel, and beside it the plane across
/// where the panel has it.
pub fn write(png: &Path, svg: &Path, title: &str, panels: &[Panel]) -> Result<(), String> {
    static FONT_ONCE: std::sync::Once = std::sync::Once::new();
    FONT_ONCE.call_once(|| {
        // A font that does not load only costs the labels.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
    let charts: Vec<Chart> = panels
        .iter()
        .flat_map(|p| {
            std::iter::once((p, &p.plane, false)).chain(p.cross.as_ref().map(|c| (p, c, true)))
        })
        .collect();
    // Side by side, a panel's two planes share a row.
    let cols = if panels.iter().any(|p| p.cross.is_some()) {
        2
    } else {
        charts.len().clamp(1, 3)
    };
    let rows = charts.len().div_ceil(cols).max(1);
    let size = (
        u32::try_from((460 * cols).max(760)).unwrap_or(1380),
        u32::try_from(340 * rows + 40).unwrap_or(1000),
    );
    let err = |e: &dyn std::fmt::Display| e.to_string();
    {
        let root = BitMapBackend::new(png, size).into_drawing_area();
        draw(&root, title, &charts, (rows, cols)).map_err(|e| err(&e))?;
        root.present()
            .map_err(|e| format!("{}: {e}", png.display()))?;
    }
    let root = SVGBackend::new(svg, size).into_drawing_area();
    draw(&root, title, &charts, (rows, cols)).map_err(|e| err(&e))?;
    root.present()
        .map_err(|e| format!("{}: {e}", svg.display()))?;
    Ok(())
}

/// Whether a BSDF has a place on the log axis.
fn drawable(v: f64) -> bool {
    v > 0.0 && v.is_finite()
}

/// The line under a chart's caption: which samples it shows.
fn band_note(cut: &Cut, across: bool) -> String {
    let (name, plane) = if across {
        ("across", "the plane through φi + 90°")
    } else {
        ("in-plane", "the plane of incidence")
    };
    let n = cut.measured.len();
    let samples = if n == 1 { "sample" } else { "samples" };
    let mut note = if n == 0 {
        format!("{name}: no samples within {}° of {plane}", cut.band)
    } else if cut.band == 0.0 {
        format!("{name}: the {n} {samples} on {plane}")
    } else {
        format!("{name}: {n} {samples} within {}° of {plane}", cut.band)
    };
    let hidden = cut.measured.iter().filter(|p| !drawable(p.1)).count();
    if hidden > 0 {
        note += &format!(", {hidden} not positive");
    }
    let stride = n.div_ceil(MAX_MARKERS);
    if stride > 1 {
        note += &format!(", 1 in {stride} drawn");
    }
    note
}

/// A label of the log axis: three decimals at most, trailing zeros dropped, between 0.01
/// and 1000 (0.3, not 0.30000000000000004), else a power of ten (1e-5).
fn tick(y: f64) -> String {
    if (0.01..1000.0).contains(&y) {
        let s = format!("{y:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        format!("{y:.0e}")
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    charts: &[Chart],
    grid: (usize, usize),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 20))?;
    let areas = root.split_evenly(grid);
    for (&(panel, cut, across), area) in charts.iter().zip(areas) {
        let positive = cut
            .measured
            .iter()
            .chain(&cut.fitted)
            .map(|p| p.1)
            .filter(|&v| drawable(v));
        let (lo, hi) = positive.fold((f64::INFINITY, 0.0f64), |(l, h), v| (l.min(v), h.max(v)));
        let (lo, hi) = if lo.is_finite() && hi > 0.0 {
            // Finite, and at most 30 decades: plotters' log axis runs on for ever over a
            // range that is not (a model driven to 1e308 by bounds of infinite width).
            let hi = (hi * 2.0).min(f64::MAX);
            ((lo / 2.0).max(hi * 1e-30), hi)
        } else {
            (1e-3, 1.0)
        };
        let caption = format!(
            "θi = {}°, φi = {}°{}{}",
            panel.theta_in,
            panel.phi_in,
            if panel.reflection { ", reflection" } else { "" },
            if across { ", across" } else { "" }
        );
        let area = area
            .titled(&caption, ("sans-serif", 16))?
            .titled(&band_note(cut, across), ("sans-serif", 12))?;
        let mut chart = ChartBuilder::on(&area)
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(-90.0..90.0, (lo..hi).log_scale())?;
        let toward = match (across, panel.reflection) {
            (true, _) => "φi + 90°",
            (false, true) => "the mirror direction",
            (false, false) => "the through direction",
        };
        let normal = if panel.reflection {
            "normal"
        } else {
            "exit normal"
        };
        chart
            .configure_mesh()
            .x_desc(format!("angle from the {normal} (°), + toward {toward}"))
            .y_desc(if panel.reflection {
                "BRDF (1/sr)"
            } else {
                "BTDF (1/sr)"
            })
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| tick(*y))
            .label_style(("sans-serif", 12))
            .draw()?;
        // Many samples: small markers, and at most MAX_MARKERS of them (every k-th by abscissa).
        let stride = cut.measured.len().div_ceil(MAX_MARKERS).max(1);
        let (radius, width) = if cut.measured.len() > 400 {
            (1, 1)
        } else {
            (2, 2)
        };
        let drawn = |s: &[(f64, f64)]| {
            s.iter()
                .step_by(stride)
                .copied()
                .filter(|p| drawable(p.1))
                .collect::<Vec<_>>()
        };
        chart
            .draw_series(
                drawn(&cut.measured)
                    .into_iter()
                    .map(|p| Circle::new(p, radius, BLUE.filled())),
            )?
            .label("measured")
            .legend(|(x, y)| Circle::new((x, y), 3, BLUE.filled()));
        chart
            .draw_series(LineSeries::new(drawn(&cut.fitted), RED.stroke_width(width)))?
            .label("fitted")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED.stroke_width(2)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 12))
            .draw()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(theta_in: f64, theta_out: f64, phi_out: f64, btdf: f64) -> Point {
        Point {
            theta_in,
            phi_in: 0.0,
            theta_out,
            phi_out,
            btdf,
        }
    }

    #[test]
    fn panels_hold_the_plane_of_incidence_signed_toward_the_through_direction() {
        let pts = vec![
            point(30.0, 180.0, 0.0, 1.0),
            point(30.0, 180.0, 90.0, 1.0),
            point(30.0, 150.0, 180.0, 5.0),
            point(30.0, 150.0, 0.0, 0.5),
            point(30.0, 150.0, 90.0, 0.7),
            point(0.0, 170.0, 180.0, 2.0),
        ];
        let model = [1.1, 1.1, 4.9, 0.4, 0.6, 2.1];
        let p = panels(&pts, &model);
        assert_eq!(p.len(), 2);
        assert_eq!(
            p[0].plane.measured,
            vec![(-30.0, 0.5), (0.0, 1.0), (30.0, 5.0)]
        );
        assert_eq!(
            p[0].plane.fitted,
            vec![(-30.0, 0.4), (0.0, 1.1), (30.0, 4.9)]
        );
        assert_eq!(p[1].plane.measured, vec![(10.0, 2.0)]);
        assert!(!p[0].reflection);
        // An incidence measured on the light's side only: its reflection, + toward the mirror.
        let refl = vec![
            Point {
                phi_in: 0.0,
                ..point(40.0, 40.0, 180.0, 3.0)
            },
            point(40.0, 20.0, 0.0, 0.2),
        ];
        let q = panels(&refl, &[2.9, 0.25]);
        assert!(q[0].reflection);
        assert_eq!(q[0].plane.measured, vec![(-20.0, 0.2), (40.0, 3.0)]);
    }

    /// A transmission scan of incidence (30°, `phi_in`) on a regular grid: θo 100° to 180° by
    /// 5°, φo by 15°.
    fn grid(phi_in: f64) -> Vec<Point> {
        let mut pts = Vec::new();
        for i in 0..17 {
            for j in 0..24 {
                let (theta_out, phi_out) = (100.0 + 5.0 * f64::from(i), 15.0 * f64::from(j));
                pts.push(Point {
                    phi_in,
                    ..point(30.0, theta_out, phi_out, 1.0 + theta_out / 1000.0 + phi_out)
                });
            }
        }
        pts
    }

    /// The abscissae of the grid's samples at azimuths `plus` (+) and `minus` (−): θ from the
    /// exit normal 5° to 80°, the pole once.
    fn on_plane(plus: f64, minus: f64) -> Vec<(f64, f64)> {
        let mut want: Vec<(f64, f64)> = (1..17)
            .map(|i| 5.0 * f64::from(i))
            .flat_map(|a| {
                let btdf = |phi: f64| 1.0 + (180.0 - a) / 1000.0 + phi;
                [(a, btdf(plus)), (-a, btdf(minus))]
            })
            .collect();
        want.push((0.0, 1.18)); // The pole's first sample, at φo 0.
        want.sort_by(|a, b| a.0.total_cmp(&b.0));
        want
    }

    #[test]
    fn a_regular_grid_shows_exactly_its_ring_samples_on_the_plane() {
        let pts = grid(0.0);
        let model: Vec<f64> = pts.iter().map(|p| p.btdf * 2.0).collect();
        let p = panels(&pts, &model);
        assert_eq!(p.len(), 1);
        assert_eq!(p[0].plane.band, 0.0);
        assert_eq!(p[0].plane.measured, on_plane(180.0, 0.0));
        let doubled: Vec<(f64, f64)> = on_plane(180.0, 0.0)
            .into_iter()
            .map(|(x, y)| (x, y * 2.0))
            .collect();
        assert_eq!(p[0].plane.fitted, doubled);
        assert!(p[0].cross.is_none(), "one φi: isotropic");
        assert_eq!(
            band_note(&p[0].plane, false),
            "in-plane: the 33 samples on the plane of incidence"
        );
        // Asked for, the plane across: the rings' samples at 90° (+) and 270° (−).
        let q = panels_with(&pts, &model, true);
        let cross = q[0].cross.as_ref().expect("asked for");
        assert_eq!(cross.band, 0.0);
        assert_eq!(cross.measured, on_plane(90.0, 270.0));
        assert_eq!(q[0].plane, p[0].plane);
    }

    /// A spiral from the horizon to the pole of the reflection side, `turns` turns of `n`
    /// samples, each its own azimuth (none on a plane through a multiple of 90°).
    fn spiral(n: u32, turns: f64) -> Vec<Point> {
        (0..n)
            .map(|i| {
                let t = f64::from(i) / f64::from(n);
                let theta_out = 89.9 * (1.0 - t) + 0.05;
                let phi_out = (360.0 * turns * t + 0.123).rem_euclid(360.0) - 180.0;
                let btdf = 0.01 + (-(theta_out - 30.0).powi(2) / 50.0).exp();
                point(30.0, theta_out, phi_out, btdf)
            })
            .collect()
    }

    /// The angular distance (degrees) of the reflected direction (θo, φo) from the plane
    /// through the normal and the azimuth `phi`.
    fn distance(p: &Point, phi: f64) -> f64 {
        let d = [
            p.theta_out.to_radians().sin() * p.phi_out.to_radians().cos(),
            p.theta_out.to_radians().sin() * p.phi_out.to_radians().sin(),
        ];
        let normal = [-phi.to_radians().sin(), phi.to_radians().cos()];
        (d[0] * normal[0] + d[1] * normal[1])
            .abs()
            .asin()
            .to_degrees()
    }

    #[test]
    fn irregular_azimuths_get_a_band_of_stated_width() {
        let pts = spiral(4000, 40.0);
        let p = panels(&pts, &vec![0.5; pts.len()]);
        assert_eq!(p.len(), 1);
        assert!(p[0].reflection);
        let cut = &p[0].plane;
        assert!(cut.band > 0.0 && BANDS.contains(&cut.band), "{}", cut.band);
        // Exactly the samples within the band, each once, by abscissa.
        let within: Vec<&Point> = pts
            .iter()
            .filter(|q| distance(q, 0.0) <= cut.band + ON_PLANE)
            .collect();
        assert!(within.len() > 40, "{}", within.len());
        assert_eq!(cut.measured.len(), within.len());
        assert!(cut.measured.windows(2).all(|w| w[0].0 <= w[1].0));
        for q in within {
            let x = if q.phi_out.abs() > 90.0 {
                q.theta_out
            } else {
                -q.theta_out
            };
            assert!(cut.measured.contains(&(x, q.btdf)), "{q:?} missing");
        }
        // Most rings of 5° on each half hold a sample; a narrower band would leave out more.
        let rings = |w: f64| {
            let mut held: Vec<f64> = pts
                .iter()
                .filter(|q| distance(q, 0.0) <= w + ON_PLANE)
                .map(|q| {
                    let ring = (q.theta_out / RING).floor();
                    if q.phi_out.abs() > 90.0 {
                        ring
                    } else {
                        -1.0 - ring
                    }
                })
                .collect();
            held.sort_by(f64::total_cmp);
            held.dedup();
            held.len()
        };
        assert!(rings(cut.band) * 4 >= rings(5.0) * 3);
        let narrower = BANDS.iter().rev().find(|&&w| w < cut.band).unwrap();
        assert!(rings(*narrower) * 4 < rings(5.0) * 3);
        assert_eq!(
            band_note(cut, false),
            format!(
                "in-plane: {} samples within {}° of the plane of incidence",
                cut.measured.len(),
                cut.band
            )
        );
    }

    #[test]
    fn anisotropic_data_get_the_plane_across() {
        let mut pts = spiral(4000, 40.0);
        pts.extend(
            spiral(4000, 40.0)
                .into_iter()
                .map(|q| Point { phi_in: 90.0, ..q }),
        );
        assert!(anisotropic(&pts));
        let p = panels(&pts, &vec![0.5; pts.len()]);
        assert_eq!(p.len(), 2);
        for (panel, phi_in) in p.iter().zip([0.0, 90.0]) {
            assert_eq!(panel.phi_in, phi_in);
            let cross = panel.cross.as_ref().expect("anisotropic");
            assert!(cross.band > 0.0 && !cross.measured.is_empty());
            // Within the band of the plane through φi + 90°, + toward it.
            let across = phi_in + 90.0;
            let shown = pts[..4000]
                .iter()
                .filter(|q| distance(q, across) <= cross.band + ON_PLANE)
                .count();
            assert_eq!(cross.measured.len(), shown);
            let toward = pts[..4000]
                .iter()
                .filter(|q| distance(q, across) <= cross.band + ON_PLANE)
                .filter(|q| (q.phi_out - across).to_radians().cos() >= 0.0)
                .count();
            assert_eq!(cross.measured.iter().filter(|m| m.0 >= 0.0).count(), toward);
            assert!(band_note(cross, true).starts_with(&format!(
                "across: {shown} samples within {}° of the plane through φi + 90°",
                cross.band
            )));
        }
        assert!(!anisotropic(&spiral(10, 1.0)) && !anisotropic(&[]));
    }

    #[test]
    fn log_axis_labels_are_short() {
        assert_eq!(tick(0.30000000000000004), "0.3");
        assert_eq!(tick(1.0), "1");
        assert_eq!(tick(0.01), "0.01");
        assert_eq!(tick(1e-5), "1e-5");
        assert_eq!(tick(2000.0), "2e3");
    }

    #[test]
    fn odd_input_makes_panels_not_panics() {
        assert!(panels(&[], &[]).is_empty());
        let nan = f64::NAN;
        let pts = vec![
            point(nan, 150.0, 180.0, 1.0),
            point(nan, nan, 180.0, 1.0),
            point(30.0, 150.0, nan, nan),
            point(30.0, 150.0, 180.0, -1.0),
            point(30.0, 120.0, 90.0, 1.0),
        ];
        // A model shorter than the points: the rest unknown (NaN), not a panic.
        let p = panels_with(&pts, &[1.0], true);
        assert_eq!(p.len(), 2, "the NaN incidences are one");
        assert!(p[0].plane.measured.is_empty(), "no side to show");
        assert_eq!(p[1].plane.measured, vec![(30.0, -1.0)]);
        assert!(p[1].plane.fitted[0].1.is_nan());
        assert!(band_note(&p[1].plane, false).ends_with(", 1 not positive"));
        // Nothing near a plane: the widest band, said to hold nothing.
        let far = panels(&[point(30.0, 120.0, 90.0, 1.0)], &[1.0]);
        assert_eq!(far[0].plane.band, 5.0);
        assert_eq!(
            band_note(&far[0].plane, false),
            "in-plane: no samples within 5° of the plane of incidence"
        );
        let dir = std::env::temp_dir().join(format!("radcal-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (name, set) in [("odd", p), ("far", far), ("none", Vec::new())] {
            let (png, svg) = (
                dir.join(format!("{name}.png")),
                dir.join(format!("{name}.svg")),
            );
            write(&png, &svg, name, &set).unwrap();
            assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn many_samples_are_thinned_for_drawing_only() {
        let measured: Vec<(f64, f64)> = (0..9000)
            .map(|i| (-89.0 + f64::from(i) / 50.0, 0.1 + f64::from(i % 7) / 100.0))
            .collect();
        let cut = Cut {
            band: 1.0,
            fitted: measured.clone(),
            measured,
        };
        assert_eq!(
            band_note(&cut, false),
            "in-plane: 9000 samples within 1° of the plane of incidence, 1 in 3 drawn"
        );
        let panel = Panel {
            theta_in: 30.0,
            phi_in: 0.0,
            reflection: true,
            plane: cut,
            cross: None,
        };
        let dir = std::env::temp_dir().join(format!("radcal-plot-many-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (png, svg) = (dir.join("many.png"), dir.join("many.svg"));
        write(&png, &svg, "many", std::slice::from_ref(&panel)).unwrap();
        let circles = std::fs::read_to_string(&svg)
            .unwrap()
            .matches("<circle")
            .count();
        assert_eq!(
            circles,
            3000 + 1,
            "every third sample, and the legend's marker"
        );
        assert_eq!(panel.plane.measured.len(), 9000, "the panel keeps them all");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
