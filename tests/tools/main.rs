//! The tools: `radcal lint` (its rules, materials, and Radiance's library reviewed), the
//! PAB-Opto data reader and writers with `radcal data`, `radcal synth`, `radcal fit`, and
//! `radcal rcalc` on an input that pauses.

#[path = "../support/mod.rs"]
mod support;

mod cli_data;
mod cli_fit;
mod data;
mod data_normalise;
mod fit_models;
mod hardening;
mod lint;
mod lint_corpus;
mod rcalc_stream;
mod synth;
