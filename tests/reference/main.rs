//! Against real Radiance (the `pyradiance` wheel's binaries, installed by `support`): `rcalc`
//! on generated programs and the documented behaviours, `pabopto2bsdf` on the DSF files
//! radcal writes, and `oconv`/`rtrace` rendering the materials radcal emits.

#[path = "../gen/mod.rs"]
mod generator;
#[path = "../support/mod.rs"]
mod support;

mod data_radiance;
mod rcalc_diff;
mod rtrace;
