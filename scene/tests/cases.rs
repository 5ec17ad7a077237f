//! Every scene under `cases/` loads, and the paper's cases start their particles at the inlet
//! velocity of docs/PAPER.md's case table, the one velocity each case writes.

use cfddem_scene::Scene;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn scenes(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            // cases/trade/ holds the trade study's sweep files, cases/profiles/ the named
            // profiles and cases/screening/ the screen files, not scenes: tests/tests/trade.rs
            // loads the sweeps and every scene they name, tools/src/profile.rs lays every
            // profile over every paper case, and tools/src/screen.rs writes and loads every
            // scene of every screen.
            if path
                .file_name()
                .is_some_and(|n| n == "trade" || n == "profiles" || n == "screening")
            {
                continue;
            }
            scenes(&path, out);
        } else if path.extension().is_some_and(|e| e == "toml") {
            out.push(path);
        }
    }
}

/// The inlet velocity of each case, m/s, as docs/PAPER.md's case table gives it
/// (`| case | charge | inlet velocity | SED | finding |`).
fn paper_table_inlet_velocities() -> Vec<(u32, f64)> {
    let text = std::fs::read_to_string(root().join("docs/PAPER.md")).unwrap();
    let rows: Vec<(u32, f64)> = text
        .lines()
        .filter_map(|line| {
            let cells: Vec<&str> = line.split('|').map(str::trim).collect();
            if cells.len() != 7 {
                return None;
            }
            Some((cells[1].parse().ok()?, cells[3].parse().ok()?))
        })
        .collect();
    assert_eq!(
        rows.iter().map(|r| r.0).collect::<Vec<_>>(),
        (1..=8).collect::<Vec<_>>(),
        "the case table of docs/PAPER.md: {rows:?}"
    );
    rows
}

/// A scene whose particles file is written by a generator (too large to keep: the grain
/// boxes of cases/scale/) names the command in its comments,
/// `#   python3 cases/scale/GENERATOR N --out cases/scale/FILE.csv`. Runs each such command into
/// a temporary copy of the scene's folder and returns (the folder, the copied scene); `None`
/// for a scene without one. So the scene loads as a user who ran the documented command would
/// load it.
fn with_generated_particles(scene: &Path) -> Option<(tempfile::TempDir, PathBuf)> {
    let text = std::fs::read_to_string(scene).unwrap();
    let commands: Vec<Vec<&str>> = text
        .lines()
        .filter_map(|l| l.trim_start_matches('#').trim().strip_prefix("python3 "))
        .map(|c| c.split_whitespace().collect::<Vec<_>>())
        .filter(|w| w.len() == 4 && w[2] == "--out")
        .collect();
    if commands.is_empty() {
        return None;
    }
    let folder = scene.parent().unwrap();
    let copy = tempfile::tempdir().unwrap();
    for entry in std::fs::read_dir(folder).unwrap() {
        let from = entry.unwrap().path();
        if from.extension().is_some_and(|e| e == "toml" || e == "py") {
            std::fs::copy(&from, copy.path().join(from.file_name().unwrap())).unwrap();
        }
    }
    for w in commands {
        let out = copy.path().join(Path::new(w[3]).file_name().unwrap());
        let status = std::process::Command::new("python3")
            .arg(root().join(w[0]))
            .arg(w[1])
            .arg("--out")
            .arg(&out)
            .status()
            .expect("python3 runs");
        assert!(
            status.success(),
            "{}: python3 {}",
            scene.display(),
            w.join(" ")
        );
    }
    let copied = copy.path().join(scene.file_name().unwrap());
    Some((copy, copied))
}

#[test]
fn every_scene_under_cases_loads() {
    let mut all = Vec::new();
    scenes(&root().join("cases"), &mut all);
    assert!(all.len() >= 15, "{all:?}");
    for path in &all {
        // A scene of cases/extremes/ that declares it is refused must not load.
        let table: toml::Table = std::fs::read_to_string(path).unwrap().parse().unwrap();
        let refused = table
            .get("expect")
            .and_then(|e| e.get("outcome"))
            .is_some_and(|o| o.as_str() == Some("refused"));
        if refused {
            assert!(Scene::load(path).is_err(), "{} loads", path.display());
            continue;
        }
        let generated = with_generated_particles(path);
        let path = generated
            .as_ref()
            .map_or(path.as_path(), |(_, p)| p.as_path());
        let scene = Scene::load(path).unwrap_or_else(|e| panic!("{e}"));
        if let Some(v) = scene.insertion_velocity_m_s() {
            assert!(v.iter().all(|x| x.is_finite()), "{}", path.display());
        }
    }
}

/// The inlet velocity was once written twice per case (the fluid's inlet and
/// `dem.insertion.velocity_m_s`); now the insertion takes the inlet's, and both equal the
/// paper's value bit for bit.
#[test]
fn paper_cases_insert_at_their_inlet_velocity() {
    for (case, inlet) in paper_table_inlet_velocities() {
        let path = root().join(format!("cases/paper/case{case}.toml"));
        let scene = Scene::load(&path).unwrap();
        assert_eq!(
            scene.fluid_inlet_velocity_m_s(),
            Some([inlet, 0.0, 0.0]),
            "case {case}: the fluid's inlet"
        );
        assert_eq!(
            scene.insertion_velocity_m_s(),
            Some([inlet, 0.0, 0.0]),
            "case {case}: the inserted particles"
        );
        let insertion = scene.dem.insertion.as_ref().unwrap();
        assert_eq!(
            insertion.velocity_m_s, None,
            "case {case} writes the inlet velocity twice"
        );
    }
}
