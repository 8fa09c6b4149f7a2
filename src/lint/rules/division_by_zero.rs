use crate::lint::{Context, Rule};
use crate::syntax::ast::{BinOp, ExprKind};
use crate::syntax::diag::Diagnostic;

pub const RULE: Rule = Rule {
    code: "CAL009",
    name: "division-by-zero",
    summary: "a division by a literal zero",
    doc: "
What: a division by a literal zero.

Why: with constant folding (rcalc, rtrace) Radiance stops at once with `divide by zero
constant`; without it, every evaluation warns `Division by zero` and gives 0.

Example:
    y = x / 0;
",
    check,
};

fn zero(e: &crate::syntax::ast::Expr) -> bool {
    match &e.kind {
        ExprKind::Num(x) => *x == 0.0,
        ExprKind::Neg(inner) => zero(inner),
        _ => false,
    }
}

fn check(cx: &Context<'_>, out: &mut Vec<Diagnostic>) {
    for (body, _) in cx.bodies() {
        body.walk(&mut |e| {
            if let ExprKind::Binary {
                op: BinOp::Div,
                rhs,
                ..
            } = &e.kind
                && zero(rhs)
            {
                out.push(Diagnostic::error(RULE.code, "division by zero", rhs.span));
            }
        });
    }
}
