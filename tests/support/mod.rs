//! What the test binaries share, each helper once: the reference Radiance ([`radiance()`]),
//! the paths of the fixtures and models, the `radcal` binary of this build, calculators, and
//! synthetic scans and measurement geometry.
//!
//! Each binary includes this module from its `main.rs` (`#[path = "../support/mod.rs"]`).

#![allow(dead_code)] // Each test binary uses its own part of this module.

pub mod pgii;
mod radiance;

#[allow(unused_imports)] // The engines binary runs no Radiance.
pub use radiance::{Radiance, radiance};

use radcal::calc::env::Channels;
use radcal::data::{Kind, Sample, Scan};
use radcal::material::Source;
use radcal::material::synth::Plan;
use radcal::material::{Geometry, direction};
use radcal::{Calc, ErrorMode, Fatal, Host};
use std::path::{Path, PathBuf};
use std::process::Command;

// ------------------------------------------------------------------------------------------
// Paths

/// The path of the crate's file `REL` (the crate's path is UTF-8).
pub fn crate_file(rel: &str) -> String {
    format!("{}/{rel}", env!("CARGO_MANIFEST_DIR"))
}

/// The path of `tests/fixtures/REL`.
pub fn fixture(rel: &str) -> String {
    crate_file(&format!("tests/fixtures/{rel}"))
}

/// The path of the shipped model `calfiles/NAME`.
pub fn calfile(name: &str) -> String {
    crate_file(&format!("calfiles/{name}"))
}

/// The text of the shipped model `calfiles/NAME`.
pub fn calfile_text(name: &str) -> String {
    let path = calfile(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {path}: {e}"))
}

/// The folder `NAME` under the target's folder for test files, made if missing.
pub fn tmp_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    std::fs::create_dir_all(&dir)
        .unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    dir
}

/// [`tmp_dir`], emptied of what an earlier run left.
pub fn fresh_dir(name: &str) -> PathBuf {
    let _ = std::fs::remove_dir_all(Path::new(env!("CARGO_TARGET_TMPDIR")).join(name));
    tmp_dir(name)
}

/// The paths of the files in `dir`, sorted.
pub fn files_in(dir: &Path) -> Vec<String> {
    let mut files: Vec<String> = std::fs::read_dir(dir)
        .map(|d| {
            d.flatten()
                .map(|e| e.path().display().to_string())
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    files
}

// ------------------------------------------------------------------------------------------
// The radcal binary

/// The `radcal` binary of this build.
pub const RADCAL: &str = env!("CARGO_BIN_EXE_radcal");

/// A command running [`RADCAL`].
pub fn radcal_command() -> Command {
    Command::new(RADCAL)
}

/// Runs `radcal ARGS`: exit status, stdout, stderr.
pub fn radcal(args: &[&str]) -> (i32, String, String) {
    let out = radcal_command().args(args).output().expect("radcal runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Runs `radcal synth ARGS -o DIR` (asserting it succeeds) and returns the files it wrote.
pub fn synth(dir: &Path, args: &[&str]) -> Vec<String> {
    let mut all = vec!["synth"];
    all.extend_from_slice(args);
    all.extend(["-o", dir.to_str().expect("a UTF-8 path")]);
    let (code, _, err) = radcal(&all);
    assert_eq!(code, 0, "radcal {}: {err}", all.join(" "));
    files_in(dir)
}

/// Two synthetic transmission scans of the bundled model (0° and 30°, a 10° grid), written
/// into `dir`.
pub fn model_scans(dir: &Path) -> Vec<String> {
    synth(
        dir,
        &[
            "--model",
            &calfile("newTrans_brtd.cal"),
            "--params",
            "1,1,1,0.0287632,0.82,0.656,0.2",
            "--thetas",
            "0,30",
            "--grid",
            "10",
        ],
    )
}

/// A copy of the DSF file `from` at `to` with its data lines changed by `f(theta, phi,
/// value)` (`None` drops the line) and its header kept.
pub fn edited_dsf(
    from: &str,
    to: &Path,
    mut f: impl FnMut(&str, &str, f64) -> Option<String>,
) -> String {
    let text = std::fs::read_to_string(from).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        if line.starts_with('#') || w.len() != 3 {
            out.push_str(line);
            out.push('\n');
        } else if let Some(l) = f(w[0], w[1], w[2].parse().unwrap()) {
            out.push_str(&l);
            out.push('\n');
        }
    }
    std::fs::write(to, out).unwrap();
    to.to_str().unwrap().to_string()
}

/// Runs `radcal fit OPTIONS --data DATA... --out OUT`: exit status, stdout, stderr.
pub fn fit(options: &[&str], data: &[String], out: &Path) -> (i32, String, String) {
    let mut args = vec!["fit"];
    args.extend_from_slice(options);
    args.push("--data");
    args.extend(data.iter().map(String::as_str));
    args.extend(["--out", out.to_str().expect("a UTF-8 path")]);
    radcal(&args)
}

/// The number after `key` in a fit's `report.json` text.
pub fn report_number(json: &str, key: &str) -> f64 {
    let at = json.find(key).unwrap_or_else(|| panic!("{key} in {json}")) + key.len();
    let rest = json[at..].trim_start();
    let end = rest
        .find([',', '}', '\n'])
        .unwrap_or_else(|| panic!("no end to {key} in {json}"));
    rest[..end]
        .trim()
        .parse()
        .unwrap_or_else(|e| panic!("{key} in {json}: {e}"))
}

/// The fitted value of parameter `name` (`A5`) in a fit's `report.json` text.
pub fn report_value(json: &str, name: &str) -> f64 {
    report_number(json, &format!("\"{name}\": {{\"value\":"))
}

/// The real arguments of the last primitive of a material file's text.
pub fn material_reals(material: &str) -> Vec<f64> {
    material
        .lines()
        .last()
        .expect("a material")
        .split_whitespace()
        .skip(1)
        .map(|x| x.parse().expect("a number"))
        .collect()
}

/// Splits a command line into words, with single and double quotes as a shell reads them (a
/// quoted part keeps its spaces; there is no other escape). `Err` for an unclosed quote.
pub fn shell_words(s: &str) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    let mut word: Option<String> = None;
    let mut quote = None;
    for c in s.chars() {
        match (quote, c) {
            (None, '\'' | '"') => {
                quote = Some(c);
                word.get_or_insert_with(String::new);
            }
            (Some(q), c) if c == q => quote = None,
            (None, c) if c.is_whitespace() => out.extend(word.take()),
            (_, c) => word.get_or_insert_with(String::new).push(c),
        }
    }
    if let Some(q) = quote {
        return Err(format!("unclosed {q} in {s:?}"));
    }
    out.extend(word);
    Ok(out)
}

// ------------------------------------------------------------------------------------------
// Calculators

/// A calculator for `host` in error mode `mode`, with `src` loaded.
pub fn calc(host: Host, mode: ErrorMode, src: &str) -> Calc {
    let mut c = Calc::new(host);
    c.set_mode(mode);
    load(&mut c, None, src);
    c
}

/// Loads `src` (the file `name`, or expressions) into `c`, with no input channels; panics with
/// the error.
pub fn load(c: &mut Calc, name: Option<&str>, src: &str) {
    c.load(name, src, &mut Channels::default())
        .unwrap_or_else(|e| panic!("{}: {e}", name.unwrap_or(src)));
}

/// One record through `c`, a tick of its own, with the input channels `chans`: each output
/// channel and its value, in order, or the fatal error.
pub fn record(c: &mut Calc, chans: &[f64]) -> Result<Vec<(i32, f64)>, Fatal> {
    let mut env = Channels(chans.to_vec());
    c.advance();
    let mut out = Vec::new();
    c.chanout(&mut env, &mut |n, v| out.push((n, v)))?;
    Ok(out)
}

// ------------------------------------------------------------------------------------------
// Scans and geometry

/// A scan named `file` of `kind`, for light from (`theta_in`, 0), of `samples`.
pub fn scan(file: &str, kind: Kind, theta_in: f64, samples: Vec<Sample>) -> Scan {
    Scan {
        file: file.into(),
        kind,
        theta_in,
        phi_in: 0.0,
        up_phi: 0.0,
        sample_name: None,
        metadata: Vec::new(),
        samples,
    }
}

/// A Lambertian transmitter of transmittance `tau`, lit from (`theta_in`, 0) on the front: a
/// scan of `kind` with a sample at each outgoing θ of `thetas` (the back hemisphere, over 90°)
/// and φ of `phis`, θ by θ. A sample's value is τ/π (a BTDF, as BSDF and BRDF files have it),
/// or in a DSF scan τ/π·|cos θ|.
pub fn lambertian(kind: Kind, theta_in: f64, tau: f64, thetas: &[f64], phis: &[f64]) -> Scan {
    let dsf = kind == Kind::Dsf;
    let mut samples = Vec::new();
    for &theta in thetas {
        for &phi in phis {
            let btdf = tau / std::f64::consts::PI;
            samples.push(Sample {
                theta,
                phi,
                value: if dsf {
                    btdf * theta.to_radians().cos().abs()
                } else {
                    btdf
                },
                line: 0,
            });
        }
    }
    scan("lambertian", kind, theta_in, samples)
}

/// `from`, `from + step`, ... below `to` (each the last plus `step`).
pub fn steps(from: f64, step: f64, to: f64) -> Vec<f64> {
    let mut out = Vec::new();
    let mut x = from;
    while x < to {
        out.push(x);
        x += step;
    }
    out
}

/// A noise-free `radcal synth` plan of `source` with the real arguments `params`: transmission
/// samples at the incidences `thetas`, on a grid of `grid` degrees (seed 1, a source of 1e-5
/// sr).
pub fn plan(source: Source, params: &[f64], thetas: &[f64], grid: f64) -> Plan {
    Plan {
        source,
        params: params.to_vec(),
        thetas: thetas.to_vec(),
        phis: Vec::new(),
        grid,
        noise: 0.0,
        seed: 1,
        omega: 1e-5,
        reflection: false,
    }
}

/// The `.cal` model `text`, named `name`, with its function `brtd`, as a synth source.
pub fn cal_source(name: &str, text: &str) -> Source {
    Source::Cal {
        kind: radcal::material::FuncKind::Transfunc,
        path: name.into(),
        name: name.into(),
        text: text.into(),
        func: "brtd".into(),
        transform: Vec::new(),
    }
}

/// A sample in z = 0 (front normal +z), light from (`theta_in`, `phi_in`), seen from
/// (`theta_out`, `phi_out`), a source of `omega` sr.
pub fn geometry(theta_in: f64, phi_in: f64, theta_out: f64, phi_out: f64, omega: f64) -> Geometry {
    Geometry {
        normal: [0.0, 0.0, 1.0],
        light: direction(theta_in, phi_in),
        view: direction(theta_out, phi_out).map(|c| -c),
        omega,
    }
}

/// The grey value of a colour: the mean of its three channels.
pub fn grey(v: [f64; 3]) -> f64 {
    (v[0] + v[1] + v[2]) / 3.0
}
