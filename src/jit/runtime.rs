//! The runtime of generated code: the state it reads and writes ([`Rt`], at fixed offsets),
//! the entry points it calls back into the interpreter through (a variable, a node, a call
//! the native code leaves to the interpreter, a warning, a fatal error), and the math
//! functions it imports.

use crate::calc::env::Env;
use crate::calc::library;
use crate::calc::{Calc, Errno, Fatal, Memo};
use crate::ir::{DefId, NodeId, VarId};

/// The state generated code reads and writes, passed as its first argument.
#[repr(C)]
pub(crate) struct Rt {
    /// Offset 0: calcomp's error flag (0, 1 domain, 2 range).
    pub errno: u64,
    /// Offset 8: nonzero once a fatal error is pending (it is in `error`).
    pub fatal: u64,
    /// Offset 16: the evaluation tick.
    pub tick: u64,
    /// Offset 24: the calculator's memo table.
    pub memo: *mut Memo,
    /// Offset 32: the depth at which the next "depth level" warning is due.
    pub next_dreport: u64,
    /// Offset 40: input columns of a batch (`$1` is the first).
    pub cols: *const *const f64,
    /// Offset 48: how many input columns.
    pub ncols: u64,
    /// Offset 56: the row of a batch being computed.
    pub row: u64,
    /// Offset 64: output columns of a batch, one per output channel.
    pub outs: *const *mut f64,
    /// Offset 72: the output of the batch row being computed (its index).
    pub output: u64,
    /// Offset 80: nonzero when no warning is worded (none goes anywhere): the warning
    /// callback then only counts the error flags in `raised`, which a batch reports at the
    /// row's end.
    pub quiet: u64,
    /// Offset 88: error flags raised in quiet mode since the row's end was last seen.
    pub raised: u64,
    /// Offset 96: rows of a speculative batch computed again with the error protocol.
    pub again: u64,
    /// Offset 104: the stack pointer where the run started (the interpreter's callbacks
    /// measure their stack budget from there).
    pub stack_base: u64,
    /// Offset 112: the stack pointer below which a native recursive function leaves its call
    /// to the interpreter (which then stops at its recursion limit).
    pub stack_limit: u64,
    pub(super) calc: *mut Calc,
    pub(super) env: *mut dyn Env,
    pub(super) error: Option<Fatal>,
}

pub(crate) const RT_ERRNO: i32 = 0;
pub(crate) const RT_FATAL: i32 = 8;
pub(crate) const RT_TICK: i32 = 16;
pub(crate) const RT_MEMO: i32 = 24;
pub(crate) const RT_DREPORT: i32 = 32;
pub(crate) const RT_COLS: i32 = 40;
pub(crate) const RT_ROW: i32 = 56;
pub(crate) const RT_OUTS: i32 = 64;
pub(crate) const RT_OUTPUT: i32 = 72;
pub(crate) const RT_RAISED: i32 = 88;
pub(crate) const RT_AGAIN: i32 = 96;
pub(crate) const RT_STACK_LIMIT: i32 = 112;

/// Stack kept below a native recursive function's limit for the interpreter it hands over to:
/// enough for it to reach its own limit and say so.
const STACK_SLACK: usize = 256 << 10;

/// `(stack_base, stack_limit)` of a run of compiled code for `calc`.
pub(super) fn stack_bounds(calc: &Calc) -> (u64, u64) {
    let base = match calc.stack_base {
        0 => crate::calc::eval::stack_pointer(),
        b => b,
    };
    let limit = base
        .saturating_sub(calc.stack_budget)
        .saturating_add(STACK_SLACK.min(calc.stack_budget / 2));
    (base as u64, limit as u64)
}

pub(super) fn errno_code(e: Errno) -> u64 {
    match e {
        Errno::None => 0,
        Errno::Domain => 1,
        Errno::Range => 2,
    }
}

pub(super) fn errno_from(c: u64) -> Errno {
    match c {
        0 => Errno::None,
        1 => Errno::Domain,
        _ => Errno::Range,
    }
}

/// What a warning callback reports.
#[repr(u32)]
#[derive(Debug, Clone, Copy)]
pub(crate) enum Warn {
    DivZero = 0,
    IllegalPower = 1,
    /// A library call's domain (errno 1) or range (2) error; the id is the slot.
    LibError = 2,
    /// `NAME: assigned non-constant value`; the id is the definition.
    NonConst = 3,
}

impl Warn {
    /// The warning generated code reports as `what` (its discriminant).
    fn from_code(what: u32) -> Warn {
        [Warn::DivZero, Warn::IllegalPower, Warn::LibError]
            .into_iter()
            .find(|&w| w as u32 == what)
            .unwrap_or(Warn::NonConst)
    }

    /// Whether it is an error flag (`NAME: assigned non-constant value` is none).
    fn is_flag(self) -> bool {
        !matches!(self, Warn::NonConst)
    }

    /// The interpreter's words for it: `id` is a slot (`LibError`) or a definition
    /// (`NonConst`), `errno` the error flag a library call raised.
    fn words(self, calc: &Calc, id: u32, errno: Errno) -> String {
        match self {
            Warn::DivZero => "Division by zero".to_owned(),
            Warn::IllegalPower => "Illegal power".to_owned(),
            Warn::LibError => {
                let what = if errno == Errno::Domain {
                    "domain error"
                } else {
                    "range error"
                };
                format!("{}(): {what}", calc.module.slot(VarId(id)).name)
            }
            Warn::NonConst => format!(
                "{}: assigned non-constant value",
                calc.module.defs[id as usize].name
            ),
        }
    }
}

/// What a fatal-error callback reports.
#[repr(u32)]
#[derive(Debug, Clone, Copy)]
pub(crate) enum Die {
    UndefinedVariable = 0,
    UndefinedFunction = 1,
    TooFewArguments = 2,
    NotAFunction = 3,
    BadArgument = 4,
}

impl Die {
    /// The fatal error generated code reports as `what` (its discriminant).
    fn from_code(what: u32) -> Die {
        [
            Die::UndefinedVariable,
            Die::UndefinedFunction,
            Die::TooFewArguments,
            Die::NotAFunction,
        ]
        .into_iter()
        .find(|&d| d as u32 == what)
        .unwrap_or(Die::BadArgument)
    }

    /// The interpreter's error for it, of slot `id`.
    fn fatal(self, calc: &Calc, id: u32) -> Fatal {
        let name = || calc.module.slot(VarId(id)).name.clone();
        let place = match self {
            Die::UndefinedVariable | Die::UndefinedFunction => calc.place_of(VarId(id), true),
            _ => None,
        };
        Fatal::runtime(match self {
            Die::UndefinedVariable => format!("{}: undefined variable", name()),
            Die::UndefinedFunction => format!("{}(): undefined function", name()),
            Die::TooFewArguments => format!("{}(): too few arguments", name()),
            Die::NotAFunction => format!("{}(): argument not a function", name()),
            Die::BadArgument => "Bad call to argument!".to_owned(),
        })
        .placed(place)
    }
}

/// Runs `f` with the calculator and environment behind `rt`, keeping the error flag in step.
///
/// # Safety
/// `rt` must be the pointer that [`Compiled::run_output`] passed to generated code, which is
/// still on the stack, with its calculator and environment borrowed for the whole call.
unsafe fn with_host(
    rt: *mut Rt,
    f: impl FnOnce(&mut Calc, &mut dyn Env) -> Result<f64, Fatal>,
) -> f64 {
    // SAFETY: guaranteed by the caller (generated code only passes on the `rt` it was given).
    let rt = unsafe { &mut *rt };
    // SAFETY: `calc` and `env` were made from exclusive borrows held for the whole run, and
    // nothing else uses them while generated code runs.
    let (calc, env) = unsafe { (&mut *rt.calc, &mut *rt.env) };
    calc.errno = errno_from(rt.errno);
    calc.next_dreport = rt.next_dreport;
    calc.tick = rt.tick;
    let flags = calc.flags;
    // The interpreter measures its stack budget from where the run started, not from here
    // (which may be deep in native recursion).
    let outermost = calc.stack_base == 0;
    if outermost {
        calc.stack_base = usize::try_from(rt.stack_base).unwrap_or(usize::MAX);
    }
    let r = f(calc, env);
    if outermost {
        calc.stack_base = 0;
    }
    if calc.flags != flags {
        note_row(calc, rt.row);
    }
    rt.errno = errno_code(calc.errno);
    rt.next_dreport = calc.next_dreport;
    match r {
        Ok(v) => v,
        Err(e) => {
            rt.fatal = 1;
            rt.error = Some(e);
            0.0
        }
    }
}

extern "C" fn cb_chan(rt: *mut Rt, n: i32) -> f64 {
    // SAFETY: called by generated code with its own `rt`, whose `env` is borrowed for the
    // whole run; reading a channel does not touch the calculator.
    let rt = unsafe { &mut *rt };
    // SAFETY: as above.
    match unsafe { (*rt.env).channel(n) } {
        Ok(v) => v,
        Err(e) => {
            rt.fatal = 1;
            rt.error = Some(e);
            0.0
        }
    }
}

extern "C" fn cb_var(rt: *mut Rt, def: u32, depth: i64) -> f64 {
    // SAFETY: called by generated code with its own `rt`.
    unsafe { with_host(rt, |calc, env| calc.def_value_at(DefId(def), depth, env)) }
}

extern "C" fn cb_fcall(rt: *mut Rt, slot: u32, depth: i64, args: *const f64, n: u32) -> f64 {
    // SAFETY: called by generated code with its own `rt`, and `n` values at `args` (a stack
    // slot of the caller's).
    let args = unsafe { std::slice::from_raw_parts(args, n as usize) };
    // SAFETY: as above.
    unsafe { with_host(rt, |calc, env| calc.call_at(VarId(slot), depth, args, env)) }
}

extern "C" fn cb_node(rt: *mut Rt, node: u32, depth: i64) -> f64 {
    // SAFETY: called by generated code with its own `rt`.
    unsafe { with_host(rt, |calc, env| calc.eval_at(NodeId(node), depth, env)) }
}

/// Notes that a flag was raised at batch row `row` (see [`Calc::flag_rows`]).
fn note_row(calc: &mut Calc, row: u64) {
    if let Some(rows) = &mut calc.flag_rows {
        let row = usize::try_from(row).unwrap_or(usize::MAX);
        if rows.last() != Some(&row) {
            rows.push(row);
        }
    }
}

extern "C" fn cb_warn(rt: *mut Rt, what: u32, id: u32) {
    {
        // SAFETY: called by generated code with its own `rt`, alive for the whole call.

        let r = unsafe { &mut *rt };
        if r.quiet != 0 {
            // Nothing is worded: an error flag is only counted (the row's end reports it).
            if Warn::from_code(what).is_flag() {
                r.raised += 1;
            }
            return;
        }
    }
    // SAFETY: called by generated code with its own `rt`.
    unsafe {
        with_host(rt, |calc, _| {
            let warn = Warn::from_code(what);
            if warn.is_flag() {
                calc.flags += 1;
            }
            if calc.warns() {
                let msg = warn.words(calc, id, calc.errno);
                calc.warn(&msg);
            }
            Ok(0.0)
        })
    };
}

/// The end of a batch row at which, in quiet mode, error flags were raised: they are counted
/// and the row noted (see [`Calc::flag_rows`]).
extern "C" fn cb_raised(rt: *mut Rt) {
    // SAFETY: called by generated code with its own `rt`, whose calculator is borrowed for the
    // whole run and not otherwise in use while generated code runs.
    let rt = unsafe { &mut *rt };
    // SAFETY: as above.
    let calc = unsafe { &mut *rt.calc };
    settle_raised(calc, rt);
}

/// The error flags counted in quiet mode added to the calculator's, and their row noted.
pub(super) fn settle_raised(calc: &mut Calc, rt: &mut Rt) {
    if rt.raised != 0 {
        calc.flags += rt.raised;
        rt.raised = 0;
        note_row(calc, rt.row);
    }
}

extern "C" fn cb_die(rt: *mut Rt, what: u32, id: u32) {
    // SAFETY: called by generated code with its own `rt`.
    unsafe { with_host(rt, |calc, _| Err(Die::from_code(what).fatal(calc, id))) };
}

/// The symbols generated code may call, by the names it imports them under: the callbacks,
/// then the library's math entry points.
pub(super) fn symbols() -> Vec<(&'static str, *const u8)> {
    let mut list = vec![
        ("radcal_chan", cb_chan as *const u8),
        ("radcal_var", cb_var as *const u8),
        ("radcal_node", cb_node as *const u8),
        ("radcal_fcall", cb_fcall as *const u8),
        ("radcal_warn", cb_warn as *const u8),
        ("radcal_raised", cb_raised as *const u8),
        ("radcal_die", cb_die as *const u8),
    ];
    list.extend(library::entries().iter().map(|e| (e.symbol, e.address())));
    list
}

/// Native code of a native output or variable: `(rt, depth) -> value`.
pub(crate) type NativeFn = unsafe extern "C" fn(*mut Rt, i64) -> f64;

/// Native code of a batch: `(rt, rows) -> rows done` (fewer after a fatal error).
pub(crate) type BatchFn = unsafe extern "C" fn(*mut Rt, i64) -> i64;
