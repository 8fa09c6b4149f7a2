//! The language: lexing, parsing and its diagnostics, the calculator's semantics (contexts,
//! the parse-time rewrites), C's number formatting and reading, Radiance's library parsed, and
//! inputs that must never panic.

// Tests build their inputs from counters and random bits: their casts are meant (the
// library's are linted: see Cargo.toml's [lints]).
#![allow(
    clippy::cast_possible_truncation,
    clippy::cast_possible_wrap,
    clippy::cast_precision_loss,
    clippy::cast_sign_loss
)]

#[path = "../support/mod.rs"]
mod support;

mod cfmt;
mod contexts;
mod corpus;
mod diagnostics;
mod rewrites;
mod robustness;
