//! `radcal rcalc`: Radiance's record calculator (src/cal/rcalc.c), option for option.
//!
//! Options are processed left to right, as rcalc does: each `-e`/`-f` is compiled when it is
//! met, with the folding state of that moment (`-n` turns folding off from there on).

mod format;
mod input;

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
    pub mode: ErrorMode,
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

    /// rcalc.c `main`.
    fn main(
        &mut self,
        args: &[String],
        s: &Settings,
        stdin: &mut dyn BufRead,
        out: &mut dyn Write,
    ) -> Result<(), Stop> {
        let argv0 = s.argv0.as_str();
        let mut i = 0;
        let next = |i: &mut usize| -> Result<String, Stop> {
            *i += 1;
            args.get(*i).cloned().ok_or_else(|| {
                Stop::Fatal(format!(
                    "{argv0}: option {} needs an argument",
                    args[*i - 1]
                ))
            })
        };
        while i < args.len() && args[i].starts_with('-') {
            let a = args[i].as_bytes();
            match a.get(1).copied().unwrap_or(0) {
                b'b' => self.env.blnkeq = !self.env.blnkeq,
                b'l' => self.igneol = !self.igneol,
                b'p' => self.passive = 1,
                b'P' => self.passive = -1,
                b't' => self.env.sepchar = a.get(2).copied().unwrap_or(0),
                b's' => self.svars.preset(&next(&mut i)?),
                b'f' => {
                    let name = next(&mut i)?;
                    let Some(path) = crate::host::raypath::find_file(&name, s.raypath.as_deref())
                    else {
                        return Err(Stop::Fatal(format!("{argv0}: cannot find file '{name}'")));
                    };
                    let text = std::fs::read(&path)
                        .map_err(|_| Stop::Fatal(format!("{}: cannot open", path.display())))?;
                    let text = String::from_utf8_lossy(&text).into_owned();
                    let shown = path.display().to_string();
                    self.compile(Some(&shown), &text)?;
                }
                b'e' => {
                    let text = next(&mut i)?;
                    self.compile(None, &text)?;
                }
                b'n' => {
                    self.env.noinput = true;
                    self.calc.features.rconst = false;
                }
                b'i' => match a.get(2).copied().unwrap_or(0) {
                    0 => {
                        self.env.itype = b'a';
                        self.env.nbicols = 0;
                        let spec = next(&mut i)?;
                        self.read_format(&spec, false)?;
                    }
                    b'n' => self.incnt = atol(&next(&mut i)?),
                    b'a' => {
                        self.env.itype = b'a';
                        self.env.nbicols = 0;
                    }
                    t @ (b'd' | b'D' | b'f' | b'F') => {
                        self.env.itype = t;
                        self.env.nbicols = if a.get(3).is_some_and(u8::is_ascii_digit) {
                            usize::try_from(atol(&args[i][3..])).unwrap_or(0)
                        } else {
                            1
                        };
                        let size = if matches!(t, b'd' | b'D') { 8 } else { 4 };
                        if self.env.nbicols.saturating_mul(size) > INBSIZ {
                            return Err(Stop::Fatal(format!("{argv0}: too many input columns")));
                        }
                    }
                    _ => return Err(Self::usage(argv0)),
                },
                b'o' => match a.get(2).copied().unwrap_or(0) {
                    0 => {
                        self.otype = b'a';
                        let spec = next(&mut i)?;
                        self.read_format(&spec, true)?;
                    }
                    b'n' => self.outcnt = atol(&next(&mut i)?),
                    b'a' => self.otype = b'a',
                    t @ (b'd' | b'D' | b'f' | b'F') => self.otype = t,
                    _ => return Err(Self::usage(argv0)),
                },
                b'w' => self.calc.nowarn = !self.calc.nowarn,
                b'u' => self.unbuff = !self.unbuff,
                _ => return Err(Self::usage(argv0)),
            }
            i += 1;
        }
        if self.env.noinput {
            if i < args.len() {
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
        if i == args.len() {
            let input = match s.stdin_fd {
                Some(fd) => Input::waiting_on(stdin, fd),
                None => Input::new(stdin),
            };
            self.execute(input, out)?;
        } else {
            for name in &args[i..] {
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

    /// Compiles the program (see [`Settings::jit_after`]): a batch where records can be
    /// computed a block at a time (every record goes through it then; fields past the
    /// 4,096th are read one record at a time), else each output. What the JIT cannot compile
    /// runs in the interpreter, definition by definition; if code generation itself fails,
    /// that is a bug of ours: say so, and go on.
    fn compile_native(&mut self) {
        self.jit_due = None;
        if self.batchable() {
            match crate::jit::Compiled::batch(&self.calc) {
                Ok(b) => self.batch = Some(b).filter(|b| !b.reads_far_channels()),
                Err(e) => self
                    .calc
                    .warn(&format!("radcal: {e}; computing records one at a time")),
            }
        }
        if self.batch.is_none() {
            match crate::jit::Compiled::outputs(&self.calc) {
                Ok(c) => self.compiled = Some(c),
                Err(e) => self
                    .calc
                    .warn(&format!("radcal: {e}; using the interpreter")),
            }
        }
    }

    /// Whether records can be computed a block at a time: nothing reads the record number or
    /// the count of outputs, selects records (`cond`), reads fields by number at run time
    /// (`in()`), or needs a format, passive mode or unbuffered output.
    fn batchable(&self) -> bool {
        self.inpfmt.is_none()
            && self.outfmt.is_none()
            && self.incnt >= 0
            && self.outcnt >= 0
            && self.passive == 0
            && !self.unbuff
            && self.calc.vardefined("cond").is_none()
            && !self.calc.referenced("recno")
            && !self.calc.referenced("outno")
            && !self.calc.referenced("in")
            && !self.calc.referenced("cond")
    }

    /// `execute` a block of records at a time through the batch code: the fields the outputs
    /// read go into columns, the batch computes every output of every record, and the records
    /// are written in order. A fatal error stops after the records before it and the outputs
    /// of its own record before it, as rcalc stops. With a second core, text records are read
    /// a block ahead, while the block before is computed and formatted on another thread
    /// ([`Pipe`]); binary ones, read at once, are computed in two halves ([`Twin`]).
    fn execute_batch(
        &mut self,
        inp: &mut Input<'_>,
        out: &mut dyn Write,
        (mut nrecs, mut nout): (i64, i64),
    ) -> Result<(), Stop> {
        let Some(code) = self.batch.take() else {
            return Ok(());
        };
        let ncols = code.columns_read();
        let chans = code.channels();
        let new_cols =
            || -> Vec<Vec<f64>> { (0..ncols).map(|_| Vec::with_capacity(BLOCK)).collect() };
        let (mut cols, mut spare) = (new_cols(), new_cols());
        let mut outs: Vec<Vec<f64>> = vec![Vec::new(); chans.len()];
        let mut bytes: Vec<u8> = Vec::new();
        let mut raw: Vec<u8> = Vec::new();
        let mut twin: Option<Twin> = None;
        let mut pipe: Option<Pipe> = None;
        // A block of text records read ahead into `spare`: how many, or what stopped the
        // reading (said once the block before is written).
        let mut ahead: Option<Result<usize, ReadStop>> = None;
        let result = (|| -> Result<(), Stop> {
            // No more records than rcalc reads: it stops at the input and output limits
            // (every record is output: nothing selects them), and computes nothing past.
            let left = |cnt: i64, done: i64| {
                if cnt != 0 {
                    usize::try_from(cnt - done).unwrap_or(0).min(BLOCK)
                } else {
                    BLOCK
                }
            };
            loop {
                let want = left(self.incnt, nrecs).min(left(self.outcnt, nout));
                let text = self.env.nbicols == 0;
                if ahead.is_none() && inp.would_wait() {
                    // Everything read is written before the input is waited for.
                    out.flush()?;
                }
                let (rows, paused) = match ahead.take() {
                    Some(read) => {
                        std::mem::swap(&mut cols, &mut spare);
                        (read.map_err(|e| e.stop(self))?, false)
                    }
                    None => {
                        for c in &mut cols {
                            c.clear();
                        }
                        // (A block ends where the input pauses: what came is computed.)
                        if text {
                            let go_on = std::sync::atomic::AtomicBool::new(false);
                            read_text_block(&mut self.env, inp, &mut cols, (want, 1), &go_on)
                                .map_err(|e| e.stop(self))?
                        } else {
                            // Binary records: a block in one read, the columns decoded.
                            self.read_binary_block(inp, &mut raw, &mut cols, want)?
                        }
                    }
                };
                nrecs += i64::try_from(rows).unwrap_or(0);
                if rows == 0 && paused {
                    // Within the first record: what was written goes out before its rest
                    // is waited for.
                    out.flush()?;
                    continue;
                }
                if rows == 0 {
                    return Ok(());
                }
                for o in &mut outs {
                    o.clear();
                    o.resize(rows, 0.0);
                }
                if rows == BLOCK && text && pipe.is_none() {
                    pipe = Pipe::new(&self.calc);
                }
                if rows >= TWIN_ROWS && !text && twin.is_none() && code.speculates() {
                    twin = Twin::new(&self.calc);
                }
                let format = (self.otype, self.env.sepchar);
                // How many of this block's records may be output.
                let room = if self.outcnt != 0 {
                    usize::try_from(self.outcnt - nout).unwrap_or(0)
                } else {
                    usize::MAX
                };
                let inputs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
                let (stop, limit) = match pipe
                    .as_mut()
                    .filter(|p| rows == BLOCK && p.slow < SLOW_BLOCKS)
                {
                    Some(p) => {
                        // The next block is read here while this one is computed and
                        // formatted there (with this calculator: in the records' order).
                        let next = left(self.incnt, nrecs)
                            .min(left(self.outcnt, nout + i64::try_from(rows).unwrap_or(0)));
                        for c in &mut spare {
                            c.clear();
                        }
                        let (calc, env) = (&mut self.calc, &mut self.env);
                        // (Nothing of the block before is left to be written twice.)
                        bytes.clear();
                        let mut computed = None;
                        // Set when the block fails: the reading stops at its next record
                        // (rcalc reads nothing past a fatal error).
                        let failed = std::sync::atomic::AtomicBool::new(false);
                        let job = || {
                            let c = compute_block(
                                &code, calc, &inputs, &mut outs, &mut bytes, &chans, format, room,
                            );
                            if c.0.is_some() {
                                failed.store(true, std::sync::atomic::Ordering::Release);
                            }
                            computed = Some(c);
                        };
                        // The reading ahead stops where the input pauses, even before its
                        // first record: this block is then written before the input is
                        // waited for.
                        let (read, ran) = p.crew.run_unless_late(vec![Box::new(job)], || {
                            read_text_block(env, inp, &mut spare, (next, 0), &failed)
                        });
                        p.slow = if ran[0] { 0 } else { p.slow + 1 };
                        ahead = match read {
                            Ok((0, true)) => None,
                            read => Some(read.map(|(rows, _)| rows)),
                        };
                        match computed {
                            Some(c) => c,
                            // Its thread had not started: here, after the reading.
                            None if !ran[0] => compute_block(
                                &code,
                                &mut self.calc,
                                &inputs,
                                &mut outs,
                                &mut bytes,
                                &chans,
                                format,
                                room,
                            ),
                            None => {
                                // It panicked: nothing of the block is written.
                                bytes.clear();
                                (
                                    Some(BatchError {
                                        row: 0,
                                        outputs: 0,
                                        error: Fatal::runtime("radcal: a batch thread stopped"),
                                    }),
                                    0,
                                )
                            }
                        }
                    }
                    None => {
                        let stop = self.run_block(&code, twin.as_mut(), &inputs, &mut outs);
                        let done = stop.as_ref().map_or(rows, |e| e.row.min(rows));
                        let limit = room.min(done);
                        bytes.clear();
                        format_rows(&mut bytes, format, &chans, &outs, 0..limit);
                        (stop, limit)
                    }
                };
                let done = stop.as_ref().map_or(rows, |e| e.row.min(rows));
                // The block's records, formatted into one buffer, written at once.
                out.write_all(&bytes)?;
                nout += i64::try_from(limit).unwrap_or(0);
                if limit < done {
                    return Ok(());
                }
                if let Some(e) = stop {
                    // Of the failing record, the outputs before the error, as rcalc writes
                    // them (no end of line).
                    if done < rows && !(self.outcnt != 0 && nout >= self.outcnt) {
                        let k = e.outputs.min(chans.len());
                        let mut colpos = 0;
                        for (&n, col) in chans[..k].iter().zip(&outs[..k]) {
                            put_value(out, &mut colpos, format, n, col[done])?;
                        }
                    }
                    return Err(self.fatal(e.error));
                }
                if self.outcnt != 0 && nout >= self.outcnt {
                    return Ok(());
                }
            }
        })();
        self.batch = Some(code);
        result
    }

    /// One block of records through the batch: with a twin, its second half on the twin's
    /// thread while this one computes the first. The error of the first failing record, as
    /// computing the block in order gives it.
    fn run_block(
        &mut self,
        code: &crate::jit::Compiled,
        twin: Option<&mut Twin>,
        inputs: &[&[f64]],
        outs: &mut [Vec<f64>],
    ) -> Option<BatchError> {
        let rows = outs.first().map_or(0, Vec::len);
        let Some(Twin {
            calc: calc2,
            warnings,
            crew,
            slow,
        }) = twin.filter(|t| {
            // (Rows deep enough for a "depth level" warning are computed in order: the
            // warning is said once.)
            rows >= TWIN_ROWS
                && t.slow < SLOW_BLOCKS
                && u64::try_from(code.call_depth()).unwrap_or(u64::MAX) < self.calc.next_dreport
        })
        else {
            let mut slices: Vec<&mut [f64]> = outs.iter_mut().map(|o| &mut o[..]).collect();
            return code
                .run_batch_rows(&mut self.calc, inputs, &mut slices)
                .err();
        };
        let h = rows / 2;
        let (mut first, mut second): (Vec<&mut [f64]>, Vec<&mut [f64]>) =
            outs.iter_mut().map(|o| o.split_at_mut(h)).unzip();
        let (in_first, in_second): (Vec<&[f64]>, Vec<&[f64]>) =
            inputs.iter().map(|c| c.split_at(h.min(c.len()))).unzip();
        // The second half's records at the ticks they have in order (a record is a tick).
        calc2.tick = self.calc.tick + h as u64;
        calc2.errno = self.calc.errno;
        calc2.next_dreport = self.calc.next_dreport;
        calc2.flags = 0;
        let mut later = None;
        let job = || later = Some(code.run_batch_rows(calc2, &in_second, &mut second));
        let start = std::time::Instant::now();
        let mut mine = std::time::Duration::ZERO;
        let (sooner, ran) = crew.run_unless_late(vec![Box::new(job)], || {
            let r = code.run_batch_rows(&mut self.calc, &in_first, &mut first);
            mine = start.elapsed();
            r
        });
        // A twin whose thread keeps this one waiting longer than its own half, or has not
        // started it at all, [`SLOW_BLOCKS`] blocks in a row (the other core is busy) is let
        // go: the blocks are computed here alone from then on.
        let late = !ran[0] || start.elapsed().saturating_sub(mine) > mine;
        *slow = if late { *slow + 1 } else { 0 };
        let heard = std::mem::take(&mut *warnings.lock().unwrap_or_else(|e| e.into_inner()));
        if let Err(e) = sooner {
            // The records after it are not computed, nor their warnings said.
            return Some(e);
        }
        if !ran[0] {
            // The twin's thread had not started: the second half here, after the first.
            let r = code.run_batch_rows(&mut self.calc, &in_second, &mut second);
            return r.err().map(|mut e| {
                e.row += h;
                e
            });
        }
        for m in heard {
            self.calc.warn(&m);
        }
        self.calc.tick = calc2.tick;
        self.calc.errno = calc2.errno;
        self.calc.flags += calc2.flags;
        match later {
            Some(Ok(())) => None,
            Some(Err(mut e)) => {
                e.row += h;
                Some(e)
            }
            None => Some(BatchError {
                row: h,
                outputs: 0,
                error: Fatal::runtime("radcal: a batch thread stopped"),
            }),
        }
    }

    /// Up to `want` binary records into `cols` (`$k` past the record's columns reads 0); how
    /// many, and whether the input paused within the first. A partial record at the end is
    /// dropped, as `fread` of whole items drops it.
    fn read_binary_block(
        &mut self,
        inp: &mut Input<'_>,
        raw: &mut Vec<u8>,
        cols: &mut [Vec<f64>],
        want: usize,
    ) -> Result<(usize, bool), Stop> {
        let wide = matches!(self.env.itype, b'd' | b'D');
        let swap = matches!(self.env.itype, b'D' | b'F');
        let size = if wide { 8 } else { 4 };
        let rec = size * self.env.nbicols;
        raw.resize(rec * want, 0);
        let got = match inp.read_records(raw, rec) {
            Ok(n) => n / rec,
            Err(e) if input::paused(&e) => return Ok((0, true)),
            Err(e) => return Err(e.into()),
        };
        let raw = &raw[..got * rec];
        for (k, c) in cols.iter_mut().enumerate() {
            if k >= self.env.nbicols {
                c.resize(got, 0.0);
                continue;
            }
            match (wide, swap) {
                (true, false) => decode(c, raw, rec, k, f64::from_ne_bytes),
                (true, true) => decode(c, raw, rec, k, |b| {
                    f64::from_bits(u64::from_ne_bytes(b).swap_bytes())
                }),
                (false, false) => decode(c, raw, rec, k, |b| f64::from(f32::from_ne_bytes(b))),
                (false, true) => decode(c, raw, rec, k, |b| {
                    f64::from(f32::from_bits(u32::from_ne_bytes(b).swap_bytes()))
                }),
            }
        }
        Ok((got, false))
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

/// Field `k` of each binary record of `rec` bytes in `raw`, appended to `col`.
fn decode<const N: usize>(
    col: &mut Vec<f64>,
    raw: &[u8],
    rec: usize,
    k: usize,
    value: impl Fn([u8; N]) -> f64,
) {
    col.extend(raw.chunks_exact(rec).map(|r| {
        let mut b = [0; N];
        b.copy_from_slice(&r[k * N..(k + 1) * N]);
        value(b)
    }));
}

/// Blocks of at least this many records are computed in two halves, one per thread.
const TWIN_ROWS: usize = 512;

/// A second calculator and a thread for the second half of each block of records. Only for
/// batches that compute their rows speculatively: a record's values then depend on its
/// fields alone (no `:` constant is frozen, no memo outlives its record), and the records
/// computed again in the interpreter say their warnings to the twin, which keeps them until
/// the first half has been computed, so they come out in the order of the records. (rcalc
/// reads no error flag between records: the calculator is left with the flag of the last
/// record.)
struct Twin {
    calc: Calc,
    warnings: Arc<Mutex<Vec<String>>>,
    crew: Crew,
    /// How many blocks in a row it has held up (or missed); at [`SLOW_BLOCKS`] it is no
    /// longer used.
    slow: usize,
}

/// See [`Twin::slow`].
const SLOW_BLOCKS: usize = 4;

impl Twin {
    /// With a second core (none otherwise).
    fn new(calc: &Calc) -> Option<Twin> {
        let crew = helper_for(calc)?;
        let mut calc = calc.fork();
        let warnings = Arc::new(Mutex::new(Vec::new()));
        let heard = Arc::clone(&warnings);
        calc.on_warning(move |m| {
            heard
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .push(m.to_owned());
        });
        Some(Twin {
            calc,
            warnings,
            crew,
            slow: 0,
        })
    }
}

/// Records per block of a batch.
const BLOCK: usize = 4096;

/// What stopped the reading of a block of text records.
enum ReadStop {
    Io(Stop),
    Field(Fatal),
}

impl ReadStop {
    fn stop(self, r: &Rcalc) -> Stop {
        match self {
            ReadStop::Io(s) => s,
            ReadStop::Field(f) => r.fatal(f),
        }
    }
}

/// Up to `want` text records into `cols`, fewer once `stop` is set; how many.
fn read_text_block(
    env: &mut RecordEnv,
    inp: &mut Input<'_>,
    cols: &mut [Vec<f64>],
    (want, min): (usize, usize),
    stop: &std::sync::atomic::AtomicBool,
) -> Result<(usize, bool), ReadStop> {
    let mut rows = 0;
    while rows < want && !stop.load(std::sync::atomic::Ordering::Acquire) {
        if rows >= min && inp.pauses(rows) {
            return Ok((rows, true));
        }
        inp.block_rows(rows);
        let read = env.read_record(inp);
        inp.block_rows(0);
        match read {
            Ok(true) => {}
            Ok(false) => break,
            Err(Stop::Io(e)) if input::paused(&e) => return Ok((rows, true)),
            Err(e) => return Err(ReadStop::Io(e)),
        }
        env.new_record();
        env.push_columns(cols).map_err(ReadStop::Field)?;
        rows += 1;
    }
    Ok((rows, false))
}

/// A block's records through the batch, and those that may be output (at most `room`)
/// formatted into `bytes`: the error of the failing record, and how many were formatted.
#[allow(clippy::too_many_arguments)]
fn compute_block(
    code: &crate::jit::Compiled,
    calc: &mut Calc,
    inputs: &[&[f64]],
    outs: &mut [Vec<f64>],
    bytes: &mut Vec<u8>,
    chans: &[i32],
    format: (u8, u8),
    room: usize,
) -> (Option<BatchError>, usize) {
    let rows = outs.first().map_or(0, Vec::len);
    let mut slices: Vec<&mut [f64]> = outs.iter_mut().map(|o| &mut o[..]).collect();
    let stop = code.run_batch_rows(calc, inputs, &mut slices).err();
    let done = stop.as_ref().map_or(rows, |e| e.row.min(rows));
    let limit = room.min(done);
    bytes.clear();
    format_rows(bytes, format, chans, outs, 0..limit);
    (stop, limit)
}

/// A thread that computes and formats each block of text records while the caller's reads
/// the next (records are computed with the caller's calculator, in their order). One whose
/// thread has not started a block by the time the next is read, [`SLOW_BLOCKS`] blocks in a
/// row, is no longer used.
struct Pipe {
    crew: Crew,
    slow: usize,
}

impl Pipe {
    /// With a second core (none otherwise).
    fn new(calc: &Calc) -> Option<Pipe> {
        Some(Pipe {
            crew: helper_for(calc)?,
            slow: 0,
        })
    }
}

/// A thread for evaluations with `calc` (with a second core; none otherwise), its stack as
/// deep as the evaluations the calculator allows, as the caller's is.
fn helper_for(calc: &Calc) -> Option<Crew> {
    if crate::util::crew::cores() < 2 {
        return None;
    }
    let stack = calc.stack_budget.max(crate::calc::DEFAULT_STACK_BUDGET) + (8 << 20);
    Some(Crew::with_stack(1, stack)).filter(|crew| !crew.is_empty())
}

/// rcalc.c `chanset`.
/// Output channel `n` of a record: as text (`otype` `a`, fields separated by `sep`) or binary.
fn put_value(
    out: &mut dyn Write,
    colpos: &mut i32,
    (otype, sep): (u8, u8),
    n: i32,
    v: f64,
) -> std::io::Result<()> {
    if otype == b'a' {
        put_text(out, colpos, sep, n, v)
    } else {
        put_binary(out, colpos, otype, n, v)
    }
}

fn put_text(out: &mut dyn Write, colpos: &mut i32, sep: u8, n: i32, v: f64) -> std::io::Result<()> {
    if *colpos == 0 {
        *colpos = 1;
    }
    while *colpos < n {
        out.write_all(&[sep])?;
        *colpos += 1;
    }
    let mut buf = [0u8; 32];
    out.write_all(cfmt::g9_bytes(v, &mut buf))
}

/// The records `rows` of a batch's outputs, as `putout` writes them.
fn format_rows(
    out: &mut Vec<u8>,
    (otype, sep): (u8, u8),
    chans: &[i32],
    outs: &[Vec<f64>],
    rows: std::ops::Range<usize>,
) {
    if otype == b'a' {
        // Text, as `put_text` writes it, straight into the buffer.
        for row in rows {
            let mut colpos = 0i32;
            for (&n, col) in chans.iter().zip(outs) {
                colpos = colpos.max(1);
                while colpos < n {
                    out.push(sep);
                    colpos += 1;
                }
                // Formatted in place at the end of the buffer (no copy, and no read of bytes
                // just written in pieces), then cut to its length.
                let at = out.len();
                out.resize(at + 32, 0);
                let buf: &mut [u8; 32] = (&mut out[at..at + 32])
                    .try_into()
                    .expect("32 bytes were just added");
                let len = cfmt::g9_bytes(col[row], buf).len();
                out.truncate(at + len);
            }
            if colpos != 0 {
                out.push(b'\n');
            }
        }
        return;
    }
    // Binary: the fields `put_binary` pads with zeros before each channel, then one loop
    // per type.
    let mut colpos = 0i32;
    let gaps: Vec<usize> = chans
        .iter()
        .map(|&n| {
            let mut gap = 0;
            loop {
                colpos += 1;
                if colpos >= n {
                    break gap;
                }
                gap += 1;
            }
        })
        .collect();
    #[allow(clippy::cast_possible_truncation)]
    match otype {
        b'd' => binary_rows(out, &gaps, outs, rows, f64::to_ne_bytes),
        b'D' => binary_rows(out, &gaps, outs, rows, |v| {
            v.to_bits().swap_bytes().to_ne_bytes()
        }),
        b'f' => binary_rows(out, &gaps, outs, rows, |v| (v as f32).to_ne_bytes()),
        _ => binary_rows(out, &gaps, outs, rows, |v| {
            (v as f32).to_bits().swap_bytes().to_ne_bytes()
        }),
    }
}

/// Binary records, as [`put_binary`] writes them: `gaps[k]` zero fields before output `k`.
fn binary_rows<const N: usize>(
    out: &mut Vec<u8>,
    gaps: &[usize],
    outs: &[Vec<f64>],
    rows: std::ops::Range<usize>,
    bytes: impl Fn(f64) -> [u8; N],
) {
    let size = (gaps.iter().sum::<usize>() + gaps.len()) * N;
    let start = out.len();
    out.resize(start + rows.len() * size, 0);
    // One output at a time, into its place in every record (the gaps stay zero).
    let mut at = 0;
    for (&gap, col) in gaps.iter().zip(outs) {
        at += gap * N;
        for (rec, &v) in out[start..].chunks_exact_mut(size).zip(&col[rows.clone()]) {
            rec[at..at + N].copy_from_slice(&bytes(v));
        }
        at += N;
    }
}

/// rcalc.c `bchanset`.
fn put_binary(
    out: &mut dyn Write,
    colpos: &mut i32,
    otype: u8,
    n: i32,
    v: f64,
) -> std::io::Result<()> {
    let wide = matches!(otype, b'd' | b'D');
    loop {
        *colpos += 1;
        if *colpos >= n {
            break;
        }
        out.write_all(if wide { &[0u8; 8][..] } else { &[0u8; 4][..] })?;
    }
    #[allow(clippy::cast_possible_truncation)]
    let f = v as f32;
    match otype {
        b'd' => out.write_all(&v.to_ne_bytes()),
        b'D' => out.write_all(&v.to_bits().swap_bytes().to_ne_bytes()),
        b'f' => out.write_all(&f.to_ne_bytes()),
        _ => out.write_all(&f.to_bits().swap_bytes().to_ne_bytes()),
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
