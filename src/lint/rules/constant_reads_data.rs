use crate::lint::{Context, Rule, key};
use crate::syntax::ast::ExprKind;
use crate::syntax::diag::Diagnostic;
use std::collections::HashSet;

pub const RULE: Rule = Rule {
    code: "CAL005",
    name: "constant-reads-data",
    summary: "a `:` constant reading `$N` or what the host sets per record, ray or pixel (frozen at first use)",
    doc: "
What: a `:` constant whose value depends on `$N`, or on what the host sets anew for each
record, ray or pixel (rtrace's Dx, Nx, Rdot, A1..., arg(); rcalc's recno, outno, in();
pcomb's x, y, ri()...; rcomb's r, c, ci()) -- directly or through the variables it reads.

Why: a constant is computed once, at its first use, and frozen for the rest of the run: every
record or ray after the first sees the first one's value (rtrace stops with `ray parameter used
in constant expression` when it can tell at parse time). Use `=`.

Example:
    c : Dz*2;          { frozen at the first ray }
",
    check,
};

fn reads_data(cx: &Context<'_>, name: &str, seen: &mut HashSet<String>) -> Option<String> {
    if !seen.insert(key(name)) {
        return None;
    }
    let d = cx.last(name)?;
    let params = d.params.as_deref().unwrap_or(&[]);
    let mut found = None;
    d.body.walk(&mut |e| {
        if found.is_some() {
            return;
        }
        match &e.kind {
            ExprKind::Chan(n) if cx.host.has_channels() => found = Some(format!("${n}")),
            ExprKind::Call { func, .. }
                if cx.last(&func.name).is_none()
                    && cx.host.data_functions().contains(&func.name.as_str()) =>
            {
                found = Some(format!("{}()", func.name));
            }
            ExprKind::Name(n)
                if !params.iter().any(|p| &p.name == n)
                    && cx.last(n).is_none()
                    && cx.host.data_variables().contains(&n.as_str()) =>
            {
                found = Some(n.clone());
            }
            _ => {}
        }
    });
    if found.is_some() {
        return found;
    }
    for r in crate::lint::references(&d.body, params) {
        if cx.last(r).is_some()
            && let Some(f) = reads_data(cx, r, seen)
        {
            return Some(format!("{f} (through {r})"));
        }
    }
    None
}

fn check(cx: &Context<'_>, out: &mut Vec<Diagnostic>) {
    for d in cx.definitions().filter(|d| crate::lint::is_const(d)) {
        let mut seen = HashSet::new();
        seen.insert(String::new());
        let params = d.params.as_deref().unwrap_or(&[]);
        let mut found = None;
        d.body.walk(&mut |e| {
            if found.is_none()
                && let ExprKind::Chan(n) = &e.kind
                && cx.host.has_channels()
            {
                found = Some(format!("${n}"));
            }
        });
        if found.is_none() {
            found = reads_data(cx, &d.name.name, &mut seen);
        }
        if found.is_none() {
            for r in crate::lint::references(&d.body, params) {
                if cx.last(r).is_none() && cx.host.data_variables().contains(&r) {
                    found = Some(r.to_owned());
                    break;
                }
            }
        }
        if let Some(what) = found {
            out.push(Diagnostic::warning(
                RULE.code,
                format!(
                    "{}: a constant that reads {what} is frozen at its first use; use `=`",
                    d.name.name
                ),
                d.name.span,
            ));
        }
    }
}
