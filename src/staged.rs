//! A `transfunc` model compiled for fitting: the samples' geometry staged once into columns,
//! the model's function and its exact derivatives in the real arguments compiled by the JIT
//! into one batch over all samples.
//!
//! The program is the one [`crate::model::CalModel`] interprets, with the host's parts made
//! columns so that one compiled batch serves every iteration of a fit:
//! * `$1..$27`: the ray channels of each sample (rtrace's, as `CalModel` sets them);
//! * `$28..$31`: the light direction and the source's solid angle, `brtd`'s arguments;
//! * `$32..`: the material's real arguments, read through `arg(n)`;
//! * `NxP NyP NzP RdotP CrP CgP CbP`, which the material sets in the file's context, are
//!   those same channels.
//!
//! The outputs are `brtd(...)`, the error flag after it (a material drops a value computed
//! with an error), and for each real argument asked for, the derivative of `brtd` with
//! respect to it ([`crate::diff`]).

use crate::calc::{Calc, Fatal, Host};
use crate::diff::Differ;
use crate::env::Channels;
use crate::jit::Compiled;
use crate::model::{FTINY, Geometry, PRELUDE, context_of, facing, ray_channels};

/// First channel of the light direction.
const LIGHT: i32 = 28;
/// First channel of the real arguments.
const REALS: i32 = 32;
/// Samples from which an evaluation is split over the machine's threads.
const PARALLEL_ROWS: usize = 8192;

/// A compiled model over a fixed set of samples.
pub struct Staged {
    calc: Calc,
    code: Compiled,
    /// The model's program as it is (no staging), for [`Staged::check`].
    exact_calc: Calc,
    exact: Compiled,
    /// Input columns: 31 of geometry, one per real argument, then the staged ones.
    cols: Vec<Vec<f64>>,
    /// Output columns: the function, its derivatives, the error flag.
    outs: Vec<Vec<f64>>,
    /// The real arguments (0-based) whose derivatives are compiled, in output order.
    derivs: Vec<usize>,
    /// Per sample: the cosine between the light and the normal the viewer sees.
    cos_light: Vec<f64>,
    nreals: usize,
    /// How many columns the staging computed once.
    staged: usize,
    /// Copies of `calc` for the other threads of an evaluation.
    forks: Vec<Calc>,
    /// The function's value alone (no derivatives), made on first use, with its calculators.
    values: Option<(Compiled, Vec<Calc>)>,
}

impl std::fmt::Debug for Staged {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Staged")
            .field("samples", &self.cos_light.len())
            .field("derivs", &self.derivs)
            .finish_non_exhaustive()
    }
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
    calc.varset("PI", crate::ast::DefKind::Const, std::f64::consts::PI);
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
                    Some(Node::Num(x)) => crate::library::c_int(x + 0.5),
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

fn zero(calc: &mut Calc) -> crate::ir::NodeId {
    calc.module
        .add(crate::ir::Node::Num(0.0), crate::span::Span::UNDEFINED)
}

impl Staged {
    /// Compiles `func` of the file `name` (text `text`) for `nreals` real arguments over the
    /// samples `geometry`, with the derivatives in the reals listed in `derivs` (0-based);
    /// `stage`: whether to compute what the reals do not change once per sample.
    /// An error says why the model cannot be compiled (the caller then interprets it).
    ///
    /// The function's calls are expanded and what does not depend on the reals is computed
    /// here, once per sample ([`crate::stage`]); where the expansion is not possible (a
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
        let mut cols = vec![Vec::with_capacity(geometry.len()); 31 + nreals];
        let mut cos_light = Vec::with_capacity(geometry.len());
        for g in geometry {
            let chans = ray_channels(g);
            for (c, v) in cols.iter_mut().zip(chans) {
                c.push(v);
            }
            for (k, v) in g.light.iter().chain([&g.omega]).enumerate() {
                cols[usize::try_from(LIGHT - 1).unwrap_or(27) + k].push(*v);
            }
            let n = facing(g);
            cos_light.push(n[0] * g.light[0] + n[1] * g.light[1] + n[2] * g.light[2]);
        }
        let exact_calc = program(name, text, func, nreals)?;
        reals_in_range(&exact_calc, nreals)?;
        let exact = Compiled::batch_with_errno(&exact_calc).map_err(|e| e.to_string())?;
        let mut calc = program(name, text, func, nreals)?;
        let chan = |j: usize| REALS + i32::try_from(j).unwrap_or(0);
        let params: Vec<i32> = (0..nreals).map(chan).collect();
        let body = calc.module.outputs[0].body;
        let inlined = if stage {
            crate::stage::inline(&mut calc, body, &[], 0)
        } else {
            Err("staging off".to_owned())
        };
        let (code, staged) = match inlined {
            Ok(primal) => {
                let mut outputs = vec![primal];
                for &j in derivs {
                    let d = Differ::new(&mut calc, chan(j))
                        .expanding()
                        .derivative(primal)
                        .map_err(|e| format!("{func}(): {e}"))?;
                    outputs.push(d.unwrap_or_else(|| zero(&mut calc)));
                }
                let base = REALS + i32::try_from(nreals).map_err(|e| e.to_string())?;
                let mut stager = crate::stage::Stager::new(&mut calc, params, base);
                let hoisted: Vec<_> = outputs.iter().map(|&o| stager.hoist(o)).collect();
                let shared = stager.share(&hoisted);
                let columns = std::mem::take(&mut stager.columns);
                // The first program: the hoisted subtrees, once per sample.
                calc.clear_outputs();
                for (k, &c) in columns.iter().enumerate() {
                    calc.set_output(1 + i32::try_from(k).map_err(|e| e.to_string())?, c);
                }
                if !columns.is_empty() {
                    let first = Compiled::batch(&calc).map_err(|e| e.to_string())?;
                    let mut out = vec![Vec::new(); columns.len()];
                    let inputs: Vec<&[f64]> = cols[..31].iter().map(Vec::as_slice).collect();
                    let mut fixed = vec![1.0; geometry.len()];
                    let mut with_reals = inputs.clone();
                    // Reals read as 1 here: nothing hoisted reads them.
                    for _ in 0..nreals {
                        with_reals.push(&fixed);
                    }
                    let mut forks: Vec<Calc> = if geometry.len() >= PARALLEL_ROWS {
                        (1..threads()).map(|_| calc.fork()).collect()
                    } else {
                        Vec::new()
                    };
                    let calcs = std::iter::once(&mut calc).chain(forks.iter_mut()).collect();
                    run_parallel(&first, calcs, &with_reals, &mut out)
                        .map_err(|e| e.to_string())?;
                    fixed.clear();
                    cols.extend(out);
                }
                calc.clear_outputs();
                for (k, &o) in shared.iter().enumerate() {
                    calc.set_output(1 + i32::try_from(k).map_err(|e| e.to_string())?, o);
                }
                let code = Compiled::batch_with_errno(&calc).map_err(|e| e.to_string())?;
                (code, columns.len())
            }
            Err(_) => {
                // Not expandable: tangent functions on the program as it is.
                for (i, &j) in derivs.iter().enumerate() {
                    let d = Differ::new(&mut calc, chan(j))
                        .derivative(body)
                        .map_err(|e| format!("{func}(): {e}"))?;
                    let d = d.unwrap_or_else(|| zero(&mut calc));
                    calc.set_output(2 + i32::try_from(i).map_err(|e| e.to_string())?, d);
                }
                let code = Compiled::batch_with_errno(&calc).map_err(|e| e.to_string())?;
                (code, 0)
            }
        };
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
            exact,
            cols,
            outs,
            derivs: derivs.to_vec(),
            cos_light,
            nreals,
            staged,
            forks,
            values: None,
        })
    }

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
        self.set_reals(reals);
        let inputs: Vec<&[f64]> = self.cols.iter().map(Vec::as_slice).collect();
        let calcs = std::iter::once(&mut self.calc)
            .chain(self.forks.iter_mut())
            .collect();
        run_parallel(&self.code, calcs, &inputs, &mut self.outs)
    }

    /// The real arguments' columns: `reals` on every row.
    fn set_reals(&mut self, reals: &[f64]) {
        let n = self.cos_light.len();
        for k in 0..self.nreals {
            let c = &mut self.cols[31 + k];
            c.clear();
            c.resize(n, reals.get(k).copied().unwrap_or(0.0));
        }
    }

    /// The grey BSDF rtrace renders at each sample (the BTDF, or the BRDF with the light on
    /// the viewer's side) for the real arguments `reals` (m_brdf.c's
    /// transfunc arithmetic, as [`crate::model::CalModel::bsdf`]), and its derivatives in the
    /// reals (`wanted`, 0-based): exact, through the compiled derivatives of the function.
    pub fn evaluate(&mut self, reals: &[f64], wanted: &[usize]) -> Result<Evaluation, Fatal> {
        self.run(reals)?;
        Ok(assemble(
            reals,
            &self.cos_light,
            &self.outs,
            &self.derivs,
            wanted,
        ))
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
            let code =
                Compiled::batch_with_errno(&calc).map_err(|e| Fatal::runtime(e.to_string()))?;
            let forks: Vec<Calc> = if self.cos_light.len() >= PARALLEL_ROWS {
                (1..threads()).map(|_| calc.fork()).collect()
            } else {
                Vec::new()
            };
            let mut calcs = vec![calc];
            calcs.extend(forks);
            self.values = Some((code, calcs));
        }
        self.set_reals(reals);
        let Some((code, calcs)) = &mut self.values else {
            return Ok(Vec::new());
        };
        let inputs: Vec<&[f64]> = self.cols.iter().map(Vec::as_slice).collect();
        let mut outs = vec![Vec::new(); 2];
        run_parallel(code, calcs.iter_mut().collect(), &inputs, &mut outs)?;
        Ok(assemble(reals, &self.cos_light, &outs, &[], &[]).values)
    }

    /// Whether the staged program gives, for `reals`, the values the model's program as it is
    /// gives (bit for bit, error flags included): staging computes parts of the function where
    /// the program would not (see [`crate::stage`]).
    pub fn check(&mut self, reals: &[f64]) -> Result<bool, Fatal> {
        let staged = self.evaluate(reals, &[])?.values;
        let inputs: Vec<&[f64]> = self.cols[..31 + self.nreals]
            .iter()
            .map(Vec::as_slice)
            .collect();
        let mut outs = vec![Vec::new(); 2];
        let mut forks: Vec<Calc> = if inputs.first().map_or(0, |c| c.len()) >= PARALLEL_ROWS {
            (1..threads()).map(|_| self.exact_calc.fork()).collect()
        } else {
            Vec::new()
        };
        let calcs = std::iter::once(&mut self.exact_calc)
            .chain(forks.iter_mut())
            .collect();
        run_parallel(&self.exact, calcs, &inputs, &mut outs)?;
        let exact = assemble(reals, &self.cos_light, &outs, &[], &[]).values;
        Ok(staged
            .iter()
            .zip(&exact)
            .all(|(a, b)| a.to_bits() == b.to_bits()))
    }
}

/// Runs a batch over `inputs` into `outs`, the rows split into one chunk per calculator in
/// `calcs` (copies of one, see [`Calc::fork`]), each chunk on a thread of its own. Each run is
/// an evaluation of its own: `:` constants computed at run time (from the reals, which change
/// between runs) are thawed first.
fn run_parallel(
    code: &Compiled,
    mut calcs: Vec<&mut Calc>,
    inputs: &[&[f64]],
    outs: &mut [Vec<f64>],
) -> Result<(), Fatal> {
    for c in calcs.iter_mut() {
        c.thaw();
    }
    let n = inputs.first().map_or(0, |c| c.len());
    if calcs.len() < 2 || n < PARALLEL_ROWS || inputs.iter().any(|c| c.len() != n) {
        let Some(calc) = calcs.pop() else {
            return Ok(());
        };
        return code.run_batch(calc, inputs, outs);
    }
    let workers = calcs.len();
    let chunk = n.div_ceil(workers).max(1);
    for o in outs.iter_mut() {
        o.clear();
        o.resize(n, 0.0);
    }
    let mut parts: Vec<Vec<&mut [f64]>> = (0..workers).map(|_| Vec::new()).collect();
    for o in outs.iter_mut() {
        for (w, piece) in o.chunks_mut(chunk).enumerate() {
            parts[w].push(piece);
        }
    }
    let results: Vec<Result<(), Fatal>> = std::thread::scope(|s| {
        let handles: Vec<_> = calcs
            .into_iter()
            .zip(parts)
            .enumerate()
            .filter(|(_, (_, o))| !o.is_empty())
            .map(|(w, (calc, mut o))| {
                let range = (w * chunk).min(n)..((w + 1) * chunk).min(n);
                let ins: Vec<&[f64]> = inputs.iter().map(|c| &c[range.clone()]).collect();
                s.spawn(move || code.run_batch_into(calc, &ins, &mut o))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(Fatal::runtime("radcal: an evaluation thread failed")))
            })
            .collect()
    });
    results.into_iter().collect()
}

/// How many threads an evaluation uses.
fn threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get().min(8))
}

/// m_brdf.c's transfunc arithmetic over the compiled outputs `outs` (the function's value,
/// the derivatives in the reals `derivs`, the error flag): the grey BSDF at each sample and
/// its derivatives in the reals `wanted`.
fn assemble(
    reals: &[f64],
    cos_light: &[f64],
    outs: &[Vec<f64>],
    derivs: &[usize],
    wanted: &[usize],
) -> Evaluation {
    {
        let real = |k: usize| reals.get(k).copied().unwrap_or(0.0);
        let grey = (real(0) + real(1) + real(2)) / 3.0;
        let (rspec, trans, tspec) = (real(3), real(4), real(5));
        let tau = trans * (1.0 - rspec);
        let tau_s = tau * tspec;
        let tau_d = tau - tau_s;
        let n = cos_light.len();
        let nd = derivs.len();
        let (v, errno) = (&outs[0], &outs[nd + 1]);
        let mut out = Evaluation {
            values: vec![0.0; n],
            jacobian: vec![vec![0.0; n]; wanted.len()],
        };
        let pi = std::f64::consts::PI;
        for k in 0..n {
            let c = cos_light[k];
            if c.abs() <= FTINY {
                continue;
            }
            if c > 0.0 {
                // Reflection: C·(1−τ−ρs)/π + ρs·v, the lobe not coloured.
                if tau >= 1.0 - FTINY {
                    continue;
                }
                let rho_d = 1.0 - tau - rspec;
                let active = rspec > FTINY && errno[k] == 0.0 && v[k] > FTINY;
                let spec = if active { rspec * v[k] } else { 0.0 };
                let vk = if active { v[k] } else { 0.0 };
                out.values[k] = ((real(0) * rho_d / pi + spec)
                    + (real(1) * rho_d / pi + spec)
                    + (real(2) * rho_d / pi + spec))
                    / 3.0;
                for (w, &j) in wanted.iter().enumerate() {
                    let mut g = match j {
                        0..=2 => rho_d / pi / 3.0,
                        3 => grey * (trans - 1.0) / pi + vk,
                        4 => -grey * (1.0 - rspec) / pi,
                        _ => 0.0,
                    };
                    if active && let Some(i) = derivs.iter().position(|&x| x == j) {
                        g += rspec * outs[1 + i][k];
                    }
                    out.jacobian[w][k] = g;
                }
                continue;
            }
            if tau <= FTINY {
                continue;
            }
            let active = tau_s > FTINY && errno[k] == 0.0 && v[k] > FTINY;
            let vk = if active { v[k] } else { 0.0 };
            let d = tau_d / pi + tau_s * vk;
            // As CalModel::bsdf: per channel, then their mean.
            out.values[k] = (real(0) * d + real(1) * d + real(2) * d) / 3.0;
            for (w, &j) in wanted.iter().enumerate() {
                let mut g = match j {
                    0..=2 => d / 3.0,
                    3 => grey * (-trans * (1.0 - tspec) / pi - trans * tspec * vk),
                    4 => grey * ((1.0 - rspec) * (1.0 - tspec) / pi + (1.0 - rspec) * tspec * vk),
                    5 => grey * (-tau / pi + tau * vk),
                    _ => 0.0,
                };
                if active && let Some(i) = derivs.iter().position(|&x| x == j) {
                    g += grey * tau_s * outs[1 + i][k];
                }
                out.jacobian[w][k] = g;
            }
        }
        out
    }
}
