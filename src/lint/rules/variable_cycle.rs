use crate::lint::{Context, Rule, key};
use crate::syntax::diag::Diagnostic;
use std::collections::HashSet;

pub const RULE: Rule = Rule {
    code: "CAL008",
    name: "variable-cycle",
    summary: "`=` variables that depend on themselves (they read the previous value)",
    doc: "
What: `=` variables that depend on themselves, directly or through others.

Why: Radiance does not loop: a variable being computed reads its value from the previous
record or ray (0 at first). `s = s + $1` is a running sum, which may be meant; `a = b; b = a`
is 0 for ever.

Example:
    a = b + 1;  b = a + 1;
",
    check,
};

fn reaches(cx: &Context<'_>, from: &str, target: &str, seen: &mut HashSet<String>) -> bool {
    let Some(d) = cx.last(from).filter(|d| d.params.is_none()) else {
        return false;
    };
    for r in cx.variable_refs(d) {
        if r == target || (seen.insert(r.clone()) && reaches(cx, &r, target, seen)) {
            return true;
        }
    }
    false
}

fn check(cx: &Context<'_>, out: &mut Vec<Diagnostic>) {
    for d in cx
        .definitions()
        .filter(|d| d.params.is_none() && !crate::lint::is_const(d))
    {
        let name = key(&d.name.name);
        if cx.last(&name).is_some_and(|l| !std::ptr::eq(l, d)) {
            continue;
        }
        if reaches(cx, &name, &name, &mut HashSet::new()) {
            out.push(Diagnostic::warning(
                RULE.code,
                format!("{}: depends on itself; it reads its value from the previous evaluation (0 at first)", d.name.name),
                d.name.span,
            ));
        }
    }
}
