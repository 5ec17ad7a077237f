//! The output folder of a fresh run: the runner takes it only when it is empty, or with
//! `--force` after emptying it, so that no file of an earlier run (a snapshot beyond this
//! run's end, say) passes for this one's.
//!
//! A folder counts as empty when it holds nothing but the lock files of the runner and the
//! engines (`.<who>.lock`, `engine_kit::output::lock_folder`) and the file the runner's own
//! stdout or stderr goes to (the `run.log` that `reproduce-paper` keeps in each case folder).
//! `--force` removes everything else, files and folders alike, and only in a folder a run
//! wrote: one that holds the runner's lock file. Any other non-empty folder (a home folder
//! given as `--out` by mistake) is refused even with `--force`. A `--resume` run takes its
//! folder as it is and never comes here.

use engine_kit::output::{lock_folder, FolderLock, OutputError};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// The runner's lock file in a folder it wrote.
pub const RUNNER_LOCK: &str = ".runner.lock";

#[derive(Debug, thiserror::Error)]
pub enum FolderError {
    #[error("{}: the output folder is not empty (it holds {first}{more}); give --force to replace its contents, or --out for another folder", dir.display())]
    NotEmpty {
        dir: PathBuf,
        first: String,
        more: String,
    },
    #[error("{}: --force empties only a folder a run wrote (one holding {RUNNER_LOCK}), and this one holds {first}{more} but no {RUNNER_LOCK}; empty it yourself, or give --out for another folder", dir.display())]
    NotARunFolder {
        dir: PathBuf,
        first: String,
        more: String,
    },
    #[error("{}: cannot read or empty the output folder: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Lock(#[from] OutputError),
}

/// What [`claim`] did: the runner's lock on the folder, held to the end of the run, and the
/// entries it removed (with `--force`).
pub struct Claimed {
    pub lock: FolderLock,
    pub removed: Vec<PathBuf>,
}

/// Takes `dir` for a fresh run: refuses it when it is not empty, unless `force`, which
/// empties it first (see the module doc). A folder another runner writes is refused as in use
/// whatever it holds.
pub fn claim(dir: &Path, force: bool) -> Result<Claimed, FolderError> {
    let found = leftovers(dir)?;
    let run_folder = dir.join(RUNNER_LOCK).is_file();
    // Locking creates the lock file: only where it is there already or nothing else is, so
    // that a refused folder keeps exactly what it held.
    let lock = if found.is_empty() || run_folder {
        Some(lock_folder(dir, "runner")?)
    } else {
        None
    };
    if found.is_empty() {
        return Ok(Claimed {
            lock: lock.expect("locked"),
            removed: Vec::new(),
        });
    }
    let first = found[0]
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let more = match found.len() {
        1 => String::new(),
        n => format!(" and {} more", n - 1),
    };
    let dir = dir.to_owned();
    let Some(lock) = lock.filter(|_| force) else {
        return Err(if force {
            FolderError::NotARunFolder { dir, first, more }
        } else {
            FolderError::NotEmpty { dir, first, more }
        });
    };
    // Held while the folder is emptied: a stray engine still writing it is refused here.
    let _fluid = lock_folder(&dir, "fluid")?;
    let _dem = lock_folder(&dir, "dem")?;
    for path in &found {
        let is_dir = path.symlink_metadata().is_ok_and(|m| m.is_dir());
        let removed = if is_dir {
            std::fs::remove_dir_all(path)
        } else {
            std::fs::remove_file(path)
        };
        removed.map_err(|source| FolderError::Io {
            path: path.clone(),
            source,
        })?;
    }
    Ok(Claimed {
        lock,
        removed: found,
    })
}

/// The entries of `dir` an earlier run or someone else left, sorted by name: all but the lock
/// files and the runner's own log. None when `dir` does not exist.
fn leftovers(dir: &Path) -> Result<Vec<PathBuf>, FolderError> {
    let io = |source| FolderError::Io {
        path: dir.to_owned(),
        source,
    };
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io(e)),
    };
    let own_log = own_output_files();
    let mut found = Vec::new();
    for entry in entries {
        let entry = entry.map_err(io)?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.ends_with(".lock") {
            continue;
        }
        let meta = entry.path().symlink_metadata().map_err(io)?;
        if own_log.contains(&(meta.dev(), meta.ino())) {
            continue;
        }
        found.push(entry.path());
    }
    found.sort();
    Ok(found)
}

/// Device and inode of the files this process's stdout and stderr are written to.
fn own_output_files() -> Vec<(u64, u64)> {
    use std::os::fd::AsFd;
    let of = |fd: std::os::fd::BorrowedFd<'_>| {
        let file = std::fs::File::from(fd.try_clone_to_owned().ok()?);
        let meta = file.metadata().ok()?;
        meta.is_file().then(|| (meta.dev(), meta.ino()))
    };
    [of(std::io::stdout().as_fd()), of(std::io::stderr().as_fd())]
        .into_iter()
        .flatten()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`claim`], tried again while the folder's lock is still held. Other tests of this binary
    /// spawn processes, and between its fork and its exec a child holds a copy of every open
    /// descriptor, a lock file just dropped here included: for those microseconds the lock is
    /// not free. Only a claim that follows a dropped lock of this process needs it; on a
    /// loaded machine a child may wait long for its exec, so it tries for up to 10 s.
    fn claim_again(dir: &Path, force: bool) -> Result<Claimed, FolderError> {
        let until = std::time::Instant::now() + std::time::Duration::from_secs(10);
        loop {
            match claim(dir, force) {
                Err(e)
                    if e.to_string().contains("the folder is in use")
                        && std::time::Instant::now() < until =>
                {
                    std::thread::sleep(std::time::Duration::from_millis(5))
                }
                r => return r,
            }
        }
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut n: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        n.sort();
        n
    }

    #[test]
    fn an_empty_or_missing_folder_is_taken_and_a_full_one_refused_unchanged() {
        let root = tempfile::tempdir().unwrap();
        let fresh = root.path().join("fresh");
        drop(claim(&fresh, false).unwrap().lock);
        assert_eq!(names(&fresh), [RUNNER_LOCK]);
        // Only lock files: still empty.
        drop(claim_again(&fresh, false).unwrap().lock);

        let other = root.path().join("notes");
        std::fs::create_dir(&other).unwrap();
        std::fs::write(other.join("todo.txt"), "keep me").unwrap();
        let e = claim(&other, false).err().unwrap().to_string();
        assert!(
            e.contains("not empty (it holds todo.txt)") && e.contains("--force"),
            "{e}"
        );
        // Not a folder a run wrote: --force leaves it alone too, and no lock file appears.
        let e = claim(&other, true).err().unwrap().to_string();
        assert!(e.contains("only a folder a run wrote"), "{e}");
        assert_eq!(names(&other), ["todo.txt"]);
    }

    #[test]
    fn force_empties_a_run_folder_but_keeps_its_lock_files() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("run");
        drop(claim(&dir, false).unwrap().lock);
        std::fs::create_dir_all(dir.join("particles")).unwrap();
        std::fs::write(dir.join("particles/particles_000099.vtp"), "stale").unwrap();
        std::fs::write(dir.join("run.json"), "{}").unwrap();
        let e = claim_again(&dir, false).err().unwrap().to_string();
        assert!(e.contains("it holds particles and 1 more"), "{e}");
        let claimed = claim_again(&dir, true).unwrap();
        assert_eq!(
            claimed.removed,
            [dir.join("particles"), dir.join("run.json")]
        );
        assert_eq!(names(&dir), [".dem.lock", ".fluid.lock", RUNNER_LOCK]);
    }
}
