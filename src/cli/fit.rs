//! `radcal fit`: reading the data, setting up the model, writing the material and reports.
//! (Part of the command line: it prints and picks the exit status.)

use crate::fit::setup::{self, Said};
use crate::fit::{self, Model, Outcome, Setup};
use crate::material::{CalModel, TransVersion};
use std::fmt::Write as _;
use std::process::ExitCode;

/// The command's arguments.
#[derive(clap::Args, Debug)]
pub struct Request {
    /// trans, trans-4.0, or a transfunc .cal model.
    #[arg(long)]
    pub model: String,
    /// PAB-Opto files (DSF, BSDF or BTDF), one or more incidences.
    #[arg(long, num_args = 1.., required = true)]
    pub data: Vec<std::path::PathBuf>,
    /// Starting values of the real arguments A1,A2,... (trans: 1,1,1,0.05,0.1,0.8,0.5).
    #[arg(long, value_delimiter = ',')]
    pub params: Vec<f64>,
    /// The free arguments (default: A5,A6,A7 and any beyond, and A4 when the data hold the
    /// reflection hemisphere).
    #[arg(long, value_delimiter = ',')]
    pub free: Vec<String>,
    /// Arguments held at a value, as A1=1,A2=1.
    #[arg(long, value_delimiter = ',')]
    pub fix: Vec<String>,
    /// Bounds of arguments, as A7=0.01:1 (defaults: colours and fractions in [0, 1], trans's
    /// roughness in [0.001, 1], a .cal model's own arguments in [0, 1e6]).
    #[arg(long, value_delimiter = ',')]
    pub bounds: Vec<String>,
    /// A fit file: one argument per line, `An value [free|fixed] [lower upper]`, `#` comments;
    /// --params, --free, --fix and --bounds apply on top of it.
    #[arg(long, value_name = "FILE")]
    pub fit_file: Option<std::path::PathBuf>,
    /// The objective: seed (Σ((data − model)·cos θi)²), ngan (the same, each sample weighted
    /// by the solid angle it stands for) or relative (Σ((data − model)/data)²).
    #[arg(long, default_value = "seed")]
    pub objective: String,
    /// How many starting points: the given one, then the best of a particle swarm and a
    /// Halton sequence over the search box (bounds, or a decade either side of the start).
    #[arg(long, default_value_t = 1)]
    pub starts: usize,
    /// The .cal model's function.
    #[arg(long, default_value = "brtd")]
    pub function: String,
    /// Solid angle of the measuring source, sr.
    #[arg(long, default_value_t = 1e-5)]
    pub omega: f64,
    /// The folder to write into.
    #[arg(long)]
    pub out: std::path::PathBuf,
}

fn fail(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("radcal fit: {msg}");
    ExitCode::FAILURE
}

pub fn run(r: &Request) -> ExitCode {
    if !(r.omega > 0.0 && r.omega <= std::f64::consts::TAU) {
        return fail(format!(
            "--omega {}: a source's solid angle is in (0, 2 pi] sr",
            r.omega
        ));
    }
    if !(1..=1000).contains(&r.starts) {
        return fail(format!("--starts {}: between 1 and 1000", r.starts));
    }
    let Some(objective) = fit::Objective::parse(&r.objective) else {
        return fail(format!(
            "--objective {}: not one of seed, ngan, relative",
            r.objective
        ));
    };
    let lines = match &r.fit_file {
        Some(f) => {
            let name = f.display().to_string();
            let text = match std::fs::read_to_string(f) {
                Ok(t) => t,
                Err(e) => return fail(format!("{name}: {e}")),
            };
            match setup::parse_fit_file(&text, &name) {
                Ok(l) => l,
                Err(e) => return fail(e),
            }
        }
        None => Vec::new(),
    };
    let said = Said {
        params: &r.params,
        lines: &lines,
        free: &r.free,
        fix: &r.fix,
        bounds: &r.bounds,
    };
    let mut start = match setup::start_values(&said) {
        Ok(s) => s,
        Err(e) => return fail(e),
    };
    let (mut model, cal) = match r.model.as_str() {
        "trans" => (Model::Trans(TransVersion::Head), None),
        "trans-4.0" => (Model::Trans(TransVersion::V40), None),
        file => {
            let raypath = std::env::var("RAYPATH").ok();
            let Some(path) = crate::host::raypath::find_file(file, raypath.as_deref()) else {
                return fail(format!("cannot find file '{file}'"));
            };
            let text = match std::fs::read(&path) {
                Ok(b) => String::from_utf8_lossy(&b).into_owned(),
                Err(e) => return fail(format!("{}: {e}", path.display())),
            };
            let name = path
                .file_name()
                .map_or_else(|| file.to_owned(), |n| n.to_string_lossy().into_owned());
            match CalModel::new(&name, &text, &r.function, start.clone()) {
                Ok(m) => (Model::Cal(Box::new(m)), Some((name, text))),
                Err(e) => return fail(e.located(&path.display().to_string(), &text)),
            }
        }
    };
    if start.is_empty() {
        if cal.is_some() {
            return fail("a .cal model needs --params with the starting real arguments A1,A2,...");
        }
        start = setup::TRANS_START.to_vec();
    }
    let mut reals = match setup::reals(&said, start, cal.is_none()) {
        Ok(r) => r,
        Err(e) => return fail(e),
    };
    let mut scans = Vec::new();
    for f in &r.data {
        match crate::data::read_any(f) {
            Ok(s) => scans.extend(s),
            Err(e) => {
                eprintln!("{e}");
                return ExitCode::FAILURE;
            }
        }
    }
    let pts = match fit::points(&scans) {
        Ok(p) => p,
        Err(e) => return fail(e),
    };
    if let Err(e) = setup::free_rspec(&mut reals, &said, pts.iter().any(fit::is_reflection)) {
        return fail(e);
    }
    let setup = Setup {
        start: reals.start,
        free: reals.free,
        lower: reals.lower,
        upper: reals.upper,
        omega: r.omega,
        max_iterations: 200,
        objective,
        starts: r.starts,
    };
    let started = std::time::Instant::now();
    let bar = progress_bar(r.starts);
    let mut progress = |done: usize, _of: usize| bar.set_position(done as u64);
    let result = fit::fit(&mut model, &pts, &setup, &mut progress);
    bar.finish_and_clear();
    let outcome = match result {
        Ok(o) => o,
        Err(e) => return fail(e),
    };
    let seconds = started.elapsed().as_secs_f64();
    if let Err(e) = write_outputs(r, (&outcome, &pts), cal.as_ref(), seconds) {
        return fail(e);
    }
    print!("{}", report_text(r, &outcome, seconds));
    ExitCode::SUCCESS
}

/// The bar shown while the starts run (hidden for one start).
fn progress_bar(starts: usize) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(starts as u64);
    if starts > 1 {
        bar.set_style(
            indicatif::ProgressStyle::with_template("fit {bar:30} {pos}/{len} starts {elapsed}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
    } else {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    bar
}

fn material(r: &Request, o: &Outcome, cal: Option<&(String, String)>) -> String {
    let values: Vec<String> = o.params.iter().map(|p| format!("{}", p.value)).collect();
    let name = match cal {
        Some((file, _)) => file.trim_end_matches(".cal").to_owned(),
        None => r.model.replace(['-', '.'], "_"),
    };
    match cal {
        Some((file, _)) => format!(
            "# fitted by radcal fit (objective {}, RMS per point {})\nvoid transfunc {name}\n2 {} {file}\n0\n{} {}\n",
            r.objective,
            o.rms_per_point,
            r.function,
            values.len(),
            values.join(" ")
        ),
        None => format!(
            "# fitted by radcal fit (model {}, objective {}, RMS per point {})\nvoid trans {name}\n0\n0\n7 {}\n",
            r.model,
            r.objective,
            o.rms_per_point,
            values.join(" ")
        ),
    }
}

fn json_num(x: f64) -> String {
    if x.is_finite() {
        format!("{x}")
    } else {
        "null".into()
    }
}

fn report_json(r: &Request, o: &Outcome, seconds: f64) -> String {
    let mut s = String::from("{\n");
    let _ = writeln!(s, "  \"model\": {:?},", r.model);
    let _ = writeln!(s, "  \"objective\": {:?},", r.objective);
    let _ = writeln!(s, "  \"rms_per_point\": {},", json_num(o.rms_per_point));
    let _ = writeln!(s, "  \"cost\": {},", json_num(o.cost));
    let _ = writeln!(s, "  \"points\": {},", o.points);
    let _ = writeln!(s, "  \"iterations\": {},", o.iterations);
    let _ = writeln!(s, "  \"evaluations\": {},", o.evaluations);
    let _ = writeln!(s, "  \"starts\": {},", o.starts.len().max(1));
    let _ = writeln!(s, "  \"derivatives\": {:?},", o.derivatives);
    let _ = writeln!(s, "  \"seconds\": {},", json_num(seconds));
    s.push_str("  \"parameters\": {\n");
    let params: Vec<String> = o
        .params
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let se = p.stderr.map_or_else(|| "null".to_owned(), json_num);
            format!(
                "    \"A{}\": {{\"value\": {}, \"stderr\": {se}, \"free\": {}}}",
                i + 1,
                json_num(p.value),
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
                json_num(e.theta_in),
                json_num(e.phi_in),
                e.points,
                json_num(e.rms),
                json_num(e.tau_data),
                json_num(e.tau_model),
                json_num(e.rho_data),
                json_num(e.rho_model)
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
                json_num(*c)
            )
        })
        .collect();
    s.push_str(&cor.join(",\n"));
    s.push_str("\n  ],\n  \"unidentified\": [");
    let un: Vec<String> = o.unidentified.iter().map(|u| format!("{u:?}")).collect();
    s.push_str(&un.join(", "));
    s.push_str("]\n}\n");
    s
}

fn report_text(r: &Request, o: &Outcome, seconds: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "model {}, objective {} ({})",
        r.model,
        r.objective,
        fit::Objective::parse(&r.objective).map_or("", fit::Objective::formula)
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
    for (i, p) in o.params.iter().enumerate() {
        let se = p
            .stderr
            .map_or_else(String::new, |e| format!(" +- {e:.3e}"));
        let what = if p.free { "free" } else { "fixed" };
        let _ = writeln!(s, "  A{:<2} = {:<20}{se} ({what})", i + 1, p.value);
    }
    for e in &o.per_incidence {
        let _ = writeln!(
            s,
            "  theta_in {:>5}{}: {} points, RMS {:.6}, transmittance data {:.4} model {:.4}{}",
            e.theta_in,
            if e.phi_in == 0.0 {
                String::new()
            } else {
                format!(" phi_in {}", e.phi_in)
            },
            e.points,
            e.rms,
            e.tau_data,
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

fn write_outputs(
    r: &Request,
    (o, pts): (&Outcome, &[fit::Point]),
    cal: Option<&(String, String)>,
    seconds: f64,
) -> Result<(), String> {
    let err = |e: std::io::Error| format!("{}: {e}", r.out.display());
    std::fs::create_dir_all(&r.out).map_err(err)?;
    std::fs::write(r.out.join("material.rad"), material(r, o, cal)).map_err(err)?;
    std::fs::write(r.out.join("report.json"), report_json(r, o, seconds)).map_err(err)?;
    std::fs::write(r.out.join("report.txt"), report_text(r, o, seconds)).map_err(err)?;
    if let Some((file, text)) = cal {
        std::fs::write(r.out.join(file), text).map_err(err)?;
    }
    let title = format!(
        "{}: measured and fitted BSDF in the plane of incidence (RMS per point {:.4})",
        r.model.rsplit('/').next().unwrap_or(&r.model),
        o.rms_per_point
    );
    crate::fit::plot::write(
        &r.out.join("plot.png"),
        &r.out.join("plot.svg"),
        &title,
        &crate::fit::plot::panels(pts, &o.model),
    )?;
    Ok(())
}
