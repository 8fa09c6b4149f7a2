use crate::lint::{Context, Rule};
use crate::syntax::ast::{BinOp, ExprKind};
use crate::syntax::diag::Diagnostic;

pub const RULE: Rule = Rule {
    code: "CAL010",
    name: "negated-power",
    summary: "`-x^2`, which Radiance reads as `(-x)^2`",
    doc: "
What: a power whose base is negated, like `-x^2`.

Why: in Radiance the unary minus binds tighter than `^`: `-x^2` is `(-x)^2`, which is x
squared, so `exp(-x^2)` grows instead of decaying. Write `-(x^2)` or `(-x)^2`, whichever is
meant.

Example:
    g = exp(-x^2/s);      { is exp(x^2/s) }
",
    check,
};

fn check(cx: &Context<'_>, out: &mut Vec<Diagnostic>) {
    for (body, _) in cx.bodies() {
        body.walk(&mut |e| {
            // `(-x)^2` says what it means; only a bare `-x^2` is flagged.
            if let ExprKind::Binary { op: BinOp::Pow, lhs, .. } = &e.kind
                && let ExprKind::Neg(base) = &lhs.kind
                && e.span.start == lhs.span.start
            {
                out.push(
                    Diagnostic::warning(
                        RULE.code,
                        format!("`-{base} ^ ...` is `(-{base}) ^ ...` in Radiance, not `-({base} ^ ...)`"),
                        e.span,
                    )
                    .with_note("write -(x^2) for the negated power, or (-x)^2 to keep this meaning"),
                );
            }
        });
    }
}
