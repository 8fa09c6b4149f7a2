//! Forward-mode differentiation of the resolved IR, for exact Jacobians in fits.
//!
//! The derivative is taken with respect to one input channel `$c` (the fitter puts each real
//! argument of a material in a channel of its own). It is built as more IR in the same
//! module, so the interpreter and the JIT run it as they run any definition:
//! * a variable `v` that depends on `$c` gets a tangent variable `v'dC` (an `=` definition,
//!   memoised per evaluation like `v` itself);
//! * a function `f(x1..xn)` gets a tangent function `f'dC(x1..xn, t1..tn)`, whose extra
//!   parameters carry the derivatives of the arguments; a call `f(a..)` differentiates to
//!   `f'dC(a.., a'..)`, with the arguments lazy as usual;
//! * library functions by their derivative rules; `if()` and `select()` differentiate the
//!   branch they take; `floor`, `ceil` and `rand` have zero derivative.
//!
//! What cannot be differentiated this way (a function passed as an argument and called,
//! a host function other than the core library) is an error, and the fitter falls back to
//! finite differences.

use crate::calc::Calc;
use crate::calc::library::{Core, Imp, Rule};
use crate::ir::{Callee, Def, Lhs, List, Node, NodeId, Origin, VarId};
use crate::syntax::ast::DefKind;
use crate::syntax::span::Span;
use std::collections::HashMap;

/// Why a derivative cannot be built (the fitter then falls back to finite differences).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DiffError {
    /// The derivative grew past 10^6 new nodes.
    TooLarge,
    /// A function passed as argument `k` is called.
    FunctionArgument(u32),
    /// A variable called as a function.
    NotAFunction(String),
    /// A call of a name neither defined nor in the library.
    Undefined(String),
    /// A library call with fewer arguments than its derivative reads.
    TooFewArguments(&'static str),
    /// A host function of an argument that depends on the channel.
    HostFunction(String),
}

impl std::fmt::Display for DiffError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DiffError::TooLarge => write!(
                f,
                "the derivative grows past {MAX_NODES} nodes (calls nested in arguments read \
                 more than once)"
            ),
            DiffError::FunctionArgument(k) => write!(
                f,
                "a function passed as argument {k} is called; it cannot be differentiated"
            ),
            DiffError::NotAFunction(name) => write!(f, "{name}: a variable called as a function"),
            DiffError::Undefined(name) => write!(f, "{name}(): undefined function"),
            DiffError::TooFewArguments(name) => write!(f, "{name}(): too few arguments"),
            DiffError::HostFunction(name) => write!(
                f,
                "{name}(): a host function of an argument that depends on the fit parameters"
            ),
        }
    }
}

impl std::error::Error for DiffError {}

type R<T> = Result<T, DiffError>;

/// Builds derivatives with respect to one channel.
pub struct Differ<'a> {
    calc: &'a mut Calc,
    chan: i32,
    /// Tangent variables made so far (`None`: the variable does not depend on the channel).
    vars: HashMap<VarId, Option<VarId>>,
    /// Tangent functions made so far.
    funcs: HashMap<VarId, VarId>,
    /// Whether variables' bodies are expanded ([`crate::transform::stage::inline`]) before they are
    /// differentiated, so that constant `select()`s and calls fold away.
    expand: bool,
    /// The module's node count past which the derivative is given up (see [`MAX_NODES`]).
    limit: usize,
    /// The derivatives and copies made so far, by node (and the parameter count of the body
    /// it is in): an expanded model shares its arguments (a parameter read twice is one
    /// subtree with two parents), and walked as a tree it would take time, and make nodes,
    /// in proportion to 2^depth of such calls. What is made is shared the same way.
    tangents: HashMap<(NodeId, u32), Option<NodeId>>,
    copies: HashMap<NodeId, NodeId>,
}

/// How many nodes a derivative may add to the module (a guard: a derivative is made in
/// proportion to the model's expansion).
const MAX_NODES: usize = 1_000_000;

impl<'a> Differ<'a> {
    /// Derivatives with respect to `$chan`, added to `calc`'s module as they are made (bodies
    /// not expanded; see [`Differ::expanding`]), up to 10^6 new nodes.
    pub fn new(calc: &'a mut Calc, chan: i32) -> Differ<'a> {
        let limit = calc.module.nodes.len() + MAX_NODES;
        Differ {
            calc,
            chan,
            vars: HashMap::new(),
            funcs: HashMap::new(),
            expand: false,
            limit,
            tangents: HashMap::new(),
            copies: HashMap::new(),
        }
    }

    /// Expands each variable's body before differentiating it (see `Differ::expand`).
    pub fn expanding(mut self) -> Differ<'a> {
        self.expand = true;
        self
    }

    /// The derivative of the expression at `id` (outside any function body), or `None` when
    /// it does not depend on the channel.
    pub fn derivative(&mut self, id: NodeId) -> R<Option<NodeId>> {
        let t = self.tangent(id, 0)?;
        self.within_limit()?;
        Ok(t)
    }

    fn over_limit(&self) -> bool {
        self.calc.module.nodes.len() > self.limit
    }

    fn within_limit(&self) -> R<()> {
        if self.over_limit() {
            return Err(DiffError::TooLarge);
        }
        Ok(())
    }

    fn add(&mut self, n: Node) -> NodeId {
        self.calc.module.add(n, Span::UNDEFINED)
    }

    fn num(&mut self, x: f64) -> NodeId {
        self.add(Node::Num(x))
    }

    fn list(&mut self, items: &[NodeId]) -> List {
        self.calc.module.list(items)
    }

    fn prod(&mut self, items: &[NodeId]) -> NodeId {
        let l = self.list(items);
        self.add(Node::Prod(l))
    }

    fn sum(&mut self, items: &[NodeId]) -> NodeId {
        let l = self.list(items);
        self.add(Node::Sum(l))
    }

    /// A call of the core library function `name`.
    fn lib(&mut self, name: &str, args: &[NodeId]) -> NodeId {
        let v = self.calc.insert_exact(name);
        let l = self.list(args);
        self.add(Node::Call {
            func: Callee::Var(v),
            args: l,
        })
    }

    /// A fresh copy of a tree (the copy holds its own links to the names it uses).
    /// (Past the limit, the tree itself: the derivative is given up.)
    fn copy(&mut self, id: NodeId) -> NodeId {
        if self.over_limit() {
            return id;
        }
        if let Some(&c) = self.copies.get(&id) {
            return c;
        }
        let c = self.copy_once(id);
        self.copies.insert(id, c);
        c
    }

    fn copy_once(&mut self, id: NodeId) -> NodeId {
        let n = self.calc.module.node(id);
        let link = |me: &mut Self, v: VarId| me.calc.module.slots[v.0 as usize].links += 1;
        let node = match n {
            Node::Num(_) | Node::Chan(_) | Node::Arg(_) => n,
            Node::Var(v) => {
                link(self, v);
                n
            }
            Node::Call { func, args } => {
                if let Callee::Var(v) = func {
                    link(self, v);
                }
                let items: Vec<NodeId> = self.calc.module.items(args).to_vec();
                let copies: Vec<NodeId> = items.into_iter().map(|k| self.copy(k)).collect();
                let l = self.list(&copies);
                Node::Call { func, args: l }
            }
            Node::Neg(a) => Node::Neg(self.copy(a)),
            Node::Sum(l) | Node::Prod(l) => {
                let items: Vec<NodeId> = self.calc.module.items(l).to_vec();
                let copies: Vec<NodeId> = items.into_iter().map(|k| self.copy(k)).collect();
                let l2 = self.list(&copies);
                if matches!(n, Node::Sum(_)) {
                    Node::Sum(l2)
                } else {
                    Node::Prod(l2)
                }
            }
            Node::Sub(a, b) => Node::Sub(self.copy(a), self.copy(b)),
            Node::Div(a, b) => Node::Div(self.copy(a), self.copy(b)),
            Node::Pow(a, b) => Node::Pow(self.copy(a), self.copy(b)),
        };
        self.add(node)
    }

    /// A derivative or a literal zero.
    fn or_zero(&mut self, t: Option<NodeId>) -> NodeId {
        t.unwrap_or_else(|| self.num(0.0))
    }

    /// The derivative of `id` inside a body with `nparams` parameters (0 outside functions):
    /// parameter k's derivative is parameter `nparams + k` there.
    fn tangent(&mut self, id: NodeId, nparams: u32) -> R<Option<NodeId>> {
        if let Some(&t) = self.tangents.get(&(id, nparams)) {
            return Ok(t);
        }
        self.within_limit()?;
        let t = self.tangent_once(id, nparams)?;
        self.tangents.insert((id, nparams), t);
        Ok(t)
    }

    fn tangent_once(&mut self, id: NodeId, nparams: u32) -> R<Option<NodeId>> {
        let m = &self.calc.module;
        Ok(match m.node(id) {
            Node::Num(_) => None,
            Node::Chan(k) => (k == self.chan).then(|| self.num(1.0)),
            Node::Arg(k) if nparams > 0 => Some(self.add(Node::Arg(nparams + k))),
            Node::Arg(_) => None,
            Node::Var(v) => match self.tangent_var(v)? {
                Some(t) => {
                    self.calc.module.slots[t.0 as usize].links += 1;
                    Some(self.add(Node::Var(t)))
                }
                None => None,
            },
            Node::Call {
                func: Callee::Arg(k),
                ..
            } => {
                return Err(DiffError::FunctionArgument(k));
            }
            Node::Call {
                func: Callee::Var(v),
                args,
            } => self.call(v, args, nparams)?,
            Node::Neg(a) => self.tangent(a, nparams)?.map(|t| self.add(Node::Neg(t))),
            Node::Sum(l) => {
                let items = m.items(l).to_vec();
                let mut ts = Vec::new();
                for k in items {
                    ts.extend(self.tangent(k, nparams)?);
                }
                (!ts.is_empty()).then(|| self.sum(&ts))
            }
            Node::Prod(l) => {
                let items = m.items(l).to_vec();
                let mut terms = Vec::new();
                for (i, &k) in items.iter().enumerate() {
                    if let Some(t) = self.tangent(k, nparams)? {
                        let mut factors = Vec::with_capacity(items.len());
                        for (j, &o) in items.iter().enumerate() {
                            factors.push(if i == j { t } else { self.copy(o) });
                        }
                        terms.push(self.prod(&factors));
                    }
                }
                (!terms.is_empty()).then(|| self.sum(&terms))
            }
            Node::Sub(a, b) => match (self.tangent(a, nparams)?, self.tangent(b, nparams)?) {
                (None, None) => None,
                (Some(ta), None) => Some(ta),
                (None, Some(tb)) => Some(self.add(Node::Neg(tb))),
                (Some(ta), Some(tb)) => Some(self.add(Node::Sub(ta, tb))),
            },
            Node::Div(a, b) => match (self.tangent(a, nparams)?, self.tangent(b, nparams)?) {
                (None, None) => None,
                (Some(ta), None) => {
                    let b2 = self.copy(b);
                    Some(self.add(Node::Div(ta, b2)))
                }
                (ta, Some(tb)) => {
                    // (a'b − a b') / b²
                    let (b1, a1, b2, b3) = (self.copy(b), self.copy(a), self.copy(b), self.copy(b));
                    let left = match ta {
                        Some(ta) => self.prod(&[ta, b1]),
                        None => self.num(0.0),
                    };
                    let right = self.prod(&[a1, tb]);
                    let top = self.add(Node::Sub(left, right));
                    let bottom = self.prod(&[b2, b3]);
                    Some(self.add(Node::Div(top, bottom)))
                }
            },
            Node::Pow(a, b) => match (self.tangent(a, nparams)?, self.tangent(b, nparams)?) {
                (None, None) => None,
                (Some(ta), None) => {
                    // b a^(b−1) a'
                    let (b1, a1, b2) = (self.copy(b), self.copy(a), self.copy(b));
                    let one = self.num(1.0);
                    let e = self.add(Node::Sub(b2, one));
                    let p = self.add(Node::Pow(a1, e));
                    Some(self.prod(&[b1, p, ta]))
                }
                (ta, Some(tb)) => {
                    // a^b (b' log a + b a'/a)
                    let (a1, b1, a2) = (self.copy(a), self.copy(b), self.copy(a));
                    let p = self.add(Node::Pow(a1, b1));
                    let log = self.lib("log", &[a2]);
                    let mut inner = vec![self.prod(&[tb, log])];
                    if let Some(ta) = ta {
                        let (b2, a3) = (self.copy(b), self.copy(a));
                        let ba = self.prod(&[b2, ta]);
                        inner.push(self.add(Node::Div(ba, a3)));
                    }
                    let s = self.sum(&inner);
                    Some(self.prod(&[p, s]))
                }
            },
        })
    }

    /// The tangent variable of `v`, made on first use.
    fn tangent_var(&mut self, v: VarId) -> R<Option<VarId>> {
        if let Some(t) = self.vars.get(&v) {
            return Ok(*t);
        }
        let Some(top) = self.calc.module.top(v) else {
            self.vars.insert(v, None);
            return Ok(None);
        };
        let def = self.calc.module.def(top).clone();
        if def.is_func() {
            self.vars.insert(v, None);
            return Ok(None);
        }
        // A variable that reads itself (through others) sees its previous value: no
        // derivative flows around the cycle.
        self.vars.insert(v, None);
        let body = if self.expand {
            crate::transform::stage::inline(self.calc, def.body, &[], 0).unwrap_or(def.body)
        } else {
            def.body
        };
        let t = self.tangent(body, 0)?;
        let made = match t {
            Some(body) => {
                let name = format!("{}'d{}", self.calc.module.slot(v).name, self.chan);
                let d = Def {
                    name: name.clone(),
                    kind: DefKind::Var,
                    lhs: Lhs::Var,
                    body,
                    origin: Origin::default(),
                };
                self.calc.push_def(&name, d);
                self.calc.module.lookup_exact(&name)
            }
            None => None,
        };
        self.vars.insert(v, made);
        Ok(made)
    }

    /// The derivative of a call of the name in slot `v`.
    fn call(&mut self, v: VarId, args: List, nparams: u32) -> R<Option<NodeId>> {
        let items: Vec<NodeId> = self.calc.module.items(args).to_vec();
        let slot = self.calc.module.slot(v);
        if let Some(top) = slot.defs.last().copied() {
            let def = self.calc.module.def(top).clone();
            let Lhs::Func { params } = &def.lhs else {
                return Err(DiffError::NotAFunction(def.name.clone()));
            };
            let n = params.len();
            let mut tangents = Vec::with_capacity(n);
            for k in 0..n {
                tangents.push(match items.get(k) {
                    Some(&a) => self.tangent(a, nparams)?,
                    None => None,
                });
            }
            let f = self.tangent_fn(v, &def)?;
            if tangents.iter().all(Option::is_none)
                && !self.reads_channel(def.body, &mut Vec::new())
            {
                return Ok(None);
            }
            let mut all = Vec::with_capacity(2 * n);
            for k in 0..n {
                all.push(match items.get(k) {
                    Some(&a) => self.copy(a),
                    None => self.num(0.0),
                });
            }
            for t in tangents {
                all.push(self.or_zero(t));
            }
            self.calc.module.slots[f.0 as usize].links += 1;
            let l = self.list(&all);
            return Ok(Some(self.add(Node::Call {
                func: Callee::Var(f),
                args: l,
            })));
        }
        let Some(lib) = slot.lib else {
            return Err(DiffError::Undefined(slot.name.clone()));
        };
        match self.calc.library[lib].imp {
            Imp::Core(c) => self.library(c, &items, nparams),
            Imp::Host(_) => {
                // Differentiable only if no argument depends on the channel.
                for &k in &items {
                    if self.tangent(k, nparams)?.is_some() {
                        let name = self.calc.library[lib].name.clone();
                        return Err(DiffError::HostFunction(name));
                    }
                }
                Ok(None)
            }
        }
    }

    /// Whether a body reads the channel other than through its parameters (through the
    /// variables and functions it uses).
    fn reads_channel(&self, id: NodeId, seen: &mut Vec<VarId>) -> bool {
        let m = &self.calc.module;
        let through = |v: VarId, seen: &mut Vec<VarId>| {
            if seen.contains(&v) {
                return false;
            }
            seen.push(v);
            m.top(v)
                .is_some_and(|d| self.reads_channel(m.def(d).body, seen))
        };
        match m.node(id) {
            Node::Chan(k) => k == self.chan,
            Node::Var(v) => through(v, seen),
            Node::Call {
                func: Callee::Var(v),
                ..
            } if through(v, seen) => true,
            _ => m.kids(id).into_iter().any(|k| self.reads_channel(k, seen)),
        }
    }

    /// The tangent function of the user function in slot `v`, made on first use.
    fn tangent_fn(&mut self, v: VarId, def: &Def) -> R<VarId> {
        if let Some(&t) = self.funcs.get(&v) {
            return Ok(t);
        }
        let Lhs::Func { params } = &def.lhs else {
            unreachable!("checked by the caller");
        };
        let n = u32::try_from(params.len()).unwrap_or(u32::MAX);
        let name = format!("{}'d{}", def.name, self.chan);
        let mut all = params.clone();
        all.extend(params.iter().map(|p| format!("{p}'")));
        // The slot exists before the body, so that recursive calls find it.
        let placeholder = self.num(0.0);
        let d = Def {
            name: name.clone(),
            kind: DefKind::Var,
            lhs: Lhs::Func {
                params: all.clone(),
            },
            body: placeholder,
            origin: Origin::default(),
        };
        let id = self.calc.push_def(&name, d);
        let slot = self
            .calc
            .module
            .lookup_exact(&name)
            .expect("the slot was just made");
        self.funcs.insert(v, slot);
        let body = match self.tangent(def.body, n)? {
            Some(b) => b,
            None => self.num(0.0),
        };
        self.calc.module.defs[id.0 as usize].body = body;
        self.calc.bump_generation();
        Ok(slot)
    }

    /// The derivative of a core library call, by the function's rule.
    fn library(&mut self, c: Core, items: &[NodeId], nparams: u32) -> R<Option<NodeId>> {
        let info = c.info();
        let arg = |k: usize| -> R<NodeId> {
            items
                .get(k)
                .copied()
                .ok_or(DiffError::TooFewArguments(info.name))
        };
        match info.rule {
            Rule::Zero => Ok(None),
            Rule::Branch => {
                let (c, a, b) = (arg(0)?, arg(1)?, arg(2)?);
                let (ta, tb) = (self.tangent(a, nparams)?, self.tangent(b, nparams)?);
                if ta.is_none() && tb.is_none() {
                    return Ok(None);
                }
                let c = self.copy(c);
                let (ta, tb) = (self.or_zero(ta), self.or_zero(tb));
                Ok(Some(self.core(Core::If, &[c, ta, tb])))
            }
            Rule::Select => self.select(arg(0)?, &items[1..], nparams),
            Rule::Extreme => self.extreme(c, items, nparams),
            Rule::Chain => {
                let a = arg(0)?;
                let Some(ta) = self.tangent(a, nparams)? else {
                    return Ok(None);
                };
                Ok(Some(self.chain(c, a, ta)))
            }
            Rule::Atan2 => self.atan2(arg(0)?, arg(1)?, nparams),
        }
    }

    /// A call of a core function.
    fn core(&mut self, c: Core, args: &[NodeId]) -> NodeId {
        self.lib(c.info().name, args)
    }

    /// `select(n, a...)' = select(n, a'...)`, 0 for the count (`n < 0.5`).
    fn select(&mut self, n: NodeId, items: &[NodeId], nparams: u32) -> R<Option<NodeId>> {
        let mut ts = Vec::new();
        for &k in items {
            ts.push(self.tangent(k, nparams)?);
        }
        if ts.iter().all(Option::is_none) {
            return Ok(None);
        }
        // select(0, ...) is the count: its derivative is 0.
        let mut all = vec![self.copy(n)];
        for t in ts {
            all.push(self.or_zero(t));
        }
        let chosen = self.core(Core::Select, &all);
        let (half, n2) = (self.num(0.5), self.copy(n));
        let below = self.add(Node::Sub(half, n2));
        let zero = self.num(0.0);
        Ok(Some(self.core(Core::If, &[below, zero, chosen])))
    }

    /// `min`/`max`: the derivative of the first argument equal to the extreme (the one
    /// Radiance keeps).
    fn extreme(&mut self, c: Core, items: &[NodeId], nparams: u32) -> R<Option<NodeId>> {
        let mut ts = Vec::new();
        for &k in items {
            ts.push(self.tangent(k, nparams)?);
        }
        if ts.iter().all(Option::is_none) {
            return Ok(None);
        }
        let mut acc = self.num(0.0);
        for (k, t) in items.iter().zip(ts).rev() {
            let t = self.or_zero(t);
            let copies: Vec<NodeId> = items.iter().map(|&i| self.copy(i)).collect();
            let extreme = self.core(c, &copies);
            let a = self.copy(*k);
            // max: m − a > 0 means a is not the maximum.
            let not_it = if c == Core::Max {
                self.add(Node::Sub(extreme, a))
            } else {
                self.add(Node::Sub(a, extreme))
            };
            acc = self.core(Core::If, &[not_it, acc, t]);
        }
        Ok(Some(acc))
    }

    /// `f(a)' = f'(a) a'`, with `ta` the tangent `a'`.
    fn chain(&mut self, c: Core, a: NodeId, ta: NodeId) -> NodeId {
        let a1 = self.copy(a);
        match c {
            Core::Sqrt => {
                let (two, s) = (self.num(2.0), self.core(Core::Sqrt, &[a1]));
                let den = self.prod(&[two, s]);
                self.add(Node::Div(ta, den))
            }
            Core::Exp => {
                let e = self.core(Core::Exp, &[a1]);
                self.prod(&[e, ta])
            }
            Core::Log => self.add(Node::Div(ta, a1)),
            Core::Log10 => {
                let ln10 = self.num(std::f64::consts::LN_10);
                let den = self.prod(&[a1, ln10]);
                self.add(Node::Div(ta, den))
            }
            Core::Sin => {
                let c = self.core(Core::Cos, &[a1]);
                self.prod(&[c, ta])
            }
            Core::Cos => {
                let s = self.core(Core::Sin, &[a1]);
                let p = self.prod(&[s, ta]);
                self.add(Node::Neg(p))
            }
            Core::Tan => {
                let a2 = self.copy(a);
                let (c1, c2) = (self.core(Core::Cos, &[a1]), self.core(Core::Cos, &[a2]));
                let den = self.prod(&[c1, c2]);
                self.add(Node::Div(ta, den))
            }
            Core::Asin | Core::Acos => {
                let a2 = self.copy(a);
                let one = self.num(1.0);
                let sq = self.prod(&[a1, a2]);
                let d = self.add(Node::Sub(one, sq));
                let root = self.core(Core::Sqrt, &[d]);
                let q = self.add(Node::Div(ta, root));
                if c == Core::Acos {
                    self.add(Node::Neg(q))
                } else {
                    q
                }
            }
            _ => {
                // atan (the table gives the chain rule to no other function)
                let a2 = self.copy(a);
                let one = self.num(1.0);
                let sq = self.prod(&[a1, a2]);
                let den = self.sum(&[one, sq]);
                self.add(Node::Div(ta, den))
            }
        }
    }

    /// `atan2(y, x)' = (x y' − y x') / (x² + y²)`.
    fn atan2(&mut self, y: NodeId, x: NodeId, nparams: u32) -> R<Option<NodeId>> {
        let (ty, tx) = (self.tangent(y, nparams)?, self.tangent(x, nparams)?);
        if ty.is_none() && tx.is_none() {
            return Ok(None);
        }
        let mut top = Vec::new();
        if let Some(ty) = ty {
            let x1 = self.copy(x);
            top.push(self.prod(&[x1, ty]));
        }
        if let Some(tx) = tx {
            let y1 = self.copy(y);
            let p = self.prod(&[y1, tx]);
            top.push(self.add(Node::Neg(p)));
        }
        let top = self.sum(&top);
        let (x1, x2, y1, y2) = (self.copy(x), self.copy(x), self.copy(y), self.copy(y));
        let (xx, yy) = (self.prod(&[x1, x2]), self.prod(&[y1, y2]));
        let den = self.sum(&[xx, yy]);
        Ok(Some(self.add(Node::Div(top, den))))
    }
}
