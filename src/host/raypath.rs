//! Finding a file as Radiance's programs do: through the `RAYPATH` directories.

use std::path::{Path, PathBuf};

/// Radiance's `getpath` for `-f`: absolute names, and names starting with `.` or `~`, are used
/// as they are; others are tried in each `RAYPATH` directory in turn (empty = current). As
/// `getpath` asks only whether a name can be read, a directory is found too (and reads as
/// nothing, or fails to read where a file is needed, with its name).
pub fn find_file(name: &str, raypath: Option<&str>) -> Option<PathBuf> {
    if let Some(rest) = name.strip_prefix('~') {
        let home = std::env::var_os("HOME")?;
        let p = PathBuf::from(home).join(rest.trim_start_matches('/'));
        return p.exists().then_some(p);
    }
    if name.starts_with('/') || name.starts_with('.') {
        let p = PathBuf::from(name);
        return p.exists().then_some(p);
    }
    let path = raypath.unwrap_or(":/usr/local/lib/ray");
    for dir in path.split(':') {
        let p = if dir.is_empty() {
            Path::new(name).to_path_buf()
        } else {
            Path::new(dir).join(name)
        };
        if p.exists() {
            return Some(p);
        }
    }
    None
}
