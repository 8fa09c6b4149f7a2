//! What ends or flags an evaluation: the error modes, calcomp's error flag, fatal errors.

/// What happens on a domain or range error (cal-language.md §0, §3.8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ErrorMode {
    /// Radiance's source: NaN or Inf from a library call or `^` warns and gives 0.
    #[default]
    Source,
    /// The wheel's `-ffast-math` binaries: NaN and Inf pass through (and their other quirks).
    Ieee,
}

/// calcomp's error flag (`cal_errno`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Errno {
    /// No error.
    #[default]
    None,
    /// An argument outside the function's domain (`EDOM`).
    Domain,
    /// A result out of range (`ERANGE`).
    Range,
}

/// An error that ends evaluation (Radiance exits with status 1). Boxed, so that results
/// stay two words wide on the interpreter's hot path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Fatal(Box<FatalInfo>);

/// What a [`Fatal`] error says and where.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FatalInfo {
    /// Radiance's message, without the final newline.
    pub message: String,
    /// For syntax errors: the source and the byte offset of the caret.
    pub at: Option<(Option<u32>, usize)>,
    /// For errors at run time: the place in a file that the error names (the definition that
    /// recursed too deep, the first reference to an undefined name).
    pub place: Option<Place>,
}

/// A place in a source file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Place {
    /// The file's name, as it was loaded.
    pub file: String,
    /// 1-based line.
    pub line: usize,
    /// 1-based column (in bytes).
    pub column: usize,
}

impl std::ops::Deref for Fatal {
    type Target = FatalInfo;

    fn deref(&self) -> &FatalInfo {
        &self.0
    }
}

impl Fatal {
    /// An error at run time, with no place in a source (`$1` without input, say).
    pub fn runtime(message: impl Into<String>) -> Fatal {
        Fatal(Box::new(FatalInfo {
            message: message.into(),
            at: None,
            place: None,
        }))
    }

    /// The error, with the place it names where it has none yet.
    #[must_use]
    pub fn placed(mut self, place: Option<Place>) -> Fatal {
        if self.0.place.is_none() {
            self.0.place = place;
        }
        self
    }

    /// An error that points at byte `offset` of source `source` (Radiance's caret).
    pub fn syntax(message: impl Into<String>, source: Option<u32>, offset: usize) -> Fatal {
        Fatal(Box::new(FatalInfo {
            message: message.into(),
            at: Some((source, offset)),
            place: None,
        }))
    }
}

impl std::fmt::Display for Fatal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for Fatal {}

impl Fatal {
    /// The message, with `file:line:column:` in front when the error has a place in `text`
    /// (the source it was read from), and Radiance's caret rendering under it; or, for an
    /// error at run time, with the place it names.
    pub fn located(&self, file: &str, text: &str) -> String {
        match self.at {
            Some((_, offset)) if offset <= text.len() => {
                let (l, c) = crate::syntax::span::LineIndex::new(text).line_col(offset);
                format!(
                    "{file}:{l}:{c}: {}\n{}",
                    self.message,
                    crate::syntax::diag::radiance_syntax(None, text, offset, &self.message)
                        .trim_end()
                )
            }
            _ => match &self.place {
                Some(p) => format!("{}:{}:{}: {}", p.file, p.line, p.column, self.message),
                None => self.message.clone(),
            },
        }
    }
}
