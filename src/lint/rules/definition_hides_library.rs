use crate::lint::{Context, Rule, library_nargs};
use crate::syntax::diag::Diagnostic;

pub const RULE: Rule = Rule {
    code: "CAL007",
    name: "definition-hides-library",
    summary: "a function named like a library function",
    doc: "
What: a function definition named like a library function (sin, exp, if, select, ...).

Why: the definition replaces the library function everywhere, in other files too, since
bindings are dynamic: `sin(x) = x` changes every `sin` of the run.

Example:
    exp(x) = 1 + x;
",
    check,
};

fn check(cx: &Context<'_>, out: &mut Vec<Diagnostic>) {
    for d in cx.definitions().filter(|d| d.params.is_some()) {
        if library_nargs(&d.name.name).is_some() {
            out.push(Diagnostic::warning(
                RULE.code,
                format!("{}: definition hides library function", d.name.name),
                d.name.span,
            ));
        }
    }
}
