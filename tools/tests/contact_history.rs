//! `contact-history`'s pairs on real frames: the last two frames of paper case 2 from each DEM
//! engine (tests/data/README.md). Read with the rule of each engine's law, the bonds and
//! agglomerates are the counts the engine itself wrote, and the bonded pairs rest at the
//! analytic zero of that law: JKR's delta_0 (paper eqs. 3-4) and SJKR's zero mapped to the
//! same pull-off force (engines/liggghts-engine/src/cohesion.rs).

use cfddem_scene::Scene;
use cfddem_tools::contacts::{self, BondRule, FrameCounts};
use std::path::Path;

fn counts(frames_file: &str, law: impl Fn(BondRule) -> BondRule) -> Vec<FrameCounts> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(&root.join("../cases/paper-hexagonal/case2.toml")).unwrap();
    let (geometry, jkr) = contacts::scene_rules(&scene).unwrap();
    let frames = contacts::read_frames(&root.join("tests/data").join(frames_file)).unwrap();
    assert_eq!(frames.len(), 2);
    let h = contacts::history(&frames, &geometry, &[law(jkr)]);
    h.rows.iter().map(|r| r.counts[0]).collect()
}

#[test]
fn dem_solvers_frames_give_its_own_counts_and_jkr_resting_overlap() {
    let c = counts("case2-dem-solver-frames.csv", |jkr| jkr);
    // dem-solver's dem_timeseries.csv at 0.999 s and 1 s.
    let got: Vec<_> = c
        .iter()
        .map(|c| (c.bonds, c.agglomerates, c.largest))
        .collect();
    assert_eq!(got, [(37, 32, 3), (37, 32, 3)]);
    // JKR's delta_0 = a_0^2 / R* - sqrt(4 pi gamma a_0 / E*), a_0^3 = 9 pi gamma R*^2 / E*.
    let delta_0 = 0.2027e-6;
    for c in &c {
        assert!((-c.median_gap_m / delta_0 - 1.0).abs() < 0.01, "{c:?}");
    }
}

#[test]
fn liggghts_frames_give_its_own_counts_and_sjkr_resting_overlap() {
    let c = counts("case2-liggghts-frames.csv", |_| BondRule::Overlap);
    // The LIGGGHTS engine's dem_timeseries.csv at 0.999 s and 1 s.
    let got: Vec<_> = c
        .iter()
        .map(|c| (c.bonds, c.agglomerates, c.largest))
        .collect();
    assert_eq!(got, [(31, 26, 3), (32, 27, 3)]);
    // The zero of k pi (2 R* delta - delta^2 / 4) against Hertz, k = 1.186e6 J/m^3
    // (engines/liggghts-engine/tests/cohesion.rs measures it in LIGGGHTS: 0.8419 um).
    let zero = 0.8419e-6;
    for c in &c {
        assert!((-c.median_gap_m / zero - 1.0).abs() < 0.01, "{c:?}");
    }
}

#[test]
fn a_bad_folder_is_named_with_what_to_give_and_no_table_is_printed() {
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&Path]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_contact-history"))
            .args(args)
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let missing = dir.path().join("missing");
    let (code, out, err) = run(&[&missing]);
    assert_eq!(code, Some(2));
    assert!(
        out.is_empty() && err.contains("no such run folder"),
        "{err}"
    );
    let (code, _, err) = run(&[dir.path()]);
    assert_eq!(code, Some(2));
    assert!(
        err.contains("no run.json") && err.contains("--scene"),
        "{err}"
    );
    std::fs::write(dir.path().join("run.json"), "{}").unwrap();
    let (_, _, err) = run(&[dir.path()]);
    assert!(err.contains("run.json: names no scene"), "{err}");
}
