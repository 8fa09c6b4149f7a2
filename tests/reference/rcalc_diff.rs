//! Differential test: `radcal rcalc --ieee` against the real rcalc (pyradiance 1.3.1).
//!
//! * `generated_programs_match_rcalc`: a seeded generator (tests/gen) writes programs that
//!   exercise precedence, the parse-time rewrites, caching, lazy and function arguments,
//!   contexts, formats and errors, with input records full of 0, -0, NaN and Inf. Each case
//!   runs through both programs; exit statuses must be equal, and stdout must be equal byte
//!   for byte (text) or double for double (`-od`: bit for bit, except that any NaN equals any
//!   NaN). A mismatch is shrunk to the smallest run that still shows it, and reported.
//!   `RADCAL_DIFF_SEED` (decimal or 0x-hex) and `RADCAL_DIFF_CASES` override the seed and
//!   the number of cases; `RADCAL_DIFF_ONLY=<index>` runs one case and prints it;
//!   `RADCAL_DIFF_REPORTS` sets how many mismatches are shrunk (5); `RADCAL_DIFF_VERBOSE`
//!   prints statistics and examples of stderr differences.
//!   Every fifth case runs radcal with `--interp` (the interpreter), every fifth with
//!   `--jit-after=1` (native code from the second record on), the others with
//!   `--jit-after=0` (native code for every record).
//! * `documented_behaviours_match_rcalc`: a table of hand-written runs
//!   (`tests/fixtures/rcalc-behaviour.tsv`), mostly the verified behaviours of section 7 of
//!   cal-language.md. Each must give the documented output in the real rcalc, and the same
//!   output in radcal, with each engine.
//!
//! `--ieee` because the reference binaries were built with -ffast-math: NaN and Inf pass
//! through library functions and `^` without warnings.

use crate::support;

use crate::generator;

use generator::{Case, Out};
use std::collections::{BTreeMap, HashSet};
use std::fmt::Write as _;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock, mpsc};
use std::time::{Duration, Instant};

const DEFAULT_SEED: u64 = 0x5EED_CA1C_2026;
const DEFAULT_CASES: usize = 5000;
/// At most this many distinct mismatches are shrunk and reported (`RADCAL_DIFF_REPORTS`).
const MAX_REPORTS: usize = 5;
/// Runs, and time, the shrinker may spend on one mismatch.
const SHRINK_BUDGET: usize = 1500;
const SHRINK_TIME: Duration = Duration::from_secs(25);
/// Time all shrinking together may take.
const SHRINK_TOTAL: Duration = Duration::from_secs(60);
/// A run taking longer than this is killed.
const TIMEOUT: Duration = Duration::from_secs(20);

// ------------------------------------------------------------------------------------------
// Running

/// One finished (or killed) run.
#[derive(Debug, Clone)]
struct Run {
    /// `None`: killed by a signal (or by the timeout).
    status: Option<i32>,
    stdout: Vec<u8>,
    stderr: Vec<u8>,
    timed_out: bool,
}

/// Where the runs run (and the radcal binary's snapshots are).
fn work_dir() -> PathBuf {
    support::tmp_dir("rcalc_diff")
}

fn rcalc_command() -> Command {
    support::radiance().command("rcalc")
}

/// A private hard link to (or copy of) the radcal binary, made once per test process.
///
/// target/debug/radcal may be rebuilt while the tests run (another `cargo build`); the
/// link keeps this run on one binary, and it never sees the file missing.
fn radcal_bin() -> &'static Path {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        let dir = work_dir();
        // Snapshots of earlier test processes that have finished.
        if let Ok(entries) = std::fs::read_dir(&dir) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                if let Some(pid) = name.strip_prefix("radcal-snapshot-")
                    && !Path::new("/proc").join(pid).exists()
                {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        let src = PathBuf::from(support::RADCAL);
        let dst = dir.join(format!("radcal-snapshot-{}", std::process::id()));
        let _ = std::fs::remove_file(&dst);
        let mut last = None;
        for _ in 0..100 {
            match std::fs::hard_link(&src, &dst).or_else(|_| std::fs::copy(&src, &dst).map(|_| ()))
            {
                Ok(()) => return dst,
                Err(e) => last = Some(e),
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        panic!(
            "cannot snapshot {} to {}: {last:?}",
            src.display(),
            dst.display()
        )
    })
}

/// How radcal evaluates: native code from the first record, native code after the first
/// record (the interpreter computes that one), or the interpreter alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Engine {
    Jit,
    JitAfterOne,
    Interp,
}

impl Engine {
    /// Every fifth generated case runs the interpreter, and every fifth switches from it to
    /// native code after its first record.
    fn for_case(i: usize) -> Engine {
        match i % 5 {
            4 => Engine::Interp,
            2 => Engine::JitAfterOne,
            _ => Engine::Jit,
        }
    }

    /// The radcal arguments before rcalc's own.
    fn flags(self) -> &'static [&'static str] {
        match self {
            Engine::Jit => &["rcalc", "--ieee", "--jit-after=0"],
            Engine::JitAfterOne => &["rcalc", "--ieee", "--jit-after=1"],
            Engine::Interp => &["rcalc", "--ieee", "--interp"],
        }
    }
}

fn radcal_command(engine: Engine) -> Command {
    let mut c = Command::new(radcal_bin());
    c.env("RAYPATH", support::radiance().raypath())
        .args(engine.flags());
    c
}

/// Runs `cmd` with `args`, feeding `stdin`; kills it after [`TIMEOUT`].
fn run(mut cmd: Command, args: &[String], stdin: &[u8]) -> Run {
    cmd.args(args)
        .current_dir(work_dir())
        .env("LC_ALL", "C")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let shown = format!("{cmd:?}");
    let mut child = cmd
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {shown}: {e}"));
    let pid = child.id();
    let (done_tx, done_rx) = mpsc::channel::<()>();
    // The watchdog can only kill the child before it is reaped: it is joined first.
    let watchdog = std::thread::spawn(move || {
        if done_rx.recv_timeout(TIMEOUT).is_err() {
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
            true
        } else {
            false
        }
    });
    let mut err_pipe = child.stderr.take().expect("piped");
    let err_reader = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = err_pipe.read_to_end(&mut v);
        v
    });
    {
        let mut inp = child.stdin.take().expect("piped");
        // The child may exit without reading (a syntax error): ignore EPIPE.
        let _ = inp.write_all(stdin);
    }
    let mut stdout = Vec::new();
    let _ = child.stdout.take().expect("piped").read_to_end(&mut stdout);
    let stderr = err_reader.join().unwrap_or_default();
    let _ = done_tx.send(());
    let timed_out = watchdog.join().unwrap_or(false);
    let status = child
        .wait()
        .unwrap_or_else(|e| panic!("cannot wait for {shown}: {e}"));
    Run {
        status: if timed_out { None } else { status.code() },
        stdout,
        stderr,
        timed_out,
    }
}

fn run_both(c: &Case, engine: Engine) -> (Run, Run) {
    let args = c.args();
    let stdin = c.stdin();
    (
        run(rcalc_command(), &args, &stdin),
        run(radcal_command(engine), &args, &stdin),
    )
}

// ------------------------------------------------------------------------------------------
// Comparing

/// How a mismatch shows: the shrinker keeps only candidates that show it the same way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
struct Sig {
    rcalc_status: Option<i32>,
    radcal_status: Option<i32>,
    stdout_differs: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Verdict {
    Same,
    Differs(Sig),
    /// The reference itself crashed or hung (e.g. a stack overflow): nothing to compare.
    Invalid,
}

/// `-od` output: equal lengths, and each double equal bit for bit, or both NaN.
fn same_doubles(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    if ca.remainder() != cb.remainder() {
        return false;
    }
    ca.zip(cb).all(|(x, y)| {
        let (x, y) = (
            f64::from_le_bytes(x.try_into().expect("8 bytes")),
            f64::from_le_bytes(y.try_into().expect("8 bytes")),
        );
        x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan())
    })
}

fn same_stdout(binary: bool, a: &[u8], b: &[u8]) -> bool {
    if binary { same_doubles(a, b) } else { a == b }
}

fn judge(c: &Case, reference: &Run, ours: &Run) -> Verdict {
    if reference.timed_out || reference.status.is_none() {
        return Verdict::Invalid;
    }
    let same = same_stdout(c.out == Out::Binary, &reference.stdout, &ours.stdout);
    if same && reference.status == ours.status && !ours.timed_out {
        Verdict::Same
    } else {
        Verdict::Differs(Sig {
            rcalc_status: reference.status,
            radcal_status: ours.status,
            stdout_differs: !same,
        })
    }
}

// ------------------------------------------------------------------------------------------
// Parallelism

fn threads() -> usize {
    // The work is mostly process start-up and pipes: two per core keeps the cores busy.
    std::thread::available_parallelism().map_or(2, |n| n.get() * 2)
}

/// `f(0), f(1), ..., f(n-1)` on a few threads, in order.
fn par_map<R: Send>(n: usize, f: impl Fn(usize) -> R + Sync) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let slots: Mutex<Vec<Option<R>>> = Mutex::new((0..n).map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..threads().min(n.max(1)) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        break;
                    }
                    let r = f(i);
                    slots.lock().unwrap_or_else(|p| p.into_inner())[i] = Some(r);
                }
            });
        }
    });
    slots
        .into_inner()
        .unwrap_or_else(|p| p.into_inner())
        .into_iter()
        .map(|r| r.expect("every index was computed"))
        .collect()
}

// ------------------------------------------------------------------------------------------
// Shrinking

/// Smaller is better: the program's compact length plus the input's, then the text itself
/// (so `1` beats `2`). Every accepted step makes this strictly smaller, so shrinking ends.
fn key(c: &Case) -> (usize, String) {
    let mut compact = c.clone();
    compact.layout = generator::Layout::Compact;
    let text = compact.shell("rcalc");
    (text.len() + usize::from(c.layout != compact.layout), text)
}

struct Shrunk {
    case: Case,
    reference: Run,
    ours: Run,
    runs: usize,
}

fn shrink(case: &Case, sig: Sig, engine: Engine) -> Shrunk {
    let mut best = case.clone();
    let mut best_key = key(&best);
    let mut runs = 0;
    let batch = threads();
    let start = Instant::now();
    'outer: while runs < SHRINK_BUDGET && start.elapsed() < SHRINK_TIME {
        let cands: Vec<Case> = generator::shrink(&best)
            .into_iter()
            .filter(|c| key(c) < best_key)
            .collect();
        for chunk in cands.chunks(batch) {
            if runs >= SHRINK_BUDGET || start.elapsed() > SHRINK_TIME {
                break 'outer;
            }
            runs += chunk.len();
            let hits = par_map(chunk.len(), |i| {
                let (r, m) = run_both(&chunk[i], engine);
                judge(&chunk[i], &r, &m) == Verdict::Differs(sig)
            });
            if let Some(i) = hits.iter().position(|&h| h) {
                best = chunk[i].clone();
                best_key = key(&best);
                continue 'outer;
            }
        }
        break;
    }
    let (reference, ours) = run_both(&best, engine);
    Shrunk {
        case: best,
        reference,
        ours,
        runs,
    }
}

// ------------------------------------------------------------------------------------------
// Reporting

fn show_stdout(binary: bool, bytes: &[u8]) -> String {
    if !binary {
        return format!("{:?}", String::from_utf8_lossy(bytes));
    }
    let mut s = String::from("[");
    for (i, ch) in bytes.chunks(8).enumerate() {
        if i > 0 {
            s.push_str(", ");
        }
        match <[u8; 8]>::try_from(ch) {
            Ok(b) => {
                let v = f64::from_le_bytes(b);
                let _ = write!(s, "{v:?} ({:#018x})", v.to_bits());
            }
            Err(_) => {
                let _ = write!(s, "(partial: {ch:02x?})");
            }
        }
    }
    s.push(']');
    s
}

fn show_stderr(bytes: &[u8]) -> String {
    let text = String::from_utf8_lossy(bytes);
    let mut lines: Vec<&str> = text.lines().collect();
    let more = lines.len().saturating_sub(12);
    lines.truncate(12);
    let mut s: String = lines.iter().map(|l| format!("    | {l}\n")).collect();
    if more > 0 {
        let _ = writeln!(s, "    | ... ({more} more lines)");
    }
    if s.is_empty() {
        s.push_str("    (empty)\n");
    }
    s
}

fn show_status(r: &Run) -> String {
    match (r.status, r.timed_out) {
        (_, true) => format!("killed after {}s", TIMEOUT.as_secs()),
        (Some(c), _) => format!("exit {c}"),
        (None, _) => "killed by a signal".to_string(),
    }
}

fn describe_run(c: &Case, reference: &Run, ours: &Run) -> String {
    describe_run_raw(c.out == Out::Binary, reference, ours)
}

/// What a shrunk mismatch is about, roughly: its signature, the library functions and
/// operators in it, and `-n`. Two shrunk cases with the same fingerprint are likely the
/// same bug, and only the first is reported.
fn fingerprint(c: &Case, sig: Sig) -> String {
    const LIB: &[&str] = &[
        "if", "select", "min", "max", "rand", "floor", "ceil", "sqrt", "exp", "log", "log10",
        "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "in",
    ];
    let mut parts: Vec<String> = Vec::new();
    for a in c.args() {
        if a == "-n" || a == "-o" {
            parts.push(a.clone());
        }
        let mut word = String::new();
        for ch in a.chars().chain([' ']) {
            if ch.is_ascii_alphanumeric() || ch == '_' {
                word.push(ch);
                continue;
            }
            if LIB.contains(&word.as_str()) {
                parts.push(word.clone());
            }
            word.clear();
            if "+-*/^".contains(ch) {
                parts.push(ch.to_string());
            }
        }
    }
    parts.sort();
    parts.dedup();
    format!("{sig:?} {}", parts.join(" "))
}

/// The last line of rcalc's stderr with names and numbers blanked out, for statistics.
fn fatal_kind(stderr: &[u8]) -> String {
    let text = String::from_utf8_lossy(stderr);
    let last = text.lines().last().unwrap_or("").trim();
    let mut out = String::new();
    let mut word = String::new();
    for ch in last.chars().chain([' ']) {
        if ch.is_ascii_alphanumeric() || ch == '_' || ch == '.' || ch == '`' {
            word.push(ch);
        } else {
            if !word.is_empty() {
                let keep = [
                    "undefined",
                    "variable",
                    "function",
                    "too",
                    "few",
                    "arguments",
                    "argument",
                    "not",
                    "a",
                    "bad",
                    "constant",
                    "expression",
                    "divide",
                    "by",
                    "zero",
                    "expected",
                    "unexpected",
                    "character",
                    "illegal",
                    "channel",
                    "number",
                    "no",
                    "column",
                    "input",
                    "defined",
                    "as",
                    "badly",
                    "formed",
                    "missing",
                    "exponent",
                    "name",
                    "parameter",
                    "or",
                ];
                out.push_str(if keep.contains(&word.as_str()) {
                    &word
                } else {
                    "X"
                });
                word.clear();
            }
            if ch != ' ' || !out.ends_with(' ') {
                out.push(ch);
            }
        }
    }
    out.trim().to_string()
}

fn env_number(name: &str) -> Option<u64> {
    let v = std::env::var(name).ok()?;
    let v = v.trim();
    let parsed = match v.strip_prefix("0x").or_else(|| v.strip_prefix("0X")) {
        Some(hex) => u64::from_str_radix(hex, 16),
        None => v.parse(),
    };
    Some(parsed.unwrap_or_else(|e| panic!("{name}={v:?}: not a number ({e})")))
}

// ------------------------------------------------------------------------------------------
// The generated cases

/// What one generated case gave.
struct Outcome {
    verdict: Verdict,
    /// rcalc's exit status.
    status: Option<i32>,
    stderr_same: bool,
    /// rcalc's fatal message, in outline.
    fatal: Option<String>,
    /// Both runs, for mismatches.
    runs: Option<(Run, Run)>,
}

#[test]
fn generated_programs_match_rcalc() {
    support::radiance();
    let seed = env_number("RADCAL_DIFF_SEED").unwrap_or(DEFAULT_SEED);
    let count = env_number("RADCAL_DIFF_CASES").map_or(DEFAULT_CASES, |n| n as usize);

    if let Some(only) = env_number("RADCAL_DIFF_ONLY") {
        let c = generator::generate(seed, only as usize);
        let (r, m) = run_both(&c, Engine::for_case(only as usize));
        eprintln!(
            "case #{only} (seed {seed:#x}): {:?}\n{}\n{}",
            judge(&c, &r, &m),
            c.shell("rcalc"),
            describe_run(&c, &r, &m)
        );
        assert_ne!(
            judge(&c, &r, &m),
            Verdict::Differs(Sig {
                rcalc_status: r.status,
                radcal_status: m.status,
                stdout_differs: !same_stdout(c.out == Out::Binary, &r.stdout, &m.stdout)
            }),
            "case #{only} differs"
        );
        return;
    }

    let start = Instant::now();
    let results = par_map(count, |i| {
        let c = generator::generate(seed, i);
        let (r, m) = run_both(&c, Engine::for_case(i));
        let stderr_same = r.stderr == m.stderr;
        let fatal = (r.status == Some(1)).then(|| fatal_kind(&r.stderr));
        let verdict = judge(&c, &r, &m);
        Outcome {
            verdict,
            status: r.status,
            stderr_same,
            fatal,
            // Kept for the report, in case the mismatch does not show again.
            runs: matches!(verdict, Verdict::Differs(_)).then_some((r, m)),
        }
    });
    let elapsed = start.elapsed();

    let mut statuses: BTreeMap<Option<i32>, usize> = BTreeMap::new();
    let mut invalid = 0;
    let mut stderr_differs = 0;
    let mut failures: Vec<(usize, Sig)> = Vec::new();
    let mut fatals: BTreeMap<String, usize> = BTreeMap::new();
    let mut stderr_examples: Vec<usize> = Vec::new();
    for (i, o) in results.iter().enumerate() {
        *statuses.entry(o.status).or_default() += 1;
        if let Some(f) = &o.fatal {
            *fatals.entry(f.clone()).or_default() += 1;
        }
        match o.verdict {
            Verdict::Same => {
                if !o.stderr_same {
                    stderr_differs += 1;
                    stderr_examples.push(i);
                }
            }
            Verdict::Differs(sig) => failures.push((i, sig)),
            Verdict::Invalid => invalid += 1,
        }
    }
    let shown: Vec<String> = statuses
        .iter()
        .map(|(s, n)| match s {
            Some(c) => format!("exit {c}: {n}"),
            None => format!("signal: {n}"),
        })
        .collect();
    eprintln!(
        "rcalc_diff: seed {seed:#x}, {count} cases in {:.1}s ({}); rcalc statuses {}; \
         {invalid} skipped (rcalc crashed); {} mismatches; stderr differs in {stderr_differs} \
         otherwise equal cases",
        elapsed.as_secs_f64(),
        format_args!("{} threads", threads()),
        shown.join(", "),
        failures.len(),
    );
    if std::env::var_os("RADCAL_DIFF_VERBOSE").is_some() {
        let mut f: Vec<(&String, &usize)> = fatals.iter().collect();
        f.sort_by(|a, b| b.1.cmp(a.1));
        let skipped: Vec<usize> = (0..count)
            .filter(|&i| results[i].verdict == Verdict::Invalid)
            .take(10)
            .collect();
        eprintln!("skipped cases (rcalc crashed): {skipped:?}");
        eprintln!("rcalc's fatal errors:");
        for (k, n) in f {
            eprintln!("  {n:5}  {k}");
        }
        let mut ex: Vec<(usize, Case)> = stderr_examples
            .iter()
            .map(|&i| (i, generator::generate(seed, i)))
            .collect();
        ex.sort_by_key(|(_, c)| key(c));
        for (i, c) in ex.iter().take(12) {
            let (r, m) = run_both(c, Engine::for_case(*i));
            eprintln!(
                "stderr differs, case #{i}:\n  {}\n{}",
                c.shell("rcalc"),
                describe_run(c, &r, &m)
            );
        }
    }
    assert!(
        invalid * 20 < count,
        "{invalid} of {count} cases crashed the reference rcalc: the generator is broken"
    );
    if failures.is_empty() {
        return;
    }

    // Shrink a few, distinct signatures first.
    let mut by_sig: BTreeMap<Sig, Vec<usize>> = BTreeMap::new();
    for (i, s) in &failures {
        by_sig.entry(*s).or_default().push(*i);
    }
    let mut order: Vec<(usize, Sig)> = Vec::new();
    let mut round = 0;
    while order.len() < failures.len() {
        for (sig, idx) in &by_sig {
            if let Some(&i) = idx.get(round) {
                order.push((i, *sig));
            }
        }
        round += 1;
    }

    let mut report = String::new();
    let mut seen = HashSet::new();
    let mut reported = 0;
    let max_reports = env_number("RADCAL_DIFF_REPORTS").map_or(MAX_REPORTS, |n| n as usize);
    let shrink_start = Instant::now();
    for (i, sig) in order.into_iter().take(max_reports * 4) {
        if reported == max_reports || shrink_start.elapsed() > SHRINK_TOTAL {
            break;
        }
        let original = generator::generate(seed, i);
        let engine = Engine::for_case(i);
        let s = shrink(&original, sig, engine);
        let shown = s.case.shell("rcalc");
        if !seen.insert(fingerprint(&s.case, sig)) {
            continue;
        }
        reported += 1;
        let again = judge(&s.case, &s.reference, &s.ours) == Verdict::Differs(sig);
        let _ = write!(
            report,
            "\n--- mismatch {reported}: case #{i} ({} failing cases show it as {sig:?}); \
             shrunk in {} runs; radcal {} ---\n  {shown}\n{}",
            by_sig[&sig].len(),
            s.runs,
            engine.flags().join(" "),
            describe_run(&s.case, &s.reference, &s.ours),
        );
        if !again {
            // Not reproducible: show what the first run gave.
            let (r, m) = results[i].runs.as_ref().expect("kept for mismatches");
            let _ = write!(
                report,
                "  DID NOT SHOW AGAIN (was radcal rebuilt meanwhile?); the first run gave:\n{}",
                describe_run(&original, r, m)
            );
        }
        let _ = writeln!(report, "  original: {}", original.shell("rcalc"));
    }
    panic!(
        "radcal rcalc differs from rcalc in {} of {count} generated cases (seed {seed:#x}; \
         rerun one with RADCAL_DIFF_SEED={seed:#x} RADCAL_DIFF_ONLY=<case>).\n\
         The smallest programs that show it (radcal is run as `radcal rcalc --ieee [--interp] ...`, \
         the same arguments):\n{report}",
        failures.len()
    );
}

// ------------------------------------------------------------------------------------------
// Hand-written cases

/// The table of hand-written cases in tests/fixtures (its header says how to read it).
const BEHAVIOURS: &str = "rcalc-behaviour.tsv";

/// What a hand-written case's stdout must be.
#[derive(Debug)]
enum Expect {
    /// Exact text on stdout.
    Text(String),
    /// `-od` doubles, bit for bit.
    Doubles(Vec<f64>),
    /// Only compare the two programs.
    Any,
}

use Expect::{Any, Doubles, Text};

/// One row of [`BEHAVIOURS`].
#[derive(Debug)]
struct Hand {
    what: String,
    args: Vec<String>,
    stdin: String,
    status: i32,
    expect: Expect,
}

/// The cases of [`BEHAVIOURS`], in order. Panics at a malformed row, naming its file and line.
fn table() -> Vec<Hand> {
    let path = support::fixture(BEHAVIOURS);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("cannot read {path}: {e}"));
    text.lines()
        .enumerate()
        .filter(|(_, line)| !line.trim().is_empty() && !line.starts_with('#'))
        .map(|(n, line)| {
            hand(line).unwrap_or_else(|e| {
                panic!("tests/fixtures/{BEHAVIOURS}:{}: {e}\n    {line}", n + 1)
            })
        })
        .collect()
}

/// One row: `what`, `args`, `stdin`, `exit` and `stdout`, separated by TABs.
fn hand(line: &str) -> Result<Hand, String> {
    let cols: Vec<&str> = line.split('\t').collect();
    let &[what, args, stdin, status, stdout] = cols.as_slice() else {
        return Err(format!(
            "expected 5 columns separated by TABs (what, args, stdin, exit, stdout), found {}",
            cols.len()
        ));
    };
    if what.trim().is_empty() {
        return Err("the first column (what the case shows) is empty".into());
    }
    let args = support::shell_words(args)
        .and_then(|words| words.iter().map(|w| unescape(w)).collect())
        .map_err(|e| format!("args: {e}"))?;
    let stdin = quoted(stdin).map_err(|e| format!("stdin: {e}"))?;
    let status = status
        .parse()
        .map_err(|_| format!("exit: `{status}` is not an exit status"))?;
    let expect = if stdout == "any" {
        Any
    } else if let Some(list) = stdout.strip_prefix('[') {
        let list = list
            .strip_suffix(']')
            .ok_or_else(|| format!("stdout: `{stdout}` has no closing `]`"))?;
        let doubles = list
            .split(',')
            .map(str::trim)
            .filter(|v| !v.is_empty())
            .map(|v| {
                v.parse()
                    .map_err(|_| format!("stdout: `{v}` is not a number"))
            })
            .collect::<Result<_, _>>()?;
        Doubles(doubles)
    } else {
        Text(quoted(stdout).map_err(|e| format!("stdout: {e}"))?)
    };
    Ok(Hand {
        what: what.to_owned(),
        args,
        stdin,
        status,
        expect,
    })
}

/// The text of `"..."`, its escapes replaced.
fn quoted(s: &str) -> Result<String, String> {
    let inner = s
        .strip_prefix('"')
        .ok_or_else(|| format!("`{s}` is not in double quotes"))?;
    let mut out = String::new();
    let mut chars = inner.chars();
    loop {
        match chars.next() {
            None => return Err(format!("`{s}` has no closing `\"`")),
            Some('"') => break,
            Some('\\') => out.push(escape(chars.next(), s)?),
            Some(c) => out.push(c),
        }
    }
    if chars.next().is_some() {
        return Err(format!("`{s}` goes on after its closing `\"`"));
    }
    Ok(out)
}

/// `s` with its escapes replaced.
fn unescape(s: &str) -> Result<String, String> {
    let mut out = String::new();
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        out.push(if c == '\\' {
            escape(chars.next(), s)?
        } else {
            c
        });
    }
    Ok(out)
}

/// What `\` and the character after it (in `s`) stand for: `\n`, `\r`, `\t`, `\\`, `\"`.
fn escape(after: Option<char>, s: &str) -> Result<char, String> {
    match after {
        Some('n') => Ok('\n'),
        Some('r') => Ok('\r'),
        Some('t') => Ok('\t'),
        Some('\\') => Ok('\\'),
        Some('"') => Ok('"'),
        Some(other) => Err(format!("unknown escape `\\{other}` in `{s}`")),
        None => Err(format!("`{s}` ends in a lone `\\`")),
    }
}

#[test]
fn documented_behaviours_match_rcalc() {
    support::radiance();
    let dir = work_dir();
    for (name, text) in [("a.txt", "1\n2\n"), ("b.txt", "3\n")] {
        std::fs::write(dir.join(name), text)
            .unwrap_or_else(|e| panic!("cannot write {}: {e}", dir.join(name).display()));
    }
    let cases = table();
    let results = par_map(cases.len(), |i| {
        let h = &cases[i];
        let stdin: Vec<u8> = if h.args.iter().any(|a| a == "-id3") {
            [1.0f64, 2.0, 3.0, 4.0, 5.0, 6.0]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect()
        } else {
            h.stdin.as_bytes().to_vec()
        };
        (
            run(rcalc_command(), &h.args, &stdin),
            run(radcal_command(Engine::Jit), &h.args, &stdin),
            run(radcal_command(Engine::Interp), &h.args, &stdin),
            run(radcal_command(Engine::JitAfterOne), &h.args, &stdin),
        )
    });
    let mut failures = String::new();
    for (h, (r, m, mi, ma)) in cases.iter().zip(&results) {
        let binary = h.args.iter().any(|a| a == "-od");
        let shown = format!(
            "{}rcalc {}",
            if h.stdin.is_empty() {
                String::new()
            } else {
                format!("printf {:?} | ", h.stdin)
            },
            h.args
                .iter()
                .map(|a| format!("'{a}'"))
                .collect::<Vec<_>>()
                .join(" ")
        );
        let details = describe_run_raw(binary, r, m);
        let doc_ok = r.status == Some(h.status)
            && match &h.expect {
                Text(t) => r.stdout == t.as_bytes(),
                Doubles(v) => {
                    let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
                    same_doubles(&r.stdout, &bytes)
                }
                Any => true,
            };
        if !doc_ok {
            let _ = write!(
                failures,
                "\n--- {}: the REFERENCE rcalc does not do what the table says \
                 (expected exit {}, stdout {}) ---\n  {shown}\n{details}",
                h.what,
                h.status,
                match &h.expect {
                    Text(t) => format!("{t:?}"),
                    Doubles(v) => format!("{v:?}"),
                    Any => "anything".into(),
                }
            );
        }
        if r.status != m.status || !same_stdout(binary, &r.stdout, &m.stdout) {
            let _ = write!(
                failures,
                "\n--- {}: radcal --jit-after=0 differs from rcalc ---\n  {shown}\n{details}",
                h.what
            );
        }
        for (ours, how) in [(mi, "--interp"), (ma, "--jit-after=1")] {
            if r.status != ours.status || !same_stdout(binary, &r.stdout, &ours.stdout) {
                let _ = write!(
                    failures,
                    "\n--- {}: radcal {how} differs from rcalc ---\n  {shown}\n{}",
                    h.what,
                    describe_run_raw(binary, r, ours)
                );
            }
        }
    }
    assert!(
        failures.is_empty(),
        "hand-written cases ({} of them) failed:\n{failures}",
        cases.len()
    );
}

fn describe_run_raw(binary: bool, reference: &Run, ours: &Run) -> String {
    format!(
        "  rcalc:  {}, stdout {}\n  radcal: {}, stdout {}\n  rcalc stderr:\n{}  radcal stderr:\n{}",
        show_status(reference),
        show_stdout(binary, &reference.stdout),
        show_status(ours),
        show_stdout(binary, &ours.stdout),
        show_stderr(&reference.stderr),
        show_stderr(&ours.stderr),
    )
}

/// Long runs (blocks of records split between two threads) whose rows go deep into calls:
/// a chain of 6,000 functions that three records enter (rcalc says "depth level" at 100
/// and at 1,000, once each), and one of 120. The same output, warnings and status as
/// the real rcalc, compiled from the first record or after the interpreted ones. (A second
/// thread with a small stack crashed on the deep rows; one with its own depth warnings said
/// them again.)
#[test]
fn long_runs_with_deep_calls_match_rcalc() {
    support::radiance();
    let dir = work_dir();
    // Three records go deep: the first warns, in the second block; the other two, in the
    // third block (the warnings said), may go to a second thread.
    let records: String = (1..=9000)
        .map(|k| format!("{k} {}\n", u8::from([5001, 8300, 8800].contains(&k))))
        .collect();
    for depth in [120, 6000] {
        let cal = dir.join(format!("deep{depth}.cal"));
        let mut text: String = (1..=depth)
            .map(|i| format!("f{i}(x)=f{}(x)+1;\n", i + 1))
            .collect();
        text.push_str(&format!(
            "f{}(x)=sqrt(x);\n$1=if($2-.5,f1(-$1),0);\n",
            depth + 1
        ));
        std::fs::write(&cal, text)
            .unwrap_or_else(|e| panic!("cannot write {}: {e}", cal.display()));
        let args = vec!["-f".to_owned(), cal.display().to_string()];
        let want = run(rcalc_command(), &args, records.as_bytes());
        assert_eq!(
            want.status,
            Some(0),
            "{}: the reference rcalc fails",
            cal.display()
        );
        for after in ["--jit-after=0", "--jit-after=1024"] {
            let mut cmd = Command::new(radcal_bin());
            cmd.env("RAYPATH", support::radiance().raypath())
                .args(["rcalc", "--ieee", after]);
            let got = run(cmd, &args, records.as_bytes());
            assert!(
                got.status == want.status && got.stdout == want.stdout && got.stderr == want.stderr,
                "{} ({after}):\n{}",
                cal.display(),
                describe_run_raw(false, &want, &got)
            );
        }
    }
}
