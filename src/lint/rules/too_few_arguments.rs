use crate::calc::library::{self, Core};
use crate::lint::{Context, Rule};
use crate::syntax::diag::Diagnostic;

pub const RULE: Rule = Rule {
    code: "CAL002",
    name: "too-few-arguments",
    summary: "a call that omits a parameter the body reads",
    doc: "
What: a call that passes fewer arguments than the function has parameters, where the body
uses a parameter that is not passed.

Why: Radiance accepts the call and stops with `NAME(): too few arguments` when the missing
parameter is first read; a parameter that is never read does no harm, so such calls are not
flagged.

Example:
    f(a,b) = a + b;
    x = f(1);          { b is read but not passed }
",
    check,
};

fn check(cx: &Context<'_>, out: &mut Vec<Diagnostic>) {
    cx.calls(&mut |e, func, args| {
        if let Some(d) = cx.last(&func.name).filter(|d| d.params.is_some()) {
            let ps = d.params.as_deref().unwrap_or(&[]);
            let used = crate::lint::walk_params(&d.body, ps);
            if let Some(missing) = ps
                .iter()
                .enumerate()
                .skip(args.len())
                .find(|(i, _)| used.contains(i))
            {
                out.push(Diagnostic::error(
                    RULE.code,
                    format!(
                        "{}(): too few arguments ({} given; `{}` is used)",
                        func.name,
                        args.len(),
                        missing.1.name
                    ),
                    e.span,
                ));
            }
        } else if cx.last(&func.name).is_none()
            && let Some(f) = library::find(&func.name)
            && args.len() < f.nargs
        {
            let n = f.nargs;
            let msg = if f.core == Core::If {
                "if(): the third argument is read whenever the condition is not positive".to_owned()
            } else {
                format!(
                    "{}(): too few arguments ({} given, {n} read)",
                    func.name,
                    args.len()
                )
            };
            let sev = if f.core == Core::If {
                Diagnostic::warning
            } else {
                Diagnostic::error
            };
            out.push(sev(RULE.code, msg, e.span));
        }
    });
}
