use crate::diag::Diagnostic;
use crate::lint::{Context, Rule};

pub const RULE: Rule = Rule {
    code: "CAL006",
    name: "constant-redefined",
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
            if crate::lint::is_const(w[0]) {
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
    if cx.host == crate::lint::LintHost::Rcalc {
        for d in cx.definitions() {
            if d.name.name == "PI" {
                out.push(Diagnostic::warning(
                    RULE.code,
                    "PI: constant redefined",
                    d.name.span,
                ));
            }
        }
    }
}
