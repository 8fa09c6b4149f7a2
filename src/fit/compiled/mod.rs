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
//!   per evaluation from the reals ([`crate::transform::stage`]);
//! * `NxP NyP NzP RdotP CrP CgP CbP`, which the material sets in the file's context, are
//!   those same channels.
//!
//! Geometry columns are made only for the channels a program reads. A fit's evaluation runs a
//! block of [`BLOCK`] samples at a time, the blocks shared among the threads
//! ([`Staged::fold_sums`], [`Staged::fold_blocks`]); the staged values are checked against the
//! whole program at the samples where an error flag was raised ([`Staged::check_values`]).
//!
//! The outputs are `brtd(...)`, the error flag after it (a material drops a value computed
//! with an error), and for each real argument asked for, the derivative of `brtd` with
//! respect to it ([`crate::transform::autodiff`]).

mod transfunc;

use transfunc::{Block, NONE, Transfunc, assemble, lit_behind, transmission_moments};
pub use transfunc::{MOMENTS, Sums};

use crate::calc::env::Channels;
use crate::calc::{Calc, Fatal};
use crate::host::Host;
use crate::jit::{BatchOptions, Compiled};
use crate::material::{
    Geometry, PRELUDE, RayChannel, context_of, dot, facing, ray_channel_kind, ray_channel_value,
};
use crate::transform::autodiff::Differ;
use crate::util::crew::Crew;

/// First channel of the light direction.
const LIGHT: i32 = 28;
/// First channel of the real arguments.
const REALS: i32 = 32;
/// Samples from which an evaluation is split over the machine's threads.
const PARALLEL_ROWS: usize = 8192;
/// Samples per block of a fit's evaluation ([`Staged::fold_sums`], [`Staged::fold_blocks`]):
/// small enough for a block's columns to stay in the cache.
pub const BLOCK: usize = 1024;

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
    exact: Option<Result<Compiled, String>>,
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
    /// Per block of [`BLOCK`] samples: whether all are lit from the viewer's far side
    /// ([`Transfunc::transmission_only`]).
    behind: Vec<bool>,
    nreals: usize,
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

/// A model to compile for staging (see [`Staged::new`]): the `.cal` text, named `name`, its
/// function `func` of `nreals` reals (`A1`...), the reals it is differentiated in, whether
/// its calls are expanded and what the reals do not change computed once per sample.
#[derive(Debug, Clone, Copy)]
pub struct Model<'a> {
    pub name: &'a str,
    pub text: &'a str,
    pub func: &'a str,
    pub nreals: usize,
    pub derivs: &'a [usize],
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
    pub values: Vec<f64>,
    /// `jacobian[j][k]`: ∂BTDF_k / ∂A_(derivs[j]+1).
    pub jacobian: Vec<Vec<f64>>,
}

/// The model's program: the prelude, the file in its context, the material's variables,
/// and `$1 = func(light, ω)`.
fn program(name: &str, text: &str, func: &str, nreals: usize) -> Result<Calc, String> {
    let mut calc = Calc::new(Host::Rtrace);
    calc.features.outchan = true;
    calc.varset(
        "PI",
        crate::syntax::ast::DefKind::Const,
        std::f64::consts::PI,
    );
    let mut env = Channels::default();
    let reals: Vec<String> = (0..nreals)
        .map(|k| format!("${}", REALS + i32::try_from(k).unwrap_or(0)))
        .collect();
    let arg = if reals.is_empty() {
        "arg(n) = 0;".to_owned()
    } else {
        format!("arg(n) = select(n, {});", reals.join(", "))
    };
    let err = |e: Fatal| e.to_string();
    calc.load(Some("arg"), &arg, &mut env).map_err(err)?;
    calc.load(Some("prelude.cal"), PRELUDE, &mut env)
        .map_err(err)?;
    calc.optimize();
    let context = context_of(name);
    calc.context.clone_from(&context);
    calc.load(Some(name), text, &mut env).map_err(err)?;
    let real = |k: usize| reals.get(k).cloned().unwrap_or_else(|| "0".into());
    let host = format!(
        "NxP = $4; NyP = $5; NzP = $6; RdotP = $11; CrP = {}; CgP = {}; CbP = {};",
        real(0),
        real(1),
        real(2)
    );
    calc.load(Some("material"), &host, &mut env).map_err(err)?;
    calc.context.clear();
    let call = format!("$1 = {func}{context}($28, $29, $30, $31);");
    calc.load(Some("call"), &call, &mut env).map_err(err)?;
    Ok(calc)
}

/// Whether the function reads only real arguments the material gives, by constant index:
/// `arg(k)` past them is a fatal error in rtrace, which only the interpreter reports in its
/// words, and a computed index cannot be checked here.
fn reals_in_range(calc: &Calc, nreals: usize) -> Result<(), String> {
    use crate::ir::{Callee, Node};
    let m = &calc.module;
    let arg = m.lookup_exact("arg");
    let mut seen = std::collections::HashSet::new();
    let mut work: Vec<crate::ir::NodeId> = m.outputs.iter().map(|o| o.body).collect();
    while let Some(n) = work.pop() {
        if !seen.insert(n) {
            continue;
        }
        match m.node(n) {
            Node::Call {
                func: Callee::Var(v),
                args,
            } if Some(v) == arg => {
                let k = match m.item(args, 0).map(|a| m.node(a)) {
                    Some(Node::Num(x)) => crate::calc::library::c_int(x + 0.5),
                    _ => return Err("arg() with a computed index".into()),
                };
                if usize::try_from(k).map_or(true, |k| k > nreals) {
                    return Err(format!(
                        "the model reads real argument {k}, the material gives {nreals}"
                    ));
                }
            }
            Node::Var(v)
            | Node::Call {
                func: Callee::Var(v),
                ..
            } => {
                if let Some(d) = m.top(v) {
                    work.push(m.def(d).body);
                }
            }
            _ => {}
        }
        work.extend(m.kids(n));
    }
    Ok(())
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

/// Makes the geometry columns (`$1..$31`) that `code` reads and `cols` lacks.
fn fill_geometry(cols: &mut [Vec<f64>], geometry: &[Geometry], code: &Compiled) {
    let want: Vec<usize> = (0..31)
        .filter(|&k| code.reads(k) && cols[k].len() != geometry.len())
        .collect();
    write_geometry(cols, geometry, &want);
}

/// Writes the geometry columns `want` (0-based, of `$1..$31`) of the samples `geometry`
/// into `cols`, a few samples at a time (so that they stay in the cache while each column
/// takes its values).
fn write_geometry(cols: &mut [Vec<f64>], geometry: &[Geometry], want: &[usize]) {
    const CHUNK: usize = 64;
    for &k in want {
        cols[k].clear();
        cols[k].reserve(geometry.len());
    }
    let light = usize::try_from(LIGHT - 1).unwrap_or(27);
    let normal = want.iter().any(|&k| {
        k < light
            && matches!(
                ray_channel_kind(k),
                RayChannel::Normal(_) | RayChannel::RdotP
            )
    });
    // The normals on the viewer's side of a chunk, if a channel needs them.
    let mut normals = [[0.0; 3]; CHUNK];
    for chunk in geometry.chunks(CHUNK) {
        if normal {
            for (n, g) in normals.iter_mut().zip(chunk) {
                *n = facing(g);
            }
        }
        let normals = &normals[..chunk.len()];
        for &k in want {
            let c = &mut cols[k];
            // rtrace's ray channels, then brtd's arguments; one loop per kind of channel,
            // that kind's value inlined in it.
            let kind = match k.checked_sub(light) {
                None => ray_channel_kind(k),
                Some(3) => {
                    c.extend(chunk.iter().map(|g| g.omega));
                    continue;
                }
                Some(i) if i < 3 => {
                    c.extend(chunk.iter().map(|g| g.light[i]));
                    continue;
                }
                Some(_) => RayChannel::Fixed(0.0),
            };
            let along = |c: &mut Vec<f64>, kind| {
                c.extend(
                    chunk
                        .iter()
                        .zip(normals)
                        .map(|(g, &n)| ray_channel_value(kind, g, n)),
                );
            };
            match kind {
                RayChannel::Fixed(v) => c.resize(c.len() + chunk.len(), v),
                RayChannel::View(i) => c.extend(chunk.iter().map(|g| g.view[i])),
                RayChannel::Normal(i) => along(c, RayChannel::Normal(i)),
                RayChannel::RdotP => along(c, RayChannel::RdotP),
            }
        }
    }
}

impl Staged {
    /// Compiles `func` of the file `name` (text `text`) for `nreals` real arguments over the
    /// samples `geometry`, with the derivatives in the reals listed in `derivs` (0-based);
    /// `stage`: whether to compute what the reals do not change once per sample.
    /// An error says why the model cannot be compiled (the caller then interprets it).
    ///
    /// The function's calls are expanded and what does not depend on the reals is computed
    /// here, once per sample ([`crate::transform::stage`]); where the expansion is not possible (a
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
    ) -> Result<Staged, String> {
        let model = Model {
            name,
            text,
            func,
            nreals,
            derivs,
            stage,
        };
        let prepared = Staged::prepare_beside(&model, (|| (), || ())).0?;
        prepared.finish(geometry, Lights::of(geometry))
    }

    /// [`Staged::new`] up to the samples (the programs staged and compiled, the two at once,
    /// on two threads), and a caller's work that the samples need (their geometries, say)
    /// done meanwhile, so that two threads, not three, share the machine's cores: `side` on
    /// the thread that compiles the program computed once per sample, before it; `mine` on
    /// this thread, after the main program's compilation.
    pub fn prepare_beside<S: Send, M>(
        model: &Model<'_>,
        (side, mine): (impl FnOnce() -> S + Send, impl FnOnce() -> M),
    ) -> (Result<Prepared, String>, S, M) {
        std::thread::scope(|s| {
            let (tx, rx) = std::sync::mpsc::channel::<(Calc, BatchOptions)>();
            let helper = s.spawn(move || {
                let made = side();
                // The first program, if staging made one (the sender goes without one).
                let first = rx.recv().ok().map(|(fc, opts)| {
                    // A panic in the compiler is an error (as it was when this compiling
                    // thread was joined), and the samples made above are kept.
                    let compiled = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        Compiled::batch_with(&fc, opts).map_err(|e| e.to_string())
                    }));
                    let code =
                        compiled.unwrap_or_else(|_| Err("radcal: the compiler failed".into()));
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
                        None => return Err("radcal: a compiling thread failed".into()),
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
        model: &Model<'_>,
        first: std::sync::mpsc::Sender<(Calc, BatchOptions)>,
    ) -> Result<(Prepared, bool), String> {
        let Model {
            name,
            text,
            func,
            nreals,
            derivs,
            stage,
        } = *model;
        let last_real = REALS + i32::try_from(nreals).map_err(|e| e.to_string())?;
        // The reals are uniforms: one value, which every sample reads.
        let options = |errno_column, more: Option<std::ops::Range<i32>>| BatchOptions {
            errno_column,
            uniforms: std::iter::once(REALS..last_real).chain(more).collect(),
            // The program computed once per sample: its rows share their incidence.
            reuse_calls: !errno_column,
            ..BatchOptions::default()
        };
        let jit = |calc: &Calc, errno_column, more: Option<std::ops::Range<i32>>| {
            Compiled::batch_with(calc, options(errno_column, more)).map_err(|e| e.to_string())
        };
        let exact_calc = program(name, text, func, nreals)?;
        reals_in_range(&exact_calc, nreals)?;
        let mut calc = exact_calc.fork();
        // Geometry columns are made for the channels some program reads, the others left empty.
        let mut cols = vec![Vec::new(); 31];
        cols.extend((0..nreals).map(|_| vec![0.0]));
        let chan = |j: usize| REALS + i32::try_from(j).unwrap_or(0);
        let params: Vec<i32> = (0..nreals).map(chan).collect();
        let body = calc.module.outputs[0].body;
        let inlined = if stage {
            crate::transform::stage::inline(&mut calc, body, &[], 0)
        } else {
            Err("staging off".to_owned())
        };
        let mut uniform_calc = None;
        // The reals whose derivative is not zero everywhere: only those are compiled.
        let mut compiled = Vec::new();
        let mut uniforms: Vec<_> = std::iter::once(REALS..last_real).collect();
        let (code, sent, staged) = match inlined {
            Ok(primal) => {
                let mut outputs = vec![primal];
                for &j in derivs {
                    let d = Differ::new(&mut calc, chan(j))
                        .expanding()
                        .derivative(primal)
                        .map_err(|e| format!("{func}(): {e}"))?;
                    if let Some(d) = d {
                        outputs.push(d);
                        compiled.push(j);
                    }
                }
                let mut stager = crate::transform::stage::Stager::new(&mut calc, params, last_real);
                let hoisted: Vec<_> = outputs.iter().map(|&o| stager.hoist(o)).collect();
                let ubase = last_real + i32::try_from(stager.columns.len()).unwrap_or(0);
                let lifted: Vec<_> = hoisted
                    .iter()
                    .map(|&o| stager.lift_uniforms(o, ubase))
                    .collect();
                let shared = stager.share(&lifted);
                let columns = std::mem::take(&mut stager.columns);
                let lifted_uniforms = std::mem::take(&mut stager.uniforms);
                // The first program: the hoisted subtrees, once per sample (what they repeat,
                // once per sample too).
                let columns =
                    crate::transform::stage::Stager::new(&mut calc, Vec::new(), 0).share(&columns);
                calc.clear_outputs();
                for (k, &c) in columns.iter().enumerate() {
                    calc.set_output(1 + i32::try_from(k).map_err(|e| e.to_string())?, c);
                }
                let first_calc = (!columns.is_empty()).then(|| calc.fork());
                // The uniforms, once per evaluation (the interpreter: a handful of values).
                let nu = i32::try_from(lifted_uniforms.len()).map_err(|e| e.to_string())?;
                if !lifted_uniforms.is_empty() {
                    let mut u = calc.fork();
                    u.clear_outputs();
                    for (k, &o) in lifted_uniforms.iter().enumerate() {
                        u.set_output(1 + i32::try_from(k).map_err(|e| e.to_string())?, o);
                    }
                    uniform_calc = Some(u);
                }
                calc.clear_outputs();
                for (k, &o) in shared.iter().enumerate() {
                    calc.set_output(1 + i32::try_from(k).map_err(|e| e.to_string())?, o);
                }
                uniforms.push(ubase..ubase + nu);
                // The two programs compile at once, the first on the other thread.
                let sent = match first_calc {
                    Some(fc) => {
                        first
                            .send((fc, options(false, None)))
                            .map_err(|_| "radcal: a compiling thread failed".to_owned())?;
                        true
                    }
                    None => false,
                };
                (
                    jit(&calc, true, Some(ubase..ubase + nu))?,
                    sent,
                    columns.len(),
                )
            }
            Err(_) => {
                // Not expandable: tangent functions on the program as it is.
                for &j in derivs {
                    let d = Differ::new(&mut calc, chan(j))
                        .derivative(body)
                        .map_err(|e| format!("{func}(): {e}"))?;
                    if let Some(d) = d {
                        let chan = 2 + i32::try_from(compiled.len()).map_err(|e| e.to_string())?;
                        calc.set_output(chan, d);
                        compiled.push(j);
                    }
                }
                (jit(&calc, true, None)?, false, 0)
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
            uniform_calc,
            uniforms,
        };
        Ok((prepared, sent))
    }
}

impl Prepared {
    /// The prepared model over the samples `geometry` (their `lights`, [`Lights::of`]): the
    /// first program run once per sample (on the evaluation's threads).
    pub fn finish(self, geometry: &[Geometry], lights: Lights) -> Result<Staged, String> {
        let Prepared {
            calc,
            code,
            exact_calc,
            first,
            mut cols,
            staged,
            derivs,
            nreals,
            uniform_calc,
            uniforms,
        } = self;
        if lights.cos.len() != geometry.len() {
            return Err("radcal: the light cosines are not those of the samples".into());
        }
        let Lights {
            cos: cos_light,
            finite,
        } = lights;
        let mut hoist_flags = Vec::new();
        // The threads of every evaluation over enough samples, from the first program on.
        let crew =
            (geometry.len() >= PARALLEL_ROWS && threads() > 1).then(|| Crew::new(threads() - 1));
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
            .map_err(|e| e.to_string())?;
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
            behind: cos_light.chunks(BLOCK).map(lit_behind).collect(),
            cos_light,
            nreals,
            staged,
            forks,
            crew,
            values: None,
            uniform_calc,
            uniforms,
        })
    }
}

impl Staged {
    /// The compiled program's outputs and the variables staging made, as `.cal`-like text.
    pub fn show(&self) -> String {
        let m = &self.calc.module;
        let mut out = String::new();
        for slot in &m.slots {
            if slot.name.starts_with("stage'")
                && let Some(&d) = slot.defs.last()
            {
                out.push_str(&format!("{} = {};\n", slot.name, m.show(m.def(d).body)));
            }
        }
        for o in &m.outputs {
            out.push_str(&format!("${} = {};\n", o.chan, m.show(o.body)));
        }
        out
    }

    /// How many per-sample columns the staging computed once (0: none, the whole function runs
    /// at every evaluation).
    pub fn staged_columns(&self) -> usize {
        self.staged
    }

    /// What the JIT left to the interpreter, and why.
    pub fn fallbacks(&self) -> &[String] {
        self.code.fallbacks()
    }

    /// The real arguments whose derivatives are compiled (0-based).
    pub fn derivs(&self) -> &[usize] {
        &self.derivs
    }

    /// Runs the compiled function over every sample: `brtd`'s value, its error flag and its
    /// derivatives.
    fn run(&mut self, reals: &[f64]) -> Result<(), Fatal> {
        self.flagged = None;
        let all = self.set_reals(reals)?;
        let inputs: Vec<&[f64]> = self.cols.iter().map(Vec::as_slice).collect();
        let calcs = std::iter::once(&mut self.calc)
            .chain(self.forks.iter_mut())
            .collect();
        let n = self.cos_light.len();
        let crew = self.crew.as_ref();
        let rows = run_parallel(&self.code, crew, calcs, &inputs, &mut self.outs, n, None)?;
        self.note_flags(reals, rows, all);
        Ok(())
    }

    /// Notes where the evaluation at `reals` raised error flags (see [`Flagged`]).
    fn note_flags(&mut self, reals: &[f64], rows: Vec<usize>, all: bool) {
        self.flagged = Some(Flagged {
            reals: bits(reals),
            rows,
            all,
        });
    }

    /// The real arguments' columns (uniforms): `reals`; and the uniforms computed from them.
    /// Whether computing those raised an error flag.
    fn set_reals(&mut self, reals: &[f64]) -> Result<bool, Fatal> {
        // A real that is not finite, where a `select` gave way to its channel, is a flag the
        // staged code does not raise (see crate::transform::stage): every sample is checked then.
        let odd = reals.iter().any(|x| !x.is_finite());
        for k in 0..self.nreals {
            self.cols[31 + k][0] = reals.get(k).copied().unwrap_or(0.0);
        }
        if let Some(u) = &mut self.uniform_calc {
            let mut chans = vec![0.0; 31];
            chans.extend((0..self.nreals).map(|k| reals.get(k).copied().unwrap_or(0.0)));
            let mut env = Channels(chans);
            u.thaw();
            u.advance();
            let first = self.cols.len() - u.module.outputs.len();
            let cols = &mut self.cols[first..];
            let flags = u.flags;
            u.chanout(&mut env, &mut |chan, v| {
                if let Some(c) = usize::try_from(chan - 1).ok().and_then(|i| cols.get_mut(i)) {
                    c[0] = v;
                }
            })?;
            return Ok(odd || u.flags != flags);
        }
        Ok(odd)
    }

    /// The grey BSDF rtrace renders at each sample (the BTDF, or the BRDF with the light on
    /// the viewer's side) for the real arguments `reals` (m_brdf.c's
    /// transfunc arithmetic, as [`crate::material::CalModel::bsdf`]), and its derivatives in the
    /// reals (`wanted`, 0-based): exact, through the compiled derivatives of the function.
    pub fn evaluate(&mut self, reals: &[f64], wanted: &[usize]) -> Result<Evaluation, Fatal> {
        let n = self.cos_light.len();
        let mut out = Evaluation {
            values: vec![0.0; n],
            jacobian: vec![vec![0.0; n]; wanted.len()],
        };
        let mut jacobian: Vec<&mut [f64]> = out.jacobian.iter_mut().map(|c| &mut c[..]).collect();
        self.evaluate_into(reals, wanted, &mut out.values, &mut jacobian)?;
        Ok(out)
    }

    /// [`Staged::evaluate`] into the caller's columns: `values` (one per sample) and
    /// `jacobian` (one column per real in `wanted`, each one per sample).
    pub fn evaluate_into(
        &mut self,
        reals: &[f64],
        wanted: &[usize],
        values: &mut [f64],
        jacobian: &mut [&mut [f64]],
    ) -> Result<(), Fatal> {
        self.run(reals)?;
        assemble(
            reals,
            &self.cos_light,
            &self.outs.iter().map(Vec::as_slice).collect::<Vec<_>>(),
            &self.derivs,
            wanted,
            values,
            jacobian,
        );
        Ok(())
    }

    /// The grey BSDF and its derivatives in the reals `wanted` (as [`Staged::evaluate`]),
    /// a block of [`BLOCK`] samples at a time, each block handed to `f` (its range of
    /// samples, the values, one column of derivatives per real) while it is still in the
    /// cache: what `f` returns, in block order. The blocks are shared among the threads, and
    /// their order is kept, so that sums over the results do not depend on how many ran.
    pub fn fold_blocks<T: Send>(
        &mut self,
        reals: &[f64],
        wanted: &[usize],
        f: &BlockFn<'_, T>,
    ) -> Result<Vec<T>, Fatal> {
        self.fold_outputs(reals, &mut [], &|range, outs, cos_light, derivs, _| {
            let m = range.len();
            let mut values = vec![0.0; m];
            let mut jac = vec![vec![0.0; m]; wanted.len()];
            let mut j: Vec<&mut [f64]> = jac.iter_mut().map(|c| &mut c[..]).collect();
            assemble(reals, cos_light, outs, derivs, wanted, &mut values, &mut j);
            f(range, &values, &j)
        })
    }

    /// The least-squares sums of the residuals w_k·(d_k − BSDF_k) ([`Sums`], with their
    /// derivatives in the reals `wanted`), and the BSDF into `values`: `data`, `weights` and
    /// `values` one per sample. The Jacobian is never formed: a block of [`BLOCK`] samples at
    /// a time, per case of the transfunc arithmetic, the weighted moments of the lobe and its
    /// compiled derivatives, added in block order (so the result does not depend on the
    /// threads), of which JᵀJ and Jᵀr are sums. None where the function has more compiled
    /// derivatives than [`MOMENTS`] takes (then use [`Staged::fold_blocks`]).
    pub fn fold_sums(
        &mut self,
        reals: &[f64],
        wanted: &[usize],
        data: &[f64],
        weights: &[f64],
        values: &mut [f64],
    ) -> Result<Option<Sums>, Fatal> {
        let n = self.cos_light.len();
        if self.derivs.len() > MOMENTS || data.len() != n || weights.len() != n || values.len() != n
        {
            return Ok(None);
        }
        let tf = Transfunc::new(reals);
        let coef = tf.coefficients(&self.derivs, wanted);
        let behind = self.behind.clone();
        let parts =
            self.fold_outputs(reals, values, &|range, outs, cos_light, derivs, values| {
                let m = range.len();
                let flags = (outs[0], outs[derivs.len() + 1]);
                let dv = &outs[1..=derivs.len()];
                if tf.transmits_behind(behind.get(range.start / BLOCK) == Some(&true)) {
                    let dw = (&data[range.clone()], &weights[range]);
                    return match derivs.len() {
                        0 => transmission_moments::<2>(&tf, flags, dv, dw, values),
                        1 => transmission_moments::<3>(&tf, flags, dv, dw, values),
                        2 => transmission_moments::<4>(&tf, flags, dv, dw, values),
                        3 => transmission_moments::<5>(&tf, flags, dv, dw, values),
                        _ => transmission_moments::<6>(&tf, flags, dv, dw, values),
                    };
                }
                let (mut case, mut lobe) = (vec![NONE; m], vec![0.0; m]);
                tf.lobes(cos_light, flags, values, &mut case, &mut lobe);
                let block = Block {
                    data: &data[range.clone()],
                    weights: &weights[range],
                    values,
                    case: &case,
                    lobe: &lobe,
                    dv,
                };
                match derivs.len() {
                    0 => block.moments::<2>(),
                    1 => block.moments::<3>(),
                    2 => block.moments::<4>(),
                    3 => block.moments::<5>(),
                    _ => block.moments::<6>(),
                }
            })?;
        // The blocks' moments added in block order (whatever the threads), then JᵀJ and Jᵀr.
        let mut parts = parts.into_iter();
        let Some(mut total) = parts.next() else {
            return Ok(Some(Sums {
                cost: 0.0,
                jtj: vec![0.0; wanted.len() * wanted.len()],
                jtr: vec![0.0; wanted.len()],
            }));
        };
        for p in parts {
            total.add(&p);
        }
        Ok(Some(total.sums(&tf, &coef)))
    }

    /// Runs the compiled function a block of [`BLOCK`] samples at a time, each block's
    /// outputs (with its range, its samples' cosines and the reals whose derivatives are
    /// compiled) handed to `g` while they are in the cache: what `g` returns, in block order.
    /// `out`: a column of one value per sample (or none, empty), of which `g` gets its block's
    /// part. The threads take the blocks one at a time, the next one free (so that a thread
    /// held up on a busy machine leaves its share to the others).
    fn fold_outputs<T: Send>(
        &mut self,
        reals: &[f64],
        out: &mut [f64],
        g: &OutputsFn<'_, T>,
    ) -> Result<Vec<T>, Fatal> {
        self.flagged = None;
        let all = self.set_reals(reals)?;
        let n = self.cos_light.len();
        let nblocks = n.div_ceil(BLOCK);
        let inputs: Vec<&[f64]> = self.cols.iter().map(Vec::as_slice).collect();
        let mut calcs: Vec<&mut Calc> = std::iter::once(&mut self.calc)
            .chain(self.forks.iter_mut())
            .collect();
        for c in calcs.iter_mut() {
            c.thaw();
        }
        if n < PARALLEL_ROWS {
            calcs.truncate(1);
        }
        let (code, cos_light, derivs) = (&self.code, &self.cos_light, &self.derivs[..]);
        let nout = 2 + derivs.len();
        // Each block's part of `out` (none without it), for the thread that takes the block.
        let parts: Vec<std::sync::Mutex<&mut [f64]>> = if out.len() == n {
            out.chunks_mut(BLOCK).map(std::sync::Mutex::new).collect()
        } else {
            Vec::new()
        };
        let blocks = Blocks::new(nblocks);
        // Worker w's blocks: each block's index and result, and the rows it flagged; or the
        // block that failed, and why.
        let work = |w: usize, calc: &mut Calc| -> Worked<(usize, T)> {
            let mut flagged = Vec::new();
            let mut outs = vec![vec![0.0; BLOCK]; nout];
            let mut res = Vec::new();
            let mut last = None;
            while let Some(b) = blocks.take(w, last) {
                last = Some(b);
                let range = b * BLOCK..((b + 1) * BLOCK).min(n);
                let m = range.len();
                let ins = rows_of(&inputs, n, &range);
                let mut o: Vec<&mut [f64]> = outs.iter_mut().map(|o| &mut o[..m]).collect();
                run_flagged(code, calc, &ins, &mut o, range.start, &mut flagged)
                    .map_err(|e| (b, e))?;
                let o: Vec<&[f64]> = outs.iter().map(|o| &o[..m]).collect();
                let cl = &cos_light[range.clone()];
                let mut guard = parts.get(b).map(|p| p.lock());
                let mine: &mut [f64] = match guard.as_mut() {
                    Some(Ok(part)) => part,
                    Some(Err(_)) => return Err((b, thread_failed())),
                    None => &mut [],
                };
                res.push((b, g(range, &o, cl, derivs, mine)));
            }
            Ok((res, flagged))
        };
        let worked = on_threads(self.crew.as_ref(), calcs, &|w, calc| Ok(work(w, calc)));
        let mut res: Vec<(usize, T)> = Vec::with_capacity(nblocks);
        let mut rows = Vec::new();
        for (r, flagged) in first_failure(worked)? {
            res.extend(r);
            rows.extend(flagged);
        }
        // In block order, whichever thread took a block.
        res.sort_unstable_by_key(|r| r.0);
        rows.sort_unstable();
        self.note_flags(reals, rows, all);
        Ok(res.into_iter().map(|r| r.1).collect())
    }

    /// The grey BSDF at each sample, without derivatives (the function's value alone, compiled
    /// on first use): for a search that only compares costs.
    pub fn values(&mut self, reals: &[f64]) -> Result<Vec<f64>, Fatal> {
        if self.values.is_none() {
            let mut calc = self.calc.fork();
            calc.detach();
            let primal = calc.module.outputs[0].body;
            calc.clear_outputs();
            calc.set_output(1, primal);
            let opts = BatchOptions {
                errno_column: true,
                uniforms: self.uniforms.clone(),
                ..BatchOptions::default()
            };
            let code =
                Compiled::batch_with(&calc, opts).map_err(|e| Fatal::runtime(e.to_string()))?;
            let forks: Vec<Calc> = if self.cos_light.len() >= PARALLEL_ROWS {
                (1..threads()).map(|_| calc.fork()).collect()
            } else {
                Vec::new()
            };
            let mut calcs = vec![calc];
            calcs.extend(forks);
            self.values = Some((code, calcs));
        }
        self.flagged = None;
        let all = self.set_reals(reals)?;
        let Some((code, calcs)) = &mut self.values else {
            return Ok(Vec::new());
        };
        let inputs: Vec<&[f64]> = self.cols.iter().map(Vec::as_slice).collect();
        let mut outs = vec![Vec::new(); 2];
        let n = self.cos_light.len();
        let rows = run_parallel(
            code,
            self.crew.as_ref(),
            calcs.iter_mut().collect(),
            &inputs,
            &mut outs,
            n,
            None,
        )?;
        self.note_flags(reals, rows, all);
        let mut values = vec![0.0; self.cos_light.len()];
        let outs: Vec<&[f64]> = outs.iter().map(Vec::as_slice).collect();
        assemble(
            reals,
            &self.cos_light,
            &outs,
            &[],
            &[],
            &mut values,
            &mut [],
        );
        Ok(values)
    }

    /// Whether the staged program gives, for `reals`, the values the model's program as it is
    /// gives (bit for bit, error flags included): staging computes parts of the function where
    /// the program would not (see [`crate::transform::stage`]). Also false when samples need the whole
    /// program and it cannot be compiled. `geometry`: the samples the model was staged over.
    pub fn check(&mut self, reals: &[f64], geometry: &[Geometry]) -> Result<bool, Fatal> {
        let staged = self.evaluate(reals, &[])?.values;
        self.check_values(reals, &staged, geometry)
    }

    /// [`Staged::check`] with the staged values at `reals` already computed (`staged`).
    ///
    /// Only the samples at which an error flag was raised need the whole program: where
    /// neither the columns computed once nor the last evaluation (if it was at `reals`)
    /// raised one, every operation the program performs is one the staged code performed on
    /// the same operands, without a flag, so the values are the same.
    pub fn check_values(
        &mut self,
        reals: &[f64],
        staged: &[f64],
        geometry: &[Geometry],
    ) -> Result<bool, Fatal> {
        let n = self.cos_light.len();
        if geometry.len() != n || staged.len() != n {
            return Err(Fatal::runtime(format!(
                "radcal: a check over {} samples and {} values of a model staged over {n}",
                geometry.len(),
                staged.len(),
            )));
        }
        // A sample's geometry that is not finite is, like a real, a flag the staged code may
        // not raise (see crate::transform::stage): every sample is checked then.
        let rows: Vec<usize> = match &self.flagged {
            Some(f) if f.reals == bits(reals) && !f.all && self.finite => {
                let mut rows: Vec<usize> =
                    self.hoist_flags.iter().chain(&f.rows).copied().collect();
                rows.sort_unstable();
                rows.dedup();
                rows
            }
            _ => (0..n).collect(),
        };
        if rows.is_empty() {
            return Ok(true);
        }
        self.set_reals(reals)?;
        if self.exact.is_none() {
            let opts = BatchOptions {
                errno_column: true,
                uniforms: self.uniforms[..1].to_vec(),
                reuse_calls: true,
                ..BatchOptions::default()
            };
            let code = Compiled::batch_with(&self.exact_calc, opts).map_err(|e| e.to_string());
            self.exact = Some(code);
        }
        let Some(Ok(code)) = &self.exact else {
            return Ok(false);
        };
        let calc = &mut self.exact_calc;
        let inputs: Vec<&[f64]> = self.cols[..31 + self.nreals]
            .iter()
            .map(Vec::as_slice)
            .collect();
        let m = rows.len();
        let (some, some_cos): (Vec<Geometry>, Vec<f64>);
        let (geometry, cos_light) = if m == n {
            (geometry, &self.cos_light[..])
        } else {
            some = rows.iter().map(|&k| geometry[k]).collect();
            some_cos = rows.iter().map(|&k| self.cos_light[k]).collect();
            (&some[..], &some_cos[..])
        };
        let mut outs = vec![Vec::new(); 2];
        let mut forks: Vec<Calc> = if m >= PARALLEL_ROWS {
            (1..threads()).map(|_| calc.fork()).collect()
        } else {
            Vec::new()
        };
        let calcs = std::iter::once(calc).chain(forks.iter_mut()).collect();
        run_parallel(
            code,
            self.crew.as_ref(),
            calcs,
            &inputs,
            &mut outs,
            m,
            Some(geometry),
        )?;
        let mut exact = vec![0.0; m];
        let outs: Vec<&[f64]> = outs.iter().map(Vec::as_slice).collect();
        assemble(reals, cos_light, &outs, &[], &[], &mut exact, &mut []);
        Ok(rows
            .iter()
            .zip(&exact)
            .all(|(&k, b)| staged[k].to_bits() == b.to_bits()))
    }
}

/// What [`Staged::fold_outputs`] does with a block: its range of samples, the compiled
/// outputs, its samples' cosines, the reals whose derivatives are compiled, and its part of
/// the caller's output column (empty without one).
type OutputsFn<'a, T> =
    dyn Fn(std::ops::Range<usize>, &[&[f64]], &[f64], &[usize], &mut [f64]) -> T + Sync + 'a;

/// A block worker's results and the samples at which it raised error flags; or the block
/// at which it failed, and why.
type Worked<T> = Blocked<(Vec<T>, Vec<usize>)>;

/// The blocks of an evaluation, handed out to its threads: this thread's first block is the
/// first (its calculator meets row 0 first, as the interpreter would: a `:` constant that
/// reads a sample's channels is computed there), then each takes the next one free, so that
/// a thread held up on a busy machine leaves its share to the others. (The other threads'
/// copies meet whichever row comes, as Radiance's own first use of such a constant depends
/// on the order of its rays.)
struct Blocks {
    count: usize,
    next: std::sync::atomic::AtomicUsize,
}

impl Blocks {
    fn new(count: usize) -> Blocks {
        Blocks {
            count,
            next: std::sync::atomic::AtomicUsize::new(1),
        }
    }

    /// Worker `w`'s next block after `last` (none yet: its first), if any is left; worker 0
    /// runs on this thread.
    fn take(&self, w: usize, last: Option<usize>) -> Option<usize> {
        let b = match (w, last) {
            (0, None) => 0,
            _ => self.next.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        };
        (b < self.count).then_some(b)
    }
}

/// A worker's result, or the block at which it failed and why.
type Blocked<W> = Result<W, (usize, Fatal)>;

/// The workers' results, or the error of the first block that failed (blocks are taken in
/// increasing order, each thread stopping at its first failure, so every block before that
/// one was run: the same error whatever the threads), or of a thread that failed.
fn first_failure<W>(worked: Vec<Result<Blocked<W>, Fatal>>) -> Result<Vec<W>, Fatal> {
    let mut out = Vec::with_capacity(worked.len());
    let mut failed: Option<(usize, Fatal)> = None;
    for w in worked {
        match w? {
            Ok(w) => out.push(w),
            Err((b, e)) => {
                if failed.as_ref().is_none_or(|f| b < f.0) {
                    failed = Some((b, e));
                }
            }
        }
    }
    match failed {
        Some((_, e)) => Err(e),
        None => Ok(out),
    }
}

/// The rows `range` of the columns `inputs` of `n` rows; uniforms and the columns the code
/// does not read (not `n` long) go whole.
fn rows_of<'a>(inputs: &[&'a [f64]], n: usize, range: &std::ops::Range<usize>) -> Vec<&'a [f64]> {
    inputs
        .iter()
        .map(|&c| if c.len() == n { &c[range.clone()] } else { c })
        .collect()
}

fn thread_failed() -> Fatal {
    Fatal::runtime("radcal: an evaluation thread failed")
}

/// [`Compiled::run_batch_into`] for the rows from `first` on, adding the rows at which an
/// error flag was raised to `flagged`.
fn run_flagged(
    code: &Compiled,
    calc: &mut Calc,
    inputs: &[&[f64]],
    outputs: &mut [&mut [f64]],
    first: usize,
    flagged: &mut Vec<usize>,
) -> Result<(), Fatal> {
    calc.flag_rows.get_or_insert_with(Vec::new).clear();
    let r = code.run_batch_into(calc, inputs, outputs);
    if let Some(rows) = &calc.flag_rows {
        flagged.extend(rows.iter().map(|r| r + first));
    }
    r
}

/// Runs a batch over `inputs` into `outs`, a block of [`BLOCK`] rows at a time, the blocks
/// taken in turn by the calculators in `calcs` (copies of one, see [`Calc::fork`]), the
/// first on this thread, each other on a thread of its own ([`on_threads`]). Each run is an
/// evaluation of its own: `:` constants computed at run time (from the reals, which change
/// between runs) are thawed first. Gives the rows at which an error flag was raised, in
/// increasing order.
fn run_parallel(
    code: &Compiled,
    crew: Option<&Crew>,
    mut calcs: Vec<&mut Calc>,
    inputs: &[&[f64]],
    outs: &mut [Vec<f64>],
    n: usize,
    geometry: Option<&[Geometry]>,
) -> Result<Vec<usize>, Fatal> {
    for c in calcs.iter_mut() {
        c.thaw();
    }
    for o in outs.iter_mut() {
        if o.capacity() < n {
            // Fresh zeroed memory, not written here: each thread takes the page faults of
            // its own part as it writes it.
            *o = vec![0.0; n];
        } else {
            o.resize(n, 0.0);
        }
    }
    // Each block's part of every output column, for the thread that takes the block.
    let nblocks = n.div_ceil(BLOCK);
    let mut parts: Vec<Vec<&mut [f64]>> = (0..nblocks).map(|_| Vec::new()).collect();
    for o in outs.iter_mut() {
        for (b, piece) in o[..n].chunks_mut(BLOCK).enumerate() {
            parts[b].push(piece);
        }
    }
    let parts: Vec<std::sync::Mutex<Vec<&mut [f64]>>> =
        parts.into_iter().map(std::sync::Mutex::new).collect();
    if n < PARALLEL_ROWS {
        calcs.truncate(1);
    }
    let blocks = Blocks::new(nblocks);
    // A worker takes the next block free until none is left (a thread held up on a busy
    // machine leaves its share to the others, see `Blocks`); with `geometry`, the block's
    // columns are made as it is taken (they are not kept: the first columns of `inputs` are
    // not read).
    let work = |w: usize, calc: &mut Calc| -> Result<Vec<usize>, (usize, Fatal)> {
        let want: Vec<usize> = match geometry {
            Some(_) => (0..31).filter(|&k| code.reads(k)).collect(),
            None => Vec::new(),
        };
        let mut cols = vec![Vec::new(); 31];
        let mut flagged = Vec::new();
        let mut last = None;
        while let Some(b) = blocks.take(w, last) {
            last = Some(b);
            let Some(part) = parts.get(b) else {
                break;
            };
            let r = b * BLOCK..((b + 1) * BLOCK).min(n);
            let mut ins = rows_of(inputs, n, &r);
            if let Some(geo) = geometry {
                write_geometry(&mut cols, &geo[r.clone()], &want);
                for (k, c) in cols.iter().enumerate() {
                    if let Some(slot) = ins.get_mut(k) {
                        *slot = c;
                    }
                }
            }
            let mut o = part.lock().map_err(|_| (b, thread_failed()))?;
            run_flagged(code, calc, &ins, &mut o, r.start, &mut flagged).map_err(|e| (b, e))?;
        }
        Ok(flagged)
    };
    let results = on_threads(crew, calcs, &|w, calc| Ok(work(w, calc)));
    let mut flagged = Vec::new();
    for r in first_failure(results)? {
        flagged.extend(r);
    }
    // Rows in increasing order, whichever thread took their block.
    flagged.sort_unstable();
    Ok(flagged)
}

/// Runs `work` on each item (its index, the item): the first on this thread, each other on
/// a thread of its own; the results in item order (an error for a thread that failed).
fn on_threads<I: Send, T: Send>(
    crew: Option<&Crew>,
    items: Vec<I>,
    work: &(dyn Fn(usize, I) -> Result<T, Fatal> + Sync),
) -> Vec<Result<T, Fatal>> {
    let failed = || Err(thread_failed());
    let mut items = items.into_iter().enumerate();
    let Some((_, first)) = items.next() else {
        return Vec::new();
    };
    let rest: Vec<(usize, I)> = items.collect();
    if let Some(crew) = crew.filter(|c| c.len() >= rest.len()) {
        // The crew's threads take the others (a job that panics leaves its result None).
        let mut outs: Vec<Option<Result<T, Fatal>>> = rest.iter().map(|_| None).collect();
        let jobs: Vec<Box<dyn FnOnce() + Send + '_>> = rest
            .into_iter()
            .zip(outs.iter_mut())
            .map(|((k, i), out)| -> Box<dyn FnOnce() + Send + '_> {
                Box::new(move || *out = Some(work(k, i)))
            })
            .collect();
        let mut all = vec![crew.run(jobs, || work(0, first))];
        all.extend(outs.into_iter().map(|o| o.unwrap_or_else(failed)));
        return all;
    }
    let items = rest.into_iter();
    std::thread::scope(|s| {
        let others: Vec<_> = items.map(|(k, i)| s.spawn(move || work(k, i))).collect();
        let mut out = vec![work(0, first)];
        out.extend(
            others
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|_| failed())),
        );
        out
    })
}

/// How many threads an evaluation uses.
fn threads() -> usize {
    crate::util::crew::cores().min(8)
}
