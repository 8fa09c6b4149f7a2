//! The JIT against the interpreter: thousands of generated rcalc programs, run in process both
//! ways, in both error modes; stdout (so every double, sign of zero included), warnings and
//! exit status must agree byte for byte. A mismatch prints the smallest program that shows it.

use crate::generator;

use generator as cases;

use radcal::calc::ErrorMode;
use radcal::rcalc::{self, Engine, Settings, Stderr};
use std::sync::{Arc, Mutex};

/// Output, warnings and status of one in-process run (with the JIT, native code from the
/// first record).
fn run(args: &[String], stdin: &[u8], mode: ErrorMode, engine: Engine) -> (Vec<u8>, Vec<u8>, i32) {
    run_after(args, stdin, mode, engine, 0)
}

/// The same, the JIT's code compiled after `jit_after` records.
fn run_after(
    args: &[String],
    stdin: &[u8],
    mode: ErrorMode,
    engine: Engine,
    jit_after: usize,
) -> (Vec<u8>, Vec<u8>, i32) {
    let settings = Settings {
        mode,
        engine,
        argv0: "rcalc".into(),
        jit_after,
        ..Settings::default()
    };
    let err = Arc::new(Mutex::new(Vec::<u8>::new()));
    let sink: Stderr = err.clone();
    let mut out = Vec::new();
    let mut input = std::io::Cursor::new(stdin.to_vec());
    let status = rcalc::run(args, &settings, &mut input, &mut out, &sink);
    let err = err.lock().unwrap().clone();
    (out, err, status)
}

fn differs(c: &cases::Case, mode: ErrorMode, after: usize) -> bool {
    let (args, stdin) = (c.args(), c.stdin());
    run(&args, &stdin, mode, Engine::Interp) != run_after(&args, &stdin, mode, Engine::Jit, after)
}

#[test]
fn jit_matches_interpreter() {
    let seed: u64 = std::env::var("RADCAL_JIT_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x5eed_0003);
    let cases: usize = std::env::var("RADCAL_JIT_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3000);
    let mut failures = Vec::new();
    for i in 0..cases {
        let mode = if i % 2 == 0 {
            ErrorMode::Ieee
        } else {
            ErrorMode::Source
        };
        // Native code from the first record, or after the first or second (interpreted).
        let after = [0, 1, 2][(i / 2) % 3];
        let mut c = cases::generate(seed, i);
        if !differs(&c, mode, after) {
            continue;
        }
        // Shrink while it still differs.
        'outer: loop {
            for smaller in cases::shrink(&c) {
                if differs(&smaller, mode, after) {
                    c = smaller;
                    continue 'outer;
                }
            }
            break;
        }
        let (args, stdin) = (c.args(), c.stdin());
        let a = run(&args, &stdin, mode, Engine::Interp);
        let b = run_after(&args, &stdin, mode, Engine::Jit, after);
        failures.push(format!(
            "case {i} ({mode:?}, compiled after {after} records): {}\n  interp: {:?} {:?} {}\n  jit:    {:?} {:?} {}",
            c.shell("radcal rcalc"),
            String::from_utf8_lossy(&a.0),
            String::from_utf8_lossy(&a.1),
            a.2,
            String::from_utf8_lossy(&b.0),
            String::from_utf8_lossy(&b.1),
            b.2
        ));
        if failures.len() >= 5 {
            break;
        }
    }
    assert!(
        failures.is_empty(),
        "seed {seed:#x}: the JIT and the interpreter differ:\n{}",
        failures.join("\n")
    );
}

#[test]
fn named_cases_match_the_interpreter() {
    // A `:` constant that warns at each read (rcalc: "assigned non-constant value"), read
    // through a pure function by two outputs of one record: every read warns.
    let cases: &[(&str, &str)] = &[
        ("c:$1;f(x)=x+c;$1=f(1);$2=f(1)", "1\n2\n"),
        ("c:$1;f(x)=x*c;$1=f($1)+f($1);$2=f($1)", "3\n"),
    ];
    for &(program, stdin) in cases {
        let args = vec!["-e".to_owned(), program.to_owned()];
        for mode in [ErrorMode::Source, ErrorMode::Ieee] {
            let a = run(&args, stdin.as_bytes(), mode, Engine::Interp);
            let b = run(&args, stdin.as_bytes(), mode, Engine::Jit);
            assert_eq!(
                a,
                b,
                "{program} ({mode:?}): interpreter {:?} {:?}, JIT {:?} {:?}",
                String::from_utf8_lossy(&a.0),
                String::from_utf8_lossy(&a.1),
                String::from_utf8_lossy(&b.0),
                String::from_utf8_lossy(&b.1)
            );
        }
    }
}

/// Native code compiled after k records, for every k up to past the end: the same output,
/// warnings and status as the interpreter, with record limits (`-in`, `-on`), a warning, a
/// fatal error at the 7th record, and binary records.
#[test]
fn compiling_after_some_records_changes_nothing() {
    let text: String = (1..=10).map(|k| format!("{k} {}\n", k % 3)).collect();
    let binary: Vec<u8> = (1..=10)
        .flat_map(|k| [f64::from(k), f64::from(k % 3)])
        .flat_map(f64::to_le_bytes)
        .collect();
    let cases: &[(&[&str], &[u8])] = &[
        (&["-e", "$1=$1*2;$2=$2/($1-4)"], text.as_bytes()),
        (
            &["-in", "7", "-e", "c:$1;$1=$1+c;$2=log($2)"],
            text.as_bytes(),
        ),
        (&["-on", "6", "-e", "$1=$2;$2=sqrt($1-5)"], text.as_bytes()),
        (&["-e", "$1=select($1-6,1,2,3)"], text.as_bytes()),
        (&["-id2", "-od", "-e", "$1=$1/$2;$2=$2"], &binary),
    ];
    for &(args, stdin) in cases {
        let args: Vec<String> = args.iter().map(|&a| a.to_owned()).collect();
        for mode in [ErrorMode::Source, ErrorMode::Ieee] {
            let want = run(&args, stdin, mode, Engine::Interp);
            for after in 0..=12 {
                let got = run_after(&args, stdin, mode, Engine::Jit, after);
                assert_eq!(
                    got,
                    want,
                    "{args:?} ({mode:?}), compiled after {after} records: {:?} {:?}, the \
                     interpreter {:?} {:?}",
                    String::from_utf8_lossy(&got.0),
                    String::from_utf8_lossy(&got.1),
                    String::from_utf8_lossy(&want.0),
                    String::from_utf8_lossy(&want.1)
                );
            }
        }
    }
}

/// Runs long enough that blocks of records are computed on two threads, with warnings in
/// both halves of blocks, fatal errors in the first and the second half of a block, and an
/// output limit inside one: the same output, warnings (in order) and status as the
/// interpreter.
#[test]
fn blocks_on_two_threads_match_the_interpreter() {
    // Field 2 is 0 or negative now and then (warnings); field 3 is 1 or 2, and 9 where the
    // record is to fail (an undefined variable is a fatal error).
    let records = |fatal: Option<usize>| -> String {
        (1..=12_000)
            .map(|k: usize| {
                let v = if k.is_multiple_of(997) { 0 } else { k % 50 + 1 };
                let v = if k.is_multiple_of(1499) { -3 } else { v as i64 };
                let pick = if Some(k) == fatal { 9 } else { 1 + k % 2 };
                format!("{k} {v} {pick}\n")
            })
            .collect()
    };
    let program = "$1=$1/$2;$2=log($2);$3=select($3,$1,$2);$4=if($3-5,nosuch,$3)";
    let cases: Vec<(Vec<&str>, String)> = vec![
        (vec!["-e", program], records(None)),
        // The second block (records 4,097 on) splits at 6,144.
        (vec!["-e", program], records(Some(5_000))),
        (vec!["-e", program], records(Some(7_000))),
        (vec!["-on", "9000", "-e", program], records(None)),
        (vec!["-in", "7000", "-e", program], records(None)),
    ];
    for (args, stdin) in &cases {
        let args: Vec<String> = args.iter().map(|&a| a.to_owned()).collect();
        for mode in [ErrorMode::Source, ErrorMode::Ieee] {
            let want = run(&args, stdin.as_bytes(), mode, Engine::Interp);
            let got = run(&args, stdin.as_bytes(), mode, Engine::Jit);
            assert!(
                got == want,
                "{args:?} ({mode:?}): {} bytes out, status {}, stderr {:?}; the interpreter {} \
                 bytes, status {}, stderr {:?}",
                got.0.len(),
                got.2,
                String::from_utf8_lossy(&got.1),
                want.0.len(),
                want.2,
                String::from_utf8_lossy(&want.1)
            );
            if mode == ErrorMode::Source {
                assert!(!want.1.is_empty(), "{args:?}: no warnings to compare");
            }
            let fails = stdin.contains(" 9\n");
            assert_eq!(want.2 != 0, fails, "{args:?}: the exit status");
        }
    }
}

/// Binary records in every format, read and written by the batch as the record-by-record
/// interpreter reads and writes them: channels with gaps before them, and a last record cut
/// short (dropped).
#[test]
fn binary_formats_match_the_interpreter() {
    let values: Vec<f64> = (0..13).map(|k| f64::from(k) * 0.75 - 2.0).collect();
    for (inp, size) in [("-id2", 8), ("-iD2", 8), ("-if2", 4), ("-iF2", 4)] {
        let mut stdin: Vec<u8> = values
            .iter()
            .flat_map(|&v| {
                #[allow(clippy::cast_possible_truncation)]
                let f = v as f32;
                match inp {
                    "-id2" => v.to_ne_bytes().to_vec(),
                    "-iD2" => v.to_bits().swap_bytes().to_ne_bytes().to_vec(),
                    "-if2" => f.to_ne_bytes().to_vec(),
                    _ => f.to_bits().swap_bytes().to_ne_bytes().to_vec(),
                }
            })
            .collect();
        // 13 values: six records and half of a seventh, then a few bytes more.
        stdin.extend(std::iter::repeat_n(7u8, size / 2));
        for out in ["-od", "-oD", "-of", "-oF"] {
            let args: Vec<String> = [inp, out, "-e", "$2=$1*3;$5=$2-$1;$6=1/$1"]
                .iter()
                .map(|&a| a.to_owned())
                .collect();
            let want = run(&args, &stdin, ErrorMode::Ieee, Engine::Interp);
            let got = run(&args, &stdin, ErrorMode::Ieee, Engine::Jit);
            assert_eq!(got, want, "{args:?}");
            let width = if matches!(out, "-od" | "-oD") { 8 } else { 4 };
            assert_eq!(
                want.0.len(),
                6 * 6 * width,
                "{args:?}: six records of six fields"
            );
        }
    }
}
