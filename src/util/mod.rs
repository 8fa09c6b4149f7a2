//! Helpers that know nothing of the language: C's number formatting, the thread crew, the
//! JSON writer, counts as doubles.
pub mod cfmt;
pub(crate) mod crew;
pub(crate) mod files;
pub(crate) mod json;
pub mod num;
