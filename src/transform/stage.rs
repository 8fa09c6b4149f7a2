//! Staging a model for a fit: what does not depend on the fitted parameters is computed once
//! per sample, not at every iteration.
//!
//! The parameters are input channels (see [`crate::fit::compiled`]). On the resolved IR:
//! 1. [`inline`]: user function calls are expanded in place (the arguments substituted for the
//!    parameters), so that what a function computes from the sample's geometry alone becomes
//!    visible at the call site;
//! 2. [`Stager::hoist`]: every largest subtree that reads no parameter channel (through the
//!    variables it uses, too) becomes a column of its own, computed once per sample by a
//!    first program;
//! 3. [`Stager::lift_uniforms`]: every largest subtree that reads no sample channel, only the
//!    parameters (`alpha2 = A7*A7`, its derivative), becomes a uniform: one value, computed
//!    once per evaluation (the leading terms of a sum or product are grouped; they are taken
//!    in order, so the value is the same);
//! 4. [`Stager::share`]: a subtree that still depends on the parameters and occurs more than
//!    once across the outputs (the value and its derivatives repeat the same `exp(...)`)
//!    becomes an `=` variable, computed once per sample and iteration through the memo.
//!
//! Each column and uniform holds the very value the subtree has in the full program, so the
//! staged outputs are the same numbers as long as no error flag is involved (and, where a
//! `select` with a constant index gave way to the channel it picks, that channel's values are
//! finite: the call would flag them otherwise). Flags are what staging can change: a hoisted
//! or lifted subtree's flag is not carried into the program that reads it (so a range error
//! there no longer drops the value), and a shared variable is not cleared and set again where
//! the program would call the library a second time. The fitter therefore checks the staged
//! values against the whole program at the result, at the samples where a flag was raised
//! (see [`crate::fit::compiled::Staged::check_values`]), and fits again without staging where they
//! differ.

use crate::calc::Calc;
use crate::calc::library::{Core, Imp};
use crate::ir::shape::Shapes;
use crate::ir::{Callee, Def, Lhs, List, Node, NodeId, Origin, VarId};
use crate::syntax::ast::DefKind;
use crate::syntax::span::Span;
use std::collections::HashMap;

/// How deep calls are expanded before giving up (a recursive function, say).
const MAX_DEPTH: usize = 24;
/// How many nodes an expansion may make before giving up.
const MAX_NODES: usize = 200_000;
/// The size of a tree of arithmetic that [`Stager::share`] gives a variable where it repeats.
const LARGE_TREE: u64 = 32;

fn add(calc: &mut Calc, n: Node) -> NodeId {
    calc.module.add(n, Span::UNDEFINED)
}

fn link(calc: &mut Calc, v: VarId) {
    calc.module.slots[v.0 as usize].links += 1;
}

/// The tree at `id` with every call of a user function expanded; `args` are the (expanded)
/// arguments of the call whose body `id` is in. An error says why it cannot be done.
pub fn inline(
    calc: &mut Calc,
    id: NodeId,
    args: &[NodeId],
    depth: usize,
) -> Result<NodeId, String> {
    if depth > MAX_DEPTH {
        return Err("calls nest too deep to expand (recursion?)".into());
    }
    if calc.module.nodes.len() > MAX_NODES {
        return Err("the expansion grows too large".into());
    }
    let node = calc.module.node(id);
    let kids = |calc: &mut Calc, l: List| -> Result<Vec<NodeId>, String> {
        let items = calc.module.items(l).to_vec();
        items
            .into_iter()
            .map(|k| inline(calc, k, args, depth))
            .collect()
    };
    let made = match node {
        Node::Num(_) | Node::Chan(_) => node,
        Node::Var(v) => {
            link(calc, v);
            node
        }
        Node::Arg(k) => {
            return args
                .get(k as usize - 1)
                .copied()
                .ok_or_else(|| format!("argument {k} is read but not passed"));
        }
        Node::Call {
            func: Callee::Arg(_),
            ..
        } => return Err("a function passed as an argument is called".into()),
        Node::Call {
            func: Callee::Var(v),
            args: l,
        } => {
            let expanded = kids(calc, l)?;
            match calc.module.top(v) {
                Some(d) => {
                    let def = calc.module.def(d).clone();
                    if !matches!(def.lhs, Lhs::Func { .. }) {
                        return Err(format!("{}: a variable called as a function", def.name));
                    }
                    return inline(calc, def.body, &expanded, depth + 1);
                }
                None => {
                    // select() with a constant index evaluates only the item it picks: that
                    // item in its place (`arg(n)` becomes the real's channel), where it is a
                    // channel or a finite number. (The call would also flag a result that is
                    // not finite: an item computed in place is kept inside its call, and the
                    // staged fit checks every sample when a real or a sample's geometry is
                    // not finite.)
                    let lib = calc.module.slot(v).lib.map(|i| calc.library[i].imp);
                    if matches!(lib, Some(Imp::Core(Core::Select)))
                        && let Some(&n) = expanded.first()
                        && let Node::Num(x) = calc.module.node(n)
                    {
                        let k = crate::calc::library::c_int(x + 0.5);
                        if let Some(&item) = usize::try_from(k)
                            .ok()
                            .filter(|&k| k >= 1)
                            .and_then(|k| expanded.get(k))
                            && match calc.module.node(item) {
                                Node::Chan(_) => true,
                                Node::Num(x) => x.is_finite(),
                                _ => false,
                            }
                        {
                            return Ok(item);
                        }
                    }
                    link(calc, v);
                    let l2 = calc.module.list(&expanded);
                    Node::Call {
                        func: Callee::Var(v),
                        args: l2,
                    }
                }
            }
        }
        Node::Neg(a) => Node::Neg(inline(calc, a, args, depth)?),
        Node::Sum(l) => {
            let k = kids(calc, l)?;
            Node::Sum(calc.module.list(&k))
        }
        Node::Prod(l) => {
            let k = kids(calc, l)?;
            Node::Prod(calc.module.list(&k))
        }
        Node::Sub(a, b) => Node::Sub(inline(calc, a, args, depth)?, inline(calc, b, args, depth)?),
        Node::Div(a, b) => Node::Div(inline(calc, a, args, depth)?, inline(calc, b, args, depth)?),
        Node::Pow(a, b) => Node::Pow(inline(calc, a, args, depth)?, inline(calc, b, args, depth)?),
    };
    Ok(add(calc, made))
}

/// The index in `list` of the tree of shape `shape` (`id`, added if it is the first).
fn intern(
    list: &mut Vec<NodeId>,
    index: &mut HashMap<u32, usize>,
    shape: u32,
    id: NodeId,
) -> usize {
    *index.entry(shape).or_insert_with(|| {
        list.push(id);
        list.len() - 1
    })
}

/// What [`Stager::var_reads`] asks of a variable.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Reads {
    /// A parameter channel (it cannot be hoisted).
    Params,
    /// A sample's channel (it cannot be lifted into a uniform).
    Samples,
}

/// Splits outputs into what the samples alone determine and what the parameters change.
pub struct Stager<'a> {
    calc: &'a mut Calc,
    /// The parameter channels.
    params: Vec<i32>,
    /// Whether a variable's value depends on a parameter (`None` while being decided).
    var_dep: HashMap<VarId, Option<bool>>,
    /// The hoisted subtrees' columns (0-based), by the trees' shape ids.
    hoisted: HashMap<u32, usize>,
    /// The hoisted subtrees in column order.
    pub columns: Vec<NodeId>,
    /// The first channel of the hoisted columns in the staged program.
    base: i32,
    /// Whether a variable's value depends on a sample channel (`None` while being decided).
    sample_dep: HashMap<VarId, Option<bool>>,
    /// The uniforms' indices, by the trees' shape ids.
    uniform_keys: HashMap<u32, usize>,
    /// The trees' structural identities.
    shapes: Shapes,
    /// The subtrees computed once per evaluation (see [`Stager::lift_uniforms`]), in order.
    pub uniforms: Vec<NodeId>,
    /// What each walk said of a node already: an expansion shares its arguments (a
    /// parameter read twice is one subtree with two parents), so that a tree walked as a
    /// tree would take time, and make nodes, in proportion to 2^depth of such calls.
    seen: Seen,
}

/// By node: the answers of [`Stager::depends`] and [`Stager::per_sample`], the trees
/// [`Stager::hoist`], [`Stager::lift_uniforms`] and `replace` made, the nodes `count` went
/// under, and [`Stager::tree_size`]'s sizes.
#[derive(Default)]
struct Seen {
    depends: HashMap<NodeId, bool>,
    per_sample: HashMap<NodeId, bool>,
    hoisted: HashMap<NodeId, NodeId>,
    lifted: HashMap<(NodeId, i32), NodeId>,
    counted: std::collections::HashSet<NodeId>,
    replaced: HashMap<NodeId, NodeId>,
    tree_size: HashMap<NodeId, u64>,
}

impl<'a> Stager<'a> {
    pub fn new(calc: &'a mut Calc, params: Vec<i32>, base: i32) -> Stager<'a> {
        Stager {
            calc,
            params,
            var_dep: HashMap::new(),
            hoisted: HashMap::new(),
            columns: Vec::new(),
            base,
            sample_dep: HashMap::new(),
            uniform_keys: HashMap::new(),
            shapes: Shapes::default(),
            uniforms: Vec::new(),
            seen: Seen::default(),
        }
    }

    /// Whether the tree at `id` reads a parameter channel (through variables too).
    pub fn depends(&mut self, id: NodeId) -> bool {
        if let Some(&d) = self.seen.depends.get(&id) {
            return d;
        }
        let d = self.depends_once(id);
        self.seen.depends.insert(id, d);
        d
    }

    fn depends_once(&mut self, id: NodeId) -> bool {
        match self.calc.module.node(id) {
            Node::Chan(k) => self.params.contains(&k),
            Node::Var(v) => self.var_reads(v, Reads::Params),
            Node::Call {
                func: Callee::Var(v),
                args,
            } => {
                // A user function left unexpanded may read anything.
                if self.calc.module.top(v).is_some() {
                    return true;
                }
                let items = self.calc.module.items(args).to_vec();
                items.into_iter().any(|k| self.depends(k))
            }
            Node::Call { .. } => true,
            _ => {
                let kids = self.calc.module.kids(id);
                kids.into_iter().any(|k| self.depends(k))
            }
        }
    }

    /// Whether variable `v` reads what `what` asks about (its definition's body, memoised);
    /// a variable decided while its cycle is open says yes, so that nothing on it moves.
    fn var_reads(&mut self, v: VarId, what: Reads) -> bool {
        fn memo<'s>(s: &'s mut Stager<'_>, what: Reads) -> &'s mut HashMap<VarId, Option<bool>> {
            match what {
                Reads::Params => &mut s.var_dep,
                Reads::Samples => &mut s.sample_dep,
            }
        }
        match memo(self, what).get(&v) {
            Some(Some(d)) => return *d,
            Some(None) => return true,
            None => {}
        }
        memo(self, what).insert(v, None);
        let d = match self.calc.module.top(v) {
            Some(def) => {
                let def = self.calc.module.def(def).clone();
                def.is_func()
                    || match what {
                        Reads::Params => self.depends(def.body),
                        Reads::Samples => self.per_sample(def.body),
                    }
            }
            // Undefined: a parameter it is not, a sample's value it may be (an error there).
            None => what == Reads::Samples,
        };
        memo(self, what).insert(v, Some(d));
        d
    }

    /// The node `id` made again over its children mapped by `f` (the slots it names linked
    /// once more).
    fn rebuild(&mut self, id: NodeId, f: &mut dyn FnMut(&mut Self, NodeId) -> NodeId) -> NodeId {
        let node = self.calc.module.node(id);
        let mut list = |s: &mut Self, l: List| -> List {
            let items = s.calc.module.items(l).to_vec();
            let k: Vec<NodeId> = items.into_iter().map(|a| f(s, a)).collect();
            s.calc.module.list(&k)
        };
        let rebuilt = match node {
            Node::Var(v) => {
                link(self.calc, v);
                node
            }
            Node::Call { func, args } => {
                let args = list(self, args);
                if let Callee::Var(v) = func {
                    link(self.calc, v);
                }
                Node::Call { func, args }
            }
            Node::Sum(l) => Node::Sum(list(self, l)),
            Node::Prod(l) => Node::Prod(list(self, l)),
            Node::Neg(a) => Node::Neg(f(self, a)),
            Node::Sub(a, b) => Node::Sub(f(self, a), f(self, b)),
            Node::Div(a, b) => Node::Div(f(self, a), f(self, b)),
            Node::Pow(a, b) => Node::Pow(f(self, a), f(self, b)),
            Node::Num(_) | Node::Chan(_) | Node::Arg(_) => node,
        };
        add(self.calc, rebuilt)
    }

    /// The tree at `id` with each largest parameter-free subtree (other than numbers and
    /// channels) replaced by a channel of the hoisted columns.
    pub fn hoist(&mut self, id: NodeId) -> NodeId {
        let node = self.calc.module.node(id);
        if matches!(node, Node::Num(_) | Node::Chan(_)) {
            return id;
        }
        if let Some(&made) = self.seen.hoisted.get(&id) {
            return made;
        }
        let made = if self.depends(id) {
            self.rebuild(id, &mut |s, a| s.hoist(a))
        } else {
            let k = self.shapes.id(&self.calc.module, id);
            let col = intern(&mut self.columns, &mut self.hoisted, k, id);
            let chan = self.base + i32::try_from(col).unwrap_or(i32::MAX - self.base);
            add(self.calc, Node::Chan(chan))
        };
        self.seen.hoisted.insert(id, made);
        made
    }

    /// Whether the tree at `id` reads a sample's channel (any but the parameters'), through
    /// variables too.
    fn per_sample(&mut self, id: NodeId) -> bool {
        if let Some(&p) = self.seen.per_sample.get(&id) {
            return p;
        }
        let p = self.per_sample_once(id);
        self.seen.per_sample.insert(id, p);
        p
    }

    fn per_sample_once(&mut self, id: NodeId) -> bool {
        match self.calc.module.node(id) {
            Node::Chan(k) => !self.params.contains(&k),
            Node::Num(_) => false,
            Node::Var(v) => self.var_reads(v, Reads::Samples),
            Node::Call {
                func: Callee::Var(v),
                args,
            } => {
                if self.calc.module.top(v).is_some() {
                    // A user function: what its expansion reads (a variable's body may call
                    // one, `arg(7)` say).
                    return inline(self.calc, id, &[], 0).map_or(true, |x| self.per_sample(x));
                }
                if self.calc.module.slot(v).lib.is_none() {
                    // Undefined: an error where the program reaches it, so only there.
                    return true;
                }
                let items = self.calc.module.items(args).to_vec();
                items.into_iter().any(|k| self.per_sample(k))
            }
            Node::Call { .. } | Node::Arg(_) => true,
            _ => {
                let kids = self.calc.module.kids(id);
                kids.into_iter().any(|k| self.per_sample(k))
            }
        }
    }

    /// The channel of a uniform for the subtree `id`, made on first use.
    fn uniform(&mut self, id: NodeId, ubase: i32) -> NodeId {
        let k = self.shapes.id(&self.calc.module, id);
        let u = intern(&mut self.uniforms, &mut self.uniform_keys, k, id);
        let chan = ubase + i32::try_from(u).unwrap_or(i32::MAX - ubase);
        add(self.calc, Node::Chan(chan))
    }

    /// The tree at `id` (after [`Stager::hoist`]) with each largest subtree that reads no
    /// sample channel, only the parameters (other than numbers and channels), replaced by a
    /// channel from `ubase` on: a uniform, computed once per evaluation
    /// ([`Stager::uniforms`] lists them). Of a sum or product that reads samples, the leading
    /// terms that do not are grouped: the sum or product is taken in order, so the value is
    /// the same.
    pub fn lift_uniforms(&mut self, id: NodeId, ubase: i32) -> NodeId {
        if let Some(&made) = self.seen.lifted.get(&(id, ubase)) {
            return made;
        }
        let made = self.lift_once(id, ubase);
        self.seen.lifted.insert((id, ubase), made);
        made
    }

    fn lift_once(&mut self, id: NodeId, ubase: i32) -> NodeId {
        let node = self.calc.module.node(id);
        if matches!(node, Node::Num(_) | Node::Chan(_)) {
            return id;
        }
        if !self.per_sample(id) {
            return self.uniform(id, ubase);
        }
        let (Node::Sum(l) | Node::Prod(l)) = node else {
            return self.rebuild(id, &mut |s, a| s.lift_uniforms(a, ubase));
        };
        let make = |l| {
            if matches!(node, Node::Sum(_)) {
                Node::Sum(l)
            } else {
                Node::Prod(l)
            }
        };
        let items = self.calc.module.items(l).to_vec();
        let lead = items.iter().take_while(|&&a| !self.per_sample(a)).count();
        let mut k = Vec::new();
        let mut rest = &items[..];
        if lead >= 2 {
            let group = self.calc.module.list(&items[..lead]);
            let group = add(self.calc, make(group));
            k.push(self.uniform(group, ubase));
            rest = &items[lead..];
        }
        for &a in rest {
            k.push(self.lift_uniforms(a, ubase));
        }
        let l2 = self.calc.module.list(&k);
        add(self.calc, make(l2))
    }

    /// Gives each costly subtree that occurs more than once in `outputs` an `=` variable of
    /// its own (computed once per evaluation), and returns the outputs that use them.
    pub fn share(&mut self, outputs: &[NodeId]) -> Vec<NodeId> {
        let mut count: HashMap<u32, usize> = HashMap::new();
        for &o in outputs {
            self.count(o, &mut count);
        }
        let mut vars: HashMap<u32, VarId> = HashMap::new();
        outputs
            .iter()
            .map(|&o| self.replace(o, &count, &mut vars))
            .collect()
    }

    /// Whether a subtree repeated is worth a variable: a call, a power, a quotient, or
    /// arithmetic whose tree is large (under shared nodes, a tree can be exponentially
    /// larger than its nodes: `sq(a) = a*a` nested).
    fn costly(&mut self, id: NodeId) -> bool {
        match self.calc.module.node(id) {
            Node::Call { .. } | Node::Pow(..) | Node::Div(..) => true,
            Node::Sum(_) | Node::Prod(_) | Node::Sub(..) | Node::Neg(_) => {
                self.tree_size(id) > LARGE_TREE
            }
            _ => false,
        }
    }

    /// How many nodes the tree at `id` has, counting a shared node at each place (at most
    /// `u64::MAX`).
    fn tree_size(&mut self, id: NodeId) -> u64 {
        if let Some(&n) = self.seen.tree_size.get(&id) {
            return n;
        }
        let n = self
            .calc
            .module
            .kids(id)
            .into_iter()
            .fold(1u64, |n, k| n.saturating_add(self.tree_size(k)));
        self.seen.tree_size.insert(id, n);
        n
    }

    /// Counts each costly subtree once per place that reads it (a subtree with two parents
    /// twice), and what is under it once.
    fn count(&mut self, id: NodeId, count: &mut HashMap<u32, usize>) {
        if self.costly(id) {
            let k = self.shapes.id(&self.calc.module, id);
            *count.entry(k).or_default() += 1;
        }
        if !self.seen.counted.insert(id) {
            return;
        }
        for c in self.calc.module.kids(id) {
            self.count(c, count);
        }
    }

    fn replace(
        &mut self,
        id: NodeId,
        count: &HashMap<u32, usize>,
        vars: &mut HashMap<u32, VarId>,
    ) -> NodeId {
        if let Some(&made) = self.seen.replaced.get(&id) {
            if let Node::Var(v) = self.calc.module.node(made) {
                link(self.calc, v);
            }
            return made;
        }
        let made = self.replace_once(id, count, vars);
        self.seen.replaced.insert(id, made);
        made
    }

    fn replace_once(
        &mut self,
        id: NodeId,
        count: &HashMap<u32, usize>,
        vars: &mut HashMap<u32, VarId>,
    ) -> NodeId {
        if self.costly(id) {
            let k = self.shapes.id(&self.calc.module, id);
            if count.get(&k).copied().unwrap_or(0) > 1 {
                let v = match vars.get(&k) {
                    Some(&v) => v,
                    None => {
                        // Its body shares what it repeats inside too (a tree under it can be
                        // exponentially larger than its shared nodes).
                        let body = self.rebuild(id, &mut |s, a| s.replace(a, count, vars));
                        // A name no definition has yet (the program may be staged twice).
                        let name = (vars.len()..)
                            .map(|i| format!("stage'{i}"))
                            .find(|n| self.calc.module.lookup_exact(n).is_none())
                            .unwrap_or_default();
                        let def = Def {
                            name: name.clone(),
                            kind: DefKind::Var,
                            lhs: Lhs::Var,
                            body,
                            origin: Origin::default(),
                        };
                        self.calc.push_def(&name, def);
                        let v = self
                            .calc
                            .module
                            .lookup_exact(&name)
                            .expect("the slot was just made");
                        vars.insert(k, v);
                        v
                    }
                };
                link(self.calc, v);
                return add(self.calc, Node::Var(v));
            }
        }
        self.rebuild(id, &mut |s, a| s.replace(a, count, vars))
    }
}
