//! The language: lexing, parsing and its diagnostics, the calculator's semantics (contexts,
//! the parse-time rewrites), C's number formatting and reading, Radiance's library parsed, and
//! inputs that must never panic.

#[path = "../support/mod.rs"]
mod support;

mod cfmt;
mod contexts;
mod corpus;
mod diagnostics;
mod rewrites;
mod robustness;
