//! What a host gives the evaluator: its channels (`$N`) and, through downcasting, the state its
//! own library functions need. This replaces calcomp's link-time `chanvalue()` hook.

use super::error::Fatal;
use std::any::Any;

/// A host's side of an evaluation: the `$N` channels and the state of its own functions.
pub trait Env: Any {
    /// The value of `$n`.
    fn channel(&mut self, n: i32) -> Result<f64, Fatal>;

    /// The host itself, for its own library functions.
    fn as_any(&mut self) -> &mut dyn Any;
}

/// A host with no channels: `$N` is an error.
#[derive(Debug, Default)]
pub struct NoChannels;

impl Env for NoChannels {
    fn channel(&mut self, _n: i32) -> Result<f64, Fatal> {
        Err(Fatal::runtime("no column input"))
    }

    fn as_any(&mut self) -> &mut dyn Any {
        self
    }
}

/// Fixed channel values, `$1` first; channels past the end read 0.
#[derive(Debug, Default, Clone)]
pub struct Channels(pub Vec<f64>);

impl Env for Channels {
    fn channel(&mut self, n: i32) -> Result<f64, Fatal> {
        if n < 1 {
            return Err(Fatal::runtime("illegal channel number"));
        }
        Ok(usize::try_from(n - 1)
            .ok()
            .and_then(|i| self.0.get(i))
            .copied()
            .unwrap_or(0.0))
    }

    fn as_any(&mut self) -> &mut dyn Any {
        self
    }
}
