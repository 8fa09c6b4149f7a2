//! The interpreter: evaluates resolved IR with calcomp's exact semantics (caldefn.c `dvalue`,
//! calexpr.c `e*`, calfunc.c `efunc`/`argument`/`eargf`/`libfunc`).
//!
//! Variables are computed on first use in a tick and cached (the cache slot is marked before
//! the body runs, so a cycle reads the stale value); arguments are lazy and kept once computed
//! (the first ten); library calls and `^` clear the error flag first and check it after.

use crate::calc::env::Env;
use crate::calc::library::{self, Core, Imp};
use crate::calc::{ALIST, Act, ActName, Calc, Errno, ErrorMode, FROZEN, Fatal, MAX_DEPTH, Place};
use crate::ir::{Callee, DefId, Node, NodeId, VarId};
use crate::syntax::ast::DefKind;

/// `s += x` as calcomp's loop computes it: when both are NaN, x86 keeps the accumulator's
/// (the compiler is free to swap the operands of `+`, so say which NaN wins).
#[inline]
pub(crate) fn add(s: f64, x: f64) -> f64 {
    if s.is_nan() { s + 0.0 } else { s + x }
}

/// `p *= x`, keeping the accumulator's NaN as [`add`] does.
#[inline]
pub(crate) fn mul(p: f64, x: f64) -> f64 {
    if p.is_nan() { p + 0.0 } else { p * x }
}

pub(crate) fn stack_pointer() -> usize {
    let marker = 0u8;
    std::hint::black_box(&raw const marker) as usize
}

impl Calc {
    /// Evaluates `id` from outside any call. After a fatal error the evaluation state is reset,
    /// so the calculator can be used again.
    pub fn eval_top(&mut self, id: NodeId, env: &mut dyn Env) -> Result<f64, Fatal> {
        self.entry(|calc| calc.eval(id, env))
    }

    /// Runs an evaluation that comes from outside: the outermost one marks where the stack
    /// starts (for the recursion limit), and a fatal error leaves no half-finished call behind.
    fn entry(&mut self, f: impl FnOnce(&mut Calc) -> Result<f64, Fatal>) -> Result<f64, Fatal> {
        let outermost = self.stack_base == 0;
        if outermost {
            self.stack_base = stack_pointer();
        }
        let r = f(self);
        if outermost {
            self.stack_base = 0;
        }
        if r.is_err() {
            self.reset_activations();
        }
        r
    }

    fn reset_activations(&mut self) {
        self.acts.clear();
        self.cur = None;
        self.depth = 0;
        self.stack_base = 0;
    }

    /// The value of the variable `name` (caldefn.c `varvalue`).
    pub fn var_value(&mut self, name: &str, env: &mut dyn Env) -> Result<f64, Fatal> {
        let def = self.lookup(name).and_then(|v| self.module.top(v));
        match def {
            Some(d) if !self.module.def(d).is_func() => self.entry(|calc| calc.def_value(d, env)),
            _ => Err(Fatal::runtime(format!("{name}: undefined variable"))),
        }
    }

    /// Calls the function `fname` with values (calfunc.c `funvalue`), as a host does.
    pub fn funvalue(&mut self, fname: &str, args: &[f64], env: &mut dyn Env) -> Result<f64, Fatal> {
        if args.len() > ALIST {
            return Err(Fatal::runtime(format!(
                "{fname}(): more than {ALIST} arguments from the host"
            )));
        }
        let slot = self.lookup(fname);
        let lib = slot.map_or_else(|| self.lib_lookup(fname), |v| self.module.slot(v).lib);
        let name = match (slot, lib) {
            (Some(v), _) => ActName::Slot(v),
            (None, Some(l)) => ActName::Lib(l),
            (None, None) => return Err(Fatal::runtime(format!("{fname}(): undefined function"))),
        };
        let mut vals = [0.0; ALIST];
        vals[..args.len()].copy_from_slice(args);
        let an = (1u64 << args.len()) - 1;
        self.entry(|calc| {
            let act = Act {
                name,
                prev: calc.cur,
                vals,
                an,
                fun: None,
            };
            calc.push_act(act)?;
            let body = slot
                .and_then(|v| calc.func_def(v))
                .map(|d| calc.module.def(d).body);
            let r = match body {
                Some(b) => calc.eval(b, env),
                None => calc.libfunc(name, lib, env),
            };
            calc.pop_act();
            r
        })
    }

    pub(crate) fn eval(&mut self, id: NodeId, env: &mut dyn Env) -> Result<f64, Fatal> {
        match self.module.node(id) {
            Node::Num(x) => Ok(x),
            Node::Chan(n) => env.channel(n),
            Node::Var(v) => self.slot_value(v, env),
            Node::Arg(k) => self.argument(i64::from(k), env),
            Node::Call { func, .. } => self.call(id, func, env),
            Node::Neg(a) => Ok(-self.eval(a, env)?),
            Node::Sum(l) => {
                let mut s = 0.0;
                for i in l.start..l.start + l.len {
                    s = add(s, self.eval(self.module.lists[i as usize], env)?);
                }
                Ok(s)
            }
            Node::Prod(l) => {
                let mut p = 1.0;
                for i in l.start..l.start + l.len {
                    p = mul(p, self.eval(self.module.lists[i as usize], env)?);
                }
                Ok(p)
            }
            Node::Sub(a, b) => {
                let x = self.eval(a, env)?;
                Ok(x - self.eval(b, env)?)
            }
            Node::Div(a, b) => {
                let den = self.eval(b, env)?;
                // The -ffast-math builds take a NaN denominator for zero, and return the
                // denominator itself (so -0 or NaN) where the source returns 0 (verified).
                let ieee = self.mode == ErrorMode::Ieee;
                if den == 0.0 || (ieee && den.is_nan()) {
                    self.raise(|_| "Division by zero".to_owned());
                    self.errno = Errno::Range;
                    return Ok(if ieee { den } else { 0.0 });
                }
                Ok(self.eval(a, env)? / den)
            }
            Node::Pow(a, b) => self.pow(a, b, env),
        }
    }

    fn pow(&mut self, a: NodeId, b: NodeId, env: &mut dyn Env) -> Result<f64, Fatal> {
        self.errno = Errno::None;
        // gcc evaluates pow()'s arguments right to left: the exponent first (verified).
        let y = self.eval(b, env)?;
        let x = self.eval(a, env)?;
        let d = library::pow(x, y, self.mode == ErrorMode::Ieee);
        self.check_result(d);
        if self.errno != Errno::None {
            self.raise(|_| "Illegal power".to_owned());
            return Ok(0.0);
        }
        Ok(d)
    }

    /// Source semantics: a NaN result is a domain error, an infinite one a range error.
    fn check_result(&mut self, d: f64) {
        if self.mode == ErrorMode::Source && self.errno == Errno::None {
            if d.is_nan() {
                self.errno = Errno::Domain;
            } else if d.is_infinite() {
                self.errno = Errno::Range;
            }
        }
    }

    /// An error flag raised: counted ([`Calc::flags`]), and warned about as `msg` words it
    /// (worded only where warnings go).
    fn raise(&mut self, msg: impl FnOnce(&Self) -> String) {
        self.flags += 1;
        if self.warns() {
            let m = msg(self);
            self.warn(&m);
        }
    }

    /// Whether the stack and the depth allow one more level; the error names `name` and
    /// points at `place` (the definition that recursed), where there is one.
    fn check_stack(
        &self,
        name: impl FnOnce() -> String,
        place: impl FnOnce() -> Option<Place>,
    ) -> Result<(), Fatal> {
        let used = self.stack_base.saturating_sub(stack_pointer());
        if self.depth > MAX_DEPTH || (self.stack_base != 0 && used > self.stack_budget) {
            return Err(Fatal::runtime(format!(
                "{}: recursion too deep ({} levels of calls)",
                name(),
                self.depth
            ))
            .placed(place()));
        }
        Ok(())
    }

    fn slot_value(&mut self, v: VarId, env: &mut dyn Env) -> Result<f64, Fatal> {
        match self.module.top(v) {
            Some(d) if !self.module.def(d).is_func() => self.def_value(d, env),
            _ => Err(
                Fatal::runtime(format!("{}: undefined variable", self.module.slot(v).name))
                    .placed(self.place_of(v, true)),
            ),
        }
    }

    /// The value of a variable definition (caldefn.c `dvalue`).
    fn def_value(&mut self, d: DefId, env: &mut dyn Env) -> Result<f64, Fatal> {
        let def = &self.module.defs[d.0 as usize];
        let (body, kind) = (def.body, def.kind);
        if let Node::Num(x) = self.module.node(body) {
            return Ok(x);
        }
        if self.features.rconst && kind == DefKind::Const && self.warns() {
            let msg = format!(
                "{}: assigned non-constant value",
                self.module.defs[d.0 as usize].name
            );
            self.warn(&msg);
        }
        let m = self.memo[d.0 as usize];
        if m.tick < FROZEN && (m.tick == 0 || m.tick != self.tick) {
            self.check_stack(
                || self.module.defs[d.0 as usize].name.clone(),
                || {
                    let o = self.module.defs[d.0 as usize].origin;
                    self.place_at(o.source, o.span.start as usize)
                },
            )?;
            self.memo[d.0 as usize].tick = if kind == DefKind::Const {
                FROZEN
            } else {
                self.tick
            };
            let v = self.eval(body, env)?;
            self.memo[d.0 as usize].value = v;
            Ok(v)
        } else {
            Ok(m.value)
        }
    }

    /// The function definition in force for a slot, if it is a function.
    fn func_def(&self, v: VarId) -> Option<DefId> {
        self.module.top(v).filter(|&d| self.module.def(d).is_func())
    }

    fn push_act(&mut self, act: Act) -> Result<(), Fatal> {
        self.acts.push(act);
        self.cur = Some(u32::try_from(self.acts.len() - 1).expect("fewer than 2^32 calls"));
        self.depth += 1;
        if self.depth >= self.next_dreport {
            let msg = format!(
                "{}(): depth level at {}",
                self.act_name(act.name),
                self.depth
            );
            self.warn(&msg);
            self.next_dreport *= 10;
        }
        self.check_stack(
            || format!("{}()", self.act_name(act.name)),
            || match act.name {
                ActName::Slot(v) => self.place_of(v, false),
                ActName::Lib(_) => None,
            },
        )
    }

    fn pop_act(&mut self) {
        if let Some(a) = self.acts.pop() {
            self.cur = a.prev;
            self.depth -= 1;
        }
    }

    pub(crate) fn act_name(&self, n: ActName) -> &str {
        match n {
            ActName::Slot(v) => &self.module.slot(v).name,
            ActName::Lib(l) => &self.library[l].name,
        }
    }

    /// A call node (calfunc.c `efunc`).
    fn call(&mut self, node: NodeId, func: Callee, env: &mut dyn Env) -> Result<f64, Fatal> {
        let v = match func {
            Callee::Var(v) => v,
            Callee::Arg(k) => self.eargf(k)?,
        };
        let act = Act {
            name: ActName::Slot(v),
            prev: self.cur,
            vals: [0.0; ALIST],
            an: 0,
            fun: Some(node),
        };
        self.push_act(act)?;
        let r = match self.func_def(v) {
            Some(d) => self.eval(self.module.def(d).body, env),
            None => self.libfunc(ActName::Slot(v), self.module.slot(v).lib, env),
        };
        self.pop_act();
        r
    }

    fn libfunc(
        &mut self,
        name: ActName,
        lib: Option<usize>,
        env: &mut dyn Env,
    ) -> Result<f64, Fatal> {
        let Some(l) = lib else {
            return Err(Fatal::runtime(format!(
                "{}(): undefined function",
                self.act_name(name)
            )));
        };
        self.errno = Errno::None;
        let d = match self.library[l].imp {
            Imp::Core(c) => call_core(c, self, env)?,
            Imp::Host(f) => f(self, env)?,
        };
        self.check_result(d);
        let what = match self.errno {
            Errno::None => return Ok(d),
            Errno::Domain => "domain error",
            Errno::Range => "range error",
        };
        self.raise(|c| format!("{}(): {what}", c.act_name(name)));
        Ok(0.0)
    }

    /// Number of arguments of the active call (calfunc.c `nargum`).
    pub fn nargum(&self) -> i64 {
        let Some(ci) = self.cur else { return 0 };
        let a = &self.acts[ci as usize];
        match a.fun {
            None => i64::from(a.an.trailing_ones()),
            Some(f) => match self.module.node(f) {
                Node::Call { args, .. } => i64::from(args.len),
                _ => 0,
            },
        }
    }

    /// Argument `n` (1-based) of the active call, computed in the caller's context at first use
    /// (calfunc.c `argument`).
    pub fn argument(&mut self, n: i64, env: &mut dyn Env) -> Result<f64, Fatal> {
        let Some(ci) = self.cur.map(|c| c as usize) else {
            return Err(Fatal::runtime("Bad call to argument!"));
        };
        if n < 1 {
            return Err(Fatal::runtime("Bad call to argument!"));
        }
        let k = usize::try_from(n - 1).unwrap_or(usize::MAX);
        let a = &self.acts[ci];
        if k < 64 && (a.an >> k) & 1 == 1 {
            return Ok(a.vals[k]);
        }
        let (prev, fun, name) = (a.prev, a.fun, a.name);
        let ep = fun.and_then(|f| match self.module.node(f) {
            Node::Call { args, .. } => self.module.item(args, k),
            _ => None,
        });
        let Some(ep) = ep else {
            return Err(Fatal::runtime(format!(
                "{}(): too few arguments",
                self.act_name(name)
            )));
        };
        self.cur = prev;
        self.depth -= 1;
        let r = self.eval(ep, env);
        self.cur = Some(u32::try_from(ci).expect("call index fits"));
        self.depth += 1;
        let v = r?;
        if k < ALIST {
            self.acts[ci].vals[k] = v;
            self.acts[ci].an |= 1 << k;
        }
        Ok(v)
    }

    /// The function passed as parameter `n` of the active call, following parameters passed
    /// on from enclosing calls (calfunc.c `eargf`).
    fn eargf(&self, n: u32) -> Result<VarId, Fatal> {
        let mut act = self.cur;
        let mut n = n as usize;
        while let Some(ai) = act {
            if n == 0 {
                break;
            }
            let a = &self.acts[ai as usize];
            let bad = || {
                Fatal::runtime(format!(
                    "{}(): argument not a function",
                    self.act_name(a.name)
                ))
            };
            let Some(fun) = a.fun else { return Err(bad()) };
            let ep = match self.module.node(fun) {
                Node::Call { args, .. } => self.module.item(args, n - 1),
                _ => None,
            };
            let Some(ep) = ep else {
                return Err(Fatal::runtime(format!(
                    "{}(): too few arguments",
                    self.act_name(a.name)
                )));
            };
            match self.module.node(ep) {
                Node::Var(v) => return Ok(v),
                Node::Arg(k) => n = k as usize,
                _ => return Err(bad()),
            }
            act = a.prev;
        }
        Err(Fatal::runtime("Bad call to eargf!"))
    }
}

/// Evaluation on behalf of a caller that keeps its own call depth (compiled code hands the
/// interpreter what it cannot do itself).
impl Calc {
    /// A variable's value at call depth `depth`.
    pub(crate) fn def_value_at(
        &mut self,
        d: DefId,
        depth: i64,
        env: &mut dyn Env,
    ) -> Result<f64, Fatal> {
        self.enter_at(depth, |calc| calc.def_value(d, env))
    }

    /// A node with no parameters in it, evaluated at call depth `depth`.
    pub(crate) fn eval_at(
        &mut self,
        id: NodeId,
        depth: i64,
        env: &mut dyn Env,
    ) -> Result<f64, Fatal> {
        self.enter_at(depth, |calc| calc.eval(id, env))
    }

    /// A call of the user function in slot `v` at call depth `depth`, with its parameters'
    /// values (computed by the caller).
    pub(crate) fn call_at(
        &mut self,
        v: VarId,
        depth: i64,
        args: &[f64],
        env: &mut dyn Env,
    ) -> Result<f64, Fatal> {
        let mut vals = [0.0; ALIST];
        vals[..args.len()].copy_from_slice(args);
        let an = (1u64 << args.len()) - 1;
        self.enter_at(depth, |calc| {
            calc.push_act(Act {
                name: ActName::Slot(v),
                prev: None,
                vals,
                an,
                fun: None,
            })?;
            let r = match calc.func_def(v) {
                Some(d) => calc.eval(calc.module.def(d).body, env),
                None => Err(Fatal::runtime(format!(
                    "{}(): undefined function",
                    calc.module.slot(v).name
                ))
                .placed(calc.place_of(v, true))),
            };
            calc.pop_act();
            r
        })
    }

    fn enter_at(
        &mut self,
        depth: i64,
        f: impl FnOnce(&mut Calc) -> Result<f64, Fatal>,
    ) -> Result<f64, Fatal> {
        let (saved_cur, saved_depth) = (self.cur, self.depth);
        let outermost = self.stack_base == 0;
        if outermost {
            self.stack_base = stack_pointer();
        }
        self.cur = None;
        self.depth = u64::try_from(depth).unwrap_or(0);
        let r = f(self);
        self.cur = saved_cur;
        self.depth = saved_depth;
        if outermost {
            self.stack_base = 0;
        }
        r
    }

    /// Forgets any half-finished call after a fatal error.
    pub(crate) fn reset_after_fatal(&mut self) {
        self.reset_activations();
    }
}

/// Runs a core function, reading its arguments lazily through the calculator.
pub(crate) fn call_core(c: Core, calc: &mut Calc, env: &mut dyn Env) -> Result<f64, Fatal> {
    let ieee = calc.mode == ErrorMode::Ieee;
    match c {
        Core::If => {
            if calc.argument(1, env)? > 0.0 {
                calc.argument(2, env)
            } else {
                calc.argument(3, env)
            }
        }
        Core::Select => select(calc, env, ieee),
        Core::Max | Core::Min => min_max(c == Core::Max, calc, env, ieee),
        Core::Atan2 => {
            // gcc evaluates atan2()'s arguments right to left (verified).
            let x = calc.argument(2, env)?;
            Ok(library::atan2(calc.argument(1, env)?, x, ieee))
        }
        _ => Ok(library::unary(c, calc.argument(1, env)?, ieee)),
    }
}

// NaN must go the way Radiance's builds send it: the negated comparisons are deliberate.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn select(calc: &mut Calc, env: &mut dyn Env, ieee: bool) -> Result<f64, Fatal> {
    let narg = calc.nargum();
    let a1 = calc.argument(1, env)?;
    let n = library::c_int(a1 + 0.5);
    // The fast-math build tests `a1 < -.5` so that NaN counts as below.
    let below = if ieee { !(a1 >= -0.5) } else { a1 < -0.5 };
    if below || i64::from(n) >= narg {
        calc.set_domain_error();
        return Ok(0.0);
    }
    if n == 0 {
        #[allow(clippy::cast_precision_loss)] // a count of arguments: exact
        return Ok((narg - 1) as f64);
    }
    calc.argument(i64::from(n) + 1, env)
}

#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn min_max(max: bool, calc: &mut Calc, env: &mut dyn Env, ieee: bool) -> Result<f64, Fatal> {
    let mut n = calc.nargum();
    let mut best = calc.argument(1, env)?;
    while n > 1 {
        let v = calc.argument(n, env)?;
        n -= 1;
        // C: `if (vmax < v) vmax = v;` -- the fast-math build uses maxsd/minsd, which keep
        // the second operand when either is NaN and when both are zeros.
        best = match (max, ieee) {
            (true, false) if best < v => v,
            (false, false) if best > v => v,
            (true, true) if !(best > v) => v,
            (false, true) if !(best < v) => v,
            _ => best,
        };
    }
    Ok(best)
}
