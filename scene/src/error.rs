//! The error of loading a scene.

use std::path::PathBuf;

/// What went wrong loading a scene. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{path}: cannot read the case file: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The text is not TOML.
    #[error("{path}:{line}:{column}: {message}")]
    Parse {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    /// A value does not fit the schema (a wrong type, array length or name; a missing or an
    /// unknown key), at the key's line in the file that wrote it: the base or the case laid
    /// over it.
    #[error("{at}: `{key}`: {message}")]
    Schema {
        at: Location,
        key: String,
        message: String,
    },
    /// A line of the particle file (`particles.file`) is wrong, or a particle it gives.
    #[error("{path}:{line}: `particles.file`: {message}")]
    ParticleFile {
        path: PathBuf,
        line: usize,
        message: String,
    },
    /// A value fits the schema but not the rules of validation.
    #[error("{at}: `{key}` = {value}: {reason}")]
    Invalid {
        at: Location,
        key: String,
        value: String,
        reason: String,
    },
}

/// Where a key is written: the file, and its line and column when the scene came from text
/// (a scene changed after loading, by `--duration`, has none).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    pub path: PathBuf,
    pub line_column: Option<(usize, usize)>,
}

impl Location {
    /// The file alone.
    pub(crate) fn file(path: impl Into<PathBuf>) -> Self {
        Location {
            path: path.into(),
            line_column: None,
        }
    }
}

impl std::fmt::Display for Location {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.path.display())?;
        if let Some((line, column)) = self.line_column {
            write!(f, ":{line}:{column}")?;
        }
        Ok(())
    }
}
