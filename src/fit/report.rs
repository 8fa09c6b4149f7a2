//! The reports of a fit: the material, `report.json` and `report.txt`.

use crate::fit::Outcome;
use crate::material::rad;
use crate::material::start::Template;
use crate::util::json;
use std::fmt::Write as _;

/// What the reports name beside the outcome: the model and objective as the user gave them,
/// and a `.cal` model's function.
#[derive(Debug, Clone, Copy)]
pub struct Named<'a> {
    /// `trans`, `trans-4.0` or the `.cal` file as given.
    pub model: &'a str,
    /// The objective's name.
    pub objective: &'a str,
    /// The `.cal` model's function.
    pub function: &'a str,
}

/// The fitted material as a `.rad` primitive: a comment line naming the fit, then the
/// primitive of `template` (the start material's type, name and strings) with the fitted
/// reals.
pub fn material(r: &Named<'_>, o: &Outcome, template: &Template) -> Result<String, rad::Refused> {
    let values: Vec<f64> = o.params.iter().map(|p| p.value).collect();
    Ok(format!(
        "# fitted by radcal fit (model {}, objective {}, RMS per point {})\n{}",
        r.model.rsplit(['/', '\\']).next().unwrap_or(r.model),
        r.objective,
        o.rms_per_point,
        template.write(&values)?
    ))
}

/// A real for a reader: Rust's shortest digits that read back to it, in exponent form where
/// they would run past 16 digits of zeros (`1e308`, not 309 digits; `9.4e-175`).
fn real(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 || (1e-5..1e16).contains(&a) || !a.is_finite() {
        x.to_string()
    } else {
        format!("{x:e}")
    }
}

/// `report.json`: the fit's figures, each parameter, each incidence, the correlations.
pub fn json(r: &Named<'_>, o: &Outcome, seconds: f64) -> String {
    let mut s = String::from("{\n");
    let _ = writeln!(s, "  \"model\": {},", json::string(r.model));
    let _ = writeln!(s, "  \"objective\": {},", json::string(r.objective));
    let _ = writeln!(s, "  \"rms_per_point\": {},", json::number(o.rms_per_point));
    let _ = writeln!(s, "  \"cost\": {},", json::number(o.cost));
    let _ = writeln!(s, "  \"points\": {},", o.points);
    let _ = writeln!(s, "  \"iterations\": {},", o.iterations);
    let _ = writeln!(s, "  \"evaluations\": {},", o.evaluations);
    let _ = writeln!(s, "  \"starts\": {},", o.starts.len().max(1));
    let _ = writeln!(s, "  \"derivatives\": {},", json::string(&o.derivatives));
    let _ = writeln!(s, "  \"seconds\": {},", json::number(seconds));
    let _ = writeln!(
        s,
        "  \"gain\": {{\"value\": {}, \"stderr\": {}, \"free\": {}}},",
        json::number(o.gain.value),
        o.gain
            .stderr
            .map_or_else(|| "null".to_owned(), json::number),
        o.gain.free
    );
    s.push_str("  \"parameters\": {\n");
    let params: Vec<String> = o
        .params
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let se = p.stderr.map_or_else(|| "null".to_owned(), json::number);
            format!(
                "    \"A{}\": {{\"value\": {}, \"stderr\": {se}, \"free\": {}}}",
                i + 1,
                json::number(p.value),
                p.free
            )
        })
        .collect();
    s.push_str(&params.join(",\n"));
    s.push_str("\n  },\n  \"per_incidence\": [\n");
    let inc: Vec<String> = o
        .per_incidence
        .iter()
        .map(|e| {
            format!(
                "    {{\"theta_in\": {}, \"phi_in\": {}, \"points\": {}, \"rms\": {}, \"tau_data\": {}, \"tau_model\": {}, \"rho_data\": {}, \"rho_model\": {}}}",
                json::number(e.theta_in),
                json::number(e.phi_in),
                e.points,
                json::number(e.rms),
                json::number(e.tau_data),
                json::number(e.tau_model),
                json::number(e.rho_data),
                json::number(e.rho_model)
            )
        })
        .collect();
    s.push_str(&inc.join(",\n"));
    s.push_str("\n  ],\n  \"correlations\": [\n");
    let cor: Vec<String> = o
        .correlations
        .iter()
        .map(|(a, b, c)| {
            format!(
                "    {{\"a\": \"A{}\", \"b\": \"A{}\", \"r\": {}}}",
                a + 1,
                b + 1,
                json::number(*c)
            )
        })
        .collect();
    s.push_str(&cor.join(",\n"));
    s.push_str("\n  ],\n  \"unidentified\": [");
    let un: Vec<String> = o.unidentified.iter().map(|u| json::string(u)).collect();
    s.push_str(&un.join(", "));
    s.push_str("]\n}\n");
    s
}

/// `report.txt`, also printed: the fit's figures for a reader.
pub fn text(r: &Named<'_>, o: &Outcome, seconds: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "model {}, objective {} ({})",
        r.model,
        r.objective,
        crate::fit::Objective::parse(r.objective).map_or("", crate::fit::Objective::formula)
    );
    let _ = writeln!(
        s,
        "{} points, {} iterations ({} evaluations, {} start{}), {seconds:.2} s",
        o.points,
        o.iterations,
        o.evaluations,
        o.starts.len().max(1),
        if o.starts.len() > 1 { "s" } else { "" }
    );
    let _ = writeln!(s, "derivatives: {}", o.derivatives);
    let _ = writeln!(
        s,
        "RMS per point: {:.6} (sqrt of the mean of ((data - model) cos theta_in)^2); objective {:.6e}",
        o.rms_per_point, o.cost
    );
    let line = |s: &mut String, name: &str, p: &crate::fit::Param| {
        let se = p
            .stderr
            .map_or_else(String::new, |e| format!(" +- {e:.3e}"));
        let what = match (p.free, p.stderr) {
            (true, Some(_)) => "free",
            (true, None) => "free, not determined by the data",
            (false, _) => "fixed",
        };
        let _ = writeln!(s, "  {name:<3} = {:<20}{se} ({what})", real(p.value));
    };
    if o.gain.free || o.gain.value != 1.0 {
        line(&mut s, "gain", &o.gain);
    }
    for (i, p) in o.params.iter().enumerate() {
        line(&mut s, &format!("A{}", i + 1), p);
    }
    for e in &o.per_incidence {
        let _ = writeln!(
            s,
            "  theta_in {:>5}{}: {} points, RMS {:.6}, transmittance data {:.4}{} model {:.4}{}",
            e.theta_in,
            if e.phi_in == 0.0 {
                String::new()
            } else {
                format!(" phi_in {}", e.phi_in)
            },
            e.points,
            e.rms,
            e.tau_data,
            if e.tau_data < 0.0 {
                " (negative: offset noise or bad calibration)"
            } else {
                ""
            },
            e.tau_model,
            if e.rho_data > 0.0 || e.rho_model > 0.0 {
                format!(
                    ", reflectance data {:.4} model {:.4}",
                    e.rho_data, e.rho_model
                )
            } else {
                String::new()
            }
        );
    }
    for u in &o.unidentified {
        let _ = writeln!(s, "note: {u}");
    }
    s
}

/// Whether a fit may write its files into `dir`: a folder that does not exist yet, or one
/// without an earlier fit, or with an earlier fit of the same model (whose files are then
/// replaced). Refused: `dir` a file; a folder with the fit of another model (its `.cal`
/// would be left stale beside the new material); a file of the `.cal` model's name that is
/// not the model. `cal`: the `.cal` model's file name and text.
pub fn check_folder(dir: &std::path::Path, cal: Option<(&str, &str)>) -> Result<(), String> {
    if !dir.exists() {
        return Ok(());
    }
    if !dir.is_dir() {
        return Err(format!("{}: is a file, not a folder", dir.display()));
    }
    if let Ok(old) = std::fs::read_to_string(dir.join("material.rad")) {
        let old_cal = fitted_cal(&old);
        if old_cal.as_deref() != cal.map(|c| c.0) {
            let what = old_cal.unwrap_or_else(|| "trans".to_owned());
            return Err(format!(
                "{}: holds the fit of {what} (material.rad); remove it or choose another --out",
                dir.display()
            ));
        }
    }
    if let Some((name, text)) = cal
        && let Ok(there) = std::fs::read(dir.join(name))
        && there != text.as_bytes()
    {
        return Err(format!(
            "{}: exists and is not the model being fitted; it would be overwritten: choose another --out",
            dir.join(name).display()
        ));
    }
    Ok(())
}

/// The `.cal` file a material of [`material`] names (a `transfunc`, `plasfunc` or
/// `metfunc`; `None` for a built-in or a file it did not write).
fn fitted_cal(material: &str) -> Option<String> {
    let mut lines = material.lines().skip_while(|l| l.starts_with('#'));
    let head = lines.next()?;
    let ptype = head.split_whitespace().nth(1)?;
    crate::material::FuncKind::of_type(ptype)?;
    lines.next()?.split_whitespace().nth(2).map(str::to_owned)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reals_far_from_one_are_written_with_an_exponent() {
        assert_eq!(real(0.8208442322669776), "0.8208442322669776");
        assert_eq!(real(1e308), "1e308");
        assert_eq!(real(9.4303e-175), "9.4303e-175");
        assert_eq!(real(-2.5e-6), "-2.5e-6");
        assert_eq!(real(0.0), "0");
        assert_eq!(real(45.0), "45");
    }

    #[test]
    fn a_folder_with_another_models_fit_or_another_cal_is_refused() {
        let dir = std::env::temp_dir().join(format!("radcal-report-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        assert!(check_folder(&dir, Some(("m.cal", "x"))).is_ok());
        std::fs::create_dir_all(&dir).unwrap();
        let rad = "# fitted by radcal fit\nvoid transfunc m\n2 brtd m.cal\n0\n6 1 1 1 0 1 0\n";
        std::fs::write(dir.join("material.rad"), rad).unwrap();
        std::fs::write(dir.join("m.cal"), "x").unwrap();
        assert!(check_folder(&dir, Some(("m.cal", "x"))).is_ok());
        let e = check_folder(&dir, Some(("other.cal", "y"))).unwrap_err();
        assert!(
            e.ends_with("holds the fit of m.cal (material.rad); remove it or choose another --out"),
            "{e}"
        );
        assert!(
            check_folder(&dir, None)
                .unwrap_err()
                .contains("holds the fit of m.cal")
        );
        let e = check_folder(&dir, Some(("m.cal", "changed"))).unwrap_err();
        assert!(e.contains("is not the model being fitted"), "{e}");
        let file = dir.join("material.rad");
        assert!(
            check_folder(&file, None)
                .unwrap_err()
                .ends_with("is a file, not a folder")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
