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
