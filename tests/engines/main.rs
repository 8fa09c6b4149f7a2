//! The engines: the JIT's API and the JIT against the interpreter, forward-mode
//! differentiation, and the staged (compiled) fitting path against the interpreted model.

// Tests build their inputs from counters and random bits: their casts are meant (the
// library's are linted: see Cargo.toml's [lints]).
#![allow(
    clippy::cast_possible_truncation,
    clippy::cast_possible_wrap,
    clippy::cast_precision_loss,
    clippy::cast_sign_loss
)]

#[path = "../gen/mod.rs"]
mod generator;
#[path = "../support/mod.rs"]
mod support;

mod autodiff;
mod jit;
mod jit_diff;
mod staged;
