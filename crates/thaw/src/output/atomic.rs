//! Atomic file writes: the bytes go to a temporary file beside the target, are flushed to
//! disk, and only then renamed to the final name, so a reader (or a killed run) never sees
//! a truncated file under a final name.

use crate::error::OutputError;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp{}", std::process::id()))
}

/// The space that atomic writes may take. [`DiskSpace::unlimited`] (the default) is the
/// file system as it is. [`DiskSpace::bytes`] is a budget shared by every write made with
/// it (and its clones): a write that would go past it writes what fits and then fails with
/// [`std::io::ErrorKind::StorageFull`], as on a full disk, so that tests can check what a
/// run does when the disk fills up at any byte.
#[derive(Clone, Debug, Default)]
pub struct DiskSpace(Option<Arc<AtomicU64>>);

impl DiskSpace {
    /// No limit but the file system's.
    pub fn unlimited() -> DiskSpace {
        DiskSpace(None)
    }

    /// A disk that is full after `n` more bytes.
    pub fn bytes(n: u64) -> DiskSpace {
        DiskSpace(Some(Arc::new(AtomicU64::new(n))))
    }

    /// Bytes left before writes fail (`None`: unlimited).
    pub fn remaining(&self) -> Option<u64> {
        self.0.as_ref().map(|r| r.load(Ordering::SeqCst))
    }

    /// Take up to `want` bytes from the budget; returns how many may be written.
    fn take(&self, want: usize) -> usize {
        let Some(r) = &self.0 else { return want };
        let mut granted = 0;
        let _ = r.fetch_update(Ordering::SeqCst, Ordering::SeqCst, |left| {
            granted = left.min(want as u64);
            Some(left - granted)
        });
        granted as usize
    }
}

/// A writer that stops where its [`DiskSpace`] runs out.
struct Limited<'a, W: Write> {
    inner: W,
    space: &'a DiskSpace,
}

impl<W: Write> Write for Limited<'_, W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if buf.is_empty() {
            return Ok(0);
        }
        let n = self.space.take(buf.len());
        if n == 0 {
            return Err(std::io::Error::new(
                std::io::ErrorKind::StorageFull,
                "no space left on device",
            ));
        }
        let written = self.inner.write(&buf[..n])?;
        // Give back what the inner writer did not take.
        if written < n
            && let Some(r) = &self.space.0
        {
            r.fetch_add((n - written) as u64, Ordering::SeqCst);
        }
        Ok(written)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Write `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    write_atomic_in(path, bytes, &DiskSpace::unlimited())
}

/// Write `bytes` to `path` atomically, taking the space from `space`. On any failure the
/// temporary file is removed and nothing is left under `path` but what was there before.
/// The bytes go to the file as they are: a frame's are already in memory, and a write
/// buffer in front of them would be a second copy of up to a megabyte.
pub fn write_atomic_in(path: &Path, bytes: &[u8], space: &DiskSpace) -> Result<(), OutputError> {
    write_atomic_to(path, |f| Limited { inner: f, space }.write_all(bytes))
}

/// [`write_atomic_in`] for contents that `write` produces into a (buffered) writer, so
/// they need not be held in memory first.
pub fn write_atomic_with(
    path: &Path,
    space: &DiskSpace,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), OutputError> {
    stage_with(path, space, write)?.commit()
}

/// Buffer of the writer that [`stage_with`] hands to its contents.
const STAGE_BUFFER: usize = 64 * 1024;

/// The first half of [`write_atomic_with`]: the contents are in the temporary file (in
/// the page cache, not yet synced), and [`Staged::commit`] syncs it and renames it over
/// `path`. The run's frames are staged as they are encoded, a buffer at a time, so that a
/// frame never sits in memory whole, and committed by the writer thread, which waits for
/// the disk. Dropped uncommitted, the temporary file is removed.
pub fn stage_with(
    path: &Path,
    space: &DiskSpace,
    write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<Staged, OutputError> {
    let tmp = temp_path(path);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        {
            let mut w = std::io::BufWriter::with_capacity(
                STAGE_BUFFER,
                Limited {
                    inner: &mut f,
                    space,
                },
            );
            write(&mut w)?;
            w.flush()?;
        }
        Ok(f)
    })();
    match result {
        Ok(file) => Ok(Staged {
            file: Some(file),
            tmp,
            path: path.to_path_buf(),
        }),
        Err(source) => {
            let _ = std::fs::remove_file(&tmp);
            Err(OutputError::Write {
                path: path.to_path_buf(),
                source,
            })
        }
    }
}

/// A file written to its temporary name by [`stage_with`] and not yet in place.
#[derive(Debug)]
pub struct Staged {
    /// `None` once committed.
    file: Option<std::fs::File>,
    tmp: PathBuf,
    path: PathBuf,
}

impl Staged {
    /// Sync the file and rename it to its final name; on failure remove it and name the
    /// final name in the error.
    pub fn commit(mut self) -> Result<(), OutputError> {
        let result = match self.file.take() {
            Some(f) => f.sync_all().and_then(|()| {
                drop(f);
                std::fs::rename(&self.tmp, &self.path)
            }),
            None => Ok(()),
        };
        result.map_err(|source| {
            let _ = std::fs::remove_file(&self.tmp);
            OutputError::Write {
                path: self.path.clone(),
                source,
            }
        })
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Create the temporary file of `path`, let `write` fill it, sync it and rename it over
/// `path`; on any failure remove it and name `path` in the error.
fn write_atomic_to(
    path: &Path,
    write: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> Result<(), OutputError> {
    let tmp = temp_path(path);
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        write(&mut f)?;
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

/// Create a directory and its parents, with a clear error: one naming the file (or device)
/// that is in the way when `path` or one of its parents is not a directory.
pub fn create_dir(path: &Path) -> Result<(), OutputError> {
    std::fs::create_dir_all(path).map_err(|source| {
        let blocker = path
            .ancestors()
            .find(|a| a.exists() && !a.is_dir())
            .map(Path::to_path_buf);
        match blocker {
            Some(file) => OutputError::Format {
                path: path.to_path_buf(),
                message: format!(
                    "cannot create this directory: {} exists and is not a directory; choose \
                     another output directory ({source})",
                    file.display()
                ),
            },
            None => OutputError::Write {
                path: path.to_path_buf(),
                source,
            },
        }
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
    fn a_full_disk_leaves_neither_the_final_name_nor_a_temporary_file() {
        let dir = std::env::temp_dir().join(format!("thaw-atomic-full-{}", std::process::id()));
        create_dir(&dir).unwrap();
        let f = dir.join("frame.ply");
        for budget in [0, 1, 5, 9] {
            let space = DiskSpace::bytes(budget);
            let e = write_atomic_in(&f, b"0123456789", &space).unwrap_err();
            let text = e.to_string();
            assert!(text.contains("frame.ply"), "{text}");
            assert!(text.contains("no space left"), "{text}");
            assert_eq!(space.remaining(), Some(0));
            assert_eq!(
                std::fs::read_dir(&dir).unwrap().count(),
                0,
                "budget {budget}"
            );
        }
        // A write that fits succeeds and uses its bytes; the old file survives a failed one.
        let space = DiskSpace::bytes(15);
        write_atomic_in(&f, b"0123456789", &space).unwrap();
        assert_eq!(space.remaining(), Some(5));
        assert!(write_atomic_in(&f, b"abcdefghij", &space).is_err());
        assert_eq!(std::fs::read(&f).unwrap(), b"0123456789");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_file_in_the_way_of_a_directory_is_named() {
        let dir = std::env::temp_dir().join(format!("thaw-atomic-file-{}", std::process::id()));
        create_dir(&dir).unwrap();
        let file = dir.join("plain");
        std::fs::write(&file, b"x").unwrap();
        let e = create_dir(&file.join("out/frames"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("plain exists and is not a directory"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn unwritable_target_is_an_error_naming_it() {
        let e = write_atomic(Path::new("/nonexistent-dir/x/y.ply"), b"x").unwrap_err();
        assert!(e.to_string().contains("/nonexistent-dir/x/y.ply"));
    }
}
