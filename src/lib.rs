//! radcal: Radiance's `.cal` language, interpreted and compiled, for fitting measured BTDFs.
pub mod calc;
pub mod cli;
pub mod data;
pub mod fit;
pub mod ir;
pub mod jit;
pub mod lint;
pub mod material;
pub mod rcalc;
pub mod syntax;
pub mod transform;
pub mod util;

pub mod host;

pub use calc::{Calc, ErrorMode, Fatal};
pub use host::Host;

#[cfg(test)]
mod layers;
