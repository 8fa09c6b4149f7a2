//! A `transfunc` model compiled for fitting: the samples' geometry staged once into columns,
//! the model's function and its exact derivatives in the real arguments compiled by the JIT
//! into one batch over all samples.
//!
//! The program is the one [`crate::material::CalModel`] interprets, with the host's parts made
//! columns so that one compiled batch serves every iteration of a fit:
//! * `$1..$27`: the ray channels of each sample (rtrace's, as `CalModel` sets them);
//! * `$28..$31`: the light direction and the source's solid angle, `brtd`'s arguments;
//! * `$32..`: the material's real arguments, read through `arg(n)`: uniforms of the batch
//!   (one value each, see [`crate::jit::BatchOptions`]);
//! * then the columns staging computes once per sample, then the uniforms it computes once
//!   per evaluation from the reals (`transform::stage`);
//! * `NxP NyP NzP RdotP CrP CgP CbP`, which the material sets in the file's context, are
//!   those same channels.
//!
//! Geometry columns are made only for the channels a program reads. A fit's evaluation runs a
//! block of [`BLOCK_SAMPLES`] samples at a time, the blocks shared among the threads
//! ([`Staged::fold_sums`], [`Staged::fold_blocks`]); the staged values are checked against the
//! whole program at the samples where an error flag was raised ([`Staged::check_values`]).
//!
//! The outputs are `brtd(...)`, the error flag after it (a material drops a value computed
//! with an error), and for each real argument asked for, the derivative of `brtd` with
//! respect to it ([`crate::transform::autodiff`]).

mod evaluate;
mod program;
mod threads;
mod transfunc;

use program::{fill_geometry, program, reals_in_range, write_geometry};
use threads::*;

use transfunc::{Block, NONE, Transfunc, assemble, lit_behind, transmission_moments};
pub use transfunc::{MOMENTS, Sums};

use crate::calc::env::Channels;
use crate::calc::{Calc, Fatal};
use crate::host::Host;
use crate::jit::{BatchOptions, Compiled, JitError};
use crate::material::xform::FIXED_CHANNELS;
use crate::material::{
    FuncKind, Geometry, PRELUDE, RayChannel, Xf, context_of, dot, facing, ray_channel_kind,
    ray_channel_value,
};
use crate::transform::autodiff::{DiffError, Differ};
use crate::util::crew::Crew;

/// First channel of the light direction.
const LIGHT: i32 = 28;
/// First channel of the real arguments.
const REALS: i32 = 32;
/// Samples from which an evaluation is split over the machine's threads.
const PARALLEL_ROWS: usize = 8192;
/// Samples per block of a fit's evaluation ([`Staged::fold_sums`], [`Staged::fold_blocks`]):
/// small enough for a block's columns to stay in the cache.
pub const BLOCK_SAMPLES: usize = 1024;

/// What [`Staged::fold_blocks`] does with a block: its range of samples, the values, one
/// column of derivatives per real.
pub type BlockFn<'a, T> = dyn Fn(std::ops::Range<usize>, &[f64], &[&mut [f64]]) -> T + Sync + 'a;

/// A compiled model over a fixed set of samples.
pub struct Staged {
    calc: Calc,
    code: Compiled,
    /// The model's program as it is (no staging), for [`Staged::check`], and its code,
    /// compiled on first need (an error: it cannot be compiled).
    exact_calc: Calc,
    exact: Option<Result<Compiled, JitError>>,
    /// The samples at which the first program (the columns computed once) raised an error
    /// flag, in increasing order.
    hoist_flags: Vec<usize>,
    /// Where the last evaluation raised error flags.
    flagged: Option<Flagged>,
    /// Whether every sample's geometry is finite (else every sample is checked).
    finite: bool,
    /// Input columns: 31 of geometry (those no program reads left empty), one per real
    /// argument, the staged ones, then one per lifted uniform (one value each).
    cols: Vec<Vec<f64>>,
    /// Output columns: the function, its derivatives, the error flag (empty until an
    /// evaluation that needs whole columns).
    outs: Vec<Vec<f64>>,
    /// The real arguments (0-based) whose derivatives are compiled, in output order (those
    /// asked for that are not zero everywhere).
    derivs: Vec<usize>,
    /// Per sample: the cosine between the light and the normal the viewer sees.
    cos_light: Vec<f64>,
    /// Per block of [`BLOCK_SAMPLES`] samples: whether all are lit from the viewer's far side
    /// ([`Transfunc::transmission_only`]).
    behind: Vec<bool>,
    nreals: usize,
    /// The material type whose arithmetic turns the function's value into the BSDF.
    kind: FuncKind,
    /// The inverse of the material's transform: the geometry columns are in its frame.
    xf: Xf,
    /// How many columns the staging computed once.
    staged: usize,
    /// Copies of `calc` for the other threads of an evaluation, and those threads.
    forks: Vec<Calc>,
    crew: Option<Crew>,
    /// The function's value alone (no derivatives), made on first use, with its calculators.
    values: Option<(Compiled, Vec<Calc>)>,
    /// What the reals alone determine, as outputs: the last columns, once per evaluation.
    uniform_calc: Option<Calc>,
    /// The channels of `code` that are uniforms.
    uniforms: Vec<std::ops::Range<i32>>,
}

/// Why a model cannot be compiled for the staged fit (the fit then runs it whole, or
/// interpreted, and says why).
#[derive(Debug, Clone, PartialEq)]
pub enum StageError {
    /// The model's program does not load.
    Program(Fatal),
    /// `arg()` with an index computed at run time (it cannot be checked against the reals).
    ComputedArg,
    /// The model reads a real argument (1-based) past those the material gives (how many).
    RealBeyond(i32, usize),
    /// The JIT could not compile a program.
    Jit(JitError),
    /// The derivative of the function (its name) in a real cannot be made.
    Derivative(String, DiffError),
    /// A compiling thread stopped (the code generator panicked).
    Thread,
    /// The first program's run over the samples failed.
    Samples(Fatal),
    /// More outputs or columns than a channel number holds.
    TooMany,
    /// The light cosines given are not those of the samples.
    Lights,
    /// A transform, and a model that reads the ray channels it changes for every sample
    /// alike (the point, the distance, the scale, the frame's axes).
    Transform,
}

impl std::fmt::Display for StageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StageError::Program(e) | StageError::Samples(e) => write!(f, "{e}"),
            StageError::ComputedArg => f.write_str("arg() with a computed index"),
            StageError::RealBeyond(k, n) => {
                write!(
                    f,
                    "the model reads real argument {k}, the material gives {n}"
                )
            }
            StageError::Jit(e) => write!(f, "{e}"),
            StageError::Derivative(func, e) => write!(f, "{func}(): {e}"),
            StageError::Thread => f.write_str("radcal: a compiling thread failed"),
            StageError::TooMany => f.write_str("more outputs than channel numbers"),
            StageError::Lights => {
                f.write_str("radcal: the light cosines are not those of the samples")
            }
            StageError::Transform => f.write_str(
                "a transform, and the model reads the ray's point, distance, scale or frame",
            ),
        }
    }
}

impl std::error::Error for StageError {}

impl From<JitError> for StageError {
    fn from(e: JitError) -> StageError {
        StageError::Jit(e)
    }
}

/// A channel number from a count, or [`StageError::TooMany`].
fn channel(k: usize) -> Result<i32, StageError> {
    i32::try_from(k).map_err(|_| StageError::TooMany)
}

/// A model to compile for staging (see [`Staged::new`]): the `.cal` text, named `name`, its
/// function `func` of `nreals` reals (`A1`...), the reals it is differentiated in, whether
/// its calls are expanded and what the reals do not change computed once per sample.
#[derive(Debug, Clone, Copy)]
pub struct Spec<'a> {
    /// The `.cal` file's name (its context, as rtrace names it).
    pub name: &'a str,
    /// The `.cal` file's text.
    pub text: &'a str,
    /// The material's function, called as `func(lx, ly, lz, omega)`.
    pub func: &'a str,
    /// The material type that calls it.
    pub kind: FuncKind,
    /// The inverse of the material's transform (world into the function's frame).
    pub xf: Xf,
    /// How many reals the material has (`A1`...).
    pub nreals: usize,
    /// The reals (0-based) the derivatives are taken in.
    pub derivs: &'a [usize],
    /// Whether calls are expanded and what the reals do not change is computed once per
    /// sample (off: the whole function at every evaluation).
    pub stage: bool,
}

/// A model compiled for staging, before it meets its samples ([`Staged::prepare_beside`]): what
/// does not need the samples' geometry, so that it can be made while the geometry is.
pub struct Prepared {
    calc: Calc,
    code: Compiled,
    exact_calc: Calc,
    /// The first program (the columns computed once per sample) and its code.
    first: Option<(Calc, Compiled)>,
    /// Input columns made so far (geometry, reals), and how many the first program adds.
    cols: Vec<Vec<f64>>,
    staged: usize,
    derivs: Vec<usize>,
    nreals: usize,
    kind: FuncKind,
    xf: Xf,
    uniform_calc: Option<Calc>,
    uniforms: Vec<std::ops::Range<i32>>,
}

impl std::fmt::Debug for Staged {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Staged")
            .field("samples", &self.cos_light.len())
            .field("derivs", &self.derivs)
            .finish_non_exhaustive()
    }
}

/// Where an evaluation raised error flags: at the reals `reals`, the samples `rows` (in
/// increasing order), or, with `all`, anywhere (a uniform computed from the reals raised one).
#[derive(Debug, Clone)]
struct Flagged {
    reals: Vec<u64>,
    rows: Vec<usize>,
    all: bool,
}

fn bits(reals: &[f64]) -> Vec<u64> {
    reals.iter().map(|x| x.to_bits()).collect()
}

/// Values and derivatives of the grey BTDF at every sample.
#[derive(Debug, Clone, Default)]
pub struct Evaluation {
    /// The grey BTDF at each sample.
    pub values: Vec<f64>,
    /// `jacobian[j][k]`: ∂BTDF_k / ∂A_(derivs\[j\]+1).
    pub jacobian: Vec<Vec<f64>>,
}

/// Per sample, the cosine between the light and the normal the viewer sees; and whether
/// every sample's geometry is finite.
#[derive(Debug, Clone)]
pub struct Lights {
    cos: Vec<f64>,
    finite: bool,
}

impl Lights {
    /// The lights of the samples `geometry`.
    pub fn of(geometry: &[Geometry]) -> Lights {
        let mut finite = true;
        let cos = geometry
            .iter()
            .map(|g| {
                finite &= g
                    .normal
                    .iter()
                    .chain(&g.light)
                    .chain(&g.view)
                    .all(|x| x.is_finite())
                    && g.omega.is_finite();
                dot(facing(g), g.light)
            })
            .collect();
        Lights { cos, finite }
    }
}

impl Staged {
    /// Compiles `func` of the file `name` (text `text`) for `nreals` real arguments over the
    /// samples `geometry`, with the derivatives in the reals listed in `derivs` (0-based);
    /// `stage`: whether to compute what the reals do not change once per sample.
    /// An error says why the model cannot be compiled (the caller then interprets it).
    ///
    /// The function's calls are expanded and what does not depend on the reals is computed
    /// here, once per sample (`transform::stage`); where the expansion is not possible (a
    /// recursive function, a function passed as an argument), the whole function runs at every
    /// evaluation, with derivatives through tangent functions.
    pub fn new(
        name: &str,
        text: &str,
        func: &str,
        nreals: usize,
        geometry: &[Geometry],
        derivs: &[usize],
        stage: bool,
    ) -> Result<Staged, StageError> {
        let model = Spec {
            name,
            text,
            func,
            kind: FuncKind::Transfunc,
            xf: Xf::IDENTITY,
            nreals,
            derivs,
            stage,
        };
        Staged::of(&model, geometry)
    }

    /// [`Staged::new`] for the model `model` (of any material type) over the samples
    /// `geometry`.
    pub fn of(model: &Spec<'_>, geometry: &[Geometry]) -> Result<Staged, StageError> {
        let prepared = Staged::prepare_beside(model, (|| (), || ())).0?;
        prepared.finish(geometry, Lights::of(geometry))
    }

    /// [`Staged::new`] up to the samples (the programs staged and compiled, the two at once,
    /// on two threads), and a caller's work that the samples need (their geometries, say)
    /// done meanwhile, so that two threads, not three, share the machine's cores: `side` on
    /// the thread that compiles the program computed once per sample, before it; `mine` on
    /// this thread, after the main program's compilation.
    pub fn prepare_beside<S: Send, M>(
        model: &Spec<'_>,
        (side, mine): (impl FnOnce() -> S + Send, impl FnOnce() -> M),
    ) -> (Result<Prepared, StageError>, S, M) {
        std::thread::scope(|s| {
            let (tx, rx) = std::sync::mpsc::channel::<(Calc, BatchOptions)>();
            let helper = s.spawn(move || {
                let made = side();
                // The first program, if staging made one (the sender goes without one).
                let first = rx.recv().ok().map(|(fc, opts)| {
                    // A panic in the compiler is an error (as it was when this compiling
                    // thread was joined), and the samples made above are kept.
                    let compiled = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        Compiled::batch_with(&fc, opts).map_err(StageError::Jit)
                    }));
                    let code = compiled.unwrap_or(Err(StageError::Thread));
                    (fc, code)
                });
                (made, first)
            });
            let prepared = Staged::compile(model, tx);
            let done = mine();
            let (made, first) = helper
                .join()
                .unwrap_or_else(|e| std::panic::resume_unwind(e));
            // The main program's errors first, then the first program's.
            let prepared = prepared.and_then(|(mut p, sent)| {
                if sent {
                    match first {
                        Some((fc, Ok(code))) => p.first = Some((fc, code)),
                        Some((_, Err(e))) => return Err(e),
                        None => return Err(StageError::Thread),
                    }
                }
                Ok(p)
            });
            (prepared, made, done)
        })
    }

    /// [`Staged::prepare_beside`]'s programs on this thread but for the first, which goes to
    /// `first` to be compiled (the Prepared's `first` is left empty): whether it went.
    fn compile(
        model: &Spec<'_>,
        first: std::sync::mpsc::Sender<(Calc, BatchOptions)>,
    ) -> Result<(Prepared, bool), StageError> {
        let Spec {
            name,
            text,
            func,
            kind,
            xf,
            nreals,
            derivs,
            stage,
        } = *model;
        let last_real = REALS + channel(nreals)?;
        // The reals are uniforms: one value, which every sample reads.
        let options = |errno_column, more: Option<std::ops::Range<i32>>| BatchOptions {
            errno_column,
            uniforms: std::iter::once(REALS..last_real).chain(more).collect(),
            // The program computed once per sample: its rows share their incidence.
            reuse_calls: !errno_column,
            ..BatchOptions::default()
        };
        let jit = |calc: &Calc, errno_column, more: Option<std::ops::Range<i32>>| {
            Compiled::batch_with(calc, options(errno_column, more)).map_err(StageError::Jit)
        };
        let exact_calc = program(name, text, func, nreals)?;
        reals_in_range(&exact_calc, nreals)?;
        let mut calc = exact_calc.fork();
        // Geometry columns are made for the channels some program reads, the others left empty.
        let mut cols = vec![Vec::new(); 31];
        cols.extend((0..nreals).map(|_| vec![0.0]));
        let params: Vec<i32> = (0..nreals).map(real_channel).collect();
        let body = calc.module.outputs[0].body;
        let inlined = if stage {
            crate::transform::stage::inline(&mut calc, body, &[], 0)
        } else {
            Err("staging off".to_owned())
        };
        let mut uniforms: Vec<_> = std::iter::once(REALS..last_real).collect();
        // `compiled`: the reals whose derivative is not zero everywhere: only those are
        // compiled.
        let (code, sent, staged, compiled, uniform_calc) = match inlined {
            Ok(primal) => {
                let (outputs, compiled) = expanded_derivatives(&mut calc, primal, func, derivs)?;
                let stages = Stages::new(&mut calc, &outputs, params, last_real)?;
                uniforms.push(stages.uniforms.clone());
                // The two programs compile at once, the first on the other thread.
                let sent = match stages.first {
                    Some(fc) => {
                        first
                            .send((fc, options(false, None)))
                            .map_err(|_| StageError::Thread)?;
                        true
                    }
                    None => false,
                };
                let code = jit(&calc, true, Some(stages.uniforms))?;
                (code, sent, stages.columns, compiled, stages.uniform_calc)
            }
            Err(_) => {
                let compiled = tangents(&mut calc, body, func, derivs)?;
                (jit(&calc, true, None)?, false, 0, compiled, None)
            }
        };
        let prepared = Prepared {
            calc,
            code,
            exact_calc,
            first: None,
            cols,
            staged,
            derivs: compiled,
            nreals,
            kind,
            xf,
            uniform_calc,
            uniforms,
        };
        Ok((prepared, sent))
    }
}

/// The channel of the real argument `j` (0-based).
fn real_channel(j: usize) -> i32 {
    REALS + i32::try_from(j).unwrap_or(0)
}

/// The derivatives of the expanded function `primal` (of `func`) in the reals `derivs`
/// (0-based), those not zero everywhere: the outputs to stage (`primal`, then those
/// derivatives), and the reals they are the derivatives in.
fn expanded_derivatives(
    calc: &mut Calc,
    primal: crate::ir::NodeId,
    func: &str,
    derivs: &[usize],
) -> Result<(Vec<crate::ir::NodeId>, Vec<usize>), StageError> {
    let mut outputs = vec![primal];
    let mut compiled = Vec::new();
    for &j in derivs {
        let d = Differ::new(calc, real_channel(j))
            .expanding()
            .derivative(primal)
            .map_err(|e| StageError::Derivative(func.to_owned(), e))?;
        if let Some(d) = d {
            outputs.push(d);
            compiled.push(j);
        }
    }
    Ok((outputs, compiled))
}

/// Where the function (`body`, of `func`) cannot be expanded: tangent functions on the
/// program as it is, the derivatives in the reals `derivs` (0-based) that are not zero
/// everywhere made the outputs after the function's; the reals they are the derivatives in.
fn tangents(
    calc: &mut Calc,
    body: crate::ir::NodeId,
    func: &str,
    derivs: &[usize],
) -> Result<Vec<usize>, StageError> {
    let mut compiled = Vec::new();
    for &j in derivs {
        let d = Differ::new(calc, real_channel(j))
            .derivative(body)
            .map_err(|e| StageError::Derivative(func.to_owned(), e))?;
        if let Some(d) = d {
            let chan = 2 + channel(compiled.len())?;
            calc.set_output(chan, d);
            compiled.push(j);
        }
    }
    Ok(compiled)
}

/// The programs staging makes of the function and its derivatives: the main program (in the
/// calculator's outputs), the first program (the columns computed once per sample) and the
/// uniforms' (computed once per evaluation from the reals).
struct Stages {
    /// The first program (none without columns), and how many columns it computes.
    first: Option<Calc>,
    columns: usize,
    /// The uniforms' program (none without uniforms), and their channels.
    uniform_calc: Option<Calc>,
    uniforms: std::ops::Range<i32>,
}

impl Stages {
    /// Stages `outputs` of `calc` (the reals on the channels `params`, up to `last_real`):
    /// the parts the reals do not change hoisted into columns, those the reals alone
    /// determine lifted into uniforms after them, repeats shared; `calc`'s outputs become the
    /// main program's.
    fn new(
        calc: &mut Calc,
        outputs: &[crate::ir::NodeId],
        params: Vec<i32>,
        last_real: i32,
    ) -> Result<Stages, StageError> {
        let mut stager = crate::transform::stage::Stager::new(calc, params, last_real);
        let hoisted: Vec<_> = outputs.iter().map(|&o| stager.hoist(o)).collect();
        let ubase = last_real + i32::try_from(stager.columns.len()).unwrap_or(0);
        let lifted: Vec<_> = hoisted
            .iter()
            .map(|&o| stager.lift_uniforms(o, ubase))
            .collect();
        let shared = stager.share(&lifted);
        let columns = std::mem::take(&mut stager.columns);
        let lifted_uniforms = std::mem::take(&mut stager.uniforms);
        // The first program: the hoisted subtrees, once per sample (what they repeat, once
        // per sample too).
        let columns = crate::transform::stage::Stager::new(calc, Vec::new(), 0).share(&columns);
        set_outputs(calc, &columns)?;
        let first = (!columns.is_empty()).then(|| calc.fork());
        // The uniforms, once per evaluation (the interpreter: a handful of values).
        let nu = channel(lifted_uniforms.len())?;
        let mut uniform_calc = None;
        if !lifted_uniforms.is_empty() {
            let mut u = calc.fork();
            set_outputs(&mut u, &lifted_uniforms)?;
            uniform_calc = Some(u);
        }
        set_outputs(calc, &shared)?;
        Ok(Stages {
            first,
            columns: columns.len(),
            uniform_calc,
            uniforms: ubase..ubase + nu,
        })
    }
}

/// `calc`'s outputs made `nodes`, as `$1`, `$2`...
fn set_outputs(calc: &mut Calc, nodes: &[crate::ir::NodeId]) -> Result<(), StageError> {
    calc.clear_outputs();
    for (k, &o) in nodes.iter().enumerate() {
        calc.set_output(1 + channel(k)?, o);
    }
    Ok(())
}

impl Prepared {
    /// The prepared model over the samples `geometry` (their `lights`, [`Lights::of`]): the
    /// first program run once per sample (on the evaluation's threads).
    pub fn finish(self, geometry: &[Geometry], lights: Lights) -> Result<Staged, StageError> {
        let Prepared {
            calc,
            code,
            exact_calc,
            first,
            mut cols,
            staged,
            derivs,
            nreals,
            kind,
            xf,
            uniform_calc,
            uniforms,
        } = self;
        if lights.cos.len() != geometry.len() {
            return Err(StageError::Lights);
        }
        // Under a transform, the channels the columns hold the same for every sample are
        // the transform's: such a model is interpreted, which sets them.
        if !xf.is_identity() {
            let fixed = |c: &Compiled| FIXED_CHANNELS.iter().any(|&k| c.reads(k));
            if fixed(&code) || first.as_ref().is_some_and(|(_, f)| fixed(f)) {
                return Err(StageError::Transform);
            }
        }
        // The geometry as the function sees it (the light cosines stay the world's).
        let framed = in_frame(geometry, &xf);
        let geometry = &framed[..];
        let Lights {
            cos: cos_light,
            finite,
        } = lights;
        let mut hoist_flags = Vec::new();
        // The threads of every evaluation over enough samples, from the first program on.
        let crew = (geometry.len() >= PARALLEL_ROWS && threads() > 1).then(|| {
            // The evaluations' threads have the stack this thread's calculators may use.
            Crew::with_stack(threads() - 1, calc.stack_budget + crate::calc::STACK_SLACK)
        });
        if let Some((mut fc, first)) = first {
            let mut out = vec![Vec::new(); staged];
            let mut forks: Vec<Calc> = if geometry.len() >= PARALLEL_ROWS {
                (1..threads()).map(|_| fc.fork()).collect()
            } else {
                Vec::new()
            };
            let inputs: Vec<&[f64]> = cols.iter().map(Vec::as_slice).collect();
            let calcs = std::iter::once(&mut fc).chain(forks.iter_mut()).collect();
            let n = geometry.len();
            hoist_flags = run_parallel(
                &first,
                crew.as_ref(),
                calcs,
                &inputs,
                &mut out,
                n,
                Some(geometry),
            )
            .map_err(StageError::Samples)?;
            cols.extend(out);
        }
        // The lifted uniforms' columns, one value each (see `set_reals`).
        let lifted = uniform_calc.as_ref().map_or(0, |u| u.module.outputs.len());
        cols.extend((0..lifted).map(|_| vec![0.0]));
        fill_geometry(&mut cols, geometry, &code);
        // Made by the first evaluation that needs whole columns.
        let outs = vec![Vec::new(); 2 + derivs.len()];
        let forks = if geometry.len() >= PARALLEL_ROWS {
            (1..threads()).map(|_| calc.fork()).collect()
        } else {
            Vec::new()
        };
        Ok(Staged {
            calc,
            code,
            exact_calc,
            exact: None,
            hoist_flags,
            flagged: None,
            finite,
            cols,
            outs,
            derivs,
            behind: cos_light.chunks(BLOCK_SAMPLES).map(lit_behind).collect(),
            cos_light,
            nreals,
            kind,
            xf,
            staged,
            forks,
            crew,
            values: None,
            uniform_calc,
            uniforms,
        })
    }
}

/// The samples `geometry` in the frame of the inverse transform `xf` (borrowed for none).
pub(super) fn in_frame<'g>(geometry: &'g [Geometry], xf: &Xf) -> std::borrow::Cow<'g, [Geometry]> {
    if xf.is_identity() {
        std::borrow::Cow::Borrowed(geometry)
    } else {
        std::borrow::Cow::Owned(geometry.iter().map(|g| xf.geometry(g)).collect())
    }
}

/// How many threads an evaluation uses.
fn threads() -> usize {
    crate::util::crew::cores().min(8)
}
