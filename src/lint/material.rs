//! `radcal lint --material FILE.rad`: the checks that need the material that loads a `.cal`
//! file: the functions it names, the real arguments it gives, what Radiance does with the
//! result (cal-language.md §6).

use super::{Context, LintHost, Settings, key};
use crate::ast::{ExprKind, Stmt};
use crate::diag::Diagnostic;
use crate::span::Span;
use std::path::{Path, PathBuf};

/// The code of every material check.
pub const MATERIAL: &str = "CAL100";

/// One primitive of a scene file: `modifier type name`, then the string, integer and real
/// arguments, each list preceded by its count.
#[derive(Debug, Clone, PartialEq)]
pub struct Primitive {
    pub modifier: String,
    pub ptype: String,
    pub name: String,
    pub sargs: Vec<String>,
    pub reals: Vec<f64>,
    /// Where the primitive starts in the scene file.
    pub span: Span,
}

/// Splits a scene file into words with their offsets (`#` comments and `!` command lines
/// dropped).
fn words(text: &str) -> Vec<(usize, &str)> {
    let mut out = Vec::new();
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let body = line.split('#').next().unwrap_or("");
        if !body.trim_start().starts_with('!') {
            let mut at = 0;
            for w in body.split_whitespace() {
                let pos = body[at..].find(w).map_or(at, |p| p + at);
                out.push((offset + pos, w));
                at = pos + w.len();
            }
        }
        offset += line.len();
    }
    out
}

/// Reads the primitives of a scene file; an error names the offset where it went wrong.
pub fn parse_scene(text: &str) -> Result<Vec<Primitive>, (usize, String)> {
    let w = words(text);
    let mut i = 0;
    let mut out = Vec::new();
    let count = |i: usize| -> Result<usize, (usize, String)> {
        let (at, s) = w.get(i).ok_or((
            text.len(),
            "the scene file ends inside a primitive".to_owned(),
        ))?;
        s.parse::<usize>()
            .map_err(|_| (*at, format!("`{s}` is not an argument count")))
    };
    while i < w.len() {
        if w.len() < i + 3 {
            return Err((
                w[i].0,
                "a primitive needs a modifier, a type and a name".into(),
            ));
        }
        let (start, modifier) = w[i];
        let (ptype, name) = (w[i + 1].1, w[i + 2].1);
        i += 3;
        let ns = count(i)?;
        let sargs: Vec<String> = w
            .iter()
            .skip(i + 1)
            .take(ns)
            .map(|x| x.1.to_owned())
            .collect();
        if sargs.len() < ns {
            return Err((
                text.len(),
                format!("{ptype} {name}: fewer string arguments than {ns}"),
            ));
        }
        i += 1 + ns;
        let ni = count(i)?;
        i += 1 + ni;
        let nr = count(i)?;
        let mut reals = Vec::with_capacity(nr);
        for k in 0..nr {
            let (at, s) = w
                .get(i + 1 + k)
                .ok_or((text.len(), format!("{ptype} {name}: fewer reals than {nr}")))?;
            reals.push(
                s.parse::<f64>()
                    .map_err(|_| (*at, format!("`{s}` is not a number")))?,
            );
        }
        i += 1 + nr;
        let end = w.get(i - 1).map_or(start, |x| x.0 + x.1.len());
        out.push(Primitive {
            modifier: modifier.to_owned(),
            ptype: ptype.to_owned(),
            name: name.to_owned(),
            sargs,
            reals,
            span: Span::new(start, end),
        });
    }
    Ok(out)
}

/// What a material type does with its strings: the function names, the file.
struct Uses<'a> {
    functions: Vec<&'a str>,
    file: Option<&'a str>,
    /// Arguments the host passes to each function (the light direction and the solid angle).
    args: usize,
    /// Real arguments Radiance multiplies the function's result by, as `(An, meaning)`.
    multiplied: &'static [(&'static str, &'static str)],
}

fn uses(p: &Primitive) -> Option<Uses<'_>> {
    let s = &p.sargs;
    let get = |k: usize| s.get(k).map(String::as_str);
    match p.ptype.as_str() {
        "plasfunc" | "metfunc" => Some(Uses {
            functions: get(0).into_iter().collect(),
            file: get(1),
            args: 4,
            multiplied: &[("A4", "rspec")],
        }),
        "transfunc" => Some(Uses {
            functions: get(0).into_iter().collect(),
            file: get(1),
            args: 4,
            multiplied: &[("A4", "1 - rspec"), ("A5", "trans"), ("A6", "tspec")],
        }),
        "BRTDfunc" => Some(Uses {
            functions: (6..9).filter_map(get).filter(|f| *f != "0").collect(),
            file: get(9),
            args: 4,
            multiplied: &[],
        }),
        "colorfunc" | "texfunc" => Some(Uses {
            functions: Vec::new(),
            file: get(3),
            args: 0,
            multiplied: &[],
        }),
        "brightfunc" => Some(Uses {
            functions: Vec::new(),
            file: get(1),
            args: 0,
            multiplied: &[],
        }),
        _ => None,
    }
}

/// Where Radiance would find a function file: next to the scene file, then along RAYPATH.
fn find(file: &str, scene: &Path, raypath: Option<&str>) -> Option<PathBuf> {
    let near = scene.parent().unwrap_or(Path::new(".")).join(file);
    if near.is_file() {
        return Some(near);
    }
    crate::rcalc::find_file(file, raypath)
}

/// Findings for the scene file and for each function file it names, as `(file, text, found)`.
pub type Report = Vec<(String, String, Vec<Diagnostic>)>;

/// Checks the materials of a scene file and the `.cal` files they load.
pub fn check_material(scene: &Path, text: &str, raypath: Option<&str>) -> Report {
    let scene_name = scene.display().to_string();
    let prims = match parse_scene(text) {
        Ok(p) => p,
        Err((at, msg)) => {
            return vec![(
                scene_name,
                text.to_owned(),
                vec![Diagnostic::error(MATERIAL, msg, Span::new(at, at + 1))],
            )];
        }
    };
    let mut on_scene = Vec::new();
    let mut report = Vec::new();
    for p in &prims {
        let Some(u) = uses(p) else { continue };
        let Some(file) = u.file.filter(|f| *f != ".") else {
            continue;
        };
        let Some(path) = find(file, scene, raypath) else {
            on_scene.push(Diagnostic::error(
                MATERIAL,
                format!(
                    "{} \"{}\": cannot find function file \"{file}\"",
                    p.ptype, p.name
                ),
                p.span,
            ));
            continue;
        };
        let cal = String::from_utf8_lossy(&std::fs::read(&path).unwrap_or_default()).into_owned();
        let mut found = super::check(
            &cal,
            &Settings {
                host: LintHost::Rtrace,
                syntax_only: false,
            },
        );
        let parsed = crate::parser::parse(&cal);
        let cx = Context::new(&cal, &parsed.program, LintHost::Rtrace);
        for f in &u.functions {
            function_checks(&cx, p, &u, f, &mut on_scene, &mut found);
        }
        real_arguments(&cx, p, &mut found);
        report.push((path.display().to_string(), cal, found));
    }
    report.insert(0, (scene_name, text.to_owned(), on_scene));
    report
}

fn function_checks(
    cx: &Context<'_>,
    p: &Primitive,
    u: &Uses<'_>,
    f: &str,
    on_scene: &mut Vec<Diagnostic>,
    on_cal: &mut Vec<Diagnostic>,
) {
    let Some(d) = cx.last(f) else {
        on_scene.push(Diagnostic::error(
            MATERIAL,
            format!("{} \"{}\": {f}(): undefined function", p.ptype, p.name),
            p.span,
        ));
        return;
    };
    let Some(params) = d.params.as_deref() else {
        on_scene.push(
            Diagnostic::error(
                MATERIAL,
                format!("{f}(): undefined function (it is a variable)"),
                p.span,
            )
            .with_label(d.name.span, "defined here as a variable"),
        );
        return;
    };
    let used = super::walk_params(&d.body, params);
    if let Some(k) = used.iter().copied().filter(|&k| k >= u.args).min() {
        on_cal.push(Diagnostic::error(
            MATERIAL,
            format!(
                "{f}(): Radiance passes {} arguments; `{}` is never given",
                u.args, params[k].name
            ),
            params[k].span,
        ));
    }
    // What the function reads, through the functions and variables it calls.
    let reach = super::reachable(cx, [key(f)]);
    for (a, meaning) in u.multiplied {
        if reach.contains(*a) {
            on_cal.push(Diagnostic::warning(
                MATERIAL,
                format!("{f}(): reads {a}, but Radiance already multiplies its result by {meaning} ({a})"),
                d.name.span,
            ));
        }
    }
    if u.args == 4
        && !["Nx", "Ny", "Nz", "NxP", "NyP", "NzP", "Rdot", "RdotP"]
            .iter()
            .any(|n| reach.contains(*n))
    {
        on_cal.push(Diagnostic::warning(
            MATERIAL,
            format!("{f}(): does not look at the side of the light; the same function serves reflection and transmission"),
            d.name.span,
        ).with_note("test the light direction against the normal, e.g. if(x*NxP+y*NyP+z*NzP, refl, trans)"));
    }
}

/// `An` and `arg(n)` past the real arguments the material gives (rtrace stops with
/// `missing real argument n`).
fn real_arguments(cx: &Context<'_>, p: &Primitive, out: &mut Vec<Diagnostic>) {
    let n = p.reals.len();
    for s in &cx.program.stmts {
        let body = match s {
            Stmt::Def(d) => &d.body,
            Stmt::Chan(c) => &c.body,
        };
        body.walk(&mut |e| {
            let k = match &e.kind {
                ExprKind::Name(name) if cx.last(name).is_none() => name
                    .strip_prefix('A')
                    .and_then(|r| r.parse::<usize>().ok())
                    .filter(|k| (1..=10).contains(k)),
                ExprKind::Call { func, args } if func.name == "arg" => {
                    match args.first().map(|a| &a.kind) {
                        Some(ExprKind::Num(x)) if *x >= 0.5 => {
                            Some(crate::library::c_int(*x + 0.5) as usize)
                        }
                        _ => None,
                    }
                }
                _ => None,
            };
            if let Some(k) = k
                && k > n
            {
                out.push(Diagnostic::error(
                    MATERIAL,
                    format!(
                        "missing real argument {k} for {} \"{}\" (it gives {n})",
                        p.ptype, p.name
                    ),
                    e.span,
                ));
            }
        });
    }
}
