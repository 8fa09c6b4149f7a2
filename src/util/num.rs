//! Counts and indices as doubles, with the reason the conversion is exact said once.

/// A count or an index (of samples, cells, arguments, reals ...) as an `f64`, exactly: a
/// count of things held in memory stays far below 2^53, past which an `f64` no longer holds
/// every integer.
#[inline]
#[allow(clippy::cast_precision_loss)] // exact below 2^53, see above
pub fn count_f64(n: usize) -> f64 {
    n as f64
}
