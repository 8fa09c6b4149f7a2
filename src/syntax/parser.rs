//! Parsing: text to [`ast::Program`](super::ast::Program) plus diagnostics. Parsing never fails.

use crate::syntax::ast::{Expr, Program};
use crate::syntax::diag::{Diagnostic, SYNTAX};
use crate::syntax::lexer::{self, LexErrorKind, Tok};
use crate::syntax::span::Span;
use lalrpop_util::{ErrorRecovery, ParseError};

lalrpop_util::lalrpop_mod!(
    #[allow(clippy::all, clippy::pedantic, unused_parens, dead_code)]
    grammar,
    "/cal.rs"
);

/// Everything the parser found in one text.
#[derive(Debug, Clone, Default)]
pub struct Parsed {
    /// The statements that parsed (a statement with a syntax error is left out).
    pub program: Program,
    /// Syntax errors, in source order, each in Radiance's words.
    pub errors: Vec<Diagnostic>,
    /// For each error, where Radiance's caret goes: its scanner stands on the character after
    /// a malformed number (blanks skipped), and at the end of the text for an open comment.
    pub carets: Vec<usize>,
}

impl Parsed {
    /// Byte offset of the first syntax error, if any.
    pub fn first_error(&self) -> Option<usize> {
        self.errors.first().map(|d| d.span.start as usize)
    }
}

/// Where calexpr.c's scanner stands when it reports a lexical error.
fn lex_caret(src: &str, kind: LexErrorKind, span: Span) -> usize {
    match kind {
        LexErrorKind::MissingExponent | LexErrorKind::BadlyFormedNumber => {
            let end = (span.end as usize).min(src.len());
            let rest = &src[end..];
            end + (rest.len() - rest.trim_start().len())
        }
        LexErrorKind::UnclosedComment => src.len(),
        LexErrorKind::UnexpectedCharacter => span.start as usize,
    }
}

/// Parses a whole `.cal` text (a file, or one `-e` argument).
pub fn parse(src: &str) -> Parsed {
    let read = as_calcomp_reads(src);
    let src = read.as_ref();
    let (toks, lex_errors) = lexer::tokens(src);
    let mut recovered = Vec::new();
    let result = grammar::ProgramParser::new()
        .parse(&mut recovered, toks.into_iter().map(Ok::<_, LexErrorKind>));
    let mut errors: Vec<(Diagnostic, usize)> = lex_errors
        .iter()
        .map(|e| {
            (
                Diagnostic::error(SYNTAX, e.kind.message(), e.span),
                lex_caret(src, e.kind, e.span),
            )
        })
        .collect();
    let with_caret = |d: Diagnostic| {
        let at = d.span.start as usize;
        (d, at)
    };
    let stmts = match result {
        Ok(stmts) => stmts,
        Err(e) => {
            errors.extend(convert(src, e).map(with_caret));
            Vec::new()
        }
    };
    errors.extend(
        recovered
            .into_iter()
            .filter_map(|r: ErrorRecovery<usize, Tok, LexErrorKind>| convert(src, r.error))
            .map(with_caret),
    );
    errors.sort_by_key(|d| d.0.span.start);
    errors.dedup_by_key(|d| d.0.span.start);
    let (errors, carets) = errors.into_iter().unzip();
    Parsed {
        program: Program { stmts },
        errors,
        carets,
    }
}

/// The text as calcomp reads a file: it reads a line at a time into a C string (`fgets`), so
/// a NUL byte ends what it sees of its line, and the scan goes on with the next line. Here
/// the rest of such a line becomes blanks, which keeps every byte's offset (and so every
/// line and column) as it is in the file. (calcomp would also join what comes before the
/// NUL to the next line without a separator; here the line's end stays a blank.)
pub fn as_calcomp_reads(src: &str) -> std::borrow::Cow<'_, str> {
    if !src.contains('\0') {
        return std::borrow::Cow::Borrowed(src);
    }
    let mut out = String::with_capacity(src.len());
    for line in src.split_inclusive('\n') {
        match line.find('\0') {
            Some(at) => {
                out.push_str(&line[..at]);
                let rest = &line[at..];
                let newline = rest.ends_with('\n');
                let blanks = rest.len() - usize::from(newline);
                out.extend(std::iter::repeat_n(' ', blanks));
                if newline {
                    out.push('\n');
                }
            }
            None => out.push_str(line),
        }
    }
    std::borrow::Cow::Owned(out)
}

/// Parses one expression (an rcalc `-o` field, a scene-file argument), which must end the text.
pub fn parse_expr(src: &str) -> Result<Expr, Diagnostic> {
    let (toks, lex_errors) = lexer::tokens(src);
    if let Some(e) = lex_errors.first() {
        return Err(Diagnostic::error(SYNTAX, e.kind.message(), e.span));
    }
    let mut recovered = Vec::new();
    grammar::ExprParser::new()
        .parse(&mut recovered, toks.into_iter().map(Ok::<_, LexErrorKind>))
        .map_err(|e| {
            convert(src, e).unwrap_or_else(|| {
                Diagnostic::error(SYNTAX, "unexpected character", Span::new(0, 0))
            })
        })
}

/// Turns a parser error into Radiance's message; `None` for a token the lexer already reported.
fn convert(src: &str, e: ParseError<usize, Tok, LexErrorKind>) -> Option<Diagnostic> {
    let (span, expected) = match e {
        ParseError::UnrecognizedToken {
            token: (_, Tok::Bad(k), _),
            ..
        } if k != LexErrorKind::UnexpectedCharacter => return None,
        ParseError::UnrecognizedToken {
            token: (l, _, r),
            expected,
        } => (Span::new(l, r), expected),
        ParseError::UnrecognizedEof { location, expected } => {
            (Span::new(location, location), expected)
        }
        ParseError::ExtraToken { token: (l, _, r) } => (Span::new(l, r), Vec::new()),
        ParseError::InvalidToken { location } => (Span::new(location, location + 1), Vec::new()),
        ParseError::User { error } => (
            Span::new(src.len(), src.len()),
            vec![error.message().to_owned()],
        ),
    };
    Some(Diagnostic::error(SYNTAX, message(&expected), span))
}

/// The message calexpr.c/caldefn.c would give at a point where `expected` could follow.
fn message(expected: &[String]) -> String {
    let has = |t: &str| expected.iter().any(|e| e.trim_matches('"') == t);
    let text = if has("name") && has(";") {
        "illegal variable name"
    } else if has(")") {
        "')' expected"
    } else if has(";") {
        "';' expected"
    } else if has("=") && has(":") {
        "'=' or ':' expected"
    } else if has("=") {
        "'=' expected"
    } else if has("name") && !has("num") {
        "illegal parameter name"
    } else {
        "unexpected character"
    };
    text.to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_nul_byte_ends_what_calcomp_reads_of_its_line() {
        let read = as_calcomp_reads("x = 1;\ny = 2 \0 é + ;\nz = 3;\n");
        assert_eq!(read, "x = 1;\ny = 2         \nz = 3;\n");
        assert_eq!(read.len(), "x = 1;\ny = 2 \0 é + ;\nz = 3;\n".len());
        assert!(parse("x = 1;\ny = 2; \0 + (;\n").errors.is_empty());
    }

    fn first(src: &str) -> String {
        let p = parse(src);
        p.errors
            .first()
            .map(|d| format!("{}@{}", d.message, d.span.start))
            .unwrap_or_default()
    }

    #[test]
    fn radiance_messages() {
        assert_eq!(first("b = 2 +* 3;"), "unexpected character@7");
        assert_eq!(first("x = 1 2"), "';' expected@6");
        assert_eq!(first("x = (1 2"), "')' expected@7");
        assert_eq!(first("x 2"), "'=' or ':' expected@2");
        assert_eq!(first("$1 2"), "'=' expected@3");
        assert_eq!(first("1 = 2"), "illegal variable name@0");
        assert_eq!(first("f(1) = 2"), "illegal parameter name@2");
        assert_eq!(first("x = --2"), "unexpected character@5");
        assert_eq!(first("x = 1 +"), "unexpected character@7");
        assert_eq!(first("x = ."), "badly formed number@4");
        assert_eq!(first("x = 1e+"), "missing exponent@4");
    }

    #[test]
    fn recovers_at_semicolons() {
        let p = parse("a = 1; b = 2 +* 3; c = 4; d = (; e = 5");
        assert_eq!(p.errors.len(), 2);
        let names: Vec<String> = p.program.stmts.iter().map(|s| s.to_string()).collect();
        assert_eq!(names, vec!["a = 1", "c = 4", "e = 5"]);
    }

    #[test]
    fn precedence() {
        let p = parse("x = -y^2 + 2^3^2 - a/b/c * -d");
        assert!(p.errors.is_empty());
        assert_eq!(
            p.program.stmts[0].to_string(),
            "x = -y ^ 2 + 2 ^ 3 ^ 2 - a / b / c * -d"
        );
        let p = parse("x = -(y^2) + (2^3)^2 - a/(b/c)");
        assert_eq!(
            p.program.stmts[0].to_string(),
            "x = -(y ^ 2) + (2 ^ 3) ^ 2 - a / (b / c)"
        );
    }
}
