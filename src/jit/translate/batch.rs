//! A batch's native function: the loop over its rows with every output inline, a row
//! computed speculatively where the code allows it and again in the interpreter where not.

use super::*;

#[derive(Clone, Copy)]
pub(super) enum Kind {
    Var(DefId),
    Output,
    /// A recursive function.
    Func(VarId),
}

impl Kind {
    /// The callback by which the interpreter computes it all.
    pub(super) fn interpreter(self) -> &'static str {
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
pub(super) fn fused_batch(
    module: &mut JITModule,
    ctx: &mut cranelift_codegen::Context,
    fctx: &mut FunctionBuilderContext,
    unit: &Unit<'_>,
    outputs: &[(i32, NodeId)],
    interp: &std::collections::HashSet<usize>,
    speculate: bool,
) -> Result<i64, Failed> {
    let mut b = FunctionBuilder::new(&mut ctx.func, fctx);
    let entry = b.create_block();
    b.append_block_params_for_function_params(entry);
    let (rt, n) = (b.block_params(entry)[0], b.block_params(entry)[1]);
    let fail = b.create_block();
    b.switch_to_block(entry);
    let depth = b.ins().iconst(types::I64, 0);
    let mut t = Translator::new(b, module, unit, (rt, depth, fail), true);
    let due = t.load(types::I64, RT_DREPORT);
    let reach = t.builder.ins().iconst(types::I64, 0);
    let slow_needed = t
        .builder
        .ins()
        .icmp(IntCC::SignedGreaterThanOrEqual, reach, due);
    let (slow, fast) = (t.builder.create_block(), t.builder.create_block());
    t.builder.ins().brif(slow_needed, slow, &[], fast, &[]);
    for (block, all_interp) in [(fast, false), (slow, true)] {
        t.builder.switch_to_block(block);
        let rows = Rows {
            unit,
            outputs,
            n,
            depth,
            speculative: speculate && !all_interp && interp.is_empty(),
        };
        rows.translate(&mut t, |k| all_interp || interp.contains(&k))?;
    }
    if let Some(inst) = t.builder.func.dfg.value_def(reach).inst() {
        t.builder
            .func
            .replace(inst)
            .iconst(types::I64, t.max_offset);
    }
    let deepest = t.max_offset;
    t.builder.switch_to_block(fail);
    let r = t
        .builder
        .ins()
        .load(types::I64, MemFlagsData::trusted(), rt, RT_ROW);
    t.builder.ins().return_(&[r]);
    t.builder.seal_all_blocks();
    let cfg = t.module.target_config();
    t.builder.finalize(cfg);
    Ok(deepest)
}

/// One of a batch's two loops over its rows (the other has every output in the interpreter,
/// for the "depth level" warnings).
struct Rows<'u, 'o> {
    unit: &'u Unit<'u>,
    outputs: &'o [(i32, NodeId)],
    /// The number of rows, and the call depth of the batch's code.
    n: Value,
    depth: Value,
    /// Whether its rows are computed speculatively.
    speculative: bool,
}

impl Rows<'_, '_> {
    /// The loop, from the block it starts in to its return: what does not change during a
    /// call loaded before it, then each row, speculative or with calcomp's error protocol
    /// (the outputs `interpreted` says in the interpreter).
    fn translate(
        &self,
        t: &mut Translator<'_, '_>,
        interpreted: impl Fn(usize) -> bool,
    ) -> Result<(), Failed> {
        let (cols, out_cols) = self.invariants(t);
        let spec = self.speculative;
        // A speculative row keeps the tick in a register: the interpreter sees it only if
        // the row is computed again.
        let tick0 = spec.then(|| {
            t.builder
                .ins()
                .load(types::I64, MemFlagsData::trusted(), t.rt, RT_TICK)
        });
        t.errno_clear = spec.then(|| {
            let clear = t.builder.declare_var(types::I8);
            let no = t.builder.ins().iconst(types::I8, 0);
            t.builder.def_var(clear, no);
            clear
        });
        let head = t.builder.create_block();
        let row = t.builder.append_block_param(head, types::I64);
        let (body, done) = (t.builder.create_block(), t.builder.create_block());
        let zero = t.builder.ins().iconst(types::I64, 0);
        t.builder.ins().jump(head, &[BlockArg::Value(zero)]);
        t.builder.switch_to_block(head);
        if spec {
            // The exit first: Cranelift's loop-invariant code motion only sees a loop body
            // whose block comes after the exit in the dominator tree's walk. (Rows with the
            // error protocol gain nothing measurable from it, and the longer live ranges make
            // a 20-definition model compile a twentieth slower.)
            let end = t
                .builder
                .ins()
                .icmp(IntCC::SignedGreaterThanOrEqual, row, self.n);
            t.builder.ins().brif(end, done, &[], body, &[]);
        } else {
            let more = t.builder.ins().icmp(IntCC::SignedLessThan, row, self.n);
            t.builder.ins().brif(more, body, &[], done, &[]);
        }
        t.builder.seal_block(body);
        t.builder.switch_to_block(body);
        let byte = t.builder.ins().imul_imm_s(row, 8);
        self.start_row(t, cols, byte);
        let writes = Row {
            outputs: self.outputs,
            out_cols: &out_cols,
            row,
            byte,
            depth: self.depth,
            errno_column: self.unit.errno_column,
        };
        if let Some(tick0) = tick0 {
            writes.speculative(t, self.unit, cols, tick0)?;
            let step = t.builder.ins().iadd_imm_s(row, 1);
            t.builder.ins().jump(head, &[BlockArg::Value(step)]);
            t.builder.switch_to_block(done);
            self.end_speculative(t, tick0);
        } else {
            writes.exact(t, None, interpreted)?;
            let step = t.builder.ins().iadd_imm_s(row, 1);
            t.builder.ins().jump(head, &[BlockArg::Value(step)]);
            t.builder.switch_to_block(done);
        }
        t.builder.ins().return_(&[self.n]);
        Ok(())
    }

    /// What does not change during a call, loaded before the loop: the column table, the
    /// uniforms the code reads (into [`Translator::uniform_values`]), the output columns
    /// (loads that may not move: Cranelift would sink a movable one back to its uses in the
    /// loop). Returns the column table and the output columns.
    fn invariants(&self, t: &mut Translator<'_, '_>) -> (Value, Vec<Value>) {
        let unit = self.unit;
        let p = t.module.target_config().pointer_type();
        let stay = MemFlagsData::trusted().with_readonly();
        let cols = t.builder.ins().load(p, stay, t.rt, RT_COLS);
        t.uniform_values = unit
            .uniforms
            .iter()
            .flat_map(|u| u.clone())
            .filter(|&c| {
                (1..=MAX_COLUMN).contains(&c)
                    && usize::try_from(c - 1).is_ok_and(|i| unit.reads.get(i) == Some(&true))
            })
            .map(|c| {
                let col = t.builder.ins().load(p, stay, cols, (c - 1) * 8);
                (c, t.builder.ins().load(types::F64, stay, col, 0))
            })
            .collect();
        let outp = t.builder.ins().load(p, stay, t.rt, RT_OUTS);
        let out_cols: Vec<Value> = (0..self.outputs.len() + usize::from(unit.errno_column))
            .map(|k| {
                let at = i32::try_from(k * 8).unwrap_or(i32::MAX);
                t.builder.ins().load(p, stay, outp, at)
            })
            .collect();
        (cols, out_cols)
    }

    /// The start of a row's code (`byte` its offset in a column): the row's place in the
    /// columns, and what the row's code knows emptied (the loop body is one path); in a
    /// speculative row, the memo of the variables its code alone computes is the row's.
    fn start_row(&self, t: &mut Translator<'_, '_>, cols: Value, byte: Value) {
        t.colbase = Some((cols, byte));
        t.known = vec![HashMap::new()];
        t.known_calls = vec![HashMap::new()];
        t.row_memo.clear();
        t.row_memo_used.clear();
        if self.speculative {
            // A speculative row calls nothing back, the interpreter least: its code alone
            // computes these.
            for &d in &self.unit.imports.row_memo {
                let memo = t.cleared_slot();
                t.row_memo.insert(d, memo);
            }
        }
    }

    /// After a speculative loop (`tick0` the tick before it): the tick past its rows, and
    /// the error flag cleared if the rows left it clear.
    fn end_speculative(&self, t: &mut Translator<'_, '_>, tick0: Value) {
        let tick = t.builder.ins().iadd(tick0, self.n);
        t.builder
            .ins()
            .store(MemFlagsData::trusted(), tick, t.rt, RT_TICK);
        if let Some(clear) = t.errno_clear.take() {
            let clear = t.builder.use_var(clear);
            let (zero, end) = (t.builder.create_block(), t.builder.create_block());
            t.builder.ins().brif(clear, zero, &[], end, &[]);
            t.builder.switch_to_block(zero);
            t.store_errno(0);
            t.builder.ins().jump(end, &[]);
            t.builder.switch_to_block(end);
        }
    }
}

/// Why [`fused_batch`] failed.
pub(super) enum Failed {
    /// An output cannot be compiled (its index, and why).
    Output(usize, Unsupported),
    /// A row cannot be computed speculatively.
    Speculation,
}

/// What the code of a batch row writes.
pub(super) struct Row<'o> {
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
    fn store(&self, t: &mut Translator<'_, '_>, k: usize, v: Value) {
        let at = t.builder.ins().iadd(self.out_cols[k], self.byte);
        t.builder.ins().store(MemFlagsData::trusted(), v, at, 0);
    }

    /// The row without the error protocol (`tick0` the tick before the loop, `cols` the
    /// column table); if the sum of what it would test is not finite (or it reached an
    /// error), again in the interpreter. Ends in the block after the row.
    fn speculative(
        &self,
        t: &mut Translator<'_, '_>,
        unit: &Unit<'_>,
        cols: Value,
        tick0: Value,
    ) -> Result<(), Failed> {
        let sum = t.builder.declare_var(types::F64);
        let zero = t.builder.ins().f64const(0.0);
        t.builder.def_var(sum, zero);
        let again = t.builder.create_block();
        // The row's columns, each read once, at its start, and a store after them: no read
        // can then be folded into the instruction that uses it (which could swap a product's
        // operands, see `Translator::rewritable`), so that a product starts from its first
        // factor.
        self.start_columns(t, unit, cols);
        t.builder
            .ins()
            .store(MemFlagsData::trusted(), self.row, t.rt, RT_ROW);
        t.spec = Some((sum, again));
        if self.errno_column {
            t.store_errno(0);
        }
        for (k, &(_, out)) in self.outputs.iter().enumerate() {
            t.start_budget();
            let v = t.expr(out).map_err(|_| Failed::Speculation)?;
            self.store(t, k, v);
            if self.errno_column && k == 0 {
                // A row that raised no flag leaves it clear.
                let clear = t.builder.ins().f64const(0.0);
                self.store(t, self.outputs.len(), clear);
            }
        }
        t.add_pending();
        t.tested.clear();
        t.tested_order.clear();
        t.spec = None;
        t.row_values.clear();
        let s = t.builder.use_var(sum);
        let s = t.builder.ins().fsub(s, s);
        let not_finite = t.builder.ins().fcmp(FloatCC::Unordered, s, s);
        let next = t.builder.create_block();
        t.builder.ins().brif(not_finite, again, &[], next, &[]);
        t.builder.switch_to_block(again);
        let count = t.load(types::I64, RT_AGAIN);
        let count = t.builder.ins().iadd_imm_s(count, 1);
        t.builder
            .ins()
            .store(MemFlagsData::trusted(), count, t.rt, RT_AGAIN);
        if let Some(clear) = t.errno_clear {
            let no = t.builder.ins().iconst(types::I8, 0);
            t.builder.def_var(clear, no);
        }
        let tick = t.builder.ins().iadd(tick0, self.row);
        let tick = t.builder.ins().iadd_imm_s(tick, 1);
        self.exact(t, Some(tick), |_| true)?;
        t.builder.ins().jump(next, &[]);
        t.builder.switch_to_block(next);
        Ok(())
    }

    /// The columns a speculative row reads, loaded at its start into
    /// [`Translator::row_values`] (when there are no more than [`ROW_START_COLUMNS`]).
    fn start_columns(&self, t: &mut Translator<'_, '_>, unit: &Unit<'_>, cols: Value) {
        let read: Vec<i32> = (1..=MAX_COLUMN)
            .zip(unit.reads)
            .filter(|&(c, &r)| r && !unit.uniforms.iter().any(|u| u.contains(&c)))
            .map(|(c, _)| c)
            .collect();
        if read.len() <= ROW_START_COLUMNS {
            let p = t.module.target_config().pointer_type();
            let stay = MemFlagsData::trusted().with_readonly();
            for c in read {
                let col = t.builder.ins().load(p, fixed(), cols, (c - 1) * 8);
                let at = t.builder.ins().iadd(col, self.byte);
                let v = t.builder.ins().load(types::F64, stay, at, 0);
                t.row_values.insert(c, v);
            }
        }
    }

    /// The row with calcomp's error protocol, the outputs `interpreted` says in the
    /// interpreter: the row and its tick (the next, or `tick`) noted, the outputs, after the
    /// first the error flag (with `errno_column`), and the flags counted in quiet mode
    /// reported with their row.
    fn exact(
        &self,
        t: &mut Translator<'_, '_>,
        tick: Option<Value>,
        interpreted: impl Fn(usize) -> bool,
    ) -> Result<(), Failed> {
        let flags = MemFlagsData::trusted();
        t.builder.ins().store(flags, self.row, t.rt, RT_ROW);
        let tick = tick.unwrap_or_else(|| {
            let tick = t.builder.ins().load(types::I64, flags, t.rt, RT_TICK);
            t.builder.ins().iadd_imm_s(tick, 1)
        });
        t.builder.ins().store(flags, tick, t.rt, RT_TICK);
        if self.errno_column {
            t.store_errno(0);
        }
        for (k, &(_, out)) in self.outputs.iter().enumerate() {
            let kv = t
                .builder
                .ins()
                .iconst(types::I64, i64::try_from(k).unwrap_or(0));
            t.builder
                .ins()
                .store(MemFlagsData::trusted(), kv, t.rt, RT_OUTPUT);
            let v = if interpreted(k) {
                let node = t.builder.ins().iconst(types::I32, i64::from(out.0));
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
                let e = t.builder.ins().fcvt_from_sint(types::F64, e);
                self.store(t, self.outputs.len(), e);
            }
        }
        let raised = t.load(types::I64, RT_RAISED);
        let (report, next) = (t.builder.create_block(), t.builder.create_block());
        t.builder.ins().brif(raised, report, &[], next, &[]);
        t.builder.seal_block(report);
        t.builder.switch_to_block(report);
        let f = t.func("radcal_raised");
        t.builder.ins().call(f, &[t.rt]);
        t.builder.ins().jump(next, &[]);
        t.builder.seal_block(next);
        t.builder.switch_to_block(next);
        Ok(())
    }
}
