//! Forward-mode differentiation of the IR (src/diff.rs): on generated smooth programs (user
//! functions, variables, the library's smooth functions), the derivative output agrees with a
//! central difference of the program, and the JIT computes it bit for bit as the interpreter.

use crate::support;
use proptest::prelude::*;
use radcal::calc::env::Channels;
use radcal::jit::Compiled;
use radcal::transform::autodiff::Differ;
use radcal::{Calc, ErrorMode, Host};

/// Smooth expressions of `$1` (differentiated) and `$2` (held fixed), with safe domains.
fn expr() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        Just("$1".to_owned()),
        Just("$2".to_owned()),
        Just("v".to_owned()),
        Just("w".to_owned()),
        (1u32..20).prop_map(|k| format!("{}", f64::from(k) / 8.0)),
    ];
    leaf.prop_recursive(4, 24, 2, |inner| {
        prop_oneof![
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} + {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} - {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} * {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("({a} / (2 + cos({b})))")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("((1.5 + sin({a}))^{b})")),
            inner.clone().prop_map(|a| format!("({a})^2")),
            inner.clone().prop_map(|a| format!("sqrt(1 + {a}*{a})")),
            inner.clone().prop_map(|a| format!("log(2 + sin({a}))")),
            inner.clone().prop_map(|a| format!("exp(sin({a}))")),
            inner.clone().prop_map(|a| format!("atan({a})")),
            inner.clone().prop_map(|a| format!("-({a})")),
            inner.clone().prop_map(|a| format!("f({a})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("g({a}, {b})")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("atan2({a}, 2 + cos({b}))")),
            (inner.clone(), inner.clone()).prop_map(|(a, b)| format!("if($2 - 1, {a}, {b})")),
            (inner.clone(), inner).prop_map(|(a, b)| format!("select(2, {a}, {b})")),
        ]
    })
}

const DEFS: &str =
    "f(a) = a*a/4 + sin(a);\ng(a, b) = a*cos(b) - b/3;\nv = $1*0.5 + 1;\nw = f(v) + $2;\n";

/// The program with `$1 = e` and `$2` = its derivative in `$1`.
fn program(e: &str) -> Calc {
    let mut calc = support::calc(
        Host::Rcalc,
        ErrorMode::Source,
        &format!("{DEFS}$1 = {e};\n"),
    );
    let body = calc.module().outputs[0].body;
    let d = Differ::new(&mut calc, 1).derivative(body).unwrap();
    let d = d.unwrap_or_else(|| {
        calc.compile_expr("0", &mut radcal::calc::env::Channels::default())
            .unwrap()
    });
    calc.set_output(2, d);
    calc
}

/// `$1` and `$2` of one record `x`, `y`.
fn run(calc: &mut Calc, x: f64, y: f64) -> (f64, f64) {
    let mut out = [0.0; 2];
    for (n, v) in support::record(calc, &[x, y]).unwrap() {
        out[n as usize - 1] = v;
    }
    (out[0], out[1])
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

    #[test]
    fn derivative_agrees_with_central_differences(e in expr(), x in -2.0f64..2.0, y in 0.0f64..2.0) {
        let mut calc = program(&e);
        let (f, d) = run(&mut calc, x, y);
        prop_assume!(f.is_finite() && f.abs() < 1e6);
        let mut central = |h: f64| {
            let (fu, _) = run(&mut calc, x + h, y);
            let (fd, _) = run(&mut calc, x - h, y);
            (fu - fd) / (2.0 * h)
        };
        let numeric = central(1e-6);
        // Where the function turns faster than the step can follow (sin of a huge power, say),
        // a central difference is no judge: it must agree with itself at a tenth of the step,
        // and more closely than the forward mode is asked to agree with it.
        let finer = central(1e-7);
        prop_assume!((numeric - finer).abs() <= 1e-6 * (1.0 + numeric.abs() + finer.abs() + f.abs()));
        prop_assert!(
            (d - numeric).abs() <= 1e-5 * (1.0 + d.abs() + numeric.abs() + f.abs()),
            "{e} at $1={x}, $2={y}: forward mode {d}, central difference {numeric}"
        );
    }

    #[test]
    fn jit_computes_derivatives_as_the_interpreter(e in expr(), x in -2.0f64..2.0, y in 0.0f64..2.0) {
        let mut interp = program(&e);
        let mut jitted = program(&e);
        let code = Compiled::outputs(&jitted).unwrap();
        let mut env = Channels(vec![x, y]);
        interp.advance();
        jitted.advance();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        interp.chanout(&mut env, &mut |n, v| a.push((n, v.to_bits()))).unwrap();
        code.chanout(&mut jitted, &mut env, &mut |n, v| b.push((n, v.to_bits()))).unwrap();
        prop_assert_eq!(a, b, "{}", e);
    }
}
