//! The library: calfunc.c's functions, plus what hosts add (rcalc's `in`, ...).
//!
//! One table of the core functions ([`CoreFn`]: name, arity, the C function each error mode
//! calls, the derivative rule) serves resolution (arity, constness, folding), the
//! interpreter, the JIT, autodiff and lint; they match on [`Core`], never on a name. Math
//! goes to the C library's own `sin`, `exp`, `pow`, ... so that results are the bits Radiance
//! gets on the same machine.

// NaN must go the way Radiance's builds send it, so negated comparisons are deliberate here.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use super::Calc;
use super::error::Fatal;
use crate::calc::env::Env;

/// glibc's libm, called directly (not through Rust's intrinsics, which LLVM may fold with its
/// own implementation).
pub mod libm {
    unsafe extern "C" {
        /// Sine of `x` radians.
        pub safe fn sin(x: f64) -> f64;
        /// Cosine of `x` radians.
        pub safe fn cos(x: f64) -> f64;
        /// Tangent of `x` radians.
        pub safe fn tan(x: f64) -> f64;
        /// Arc sine, in radians.
        pub safe fn asin(x: f64) -> f64;
        /// Arc cosine, in radians.
        pub safe fn acos(x: f64) -> f64;
        /// Arc tangent, in radians.
        pub safe fn atan(x: f64) -> f64;
        /// The angle of the point `(x, y)`, in radians, in [-π, π].
        pub safe fn atan2(y: f64, x: f64) -> f64;
        /// `e` to the power `x`.
        pub safe fn exp(x: f64) -> f64;
        /// Natural logarithm.
        pub safe fn log(x: f64) -> f64;
        /// Base-10 logarithm.
        pub safe fn log10(x: f64) -> f64;
        /// `x` to the power `y`.
        pub safe fn pow(x: f64, y: f64) -> f64;
        /// Square root.
        pub safe fn sqrt(x: f64) -> f64;
        /// The largest integer not above `x`.
        pub safe fn floor(x: f64) -> f64;
        /// The smallest integer not below `x`.
        pub safe fn ceil(x: f64) -> f64;
    }
}

/// glibc's `__NAME_finite` entry points, which the `-ffast-math` builds of Radiance call:
/// they skip the error-handling wrappers, so for instance `acos(3)` gives `-nan` where `acos`
/// gives `nan`. Where the C library has no such symbol, the ordinary functions stand in.
mod finite {
    use super::{F1, F2, libm};
    use std::ffi::{c_char, c_void};
    use std::sync::OnceLock;

    unsafe extern "C" {
        fn dlvsym(
            handle: *mut c_void,
            symbol: *const c_char,
            version: *const c_char,
        ) -> *mut c_void;
    }

    /// The entry points, resolved once.
    pub struct Table {
        pub acos: F1,
        pub asin: F1,
        pub exp: F1,
        pub log: F1,
        pub log10: F1,
        pub atan2: F2,
        pub pow: F2,
    }

    fn find(name: &std::ffi::CStr) -> *mut c_void {
        // SAFETY: both strings are NUL-terminated; a null handle is RTLD_DEFAULT in glibc.
        unsafe { dlvsym(std::ptr::null_mut(), name.as_ptr(), c"GLIBC_2.15".as_ptr()) }
    }

    fn f1(name: &std::ffi::CStr, or: F1) -> F1 {
        let p = find(name);
        // SAFETY: glibc's `__NAME_finite` has the C signature `double (double)`.
        if p.is_null() {
            or
        } else {
            unsafe { std::mem::transmute::<*mut c_void, F1>(p) }
        }
    }

    fn f2(name: &std::ffi::CStr, or: F2) -> F2 {
        let p = find(name);
        // SAFETY: glibc's `__NAME_finite` has the C signature `double (double, double)`.
        if p.is_null() {
            or
        } else {
            unsafe { std::mem::transmute::<*mut c_void, F2>(p) }
        }
    }

    pub fn table() -> &'static Table {
        static T: OnceLock<Table> = OnceLock::new();
        T.get_or_init(|| Table {
            acos: f1(c"__acos_finite", libm::acos),
            asin: f1(c"__asin_finite", libm::asin),
            exp: f1(c"__exp_finite", libm::exp),
            log: f1(c"__log_finite", libm::log),
            log10: f1(c"__log10_finite", libm::log10),
            atan2: f2(c"__atan2_finite", libm::atan2),
            pow: f2(c"__pow_finite", libm::pow),
        })
    }
}

/// The functions of calfunc.c, in the order of [`CoreFn`]'s table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Core {
    /// `if(c, a, b)`: `a` if `c` is positive, else `b`; only the chosen arm is evaluated.
    If,
    /// `select(n, a1, a2, ...)`: `an` (`select(0, ...)` is the count of items).
    Select,
    /// `min(a, ...)`: the least argument (the first of equals).
    Min,
    /// `max(a, ...)`: the greatest argument (the first of equals).
    Max,
    /// `rand(x)`: a deterministic hash of `x` into [0, 1).
    Rand,
    /// `floor(x)`.
    Floor,
    /// `ceil(x)`.
    Ceil,
    /// `sqrt(x)`.
    Sqrt,
    /// `sin(x)`.
    Sin,
    /// `cos(x)`.
    Cos,
    /// `tan(x)`.
    Tan,
    /// `asin(x)`.
    Asin,
    /// `acos(x)`.
    Acos,
    /// `atan(x)`.
    Atan,
    /// `atan2(y, x)`.
    Atan2,
    /// `exp(x)`.
    Exp,
    /// `log(x)`.
    Log,
    /// `log10(x)`.
    Log10,
}

/// How a core function's derivative is made (by `transform::autodiff`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rule {
    /// Piecewise constant: the derivative is 0 (`floor`, `ceil`, `rand`).
    Zero,
    /// `if(c, a, b)' = if(c, a', b')`.
    Branch,
    /// `select(n, a...)' = select(n, a'...)`, and 0 for the count (`n < 0.5`).
    Select,
    /// `min`/`max`: the derivative of the argument chosen (the first of equals).
    Extreme,
    /// `f(a)' = f'(a) a'` for a function of one argument.
    Chain,
    /// `atan2(y, x)' = (x y' - y x') / (x^2 + y^2)`.
    Atan2,
}

/// A C function of one argument.
pub type F1 = extern "C" fn(f64) -> f64;
/// A C function of two arguments.
pub type F2 = extern "C" fn(f64, f64) -> f64;

/// A C function as generated code and the interpreter call it.
#[derive(Debug, Clone, Copy)]
pub enum Fp {
    /// Of one argument.
    One(F1),
    /// Of two arguments.
    Two(F2),
}

/// A native entry point: the symbol the JIT imports it under, and the function.
#[derive(Debug, Clone, Copy)]
pub struct Entry {
    /// The name generated code imports it under (one function a name).
    pub symbol: &'static str,
    /// The function.
    pub f: Fp,
}

impl Entry {
    const fn one(symbol: &'static str, f: F1) -> Entry {
        Entry {
            symbol,
            f: Fp::One(f),
        }
    }

    const fn two(symbol: &'static str, f: F2) -> Entry {
        Entry {
            symbol,
            f: Fp::Two(f),
        }
    }

    /// Its number of arguments.
    pub fn nargs(&self) -> usize {
        match self.f {
            Fp::One(_) => 1,
            Fp::Two(_) => 2,
        }
    }

    /// Its address, for the JIT's symbol table.
    pub fn address(&self) -> *const u8 {
        match self.f {
            Fp::One(f) => f as *const u8,
            Fp::Two(f) => f as *const u8,
        }
    }
}

/// The entry points of one function in the two error modes: `[Radiance's build, the
/// -ffast-math build]` (index with `usize::from(ieee)`).
pub type Entries = [Entry; 2];

/// One core function: all that resolution, the interpreter, the JIT, autodiff and lint know
/// of it.
#[derive(Debug, Clone, Copy)]
pub struct CoreFn {
    /// Which function.
    pub core: Core,
    /// Its name in `.cal` source.
    pub name: &'static str,
    /// Declared number of arguments (calls may pass more; fewer only if never read).
    pub nargs: usize,
    /// Reads any number of arguments (`select`, `min`, `max`): none passed is ignored.
    pub variadic: bool,
    /// The C functions that compute it, where it is one (`if`, `select`, `min` and `max` are
    /// control flow, which the interpreter and the JIT make themselves).
    pub entries: Option<Entries>,
    /// How its derivative is made.
    pub rule: Rule,
}

/// The table, built once (the `-ffast-math` entry points are looked up at run time).
struct Table {
    core: [CoreFn; 18],
    pow: Entries,
    /// Every entry of `core` and `pow`, each symbol once.
    entries: Vec<Entry>,
}

fn table() -> &'static Table {
    static T: std::sync::OnceLock<Table> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        use Core::*;
        use Entry as E;
        let fin = finite::table();
        let same = |e: Entry| Some([e, e]);
        let modes = |a: Entry, b: Entry| Some([a, b]);
        let row = |core, name, nargs, variadic, entries, rule| CoreFn {
            core,
            name,
            nargs,
            variadic,
            entries,
            rule,
        };
        #[rustfmt::skip]
        let core = [
            row(If, "if", 3, false, None, Rule::Branch),
            row(Select, "select", 1, true, None, Rule::Select),
            row(Min, "min", 1, true, None, Rule::Extreme),
            row(Max, "max", 1, true, None, Rule::Extreme),
            row(Rand, "rand", 1, false, same(E::one("radcal_rand", rand)), Rule::Zero),
            row(Floor, "floor", 1, false,
                modes(E::one("floor", libm::floor), E::one("radcal_fast_floor", fast_floor)),
                Rule::Zero),
            row(Ceil, "ceil", 1, false,
                modes(E::one("ceil", libm::ceil), E::one("radcal_fast_ceil", fast_ceil)),
                Rule::Zero),
            row(Sqrt, "sqrt", 1, false, same(E::one("sqrt", libm::sqrt)), Rule::Chain),
            row(Sin, "sin", 1, false, same(E::one("sin", libm::sin)), Rule::Chain),
            row(Cos, "cos", 1, false, same(E::one("cos", libm::cos)), Rule::Chain),
            row(Tan, "tan", 1, false, same(E::one("tan", libm::tan)), Rule::Chain),
            row(Asin, "asin", 1, false,
                modes(E::one("asin", libm::asin), E::one("ieee_asin", fin.asin)), Rule::Chain),
            row(Acos, "acos", 1, false,
                modes(E::one("acos", libm::acos), E::one("ieee_acos", fin.acos)), Rule::Chain),
            row(Atan, "atan", 1, false, same(E::one("atan", libm::atan)), Rule::Chain),
            row(Atan2, "atan2", 2, false,
                modes(E::two("atan2", libm::atan2), E::two("ieee_atan2", fin.atan2)),
                Rule::Atan2),
            row(Exp, "exp", 1, false,
                modes(E::one("exp", libm::exp), E::one("ieee_exp", fin.exp)), Rule::Chain),
            row(Log, "log", 1, false,
                modes(E::one("log", libm::log), E::one("ieee_log", fin.log)), Rule::Chain),
            row(Log10, "log10", 1, false,
                modes(E::one("log10", libm::log10), E::one("ieee_log10", fin.log10)),
                Rule::Chain),
        ];
        let pow = [E::two("pow", libm::pow), E::two("ieee_pow", fin.pow)];
        let mut entries: Vec<Entry> = Vec::new();
        for e in core.iter().filter_map(|f| f.entries).chain([pow]).flatten() {
            if !entries.iter().any(|o| o.symbol == e.symbol) {
                entries.push(e);
            }
        }
        Table { core, pow, entries }
    })
}

impl Core {
    /// Its row of the table.
    pub fn info(self) -> &'static CoreFn {
        &table().core[self as usize]
    }

    /// Its entry point in an error mode (`None` for control flow, see [`CoreFn::entries`]).
    pub fn entry(self, ieee: bool) -> Option<Entry> {
        self.info().entries.map(|e| e[usize::from(ieee)])
    }
}

/// The core function of this name.
pub fn find(name: &str) -> Option<&'static CoreFn> {
    table().core.iter().find(|f| f.name == name)
}

/// The core functions, in the table's order.
pub fn functions() -> &'static [CoreFn] {
    &table().core
}

/// The entry point of `x^y` in an error mode (the operator, not a library function).
pub fn pow_entry(ieee: bool) -> Entry {
    table().pow[usize::from(ieee)]
}

/// Every native entry point, each symbol once: the math generated code may call.
pub fn entries() -> &'static [Entry] {
    &table().entries
}

/// `pow` as the error mode calls it.
pub fn pow(x: f64, y: f64, ieee: bool) -> f64 {
    match pow_entry(ieee).f {
        Fp::Two(f) => f(x, y),
        Fp::One(_) => f64::NAN,
    }
}

/// `atan2` as the error mode calls it.
pub fn atan2(y: f64, x: f64, ieee: bool) -> f64 {
    match Core::Atan2.entry(ieee).map(|e| e.f) {
        Some(Fp::Two(f)) => f(y, x),
        _ => f64::NAN,
    }
}

/// A host's own library function: it reads its arguments through [`Calc::argument`].
pub type HostFn = fn(&mut Calc, &mut dyn Env) -> Result<f64, Fatal>;

/// How a library function is computed.
#[derive(Clone, Copy)]
pub enum Imp {
    /// One of calfunc.c's functions, from the table of [`Core`] functions.
    Core(Core),
    /// A function the host adds (rcalc's `in`, rtrace's `arg`, ...).
    Host(HostFn),
}

impl std::fmt::Debug for Imp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Imp::Core(c) => write!(f, "{c:?}"),
            Imp::Host(_) => f.write_str("host"),
        }
    }
}

/// A library entry (calcomp.h `ELIBR`).
#[derive(Debug, Clone)]
pub struct LibFn {
    /// The name calls use.
    pub name: String,
    /// Declared number of arguments (calls may pass more; fewer only if never read).
    pub nargs: usize,
    /// Declared with `:`: calls with constant arguments are folded at parse time.
    pub constant: bool,
    /// What computes it.
    pub imp: Imp,
}

/// The core library as the calculator's library starts, sorted by name.
pub fn core() -> Vec<LibFn> {
    let mut all: Vec<LibFn> = functions()
        .iter()
        .map(|f| LibFn {
            name: f.name.to_owned(),
            nargs: f.nargs,
            constant: true,
            imp: Imp::Core(f.core),
        })
        .collect();
    all.sort_by(|a, b| a.name.cmp(&b.name));
    all
}

/// calfunc.c's `l_rand`: a deterministic hash of `x` into [0, 1).
#[allow(clippy::approx_constant)] // calfunc.c's own digits, not `E`
pub extern "C" fn rand(x: f64) -> f64 {
    let mut x = x;
    x *= 1.0 / (1.0 + x * x) + 2.71828182845904;
    x += 0.785398163397447 - libm::floor(x);
    x = 1e5 / x;
    x - libm::floor(x)
}

/// `floor` as the wheel's `-ffast-math` binaries compute it (inlined through an integer
/// conversion, so `floor(-0)` is `+0`).
pub extern "C" fn fast_floor(x: f64) -> f64 {
    if !(x.abs() < 4_503_599_627_370_496.0) {
        return x;
    }
    // |x| < 2^52: truncating toward zero is the point, and the integer converts back exactly.
    #[allow(clippy::cast_possible_truncation, clippy::cast_precision_loss)]
    let t = (x as i64) as f64;
    if t > x { t - 1.0 } else { t }
}

/// `ceil` as the `-ffast-math` binaries compute it (`ceil(-0.3)` is `+0`).
pub extern "C" fn fast_ceil(x: f64) -> f64 {
    if !(x.abs() < 4_503_599_627_370_496.0) {
        return x;
    }
    // |x| < 2^52: truncating toward zero is the point, and the integer converts back exactly.
    #[allow(clippy::cast_possible_truncation, clippy::cast_precision_loss)]
    let t = (x as i64) as f64;
    if t < x { t + 1.0 } else { t }
}

/// C's `(int)x` as x86-64 computes it (`cvttsd2si`): NaN and out-of-range values give
/// `INT_MIN`.
#[allow(clippy::cast_possible_truncation)] // in range, truncating toward zero as C does
pub fn c_int(x: f64) -> i32 {
    if x > -2_147_483_649.0 && x < 2_147_483_648.0 {
        x as i32
    } else {
        i32::MIN
    }
}

/// A one-argument core function on a value (NaN for the others).
pub fn unary(c: Core, x: f64, ieee: bool) -> f64 {
    match c.entry(ieee).map(|e| e.f) {
        Some(Fp::One(f)) => f(x),
        _ => f64::NAN,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_math_rounding() {
        assert!(fast_ceil(-0.3).is_sign_positive());
        assert!(fast_floor(-0.0).is_sign_positive());
        assert_eq!(fast_floor(-0.3), -1.0);
        assert_eq!(fast_ceil(1e19), 1e19);
        assert_eq!(c_int(f64::NAN), i32::MIN);
        assert_eq!(c_int(-2.7), -2);
        assert!((rand(2.0) - 0.732_379_808_119_731).abs() < 1e-15);
    }

    #[test]
    fn table_in_enum_order_with_unique_symbols() {
        for (i, f) in functions().iter().enumerate() {
            assert_eq!(f.core as usize, i, "{}", f.name);
            assert_eq!(find(f.name).map(|g| g.core), Some(f.core));
            if let Some(e) = f.entries {
                assert!(e.iter().all(|e| e.nargs() == f.nargs), "{}", f.name);
            }
        }
        let all = entries();
        for (i, e) in all.iter().enumerate() {
            assert!(
                all[i + 1..].iter().all(|o| o.symbol != e.symbol),
                "{}",
                e.symbol
            );
        }
    }
}
