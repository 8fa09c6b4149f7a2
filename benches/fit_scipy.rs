//! `cargo bench --bench fit_scipy`: fitting the "new" model from its `.cal` file (radcal: the
//! model compiled by the JIT with its exact derivatives, bounded Levenberg–Marquardt) against
//! scipy's `least_squares` (method trf, bounds) on a hand-written numpy version of the same
//! model (benches/fit_scipy.py), on the same data (8 incidences × 8,100 directions, 3 % noise)
//! with the same objective, in this run: four rounds of ten radcal fits (each round after
//! three untimed ones) and a scipy process that fits four times (its first fit untimed). Prints the best
//! time of each, the ratio, and the objective each reached.
//!
//! Needs Python 3 with numpy and scipy: the bench makes a venv under target/scipy-ref on first
//! use (`python3 -m venv` and `pip install numpy scipy`).

mod common;

use common::{field, python, script, target, write_table};
use radcal::fit::{self, Objective, Setup};
use radcal::material::CalModel;
use radcal::material::Model;
use radcal::material::Source;
use radcal::material::synth::{Plan, synth};
use std::process::{Command, ExitCode};
use std::time::Instant;

const MODEL: &str = include_str!("../calfiles/newTrans_brtd.cal");
const TRUTH: [f64; 7] = [1.0, 1.0, 1.0, 0.0348859, 0.820341, 0.656167, 0.201073];
const START: [f64; 3] = [0.6, 0.5, 0.3];
/// Rounds of the comparison; fits per side in a round (about the same time each), after
/// warm-up fits that are not timed (the first scipy fit of its process warms it).
const ROUNDS: usize = 4;
const RADCAL_WARMUP: usize = 3;
const RADCAL_FITS: usize = 10;
const SCIPY_FITS: usize = 4;

fn main() -> ExitCode {
    let py = match python() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("fit_scipy: {e}");
            return ExitCode::FAILURE;
        }
    };
    let plan = Plan {
        source: Source::Cal {
            kind: radcal::material::FuncKind::Transfunc,
            path: "calfiles/newTrans_brtd.cal".into(),
            name: "newTrans_brtd.cal".into(),
            text: MODEL.into(),
            func: "brtd".into(),
            transform: Vec::new(),
        },
        params: TRUTH.to_vec(),
        thetas: (0..8).map(|k| 10.0 * f64::from(k)).collect(),
        phis: Vec::new(),
        grid: 2.0,
        noise: 0.03,
        seed: 2010,
        omega: 1e-5,
        reflection: false,
    };
    let pts = fit::points(&synth(&plan).expect("synthetic data")).expect("points");
    let dir = target().join("fit-bench");
    std::fs::create_dir_all(&dir).expect("target/fit-bench");
    let data = dir.join("data.txt");
    write_table(&data, &pts);

    // radcal, through the library, as `radcal fit` runs it.
    let mut start = TRUTH.to_vec();
    start[4..7].copy_from_slice(&START);
    let setup = Setup {
        start,
        free: vec![false, false, false, false, true, true, true],
        lower: vec![0.0; 7],
        upper: vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1e6],
        omega: 1e-5,
        max_iterations: 200,
        objective: Objective::Seed,
        starts: 1,
        tied: Vec::new(),
        notes: Vec::new(),
        gain: radcal::fit::Gain::Fixed(1.0),
    };
    // Round by round, radcal fits then a scipy process that fits several times (about the
    // same time), so that a busy spell of the shared machine falls on both sides alike, each
    // side warmed up in its turn; the best time of each.
    let radcal_fit = || {
        let t = Instant::now();
        let mut model = Model::Cal(Box::new(
            CalModel::new("newTrans_brtd.cal", MODEL, "brtd", setup.start.clone()).unwrap(),
        ));
        let o = fit::fit(&mut model, &pts, &setup, &mut |_, _| {}).expect("radcal fit");
        (t.elapsed().as_secs_f64(), o)
    };
    let (mut best, mut scipy) = (f64::INFINITY, f64::INFINITY);
    let mut outcome = None;
    let mut line = String::new();
    for _ in 0..ROUNDS {
        for k in 0..RADCAL_WARMUP + RADCAL_FITS {
            let (secs, o) = radcal_fit();
            if k >= RADCAL_WARMUP {
                best = best.min(secs);
            }
            outcome = Some(o);
        }
        let out = Command::new(&py)
            .arg(script("fit_scipy.py"))
            .arg(&data)
            .args(START.map(|x| x.to_string()))
            .arg(SCIPY_FITS.to_string())
            .output()
            .expect("python");
        if !out.status.success() {
            eprintln!("fit_scipy.py: {}", String::from_utf8_lossy(&out.stderr));
            return ExitCode::FAILURE;
        }
        line = String::from_utf8_lossy(&out.stdout).trim().to_owned();
        scipy = scipy.min(field(&line, "seconds"));
    }
    let o = outcome.expect("some rounds");
    let scipy_cost = field(&line, "cost");
    println!(
        "fitting the new model, {} points ({} incidences x {} directions), seed objective",
        pts.len(),
        plan.thetas.len(),
        pts.len() / plan.thetas.len()
    );
    println!(
        "radcal (JIT, exact derivatives, LM): {:.1} ms, objective {:.6e}, {} evaluations, A5 {:.6} A6 {:.6} A7 {:.6}",
        best * 1e3,
        o.cost,
        o.evaluations,
        o.params[4].value,
        o.params[5].value,
        o.params[6].value
    );
    println!(
        "scipy least_squares (trf, bounds, numpy model): {:.1} ms, objective {scipy_cost:.6e}; {line}",
        scipy * 1e3
    );
    println!(
        "radcal is {:.1}x faster; objective radcal {:.15e}, scipy {:.15e} (radcal {} by {:.1e})",
        scipy / best,
        o.cost,
        scipy_cost,
        if o.cost <= scipy_cost {
            "lower or equal"
        } else {
            "HIGHER"
        },
        (o.cost - scipy_cost).abs()
    );
    ExitCode::SUCCESS
}
