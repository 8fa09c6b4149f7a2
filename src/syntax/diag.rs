//! Diagnostics: what a stage found wrong, with spans, and one renderer for all of them.

use crate::syntax::span::{LineIndex, Span};
use codespan_reporting::diagnostic as cs;
use codespan_reporting::files::SimpleFile;
use codespan_reporting::term;

/// How serious a finding is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Severity {
    /// Radiance would refuse the text or fail evaluating it (`radcal lint` exits with 1).
    Error,
    /// Radiance accepts it, but it is probably not what was meant.
    Warning,
}

impl Severity {
    /// `"error"` or `"warning"`, as the renderer and the JSON output spell it.
    pub fn as_str(self) -> &'static str {
        match self {
            Severity::Error => "error",
            Severity::Warning => "warning",
        }
    }
}

/// One finding, located by byte spans in one source text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Diagnostic {
    /// Error or warning.
    pub severity: Severity,
    /// A stable code (`CAL000` for syntax errors; lint rules have their own).
    pub code: &'static str,
    /// The one-line message (for syntax errors, Radiance's own words).
    pub message: String,
    /// Where the problem is.
    pub span: Span,
    /// Secondary places, each with a note.
    pub labels: Vec<(Span, String)>,
    /// Notes printed below the code frame (a hint, the rule's reason).
    pub notes: Vec<String>,
}

/// The code of every syntax error.
pub const SYNTAX: &str = "CAL000";

impl Diagnostic {
    /// An error with code `code` at `span`, without labels or notes.
    pub fn error(code: &'static str, message: impl Into<String>, span: Span) -> Diagnostic {
        Diagnostic {
            severity: Severity::Error,
            code,
            message: message.into(),
            span,
            labels: Vec::new(),
            notes: Vec::new(),
        }
    }

    /// A warning with code `code` at `span`, without labels or notes.
    pub fn warning(code: &'static str, message: impl Into<String>, span: Span) -> Diagnostic {
        Diagnostic {
            severity: Severity::Warning,
            ..Diagnostic::error(code, message, span)
        }
    }

    /// The same diagnostic with a secondary place and its note added.
    pub fn with_label(mut self, span: Span, text: impl Into<String>) -> Diagnostic {
        self.labels.push((span, text.into()));
        self
    }

    /// The same diagnostic with a note added.
    pub fn with_note(mut self, note: impl Into<String>) -> Diagnostic {
        self.notes.push(note.into());
        self
    }

    /// Renders the diagnostic as a code frame (caret and span) over `source`, named `name`.
    pub fn render(&self, name: &str, source: &str) -> String {
        let file = SimpleFile::new(name, source);
        let clip = |s: Span| {
            let r = if s.is_defined() {
                s.range()
            } else {
                source.len()..source.len()
            };
            r.start.min(source.len())..r.end.min(source.len())
        };
        let mut labels = vec![cs::Label::primary((), clip(self.span))];
        labels.extend(
            self.labels
                .iter()
                .map(|(s, t)| cs::Label::secondary((), clip(*s)).with_message(t)),
        );
        let d = match self.severity {
            Severity::Error => cs::Diagnostic::error(),
            Severity::Warning => cs::Diagnostic::warning(),
        }
        .with_code(self.code)
        .with_message(&self.message)
        .with_labels(labels)
        .with_notes(self.notes.clone());
        let config = term::Config::default();
        term::emit_into_string(&config, &file, &d)
            .unwrap_or_else(|_| format!("{name}: {}\n", self.message))
    }

    /// 1-based line and column of the start and of the end of the span.
    pub fn position(&self, index: &LineIndex) -> ((usize, usize), (usize, usize)) {
        if !self.span.is_defined() {
            return ((1, 1), (1, 1));
        }
        (
            index.line_col(self.span.start as usize),
            index.line_col(self.span.end as usize),
        )
    }
}

/// Radiance's own rendering of a syntax error (calexpr.c `esyntax`): an optional
/// `file, line N:` line, the source line, a caret under the offending character, the message.
pub fn radiance_syntax(name: Option<&str>, source: &str, offset: usize, message: &str) -> String {
    // At the end of the text Radiance's scanner stays on the last character read.
    let offset = if offset >= source.len() {
        source.len().saturating_sub(1)
    } else {
        offset
    };
    // A file is read line by line, so its current line is shown; a string (`-e`) is one
    // buffer, shown whole, with the caret counted from its start.
    let (text, before) = match name {
        Some(_) => {
            let index = LineIndex::new(source);
            let (line, col) = index.line_col(offset);
            let text = &source[index.line_range(source, line)];
            (text.strip_suffix('\r').unwrap_or(text), col - 1)
        }
        None => (source, offset),
    };
    let mut out = String::new();
    if let Some(n) = name {
        let line = LineIndex::new(source).line_col(offset).0;
        out.push_str(&format!("{n}, line {line}:\n"));
    }
    out.push_str(text);
    if !text.ends_with('\n') {
        out.push('\n');
    }
    for c in text.bytes().take(before) {
        out.push(if c == b'\t' { '\t' } else { ' ' });
    }
    out.push_str("^ ");
    out.push_str(message);
    out.push('\n');
    out
}
