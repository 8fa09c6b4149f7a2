//! `radcal lint --material FILE.rad`: the checks that need the material that loads a `.cal`
//! file: the functions it names, the real arguments it gives, what Radiance does with the
//! result (cal-language.md §6).

use super::{Context, Settings, key};
use crate::host::Host;
use crate::syntax::ast::ExprKind;
use crate::syntax::diag::Diagnostic;
use crate::syntax::span::Span;
use std::path::{Path, PathBuf};

/// The code of every material check.
pub const MATERIAL: &str = "CAL100";

pub use super::scene::{Primitive, Scene, parse_scene};

/// What Radiance does with one string argument of a material (func.c `getfunc` and the
/// primitives' own code).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Slot {
    /// The name of a function Radiance calls with `args` arguments. `any` when it adapts to the
    /// declared arity (colordata's green and blue functions); `none` when the literal `0` means
    /// no function (BRTDfunc).
    Func { args: usize, any: bool, none: bool },
    /// An expression, parsed and evaluated in the file's context.
    Expr,
    /// A data or picture file.
    Data,
    /// Anything else (a modifier name).
    Other,
}

const fn f(args: usize) -> Slot {
    Slot::Func {
        args,
        any: false,
        none: false,
    }
}
const F1: Slot = f(1);
const F2: Slot = f(2);
const F3: Slot = f(3);
const F4: Slot = f(4);
const F5: Slot = f(5);
const E: Slot = Slot::Expr;
const D: Slot = Slot::Data;
const O: Slot = Slot::Other;
/// colordata/colorpict green and blue: one value if the function declares fewer than 3
/// parameters, (r,g,b) otherwise.
const G: Slot = Slot::Func {
    args: 3,
    any: true,
    none: false,
};
/// BRTDfunc's rbrtd gbrtd bbrtd.
const B: Slot = Slot::Func {
    args: 4,
    any: false,
    none: true,
};

/// The string layout of a material type that loads a function file.
struct Layout {
    /// The strings before the function file.
    before: &'static [Slot],
    /// The strings after it, up to the transform (the index expressions of *data).
    after: Option<Slot>,
    /// Real arguments Radiance multiplies the function's result by, as `(An, meaning)`.
    multiplied: &'static [(&'static str, &'static str)],
    /// Whether the function is a BRDF/BTDF that serves both sides of the surface.
    brdf: bool,
}

const PLASTIC: &[(&str, &str)] = &[("A4", "rspec")];
const TRANS: &[(&str, &str)] = &[("A4", "1 - rspec"), ("A5", "trans"), ("A6", "tspec")];

fn layout(ptype: &str) -> Option<Layout> {
    let l = |before, after, multiplied, brdf| {
        Some(Layout {
            before,
            after,
            multiplied,
            brdf,
        })
    };
    match ptype {
        "plasfunc" | "metfunc" => l(&[F4], None, PLASTIC, true),
        "transfunc" => l(&[F4], None, TRANS, true),
        "plasdata" | "metdata" => l(&[F5, D], Some(F4), PLASTIC, false),
        "transdata" => l(&[F5, D], Some(F4), TRANS, false),
        "BRTDfunc" => l(&[E, E, E, E, E, E, B, B, B], None, &[], false),
        "brightfunc" => l(&[E], None, &[], false),
        "colorfunc" | "texfunc" => l(&[E, E, E], None, &[], false),
        "specfunc" => l(&[F1], None, &[], false),
        "mixfunc" => l(&[O, O, E], None, &[], false),
        "brightdata" => l(&[F1, D], Some(E), &[], false),
        "specdata" => l(&[F2, D], Some(E), &[], false),
        "colordata" => l(&[F3, G, G, D, D, D], Some(E), &[], false),
        "texdata" => l(&[F3, F3, F3, D, D, D], Some(E), &[], false),
        "colorpict" => l(&[F3, G, G, D], Some(E), &[], false),
        "specpict" => l(&[F2, D], Some(E), &[], false),
        "mixdata" => l(&[O, O, F1, D], Some(E), &[], false),
        "mixpict" => l(&[O, O, F3, D], Some(E), &[], false),
        "prism1" => l(&[E, E, E, E], None, &[], false),
        "prism2" => l(&[E, E, E, E, E, E, E, E], None, &[], false),
        "BSDF" => l(&[E, D, E, E, E], None, &[], false),
        "aBSDF" => l(&[D, E, E, E], None, &[], false),
        _ => None,
    }
}

/// Whether a string starts a transform (xf.c `isxfopt`).
fn is_xf_option(s: &str) -> bool {
    matches!(
        s,
        "-t" | "-s" | "-i" | "-rx" | "-ry" | "-rz" | "-mx" | "-my" | "-mz"
    )
}

impl Layout {
    /// The role of each string argument of `p` (after the function file, up to the transform,
    /// the `after` slot), with the index of the function file; `None` when there are too few
    /// strings.
    fn slots(&self, p: &Primitive) -> Option<(Vec<Slot>, usize)> {
        let file = self.before.len();
        if p.sargs.len() <= file {
            return None;
        }
        let mut slots = self.before.to_vec();
        slots.push(O);
        if let Some(a) = self.after {
            slots.extend(
                p.sargs[file + 1..]
                    .iter()
                    .take_while(|s| !is_xf_option(s))
                    .map(|_| a),
            );
        }
        Some((slots, file))
    }
}

/// Where Radiance would find a file: next to the scene file, then along RAYPATH. The flag
/// tells whether it was found next to the scene (a file of the user's own).
fn find(file: &str, scene: &Path, raypath: Option<&str>) -> Option<(PathBuf, bool)> {
    let near = scene.parent().unwrap_or(Path::new(".")).join(file);
    if near.is_file() {
        return Some((near, true));
    }
    crate::host::raypath::find_file(file, raypath).map(|p| (p, false))
}

/// Findings for the scene file and for each function file it names, as `(file, text, found)`.
pub type Report = Vec<(String, String, Vec<Diagnostic>)>;

/// A function file and the primitives that load it.
struct Loaded<'p> {
    path: Option<PathBuf>,
    own: bool,
    text: String,
    users: Vec<&'p Primitive>,
}

/// Checks the materials of a scene file and the `.cal` files they load.
pub fn check_material(scene: &Path, text: &str, raypath: Option<&str>) -> Report {
    let scene_name = scene.display().to_string();
    let Scene {
        primitives: prims,
        diagnostics: mut on_scene,
    } = parse_scene(text);
    let mut files: Vec<Loaded<'_>> = Vec::new();
    for p in &prims {
        let Some(l) = layout(&p.ptype) else { continue };
        let Some((_, k)) = l.slots(p) else {
            on_scene.push(Diagnostic::error(
                MATERIAL,
                format!(
                    "{} \"{}\": too few string arguments (the function file is string {})",
                    p.ptype,
                    p.name,
                    l.before.len() + 1
                ),
                p.span,
            ));
            continue;
        };
        let file = p.sargs[k].as_str();
        let (path, own) = if file == "." {
            (None, false)
        } else {
            match find(file, scene, raypath) {
                Some((path, own)) => (Some(path), own),
                None => {
                    on_scene.push(Diagnostic::error(
                        MATERIAL,
                        format!(
                            "{} \"{}\": cannot find function file \"{file}\"",
                            p.ptype, p.name
                        ),
                        p.sarg_spans[k],
                    ));
                    continue;
                }
            }
        };
        match files.iter_mut().find(|f| f.path == path) {
            Some(f) => f.users.push(p),
            None => {
                let text = match path.as_ref().map(std::fs::read) {
                    None => String::new(),
                    Some(Ok(b)) => String::from_utf8_lossy(&b).into_owned(),
                    Some(Err(e)) => {
                        on_scene.push(Diagnostic::error(
                            MATERIAL,
                            format!(
                                "{} \"{}\": cannot read function file \"{file}\": {e}",
                                p.ptype, p.name
                            ),
                            p.sarg_spans[k],
                        ));
                        continue;
                    }
                };
                files.push(Loaded {
                    path,
                    own,
                    text,
                    users: vec![p],
                });
            }
        }
    }
    let mut report = Vec::new();
    for f in &files {
        let cal = &f.text;
        let mut found = match f.path {
            Some(_) => super::check(
                cal,
                &Settings {
                    host: Host::Rtrace,
                    ..Settings::default()
                },
            ),
            None => Vec::new(),
        };
        let parsed = crate::syntax::parser::parse(cal);
        let cx = Context::new(cal, &parsed.program, Host::Rtrace);
        let mut seeds = Vec::new();
        for p in &f.users {
            primitive_checks(
                &cx,
                p,
                scene,
                raypath,
                &mut seeds,
                &mut on_scene,
                &mut found,
            );
        }
        if f.own {
            let shown = scene
                .file_name()
                .map_or(scene_name.clone(), |n| n.to_string_lossy().into_owned());
            unreachable_definitions(&cx, &shown, seeds, &mut found);
        }
        found.sort_by_key(|d| (d.span.start, d.code));
        if let Some(path) = &f.path {
            report.push((path.display().to_string(), cal.clone(), found));
        }
    }
    on_scene.sort_by_key(|d| (d.span.start, d.code));
    report.insert(0, (scene_name, text.to_owned(), on_scene));
    report
}

/// The checks of one primitive against the file it loads; `seeds` gathers the names it uses.
fn primitive_checks(
    cx: &Context<'_>,
    p: &Primitive,
    scene: &Path,
    raypath: Option<&str>,
    seeds: &mut Vec<String>,
    on_scene: &mut Vec<Diagnostic>,
    on_cal: &mut Vec<Diagnostic>,
) {
    let Some(l) = layout(&p.ptype) else { return };
    let Some((slots, _)) = l.slots(p) else { return };
    let first = seeds.len();
    for (k, slot) in slots.iter().enumerate() {
        let (s, span) = (p.sargs[k].as_str(), p.sarg_spans[k]);
        match *slot {
            Slot::Func { none: true, .. } if s == "0" => {}
            Slot::Func { args, any, .. } => {
                seeds.push(key(s));
                function_checks(cx, p, &l, s, span, (args, any), on_scene, on_cal);
            }
            Slot::Expr => expression_checks(cx, p, s, span, seeds, on_scene),
            Slot::Data => {
                if find(s, scene, raypath).is_none() {
                    on_scene.push(Diagnostic::error(
                        MATERIAL,
                        format!("{} \"{}\": cannot find data file \"{s}\"", p.ptype, p.name),
                        span,
                    ));
                }
            }
            Slot::Other => {}
        }
    }
    real_arguments(cx, p, &seeds[first..], on_cal);
}

/// An expression argument: its syntax, the names it reads, the real arguments it needs.
fn expression_checks(
    cx: &Context<'_>,
    p: &Primitive,
    s: &str,
    span: Span,
    seeds: &mut Vec<String>,
    on_scene: &mut Vec<Diagnostic>,
) {
    let at = |inner: Span| {
        Span::new(
            (span.start + inner.start) as usize,
            (span.start + inner.end) as usize,
        )
    };
    let e = match crate::syntax::parser::parse_expr(s) {
        Ok(e) => e,
        Err(d) => {
            on_scene.push(Diagnostic::error(
                MATERIAL,
                format!("{} \"{}\": {}", p.ptype, p.name, d.message),
                at(d.span),
            ));
            return;
        }
    };
    seeds.extend(super::references(&e, &[]).into_iter().map(key));
    e.walk(&mut |x| match &x.kind {
        ExprKind::Name(n) if !cx.variable_exists(n) => on_scene.push(Diagnostic::error(
            MATERIAL,
            format!("{} \"{}\": {n}: undefined variable", p.ptype, p.name),
            at(x.span),
        )),
        ExprKind::Call { func, .. } if !cx.function_exists(&func.name) => {
            on_scene.push(Diagnostic::error(
                MATERIAL,
                format!(
                    "{} \"{}\": {}(): undefined function",
                    p.ptype, p.name, func.name
                ),
                at(func.span),
            ))
        }
        _ => {}
    });
    e.walk(&mut |x| {
        if let Some(k) = real_argument(x, cx).filter(|&k| k > p.reals.len()) {
            on_scene.push(missing_real(k, p, at(x.span)));
        }
    });
}

/// In a file that only materials load (one next to the scene), the definitions that none of
/// the functions and expressions they name reaches.
fn unreachable_definitions(
    cx: &Context<'_>,
    scene: &str,
    seeds: Vec<String>,
    out: &mut Vec<Diagnostic>,
) {
    if cx.has_outputs {
        return;
    }
    let live = cx.reachable(seeds);
    for d in cx.definitions() {
        if !live.contains(&key(&d.name.name)) {
            out.push(Diagnostic::warning(
                "CAL011",
                format!(
                    "{}: defined but never used by the materials of {scene}",
                    d.name.name
                ),
                d.name.span,
            ));
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn function_checks(
    cx: &Context<'_>,
    p: &Primitive,
    l: &Layout,
    f: &str,
    span: Span,
    (args, any): (usize, bool),
    on_scene: &mut Vec<Diagnostic>,
    on_cal: &mut Vec<Diagnostic>,
) {
    let Some(d) = cx.last(f) else {
        if !cx.function_exists(f) {
            on_scene.push(Diagnostic::error(
                MATERIAL,
                format!("{} \"{}\": {f}(): undefined function", p.ptype, p.name),
                span,
            ));
        }
        return;
    };
    let Some(params) = d.params.as_deref() else {
        on_scene.push(
            Diagnostic::error(
                MATERIAL,
                format!(
                    "{} \"{}\": {f}(): undefined function (it is a variable)",
                    p.ptype, p.name
                ),
                span,
            )
            .with_label(d.name.span, "defined here as a variable"),
        );
        return;
    };
    let used = super::walk_params(&d.body, params);
    if let Some(k) = used.iter().copied().filter(|&k| k >= args && !any).min() {
        on_cal.push(Diagnostic::error(
            MATERIAL,
            format!(
                "{f}(): Radiance passes {args} argument{}; `{}` is never given",
                if args == 1 { "" } else { "s" },
                params[k].name
            ),
            params[k].span,
        ));
    }
    // What the function reads, through the functions and variables it calls.
    let reach = cx.reachable([key(f)]);
    for (a, meaning) in l.multiplied {
        if reach.contains(*a) {
            on_cal.push(Diagnostic::warning(
                MATERIAL,
                format!("{f}(): reads {a}, but Radiance already multiplies its result by {meaning} ({a})"),
                d.name.span,
            ));
        }
    }
    if l.brdf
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

/// The real argument a node reads (`An` not defined in the file, `arg(n)` with a literal n).
fn real_argument(e: &crate::syntax::ast::Expr, cx: &Context<'_>) -> Option<usize> {
    match &e.kind {
        ExprKind::Name(name) if cx.last(name).is_none() => name
            .strip_prefix('A')
            .and_then(|r| r.parse::<usize>().ok())
            .filter(|k| (1..=10).contains(k)),
        ExprKind::Call { func, args } if func.name == "arg" => {
            match args.first().map(|a| &a.kind) {
                // Past `INT_MAX`, `(int)` gives `INT_MIN`, which `arg` answers as `arg(0)` (the
                // count): no real is read.
                Some(ExprKind::Num(x)) if *x >= 0.5 => {
                    usize::try_from(crate::calc::library::c_int(*x + 0.5)).ok()
                }
                _ => None,
            }
        }
        _ => None,
    }
}

fn missing_real(k: usize, p: &Primitive, span: Span) -> Diagnostic {
    Diagnostic::error(
        MATERIAL,
        format!(
            "missing real argument {k} for {} \"{}\" (it gives {})",
            p.ptype,
            p.name,
            p.reals.len()
        ),
        span,
    )
}

/// `An` and `arg(n)` past the real arguments the material gives (rtrace stops with
/// `missing real argument n`), in the definitions that what the material names (`seeds`)
/// reaches: one nothing reachable calls is never evaluated.
fn real_arguments(cx: &Context<'_>, p: &Primitive, seeds: &[String], out: &mut Vec<Diagnostic>) {
    let reach = cx.reachable(seeds.iter().cloned());
    for d in cx
        .definitions()
        .filter(|d| reach.contains(&key(&d.name.name)))
    {
        walk_given(&d.body, p.reals.len(), &mut |e| {
            if let Some(k) = real_argument(e, cx).filter(|&k| k > p.reals.len()) {
                out.push(missing_real(k, p, e.span));
            }
        });
    }
}

/// Walks `e` as `walk` does, but not into the branch of `if(AC - c, then, else)` (or
/// `arg(0) - c`) that a material giving `given` reals never evaluates: source.cal's
/// `if(AC-.5, A1*v, v)` reads A1 only when there is one.
fn walk_given<'a>(
    e: &'a crate::syntax::ast::Expr,
    given: usize,
    f: &mut impl FnMut(&'a crate::syntax::ast::Expr),
) {
    use crate::syntax::ast::BinOp;
    f(e);
    let count = |x: &crate::syntax::ast::Expr| match &x.kind {
        ExprKind::Name(n) => n == "AC",
        ExprKind::Call { func, args } => {
            func.name == "arg"
                && matches!(args.as_slice(), [a] if matches!(a.kind, ExprKind::Num(z) if z < 0.5))
        }
        _ => false,
    };
    match &e.kind {
        ExprKind::Call { func, args } if func.name == "if" && args.len() == 3 => {
            let taken = match &args[0].kind {
                ExprKind::Binary {
                    op: BinOp::Sub,
                    lhs,
                    rhs,
                } if count(lhs) => match rhs.kind {
                    ExprKind::Num(c) => Some(crate::util::num::count_f64(given) - c > 0.0),
                    _ => None,
                },
                _ => None,
            };
            walk_given(&args[0], given, f);
            if taken != Some(false) {
                walk_given(&args[1], given, f);
            }
            if taken != Some(true) {
                walk_given(&args[2], given, f);
            }
        }
        ExprKind::Num(_) | ExprKind::Chan(_) | ExprKind::Name(_) => {}
        ExprKind::Call { args, .. } => args.iter().for_each(|a| walk_given(a, given, f)),
        ExprKind::Neg(x) => walk_given(x, given, f),
        ExprKind::Binary { lhs, rhs, .. } => {
            walk_given(lhs, given, f);
            walk_given(rhs, given, f);
        }
    }
}
