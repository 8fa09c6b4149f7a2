use crate::lint::{Context, Rule};
use crate::syntax::ast::ExprKind;
use crate::syntax::diag::Diagnostic;
use crate::syntax::names::MAX_NAME;

pub const RULE: Rule = Rule {
    code: "CAL004",
    name: "long-name",
    summary: "a name over 127 characters (Radiance cuts it)",
    doc: "
What: a name longer than 127 characters.

Why: Radiance silently keeps only the first 127 characters, so two long names that share them
are the same variable.

Example:
    a_very_long_name_... (128 characters) = 1;
",
    check,
};

fn check(cx: &Context<'_>, out: &mut Vec<Diagnostic>) {
    let mut flag = |name: &str, span| {
        if name.chars().count() > MAX_NAME {
            out.push(Diagnostic::warning(
                RULE.code,
                format!(
                    "name of {} characters: Radiance keeps the first {MAX_NAME}",
                    name.chars().count()
                ),
                span,
            ));
        }
    };
    for d in cx.definitions() {
        flag(&d.name.name, d.name.span);
    }
    for (body, _) in cx.bodies() {
        body.walk(&mut |e| match &e.kind {
            ExprKind::Name(n) => flag(n, e.span),
            ExprKind::Call { func, .. } => flag(&func.name, func.span),
            _ => {}
        });
    }
}
