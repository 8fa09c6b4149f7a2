//! What Radiance does with names: the characters it keeps and the context mark.

/// Longest name Radiance keeps (calcomp.h `RMAXWORD`); longer names are cut, silently.
pub const MAX_NAME: usize = 127;

/// The context mark.
pub const CNTXMARK: char = '`';

/// Cuts a name to the [`MAX_NAME`] characters Radiance keeps.
pub fn truncate(name: &str) -> &str {
    match name.char_indices().nth(MAX_NAME) {
        Some((i, _)) => &name[..i],
        None => name,
    }
}
