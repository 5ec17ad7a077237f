//! Reading a scene: the file (a bounded read), the `base` merge, TOML errors with line and
//! column, the source hash.

use crate::error::Location;
use crate::{Scene, SceneError};
use serde_path_to_error::Segment;
use std::path::Path;

impl Scene {
    /// Reads, parses and validates a scene file.
    ///
    /// A scene may start from another: `base = "base.toml"` (a path relative to the scene's
    /// folder) loads that file first and lays this one over it, table by table, so that a
    /// parameter shared by several cases lives in one place. The case hash then covers both
    /// files. An error names the file that wrote the key, base or case, and its line.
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
        let case = Source::parse(path, &text)?;
        let Some(base) = base.as_str() else {
            return Err(Sources { case, base: None }.locate(SceneError::Invalid {
                at: Location::file(path),
                key: "base".into(),
                value: base.to_string(),
                reason: "must be a path string".into(),
            }));
        };
        let base_path = path.parent().unwrap_or(Path::new(".")).join(base);
        let base_text = read(&base_path)?;
        let mut merged = parse_table(&base_text, &base_path)?;
        let base_source = Source::parse(&base_path, &base_text)?;
        if merged.contains_key("base") {
            let sources = Sources {
                case: base_source,
                base: None,
            };
            return Err(sources.locate(SceneError::Invalid {
                at: Location::file(&base_path),
                key: "base".into(),
                value: base.to_owned(),
                reason: "a base scene cannot have a base of its own".into(),
            }));
        }
        let mut overlay = table;
        overlay.remove("base");
        merge_tables(&mut merged, overlay);
        let sources = Sources {
            case,
            base: Some(base_source),
        };
        crate::dry::complete_dry_scene(&mut merged, path).map_err(|e| sources.locate(e))?;
        let scene: Scene = serde_path_to_error::deserialize(toml::Value::Table(merged))
            .map_err(|e| sources.schema_error(e))?;
        let mut both = base_text.as_bytes().to_vec();
        both.push(0);
        both.extend_from_slice(text.as_bytes());
        scene.finish(path, &sources, both)
    }

    /// Reads the particle file, validates, and sets the hash of `bytes` (the scene text, a
    /// base's first) and the particle file's after a 0 byte.
    fn finish(
        mut self,
        path: &Path,
        sources: &Sources,
        mut bytes: Vec<u8>,
    ) -> Result<Scene, SceneError> {
        let file = crate::particle_file::read(&mut self, path).map_err(|e| sources.locate(e))?;
        self.validate(path).map_err(|e| {
            let e = sources.locate(e);
            match &file {
                Some(f) => f.locate(e),
                None => e,
            }
        })?;
        if let Some(f) = file {
            bytes.push(0);
            bytes.extend_from_slice(&f.bytes);
        }
        self.source_hash = xxhash_rust::xxh3::xxh3_64(&bytes);
        Ok(self)
    }

    /// The scene file as one TOML table, its `base` laid in (and the `base` key removed): what
    /// [`Scene::load`] deserialises, for a tool that writes variants of a scene
    /// (`trade-study`). Only the TOML syntax is checked here; loading a written variant
    /// validates it.
    pub fn merged_table(path: &Path) -> Result<toml::Table, SceneError> {
        let read = |p: &Path| {
            read_scene_text(p).map_err(|source| SceneError::Io {
                path: p.to_owned(),
                source,
            })
        };
        let mut table = parse_table(&read(path)?, path)?;
        let Some(base) = table.remove("base") else {
            return Ok(table);
        };
        let Some(base) = base.as_str() else {
            return Err(SceneError::Invalid {
                at: Location::file(path),
                key: "base".into(),
                value: base.to_string(),
                reason: "must be a path string".into(),
            });
        };
        let base_path = path.parent().unwrap_or(Path::new(".")).join(base);
        let mut merged = parse_table(&read(&base_path)?, &base_path)?;
        merge_tables(&mut merged, table);
        Ok(merged)
    }

    /// Parses and validates scene text; `path` is only used in messages.
    pub fn parse(text: &str, path: &Path) -> Result<Scene, SceneError> {
        let mut table = parse_table(text, path)?;
        let sources = Sources {
            case: Source::parse(path, text)?,
            base: None,
        };
        crate::dry::complete_dry_scene(&mut table, path).map_err(|e| sources.locate(e))?;
        // NOTE: through a `toml::Value`, as a merged scene is: toml's reader of text drops the
        // elements of an array beyond the three of `[f64; 3]`, where the value's refuses them.
        let scene: Scene = serde_path_to_error::deserialize(toml::Value::Table(table))
            .map_err(|e| sources.schema_error(e))?;
        scene.finish(path, &sources, text.as_bytes().to_vec())
    }

    /// Replaces the end time (the runner's `--duration`), re-validating it.
    pub fn with_end_time(mut self, end_time_s: f64, path: &Path) -> Result<Scene, SceneError> {
        self.run.end_time_s = end_time_s;
        self.validate(path)?;
        Ok(self)
    }
}

/// One scene file: its path, its text and the parsed document with the spans of its keys.
struct Source<'a> {
    path: &'a Path,
    text: &'a str,
    doc: toml::de::DeTable<'a>,
}

impl<'a> Source<'a> {
    fn parse(path: &'a Path, text: &'a str) -> Result<Self, SceneError> {
        let doc = toml::de::DeTable::parse(text)
            .map_err(|e| parse_error(text, path, &e))?
            .into_inner();
        Ok(Source { path, text, doc })
    }

    /// The file and line of the deepest part of `key` this file writes (the key itself, or
    /// the table it belongs in), and how many steps of `key` that covers.
    fn find(&self, key: &[Step]) -> (usize, Location) {
        let (depth, span) = written_span(&self.doc, key);
        let line_column = Some(span.map_or((1, 1), |s| line_column(self.text, s.start)));
        let at = Location {
            path: self.path.to_owned(),
            line_column,
        };
        (depth, at)
    }
}

/// The files a scene was read from: the case, and the base it is laid over.
struct Sources<'a> {
    case: Source<'a>,
    base: Option<Source<'a>>,
}

impl Sources<'_> {
    /// Where `key` is written: in the case if the case sets it (or replaces a value that holds
    /// it, or holds its table), else in the base.
    fn find(&self, key: &[Step]) -> Location {
        let (depth, at) = self.case.find(key);
        let Some(base) = &self.base else {
            return at;
        };
        let (base_depth, base_at) = base.find(key);
        if base_depth > depth && !case_replaces(&self.case.doc, key) {
            base_at
        } else {
            at
        }
    }

    /// A schema error with its dotted key and the file and line that wrote it.
    fn schema_error(&self, e: serde_path_to_error::Error<toml::de::Error>) -> SceneError {
        let mut key: Vec<Step> = e
            .path()
            .iter()
            .filter_map(|s| match s {
                Segment::Map { key } => Some(Step::Key(key.clone())),
                Segment::Seq { index } => Some(Step::Index(*index)),
                Segment::Enum { .. } | Segment::Unknown => None,
            })
            .collect();
        let message = e.inner().message().trim().to_owned();
        let at = self.find(&key);
        // A missing key is named in full; the line is that of the table it belongs in.
        if let Some(field) = message
            .strip_prefix("missing field `")
            .and_then(|m| m.split('`').next())
        {
            key.push(Step::Key(field.to_owned()));
        }
        SceneError::Schema {
            at,
            key: dotted(&key),
            message,
        }
    }

    /// A validation error with the file and line of its key.
    fn locate(&self, e: SceneError) -> SceneError {
        match e {
            SceneError::Invalid {
                key, value, reason, ..
            } => SceneError::Invalid {
                at: self.find(&steps(&key)),
                key,
                value,
                reason,
            },
            e => e,
        }
    }
}

/// One step of a key's path: a table's key or an array's index.
#[derive(Debug, Clone, PartialEq)]
enum Step {
    Key(String),
    Index(usize),
}

/// `dem.cylinders[3].radius_m` as steps.
fn steps(dotted: &str) -> Vec<Step> {
    let mut out = Vec::new();
    for part in dotted.split('.') {
        let mut pieces = part.split('[');
        if let Some(name) = pieces.next().filter(|n| !n.is_empty()) {
            out.push(Step::Key(name.to_owned()));
        }
        for index in pieces {
            if let Ok(i) = index.trim_end_matches(']').parse() {
                out.push(Step::Index(i));
            }
        }
    }
    out
}

/// Steps as a dotted key: `dem.cylinders[3].radius_m`; the top level is `(scene)`.
fn dotted(steps: &[Step]) -> String {
    let mut out = String::new();
    for step in steps {
        match step {
            Step::Key(k) if out.is_empty() => out.push_str(k),
            Step::Key(k) => {
                out.push('.');
                out.push_str(k);
            }
            Step::Index(i) => out.push_str(&format!("[{i}]")),
        }
    }
    if out.is_empty() {
        out.push_str("(scene)");
    }
    out
}

/// How many steps of `key` the document writes, and the span of the last of them: a table
/// entry's key, or an array's element.
fn written_span(doc: &toml::de::DeTable, key: &[Step]) -> (usize, Option<std::ops::Range<usize>>) {
    use toml::de::DeValue;
    let mut table: Option<&toml::de::DeTable> = Some(doc);
    let mut array: Option<&toml::de::DeArray> = None;
    let mut found = (0, None);
    for (depth, step) in key.iter().enumerate() {
        let next = match (step, table, array) {
            (Step::Key(k), Some(t), _) => t
                .iter()
                .find(|(name, _)| name.get_ref().as_ref() == k.as_str())
                .map(|(name, value)| (name.span(), value)),
            (Step::Index(i), _, Some(a)) => a.get(*i).map(|value| (value.span(), value)),
            _ => None,
        };
        let Some((span, value)) = next else {
            break;
        };
        found = (depth + 1, Some(span));
        (table, array) = match value.get_ref() {
            DeValue::Table(t) => (Some(t), None),
            DeValue::Array(a) => (None, Some(a)),
            _ => (None, None),
        };
    }
    found
}

/// Whether the case sets a value (not a table) on the way to `key`: the merge then took that
/// value whole, and nothing below it comes from the base.
fn case_replaces(doc: &toml::de::DeTable, key: &[Step]) -> bool {
    use toml::de::DeValue;
    let mut table = doc;
    for step in key {
        let Step::Key(k) = step else {
            return true;
        };
        let value = table
            .iter()
            .find(|(name, _)| name.get_ref().as_ref() == k.as_str())
            .map(|(_, value)| value.get_ref());
        match value {
            Some(DeValue::Table(t)) => table = t,
            Some(_) => return true,
            None => return false,
        }
    }
    false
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
        let at = format!(
            "{}:3:1: `particles.colour`: ",
            dir.join("bad.toml").display()
        );
        assert!(
            msg.starts_with(&at) && msg.contains("unknown field `colour`"),
            "{msg}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    /// The 1-based line of the first line of `text` that starts with `start`, found without
    /// the code under test.
    fn line_of(text: &str, start: &str) -> usize {
        text.lines().position(|l| l.starts_with(start)).unwrap() + 1
    }

    /// `domain.max_m = [1, 2, 3, 4]` was refused as "invalid length 4, expected fewer elements
    /// in array", without the key or, on a base, the line.
    #[test]
    fn a_wrong_array_length_names_the_key_and_its_line() {
        let text =
            format!("{MINIMAL}\n[domain]\nmin_m = [0.0, 0.0, 0.0]\nmax_m = [1.0, 2.0, 3.0, 4.0]\n");
        let msg = parse(&text).unwrap_err().to_string();
        let at = format!("case.toml:{}:1: `domain.max_m`: ", line_of(&text, "max_m"));
        assert!(msg.starts_with(&at) && msg.contains("length 4"), "{msg}");
        // An element of an array of arrays is named with its index, at its own line.
        let text = MINIMAL.replace(
            "positions_m = [[0.0, 0.0, 0.0]]",
            "positions_m = [\n  [0.0, 0.0, 0.0],\n  [1.0, 0.0],\n]",
        );
        let msg = parse(&text).unwrap_err().to_string();
        let at = format!(
            "case.toml:{}:3: `particles.positions_m[1]`: ",
            line_of(&text, "  [1.0, 0.0]")
        );
        assert!(msg.starts_with(&at), "{msg}");
    }

    #[test]
    fn a_missing_key_is_named_in_full_at_its_table() {
        let text = MINIMAL.replace("viscosity_pa_s = 0.001", "");
        let msg = parse(&text).unwrap_err().to_string();
        let at = format!(
            "case.toml:{}:2: `fluid.viscosity_pa_s`: missing field",
            line_of(&text, "[fluid]")
        );
        assert!(msg.starts_with(&at), "{msg}");
    }

    /// A scene on a base: every error names the file that wrote the key, base or case, and
    /// the key's line in it.
    #[test]
    fn errors_of_a_based_scene_name_the_file_and_line_that_wrote_the_key() {
        let dir = tempfile::tempdir().unwrap();
        let load = |base: &str, case: &str| {
            std::fs::write(dir.path().join("base.toml"), base).unwrap();
            std::fs::write(dir.path().join("case.toml"), case).unwrap();
            Scene::load(&dir.path().join("case.toml"))
                .unwrap_err()
                .to_string()
        };
        let base_at = |line: usize| format!("{}:{line}:", dir.path().join("base.toml").display());
        let case_at = |line: usize| format!("{}:{line}:", dir.path().join("case.toml").display());
        let case = "base = \"base.toml\"\n\n[particles]\ncapacity = 7\n";

        // In the base: a wrong type, a wrong array length, a value out of range.
        let base = MINIMAL.replace("substeps = 100", "substeps = \"100\"");
        let msg = load(&base, case);
        let expected = format!(
            "{}1: `coupling.substeps`: ",
            base_at(line_of(&base, "substeps"))
        );
        assert!(msg.starts_with(&expected), "{msg}");
        let base = MINIMAL.replace(
            "end_time_s = 1e-4",
            "end_time_s = 1e-4\ngravity_m_s2 = [0.0, -9.8]",
        );
        let msg = load(&base, case);
        assert!(
            msg.starts_with(&base_at(line_of(&base, "gravity_m_s2")))
                && msg.contains("`run.gravity_m_s2`: "),
            "{msg}"
        );
        let base = MINIMAL.replace("diameter_m = 20e-6", "diameter_m = -1.0");
        let msg = load(&base, case);
        assert!(
            msg.starts_with(&base_at(line_of(&base, "diameter_m")))
                && msg.contains("`particles.diameter_m` = -1: "),
            "{msg}"
        );
        // A key missing from both, in a table only the base has: the base's table.
        let base = MINIMAL.replace("viscosity_pa_s = 0.001", "");
        let msg = load(&base, case);
        assert!(
            msg.starts_with(&base_at(line_of(&base, "[fluid]")))
                && msg.contains("`fluid.viscosity_pa_s`: missing field"),
            "{msg}"
        );

        // In the case laid over a good base: its own lines, also in a table the base has.
        let case = "base = \"base.toml\"\n\n[domain]\nmin_m = [0.0, 0.0, 0.0]\nmax_m = [1.0, 2.0, 3.0, 4.0]\n";
        let msg = load(MINIMAL, case);
        assert!(
            msg.starts_with(&format!("{}1: `domain.max_m`: ", case_at(5))),
            "{msg}"
        );
        let case = "base = \"base.toml\"\n[particles]\ncapacity = \"many\"\n";
        let msg = load(MINIMAL, case);
        assert!(
            msg.starts_with(&format!("{}1: `particles.capacity`: ", case_at(3))),
            "{msg}"
        );
        let case = "base = \"base.toml\"\n[particles]\ncapacity = 0\n";
        let msg = load(MINIMAL, case);
        assert!(
            msg.starts_with(&format!("{}1: `particles.capacity` = 0: ", case_at(3))),
            "{msg}"
        );
        // An array the case replaces is the case's, even where the base's is longer.
        let base = MINIMAL.replace(
            "positions_m = [[0.0, 0.0, 0.0]]",
            "positions_m = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]",
        );
        let case =
            "base = \"base.toml\"\n[particles]\npositions_m = [[0.0, 0.0, 0.0],\n  [1.0, 0.0]]\n";
        let msg = load(&base, case);
        assert!(
            msg.starts_with(&format!("{}3: `particles.positions_m[1]`: ", case_at(4))),
            "{msg}"
        );
    }
}
