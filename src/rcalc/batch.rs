//! Records in blocks through a compiled batch: text read a block ahead of the thread that
//! computes it, binary records in halves on two threads, the first records interpreted until
//! the program is compiled.

use super::output::*;
use super::*;

impl Rcalc {
    /// Compiles the program (see [`Settings::jit_after`]): a batch where records can be
    /// computed a block at a time (every record goes through it then; fields past the
    /// 4,096th are read one record at a time), else each output. What the JIT cannot compile
    /// runs in the interpreter, definition by definition; if code generation itself fails,
    /// that is a bug of ours: say so, and go on.
    pub(super) fn compile_native(&mut self) {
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
    pub(super) fn batchable(&self) -> bool {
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
    pub(super) fn execute_batch(
        &mut self,
        inp: &mut Input<'_>,
        out: &mut dyn Write,
        (nrecs, nout): (i64, i64),
    ) -> Result<(), Stop> {
        let Some(code) = self.batch.take() else {
            return Ok(());
        };
        let mut blocks = Blocks::new(&code, (nrecs, nout));
        let result = loop {
            match self.batch_block(&mut blocks, inp, out) {
                Ok(true) => {}
                done => break done.map(|_| ()),
            }
        };
        self.batch = Some(code);
        result
    }

    /// One block of records: read (or taken from the block read ahead), computed, written.
    /// Whether records may follow.
    fn batch_block(
        &mut self,
        b: &mut Blocks<'_>,
        inp: &mut Input<'_>,
        out: &mut dyn Write,
    ) -> Result<bool, Stop> {
        let want = left(self.incnt, b.nrecs).min(left(self.outcnt, b.nout));
        let text = self.env.nbicols == 0;
        if b.ahead.read.is_none() && inp.would_wait() {
            // Everything read is written before the input is waited for.
            out.flush()?;
        }
        let (rows, paused) = self.read_block(b, inp, want, text)?;
        b.nrecs += i64::try_from(rows).unwrap_or(0);
        if rows == 0 && paused {
            // Within the first record: what was written goes out before its rest is waited
            // for.
            out.flush()?;
            return Ok(true);
        }
        if rows == 0 {
            return Ok(false);
        }
        for o in &mut b.outs {
            o.clear();
            o.resize(rows, 0.0);
        }
        if rows == BLOCK_RECORDS && text && b.pipe.is_none() {
            b.pipe = Pipe::new(&self.calc);
        }
        if rows >= TWIN_ROWS && !text && b.twin.is_none() && b.code.speculates() {
            b.twin = Twin::new(&self.calc);
        }
        let format = (self.otype, self.env.sepchar);
        let computed = self.compute(b, inp, rows, format);
        self.write_block(b, out, rows, computed, format)
    }

    /// A block of `rows` records into the columns: the block read ahead, or up to `want`
    /// records read now (`text` or binary). How many, and whether the input paused (a block
    /// ends where it pauses: what came is computed).
    fn read_block(
        &mut self,
        b: &mut Blocks<'_>,
        inp: &mut Input<'_>,
        want: usize,
        text: bool,
    ) -> Result<(usize, bool), Stop> {
        if let Some(read) = b.ahead.read.take() {
            std::mem::swap(&mut b.cols, &mut b.ahead.cols);
            return Ok((read.map_err(|e| e.stop(self))?, false));
        }
        for c in &mut b.cols {
            c.clear();
        }
        if text {
            let go_on = std::sync::atomic::AtomicBool::new(false);
            read_text_block(&mut self.env, inp, &mut b.cols, (want, 1), &go_on)
                .map_err(|e| e.stop(self))
        } else {
            // Binary records: a block in one read, the columns decoded.
            self.read_binary_block(inp, &mut b.raw, &mut b.cols, want)
        }
    }

    /// The block's `rows` records computed, and those that may be output formatted (as
    /// `format` says): on the pipe's thread while the next block is read here, or here (with
    /// the twin, if any). The error of the failing record, and how many were formatted.
    fn compute(
        &mut self,
        b: &mut Blocks<'_>,
        inp: &mut Input<'_>,
        rows: usize,
        format: (u8, u8),
    ) -> (Option<BatchError>, usize) {
        let Blocks {
            code,
            chans,
            cols,
            ahead,
            outs,
            bytes,
            twin,
            pipe,
            nrecs,
            nout,
            raw: _,
        } = b;
        let mut block = Block {
            code,
            inputs: cols.iter().map(Vec::as_slice).collect(),
            outs,
            bytes,
            chans,
            format,
            // How many of this block's records may be output.
            room: if self.outcnt != 0 {
                usize::try_from(self.outcnt - *nout).unwrap_or(0)
            } else {
                usize::MAX
            },
        };
        match pipe
            .as_mut()
            .filter(|p| rows == BLOCK_RECORDS && p.slow < SLOW_BLOCKS)
        {
            Some(p) => {
                // The next block is read here while this one is computed and formatted
                // there (with this calculator: in the records' order).
                let next = left(self.incnt, *nrecs)
                    .min(left(self.outcnt, *nout + i64::try_from(rows).unwrap_or(0)));
                let (calc, env) = (&mut self.calc, &mut self.env);
                p.compute_reading(&mut block, calc, (env, inp), (ahead, next))
            }
            None => {
                let stop = self.run_block(code, twin.as_mut(), &block.inputs, block.outs);
                block.formatted(rows, stop)
            }
        }
    }

    /// Writes a computed block of `rows` records (`limit` of them formatted, `stop` the
    /// error of the failing one): the records, and of a failing record the outputs before
    /// the error, as rcalc writes them (no end of line), then the error. Whether records may
    /// follow.
    fn write_block(
        &mut self,
        b: &mut Blocks<'_>,
        out: &mut dyn Write,
        rows: usize,
        (stop, limit): (Option<BatchError>, usize),
        format: (u8, u8),
    ) -> Result<bool, Stop> {
        let done = stop.as_ref().map_or(rows, |e| e.row.min(rows));
        // The block's records, formatted into one buffer, written at once.
        out.write_all(&b.bytes)?;
        b.nout += i64::try_from(limit).unwrap_or(0);
        if limit < done {
            return Ok(false);
        }
        if let Some(e) = stop {
            if done < rows && !(self.outcnt != 0 && b.nout >= self.outcnt) {
                let k = e.outputs.min(b.chans.len());
                let mut colpos = 0;
                for (&n, col) in b.chans[..k].iter().zip(&b.outs[..k]) {
                    put_value(out, &mut colpos, format, n, col[done])?;
                }
            }
            return Err(self.fatal(e.error));
        }
        Ok(!(self.outcnt != 0 && b.nout >= self.outcnt))
    }

    /// One block of records through the batch: with a twin, its second half on the twin's
    /// thread while this one computes the first. The error of the first failing record, as
    /// computing the block in order gives it.
    pub(super) fn run_block(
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
    pub(super) fn read_binary_block(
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
}

/// Field `k` of each binary record of `rec` bytes in `raw`, appended to `col`.
pub(super) fn decode<const N: usize>(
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
pub(super) const TWIN_ROWS: usize = 512;

/// A second calculator and a thread for the second half of each block of records. Only for
/// batches that compute their rows speculatively: a record's values then depend on its
/// fields alone (no `:` constant is frozen, no memo outlives its record), and the records
/// computed again in the interpreter say their warnings to the twin, which keeps them until
/// the first half has been computed, so they come out in the order of the records. (rcalc
/// reads no error flag between records: the calculator is left with the flag of the last
/// record.)
pub(super) struct Twin {
    calc: Calc,
    warnings: Arc<Mutex<Vec<String>>>,
    crew: Crew,
    /// How many blocks in a row it has held up (or missed); at [`SLOW_BLOCKS`] it is no
    /// longer used.
    slow: usize,
}

/// See [`Twin::slow`].
pub(super) const SLOW_BLOCKS: usize = 4;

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
pub(super) const BLOCK_RECORDS: usize = 4096;

/// What stopped the reading of a block of text records.
pub(super) enum ReadStop {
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
pub(super) fn read_text_block(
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

/// How many records a block may have: no more than rcalc reads, which stops at the input
/// and output limits (`cnt`, 0 for none, of which `done` are done: every record is output,
/// nothing selects them) and computes nothing past.
fn left(cnt: i64, done: i64) -> usize {
    if cnt != 0 {
        usize::try_from(cnt - done).unwrap_or(0).min(BLOCK_RECORDS)
    } else {
        BLOCK_RECORDS
    }
}

/// What [`Rcalc::execute_batch`] keeps from one block of records to the next.
struct Blocks<'c> {
    code: &'c crate::jit::Compiled,
    /// The output channels, in the order of the batch's output columns.
    chans: Vec<i32>,
    /// The block's input columns, and the block of text records read ahead.
    cols: Vec<Vec<f64>>,
    ahead: ReadAhead,
    /// The block's output columns, and its records formatted.
    outs: Vec<Vec<f64>>,
    bytes: Vec<u8>,
    /// A block of binary records as read.
    raw: Vec<u8>,
    twin: Option<Twin>,
    pipe: Option<Pipe>,
    /// How many records were read and output so far.
    nrecs: i64,
    nout: i64,
}

impl<'c> Blocks<'c> {
    /// For the batch `code`, `nrecs` records read and `nout` output before.
    fn new(code: &'c crate::jit::Compiled, (nrecs, nout): (i64, i64)) -> Self {
        let ncols = code.columns_read();
        let chans = code.channels();
        let new_cols = || -> Vec<Vec<f64>> {
            (0..ncols)
                .map(|_| Vec::with_capacity(BLOCK_RECORDS))
                .collect()
        };
        let (cols, spare) = (new_cols(), new_cols());
        Blocks {
            code,
            outs: vec![Vec::new(); chans.len()],
            chans,
            cols,
            ahead: ReadAhead {
                cols: spare,
                read: None,
            },
            bytes: Vec::new(),
            raw: Vec::new(),
            twin: None,
            pipe: None,
            nrecs,
            nout,
        }
    }
}

/// A block of text records read ahead (see [`Pipe`]).
struct ReadAhead {
    cols: Vec<Vec<f64>>,
    /// How many records it has, or what stopped the reading (said once the block before
    /// is written).
    read: Option<Result<usize, ReadStop>>,
}

/// A block of records to compute through the batch, and how to format them.
struct Block<'a> {
    code: &'a crate::jit::Compiled,
    inputs: Vec<&'a [f64]>,
    outs: &'a mut [Vec<f64>],
    /// Where its records are formatted.
    bytes: &'a mut Vec<u8>,
    chans: &'a [i32],
    format: (u8, u8),
    /// How many of its records may be output.
    room: usize,
}

impl Block<'_> {
    /// The block's records through the batch with `calc`, and those that may be output
    /// formatted: the error of the failing record, and how many were formatted.
    fn compute(&mut self, calc: &mut Calc) -> (Option<BatchError>, usize) {
        let rows = self.outs.first().map_or(0, Vec::len);
        let mut slices: Vec<&mut [f64]> = self.outs.iter_mut().map(|o| &mut o[..]).collect();
        let stop = self
            .code
            .run_batch_rows(calc, &self.inputs, &mut slices)
            .err();
        self.formatted(rows, stop)
    }

    /// Of its `rows` records, those computed before `stop` (all without) that may be output,
    /// formatted: the error, and how many were formatted.
    fn formatted(&mut self, rows: usize, stop: Option<BatchError>) -> (Option<BatchError>, usize) {
        let done = stop.as_ref().map_or(rows, |e| e.row.min(rows));
        let limit = self.room.min(done);
        self.bytes.clear();
        format_rows(self.bytes, self.format, self.chans, self.outs, 0..limit);
        (stop, limit)
    }
}

/// A thread that computes and formats each block of text records while the caller's reads
/// the next (records are computed with the caller's calculator, in their order). One whose
/// thread has not started a block by the time the next is read, [`SLOW_BLOCKS`] blocks in a
/// row, is no longer used.
pub(super) struct Pipe {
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

    /// Computes and formats `block` with `calc` on the pipe's thread while this one reads
    /// the next block, up to `next` text records (`env` reading them from `inp`), into
    /// `ahead`; here, after the reading, if that thread had not started. The error of the
    /// failing record, and how many were formatted.
    fn compute_reading(
        &mut self,
        block: &mut Block<'_>,
        calc: &mut Calc,
        (env, inp): (&mut RecordEnv, &mut Input<'_>),
        (ahead, next): (&mut ReadAhead, usize),
    ) -> (Option<BatchError>, usize) {
        for c in &mut ahead.cols {
            c.clear();
        }
        // (Nothing of the block before is left to be written twice.)
        block.bytes.clear();
        let mut computed = None;
        // Set when the block fails: the reading stops at its next record (rcalc reads
        // nothing past a fatal error).
        let failed = std::sync::atomic::AtomicBool::new(false);
        let job = || {
            let c = block.compute(calc);
            if c.0.is_some() {
                failed.store(true, std::sync::atomic::Ordering::Release);
            }
            computed = Some(c);
        };
        // The reading ahead stops where the input pauses, even before its first record:
        // this block is then written before the input is waited for.
        let (read, ran) = self.crew.run_unless_late(vec![Box::new(job)], || {
            read_text_block(env, inp, &mut ahead.cols, (next, 0), &failed)
        });
        self.slow = if ran[0] { 0 } else { self.slow + 1 };
        ahead.read = match read {
            Ok((0, true)) => None,
            read => Some(read.map(|(rows, _)| rows)),
        };
        match computed {
            Some(c) => c,
            // Its thread had not started: here, after the reading.
            None if !ran[0] => block.compute(calc),
            None => {
                // It panicked: nothing of the block is written.
                block.bytes.clear();
                let error = Fatal::runtime("radcal: a batch thread stopped");
                (
                    Some(BatchError {
                        row: 0,
                        outputs: 0,
                        error,
                    }),
                    0,
                )
            }
        }
    }
}

/// A thread for evaluations with `calc` (with a second core; none otherwise), its stack as
/// deep as the evaluations the calculator allows, as the caller's is.
pub(super) fn helper_for(calc: &Calc) -> Option<Crew> {
    if crate::util::crew::cores() < 2 {
        return None;
    }
    let stack = calc.stack_budget.max(crate::calc::DEFAULT_STACK_BUDGET) + crate::calc::STACK_SLACK;
    Some(Crew::with_stack(1, stack)).filter(|crew| !crew.is_empty())
}
