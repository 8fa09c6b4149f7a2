//! Random bytes and random token sequences never panic the lexer, parser, resolver or
//! interpreter: every input ends in a value, a diagnostic or a fatal error.

use proptest::prelude::*;
use radcal::calc::env::Channels;
use radcal::{Calc, ErrorMode, Host};

/// Parses, loads and evaluates `src` as rcalc would, in both error modes, and lints it.
fn exercise(src: &str) {
    for host in [Host::Rcalc, Host::Rtrace, Host::Pcomb, Host::Icalc] {
        let _ = radcal::lint::check(
            src,
            &radcal::lint::Settings {
                host,
                syntax_only: false,
                context: Vec::new(),
            },
        );
    }
    let _ = radcal::lint::material::parse_scene(src);
    let _ = radcal::syntax::parser::parse(src);
    let _ = radcal::syntax::parser::parse_expr(src);
    for mode in [ErrorMode::Source, ErrorMode::Ieee] {
        for host in [Host::Rcalc, Host::Rtrace, Host::Icalc, Host::Ev] {
            let mut calc = Calc::new(host);
            calc.set_mode(mode);
            let mut env = Channels(vec![0.0, -1.5, f64::NAN]);
            if calc.load(None, src, &mut env).is_err() {
                continue;
            }
            calc.optimize();
            for _ in 0..2 {
                calc.advance();
                let _ = calc.chanout(&mut env, &mut |_, _| {});
                for name in ["x", "y", "f", "a"] {
                    let _ = calc.var_value(name, &mut env);
                    let _ = calc.funvalue(name, &[1.0, 0.0], &mut env);
                }
            }
        }
    }
}

const VOCAB: &[&str] = &[
    "x", "y", "a", "f", "g", "`c", "b`", "(", ")", ",", "=", ":", ";", "+", "-", "*", "/", "^",
    "$1", "$2", "$0", "0", "1", "2.5", ".5", "1e300", "{", "}", "if", "select", "sqrt", "max",
    "rand", "in", "PI", " ", "\n", "f(x)=", "x=", "$1=", "1/0", "0^", "-x^2",
];

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
        exercise(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn random_tokens(toks in proptest::collection::vec(proptest::sample::select(VOCAB), 0..60)) {
        exercise(&toks.concat());
    }
}

#[test]
fn deep_recursion_is_an_error_not_a_crash() {
    let mut calc = Calc::new(Host::Rcalc);
    let mut env = Channels(vec![]);
    calc.load(None, "f(x) = if(x, f(x - 1) + 1, 0); $1 = f(1e9)", &mut env)
        .unwrap();
    calc.advance();
    let err = calc.chanout(&mut env, &mut |_, _| {}).unwrap_err();
    assert!(err.message.contains("recursion too deep"), "{err}");
    // The calculator is usable again afterwards.
    calc.load(None, "$1 = 2", &mut env).unwrap();
    let mut got = Vec::new();
    calc.chanout(&mut env, &mut |n, v| got.push((n, v)))
        .unwrap();
    assert_eq!(got, vec![(1, 2.0)]);
}
