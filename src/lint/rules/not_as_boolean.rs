use crate::host::Host;
use crate::lint::{Context, Rule};
use crate::syntax::ast::{Expr, ExprKind};
use crate::syntax::diag::Diagnostic;

pub const RULE: Rule = Rule {
    code: "CAL012",
    name: "not-as-boolean",
    summary: "rayinit's `not()` (±1) used in arithmetic",
    doc: "
What: rayinit.cal's `not()` used as a number, in arithmetic.

Why: `not(a)` is `if(a, -1, 1)`: it gives -1 or 1, not 0 or 1 (in Radiance, true means
positive). `x * not(a)` flips the sign of x instead of zeroing it.

Example:
    y = x * not(inside(0, t, 1));
",
    check,
};

fn is_not(e: &Expr) -> bool {
    matches!(&e.kind, ExprKind::Call { func, .. } if func.name == "not")
}

fn check(cx: &Context<'_>, out: &mut Vec<Diagnostic>) {
    if cx.host != Host::Rtrace || cx.last("not").is_some() {
        return;
    }
    for (body, _) in cx.bodies() {
        body.walk(&mut |e| {
            if let ExprKind::Binary { lhs, rhs, .. } = &e.kind {
                for side in [lhs, rhs] {
                    if is_not(side) {
                        out.push(Diagnostic::warning(
                            RULE.code,
                            "not() gives -1 or 1, not 0 or 1; in arithmetic that is a sign, not a switch",
                            side.span,
                        ));
                    }
                }
            }
        });
    }
}
