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
