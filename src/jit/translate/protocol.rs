//! calcomp's error protocol in generated code: fatal errors, warnings, the error flag of
//! library calls and `^`, and in speculative rows the values summed instead of tested;
//! branches and their arms, the row's memo, a variable's body with its memo.

use super::*;

impl Translator<'_, '_> {
    /// Leaves the function if a callback reported a fatal error.
    pub(super) fn check_fatal(&mut self) {
        let f = self.load(types::I64, RT_FATAL);
        let cont = self.builder.create_block();
        self.builder.ins().brif(f, self.exit, &[], cont, &[]);
        self.builder.seal_block(cont);
        self.builder.switch_to_block(cont);
    }

    /// Reports a fatal error and leaves; code after it is unreachable.
    pub(super) fn die(&mut self, what: Die, id: u32) -> Value {
        if self.spec.is_some() {
            // The interpreter reports it, if the row really gets there.
            self.bail();
            return self.builder.ins().f64const(0.0);
        }
        let f = self.func("radcal_die");
        let w = self.builder.ins().iconst(types::I32, what as i64);
        let i = self.builder.ins().iconst(types::I32, i64::from(id));
        self.builder.ins().call(f, &[self.rt, w, i]);
        self.builder.ins().jump(self.exit, &[]);
        let dead = self.builder.create_block();
        self.builder.seal_block(dead);
        self.builder.switch_to_block(dead);
        self.builder.ins().f64const(0.0)
    }

    /// Reports a warning (in quiet mode the callback only counts an error flag: see
    /// `cb_warn`).
    pub(super) fn warn(&mut self, what: Warn, id: u32) {
        if self.spec.is_some() {
            self.bail();
            return;
        }
        let f = self.func("radcal_warn");
        let w = self.builder.ins().iconst(types::I32, what as i64);
        let i = self.builder.ins().iconst(types::I32, i64::from(id));
        self.builder.ins().call(f, &[self.rt, w, i]);
    }

    /// In a speculative row: leaves for the block that computes the row in the interpreter;
    /// code after it is unreachable.
    pub(super) fn bail(&mut self) {
        if let Some((_, again)) = self.spec {
            self.builder.ins().jump(again, &[]);
            let dead = self.builder.create_block();
            self.builder.seal_block(dead);
            self.builder.switch_to_block(dead);
        }
    }

    /// What a speculative row cannot do (a callback, a memo in memory): the batch is then
    /// compiled with the error protocol in every row.
    pub(super) fn not_speculative(&self) -> Result<(), Unsupported> {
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
    /// rest is added as a tree (see [`Translator::add_pending`]), not in a chain that the row's end
    /// would wait for.
    pub(super) fn speculate(&mut self, d: Value) {
        if self.spec.is_none() || self.tested.contains(&d) {
            return;
        }
        let mut pending = std::mem::take(self.pending.last_mut().expect("a branch's list"));
        let dfg = &self.builder.func.dfg;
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
    pub(super) fn add_pending(&mut self) {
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
                    [a, b] => self.builder.ins().fadd(a, b),
                    _ => p[0],
                })
                .collect();
        }
        let s = self.builder.use_var(sum);
        // The row's sum starts from 0: the first values added are the sum.
        let s = if self.number(s) == Some(0.0) {
            level[0]
        } else {
            self.builder.ins().fadd(s, level[0])
        };
        self.builder.def_var(sum, s);
    }

    /// Whether a speculative row has tested `v` where it was made, or `v` is a number.
    pub(super) fn tested(&self, v: Value) -> bool {
        self.tested.contains(&v) || self.number(v).is_some_and(f64::is_finite)
    }

    pub(super) fn depth_here(&mut self) -> Value {
        self.builder.ins().iadd_imm_s(self.depth, self.offset)
    }

    /// `if c { then() } else { other() }` as blocks, giving the value of the branch taken.
    pub(super) fn branch(
        &mut self,
        c: Value,
        then: impl FnOnce(&mut Self) -> Result<Value, Unsupported>,
        other: impl FnOnce(&mut Self) -> Result<Value, Unsupported>,
    ) -> Result<Value, Unsupported> {
        let (bt, be, join) = (
            self.builder.create_block(),
            self.builder.create_block(),
            self.builder.create_block(),
        );
        let out = self.builder.append_block_param(join, types::F64);
        self.builder.ins().brif(c, bt, &[], be, &[]);
        // Each block has all its predecessors here: sealed, a variable read in it is the
        // value that reaches it (not a block parameter to be removed later).
        self.builder.seal_block(bt);
        self.builder.seal_block(be);
        self.builder.switch_to_block(bt);
        let (v, v_tested) = self.arm(then)?;
        self.builder.ins().jump(join, &[BlockArg::Value(v)]);
        self.builder.switch_to_block(be);
        let (w, w_tested) = self.arm(other)?;
        self.builder.ins().jump(join, &[BlockArg::Value(w)]);
        self.builder.seal_block(join);
        self.builder.switch_to_block(join);
        self.arms_tested = v_tested && w_tested;
        Ok(out)
    }

    /// One arm of [`Translator::branch`]: what it computes is known only inside it, and its tested
    /// values are added to the sum before it ends. Its value, and whether it was tested.
    pub(super) fn arm(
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
    pub(super) fn flag_result(
        &mut self,
        d: Value,
        what: Warn,
        id: u32,
    ) -> Result<Value, Unsupported> {
        if self.spec.is_some() {
            // In source semantics a result that is not finite is an error; in the fast-math
            // one only a flag that inner code set is, and it started again there.
            if !self.ieee {
                self.speculate(d);
            }
            return Ok(d);
        }
        let e = self.load(types::I64, RT_ERRNO);
        let (bad, join) = (self.builder.create_block(), self.builder.create_block());
        let out = self.builder.append_block_param(join, types::F64);
        let ok = [BlockArg::Value(d)];
        if self.ieee {
            self.builder.ins().brif(e, bad, &[], join, &ok);
        } else {
            // A set flag, then a result that is not finite (d − d is NaN just for NaN and
            // ±Inf): two tests that the usual case passes.
            let finite = self.builder.create_block();
            self.builder.ins().brif(e, bad, &[], finite, &[]);
            self.builder.seal_block(finite);
            self.builder.switch_to_block(finite);
            let t = self.builder.ins().fsub(d, d);
            let not_finite = self.builder.ins().fcmp(FloatCC::Unordered, t, t);
            self.builder.ins().brif(not_finite, bad, &[], join, &ok);
        }
        // (Every block is sealed once its predecessors are there: a variable read after the
        // test is then the value that reaches it, not a block parameter.)
        self.builder.seal_block(bad);
        self.builder.switch_to_block(bad);
        if !self.ieee {
            // A flag already set stays; else NaN is a domain error, Inf a range one.
            let flagged = self.builder.ins().icmp_imm_s(IntCC::NotEqual, e, 0);
            let nan = self.builder.ins().fcmp(FloatCC::Unordered, d, d);
            let (one, two) = (
                self.builder.ins().iconst(types::I64, 1),
                self.builder.ins().iconst(types::I64, 2),
            );
            let code = self.builder.ins().select(nan, one, two);
            let new = self.builder.ins().select(flagged, e, code);
            self.builder
                .ins()
                .store(MemFlagsData::trusted(), new, self.rt, RT_ERRNO);
        }
        self.warn(what, id);
        let zero = self.builder.ins().f64const(0.0);
        self.builder.ins().jump(join, &[BlockArg::Value(zero)]);
        self.builder.seal_block(join);
        self.builder.switch_to_block(join);
        Ok(out)
    }

    /// A variable of [`Imports::row_memo`] in a batch's loop: every row is a new tick and
    /// nothing but the row's code computes it, so its memo lives in the row's SSA variables
    /// `(computed, value)`, cleared at the row's start. The first place the row's code
    /// expands it comes before every other on any path (the code only branches forward), so
    /// it computes without a test.
    pub(super) fn row_memo(
        &mut self,
        d: DefId,
        (computed, value): (Variable, Variable),
        body: NodeId,
    ) -> Result<Value, Unsupported> {
        let compute = |t: &mut Self| {
            let v = t.expr(body)?;
            let yes = t.builder.ins().iconst(types::I8, 1);
            t.builder.def_var(computed, yes);
            t.builder.def_var(value, v);
            Ok(v)
        };
        if self.row_memo_used.insert(d) {
            return compute(self);
        }
        let done = self.builder.use_var(computed);
        self.branch(done, |t| Ok(t.builder.use_var(value)), compute)
    }

    /// The body of a variable function: calcomp's per-tick memo around the expression.
    pub(super) fn var_body(&mut self, d: DefId, body: NodeId) -> Result<Value, Unsupported> {
        self.not_speculative()?;
        let def = self.calc.module.def(d);
        let konst = def.kind == DefKind::Const;
        if konst && self.calc.features.rconst {
            self.warn(Warn::NonConst, d.0);
        }
        let memo = self.load(self.module.target_config().pointer_type(), RT_MEMO);
        let m = self.builder.ins().iadd_imm_s(memo, i64::from(d.0) * 16);
        let t = self
            .builder
            .ins()
            .load(types::I64, MemFlagsData::trusted(), m, 0);
        let tick = self.load(types::I64, RT_TICK);
        // Generated code runs with a tick of 1 or more, and memo ticks never run ahead of the
        // clock: `t >= tick` is "computed this tick" or FROZEN (a `:` constant).
        let reuse = self
            .builder
            .ins()
            .icmp(IntCC::UnsignedGreaterThanOrEqual, t, tick);
        self.branch(
            reuse,
            |t| {
                Ok(t.builder
                    .ins()
                    .load(types::F64, MemFlagsData::trusted(), m, 8))
            },
            |t| {
                #[allow(clippy::cast_possible_wrap)]
                let mark = if konst {
                    t.builder.ins().iconst(types::I64, FROZEN as i64)
                } else {
                    tick
                };
                t.builder.ins().store(MemFlagsData::trusted(), mark, m, 0);
                let v = t.expr(body)?;
                t.builder.ins().store(MemFlagsData::trusted(), v, m, 8);
                Ok(v)
            },
        )
    }

    /// Starts the instruction budget of a definition (an output) here.
    pub(super) fn start_budget(&mut self) {
        self.budget = self.builder.func.dfg.num_insts() + MAX_INSTRUCTIONS;
    }
}
