//! The JIT's API: what it compiles, what it leaves to the interpreter, batches, threads.

use crate::support::{self, calfile_text};
use radcal::calc::env::Channels;
use radcal::jit::Compiled;
use radcal::syntax::ast::DefKind;
use radcal::{Calc, ErrorMode, Host};

/// An rcalc calculator in `mode` with PI, the in-plane lobes of `calfiles/lobes.cal` and
/// `program` loaded, optimised.
fn calc(mode: ErrorMode, program: &str) -> Calc {
    let mut c = Calc::new(Host::Rcalc);
    c.set_mode(mode);
    c.varset("PI", DefKind::Const, std::f64::consts::PI);
    support::load(&mut c, Some("lobes.cal"), &calfile_text("lobes.cal"));
    support::load(&mut c, None, program);
    c.optimize();
    c
}

/// Rows of inputs with the awkward values: zeros of both signs, NaN, infinities, huge ones.
fn rows() -> Vec<[f64; 3]> {
    let specials = [
        0.0,
        -0.0,
        1.0,
        -1.0,
        0.5,
        30.0,
        89.9,
        1e300,
        -1e300,
        f64::NAN,
        f64::INFINITY,
    ];
    let mut out = Vec::new();
    for (i, &a) in specials.iter().enumerate() {
        for (j, &b) in specials.iter().enumerate() {
            out.push([a, b, specials[(i + j) % specials.len()]]);
        }
    }
    out
}

/// The interpreter's outputs (their bits) for one record of channels `chans`, a tick of its own.
fn interpreted_bits(interp: &mut Calc, chans: &[f64]) -> Vec<u64> {
    let outputs = support::record(interp, chans).unwrap();
    outputs.iter().map(|(_, v)| v.to_bits()).collect()
}

fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

const PROGRAM: &str = "$1 = phong($1, $2, 0.0081859, 0.8203548, 0.6493011, 45);
    s = s + $3; $2 = s; $3 = if($1 - $2, sqrt($3) / ($2 - 1), select(if($3, 1, 2), $1, $2, 3) ^ -$1);
    $4 = max($1, $3, -0) * min($2, 1/$3) + atan2($1, $2) - log10(abs2($3));
    abs2(x) = if(x, x, -x); c : 2 * PI; $5 = c * floor($1) + ceil(-$2) + rand($3)";

#[test]
fn compiles_the_seed_model_with_no_fallback_and_agrees_with_the_interpreter() {
    for mode in [ErrorMode::Source, ErrorMode::Ieee] {
        let mut interp = calc(mode, PROGRAM);
        let mut jitted = calc(mode, PROGRAM);
        let code = Compiled::outputs(&jitted).unwrap();
        assert!(code.fallbacks().is_empty(), "{:?}", code.fallbacks());
        for r in rows() {
            let mut env = Channels(r.to_vec());
            interp.advance();
            jitted.advance();
            let (mut a, mut b) = (Vec::new(), Vec::new());
            let ra = interp.chanout(&mut env, &mut |n, v| a.push((n, v)));
            let rb = code.chanout(&mut jitted, &mut env, &mut |n, v| b.push((n, v)));
            assert_eq!(ra.is_ok(), rb.is_ok());
            assert_eq!(a.len(), b.len());
            for (x, y) in a.iter().zip(&b) {
                assert!(
                    x.0 == y.0 && same(x.1, y.1),
                    "{mode:?} {r:?}: {x:?} vs {y:?}"
                );
            }
        }
    }
}

#[test]
fn recursion_inside_a_function_is_left_to_the_interpreter() {
    let program =
        "fact(n) = if(n, n * fact(n - 1), 1); g(x) = fact(x) + 1; $1 = g($1); $2 = fact($1)";
    let mut c = calc(ErrorMode::Source, program);
    let code = Compiled::outputs(&c).unwrap();
    assert_eq!(code.fallbacks(), ["$1: fact() is recursive".to_owned()]);
    let mut env = Channels(vec![5.0]);
    c.advance();
    let mut got = Vec::new();
    code.chanout(&mut c, &mut env, &mut |n, v| got.push((n, v)))
        .unwrap();
    assert_eq!(got, vec![(1, 121.0), (2, 120.0)]);
}

/// The interpreter's run of `cols`, a row a tick, as [`batch_run`] gives it (no flagged
/// rows), or the first fatal error's message.
fn interpreted_run(c: &mut Calc, cols: &[Vec<f64>], outputs: usize) -> Result<Run, String> {
    let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let sink = lines.clone();
    c.on_warning(move |w| sink.lock().unwrap().push(w.to_owned()));
    c.clear_flags();
    let mut outs = vec![Vec::new(); outputs];
    for row in 0..cols[0].len() {
        let mut env = Channels(cols.iter().map(|col| col[row]).collect());
        c.advance();
        let mut k = 0;
        c.chanout(&mut env, &mut |_, v| {
            outs[k].push(v);
            k += 1;
        })
        .map_err(|e| e.to_string())?;
    }
    let warned = lines.lock().unwrap().clone();
    Ok((outs, warned, c.flags(), Vec::new()))
}

/// Recursive functions are native functions of their own, called with their arguments'
/// values where computing those before the call makes no difference calcomp could show:
/// the same bits, warnings (a library call's error inside the recursion, "depth level"
/// warnings, which the interpreter says: it takes the call over at that depth) and flags as
/// the interpreter, in both error modes, with mutual recursion and several parameters.
#[test]
fn recursive_functions_are_native_functions_of_their_own() {
    let programs = [
        "fact(n) = if(n - 0.5, n * fact(n - 1), 1); $1 = fact($1); $2 = fact($2) / fact($1)",
        "fib(n) = if(n - 1.5, fib(n - 1) + fib(n - 2), n); $1 = fib($1) + fib($2 - 1)",
        "pw(x, n) = if(n - 0.5, x * pw(x, n - 1), 1); $1 = pw($3, $1); $2 = pw(-$3 * 2, $2)",
        "ev(n) = if(n - 0.5, od(n - 1), 1); od(n) = if(n - 0.5, ev(n - 1), 0); \
         $1 = ev($1) + 2 * od($2)",
        "s(n, x) = if(n - 0.5, sqrt(x - n) + log(x) / s(n - 1, x * 0.5), x); $1 = s($1, $3)",
        "d(n) = if(n - 0.5, 1 + d(n - 1), 0); $1 = d($1 * 15); $2 = d($2 * 13) + d($1)",
    ];
    let specials = [0.0, -0.0, 1.0, 2.0, 3.0, 4.5, 7.0, -1.0, f64::NAN];
    let mut cols = vec![Vec::new(); 3];
    for &a in &specials {
        for &b in &specials {
            for &c in &[0.5, -2.0, 1e300, f64::NAN, f64::INFINITY, 3.0] {
                cols[0].push(a);
                cols[1].push(b);
                cols[2].push(c);
            }
        }
    }
    for program in programs {
        for mode in [ErrorMode::Source, ErrorMode::Ieee] {
            let mut c = calc(mode, program);
            let outputs = c.module().outputs.len();
            let code = Compiled::batch(&c).unwrap();
            assert!(
                code.fallbacks().is_empty(),
                "{program}: {:?}",
                code.fallbacks()
            );
            let got = batch_run(&mut c, &code, &cols, outputs);
            let mut i = calc(mode, program);
            let want = interpreted_run(&mut i, &cols, outputs).unwrap();
            assert_eq!(got.1, want.1, "{program}, {mode:?}: warnings");
            assert_eq!(got.2, want.2, "{program}, {mode:?}: flags");
            for (o, (a, b)) in got.0.iter().zip(&want.0).enumerate() {
                for k in 0..a.len() {
                    assert!(
                        same(a[k], b[k]),
                        "{program}, {mode:?}, row {k}, output {o}: {} against {}",
                        a[k],
                        b[k]
                    );
                }
            }
        }
    }
}

/// Recursion past the interpreter's limit of calls stops with its error, at the same depth,
/// after the same "depth level" warnings. A recursive call whose argument calcomp would
/// compute lazily in the callee (a library call's value) leaves the function to the
/// interpreter, as before.
#[test]
fn native_recursion_stops_at_the_interpreters_limit() {
    let big = std::thread::Builder::new().stack_size(1 << 30);
    let h = big
        .spawn(|| {
            // A variable compiled as a function of its own, read at the bottom of native
            // recursion, stops at the limit too.
            let program = "h(x) = sqrt(x) + log(x + 1); v = h($2) + h($2 * 2) * 3 + h($2 + 5); \
                           f(n) = if(n - 0.5, f(n - 1), v); $1 = f($1); $2 = v";
            let cols = vec![vec![100_001.0, 199_998.0], vec![1.0, 1.0]];
            let mut c = calc(ErrorMode::Source, program);
            c.set_stack_budget((1 << 30) - (16 << 20));
            let code = Compiled::batch(&c).unwrap();
            let inputs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
            let mut outs = vec![Vec::new(); 2];
            let got = code.run_batch(&mut c, &inputs, &mut outs).unwrap_err();
            let mut i = calc(ErrorMode::Source, program);
            i.set_stack_budget(c.stack_budget());
            assert_eq!(
                got.to_string(),
                interpreted_run(&mut i, &cols, 2).unwrap_err()
            );
            let program = "d(n) = if(n - 0.5, 1 + d(n - 1), 0); $1 = d($1)";
            let cols = vec![vec![150.0, 250_000.0, 3.0]];
            let mut c = calc(ErrorMode::Source, program);
            c.set_stack_budget((1 << 30) - (16 << 20));
            let code = Compiled::batch(&c).unwrap();
            let inputs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
            let mut outs = vec![Vec::new()];
            let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
            let sink = lines.clone();
            c.on_warning(move |w| sink.lock().unwrap().push(w.to_owned()));
            let got = code.run_batch(&mut c, &inputs, &mut outs).unwrap_err();
            let mut i = calc(ErrorMode::Source, program);
            i.set_stack_budget(c.stack_budget());
            let want = interpreted_run(&mut i, &cols, 1).unwrap_err();
            assert_eq!(got.to_string(), want);
            assert!(want.contains("recursion too deep (200001 levels"), "{want}");
            let warned = lines.lock().unwrap().clone();
            assert_eq!(
                warned,
                [
                    "if(): depth level at 100",
                    "if(): depth level at 1000",
                    "if(): depth level at 10000",
                    "if(): depth level at 100000"
                ]
            );
            let program = "d(n) = if(n - 0.5, 1 + d(floor(n - 1)), 0); $1 = d($1)";
            let mut lazy = calc(ErrorMode::Source, program);
            let code = Compiled::batch(&lazy).unwrap();
            assert_eq!(code.fallbacks(), ["d(): d() is recursive".to_owned()]);
            let cols = vec![vec![3.0, 50.0, f64::NAN]];
            let got = batch_run(&mut lazy, &code, &cols, 1);
            let mut i = calc(ErrorMode::Source, program);
            assert_eq!(got.0, interpreted_run(&mut i, &cols, 1).unwrap().0);
        })
        .unwrap();
    h.join().unwrap();
}

/// Native recursion keeps to the calculator's stack budget (here the default, on a test
/// thread's stack): where the stack runs low it hands the call to the interpreter, which
/// measures its budget from where the run started and stops with its error. (The depth it
/// stops at is not the interpreter's own, whose frames are larger.)
#[test]
fn native_recursion_keeps_to_the_stack_budget() {
    let mut c = calc(
        ErrorMode::Source,
        "d(n) = if(n - 0.5, 1 + d(n - 1), 0); $1 = d($1)",
    );
    let code = Compiled::batch(&c).unwrap();
    let mut depths = Vec::new();
    for _ in 0..5 {
        let mut outs = vec![Vec::new()];
        let e = code
            .run_batch(&mut c, &[&[1e6][..]], &mut outs)
            .unwrap_err()
            .to_string();
        assert!(e.contains("(): recursion too deep ("), "{e}");
        depths.push(e);
    }
    // The first run's call goes to the interpreter at the first "depth level" warning, the
    // later ones recurse natively further down.
    assert_ne!(depths[0], depths[4]);
}

/// The interpreter called back from deep native recursion (a variable compiled as a
/// function of its own, itself recursive) measures its stack budget from where the run
/// started: on a thread of 512 KiB with a budget of 400 KiB it stops with its error, where
/// it measured from the callback and overflowed the stack.
#[test]
fn callbacks_from_deep_native_recursion_keep_to_the_budget() {
    let h = std::thread::Builder::new()
        .stack_size(512 << 10)
        .spawn(|| {
            let program = "g(m) = if(m, 1 + g((m - 1) / $3), 0); v = g($2 / $3) + $4 * $2; \
                           f(n) = if(n, f(n - 1), v); $1 = f($1); $2 = v; $3 = v + 1";
            let mut c = calc(ErrorMode::Source, program);
            c.set_stack_budget(400 << 10);
            let code = Compiled::batch(&c).unwrap();
            let cols = [
                vec![150.0, 1e6, 3000.0],
                vec![0.0, 0.0, 1e6],
                vec![1.0; 3],
                vec![1.0; 3],
            ];
            for _ in 0..3 {
                let inputs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
                let mut outs = vec![Vec::new(); 3];
                let e = code.run_batch(&mut c, &inputs, &mut outs).unwrap_err();
                assert!(e.to_string().contains("recursion too deep"), "{e}");
            }
        })
        .unwrap();
    h.join().unwrap();
}

/// A recursive function that calls a function passed as a parameter is left to the
/// interpreter (a call with values has no chain of calls to find it by), even where its
/// arguments are silent: a number kept in a variable named like a library function.
#[test]
fn recursion_through_a_function_parameter_is_interpreted() {
    let program = "r(fn, m) = if(m - 0.5, fn(m) + r(fn, m - 1), 0); sqrt = 3; \
                   $1 = r(sqrt, $1); $2 = sqrt";
    let cols = vec![vec![4.0, 9.0, 0.0]];
    let mut c = calc(ErrorMode::Source, program);
    let code = Compiled::batch(&c).unwrap();
    let got = batch_run(&mut c, &code, &cols, 2);
    let mut i = calc(ErrorMode::Source, program);
    let want = interpreted_run(&mut i, &cols, 2).unwrap();
    assert_eq!(got.0, want.0);
    assert_eq!(got.1, want.1);
}

#[test]
fn batches_match_the_interpreter_row_by_row() {
    for mode in [ErrorMode::Source, ErrorMode::Ieee] {
        let mut interp = calc(mode, PROGRAM);
        let mut jitted = calc(mode, PROGRAM);
        let code = Compiled::batch(&jitted).unwrap();
        let rows = rows();
        let cols: Vec<Vec<f64>> = (0..3)
            .map(|k| rows.iter().map(|r| r[k]).collect())
            .collect();
        let inputs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
        let mut outs = vec![Vec::new(); 5];
        code.run_batch(&mut jitted, &inputs, &mut outs).unwrap();
        for (i, r) in rows.iter().enumerate() {
            let want = support::record(&mut interp, r).unwrap();
            for (k, (_, w)) in want.iter().enumerate() {
                assert!(
                    same(*w, outs[k][i]),
                    "{mode:?} row {i} ${}: {w} vs {}",
                    k + 1,
                    outs[k][i]
                );
            }
        }
        assert_eq!(interp.tick(), jitted.tick());
    }
}

#[test]
fn a_fatal_error_in_a_batch_is_an_error() {
    let mut c = calc(ErrorMode::Source, "$1 = if($1 - 2, $1, nosuch)");
    let code = Compiled::batch(&c).unwrap();
    let mut outs = vec![Vec::new()];
    let err = code
        .run_batch(&mut c, &[&[5.0, 3.0, 1.0]], &mut outs)
        .unwrap_err();
    assert_eq!(err.message, "nosuch: undefined variable");
    assert_eq!(&outs[0][..2], &[5.0, 3.0]);
}

#[test]
fn one_compiled_batch_serves_several_threads() {
    let template = calc(ErrorMode::Source, PROGRAM);
    let code = Compiled::batch(&template).unwrap();
    let column: Vec<f64> = (0..10_000).map(|i| f64::from(i) * 0.01).collect();
    let results: Vec<Vec<Vec<f64>>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..2)
            .map(|_| {
                // Each thread with a copy of the calculator the code was compiled for (code
                // compiled for one calculator is refused by any other, even one built alike).
                let mut mine = template.fork();
                let (code, column) = (&code, &column);
                s.spawn(move || {
                    let mut outs = vec![Vec::new(); 5];
                    code.run_batch(&mut mine, &[column, column, column], &mut outs)
                        .unwrap();
                    outs
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(results[0].len(), 5);
    // A calculator built the same way is another calculator.
    let mut other = calc(ErrorMode::Source, PROGRAM);
    let mut outs = vec![Vec::new(); 5];
    assert!(code.run_batch(&mut other, &[&column], &mut outs).is_err());
    for (a, b) in results[0].iter().zip(&results[1]) {
        assert!(a.iter().zip(b).all(|(x, y)| same(*x, *y)));
    }
}

#[test]
fn stale_code_is_refused() {
    let mut c = calc(ErrorMode::Source, "$1 = $1 * 2");
    let code = Compiled::batch(&c).unwrap();
    support::load(&mut c, None, "$1 = $1 * 3");
    assert!(
        code.run_batch(&mut c, &[&[1.0]], &mut [Vec::new()])
            .is_err()
    );
}

/// Batches against the interpreter bit for bit, NaN signs and −0 included: products and sums
/// whose factors are columns (loads), negations and numbers, where the instruction's operand
/// order decides which NaN comes out.
#[test]
fn batches_keep_the_interpreters_nans_and_zeros() {
    let program = "$1 = -$1 * -$2; $2 = $1 * $2; $3 = $1 + $2; $4 = $2 * $1 * $3; \
                   $5 = -$1 + -$2 + $3; $6 = $1 * 1 * $2; $7 = ($1 + $2) * ($2 + $3); \
                   $8 = $3 * $1; $9 = $3 * $2 * $1; $10 = 2 * $1 * $2; $11 = -0 + $1; \
                   $12 = 3 + $2 + $1; $13 = -$1 * $2; $14 = -$1 * $2 * -$3; $15 = -$2 * -$1 * $3";
    let nans = [f64::NAN, -f64::NAN, 0.0, -0.0, 1.0, -2.5, f64::INFINITY];
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); 3];
    for &a in &nans {
        for &b in &nans {
            for &c in &nans {
                cols[0].push(a);
                cols[1].push(b);
                cols[2].push(c);
            }
        }
    }
    for mode in [ErrorMode::Source, ErrorMode::Ieee] {
        let mut interp = calc(mode, program);
        let mut jitted = calc(mode, program);
        let code = Compiled::batch(&jitted).unwrap();
        let inputs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
        let mut outs = vec![Vec::new(); 15];
        code.run_batch(&mut jitted, &inputs, &mut outs).unwrap();
        for row in 0..cols[0].len() {
            let want = interpreted_bits(&mut interp, &[cols[0][row], cols[1][row], cols[2][row]]);
            let got: Vec<u64> = outs.iter().map(|o| o[row].to_bits()).collect();
            assert_eq!(
                got,
                want,
                "{mode:?}, row {row}: inputs {:?}",
                [cols[0][row], cols[1][row], cols[2][row]]
            );
        }
    }
}

#[test]
fn uniforms_read_their_one_value_on_every_row() {
    use radcal::jit::BatchOptions;
    // $2 and $3 are uniforms; $4 is never read, so it may be left empty.
    let program = "$1 = $1 * $2 + exp($3); $2 = if($1, $3, -$2);";
    let mut whole = calc(ErrorMode::Source, program);
    let mut uni = calc(ErrorMode::Source, program);
    let full = Compiled::batch(&whole).unwrap();
    let opts = BatchOptions {
        uniforms: std::iter::once(2..4).collect(),
        ..BatchOptions::default()
    };
    let code = Compiled::batch_with(&uni, opts).unwrap();
    assert!(code.is_uniform(1) && code.is_uniform(2) && !code.is_uniform(0));
    assert!(!code.reads(3));
    let xs: Vec<f64> = rows().iter().map(|r| r[0]).collect();
    let n = xs.len();
    let (b, c) = (0.75, -2.5);
    let mut want = vec![Vec::new(); 2];
    full.run_batch(&mut whole, &[&xs, &vec![b; n], &vec![c; n]], &mut want)
        .unwrap();
    let mut got = vec![vec![0.0; n]; 2];
    let mut slices: Vec<&mut [f64]> = got.iter_mut().map(|o| &mut o[..]).collect();
    code.run_batch_into(&mut uni, &[&xs, &[b], &[c], &[]], &mut slices)
        .unwrap();
    for k in 0..n {
        for o in 0..2 {
            assert!(same(got[o][k], want[o][k]), "row {k}, ${}", o + 1);
        }
    }
    // A column that is read must have a value per row; a uniform at least one.
    let mut slices: Vec<&mut [f64]> = got.iter_mut().map(|o| &mut o[..]).collect();
    assert!(
        code.run_batch_into(&mut uni, &[&xs[1..], &[b], &[c]], &mut slices)
            .is_err()
    );
    let mut slices: Vec<&mut [f64]> = got.iter_mut().map(|o| &mut o[..]).collect();
    assert!(
        code.run_batch_into(&mut uni, &[&xs, &[], &[c]], &mut slices)
            .is_err()
    );
}

#[test]
fn a_batch_of_uniforms_alone_has_as_many_rows_as_its_outputs() {
    use radcal::jit::BatchOptions;
    let mut c = calc(ErrorMode::Source, "$1 = $2 * 3;");
    let opts = BatchOptions {
        uniforms: std::iter::once(1..3).collect(),
        ..BatchOptions::default()
    };
    let code = Compiled::batch_with(&c, opts).unwrap();
    let mut out = vec![0.0; 5];
    code.run_batch_into(&mut c, &[&[], &[2.0]], &mut [&mut out[..]])
        .unwrap();
    assert_eq!(out, vec![6.0; 5]);
    // No rows: nothing is read, not even an empty uniform.
    code.run_batch_into(&mut c, &[&[], &[]], &mut [&mut []])
        .unwrap();
    let mut outs = vec![Vec::new()];
    code.run_batch(&mut c, &[], &mut outs).unwrap();
    assert!(outs[0].is_empty());
}

#[test]
fn math_calls_that_repeat_their_arguments_keep_their_values_and_flags() {
    use radcal::jit::BatchOptions;
    // Arguments that repeat from row to row and some that do not, errors among them (sqrt of
    // a negative number, exp overflowing, a negative number to the power 0.5): the same
    // values, flags and warnings as without keeping the last call.
    let program = "$1 = $1 ^ 2 + sqrt($2) * exp($1 * $2); $2 = atan2($2, $1) + $1 ^ 0.5;";
    let specials = [0.0, -0.0, 2.0, -3.0, 800.0, f64::NAN, f64::INFINITY];
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for &a in &specials {
        for &b in &specials {
            // Each pair twice in a row, then with one argument changed, then the other.
            xs.extend([a, a, -a, -a]);
            ys.extend([b, b, b, -b]);
        }
    }
    for mode in [ErrorMode::Source, ErrorMode::Ieee] {
        let mut outs = Vec::new();
        let mut warned = Vec::new();
        for reuse_calls in [false, true] {
            let mut c = calc(mode, program);
            let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
            let sink = lines.clone();
            c.on_warning(move |w| sink.lock().unwrap().push(w.to_owned()));
            let opts = BatchOptions {
                errno_column: true,
                reuse_calls,
                ..BatchOptions::default()
            };
            let code = Compiled::batch_with(&c, opts).unwrap();
            let mut o = vec![Vec::new(); 3];
            code.run_batch(&mut c, &[&xs, &ys], &mut o).unwrap();
            outs.push(o);
            warned.push(lines.lock().unwrap().clone());
        }
        if mode == ErrorMode::Source {
            assert!(!warned[0].is_empty(), "the rows should raise flags");
        }
        assert_eq!(warned[0], warned[1], "{mode:?}: warnings");
        for (o, (plain, kept)) in outs[0].iter().zip(&outs[1]).enumerate() {
            for k in 0..xs.len() {
                assert_eq!(
                    plain[k].to_bits(),
                    kept[k].to_bits(),
                    "{mode:?}, row {k} ({}, {}), output {o}",
                    xs[k],
                    ys[k]
                );
            }
        }
    }
}

/// Products whose first factor is a uniform (its value loaded once, before the loop) keep the
/// interpreter's NaN signs, as column factors do.
#[test]
fn uniform_factors_keep_the_interpreters_nans() {
    use radcal::jit::BatchOptions;
    let program = "$1 = $2 * $1; $2 = $2 * $3 * $1; $3 = -$3 * $1; $4 = $1 * $2 * 2";
    let values = [f64::NAN, -f64::NAN, -0.0, 1.5, f64::INFINITY];
    let xs: Vec<f64> = values.to_vec();
    for mode in [ErrorMode::Source, ErrorMode::Ieee] {
        let mut interp = calc(mode, program);
        let mut jitted = calc(mode, program);
        let opts = BatchOptions {
            uniforms: std::iter::once(2..4).collect(),
            ..BatchOptions::default()
        };
        let code = Compiled::batch_with(&jitted, opts).unwrap();
        for &b in &values {
            for &c in &values {
                let mut got = vec![vec![0.0; xs.len()]; 4];
                let mut slices: Vec<&mut [f64]> = got.iter_mut().map(|o| &mut o[..]).collect();
                code.run_batch_into(&mut jitted, &[&xs, &[b], &[c]], &mut slices)
                    .unwrap();
                for (row, &x) in xs.iter().enumerate() {
                    let want = interpreted_bits(&mut interp, &[x, b, c]);
                    let have: Vec<u64> = got.iter().map(|o| o[row].to_bits()).collect();
                    assert_eq!(have, want, "{mode:?}: $1 {x}, $2 {b}, $3 {c}");
                }
            }
        }
    }
}

/// A column read once, as the first factor of a product: Cranelift's x86-64 lowering may
/// fold such a load into the multiplication as its second operand, which would change which
/// NaN comes out (the JIT keeps calcomp's 1·v before a loaded first factor, or reads the
/// columns at the row's start, where no read can be folded into its use). The first and the
/// last column a row reads.
#[test]
fn a_lone_column_factor_keeps_the_interpreters_nan() {
    let values = [f64::NAN, -f64::NAN, -0.0, 2.0];
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for &x in &values {
        for &y in &values {
            a.push(x);
            b.push(y);
        }
    }
    for (mode, program) in [ErrorMode::Source, ErrorMode::Ieee]
        .into_iter()
        .flat_map(|m| [(m, "$1 = $1 * $2"), (m, "$1 = $2 * $1")])
    {
        let mut interp = calc(mode, program);
        let mut jitted = calc(mode, program);
        let code = Compiled::batch(&jitted).unwrap();
        let mut outs = vec![Vec::new()];
        code.run_batch(&mut jitted, &[&a, &b], &mut outs).unwrap();
        for row in 0..a.len() {
            let want = interpreted_bits(&mut interp, &[a[row], b[row]]);
            assert_eq!(
                vec![outs[0][row].to_bits()],
                want,
                "{mode:?}, {program}: {} {}",
                a[row],
                b[row]
            );
        }
    }
}

/// One batch run: outputs, warnings, flags raised and the rows that raised them.
type Run = (Vec<Vec<f64>>, Vec<String>, u64, Vec<usize>);

fn batch_run(c: &mut Calc, code: &Compiled, cols: &[Vec<f64>], outputs: usize) -> Run {
    let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let sink = lines.clone();
    c.on_warning(move |w| sink.lock().unwrap().push(w.to_owned()));
    c.clear_flags();
    c.record_flag_rows();
    let inputs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
    let mut outs = vec![Vec::new(); outputs];
    code.run_batch(c, &inputs, &mut outs).unwrap();
    let warned = lines.lock().unwrap().clone();
    (outs, warned, c.flags(), c.take_flag_rows())
}

/// A batch computes its rows speculatively (without the error protocol, a row that would
/// raise a flag computed again in the interpreter): the same values (bit for bit), warnings,
/// flags, flagged rows and error column as with the protocol in every row, in both error
/// modes. Division by zero, domain and range errors, `if` and `select` (out of range too:
/// a NaN or negative index is a fatal error, kept out),
/// a variable read in both arms of a branch and by two inlined calls (its memo is the row's).
/// Run again and again over rows that mostly raise flags, the batch hands them to the exact
/// code, to the same results.
#[test]
fn speculative_rows_match_the_exact_ones() {
    speculation_matches_exact_rows(
        "v = sqrt($1) + $2; f(x) = x / (v - 1) + log(x); \
         $1 = if($1 - 1, f($2), v * f($1)); \
         $2 = select(if($3 - 1e9, 4, if($3, $3, 0)), v, $1 ^ $2, exp($2 * 800)); \
         $3 = $1 / $2 + atan2(v, $3)",
    );
}

/// What a speculative row leaves out of what it tests, or computes once. Each program's
/// outputs raise flags on rows of their own (a row computed again hides the rest).
#[test]
fn speculative_rows_that_test_less_match_the_exact_ones() {
    for program in [
        // A quotient whose infinity `exp` takes to 0, or that divides (an infinite divisor
        // makes a quotient 0), stays tested; one whose NaN or infinity reaches a value tested
        // after it (a product, a square root) need not be.
        "$1 = cos($1) * exp(-1 / $1); $2 = sqrt(1 / $2 * 2) - $2 * (-1 / $2); \
         $3 = 1 / (1 / $3) + $3",
        // An `if` whose arms were both tested (or are numbers) is not tested again; one with
        // an arm that was not is.
        "k(a) = if(a, a * sqrt(a), -a) + a; $1 = k($1); $2 = if($2, 1 / $2, 0); \
         $3 = if($3, log($3), 1 / $3)",
        // A value tested in one arm (a lone `max`'s or `min`'s argument, a column) is not
        // tested on the other arm's path, nor after the branch.
        "$1 = if($2, max($1), 1) + max($1); $2 = if($3, min($2), min($2)); \
         $3 = if($1, max($3), 1) + 1 / $3",
        // A math call, a power, a function that calls them, with the same arguments again:
        // computed once in a row (calcomp computes and warns again: so does the row computed
        // again).
        "g(a) = cos(a) * exp(a); $1 = sqrt($1) * sqrt($1) + $1 ^ 0.5 / $1 ^ 0.5; \
         $2 = if(g($2), g($2), -g($2)); $3 = exp(1 / $3) + exp(1 / $3) ^ 2",
        // Parameters computed at their first use, in an arm or before it; a function called
        // in its own argument (no recursion).
        "f(a, b) = if(a, a / b, b / a) + a * b; $1 = f($1 - 1, $2 + 1); $2 = f($2 * $3, $1); \
         $3 = f(f($1, $3), $3 - 2) * f($3, $1)",
    ] {
        speculation_matches_exact_rows(program);
    }
}

/// Computes `program`'s three outputs over rows of special values (each combination of them,
/// then as many calm rows), speculatively and with the error protocol in every row, in both
/// error modes: the same values (bit for bit), warnings, flags, flagged rows and error column.
fn speculation_matches_exact_rows(program: &str) {
    use radcal::jit::BatchOptions;
    let specials = [
        0.0,
        -0.0,
        1.0,
        2.0,
        -1.0,
        0.5,
        3.0,
        1e300,
        f64::NAN,
        f64::INFINITY,
        -f64::INFINITY,
    ];
    let mut cols = vec![Vec::new(); 3];
    for &a in &specials {
        for &b in &specials {
            for &c in &specials {
                cols[0].push(a);
                cols[1].push(b);
                cols[2].push(c);
            }
        }
    }
    // Rows that raise no flag, in runs, between those that do.
    let calm = cols[0].len();
    for k in 0..calm {
        for (j, col) in cols.iter_mut().enumerate() {
            let v = 2.0 + (k % 7) as f64 * 0.25 + j as f64;
            col.push(v);
        }
    }
    for mode in [ErrorMode::Source, ErrorMode::Ieee] {
        let run = |exact_rows: bool, times: usize| {
            let mut c = calc(mode, program);
            let opts = BatchOptions {
                errno_column: true,
                exact_rows,
                ..BatchOptions::default()
            };
            let code = Compiled::batch_with(&c, opts).unwrap();
            assert_eq!(code.speculates(), !exact_rows, "{mode:?}");
            (0..times)
                .map(|_| batch_run(&mut c, &code, &cols, 4))
                .collect::<Vec<Run>>()
        };
        let exact = run(true, 1).remove(0);
        assert!(
            exact.2 > 0,
            "{mode:?}: the rows of {program} should raise flags"
        );
        for (time, got) in run(false, 3).iter().enumerate() {
            let first = got.1.iter().zip(&exact.1).position(|(a, b)| a != b);
            assert!(
                got.1.len() == exact.1.len() && first.is_none(),
                "{program}, {mode:?}, run {time}: {} warnings against {}, the first that \
                 differs: {:?}",
                got.1.len(),
                exact.1.len(),
                first.map(|k| (&got.1[k], &exact.1[k]))
            );
            assert_eq!(got.2, exact.2, "{mode:?}, run {time}: flags");
            assert_eq!(got.3, exact.3, "{mode:?}, run {time}: flagged rows");
            for (o, (a, b)) in got.0.iter().zip(&exact.0).enumerate() {
                for k in 0..a.len() {
                    assert_eq!(
                        a[k].to_bits(),
                        b[k].to_bits(),
                        "{program}, {mode:?}, run {time}, row {k} {:?}, output {o}",
                        [cols[0][k], cols[1][k], cols[2][k]]
                    );
                }
            }
        }
    }
}

/// A parameter read again after a library call (whose test of the error flag branches) is the
/// value computed before, not its argument computed again in a branch of its own: calls
/// nested four deep make code for four bodies (each argument once), with the error protocol in
/// every row and without. (Each reading of a parameter once made its argument's code again:
/// code, and compile time, grew as the number of readings to the power of the depth.)
#[test]
fn nested_calls_make_code_in_proportion() {
    use radcal::jit::BatchOptions;
    let bodies: String = (1..=4)
        .map(|k| format!("f{k}(a) = cos($2 * a) / cos($2 * a) * log10($2) * (cos($2 * a) + a); "))
        .collect();
    let size = |nested: &str, exact_rows: bool| {
        let c = calc(ErrorMode::Source, &format!("{bodies}$1 = {nested}"));
        let opts = BatchOptions {
            exact_rows,
            ..BatchOptions::default()
        };
        let code = Compiled::batch_with(&c, opts).unwrap();
        assert!(code.fallbacks().is_empty(), "{:?}", code.fallbacks());
        code.code_bytes()
    };
    for exact_rows in [false, true] {
        let one = size("f1($1 + 1)", exact_rows);
        let four = size("f1(f2(f3(f4($1 + 1))))", exact_rows);
        assert!(
            four < 6 * one,
            "exact rows {exact_rows}: {four} bytes for four calls nested, {one} for one"
        );
    }
}

/// A parameter read on every path (here in both arms of an `if`) is computed once, at the
/// call, in a speculative row: calls nested in such arguments make code in proportion to the
/// depth, for one function nested in itself and for distinct ones, with the values of the
/// exact rows. Where the row keeps the error protocol the argument is computed where calcomp
/// computes it, in each arm, so the code doubles at each level: past a limit the output is
/// left to the interpreter, which the compilation says (each arm once took the argument's
/// code: 2^16 bodies for 16 levels, out of memory).
#[test]
fn arguments_read_in_both_arms_of_an_if_make_code_in_proportion() {
    use radcal::jit::BatchOptions;
    let nested = |depth: usize| (0..depth).fold("$1".to_owned(), |e, _| format!("f({e})"));
    let program = |depth: usize, distinct: bool| {
        let name = |k: usize| {
            if distinct {
                format!("f{k}")
            } else {
                "f".into()
            }
        };
        let mut text = String::new();
        let mut e = "$1".to_owned();
        for k in 1..=depth {
            if k == 1 || distinct {
                let n = name(k);
                text += &format!("{n}(a) = if($2 - {k}, sqrt(a) + {k}, a - 1 / $3); ");
            }
            e = format!("{}({e})", name(k));
        }
        // (Three outputs, as speculation_matches_exact_rows reads them.)
        format!("{text}$1 = {e}; $2 = {}; $3 = $3", e.replace("$1", "$3"))
    };
    let compile = |text: &str, exact_rows: bool| {
        let c = calc(ErrorMode::Source, text);
        let opts = BatchOptions {
            exact_rows,
            ..BatchOptions::default()
        };
        Compiled::batch_with(&c, opts).unwrap()
    };
    for distinct in [false, true] {
        let size = |depth| {
            let code = compile(&program(depth, distinct), false);
            assert!(code.fallbacks().is_empty(), "{:?}", code.fallbacks());
            assert!(code.speculates());
            code.code_bytes()
        };
        let (one, deep) = (size(1), size(16));
        assert!(
            deep < 24 * one,
            "distinct {distinct}: {deep} bytes for 16 calls nested, {one} for one"
        );
        speculation_matches_exact_rows(&program(5, distinct));
        let exact = compile(&program(16, distinct), true);
        // (The limit is each output's: 120 outputs of the depth above, whose code
        // together is past it, still speculate.)
        if !distinct {
            let outputs: String = (2..=120)
                .map(|o| {
                    format!(
                        "; ${o} = {}",
                        nested(16).replace("$1", &format!("$1 * {o}"))
                    )
                })
                .collect();
            let many = compile(&format!("{}{outputs}", program(16, false)), false);
            assert!(many.speculates() && many.fallbacks().is_empty());
            assert!(many.code_bytes() > 30 * deep, "{} bytes", many.code_bytes());
        }
        // (So do the items of a `select`.)
        let select = |depth| {
            let text = format!(
                "f(a) = select($2, sqrt(a) + 1, a - 1 / $3); $1 = {}",
                nested(depth)
            );
            let code = compile(&text, false);
            assert!(code.fallbacks().is_empty(), "{:?}", code.fallbacks());
            code.code_bytes()
        };
        assert!(select(16) < 24 * select(1));
        speculation_matches_exact_rows(
            // (An index from an `if`: a negative one is a fatal error, which stops the batch.)
            "f(a) = select(if($2, 1, 2), sqrt(a) + 1, a - 1 / $3); $1 = f(f(f($1))); \
             $2 = f(f($3)); $3 = $3",
        );
        // (An argument a core function does not take, `sin`'s second, is not computed.)
        let extra = |b: &str| {
            let code = compile(&format!("f(a, b) = sin(a, b) + a; $1 = f($1, {b})"), false);
            code.code_bytes()
        };
        assert_eq!(extra("0"), extra("exp($1) * cos($1) / (1 + tan($1 * $1))"));
        assert!(
            exact.fallbacks().iter().any(|f| f.contains("larger than")),
            "distinct {distinct}: {:?}",
            exact.fallbacks()
        );
    }
}

/// What a speculative row cannot do makes a batch compute every row with the error
/// protocol: a variable compiled as a function of its own (its memo is in memory), a variable
/// in a cycle (which reads its memo of an earlier row), an output the interpreter computes.
#[test]
fn memos_in_memory_and_interpreted_outputs_keep_the_protocol_in_every_row() {
    for program in [
        "w = sqrt($1) * exp($2) + log($1 + $2) * sin($1) + cos($2) + tan($1) * atan($2); \
         $1 = w + 1; $2 = w / $3",
        "s = s + $1; $1 = sqrt(s)",
        "fact(n) = if(n, n * fact(n - 1), 1); $1 = fact($1) / $2",
    ] {
        let c = calc(ErrorMode::Source, program);
        let code = Compiled::batch(&c).unwrap();
        assert!(!code.speculates(), "{program}");
    }
    let c = calc(ErrorMode::Source, "v = sqrt($1); $1 = v / $2 + v");
    assert!(Compiled::batch(&c).unwrap().speculates());
}

/// After a speculative batch the calculator holds what the exact one leaves: the error flag
/// as the last row left it, the tick; code compiled for one error mode is refused in another.
#[test]
fn a_speculative_batch_leaves_the_calculator_as_the_exact_one() {
    use radcal::calc::Errno;
    use radcal::jit::BatchOptions;
    for exact_rows in [false, true] {
        let mut c = calc(ErrorMode::Source, "$1 = sqrt($1)");
        let opts = BatchOptions {
            exact_rows,
            ..BatchOptions::default()
        };
        let code = Compiled::batch_with(&c, opts).unwrap();
        let mut outs = vec![Vec::new()];
        code.run_batch(&mut c, &[&[-1.0]], &mut outs).unwrap();
        assert_eq!(c.errno(), Errno::Domain, "exact rows {exact_rows}");
        let tick = c.tick();
        code.run_batch(&mut c, &[&[4.0, 9.0]], &mut outs).unwrap();
        assert_eq!(c.errno(), Errno::None, "exact rows {exact_rows}");
        assert_eq!(c.tick(), tick + 2);
        assert_eq!(outs[0], [2.0, 3.0]);
        c.set_mode(ErrorMode::Ieee);
        assert!(
            code.run_batch(&mut c, &[&[4.0]], &mut outs).is_err(),
            "code compiled for source semantics runs in fast-math ones"
        );
    }
}
