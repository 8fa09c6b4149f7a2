//! Against real Radiance (the `pyradiance` wheel's binaries, installed by `support`): `rcalc`
//! on generated programs and the documented behaviours, `pabopto2bsdf` on the DSF files
//! radcal writes, and `oconv`/`rtrace` rendering the materials radcal emits.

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

mod data_radiance;
mod rcalc_diff;
mod rtrace;
