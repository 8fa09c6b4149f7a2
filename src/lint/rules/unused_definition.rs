use crate::ast::Stmt;
use crate::diag::Diagnostic;
use crate::lint::{Context, Rule, key, references};
use std::collections::HashSet;

pub const RULE: Rule = Rule {
    code: "CAL011",
    name: "unused-definition",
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
    let mut live: HashSet<String> = HashSet::new();
    let mut work: Vec<String> = vec!["cond".to_owned()];
    for s in &cx.program.stmts {
        if let Stmt::Chan(c) = s {
            work.extend(references(&c.body, &[]).into_iter().map(key));
        }
    }
    while let Some(n) = work.pop() {
        if !live.insert(n.clone()) {
            continue;
        }
        for d in cx.defs.get(&n).into_iter().flatten() {
            work.extend(
                references(&d.body, d.params.as_deref().unwrap_or(&[]))
                    .into_iter()
                    .map(key),
            );
        }
    }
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
