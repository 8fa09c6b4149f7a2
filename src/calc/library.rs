//! The library: calfunc.c's functions, plus what hosts add (rcalc's `in`, ...).
//!
//! One table serves resolution (arity, constness, folding), the interpreter and the JIT. Math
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
        pub safe fn sin(x: f64) -> f64;
        pub safe fn cos(x: f64) -> f64;
        pub safe fn tan(x: f64) -> f64;
        pub safe fn asin(x: f64) -> f64;
        pub safe fn acos(x: f64) -> f64;
        pub safe fn atan(x: f64) -> f64;
        pub safe fn atan2(y: f64, x: f64) -> f64;
        pub safe fn exp(x: f64) -> f64;
        pub safe fn log(x: f64) -> f64;
        pub safe fn log10(x: f64) -> f64;
        pub safe fn pow(x: f64, y: f64) -> f64;
        pub safe fn sqrt(x: f64) -> f64;
        pub safe fn floor(x: f64) -> f64;
        pub safe fn ceil(x: f64) -> f64;
    }
}

/// glibc's `__NAME_finite` entry points, which the `-ffast-math` builds of Radiance call:
/// they skip the error-handling wrappers, so for instance `acos(3)` gives `-nan` where `acos`
/// gives `nan`. Where the C library has no such symbol, the ordinary functions stand in.
pub mod finite {
    use super::libm;
    use std::ffi::{c_char, c_void};
    use std::sync::OnceLock;

    pub type F1 = extern "C" fn(f64) -> f64;
    pub type F2 = extern "C" fn(f64, f64) -> f64;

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

/// `pow` as the error mode calls it.
pub fn pow(x: f64, y: f64, ieee: bool) -> f64 {
    if ieee {
        (finite::table().pow)(x, y)
    } else {
        libm::pow(x, y)
    }
}

/// `atan2` as the error mode calls it.
pub fn atan2(y: f64, x: f64, ieee: bool) -> f64 {
    if ieee {
        (finite::table().atan2)(y, x)
    } else {
        libm::atan2(y, x)
    }
}

/// The functions of calfunc.c.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Core {
    If,
    Select,
    Min,
    Max,
    Rand,
    Floor,
    Ceil,
    Sqrt,
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Atan2,
    Exp,
    Log,
    Log10,
}

/// A host's own library function: it reads its arguments through [`Calc::argument`].
pub type HostFn = fn(&mut Calc, &mut dyn Env) -> Result<f64, Fatal>;

#[derive(Clone, Copy)]
pub enum Imp {
    Core(Core),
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
    pub name: String,
    /// Declared number of arguments (calls may pass more; fewer only if never read).
    pub nargs: usize,
    /// Declared with `:`: calls with constant arguments are folded at parse time.
    pub constant: bool,
    pub imp: Imp,
}

/// The core library, sorted by name.
pub fn core() -> Vec<LibFn> {
    use Core::*;
    let table: [(&str, usize, Core); 18] = [
        ("acos", 1, Acos),
        ("asin", 1, Asin),
        ("atan", 1, Atan),
        ("atan2", 2, Atan2),
        ("ceil", 1, Ceil),
        ("cos", 1, Cos),
        ("exp", 1, Exp),
        ("floor", 1, Floor),
        ("if", 3, If),
        ("log", 1, Log),
        ("log10", 1, Log10),
        ("max", 1, Max),
        ("min", 1, Min),
        ("rand", 1, Rand),
        ("select", 1, Select),
        ("sin", 1, Sin),
        ("sqrt", 1, Sqrt),
        ("tan", 1, Tan),
    ];
    table
        .iter()
        .map(|&(name, nargs, c)| LibFn {
            name: name.to_owned(),
            nargs,
            constant: true,
            imp: Imp::Core(c),
        })
        .collect()
}

/// calfunc.c's `l_rand`: a deterministic hash of `x` into [0, 1).
#[allow(clippy::approx_constant)] // calfunc.c's own digits, not `E`
pub fn rand(x: f64) -> f64 {
    let mut x = x;
    x *= 1.0 / (1.0 + x * x) + 2.71828182845904;
    x += 0.785398163397447 - libm::floor(x);
    x = 1e5 / x;
    x - libm::floor(x)
}

/// `floor` as the wheel's `-ffast-math` binaries compute it (inlined through an integer
/// conversion, so `floor(-0)` is `+0`).
pub fn fast_floor(x: f64) -> f64 {
    if !(x.abs() < 4_503_599_627_370_496.0) {
        return x;
    }
    #[allow(clippy::cast_possible_truncation, clippy::cast_precision_loss)]
    let t = (x as i64) as f64;
    if t > x { t - 1.0 } else { t }
}

/// `ceil` as the `-ffast-math` binaries compute it (`ceil(-0.3)` is `+0`).
pub fn fast_ceil(x: f64) -> f64 {
    if !(x.abs() < 4_503_599_627_370_496.0) {
        return x;
    }
    #[allow(clippy::cast_possible_truncation, clippy::cast_precision_loss)]
    let t = (x as i64) as f64;
    if t < x { t + 1.0 } else { t }
}

/// C's `(int)x` as x86-64 computes it (`cvttsd2si`): NaN and out-of-range values give
/// `INT_MIN`.
#[allow(clippy::cast_possible_truncation)]
pub fn c_int(x: f64) -> i32 {
    if x > -2_147_483_649.0 && x < 2_147_483_648.0 {
        x as i32
    } else {
        i32::MIN
    }
}

/// A one-argument core function on a value.
pub fn unary(c: Core, x: f64, ieee: bool) -> f64 {
    match c {
        Core::Rand => rand(x),
        Core::Floor if ieee => fast_floor(x),
        Core::Floor => libm::floor(x),
        Core::Ceil if ieee => fast_ceil(x),
        Core::Ceil => libm::ceil(x),
        Core::Sqrt => libm::sqrt(x),
        Core::Sin => libm::sin(x),
        Core::Cos => libm::cos(x),
        Core::Tan => libm::tan(x),
        Core::Asin if ieee => (finite::table().asin)(x),
        Core::Asin => libm::asin(x),
        Core::Acos if ieee => (finite::table().acos)(x),
        Core::Acos => libm::acos(x),
        Core::Atan => libm::atan(x),
        Core::Exp if ieee => (finite::table().exp)(x),
        Core::Exp => libm::exp(x),
        Core::Log if ieee => (finite::table().log)(x),
        Core::Log => libm::log(x),
        Core::Log10 if ieee => (finite::table().log10)(x),
        Core::Log10 => libm::log10(x),
        Core::If | Core::Select | Core::Min | Core::Max | Core::Atan2 => f64::NAN,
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
}
