//! IR to Cranelift: one native function per variable, per output and per recursive function,
//! the other user functions inlined.

use super::codegen::{self, Pending};
use super::runtime::{
    BatchFn, Die, NativeFn, RT_AGAIN, RT_COLS, RT_DREPORT, RT_ERRNO, RT_FATAL, RT_MEMO, RT_OUTPUT,
    RT_OUTS, RT_RAISED, RT_ROW, RT_STACK_LIMIT, RT_TICK, Warn,
};
use super::{BatchOptions, JitError};
use crate::calc::library::{Core, Imp};
use crate::calc::{ALIST, Calc, ErrorMode, FROZEN, MAX_DEPTH};
use crate::ir::{Callee, DefId, List, Node, NodeId, VarId};
use crate::syntax::ast::DefKind;
use cranelift_codegen::ir::condcodes::{FloatCC, IntCC};
use cranelift_codegen::ir::{
    AbiParam, Block, BlockArg, FuncRef, InstBuilder, InstructionData, MemFlagsData, Opcode,
    Signature, Value, types,
};
use cranelift_frontend::{FunctionBuilder, FunctionBuilderContext, Variable};
use cranelift_jit::JITModule;
use cranelift_module::{FuncId, Linkage, Module};
use std::collections::HashMap;

mod library;

/// What [`build`] made.
pub(crate) struct Built {
    /// The output channels, with their native functions (none in a batch: it computes them
    /// inline).
    pub outputs: Vec<(i32, Option<NativeFn>)>,
    pub batch: Option<BatchFn>,
    pub fallbacks: Vec<String>,
    /// The highest channel the code reads as a column: a batch needs at least this many.
    pub max_chan: i32,
    /// Whether it reads channels past [`MAX_COLUMN`] too (through the host's channel read).
    pub far_channels: bool,
    /// Which of the channels up to `max_chan` the code reads (index: channel − 1).
    pub reads: Vec<bool>,
    /// Whether a batch computes its rows speculatively (see [`BatchOptions::exact_rows`]).
    pub speculative: bool,
    /// How deep in calls a batch's code goes (see [`Compiled::call_depth`]).
    pub call_depth: i64,
    /// Bytes of machine code made.
    pub code_bytes: usize,
}

/// Imported functions, by name.
struct Imports {
    ids: HashMap<&'static str, FuncId>,
    vars: HashMap<DefId, FuncId>,
    /// Variables read at one place only, outside any cycle: expanded there (memo and all)
    /// instead of called.
    once: std::collections::HashSet<DefId>,
    /// The variables a speculative batch row expands with a memo: it is kept in SSA
    /// variables of the row (see [`T::row_memo`]).
    row_memo: Vec<DefId>,
    /// The functions that can call themselves ([`recursive_functions`]).
    recursive: std::collections::HashSet<VarId>,
    /// Those compiled as native functions of their own, `(rt, depth, parameters) -> value`,
    /// with their number of parameters: see [`T::native_call`].
    funcs: HashMap<VarId, (FuncId, usize)>,
}

/// A construct this translator leaves to the interpreter.
struct Unsupported(String);

/// The most instructions the code of one definition (a batch's output) may have: beyond it
/// the definition is left to the interpreter. (Calls are expanded in place, and a lazy
/// argument is computed at each of its first reads: calls nested in arguments that are read
/// in both arms of an `if` can make code that doubles at each level.)
const MAX_INSTRUCTIONS: usize = 1 << 15;

fn sig(m: &JITModule, params: &[types::Type], ret: Option<types::Type>) -> Signature {
    let mut s = m.make_signature();
    s.params.extend(params.iter().map(|&t| AbiParam::new(t)));
    s.returns.extend(ret.map(AbiParam::new));
    s
}

/// The signature of a native recursive function of `n` parameters:
/// `(rt, depth, parameters) -> value`.
fn func_sig(m: &JITModule, n: usize) -> Signature {
    let mut args = vec![m.target_config().pointer_type(), types::I64];
    args.extend(std::iter::repeat_n(types::F64, n));
    sig(m, &args, Some(types::F64))
}

fn declare_imports(m: &mut JITModule) -> Result<HashMap<&'static str, FuncId>, JitError> {
    let p = m.target_config().pointer_type();
    let (i32t, i64t, f64t) = (types::I32, types::I64, types::F64);
    let mut list: Vec<(&'static str, Signature)> = vec![
        ("radcal_chan", sig(m, &[p, i32t], Some(f64t))),
        ("radcal_var", sig(m, &[p, i32t, i64t], Some(f64t))),
        ("radcal_node", sig(m, &[p, i32t, i64t], Some(f64t))),
        (
            "radcal_fcall",
            sig(m, &[p, i32t, i64t, p, i32t], Some(f64t)),
        ),
        ("radcal_warn", sig(m, &[p, i32t, i32t], None)),
        ("radcal_raised", sig(m, &[p], None)),
        ("radcal_die", sig(m, &[p, i32t, i32t], None)),
    ];
    list.push(("radcal_rand", sig(m, &[f64t], Some(f64t))));
    for (name, args, _) in super::runtime::math() {
        list.push((name, sig(m, &[f64t, f64t][..args], Some(f64t))));
    }
    let mut ids = HashMap::new();
    for (name, s) in list {
        let id = m
            .declare_function(name, Linkage::Import, &s)
            .map_err(|e| JitError(e.to_string()))?;
        ids.insert(name, id);
    }
    Ok(ids)
}

/// The variable definitions the outputs reach, through variables and function bodies.
/// Whether a call goes to the core library (a name no user definition takes over).
fn calls_core(calc: &Calc, func: Callee) -> bool {
    let m = &calc.module;
    let Callee::Var(v) = func else { return false };
    m.top(v).is_none()
        && m.slot(v)
            .lib
            .is_some_and(|l| matches!(calc.library[l].imp, Imp::Core(_)))
}

/// The variables the outputs reach that are read at one place only and not part of a cycle.
fn read_once(calc: &Calc, defs: &[DefId]) -> std::collections::HashSet<DefId> {
    let m = &calc.module;
    let mut count: HashMap<DefId, usize> = HashMap::new();
    let mut seen = HashMap::new();
    let mut work: Vec<NodeId> = m.outputs.iter().map(|o| o.body).collect();
    for &d in defs {
        work.push(m.def(d).body);
    }
    let mut bodies = std::collections::HashSet::new();
    while let Some(n) = work.pop() {
        // A variable is counted at each place the code reads it: a node with two parents (a
        // staged program shares its subtrees) is translated, and read, twice, and so is
        // what is under it. Each node is counted up to twice (enough to tell "once").
        let times = seen.entry(n).or_insert(0u8);
        if *times >= 2 {
            continue;
        }
        *times += 1;
        match m.node(n) {
            Node::Var(v) => {
                if let Some(d) = m.top(v).filter(|&d| !m.def(d).is_func()) {
                    *count.entry(d).or_default() += 1;
                }
            }
            Node::Call {
                func: Callee::Var(v),
                ..
            } => {
                if let Some(d) = m.top(v).filter(|&d| m.def(d).is_func())
                    && bodies.insert(d)
                {
                    work.push(m.def(d).body);
                }
            }
            _ => {}
        }
        work.extend(m.kids(n));
    }
    // A variable that reaches itself through the variables it reads is called, not expanded.
    let reaches_itself = |d: DefId| {
        let mut stack = vec![m.def(d).body];
        let mut visited = std::collections::HashSet::new();
        while let Some(n) = stack.pop() {
            if !visited.insert(n) {
                continue;
            }
            if let Node::Var(v) = m.node(n)
                && let Some(e) = m.top(v)
            {
                if e == d {
                    return true;
                }
                stack.push(m.def(e).body);
            }
            if let Node::Call {
                func: Callee::Var(v),
                ..
            } = m.node(n)
                && let Some(e) = m.top(v)
            {
                stack.push(m.def(e).body);
            }
            stack.extend(m.kids(n));
        }
        false
    };
    // Only bodies that call nothing but the core library: what cannot be compiled (a host
    // function, recursion) then stays in a function of its own, left to the interpreter alone.
    let core_only = |d: DefId| {
        let mut stack = vec![m.def(d).body];
        while let Some(n) = stack.pop() {
            if let Node::Call { func, .. } = m.node(n)
                && !calls_core(calc, func)
            {
                return false;
            }
            stack.extend(m.kids(n));
        }
        true
    };
    defs.iter()
        .copied()
        .filter(|d| count.get(d) == Some(&1) && core_only(*d) && !reaches_itself(*d))
        .collect()
}

/// The variables the outputs reach, the channels they read as columns, whether they read
/// channels past [`MAX_COLUMN`].
fn reachable_vars(calc: &Calc) -> (Vec<DefId>, Vec<bool>, bool) {
    let m = &calc.module;
    let mut defs = Vec::new();
    let mut reads = Vec::new();
    let mut far = false;
    let mut seen_defs = std::collections::HashSet::new();
    let mut seen_nodes = std::collections::HashSet::new();
    let mut work: Vec<NodeId> = m.outputs.iter().map(|o| o.body).collect();
    while let Some(n) = work.pop() {
        if !seen_nodes.insert(n) {
            continue;
        }
        let slot = match m.node(n) {
            Node::Var(v)
            | Node::Call {
                func: Callee::Var(v),
                ..
            } => Some(v),
            _ => None,
        };
        if let Some(d) = slot.and_then(|v| m.top(v)) {
            let is_var = matches!(m.node(n), Node::Var(_));
            if m.def(d).is_func() != is_var {
                if is_var && seen_defs.insert(d) {
                    defs.push(d);
                }
                work.push(m.def(d).body);
            }
        }
        // A parameter used as a function can name any function; follow every function
        // passed by name as an argument.
        if let Node::Call { args, .. } = m.node(n) {
            for &a in m.items(args) {
                if let Node::Var(v) = m.node(a)
                    && let Some(d) = m.top(v)
                    && m.def(d).is_func()
                {
                    work.push(m.def(d).body);
                }
            }
        }
        if let Node::Chan(k) = m.node(n) {
            if k <= MAX_COLUMN {
                if let Ok(i) = usize::try_from(k - 1) {
                    if reads.len() <= i {
                        reads.resize(i + 1, false);
                    }
                    reads[i] = true;
                }
            } else {
                far = true;
            }
        }
        work.extend(m.kids(n));
    }
    (defs, reads, far)
}

pub(crate) fn build(
    module: &mut JITModule,
    calc: &Calc,
    columns: bool,
    opts: &BatchOptions,
) -> Result<Built, JitError> {
    let errno_column = opts.errno_column;
    let jerr = |e: &dyn std::fmt::Display| JitError(e.to_string());
    let ids = declare_imports(module)?;
    let p = module.target_config().pointer_type();
    let native = sig(module, &[p, types::I64], Some(types::F64));
    let (defs, reads, far_channels) = reachable_vars(calc);
    let mut vars = HashMap::new();
    for &d in &defs {
        let id = module
            .declare_function(&format!("var{}", d.0), Linkage::Local, &native)
            .map_err(|e| jerr(&e))?;
        vars.insert(d, id);
    }
    let once = read_once(calc, &defs);
    let recursive = recursive_functions(calc);
    // Each recursive function with no more parameters than a call keeps values for is a
    // native function of its own; its parameters are values (see [`T::native_call`]).
    let mut funcs = HashMap::new();
    let mut rec_sorted: Vec<VarId> = recursive.iter().copied().collect();
    rec_sorted.sort_by_key(|v| v.0);
    for &v in &rec_sorted {
        let m = &calc.module;
        let Some(d) = m.top(v).filter(|&d| m.def(d).is_func()) else {
            continue;
        };
        let crate::ir::Lhs::Func { params } = &m.def(d).lhs else {
            continue;
        };
        let n = params.len();
        // (A function passed as a parameter is found through the chain of calls, which a
        // call with values does not have.)
        if n > ALIST || calls_a_parameter(calc, m.def(d).body) {
            continue;
        }
        let fsig = func_sig(module, n);
        let id = module
            .declare_function(&format!("fn{}", v.0), Linkage::Local, &fsig)
            .map_err(|e| jerr(&e))?;
        funcs.insert(v, (id, n));
    }
    let numbers = |d: DefId| matches!(calc.module.node(calc.module.def(d).body), Node::Num(_));
    // A speculative row calls nothing back: not a variable compiled as a function of its own
    // (whose memo is in memory), nor the host (for a channel past the columns, a host
    // function) or the interpreter (a recursive function); and no `:` constant but a number
    // (its memo outlives the row) is expanded in it.
    let mut speculative = columns
        && !opts.exact_rows
        && !far_channels
        && !calls_back(calc, &recursive)
        && defs.iter().all(|&d| {
            let def = calc.module.def(d);
            numbers(d)
                || def.kind == DefKind::Var && (inlinable(calc, def.body) || once.contains(&d))
        });
    // Then the row's code alone computes the variables it expands, and their memo can be
    // the row's.
    let row_memo = defs
        .iter()
        .copied()
        .filter(|&d| {
            let body = calc.module.def(d).body;
            speculative
                && !numbers(d)
                && (once.contains(&d) || inlinable(calc, body) && !memo_free(calc, body))
        })
        .collect();
    let imports = Imports {
        ids,
        vars,
        once,
        row_memo,
        recursive,
        funcs,
    };
    let unit = Unit {
        calc,
        imports: &imports,
        columns,
        uniforms: opts.uniforms.clone(),
        reuse_calls: opts.reuse_calls,
        errno_column,
        reads: &reads,
    };
    // A batch computes its outputs inline, in one loop ([`fused_batch`]); otherwise each
    // output is a function of its own.
    let mut outs = Vec::new();
    if !columns {
        for (k, o) in calc.module.outputs.iter().enumerate() {
            let id = module
                .declare_function(&format!("out{k}"), Linkage::Local, &native)
                .map_err(|e| jerr(&e))?;
            outs.push((o.chan, o.body, id));
        }
    }
    // The variables compiled as functions of their own: not numbers (hosts set those
    // between records: code reads them live from their memo slots), nor those expanded
    // wherever they are used (a body that reads no other computed variable never expands
    // into itself).
    let functions: Vec<DefId> = defs
        .iter()
        .copied()
        .filter(|&d| {
            let body = calc.module.def(d).body;
            !matches!(calc.module.node(body), Node::Num(_))
                && !inlinable(calc, body)
                && !imports.once.contains(&d)
        })
        .collect();
    let mut fallbacks = Vec::new();
    let mut batch_fallbacks = Vec::new();
    let mut call_depth = 0;
    let count = functions.len() + outs.len() + rec_sorted.len() + usize::from(columns);
    // The batch first: the largest, its machine code made while the rest is translated.
    let (batch_id, code_bytes) = codegen::compile_while(module, count, |module, post| {
        let mut ctx = module.make_context();
        let mut fctx = FunctionBuilderContext::new();
        let batch_id = if columns {
            let bsig = sig(module, &[p, types::I64], Some(types::I64));
            let id = module
                .declare_function("batch", Linkage::Local, &bsig)
                .map_err(|e| jerr(&e))?;
            let outputs: Vec<(i32, NodeId)> = calc
                .module
                .outputs
                .iter()
                .map(|o| (o.chan, o.body))
                .collect();
            let mut interp = std::collections::HashSet::new();
            loop {
                ctx.func.signature = bsig.clone();
                match fused_batch(
                    module,
                    &mut ctx,
                    &mut fctx,
                    &unit,
                    &outputs,
                    &interp,
                    speculative,
                ) {
                    Ok(deepest) => {
                        call_depth = deepest;
                        break;
                    }
                    Err(Failed::Output(k, Unsupported(why))) => {
                        // That output goes to the interpreter; the others are compiled again.
                        batch_fallbacks.push(format!("${}: {why}", outputs[k].0));
                        interp.insert(k);
                    }
                    // Compiled again, with the error protocol in every row.
                    Err(Failed::Speculation) => speculative = false,
                }
                module.clear_context(&mut ctx);
                fctx = FunctionBuilderContext::new();
            }
            let ctx = std::mem::replace(&mut ctx, module.make_context());
            post(Pending { id, ctx });
            Some(id)
        } else {
            None
        };
        for &d in &functions {
            let def = calc.module.def(d);
            let kind = Kind::Var(d);
            ctx.func.signature = native.clone();
            if let Err(Unsupported(why)) =
                define(module, &mut ctx, &mut fctx, &unit, kind, def.body)
            {
                fallbacks.push(format!("{}: {why}", def.name));
                module.clear_context(&mut ctx);
                fctx = FunctionBuilderContext::new();
                ctx.func.signature = native.clone();
                thunk(module, &mut ctx, &mut fctx, &imports, kind, def.body);
            }
            let ctx = std::mem::replace(&mut ctx, module.make_context());
            post(Pending {
                id: imports.vars[&d],
                ctx,
            });
        }
        for &v in &rec_sorted {
            let Some(&(id, n)) = imports.funcs.get(&v) else {
                continue;
            };
            let m = &calc.module;
            let Some(d) = m.top(v) else { continue };
            let fsig = func_sig(module, n);
            let kind = Kind::Func(v);
            ctx.func.signature = fsig.clone();
            let body = m.def(d).body;
            if let Err(Unsupported(why)) = define(module, &mut ctx, &mut fctx, &unit, kind, body) {
                fallbacks.push(format!("{}(): {why}", m.slot(v).name));
                module.clear_context(&mut ctx);
                fctx = FunctionBuilderContext::new();
                ctx.func.signature = fsig;
                thunk(module, &mut ctx, &mut fctx, &imports, kind, body);
            }
            let ctx = std::mem::replace(&mut ctx, module.make_context());
            post(Pending { id, ctx });
        }
        for &(chan, body, id) in &outs {
            ctx.func.signature = native.clone();
            let kind = Kind::Output;
            if let Err(Unsupported(why)) = define(module, &mut ctx, &mut fctx, &unit, kind, body) {
                fallbacks.push(format!("${chan}: {why}"));
                module.clear_context(&mut ctx);
                fctx = FunctionBuilderContext::new();
                ctx.func.signature = native.clone();
                thunk(module, &mut ctx, &mut fctx, &imports, kind, body);
            }
            let ctx = std::mem::replace(&mut ctx, module.make_context());
            post(Pending { id, ctx });
        }
        Ok(batch_id)
    })?;
    fallbacks.append(&mut batch_fallbacks);
    module.finalize_definitions().map_err(|e| jerr(&e))?;
    // SAFETY: the function was defined with the `BatchFn` signature above.
    let batch = batch_id.map(|id| unsafe {
        std::mem::transmute::<*const u8, BatchFn>(module.get_finalized_function(id))
    });
    let outputs = if columns {
        calc.module.outputs.iter().map(|o| (o.chan, None)).collect()
    } else {
        outs.iter()
            .map(|&(chan, _, id)| {
                let ptr = module.get_finalized_function(id);
                // SAFETY: the function was defined with the `NativeFn` signature above.
                (
                    chan,
                    Some(unsafe { std::mem::transmute::<*const u8, NativeFn>(ptr) }),
                )
            })
            .collect()
    };
    Ok(Built {
        outputs,
        batch,
        fallbacks,
        max_chan: i32::try_from(reads.len()).unwrap_or(MAX_COLUMN),
        far_channels,
        reads,
        speculative,
        call_depth,
        code_bytes,
    })
}

/// The highest channel a batch reads as a column in generated code; farther ones go through
/// the interpreter's channel read.
pub(crate) const MAX_COLUMN: i32 = 4096;

/// A speculative row that reads up to this many columns reads them all at its start.
const ROW_START_COLUMNS: usize = 16;

/// Whether a variable is a leaf worth expanding where it is used: a small body of numbers,
/// channels, arithmetic, core library calls and numbers kept in variables (`Dx = $4`,
/// `a2 = A7*A7`), or `=` variables over such (one level, see [`small`]). Anything that
/// reaches further is called.
fn inlinable(calc: &Calc, body: NodeId) -> bool {
    small(calc, body, true)
}

/// [`inlinable`]'s test: a small body of channels, numbers, arithmetic and core library
/// calls, whose variables are numbers, or (with `leaves`) `=` variables whose own bodies are
/// such without any variable but numbers, and free of effects ([`memo_free`]: computed again
/// where they are read, as a channel alias like `Dx = $4` is). One level only: no cycle can
/// expand into itself.
fn small(calc: &Calc, body: NodeId, leaves: bool) -> bool {
    let m = &calc.module;
    let mut count = 0usize;
    let mut work = vec![body];
    while let Some(n) = work.pop() {
        count += 1;
        if count > 16 {
            return false;
        }
        match m.node(n) {
            Node::Var(v) => {
                let Some(d) = m.top(v).filter(|&d| !m.def(d).is_func()) else {
                    return false;
                };
                let b = m.def(d).body;
                let number = matches!(m.node(b), Node::Num(_));
                let leaf = leaves
                    && m.def(d).kind == DefKind::Var
                    && small(calc, b, false)
                    && memo_free(calc, b);
                if !number && !leaf {
                    return false;
                }
            }
            Node::Call { func, .. } if !calls_core(calc, func) => return false,
            _ => {}
        }
        work.extend(m.kids(n));
    }
    true
}

/// Whether an expanded variable's body has no effect but its value (channels, numbers,
/// number variables, `+ - *`, negation, division by a number other than 0: no library call,
/// which touches the error flag or warns): then it can be computed again at each use instead
/// of going through the memo, to the same bits.
fn memo_free(calc: &Calc, body: NodeId) -> bool {
    let m = &calc.module;
    let mut work = vec![body];
    while let Some(n) = work.pop() {
        match m.node(n) {
            Node::Num(_) | Node::Chan(_) | Node::Var(_) => {}
            Node::Neg(_) | Node::Sum(_) | Node::Prod(_) | Node::Sub(..) => {}
            Node::Div(_, b) if matches!(m.node(b), Node::Num(x) if x != 0.0 && !x.is_nan()) => {}
            _ => return false,
        }
        work.extend(m.kids(n));
    }
    true
}

/// The functions that can call themselves (through calls by name, or functions passed by
/// name as arguments): those in a cycle of the graph whose edges go from a function to the
/// functions its body names. Tarjan's strongly connected components, without recursion (a
/// chain of functions may be thousands long).
fn recursive_functions(calc: &Calc) -> std::collections::HashSet<VarId> {
    let m = &calc.module;
    let body_of = |s: VarId| {
        m.top(s)
            .filter(|&d| m.def(d).is_func())
            .map(|d| m.def(d).body)
    };
    // The functions a body names (not followed into their bodies).
    let named = |v: VarId| -> Vec<VarId> {
        let mut out = Vec::new();
        let mut work: Vec<NodeId> = body_of(v).into_iter().collect();
        while let Some(n) = work.pop() {
            if let Node::Call { func, args } = m.node(n) {
                if let Callee::Var(s) = func {
                    out.push(s);
                }
                for &a in m.items(args) {
                    if let Node::Var(s) = m.node(a) {
                        out.push(s);
                    }
                }
            }
            work.extend(m.kids(n));
        }
        out.retain(|&s| body_of(s).is_some());
        out.sort_unstable_by_key(|s| std::cmp::Reverse(s.0));
        out.dedup();
        out
    };
    let mut tarjan = Tarjan::default();
    for k in 0..m.slots.len() {
        let Ok(root) = u32::try_from(k).map(VarId) else {
            break;
        };
        if body_of(root).is_none() || tarjan.index.contains_key(&root) {
            continue;
        }
        tarjan.enter(root, named(root));
        while let Some((v, next)) = tarjan.frames.last_mut() {
            let v = *v;
            if let Some(w) = next.pop() {
                match tarjan.index.get(&w).copied() {
                    None => tarjan.enter(w, named(w)),
                    Some((wi, _)) if tarjan.on_stack.contains(&w) => tarjan.lower(v, wi),
                    Some(_) => {}
                }
            } else {
                tarjan.leave(v);
            }
        }
    }
    tarjan.recursive
}

/// The state of [`recursive_functions`]'s walk.
#[derive(Default)]
struct Tarjan {
    /// Per function visited: its index and its low link.
    index: HashMap<VarId, (usize, usize)>,
    on_stack: std::collections::HashSet<VarId>,
    stack: Vec<VarId>,
    /// The walk's path: each function with the callees it has left to visit.
    frames: Vec<(VarId, Vec<VarId>)>,
    recursive: std::collections::HashSet<VarId>,
}

impl Tarjan {
    fn enter(&mut self, v: VarId, callees: Vec<VarId>) {
        if callees.contains(&v) {
            self.recursive.insert(v);
        }
        let k = self.index.len();
        self.index.insert(v, (k, k));
        self.stack.push(v);
        self.on_stack.insert(v);
        self.frames.push((v, callees));
    }

    fn lower(&mut self, v: VarId, to: usize) {
        if let Some(e) = self.index.get_mut(&v) {
            e.1 = e.1.min(to);
        }
    }

    /// Every callee of `v` visited: its low link goes to its caller, and a component it
    /// roots with more than one function is recursive.
    fn leave(&mut self, v: VarId) {
        self.frames.pop();
        let (vi, vl) = self.index[&v];
        if let Some(&(parent, _)) = self.frames.last() {
            self.lower(parent, vl);
        }
        if vl == vi {
            let mut component = Vec::new();
            while let Some(w) = self.stack.pop() {
                self.on_stack.remove(&w);
                component.push(w);
                if w == v {
                    break;
                }
            }
            if component.len() > 1 {
                self.recursive.extend(component);
            }
        }
    }
}

/// Whether `hit` holds for a node of the code of `roots`, through the functions it calls
/// (and, with `vars`, the variables it reads).
fn reaches(calc: &Calc, roots: Vec<NodeId>, vars: bool, hit: impl Fn(Node) -> bool) -> bool {
    let m = &calc.module;
    let mut seen = std::collections::HashSet::new();
    let mut work = roots;
    while let Some(n) = work.pop() {
        if !seen.insert(n) {
            continue;
        }
        let node = m.node(n);
        if hit(node) {
            return true;
        }
        match node {
            Node::Var(v) if vars => work.extend(m.top(v).map(|d| m.def(d).body)),
            Node::Call {
                func: Callee::Var(v),
                ..
            } => work.extend(
                m.top(v)
                    .filter(|&d| m.def(d).is_func())
                    .map(|d| m.def(d).body),
            ),
            _ => {}
        }
        work.extend(m.kids(n));
    }
    false
}

/// Whether the code of `body`, through the functions it calls, calls a function passed as
/// a parameter.
fn calls_a_parameter(calc: &Calc, body: NodeId) -> bool {
    reaches(calc, vec![body], false, |n| {
        matches!(
            n,
            Node::Call {
                func: Callee::Arg(_),
                ..
            }
        )
    })
}

/// Whether the outputs' code, through the variables and functions it reaches, calls back
/// into the host or the interpreter: a host function, a recursive function, a channel that
/// is no column (`$0`).
fn calls_back(calc: &Calc, recursive: &std::collections::HashSet<VarId>) -> bool {
    let m = &calc.module;
    let roots = m.outputs.iter().map(|o| o.body).collect();
    reaches(calc, roots, true, |n| match n {
        Node::Chan(c) => c < 1,
        Node::Call {
            func: func @ Callee::Var(v),
            ..
        } => {
            if m.top(v).is_some_and(|d| m.def(d).is_func()) {
                recursive.contains(&v)
            } else {
                !calls_core(calc, func)
            }
        }
        _ => false,
    })
}

#[derive(Clone, Copy)]
enum Kind {
    Var(DefId),
    Output,
    /// A recursive function.
    Func(VarId),
}

impl Kind {
    /// The callback by which the interpreter computes it all.
    fn interpreter(self) -> &'static str {
        match self {
            Kind::Var(_) => "radcal_var",
            Kind::Output => "radcal_node",
            Kind::Func(_) => "radcal_fcall",
        }
    }
}

/// The loop of a batch: per row, advance the tick, compute every output into its column
/// (and the error flag after the first, with `errno_column`), the outputs' code inline, so
/// that no output is a call and what they share is computed once (the variables of the row
/// are its tick's, as in calcomp). Outputs in `interp` go to the interpreter. When a "depth
/// level" warning could fall due, every output of every row goes to the interpreter, so that
/// the warnings come out as they should. An output that cannot be compiled is the error,
/// with its index.
fn fused_batch(
    module: &mut JITModule,
    ctx: &mut cranelift_codegen::Context,
    fctx: &mut FunctionBuilderContext,
    unit: &Unit<'_>,
    outputs: &[(i32, NodeId)],
    interp: &std::collections::HashSet<usize>,
    speculate: bool,
) -> Result<i64, Failed> {
    let errno_column = unit.errno_column;
    let p = module.target_config().pointer_type();
    let mut b = FunctionBuilder::new(&mut ctx.func, fctx);
    let entry = b.create_block();
    b.append_block_params_for_function_params(entry);
    let (rt, n) = (b.block_params(entry)[0], b.block_params(entry)[1]);
    let fail = b.create_block();
    b.switch_to_block(entry);
    let depth = b.ins().iconst(types::I64, 0);
    let mut t = T::new(b, module, unit, (rt, depth, fail), true);
    let due = t.load(types::I64, RT_DREPORT);
    let reach = t.b.ins().iconst(types::I64, 0);
    let slow_needed = t.b.ins().icmp(IntCC::SignedGreaterThanOrEqual, reach, due);
    let (slow, fast) = (t.b.create_block(), t.b.create_block());
    t.b.ins().brif(slow_needed, slow, &[], fast, &[]);
    for (block, all_interp) in [(fast, false), (slow, true)] {
        t.b.switch_to_block(block);
        // What does not change during a call is loaded before the loop: the column table,
        // the uniforms the code reads, the output columns (loads that may not move: Cranelift
        // would sink a movable one back to its uses in the loop).
        let stay = MemFlagsData::trusted().with_readonly();
        let cols = t.b.ins().load(p, stay, rt, RT_COLS);
        t.uniform_values = unit
            .uniforms
            .iter()
            .flat_map(|u| u.clone())
            .filter(|&c| {
                (1..=MAX_COLUMN).contains(&c)
                    && usize::try_from(c - 1).is_ok_and(|i| unit.reads.get(i) == Some(&true))
            })
            .map(|c| {
                let col = t.b.ins().load(p, stay, cols, (c - 1) * 8);
                (c, t.b.ins().load(types::F64, stay, col, 0))
            })
            .collect();
        let outp = t.b.ins().load(p, stay, rt, RT_OUTS);
        let out_cols: Vec<Value> = (0..outputs.len() + usize::from(errno_column))
            .map(|k| {
                let at = i32::try_from(k * 8).unwrap_or(i32::MAX);
                t.b.ins().load(p, stay, outp, at)
            })
            .collect();
        let spec = speculate && !all_interp && interp.is_empty();
        // A speculative row keeps the tick in a register: the interpreter sees it only if
        // the row is computed again.
        let tick0 = spec.then(|| {
            t.b.ins()
                .load(types::I64, MemFlagsData::trusted(), rt, RT_TICK)
        });
        t.errno_clear = spec.then(|| {
            let clear = t.b.declare_var(types::I8);
            let no = t.b.ins().iconst(types::I8, 0);
            t.b.def_var(clear, no);
            clear
        });
        let head = t.b.create_block();
        let row = t.b.append_block_param(head, types::I64);
        let (body, done) = (t.b.create_block(), t.b.create_block());
        let zero = t.b.ins().iconst(types::I64, 0);
        t.b.ins().jump(head, &[BlockArg::Value(zero)]);
        t.b.switch_to_block(head);
        if spec {
            // The exit first: Cranelift's loop-invariant code motion only sees a loop body
            // whose block comes after the exit in the dominator tree's walk. (Rows with the
            // error protocol gain nothing measurable from it, and the longer live ranges make
            // a 20-definition model compile a twentieth slower.)
            let end = t.b.ins().icmp(IntCC::SignedGreaterThanOrEqual, row, n);
            t.b.ins().brif(end, done, &[], body, &[]);
        } else {
            let more = t.b.ins().icmp(IntCC::SignedLessThan, row, n);
            t.b.ins().brif(more, body, &[], done, &[]);
        }
        t.b.seal_block(body);
        t.b.switch_to_block(body);
        let byte = t.b.ins().imul_imm_s(row, 8);
        t.colbase = Some((cols, byte));
        // What the row's code knows starts empty at each row (the loop body is one path).
        t.known = vec![HashMap::new()];
        t.known_calls = vec![HashMap::new()];
        t.row_memo.clear();
        t.row_memo_used.clear();
        if spec {
            // A speculative row calls nothing back, the interpreter least: its code alone
            // computes these.
            for &d in &unit.imports.row_memo {
                let memo = t.cleared_slot();
                t.row_memo.insert(d, memo);
            }
        }
        let writes = Row {
            outputs,
            out_cols: &out_cols,
            row,
            byte,
            depth,
            errno_column,
        };
        if let Some(tick0) = tick0 {
            // The row without the error protocol; if the sum of what it would test is not
            // finite (or it reached an error), again in the interpreter.
            let sum = t.b.declare_var(types::F64);
            let zero = t.b.ins().f64const(0.0);
            t.b.def_var(sum, zero);
            let again = t.b.create_block();
            // The row's columns, each read once, at its start, and a store after them: no
            // read can then be folded into the instruction that uses it (which could swap
            // a product's operands, see `T::rewritable`), so that a product starts from its
            // first factor.
            let read: Vec<i32> = (1..=MAX_COLUMN)
                .zip(unit.reads)
                .filter(|&(c, &r)| r && !unit.uniforms.iter().any(|u| u.contains(&c)))
                .map(|(c, _)| c)
                .collect();
            if read.len() <= ROW_START_COLUMNS {
                let stay = MemFlagsData::trusted().with_readonly();
                for c in read {
                    let col = t.b.ins().load(p, fixed(), cols, (c - 1) * 8);
                    let at = t.b.ins().iadd(col, byte);
                    let v = t.b.ins().load(types::F64, stay, at, 0);
                    t.row_values.insert(c, v);
                }
            }
            t.b.ins().store(MemFlagsData::trusted(), row, rt, RT_ROW);
            t.spec = Some((sum, again));
            if errno_column {
                t.store_errno(0);
            }
            for (k, &(_, out)) in outputs.iter().enumerate() {
                t.start_budget();
                let v = t.expr(out).map_err(|_| Failed::Speculation)?;
                writes.store(&mut t, k, v);
                if errno_column && k == 0 {
                    // A row that raised no flag leaves it clear.
                    let clear = t.b.ins().f64const(0.0);
                    writes.store(&mut t, outputs.len(), clear);
                }
            }
            t.add_pending();
            t.tested.clear();
            t.tested_order.clear();
            t.spec = None;
            t.row_values.clear();
            let s = t.b.use_var(sum);
            let s = t.b.ins().fsub(s, s);
            let not_finite = t.b.ins().fcmp(FloatCC::Unordered, s, s);
            let next = t.b.create_block();
            t.b.ins().brif(not_finite, again, &[], next, &[]);
            t.b.switch_to_block(again);
            let count = t.load(types::I64, RT_AGAIN);
            let count = t.b.ins().iadd_imm_s(count, 1);
            t.b.ins()
                .store(MemFlagsData::trusted(), count, rt, RT_AGAIN);
            if let Some(clear) = t.errno_clear {
                let no = t.b.ins().iconst(types::I8, 0);
                t.b.def_var(clear, no);
            }
            let tick = t.b.ins().iadd(tick0, row);
            let tick = t.b.ins().iadd_imm_s(tick, 1);
            writes.exact(&mut t, Some(tick), |_| true)?;
            t.b.ins().jump(next, &[]);
            t.b.switch_to_block(next);
            let step = t.b.ins().iadd_imm_s(row, 1);
            t.b.ins().jump(head, &[BlockArg::Value(step)]);
            t.b.switch_to_block(done);
            let tick = t.b.ins().iadd(tick0, n);
            t.b.ins().store(MemFlagsData::trusted(), tick, rt, RT_TICK);
            if let Some(clear) = t.errno_clear.take() {
                let clear = t.b.use_var(clear);
                let (zero, end) = (t.b.create_block(), t.b.create_block());
                t.b.ins().brif(clear, zero, &[], end, &[]);
                t.b.switch_to_block(zero);
                t.store_errno(0);
                t.b.ins().jump(end, &[]);
                t.b.switch_to_block(end);
            }
        } else {
            writes.exact(&mut t, None, |k| all_interp || interp.contains(&k))?;
            let step = t.b.ins().iadd_imm_s(row, 1);
            t.b.ins().jump(head, &[BlockArg::Value(step)]);
            t.b.switch_to_block(done);
        }
        t.b.ins().return_(&[n]);
    }
    if let Some(inst) = t.b.func.dfg.value_def(reach).inst() {
        t.b.func.replace(inst).iconst(types::I64, t.max_offset);
    }
    let deepest = t.max_offset;
    t.b.switch_to_block(fail);
    let r =
        t.b.ins()
            .load(types::I64, MemFlagsData::trusted(), rt, RT_ROW);
    t.b.ins().return_(&[r]);
    t.b.seal_all_blocks();
    let cfg = t.module.target_config();
    t.b.finalize(cfg);
    Ok(deepest)
}

/// Why [`fused_batch`] failed.
enum Failed {
    /// An output cannot be compiled (its index, and why).
    Output(usize, Unsupported),
    /// A row cannot be computed speculatively.
    Speculation,
}

/// What the code of a batch row writes.
struct Row<'o> {
    outputs: &'o [(i32, NodeId)],
    out_cols: &'o [Value],
    /// The row's index, and its byte offset in a column.
    row: Value,
    byte: Value,
    depth: Value,
    errno_column: bool,
}

impl Row<'_> {
    /// Output column `k` of the row gets `v`.
    fn store(&self, t: &mut T<'_, '_>, k: usize, v: Value) {
        let at = t.b.ins().iadd(self.out_cols[k], self.byte);
        t.b.ins().store(MemFlagsData::trusted(), v, at, 0);
    }

    /// The row with calcomp's error protocol, the outputs `interpreted` says in the
    /// interpreter: the row and its tick (the next, or `tick`) noted, the outputs, after the
    /// first the error flag (with `errno_column`), and the flags counted in quiet mode
    /// reported with their row.
    fn exact(
        &self,
        t: &mut T<'_, '_>,
        tick: Option<Value>,
        interpreted: impl Fn(usize) -> bool,
    ) -> Result<(), Failed> {
        let flags = MemFlagsData::trusted();
        t.b.ins().store(flags, self.row, t.rt, RT_ROW);
        let tick = tick.unwrap_or_else(|| {
            let tick = t.b.ins().load(types::I64, flags, t.rt, RT_TICK);
            t.b.ins().iadd_imm_s(tick, 1)
        });
        t.b.ins().store(flags, tick, t.rt, RT_TICK);
        if self.errno_column {
            t.store_errno(0);
        }
        for (k, &(_, out)) in self.outputs.iter().enumerate() {
            let kv = t.b.ins().iconst(types::I64, i64::try_from(k).unwrap_or(0));
            t.b.ins()
                .store(MemFlagsData::trusted(), kv, t.rt, RT_OUTPUT);
            let v = if interpreted(k) {
                let node = t.b.ins().iconst(types::I32, i64::from(out.0));
                let v = t.call1("radcal_node", &[t.rt, node, self.depth]);
                t.check_fatal();
                v
            } else {
                // Every callback that can raise a fatal error is checked where it is called.
                t.start_budget();
                t.expr(out).map_err(|e| Failed::Output(k, e))?
            };
            self.store(t, k, v);
            if self.errno_column && k == 0 {
                let e = t.load(types::I64, RT_ERRNO);
                // 0, 1 or 2: the signed conversion, one instruction.
                let e = t.b.ins().fcvt_from_sint(types::F64, e);
                self.store(t, self.outputs.len(), e);
            }
        }
        let raised = t.load(types::I64, RT_RAISED);
        let (report, next) = (t.b.create_block(), t.b.create_block());
        t.b.ins().brif(raised, report, &[], next, &[]);
        t.b.seal_block(report);
        t.b.switch_to_block(report);
        let f = t.func("radcal_raised");
        t.b.ins().call(f, &[t.rt]);
        t.b.ins().jump(next, &[]);
        t.b.seal_block(next);
        t.b.switch_to_block(next);
        Ok(())
    }
}

/// A native function that hands the whole definition to the interpreter.
fn thunk(
    module: &mut JITModule,
    ctx: &mut cranelift_codegen::Context,
    fctx: &mut FunctionBuilderContext,
    imports: &Imports,
    kind: Kind,
    body: NodeId,
) {
    let mut b = FunctionBuilder::new(&mut ctx.func, fctx);
    let entry = b.create_block();
    b.append_block_params_for_function_params(entry);
    b.switch_to_block(entry);
    let params = b.block_params(entry).to_vec();
    let f = module.declare_func_in_func(imports.ids[kind.interpreter()], b.func);
    let p = module.target_config().pointer_type();
    let v = interpreted(&mut b, (f, p), kind, body, &params);
    b.ins().return_(&[v]);
    b.seal_all_blocks();
    b.finalize(module.target_config());
}

/// The interpreter computing all of `kind` (`body`) for a function whose parameters are
/// `params` (the runtime, the call depth, and a recursive function's own): a call of `f`,
/// the callback [`Kind::interpreter`] names (`p` is the pointer type).
fn interpreted(
    b: &mut FunctionBuilder<'_>,
    (f, p): (FuncRef, types::Type),
    kind: Kind,
    body: NodeId,
    params: &[Value],
) -> Value {
    let (rt, depth, args) = (params[0], params[1], &params[2..]);
    let id = match kind {
        Kind::Var(d) => d.0,
        Kind::Output => body.0,
        Kind::Func(v) => v.0,
    };
    let idv = b.ins().iconst(types::I32, i64::from(id));
    if !matches!(kind, Kind::Func(_)) {
        let call = b.ins().call(f, &[rt, idv, depth]);
        return b.inst_results(call)[0];
    }
    // A recursive function's values go in a stack slot.
    let size = u32::try_from(8 * args.len().max(1)).expect("at most ALIST values");
    let slot = b.create_sized_stack_slot(cranelift_codegen::ir::StackSlotData::new(
        cranelift_codegen::ir::StackSlotKind::ExplicitSlot,
        size,
        3,
    ));
    for (k, &a) in args.iter().enumerate() {
        let at = i32::try_from(8 * k).expect("at most ALIST values");
        b.ins().stack_store(p, a, slot, at);
    }
    let addr = b.ins().stack_addr(p, slot, 0);
    let n = b.ins().iconst(
        types::I32,
        i64::try_from(args.len()).expect("at most ALIST values"),
    );
    let call = b.ins().call(f, &[rt, idv, depth, addr, n]);
    b.inst_results(call)[0]
}

/// Translates a variable or output into the function in `ctx`.
/// What every function of one compilation shares.
struct Unit<'a> {
    calc: &'a Calc,
    imports: &'a Imports,
    /// Channels are columns of a batch.
    columns: bool,
    /// Channels that are uniforms: one value that every row reads.
    uniforms: Vec<std::ops::Range<i32>>,
    /// A batch keeps each math call's last arguments and value (see [`T::call1`]).
    reuse_calls: bool,
    /// A batch writes each row's error flag after its first output into one more column.
    errno_column: bool,
    /// Which channels the code reads (index: channel − 1).
    reads: &'a [bool],
}

fn define(
    module: &mut JITModule,
    ctx: &mut cranelift_codegen::Context,
    fctx: &mut FunctionBuilderContext,
    unit: &Unit<'_>,
    kind: Kind,
    body: NodeId,
) -> Result<(), Unsupported> {
    let columns = unit.columns;
    let mut b = FunctionBuilder::new(&mut ctx.func, fctx);
    let entry = b.create_block();
    b.append_block_params_for_function_params(entry);
    let params = b.block_params(entry).to_vec();
    let (rt, depth) = (params[0], params[1]);
    let exit = b.create_block();
    let fast = b.create_block();
    let mut t = T::new(b, module, unit, (rt, depth, exit), false);
    // The entry checks, before anything else, whether a "depth level" warning could fall due
    // inside; then the interpreter does it all, so the warnings come out as they should. How
    // deep the body goes is known only once it is translated: the constant is patched then.
    t.b.switch_to_block(entry);
    let due = t.load(types::I64, RT_DREPORT);
    let reach = t.b.ins().iconst(types::I64, 0);
    let deepest = t.b.ins().iadd(depth, reach);
    let due_here =
        t.b.ins()
            .icmp(IntCC::SignedGreaterThanOrEqual, deepest, due);
    // So does the recursion limit (native recursion reaches any depth), which the
    // interpreter then reports; and for a recursive function, the end of the stack budget.
    let limit = i64::try_from(MAX_DEPTH).unwrap_or(i64::MAX);
    let too_deep =
        t.b.ins()
            .icmp_imm_s(IntCC::SignedGreaterThan, deepest, limit);
    let mut slow_needed = t.b.ins().bor(due_here, too_deep);
    if let Kind::Func(..) = kind {
        let p = t.module.target_config().pointer_type();
        let sp = t.b.ins().get_stack_pointer(p);
        let floor = t.load(p, RT_STACK_LIMIT);
        let low = t.b.ins().icmp(IntCC::UnsignedLessThan, sp, floor);
        slow_needed = t.b.ins().bor(slow_needed, low);
    }
    let slow = t.b.create_block();
    t.b.ins().brif(slow_needed, slow, &[], fast, &[]);
    t.b.switch_to_block(slow);
    let f = t.func(kind.interpreter());
    let p = t.module.target_config().pointer_type();
    let v = interpreted(&mut t.b, (f, p), kind, body, &params);
    t.b.ins().return_(&[v]);
    t.b.switch_to_block(fast);
    if columns {
        let p = t.module.target_config().pointer_type();
        let cols = t.load(p, RT_COLS);
        let row = t.load(types::I64, RT_ROW);
        let byte = t.b.ins().imul_imm_s(row, 8);
        t.colbase = Some((cols, byte));
    }
    let value = match kind {
        Kind::Var(d) => t.var_body(d, body)?,
        Kind::Output => t.expr(body)?,
        Kind::Func(v) => t.native_body(v, body, &params[2..])?,
    };
    t.b.ins().return_(&[value]);
    if let Some(inst) = t.b.func.dfg.value_def(reach).inst() {
        t.b.func.replace(inst).iconst(types::I64, t.max_offset);
    }
    t.b.switch_to_block(exit);
    let zero = t.b.ins().f64const(0.0);
    t.b.ins().return_(&[zero]);
    t.b.seal_all_blocks();
    let cfg = t.module.target_config();
    t.b.finalize(cfg);
    Ok(())
}

/// Memory that does not change while generated code runs (the inputs, the column table,
/// the numbers hosts set between calls): its loads may be merged and moved out of loops.
fn fixed() -> MemFlagsData {
    MemFlagsData::trusted().with_readonly().with_can_move()
}

/// One inlined call of a user function.
struct Scope {
    name: VarId,
    args: List,
    /// The scope the arguments are computed in.
    parent: Option<usize>,
    /// Call depth of the caller, relative to the function's entry.
    offset: i64,
    /// `(computed, value)` for the first [`ALIST`] arguments.
    slots: Vec<(Variable, Variable)>,
    /// In a native recursive function's own scope: its parameters' values.
    values: Option<Vec<Value>>,
}

struct T<'a, 'f> {
    b: FunctionBuilder<'f>,
    module: &'a mut JITModule,
    calc: &'a Calc,
    imports: &'a Imports,
    refs: HashMap<FuncId, FuncRef>,
    rt: Value,
    depth: Value,
    exit: Block,
    scopes: Vec<Scope>,
    cur: Option<usize>,
    offset: i64,
    max_offset: i64,
    /// Variables being expanded in place (a cycle among them is called, not expanded).
    var_stack: Vec<DefId>,
    /// Values of variables already computed on the path to here, one map per open branch.
    known: Vec<HashMap<DefId, Value>>,
    /// Values of calls of pure functions (see [`T::pure`]) computed on the path to here, by
    /// the callee, the scope and the arguments' shape.
    known_calls: Vec<HashMap<String, Value>>,
    /// Whether a function's body reads its parameter on every path ([`T::param_always_read`]).
    reads_memo: HashMap<(DefId, u32), bool>,
    /// Whether a function's body is pure, by definition.
    /// (In a speculative row, by definition and whether the code speculates.)
    pure_defs: HashMap<(DefId, bool), bool>,
    ieee: bool,
    /// Channels are columns of a batch, read directly.
    columns: bool,
    /// Channels that are uniforms, read from the first row.
    uniforms: Vec<std::ops::Range<i32>>,
    /// In a batch: the column table and the byte offset of the row, loaded once.
    colbase: Option<(Value, Value)>,
    /// In a batch: the values of the uniforms the code reads, loaded before the loop.
    uniform_values: HashMap<i32, Value>,
    /// In a speculative row: the values of the columns it reads, loaded at its start.
    row_values: HashMap<i32, Value>,
    /// Inside a batch's loop, where the tick and the row change from one row to the next.
    in_loop: bool,
    /// Whether a math call with the arguments of its last call takes that call's value.
    reuse_calls: bool,
    /// In a batch's loop: `(computed, value)` of the variables whose memo is the row's
    /// (see [`T::row_memo`]), and those already expanded somewhere in the row's code.
    row_memo: HashMap<DefId, (Variable, Variable)>,
    row_memo_used: std::collections::HashSet<DefId>,
    /// In a batch's loop, a row computed speculatively (see [`BatchOptions::exact_rows`]):
    /// the sum of the values calcomp would test, and the block that computes the row again
    /// in the interpreter.
    spec: Option<(Variable, Block)>,
    /// In a speculative row: the tested values not yet added to the sum, one list per open
    /// branch (see [`T::speculate`]), and the values tested on the path to here, with the
    /// order they were tested in (an arm takes its own off at its end).
    pending: Vec<Vec<Value>>,
    tested: std::collections::HashSet<Value>,
    tested_order: Vec<Value>,
    /// In a speculative batch: whether the error flag is clear after the rows so far (a
    /// speculative row that clears it, calling a library function, leaves it clear; a row
    /// computed again leaves it as the interpreter does, in memory).
    errno_clear: Option<Variable>,
    /// Whether the values of both arms of the last [`T::branch`] were tested in their arm
    /// (or are numbers).
    arms_tested: bool,
    /// The number of instructions past which the definition being translated is left to
    /// the interpreter (see [`MAX_INSTRUCTIONS`]).
    budget: usize,
}

impl<'a, 'f> T<'a, 'f> {
    /// A translator of one function of `unit`: `rt` and `depth` its runtime and call depth,
    /// `exit` the block a fatal error leaves by; `in_loop` inside a batch's row loop.
    fn new(
        b: FunctionBuilder<'f>,
        module: &'a mut JITModule,
        unit: &Unit<'a>,
        (rt, depth, exit): (Value, Value, Block),
        in_loop: bool,
    ) -> Self {
        T {
            b,
            module,
            calc: unit.calc,
            imports: unit.imports,
            refs: HashMap::new(),
            rt,
            depth,
            exit,
            scopes: Vec::new(),
            cur: None,
            offset: 0,
            max_offset: 0,
            var_stack: Vec::new(),
            known: vec![HashMap::new()],
            known_calls: vec![HashMap::new()],
            pure_defs: HashMap::new(),
            reads_memo: HashMap::new(),
            ieee: unit.calc.mode == ErrorMode::Ieee,
            columns: unit.columns,
            uniforms: unit.uniforms.clone(),
            colbase: None,
            uniform_values: HashMap::new(),
            row_values: HashMap::new(),
            in_loop,
            row_memo: HashMap::new(),
            row_memo_used: std::collections::HashSet::new(),
            spec: None,
            pending: vec![Vec::new()],
            tested: std::collections::HashSet::new(),
            tested_order: Vec::new(),
            errno_clear: None,
            arms_tested: false,
            reuse_calls: in_loop && unit.reuse_calls,
            budget: MAX_INSTRUCTIONS,
        }
    }
}

impl T<'_, '_> {
    fn func_id(&mut self, id: FuncId) -> FuncRef {
        if let Some(&r) = self.refs.get(&id) {
            return r;
        }
        let r = self.module.declare_func_in_func(id, self.b.func);
        self.refs.insert(id, r);
        r
    }

    fn func(&mut self, name: &str) -> FuncRef {
        self.func_id(self.imports.ids[name])
    }

    fn load(&mut self, ty: types::Type, offset: i32) -> Value {
        // Only the error flag and the fatal flag change while generated code runs (and in a
        // batch's loop the tick and the row); the rest of `Rt` (memo table, columns, depth
        // bound) is fixed for a call.
        let changing = offset == RT_ERRNO
            || offset == RT_FATAL
            || offset == RT_RAISED
            || offset == RT_AGAIN
            || (self.in_loop && (offset == RT_TICK || offset == RT_ROW));
        let flags = if changing {
            MemFlagsData::trusted()
        } else {
            fixed()
        };
        self.b.ins().load(ty, flags, self.rt, offset)
    }

    /// Whether `v` is the value of a load that may move (which Cranelift may then fold
    /// into a use; one that stays before a batch's loop, or at a speculative row's start
    /// before a store, it cannot): the first factor of a product that must keep calcomp's
    /// 1·v. (Nor may an `fneg`, which Cranelift's rewrites may take away; the code makes
    /// none, see [`T::negate`].)
    fn rewritable(&self, v: Value) -> bool {
        let dfg = &self.b.func.dfg;
        dfg.value_def(v)
            .inst()
            .is_some_and(|i| match dfg.insts[i].opcode() {
                Opcode::Fneg => true,
                Opcode::Load => dfg.insts[i].memflags_data(dfg).is_none_or(|f| f.can_move()),
                _ => false,
            })
    }

    /// `−x`: its sign bit flipped, as an exclusive or with −0. Cranelift's `fneg` is the same
    /// instructions on x86-64, but it rewrites `−x·−y` as `x·y` (whose NaN has the other
    /// sign), so a product could not start from a negated first factor without calcomp's
    /// `1·v`; from this one it can.
    fn negate(&mut self, x: Value) -> Value {
        let mask = self.b.ins().f64const(-0.0);
        self.b.ins().bxor(x, mask)
    }

    /// Whether `v` is `−x` (see [`T::negate`]), and of which `x`.
    fn negation(&self, v: Value) -> Option<Value> {
        let dfg = &self.b.func.dfg;
        let i = dfg.value_def(v).inst()?;
        let [x, mask] = *dfg.inst_args(i) else {
            return None;
        };
        (dfg.insts[i].opcode() == Opcode::Bxor
            && self
                .number(mask)
                .is_some_and(|m| m.to_bits() == (-0.0f64).to_bits()))
        .then_some(x)
    }

    /// The number `v` is, if it is one other than NaN.
    fn number(&self, v: Value) -> Option<f64> {
        let dfg = &self.b.func.dfg;
        let i = dfg.value_def(v).inst()?;
        match dfg.insts[i] {
            InstructionData::UnaryIeee64 {
                opcode: Opcode::F64const,
                imm,
            } => Some(f64::from_bits(imm.bits())).filter(|x| !x.is_nan()),
            _ => None,
        }
    }

    fn store_errno(&mut self, code: i64) {
        if self.spec.is_some() {
            // A speculative row clears no flag (it notes that the flag is clear, if the row
            // ends), and one that would set it starts again.
            if code != 0 {
                self.bail();
            } else if let Some(clear) = self.errno_clear {
                let yes = self.b.ins().iconst(types::I8, 1);
                self.b.def_var(clear, yes);
            }
            return;
        }
        let v = self.b.ins().iconst(types::I64, code);
        self.b
            .ins()
            .store(MemFlagsData::trusted(), v, self.rt, RT_ERRNO);
    }

    fn call1(&mut self, name: &str, args: &[Value]) -> Value {
        // In a speculative row a math function called again with the same arguments has the
        // first call's value (the same bits; the error it may raise was tested there).
        let key = (self.spec.is_some() && super::runtime::math().iter().any(|m| m.0 == name)).then(
            || {
                let mut k = format!("{name}(");
                for &a in args {
                    match self.number(a) {
                        Some(x) => k.push_str(&format!("#{:x},", x.to_bits())),
                        None => k.push_str(&format!("{a},")),
                    }
                }
                k
            },
        );
        if let Some(k) = &key
            && let Some(&val) = self.known_calls.iter().rev().find_map(|m| m.get(k))
        {
            return val;
        }
        let v = self.call1_uncached(name, args);
        if let Some(k) = key
            && let Some(top) = self.known_calls.last_mut()
        {
            top.insert(k, v);
        }
        v
    }

    fn call1_uncached(&mut self, name: &str, args: &[Value]) -> Value {
        let f = self.func(name);
        if !self.reuse_calls || !super::runtime::math().iter().any(|m| m.0 == name) {
            let c = self.b.ins().call(f, args);
            return self.b.inst_results(c)[0];
        }
        // A math function gives the same value for the same arguments (bit for bit): the
        // last call here, in an earlier row or this one, is kept with its arguments. (The
        // error flag is the caller's: it tests the value, not what the call did.)
        let valid = self.b.declare_var(types::I8);
        let keys: Vec<Variable> = args
            .iter()
            .map(|_| self.b.declare_var(types::I64))
            .collect();
        let last = self.b.declare_var(types::F64);
        let bits: Vec<Value> = args
            .iter()
            .map(|&a| self.b.ins().bitcast(types::I64, MemFlagsData::new(), a))
            .collect();
        let mut same = self.b.use_var(valid);
        for (&k, &v) in keys.iter().zip(&bits) {
            let kept = self.b.use_var(k);
            let eq = self.b.ins().icmp(IntCC::Equal, kept, v);
            same = self.b.ins().band(same, eq);
        }
        let (hit, miss, join) = (
            self.b.create_block(),
            self.b.create_block(),
            self.b.create_block(),
        );
        let out = self.b.append_block_param(join, types::F64);
        self.b.ins().brif(same, hit, &[], miss, &[]);
        self.b.seal_block(hit);
        self.b.seal_block(miss);
        self.b.switch_to_block(hit);
        let kept = self.b.use_var(last);
        self.b.ins().jump(join, &[BlockArg::Value(kept)]);
        self.b.switch_to_block(miss);
        let c = self.b.ins().call(f, args);
        let v = self.b.inst_results(c)[0];
        let one = self.b.ins().iconst(types::I8, 1);
        self.b.def_var(valid, one);
        for (&k, &b) in keys.iter().zip(&bits) {
            self.b.def_var(k, b);
        }
        self.b.def_var(last, v);
        self.b.ins().jump(join, &[BlockArg::Value(v)]);
        self.b.seal_block(join);
        self.b.switch_to_block(join);
        out
    }

    /// Leaves the function if a callback reported a fatal error.
    fn check_fatal(&mut self) {
        let f = self.load(types::I64, RT_FATAL);
        let cont = self.b.create_block();
        self.b.ins().brif(f, self.exit, &[], cont, &[]);
        self.b.seal_block(cont);
        self.b.switch_to_block(cont);
    }

    /// Reports a fatal error and leaves; code after it is unreachable.
    fn die(&mut self, what: Die, id: u32) -> Value {
        if self.spec.is_some() {
            // The interpreter reports it, if the row really gets there.
            self.bail();
            return self.b.ins().f64const(0.0);
        }
        let f = self.func("radcal_die");
        let w = self.b.ins().iconst(types::I32, what as i64);
        let i = self.b.ins().iconst(types::I32, i64::from(id));
        self.b.ins().call(f, &[self.rt, w, i]);
        self.b.ins().jump(self.exit, &[]);
        let dead = self.b.create_block();
        self.b.seal_block(dead);
        self.b.switch_to_block(dead);
        self.b.ins().f64const(0.0)
    }

    /// Reports a warning (in quiet mode the callback only counts an error flag: see
    /// `cb_warn`).
    fn warn(&mut self, what: Warn, id: u32) {
        if self.spec.is_some() {
            self.bail();
            return;
        }
        let f = self.func("radcal_warn");
        let w = self.b.ins().iconst(types::I32, what as i64);
        let i = self.b.ins().iconst(types::I32, i64::from(id));
        self.b.ins().call(f, &[self.rt, w, i]);
    }

    /// In a speculative row: leaves for the block that computes the row in the interpreter;
    /// code after it is unreachable.
    fn bail(&mut self) {
        if let Some((_, again)) = self.spec {
            self.b.ins().jump(again, &[]);
            let dead = self.b.create_block();
            self.b.seal_block(dead);
            self.b.switch_to_block(dead);
        }
    }

    /// What a speculative row cannot do (a callback, a memo in memory): the batch is then
    /// compiled with the error protocol in every row.
    fn not_speculative(&self) -> Result<(), Unsupported> {
        match self.spec {
            Some(_) => Err(Unsupported("not speculative".into())),
            None => Ok(()),
        }
    }

    /// In a speculative row, `d` goes to the sum of tested values (a NaN or an infinity
    /// anywhere leaves it NaN or infinite). It waits in the open branch's list until the
    /// branch ends: a value that `d` is made from by operations that give a NaN or an
    /// infinity whenever it is one (a sum, a difference, a product, a negation, a square
    /// root, a quotient's numerator) is taken off that list, since `d` tells as much; the
    /// rest is added as a tree (see [`T::add_pending`]), not in a chain that the row's end
    /// would wait for.
    fn speculate(&mut self, d: Value) {
        if self.spec.is_none() || self.tested.contains(&d) {
            return;
        }
        let mut pending = std::mem::take(self.pending.last_mut().expect("a branch's list"));
        let dfg = &self.b.func.dfg;
        let mut stack = vec![d];
        let mut steps = 0;
        while let Some(v) = stack.pop() {
            if let Some(at) = pending.iter().position(|&p| p == v) {
                pending.remove(at);
                continue;
            }
            steps += 1;
            if steps > 64 {
                break;
            }
            let Some(inst) = dfg.value_def(v).inst() else {
                continue;
            };
            let args = dfg.inst_args(inst);
            match dfg.insts[inst].opcode() {
                Opcode::Fadd | Opcode::Fsub | Opcode::Fmul => stack.extend_from_slice(args),
                Opcode::Fdiv | Opcode::Fneg | Opcode::Fabs | Opcode::Sqrt => stack.push(args[0]),
                Opcode::Bxor => stack.extend(self.negation(v)),
                _ => {}
            }
        }
        pending.push(d);
        *self.pending.last_mut().expect("a branch's list") = pending;
        self.tested.insert(d);
        self.tested_order.push(d);
    }

    /// Adds the innermost list of tested values to the sum, pairwise, and clears it.
    fn add_pending(&mut self) {
        let Some((sum, _)) = self.spec else {
            return;
        };
        let mut level = std::mem::take(self.pending.last_mut().expect("a branch's list"));
        if level.is_empty() {
            return;
        }
        while level.len() > 1 {
            level = level
                .chunks(2)
                .map(|p| match *p {
                    [a, b] => self.b.ins().fadd(a, b),
                    _ => p[0],
                })
                .collect();
        }
        let s = self.b.use_var(sum);
        // The row's sum starts from 0: the first values added are the sum.
        let s = if self.number(s) == Some(0.0) {
            level[0]
        } else {
            self.b.ins().fadd(s, level[0])
        };
        self.b.def_var(sum, s);
    }

    /// Whether a speculative row has tested `v` where it was made, or `v` is a number.
    fn tested(&self, v: Value) -> bool {
        self.tested.contains(&v) || self.number(v).is_some_and(f64::is_finite)
    }

    fn depth_here(&mut self) -> Value {
        self.b.ins().iadd_imm_s(self.depth, self.offset)
    }

    /// `if c { then() } else { other() }` as blocks, giving the value of the branch taken.
    fn branch(
        &mut self,
        c: Value,
        then: impl FnOnce(&mut Self) -> Result<Value, Unsupported>,
        other: impl FnOnce(&mut Self) -> Result<Value, Unsupported>,
    ) -> Result<Value, Unsupported> {
        let (bt, be, join) = (
            self.b.create_block(),
            self.b.create_block(),
            self.b.create_block(),
        );
        let out = self.b.append_block_param(join, types::F64);
        self.b.ins().brif(c, bt, &[], be, &[]);
        // Each block has all its predecessors here: sealed, a variable read in it is the
        // value that reaches it (not a block parameter to be removed later).
        self.b.seal_block(bt);
        self.b.seal_block(be);
        self.b.switch_to_block(bt);
        let (v, v_tested) = self.arm(then)?;
        self.b.ins().jump(join, &[BlockArg::Value(v)]);
        self.b.switch_to_block(be);
        let (w, w_tested) = self.arm(other)?;
        self.b.ins().jump(join, &[BlockArg::Value(w)]);
        self.b.seal_block(join);
        self.b.switch_to_block(join);
        self.arms_tested = v_tested && w_tested;
        Ok(out)
    }

    /// One arm of [`T::branch`]: what it computes is known only inside it, and its tested
    /// values are added to the sum before it ends. Its value, and whether it was tested.
    fn arm(
        &mut self,
        code: impl FnOnce(&mut Self) -> Result<Value, Unsupported>,
    ) -> Result<(Value, bool), Unsupported> {
        self.known.push(HashMap::new());
        self.known_calls.push(HashMap::new());
        self.pending.push(Vec::new());
        // What the arm tests is tested on its path only.
        let before = self.tested_order.len();
        let v = code(self);
        let tested = v.as_ref().is_ok_and(|&v| self.tested(v));
        if v.is_ok() {
            self.add_pending();
        }
        for d in self.tested_order.drain(before..) {
            self.tested.remove(&d);
        }
        self.pending.pop();
        self.known.pop();
        self.known_calls.pop();
        v.map(|v| (v, tested))
    }

    /// The end of calfunc.c `libfunc` (and of `epow`): in source semantics a NaN result is a
    /// domain error and an infinite one a range error, unless the flag is already set; then a
    /// set flag gives 0 and a warning. The usual case (flag clear, finite result) takes two
    /// tests that branch the same way every time.
    fn flag_result(&mut self, d: Value, what: Warn, id: u32) -> Result<Value, Unsupported> {
        if self.spec.is_some() {
            // In source semantics a result that is not finite is an error; in the fast-math
            // one only a flag that inner code set is, and it started again there.
            if !self.ieee {
                self.speculate(d);
            }
            return Ok(d);
        }
        let e = self.load(types::I64, RT_ERRNO);
        let (bad, join) = (self.b.create_block(), self.b.create_block());
        let out = self.b.append_block_param(join, types::F64);
        let ok = [BlockArg::Value(d)];
        if self.ieee {
            self.b.ins().brif(e, bad, &[], join, &ok);
        } else {
            // A set flag, then a result that is not finite (d − d is NaN just for NaN and
            // ±Inf): two tests that the usual case passes.
            let finite = self.b.create_block();
            self.b.ins().brif(e, bad, &[], finite, &[]);
            self.b.seal_block(finite);
            self.b.switch_to_block(finite);
            let t = self.b.ins().fsub(d, d);
            let not_finite = self.b.ins().fcmp(FloatCC::Unordered, t, t);
            self.b.ins().brif(not_finite, bad, &[], join, &ok);
        }
        // (Every block is sealed once its predecessors are there: a variable read after the
        // test is then the value that reaches it, not a block parameter.)
        self.b.seal_block(bad);
        self.b.switch_to_block(bad);
        if !self.ieee {
            // A flag already set stays; else NaN is a domain error, Inf a range one.
            let flagged = self.b.ins().icmp_imm_s(IntCC::NotEqual, e, 0);
            let nan = self.b.ins().fcmp(FloatCC::Unordered, d, d);
            let (one, two) = (
                self.b.ins().iconst(types::I64, 1),
                self.b.ins().iconst(types::I64, 2),
            );
            let code = self.b.ins().select(nan, one, two);
            let new = self.b.ins().select(flagged, e, code);
            self.b
                .ins()
                .store(MemFlagsData::trusted(), new, self.rt, RT_ERRNO);
        }
        self.warn(what, id);
        let zero = self.b.ins().f64const(0.0);
        self.b.ins().jump(join, &[BlockArg::Value(zero)]);
        self.b.seal_block(join);
        self.b.switch_to_block(join);
        Ok(out)
    }

    /// A variable of [`Imports::row_memo`] in a batch's loop: every row is a new tick and
    /// nothing but the row's code computes it, so its memo lives in the row's SSA variables
    /// `(computed, value)`, cleared at the row's start. The first place the row's code
    /// expands it comes before every other on any path (the code only branches forward), so
    /// it computes without a test.
    fn row_memo(
        &mut self,
        d: DefId,
        (computed, value): (Variable, Variable),
        body: NodeId,
    ) -> Result<Value, Unsupported> {
        let compute = |t: &mut Self| {
            let v = t.expr(body)?;
            let yes = t.b.ins().iconst(types::I8, 1);
            t.b.def_var(computed, yes);
            t.b.def_var(value, v);
            Ok(v)
        };
        if self.row_memo_used.insert(d) {
            return compute(self);
        }
        let done = self.b.use_var(computed);
        self.branch(done, |t| Ok(t.b.use_var(value)), compute)
    }

    /// The body of a variable function: calcomp's per-tick memo around the expression.
    fn var_body(&mut self, d: DefId, body: NodeId) -> Result<Value, Unsupported> {
        self.not_speculative()?;
        let def = self.calc.module.def(d);
        let konst = def.kind == DefKind::Const;
        if konst && self.calc.features.rconst {
            self.warn(Warn::NonConst, d.0);
        }
        let memo = self.load(self.module.target_config().pointer_type(), RT_MEMO);
        let m = self.b.ins().iadd_imm_s(memo, i64::from(d.0) * 16);
        let t = self.b.ins().load(types::I64, MemFlagsData::trusted(), m, 0);
        let tick = self.load(types::I64, RT_TICK);
        // Generated code runs with a tick of 1 or more, and memo ticks never run ahead of the
        // clock: `t >= tick` is "computed this tick" or FROZEN (a `:` constant).
        let reuse = self
            .b
            .ins()
            .icmp(IntCC::UnsignedGreaterThanOrEqual, t, tick);
        self.branch(
            reuse,
            |t| Ok(t.b.ins().load(types::F64, MemFlagsData::trusted(), m, 8)),
            |t| {
                #[allow(clippy::cast_possible_wrap)]
                let mark = if konst {
                    t.b.ins().iconst(types::I64, FROZEN as i64)
                } else {
                    tick
                };
                t.b.ins().store(MemFlagsData::trusted(), mark, m, 0);
                let v = t.expr(body)?;
                t.b.ins().store(MemFlagsData::trusted(), v, m, 8);
                Ok(v)
            },
        )
    }

    /// Starts the instruction budget of a definition (an output) here.
    fn start_budget(&mut self) {
        self.budget = self.b.func.dfg.num_insts() + MAX_INSTRUCTIONS;
    }

    fn expr(&mut self, id: NodeId) -> Result<Value, Unsupported> {
        if self.b.func.dfg.num_insts() > self.budget {
            return Err(Unsupported(format!(
                "its code would be larger than {MAX_INSTRUCTIONS} instructions"
            )));
        }
        let m = &self.calc.module;
        match m.node(id) {
            Node::Num(x) => Ok(self.b.ins().f64const(x)),
            Node::Chan(n) if self.columns => {
                if !(1..=MAX_COLUMN).contains(&n) {
                    self.not_speculative()?;
                }
                Ok(self.column(n))
            }
            Node::Chan(n) => {
                let n = self.b.ins().iconst(types::I32, i64::from(n));
                let v = self.call1("radcal_chan", &[self.rt, n]);
                self.check_fatal();
                Ok(v)
            }
            Node::Var(v) => self.variable(v),
            Node::Arg(k) => self.argument(k),
            Node::Call { func, args } => self.call(id, func, args),
            Node::Neg(a) => {
                let x = self.expr(a)?;
                Ok(self.negate(x))
            }
            Node::Sum(l) | Node::Prod(l) => {
                let sum = matches!(m.node(id), Node::Sum(_));
                let items = m.items(l);
                let mut acc = None;
                for &k in items {
                    let v = self.expr(k)?;
                    acc = Some(match acc {
                        // A product of two or more starts from its first factor: calcomp's
                        // 1·v only quiets a signalling NaN, and on x86-64 the next product
                        // does (its NaN operand quieted, the first's when both are NaN). Not
                        // a load that may move, though (Cranelift could fold it into the next
                        // product as its second operand, see below).
                        None if !sum
                            && items.len() > 1
                            && cfg!(target_arch = "x86_64")
                            && !self.rewritable(v) =>
                        {
                            v
                        }
                        // The first step, as calcomp takes it: 0 + v (−0 becomes +0) and 1·v
                        // (which also keeps a loaded value out of the accumulator, see below),
                        // computed as v + 0 and v·1: the same bits (the only NaN is v's), and
                        // the number read from memory.
                        // A number: 0 + v (or 1·v) is a number too.
                        None if let Some(x) = self.number(v) => {
                            self.b.ins().f64const(if sum { x + 0.0 } else { x })
                        }
                        None => {
                            let c = self.b.ins().f64const(if sum { 0.0 } else { 1.0 });
                            if sum {
                                self.b.ins().fadd(v, c)
                            } else {
                                self.b.ins().fmul(v, c)
                            }
                        }
                        Some(a) => {
                            // A number that is not NaN as the accumulator (a first factor like
                            // `2*x`'s) goes second: the same bits, only the other operand can
                            // be NaN, and x86-64 takes a second operand from memory, where the
                            // first needs a register to be made in.
                            let (a, v) = if self.number(a).is_some() {
                                (v, a)
                            } else {
                                (a, v)
                            };
                            let r = if sum {
                                self.b.ins().fadd(a, v)
                            } else {
                                self.b.ins().fmul(a, v)
                            };
                            // When both are NaN, calcomp's loop keeps the accumulator's. On
                            // x86-64 the instruction does (SSE and AVX return the first
                            // source's NaN, and Cranelift keeps the accumulator first; the
                            // differential tests hold it to that); elsewhere, say so.
                            if cfg!(target_arch = "x86_64") {
                                r
                            } else {
                                let zero = self.b.ins().f64const(0.0);
                                let quiet = self.b.ins().fadd(a, zero);
                                let nan = self.b.ins().fcmp(FloatCC::Unordered, a, a);
                                self.b.ins().select(nan, quiet, r)
                            }
                        }
                    });
                }
                Ok(acc.unwrap_or_else(|| self.b.ins().f64const(if sum { 0.0 } else { 1.0 })))
            }
            Node::Sub(a, b) => {
                let x = self.expr(a)?;
                let y = self.expr(b)?;
                Ok(self.b.ins().fsub(x, y))
            }
            Node::Div(a, b) if matches!(m.node(b), Node::Num(x) if x != 0.0 && !x.is_nan()) => {
                // A number other than zero: no test, no branch.
                let den = self.expr(b)?;
                let num = self.expr(a)?;
                Ok(self.b.ins().fdiv(num, den))
            }
            Node::Div(a, b) if self.spec.is_some() => {
                // A zero (or, fast-math, NaN) divisor makes an infinite or NaN quotient.
                let den = self.expr(b)?;
                let num = self.expr(a)?;
                let q = self.b.ins().fdiv(num, den);
                self.speculate(q);
                Ok(q)
            }
            Node::Div(a, b) => {
                let den = self.expr(b)?;
                let zero = self.b.ins().f64const(0.0);
                let ieee = self.ieee;
                let cc = if ieee {
                    FloatCC::UnorderedOrEqual
                } else {
                    FloatCC::Equal
                };
                let z = self.b.ins().fcmp(cc, den, zero);
                self.branch(
                    z,
                    |t| {
                        t.warn(Warn::DivZero, 0);
                        t.store_errno(2);
                        Ok(if ieee { den } else { t.b.ins().f64const(0.0) })
                    },
                    |t| {
                        let num = t.expr(a)?;
                        Ok(t.b.ins().fdiv(num, den))
                    },
                )
            }
            Node::Pow(a, b) => {
                self.store_errno(0);
                let y = self.expr(b)?;
                let x = self.expr(a)?;
                let d = self.call1(if self.ieee { "ieee_pow" } else { "pow" }, &[x, y]);
                self.flag_result(d, Warn::IllegalPower, 0)
            }
        }
    }

    /// `$n` of the batch row: column n, or 0 past the last column.
    fn column(&mut self, n: i32) -> Value {
        if n < 1 {
            // The interpreter's channel read reports it, in its words.
            let n = self.b.ins().iconst(types::I32, i64::from(n));
            let v = self.call1("radcal_chan", &[self.rt, n]);
            self.check_fatal();
            return v;
        }
        if n > MAX_COLUMN {
            // Far channels read through the interpreter (0 past the last column).
            let n = self.b.ins().iconst(types::I32, i64::from(n));
            let v = self.call1("radcal_chan", &[self.rt, n]);
            self.check_fatal();
            return v;
        }
        // A batch has at least as many columns as the highest channel read (run_batch pads).
        let p = self.module.target_config().pointer_type();
        let Some((cols, byte)) = self.colbase else {
            return self.b.ins().f64const(0.0);
        };
        if let Some(&v) = self.uniform_values.get(&n).or(self.row_values.get(&n)) {
            return v;
        }
        let col = self.b.ins().load(p, fixed(), cols, (n - 1) * 8);
        let at = if self.uniforms.iter().any(|u| u.contains(&n)) {
            col
        } else {
            self.b.ins().iadd(col, byte)
        };
        self.b.ins().load(types::F64, fixed(), at, 0)
    }

    fn variable(&mut self, v: VarId) -> Result<Value, Unsupported> {
        let m = &self.calc.module;
        let Some(d) = m.top(v).filter(|&d| !m.def(d).is_func()) else {
            return Ok(self.die(Die::UndefinedVariable, v.0));
        };
        if matches!(m.node(m.def(d).body), Node::Num(_)) {
            // A number, kept in the memo slot (hosts change it in place between records).
            let p = self.module.target_config().pointer_type();
            let memo = self.load(p, RT_MEMO);
            let off = i32::try_from(u64::from(d.0) * 16 + 8)
                .map_err(|_| Unsupported("too many definitions".into()))?;
            return Ok(self.b.ins().load(types::F64, fixed(), memo, off));
        }
        // Once a variable is computed, every use that code reaches afterwards has its value
        // (the memo would give it for the rest of the tick), except a `:` one that warns at
        // each use.
        if let Some(&v) = self.known.iter().rev().find_map(|k| k.get(&d)) {
            return Ok(v);
        }
        let warns = m.def(d).kind == DefKind::Const && self.calc.features.rconst;
        let r = self.variable_value(d)?;
        if !warns && let Some(top) = self.known.last_mut() {
            top.insert(d, r);
        }
        Ok(r)
    }

    fn variable_value(&mut self, d: DefId) -> Result<Value, Unsupported> {
        let m = &self.calc.module;
        let body = m.def(d).body;
        if m.def(d).kind == DefKind::Var && inlinable(self.calc, body) && memo_free(self.calc, body)
        {
            // A small `=` variable of channels and arithmetic (whose variables are numbers, as
            // `inlinable` checks): computed where it is used.
            return self.expr(body);
        }
        if !self.var_stack.contains(&d)
            && (inlinable(self.calc, body) || self.imports.once.contains(&d))
        {
            // Small variables, and those read at one place, are expanded there, memo and
            // all: no call.
            self.var_stack.push(d);
            let r = match self.row_memo.get(&d).copied() {
                Some(memo) => self.row_memo(d, memo, body),
                None => self.var_body(d, body),
            };
            self.var_stack.pop();
            return r;
        }
        let Some(&fid) = self.imports.vars.get(&d) else {
            return Err(Unsupported(format!("{} was not collected", m.def(d).name)));
        };
        self.not_speculative()?;
        let f = self.func_id(fid);
        let depth = self.depth_here();
        let c = self.b.ins().call(f, &[self.rt, depth]);
        let r = self.b.inst_results(c)[0];
        self.check_fatal();
        Ok(r)
    }

    /// Parameter `k` of the current scope: computed at its first use, in the caller's scope.
    fn argument(&mut self, k: u32) -> Result<Value, Unsupported> {
        let Some(si) = self.cur else {
            return Err(Unsupported("a parameter outside a function".into()));
        };
        let (args, name) = (self.scopes[si].args, self.scopes[si].name);
        let idx = k as usize - 1;
        if let Some(values) = &self.scopes[si].values {
            return Ok(match values.get(idx) {
                Some(&v) => v,
                None => self.die(Die::TooFewArguments, name.0),
            });
        }
        let Some(expr) = self.calc.module.item(args, idx) else {
            return Ok(self.die(Die::TooFewArguments, name.0));
        };
        if idx >= ALIST || self.direct(expr) {
            return self.in_caller(si, |t| t.expr(expr));
        }
        let (done, val) = self.scopes[si].slots[idx];
        let compute = |t: &mut Self| {
            let v = t.in_caller(si, |t| t.expr(expr))?;
            t.b.def_var(val, v);
            let one = t.b.ins().iconst(types::I8, 1);
            t.b.def_var(done, one);
            Ok(v)
        };
        let have = self.b.use_var(done);
        // Where the code before says (the usual case: no branch since the slot was
        // cleared, or since it was computed), no test.
        match self.int_number(have) {
            Some(0) => compute(self),
            Some(_) => Ok(self.b.use_var(val)),
            None => self.branch(have, |t| Ok(t.b.use_var(val)), compute),
        }
    }

    /// The integer `v` is, if it is a constant.
    fn int_number(&self, v: Value) -> Option<i64> {
        let dfg = &self.b.func.dfg;
        let i = dfg.value_def(v).inst()?;
        match dfg.insts[i] {
            InstructionData::UnaryImm {
                opcode: Opcode::Iconst,
                imm,
            } => Some(imm.bits()),
            _ => None,
        }
    }

    /// Whether computing an argument again at each use is the same as computing it once: a
    /// number, a channel (the same record), a parameter of the caller (cached there), an `=`
    /// variable (cached per tick). Such arguments need no slot of their own.
    fn direct(&self, expr: NodeId) -> bool {
        let m = &self.calc.module;
        match m.node(expr) {
            Node::Num(_) | Node::Chan(_) | Node::Arg(_) => true,
            Node::Var(v) => m.top(v).is_some_and(|d| {
                let d = m.def(d);
                !d.is_func() && (d.kind == DefKind::Var || matches!(m.node(d.body), Node::Num(_)))
            }),
            _ => false,
        }
    }

    /// Runs `f` in the scope where the arguments of scope `si` are computed.
    fn in_caller<R>(&mut self, si: usize, f: impl FnOnce(&mut Self) -> R) -> R {
        let (cur, offset) = (self.cur, self.offset);
        self.cur = self.scopes[si].parent;
        self.offset = self.scopes[si].offset;
        let r = f(self);
        self.cur = cur;
        self.offset = offset;
        r
    }

    /// The slot a function-valued parameter names (calfunc.c `eargf`, resolved statically).
    fn callee_of_arg(&mut self, k: u32) -> Result<Result<VarId, Value>, Unsupported> {
        let mut s = self.cur;
        let mut n = k as usize;
        loop {
            let Some(si) = s else {
                return Err(Unsupported(
                    "a function parameter outside a function".into(),
                ));
            };
            if self.scopes[si].values.is_some() {
                return Err(Unsupported(
                    "a recursive function called with a function".into(),
                ));
            }
            let (args, name, parent) = (
                self.scopes[si].args,
                self.scopes[si].name,
                self.scopes[si].parent,
            );
            let Some(e) = self.calc.module.item(args, n - 1) else {
                return Ok(Err(self.die(Die::TooFewArguments, name.0)));
            };
            match self.calc.module.node(e) {
                Node::Var(v) => return Ok(Ok(v)),
                Node::Arg(j) => {
                    n = j as usize;
                    s = parent;
                }
                _ => return Ok(Err(self.die(Die::NotAFunction, name.0))),
            }
        }
    }

    fn call(&mut self, id: NodeId, func: Callee, args: List) -> Result<Value, Unsupported> {
        let v = match func {
            Callee::Var(v) => v,
            Callee::Arg(k) => match self.callee_of_arg(k)? {
                Ok(v) => v,
                Err(dead) => return Ok(dead),
            },
        };
        self.max_offset = self.max_offset.max(self.offset + 1);
        if let Some(r) = self.native_call(v, args)? {
            return Ok(r);
        }
        let m = &self.calc.module;
        if let Some(d) = m.top(v).filter(|&d| m.def(d).is_func()) {
            if self.calling(v) || (self.cur.is_none() && self.imports.recursive.contains(&v)) {
                return self.interpret(id, format!("{}() is recursive", m.slot(v).name));
            }
            let body = m.def(d).body;
            // A pure function called again with the same arguments in the same scope, where
            // the first call dominates: its value (Radiance computes it again, to the same bits).
            let key = self.pure_call(d, args).then(|| {
                let mut k = format!("{}@{:?}(", v.0, self.cur);
                for &a in self.calc.module.items(args) {
                    crate::ir::shape::key(&self.calc.module, a, &mut k);
                    k.push(',');
                }
                k
            });
            if let Some(k) = &key
                && let Some(&val) = self.known_calls.iter().rev().find_map(|m| m.get(k))
            {
                return Ok(val);
            }
            let r = self.inline(v, args, body)?;
            if let Some(k) = key
                && let Some(top) = self.known_calls.last_mut()
            {
                top.insert(k, r);
            }
            return Ok(r);
        }
        let Some(lib) = m.slot(v).lib else {
            return Ok(self.die(Die::UndefinedFunction, v.0));
        };
        match self.calc.library[lib].imp {
            Imp::Core(c) => self.core(c, v, args),
            Imp::Host(_) => {
                let name = self.calc.library[lib].name.clone();
                self.interpret(id, format!("{name}() is a host function"))
            }
        }
    }

    /// Whether a call of the function `d` with `args` has no effect but its value: its body
    /// and the arguments only do arithmetic (no library call, which touches the error flag;
    /// no division but by a number other than 0; no power, which calls `pow`), reading
    /// numbers, channels, variables (memoised) and parameters, and calling pure functions.
    fn pure_call(&mut self, d: DefId, args: List) -> bool {
        let items = self.calc.module.items(args).to_vec();
        self.pure_def(d, 0) && items.iter().all(|&a| self.pure(a, 0))
    }

    fn pure_def(&mut self, d: DefId, depth: u32) -> bool {
        let key = (d, self.spec.is_some());
        if let Some(&p) = self.pure_defs.get(&key) {
            return p;
        }
        // Recursion is not pure here (it is not inlined anyway).
        self.pure_defs.insert(key, false);
        let body = self.calc.module.def(d).body;
        let p = depth < 32 && self.pure(body, depth + 1);
        self.pure_defs.insert(key, p);
        p
    }

    fn pure(&mut self, id: NodeId, depth: u32) -> bool {
        let m = &self.calc.module;
        match m.node(id) {
            // A `:` constant warns at each read where the host says so (unless it is a
            // number): not pure there.
            Node::Var(v) => {
                !(self.calc.features.rconst
                    && m.top(v).is_some_and(|d| {
                        m.def(d).kind == DefKind::Const
                            && !matches!(m.node(m.def(d).body), Node::Num(_))
                    }))
            }
            Node::Num(_) | Node::Chan(_) | Node::Arg(_) => true,
            Node::Neg(a) => self.pure(a, depth),
            Node::Sum(l) | Node::Prod(l) => {
                let items = m.items(l).to_vec();
                items.into_iter().all(|k| self.pure(k, depth))
            }
            Node::Sub(a, b) => self.pure(a, depth) && self.pure(b, depth),
            // In a speculative row an error is tested where it is raised (and the row then
            // computed again): a division, a power or a call of the library gives a value,
            // the same for the same operands.
            Node::Div(a, b) | Node::Pow(a, b) if self.spec.is_some() => {
                self.pure(a, depth) && self.pure(b, depth)
            }
            Node::Div(a, b) => {
                matches!(m.node(b), Node::Num(x) if x != 0.0 && !x.is_nan()) && self.pure(a, depth)
            }
            Node::Pow(..) => false,
            Node::Call {
                func: Callee::Var(v),
                args,
            } => match m.top(v).filter(|&d| m.def(d).is_func()) {
                Some(d) => {
                    let items = m.items(args).to_vec();
                    self.pure_def(d, depth) && items.into_iter().all(|k| self.pure(k, depth))
                }
                None if self.spec.is_some() => {
                    let lib = m.slot(v).lib.map(|l| &self.calc.library[l].imp);
                    let items = m.items(args).to_vec();
                    matches!(lib, Some(Imp::Core(_)))
                        && items.into_iter().all(|k| self.pure(k, depth))
                }
                None => false,
            },
            Node::Call { .. } => false,
        }
    }

    /// Hands a call to the interpreter: possible only where no parameter is in scope.
    fn interpret(&mut self, id: NodeId, why: String) -> Result<Value, Unsupported> {
        if self.cur.is_some() {
            return Err(Unsupported(why));
        }
        self.not_speculative()?;
        let n = self.b.ins().iconst(types::I32, i64::from(id.0));
        let depth = self.depth_here();
        let v = self.call1("radcal_node", &[self.rt, n, depth]);
        self.check_fatal();
        Ok(v)
    }

    /// Whether computing `id` reads parameter `k` of its scope on every path (calcomp
    /// computes a parameter at its first read): through operators, both arms of an `if`, the
    /// index or every item of a `select`, the arguments the other core functions take, and
    /// the parameters a user function always reads (once per function and parameter in a
    /// compilation; a function on its own chain of calls reads nothing). (Where it says so
    /// wrongly, a speculative row computes an argument calcomp would not: the same values,
    /// or a row computed again.)
    fn always_reads(&mut self, id: NodeId, k: u32) -> bool {
        let m = &self.calc.module;
        match m.node(id) {
            Node::Arg(j) => j == k,
            Node::Num(_) | Node::Chan(_) | Node::Var(_) => false,
            Node::Neg(a) => self.always_reads(a, k),
            Node::Sum(l) | Node::Prod(l) => {
                let items = m.items(l).to_vec();
                items.into_iter().any(|e| self.always_reads(e, k))
            }
            Node::Sub(a, b) | Node::Div(a, b) | Node::Pow(a, b) => {
                self.always_reads(a, k) || self.always_reads(b, k)
            }
            Node::Call {
                func: Callee::Var(v),
                args,
            } => {
                let items = m.items(args).to_vec();
                if let Some(d) = m.top(v).filter(|&d| m.def(d).is_func()) {
                    return (0..items.len()).any(|i| {
                        self.always_reads(items[i], k) && self.param_always_read(d, i as u32 + 1)
                    });
                }
                let lib = m.slot(v).lib.map(|l| &self.calc.library[l]);
                let declared = lib.map_or(0, |f| f.nargs);
                let taken = match lib.map(|f| f.imp) {
                    Some(Imp::Core(Core::If)) => {
                        return items.first().is_some_and(|&c| self.always_reads(c, k))
                            || (items.len() == 3
                                && self.always_reads(items[1], k)
                                && self.always_reads(items[2], k));
                    }
                    // The index, or every item (a row whose index is out of range is
                    // computed again; one whose index is 0 reads no item, and computes its
                    // argument for nothing).
                    Some(Imp::Core(Core::Select)) => {
                        return items.first().is_some_and(|&c| self.always_reads(c, k))
                            || (items.len() > 1
                                && items[1..].iter().all(|&e| self.always_reads(e, k)));
                    }
                    Some(Imp::Core(Core::Min | Core::Max)) => items.len(),
                    // The others read the arguments they declare (calcomp leaves the rest).
                    Some(Imp::Core(_)) => declared,
                    _ => 0,
                };
                items
                    .into_iter()
                    .take(taken)
                    .any(|e| self.always_reads(e, k))
            }
            Node::Call { .. } => false,
        }
    }

    /// Whether the body of function `d` reads its parameter `k` on every path (memoised).
    fn param_always_read(&mut self, d: DefId, k: u32) -> bool {
        if let Some(&r) = self.reads_memo.get(&(d, k)) {
            return r;
        }
        // A call of `d` inside its own body reads nothing (it is not expanded anyway).
        self.reads_memo.insert((d, k), false);
        let r = self.always_reads(self.calc.module.def(d).body, k);
        self.reads_memo.insert((d, k), r);
        r
    }

    /// A `(computed, value)` pair of SSA variables, not computed from here on.
    fn cleared_slot(&mut self) -> (Variable, Variable) {
        let computed = self.b.declare_var(types::I8);
        let value = self.b.declare_var(types::F64);
        let no = self.b.ins().iconst(types::I8, 0);
        self.b.def_var(computed, no);
        let zero = self.b.ins().f64const(0.0);
        self.b.def_var(value, zero);
        (computed, value)
    }

    /// Whether `v` is being expanded in the scope code is made in, or in a scope that calls
    /// it: calling it again there is recursion. (An argument is computed in its caller's
    /// scope: `f(f(x))` expands `f` twice, one after the other.)
    fn calling(&self, v: VarId) -> bool {
        let mut s = self.cur;
        while let Some(k) = s {
            if self.scopes[k].name == v {
                return true;
            }
            s = self.scopes[k].parent;
        }
        false
    }

    fn inline(&mut self, v: VarId, args: List, body: NodeId) -> Result<Value, Unsupported> {
        let n = (args.len as usize).min(ALIST);
        let slots = (0..n).map(|_| self.cleared_slot()).collect();
        self.scopes.push(Scope {
            name: v,
            args,
            parent: self.cur,
            offset: self.offset,
            slots,
            values: None,
        });
        let (cur, offset) = (self.cur, self.offset);
        self.cur = Some(self.scopes.len() - 1);
        self.offset += 1;
        let r = self.hoist_arguments(v, args).and_then(|()| self.expr(body));
        self.cur = cur;
        self.offset = offset;
        r
    }

    /// The body of the native recursive function `v`, whose parameters are `values`: in a
    /// scope of its own, one call deep.
    fn native_body(
        &mut self,
        v: VarId,
        body: NodeId,
        values: &[Value],
    ) -> Result<Value, Unsupported> {
        self.scopes.push(Scope {
            name: v,
            args: List { start: 0, len: 0 },
            parent: None,
            offset: 0,
            slots: Vec::new(),
            values: Some(values.to_vec()),
        });
        self.cur = Some(self.scopes.len() - 1);
        self.offset = 1;
        self.max_offset = 1;
        let r = self.expr(body);
        self.cur = None;
        self.offset = 0;
        r
    }

    /// A call of a recursive function compiled as a native function of its own, where every
    /// parameter has an argument that can be computed before the call without a difference
    /// calcomp could show ([`T::silent`]: it raises no flag, reads nothing that could fail,
    /// calls nothing, and gives the same value at any time in the call): its arguments are
    /// computed in the caller, in order, and passed as values. `None` for any other call.
    fn native_call(&mut self, v: VarId, args: List) -> Result<Option<Value>, Unsupported> {
        let Some(&(id, n)) = self.imports.funcs.get(&v) else {
            return Ok(None);
        };
        let m = &self.calc.module;
        if (args.len as usize) < n {
            return Ok(None);
        }
        let items: Vec<NodeId> = m.items(args)[..n].to_vec();
        if !items.iter().all(|&e| self.silent(e, self.cur, 0)) {
            return Ok(None);
        }
        self.not_speculative()?;
        let mut vals = vec![self.rt, self.depth_here()];
        for e in items {
            vals.push(self.expr(e)?);
        }
        let f = self.func_id(id);
        let call = self.b.ins().call(f, &vals);
        let r = self.b.inst_results(call)[0];
        self.check_fatal();
        Ok(Some(r))
    }

    /// Whether computing `id` in scope `scope` raises no error flag and no fatal error, calls
    /// nothing, and gives the same value whenever it is computed in the same evaluation:
    /// numbers, columns of a batch, numbers kept in variables, parameters that are values
    /// (or are computed already, or whose arguments are silent in their turn), and sums,
    /// differences, products and negations of those. (A quotient may divide by zero; a
    /// power clears the error flag.)
    fn silent(&mut self, id: NodeId, scope: Option<usize>, depth: u32) -> bool {
        let m = &self.calc.module;
        match m.node(id) {
            Node::Num(_) => true,
            Node::Chan(c) => self.columns && (1..=MAX_COLUMN).contains(&c),
            Node::Var(v) => m.top(v).is_some_and(|d| {
                let d = m.def(d);
                !d.is_func() && matches!(m.node(d.body), Node::Num(_))
            }),
            Node::Neg(a) => self.silent(a, scope, depth),
            Node::Sub(a, b) => self.silent(a, scope, depth) && self.silent(b, scope, depth),
            Node::Sum(l) | Node::Prod(l) => {
                let items = m.items(l).to_vec();
                items.into_iter().all(|e| self.silent(e, scope, depth))
            }
            Node::Arg(k) => {
                let Some(si) = scope else { return false };
                let idx = k as usize - 1;
                if let Some(values) = &self.scopes[si].values {
                    return idx < values.len();
                }
                if let Some(&(done, _)) = self.scopes[si].slots.get(idx) {
                    let have = self.b.use_var(done);
                    if self.int_number(have).is_some_and(|c| c != 0) {
                        return true;
                    }
                }
                let parent = self.scopes[si].parent;
                match self.calc.module.item(self.scopes[si].args, idx) {
                    Some(e) if depth < 8 => self.silent(e, parent, depth + 1),
                    _ => false,
                }
            }
            Node::Div(..) | Node::Pow(..) | Node::Call { .. } => false,
        }
    }

    /// In a speculative row, the arguments the body reads on every path are computed at the
    /// call, once, instead of at their first read. Where that read is in both arms of an
    /// `if` each arm would compute the argument, and a call nested in such arguments would
    /// make code twice as large at each level. The row computes the same values (an error is
    /// tested where it is raised, and the row then computed again in the interpreter, which
    /// keeps calcomp's order); with the error protocol in the row, an argument is computed
    /// where calcomp computes it.
    fn hoist_arguments(&mut self, v: VarId, args: List) -> Result<(), Unsupported> {
        let Some(d) = self.calc.module.top(v).filter(|_| self.spec.is_some()) else {
            return Ok(());
        };
        for idx in 0..(args.len as usize).min(ALIST) {
            let Some(expr) = self.calc.module.item(args, idx) else {
                break;
            };
            if !self.direct(expr) && self.param_always_read(d, idx as u32 + 1) {
                self.argument(idx as u32 + 1)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calc::env::Channels;
    use crate::host::Host;

    fn recursive_names(text: &str) -> Vec<String> {
        let mut calc = Calc::new(Host::Rcalc);
        calc.load(None, text, &mut Channels(vec![])).expect("loads");
        let mut names: Vec<String> = recursive_functions(&calc)
            .into_iter()
            .map(|v| calc.module.slot(v).name.clone())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn recursive_functions_are_those_in_a_cycle_of_calls() {
        assert_eq!(recursive_names("f(x)=if(x,f(x-1),0);$1=f(3)"), ["f"]);
        assert_eq!(
            recursive_names("a(x)=b(x)+1;b(x)=if(x,a(x-1),0);c(x)=a(x);$1=c(1)"),
            ["a", "b"]
        );
        // Through a function passed by name (to one that names no function itself).
        assert_eq!(
            recursive_names("ap(f,x)=f(x);g(x)=if(x,ap(g,x-1),1);h(x)=ap(sqrt,x);$1=g(2)+h(4)"),
            ["g"]
        );
        // A chain that ends in a cycle of two, and a long chain without one.
        assert_eq!(
            recursive_names("f1(x)=f2(x);f2(x)=f3(x)+1;f3(x)=if(x,f2(x-1),0);$1=f1(1)"),
            ["f2", "f3"]
        );
        let chain: String = (1..=5000)
            .map(|i| format!("g{i}(x)=g{}(x)+1;", i + 1))
            .chain(["g5001(x)=x;$1=g1(0)".to_owned()])
            .collect();
        assert!(recursive_names(&chain).is_empty());
    }
}
