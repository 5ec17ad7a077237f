//! An I/O error on a named file or folder, the one variant the tools' typed errors share.

use std::path::Path;

/// What failed and where: shown as `PATH: error`.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {source}")]
pub struct PathIoError {
    pub path: String,
    pub source: std::io::Error,
}

/// `map_err` for an I/O call on `path`: `std::fs::write(&p, t).map_err(path_io::at(&p))?`.
pub fn at(path: &Path) -> impl FnOnce(std::io::Error) -> PathIoError + '_ {
    move |source| PathIoError {
        path: path.display().to_string(),
        source,
    }
}
