//! The error of an output that cannot be written, one type for every engine.

use std::path::{Path, PathBuf};

/// An output of the run that could not be written, naming the folder (or file).
#[derive(Debug, thiserror::Error)]
#[error("{}: cannot write output: {source}", path.display())]
pub struct OutputError {
    pub path: PathBuf,
    pub source: std::io::Error,
}

impl OutputError {
    /// Turns an I/O error of writing into `path` into an [`OutputError`] that names it, for
    /// `map_err`.
    pub fn at(path: &Path) -> impl Fn(std::io::Error) -> OutputError + Copy + '_ {
        move |source| OutputError {
            path: path.to_owned(),
            source,
        }
    }
}

/// Replaces `path` with `bytes` whole: written to `path.tmp` beside it, then renamed, so that a
/// reader sees the old file or the new one, never a part.
pub fn replace_file(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(tmp, path)
}

/// An output folder held by one writer: the lock is released when this is dropped (or the
/// process ends, however it ends).
#[derive(Debug)]
pub struct FolderLock {
    _file: std::fs::File,
}

/// Creates `dir` if need be and locks it for `who` (an engine's role, or the runner) through the
/// file `dir/.<who>.lock`: a second writer of the same kind is refused before it writes anything,
/// naming the folder, instead of tearing the first one's files.
pub fn lock_folder(dir: &Path, who: &str) -> Result<FolderLock, OutputError> {
    std::fs::create_dir_all(dir).map_err(OutputError::at(dir))?;
    let path = dir.join(format!(".{who}.lock"));
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(OutputError::at(&path))?;
    match file.try_lock() {
        Ok(()) => Ok(FolderLock { _file: file }),
        Err(std::fs::TryLockError::WouldBlock) => Err(OutputError {
            path: dir.to_owned(),
            source: std::io::Error::other(format!(
                "the folder is in use: another {who} is writing it (it holds {}); give this run its own output folder",
                path.display()
            )),
        }),
        Err(std::fs::TryLockError::Error(e)) => Err(OutputError { path, source: e }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_writer_of_a_folder_is_refused_until_the_first_lets_go() {
        let dir = std::env::temp_dir().join(format!("folder-lock-test-{}", std::process::id()));
        let first = lock_folder(&dir, "dem").expect("the first writer gets the folder");
        let second = lock_folder(&dir, "dem").expect_err("a second writer is refused");
        let message = second.to_string();
        assert!(
            message.contains("in use") && message.contains(&dir.display().to_string()),
            "{message}"
        );
        // Another kind of writer (the fluid beside the DEM) shares the folder.
        let fluid = lock_folder(&dir, "fluid").expect("the fluid writes beside the DEM");
        drop(first);
        lock_folder(&dir, "dem").expect("free again once the first writer is gone");
        drop(fluid);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
