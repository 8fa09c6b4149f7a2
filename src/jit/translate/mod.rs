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

mod analysis;
mod batch;
mod call;
mod define;
mod emit;
mod expr;
mod library;
mod protocol;

use analysis::*;
use batch::*;
use define::*;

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
    /// variables of the row (see [`Translator::row_memo`]).
    row_memo: Vec<DefId>,
    /// The functions that can call themselves ([`recursive_functions`]).
    recursive: std::collections::HashSet<VarId>,
    /// Those compiled as native functions of their own, `(rt, depth, parameters) -> value`,
    /// with their number of parameters: see [`Translator::native_call`].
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
    for e in crate::calc::library::entries() {
        list.push((e.symbol, sig(m, &[f64t, f64t][..e.nargs()], Some(f64t))));
    }
    let mut ids = HashMap::new();
    for (name, s) in list {
        let id = m
            .declare_function(name, Linkage::Import, &s)
            .map_err(|e| JitError::Module(e.to_string()))?;
        ids.insert(name, id);
    }
    Ok(ids)
}

/// Translates what `calc` computes into native functions of `module`, finalized: a batch
/// over columns (with `columns`, as `opts` say) or a function per output. In three phases:
/// what is declared and decided first ([`Plan::declare`]), the functions translated while
/// their machine code is made ([`Workshop`]), and the entry points taken ([`Plan::finish`]).
pub(crate) fn build(
    module: &mut JITModule,
    calc: &Calc,
    columns: bool,
    opts: &BatchOptions,
) -> Result<Built, JitError> {
    let plan = Plan::declare(module, calc, columns, opts)?;
    let unit = Unit {
        calc,
        imports: &plan.imports,
        columns,
        uniforms: opts.uniforms.clone(),
        reuse_calls: opts.reuse_calls,
        errno_column: opts.errno_column,
        reads: &plan.reads,
    };
    let count =
        plan.functions.len() + plan.outs.len() + plan.recursive.len() + usize::from(columns);
    // The batch first: the largest, its machine code made while the rest is translated.
    let (made, code_bytes) = codegen::compile_while(module, count, |module, post| {
        let mut shop = Workshop::new(module, post);
        let batch = if columns {
            Some(shop.batch(&unit, plan.speculative)?)
        } else {
            None
        };
        let fallbacks = shop.definitions(&unit, &plan);
        Ok((batch, fallbacks))
    })?;
    plan.finish(module, calc, made, code_bytes)
}

/// What [`build`] declares and decides before it translates anything.
struct Plan {
    imports: Imports,
    /// Which channels the code reads (index: channel − 1), and whether it reads channels past
    /// [`MAX_COLUMN`] too.
    reads: Vec<bool>,
    far_channels: bool,
    /// The recursive functions, in the order of their slots (those in [`Imports::funcs`] are
    /// native functions of their own).
    recursive: Vec<VarId>,
    /// The variables compiled as functions of their own.
    functions: Vec<DefId>,
    /// Outside a batch: each output's channel, body and function.
    outs: Vec<(i32, NodeId, FuncId)>,
    /// Whether a batch's rows are computed speculatively (unless that fails).
    speculative: bool,
    /// The signature of a variable's or an output's function: `(rt, depth) -> value`.
    native: Signature,
}

/// Declares the function `name`, local to the module, of signature `s`.
fn declared(module: &mut JITModule, name: &str, s: &Signature) -> Result<FuncId, JitError> {
    module
        .declare_function(name, Linkage::Local, s)
        .map_err(|e| JitError::Module(e.to_string()))
}

/// Whether the definition `d` is a number (which hosts set between records).
fn is_number(calc: &Calc, d: DefId) -> bool {
    matches!(calc.module.node(calc.module.def(d).body), Node::Num(_))
}

impl Plan {
    /// Declares the imports, then the functions of the variables, of the recursive functions
    /// and (outside a batch) of the outputs, and decides which variables are expanded where
    /// they are read and whether a batch's rows can be speculative.
    fn declare(
        module: &mut JITModule,
        calc: &Calc,
        columns: bool,
        opts: &BatchOptions,
    ) -> Result<Plan, JitError> {
        let ids = declare_imports(module)?;
        let p = module.target_config().pointer_type();
        let native = sig(module, &[p, types::I64], Some(types::F64));
        let (defs, reads, far_channels) = reachable_vars(calc);
        let mut vars = HashMap::new();
        for &d in &defs {
            vars.insert(d, declared(module, &format!("var{}", d.0), &native)?);
        }
        let once = read_once(calc, &defs);
        let recursive = recursive_functions(calc);
        let mut rec_sorted: Vec<VarId> = recursive.iter().copied().collect();
        rec_sorted.sort_by_key(|v| v.0);
        let funcs = declare_recursive(module, calc, &rec_sorted)?;
        let speculative = columns
            && !opts.exact_rows
            && !far_channels
            && speculates(calc, &defs, &once, &recursive);
        // Then the row's code alone computes the variables it expands, and their memo can be
        // the row's.
        let row_memo = defs
            .iter()
            .copied()
            .filter(|&d| {
                let body = calc.module.def(d).body;
                speculative
                    && !is_number(calc, d)
                    && (once.contains(&d) || inlinable(calc, body) && !memo_free(calc, body))
            })
            .collect();
        // A batch computes its outputs inline, in one loop ([`fused_batch`]); otherwise each
        // output is a function of its own.
        let mut outs = Vec::new();
        if !columns {
            for (k, o) in calc.module.outputs.iter().enumerate() {
                let id = declared(module, &format!("out{k}"), &native)?;
                outs.push((o.chan, o.body, id));
            }
        }
        // The variables compiled as functions of their own: not numbers (hosts set those
        // between records: code reads them live from their memo slots), nor those expanded
        // wherever they are used (a body that reads no other computed variable never expands
        // into itself).
        let functions = defs
            .iter()
            .copied()
            .filter(|&d| {
                !is_number(calc, d)
                    && !inlinable(calc, calc.module.def(d).body)
                    && !once.contains(&d)
            })
            .collect();
        Ok(Plan {
            imports: Imports {
                ids,
                vars,
                once,
                row_memo,
                recursive,
                funcs,
            },
            reads,
            far_channels,
            recursive: rec_sorted,
            functions,
            outs,
            speculative,
            native,
        })
    }

    /// The module's functions finalized, and what the rest of the JIT needs of them: the
    /// batch's entry point (from [`Workshop::batch`]) or the outputs' functions; `made` is
    /// the batch and the definitions left to the interpreter ([`Workshop::definitions`]).
    fn finish(
        self,
        module: &mut JITModule,
        calc: &Calc,
        (batch, mut fallbacks): (Option<BatchMade>, Vec<String>),
        code_bytes: usize,
    ) -> Result<Built, JitError> {
        let (batch_id, call_depth, speculative) = match batch {
            Some(made) => {
                fallbacks.extend(made.fallbacks);
                (Some(made.id), made.call_depth, made.speculative)
            }
            None => (None, 0, self.speculative),
        };
        module
            .finalize_definitions()
            .map_err(|e| JitError::Module(e.to_string()))?;
        // SAFETY: the function was defined with the `BatchFn` signature
        // ([`Workshop::batch`]).
        let batch = batch_id.map(|id| unsafe {
            std::mem::transmute::<*const u8, BatchFn>(module.get_finalized_function(id))
        });
        let outputs = if batch.is_some() {
            calc.module.outputs.iter().map(|o| (o.chan, None)).collect()
        } else {
            self.outs
                .iter()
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
            max_chan: i32::try_from(self.reads.len()).unwrap_or(MAX_COLUMN),
            far_channels: self.far_channels,
            reads: self.reads,
            speculative,
            call_depth,
            code_bytes,
        })
    }
}

/// Declares each recursive function with no more parameters than a call keeps values for as
/// a native function of its own (its parameters are values, see
/// [`Translator::native_call`]), in the order given: those declared, with their number of
/// parameters.
fn declare_recursive(
    module: &mut JITModule,
    calc: &Calc,
    recursive: &[VarId],
) -> Result<HashMap<VarId, (FuncId, usize)>, JitError> {
    let mut funcs = HashMap::new();
    for &v in recursive {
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
        funcs.insert(v, (declared(module, &format!("fn{}", v.0), &fsig)?, n));
    }
    Ok(funcs)
}

/// Whether a batch's rows can be speculative, as far as the definitions go. A speculative
/// row calls nothing back: not a variable compiled as a function of its own (whose memo is
/// in memory), nor the host (for a channel past the columns, a host function) or the
/// interpreter (a recursive function); and no `:` constant but a number (its memo outlives
/// the row) is expanded in it.
fn speculates(
    calc: &Calc,
    defs: &[DefId],
    once: &std::collections::HashSet<DefId>,
    recursive: &std::collections::HashSet<VarId>,
) -> bool {
    !calls_back(calc, recursive)
        && defs.iter().all(|&d| {
            let def = calc.module.def(d);
            is_number(calc, d)
                || def.kind == DefKind::Var && (inlinable(calc, def.body) || once.contains(&d))
        })
}

/// The highest channel a batch reads as a column in generated code; farther ones go through
/// the interpreter's channel read.
pub(crate) const MAX_COLUMN: i32 = 4096;

/// A speculative row that reads up to this many columns reads them all at its start.
const ROW_START_COLUMNS: usize = 16;

/// Memory that does not change while generated code runs (the inputs, the column table,
/// the numbers hosts set between calls): its loads may be merged and moved out of loops.
fn fixed() -> MemFlagsData {
    MemFlagsData::trusted().with_readonly().with_can_move()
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
    /// A batch keeps each math call's last arguments and value (see [`Translator::call1`]).
    reuse_calls: bool,
    /// A batch writes each row's error flag after its first output into one more column.
    errno_column: bool,
    /// Which channels the code reads (index: channel − 1).
    reads: &'a [bool],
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

struct Translator<'a, 'f> {
    builder: FunctionBuilder<'f>,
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
    /// Values of calls of pure functions (see [`Translator::pure`]) computed on the path to here, by
    /// the callee, the scope and the arguments' shape.
    known_calls: Vec<HashMap<String, Value>>,
    /// Whether a function's body reads its parameter on every path ([`Translator::param_always_read`]).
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
    /// (see [`Translator::row_memo`]), and those already expanded somewhere in the row's code.
    row_memo: HashMap<DefId, (Variable, Variable)>,
    row_memo_used: std::collections::HashSet<DefId>,
    /// In a batch's loop, a row computed speculatively (see [`BatchOptions::exact_rows`]):
    /// the sum of the values calcomp would test, and the block that computes the row again
    /// in the interpreter.
    spec: Option<(Variable, Block)>,
    /// In a speculative row: the tested values not yet added to the sum, one list per open
    /// branch (see [`Translator::speculate`]), and the values tested on the path to here, with the
    /// order they were tested in (an arm takes its own off at its end).
    pending: Vec<Vec<Value>>,
    tested: std::collections::HashSet<Value>,
    tested_order: Vec<Value>,
    /// In a speculative batch: whether the error flag is clear after the rows so far (a
    /// speculative row that clears it, calling a library function, leaves it clear; a row
    /// computed again leaves it as the interpreter does, in memory).
    errno_clear: Option<Variable>,
    /// Whether the values of both arms of the last [`Translator::branch`] were tested in their arm
    /// (or are numbers).
    arms_tested: bool,
    /// The number of instructions past which the definition being translated is left to
    /// the interpreter (see [`MAX_INSTRUCTIONS`]).
    budget: usize,
}

impl<'a, 'f> Translator<'a, 'f> {
    /// A translator of one function of `unit`: `rt` and `depth` its runtime and call depth,
    /// `exit` the block a fatal error leaves by; `in_loop` inside a batch's row loop.
    fn new(
        b: FunctionBuilder<'f>,
        module: &'a mut JITModule,
        unit: &Unit<'a>,
        (rt, depth, exit): (Value, Value, Block),
        in_loop: bool,
    ) -> Self {
        Translator {
            builder: b,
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
