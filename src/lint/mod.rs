//! `radcal lint`: the syntax errors of a `.cal` file (all of them, the parser recovers at `;`),
//! then semantic rules, each in its own file under `rules/` with its code and its
//! What / Why / Example documentation (`radcal lint --explain CODE`).
//!
//! The rules read the syntax tree statically: nothing is evaluated, so a file that would stop
//! Radiance at its first error is still checked to the end.

pub mod material;
pub mod rules;
pub mod scene;

use crate::calc::library;
use crate::host::Host;
use crate::syntax::ast::{Def, DefKind, Expr, ExprKind, Program, Stmt};
use crate::syntax::diag::{Diagnostic, Severity};
use crate::syntax::names::truncate;
use crate::syntax::parser;
use crate::syntax::span::LineIndex;
use crate::util::json;
use std::collections::{HashMap, HashSet};

/// How lint runs.
#[derive(Debug, Clone, Default)]
pub struct Settings {
    /// The host the file is written for (what names it defines, what it supports).
    pub host: Host,
    /// Report the syntax errors only, without running the rules.
    pub syntax_only: bool,
    /// Sources loaded with the file (rcalc's `-f FILE` and `-e EXPR`): their definitions
    /// exist and their references count as uses; their own findings are not reported.
    pub context: Vec<String>,
}

/// What the sources loaded with a file define and read.
#[derive(Debug, Clone, Default)]
pub struct Outer {
    /// The variables they define (names as Radiance keeps them).
    pub variables: HashSet<String>,
    /// The functions they define.
    pub functions: HashSet<String>,
    /// Names the outer sources read (so the file's definitions they use are used).
    pub uses: HashSet<String>,
}

impl Outer {
    /// Collects the definitions and references of `sources`.
    pub fn new<S: AsRef<str>>(sources: &[S]) -> Outer {
        let mut o = Outer::default();
        for src in sources {
            let parsed = parser::parse(src.as_ref());
            for s in &parsed.program.stmts {
                let (body, params) = match s {
                    Stmt::Def(d) => {
                        let set = if d.params.is_some() {
                            &mut o.functions
                        } else {
                            &mut o.variables
                        };
                        set.insert(key(&d.name.name));
                        (&d.body, d.params.as_deref().unwrap_or(&[]))
                    }
                    Stmt::Chan(c) => (&c.body, &[][..]),
                };
                o.uses.extend(references(body, params).into_iter().map(key));
            }
        }
        o
    }
}

/// A rule: its code, its name and summary, its documentation, and its check.
pub struct Rule {
    /// The stable code findings carry (`CAL001` ...).
    pub code: &'static str,
    /// What it flags, as a kebab-case name.
    pub name: &'static str,
    /// What it flags, in a line of Markdown: the README's table of rules says the same (a
    /// test checks it).
    pub summary: &'static str,
    /// What / Why / Example.
    pub doc: &'static str,
    /// Adds the rule's findings in a file to the list.
    pub check: fn(&Context<'_>, &mut Vec<Diagnostic>),
}

/// What the rules see of a file.
pub struct Context<'a> {
    /// The file's text.
    pub src: &'a str,
    /// Its syntax tree (the statements that parsed).
    pub program: &'a Program,
    /// The host it is written for.
    pub host: Host,
    /// Definitions by name (as Radiance keeps it, cut at 127 characters), in order.
    pub defs: HashMap<String, Vec<&'a Def>>,
    /// Whether the file assigns output channels (`$N = ...`): then it is a whole program.
    pub has_outputs: bool,
    /// What the sources loaded with the file define and read.
    pub outer: Outer,
}

impl<'a> Context<'a> {
    pub(crate) fn new(src: &'a str, program: &'a Program, host: Host) -> Context<'a> {
        let mut defs: HashMap<String, Vec<&Def>> = HashMap::new();
        let mut has_outputs = false;
        for s in &program.stmts {
            match s {
                Stmt::Def(d) => defs.entry(key(&d.name.name)).or_default().push(d),
                Stmt::Chan(_) => has_outputs = true,
            }
        }
        Context {
            src,
            program,
            host,
            defs,
            has_outputs,
            outer: Outer::default(),
        }
    }

    /// The context with the definitions and uses of the sources loaded with the file.
    pub fn with_outer(mut self, outer: Outer) -> Context<'a> {
        self.outer = outer;
        self
    }

    /// The definitions of the file, in order.
    pub fn definitions(&self) -> impl Iterator<Item = &'a Def> + '_ {
        self.program
            .stmts
            .iter()
            .filter_map(|s| if let Stmt::Def(d) = s { Some(d) } else { None })
    }

    /// Every expression of the file with the parameters in scope there.
    pub fn bodies(&self) -> impl Iterator<Item = (&'a Expr, &'a [crate::syntax::ast::Ident])> + '_ {
        self.program.stmts.iter().map(|s| match s {
            Stmt::Def(d) => (&d.body, d.params.as_deref().unwrap_or(&[])),
            Stmt::Chan(c) => (&c.body, &[][..]),
        })
    }

    /// Every call of the file to something other than a parameter, as `(call, name, args)`.
    pub fn calls(&self, f: &mut impl FnMut(&'a Expr, &'a crate::syntax::ast::Ident, &'a [Expr])) {
        for (body, params) in self.bodies() {
            body.walk(&mut |e| {
                if let ExprKind::Call { func, args } = &e.kind
                    && !params.iter().any(|p| p.name == func.name)
                {
                    f(e, func, args);
                }
            });
        }
    }

    /// The last definition of a name in the file (the one in force once it is loaded).
    pub fn last(&self, name: &str) -> Option<&'a Def> {
        self.defs.get(&key(name)).and_then(|v| v.last().copied())
    }

    /// Whether `name` is a variable the file or the host defines.
    pub fn variable_exists(&self, name: &str) -> bool {
        let k = key(name);
        self.defs
            .get(&k)
            .is_some_and(|v| v.iter().any(|d| d.params.is_none()))
            || self.host.variables().contains(&k.as_str())
            || self.outer.variables.contains(&k)
    }

    /// Whether `name` is a function the file, the host or the library defines.
    pub fn function_exists(&self, name: &str) -> bool {
        let k = key(name);
        self.defs
            .get(&k)
            .is_some_and(|v| v.iter().any(|d| d.params.is_some()))
            || self.host.functions().contains(&k.as_str())
            || library_nargs(&k).is_some()
            || self.outer.functions.contains(&k)
    }

    /// 1-based line and column of a byte offset.
    pub fn position(&self, offset: usize) -> (usize, usize) {
        LineIndex::new(self.src).line_col(offset)
    }
}

/// A name as Radiance compares it: cut at 127 characters, context marks at the ends dropped.
pub(crate) fn key(name: &str) -> String {
    truncate(name)
        .trim_matches(crate::syntax::names::CNTXMARK)
        .to_owned()
}

/// Declared arity of a core library function (`None` if it is not one).
pub(crate) fn library_nargs(name: &str) -> Option<usize> {
    library::find(name).map(|f| f.nargs)
}

/// Names a tree reads as values or calls (parameters excluded).
pub(crate) fn references<'a>(e: &'a Expr, params: &[crate::syntax::ast::Ident]) -> Vec<&'a str> {
    let is_param = |n: &str| params.iter().any(|p| p.name == n);
    let mut out = Vec::new();
    e.walk(&mut |x| match &x.kind {
        ExprKind::Name(n) if !is_param(n) => out.push(n.as_str()),
        ExprKind::Call { func, .. } if !is_param(&func.name) => out.push(func.name.as_str()),
        _ => {}
    });
    out
}

/// All syntax errors of `src`, then (unless `syntax_only`) what the rules find, in source
/// order.
pub fn check(src: &str, settings: &Settings) -> Vec<Diagnostic> {
    let parsed = parser::parse(src);
    let mut out = parsed.errors.clone();
    if !settings.syntax_only {
        let cx = Context::new(src, &parsed.program, settings.host)
            .with_outer(Outer::new(&settings.context));
        for r in rules::ALL {
            (r.check)(&cx, &mut out);
        }
    }
    out.sort_by_key(|d| (d.span.start, d.code));
    out
}

/// The documentation of a rule, by code or name.
pub fn explain(code: &str) -> Option<String> {
    let r = rules::ALL
        .iter()
        .find(|r| r.code.eq_ignore_ascii_case(code) || r.name == code)?;
    Some(format!("{} ({})\n\n{}\n", r.code, r.name, r.doc.trim()))
}

/// Whether any finding is an error.
pub fn has_errors(diags: &[Diagnostic]) -> bool {
    diags.iter().any(|d| d.severity == Severity::Error)
}

/// The findings of one file as JSON objects (`code`, `severity`, `message`, `file`, `line`,
/// `column`, `end_line`, `end_column`), for [`to_json`].
pub fn json_objects(file: &str, src: &str, diags: &[Diagnostic]) -> Vec<String> {
    let index = LineIndex::new(src);
    diags
        .iter()
        .map(|d| {
            let ((l, c), (el, ec)) = d.position(&index);
            format!(
                "{{\"code\":{},\"severity\":{},\"message\":{},\"file\":{},\"line\":{l},\"column\":{c},\"end_line\":{el},\"end_column\":{ec}}}",
                json::string(d.code),
                json::string(d.severity.as_str()),
                json::string(&d.message),
                json::string(file)
            )
        })
        .collect()
}

/// A JSON array of objects.
pub fn to_json(objects: &[String]) -> String {
    if objects.is_empty() {
        return "[]\n".to_owned();
    }
    format!("[\n  {}\n]\n", objects.join(",\n  "))
}

/// The rules' helpers that follow the file's definitions.
impl<'a> Context<'a> {
    /// The names a definition's body reads, resolved to variables of the file, for the rules that
    /// follow variables.
    pub(crate) fn variable_refs(&self, d: &'a Def) -> HashSet<String> {
        let params = d.params.as_deref().unwrap_or(&[]);
        let mut out = HashSet::new();
        d.body.walk(&mut |x| {
            if let ExprKind::Name(n) = &x.kind
                && !params.iter().any(|p| &p.name == n)
                && self.last(n).is_some_and(|d| d.params.is_none())
            {
                out.insert(key(n));
            }
        });
        out
    }

    /// The names reachable from `seeds` through the file's own definitions (the seeds included).
    pub(crate) fn reachable(&self, seeds: impl IntoIterator<Item = String>) -> HashSet<String> {
        let mut seen = HashSet::new();
        let mut work: Vec<String> = seeds.into_iter().collect();
        while let Some(n) = work.pop() {
            if !seen.insert(n.clone()) {
                continue;
            }
            for d in self.defs.get(&n).into_iter().flatten() {
                work.extend(
                    references(&d.body, d.params.as_deref().unwrap_or(&[]))
                        .into_iter()
                        .map(key),
                );
            }
        }
        seen
    }

    /// Whether parameter `k` of the file's function `f` is called as a function: in its body,
    /// or by a function it passes the parameter on to.
    pub(crate) fn calls_parameter(
        &self,
        f: &str,
        k: usize,
        seen: &mut Vec<(String, usize)>,
    ) -> bool {
        let key = (f.to_owned(), k);
        if seen.contains(&key) {
            return false;
        }
        seen.push(key);
        let Some(d) = self.last(f) else { return false };
        let Some(p) = d.params.as_deref().and_then(|ps| ps.get(k)) else {
            return false;
        };
        let mut called = false;
        d.body.walk(&mut |e| {
            if let ExprKind::Call { func, args } = &e.kind {
                if func.name == p.name {
                    called = true;
                }
                for (j, a) in args.iter().enumerate() {
                    if matches!(&a.kind, ExprKind::Name(n) if *n == p.name)
                        && self.calls_parameter(&func.name, j, seen)
                    {
                        called = true;
                    }
                }
            }
        });
        called
    }
}

/// Whether a definition is a `:` constant.
pub(crate) fn is_const(d: &Def) -> bool {
    d.kind == DefKind::Const
}

/// Indices of the parameters a function body reads.
pub(crate) fn walk_params(body: &Expr, params: &[crate::syntax::ast::Ident]) -> HashSet<usize> {
    let mut used = HashSet::new();
    body.walk(&mut |e| {
        let n = match &e.kind {
            ExprKind::Name(n) => n,
            ExprKind::Call { func, .. } => &func.name,
            _ => return,
        };
        if let Some(i) = params.iter().position(|p| &p.name == n) {
            used.insert(i);
        }
    });
    used
}
