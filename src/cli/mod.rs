//! The command line: the only place that prints to the terminal or decides the exit status.

mod fit;

use crate::lint;
use crate::rcalc;
use clap::{Parser, Subcommand};
use std::io::Write;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};

/// Stack for the thread that parses and evaluates (deep recursion in a `.cal` program ends in
/// a clear error well before this is used up).
const STACK: usize = 1 << 30;

#[derive(Parser, Debug)]
#[command(
    name = "radcal",
    version,
    about = "Radiance's .cal language: rcalc, lint, and BTDF model fitting"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// A drop-in rcalc: `radcal rcalc [--ieee] [--interp] [--jit-after=N] [rcalc options]
    /// [file ...]`.
    ///
    /// Takes rcalc's own options (-e -f -n -w -u -l -b -tS -s -i -o -id -if -iD -iF -od -of -oD
    /// -oF -in -on -p -P). `--ieee` lets NaN and Inf through, as the -ffast-math builds of
    /// Radiance do; the default follows Radiance's source (domain and range errors warn and
    /// give 0). `--interp` evaluates with the interpreter instead of native code;
    /// `--jit-after=N` interprets the first N records (1,024) before it compiles the program
    /// (0: compiled before the first). `-f` files are searched through RAYPATH.
    #[command(disable_help_flag = true)]
    Rcalc {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Fit a model to measured BTDF data and write the Radiance material that renders it.
    ///
    /// Writes DIR/material.rad, DIR/report.txt, DIR/report.json and, for a .cal model, a
    /// copy of the .cal file that material.rad names.
    Fit(crate::cli::fit::Request),
    /// Synthetic measurements from a model, as PAB-Opto DSF files (one per incidence) of the
    /// transmission hemisphere.
    Synth {
        /// A transfunc .cal model (found as rcalc -f finds files), or trans, or trans-4.0.
        #[arg(long)]
        model: String,
        /// The material's real arguments, comma separated (A1,A2,...).
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
        params: Vec<f64>,
        /// The .cal model's function.
        #[arg(long, default_value = "brtd")]
        function: String,
        /// Angles of incidence in degrees, comma separated.
        #[arg(long, value_delimiter = ',', required = true)]
        thetas: Vec<f64>,
        /// Grid step of the outgoing directions, degrees.
        #[arg(long, default_value_t = 5.0)]
        grid: f64,
        /// Relative Gaussian noise on each value.
        #[arg(long, default_value_t = 0.0)]
        noise: f64,
        /// Seed of the noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Solid angle of the source, sr.
        #[arg(long, default_value_t = 1e-5)]
        omega: f64,
        /// Sample the reflection hemisphere too.
        #[arg(long)]
        reflection: bool,
        /// The folder to write into (created if need be).
        #[arg(short = 'o', long = "out")]
        out: std::path::PathBuf,
    },
    /// Measurement data (PAB-Opto goniophotometer files).
    #[command(subcommand)]
    Data(DataCommand),
    /// Check .cal files and report every problem with its place.
    ///
    /// Every syntax error (the parser recovers at `;`), then the rules (`--explain CODE`
    /// documents one). Exit status: 0 without errors (warnings allowed), 1 with errors, 2 when
    /// a file cannot be read.
    Lint {
        /// The program that loads the files: rcalc, rtrace, pcomb, icalc, rcomb, or gensurf (genrev and genworm alike).
        #[arg(long, default_value = "rcalc")]
        host: String,
        /// text (code frames) or json.
        #[arg(long, default_value = "text")]
        format: String,
        /// Report syntax errors only.
        #[arg(long)]
        syntax_only: bool,
        /// Print the documentation of a rule (a code such as CAL010, or its name) and exit.
        #[arg(long, value_name = "CODE")]
        explain: Option<String>,
        /// A scene file whose materials load .cal files: check them as rtrace uses them
        /// (function files are found next to it, then through RAYPATH).
        #[arg(long, value_name = "FILE.rad")]
        material: Option<std::path::PathBuf>,
        /// A file loaded with the checked ones, as rcalc's -f: its definitions exist, its
        /// findings are not shown (found through RAYPATH like rcalc's).
        #[arg(short = 'f', value_name = "FILE")]
        load: Vec<String>,
        /// An expression loaded with the checked files, as rcalc's -e.
        #[arg(short = 'e', value_name = "EXPR")]
        expr: Vec<String>,
        /// The .cal files.
        #[arg(required_unless_present_any = ["explain", "material"])]
        files: Vec<std::path::PathBuf>,
    },
}

#[derive(Subcommand, Debug)]
enum DataCommand {
    /// Convert files to DSF (pabopto2bsdf's input), BTDF or a plain table
    /// (`θi φi θo φo BSDF`); raw detector files are normalised by the beam's flux first.
    Convert {
        /// dsf, btdf or table.
        #[arg(long)]
        to: String,
        /// An unobstructed-beam scan whose integral is the beam's flux (for raw files).
        #[arg(long, conflicts_with = "beam_flux")]
        beam: Option<std::path::PathBuf>,
        /// The beam's flux as a number, in the raw files' units times sr (for raw files).
        #[arg(long)]
        beam_flux: Option<f64>,
        /// Which outgoing hemisphere to keep: transmission, reflection, or both (a scan with
        /// both is then written as two files, `NAME_reflection` and `NAME_transmission`, as
        /// pabopto2bsdf takes one side per file). Samples exactly at 90 degrees belong to
        /// neither and are left out, with a note.
        #[arg(long, default_value = "both")]
        hemisphere: String,
        /// Resample onto a regular grid of this many degrees in θ and φ (cell means at the
        /// cell centres); a peak narrower than two cells is reported.
        #[arg(long, value_name = "DEG")]
        grid: Option<f64>,
        /// With --grid: fold φ about the plane of incidence (isotropic samples).
        #[arg(long, requires = "grid")]
        isotropic: bool,
        /// The folder to write into (created if need be).
        #[arg(short = 'o', long = "out")]
        out: std::path::PathBuf,
        /// PAB-Opto files.
        #[arg(required = true)]
        files: Vec<std::path::PathBuf>,
    },
    /// Counts, incidence, angle ranges, sample name and the direct-hemispherical
    /// transmittance estimated from the samples, for each file.
    Info {
        /// Print a JSON array, one object per file.
        #[arg(long)]
        json: bool,
        /// PAB-Opto files (`#format: theta phi DSF|BSDF|BRDF|BTDF`, or raw `[uA]`).
        #[arg(required = true)]
        files: Vec<std::path::PathBuf>,
    },
}

pub fn run() -> ExitCode {
    let cli = Cli::parse();
    let work = move || match cli.command {
        Command::Rcalc { args } => rcalc_main(args),
        Command::Fit(request) => crate::cli::fit::run(&request),
        Command::Synth {
            model,
            params,
            function,
            thetas,
            grid,
            noise,
            seed,
            omega,
            reflection,
            out,
        } => synth_main(
            &model,
            params,
            function,
            thetas,
            (grid, noise, seed, omega, reflection),
            &out,
        ),
        Command::Data(DataCommand::Info { json, files }) => data_info_main(json, &files),
        Command::Data(DataCommand::Convert {
            to,
            beam,
            beam_flux,
            hemisphere,
            grid,
            isotropic,
            out,
            files,
        }) => {
            let grid = grid.map(|g| (g, isotropic));
            data_convert_main(
                &to,
                beam.as_deref(),
                beam_flux,
                &hemisphere,
                grid,
                &out,
                &files,
            )
        }
        Command::Lint {
            host,
            format,
            syntax_only,
            explain,
            material,
            load,
            expr,
            files,
        } => lint_main(
            &host,
            &format,
            (syntax_only, &load, expr),
            explain.as_deref(),
            material.as_deref(),
            &files,
        ),
    };
    match std::thread::Builder::new().stack_size(STACK).spawn(work) {
        Ok(h) => h.join().unwrap_or(ExitCode::FAILURE),
        Err(e) => {
            eprintln!("radcal: cannot start: {e}");
            ExitCode::FAILURE
        }
    }
}

fn rcalc_main(mut args: Vec<String>) -> ExitCode {
    let mut settings = rcalc::Settings {
        argv0: "rcalc".into(),
        raypath: std::env::var("RAYPATH").ok(),
        stack_budget: STACK - (8 << 20),
        jit_after: rcalc::JIT_AFTER,
        stdin_fd: Some(0),
        ..rcalc::Settings::default()
    };
    let mut bad = None;
    let files_start = args
        .iter()
        .position(|a| !a.starts_with('-'))
        .unwrap_or(args.len());
    let before = args.len();
    let mut k = 0;
    args.retain(|a| {
        k += 1;
        let after = a.strip_prefix("--jit-after=");
        let ours = k <= files_start && (a == "--ieee" || a == "--interp" || after.is_some());
        if ours && a == "--ieee" {
            settings.mode = crate::calc::ErrorMode::Ieee;
        }
        if ours && a == "--interp" {
            settings.engine = rcalc::Engine::Interp;
        }
        if ours && let Some(n) = after {
            match n.parse() {
                Ok(n) => settings.jit_after = n,
                Err(_) => bad = Some(a.clone()),
            }
        }
        !ours
    });
    if let Some(a) = bad {
        eprintln!("rcalc: {a}: expected a number of records");
        return ExitCode::FAILURE;
    }
    let _ = before;
    let stdin = std::io::stdin();
    // (As a named file is read: 64 KB at a time.)
    let mut input = std::io::BufReader::with_capacity(1 << 16, stdin.lock());
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::with_capacity(1 << 16, stdout.lock());
    let stderr: rcalc::Stderr = Arc::new(Mutex::new(std::io::stderr()));
    let status = rcalc::run(&args, &settings, &mut input, &mut out, &stderr);
    let _ = out.flush();
    ExitCode::from(u8::try_from(status).unwrap_or(1))
}

fn lint_main(
    host: &str,
    format: &str,
    (syntax_only, load, mut context): (bool, &[String], Vec<String>),
    explain: Option<&str>,
    material: Option<&std::path::Path>,
    files: &[std::path::PathBuf],
) -> ExitCode {
    if let Some(code) = explain {
        return match lint::explain(code) {
            Some(doc) => {
                print!("{doc}");
                ExitCode::SUCCESS
            }
            None => {
                eprintln!("radcal lint: no rule {code}");
                ExitCode::from(2)
            }
        };
    }
    let Some(host) = lint::LintHost::parse(host) else {
        eprintln!(
            "radcal lint: unknown host {host} (rcalc, rtrace, pcomb, icalc, rcomb or gensurf)"
        );
        return ExitCode::from(2);
    };
    let json = match format {
        "text" => false,
        "json" => true,
        _ => {
            eprintln!("radcal lint: unknown format {format} (text or json)");
            return ExitCode::from(2);
        }
    };
    let raypath = std::env::var("RAYPATH").ok();
    let mut sources: Vec<(String, String)> =
        context.drain(..).map(|e| ("-e".to_owned(), e)).collect();
    for f in load {
        let Some(path) = crate::host::raypath::find_file(f, raypath.as_deref()) else {
            eprintln!("radcal lint: cannot find file \"{f}\"");
            return ExitCode::from(2);
        };
        match std::fs::read(&path) {
            Ok(b) => sources.push((
                path.display().to_string(),
                String::from_utf8_lossy(&b).into_owned(),
            )),
            Err(e) => {
                eprintln!("{}: cannot read: {e}", path.display());
                return ExitCode::from(2);
            }
        }
    }
    let mut status = 0u8;
    let mut objects = Vec::new();
    let mut out = std::io::stdout().lock();
    // A broken -e or -f source is an error of its own (rcalc would stop there).
    for (name, text) in &sources {
        let errors = crate::syntax::parser::parse(text).errors;
        if !errors.is_empty() {
            status = 1;
        }
        if json {
            objects.extend(lint::json_objects(name, text, &errors));
        } else {
            for d in &errors {
                let _ = write!(out, "{}", d.render(name, text));
            }
        }
    }
    context = sources.into_iter().map(|(_, t)| t).collect();
    let settings = lint::Settings {
        host,
        syntax_only,
        context,
    };
    if let Some(scene) = material {
        let text = match std::fs::read(scene) {
            Ok(b) => String::from_utf8_lossy(&b).into_owned(),
            Err(e) => {
                eprintln!("{}: cannot read: {e}", scene.display());
                return ExitCode::from(2);
            }
        };
        for (name, src, found) in lint::material::check_material(scene, &text, raypath.as_deref()) {
            if lint::has_errors(&found) {
                status = 1;
            }
            if json {
                objects.extend(lint::json_objects(&name, &src, &found));
            } else {
                for d in &found {
                    let _ = write!(out, "{}", d.render(&name, &src));
                }
            }
        }
    }
    for f in files {
        let name = f.display().to_string();
        let text = match std::fs::read(f) {
            Ok(b) => String::from_utf8_lossy(&b).into_owned(),
            Err(e) => {
                eprintln!("{name}: cannot read: {e}");
                status = 2;
                continue;
            }
        };
        let found = lint::check(&text, &settings);
        if lint::has_errors(&found) && status == 0 {
            status = 1;
        }
        if json {
            objects.extend(lint::json_objects(&name, &text, &found));
        } else {
            for d in &found {
                let _ = write!(out, "{}", d.render(&name, &text));
            }
        }
    }
    if json {
        let _ = write!(out, "{}", lint::to_json(&objects));
    }
    ExitCode::from(status)
}

fn data_info_main(json: bool, files: &[std::path::PathBuf]) -> ExitCode {
    let mut status = 0u8;
    let mut objects = Vec::new();
    let mut out = std::io::stdout().lock();
    for f in files {
        match crate::data::read_any(f) {
            Ok(scans) => {
                for scan in &scans {
                    let info = crate::data::info(scan);
                    if json {
                        objects.push(info.to_json());
                    } else {
                        let _ = write!(out, "{}", info.to_text());
                    }
                }
            }
            Err(e) => {
                eprintln!("{e}");
                status = 1;
            }
        }
    }
    if json {
        let _ = writeln!(
            out,
            "[{}]",
            objects
                .iter()
                .map(|o| o.trim_end())
                .collect::<Vec<_>>()
                .join(",\n")
        );
    }
    ExitCode::from(status)
}

fn data_convert_main(
    to: &str,
    beam: Option<&std::path::Path>,
    beam_flux: Option<f64>,
    hemisphere: &str,
    grid: Option<(f64, bool)>,
    out: &std::path::Path,
    files: &[std::path::PathBuf],
) -> ExitCode {
    use crate::data::Side;
    let sides: &[Side] = match hemisphere {
        "transmission" => &[Side::Transmission],
        "reflection" => &[Side::Reflection],
        "both" => &[Side::Reflection, Side::Transmission],
        _ => {
            eprintln!(
                "radcal data convert: --hemisphere {hemisphere}: expected transmission, reflection or both"
            );
            return ExitCode::from(2);
        }
    };
    let ext = match to {
        "dsf" => "dsf",
        "btdf" => "btdf",
        "table" => "txt",
        _ => {
            eprintln!("radcal data convert: --to {to}: expected dsf, btdf or table");
            return ExitCode::from(2);
        }
    };
    let flux = match (beam, beam_flux) {
        (Some(b), _) => match crate::data::read(b).and_then(|s| crate::data::beam_flux(&s)) {
            Ok(f) => Some(f),
            Err(e) => {
                eprintln!("{e}");
                return ExitCode::FAILURE;
            }
        },
        (None, f) => f,
    };
    if let Err(e) = std::fs::create_dir_all(out) {
        eprintln!("{}: cannot create: {e}", out.display());
        return ExitCode::from(2);
    }
    let mut status = 0u8;
    for f in files {
        let file_stem = f
            .file_stem()
            .map_or_else(|| "data".into(), |s| s.to_string_lossy().into_owned());
        let scans = match crate::data::read_any(f) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("{e}");
                status = 1;
                continue;
            }
        };
        let several = scans.len() > 1;
        for scan in scans {
            let stem = if several {
                format!("{file_stem}_{}", scan.theta_in)
            } else {
                file_stem.clone()
            };
            let scan = match (scan.kind.is_raw(), flux) {
                (true, Some(flux)) => crate::data::normalise(&scan, flux),
                (true, None) => Err(crate::data::DataError::new(
                    &scan.file,
                    0,
                    None,
                    "raw detector data: give the beam's flux with --beam FILE or --beam-flux X",
                )),
                (false, _) => Ok(scan),
            };
            let scan = match scan {
                Ok(s) => s,
                Err(e) => {
                    eprintln!("{e}");
                    status = 1;
                    continue;
                }
            };
            let counts = scan.hemisphere_counts();
            if counts.grazing > 0 {
                eprintln!(
                    "{}: {} samples at theta = 90 belong to neither hemisphere and are not written",
                    scan.file, counts.grazing
                );
            }
            let present: Vec<Side> = sides
                .iter()
                .copied()
                .filter(|&s| scan.hemisphere(s).next().is_some())
                .collect();
            for &side in &present {
                let mut part = scan.only(side);
                if let Some((step, isotropic)) = grid {
                    match crate::data::resample(&part, step, isotropic) {
                        Ok(r) => {
                            if let Some(w) = r.narrow_peak {
                                eprintln!(
                                    "{}: the peak is {w:.2} degrees wide (FWHM), narrower than two cells of the {step} degree grid: it will be smeared; use a finer grid",
                                    scan.file
                                );
                            }
                            part = r.scan;
                        }
                        Err(e) => {
                            eprintln!("{e}");
                            status = 1;
                            continue;
                        }
                    }
                }
                let name = if present.len() > 1 {
                    format!(
                        "{stem}_{}.{ext}",
                        if side == Side::Reflection {
                            "reflection"
                        } else {
                            "transmission"
                        }
                    )
                } else {
                    format!("{stem}.{ext}")
                };
                let text = match to {
                    "dsf" => crate::data::write_dsf(&part),
                    "btdf" => crate::data::write_btdf(&part),
                    _ => crate::data::write_table(&part),
                };
                let dest = out.join(name);
                match text {
                    Ok(text) => {
                        if let Err(e) = std::fs::write(&dest, text) {
                            eprintln!("{}: cannot write: {e}", dest.display());
                            status = 1;
                        }
                    }
                    Err(e) => {
                        eprintln!("{e}");
                        status = 1;
                    }
                }
            }
            if present.is_empty() {
                eprintln!("{}: no samples in the {hemisphere} hemisphere", scan.file);
                status = 1;
            }
        }
    }
    ExitCode::from(status)
}

fn synth_main(
    model: &str,
    params: Vec<f64>,
    function: String,
    thetas: Vec<f64>,
    (grid, noise, seed, omega, reflection): (f64, f64, u64, f64, bool),
    out: &std::path::Path,
) -> ExitCode {
    use crate::material::TransVersion;
    use crate::material::synth::{Plan, Source, synth};
    let source = match model {
        "trans" => Source::Trans(TransVersion::Head),
        "trans-4.0" => Source::Trans(TransVersion::V40),
        file => {
            let raypath = std::env::var("RAYPATH").ok();
            let Some(path) = crate::host::raypath::find_file(file, raypath.as_deref()) else {
                eprintln!("radcal synth: cannot find file '{file}'");
                return ExitCode::from(2);
            };
            let text = match std::fs::read(&path) {
                Ok(b) => String::from_utf8_lossy(&b).into_owned(),
                Err(e) => {
                    eprintln!("{}: cannot read: {e}", path.display());
                    return ExitCode::from(2);
                }
            };
            let name = path
                .file_name()
                .map_or_else(|| file.to_owned(), |n| n.to_string_lossy().into_owned());
            Source::Cal {
                name,
                text,
                func: function,
            }
        }
    };
    let stem = model
        .rsplit('/')
        .next()
        .unwrap_or(model)
        .trim_end_matches(".cal")
        .to_owned();
    let plan = Plan {
        source,
        params,
        thetas,
        grid,
        noise,
        seed,
        omega,
        reflection,
    };
    let scans = match synth(&plan) {
        Ok(s) => s,
        Err(e) => {
            let shown = match &plan.source {
                Source::Cal { name, text, .. } => e.located(name, text),
                Source::Trans(_) => e.to_string(),
            };
            eprintln!("radcal synth: {shown}");
            return ExitCode::FAILURE;
        }
    };
    if let Err(e) = std::fs::create_dir_all(out) {
        eprintln!("{}: cannot create: {e}", out.display());
        return ExitCode::from(2);
    }
    for s in &scans {
        let dest = out.join(format!("{stem}_{}.dsf", s.theta_in));
        if let Err(e) = crate::data::write_dsf_file(s, &dest) {
            eprintln!("{e}");
            return ExitCode::FAILURE;
        }
    }
    ExitCode::SUCCESS
}
