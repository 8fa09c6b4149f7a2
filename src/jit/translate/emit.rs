//! Small emitters of the translator: function references, loads from the runtime, negation
//! and the numbers it recognises, calls of imported functions (kept from row to row where
//! a batch asks).

use super::*;

impl Translator<'_, '_> {
    pub(super) fn func_id(&mut self, id: FuncId) -> FuncRef {
        if let Some(&r) = self.refs.get(&id) {
            return r;
        }
        let r = self.module.declare_func_in_func(id, self.builder.func);
        self.refs.insert(id, r);
        r
    }

    pub(super) fn func(&mut self, name: &str) -> FuncRef {
        self.func_id(self.imports.ids[name])
    }

    pub(super) fn load(&mut self, ty: types::Type, offset: i32) -> Value {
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
        self.builder.ins().load(ty, flags, self.rt, offset)
    }

    /// Whether `v` is the value of a load that may move (which Cranelift may then fold
    /// into a use; one that stays before a batch's loop, or at a speculative row's start
    /// before a store, it cannot): the first factor of a product that must keep calcomp's
    /// 1·v. (Nor may an `fneg`, which Cranelift's rewrites may take away; the code makes
    /// none, see [`Translator::negate`].)
    pub(super) fn rewritable(&self, v: Value) -> bool {
        let dfg = &self.builder.func.dfg;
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
    pub(super) fn negate(&mut self, x: Value) -> Value {
        let mask = self.builder.ins().f64const(-0.0);
        self.builder.ins().bxor(x, mask)
    }

    /// Whether `v` is `−x` (see [`Translator::negate`]), and of which `x`.
    pub(super) fn negation(&self, v: Value) -> Option<Value> {
        let dfg = &self.builder.func.dfg;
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
    pub(super) fn number(&self, v: Value) -> Option<f64> {
        let dfg = &self.builder.func.dfg;
        let i = dfg.value_def(v).inst()?;
        match dfg.insts[i] {
            InstructionData::UnaryIeee64 {
                opcode: Opcode::F64const,
                imm,
            } => Some(f64::from_bits(imm.bits())).filter(|x| !x.is_nan()),
            _ => None,
        }
    }

    pub(super) fn store_errno(&mut self, code: i64) {
        if self.spec.is_some() {
            // A speculative row clears no flag (it notes that the flag is clear, if the row
            // ends), and one that would set it starts again.
            if code != 0 {
                self.bail();
            } else if let Some(clear) = self.errno_clear {
                let yes = self.builder.ins().iconst(types::I8, 1);
                self.builder.def_var(clear, yes);
            }
            return;
        }
        let v = self.builder.ins().iconst(types::I64, code);
        self.builder
            .ins()
            .store(MemFlagsData::trusted(), v, self.rt, RT_ERRNO);
    }

    pub(super) fn call1(&mut self, name: &str, args: &[Value]) -> Value {
        // In a speculative row a math function called again with the same arguments has the
        // first call's value (the same bits; the error it may raise was tested there).
        let key = (self.spec.is_some() && is_math(name)).then(|| {
            let mut k = format!("{name}(");
            for &a in args {
                match self.number(a) {
                    Some(x) => k.push_str(&format!("#{:x},", x.to_bits())),
                    None => k.push_str(&format!("{a},")),
                }
            }
            k
        });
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

    pub(super) fn call1_uncached(&mut self, name: &str, args: &[Value]) -> Value {
        let f = self.func(name);
        if !self.reuse_calls || !is_math(name) {
            let c = self.builder.ins().call(f, args);
            return self.builder.inst_results(c)[0];
        }
        // A math function gives the same value for the same arguments (bit for bit): the
        // last call here, in an earlier row or this one, is kept with its arguments. (The
        // error flag is the caller's: it tests the value, not what the call did.)
        let valid = self.builder.declare_var(types::I8);
        let keys: Vec<Variable> = args
            .iter()
            .map(|_| self.builder.declare_var(types::I64))
            .collect();
        let last = self.builder.declare_var(types::F64);
        let bits: Vec<Value> = args
            .iter()
            .map(|&a| {
                self.builder
                    .ins()
                    .bitcast(types::I64, MemFlagsData::new(), a)
            })
            .collect();
        let mut same = self.builder.use_var(valid);
        for (&k, &v) in keys.iter().zip(&bits) {
            let kept = self.builder.use_var(k);
            let eq = self.builder.ins().icmp(IntCC::Equal, kept, v);
            same = self.builder.ins().band(same, eq);
        }
        let (hit, miss, join) = (
            self.builder.create_block(),
            self.builder.create_block(),
            self.builder.create_block(),
        );
        let out = self.builder.append_block_param(join, types::F64);
        self.builder.ins().brif(same, hit, &[], miss, &[]);
        self.builder.seal_block(hit);
        self.builder.seal_block(miss);
        self.builder.switch_to_block(hit);
        let kept = self.builder.use_var(last);
        self.builder.ins().jump(join, &[BlockArg::Value(kept)]);
        self.builder.switch_to_block(miss);
        let c = self.builder.ins().call(f, args);
        let v = self.builder.inst_results(c)[0];
        let one = self.builder.ins().iconst(types::I8, 1);
        self.builder.def_var(valid, one);
        for (&k, &b) in keys.iter().zip(&bits) {
            self.builder.def_var(k, b);
        }
        self.builder.def_var(last, v);
        self.builder.ins().jump(join, &[BlockArg::Value(v)]);
        self.builder.seal_block(join);
        self.builder.switch_to_block(join);
        out
    }
}

/// Whether an import is one of the library's math entry points (its value depends on its
/// arguments alone), not a callback into the host.
fn is_math(name: &str) -> bool {
    crate::calc::library::entries()
        .iter()
        .any(|e| e.symbol == name)
}
