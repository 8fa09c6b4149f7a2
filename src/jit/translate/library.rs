//! Library calls in generated code: the core functions of calfunc.c, with the error-flag
//! protocol of `libfunc` and the comparisons of the error mode.

use super::{Translator, Unsupported};
use crate::calc::library::Core;
use crate::ir::{List, VarId};
use crate::jit::runtime::{Die, Warn};
use cranelift_codegen::ir::condcodes::{FloatCC, IntCC};
use cranelift_codegen::ir::{InstBuilder, Value, types};

impl Translator<'_, '_> {
    /// Argument `k` (1-based) of a library call, or a fatal "too few arguments".
    fn lib_arg(&mut self, args: List, k: usize, name: VarId) -> Result<Value, Unsupported> {
        match self.calc.module.item(args, k - 1) {
            Some(e) => self.expr(e),
            None => Ok(self.die(Die::TooFewArguments, name.0)),
        }
    }

    pub(super) fn core(&mut self, c: Core, v: VarId, args: List) -> Result<Value, Unsupported> {
        self.store_errno(0);
        let d = match c {
            Core::If => {
                let cond = self.lib_arg(args, 1, v)?;
                let zero = self.builder.ins().f64const(0.0);
                let yes = self.builder.ins().fcmp(FloatCC::GreaterThan, cond, zero);
                let d = self.branch(yes, |t| t.lib_arg(args, 2, v), |t| t.lib_arg(args, 3, v))?;
                if self.spec.is_some() && self.arms_tested {
                    // Each arm's value was tested in its arm (or is a number): so is the
                    // result, whichever arm gave it.
                    return Ok(d);
                }
                d
            }
            Core::Select => self.select(v, args)?,
            Core::Min | Core::Max => self.min_max(c == Core::Max, v, args)?,
            Core::Atan2 => {
                let x = self.lib_arg(args, 2, v)?;
                let y = self.lib_arg(args, 1, v)?;
                match Core::Atan2.entry(self.ieee) {
                    Some(e) => self.call1(e.symbol, &[y, x]),
                    None => self.builder.ins().f64const(f64::NAN),
                }
            }
            _ => {
                let x = self.lib_arg(args, 1, v)?;
                self.unary(c, x)
            }
        };
        self.flag_result(d, Warn::LibError, v.0)
    }

    /// A one-argument core function: the table's entry point for the error mode, or an
    /// instruction where Cranelift's gives the same bits (`sqrt`, and in Radiance's mode
    /// `floor` and `ceil`).
    fn unary(&mut self, c: Core, x: Value) -> Value {
        match c {
            Core::Floor if !self.ieee => self.builder.ins().floor(x),
            Core::Ceil if !self.ieee => self.builder.ins().ceil(x),
            Core::Sqrt => self.builder.ins().sqrt(x),
            _ => match c.entry(self.ieee) {
                Some(e) => self.call1(e.symbol, &[x]),
                None => self.builder.ins().f64const(f64::NAN),
            },
        }
    }

    /// C's `(int)x` as x86-64 converts it: NaN and out-of-range values give `INT_MIN`.
    fn c_int(&mut self, x: Value) -> Value {
        let lo = self.builder.ins().f64const(-2_147_483_649.0);
        let hi = self.builder.ins().f64const(2_147_483_648.0);
        let above = self.builder.ins().fcmp(FloatCC::GreaterThan, x, lo);
        let below = self.builder.ins().fcmp(FloatCC::LessThan, x, hi);
        let inside = self.builder.ins().band(above, below);
        let n = self.builder.ins().fcvt_to_sint_sat(types::I32, x);
        let min = self.builder.ins().iconst(types::I32, i64::from(i32::MIN));
        self.builder.ins().select(inside, n, min)
    }

    fn select(&mut self, v: VarId, args: List) -> Result<Value, Unsupported> {
        let narg = i64::from(args.len);
        let a1 = self.lib_arg(args, 1, v)?;
        let half = self.builder.ins().f64const(0.5);
        let s = self.builder.ins().fadd(a1, half);
        let n = self.c_int(s);
        let mhalf = self.builder.ins().f64const(-0.5);
        let below = if self.ieee {
            let ge = self
                .builder
                .ins()
                .fcmp(FloatCC::GreaterThanOrEqual, a1, mhalf);
            self.builder.ins().bxor_imm_s(ge, 1)
        } else {
            self.builder.ins().fcmp(FloatCC::LessThan, a1, mhalf)
        };
        let over = self
            .builder
            .ins()
            .icmp_imm_s(IntCC::SignedGreaterThanOrEqual, n, narg);
        let bad = self.builder.ins().bor(below, over);
        self.branch(
            bad,
            |t| {
                t.store_errno(1);
                Ok(t.builder.ins().f64const(0.0))
            },
            |t| {
                let count = t.builder.ins().icmp_imm_s(IntCC::Equal, n, 0);
                #[allow(clippy::cast_precision_loss)]
                let nm1 = (narg - 1) as f64;
                t.branch(
                    count,
                    |t| Ok(t.builder.ins().f64const(nm1)),
                    |t| t.select_arg(v, args, n, 1),
                )
            },
        )
    }

    /// Argument `n + 1` of a select, for `n` known at run time to be in `from..narg` or
    /// negative (a fatal "Bad call to argument!").
    fn select_arg(
        &mut self,
        v: VarId,
        args: List,
        n: Value,
        from: i64,
    ) -> Result<Value, Unsupported> {
        if from >= i64::from(args.len) {
            return Ok(self.die(Die::BadArgument, v.0));
        }
        let is = self.builder.ins().icmp_imm_s(IntCC::Equal, n, from);
        let k = usize::try_from(from).unwrap_or(0) + 1;
        self.branch(
            is,
            |t| t.lib_arg(args, k, v),
            |t| t.select_arg(v, args, n, from + 1),
        )
    }

    fn min_max(&mut self, max: bool, v: VarId, args: List) -> Result<Value, Unsupported> {
        let mut best = self.lib_arg(args, 1, v)?;
        for k in (2..=args.len as usize).rev() {
            let x = self.lib_arg(args, k, v)?;
            // Source: `if (best < x) best = x`; fast-math: maxsd/minsd keep x on NaN.
            let take = match (max, self.ieee) {
                (true, false) => self.builder.ins().fcmp(FloatCC::LessThan, best, x),
                (false, false) => self.builder.ins().fcmp(FloatCC::GreaterThan, best, x),
                (true, true) => {
                    let keep = self.builder.ins().fcmp(FloatCC::GreaterThan, best, x);
                    self.builder.ins().bxor_imm_s(keep, 1)
                }
                (false, true) => {
                    let keep = self.builder.ins().fcmp(FloatCC::LessThan, best, x);
                    self.builder.ins().bxor_imm_s(keep, 1)
                }
            };
            best = self.builder.ins().select(take, x, best);
        }
        Ok(best)
    }
}
