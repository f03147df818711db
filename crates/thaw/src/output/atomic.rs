//! Atomic file writes: the bytes go to a temporary file beside the target, are flushed to
//! disk, and only then renamed to the final name, so a reader (or a killed run) never sees
//! a truncated file under a final name.

use crate::error::OutputError;
use std::io::Write;
use std::path::{Path, PathBuf};

fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp{}", std::process::id()))
}

/// Write `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let tmp = temp_path(path);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        drop(f);
        std::fs::rename(&tmp, path)
    })();
    result.map_err(|source| {
        let _ = std::fs::remove_file(&tmp);
        OutputError::Write {
            path: path.to_path_buf(),
            source,
        }
    })
}

/// True for a name [`write_atomic`] gives its temporary files: `.NAME.tmpPID`.
fn is_temp_name(name: &str) -> bool {
    name.starts_with('.')
        && name
            .rsplit_once(".tmp")
            .is_some_and(|(_, pid)| !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()))
}

/// Remove the temporary files that writes interrupted by a kill left in `dir` (never a
/// file under a final name). A missing directory is fine; returns how many were removed.
pub fn remove_stale_temps(dir: &Path) -> Result<usize, OutputError> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
        Err(source) => {
            return Err(OutputError::Read {
                path: dir.to_path_buf(),
                source,
            });
        }
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name();
        if is_temp_name(&name.to_string_lossy()) {
            let path = entry.path();
            std::fs::remove_file(&path).map_err(|source| OutputError::Write { path, source })?;
            removed += 1;
        }
    }
    Ok(removed)
}

/// Create a directory and its parents, with a clear error.
pub fn create_dir(path: &Path) -> Result<(), OutputError> {
    std::fs::create_dir_all(path).map_err(|source| OutputError::Write {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_and_replaces_without_leftovers() {
        let dir = std::env::temp_dir().join(format!("thaw-atomic-{}", std::process::id()));
        create_dir(&dir).unwrap();
        let f = dir.join("a.txt");
        write_atomic(&f, b"one").unwrap();
        write_atomic(&f, b"two").unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"two");
        let names: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(names.len(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn stale_temporary_files_are_removed_and_final_names_kept() {
        let dir = std::env::temp_dir().join(format!("thaw-atomic-stale-{}", std::process::id()));
        create_dir(&dir).unwrap();
        for name in [".a.ply.tmp123", "a.ply", ".hidden", "b.tmp1", ".c.tmp"] {
            std::fs::write(dir.join(name), b"x").unwrap();
        }
        assert_eq!(remove_stale_temps(&dir).unwrap(), 1);
        let mut names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(names, [".c.tmp", ".hidden", "a.ply", "b.tmp1"]);
        assert_eq!(remove_stale_temps(&dir.join("missing")).unwrap(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn unwritable_target_is_an_error_naming_it() {
        let e = write_atomic(Path::new("/nonexistent-dir/x/y.ply"), b"x").unwrap_err();
        assert!(e.to_string().contains("/nonexistent-dir/x/y.ply"));
    }
}
