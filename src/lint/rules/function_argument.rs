use crate::lint::{Context, Rule};
use crate::syntax::ast::ExprKind;
use crate::syntax::diag::Diagnostic;

pub const RULE: Rule = Rule {
    code: "CAL013",
    name: "function-argument-not-a-name",
    summary: "an expression passed where the callee calls a function",
    doc: "
What: a call that passes an expression (a number, a sum, a call) where the function calls
that parameter as a function.

Why: a function argument must be a bare function name (or a parameter that holds one);
Radiance stops with `NAME(): argument not a function` when the call is evaluated.

Example:
    apply(f, x) = f(x);
    y = apply(sqrt(2), 3);     { apply(sqrt, 3) was meant }
",
    check,
};

fn check(cx: &Context<'_>, out: &mut Vec<Diagnostic>) {
    cx.calls(&mut |_, func, args| {
        for (k, a) in args.iter().enumerate() {
            if !matches!(a.kind, ExprKind::Name(_))
                && cx.calls_parameter(&func.name, k, &mut Vec::new())
            {
                out.push(
                    Diagnostic::error(
                        RULE.code,
                        format!("{}(): argument not a function", func.name),
                        a.span,
                    )
                    .with_note(format!(
                        "{}() calls its argument {} as a function: pass a function name",
                        func.name,
                        k + 1
                    )),
                );
            }
        }
    });
}
