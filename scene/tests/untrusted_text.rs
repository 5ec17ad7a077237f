//! Property tests of the scene loader on arbitrary and mutated text: whatever a scene file
//! says, `Scene::parse` returns a scene within the bounds of the schema or an error naming the
//! file, never a panic. A value pushed to an extreme (1e308, 1e-300, NaN, inf, a huge integer, a
//! negative) is where the study's users will go; it must be refused or run, never crash.
//!
//! The case count follows `PROPTEST_CASES` (default 256); `scripts/fuzz-readers` runs many more.

use cfddem_scene::{Scene, MAX_COUPLING_STEPS, MAX_SUBSTEPS};
use proptest::prelude::*;
use std::path::{Path, PathBuf};

fn golden_scene() -> (PathBuf, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/golden/two-way-short.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    (path, text)
}

/// Parses `text` as the scene file `path`: an accepted scene keeps the schema's bounds, a
/// refused one names the file.
fn parse_is_safe(text: &str, path: &Path) -> Result<(), TestCaseError> {
    match Scene::parse(text, path) {
        Ok(scene) => {
            prop_assert!((scene.coupling_steps() as f64) <= MAX_COUPLING_STEPS);
            prop_assert!(scene.coupling.substeps <= MAX_SUBSTEPS);
            prop_assert!(scene.coupling.dt_fluid_s.is_finite() && scene.coupling.dt_fluid_s > 0.0);
            prop_assert!(scene.run.end_time_s.is_finite());
        }
        Err(e) => {
            let message = e.to_string();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            prop_assert!(message.contains(&name), "does not name the file: {message}");
        }
    }
    Ok(())
}

/// Extreme values a number of the scene may be replaced with.
fn extreme() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("1e308".to_owned()),
        Just("-1e308".to_owned()),
        Just("1e-300".to_owned()),
        Just("0.0".to_owned()),
        Just("-0.0".to_owned()),
        Just("nan".to_owned()),
        Just("inf".to_owned()),
        Just("-inf".to_owned()),
        Just("9223372036854775807".to_owned()),
        Just("-1".to_owned()),
        Just("0".to_owned()),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        any::<i64>().prop_map(|v| v.to_string()),
    ]
}

/// The starts and ends of the numbers in `text` (a digit run with sign, point and exponent).
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let bytes = text.as_bytes();
    let mut found = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let starts = bytes[i].is_ascii_digit()
            && (i == 0 || !(bytes[i - 1].is_ascii_alphanumeric() || bytes[i - 1] == b'_'));
        if starts {
            let mut j = i;
            while j < bytes.len()
                && matches!(bytes[j], b'0'..=b'9' | b'.' | b'e' | b'E' | b'-' | b'+')
            {
                j += 1;
            }
            let from = if i > 0 && bytes[i - 1] == b'-' {
                i - 1
            } else {
                i
            };
            found.push((from, j));
            i = j;
        } else {
            i += 1;
        }
    }
    found
}

proptest! {
    #[test]
    fn arbitrary_text_never_breaks_the_loader(text in "\\PC{0,400}") {
        let dir = tempfile::tempdir().unwrap();
        parse_is_safe(&text, &dir.path().join("random.toml"))?;
    }

    #[test]
    fn a_scene_with_extreme_numbers_is_refused_or_bounded(
        picks in proptest::collection::vec((any::<prop::sample::Index>(), extreme()), 1..4),
    ) {
        let (path, text) = golden_scene();
        let spans = numbers(&text);
        prop_assume!(!spans.is_empty());
        // Replace from the back so that earlier spans stay where they are.
        let mut chosen: Vec<((usize, usize), String)> =
            picks.into_iter().map(|(at, v)| (spans[at.index(spans.len())], v)).collect();
        chosen.sort_by_key(|c| std::cmp::Reverse(c.0));
        chosen.dedup_by(|a, b| a.0 == b.0);
        let mut mutated = text.clone();
        for ((from, to), value) in chosen {
            mutated.replace_range(from..to, &value);
        }
        parse_is_safe(&mutated, &path)?;
    }

    #[test]
    fn a_scene_cut_or_with_a_line_dropped_is_refused_or_bounded(
        cut in any::<prop::sample::Index>(),
        drop_line in any::<prop::sample::Index>(),
    ) {
        let (path, text) = golden_scene();
        let lines: Vec<&str> = text.lines().collect();
        let dropped = drop_line.index(lines.len());
        let without: String = lines
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != dropped)
            .map(|(_, l)| format!("{l}\n"))
            .collect();
        parse_is_safe(&without, &path)?;
        let mut end = cut.index(text.len());
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        parse_is_safe(&text[..end], &path)?;
    }
}

/// The mutations above start from a scene the loader accepts.
#[test]
fn the_scene_mutated_above_loads() {
    let (path, text) = golden_scene();
    Scene::parse(&text, &path).unwrap();
    assert!(numbers(&text).len() > 20);
}
