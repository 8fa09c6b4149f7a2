//! IR to IR for fitting: forward-mode differentiation and staging over the samples.
pub mod autodiff;
pub(crate) mod stage;
