//! `radcal eval`: the BSDF a material applies, written as a table or as DSF files. (Part of
//! the command line: it parses, writes, prints and picks the exit status; the values are
//! [`crate::material::eval`]'s.)

use super::*;
use crate::data::{Scan, Side};
use crate::material::eval::{Hemisphere, Plan, eval};
use std::path::{Path, PathBuf};

/// The command's arguments.
#[derive(clap::Args, Debug)]
pub struct Request {
    /// The material: a .rad file (its only material with reals, or --name's), a built-in
    /// (trans, trans-4.0, plastic, metal; reals from --params) or a transfunc .cal model.
    #[arg(long)]
    pub model: String,
    /// The primitive of a .rad model (default: its only material with real arguments).
    #[arg(long)]
    pub name: Option<String>,
    /// The material's real arguments, comma separated (A1,A2,...; a .rad model: its own).
    #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
    pub params: Vec<f64>,
    /// The .cal model's function.
    #[arg(long, default_value = "brtd")]
    pub function: String,
    /// Polar angles of incidence in degrees, in [0, 90), comma separated.
    #[arg(
        long,
        value_delimiter = ',',
        required = true,
        allow_negative_numbers = true
    )]
    pub thetas: Vec<f64>,
    /// Azimuths of incidence in degrees, comma separated: every θ at each.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0",
        allow_negative_numbers = true
    )]
    pub phis: Vec<f64>,
    /// Grid step of the outgoing directions, degrees (polar angles at the cells' centres,
    /// azimuths 0, step, ... below 360).
    #[arg(
        long,
        value_name = "DEG",
        default_value_t = 5.0,
        allow_negative_numbers = true
    )]
    pub grid: f64,
    /// reflection, transmission or both (default: both for a material that transmits,
    /// reflection otherwise; an opaque material's transmission is zero).
    #[arg(long)]
    pub hemisphere: Option<String>,
    /// table (one file, NAME.txt) or dsf (one PAB-Opto file per incidence and hemisphere).
    #[arg(long, default_value = "table")]
    pub format: String,
    /// Solid angle of the source, sr.
    #[arg(long, default_value_t = 1e-5)]
    pub omega: f64,
    /// The folder to write into (created if need be).
    #[arg(short = 'o', long = "out")]
    pub out: PathBuf,
}

/// The output formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Format {
    Table,
    Dsf,
}

/// A usage error: the message, exit status 2.
fn usage(msg: impl std::fmt::Display) -> ExitCode {
    say!("radcal eval: {msg}");
    ExitCode::from(2)
}

/// A material's name as a file name: what is not a letter, a digit, `_`, `-` or `.` becomes
/// `_`.
fn file_stem(name: &str) -> String {
    let stem: String = name
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || "_-.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if stem.is_empty() { "eval".into() } else { stem }
}

/// Runs `radcal eval`.
pub fn run(r: &Request) -> ExitCode {
    let format = match r.format.as_str() {
        "table" => Format::Table,
        "dsf" => Format::Dsf,
        f => return usage(format!("--format {f}: expected table or dsf")),
    };
    let asked = match r.hemisphere.as_deref().map(|h| (h, Hemisphere::parse(h))) {
        None => None,
        Some((_, Some(h))) => Some(h),
        Some((h, None)) => {
            return usage(format!(
                "--hemisphere {h}: expected reflection, transmission or both"
            ));
        }
    };
    let raypath = std::env::var("RAYPATH").ok();
    let start = match crate::material::start::model(
        &r.model,
        r.name.as_deref(),
        &r.function,
        raypath.as_deref(),
    ) {
        Ok(s) => s,
        Err(e) => return usage(e),
    };
    let params = match (r.params.is_empty(), start.reals.is_empty()) {
        (true, _) => start.reals.clone(),
        (false, true) => r.params.clone(),
        (false, false) => {
            return usage(format!(
                "--params: the reals are those of {}; change them there",
                r.model
            ));
        }
    };
    let hemisphere = asked.unwrap_or_else(|| Hemisphere::of(&start.source));
    if !start.source.transmits() && hemisphere != Hemisphere::Reflection {
        say!(
            "radcal eval: note: {} does not transmit: its transmission hemisphere is zero",
            start.source.rad_type()
        );
    }
    let plan = Plan {
        source: start.source,
        params,
        thetas: r.thetas.clone(),
        phis: r.phis.clone(),
        grid: r.grid,
        omega: r.omega,
        hemisphere,
    };
    let scans = match eval(&plan) {
        Ok(s) => s,
        Err(e) => {
            say!("radcal eval: {}", plan.source.locate(&e));
            return ExitCode::FAILURE;
        }
    };
    if let Err(e) = crate::util::files::make_folder(&r.out) {
        say!("{e}");
        return ExitCode::from(2);
    }
    let inputs = inputs(&r.model, &plan);
    let stem = file_stem(&start.template.name);
    let written = match format {
        Format::Table => crate::data::write_tables(&scans)
            .map_err(|e| e.to_string())
            .and_then(|text| write(&r.out.join(format!("{stem}.txt")), &text, &inputs)),
        Format::Dsf => write_dsf(&scans, &stem, hemisphere, &r.out, &inputs),
    };
    match written {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            say!("{e}");
            ExitCode::FAILURE
        }
    }
}

/// The files eval reads, never written over: the `.rad` file and the `.cal` model.
fn inputs(model: &str, plan: &Plan) -> Vec<PathBuf> {
    let mut files = vec![PathBuf::from(model)];
    if let crate::material::Source::Cal { path, .. } = &plan.source {
        files.push(PathBuf::from(path));
    }
    files
}

/// Writes `text` to `dest` (through a temporary file), unless `dest` is one of `inputs`.
fn write(dest: &Path, text: &str, inputs: &[PathBuf]) -> Result<(), String> {
    if inputs
        .iter()
        .any(|i| crate::util::files::same_file(i, dest))
    {
        return Err(format!(
            "{}: is one of the inputs: not overwritten",
            dest.display()
        ));
    }
    crate::util::files::write_atomic(dest, text.as_bytes())
        .map_err(|e| format!("{}: cannot write: {e}", dest.display()))
}

/// One DSF file per scan: `STEM_θi_φi.dsf`, or with both hemispheres `STEM_θi_φi_reflection.dsf`
/// and `STEM_θi_φi_transmission.dsf` (as `data convert` splits a scan, pabopto2bsdf taking
/// one side per file).
fn write_dsf(
    scans: &[Scan],
    stem: &str,
    hemisphere: Hemisphere,
    out: &Path,
    inputs: &[PathBuf],
) -> Result<(), String> {
    let both = hemisphere.sides().len() > 1;
    for scan in scans {
        let side = match scan.samples.first().map(|s| scan.side_of(s.theta)) {
            Some(Side::Transmission) => "_transmission",
            _ => "_reflection",
        };
        let name = format!(
            "{stem}_{}_{}{}.dsf",
            scan.theta_in,
            scan.phi_in,
            if both { side } else { "" }
        );
        let text = crate::data::write_dsf(scan).map_err(|e| e.to_string())?;
        write(&out.join(name), &text, inputs)?;
    }
    Ok(())
}
