//! The command line: the only place that prints to the terminal or decides the exit status.
//! Everything it writes goes through `Out` (standard output) and `say!` (standard error):
//! a write that fails is a message and exit status 1, never a panic nor a silent 0.

/// A line on standard error. (If standard error itself cannot be written, there is nowhere
/// to say so: the failure is dropped rather than turned into a panic.)
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

mod data;
mod eval;
mod fit;
mod lint;
mod rcalc;
mod synth;

use data::{data_convert_main, data_info_main};
use lint::lint_main;
use rcalc::rcalc_main;
use synth::synth_main;

use clap::{Parser, Subcommand};
use std::io::Write;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};

/// Standard output as the subcommands write it (line-buffered, as Rust's stdout is), keeping
/// the first failure (a full disk, a closed pipe) for [`Out::finish`].
pub(crate) struct Out {
    w: std::io::StdoutLock<'static>,
    failed: Option<std::io::Error>,
}

impl Out {
    /// Standard output, locked for this subcommand.
    pub(crate) fn new() -> Out {
        Out {
            w: std::io::stdout().lock(),
            failed: None,
        }
    }

    /// Writes `text` (nothing more once a write has failed).
    pub(crate) fn put(&mut self, text: &str) {
        if self.failed.is_none()
            && let Err(e) = self.w.write_all(text.as_bytes())
        {
            self.failed = Some(e);
        }
    }

    /// Flushes; `status` if everything was written, else a message and exit status 1.
    pub(crate) fn finish(mut self, status: ExitCode) -> ExitCode {
        if self.failed.is_none()
            && let Err(e) = self.w.flush()
        {
            self.failed = Some(e);
        }
        match self.failed {
            Some(e) => {
                say!("radcal: cannot write to standard output: {e}");
                ExitCode::FAILURE
            }
            None => status,
        }
    }
}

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
    /// The BSDF a material applies, as rtrace renders it, over a grid of outgoing directions
    /// for each incidence: one table (DIR/NAME.txt, `θi φi θo φo BSDF`) or DSF files.
    ///
    /// NAME is the material's name (a built-in's or a .cal file's own). With --format dsf:
    /// one file per incidence, NAME_θi_φi.dsf, split into NAME_θi_φi_reflection.dsf and
    /// NAME_θi_φi_transmission.dsf with both hemispheres.
    Eval(crate::cli::eval::Request),
    /// Synthetic measurements from a model, as PAB-Opto DSF files (one per incidence) of the
    /// transmission hemisphere (a material that does not transmit: the reflection one).
    Synth {
        /// A material (FILE.rad, its only material with reals), a built-in (trans, trans-4.0,
        /// plastic, metal) or a transfunc .cal model (found as rtrace finds files).
        #[arg(long)]
        model: String,
        /// The material's real arguments, comma separated (A1,A2,...; a .rad model: its own).
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
        params: Vec<f64>,
        /// The .cal model's function.
        #[arg(long, default_value = "brtd")]
        function: String,
        /// Angles of incidence in degrees, comma separated.
        #[arg(long, value_delimiter = ',', required = true)]
        thetas: Vec<f64>,
        /// Azimuths of incidence in degrees, comma separated: each angle at each (files
        /// then named NAME_θ_φ.dsf).
        #[arg(long, value_delimiter = ',')]
        phis: Vec<f64>,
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
        /// The program that loads the files: rcalc, rtrace, pcomb, icalc, ev, rcomb, or gensurf (genrev and genworm alike).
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

/// The `radcal` command: parses the command line and runs the subcommand (on a thread with a
/// 1 GiB stack); returns its exit status.
pub fn run() -> ExitCode {
    let cli = Cli::parse();
    let work = move || match cli.command {
        Command::Rcalc { args } => rcalc_main(args),
        Command::Fit(request) => crate::cli::fit::run(&request),
        Command::Eval(request) => crate::cli::eval::run(&request),
        Command::Synth {
            model,
            params,
            function,
            thetas,
            phis,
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
            (thetas, phis),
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
    // One stack for every subcommand's evaluations: what rcalc evaluates, fit, synth and the
    // rest evaluate too.
    crate::calc::set_default_stack_budget(STACK - crate::calc::STACK_SLACK);
    match std::thread::Builder::new().stack_size(STACK).spawn(work) {
        Ok(h) => h.join().unwrap_or(ExitCode::FAILURE),
        Err(e) => {
            say!("radcal: cannot start: {e}");
            ExitCode::FAILURE
        }
    }
}
