//! The screening of the paper's unknowns (`screen-paper`, tools/src/screen.rs) end to end on a
//! short window: a reference variant with its replicate pair and a variant with a physics key,
//! every case through the runner, then each variant's report and the one table of all.

use cfddem_tests::{bin, case, stderr};
use std::path::Path;
use std::process::Command;

fn screen(file: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    Command::new(bin("screen-paper"))
        .arg(file)
        .arg("--out")
        .arg(out)
        .arg("--scenes")
        .arg(case("paper"))
        .args(extra)
        .output()
        .expect("screen-paper starts")
}

#[test]
fn a_screen_runs_every_variant_and_tabulates_them_against_the_reference() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("screen.toml");
    // Cases 6 and 7 are one scene with two seeds: the reference's spread. At 0.02 m/s the
    // first particles are 0.3 mm downstream of the insertion plane after 15 ms.
    std::fs::write(
        &file,
        "duration_s = 0.015\n\
         [[variant]]\nname = \"as-is\"\ncases = [6, 7]\n\
         [[variant]]\nname = \"free-space\"\nabout = \"no periodic images\"\ncases = [6]\n\
         set = { \"dem.coulomb.images\" = \"none\" }\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = screen(&file, &out, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Each variant ran its own scenes.
    let scene = std::fs::read_to_string(out.join("free-space/scenes/case6.toml")).unwrap();
    assert!(scene.contains("images = \"none\""), "{scene}");
    for dir in ["as-is/case6", "as-is/case7", "free-space/case6"] {
        let summary = out.join(dir).join("summary.json");
        assert!(summary.is_file(), "{dir}: {}", stderr(&o));
    }
    assert!(out.join("free-space/REPORT.md").is_file());
    let md = std::fs::read_to_string(out.join("SCREEN.md")).unwrap();
    assert!(
        md.contains("| free-space | 6 | no periodic images |"),
        "{md}"
    );
    let rows: Vec<&str> = md
        .lines()
        .filter(|l| l.starts_with("| free-space | 6 |"))
        .collect();
    assert_eq!(rows.len(), 2, "{md}");
    // 15 particles inserted, none out yet: the same count in both readings.
    let csv = std::fs::read_to_string(out.join("screen.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 4, "{csv}");
    assert!(lines[3].starts_with("free-space,6,0.015,"), "{csv}");

    // --resume keeps every finished case: nothing runs again.
    let stamp = |d: &str| {
        std::fs::metadata(out.join(d).join("run.log"))
            .unwrap()
            .modified()
            .unwrap()
    };
    let before = stamp("free-space/case6");
    let o = screen(&file, &out, &["--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(stamp("free-space/case6"), before, "{}", stderr(&o));
}

#[test]
fn a_bad_screen_is_refused_before_anything_runs() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("screen.toml");
    std::fs::write(
        &file,
        "duration_s = 0.01\n[[variant]]\nname = \"typo\"\ncases = [6]\nset = { \"dem.coulomb.imagez\" = \"none\" }\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let o = screen(&file, &out, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("imagez"), "{}", stderr(&o));
    assert!(!out.join("typo/case6").exists());
}

/// The lattice of a scene's grains: (porosity of the pack, narrowest gap between grains, m).
/// The pack's area per grain is the column spacing times the spacing along a column (two
/// grains per column over the 1.2 mm period), as in both readings of the paper's "0.6 mm
/// between centres".
fn lattice(scene: &Path) -> (f64, f64) {
    let text = std::fs::read_to_string(scene).unwrap();
    let table: toml::Table = toml::from_str(&text).unwrap();
    let grains: Vec<(f64, f64, f64)> = table["dem"]["cylinders"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let centre = c["center_m"].as_array().unwrap();
            let at = |k: usize| {
                centre[k]
                    .as_float()
                    .unwrap_or_else(|| centre[k].as_integer().unwrap() as f64)
            };
            (at(0), at(1), c["radius_m"].as_float().unwrap())
        })
        .collect();
    assert_eq!(
        grains.len(),
        10,
        "eight whole and four half grains: {scene:?}"
    );
    let mut xs: Vec<f64> = grains.iter().map(|g| g.0).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
    let column = (xs[xs.len() - 1] - xs[0]) / (xs.len() - 1) as f64;
    let r = grains[0].2;
    let porosity = 1.0 - std::f64::consts::PI * r * r / (column * 0.6e-3);
    let mut gap = f64::INFINITY;
    for (i, a) in grains.iter().enumerate() {
        for b in &grains[i + 1..] {
            for dy in [-1.2e-3, 0.0, 1.2e-3] {
                let d = (a.0 - b.0).hypot(a.1 - b.1 - dy);
                gap = gap.min(d - a.2 - b.2);
            }
        }
    }
    (porosity, gap)
}

#[test]
fn every_screen_file_writes_scenes_that_load() {
    let mut files: Vec<_> = std::fs::read_dir(case("screening"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 4, "{files:?}");
    for file in files {
        let dir = tempfile::tempdir().unwrap();
        // --report-only writes and loads every scene and runs nothing; with no finished case
        // it has no reference to tabulate against, which it says.
        let o = screen(&file, dir.path(), &["--report-only"]);
        assert!(
            stderr(&o).contains("the reference variant 'as-is' has no finished case"),
            "{file:?}: {}",
            stderr(&o)
        );
        let screen: toml::Table = toml::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
        for v in screen["variant"].as_array().unwrap() {
            let scenes = dir.path().join(v["name"].as_str().unwrap()).join("scenes");
            for n in v["cases"].as_array().unwrap() {
                let scene = scenes.join(format!("case{}.toml", n.as_integer().unwrap()));
                assert!(scene.is_file(), "{file:?}: {scene:?}");
            }
        }
        if file.ends_with("grain-lattice.toml") {
            // The paper: "0.6 mm between centres, a porosity of 0.366". The hexagonal reading
            // (cases/paper) keeps 0.5 mm grains and gives 0.370 with 100 um throats; the
            // staggered one gives 0.366 with 0.539 mm grains and 61 um throats.
            let (p, gap) = lattice(&dir.path().join("as-is/scenes/case1.toml"));
            assert!(
                (p - 0.370).abs() < 5e-4 && (gap - 100e-6).abs() < 0.5e-6,
                "{p} {gap}"
            );
            let (p, gap) = lattice(&dir.path().join("grains-staggered/scenes/case1.toml"));
            assert!(
                (p - 0.366).abs() < 5e-4 && (gap - 61e-6).abs() < 0.5e-6,
                "{p} {gap}"
            );
        }
    }
}
