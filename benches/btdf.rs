//! Evaluation speed of the seed's BTDF models over 10^6 (light, view) direction pairs:
//! hand-written Rust of the same formula (as one would write it, and as calcomp evaluates
//! it), the JIT (batch, and one call per row), the interpreter, and the real rcalc as a
//! process on the same rows (binary in and out).
//!
//! `cargo bench --bench btdf`. The real rcalc is taken from `target/radiance-ref` (the tests
//! install it there) or from `RADCAL_RCALC`; without it that row is skipped, with a note.

use radcal::calc::env::Channels;
use radcal::jit::Compiled;
use radcal::syntax::ast::DefKind;
use radcal::util::num::count_f64;
use radcal::{Calc, Host};
use std::f64::consts::PI;
use std::hint::black_box;
use std::sync::OnceLock;

const ROWS: usize = 1_000_000;
const ALPHA_PHONG: f64 = 45.0;
const ALPHA_NEW: f64 = 0.201_073;
const ALPHA_TRANS: f64 = 0.207_071;
const OMEGA: f64 = 1e-5;

const MODELS: &[&str] = &["phong", "newTrans_brtd", "trans_head"];

fn main() {
    divan::main();
}

/// `$1..$3` toward the light (above), `$4..$6` the ray of a viewer below, looking up.
fn columns() -> &'static Vec<Vec<f64>> {
    static C: OnceLock<Vec<Vec<f64>>> = OnceLock::new();
    C.get_or_init(|| {
        let mut cols: Vec<Vec<f64>> = (0..6).map(|_| Vec::with_capacity(ROWS)).collect();
        for k in 0..ROWS {
            let ti = count_f64(k % 8) * 10.0_f64.to_radians();
            let j = k / 8;
            let (to, po) = (
                count_f64(j % 250) * 0.36_f64.to_radians(),
                count_f64(j / 250) * 0.72_f64.to_radians(),
            );
            let (l, d) = (
                [ti.sin(), 0.0, ti.cos()],
                [to.sin() * po.cos(), to.sin() * po.sin(), to.cos()],
            );
            for (c, v) in cols.iter_mut().zip(l.iter().chain(&d)) {
                c.push(*v);
            }
        }
        cols
    })
}

fn param(model: &str) -> f64 {
    match model {
        "phong" => ALPHA_PHONG,
        "newTrans_brtd" => ALPHA_NEW,
        _ => ALPHA_TRANS,
    }
}

fn calc(model: &str) -> Calc {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/calfiles/");
    let mut c = Calc::new(Host::Rcalc);
    c.varset("PI", DefKind::Const, PI);
    let mut env = Channels(vec![]);
    for f in ["bench_rays.cal", &format!("{model}.cal")] {
        let text = std::fs::read_to_string(format!("{dir}{f}")).expect("calfiles/ is there");
        c.load(Some(f), &text, &mut env).expect("the model loads");
    }
    let program = format!("A7 = {}; $1 = brtd($1, $2, $3, {OMEGA})", param(model));
    c.load(None, &program, &mut env).expect("the program loads");
    c.optimize();
    c
}

/// The same formulas, written by hand: `^` is C's `pow`, as in Radiance, called through a
/// pointer, because LLVM rewrites a call named `pow` with exponent 2 into `x*x` (another
/// result for one argument in a few thousand, and another speed). `exp` is `f64::exp`, which
/// is glibc's.
fn hand(model: &str, cols: &[Vec<f64>], out: &mut [f64]) {
    let pow: extern "C" fn(f64, f64) -> f64 = black_box(radcal::calc::library::libm::pow);
    let a = param(model);
    for (k, o) in out.iter_mut().enumerate() {
        let (x, y, z) = (cols[0][k], cols[1][k], cols[2][k]);
        let (dx, dy, dz) = (cols[3][k], cols[4][k], cols[5][k]);
        let ldot = -z;
        let cos_t = x * dx + y * dy + z * dz;
        *o = if ldot > 0.0 {
            0.0
        } else {
            match model {
                "phong" => (a + 2.0) / (2.0 * PI) * if cos_t > 0.0 { pow(cos_t, a) } else { 0.0 },
                "newTrans_brtd" => {
                    let a2 = a * a;
                    ((2.0 * cos_t - 2.0) * pow(ldot, 2.0) / a2).exp() * pow(ldot, 2.0)
                        / (PI * a2 * (-ldot * dz).sqrt())
                }
                _ => {
                    let b2 = a * a + OMEGA / PI;
                    let cos_v = if dz > 0.001 { dz } else { 0.001 };
                    (-2.0 * (1.0 - cos_t) / b2).exp() / (PI * b2) / (-ldot * cos_v).sqrt()
                }
            }
        };
    }
}

/// The same formulas as calcomp evaluates them, written by hand: the normal's components
/// are read (bench_rays.cal's `NxP = 0` multiplies, and `0·x` is not 0 for every x), sums
/// start from `+0` (calcomp's, which turns `−0` into `+0`), the viewer's cosine is `RdotP`
/// as the model computes it; no error flag is tested. What any compiler keeping calcomp's
/// bits could do at best, here LLVM's.
fn as_calcomp(model: &str, cols: &[Vec<f64>], out: &mut [f64]) {
    let pow: extern "C" fn(f64, f64) -> f64 = black_box(radcal::calc::library::libm::pow);
    let a = param(model);
    let (nx, ny, nz) = black_box((0.0, 0.0, -1.0));
    for (k, o) in out.iter_mut().enumerate() {
        let (x, y, z) = (cols[0][k], cols[1][k], cols[2][k]);
        let (dx, dy, dz) = (cols[3][k], cols[4][k], cols[5][k]);
        let ldot = x * nx + 0.0 + y * ny + z * nz;
        let cos_t = x * dx + 0.0 + y * dy + z * dz;
        let rdotp = -(dx * nx + 0.0 + dy * ny + dz * nz);
        *o = if ldot > 0.0 {
            0.0
        } else {
            match model {
                "phong" => (a + 2.0) / (2.0 * PI) * if cos_t > 0.0 { pow(cos_t, a) } else { 0.0 },
                "newTrans_brtd" => {
                    let a2 = a * a;
                    ((2.0 * cos_t - 2.0) * pow(ldot, 2.0) / a2).exp() * pow(ldot, 2.0)
                        / (PI * a2 * (-ldot * rdotp).sqrt())
                }
                _ => {
                    let b2 = a * a + OMEGA / PI;
                    let cos_v = if rdotp + 0.0 - 0.001 > 0.0 {
                        rdotp
                    } else {
                        0.001
                    };
                    (-2.0 * (1.0 - cos_t) / b2).exp() / (PI * b2) / (-ldot * cos_v).sqrt()
                }
            }
        };
    }
}

/// Whether `f` computes what the `.cal` model computes, to the bit, on every row.
fn check_bits(model: &str, f: fn(&str, &[Vec<f64>], &mut [f64])) {
    let cols = columns();
    let mut out = vec![0.0; ROWS];
    f(model, cols, &mut out);
    let mut c = calc(model);
    let code = Compiled::batch(&c).expect("compiles");
    let inputs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
    let mut outs = vec![Vec::new()];
    code.run_batch(&mut c, &inputs, &mut outs).expect("runs");
    let differ = out
        .iter()
        .zip(&outs[0])
        .filter(|(a, b)| a.to_bits() != b.to_bits())
        .count();
    assert_eq!(
        differ, 0,
        "{model}: {differ} of {ROWS} results differ from the .cal model"
    );
}

#[divan::bench(args = MODELS, sample_count = 5, sample_size = 1)]
fn hand_written_as_calcomp(b: divan::Bencher, model: &str) {
    check_bits(model, as_calcomp);
    let mut out = vec![0.0; ROWS];
    b.bench_local(|| as_calcomp(model, columns(), black_box(&mut out)));
}

#[divan::bench(args = MODELS, sample_count = 5, sample_size = 1)]
fn hand_written(b: divan::Bencher, model: &str) {
    // The hand-written code computes what the model computes, to the bit.
    check_bits(model, hand);
    let mut out = vec![0.0; ROWS];
    b.bench_local(|| hand(model, columns(), black_box(&mut out)));
}

#[divan::bench(args = MODELS, sample_count = 5, sample_size = 1)]
fn jit_batch(b: divan::Bencher, model: &str) {
    let cols = columns();
    let mut c = calc(model);
    let code = Compiled::batch(&c).expect("compiles");
    assert!(code.fallbacks().is_empty(), "{:?}", code.fallbacks());
    let inputs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
    let mut outs = vec![Vec::new()];
    b.bench_local(|| {
        code.run_batch(&mut c, &inputs, black_box(&mut outs))
            .expect("runs")
    });
}

/// How a row's outputs are computed: the calculator, the row's channels, where they go.
type Chanout<'a> = dyn FnMut(&mut Calc, &mut Channels, &mut dyn FnMut(i32, f64)) + 'a;

/// One evaluation per row, the row's columns as channels, as rcalc does it record by record;
/// `chanout` computes the outputs (compiled or interpreted). The sum of the outputs.
fn per_row(c: &mut Calc, chanout: &mut Chanout<'_>) -> f64 {
    let cols = columns();
    let mut env = Channels(vec![0.0; 6]);
    let mut sum = 0.0;
    for k in 0..ROWS {
        for (j, col) in cols.iter().enumerate() {
            env.0[j] = col[k];
        }
        c.advance();
        chanout(c, &mut env, &mut |_, v| sum += v);
    }
    sum
}

#[divan::bench(args = MODELS, sample_count = 3, sample_size = 1)]
fn jit_per_call(b: divan::Bencher, model: &str) {
    let mut c = calc(model);
    let code = Compiled::outputs(&c).expect("compiles");
    b.bench_local(|| {
        black_box(per_row(&mut c, &mut |c, env, out| {
            code.chanout(c, env, out).expect("runs");
        }))
    });
}

#[divan::bench(args = MODELS, sample_count = 3, sample_size = 1)]
fn interpreter(b: divan::Bencher, model: &str) {
    let mut c = calc(model);
    b.bench_local(|| {
        black_box(per_row(&mut c, &mut |c, env, out| {
            c.chanout(env, out).expect("runs");
        }))
    });
}

fn real_rcalc() -> Option<std::path::PathBuf> {
    if let Some(p) = std::env::var_os("RADCAL_RCALC") {
        return Some(p.into());
    }
    let venv = concat!(env!("CARGO_MANIFEST_DIR"), "/target/radiance-ref/lib");
    let py = std::fs::read_dir(venv)
        .ok()?
        .flatten()
        .find(|e| e.file_name().to_string_lossy().starts_with("python"))?;
    let p = py.path().join("site-packages/pyradiance/bin/rcalc");
    p.exists().then_some(p)
}

#[divan::bench(args = MODELS, sample_count = 3, sample_size = 1)]
fn rcalc_process(b: divan::Bencher, model: &str) {
    let Some(rcalc) = real_rcalc() else {
        eprintln!(
            "rcalc_process: no Radiance reference (run `cargo test` once, or set RADCAL_RCALC)"
        );
        return;
    };
    let cols = columns();
    let mut bytes = Vec::with_capacity(ROWS * 48);
    for k in 0..ROWS {
        for c in cols {
            bytes.extend_from_slice(&c[k].to_le_bytes());
        }
    }
    let input = std::env::temp_dir().join(format!("radcal-bench-{}.bin", std::process::id()));
    std::fs::write(&input, &bytes).expect("temp file");
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/calfiles");
    let program = format!("A7 = {}; $1 = brtd($1, $2, $3, {OMEGA})", param(model));
    b.bench_local(|| {
        let st = std::process::Command::new(&rcalc)
            .env("RAYPATH", format!(".:{dir}"))
            .args(["-id6", "-od", "-f", "bench_rays.cal"])
            .args(["-f", &format!("{model}.cal"), "-e", &program])
            .arg(&input)
            .stdout(std::process::Stdio::null())
            .status()
            .expect("rcalc runs");
        assert!(st.success());
    });
    let _ = std::fs::remove_file(&input);
}

/// Compiling a model of 20 definitions (the rays, the "new" model, and eight more).
#[divan::bench(sample_count = 20, sample_size = 5)]
fn compile_20_definitions(b: divan::Bencher) {
    let c = twenty_definitions();
    b.bench_local(|| Compiled::batch(black_box(&c)).expect("compiles"));
}

/// The rays, the "new" model, and eight more definitions.
fn twenty_definitions() -> Calc {
    let mut c = calc("newTrans_brtd");
    let extra = "e1 = brtd($1, $2, $3) * 2; e2 = e1 + Dx; e3(a) = a * e2; e4 = e3($4) ^ 2;
        e5 = if(e4 - 1, sqrt(e4), exp(-e4)); e6 = max(e5, e1, 0); e7 = select(1, e6, e5);
        e8 = atan2(e7, e6) + log(1 + e4*e4); $2 = e8";
    c.load(None, extra, &mut Channels(vec![])).expect("loads");
    let defs = c
        .module()
        .slots
        .iter()
        .filter(|s| !s.defs.is_empty() && s.name != "PI")
        .count();
    assert!(defs >= 20, "{defs} definitions");
    c
}

/// The same on one thread (no helper thread): the baseline of the one above.
#[divan::bench(sample_count = 20, sample_size = 5)]
fn compile_20_definitions_one_thread(b: divan::Bencher) {
    let c = twenty_definitions();
    radcal::jit::set_helper_thread(false);
    b.bench_local(|| Compiled::batch(black_box(&c)).expect("compiles"));
    radcal::jit::set_helper_thread(true);
}

/// The whole pipeline on 10^6 rows (the Phong lobe of `lobes.cal`): text in and out, or
/// binary (`-id3 -od`), for the real rcalc and for `radcal rcalc`, as processes.
#[divan::bench(args = ["rcalc text", "radcal text", "rcalc binary", "radcal binary"], sample_count = 7, sample_size = 1)]
fn end_to_end(b: divan::Bencher, which: &str) {
    let tool = if which.starts_with("rcalc") {
        let Some(r) = real_rcalc() else {
            eprintln!(
                "end_to_end: no Radiance reference (run `cargo test` once, or set RADCAL_RCALC)"
            );
            return;
        };
        vec![r.display().to_string()]
    } else {
        vec![env!("CARGO_BIN_EXE_radcal").to_owned(), "rcalc".to_owned()]
    };
    let binary = which.ends_with("binary");
    let input = std::env::temp_dir().join(format!("radcal-e2e-{}-{binary}", std::process::id()));
    if !input.exists() {
        let mut text = String::new();
        let mut bin = Vec::new();
        for k in 0..ROWS {
            let (ti, to, x) = (
                count_f64(k % 7) * 10.0,
                count_f64(k % 89),
                count_f64(k % 1000) * 1e-3,
            );
            if binary {
                for v in [ti, to, x] {
                    bin.extend_from_slice(&v.to_le_bytes());
                }
            } else {
                text.push_str(&format!("{ti} {to} {x}\n"));
            }
        }
        std::fs::write(&input, if binary { bin } else { text.into_bytes() }).expect("temp file");
    }
    let program = "$1=$1;$2=$2;$3=phong($1,$2,0.0081859,0.8203548,0.6493011,45)";
    let lobes = concat!(env!("CARGO_MANIFEST_DIR"), "/calfiles/lobes.cal");
    b.bench_local(|| {
        let mut cmd = std::process::Command::new(&tool[0]);
        cmd.args(&tool[1..]);
        if binary {
            cmd.args(["-id3", "-od"]);
        }
        let st = cmd
            .args(["-f", lobes, "-e", program])
            .arg(&input)
            .stdout(std::process::Stdio::null())
            .status()
            .expect("runs");
        assert!(st.success());
    });
}
