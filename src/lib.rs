//! radcal: Radiance's `.cal` language, interpreted and compiled, for fitting measured BTDFs.
pub mod ast;
pub mod calc;
pub mod cfmt;
pub mod cli;
pub mod data;
pub mod diag;
pub mod diff;
pub mod env;
mod eval;
pub mod fit;
mod fitcli;
pub mod ir;
pub mod jit;
pub mod lexer;
pub mod library;
pub mod lint;
pub mod model;
mod optimize;
pub mod parser;
pub mod plot;
pub mod rcalc;
mod resolve;
pub mod span;
pub mod stage;
pub mod staged;
pub mod synth;

pub use calc::{Calc, ErrorMode, Fatal, Host};
