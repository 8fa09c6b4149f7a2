//! The scene-file reader of `radcal lint --material`: a `.rad` file read as Radiance's own
//! reader reads it (readobj.c, fgetword.c, fgetline.c, readfargs.c), with every problem
//! reported and the reading resumed at the next primitive.
//!
//! Between primitives, `#` starts a comment (to the end of the line) and `!` a command (to the
//! end of the line, a line ending in `\` continuing it), whose output Radiance reads as more
//! scene; inside a primitive both are ordinary words. Words are separated by white space and
//! may be quoted with `"` or `'`. A primitive is `modifier type identifier`, then the string,
//! integer (always 0) and real arguments, each list after its count; an alias is `modifier
//! alias identifier reference`, without counts.

use super::material::MATERIAL;
use crate::syntax::diag::Diagnostic;
use crate::syntax::span::Span;
use std::collections::HashSet;

/// One primitive of a scene file: `modifier type name`, then the string, integer and real
/// arguments, each list preceded by its count. An alias (`modifier alias name reference`) has
/// the type `alias` and its reference as its one string argument.
#[derive(Debug, Clone, PartialEq)]
pub struct Primitive {
    /// The modifier's name (`void` for none, `inherit` for an alias that takes its
    /// reference's).
    pub modifier: String,
    /// The primitive's type (`trans`, `transfunc`, `BRTDfunc`, `plastic`, `alias` ...).
    pub ptype: String,
    /// The primitive's name.
    pub name: String,
    /// The string arguments (function names, `.cal` files, expressions ...).
    pub sargs: Vec<String>,
    /// Where each string argument is in the scene file.
    pub sarg_spans: Vec<Span>,
    /// The real arguments (the integer ones are read past, not kept).
    pub reals: Vec<f64>,
    /// Where the primitive is in the scene file.
    pub span: Span,
}

/// A scene file as read: its primitives, and what the reader found (malformed primitives,
/// commands it did not run, modifiers not defined before their use).
#[derive(Debug, Clone, Default)]
pub struct Scene {
    /// The primitives read whole, in the order of the file.
    pub primitives: Vec<Primitive>,
    /// The reader's findings, in the order of the file.
    pub diagnostics: Vec<Diagnostic>,
}

/// The longest word Radiance reads (object.h `MAXSTR`, less the terminating NUL); a longer
/// one is cut there, the character at the cut lost.
const MAXWORD: usize = 511;
/// The longest comment or command line Radiance reads at once (readobj.c's buffer, less the
/// NUL); the rest of a longer line is read as more scene.
const MAXLINE: usize = 2047;

/// The types Radiance knows (otypes.h), with whether each is a modifier (neither a surface
/// nor a volume).
const TYPES: &[(&str, bool)] = &[
    ("polygon", false),
    ("cone", false),
    ("sphere", false),
    ("ring", false),
    ("cylinder", false),
    ("cup", false),
    ("bubble", false),
    ("tube", false),
    ("source", false),
    ("instance", false),
    ("mesh", false),
    ("alias", true),
    ("texfunc", true),
    ("texdata", true),
    ("plastic", true),
    ("metal", true),
    ("glass", true),
    ("trans", true),
    ("dielectric", true),
    ("plastic2", true),
    ("metal2", true),
    ("trans2", true),
    ("interface", true),
    ("plasfunc", true),
    ("metfunc", true),
    ("transfunc", true),
    ("plasdata", true),
    ("metdata", true),
    ("transdata", true),
    ("BRTDfunc", true),
    ("BSDF", true),
    ("aBSDF", true),
    ("WGMDfunc", true),
    ("ashik2", true),
    ("antimatter", true),
    ("glow", true),
    ("light", true),
    ("illum", true),
    ("spotlight", true),
    ("mist", true),
    ("mirror", true),
    ("prism1", true),
    ("prism2", true),
    ("brightfunc", true),
    ("brightdata", true),
    ("brighttext", true),
    ("colorfunc", true),
    ("colordata", true),
    ("colortext", true),
    ("colorpict", true),
    ("mixfunc", true),
    ("mixdata", true),
    ("mixtext", true),
    ("mixpict", true),
    ("spectrum", true),
    ("specfile", true),
    ("specfunc", true),
    ("specdata", true),
    ("specpict", true),
];

/// The null modifier (object.h `VOIDID`).
const VOID: &str = "void";
/// The alias's modifier that takes the reference's own (otypes.h `ALIASMOD`).
const INHERIT: &str = "inherit";

/// C's `isspace` in the C locale.
fn is_space(c: u8) -> bool {
    matches!(c, b' ' | b'\t' | b'\n' | b'\r' | 0x0b | 0x0c)
}

/// words.c `iskip`: the end of an optionally signed run of digits, or `None`.
fn int_end(s: &[u8], mut i: usize) -> Option<usize> {
    i += usize::from(matches!(s.get(i), Some(b'-' | b'+')));
    let start = i;
    while s.get(i).is_some_and(u8::is_ascii_digit) {
        i += 1;
    }
    (i > start).then_some(i)
}

/// words.c `isint`: a whole word that is an optionally signed integer.
fn is_int(s: &str) -> bool {
    int_end(s.as_bytes(), 0) == Some(s.len())
}

/// words.c `isflt`: a whole word that is a number as Radiance writes it.
fn is_flt(s: &str) -> bool {
    let b = s.as_bytes();
    let mut i = usize::from(matches!(b.first(), Some(b'-' | b'+')));
    let digits = |i: &mut usize| {
        let start = *i;
        while b.get(*i).is_some_and(u8::is_ascii_digit) {
            *i += 1;
        }
        *i - start
    };
    let mut n = digits(&mut i);
    if b.get(i) == Some(&b'.') {
        i += 1;
        n += digits(&mut i);
    }
    if n == 0 {
        return false;
    }
    if matches!(b.get(i), Some(b'e' | b'E')) {
        return int_end(b, i + 1) == Some(b.len());
    }
    i == b.len()
}

/// `atof` of a word `is_flt` accepts.
fn atof(s: &str) -> f64 {
    s.parse::<f64>().unwrap_or_else(|_| {
        // `1.e5`, `-.e5` and the like: Rust wants a digit before the exponent.
        s.replacen(['e', 'E'], "0e", 1).parse().unwrap_or(0.0)
    })
}

/// One word as fgetword.c reads it: where it starts and ends in the text, and its characters
/// (quotes removed).
struct Word {
    span: Span,
    text: String,
}

/// The reading position in a scene file.
struct Reader<'t> {
    text: &'t str,
    at: usize,
    /// The end of the last word read.
    last_end: usize,
}

impl Reader<'_> {
    fn peek(&self) -> Option<u8> {
        self.text.as_bytes().get(self.at).copied()
    }

    /// A span of the text, its ends moved back onto character boundaries.
    fn span(&self, start: usize, end: usize) -> Span {
        let floor = |mut i: usize| {
            while !self.text.is_char_boundary(i) {
                i -= 1;
            }
            i
        };
        Span::new(floor(start), floor(end))
    }

    /// fgetword.c: the next white-space separated word, quotes grouping; `None` at the end.
    fn word(&mut self) -> Option<Word> {
        let b = self.text.as_bytes();
        while self.peek().is_some_and(is_space) {
            self.at += 1;
        }
        let start = self.at;
        let mut quote = None;
        let mut out = Vec::new();
        while let Some(c) = self.peek() {
            self.at += 1;
            if quote == Some(c) {
                quote = None;
            } else if quote.is_none() && matches!(c, b'"' | b'\'') {
                quote = Some(c);
            } else {
                if quote.is_none() && is_space(c) {
                    break;
                }
                if out.len() == MAXWORD {
                    break;
                }
                out.push(c);
            }
        }
        if out.is_empty() && self.at >= b.len() {
            return None;
        }
        let end = b[start..self.at]
            .iter()
            .rposition(|&c| !is_space(c))
            .map_or(start, |p| start + p + 1);
        self.last_end = end;
        Some(Word {
            span: self.span(start, end),
            text: String::from_utf8_lossy(&out).into_owned(),
        })
    }

    /// The rest of a comment (readobj.c's `fgets`): to the end of the line, at most
    /// `MAXLINE` characters.
    fn comment(&mut self) {
        let b = self.text.as_bytes();
        let stop = (self.at + MAXLINE).min(b.len());
        self.at = b[self.at..stop]
            .iter()
            .position(|&c| c == b'\n')
            .map_or(stop, |p| self.at + p + 1);
    }

    /// A command line (fgetline.c): to a newline not preceded by `\`, at most `MAXLINE`
    /// characters; its span, without the final newline.
    fn command(&mut self) -> Span {
        let b = self.text.as_bytes();
        let start = self.at;
        let (mut kept, mut last, mut end) = (0, None, start);
        while kept < MAXLINE && self.at < b.len() {
            let mut c = b[self.at];
            self.at += 1;
            if c == b'\r' {
                if self.peek() == Some(b'\n') {
                    self.at += 1;
                }
                c = b'\n';
            }
            if c == b'\n' && last != Some(b'\\') {
                break;
            }
            kept += 1;
            last = Some(c);
            end = self.at;
        }
        self.span(start, end)
    }

    /// Moves to the start of the next line that could start a primitive (after `from`): a
    /// comment, a command, a word followed by a type's name, or a modifier (`void`,
    /// `inherit` or one `known`) followed by another word.
    fn resync(&mut self, from: usize, known: &dyn Fn(&str) -> bool) {
        let b = self.text.as_bytes();
        let mut line = from;
        loop {
            let Some(nl) = b[line.min(b.len())..].iter().position(|&c| c == b'\n') else {
                self.at = b.len();
                return;
            };
            line += nl + 1;
            let rest = &self.text[line..];
            let body = rest.split('\n').next().unwrap_or("");
            let mut ws = body.split_ascii_whitespace();
            let plausible = match ws.next() {
                Some(w) if w.starts_with(['#', '!']) => true,
                Some(m) => ws.next().is_some_and(|t| {
                    TYPES.iter().any(|(n, _)| *n == t) || m == VOID || m == INHERIT || known(m)
                }),
                None => false,
            };
            if plausible {
                self.at = line;
                return;
            }
        }
    }
}

/// What went wrong in a primitive, at which word (`None`: the file ended).
struct Bad(Option<Span>, String);

/// Reads a scene file as Radiance does: every primitive, alias, comment and command, with a
/// diagnostic for each problem (the reading goes on at the next plausible primitive).
pub fn parse_scene(text: &str) -> Scene {
    let mut r = Reader {
        text,
        at: 0,
        last_end: 0,
    };
    let mut scene = Scene::default();
    // The modifiers defined so far; after a command, what it writes is not known.
    let mut defined: HashSet<String> = HashSet::new();
    let mut commands = false;
    loop {
        while r.peek().is_some_and(is_space) {
            r.at += 1;
        }
        let Some(c) = r.peek() else { break };
        let start = r.at;
        if c == b'#' {
            r.comment();
        } else if c == b'!' {
            let span = r.command();
            commands = true;
            let line = &text[span.range()];
            let name = line[1..].split_ascii_whitespace().next().unwrap_or("");
            scene.diagnostics.push(
                Diagnostic::warning(
                    MATERIAL,
                    format!(
                        "command `{name}` not run: the primitives it writes are not checked"
                    ),
                    span,
                )
                .with_note("oconv reads the output of a `!` line as more scene; lint its output on its own to check it"),
            );
        } else {
            let known = |m: &str| commands || defined.contains(m);
            let found = primitive(&mut r, &known, &mut scene.diagnostics);
            match found {
                Ok(p) => {
                    if modifier_type(&p.ptype) {
                        defined.insert(p.name.clone());
                    }
                    scene.primitives.push(p);
                }
                Err(Bad(at, msg)) => {
                    let d = match at {
                        Some(at) => Diagnostic::error(MATERIAL, msg, at),
                        None => {
                            let end = r.last_end;
                            Diagnostic::error(
                                MATERIAL,
                                format!("the scene file ends inside a primitive: {msg}"),
                                r.span(end, end),
                            )
                        }
                    };
                    scene
                        .diagnostics
                        .push(d.with_label(r.span(start, start + 1), "the primitive starts here"));
                    r.resync(start, &|m: &str| defined.contains(m));
                }
            }
        }
    }
    scene
}

/// Whether a type (known to Radiance) makes a modifier.
fn modifier_type(t: &str) -> bool {
    TYPES.iter().any(|&(n, m)| n == t && m)
}

/// getobject (readobj.c): one primitive or alias, from its modifier to its last argument.
/// `known` tells whether a modifier is defined; a use of one that is not is a warning (an
/// earlier file of oconv's command line may define it).
fn primitive(
    r: &mut Reader<'_>,
    known: &dyn Fn(&str) -> bool,
    found: &mut Vec<Diagnostic>,
) -> Result<Primitive, Bad> {
    let word =
        |r: &mut Reader<'_>, what: &str| r.word().ok_or_else(|| Bad(None, format!("no {what}")));
    let m = word(r, "modifier")?;
    if m.text.contains('\t') {
        return Err(Bad(
            Some(m.span),
            format!("illegal tab in modifier \"{}\"", m.text),
        ));
    }
    let t = word(r, "type")?;
    if !TYPES.iter().any(|(n, _)| *n == t.text) {
        return Err(Bad(Some(t.span), format!("unknown type \"{}\"", t.text)));
    }
    let alias = t.text == "alias";
    if m.text == INHERIT && !alias {
        return Err(Bad(
            Some(m.span),
            format!("inappropriate use of '{INHERIT}' modifier (only an alias takes it)"),
        ));
    }
    if m.text != VOID && m.text != INHERIT && !known(&m.text) {
        found.push(undefined(
            m.span,
            format!("undefined modifier \"{}\"", m.text),
        ));
    }
    let id = word(r, "identifier")?;
    let what = format!("{} \"{}\"", t.text, id.text);
    if id.text.contains('\t') {
        return Err(Bad(
            Some(id.span),
            format!("illegal tab in identifier \"{}\"", id.text),
        ));
    }
    if modifier_type(&t.text) && (id.text == VOID || id.text == INHERIT) {
        return Err(Bad(
            Some(id.span),
            format!("illegal modifier name \"{}\"", id.text),
        ));
    }
    let mut p = Primitive {
        modifier: m.text,
        ptype: t.text,
        name: id.text,
        sargs: Vec::new(),
        sarg_spans: Vec::new(),
        reals: Vec::new(),
        span: m.span,
    };
    if alias {
        let reference = word(r, &format!("reference for {what}"))?;
        if reference.text == VOID || reference.text == INHERIT {
            return Err(Bad(
                Some(reference.span),
                format!("bad reference \"{}\" for {what}", reference.text),
            ));
        }
        if !known(&reference.text) {
            found.push(undefined(
                reference.span,
                format!(
                    "bad reference \"{}\" for {what}: no such modifier",
                    reference.text
                ),
            ));
        }
        p.sargs.push(reference.text);
        p.sarg_spans.push(reference.span);
    } else {
        arguments(r, &what, &mut p)?;
    }
    p.span = r.span(p.span.range().start, r.last_end);
    Ok(p)
}

/// A modifier or reference that this file does not define before its use.
fn undefined(span: Span, msg: String) -> Diagnostic {
    Diagnostic::warning(MATERIAL, msg, span).with_note(
        "oconv refuses it unless a file read before this one defines it (a modifier must come before its use)",
    )
}

/// readfargs.c: the string, integer and real arguments of `p`, each after its count.
fn arguments(r: &mut Reader<'_>, what: &str, p: &mut Primitive) -> Result<(), Bad> {
    let count = |r: &mut Reader<'_>, which: &str| -> Result<(usize, Span), Bad> {
        let w = r
            .word()
            .ok_or_else(|| Bad(None, format!("{what} has no count of {which} arguments")))?;
        match w.text.parse::<i64>() {
            Ok(n) if is_int(&w.text) && n >= 0 => usize::try_from(n)
                .map(|n| (n, w.span))
                .map_err(|_| Bad(Some(w.span), format!("{what}: bad count `{}`", w.text))),
            _ => Err(Bad(
                Some(w.span),
                format!(
                    "bad arguments for {what}: `{}` is not a count of {which} arguments",
                    w.text
                ),
            )),
        }
    };
    let (ns, _) = count(r, "string")?;
    for k in 0..ns {
        let w = r
            .word()
            .ok_or_else(|| Bad(None, format!("{what} has {k} of its {ns} string arguments")))?;
        p.sargs.push(w.text);
        p.sarg_spans.push(w.span);
    }
    let (ni, span) = count(r, "integer")?;
    if ni != 0 {
        return Err(Bad(
            Some(span),
            format!(
                "bad arguments for {what}: {ni} integer arguments (Radiance reads none; the count must be 0)"
            ),
        ));
    }
    let (nr, _) = count(r, "real")?;
    for k in 0..nr {
        let w = r
            .word()
            .ok_or_else(|| Bad(None, format!("{what} has {k} of its {nr} real arguments")))?;
        if !is_flt(&w.text) {
            return Err(Bad(
                Some(w.span),
                format!("bad arguments for {what}: `{}` is not a number", w.text),
            ));
        }
        p.reals.push(atof(&w.text));
    }
    Ok(())
}
