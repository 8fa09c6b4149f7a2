//! Helpers that know nothing of the language: C's number formatting and the thread crew.
pub mod cfmt;
pub mod crew;
