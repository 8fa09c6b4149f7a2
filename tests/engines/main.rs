//! The engines: the JIT's API and the JIT against the interpreter, forward-mode
//! differentiation, and the staged (compiled) fitting path against the interpreted model.

#[path = "../gen/mod.rs"]
mod generator;
#[path = "../support/mod.rs"]
mod support;

mod autodiff;
mod jit;
mod jit_diff;
mod staged;
