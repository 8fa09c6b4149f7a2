use crate::calc::library;
use crate::lint::{Context, Rule};
use crate::syntax::diag::Diagnostic;

pub const RULE: Rule = Rule {
    code: "CAL003",
    name: "extra-arguments",
    summary: "arguments past the declared ones (ignored by Radiance)",
    doc: "
What: a call that passes more arguments than the function has parameters.

Why: Radiance ignores the extra arguments without a word, so `sin(x, 2)` is `sin(x)`. (A
material's function called with (x,y,z,omega) may declare three parameters: that is not a
call in the file, and not flagged.)

Example:
    y = atan2(dy, dx, 1);     { the 1 is ignored }
",
    check,
};

fn check(cx: &Context<'_>, out: &mut Vec<Diagnostic>) {
    cx.calls(&mut |_, func, args| {
        let declared = match cx.last(&func.name) {
            Some(d) => d.params.as_ref().map(Vec::len),
            None => library::find(&func.name)
                .filter(|f| !f.variadic)
                .map(|f| f.nargs),
        };
        if let Some(n) = declared
            && args.len() > n
        {
            out.push(Diagnostic::warning(
                RULE.code,
                format!(
                    "{}(): {} arguments given, {n} used; the rest are ignored",
                    func.name,
                    args.len()
                ),
                args[n].span.to(args[args.len() - 1].span),
            ));
        }
    });
}
