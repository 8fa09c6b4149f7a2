use crate::lint::{Context, Rule};
use crate::syntax::ast::ExprKind;
use crate::syntax::diag::Diagnostic;

pub const RULE: Rule = Rule {
    code: "CAL001",
    name: "undefined-name",
    summary: "a name neither the file, the host nor the library defines",
    doc: "
What: a variable or function that neither the file, the host (see --host) nor the library
defines, or a function name used as a variable (and the other way round).

Why: Radiance stops with `NAME: undefined variable` or `NAME(): undefined function` -- but only
when the expression is first evaluated, which in rtrace can be hours into a rendering.

Example:
    brtd(x,y,z) = exp(-x/alpah);    { alpah: undefined variable }
",
    check,
};

fn check(cx: &Context<'_>, out: &mut Vec<Diagnostic>) {
    for (body, params) in cx.bodies() {
        let is_param = |n: &str| params.iter().any(|p| p.name == n);
        // A bare name given as an argument that the callee calls is a function passed to it
        // (`sum(f, n)` calling `f(n)`).
        let mut passed = std::collections::HashSet::new();
        body.walk(&mut |e| {
            if let ExprKind::Call { func, args } = &e.kind {
                for (k, a) in args.iter().enumerate() {
                    if matches!(a.kind, ExprKind::Name(_))
                        && cx.calls_parameter(&func.name, k, &mut Vec::new())
                    {
                        passed.insert(a.span.start);
                    }
                }
            }
        });
        body.walk(&mut |e| match &e.kind {
            ExprKind::Name(n)
                if passed.contains(&e.span.start) && !is_param(n) && !cx.function_exists(n) =>
            {
                out.push(Diagnostic::error(
                    RULE.code,
                    format!("{n}(): undefined function (passed as a function argument)"),
                    e.span,
                ));
            }
            ExprKind::Name(_) if passed.contains(&e.span.start) => {}
            ExprKind::Name(n) if !is_param(n) && !cx.variable_exists(n) => {
                let what = if cx.function_exists(n) {
                    "is a function, used as a variable"
                } else {
                    "undefined variable"
                };
                out.push(Diagnostic::error(RULE.code, format!("{n}: {what}"), e.span));
            }
            ExprKind::Call { func, .. }
                if !is_param(&func.name) && !cx.function_exists(&func.name) =>
            {
                let what = if cx.variable_exists(&func.name) {
                    "is a variable, called as a function"
                } else {
                    "undefined function"
                };
                out.push(Diagnostic::error(
                    RULE.code,
                    format!("{}(): {what}", func.name),
                    func.span,
                ));
            }
            _ => {}
        });
    }
}
