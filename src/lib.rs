//! radcal: Radiance's `.cal` language, interpreted and compiled, for fitting measured BTDFs.
pub mod ast;
pub mod diag;
pub mod lexer;
pub mod parser;
pub mod span;
