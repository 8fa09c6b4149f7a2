//! Writing files without losing data: through a temporary file renamed into place, never over
//! a file that is also an input, into a folder that is a folder.

use std::io::Write as _;
use std::path::Path;

/// Writes `bytes` to `path` through a temporary file beside it, renamed over `path` once
/// complete: a reader never sees half a file, and a failed write (a full disk) leaves the old
/// file as it was.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    let tmp = path.with_file_name(format!(".{name}.radcal-{}", std::process::id()));
    let written = std::fs::File::create(&tmp).and_then(|mut f| {
        f.write_all(bytes)?;
        f.sync_all()
    });
    match written.and_then(|()| std::fs::rename(&tmp, path)) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// Makes `dir` (and its parents) a folder to write into; a clear message if it is a file.
pub(crate) fn make_folder(dir: &Path) -> Result<(), String> {
    if dir.exists() && !dir.is_dir() {
        return Err(format!("{}: is a file, not a folder", dir.display()));
    }
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: cannot create: {e}", dir.display()))
}

/// Whether `a` and `b` are the same file (after following links), so that an output never
/// overwrites an input. Paths that do not exist are no file.
pub(crate) fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_writes_replace_whole_files_and_leave_no_temporary() {
        let dir = std::env::temp_dir().join(format!("radcal-files-{}", std::process::id()));
        make_folder(&dir).unwrap();
        let f = dir.join("a.txt");
        write_atomic(&f, b"one").unwrap();
        write_atomic(&f, b"two").unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"two");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1);
        assert!(
            make_folder(&f)
                .unwrap_err()
                .contains("is a file, not a folder")
        );
        assert!(same_file(&f, &dir.join(".").join("a.txt")));
        assert!(!same_file(&f, &dir.join("b.txt")));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
