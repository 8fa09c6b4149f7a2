//! The `.cal` lexer (logos), with calexpr.c's lexical rules.
//!
//! Whitespace is any C `isspace` character; comments are `{ ... }` and nest; names start with a
//! letter or the context mark `` ` `` and go on with letters, digits, `_`, `.` and `` ` ``;
//! numbers are `DIGITS [. DIGITS*] [(e|E) [+|-] DIGITS]` or `. DIGITS ...`, converted as C `atof`
//! does; `$` is followed by optional whitespace and a run of digits.
//!
//! The lexer never fails: a bad character or a malformed number becomes [`Tok::Bad`], and the
//! reason is recorded beside it, so the parser can recover at the next `;`.

use crate::syntax::span::Span;
use logos::Logos;

/// What went wrong with a piece of text that is not a token.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LexErrorKind {
    /// A character that starts no token (`#`, `<`, a stray `}`, ...).
    #[default]
    UnexpectedCharacter,
    /// A `.` not followed by a digit where a number starts.
    BadlyFormedNumber,
    /// An `e` or `E` after a number that is not followed by digits.
    MissingExponent,
    /// A `{` comment that never closes.
    UnclosedComment,
}

impl LexErrorKind {
    /// Radiance's own words for this error (calexpr.c).
    pub fn message(self) -> &'static str {
        match self {
            LexErrorKind::UnexpectedCharacter => "unexpected character",
            LexErrorKind::BadlyFormedNumber => "badly formed number",
            LexErrorKind::MissingExponent => "missing exponent",
            LexErrorKind::UnclosedComment => "'}' expected",
        }
    }
}

/// A token of the `.cal` language.
#[derive(Logos, Debug, Clone, PartialEq)]
#[logos(error = LexErrorKind)]
#[logos(skip r"[ \t\n\r\x0b\x0c]+")]
pub enum Tok {
    /// A `{ ... }` comment (comments nest): skipped, never produced as a token.
    #[token("{", comment)]
    Comment,
    /// `+`.
    #[token("+")]
    Plus,
    /// `-`.
    #[token("-")]
    Minus,
    /// `*`.
    #[token("*")]
    Star,
    /// `/`.
    #[token("/")]
    Slash,
    /// `^`.
    #[token("^")]
    Caret,
    /// `(`.
    #[token("(")]
    LParen,
    /// `)`.
    #[token(")")]
    RParen,
    /// `,`, between arguments or parameters.
    #[token(",")]
    Comma,
    /// `=`, a variable's definition.
    #[token("=")]
    Eq,
    /// `:`, a constant's definition.
    #[token(":")]
    Colon,
    /// `;`, the end of a statement.
    #[token(";")]
    Semi,
    /// `$N`: the channel number, as C's `int` arithmetic computes it.
    #[token("$", channel)]
    Chan(i32),
    /// A name, exactly as written (truncation to 127 characters happens in the resolver).
    #[regex(r"[A-Za-z`][A-Za-z0-9_.`]*", |lex| lex.slice().to_owned())]
    Name(String),
    /// A number literal, converted as C `atof` converts it.
    #[regex(r"[0-9]+(\.[0-9]*)?|\.[0-9]+", number)]
    Num(f64),
    /// A lone `.`: not a number.
    #[token(".", bad_dot)]
    Dot,
    /// Text that is not a token; the reason is in the lexer's error list.
    Bad(LexErrorKind),
}

impl std::fmt::Display for Tok {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Tok::Comment => f.write_str("comment"),
            Tok::Plus => f.write_str("+"),
            Tok::Minus => f.write_str("-"),
            Tok::Star => f.write_str("*"),
            Tok::Slash => f.write_str("/"),
            Tok::Caret => f.write_str("^"),
            Tok::LParen => f.write_str("("),
            Tok::RParen => f.write_str(")"),
            Tok::Comma => f.write_str(","),
            Tok::Eq => f.write_str("="),
            Tok::Colon => f.write_str(":"),
            Tok::Semi => f.write_str(";"),
            Tok::Chan(n) => write!(f, "${n}"),
            Tok::Name(s) => f.write_str(s),
            Tok::Num(x) => write!(f, "{x}"),
            Tok::Dot => f.write_str("."),
            Tok::Bad(k) => f.write_str(k.message()),
        }
    }
}

/// Length of the whitespace and comments at the start of `s`, or `None` for an unclosed comment.
fn skip_blanks(s: &str) -> Option<usize> {
    let b = s.as_bytes();
    let mut i = 0;
    loop {
        match b.get(i) {
            Some(c) if c.is_ascii_whitespace() || *c == 0x0b => i += 1,
            Some(b'{') => i += 1 + comment_len(&s[i + 1..])?,
            _ => return Some(i),
        }
    }
}

/// Length of the rest of a comment after its opening `{`, closing `}` included.
fn comment_len(s: &str) -> Option<usize> {
    let mut depth = 1usize;
    for (i, c) in s.bytes().enumerate() {
        match c {
            b'{' => depth += 1,
            b'}' => {
                depth -= 1;
                if depth == 0 {
                    return Some(i + 1);
                }
            }
            _ => {}
        }
    }
    None
}

fn comment(lex: &mut logos::Lexer<Tok>) -> logos::FilterResult<(), LexErrorKind> {
    match comment_len(lex.remainder()) {
        Some(n) => {
            lex.bump(n);
            logos::FilterResult::Skip
        }
        None => {
            lex.bump(lex.remainder().len());
            logos::FilterResult::Error(LexErrorKind::UnclosedComment)
        }
    }
}

fn bad_dot(_: &mut logos::Lexer<Tok>) -> Result<(), LexErrorKind> {
    Err(LexErrorKind::BadlyFormedNumber)
}

fn channel(lex: &mut logos::Lexer<Tok>) -> Result<i32, LexErrorKind> {
    let rest = lex.remainder();
    let blank = skip_blanks(rest).ok_or(LexErrorKind::UnclosedComment)?;
    let digits = rest[blank..].bytes().take_while(u8::is_ascii_digit).count();
    let mut n: i32 = 0;
    for d in rest[blank..blank + digits].bytes() {
        n = n.wrapping_mul(10).wrapping_add(i32::from(d - b'0'));
    }
    if digits > 0 {
        lex.bump(blank + digits);
    }
    Ok(n)
}

fn number(lex: &mut logos::Lexer<Tok>) -> Result<f64, LexErrorKind> {
    let rest = lex.remainder().as_bytes();
    if matches!(rest.first(), Some(b'e' | b'E')) {
        let sign = usize::from(matches!(rest.get(1), Some(b'+' | b'-')));
        let digits = rest[1 + sign..]
            .iter()
            .take_while(|c| c.is_ascii_digit())
            .count();
        if digits == 0 {
            lex.bump(1 + sign);
            return Err(LexErrorKind::MissingExponent);
        }
        lex.bump(1 + sign + digits);
    }
    Ok(atof(lex.slice()))
}

/// C `atof` on a string of the number grammar above (correctly rounded, like glibc's).
pub fn atof(text: &str) -> f64 {
    let t = text.strip_suffix('.').unwrap_or(text);
    let t = if t.starts_with('.') {
        format!("0{t}")
    } else {
        t.to_owned()
    };
    let t = t.replace(".e", ".0e").replace(".E", ".0E");
    t.parse().unwrap_or(0.0)
}

/// A lexical error with its place.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LexError {
    /// What is wrong.
    pub kind: LexErrorKind,
    /// The text that is not a token.
    pub span: Span,
}

/// Splits `src` into `(start, token, end)` triples for the parser; never fails.
pub fn tokens(src: &str) -> (Vec<(usize, Tok, usize)>, Vec<LexError>) {
    let mut out = Vec::new();
    let mut errors = Vec::new();
    for (res, range) in Tok::lexer(src).spanned() {
        let tok = match res {
            Ok(t) => t,
            Err(kind) => {
                // A character that starts no token is the parser's to report: Radiance's
                // message depends on what could have come there (`x = a < b` is "';'
                // expected", `x = <` "unexpected character").
                if kind != LexErrorKind::UnexpectedCharacter {
                    errors.push(LexError {
                        kind,
                        span: Span::from(range.clone()),
                    });
                }
                Tok::Bad(kind)
            }
        };
        out.push((range.start, tok, range.end));
    }
    (out, errors)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toks(s: &str) -> Vec<Tok> {
        tokens(s).0.into_iter().map(|t| t.1).collect()
    }

    #[test]
    fn names_and_numbers() {
        assert_eq!(
            toks("a.b x1.5 `c 5. .5 1.e2 007"),
            vec![
                Tok::Name("a.b".into()),
                Tok::Name("x1.5".into()),
                Tok::Name("`c".into()),
                Tok::Num(5.0),
                Tok::Num(0.5),
                Tok::Num(100.0),
                Tok::Num(7.0)
            ]
        );
    }

    #[test]
    fn nested_comments_and_channels() {
        assert_eq!(
            toks("1{a{b}c}+ $ 12 $"),
            vec![Tok::Num(1.0), Tok::Plus, Tok::Chan(12), Tok::Chan(0)]
        );
    }

    #[test]
    fn errors() {
        assert_eq!(toks("1e+"), vec![Tok::Bad(LexErrorKind::MissingExponent)]);
        assert_eq!(toks("."), vec![Tok::Bad(LexErrorKind::BadlyFormedNumber)]);
        assert_eq!(toks("{ a"), vec![Tok::Bad(LexErrorKind::UnclosedComment)]);
        assert_eq!(toks("#"), vec![Tok::Bad(LexErrorKind::UnexpectedCharacter)]);
        assert_eq!(toks("3e400"), vec![Tok::Num(f64::INFINITY)]);
    }
}
