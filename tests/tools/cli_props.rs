//! The command line under generated arguments and mutilated files (issue 19): every
//! subcommand run through the binary, with argument lists made from its real options (valid,
//! borderline and absurd values, unknown flags, missing values) and inputs made from valid
//! files (scans from `radcal synth`, the data fixtures, the shipped models) then mutilated
//! (truncated, a byte flipped, a line duplicated or dropped, a NUL inserted, CRLF, emptied).
//! Each run has a folder of its own, a wall-clock limit, a limit on its address space and on
//! the size of the files it writes, and stdin closed or a small input. It must not be killed
//! by a signal nor panic, must end within the limit, exit 0, 1 or 2 (rcalc: 0 or 1, rcalc's
//! own), and leave every input byte for byte as it was. Outputs go to a folder of their own,
//! sometimes to the inputs' folder or onto an input itself (which must be refused).
//!
//! `PROPTEST_CASES` sets the cases per subcommand (default [`CASES`]); the seed is fixed
//! (`CLI_PROPS_SEED` picks another), failures are kept in
//! `tests/proptest-regressions/cli_props.txt`, and `CLI_PROPS_LOG=FILE` appends each run's
//! status, time and command line to FILE.

use crate::support::{RADCAL, calfile, fixture, fresh_dir, synth};
use proptest::prelude::*;
use proptest::sample::{Index, select};
use proptest::test_runner::{FileFailurePersistence, RngSeed};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// Cases per subcommand unless `PROPTEST_CASES` says otherwise.
const CASES: u32 = 48;
/// A run past this is a failure (a hang).
const WALL: Duration = Duration::from_secs(20);
/// The address space of a run (`prlimit --as`): what a runaway allocation meets.
const MEMORY: u64 = 4 << 30;
/// The largest file a run may write (`prlimit --fsize`): a runaway writer is killed.
const FILE_SIZE: u64 = 256 << 20;

fn config() -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(CASES);
    ProptestConfig {
        cases,
        // Fixed, so that every run tries the same cases (`CLI_PROPS_SEED` explores others).
        rng_seed: RngSeed::Fixed(
            std::env::var("CLI_PROPS_SEED")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(19),
        ),
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/proptest-regressions/cli_props.txt",
        ))),
        // Each shrinking step runs the binary: enough to reach a short command line.
        max_shrink_iters: 256,
        max_shrink_time: 120_000,
        ..ProptestConfig::default()
    }
}

// ------------------------------------------------------------------------------------------
// The valid inputs, made once

/// The input files every case starts from (in its `in/` folder), by name.
const INPUTS: &[&str] = &[
    "a.dsf",
    "b.dsf",
    "intheta.txt",
    "raw.txt",
    "grazing.txt",
    "bad.txt",
    "model.cal",
    "phong.cal",
    "lobes.cal",
    "scene.rad",
    "fit.txt",
    "rows.txt",
    "fmt.txt",
];

/// The folder holding [`INPUTS`], valid, made on first use.
fn base() -> &'static Path {
    static BASE: OnceLock<PathBuf> = OnceLock::new();
    BASE.get_or_init(|| {
        let dir = fresh_dir("cli_props_base");
        let scans = synth(
            &dir,
            &[
                "--model",
                &calfile("newTrans_brtd.cal"),
                "--params",
                "1,1,1,0.0287632,0.82,0.656,0.2",
                "--thetas",
                "0,30",
                "--grid",
                "10",
                "--reflection",
            ],
        );
        assert_eq!(scans.len(), 2, "{scans:?}");
        let copy = |from: &str, to: &str| {
            std::fs::copy(from, dir.join(to)).unwrap_or_else(|e| panic!("{from}: {e}"));
        };
        copy(&scans[0], "a.dsf");
        copy(&scans[1], "b.dsf");
        for s in &scans {
            std::fs::remove_file(s).unwrap();
        }
        copy(&fixture("data/dsf_intheta.txt"), "intheta.txt");
        copy(&fixture("data/raw_pgii_crlf.txt"), "raw.txt");
        copy(&fixture("data/btdf_grazing.txt"), "grazing.txt");
        copy(&fixture("data/bad_text_number.txt"), "bad.txt");
        copy(&calfile("newTrans_brtd.cal"), "model.cal");
        copy(&calfile("phong.cal"), "phong.cal");
        copy(&calfile("lobes.cal"), "lobes.cal");
        let write = |name: &str, text: &str| std::fs::write(dir.join(name), text).unwrap();
        write(
            "scene.rad",
            "void transfunc new\n2 brtd model.cal\n0\n7 1 1 1 0.0287632 0.82 0.656 0.2\n\n\
             new polygon sample\n0\n0\n12 0 0 0 1 0 0 1 1 0 0 1 0\n",
        );
        write(
            "fit.txt",
            "# a fit file\nA1 1 fixed\nA2 1 fixed\nA3 1 fixed\nA4 0.0287632 fixed\n\
             A5 0.6 free 0 1\nA6 0.5 free\nA7 0.3 free 0.01 1\n",
        );
        let mut rows = String::new();
        for i in 0..40 {
            rows.push_str(&format!("{} {} {}\n", i, 2 * i, f64::from(i) * 0.25));
        }
        write("rows.txt", &rows);
        write("fmt.txt", "x=${x} y=$(y) $2\n");
        dir
    })
}

// ------------------------------------------------------------------------------------------
// Mutilation

/// What is done to one input file before a run.
#[derive(Debug, Clone)]
enum Cut {
    /// Cut at a byte.
    Truncate(Index),
    /// One byte changed (xor with a non-zero mask).
    Flip(Index, u8),
    /// A line written twice.
    Duplicate(Index),
    /// A line left out.
    Drop(Index),
    /// A NUL byte inserted.
    Nul(Index),
    /// Every `\n` made `\r\n`.
    Crlf,
    /// Nothing left.
    Empty,
}

fn cut() -> impl Strategy<Value = Cut> {
    prop_oneof![
        any::<Index>().prop_map(Cut::Truncate),
        (any::<Index>(), 1..=255u8).prop_map(|(i, m)| Cut::Flip(i, m)),
        any::<Index>().prop_map(Cut::Duplicate),
        any::<Index>().prop_map(Cut::Drop),
        any::<Index>().prop_map(Cut::Nul),
        Just(Cut::Crlf),
        Just(Cut::Empty),
    ]
}

/// The byte ranges of the lines of `b` (each with its `\n`).
fn lines(b: &[u8]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = 0;
    for (i, &c) in b.iter().enumerate() {
        if c == b'\n' {
            out.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < b.len() {
        out.push((start, b.len()));
    }
    out
}

fn apply(cut: &Cut, b: &[u8]) -> Vec<u8> {
    let at = |i: &Index| if b.is_empty() { 0 } else { i.index(b.len()) };
    let line = |i: &Index| {
        let l = lines(b);
        (!l.is_empty()).then(|| l[i.index(l.len())])
    };
    match cut {
        Cut::Truncate(i) => b[..at(i)].to_vec(),
        Cut::Flip(i, m) => {
            let mut v = b.to_vec();
            if !v.is_empty() {
                v[at(i)] ^= m;
            }
            v
        }
        Cut::Duplicate(i) => match line(i) {
            Some((s, e)) => [&b[..e], &b[s..e], &b[e..]].concat(),
            None => b.to_vec(),
        },
        Cut::Drop(i) => match line(i) {
            Some((s, e)) => [&b[..s], &b[e..]].concat(),
            None => b.to_vec(),
        },
        Cut::Nul(i) => {
            let k = at(i);
            [&b[..k], &[0u8][..], &b[k..]].concat()
        }
        Cut::Crlf => {
            let mut v = Vec::with_capacity(b.len() + b.len() / 16);
            for &c in b {
                if c == b'\n' {
                    v.push(b'\r');
                }
                v.push(c);
            }
            v
        }
        Cut::Empty => Vec::new(),
    }
}

// ------------------------------------------------------------------------------------------
// Arguments

/// One generated run: the arguments (paths relative to the run's folder, inputs under
/// `in/`), the inputs mutilated, and whether stdin has a small input (else it is closed).
#[derive(Debug, Clone)]
struct Case {
    args: Vec<String>,
    cuts: Vec<(String, Cut)>,
    stdin: bool,
}

fn pick(items: &'static [&'static str]) -> impl Strategy<Value = String> + Clone {
    select(items).prop_map(str::to_string)
}

/// Numbers that no option should take as they are, or should take with care.
const ODD_NUMBERS: &[&str] = &[
    "0",
    "-0",
    "-1",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-308",
    "4.9e-324",
    "1e999",
    "",
    "x",
    "1,",
    " 1",
    "18446744073709551616",
    "0x10",
];

/// A number: one of `valid` mostly, else one of [`ODD_NUMBERS`].
fn number(valid: &'static [&'static str]) -> BoxedStrategy<String> {
    prop_oneof![5 => pick(valid), 1 => pick(ODD_NUMBERS)].boxed()
}

/// A comma-separated list of up to `max` numbers.
fn numbers(valid: &'static [&'static str], max: usize) -> BoxedStrategy<String> {
    prop_oneof![
        2 => proptest::collection::vec(pick(valid), 1..=max),
        1 => proptest::collection::vec(number(valid), 0..=max),
    ]
    .prop_map(|v| v.join(","))
    .boxed()
}

/// `flag VALUE`, or `flag=VALUE` for a long option's value that starts with `-` (which
/// would be read as an option).
fn flag_value(flag: &str, v: String) -> Vec<String> {
    if flag.starts_with("--") && v.starts_with('-') {
        vec![format!("{flag}={v}")]
    } else {
        vec![flag.to_string(), v]
    }
}

/// `flag VALUE` half the time, else nothing.
fn opt(
    flag: &'static str,
    value: impl Strategy<Value = String> + 'static,
) -> BoxedStrategy<Vec<String>> {
    proptest::option::of(value)
        .prop_map(move |v| v.map(|v| flag_value(flag, v)).unwrap_or_default())
        .boxed()
}

/// `flag VALUE` almost always (an option a run needs), else nothing.
fn req(
    flag: &'static str,
    value: impl Strategy<Value = String> + 'static,
) -> BoxedStrategy<Vec<String>> {
    proptest::option::weighted(0.97, value)
        .prop_map(move |v| v.map(|v| flag_value(flag, v)).unwrap_or_default())
        .boxed()
}

/// One of `valid` five times in six, else one of `odd`.
fn mostly(valid: &'static [&'static str], odd: &'static [&'static str]) -> BoxedStrategy<String> {
    prop_oneof![5 => pick(valid), 1 => pick(odd)].boxed()
}

/// `flag` a third of the time.
fn switch(flag: &'static str) -> BoxedStrategy<Vec<String>> {
    proptest::bool::weighted(0.33)
        .prop_map(move |on| if on { vec![flag.to_string()] } else { vec![] })
        .boxed()
}

/// Some of `items`, in order.
fn some_of(items: &'static [&'static str], max: usize) -> BoxedStrategy<Vec<String>> {
    proptest::collection::vec(pick(items), 0..=max).boxed()
}

/// Tokens no subcommand expects.
const JUNK: &[&str] = &[
    "--bogus",
    "--bogus=1",
    "-",
    "--",
    "",
    "-z",
    "--help",
    "--version",
    "-o",
    "=",
    "in/missing.txt",
    "in",
    "é",
    "\u{7f}",
];

/// A case from the groups of arguments: flattened, then sometimes a junk token inserted
/// and sometimes the last token dropped (a missing value).
/// A case from the groups of arguments: flattened, then sometimes a junk token inserted
/// and sometimes the last token dropped (a missing value); up to three of `targets` (input
/// names) mutilated.
fn case(
    prefix: &'static [&'static str],
    targets: &'static [&'static str],
    groups: BoxedStrategy<Vec<Vec<String>>>,
) -> impl Strategy<Value = Case> {
    let junk = prop_oneof![
        12 => Just(None),
        1 => (any::<Index>(), pick(JUNK)).prop_map(Some),
        1 => (any::<Index>(), "[a-z=.-]{0,3}").prop_map(Some),
    ];
    let cuts = prop_oneof![
        1 => Just(vec![]),
        3 => proptest::collection::vec((pick(targets), cut()), 1..=3),
    ];
    (
        groups,
        junk,
        proptest::bool::weighted(0.08),
        cuts,
        any::<bool>(),
    )
        .prop_map(move |(groups, junk, drop_last, cuts, stdin)| {
            let mut args: Vec<String> = prefix.iter().map(|s| s.to_string()).collect();
            let start = args.len();
            args.extend(groups.into_iter().flatten());
            if let Some((i, j)) = junk {
                let at = start + i.index(args.len() - start + 1);
                args.insert(at, j);
            }
            if drop_last && args.len() > start {
                args.pop();
            }
            Case { args, cuts, stdin }
        })
}

/// Data files as the data commands take them: valid ones mostly.
const DATA: &[&str] = &[
    "in/a.dsf",
    "in/b.dsf",
    "in/intheta.txt",
    "in/raw.txt",
    "in/grazing.txt",
    "in/bad.txt",
];
/// Files no data command should take, and a valid one by another path.
const NOT_DATA: &[&str] = &[
    "in/model.cal",
    "in/missing.dsf",
    "in",
    "",
    "./in/../in/a.dsf",
];
/// The inputs the data commands read.
const DATA_TARGETS: &[&str] = &[
    "a.dsf",
    "b.dsf",
    "intheta.txt",
    "raw.txt",
    "grazing.txt",
    "bad.txt",
];

/// One to three data files, now and then one that is not.
fn data_files() -> BoxedStrategy<Vec<String>> {
    proptest::collection::vec(mostly(DATA, NOT_DATA), 1..=3).boxed()
}

/// Where outputs go: a folder of their own mostly, else the inputs' folder, an input, a
/// folder below a file, or nowhere sensible.
fn out_dir() -> BoxedStrategy<String> {
    mostly(
        &["out", "out/deep/er"],
        &[
            "in",
            "./in",
            "in/",
            "in/a.dsf",
            "in/model.cal",
            "in/a.dsf/x",
            "",
            ".",
        ],
    )
}

/// Grid steps: valid ones coarse enough for a debug build, and refused ones. (A legal step
/// between 0.05° and 0.5° makes millions of samples: work that takes longer than the limit
/// in a debug build without being a fault, so it is left out.)
const GRIDS: &[&str] = &[
    "1", "2", "5", "10", "15", "30", "45", "90", "91", "360", "0.001", "1e-300",
];

fn rcalc_case() -> impl Strategy<Value = Case> {
    const EXPRS: &[&str] = &[
        "$1=$1*2",
        "$1=$1;$2=sqrt($2);$3=$1/$3",
        "$1=phong($1,$2,0.0081859,0.8203548,0.6493011,45)",
        "$1=recno;$2=outno;$3=in(1)",
        "cond=$1-3;$1=$2",
        "$1=1/0",
        "$1=exp(1e308)^1e308",
        "f(x)=if(x,x*f(x-1),1);$1=f($1)",
        "$1=select($1,1,2)",
        "x:$1;$1=x",
        "$1=floor(-0)+acos(3)+log(-1)+atan2(0,0)",
    ];
    const BAD_EXPRS: &[&str] = &[
        "$1=in(1e9)",
        "$1=in(-1)",
        "$1=f(",
        "f(x)=f(x+1);$1=f(1)",
        "$1=select(1e9,1)",
        "$1=${x}",
        "$1=$0",
        "$99999=1",
        "$1e9=1",
        "",
        ";;;",
        "$1=",
        "{",
        "$1=`a",
    ];
    // (-i and -o name a format file.)
    const FORMATS: &[&str] = &["in/fmt.txt"];
    const BAD_FORMATS: &[&str] = &["", "in/missing.fmt", "in", "in/rows.txt", "in/lobes.cal"];
    let groups = (
        proptest::collection::vec(req("-e", mostly(EXPRS, BAD_EXPRS)), 1..=3),
        opt(
            "-f",
            mostly(
                &["in/lobes.cal", "in/phong.cal"],
                &["in/model.cal", "in/missing.cal", "in", ""],
            ),
        ),
        some_of(
            &[
                "-n",
                "-w",
                "-u",
                "-l",
                "-b",
                "-t,",
                "-tx",
                "-p",
                "-P",
                "-id",
                "-id3",
                "-if2",
                "-iD",
                // (Not -iF0 nor -id0: records of no bytes never reach the file's end, in the
                // real rcalc as in radcal: see the README's `radcal rcalc`.)
                "-iF1",
                "-if99999999999",
                "-od",
                "-of",
                "-oD",
                "-oF",
                "-ia",
                "-t",
                "--ieee",
                "--interp",
                "--jit-after=0",
                "--jit-after=1",
                "--jit-after=x",
                "--jit-after=-1",
            ],
            2,
        ),
        opt("-s", pick(&["x=3", "x", "=", "", "s=a b"])),
        proptest::option::weighted(0.2, mostly(FORMATS, BAD_FORMATS))
            .prop_map(|f| f.map(|f| vec!["-i".into(), f]).unwrap_or_default()),
        proptest::option::weighted(0.2, mostly(FORMATS, BAD_FORMATS))
            .prop_map(|f| f.map(|f| vec!["-o".into(), f]).unwrap_or_default()),
        opt("-in", number(&["1", "2", "10", "99999999999"])),
        opt("-on", number(&["1", "3", "10"])),
        proptest::collection::vec(
            mostly(
                &["in/rows.txt"],
                &["in/a.dsf", "in/raw.txt", "in/missing.txt", "in", "-"],
            ),
            0..=2,
        ),
    )
        .prop_map(|(es, f, flags, s, i, o, inn, on, files)| {
            // rcalc reads its options before its files: options first.
            let mut g: Vec<Vec<String>> = vec![f, flags, s, i, o, inn, on];
            g.extend(es);
            g.push(files);
            g
        })
        .boxed();
    case(
        &["rcalc"],
        &["rows.txt", "lobes.cal", "phong.cal", "fmt.txt"],
        groups,
    )
}

fn lint_case() -> impl Strategy<Value = Case> {
    let groups = (
        opt(
            "--host",
            mostly(
                &[
                    "rcalc", "rtrace", "pcomb", "icalc", "ev", "gensurf", "rcomb",
                ],
                &["bogus", ""],
            ),
        ),
        opt("--format", mostly(&["text", "json"], &["xml", ""])),
        switch("--syntax-only"),
        proptest::option::weighted(
            0.15,
            pick(&[
                "CAL000",
                "CAL010",
                "CAL013",
                "CAL100",
                "undefined-name",
                "CAL999",
                "cal001",
                "",
                "x",
            ]),
        )
        .prop_map(|x| x.map(|x| flag_value("--explain", x)).unwrap_or_default()),
        opt(
            "--material",
            mostly(
                &["in/scene.rad"],
                &["in/model.cal", "in/missing.rad", "in", ""],
            ),
        ),
        opt(
            "-f",
            mostly(
                &["in/lobes.cal", "in/phong.cal"],
                &["in/missing.cal", "in", ""],
            ),
        ),
        opt("-e", pick(&["xres:512", "A1=1", "f(", "", "$1=x"])),
        proptest::collection::vec(
            mostly(
                &["in/model.cal", "in/phong.cal", "in/lobes.cal"],
                &["in/scene.rad", "in/a.dsf", "in/missing.cal", "in", ""],
            ),
            0..=3,
        ),
    )
        .prop_map(|(h, f, s, x, m, l, e, files)| vec![h, f, s, x, m, l, e, files])
        .boxed();
    case(
        &["lint"],
        &["model.cal", "phong.cal", "lobes.cal", "scene.rad"],
        groups,
    )
}

fn data_info_case() -> impl Strategy<Value = Case> {
    let groups = (switch("--json"), data_files())
        .prop_map(|(j, files)| vec![j, files])
        .boxed();
    case(&["data", "info"], DATA_TARGETS, groups)
}

fn data_convert_case() -> impl Strategy<Value = Case> {
    let groups = (
        req(
            "--to",
            mostly(&["dsf", "btdf", "table"], &["DSF", "bogus", ""]),
        ),
        prop_oneof![
            2 => Just(vec![]),
            1 => req("--beam", mostly(&["in/raw.txt"], &["in/a.dsf", "in/missing.txt", "in", ""])),
            1 => req("--beam-flux", number(&["1", "2.5", "1000"])),
        ],
        opt(
            "--hemisphere",
            mostly(&["transmission", "reflection", "both"], &["bogus", ""]),
        ),
        opt("--grid", number(GRIDS)),
        switch("--isotropic"),
        req("-o", out_dir()),
        data_files(),
    )
        .prop_map(|(t, b, h, g, i, o, files)| vec![t, b, h, g, i, o, files])
        .boxed();
    case(&["data", "convert"], DATA_TARGETS, groups)
}

/// Real arguments for the shipped models: valid lists mostly.
fn params() -> BoxedStrategy<String> {
    prop_oneof![
        3 => pick(&["1,1,1,0.0287632,0.82,0.656,0.2", "1,1,1,0.03,0.6,0.5,0.3", "1,1,1,0.05,0.1,0.8,0.5"]),
        1 => numbers(&["1", "0.03", "0.8", "0.5", "0.2", "45"], 9),
    ]
    .boxed()
}

fn synth_case() -> impl Strategy<Value = Case> {
    let groups = (
        req(
            "--model",
            mostly(
                &["in/model.cal", "in/phong.cal", "trans", "trans-4.0"],
                &["in/missing.cal", "in/a.dsf", "in", ""],
            ),
        ),
        req("--params", params()),
        opt("--function", mostly(&["brtd"], &["phong", "bogus", ""])),
        req(
            "--thetas",
            numbers(&["0", "30", "60", "89", "90", "91", "-30"], 4),
        ),
        req("--grid", number(GRIDS)),
        opt("--noise", number(&["0", "0.03", "1", "10"])),
        opt(
            "--seed",
            mostly(
                &["1", "0", "7"],
                &[
                    "-1",
                    "18446744073709551615",
                    "18446744073709551616",
                    "x",
                    "",
                ],
            ),
        ),
        opt("--omega", number(&["1e-5", "0.01", "6.283", "7"])),
        switch("--reflection"),
        req("-o", out_dir()),
    )
        .prop_map(|(m, p, f, t, g, n, s, w, r, o)| vec![m, p, f, t, g, n, s, w, r, o])
        .boxed();
    case(&["synth"], &["model.cal", "phong.cal"], groups)
}

fn eval_case() -> impl Strategy<Value = Case> {
    let groups = (
        req(
            "--model",
            mostly(
                &["in/scene.rad", "in/phong.cal", "plastic", "trans", "metal"],
                &["in/missing.rad", "in/a.dsf", "in", ""],
            ),
        ),
        opt("--name", mostly(&["new"], &["sample", "bogus", ""])),
        opt("--params", params()),
        opt("--function", mostly(&["brtd"], &["bogus", ""])),
        // At most four incidences of both hemispheres at 1°: as many samples as synth's
        // largest case.
        req(
            "--thetas",
            numbers(&["0", "30", "60", "89", "90", "-30"], 2),
        ),
        opt(
            "--phis",
            numbers(&["0", "90", "-90", "360", "361", "nan"], 2),
        ),
        opt("--grid", number(GRIDS)),
        opt(
            "--hemisphere",
            mostly(&["reflection", "transmission", "both"], &["bogus", ""]),
        ),
        opt("--format", mostly(&["table", "dsf"], &["csv", ""])),
        opt("--omega", number(&["1e-5", "0.01", "6.283", "7"])),
        req("-o", out_dir()),
    )
        .prop_map(|(m, n, p, f, t, ph, g, h, fo, w, o)| vec![m, n, p, f, t, ph, g, h, fo, w, o])
        .boxed();
    case(&["eval"], &["phong.cal", "model.cal", "scene.rad"], groups)
}

fn fit_case() -> impl Strategy<Value = Case> {
    let groups = (
        req(
            "--model",
            mostly(
                &["trans", "trans-4.0", "in/model.cal", "in/phong.cal"],
                &["in/lobes.cal", "in/a.dsf", "bogus", ""],
            ),
        ),
        req(
            "--data",
            mostly(
                &["in/a.dsf", "in/b.dsf", "in/intheta.txt"],
                &["in/raw.txt", "in/grazing.txt", "in/bad.txt", "in", ""],
            ),
        ),
        some_of(
            &["in/a.dsf", "in/b.dsf", "in/intheta.txt", "in/missing.dsf"],
            2,
        ),
        opt("--params", params()),
        opt(
            "--free",
            mostly(
                &["A5,A6,A7", "A4,A5", "A7"],
                &["A0", "A99", "A5,A5", "", "x"],
            ),
        ),
        proptest::option::weighted(
            0.2,
            pick(&[
                "A1=1",
                "A4=NaN",
                "A2=",
                "=1",
                "A7=1e308",
                "A5=0.6,A5=0.7",
                "A5",
            ]),
        )
        .prop_map(|x| x.map(|x| flag_value("--fix", x)).unwrap_or_default()),
        proptest::option::weighted(
            0.2,
            pick(&[
                "A7=0.01:1",
                "A7=1:0",
                "A5=NaN:1",
                "A6=-1e308:1e308",
                "A6=-1:2",
                "A7=:",
                "A5=0:0",
                "A1=0:1",
            ]),
        )
        .prop_map(|x| x.map(|x| flag_value("--bounds", x)).unwrap_or_default()),
        opt(
            "--objective",
            mostly(&["seed", "ngan", "relative"], &["bogus", ""]),
        ),
        // (1000 starts are legal and take longer than the limit in a debug build.)
        proptest::option::weighted(
            0.3,
            mostly(
                &["1", "2", "3"],
                &["0", "1001", "-1", "99999999999999999999", "x", ""],
            ),
        )
        .prop_map(|x| x.map(|x| flag_value("--starts", x)).unwrap_or_default()),
        proptest::option::weighted(0.2, number(&["1e-5", "0.01", "6.283", "7"]))
            .prop_map(|x| x.map(|x| flag_value("--omega", x)).unwrap_or_default()),
        proptest::option::weighted(
            0.2,
            mostly(&["in/fit.txt"], &["in/missing.txt", "in", "in/a.dsf"]),
        )
        .prop_map(|x| x.map(|x| flag_value("--fit-file", x)).unwrap_or_default()),
        req("--out", out_dir()),
    )
        .prop_map(|(m, d, more, p, fr, fx, b, ob, st, om, ff, o)| {
            let mut data = d;
            if !data.is_empty() {
                data.extend(more);
            }
            vec![m, data, p, fr, fx, b, ob, st, om, ff, o]
        })
        .boxed();
    case(
        &["fit"],
        &[
            "a.dsf",
            "b.dsf",
            "intheta.txt",
            "model.cal",
            "phong.cal",
            "fit.txt",
        ],
        groups,
    )
}

// ------------------------------------------------------------------------------------------
// Running a case

/// The words of a command line as a shell would take them back.
fn shell_line(args: &[String]) -> String {
    let mut line = String::from("radcal");
    for a in args {
        line.push(' ');
        if !a.is_empty()
            && a.bytes()
                .all(|c| c.is_ascii_alphanumeric() || b"-_./=,:$".contains(&c))
        {
            line.push_str(a);
        } else {
            line.push('\'');
            line.push_str(&a.replace('\'', "'\\''"));
            line.push('\'');
        }
    }
    line
}

/// The command that runs `radcal` under the limits: through `prlimit` where there is one,
/// else through `sh -c 'ulimit ...'`.
fn limited() -> Command {
    static PRLIMIT: OnceLock<bool> = OnceLock::new();
    let prlimit = *PRLIMIT.get_or_init(|| {
        Command::new("prlimit")
            .arg("--version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    });
    if prlimit {
        let mut c = Command::new("prlimit");
        c.arg(format!("--as={MEMORY}"))
            .arg(format!("--fsize={FILE_SIZE}"))
            .arg("--core=0")
            .arg("--")
            .arg(RADCAL);
        c
    } else {
        let mut c = Command::new("sh");
        c.arg("-c")
            .arg(format!(
                "ulimit -v {} -f {} -c 0 && exec \"$0\" \"$@\"",
                MEMORY >> 10,
                FILE_SIZE >> 9
            ))
            .arg(RADCAL);
        c
    }
}

/// Runs `case` in a folder of its own and checks what the module's head promises.
fn check(name: &str, case: &Case) -> Result<(), TestCaseError> {
    static RUNS: AtomicUsize = AtomicUsize::new(0);
    let n = RUNS.fetch_add(1, Ordering::Relaxed);
    let dir = fresh_dir(&format!("cli_props/{name}-{n}"));
    let inputs = dir.join("in");
    std::fs::create_dir_all(&inputs).unwrap();
    let mut before = Vec::new();
    for file in INPUTS {
        let mut bytes = std::fs::read(base().join(file)).unwrap();
        for (target, cut) in &case.cuts {
            if target == file {
                bytes = apply(cut, &bytes);
            }
        }
        std::fs::write(inputs.join(file), &bytes).unwrap();
        before.push((*file, bytes));
    }
    let stdin = if case.stdin {
        std::fs::write(dir.join("stdin.txt"), "1 2 3\n4 5 6\n").unwrap();
        Stdio::from(std::fs::File::open(dir.join("stdin.txt")).unwrap())
    } else {
        Stdio::null()
    };
    let line = shell_line(&case.args);
    let what = format!(
        "{line}\n  (in {}, inputs cut: {:?})",
        dir.display(),
        case.cuts
    );
    let mut child = limited()
        .args(&case.args)
        .current_dir(&dir)
        .env_remove("RAYPATH")
        .env("RUST_BACKTRACE", "0")
        .stdin(stdin)
        .stdout(std::fs::File::create(dir.join("stdout.txt")).unwrap())
        .stderr(std::fs::File::create(dir.join("stderr.txt")).unwrap())
        .spawn()
        .expect("radcal runs");
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("the child can be waited for") {
            break status;
        }
        if started.elapsed() > WALL {
            let _ = child.kill();
            let _ = child.wait();
            return Err(TestCaseError::fail(format!("ran past {WALL:?}: {what}")));
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let err = String::from_utf8_lossy(&std::fs::read(dir.join("stderr.txt")).unwrap()).into_owned();
    let tail: String = err
        .chars()
        .rev()
        .take(1500)
        .collect::<Vec<_>>()
        .into_iter()
        .rev()
        .collect();
    if let Some(sig) = status.signal() {
        return Err(TestCaseError::fail(format!(
            "killed by signal {sig}: {what}\n{tail}"
        )));
    }
    if err.contains("panicked at") {
        return Err(TestCaseError::fail(format!("a panic: {what}\n{tail}")));
    }
    let code = status.code().unwrap_or(-1);
    if let Ok(log) = std::env::var("CLI_PROPS_LOG") {
        // (For a look at what the generator makes: each run's status and command line.)
        use std::io::Write as _;
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
            .unwrap();
        let _ = writeln!(
            f,
            "{name}\t{code}\t{:.2}\t{line}",
            started.elapsed().as_secs_f64()
        );
    }
    let allowed: &[i32] = if name == "rcalc" { &[0, 1] } else { &[0, 1, 2] };
    if !allowed.contains(&code) {
        return Err(TestCaseError::fail(format!(
            "exit status {code}: {what}\n{tail}"
        )));
    }
    for (file, bytes) in &before {
        let after = std::fs::read(inputs.join(file));
        if after.as_ref().ok() != Some(bytes) {
            return Err(TestCaseError::fail(format!(
                "input {file} changed ({}): {what}\n{tail}",
                match &after {
                    Ok(a) => format!("{} bytes, were {}", a.len(), bytes.len()),
                    Err(e) => e.to_string(),
                }
            )));
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn rcalc_under_generated_arguments(case in rcalc_case()) {
        check("rcalc", &case)?;
    }

    #[test]
    fn lint_under_generated_arguments(case in lint_case()) {
        check("lint", &case)?;
    }

    #[test]
    fn data_info_under_generated_arguments(case in data_info_case()) {
        check("data-info", &case)?;
    }

    #[test]
    fn data_convert_under_generated_arguments(case in data_convert_case()) {
        check("data-convert", &case)?;
    }

    #[test]
    fn synth_under_generated_arguments(case in synth_case()) {
        check("synth", &case)?;
    }

    #[test]
    fn eval_under_generated_arguments(case in eval_case()) {
        check("eval", &case)?;
    }

    #[test]
    fn fit_under_generated_arguments(case in fit_case()) {
        check("fit", &case)?;
    }
}

// ------------------------------------------------------------------------------------------
// What the generator found, kept out of it until decided or fixed

/// Found by the generator (`CLI_PROPS_SEED=11`, and 23): with `--bounds A6=-1e308:1e308`
/// the fit itself ended, then the plot ran on for ever: plotters' logarithmic axis
/// (`LogCoord::key_points`) over a BTDF range that was not finite. The plot's range is now
/// finite and at most 30 decades (`src/fit/plot/mod.rs`).
#[test]
fn a_fit_with_bounds_of_infinite_width_ends() {
    let case = Case {
        args: [
            "fit",
            "--model",
            "trans",
            "--data",
            "in/intheta.txt",
            "--bounds",
            "A6=-1e308:1e308",
            "--out",
            "out",
        ]
        .map(String::from)
        .to_vec(),
        cuts: vec![],
        stdin: false,
    };
    check("fit", &case).unwrap();
}
