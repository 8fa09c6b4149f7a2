//! [`Compiled`]: native code for a calculator's outputs, run one record at a time or over a
//! batch of rows.

use super::runtime::{BatchFn, NativeFn, Rt, errno_code, errno_from, settle_raised, stack_bounds};
use super::{JitError, codegen, translate};
use crate::calc::env::Env;
use crate::calc::{Calc, Fatal};
use cranelift_jit::JITModule;

/// How a batch is compiled (see [`Compiled::batch_with`]).
#[derive(Debug, Clone, Default)]
pub struct BatchOptions {
    /// One more output column receives each row's error flag (see
    /// [`Compiled::batch_with_errno`]).
    pub errno_column: bool,
    /// Channels in these ranges (up to 4,096) are uniforms: their input columns hold one value
    /// (at least), which every row reads; the others hold a value per row.
    pub uniforms: Vec<std::ops::Range<i32>>,
    /// Each math function call (`pow`, `exp`, `sqrt`...) keeps its last arguments and value
    /// from row to row, and takes that value when its arguments are the same bits again: for
    /// batches whose rows repeat arguments (a fit's samples share their incidence), at the
    /// price of a test per call where they do not.
    pub reuse_calls: bool,
    /// Every row computed with calcomp's error protocol as it goes. By default a batch whose
    /// code allows it computes a row first without (each library call's, `if`'s and
    /// quotient's value summed instead of tested, but for values whose NaN or infinity
    /// reaches one summed after them; a math call or a function repeated with the same
    /// arguments computed once; no memo but the row's) and, where that sum is not finite or
    /// the row reaches an error, computes it again in the interpreter: the same bits either
    /// way, faster where rows raise no error flag.
    pub exact_rows: bool,
}

/// The channels of a batch row, for what the interpreter computes inside a batch.
struct ColumnsEnv {
    rt: *const Rt,
    /// The uniform channels (read from the first row).
    uniforms: Vec<std::ops::Range<i32>>,
}

impl Env for ColumnsEnv {
    fn channel(&mut self, n: i32) -> Result<f64, Fatal> {
        // SAFETY: the batch runner keeps the `Rt` alive and unmoved while this is in use.
        let rt = unsafe { &*self.rt };
        column(rt, n, &self.uniforms)
    }

    fn as_any(&mut self) -> &mut dyn std::any::Any {
        self
    }
}

/// `$n` of the current batch row: columns past the last read 0, as rcalc's binary input does.
fn column(rt: &Rt, n: i32, uniforms: &[std::ops::Range<i32>]) -> Result<f64, Fatal> {
    if n < 1 {
        return Err(Fatal::runtime("illegal channel number"));
    }
    let k = u64::try_from(n - 1).unwrap_or(u64::MAX);
    if k >= rt.ncols {
        return Ok(0.0);
    }
    let row = if uniforms.iter().any(|u| u.contains(&n)) {
        0
    } else {
        rt.row
    };
    #[allow(clippy::cast_possible_truncation)]
    // SAFETY: `cols` holds `ncols` column pointers, each valid for the batch's rows (a
    // uniform's for its first).
    Ok(unsafe { *(*rt.cols.add(k as usize)).add(row as usize) })
}

/// The runtime of a batch over the column table `cols` into the output columns `outs`, from
/// `calc`'s state, with the stack bounds `(base, limit)` ([`stack_bounds`], taken by the
/// caller of the code); its host's channels are set by that caller too. (The one runtime
/// generated code gets: an output run alone takes it with no columns.)
fn batch_rt(
    calc: &mut Calc,
    (cols, outs): (&[*const f64], &[*mut f64]),
    (stack_base, stack_limit): (u64, u64),
) -> Rt {
    Rt {
        errno: errno_code(calc.errno),
        fatal: 0,
        tick: calc.tick,
        memo: calc.memo.as_mut_ptr(),
        next_dreport: calc.next_dreport,
        cols: cols.as_ptr(),
        ncols: cols.len() as u64,
        row: 0,
        outs: outs.as_ptr(),
        output: 0,
        quiet: u64::from(!calc.warns()),
        raised: 0,
        again: 0,
        stack_base,
        stack_limit,
        calc: std::ptr::from_mut(calc),
        env: std::ptr::null_mut::<ColumnsEnv>(),
        error: None,
    }
}

/// A fatal error in a batch, with the row it stopped at (the rows before it are complete;
/// of that row, the outputs before the failing one).
#[derive(Debug, Clone)]
pub struct BatchError {
    /// The row (from the batch's first, 0-based) that ended with a fatal error.
    pub row: usize,
    /// How many outputs of that row were complete.
    pub outputs: usize,
    /// The error.
    pub error: Fatal,
}

/// The column that short inputs of a batch of up to 4,096 rows read (rcalc's blocks and a
/// fit's are no longer).
static ZEROS: [f64; 4096] = [0.0; 4096];

/// Compiled output channels of a calculator.
pub struct Compiled {
    /// Keeps the code alive; never used again once finalised.
    _module: JITModule,
    /// The output channels and their native functions (none in a batch, which computes them
    /// inline).
    outputs: Vec<(i32, Option<NativeFn>)>,
    batch: Option<BatchFn>,
    /// Whether batches write the error flag of each row into one more column.
    errno_column: bool,
    /// How many input columns the code reads (shorter inputs are padded with zeros).
    min_columns: usize,
    /// Which of those channels the code reads (index: channel − 1).
    reads: Vec<bool>,
    /// Channels that are uniforms (one value for every row).
    uniforms: Vec<std::ops::Range<i32>>,
    /// Whether it also reads channels past the columns it takes (through the host).
    far_channels: bool,
    generation: u64,
    /// The error mode, the host's features and whether the optimiser ran, as compiled for
    /// (the interpreter's parts use the calculator's as they are at run time).
    host: (crate::calc::ErrorMode, crate::host::Features, bool),
    fallbacks: Vec<String>,
    /// The options a batch was compiled with.
    opts: BatchOptions,
    /// Whether the batch computes its rows speculatively (see [`BatchOptions::exact_rows`]),
    /// how many rows it ran so, and how many of those it computed again.
    speculative: bool,
    /// See [`Compiled::call_depth`].
    call_depth: i64,
    /// See [`Compiled::code_bytes`].
    code_bytes: usize,
    rows_run: std::sync::atomic::AtomicU64,
    rows_again: std::sync::atomic::AtomicU64,
    /// The batch with the error protocol in every row, compiled once rows computed again
    /// are frequent (more than one in [`AGAIN_RATIO`]).
    exact: std::sync::OnceLock<Result<Box<Compiled>, JitError>>,
}

/// A speculative batch hands its rows to the exact one once more than one row in this many
/// (of 1,024 or more) had to be computed again: a row computed again costs about as much as
/// this many computed speculatively save.
const AGAIN_RATIO: u64 = 16;

// SAFETY: after finalisation the module is never touched again (it only keeps the code
// mapped), and the function pointers are immutable code; the mutable state of a call lives in
// the `Calc` it borrows exclusively, and what calls share (the counts of rows run and computed
// again, the exact variant made once) is atomic or behind a `OnceLock`.
unsafe impl Sync for Compiled {}

impl std::fmt::Debug for Compiled {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Compiled")
            .field("outputs", &self.outputs.len())
            .field("fallbacks", &self.fallbacks)
            .finish()
    }
}

impl Compiled {
    /// Compiles the output channels of `calc` and every variable they reach.
    pub fn outputs(calc: &Calc) -> Result<Compiled, JitError> {
        Self::build(calc, false, BatchOptions::default())
    }

    /// Compiles the output channels to run over columns of inputs, row by row, with the loop
    /// in native code (see [`Compiled::run_batch`]): `$N` reads column N of the row.
    pub fn batch(calc: &Calc) -> Result<Compiled, JitError> {
        Self::build(calc, true, BatchOptions::default())
    }

    /// A batch as [`Compiled::batch`], where each row starts with the error flag cleared and
    /// one more output column receives the flag as it stands after the first output (0, 1 for
    /// a domain error, 2 for a range error): what a material tests after calling its function.
    pub fn batch_with_errno(calc: &Calc) -> Result<Compiled, JitError> {
        Self::build(
            calc,
            true,
            BatchOptions {
                errno_column: true,
                ..BatchOptions::default()
            },
        )
    }

    /// A batch with the options `opts` (see [`BatchOptions`]).
    pub fn batch_with(calc: &Calc, opts: BatchOptions) -> Result<Compiled, JitError> {
        Self::build(calc, true, opts)
    }

    fn build(calc: &Calc, columns: bool, opts: BatchOptions) -> Result<Compiled, JitError> {
        let mut module = codegen::new_module()?;
        let built = translate::build(&mut module, calc, columns, &opts)?;
        Ok(Compiled {
            _module: module,
            outputs: built.outputs,
            batch: built.batch,
            errno_column: opts.errno_column,
            min_columns: usize::try_from(built.max_chan).unwrap_or(0),
            reads: built.reads,
            uniforms: opts.uniforms.clone(),
            far_channels: built.far_channels,
            generation: calc.generation,
            host: (calc.mode, calc.features, calc.optimized),
            fallbacks: built.fallbacks,
            opts,
            speculative: built.speculative,
            call_depth: built.call_depth,
            code_bytes: built.code_bytes,
            rows_run: 0.into(),
            rows_again: 0.into(),
            exact: std::sync::OnceLock::new(),
        })
    }

    /// Whether the batch was compiled to compute its rows speculatively (see
    /// [`BatchOptions::exact_rows`]): not when it was asked not to, nor when its code calls
    /// back into the interpreter or keeps a memo in memory (a `:` constant, a variable
    /// compiled as a function of its own). (Once rows computed again are frequent, it runs
    /// its exact rows instead.)
    pub fn speculates(&self) -> bool {
        self.speculative
    }

    /// How deep in user-function calls a batch's code goes (0 for other code): where the
    /// calculator's next "depth level" warning is due at that depth or less, the batch has the
    /// interpreter compute its rows, so that the warning comes out; no row of a batch that
    /// stays shallower can raise one.
    pub fn call_depth(&self) -> i64 {
        self.call_depth
    }

    /// Bytes of machine code this compilation made (not counting a batch's variant with the
    /// error protocol in every row, made later if its rows are computed again often).
    pub fn code_bytes(&self) -> usize {
        self.code_bytes
    }

    /// The batch to run now: this one, or once rows computed again are frequent, the same
    /// with the error protocol in every row (compiled then, from `calc`, whose definitions
    /// the caller checked are this code's).
    fn for_rows(&self, calc: &Calc) -> &Compiled {
        use std::sync::atomic::Ordering::Relaxed;
        let run = self.rows_run.load(Relaxed);
        if !self.speculative || run < 1024 || self.rows_again.load(Relaxed) * AGAIN_RATIO <= run {
            return self;
        }
        let exact = self.exact.get_or_init(|| {
            let opts = BatchOptions {
                exact_rows: true,
                ..self.opts.clone()
            };
            Compiled::build(calc, true, opts).map(Box::new)
        });
        exact.as_deref().unwrap_or(self)
    }

    /// Runs a batch: for each row, the tick advances (as rcalc's does per record) and every
    /// output channel is computed, in channel order, into `outputs` (one column per output).
    /// Inputs shorter than the row count read as 0; a uniform's one value is read by every
    /// row (see [`BatchOptions`]). The row count is the longest input's that is not a uniform
    /// (none when every input is one: then use [`Compiled::run_batch_into`], whose outputs
    /// say how many rows).
    pub fn run_batch(
        &self,
        calc: &mut Calc,
        inputs: &[&[f64]],
        outputs: &mut [Vec<f64>],
    ) -> Result<(), Fatal> {
        let want = self.outputs.len() + usize::from(self.errno_column);
        if outputs.len() != want {
            return Err(Fatal::runtime(format!(
                "radcal: {} output columns for {want} outputs",
                outputs.len(),
            )));
        }
        let rows = self.rows(inputs).unwrap_or(0);
        // Short inputs are padded, so that every column has a value for every row (uniforms
        // and the columns the code does not read are taken as they are).
        let padded: Vec<std::borrow::Cow<'_, [f64]>> = inputs
            .iter()
            .enumerate()
            .map(|(k, c)| {
                if c.len() == rows || self.is_uniform(k) || !self.reads(k) {
                    std::borrow::Cow::Borrowed(*c)
                } else {
                    let mut v = c.to_vec();
                    v.resize(rows, 0.0);
                    std::borrow::Cow::Owned(v)
                }
            })
            .collect();
        for o in outputs.iter_mut() {
            o.clear();
            o.resize(rows, 0.0);
        }
        let inputs: Vec<&[f64]> = padded.iter().map(|c| &c[..]).collect();
        let mut slices: Vec<&mut [f64]> = outputs.iter_mut().map(|o| &mut o[..]).collect();
        self.run_batch_into(calc, &inputs, &mut slices)
    }

    /// [`Compiled::run_batch`] into output slices the caller owns (no allocation per call, so
    /// that threads can each fill their part of the same columns): the outputs say how many
    /// rows; every input the code reads has that many values, a uniform at least one, and
    /// inputs it does not read may be shorter (they read as 0).
    pub fn run_batch_into(
        &self,
        calc: &mut Calc,
        inputs: &[&[f64]],
        outputs: &mut [&mut [f64]],
    ) -> Result<(), Fatal> {
        self.run_batch_rows(calc, inputs, outputs)
            .map_err(|e| e.error)
    }

    /// [`Compiled::run_batch_into`], saying on a fatal error at which row it stopped (the
    /// outputs of that row from the failing one on hold no particular values).
    pub fn run_batch_rows(
        &self,
        calc: &mut Calc,
        inputs: &[&[f64]],
        outputs: &mut [&mut [f64]],
    ) -> Result<(), BatchError> {
        let (f, rows) = self.checked(calc, inputs, outputs)?;
        if rows == 0 {
            // Nothing to compute (and a uniform, read before the loop, may have no value).
            return Ok(());
        }
        let code = self.for_rows(calc);
        if !std::ptr::eq(code, self) {
            return code.run_batch_rows(calc, inputs, outputs);
        }
        // Zeros for the short columns: up to [`ZEROS`] rows without allocating.
        let mut owned = Vec::new();
        let cols = self.column_table(inputs, rows, &mut owned);
        let outs: Vec<*mut f64> = outputs.iter_mut().map(|o| o.as_mut_ptr()).collect();
        self.run_rows(f, calc, (&cols, &outs), rows)
    }

    /// The batch's code and the number of rows (the outputs', or the inputs'), once the
    /// call is checked: code compiled for batches and still current, as many output columns
    /// as outputs, and columns of the lengths the rows need.
    fn checked(
        &self,
        calc: &Calc,
        inputs: &[&[f64]],
        outputs: &[&mut [f64]],
    ) -> Result<(BatchFn, usize), BatchError> {
        let usage = |m: &str| BatchError {
            row: 0,
            outputs: 0,
            error: Fatal::runtime(m),
        };
        let Some(f) = self.batch else {
            return Err(usage("radcal: this code was not compiled for batches"));
        };
        if !self.is_current(calc) {
            return Err(usage(
                "radcal: the definitions changed since this code was compiled",
            ));
        }
        let want = self.outputs.len() + usize::from(self.errno_column);
        // The outputs say how many rows (the inputs may all be uniforms).
        let rows = outputs
            .first()
            .map(|o| o.len())
            .or(self.rows(inputs))
            .unwrap_or(0);
        let bad = |(k, c): (usize, &&[f64])| {
            if self.is_uniform(k) {
                rows > 0 && c.is_empty() && self.reads(k)
            } else {
                c.len() != rows && self.reads(k)
            }
        };
        if outputs.len() != want
            || outputs.iter().any(|o| o.len() != rows)
            || inputs.iter().enumerate().any(bad)
        {
            return Err(usage(&format!(
                "radcal: {} output columns for {want} outputs, or columns of unequal lengths",
                outputs.len(),
            )));
        }
        Ok((f, rows))
    }

    /// The column table of a batch of `rows` rows over `inputs`, as long as the code needs:
    /// columns past the last given read 0, as rcalc's binary input does; so do the short ones
    /// the code does not read (its interpreted parts never read them either). Those zeros are
    /// [`ZEROS`], or past its length `owned`, filled here.
    fn column_table(
        &self,
        inputs: &[&[f64]],
        rows: usize,
        owned: &mut Vec<f64>,
    ) -> Vec<*const f64> {
        let short = |k: usize, c: &[f64]| {
            if self.is_uniform(k) {
                c.is_empty()
            } else {
                c.len() < rows
            }
        };
        let zeros: &[f64] = if rows > ZEROS.len()
            && (inputs.len() < self.min_columns
                || inputs.iter().enumerate().any(|(k, c)| short(k, c)))
        {
            *owned = vec![0.0; rows];
            owned
        } else {
            &ZEROS
        };
        inputs
            .iter()
            .enumerate()
            .map(|(k, c)| {
                if short(k, c) {
                    zeros.as_ptr()
                } else {
                    c.as_ptr()
                }
            })
            .chain(std::iter::repeat(zeros.as_ptr()))
            .take(inputs.len().max(self.min_columns))
            .collect()
    }

    /// Runs the batch's code `f` over `rows` rows of the column table `cols` into the output
    /// columns `outs` (both valid for that many rows), then takes back what it left in the
    /// runtime: the calculator's state, the rows it ran and computed again, a fatal error
    /// with its row.
    fn run_rows(
        &self,
        f: BatchFn,
        calc: &mut Calc,
        (cols, outs): (&[*const f64], &[*mut f64]),
        rows: usize,
    ) -> Result<(), BatchError> {
        let mut env = ColumnsEnv {
            rt: std::ptr::null(),
            uniforms: self.uniforms.clone(),
        };
        let stack = stack_bounds(calc);
        let mut rt = batch_rt(calc, (cols, outs), stack);
        let rtp = &raw mut rt;
        env.rt = rtp;
        // SAFETY: `rtp` points to `rt`, which outlives the call.
        unsafe { (*rtp).env = std::ptr::from_mut(&mut env) };
        let n = i64::try_from(rows).unwrap_or(i64::MAX);
        // SAFETY: `f` was generated for this calculator's definitions (checked by
        // [`Compiled::checked`]), with `rows` rows of valid input and output columns behind
        // `rt`.
        let done = unsafe { f(rtp, n) };
        if self.speculative {
            use std::sync::atomic::Ordering::Relaxed;
            self.rows_run
                .fetch_add(u64::try_from(rows).unwrap_or(0), Relaxed);
            self.rows_again.fetch_add(rt.again, Relaxed);
        }
        // Flags of a row a fatal error cut short.
        settle_raised(calc, &mut rt);
        calc.errno = errno_from(rt.errno);
        calc.next_dreport = rt.next_dreport;
        calc.tick = rt.tick;
        match rt.error.take() {
            Some(e) => {
                calc.reset_after_fatal();
                Err(BatchError {
                    row: usize::try_from(done).unwrap_or(0),
                    outputs: usize::try_from(rt.output).unwrap_or(0),
                    error: e,
                })
            }
            None => Ok(()),
        }
    }

    /// How many rows a batch over `inputs` has: the length of its longest input that is not
    /// a uniform (none when all are).
    pub fn rows(&self, inputs: &[&[f64]]) -> Option<usize> {
        inputs
            .iter()
            .enumerate()
            .filter(|(k, _)| !self.is_uniform(*k))
            .map(|(_, c)| c.len())
            .max()
    }

    /// Whether input column `k` (0-based, channel k + 1) is a uniform.
    pub fn is_uniform(&self, k: usize) -> bool {
        i32::try_from(k + 1).is_ok_and(|n| self.uniforms.iter().any(|u| u.contains(&n)))
    }

    /// Whether the code reads input column `k` (0-based, channel k + 1).
    pub fn reads(&self, k: usize) -> bool {
        self.reads.get(k).copied().unwrap_or(false)
    }

    /// The output channels, in the order a batch fills its columns.
    pub fn channels(&self) -> Vec<i32> {
        self.outputs.iter().map(|o| o.0).collect()
    }

    /// How many input columns the code reads (the highest channel in it, up to 4,096).
    pub fn columns_read(&self) -> usize {
        self.min_columns
    }

    /// Whether the code reads channels past 4,096, which a batch reads from its columns if
    /// it has them and as 0 otherwise.
    pub fn reads_far_channels(&self) -> bool {
        self.far_channels
    }

    /// What is left to the interpreter, and why (one line per definition).
    pub fn fallbacks(&self) -> &[String] {
        &self.fallbacks
    }

    /// Whether this code still matches the calculator's definitions, error mode, features
    /// and optimisation.
    pub fn is_current(&self, calc: &Calc) -> bool {
        self.generation == calc.generation
            && self.host == (calc.mode, calc.features, calc.optimized)
    }

    /// Evaluates the outputs in increasing channel order, as [`Calc::chanout`] does.
    pub fn chanout(
        &self,
        calc: &mut Calc,
        env: &mut dyn Env,
        out: &mut dyn FnMut(i32, f64),
    ) -> Result<(), Fatal> {
        if !self.is_current(calc) || calc.tick == 0 || self.batch.is_some() {
            return calc.chanout(env, out);
        }
        for &(chan, f) in &self.outputs {
            let v = match f {
                Some(f) => Self::run_output(f, calc, env)?,
                None => return Err(Fatal::runtime("radcal: batch code has no per-row entry")),
            };
            out(chan, v);
        }
        Ok(())
    }

    fn run_output(f: NativeFn, calc: &mut Calc, env: &mut dyn Env) -> Result<f64, Fatal> {
        let (stack_base, stack_limit) = stack_bounds(calc);
        // One output at a time: no columns, warnings worded as they come, the host's channels.
        let mut rt = batch_rt(calc, (&[], &[]), (stack_base, stack_limit));
        (rt.cols, rt.outs, rt.quiet) = (std::ptr::null(), std::ptr::null(), 0);
        rt.env = std::ptr::from_mut(env);
        // SAFETY: `f` was generated for this calculator's current definitions (checked by the
        // caller through the generation), takes the runtime pointer and a depth, and only
        // touches `rt`, the memo table it points to, and the host through the callbacks.
        let v = unsafe { f(&raw mut rt, 0) };
        // SAFETY: the raw pointers in `rt` are dead now; use the borrow again.
        calc.errno = errno_from(rt.errno);
        calc.next_dreport = rt.next_dreport;
        match rt.error.take() {
            Some(e) => {
                calc.reset_after_fatal();
                Err(e)
            }
            None => Ok(v),
        }
    }
}
