//! Plots of a fit as the seed shows them: measured against fitted BTDF in the plane of
//! incidence, one panel per incidence, on a log scale; PNG and SVG. The labels use a subset of
//! DejaVu Sans that ships with radcal (`DejaVuSans-LICENSE.txt`).

use crate::fit::Point;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// The font of the labels.
const FONT: &[u8] = include_bytes!("DejaVuSans-subset.ttf");

/// One panel: an incidence and its in-plane samples, as (signed outgoing angle, BTDF).
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    pub theta_in: f64,
    pub phi_in: f64,
    /// Whether it shows the reflection side (an incidence with no transmission samples).
    pub reflection: bool,
    pub measured: Vec<(f64, f64)>,
    pub fitted: Vec<(f64, f64)>,
}

/// The difference between two azimuths, in [0, 180].
fn azimuth_gap(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

/// The samples in the plane of incidence, per incidence: the transmission side, or the
/// reflection side for an incidence measured only there. The abscissa is the angle from that
/// side's normal, positive toward the straight-through direction (θo = 180° − θi) or the
/// mirror direction (θo = θi), both on the azimuth φi + 180°; `model` is the fitted BSDF at
/// each point.
pub fn panels(pts: &[Point], model: &[f64]) -> Vec<Panel> {
    let mut out: Vec<Panel> = Vec::new();
    for p in pts {
        if !out
            .iter()
            .any(|q| q.theta_in == p.theta_in && q.phi_in == p.phi_in)
        {
            out.push(Panel {
                theta_in: p.theta_in,
                phi_in: p.phi_in,
                reflection: false,
                measured: Vec::new(),
                fitted: Vec::new(),
            });
        }
    }
    for panel in &mut out {
        let idx: Vec<usize> = (0..pts.len())
            .filter(|&k| pts[k].theta_in == panel.theta_in && pts[k].phi_in == panel.phi_in)
            .collect();
        // Half the finest azimuth step of the scan, so that one ring sample falls in the plane.
        let mut phis: Vec<f64> = idx.iter().map(|&k| pts[k].phi_out).collect();
        phis.sort_by(f64::total_cmp);
        phis.dedup();
        let step = phis
            .windows(2)
            .map(|w| w[1] - w[0])
            .filter(|g| *g > 1e-9)
            .fold(f64::INFINITY, f64::min);
        let tol = if step.is_finite() { step / 2.0 } else { 0.5 };
        // The transmission side, or the reflection side where there is nothing else.
        panel.reflection = idx.iter().all(|&k| crate::fit::is_reflection(&pts[k]));
        let mut pole = false;
        for &k in &idx {
            let p = &pts[k];
            if crate::fit::is_reflection(p) != panel.reflection {
                continue;
            }
            // From the normal of the side shown; + toward the through (or mirror) direction.
            let from_normal = if panel.reflection {
                p.theta_out
            } else {
                180.0 - p.theta_out
            };
            let x = if from_normal.abs() < 1e-9 {
                if pole {
                    continue;
                }
                pole = true;
                0.0
            } else if azimuth_gap(p.phi_out, panel.phi_in + 180.0) <= tol {
                from_normal
            } else if azimuth_gap(p.phi_out, panel.phi_in) <= tol {
                -from_normal
            } else {
                continue;
            };
            panel.measured.push((x, p.btdf));
            panel.fitted.push((x, model[k]));
        }
        panel.measured.sort_by(|a, b| a.0.total_cmp(&b.0));
        panel.fitted.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    out
}

/// Writes the panels as `png` and `svg`.
pub fn write(png: &Path, svg: &Path, title: &str, panels: &[Panel]) -> Result<(), String> {
    static FONT_ONCE: std::sync::Once = std::sync::Once::new();
    FONT_ONCE.call_once(|| {
        // A font that does not load only costs the labels.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
    let cols = panels.len().clamp(1, 3);
    let rows = panels.len().div_ceil(cols).max(1);
    let size = (
        u32::try_from((420 * cols).max(760)).unwrap_or(1260),
        u32::try_from(320 * rows + 40).unwrap_or(1000),
    );
    let err = |e: &dyn std::fmt::Display| e.to_string();
    {
        let root = BitMapBackend::new(png, size).into_drawing_area();
        draw(&root, title, panels, (rows, cols)).map_err(|e| err(&e))?;
        root.present()
            .map_err(|e| format!("{}: {e}", png.display()))?;
    }
    let root = SVGBackend::new(svg, size).into_drawing_area();
    draw(&root, title, panels, (rows, cols)).map_err(|e| err(&e))?;
    root.present()
        .map_err(|e| format!("{}: {e}", svg.display()))?;
    Ok(())
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    panels: &[Panel],
    grid: (usize, usize),
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let root = root.titled(title, ("sans-serif", 20))?;
    let areas = root.split_evenly(grid);
    for (panel, area) in panels.iter().zip(areas) {
        let positive = panel
            .measured
            .iter()
            .chain(&panel.fitted)
            .map(|p| p.1)
            .filter(|v| *v > 0.0 && v.is_finite());
        let (lo, hi) = positive.fold((f64::INFINITY, 0.0f64), |(l, h), v| (l.min(v), h.max(v)));
        let (lo, hi) = if lo.is_finite() && hi > 0.0 {
            // Finite, and at most 30 decades: plotters' log axis runs on for ever over a
            // range that is not (a model driven to 1e308 by bounds of infinite width).
            let hi = (hi * 2.0).min(f64::MAX);
            ((lo / 2.0).max(hi * 1e-30), hi)
        } else {
            (1e-3, 1.0)
        };
        let mut chart = ChartBuilder::on(&area)
            .caption(
                format!(
                    "θi = {}°, φi = {}°{}",
                    panel.theta_in,
                    panel.phi_in,
                    if panel.reflection { ", reflection" } else { "" }
                ),
                ("sans-serif", 16),
            )
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(-90.0..90.0, (lo..hi).log_scale())?;
        chart
            .configure_mesh()
            .x_desc(if panel.reflection {
                "angle from the normal (°), + toward the mirror direction"
            } else {
                "angle from the exit normal (°), + toward the through direction"
            })
            .y_desc(if panel.reflection {
                "BRDF (1/sr)"
            } else {
                "BTDF (1/sr)"
            })
            .x_label_formatter(&|x| format!("{x:.0}"))
            .label_style(("sans-serif", 12))
            .draw()?;
        chart
            .draw_series(
                panel
                    .measured
                    .iter()
                    .filter(|p| p.1 > 0.0)
                    .map(|&p| Circle::new(p, 2, BLUE.filled())),
            )?
            .label("measured")
            .legend(|(x, y)| Circle::new((x, y), 3, BLUE.filled()));
        chart
            .draw_series(LineSeries::new(
                panel.fitted.iter().copied().filter(|p| p.1 > 0.0),
                RED.stroke_width(2),
            ))?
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
        assert_eq!(p[0].measured, vec![(-30.0, 0.5), (0.0, 1.0), (30.0, 5.0)]);
        assert_eq!(p[0].fitted, vec![(-30.0, 0.4), (0.0, 1.1), (30.0, 4.9)]);
        assert_eq!(p[1].measured, vec![(10.0, 2.0)]);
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
        assert_eq!(q[0].measured, vec![(-20.0, 0.2), (40.0, 3.0)]);
    }
}
