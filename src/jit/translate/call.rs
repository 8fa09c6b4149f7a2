//! Calls of user functions: lazy argument slots in the caller's scope, inlining, pure
//! calls computed once, native recursive functions called with their arguments' values, and
//! what the interpreter must compute instead.

use super::*;

impl Translator<'_, '_> {
    /// Runs `f` in the scope where the arguments of scope `si` are computed.
    pub(super) fn in_caller<R>(&mut self, si: usize, f: impl FnOnce(&mut Self) -> R) -> R {
        let (cur, offset) = (self.cur, self.offset);
        self.cur = self.scopes[si].parent;
        self.offset = self.scopes[si].offset;
        let r = f(self);
        self.cur = cur;
        self.offset = offset;
        r
    }

    /// The slot a function-valued parameter names (calfunc.c `eargf`, resolved statically).
    pub(super) fn callee_of_arg(&mut self, k: u32) -> Result<Result<VarId, Value>, Unsupported> {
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

    pub(super) fn call(
        &mut self,
        id: NodeId,
        func: Callee,
        args: List,
    ) -> Result<Value, Unsupported> {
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
    pub(super) fn pure_call(&mut self, d: DefId, args: List) -> bool {
        let items = self.calc.module.items(args).to_vec();
        self.pure_def(d, 0) && items.iter().all(|&a| self.pure(a, 0))
    }

    pub(super) fn pure_def(&mut self, d: DefId, depth: u32) -> bool {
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

    pub(super) fn pure(&mut self, id: NodeId, depth: u32) -> bool {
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
    pub(super) fn interpret(&mut self, id: NodeId, why: String) -> Result<Value, Unsupported> {
        if self.cur.is_some() {
            return Err(Unsupported(why));
        }
        self.not_speculative()?;
        let n = self.builder.ins().iconst(types::I32, i64::from(id.0));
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
    pub(super) fn always_reads(&mut self, id: NodeId, k: u32) -> bool {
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
                        // (i below the call's u32 count of arguments)
                        let param = u32::try_from(i).map_or(u32::MAX, |i| i + 1);
                        self.always_reads(items[i], k) && self.param_always_read(d, param)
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
    pub(super) fn param_always_read(&mut self, d: DefId, k: u32) -> bool {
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
    pub(super) fn cleared_slot(&mut self) -> (Variable, Variable) {
        let computed = self.builder.declare_var(types::I8);
        let value = self.builder.declare_var(types::F64);
        let no = self.builder.ins().iconst(types::I8, 0);
        self.builder.def_var(computed, no);
        let zero = self.builder.ins().f64const(0.0);
        self.builder.def_var(value, zero);
        (computed, value)
    }

    /// Whether `v` is being expanded in the scope code is made in, or in a scope that calls
    /// it: calling it again there is recursion. (An argument is computed in its caller's
    /// scope: `f(f(x))` expands `f` twice, one after the other.)
    pub(super) fn calling(&self, v: VarId) -> bool {
        let mut s = self.cur;
        while let Some(k) = s {
            if self.scopes[k].name == v {
                return true;
            }
            s = self.scopes[k].parent;
        }
        false
    }

    pub(super) fn inline(
        &mut self,
        v: VarId,
        args: List,
        body: NodeId,
    ) -> Result<Value, Unsupported> {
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
    pub(super) fn native_body(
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
    /// calcomp could show ([`Translator::silent`]: it raises no flag, reads nothing that could fail,
    /// calls nothing, and gives the same value at any time in the call): its arguments are
    /// computed in the caller, in order, and passed as values. `None` for any other call.
    pub(super) fn native_call(
        &mut self,
        v: VarId,
        args: List,
    ) -> Result<Option<Value>, Unsupported> {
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
        let call = self.builder.ins().call(f, &vals);
        let r = self.builder.inst_results(call)[0];
        self.check_fatal();
        Ok(Some(r))
    }

    /// Whether computing `id` in scope `scope` raises no error flag and no fatal error, calls
    /// nothing, and gives the same value whenever it is computed in the same evaluation:
    /// numbers, columns of a batch, numbers kept in variables, parameters that are values
    /// (or are computed already, or whose arguments are silent in their turn), and sums,
    /// differences, products and negations of those. (A quotient may divide by zero; a
    /// power clears the error flag.)
    pub(super) fn silent(&mut self, id: NodeId, scope: Option<usize>, depth: u32) -> bool {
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
                    let have = self.builder.use_var(done);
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
    pub(super) fn hoist_arguments(&mut self, v: VarId, args: List) -> Result<(), Unsupported> {
        let Some(d) = self.calc.module.top(v).filter(|_| self.spec.is_some()) else {
            return Ok(());
        };
        for idx in 0..(args.len as usize).min(ALIST) {
            let Some(expr) = self.calc.module.item(args, idx) else {
                break;
            };
            // (idx below ALIST)
            let param = u32::try_from(idx).map_or(u32::MAX, |i| i + 1);
            if !self.direct(expr) && self.param_always_read(d, param) {
                self.argument(param)?;
            }
        }
        Ok(())
    }
}
