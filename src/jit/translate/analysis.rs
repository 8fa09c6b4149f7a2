//! What the translator decides before it emits code: which variables are read once, which
//! definitions the outputs reach, which functions are small, memo-free or recursive (Tarjan's
//! strongly connected components), and whether code calls back into the interpreter.

use super::*;

/// The variable definitions the outputs reach, through variables and function bodies.
/// Whether a call goes to the core library (a name no user definition takes over).
pub(super) fn calls_core(calc: &Calc, func: Callee) -> bool {
    let m = &calc.module;
    let Callee::Var(v) = func else { return false };
    m.top(v).is_none()
        && m.slot(v)
            .lib
            .is_some_and(|l| matches!(calc.library[l].imp, Imp::Core(_)))
}

/// The variables the outputs reach that are read at one place only and not part of a cycle.
pub(super) fn read_once(calc: &Calc, defs: &[DefId]) -> std::collections::HashSet<DefId> {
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
pub(super) fn reachable_vars(calc: &Calc) -> (Vec<DefId>, Vec<bool>, bool) {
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

/// Whether a variable is a leaf worth expanding where it is used: a small body of numbers,
/// channels, arithmetic, core library calls and numbers kept in variables (`Dx = $4`,
/// `a2 = A7*A7`), or `=` variables over such (one level, see [`small`]). Anything that
/// reaches further is called.
pub(super) fn inlinable(calc: &Calc, body: NodeId) -> bool {
    small(calc, body, true)
}

/// [`inlinable`]'s test: a small body of channels, numbers, arithmetic and core library
/// calls, whose variables are numbers, or (with `leaves`) `=` variables whose own bodies are
/// such without any variable but numbers, and free of effects ([`memo_free`]: computed again
/// where they are read, as a channel alias like `Dx = $4` is). One level only: no cycle can
/// expand into itself.
pub(super) fn small(calc: &Calc, body: NodeId, leaves: bool) -> bool {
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
pub(super) fn memo_free(calc: &Calc, body: NodeId) -> bool {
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
pub(super) fn recursive_functions(calc: &Calc) -> std::collections::HashSet<VarId> {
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
pub(super) struct Tarjan {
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
pub(super) fn reaches(
    calc: &Calc,
    roots: Vec<NodeId>,
    vars: bool,
    hit: impl Fn(Node) -> bool,
) -> bool {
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
pub(super) fn calls_a_parameter(calc: &Calc, body: NodeId) -> bool {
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
pub(super) fn calls_back(calc: &Calc, recursive: &std::collections::HashSet<VarId>) -> bool {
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
