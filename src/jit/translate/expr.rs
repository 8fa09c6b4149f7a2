//! Expressions: numbers, channels, variables, arguments, arithmetic, `^`, calls.

use super::*;

impl Translator<'_, '_> {
    /// The value of the expression `id`, as calcomp computes it.
    pub(super) fn expr(&mut self, id: NodeId) -> Result<Value, Unsupported> {
        if self.builder.func.dfg.num_insts() > self.budget {
            return Err(Unsupported(format!(
                "its code would be larger than {MAX_INSTRUCTIONS} instructions"
            )));
        }
        match self.calc.module.node(id) {
            Node::Num(x) => Ok(self.builder.ins().f64const(x)),
            Node::Chan(n) => self.channel(n),
            Node::Var(v) => self.variable(v),
            Node::Arg(k) => self.argument(k),
            Node::Call { func, args } => self.call(id, func, args),
            Node::Neg(a) => {
                let x = self.expr(a)?;
                Ok(self.negate(x))
            }
            Node::Sum(l) => self.sum_product(true, l),
            Node::Prod(l) => self.sum_product(false, l),
            Node::Sub(a, b) => {
                let x = self.expr(a)?;
                let y = self.expr(b)?;
                Ok(self.builder.ins().fsub(x, y))
            }
            Node::Div(a, b) => self.quotient(a, b),
            Node::Pow(a, b) => {
                self.store_errno(0);
                let y = self.expr(b)?;
                let x = self.expr(a)?;
                let pow = crate::calc::library::pow_entry(self.ieee);
                let d = self.call1(pow.symbol, &[x, y]);
                self.flag_result(d, Warn::IllegalPower, 0)
            }
        }
    }

    /// `$n`: a batch's column, or the host's channel read.
    fn channel(&mut self, n: i32) -> Result<Value, Unsupported> {
        if self.columns {
            if !(1..=MAX_COLUMN).contains(&n) {
                self.not_speculative()?;
            }
            return Ok(self.column(n));
        }
        let n = self.builder.ins().iconst(types::I32, i64::from(n));
        let v = self.call1("radcal_chan", &[self.rt, n]);
        self.check_fatal();
        Ok(v)
    }

    /// A sum (`sum`) or a product of the items `l`, term by term in calcomp's order, with
    /// its bits.
    fn sum_product(&mut self, sum: bool, l: List) -> Result<Value, Unsupported> {
        let items = self.calc.module.items(l);
        let mut acc = None;
        for &k in items {
            let v = self.expr(k)?;
            acc = Some(match acc {
                None => self.first_term(sum, v, items.len() > 1),
                Some(a) => self.next_term(sum, a, v),
            });
        }
        Ok(acc.unwrap_or_else(|| self.builder.ins().f64const(if sum { 0.0 } else { 1.0 })))
    }

    /// The accumulator a sum (`sum`) or a product starts with from its first term `v`
    /// (`several`: one of more than one term).
    fn first_term(&mut self, sum: bool, v: Value, several: bool) -> Value {
        // A product of two or more starts from its first factor: calcomp's 1·v only quiets
        // a signalling NaN, and on x86-64 the next product does (its NaN operand quieted, the
        // first's when both are NaN). Not a load that may move, though (Cranelift could fold
        // it into the next product as its second operand, see below).
        if !sum && several && cfg!(target_arch = "x86_64") && !self.rewritable(v) {
            return v;
        }
        // The first step, as calcomp takes it: 0 + v (−0 becomes +0) and 1·v (which also
        // keeps a loaded value out of the accumulator, see below), computed as v + 0 and v·1:
        // the same bits (the only NaN is v's), and the number read from memory.
        // A number: 0 + v (or 1·v) is a number too.
        if let Some(x) = self.number(v) {
            return self.builder.ins().f64const(if sum { x + 0.0 } else { x });
        }
        let c = self.builder.ins().f64const(if sum { 0.0 } else { 1.0 });
        if sum {
            self.builder.ins().fadd(v, c)
        } else {
            self.builder.ins().fmul(v, c)
        }
    }

    /// The accumulator `a` of a sum (`sum`) or a product with the next term `v`.
    fn next_term(&mut self, sum: bool, a: Value, v: Value) -> Value {
        // A number that is not NaN as the accumulator (a first factor like `2*x`'s) goes
        // second: the same bits, only the other operand can be NaN, and x86-64 takes a
        // second operand from memory, where the first needs a register to be made in.
        let (a, v) = if self.number(a).is_some() {
            (v, a)
        } else {
            (a, v)
        };
        let r = if sum {
            self.builder.ins().fadd(a, v)
        } else {
            self.builder.ins().fmul(a, v)
        };
        // When both are NaN, calcomp's loop keeps the accumulator's. On x86-64 the
        // instruction does (SSE and AVX return the first source's NaN, and Cranelift keeps
        // the accumulator first; the differential tests hold it to that); elsewhere, say so.
        if cfg!(target_arch = "x86_64") {
            r
        } else {
            let zero = self.builder.ins().f64const(0.0);
            let quiet = self.builder.ins().fadd(a, zero);
            let nan = self.builder.ins().fcmp(FloatCC::Unordered, a, a);
            self.builder.ins().select(nan, quiet, r)
        }
    }

    /// `a / b`: by a number other than zero, with no test; in a speculative row, the
    /// quotient tested; otherwise with calcomp's test of a zero divisor.
    fn quotient(&mut self, a: NodeId, b: NodeId) -> Result<Value, Unsupported> {
        if matches!(self.calc.module.node(b), Node::Num(x) if x != 0.0 && !x.is_nan()) {
            // A number other than zero: no test, no branch.
            let den = self.expr(b)?;
            let num = self.expr(a)?;
            return Ok(self.builder.ins().fdiv(num, den));
        }
        if self.spec.is_some() {
            // A zero (or, fast-math, NaN) divisor makes an infinite or NaN quotient.
            let den = self.expr(b)?;
            let num = self.expr(a)?;
            let q = self.builder.ins().fdiv(num, den);
            self.speculate(q);
            return Ok(q);
        }
        let den = self.expr(b)?;
        let zero = self.builder.ins().f64const(0.0);
        let ieee = self.ieee;
        let cc = if ieee {
            FloatCC::UnorderedOrEqual
        } else {
            FloatCC::Equal
        };
        let z = self.builder.ins().fcmp(cc, den, zero);
        self.branch(
            z,
            |t| {
                t.warn(Warn::DivZero, 0);
                t.store_errno(2);
                Ok(if ieee {
                    den
                } else {
                    t.builder.ins().f64const(0.0)
                })
            },
            |t| {
                let num = t.expr(a)?;
                Ok(t.builder.ins().fdiv(num, den))
            },
        )
    }

    /// `$n` of the batch row: column n, or 0 past the last column.
    pub(super) fn column(&mut self, n: i32) -> Value {
        if n < 1 {
            // The interpreter's channel read reports it, in its words.
            let n = self.builder.ins().iconst(types::I32, i64::from(n));
            let v = self.call1("radcal_chan", &[self.rt, n]);
            self.check_fatal();
            return v;
        }
        if n > MAX_COLUMN {
            // Far channels read through the interpreter (0 past the last column).
            let n = self.builder.ins().iconst(types::I32, i64::from(n));
            let v = self.call1("radcal_chan", &[self.rt, n]);
            self.check_fatal();
            return v;
        }
        // A batch has at least as many columns as the highest channel read (run_batch pads).
        let p = self.module.target_config().pointer_type();
        let Some((cols, byte)) = self.colbase else {
            return self.builder.ins().f64const(0.0);
        };
        if let Some(&v) = self.uniform_values.get(&n).or(self.row_values.get(&n)) {
            return v;
        }
        let col = self.builder.ins().load(p, fixed(), cols, (n - 1) * 8);
        let at = if self.uniforms.iter().any(|u| u.contains(&n)) {
            col
        } else {
            self.builder.ins().iadd(col, byte)
        };
        self.builder.ins().load(types::F64, fixed(), at, 0)
    }

    pub(super) fn variable(&mut self, v: VarId) -> Result<Value, Unsupported> {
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
            return Ok(self.builder.ins().load(types::F64, fixed(), memo, off));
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

    pub(super) fn variable_value(&mut self, d: DefId) -> Result<Value, Unsupported> {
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
        let c = self.builder.ins().call(f, &[self.rt, depth]);
        let r = self.builder.inst_results(c)[0];
        self.check_fatal();
        Ok(r)
    }

    /// Parameter `k` of the current scope: computed at its first use, in the caller's scope.
    pub(super) fn argument(&mut self, k: u32) -> Result<Value, Unsupported> {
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
            t.builder.def_var(val, v);
            let one = t.builder.ins().iconst(types::I8, 1);
            t.builder.def_var(done, one);
            Ok(v)
        };
        let have = self.builder.use_var(done);
        // Where the code before says (the usual case: no branch since the slot was
        // cleared, or since it was computed), no test.
        match self.int_number(have) {
            Some(0) => compute(self),
            Some(_) => Ok(self.builder.use_var(val)),
            None => self.branch(have, |t| Ok(t.builder.use_var(val)), compute),
        }
    }

    /// The integer `v` is, if it is a constant.
    pub(super) fn int_number(&self, v: Value) -> Option<i64> {
        let dfg = &self.builder.func.dfg;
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
    pub(super) fn direct(&self, expr: NodeId) -> bool {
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
}
