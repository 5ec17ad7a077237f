//! docs/SCENE.md, the reference of the scene's keys, generated from the schema itself: the
//! section types' doc comments, serde defaults and required keys (read through schemars), the
//! ranges validation holds numbers to ([`crate::VALUE_RANGES`]), and one example per section
//! cut from a scene under `cases/` (which `scene/tests/cases.rs` loads). The test below fails
//! when the file is out of step; `UPDATE_SCENE_MD=1 cargo test -p cfddem-scene --lib scene_md`
//! writes it.

use coupling_protocol::drag::DragLaw;
use serde_json::{Map, Value};
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// The command that writes docs/SCENE.md, as the file and the failing test quote it.
const REGENERATE: &str = "UPDATE_SCENE_MD=1 cargo test -p cfddem-scene --lib scene_md";

/// Every drag law, in the order of coupling-protocol/src/drag.rs.
const DRAG_LAWS: [DragLaw; 5] = [
    DragLaw::Stokes,
    DragLaw::SchillerNaumann,
    DragLaw::MorsiAlexander,
    DragLaw::PaperEq24,
    DragLaw::DiFelice,
];

/// Fails to compile when a drag law is added, so that [`DRAG_LAWS`] is extended with it.
#[allow(dead_code)]
fn every_drag_law_is_listed(law: DragLaw) {
    match law {
        DragLaw::Stokes
        | DragLaw::SchillerNaumann
        | DragLaw::MorsiAlexander
        | DragLaw::PaperEq24
        | DragLaw::DiFelice => {}
    }
}

/// The schema of `coupling.drag_law` (its type lives in the wire crate, which has no schema):
/// the laws' names as the scene writes them.
pub(crate) fn drag_law_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
    let names: Vec<Value> = DRAG_LAWS
        .iter()
        .map(|law| serde_json::to_value(law).expect("a drag law serialises as its name"))
        .collect();
    schemars::json_schema!({ "type": "string", "enum": names })
}

/// The scene file each section's example is cut from (relative to `cases/`).
const EXAMPLES: &[(&str, &str)] = &[
    ("coupling", "paper/nzvi-base.toml"),
    ("dem", "paper/nzvi-base.toml"),
    ("dem.coulomb", "paper/nzvi-base.toml"),
    ("dem.cylinders", "engines/cylinder-graze.toml"),
    ("dem.insertion", "paper/nzvi-base.toml"),
    ("dem.material", "paper/nzvi-base.toml"),
    ("dem.materials", "validation/head-on-two-materials.toml"),
    ("dem.pairs", "validation/head-on-two-materials.toml"),
    ("dem.planes", "engines/settling-bed.toml"),
    ("domain", "paper/nzvi-base.toml"),
    ("expect", "extremes/charge-1e-13.toml"),
    ("fluid", "validation/settling-particles.toml"),
    ("fluid.finite_volume", "validation/fluid-channel.toml"),
    ("fluid.finite_volume.boundaries", "paper/nzvi-base.toml"),
    ("output", "paper/nzvi-base.toml"),
    ("particles", "validation/settling-particles.toml"),
    ("run", "validation/settling-sphere.toml"),
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The lines of table `header` (`[dem.material]`, `[[dem.planes]]`) in `text`, up to the next
/// table, without trailing blank lines.
fn table_text(text: &str, header: &str) -> Option<String> {
    let mut lines = text.lines().skip_while(|l| l.trim_end() != header);
    let first = lines.next()?;
    let mut block = vec![first];
    block.extend(lines.take_while(|l| !l.starts_with('[')));
    while block.last().is_some_and(|l| l.trim().is_empty()) {
        block.pop();
    }
    Some(block.join("\n"))
}

struct Reference<'a> {
    defs: &'a Map<String, Value>,
    out: String,
    /// The first key of each internally tagged type, whose row lists its kinds.
    kinds_listed_at: BTreeMap<String, String>,
}

/// A schema with its `$ref` followed.
fn resolve<'a>(defs: &'a Map<String, Value>, schema: &'a Value) -> &'a Value {
    match schema.get("$ref").and_then(Value::as_str) {
        Some(r) => &defs[r.trim_start_matches("#/$defs/")],
        None => schema,
    }
}

/// The schema of an `Option`'s value: the `anyOf` alternative that is not `null`.
fn without_null<'a>(defs: &'a Map<String, Value>, schema: &'a Value) -> &'a Value {
    let inner = schema
        .get("anyOf")
        .and_then(Value::as_array)
        .and_then(|alternatives| {
            let mut some = alternatives
                .iter()
                .filter(|a| a.get("type").and_then(Value::as_str) != Some("null"));
            let first = some.next()?;
            some.next().is_none().then_some(first)
        });
    resolve(defs, inner.unwrap_or(schema))
}

fn is_struct(schema: &Value) -> bool {
    schema.get("properties").is_some() && schema.get("oneOf").is_none()
}

fn text_of(schema: &Value) -> String {
    let text = schema
        .get("description")
        .and_then(Value::as_str)
        .unwrap_or("");
    text.split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
        .replace('|', "\\|")
}

/// A value as a scene writes it.
fn toml_value(value: &Value) -> String {
    match value {
        Value::Null => "absent".into(),
        Value::String(s) => format!("{s:?}"),
        Value::Array(items) => {
            let items: Vec<String> = items.iter().map(toml_value).collect();
            format!("[{}]", items.join(", "))
        }
        Value::Object(fields) => {
            // `kind` first, as the scenes write a tagged table.
            let mut fields: Vec<(&String, &Value)> = fields.iter().collect();
            fields.sort_by_key(|(k, _)| *k != "kind");
            let fields: Vec<String> = fields
                .iter()
                .map(|(k, v)| format!("{k} = {}", toml_value(v)))
                .collect();
            format!("{{ {} }}", fields.join(", "))
        }
        Value::Number(n) => n.to_string(),
        Value::Bool(b) => b.to_string(),
    }
}

/// The names of a string enum: `(name, description)`.
fn enum_names(schema: &Value) -> Option<Vec<(String, String)>> {
    if let Some(names) = schema.get("enum").and_then(Value::as_array) {
        return Some(
            names
                .iter()
                .map(|n| (toml_value(n), String::new()))
                .collect(),
        );
    }
    let variants = schema.get("oneOf")?.as_array()?;
    variants
        .iter()
        .map(|v| {
            let name = v
                .get("const")
                .or_else(|| v.get("enum").and_then(|e| e.get(0)))?;
            let name = toml_value(name);
            let text = text_of(v);
            // A variant's doc may open with its own name, as the scene writes it.
            let text = text
                .strip_prefix(&format!("`{name}`: "))
                .map_or(text.clone(), str::to_owned);
            Some((name, text))
        })
        .collect()
}

impl Reference<'_> {
    /// The type of a value as a scene writes it.
    fn type_name(&self, schema: &Value) -> String {
        let schema = without_null(self.defs, schema);
        if let Some(names) = enum_names(schema) {
            let names: Vec<String> = names.into_iter().map(|(n, _)| format!("`{n}`")).collect();
            return names.join(" \\| ");
        }
        if schema.get("oneOf").is_some() {
            return "table with `kind`".into();
        }
        let ty = match schema.get("type") {
            Some(Value::Array(types)) => types
                .iter()
                .filter_map(Value::as_str)
                .find(|t| *t != "null")
                .unwrap_or("value"),
            Some(Value::String(t)) => t.as_str(),
            _ => "value",
        };
        match ty {
            "array" => {
                let item = schema
                    .get("items")
                    .map_or("value".into(), |i| self.type_name(i));
                match (schema.get("minItems"), schema.get("maxItems")) {
                    (Some(lo), Some(hi)) if lo == hi => format!("[{item}; {lo}]"),
                    _ => format!("array of {item}"),
                }
            }
            "object" => "table".into(),
            t => t.into(),
        }
    }

    /// What a row says beyond the key's own doc comment: the names of an enum, the kinds of
    /// a tagged table.
    fn choices(&mut self, key: &str, schema: &Value) -> String {
        let resolved = without_null(self.defs, schema);
        if let Some(names) = enum_names(resolved) {
            let described: Vec<String> = names
                .into_iter()
                .filter(|(_, d)| !d.is_empty())
                .map(|(n, d)| format!("`{n}`: {d}"))
                .collect();
            return described.join(" ");
        }
        // A tagged table, or an array of them (whose fields' ranges are keyed `key[].field`).
        let (tagged, prefix) = match resolved.get("items") {
            Some(item) => (resolve(self.defs, item), format!("{key}[]")),
            None => (resolved, key.to_owned()),
        };
        let Some(kinds) = tagged.get("oneOf").and_then(Value::as_array) else {
            return String::new();
        };
        let name = tagged.to_string();
        if let Some(first) = self.kinds_listed_at.get(&name) {
            return format!("Kinds as for `{first}`.");
        }
        self.kinds_listed_at.insert(name, key.to_owned());
        let mut out = Vec::new();
        for kind in kinds {
            let props = kind.get("properties").and_then(Value::as_object);
            let Some(props) = props else { continue };
            let tag = props
                .get("kind")
                .and_then(|k| {
                    k.get("const")
                        .or_else(|| k.get("enum").and_then(|e| e.get(0)))
                })
                .map(toml_value)
                .unwrap_or_default();
            let required: Vec<&str> = kind
                .get("required")
                .and_then(Value::as_array)
                .map(|r| r.iter().filter_map(Value::as_str).collect())
                .unwrap_or_default();
            let fields: Vec<String> = props
                .iter()
                .filter(|(k, _)| *k != "kind")
                .map(|(k, v)| {
                    let default = match v.get("default") {
                        _ if required.contains(&k.as_str()) => String::new(),
                        Some(d) => format!(", default {}", toml_value(d)),
                        None => ", optional".into(),
                    };
                    let range = crate::value_range(&format!("{prefix}.{k}"))
                        .map_or(String::new(), |r| format!(", range {r}"));
                    format!("`{k}` ({}{default}{range})", self.type_name(v))
                })
                .collect();
            let fields = if fields.is_empty() {
                String::new()
            } else {
                format!(" with {}", fields.join(", "))
            };
            out.push(format!("`kind = {tag}`{fields}: {}", text_of(kind)));
        }
        out.join(" ")
    }

    /// The section `[key]` (or `[[key]]`, `array`) of struct schema `section`, then its
    /// subsections.
    fn section(&mut self, key: &str, section: &Value, doc: &str, array: bool) {
        // The rows of an array's tables are keyed `key[].field`, as the ranges are.
        let (header, prefix) = if array {
            (format!("[[{key}]]"), format!("{key}[]"))
        } else {
            (format!("[{key}]"), key.to_owned())
        };
        let _ = writeln!(self.out, "## `{header}`\n");
        if !doc.is_empty() {
            let _ = writeln!(self.out, "{doc}\n");
        }
        let required: Vec<&str> = section
            .get("required")
            .and_then(Value::as_array)
            .map(|r| r.iter().filter_map(Value::as_str).collect())
            .unwrap_or_default();
        let props = section["properties"].as_object().expect("a struct");
        let mut subsections = Vec::new();
        let mut rows = Vec::new();
        for (name, prop) in props {
            let full = format!("{prefix}.{name}");
            let value = without_null(self.defs, prop);
            let items = (value.get("type").and_then(Value::as_str) == Some("array"))
                .then(|| value.get("items").map(|i| resolve(self.defs, i)))
                .flatten();
            let mut doc = text_of(prop);
            if doc.is_empty() {
                doc = text_of(value);
            }
            if is_struct(value) {
                let presence = if required.contains(&name.as_str()) {
                    "Required."
                } else if prop.get("anyOf").is_some() {
                    "Optional."
                } else {
                    "Optional; every key has a default."
                };
                let doc = format!("{doc} {presence}");
                subsections.push((full, value, doc.trim().to_owned(), false));
                continue;
            }
            if let Some(item) = items.filter(|i| is_struct(i)) {
                let doc = format!("{doc} Any number of them, each a table of these keys.");
                subsections.push((full, item, doc.trim().to_owned(), true));
                continue;
            }
            let default = if required.contains(&name.as_str()) {
                "required".to_owned()
            } else {
                prop.get("default").map_or("absent".into(), toml_value)
            };
            let range = crate::value_range(&full).map_or(String::new(), |r| r.to_string());
            let choices = self.choices(&full, prop);
            let meaning = [doc, choices]
                .into_iter()
                .filter(|t| !t.is_empty())
                .collect::<Vec<_>>()
                .join(" ");
            rows.push(format!(
                "| `{full}` | {} | {} | {range} | {meaning} |",
                self.type_name(prop),
                default.replace('|', "\\|"),
            ));
        }
        if !rows.is_empty() {
            self.out
                .push_str("| key | type | default | range | meaning |\n|---|---|---|---|---|\n");
            for row in rows {
                self.out.push_str(&row);
                self.out.push('\n');
            }
            self.out.push('\n');
        }
        let (file, example) = example(key, &header);
        let _ = writeln!(
            self.out,
            "Example (`cases/{file}`):\n\n```toml\n{example}\n```\n"
        );
        for (key, schema, doc, array) in subsections {
            self.section(&key, schema, &doc, array);
        }
    }
}

/// The example of section `key`: its table cut from the scene [`EXAMPLES`] names.
fn example(key: &str, header: &str) -> (&'static str, String) {
    let file = EXAMPLES
        .iter()
        .find(|(k, _)| *k == key)
        .unwrap_or_else(|| panic!("section `{key}` has no example in reference.rs, EXAMPLES"))
        .1;
    let text = std::fs::read_to_string(root().join("cases").join(file)).unwrap();
    let example = table_text(&text, header)
        .unwrap_or_else(|| panic!("cases/{file} has no {header} for the reference's example"));
    (file, example)
}

/// The text of docs/SCENE.md.
pub(crate) fn markdown() -> String {
    let schema = schemars::schema_for!(crate::Scene);
    let schema = schema.as_value();
    let defs = schema["$defs"].as_object().expect("the section types");
    let mut r = Reference {
        defs,
        out: String::new(),
        kinds_listed_at: BTreeMap::new(),
    };
    let _ = write!(
        r.out,
        "# Scene reference

Every key of a scene file, generated from the schema: the doc comments and defaults of the
section types in `scene/src/` and the ranges validation holds numbers to
(`scene/src/ranges.rs`). Do not edit it by hand: after a change to the schema, regenerate it
with

```sh
{REGENERATE}
```

(a test fails while it is out of step). Scenes are TOML; units are in the key names
(`dt_fluid_s`, `diameter_m`, ...) and the doc comments. Every number must be finite; a key
not listed is refused, naming it. `base = \"FILE\"` at the top starts the scene from another:
the scene is laid over it table by table (coupling-protocol/PROTOCOL.md, section 10.1).
Rules between keys (`coupling.dt_fluid_s` = `substeps` x `dt_dem_s`, whole numbers of steps,
the DEM and the fluid seeing the same periodic sides) are stated with the keys and enforced
on load, each refusal naming the file, line and key.

Default \"absent\": the key may be left out, with the meaning its description gives. Sections
are in alphabetical order, as are the keys within them.

"
    );
    let top = schema["properties"].as_object().expect("the sections");
    let required: Vec<&str> = schema["required"]
        .as_array()
        .map(|r| r.iter().filter_map(Value::as_str).collect())
        .unwrap_or_default();
    for (name, prop) in top {
        let value = without_null(defs, prop);
        let mut doc = text_of(prop);
        if doc.is_empty() {
            doc = text_of(value);
        }
        let presence = if required.contains(&name.as_str()) {
            "Required."
        } else {
            "Optional."
        };
        r.section(name, value, format!("{doc} {presence}").trim(), false);
    }
    r.out.trim_end().to_owned() + "\n"
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene_md() -> String {
        std::fs::read_to_string(root().join("docs/SCENE.md")).unwrap_or_default()
    }

    #[test]
    fn scene_md_is_in_step_with_the_schema() {
        let md = markdown();
        if std::env::var_os("UPDATE_SCENE_MD").is_some() {
            std::fs::write(root().join("docs/SCENE.md"), &md).unwrap();
            return;
        }
        assert!(
            scene_md() == md,
            "docs/SCENE.md is out of step with the schema; regenerate it: {REGENERATE}"
        );
    }

    /// The rows of the reference: key -> the row's text.
    fn rows(md: &str) -> BTreeMap<String, String> {
        md.lines()
            .filter_map(|l| {
                let key = l.strip_prefix("| `")?.split('`').next()?;
                Some((key.to_owned(), l.to_owned()))
            })
            .collect()
    }

    /// Whether `key` has a row, or, inside a tagged table, is named in its table's row.
    fn documented(rows: &BTreeMap<String, String>, key: &str) -> bool {
        if rows.contains_key(key) {
            return true;
        }
        let Some((parent, leaf)) = key.rsplit_once('.') else {
            return false;
        };
        let mut row = rows.get(parent.trim_end_matches("[]"));
        if let Some(other) = row
            .and_then(|r| r.split("Kinds as for `").nth(1))
            .and_then(|s| s.split('`').next())
        {
            row = rows.get(other);
        }
        row.is_some_and(|r| {
            (leaf == "kind" && r.contains("`kind = ")) || r.contains(&format!("`{leaf}` ("))
        })
    }

    /// Every key a scene of the repository writes is in the reference, found by reading the
    /// scenes, not the schema.
    #[test]
    fn scene_md_names_every_key_the_scenes_write() {
        fn keys(prefix: &str, table: &toml::Table, out: &mut Vec<String>) {
            for (k, v) in table {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                match v {
                    toml::Value::Table(t) => keys(&key, t, out),
                    toml::Value::Array(items)
                        if !items.is_empty() && items.iter().all(|i| i.is_table()) =>
                    {
                        for item in items {
                            keys(&format!("{key}[]"), item.as_table().unwrap(), out);
                        }
                    }
                    _ => out.push(key),
                }
            }
        }
        let rows = rows(&scene_md());
        let mut files = vec![root().join("tests/golden/two-way-short.toml")];
        for dir in ["paper", "validation", "engines", "extremes", "scale"] {
            for entry in std::fs::read_dir(root().join("cases").join(dir)).unwrap() {
                let path = entry.unwrap().path();
                if path.extension().is_some_and(|e| e == "toml") {
                    files.push(path);
                }
            }
        }
        let mut checked = 0;
        for file in files {
            let table: toml::Table = std::fs::read_to_string(&file).unwrap().parse().unwrap();
            let mut written = Vec::new();
            keys("", &table, &mut written);
            for key in written.into_iter().filter(|k| k != "base") {
                assert!(
                    documented(&rows, &key),
                    "{}: `{key}` is not in docs/SCENE.md",
                    file.display()
                );
                checked += 1;
            }
        }
        assert!(checked > 200, "{checked} keys");
    }

    /// Every range validation enforces is stated at its key.
    #[test]
    fn scene_md_states_every_range_validation_enforces() {
        let rows = rows(&scene_md());
        for (key, range) in crate::VALUE_RANGES {
            assert!(documented(&rows, key), "`{key}` is not in docs/SCENE.md");
            match rows.get(*key) {
                Some(row) => assert!(row.contains(&format!("| {range} |")), "`{key}`: {row}"),
                None => {
                    let (parent, leaf) = key.rsplit_once('.').unwrap();
                    let row = &rows[parent.trim_end_matches("[]")];
                    assert!(row.contains(&format!("`{leaf}` (")), "`{key}`: {row}");
                    assert!(row.contains(&format!("range {range})")), "`{key}`: {row}");
                }
            }
        }
    }
}
