//! `radcal rcalc`: Radiance's record calculator (src/cal/rcalc.c), option for option.
//!
//! Options are processed left to right, as rcalc does: each `-e`/`-f` is compiled when it is
//! met, with the folding state of that moment (`-n` turns folding off from there on).

mod batch;
mod format;
mod input;
mod output;

use output::put_value;

use crate::calc::env::Env;
use crate::calc::library::{Imp, LibFn, c_int};
use crate::calc::{Calc, ErrorMode, Fatal};
use crate::host::Host;
use crate::jit::BatchError;
use crate::syntax::ast::DefKind;
use crate::syntax::diag;
use crate::util::cfmt;
use crate::util::crew::Crew;
use format::{InField, Lookahead, OutField, StrVars};
use input::{Input, RecordEnv};
use std::io::{BufRead, Write};
use std::sync::{Arc, Mutex};

/// Longest text record (rcalc.c `INBSIZ`).
pub const INBSIZ: usize = 16384;

const USAGE: &str = " [-b][-l][-n][-p|-P][-w][-u][-tS][-s svar=sval][-e expr][-f source][-i infmt][-o outfmt] [file]";

/// Where diagnostics go: shared by the calculator's warnings and the tool's own messages.
pub type Stderr = Arc<Mutex<dyn Write + Send>>;

/// How the records are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Engine {
    /// Native code from the JIT (what it cannot compile runs in the interpreter).
    #[default]
    Jit,
    /// The interpreter only (the reference).
    Interp,
}

/// Settings that are not rcalc options.
#[derive(Debug, Clone, Default)]
pub struct Settings {
    /// The error mode: Radiance's source or the wheel's `-ffast-math` binaries.
    pub mode: ErrorMode,
    /// What evaluates the records: native code, or the interpreter alone.
    pub engine: Engine,
    /// `RAYPATH`, for `-f` (colon-separated; `None` means rcalc's default).
    pub raypath: Option<String>,
    /// Program name used in messages (`rcalc`).
    pub argv0: String,
    /// Stack an evaluation may use (0: the library default); the CLI runs rcalc on a thread
    /// with a large stack and sets this to match.
    pub stack_budget: usize,
    /// With the JIT, how many records the interpreter computes before the program is
    /// compiled (0: compiled before the first record). A few records take less time to
    /// interpret than the program takes to compile; `radcal rcalc` waits [`JIT_AFTER`].
    pub jit_after: usize,
    /// The descriptor under the `stdin` stream (the CLI's 0), if reading it may wait: records
    /// that came are then computed and written before more is waited for (`None`: a stream
    /// that never waits, such as bytes in memory).
    pub stdin_fd: Option<i32>,
}

/// The records `radcal rcalc` interprets before it compiles the program: about as long as
/// compiling a model takes (some 1-2 ms), so that a run of a few records is not slowed by
/// the compilation and a long run loses at most that much.
pub const JIT_AFTER: usize = 1024;

/// What the tool ran into.
#[derive(Debug)]
pub(crate) enum Stop {
    /// A message already in Radiance's words; exit status 1.
    Fatal(String),
    Io(std::io::Error),
}

impl From<std::io::Error> for Stop {
    fn from(e: std::io::Error) -> Stop {
        Stop::Io(e)
    }
}

/// The state of one rcalc run (the globals of rcalc.c).
pub(crate) struct Rcalc {
    pub calc: Calc,
    pub env: RecordEnv,
    pub igneol: bool,
    /// 0: off, 1: `-p`, -1: `-P`.
    pub passive: i32,
    pub otype: u8,
    pub incnt: i64,
    pub outcnt: i64,
    pub unbuff: bool,
    pub inpfmt: Option<Vec<InField>>,
    pub outfmt: Option<Vec<OutField>>,
    pub svars: StrVars,
    pub ipb: Lookahead,
    /// The outputs in native code, once compiled.
    pub compiled: Option<crate::jit::Compiled>,
    /// The outputs compiled as a batch over blocks of records, where nothing needs them one
    /// at a time (see [`Rcalc::batchable`]).
    pub batch: Option<crate::jit::Compiled>,
    /// With the JIT, the records left to interpret before the program is compiled (`None`:
    /// no compilation is due).
    pub jit_due: Option<usize>,
}

/// Runs rcalc with `args` (without the program name); returns the exit status.
pub fn run(
    args: &[String],
    settings: &Settings,
    stdin: &mut dyn BufRead,
    stdout: &mut dyn Write,
    stderr: &Stderr,
) -> i32 {
    let mut r = Rcalc::new(settings, stderr);
    let result = r.main(args, settings, stdin, stdout);
    let _ = stdout.flush();
    match result {
        Ok(()) => 0,
        Err(Stop::Fatal(msg)) => {
            let mut e = stderr
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            let _ = e.write_all(msg.as_bytes());
            if !msg.ends_with('\n') {
                let _ = e.write_all(b"\n");
            }
            1
        }
        Err(Stop::Io(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => 0,
        Err(Stop::Io(e)) => {
            let mut w = stderr
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            let _ = writeln!(w, "{}: {e}", settings.argv0);
            1
        }
    }
}

fn l_in(calc: &mut Calc, env: &mut dyn Env) -> Result<f64, Fatal> {
    let n = c_int(calc.argument(1, env)? + 0.5);
    if n != 0 {
        return env.channel(n);
    }
    let Some(rec) = env.as_any().downcast_mut::<RecordEnv>() else {
        return Ok(0.0);
    };
    Ok(rec.field_count())
}

impl Rcalc {
    fn new(settings: &Settings, stderr: &Stderr) -> Rcalc {
        let mut calc = Calc::new(Host::Rcalc);
        calc.mode = settings.mode;
        if settings.stack_budget > 0 {
            calc.stack_budget = settings.stack_budget;
        }
        let sink = Arc::clone(stderr);
        calc.on_warning(move |m| {
            let mut e = sink
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            let _ = writeln!(e, "{m}");
        });
        calc.varset("PI", DefKind::Const, std::f64::consts::PI);
        calc.set_library(LibFn {
            name: "in".into(),
            nargs: 1,
            constant: false,
            imp: Imp::Host(l_in),
        });
        Rcalc {
            calc,
            env: RecordEnv::default(),
            igneol: false,
            passive: 0,
            otype: b'a',
            incnt: 0,
            outcnt: 0,
            unbuff: false,
            inpfmt: None,
            outfmt: None,
            svars: StrVars::default(),
            ipb: Lookahead::default(),
            compiled: None,
            batch: None,
            jit_due: None,
        }
    }

    fn usage(argv0: &str) -> Stop {
        Stop::Fatal(format!("Usage: {argv0}{USAGE}"))
    }

    /// rcalc.c `main`: the options, left to right, then the inputs.
    fn main(
        &mut self,
        args: &[String],
        s: &Settings,
        stdin: &mut dyn BufRead,
        out: &mut dyn Write,
    ) -> Result<(), Stop> {
        let argv0 = s.argv0.as_str();
        let mut a = Args { args, i: 0, argv0 };
        while a.i < args.len() && args[a.i].starts_with('-') {
            self.option(&mut a, s)?;
            a.i += 1;
        }
        let files = &args[a.i..];
        if self.env.noinput {
            if !files.is_empty() {
                return Err(Stop::Fatal(format!(
                    "{argv0}: file argument(s) incompatible with -n"
                )));
            }
            self.calc.advance();
            return self.putout(out);
        }
        if self.passive != 0 && (self.inpfmt.is_none() || self.outfmt.is_none()) {
            return Err(Stop::Fatal(format!(
                "{argv0}: options -p and -P require -i and -o formats"
            )));
        }
        if self.env.blnkeq {
            self.nbsynch();
        }
        self.calc.optimize();
        if s.engine == Engine::Jit && self.outfmt.is_none() {
            self.jit_due = Some(s.jit_after);
            if s.jit_after == 0 {
                self.compile_native();
            }
        }
        self.inputs(files, s, stdin, out)
    }

    /// One option, the argument at hand (with the arguments it takes after it).
    fn option(&mut self, args: &mut Args<'_>, s: &Settings) -> Result<(), Stop> {
        let a = args.here().as_bytes();
        match a.get(1).copied().unwrap_or(0) {
            b'b' => self.env.blnkeq = !self.env.blnkeq,
            b'l' => self.igneol = !self.igneol,
            b'p' => self.passive = 1,
            b'P' => self.passive = -1,
            b't' => self.env.sepchar = a.get(2).copied().unwrap_or(0),
            b's' => self.svars.preset(&args.next()?),
            b'f' => self.load_file(&args.next()?, s)?,
            b'e' => {
                let text = args.next()?;
                self.compile(None, &text)?;
            }
            b'n' => {
                self.env.noinput = true;
                self.calc.features.rconst = false;
            }
            b'i' => self.input_option(args)?,
            b'o' => self.output_option(args)?,
            b'w' => self.calc.nowarn = !self.calc.nowarn,
            b'u' => self.unbuff = !self.unbuff,
            _ => return Err(Self::usage(args.argv0)),
        }
        Ok(())
    }

    /// `-f NAME`: the file, found through `RAYPATH`, compiled.
    fn load_file(&mut self, name: &str, s: &Settings) -> Result<(), Stop> {
        let Some(path) = crate::host::raypath::find_file(name, s.raypath.as_deref()) else {
            return Err(Stop::Fatal(format!(
                "{}: cannot find file '{name}'",
                s.argv0
            )));
        };
        // A directory opens, and reads as nothing (rcalc's fopen and getc on Linux).
        let text = if path.is_dir() {
            Vec::new()
        } else {
            std::fs::read(&path)
                .map_err(|_| Stop::Fatal(format!("{}: cannot open", path.display())))?
        };
        let text = String::from_utf8_lossy(&text).into_owned();
        let shown = path.display().to_string();
        self.compile(Some(&shown), &text)
    }

    /// `-i FORMAT`, `-in N`, `-ia`, `-id[N]` (`-iD`, `-if`, `-iF`): the input's format, the
    /// count of records to read, or their type (with the number of binary columns).
    fn input_option(&mut self, args: &mut Args<'_>) -> Result<(), Stop> {
        let argv0 = args.argv0;
        let a = args.here().as_bytes();
        match a.get(2).copied().unwrap_or(0) {
            0 => {
                self.env.itype = b'a';
                self.env.nbicols = 0;
                let spec = args.next()?;
                self.read_format(&spec, false)?;
            }
            b'n' => self.incnt = atol(&args.next()?),
            b'a' => {
                self.env.itype = b'a';
                self.env.nbicols = 0;
            }
            t @ (b'd' | b'D' | b'f' | b'F') => {
                self.env.itype = t;
                self.env.nbicols = if a.get(3).is_some_and(u8::is_ascii_digit) {
                    usize::try_from(atol(&args.here()[3..])).unwrap_or(0)
                } else {
                    1
                };
                let size = if matches!(t, b'd' | b'D') { 8 } else { 4 };
                if self.env.nbicols.saturating_mul(size) > INBSIZ {
                    return Err(Stop::Fatal(format!("{argv0}: too many input columns")));
                }
            }
            _ => return Err(Self::usage(argv0)),
        }
        Ok(())
    }

    /// `-o FORMAT`, `-on N`, `-oa`, `-od` (`-oD`, `-of`, `-oF`): the output's format, the
    /// count of records to write, or their type.
    fn output_option(&mut self, args: &mut Args<'_>) -> Result<(), Stop> {
        match args.here().as_bytes().get(2).copied().unwrap_or(0) {
            0 => {
                self.otype = b'a';
                let spec = args.next()?;
                self.read_format(&spec, true)?;
            }
            b'n' => self.outcnt = atol(&args.next()?),
            b'a' => self.otype = b'a',
            t @ (b'd' | b'D' | b'f' | b'F') => self.otype = t,
            _ => return Err(Self::usage(args.argv0)),
        }
        Ok(())
    }

    /// The inputs, each through [`Rcalc::execute`]: the standard input if no file is named,
    /// else each file named.
    fn inputs(
        &mut self,
        files: &[String],
        s: &Settings,
        stdin: &mut dyn BufRead,
        out: &mut dyn Write,
    ) -> Result<(), Stop> {
        if files.is_empty() {
            let input = match s.stdin_fd {
                Some(fd) => Input::waiting_on(stdin, fd),
                None => Input::new(stdin),
            };
            return self.execute(input, out);
        }
        for name in files {
            if std::path::Path::new(name).is_dir() {
                // A directory opens, and reads as no record (as rcalc's fopen and getc have it).
                continue;
            }
            let f = std::fs::File::open(name)
                .map_err(|_| Stop::Fatal(format!("{name}: cannot open")))?;
            #[cfg(unix)]
            let fd = std::os::unix::io::AsRawFd::as_raw_fd(&f);
            let mut r = std::io::BufReader::with_capacity(1 << 16, f);
            // (A named pipe may make its reader wait too.)
            #[cfg(unix)]
            let input = Input::waiting_on(&mut r, fd);
            #[cfg(not(unix))]
            let input = Input::new(&mut r);
            self.execute(input, out)?;
        }
        Ok(())
    }

    /// Compiles one `-e` string or `-f` file.
    fn compile(&mut self, name: Option<&str>, text: &str) -> Result<(), Stop> {
        let r = self.calc.load(name, text, &mut self.env);
        r.map_err(|f| self.fatal(f))
    }

    /// A fatal error in Radiance's words (syntax errors with their line and caret).
    pub(crate) fn fatal(&self, f: Fatal) -> Stop {
        match f.at {
            Some((src, offset)) => match self.calc.source(src) {
                Some(s) => {
                    let name = (!s.name.is_empty()).then_some(s.name.as_str());
                    Stop::Fatal(diag::radiance_syntax(name, &s.text, offset, &f.message))
                }
                None => Stop::Fatal(f.message.clone()),
            },
            None => Stop::Fatal(f.message.clone()),
        }
    }

    /// rcalc.c `execute`: processes one input.
    fn execute(&mut self, mut inp: Input<'_>, out: &mut dyn Write) -> Result<(), Stop> {
        if self.batch.is_some() {
            return self.execute_batch(&mut inp, out, (0, 0));
        }
        let conditional = self.calc.vardefined("cond");
        let set_recno = self.calc.referenced("recno");
        let set_outno = self.calc.referenced("outno");
        if conditional == Some(DefKind::Const) {
            return Err(Stop::Fatal("cond: defined as constant".into()));
        }
        if self.inpfmt.is_some() {
            self.init_input(&mut inp);
        }
        let (mut nrecs, mut nout) = (0i64, 0i64);
        loop {
            if inp.would_wait() {
                // What was read is computed and written before the input is waited for.
                out.flush()?;
            }
            let got = if self.inpfmt.is_some() {
                self.getrec(&mut inp, out)?
            } else {
                match self.env.read_record(&mut inp) {
                    Err(Stop::Io(e)) if input::paused(&e) => {
                        // The same, before the rest of a record is waited for.
                        out.flush()?;
                        continue;
                    }
                    got => got?,
                }
            };
            if !got {
                break;
            }
            nrecs += 1;
            #[allow(clippy::cast_precision_loss)]
            {
                if set_recno {
                    self.calc.varset("recno", DefKind::Var, nrecs as f64);
                }
                if set_outno {
                    self.calc.varset("outno", DefKind::Var, (nout + 1) as f64);
                }
            }
            self.env.new_record();
            self.calc.advance();
            let take = match conditional {
                None => true,
                Some(_) => {
                    let v = self.calc.var_value("cond", &mut self.env);
                    v.map_err(|f| self.fatal(f))? > 0.0
                }
            };
            if take {
                if self.inpfmt.is_some() {
                    self.advinp(false, out)?;
                }
                self.putout(out)?;
                nout += 1;
            } else if self.inpfmt.is_some() {
                self.advinp(true, out)?;
            }
            if (self.incnt != 0 && nrecs >= self.incnt) || (self.outcnt != 0 && nout >= self.outcnt)
            {
                break;
            }
            if let Some(left) = self.jit_due {
                if left > 1 {
                    self.jit_due = Some(left - 1);
                } else {
                    // The rest of this input, and the inputs after it, in native code.
                    self.compile_native();
                    if self.batch.is_some() {
                        return self.execute_batch(&mut inp, out, (nrecs, nout));
                    }
                }
            }
        }
        Ok(())
    }

    /// rcalc.c `putout`: one output record.
    fn putout(&mut self, out: &mut dyn Write) -> Result<(), Stop> {
        let mut colpos = 0i32;
        if self.outfmt.is_some() {
            self.putrec(out)?;
        } else {
            let sep = self.env.sepchar;
            let otype = self.otype;
            let mut err: Option<std::io::Error> = None;
            let mut emit = |n: i32, v: f64| {
                if err.is_some() {
                    return;
                }
                if let Err(e) = put_value(out, &mut colpos, (otype, sep), n, v) {
                    err = Some(e);
                }
            };
            let r = match &self.compiled {
                Some(c) => c.chanout(&mut self.calc, &mut self.env, &mut emit),
                None => self.calc.chanout(&mut self.env, &mut emit),
            };
            if let Some(e) = err {
                return Err(Stop::Io(e));
            }
            r.map_err(|f| self.fatal(f))?;
        }
        if colpos != 0 && self.otype == b'a' {
            out.write_all(b"\n")?;
        }
        if self.unbuff {
            out.flush()?;
        }
        Ok(())
    }
}

/// The command line as [`Rcalc::main`] reads it: the arguments, the index of the one at
/// hand, and the program's name for messages.
struct Args<'a> {
    args: &'a [String],
    i: usize,
    argv0: &'a str,
}

impl<'a> Args<'a> {
    /// The argument at hand.
    fn here(&self) -> &'a str {
        &self.args[self.i]
    }

    /// The argument after the one at hand, which the option at hand takes.
    fn next(&mut self) -> Result<String, Stop> {
        self.i += 1;
        self.args.get(self.i).cloned().ok_or_else(|| {
            Stop::Fatal(format!(
                "{}: option {} needs an argument",
                self.argv0,
                self.args[self.i - 1]
            ))
        })
    }
}

/// C `atol`: optional blanks and sign, then digits.
fn atol(s: &str) -> i64 {
    let t = s.trim_start();
    let (neg, t) = match t.as_bytes().first() {
        Some(b'-') => (true, &t[1..]),
        Some(b'+') => (false, &t[1..]),
        _ => (false, t),
    };
    let mut n: i64 = 0;
    for d in t.bytes().take_while(u8::is_ascii_digit) {
        n = n.wrapping_mul(10).wrapping_add(i64::from(d - b'0'));
    }
    if neg { -n } else { n }
}
