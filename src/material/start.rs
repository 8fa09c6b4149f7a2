//! A start material: the `.rad` primitive a fit starts from (`radcal fit --model FILE.rad`),
//! read as oconv reads it, and the primitive the fit writes back with the fitted reals (the
//! same modifier, type, name and strings).

use super::{AnisoKind, Builtin, FuncKind, Source, TransVersion, rad};
use crate::lint::scene::{Primitive, parse_scene};
use crate::syntax::diag::Severity;
use crate::syntax::span::{LineIndex, Span};
use std::path::Path;

/// The primitive a fit writes: the start material's modifier, type, name and strings.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Template {
    /// The modifier (`void` as a rule).
    pub modifier: String,
    /// The type.
    pub ptype: &'static str,
    /// The material's name.
    pub name: String,
    /// The string arguments; a function file is named by its file name, as the fit writes
    /// it beside the material.
    pub strings: Vec<String>,
}

impl Template {
    /// The template of a model named on the command line: `void TYPE NAME`, a built-in named
    /// after itself (`trans-4.0` as `trans_4_0`), a `.cal` model after its file, with the
    /// function and the file as its strings.
    pub fn named(source: &Source) -> Template {
        match source {
            Source::Builtin(b) => Template {
                modifier: "void".into(),
                ptype: b.rad_type(),
                name: b.name().replace(['-', '.'], "_"),
                strings: Vec::new(),
            },
            Source::Aniso {
                kind,
                exprs,
                file,
                transform,
            } => Template {
                modifier: "void".into(),
                ptype: kind.name(),
                name: kind.name().to_owned(),
                strings: exprs
                    .iter()
                    .cloned()
                    .chain([file
                        .as_ref()
                        .map_or_else(|| ".".to_owned(), |f| f.1.clone())])
                    .chain(transform.iter().cloned())
                    .collect(),
            },
            Source::Cal {
                kind,
                name,
                func,
                transform,
                ..
            } => Template {
                modifier: "void".into(),
                ptype: kind.name(),
                name: name.trim_end_matches(".cal").to_owned(),
                strings: [func.clone(), name.clone()]
                    .into_iter()
                    .chain(transform.iter().cloned())
                    .collect(),
            },
        }
    }

    /// The primitive with the reals `reals`, or why Radiance would refuse it.
    pub fn write(&self, reals: &[f64]) -> Result<String, rad::Refused> {
        rad::primitive(&self.modifier, self.ptype, &self.name, &self.strings, reals)
    }
}

/// A start material read from a `.rad` file: the model, its reals (the fit's start values)
/// and the primitive to write back.
#[derive(Debug, Clone)]
pub struct Start {
    /// The model the material's type and strings make.
    pub source: Source,
    /// The material's reals.
    pub reals: Vec<f64>,
    /// The primitive to write with the fitted reals.
    pub template: Template,
}

/// Why a start material cannot be had, with the file, line and column where that is known.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StartError {
    /// The `.rad` file as named.
    pub file: String,
    /// 1-based line and column, where the fault has a place.
    pub place: Option<(usize, usize)>,
    /// What is wrong.
    pub what: String,
}

impl std::fmt::Display for StartError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.place {
            Some((line, col)) => write!(f, "{}:{line}:{col}: {}", self.file, self.what),
            None => write!(f, "{}: {}", self.file, self.what),
        }
    }
}

impl std::error::Error for StartError {}

/// The types a fit takes, for messages.
pub const FITTED_TYPES: &str =
    "trans, plastic, metal, trans2, plastic2, metal2, transfunc, plasfunc and metfunc";

/// Reads the start material of the `.rad` file `path`: the primitive named `name`, or without
/// one the only material with real arguments. A function file is looked for beside the
/// `.rad` file, then as rtrace finds it (`raypath`).
pub fn read(path: &Path, name: Option<&str>, raypath: Option<&str>) -> Result<Start, StartError> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| StartError {
        file: file.clone(),
        place: None,
        what: format!("cannot read: {e}"),
    })?;
    let text = String::from_utf8_lossy(&bytes).into_owned();
    let lines = LineIndex::new(&text);
    let at = |span: Span, what: String| StartError {
        file: file.clone(),
        place: Some(lines.line_col(span.start as usize)),
        what,
    };
    let scene = parse_scene(&text);
    if let Some(d) = scene
        .diagnostics
        .iter()
        .find(|d| d.severity == Severity::Error)
    {
        return Err(at(d.span, d.message.clone()));
    }
    let p = choose(&scene.primitives, name).map_err(|(span, what)| match span {
        Some(s) => at(s, what),
        None => StartError {
            file: file.clone(),
            place: None,
            what,
        },
    })?;
    let folder = path.parent().map(|d| d.display().to_string());
    resolve(p, folder.as_deref(), raypath).map_err(|(span, what)| at(span, what))
}

/// The model `--model` names, as a [`Start`]: a `.rad` start material (the primitive `name`
/// picks), or a built-in or `.cal` file (its function `func`) named as it is, with no reals.
pub fn model(
    model: &str,
    name: Option<&str>,
    func: &str,
    raypath: Option<&str>,
) -> Result<Start, String> {
    if model.ends_with(".rad") {
        return read(Path::new(model), name, raypath).map_err(|e| e.to_string());
    }
    if let Some(n) = name {
        return Err(format!(
            "--name {n}: picks a primitive of a .rad model, and {model} is not one"
        ));
    }
    let source = Source::find(model, func, raypath).map_err(|e| e.to_string())?;
    Ok(Start {
        template: Template::named(&source),
        source,
        reals: Vec::new(),
    })
}

/// The primitive a fit starts from: the one named `name`, or the only material with reals.
fn choose<'p>(
    prims: &'p [Primitive],
    name: Option<&str>,
) -> Result<&'p Primitive, (Option<Span>, String)> {
    let names = |ps: &[&Primitive]| {
        ps.iter()
            .map(|p| format!("{} ({})", p.name, p.ptype))
            .collect::<Vec<_>>()
            .join(", ")
    };
    if let Some(n) = name {
        return prims.iter().rev().find(|p| p.name == n).ok_or_else(|| {
            let all: Vec<&Primitive> = prims.iter().collect();
            (
                None,
                format!("no primitive named `{n}` (the file has: {})", names(&all)),
            )
        });
    }
    let materials: Vec<&Primitive> = prims
        .iter()
        .filter(|p| !p.reals.is_empty() && p.ptype != "alias")
        .collect();
    match materials[..] {
        [one] => Ok(one),
        [] => Err((
            None,
            "no material with real arguments: a fit starts from one (its reals are the start \
             values)"
                .to_owned(),
        )),
        _ => Err((
            None,
            format!(
                "{} materials with real arguments: pick one with --name ({})",
                materials.len(),
                names(&materials)
            ),
        )),
    }
}

/// The model, reals and template of the primitive `p`; `folder`: the `.rad` file's folder,
/// where its function file is looked for first.
fn resolve(
    p: &Primitive,
    folder: Option<&str>,
    raypath: Option<&str>,
) -> Result<Start, (Span, String)> {
    let builtin = match p.ptype.as_str() {
        "trans" => Some(Builtin::Trans(TransVersion::Head)),
        "plastic" => Some(Builtin::Plastic),
        "metal" => Some(Builtin::Metal),
        _ => None,
    };
    let kind = FuncKind::of_type(&p.ptype);
    let aniso = AnisoKind::of_type(&p.ptype);
    let ptype = match (builtin, kind, aniso) {
        (Some(b), _, _) => b.rad_type(),
        (None, Some(k), _) => k.name(),
        (None, None, Some(a)) => a.name(),
        (None, None, None) => {
            return Err((
                p.span,
                format!(
                    "`{}` is a {}: radcal fits {FITTED_TYPES} materials",
                    p.name,
                    if p.ptype == "alias" {
                        "alias".to_owned()
                    } else {
                        format!("{} primitive", p.ptype)
                    }
                ),
            ));
        }
    };
    rad::check(ptype, p.reals.len()).map_err(|e| (p.span, e.to_string()))?;
    if p.modifier != "void" {
        return Err((
            p.span,
            format!(
                "`{}` is modified by `{}`: radcal fits a material without a pattern or \
                 texture (it would change the colour or the normal the fit does not see); \
                 fit it with `void` and put the modifier back in the scene",
                p.name, p.modifier
            ),
        ));
    }
    if let Some(b) = builtin {
        if let Some(&s) = p.sarg_spans.first() {
            return Err((s, format!("{ptype} takes no string arguments")));
        }
        return Ok(Start {
            source: Source::Builtin(b),
            reals: p.reals.clone(),
            template: template(p, ptype, Vec::new()),
        });
    }
    let span = |k: usize| p.sarg_spans.get(k).copied().unwrap_or(p.span);
    if let Some(a) = aniso {
        return resolve_aniso(p, a, folder, raypath);
    }
    let kind = kind.unwrap_or(FuncKind::Transfunc);
    if p.sargs.len() < 2 {
        return Err((
            p.span,
            format!("{ptype} takes 2 strings or more: the function's name and the function file"),
        ));
    }
    let transform = transform_of(p, 2)?;
    let (func, file) = (&p.sargs[0], &p.sargs[1]);
    if file == "." {
        return Err((
            span(1),
            "the function file `.` (none): radcal fits a function defined in a .cal file".into(),
        ));
    }
    // Beside the .rad file first, then as rtrace finds it.
    let path = search_path(folder, raypath);
    let mut source = Source::find_cal(kind, file, func, Some(&path))
        .map_err(|e| (span(1), format!("{e} (beside the .rad file or on RAYPATH)")))?;
    if let Source::Cal { transform: t, .. } = &mut source {
        t.clone_from(&transform);
    }
    let mut m = match source.load(p.reals.clone()) {
        Ok(super::Model::Cal(m)) => m,
        Ok(_) => return Err((span(1), "not a .cal model".into())),
        Err(e) => return Err((span(1), source.locate(&e))),
    };
    if !m.has_function() {
        return Err((
            span(0),
            format!("`{func}` is not defined as a function in {file}"),
        ));
    }
    let mut strings = vec![func.clone(), source.label().to_owned()];
    strings.extend(transform);
    Ok(Start {
        reals: p.reals.clone(),
        template: template(p, ptype, strings),
        source,
    })
}

/// The transform of a material whose strings from `from` on follow its function file: all
/// of them, starting with an xform option and making one transform (func.c `getfunc`), or
/// none.
fn transform_of(p: &Primitive, from: usize) -> Result<Vec<String>, (Span, String)> {
    let rest = &p.sargs[from.min(p.sargs.len())..];
    let Some(first) = rest.first() else {
        return Ok(Vec::new());
    };
    let span = p.sarg_spans.get(from).copied().unwrap_or(p.span);
    if !super::xform::is_option(first) {
        return Err((
            span,
            format!(
                "`{first}`: {} takes no string here but a transform (`-rz 90`, `-s 2` ...)",
                p.ptype
            ),
        ));
    }
    super::Xf::parse(rest, true).map_err(|e| (span, e))?;
    Ok(rest.to_vec())
}

/// The search path of a function file: the `.rad` file's folder, then RAYPATH.
fn search_path(folder: Option<&str>, raypath: Option<&str>) -> String {
    match (folder.filter(|f| !f.is_empty()), raypath) {
        (Some(f), Some(r)) => format!("{f}:{r}"),
        (Some(f), None) => format!("{f}:."),
        (None, r) => r.unwrap_or(".").to_owned(),
    }
}

/// An anisotropic material (`4+ ux uy uz funcfile [xf]`): its u expressions and function
/// file (`.`: none), loaded to check they compile.
fn resolve_aniso(
    p: &Primitive,
    kind: AnisoKind,
    folder: Option<&str>,
    raypath: Option<&str>,
) -> Result<Start, (Span, String)> {
    let ptype = kind.name();
    let span = |k: usize| p.sarg_spans.get(k).copied().unwrap_or(p.span);
    if p.sargs.len() < 4 {
        return Err((
            p.span,
            format!(
                "{ptype} takes 4 strings or more: the u direction's three expressions and the \
                 function file (`.` for none)"
            ),
        ));
    }
    let transform = transform_of(p, 4)?;
    let exprs = [p.sargs[0].clone(), p.sargs[1].clone(), p.sargs[2].clone()];
    let file = if p.sargs[3] == "." {
        None
    } else {
        let path = search_path(folder, raypath);
        let found = super::function_file(&p.sargs[3], Some(&path))
            .map_err(|e| (span(3), format!("{e} (beside the .rad file or on RAYPATH)")))?;
        Some(found)
    };
    let source = Source::Aniso {
        kind,
        exprs,
        file,
        transform,
    };
    if let Err(e) = source.load(p.reals.clone()) {
        return Err((span(0), source.locate(&e)));
    }
    let strings = Template::named(&source).strings;
    Ok(Start {
        reals: p.reals.clone(),
        template: template(p, ptype, strings),
        source,
    })
}

fn template(p: &Primitive, ptype: &'static str, strings: Vec<String>) -> Template {
    Template {
        modifier: p.modifier.clone(),
        ptype,
        name: p.name.clone(),
        strings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn folder(tag: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("radcal-start-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_plasfunc_start_is_read_with_its_function_file_beside_it() {
        let d = folder("plasfunc");
        std::fs::write(d.join("ggx.cal"), "brdf(x,y,z,o) = A5;\n").unwrap();
        let rad = d.join("paper.rad");
        std::fs::write(
            &rad,
            "# a paper\nvoid plasfunc paper\n2 brdf ggx.cal\n0\n5 .5 .5 .5 .03 .2\n",
        )
        .unwrap();
        let s = read(&rad, None, Some("/nonexistent")).unwrap();
        assert_eq!(s.reals, vec![0.5, 0.5, 0.5, 0.03, 0.2]);
        assert_eq!(s.source.rad_type(), "plasfunc");
        assert_eq!(
            s.template.write(&[0.4, 0.4, 0.4, 0.05, 0.3]).unwrap(),
            "void plasfunc paper\n2 brdf ggx.cal\n0\n5 0.4 0.4 0.4 0.05 0.3\n"
        );
    }

    #[test]
    fn what_cannot_start_a_fit_is_said_with_its_place() {
        let d = folder("errors");
        std::fs::write(d.join("f.cal"), "g(x,y,z,o) = 1;\n").unwrap();
        let cases = [
            (
                "void polygon p\n0\n0\n9 0 0 0 1 0 0 0 1 0\n",
                "1:1: `p` is a polygon primitive",
            ),
            (
                "void BRTDfunc p\n10 0 0 0 0 0 0 0 0 0 .\n0\n9 0 0 0 0 0 0 0 0 0\n",
                "1:1: `p` is a BRTDfunc",
            ),
            (
                "void plastic2 p\n3 0 0 1\n0\n6 .5 .5 .5 .05 .1 .2\n",
                "1:1: plastic2 takes 4 strings",
            ),
            (
                "void metal2 p\n4 1 0 0 none.cal\n0\n6 .5 .5 .5 .05 .1 .2\n",
                "2:9: cannot find file",
            ),
            (
                "void plastic p\n1 x\n0\n5 .5 .5 .5 .05 .1\n",
                "2:3: plastic takes no string",
            ),
            (
                "void plastic p\n0\n0\n4 .5 .5 .5 .05\n",
                "1:1: plastic takes exactly 5",
            ),
            (
                "void plasfunc p\n2 f missing.cal\n0\n4 .5 .5 .5 .05\n",
                "2:5: cannot find file",
            ),
            (
                "void plasfunc p\n2 f f.cal\n0\n4 .5 .5 .5 .05\n",
                "2:3: `f` is not defined",
            ),
            (
                "void plasfunc p\n4 g f.cal -rz x\n0\n4 .5 .5 .5 .05\n",
                "2:11: bad transform: `x` after `-rz` is not a number",
            ),
            (
                "void plasfunc p\n3 g f.cal extra\n0\n4 .5 .5 .5 .05\n",
                "2:11: `extra`: plasfunc takes no string here but a transform",
            ),
            (
                "void plastic p\n0\n0\n5 .5 .5\n",
                "the scene file ends inside a primitive",
            ),
            (
                "void plastic2 p\n4 1+ 0 0 .\n0\n6 .5 .5 .5 .05 .1 .2\n",
                "2:3: the u expression:1:3:",
            ),
            (
                "p plastic q\n0\n0\n5 .5 .5 .5 .05 .1\n",
                "1:1: `q` is modified by `p`",
            ),
        ];
        for (k, (text, want)) in cases.iter().enumerate() {
            let rad = d.join(format!("m{k}.rad"));
            std::fs::write(&rad, text).unwrap();
            let e = read(&rad, None, None).unwrap_err().to_string();
            assert!(e.contains(want), "{text:?}: {e}");
        }
        let two = d.join("two.rad");
        std::fs::write(
            &two,
            "void plastic a\n0\n0\n5 .5 .5 .5 .05 .1\nvoid metal b\n0\n0\n5 .5 .5 .5 .9 .1\n",
        )
        .unwrap();
        let e = read(&two, None, None).unwrap_err().to_string();
        assert!(
            e.contains("pick one with --name (a (plastic), b (metal))"),
            "{e}"
        );
        let b = read(&two, Some("b"), None).unwrap();
        assert_eq!(b.source, Source::Builtin(Builtin::Metal));
        let e = read(&two, Some("c"), None).unwrap_err().to_string();
        assert!(e.contains("no primitive named `c`"), "{e}");
    }
}
