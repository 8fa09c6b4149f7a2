//! The calculator: a resolved module plus the evaluation state calcomp keeps in globals
//! (the tick, the error flag, the activation records), and the host profile.
//!
//! Statements are loaded one at a time, as Radiance loads them, because the parse-time
//! rewrites depend on what is defined when a statement is read.

pub mod env;
mod error;
pub(crate) mod eval;
pub mod library;
mod optimize;
mod resolve;

pub use error::{Errno, ErrorMode, Fatal, FatalInfo, Place};

use crate::calc::env::Env;
use crate::calc::library::LibFn;
use crate::host::{Features, Host};
use crate::ir::{DefId, Lhs, Module, NodeId, Origin, Source, VarId};
use crate::syntax::ast::{DefKind, Stmt};
use crate::syntax::parser;
use crate::syntax::span::Span;

/// The per-definition cache of a `=` variable (and the freeze of a `:` one).
#[derive(Debug, Clone, Copy, Default)]
#[repr(C)]
pub(crate) struct Memo {
    pub tick: u64,
    pub value: f64,
}

/// Tick value that marks a constant as evaluated for good (caldefn.c `MAXCLOCK`).
pub(crate) const FROZEN: u64 = u64::MAX;

/// Arguments kept per call (calfunc.c `ALISTSIZ`).
pub(crate) const ALIST: usize = 10;

/// Deepest call nesting before evaluation stops with an error (Radiance itself crashes near
/// 10^5).
pub const MAX_DEPTH: u64 = 200_000;

/// Stack a single evaluation may use before it stops with an error, unless
/// [`Calc::stack_budget`] says otherwise.
pub const DEFAULT_STACK_BUDGET: usize = 1 << 20;

/// Stack a thread that evaluates needs beyond its calculator's budget (the frames between
/// the checks, the C library's).
pub const STACK_SLACK: usize = 8 << 20;

/// The budget new calculators get ([`set_default_stack_budget`]).
static STACK_BUDGET: std::sync::atomic::AtomicUsize =
    std::sync::atomic::AtomicUsize::new(DEFAULT_STACK_BUDGET);

/// Sets the stack budget of every calculator made from now on, for a host whose evaluating
/// threads have `bytes` + [`STACK_SLACK`] of stack (the command line: every subcommand the
/// same, so that what one evaluates every other does too). Threads a calculator starts for
/// its evaluations get that much stack.
pub fn set_default_stack_budget(bytes: usize) {
    STACK_BUDGET.store(bytes, std::sync::atomic::Ordering::Relaxed);
}

/// The budget new calculators get: [`DEFAULT_STACK_BUDGET`] unless the host set another.
pub fn default_stack_budget() -> usize {
    STACK_BUDGET.load(std::sync::atomic::Ordering::Relaxed)
}

#[derive(Debug, Clone, Copy)]
pub(crate) enum ActName {
    Slot(VarId),
    Lib(usize),
}

/// An activation record (calfunc.c `ACTIVATION`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Act {
    pub name: ActName,
    pub prev: Option<u32>,
    pub vals: [f64; ALIST],
    /// Which arguments are computed (bit k: argument k+1).
    pub an: u64,
    /// The call node, or `None` for a call from the host with values.
    pub fun: Option<NodeId>,
}

type Sink = Box<dyn FnMut(&str) + Send>;

/// The first generation of a new calculator: each one counts in a range of its own, so code
/// compiled for one is never taken as current for another (a fork keeps its parent's).
fn fresh_generation() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    NEXT.fetch_add(1 << 32, std::sync::atomic::Ordering::Relaxed)
}

/// The calculator.
pub struct Calc {
    pub(crate) module: Module,
    pub(crate) library: Vec<LibFn>,
    pub(crate) features: Features,
    pub(crate) mode: ErrorMode,
    /// Current context path (empty, or starting with the context mark).
    pub(crate) context: String,
    /// Whether new statements are optimised as they come (after [`Calc::optimize`]).
    pub(crate) optimized: bool,
    /// Evaluation tick (caldefn.c `eclock`).
    pub(crate) tick: u64,
    pub(crate) errno: Errno,
    pub(crate) memo: Vec<Memo>,
    pub(crate) acts: Vec<Act>,
    pub(crate) cur: Option<u32>,
    pub(crate) depth: u64,
    pub(crate) next_dreport: u64,
    /// Suppress warnings (rcalc `-w`).
    pub(crate) nowarn: bool,
    /// Changes whenever a definition, an output or the library changes, so compiled code
    /// can tell it is stale.
    pub(crate) generation: u64,
    /// Bytes of stack one evaluation may use before it stops with a "recursion too deep" error.
    pub(crate) stack_budget: usize,
    pub(crate) stack_base: usize,
    /// Where warnings go (none: nowhere, and they are not even worded).
    sink: Option<Sink>,
    /// How many error flags evaluation has raised (division by zero, an illegal power, a
    /// library function's domain or range error), warned about or not: a host can tell
    /// whether a computation raised any.
    pub(crate) flags: u64,
    /// With `Some`, the rows of compiled batches at which a flag was raised are pushed here
    /// (relative to the batch's first row, once per row; compiled code run a record at a time
    /// pushes row 0), for a host that must know which rows an error touched.
    pub(crate) flag_rows: Option<Vec<usize>>,
}

impl std::fmt::Debug for Calc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Calc")
            .field("features", &self.features)
            .field("context", &self.context)
            .finish_non_exhaustive()
    }
}

impl Calc {
    /// A calculator for `host`, with the core library; warnings go nowhere until
    /// [`Calc::on_warning`] sets where.
    pub fn new(host: Host) -> Calc {
        Calc {
            module: Module::default(),
            library: library::core(),
            features: host.features(),
            mode: ErrorMode::Source,
            context: String::new(),
            optimized: false,
            tick: 0,
            errno: Errno::None,
            memo: Vec::new(),
            acts: Vec::new(),
            cur: None,
            depth: 0,
            next_dreport: 100,
            nowarn: false,
            generation: fresh_generation(),
            stack_budget: default_stack_budget(),
            stack_base: 0,
            sink: None,
            flags: 0,
            flag_rows: None,
        }
    }

    /// The resolved IR: every definition, output and name.
    pub fn module(&self) -> &Module {
        &self.module
    }

    /// The library: calfunc.c's functions and what the host added.
    pub fn library(&self) -> &[LibFn] {
        &self.library
    }

    /// The error mode: Radiance's source, or the wheel's `-ffast-math` binaries.
    pub fn mode(&self) -> ErrorMode {
        self.mode
    }

    /// Sets the error mode (before loading: parse-time folding follows it).
    pub fn set_mode(&mut self, mode: ErrorMode) {
        self.mode = mode;
    }

    /// The parts of the language this calculator accepts (its host's, unless changed).
    pub fn features(&self) -> Features {
        self.features
    }

    /// Sets the parts of the language accepted (rcalc's `-n` turns folding off).
    pub fn set_features(&mut self, features: Features) {
        self.features = features;
    }

    /// The current context path (empty, or starting with the context mark).
    pub fn context(&self) -> &str {
        &self.context
    }

    /// Sets the context new statements are loaded in (empty: the global one).
    pub fn set_context(&mut self, context: &str) {
        context.clone_into(&mut self.context);
    }

    /// The evaluation tick (caldefn.c `eclock`).
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// calcomp's error flag, as the last library call or power left it.
    pub fn errno(&self) -> Errno {
        self.errno
    }

    /// How many error flags evaluation has raised, warned about or not.
    pub fn flags(&self) -> u64 {
        self.flags
    }

    /// Starts counting error flags from zero.
    pub fn clear_flags(&mut self) {
        self.flags = 0;
    }

    /// Bytes of stack one evaluation may use before it stops with "recursion too deep".
    pub fn stack_budget(&self) -> usize {
        self.stack_budget
    }

    /// Sets the stack one evaluation may use (bytes).
    pub fn set_stack_budget(&mut self, bytes: usize) {
        self.stack_budget = bytes;
    }

    /// From now on, notes the rows of compiled batches at which a flag is raised (see
    /// [`Calc::take_flag_rows`]).
    pub fn record_flag_rows(&mut self) {
        self.flag_rows = Some(Vec::new());
    }

    /// The rows noted since [`Calc::record_flag_rows`] (relative to each batch's first row,
    /// once per row), and no more noting.
    pub fn take_flag_rows(&mut self) -> Vec<usize> {
        self.flag_rows.take().unwrap_or_default()
    }

    /// Where warnings go (each one a line without its newline, in Radiance's words).
    pub fn on_warning(&mut self, sink: impl FnMut(&str) + Send + 'static) {
        self.sink = Some(Box::new(sink));
    }

    pub(crate) fn warn(&mut self, msg: &str) {
        if !self.nowarn
            && let Some(sink) = &mut self.sink
        {
            sink(msg);
        }
    }

    /// Whether a warning would go anywhere (so that it is worth wording).
    pub(crate) fn warns(&self) -> bool {
        !self.nowarn && self.sink.is_some()
    }

    /// Adds or replaces a library function (calfunc.c `funset`).
    pub fn set_library(&mut self, f: LibFn) {
        match self
            .library
            .binary_search_by(|l| l.name.as_str().cmp(&f.name))
        {
            Ok(i) => self.library[i] = f,
            Err(i) => self.library.insert(i, f),
        }
        self.generation += 1;
        self.relink_library();
    }

    fn relink_library(&mut self) {
        for i in 0..self.module.slots.len() {
            let lib = self.lib_lookup(&self.module.slots[i].name.clone());
            if self.module.slots[i].lib.is_some() || lib.is_some() {
                self.module.slots[i].lib = lib;
            }
        }
    }

    /// The index in [`Calc::library`] of the library function `name` (the library is kept
    /// sorted by name).
    pub fn lib_lookup(&self, name: &str) -> Option<usize> {
        self.library
            .binary_search_by(|l| l.name.as_str().cmp(name))
            .ok()
    }

    /// Loads a whole text (a file, or one `-e` string), statement by statement. Stops at the
    /// first syntax error, after loading what came before it, as Radiance does.
    pub fn load(&mut self, name: Option<&str>, text: &str, env: &mut dyn Env) -> Result<(), Fatal> {
        let parsed = parser::parse(text);
        let source = u32::try_from(self.module.sources.len()).expect("fewer than 2^32 sources");
        self.module.sources.push(Source {
            name: name.unwrap_or("").to_owned(),
            text: text.to_owned(),
        });
        let stop = parsed.first_error().unwrap_or(usize::MAX);
        for stmt in &parsed.program.stmts {
            if stmt.span().end as usize > stop {
                break;
            }
            self.statement(stmt, Some(source), env)?;
        }
        match (parsed.errors.first(), parsed.carets.first()) {
            (Some(d), Some(&caret)) => Err(Fatal::syntax(d.message.clone(), Some(source), caret)),
            _ => Ok(()),
        }
    }

    /// Processes one statement (caldefn.c `egetstatement`).
    pub fn statement(
        &mut self,
        stmt: &Stmt,
        source: Option<u32>,
        env: &mut dyn Env,
    ) -> Result<(), Fatal> {
        match stmt {
            Stmt::Chan(c) => {
                if !self.features.outchan {
                    return Err(Fatal::syntax(
                        "illegal variable name",
                        source,
                        c.span.start as usize,
                    ));
                }
                let body = self.lower_expr(&c.body, None, source, env)?;
                let origin = Origin {
                    source,
                    span: c.span,
                };
                if self.optimized {
                    self.optimize_node(body);
                }
                self.add_output(c.chan, body, origin);
                Ok(())
            }
            Stmt::Def(d) => {
                let def = self.lower_def(d, source, env)?;
                self.push_definition(def);
                Ok(())
            }
        }
    }

    /// Marks the definitions as changed (compiled code made before is stale).
    pub(crate) fn bump_generation(&mut self) {
        self.generation += 1;
    }

    /// A calculator with the same definitions and state, for another thread (warnings of the
    /// copy go nowhere). Code compiled for this one runs with the copy too.
    pub fn fork(&self) -> Calc {
        Calc {
            module: self.module.clone(),
            library: self.library.clone(),
            features: self.features,
            mode: self.mode,
            context: self.context.clone(),
            optimized: self.optimized,
            tick: self.tick,
            errno: self.errno,
            memo: self.memo.clone(),
            acts: self.acts.clone(),
            cur: self.cur,
            depth: self.depth,
            next_dreport: self.next_dreport,
            nowarn: self.nowarn,
            generation: self.generation,
            stack_budget: self.stack_budget,
            stack_base: self.stack_base,
            sink: None,
            flags: 0,
            flag_rows: None,
        }
    }

    /// Lets the `:` definitions frozen at run time (computed at their first use) be computed
    /// again. A fit needs it: the material's reals change between evaluations, and rtrace
    /// freezes such a constant at the reals the material ends up with.
    pub fn thaw(&mut self) {
        for m in &mut self.memo {
            if m.tick == FROZEN {
                m.tick = 0;
            }
        }
    }

    /// Gives a fork definitions of its own to change: code compiled for the calculator it was
    /// forked from is no longer taken as current for it, nor its code for that one.
    pub fn detach(&mut self) {
        self.generation = fresh_generation();
    }

    /// Drops every output channel.
    pub fn clear_outputs(&mut self) {
        self.generation += 1;
        self.module.outputs.clear();
    }

    /// Sets output channel `chan` to the expression at `body` (as `$chan = ...` would).
    pub fn set_output(&mut self, chan: i32, body: NodeId) {
        self.add_output(chan, body, Origin::default());
    }

    fn add_output(&mut self, chan: i32, body: NodeId, origin: Origin) {
        self.generation += 1;
        let outs = &mut self.module.outputs;
        match outs.iter().position(|o| o.chan >= chan) {
            Some(i) if outs[i].chan == chan => {
                let old = outs[i].body;
                outs[i] = crate::ir::Output { chan, body, origin };
                self.release(old);
            }
            Some(i) => outs.insert(i, crate::ir::Output { chan, body, origin }),
            None => outs.push(crate::ir::Output { chan, body, origin }),
        }
    }

    /// Stores a lowered definition, with calcomp's warnings and stacking rules.
    fn push_definition(&mut self, def: crate::ir::Def) {
        let qname = def.name.clone();
        if (self.features.redefw || self.features.rconst)
            && let Some(v) = self.module.lookup_exact(&qname)
        {
            match self.module.top(v) {
                Some(top) if !self.same_definition(&def, top) => {
                    if self.module.def(top).kind == DefKind::Const {
                        self.warn(&format!("{qname}: constant redefined"));
                    } else if self.features.redefw {
                        self.warn(&format!("{qname}: redefined"));
                    }
                }
                _ => {
                    if def.is_func() && self.module.slot(v).lib.is_some() {
                        self.warn(&format!("{qname}: definition hides library function"));
                    }
                }
            }
        }
        if def.kind == DefKind::Const {
            self.remove_definitions(&qname, false);
        } else {
            self.remove_definitions(&qname, true);
        }
        self.push_def(&qname, def);
    }

    /// calexpr.c `epcmp` on two definitions: same kind and equivalent expressions.
    fn same_definition(&self, new: &crate::ir::Def, top: DefId) -> bool {
        let old = self.module.def(top);
        new.kind == old.kind && self.same_tree(new.body, old.body)
    }

    fn same_tree(&self, a: NodeId, b: NodeId) -> bool {
        use crate::ir::{Callee, Node};
        let m = &self.module;
        let lists = |x: crate::ir::List, y: crate::ir::List| {
            x.len == y.len
                && m.items(x)
                    .iter()
                    .zip(m.items(y))
                    .all(|(&p, &q)| self.same_tree(p, q))
        };
        match (m.node(a), m.node(b)) {
            (Node::Num(x), Node::Num(y)) => {
                if y == 0.0 {
                    return x == 0.0;
                }
                let d = x / y;
                (0.999_999_999_999..=1.000_000_000_001).contains(&d) || d.is_nan()
            }
            (Node::Var(x), Node::Var(y)) => x == y,
            (Node::Chan(x), Node::Chan(y)) => x == y,
            (Node::Arg(x), Node::Arg(y)) => x == y,
            (Node::Call { func: f, args: x }, Node::Call { func: g, args: y }) => {
                let same_callee = match (f, g) {
                    (Callee::Var(p), Callee::Var(q)) => p == q,
                    (Callee::Arg(p), Callee::Arg(q)) => p == q,
                    _ => false,
                };
                same_callee && lists(x, y)
            }
            (Node::Neg(x), Node::Neg(y)) => self.same_tree(x, y),
            (Node::Sum(x), Node::Sum(y)) | (Node::Prod(x), Node::Prod(y)) => lists(x, y),
            (Node::Sub(p, q), Node::Sub(r, s))
            | (Node::Div(p, q), Node::Div(r, s))
            | (Node::Pow(p, q), Node::Pow(r, s)) => self.same_tree(p, r) && self.same_tree(q, s),
            _ => false,
        }
    }

    /// Pushes a definition onto a name's stack (caldefn.c `dpush`).
    pub(crate) fn push_def(&mut self, qname: &str, def: crate::ir::Def) -> DefId {
        let v = self.insert_exact(qname);
        let id = DefId(u32::try_from(self.module.defs.len()).expect("fewer than 2^32 definitions"));
        let value = match self.module.node(def.body) {
            crate::ir::Node::Num(x) => x,
            _ => 0.0,
        };
        self.module.defs.push(def);
        // A definition that is a number keeps it in its memo slot too, where compiled code
        // reads it (hosts change such numbers in place, through `varset`).
        self.memo.push(Memo { tick: 0, value });
        self.generation += 1;
        self.module.slots[v.0 as usize].defs.push(id);
        id
    }

    /// Pops `=` definitions (`only_vars`, caldefn.c `dclear`) or all of them (`dremove`).
    pub(crate) fn remove_definitions(&mut self, qname: &str, only_vars: bool) {
        let Some(v) = self.module.lookup_exact(qname) else {
            return;
        };
        while let Some(top) = self.module.top(v) {
            if only_vars && self.module.def(top).kind != DefKind::Var {
                break;
            }
            self.module.slots[v.0 as usize].defs.pop();
            self.generation += 1;
            let body = self.module.def(top).body;
            self.release(body);
            self.unlink(v);
            if self.module.slot(v).links == 0 {
                break;
            }
        }
    }

    /// Deletes every definition of `name` (caldefn.c `dremove`).
    pub fn dremove(&mut self, name: &str) {
        while let Some(v) = self.lookup(name) {
            let Some(top) = self.module.top(v) else { break };
            self.module.slots[v.0 as usize].defs.pop();
            self.generation += 1;
            let body = self.module.def(top).body;
            self.release(body);
            self.unlink(v);
        }
    }

    /// Sets a variable to a number (caldefn.c `varset`), as hosts do for `recno` and `PI`.
    pub fn varset(&mut self, name: &str, kind: DefKind, value: f64) {
        let qname = self.qualname(name, 0).unwrap_or_else(|| name.to_owned());
        if let Some(v) = self.module.lookup_exact(&qname)
            && let Some(top) = self.module.top(v)
        {
            let d = self.module.def(top);
            let body = d.body;
            if d.kind == DefKind::Var
                && !d.is_func()
                && matches!(self.module.node(body), crate::ir::Node::Num(_))
            {
                self.module.nodes[body.0 as usize] = crate::ir::Node::Num(value);
                self.memo[top.0 as usize].value = value;
                if self.module.defs[top.0 as usize].kind != kind {
                    self.module.defs[top.0 as usize].kind = kind;
                    self.generation += 1;
                }
                return;
            }
            let was_const = d.kind == DefKind::Const;
            if self.features.redefw || (was_const && self.features.rconst) {
                let what = if was_const {
                    "reset constant"
                } else {
                    "reset expression"
                };
                self.warn(&format!("{qname}: {what}"));
            }
        }
        let body = self
            .module
            .add(crate::ir::Node::Num(value), Span::UNDEFINED);
        let def = crate::ir::Def {
            name: qname.clone(),
            kind,
            lhs: Lhs::Var,
            body,
            origin: Origin::default(),
        };
        self.remove_definitions(&qname, kind == DefKind::Var);
        self.push_def(&qname, def);
    }

    /// `=` or `:` if `name` is defined as a variable (caldefn.c `vardefined`).
    pub fn vardefined(&self, name: &str) -> Option<DefKind> {
        let v = self.lookup(name)?;
        let d = self.module.def(self.module.top(v)?);
        (!d.is_func()).then_some(d.kind)
    }

    /// Whether `name` is defined as a function (`name(args) = ...`), in the current context.
    pub fn fundefined(&self, name: &str) -> bool {
        self.lookup(name)
            .and_then(|v| self.module.top(v))
            .is_some_and(|d| self.module.def(d).is_func())
    }

    /// Whether a name resolves to any live slot (caldefn.c `varlookup(name) != NULL`).
    pub fn referenced(&self, name: &str) -> bool {
        self.lookup(name).is_some()
    }

    /// Advances the evaluation tick, so `=` variables are computed afresh.
    pub fn advance(&mut self) {
        self.tick += 1;
    }

    /// Parses one expression (an rcalc `-o` field) in the current state, rewrites included.
    pub fn compile_expr(&mut self, text: &str, env: &mut dyn Env) -> Result<NodeId, Fatal> {
        let e = parser::parse_expr(text)
            .map_err(|d| Fatal::syntax(d.message, None, d.span.start as usize))?;
        self.lower_expr(&e, None, None, env)
    }

    /// Evaluates the output channels in increasing order, handing each `(N, value)` to `out`.
    pub fn chanout(
        &mut self,
        env: &mut dyn Env,
        out: &mut dyn FnMut(i32, f64),
    ) -> Result<(), Fatal> {
        for i in 0..self.module.outputs.len() {
            let o = self.module.outputs[i];
            let v = self.eval_top(o.body, env)?;
            out(o.chan, v);
        }
        Ok(())
    }

    /// Text of the source a syntax error points into, and its name.
    pub fn source(&self, id: Option<u32>) -> Option<&Source> {
        id.and_then(|i| self.module.sources.get(i as usize))
    }

    /// The place in a file at byte `offset` of source `id` (none for a text without a name,
    /// as `-e` gives).
    fn place_at(&self, id: Option<u32>, offset: usize) -> Option<Place> {
        let src = self.source(id).filter(|s| !s.name.is_empty())?;
        let (line, column) =
            crate::syntax::span::LineIndex::new(&src.text).line_col(offset.min(src.text.len()));
        Some(Place {
            file: src.name.clone(),
            line,
            column,
        })
    }

    /// Where the files name slot `v`: its definition now in force, or with `reference` the
    /// first place a definition reads it (what an error about it points at; looked up only
    /// when there is an error).
    pub(crate) fn place_of(&self, v: VarId, reference: bool) -> Option<Place> {
        let m = &self.module;
        if !reference {
            let d = m.def(m.top(v)?);
            return self.place_at(d.origin.source, d.origin.span.start as usize);
        }
        for d in &m.defs {
            let mut work = vec![d.body];
            while let Some(n) = work.pop() {
                let names = match m.node(n) {
                    crate::ir::Node::Var(w) => w == v,
                    crate::ir::Node::Call {
                        func: crate::ir::Callee::Var(w),
                        ..
                    } => w == v,
                    _ => false,
                };
                if names {
                    return self.place_at(d.origin.source, m.span(n).start as usize);
                }
                work.extend(m.kids(n));
            }
        }
        None
    }

    pub(crate) fn set_domain_error(&mut self) {
        self.errno = Errno::Domain;
    }
}
