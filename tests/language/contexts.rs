//! Contexts (the backquote), as rtrace uses them for each function file: definitions go into
//! the file's context, references bind at parse time to the most qualified name that exists.

use radcal::calc::env::Channels;
use radcal::{Calc, Host};

fn calc() -> (Calc, Channels) {
    (Calc::new(Host::Rtrace), Channels(vec![]))
}

#[test]
fn references_bind_to_what_exists_when_parsed() {
    let (mut c, mut env) = calc();
    c.load(None, "sq(x) = x*x;", &mut env).unwrap();
    c.set_context("`cb");
    c.load(
        Some("cb.cal"),
        "v1 = sq(2); sq(x) = 100; v2 = sq(1);",
        &mut env,
    )
    .unwrap();
    assert_eq!(c.var_value("v1", &mut env).unwrap(), 4.0);
    assert_eq!(c.var_value("v2", &mut env).unwrap(), 100.0);
    c.set_context("");
    assert_eq!(c.var_value("v1`cb", &mut env).unwrap(), 4.0);
    assert!(
        c.var_value("v1", &mut env).is_err(),
        "v1 lives in the context `cb"
    );
}

#[test]
fn explicit_local_and_global_names() {
    let (mut c, mut env) = calc();
    c.load(None, "x = 1;", &mut env).unwrap();
    c.set_context("`f");
    c.load(None, "x = 2; a = x; b = x`; d = `x;", &mut env)
        .unwrap();
    assert_eq!(c.var_value("a", &mut env).unwrap(), 2.0);
    assert_eq!(c.var_value("b", &mut env).unwrap(), 1.0);
    assert_eq!(c.var_value("d", &mut env).unwrap(), 2.0);
    assert_eq!(c.qualname("y", 0).as_deref(), Some("y`f"));
    assert_eq!(c.qualname("y", 1).as_deref(), Some("y"));
    assert_eq!(c.qualname("y", 2), None);
    assert_eq!(c.qualname("`y", 1), None);
    assert_eq!(c.qualname("y`", 0).as_deref(), Some("y"));
}

#[test]
fn nested_contexts_fall_back_level_by_level() {
    let (mut c, mut env) = calc();
    c.set_context("`b`a");
    assert_eq!(c.qualname("z", 0).as_deref(), Some("z`b`a"));
    assert_eq!(c.qualname("z", 1).as_deref(), Some("z`a"));
    assert_eq!(c.qualname("z", 2).as_deref(), Some("z"));
    c.set_context("`a");
    c.load(None, "z = 5;", &mut env).unwrap();
    c.set_context("`b`a");
    c.load(None, "w = z * 2;", &mut env).unwrap();
    assert_eq!(c.var_value("w", &mut env).unwrap(), 10.0);
}

#[test]
fn library_names_stay_global() {
    let (mut c, mut env) = calc();
    c.set_context("`m");
    // `sqrt(16)` alone would be folded away at parse time, taking its reference with it.
    c.load(None, "t = 16; y = sqrt(t);", &mut env).unwrap();
    c.set_context("");
    assert!(c.referenced("sqrt"));
    assert!(!c.referenced("sqrt`m"));
    assert_eq!(c.var_value("y`m", &mut env).unwrap(), 4.0);
}
