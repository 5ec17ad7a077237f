//! Reading a scene: the file (a bounded read), the `base` merge, TOML errors with line and
//! column, the source hash.

use crate::{Scene, SceneError};
use std::path::{Path, PathBuf};

impl Scene {
    /// Reads, parses and validates a scene file.
    ///
    /// A scene may start from another: `base = "base.toml"` (a path relative to the scene's
    /// folder) loads that file first and lays this one over it, table by table, so that a
    /// parameter shared by several cases lives in one place. The case hash then covers both
    /// files.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let read = |p: &Path| {
            read_scene_text(p).map_err(|source| SceneError::Io {
                path: p.to_owned(),
                source,
            })
        };
        let text = read(path)?;
        let table = parse_table(&text, path)?;
        let Some(base) = table.get("base") else {
            return Self::parse(&text, path);
        };
        let Some(base) = base.as_str() else {
            return Err(SceneError::Invalid {
                path: path.to_owned(),
                key: "base".into(),
                value: base.to_string(),
                reason: "must be a path string".into(),
            });
        };
        let base_path = path.parent().unwrap_or(Path::new(".")).join(base);
        let base_text = read(&base_path)?;
        let mut merged = parse_table(&base_text, &base_path)?;
        if merged.contains_key("base") {
            return Err(SceneError::Invalid {
                path: base_path,
                key: "base".into(),
                value: base.to_owned(),
                reason: "a base scene cannot have a base of its own".into(),
            });
        }
        let mut overlay = table;
        overlay.remove("base");
        merge_tables(&mut merged, overlay);
        let label = PathBuf::from(format!("{} (on {})", path.display(), base_path.display()));
        let mut scene: Scene =
            toml::Value::Table(merged)
                .try_into()
                .map_err(|e: toml::de::Error| SceneError::Schema {
                    path: label.clone(),
                    message: e.message().trim().to_owned(),
                })?;
        scene.validate(&label)?;
        let mut both = base_text.into_bytes();
        both.push(0);
        both.extend_from_slice(text.as_bytes());
        scene.source_hash = xxhash_rust::xxh3::xxh3_64(&both);
        Ok(scene)
    }

    /// Parses and validates scene text; `path` is only used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Scene, SceneError> {
        let mut scene: Scene = toml::from_str(text).map_err(|e| parse_error(text, path, &e))?;
        scene.validate(path)?;
        scene.source_hash = xxhash_rust::xxh3::xxh3_64(text.as_bytes());
        Ok(scene)
    }

    /// Replaces the end time (the runner's `--duration`), re-validating it.
    pub fn with_end_time(mut self, end_time_s: f64, path: &Path) -> Result<Scene, SceneError> {
        self.run.end_time_s = end_time_s;
        self.validate(path)?;
        Ok(self)
    }
}

fn parse_table(text: &str, path: &Path) -> Result<toml::Table, SceneError> {
    text.parse::<toml::Table>()
        .map_err(|e| parse_error(text, path, &e))
}

/// A TOML error with the file, line and column it points at.
fn parse_error(text: &str, path: &Path, e: &toml::de::Error) -> SceneError {
    let (line, column) = e
        .span()
        .map(|s| line_column(text, s.start))
        .unwrap_or((1, 1));
    SceneError::Parse {
        path: path.to_owned(),
        line,
        column,
        message: e.message().trim().to_owned(),
    }
}

/// Largest scene file read, bytes: far above any scene (a thousand listed particles take
/// about 50 kB), far below what a mistaken path (`base = "/dev/urandom"`) would stream.
pub const MAX_SCENE_BYTES: u64 = 16 << 20;

/// A scene file's text: a regular file of at most [`MAX_SCENE_BYTES`], read no further.
fn read_scene_text(path: &Path) -> std::io::Result<String> {
    use std::io::Read;
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if !meta.is_file() {
        return Err(std::io::Error::other(
            "not a regular file (a scene is a TOML text file)",
        ));
    }
    let mut text = String::new();
    file.take(MAX_SCENE_BYTES + 1).read_to_string(&mut text)?;
    if text.len() as u64 > MAX_SCENE_BYTES {
        return Err(std::io::Error::other(format!(
            "larger than {} MiB, the most a scene file may hold",
            MAX_SCENE_BYTES >> 20
        )));
    }
    Ok(text)
}

/// Lays `top` over `base`: tables merge key by key, anything else (values, arrays) replaces.
fn merge_tables(base: &mut toml::Table, top: toml::Table) {
    for (key, value) in top {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(b)), toml::Value::Table(t)) => merge_tables(b, t),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

/// 1-based line and column of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::{parse, MINIMAL};

    /// `base = "/dev/urandom"` was read without limit (3.7 GB after 20 s); a device or a
    /// file beyond the size limit is refused, naming it (an unbounded read would hang here).
    #[test]
    fn a_base_that_is_not_a_scene_sized_file_is_refused_without_reading_it() {
        let dir = std::env::temp_dir().join(format!("cfddem-scene-big-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let case = dir.join("case.toml");
        std::fs::write(&case, "base = \"/dev/urandom\"\n").unwrap();
        let e = Scene::load(&case).unwrap_err().to_string();
        assert!(
            e.contains("/dev/urandom") && e.contains("not a regular file"),
            "{e}"
        );
        let big = dir.join("big.toml");
        let f = std::fs::File::create(&big).unwrap();
        f.set_len(MAX_SCENE_BYTES + 1).unwrap();
        std::fs::write(&case, "base = \"big.toml\"\n").unwrap();
        let e = Scene::load(&case).unwrap_err().to_string();
        assert!(
            e.contains("big.toml") && e.contains("larger than 16 MiB"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let text = MINIMAL.replace("capacity = 4", "capacity = 4\ncolour = \"red\"");
        let msg = parse(&text).unwrap_err().to_string();
        assert!(msg.starts_with("case.toml:19:"), "{msg}");
        assert!(msg.contains("unknown field `colour`"), "{msg}");
    }

    #[test]
    fn malformed_toml_names_the_line() {
        let text = MINIMAL.replace("substeps = 100", "substeps = = 100");
        let msg = parse(&text).unwrap_err().to_string();
        assert!(msg.starts_with("case.toml:9:"), "{msg}");
    }

    #[test]
    fn missing_key_is_named() {
        let text = MINIMAL.replace("viscosity_pa_s = 0.001", "");
        let msg = parse(&text).unwrap_err().to_string();
        assert!(msg.contains("viscosity_pa_s"), "{msg}");
    }

    #[test]
    fn a_case_on_a_base_overrides_only_what_it_names() {
        let dir = std::env::temp_dir().join(format!("cfddem-scene-base-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("base.toml"), MINIMAL).unwrap();
        std::fs::write(
            dir.join("case.toml"),
            "base = \"base.toml\"\n[particles]\ncapacity = 7\n",
        )
        .unwrap();
        let s = Scene::load(&dir.join("case.toml")).unwrap();
        assert_eq!(s.particles.capacity, 7);
        assert_eq!(s.particles.diameter_m, 20e-6, "kept from the base");
        let base = Scene::load(&dir.join("base.toml")).unwrap();
        assert_ne!(s.hash(), base.hash());
        std::fs::write(
            dir.join("bad.toml"),
            "base = \"base.toml\"\n[particles]\ncolour = 1\n",
        )
        .unwrap();
        let msg = Scene::load(&dir.join("bad.toml")).unwrap_err().to_string();
        assert!(
            msg.contains("bad.toml (on ") && msg.contains("unknown field `colour`"),
            "{msg}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }
}
