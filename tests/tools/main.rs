//! The tools: `radcal lint` (its rules, materials, and Radiance's library reviewed), the
//! PAB-Opto data reader and writers with `radcal data`, `radcal synth`, `radcal eval`,
//! `radcal fit`, and `radcal rcalc` on an input that pauses.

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

mod cli_data;
mod cli_fit;
mod cli_props;
mod data;
mod data_normalise;
mod eval;
mod fit_models;
mod hardening;
mod lint;
mod lint_corpus;
mod messages;
mod rcalc_stream;
mod real_scan;
mod synth;
