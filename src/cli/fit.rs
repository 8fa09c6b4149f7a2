//! `radcal fit`: reading the data, setting up the model, writing the material and reports.
//! (Part of the command line: it prints and picks the exit status.)

use crate::fit::report::{self, Named};
use crate::fit::setup::{self, Said};
use crate::fit::{self, Outcome, Setup};
use crate::material::{Source, rad, start};
use crate::util::files;
use std::process::ExitCode;

/// The command's arguments.
#[derive(clap::Args, Debug)]
pub struct Request {
    /// The model: a start material (FILE.rad: its type, strings and reals), a built-in
    /// (trans, trans-4.0, plastic, metal; plastic2, metal2, trans2 with u along x), or a
    /// transfunc .cal model.
    #[arg(long)]
    pub model: String,
    /// The primitive of a .rad model to fit (default: its only material with real
    /// arguments).
    #[arg(long)]
    pub name: Option<String>,
    /// PAB-Opto files (DSF, BSDF or BTDF), one or more incidences.
    #[arg(long, num_args = 1.., required = true)]
    pub data: Vec<std::path::PathBuf>,
    /// Starting values of the real arguments A1,A2,... (trans: 1,1,1,0.05,0.1,0.8,0.5;
    /// plastic: 0.5,0.5,0.5,0.05,0.1; metal: 0.5,0.5,0.5,0.8,0.1; a .rad model: its reals).
    #[arg(long, value_delimiter = ',')]
    pub params: Vec<f64>,
    /// The free arguments (default: trans's and transfunc's A5 and beyond, and A4 when the
    /// data hold the reflection hemisphere; plastic's, metal's, plasfunc's and metfunc's grey
    /// colour, A4 and beyond). A1, A2 or A3 frees the grey colour: one value for the three.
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
    /// by the solid angle it stands for), relative (Σ((data − model)/data)²) or dsf (the
    /// residuals of what the instrument measures, DSF = BSDF·|cos θo|: for raw scans, whose
    /// noise the division by cos θo blows up near grazing).
    #[arg(long, default_value = "seed")]
    pub objective: String,
    /// How many starting points: the given one, then the best of a particle swarm and a
    /// Halton sequence over the search box (bounds, or a decade either side of the start).
    #[arg(long, default_value_t = 1)]
    pub starts: usize,
    /// The calibration factor of the data (measured = gain × model): `free` fits it (a raw
    /// scan normalised with --beam-flux 1, say), a number fixes it; not written into the
    /// material.
    #[arg(long, default_value = "1")]
    pub gain: String,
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
    say!("radcal fit: {msg}");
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
            "--objective {}: not one of seed, ngan, relative, dsf",
            r.objective
        ));
    };
    let Some(gain) = fit::Gain::parse(&r.gain) else {
        return fail(format!("--gain {}: `free` or a positive number", r.gain));
    };
    let lines = match fit_file(r) {
        Ok(l) => l,
        Err(e) => return fail(e),
    };
    let chosen = match choose(r) {
        Ok(c) => c,
        Err(e) => return fail(e),
    };
    let said = Said {
        params: if chosen.reals.is_empty() {
            &r.params
        } else {
            &chosen.reals
        },
        lines: &lines,
        free: &r.free,
        fix: &r.fix,
        bounds: &r.bounds,
    };
    let start = match start_values(&chosen, &said) {
        Ok(s) => s,
        Err(e) => return fail(e),
    };
    let source = &chosen.source;
    let mut model = match source.load(start.clone()) {
        Ok(m) => m,
        Err(e) => return fail(source.locate(&e)),
    };
    let cal = source.file().map(|(n, t)| (n.to_owned(), t.to_owned()));
    if let Err(e) = report::check_folder(&r.out, source.file()) {
        return fail(e);
    }
    let layout = setup::Layout::of(source);
    let mut reals = match setup::reals(&said, start, &layout) {
        Ok(r) => r,
        Err(e) => return fail(e),
    };
    let pts = match points(r) {
        Ok(p) => p,
        Err(status) => return status,
    };
    if let Err(e) = setup::follow_data(&mut reals, &said, &layout, &setup::Seen::of(&pts)) {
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
        tied: reals.tied,
        notes: reals.notes,
        gain,
    };
    let started = std::time::Instant::now();
    let bar = progress_bar(r.starts);
    let mut progress = |done: usize, _of: usize| bar.set_position(done as u64);
    let result = fit::fit(&mut model, &pts, &setup, &mut progress);
    bar.finish_and_clear();
    let outcome = match result {
        Ok(o) => o,
        Err(e) => return fail(source.locate(&e)),
    };
    let seconds = started.elapsed().as_secs_f64();
    if let Err(e) = write_outputs(
        r,
        (&outcome, &pts),
        (&chosen.template, cal.as_ref()),
        seconds,
    ) {
        return fail(e);
    }
    let mut out = super::Out::new();
    out.put(&report::text(&named(r), &outcome, seconds));
    out.finish(ExitCode::SUCCESS)
}

/// The model `--model` names, with a `.rad` model's reals (`--params` is then refused).
fn choose(r: &Request) -> Result<start::Start, String> {
    let raypath = std::env::var("RAYPATH").ok();
    let chosen = start::model(&r.model, r.name.as_deref(), &r.function, raypath.as_deref())?;
    if !chosen.reals.is_empty() && !r.params.is_empty() {
        return Err(format!(
            "--params: the start values are the reals of {}; change them there",
            r.model
        ));
    }
    Ok(chosen)
}

/// The starting reals: what the user said, or a built-in's defaults; refused where the
/// material written at the end would be one Radiance does not take.
fn start_values(chosen: &start::Start, said: &Said<'_>) -> Result<Vec<f64>, String> {
    let mut start = setup::start_values(said).map_err(|e| e.to_string())?;
    if start.is_empty() {
        match &chosen.source {
            Source::Builtin(b) => start = b.default_start().to_vec(),
            Source::Aniso { kind, .. } => start = kind.default_start().to_vec(),
            Source::Cal { .. } => {
                return Err(
                    "a .cal model needs --params with the starting real arguments A1,A2,..."
                        .to_owned(),
                );
            }
        }
    }
    rad::check(chosen.template.ptype, start.len()).map_err(|e| e.to_string())?;
    Ok(start)
}

/// The lines of the fit file, if there is one.
fn fit_file(r: &Request) -> Result<Vec<setup::FitLine>, String> {
    let Some(f) = &r.fit_file else {
        return Ok(Vec::new());
    };
    let name = f.display().to_string();
    let text = std::fs::read_to_string(f).map_err(|e| format!("{name}: {e}"))?;
    setup::parse_fit_file(&text, &name).map_err(|e| e.to_string())
}

/// The data files' samples as BSDF points (a file holding fewer points than its header
/// announces said so); the exit status, with the reason said, where they cannot be read.
fn points(r: &Request) -> Result<Vec<fit::Point>, ExitCode> {
    let mut scans = Vec::new();
    for f in &r.data {
        match crate::data::read_any(f) {
            Ok(s) => {
                for w in s.iter().filter_map(crate::data::Scan::count_warning) {
                    say!("{w}");
                }
                scans.extend(s);
            }
            Err(e) => {
                say!("{e}");
                return Err(ExitCode::FAILURE);
            }
        }
    }
    fit::points(&scans).map_err(fail)
}

/// What the reports name of the request.
fn named(r: &Request) -> Named<'_> {
    Named {
        model: &r.model,
        objective: &r.objective,
        function: &r.function,
    }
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

fn write_outputs(
    r: &Request,
    (o, pts): (&Outcome, &[fit::Point]),
    (template, cal): (&start::Template, Option<&(String, String)>),
    seconds: f64,
) -> Result<(), String> {
    let material = report::material(&named(r), o, template).map_err(|e| e.to_string())?;
    report::check_folder(&r.out, cal.map(|(n, t)| (n.as_str(), t.as_str())))?;
    files::make_folder(&r.out)?;
    let mut outputs = vec![
        ("material.rad".to_owned(), material),
        (
            "report.json".to_owned(),
            report::json(&named(r), o, seconds),
        ),
        ("report.txt".to_owned(), report::text(&named(r), o, seconds)),
    ];
    if let Some((file, text)) = cal {
        outputs.push((file.clone(), text.clone()));
    }
    for (name, text) in outputs {
        let path = r.out.join(name);
        files::write_atomic(&path, text.as_bytes())
            .map_err(|e| format!("{}: cannot write: {e}", path.display()))?;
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
