//! Text to tree: byte spans, diagnostics, the lexer, the syntax tree and the parser.
pub mod ast;
pub mod diag;
pub mod lexer;
pub mod names;
pub mod parser;
pub mod span;
