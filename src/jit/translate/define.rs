//! The native functions of variables, outputs and recursive functions, and the thunks that
//! hand a definition the translator leaves to the interpreter back to it; the [`Workshop`]
//! where [`build`] translates them all.

use super::*;

/// A native function that hands the whole definition to the interpreter.
pub(super) fn thunk(
    module: &mut JITModule,
    ctx: &mut cranelift_codegen::Context,
    fctx: &mut FunctionBuilderContext,
    imports: &Imports,
    kind: Kind,
    body: NodeId,
) {
    let mut b = FunctionBuilder::new(&mut ctx.func, fctx);
    let entry = b.create_block();
    b.append_block_params_for_function_params(entry);
    b.switch_to_block(entry);
    let params = b.block_params(entry).to_vec();
    let f = module.declare_func_in_func(imports.ids[kind.interpreter()], b.func);
    let p = module.target_config().pointer_type();
    let v = interpreted(&mut b, (f, p), kind, body, &params);
    b.ins().return_(&[v]);
    b.seal_all_blocks();
    b.finalize(module.target_config());
}

/// The interpreter computing all of `kind` (`body`) for a function whose parameters are
/// `params` (the runtime, the call depth, and a recursive function's own): a call of `f`,
/// the callback [`Kind::interpreter`] names (`p` is the pointer type).
pub(super) fn interpreted(
    b: &mut FunctionBuilder<'_>,
    (f, p): (FuncRef, types::Type),
    kind: Kind,
    body: NodeId,
    params: &[Value],
) -> Value {
    let (rt, depth, args) = (params[0], params[1], &params[2..]);
    let id = match kind {
        Kind::Var(d) => d.0,
        Kind::Output => body.0,
        Kind::Func(v) => v.0,
    };
    let idv = b.ins().iconst(types::I32, i64::from(id));
    if !matches!(kind, Kind::Func(_)) {
        let call = b.ins().call(f, &[rt, idv, depth]);
        return b.inst_results(call)[0];
    }
    // A recursive function's values go in a stack slot.
    let size = u32::try_from(8 * args.len().max(1)).expect("at most ALIST values");
    let slot = b.create_sized_stack_slot(cranelift_codegen::ir::StackSlotData::new(
        cranelift_codegen::ir::StackSlotKind::ExplicitSlot,
        size,
        3,
    ));
    for (k, &a) in args.iter().enumerate() {
        let at = i32::try_from(8 * k).expect("at most ALIST values");
        b.ins().stack_store(p, a, slot, at);
    }
    let addr = b.ins().stack_addr(p, slot, 0);
    let n = b.ins().iconst(
        types::I32,
        i64::try_from(args.len()).expect("at most ALIST values"),
    );
    let call = b.ins().call(f, &[rt, idv, depth, addr, n]);
    b.inst_results(call)[0]
}

pub(super) fn define(
    module: &mut JITModule,
    ctx: &mut cranelift_codegen::Context,
    fctx: &mut FunctionBuilderContext,
    unit: &Unit<'_>,
    kind: Kind,
    body: NodeId,
) -> Result<(), Unsupported> {
    let columns = unit.columns;
    let mut b = FunctionBuilder::new(&mut ctx.func, fctx);
    let entry = b.create_block();
    b.append_block_params_for_function_params(entry);
    let params = b.block_params(entry).to_vec();
    let (rt, depth) = (params[0], params[1]);
    let exit = b.create_block();
    let fast = b.create_block();
    let mut t = Translator::new(b, module, unit, (rt, depth, exit), false);
    // The entry checks, before anything else, whether a "depth level" warning could fall due
    // inside; then the interpreter does it all, so the warnings come out as they should. How
    // deep the body goes is known only once it is translated: the constant is patched then.
    t.builder.switch_to_block(entry);
    let due = t.load(types::I64, RT_DREPORT);
    let reach = t.builder.ins().iconst(types::I64, 0);
    let deepest = t.builder.ins().iadd(depth, reach);
    let due_here = t
        .builder
        .ins()
        .icmp(IntCC::SignedGreaterThanOrEqual, deepest, due);
    // So does the recursion limit (native recursion reaches any depth), which the
    // interpreter then reports; and for a recursive function, the end of the stack budget.
    let limit = i64::try_from(MAX_DEPTH).unwrap_or(i64::MAX);
    let too_deep = t
        .builder
        .ins()
        .icmp_imm_s(IntCC::SignedGreaterThan, deepest, limit);
    let mut slow_needed = t.builder.ins().bor(due_here, too_deep);
    if let Kind::Func(..) = kind {
        let p = t.module.target_config().pointer_type();
        let sp = t.builder.ins().get_stack_pointer(p);
        let floor = t.load(p, RT_STACK_LIMIT);
        let low = t.builder.ins().icmp(IntCC::UnsignedLessThan, sp, floor);
        slow_needed = t.builder.ins().bor(slow_needed, low);
    }
    let slow = t.builder.create_block();
    t.builder.ins().brif(slow_needed, slow, &[], fast, &[]);
    t.builder.switch_to_block(slow);
    let f = t.func(kind.interpreter());
    let p = t.module.target_config().pointer_type();
    let v = interpreted(&mut t.builder, (f, p), kind, body, &params);
    t.builder.ins().return_(&[v]);
    t.builder.switch_to_block(fast);
    if columns {
        let p = t.module.target_config().pointer_type();
        let cols = t.load(p, RT_COLS);
        let row = t.load(types::I64, RT_ROW);
        let byte = t.builder.ins().imul_imm_s(row, 8);
        t.colbase = Some((cols, byte));
    }
    let value = match kind {
        Kind::Var(d) => t.var_body(d, body)?,
        Kind::Output => t.expr(body)?,
        Kind::Func(v) => t.native_body(v, body, &params[2..])?,
    };
    t.builder.ins().return_(&[value]);
    if let Some(inst) = t.builder.func.dfg.value_def(reach).inst() {
        t.builder
            .func
            .replace(inst)
            .iconst(types::I64, t.max_offset);
    }
    t.builder.switch_to_block(exit);
    let zero = t.builder.ins().f64const(0.0);
    t.builder.ins().return_(&[zero]);
    t.builder.seal_all_blocks();
    let cfg = t.module.target_config();
    t.builder.finalize(cfg);
    Ok(())
}

/// Where [`build`] translates its functions: the module, the contexts a function is built in
/// (used again from one function to the next), and the hand-over to machine code.
pub(super) struct Workshop<'m, 'p> {
    module: &'m mut JITModule,
    ctx: cranelift_codegen::Context,
    fctx: FunctionBuilderContext,
    post: &'p mut dyn FnMut(Pending),
}

/// The batch's function, as [`Workshop::batch`] made it.
pub(super) struct BatchMade {
    pub(super) id: FuncId,
    /// How deep in calls its code goes.
    pub(super) call_depth: i64,
    /// Whether its rows are computed speculatively.
    pub(super) speculative: bool,
    /// The outputs it leaves to the interpreter, and why.
    pub(super) fallbacks: Vec<String>,
}

impl<'m, 'p> Workshop<'m, 'p> {
    pub(super) fn new(module: &'m mut JITModule, post: &'p mut dyn FnMut(Pending)) -> Self {
        let ctx = module.make_context();
        Workshop {
            module,
            ctx,
            fctx: FunctionBuilderContext::new(),
            post,
        }
    }

    /// Hands the function in the context over for machine code as `id`, with a fresh
    /// context for the next.
    fn post(&mut self, id: FuncId) {
        let ctx = std::mem::replace(&mut self.ctx, self.module.make_context());
        (self.post)(Pending { id, ctx });
    }

    /// Clears the contexts after a translation that failed, for another try.
    fn restart(&mut self) {
        self.module.clear_context(&mut self.ctx);
        self.fctx = FunctionBuilderContext::new();
    }

    /// Declares and translates the batch's function ([`fused_batch`]), speculative if
    /// `speculative` says so: translated again with each output that cannot be compiled left
    /// to the interpreter, and without speculation if a row cannot be speculative.
    pub(super) fn batch(
        &mut self,
        unit: &Unit<'_>,
        mut speculative: bool,
    ) -> Result<BatchMade, JitError> {
        let p = self.module.target_config().pointer_type();
        let bsig = sig(self.module, &[p, types::I64], Some(types::I64));
        let id = declared(self.module, "batch", &bsig)?;
        let outputs: Vec<(i32, NodeId)> = unit
            .calc
            .module
            .outputs
            .iter()
            .map(|o| (o.chan, o.body))
            .collect();
        let mut interp = std::collections::HashSet::new();
        let mut fallbacks = Vec::new();
        let call_depth = loop {
            self.ctx.func.signature = bsig.clone();
            let (module, ctx, fctx) = (&mut *self.module, &mut self.ctx, &mut self.fctx);
            match fused_batch(module, ctx, fctx, unit, &outputs, &interp, speculative) {
                Ok(deepest) => break deepest,
                Err(Failed::Output(k, Unsupported(why))) => {
                    // That output goes to the interpreter; the others are compiled again.
                    fallbacks.push(format!("${}: {why}", outputs[k].0));
                    interp.insert(k);
                }
                // Compiled again, with the error protocol in every row.
                Err(Failed::Speculation) => speculative = false,
            }
            self.restart();
        };
        self.post(id);
        Ok(BatchMade {
            id,
            call_depth,
            speculative,
            fallbacks,
        })
    }

    /// Translates `kind` (its body `body`) into the function `id` of signature `s` ([`define()`]),
    /// or where the translator leaves it to the interpreter, into a [`thunk`] (and returns
    /// why), and hands it over for machine code.
    fn translate(
        &mut self,
        unit: &Unit<'_>,
        (kind, body): (Kind, NodeId),
        s: &Signature,
        id: FuncId,
    ) -> Option<String> {
        self.ctx.func.signature = s.clone();
        let (module, ctx, fctx) = (&mut *self.module, &mut self.ctx, &mut self.fctx);
        let failed = define(module, ctx, fctx, unit, kind, body).err();
        if failed.is_some() {
            self.restart();
            self.ctx.func.signature = s.clone();
            let (module, ctx, fctx) = (&mut *self.module, &mut self.ctx, &mut self.fctx);
            thunk(module, ctx, fctx, unit.imports, kind, body);
        }
        self.post(id);
        failed.map(|Unsupported(why)| why)
    }

    /// Translates the functions of the variables, of the recursive functions and of the
    /// outputs that `plan` lists, in this order: the definitions left to the interpreter,
    /// and why.
    pub(super) fn definitions(&mut self, unit: &Unit<'_>, plan: &Plan) -> Vec<String> {
        let m = &unit.calc.module;
        let mut fallbacks = Vec::new();
        for &d in &plan.functions {
            let def = m.def(d);
            let id = unit.imports.vars[&d];
            if let Some(why) = self.translate(unit, (Kind::Var(d), def.body), &plan.native, id) {
                fallbacks.push(format!("{}: {why}", def.name));
            }
        }
        for &v in &plan.recursive {
            let Some(&(id, n)) = unit.imports.funcs.get(&v) else {
                continue;
            };
            let Some(d) = m.top(v) else { continue };
            let fsig = func_sig(self.module, n);
            if let Some(why) = self.translate(unit, (Kind::Func(v), m.def(d).body), &fsig, id) {
                fallbacks.push(format!("{}(): {why}", m.slot(v).name));
            }
        }
        for &(chan, body, id) in &plan.outs {
            if let Some(why) = self.translate(unit, (Kind::Output, body), &plan.native, id) {
                fallbacks.push(format!("${chan}: {why}"));
            }
        }
        fallbacks
    }
}
