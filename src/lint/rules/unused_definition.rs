use crate::lint::{Context, Rule, key, references};
use crate::syntax::ast::Stmt;
use crate::syntax::diag::Diagnostic;

pub const RULE: Rule = Rule {
    code: "CAL011",
    name: "unused-definition",
    summary: "in a file with outputs, a definition no output reaches",
    doc: "
What: in a file that computes outputs (`$N = ...`), a definition that no output (nor `cond`)
reaches.

Why: it is dead code, or a misspelt name somewhere else. (A library file, with no outputs, is
not checked: its definitions are for others.)

Example:
    $1 = phong(x);  phomg(x) = x^2;
",
    check,
};

fn check(cx: &Context<'_>, out: &mut Vec<Diagnostic>) {
    if !cx.has_outputs {
        return;
    }
    let mut seeds = vec!["cond".to_owned()];
    seeds.extend(cx.outer.uses.iter().cloned());
    for s in &cx.program.stmts {
        if let Stmt::Chan(c) = s {
            seeds.extend(references(&c.body, &[]).into_iter().map(key));
        }
    }
    let live = cx.reachable(seeds);
    for d in cx.definitions() {
        if !live.contains(&key(&d.name.name)) {
            out.push(Diagnostic::warning(
                RULE.code,
                format!("{}: defined but never used", d.name.name),
                d.name.span,
            ));
        }
    }
}
