use crate::lint::{Context, Rule};
use crate::syntax::diag::Diagnostic;

pub const RULE: Rule = Rule {
    code: "CAL006",
    name: "constant-redefined",
    summary: "a `:` name defined again",
    doc: "
What: a name defined again after a `:` definition (or rcalc's constant PI redefined).

Why: references parsed before the new definition already hold the old constant's value
(constants are substituted while the file is read), so the file means different things in
different places; Radiance warns `NAME: constant redefined`.

Example:
    k : 2;  y = k*x;  k : 3;     { y still uses 2 }
",
    check,
};

fn check(cx: &Context<'_>, out: &mut Vec<Diagnostic>) {
    for defs in cx.defs.values() {
        for w in defs.windows(2) {
            // Radiance compares the expressions (`epcmp`): the same one again is no change.
            let same = w[0].kind == w[1].kind
                && w[0].params.as_ref().map(Vec::len) == w[1].params.as_ref().map(Vec::len)
                && w[0].body.without_spans() == w[1].body.without_spans();
            if crate::lint::is_const(w[0]) && !same {
                out.push(
                    Diagnostic::warning(
                        RULE.code,
                        format!("{}: constant redefined", w[1].name.name),
                        w[1].name.span,
                    )
                    .with_label(w[0].name.span, "the constant is defined here"),
                );
            }
        }
    }
    // rcalc sets PI before it reads its files. rtrace's PI (rayinit.cal) is global, and a
    // function file defines its own in its context; pcomb sets PI after loading its files.
    if cx.host == crate::host::Host::Rcalc {
        for d in cx.definitions() {
            let pi = matches!(d.body.kind, crate::syntax::ast::ExprKind::Num(x)
                if (x / std::f64::consts::PI - 1.0).abs() <= 1e-12);
            if d.name.name == "PI" && !(pi && crate::lint::is_const(d)) {
                out.push(Diagnostic::warning(
                    RULE.code,
                    "PI: constant redefined",
                    d.name.span,
                ));
            }
        }
    }
}
