//! `cargo bench --bench fit_plastic`: issue #20's speed requirement. A reflection scan of
//! the real pgII scan's size and incidence (127,039 samples, θi 26.8421°, φi 0, each at its
//! own direction along a golden-angle spiral over the hemisphere up to θo 89.99°) made by
//! radcal's own `plastic` (reals 0.55 0.55 0.55 0.04 0.12, 3 % noise), written as a table;
//! the whole `radcal fit --model plastic --data TABLE --out DIR` process (reading, fitting,
//! writing the material, the reports and the plots), timed from its spawn to its exit,
//! against scipy's `least_squares` (method trf, radcal's default bounds) on a numpy port of
//! plastic's formula (benches/fit_plastic.py), from radcal's default start, with the seed's
//! objective, its geometry computed and its data in memory before its clock starts. Runs
//! alternate (one radcal process, then one scipy fit, [`RUNS`] times, after one untimed
//! run of each); prints each run's times and ratio, the median and range of the ratios,
//! whether the 10x target is met, and the objective each side reached (scipy's also as
//! radcal's formula evaluates it at scipy's solution).
//!
//! Needs Python 3 with numpy and scipy (made under target/scipy-ref on first use, as for
//! `--bench fit_scipy`).

mod common;

use common::{field, python, script, target, write_table};
use radcal::fit::Point;
use radcal::material::{Builtin, Geometry, direction};
use rand::{Rng, SeedableRng, rngs::StdRng};
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{ChildStdout, Command, ExitCode, Stdio};
use std::time::Instant;

/// The plastic that makes the data: r g b ρs roughness.
const TRUTH: [f64; 5] = [0.55, 0.55, 0.55, 0.04, 0.12];
/// radcal fit's default start for plastic, in the free parameters A1 (grey), A4, A5.
const START: [f64; 3] = [0.5, 0.05, 0.1];
/// The real scan's incidence (θi, φi), degrees, and its number of samples.
const INCIDENCE: (f64, f64) = (26.8421, 0.0);
const POINTS: u32 = 127_039;
/// The farthest polar angle of a sample, degrees.
const HORIZON: f64 = 89.99;
/// Relative Gaussian noise on each value.
const NOISE: f64 = 0.03;
/// The source's solid angle, sr (radcal fit's default `--omega`).
const OMEGA: f64 = 1e-5;
/// Timed runs of each side.
const RUNS: usize = 5;
/// Issue #20's target: radcal's whole process this many times faster than scipy's fit.
const TARGET: f64 = 10.0;

/// The samples: a golden-angle spiral, uniform in solid angle (cos θo evenly spaced), every
/// sample its own azimuth, the BRDF of [`TRUTH`] with [`NOISE`] (seeded).
fn scan() -> Vec<Point> {
    let golden = 180.0 * (3.0 - 5f64.sqrt());
    let low = HORIZON.to_radians().cos();
    let light = direction(INCIDENCE.0, INCIDENCE.1);
    let n = f64::from(POINTS);
    let mut rng = StdRng::seed_from_u64(20_180_116);
    (0..POINTS)
        .map(|k| {
            let k = f64::from(k);
            let theta_out = (1.0 - (k + 0.5) / n * (1.0 - low)).acos().to_degrees();
            let phi_out = (k * golden) % 360.0 - 180.0;
            let brdf = Builtin::Plastic.bsdf(&TRUTH, &geometry(light, theta_out, phi_out))[0];
            // Box-Muller, from (0, 1] and [0, 1).
            let (u, v): (f64, f64) = (1.0 - rng.random::<f64>(), rng.random());
            let gauss = (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos();
            Point {
                theta_in: INCIDENCE.0,
                phi_in: INCIDENCE.1,
                theta_out,
                phi_out,
                btdf: brdf * (1.0 + NOISE * gauss),
            }
        })
        .collect()
}

/// A sample's geometry as radcal fit makes it: the normal +z, the ray from the viewer.
fn geometry(light: [f64; 3], theta_out: f64, phi_out: f64) -> Geometry {
    Geometry {
        normal: [0.0, 0.0, 1.0],
        light,
        view: direction(theta_out, phi_out).map(|c| -c),
        omega: OMEGA,
    }
}

/// The seed's objective of plastic's reals `(grey, ρs, roughness)` on the samples, by
/// radcal's formula: Σ((data − model)·cos θi)².
fn cost(pts: &[Point], (grey, rspec, rough): (f64, f64, f64)) -> f64 {
    let light = direction(INCIDENCE.0, INCIDENCE.1);
    let reals = [grey, grey, grey, rspec, rough];
    pts.iter()
        .map(|p| {
            let g = geometry(light, p.theta_out, p.phi_out);
            let v = Builtin::Plastic.bsdf(&reals, &g);
            let r = (p.btdf - (v[0] + v[1] + v[2]) / 3.0) * p.theta_in.to_radians().cos();
            r * r
        })
        .sum()
}

/// One `radcal fit` process, from spawn to exit: its time (s) and its report.json.
fn radcal(table: &Path, out: &Path) -> Result<(f64, String), String> {
    let _ = std::fs::remove_dir_all(out);
    let t = Instant::now();
    let run = Command::new(env!("CARGO_BIN_EXE_radcal"))
        .args(["fit", "--model", "plastic", "--data"])
        .arg(table)
        .arg("--out")
        .arg(out)
        .output()
        .map_err(|e| format!("radcal: {e}"))?;
    let secs = t.elapsed().as_secs_f64();
    if !run.status.success() {
        return Err(format!(
            "radcal fit: {}",
            String::from_utf8_lossy(&run.stderr)
        ));
    }
    let report = std::fs::read_to_string(out.join("report.json"))
        .map_err(|e| format!("{}: {e}", out.join("report.json").display()))?;
    Ok((secs, report))
}

/// The next JSON line of the scipy process (one per fit).
fn scipy_line(out: &mut BufReader<ChildStdout>) -> Result<String, String> {
    let mut line = String::new();
    match out.read_line(&mut line) {
        Ok(n) if n > 0 => Ok(line.trim().to_owned()),
        Ok(_) => Err("fit_plastic.py ended early (see its message above)".to_owned()),
        Err(e) => Err(format!("fit_plastic.py: {e}")),
    }
}

/// The median and the range of some numbers.
fn median_range(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    let median = if v.len() % 2 == 1 {
        v[m]
    } else {
        f64::midpoint(v[m - 1], v[m])
    };
    (median, v[0], v[v.len() - 1])
}

fn main() -> ExitCode {
    match bench() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fit_plastic: {e}");
            ExitCode::FAILURE
        }
    }
}

fn bench() -> Result<(), String> {
    let py = python()?;
    let dir = target().join("fit-bench").join("plastic");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let pts = scan();
    let table = dir.join("scan.txt");
    write_table(&table, &pts);
    let out = dir.join("fit");

    // One scipy process for every fit: it reads the table and computes the geometry once,
    // fits once untimed, then once for each line it is sent.
    let mut child = Command::new(&py)
        .arg(script("fit_plastic.py"))
        .arg(&table)
        .args(START.map(|x| x.to_string()))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .map_err(|e| format!("{}: {e}", py.display()))?;
    let mut to_scipy = child.stdin.take().ok_or("no stdin")?;
    let mut from_scipy = BufReader::new(child.stdout.take().ok_or("no stdout")?);
    scipy_line(&mut from_scipy)?;
    radcal(&table, &out)?;

    println!(
        "fitting plastic to {} reflection samples (one incidence, θi {}°), seed objective, free A1 (grey) A4 A5 from {START:?}",
        pts.len(),
        INCIDENCE.0
    );
    let (mut ours, mut theirs, mut inside) = (Vec::new(), Vec::new(), Vec::new());
    let (mut report, mut line) = (String::new(), String::new());
    for run in 1..=RUNS {
        let (secs, r) = radcal(&table, &out)?;
        writeln!(to_scipy, "fit").map_err(|e| format!("fit_plastic.py: {e}"))?;
        line = scipy_line(&mut from_scipy)?;
        let scipy = field(&line, "seconds");
        println!(
            "run {run}: radcal process {:.1} ms (its fit {:.1} ms), scipy least_squares {:.1} ms: {:.2}x",
            secs * 1e3,
            field(&r, "seconds") * 1e3,
            scipy * 1e3,
            scipy / secs
        );
        ours.push(secs);
        inside.push(field(&r, "seconds"));
        theirs.push(scipy);
        report = r;
    }
    drop(to_scipy);
    let _ = child.wait();

    let ratios: Vec<f64> = theirs.iter().zip(&ours).map(|(s, r)| s / r).collect();
    let (ratio, lo, hi) = median_range(ratios);
    let (radcal_s, radcal_lo, radcal_hi) = median_range(ours);
    let (scipy_s, scipy_lo, scipy_hi) = median_range(theirs);
    let (fit_s, ..) = median_range(inside);
    println!(
        "radcal (the whole process): median {:.1} ms ({:.1}-{:.1}), its fit {:.1} ms; {} evaluations",
        radcal_s * 1e3,
        radcal_lo * 1e3,
        radcal_hi * 1e3,
        fit_s * 1e3,
        field(&report, "evaluations")
    );
    println!(
        "scipy (least_squares alone): median {:.1} ms ({:.1}-{:.1}); {}",
        scipy_s * 1e3,
        scipy_lo * 1e3,
        scipy_hi * 1e3,
        line
    );
    println!(
        "scipy / radcal: median {ratio:.2}x (range {lo:.2}-{hi:.2}x over {RUNS} runs); target {TARGET}x: {}",
        if lo >= TARGET {
            "met in every run"
        } else if ratio >= TARGET {
            "met by the median, not in every run"
        } else {
            "NOT MET"
        }
    );
    let x: Vec<f64> = line
        .split("\"x\": [")
        .nth(1)
        .and_then(|s| s.split(']').next())
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_default();
    let (ours, theirs) = (field(&report, "cost"), field(&line, "cost"));
    let theirs_here = match x[..] {
        [c, rs, a] => cost(&pts, (c, rs, a)),
        _ => f64::NAN,
    };
    println!(
        "objective: radcal {ours:.15e}, scipy {theirs:.15e} (by radcal's formula at scipy's solution {theirs_here:.15e}): radcal's {}",
        if ours <= theirs && ours <= theirs_here {
            "lower or equal"
        } else {
            "HIGHER"
        }
    );
    let value = |k: &str| {
        report
            .split(&format!("\"{k}\": {{\"value\": "))
            .nth(1)
            .and_then(|s| s.split(',').next())
            .unwrap_or("?")
            .to_owned()
    };
    println!(
        "radcal A1 {} A4 {} A5 {}; scipy {x:?}; truth {TRUTH:?}",
        value("A1"),
        value("A4"),
        value("A5")
    );
    Ok(())
}
