//! The parse-time rewrites and the optimiser, seen on the IR they leave (cal-language.md §3.3).

use crate::support;
use radcal::{Calc, ErrorMode, Host};

/// The IR of each output channel after loading `src` (as rcalc would, with folding unless
/// `fold` is false) and optimising.
fn ir(src: &str, fold: bool, mode: ErrorMode) -> Vec<String> {
    let mut c = Calc::new(Host::Rcalc);
    c.set_mode(mode);
    let mut features = c.features();
    features.rconst = fold;
    c.set_features(features);
    support::load(&mut c, None, src);
    if fold {
        c.optimize();
    }
    c.module()
        .outputs
        .iter()
        .map(|o| c.module().show(o.body))
        .collect()
}

fn folded(src: &str) -> Vec<String> {
    ir(src, true, ErrorMode::Source)
}

#[test]
fn numbers_are_folded_and_merged() {
    assert_eq!(folded("$1 = 2 + 3 * 4"), ["14"]);
    assert_eq!(
        folded("$1 = $1 * 0.1 * 3; $2 = ($1 * 0.1) * 3; $3 = 3 * $1 * 0.1"),
        [
            "($1 * 0.30000000000000004)",
            "($1 * 0.30000000000000004)",
            "(0.30000000000000004 * $1)"
        ]
    );
    assert_eq!(folded("$1 = 1 + $1 + 2 + $2 + 3"), ["(6 + $1 + $2)"]);
}

#[test]
fn divisions_by_numbers_become_products() {
    assert_eq!(folded("$1 = $1 / 4"), ["($1 * 0.25)"]);
    assert_eq!(ir("$1 = $1 / 4", false, ErrorMode::Source), ["($1 / 4)"]);
}

#[test]
fn subtractions_of_numbers_become_sums() {
    assert_eq!(
        folded("$1 = $1 - 2; $2 = 2 - $1"),
        ["($1 + (-2))", "(2 - $1)"]
    );
}

#[test]
fn zeros_and_ones() {
    assert_eq!(
        folded("$1 = $1 * 0; $2 = 0 * $2; $3 = 0 / $1"),
        ["0", "0", "0"]
    );
    assert_eq!(
        folded("$1 = 0 ^ $1; $2 = $2 ^ 0; $3 = 1 ^ $1; $4 = $1 ^ 1"),
        ["0", "1", "1", "$1"]
    );
    assert_eq!(folded("$1 = -(-$1); $2 = -(2)"), ["$1", "(-2)"]);
}

#[test]
fn constants_and_constant_calls_are_substituted() {
    assert_eq!(
        folded("k : 2; f(x) : x * 3; $1 = k * $1 + f(k) + sqrt(16)"),
        ["((2 * $1) + 10)"]
    );
    // A constant defined after its use is not substituted, and neither is an `=` variable.
    assert_eq!(folded("$1 = k * v; k : 2; v = 3"), ["(k * v)"]);
}

#[test]
fn nan_constants_count_as_zero_in_the_fast_math_build() {
    assert_eq!(ir("$1 = $1 ^ sqrt(-1)", true, ErrorMode::Ieee), ["1"]);
    assert_eq!(
        ir("$1 = $1 ^ sqrt(-1)", false, ErrorMode::Ieee),
        ["($1 ^ sqrt((-1)))"]
    );
}
