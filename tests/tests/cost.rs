//! Every run's cost breakdown (`run.json` `timing.phases` and `timing.counters`, issue 15
//! section 3) and the rule that a model the scene does not use is not evaluated: short scenes
//! through the runner, each disabled model's counter read as zero beside the same scene with
//! the model on, where it must not be (so that each zero can fail). The phases of every run
//! add up to its step loop's time (docs/RELIABILITY.md, "What run.json holds").

use cfddem_tests::*;
use std::path::{Path, PathBuf};

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Runs `scene` through the runner into `dir/name` and returns its `run.json` and log.
fn run(scene: &Path, dir: &Path, name: &str) -> (serde_json::Value, String) {
    run_with(scene, dir, name, &[])
}

/// [`run`] with more arguments for the runner.
fn run_with(scene: &Path, dir: &Path, name: &str, args: &[&str]) -> (serde_json::Value, String) {
    let out = dir.join(name);
    let mut all = vec![scene.to_str().unwrap(), "--out", out.to_str().unwrap()];
    all.extend_from_slice(args);
    let o = run_case(&all);
    let err = stderr(&o);
    assert!(o.status.success(), "{name}: {err}");
    (json(&out.join("run.json")), err)
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// A dry scene of 5 us: two particles head-on (as cases/validation/head-on-impact.toml, they
/// touch at 0.5 us) and a third sent onto a plane below them (it touches at 1 us), with
/// `extra` appended (a cohesion, a charge).
fn dry_scene(dir: &Path, name: &str, material: &str, extra: &str) -> PathBuf {
    let text = format!(
        "[run]\nname = \"{name}\"\nend_time_s = 5e-6\ngravity_m_s2 = [0.0, 0.0, 0.0]\n\
         [coupling]\ndt_dem_s = 1e-8\nsubsteps = 10\n\
         [particles]\ndiameter_m = 20e-6\ndensity_kg_m3 = 2600\ncapacity = 3\n\
         positions_m = [[0.0, 0.0, 0.0], [20.1e-6, 0.0, 0.0], [0.0, 100e-6, -39.9e-6]]\n\
         velocities_m_s = [[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0], [0.0, 0.0, -0.1]]\n\
         [dem]\nplanes = [{{ point_m = [0.0, 0.0, -50e-6], normal = [0.0, 0.0, 1.0] }}]\n\
         [dem.material]\nshear_modulus_pa = 1e7\npoisson_ratio = 0.25\nrestitution = 0.55\n\
         friction = 0.5\n{material}\n\
         [output]\ninterval_s = 1e-6\n{extra}"
    );
    write(dir, name, &text)
}

/// The golden two-way scene (finite-volume fluid, insertion, a cylinder, an outlet; 30
/// coupling steps) with `extra` appended.
fn coupled_scene(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let base = root().join("tests/golden/two-way-short.toml");
    write(
        dir,
        name,
        &format!("base = {:?}\n{extra}", base.display().to_string()),
    )
}

fn counter(run: &serde_json::Value, side: &str, name: &str) -> u64 {
    run["timing"]["counters"][side][name]
        .as_u64()
        .unwrap_or_else(|| panic!("no counter {side}.{name} in {}", run["timing"]))
}

/// Each engine's phases in run.json: named, non-negative, their fractions of the loop, and
/// adding up to the loop time (the rest is the phase "other"), to round-off.
fn check_phases(run: &serde_json::Value, side: &str) {
    let timing = &run["timing"];
    let phases = timing["phases"][side]
        .as_array()
        .unwrap_or_else(|| panic!("no {side} phases in {timing}"));
    let loop_s = timing[side]["loop_s"].as_f64().unwrap();
    assert!(loop_s > 0.0, "{timing}");
    let mut sum = 0.0;
    for p in phases {
        let s = p["seconds"].as_f64().unwrap();
        assert!(s >= -1e-9, "{side}: {p}");
        let fraction = p["fraction"].as_f64().unwrap();
        assert!((fraction - s / loop_s).abs() < 1e-9, "{side}: {p}");
        sum += s;
    }
    assert_eq!(phases.last().unwrap()["name"], "other", "{side}: {timing}");
    assert!(
        (sum - loop_s).abs() < 1e-9 * loop_s.max(1.0),
        "{side}: the phases add up to {sum} s, the loop took {loop_s} s: {timing}"
    );
    // The phases are in the loop's own split too: the wait is the loop's waiting time.
    if let Some(wait) = phases.iter().find(|p| p["name"] == "coupling wait") {
        let waiting_s = timing[side]["waiting_s"].as_f64().unwrap();
        assert!((wait["seconds"].as_f64().unwrap() - waiting_s).abs() < 1e-12);
    }
}

/// Without cohesion (SED 0, no wall cohesion) the JKR law and the wall cohesion are never
/// evaluated, though the pair and the wall contacts are; with a surface energy or a wall
/// cohesion they are, once per contact evaluation of that law. A dry run's breakdown has the
/// DEM's phases and no fluid.
#[test]
fn cohesion_is_evaluated_only_in_a_scene_with_cohesion() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Two force-pass threads, whatever the machine's cores, and one below: the counts must not
    // depend on the thread count.
    let threads = |n: u32| format!("{} --threads {n}", bin("dem-solver").display());
    let two = threads(2);
    let two = ["--dem", two.as_str()];
    let (hertz, log) = run_with(&dry_scene(d, "hertz", "", ""), d, "hertz", &two);
    let jkr_scene = dry_scene(d, "jkr", "surface_energy_j_m2 = 0.1", "");
    let (jkr, _) = run_with(&jkr_scene, d, "jkr", &two);
    let wall_scene = dry_scene(d, "wall", "wall_cohesion_j_m3 = 1e4", "");
    let (wall, _) = run_with(&wall_scene, d, "wall", &two);
    for r in [&hertz, &jkr, &wall] {
        check_phases(r, "dem");
        assert!(r["timing"]["phases"]["fluid"].is_null(), "{}", r["timing"]);
        assert!(counter(r, "dem", "pair_contact_evaluations") > 0);
        assert!(counter(r, "dem", "wall_contact_evaluations") > 0);
    }
    assert_eq!(counter(&hertz, "dem", "cohesion_evaluations"), 0);
    // JKR: every pair evaluation is the cohesive law's, the walls' are not.
    assert_eq!(
        counter(&jkr, "dem", "cohesion_evaluations"),
        counter(&jkr, "dem", "pair_contact_evaluations")
    );
    assert_eq!(
        counter(&wall, "dem", "cohesion_evaluations"),
        counter(&wall, "dem", "wall_contact_evaluations")
    );
    // 500 DEM steps; the pair and wall contacts each evaluated on a part of them.
    assert_eq!(counter(&hertz, "dem", "dem_steps"), 500);
    assert!(counter(&hertz, "dem", "pair_contact_evaluations") < 500);
    // The log's table, and a dry run has no fluid row.
    assert!(log.contains("cost breakdown"), "{log}");
    assert!(
        log.contains("run-case:   dem    contacts and walls "),
        "{log}"
    );
    assert!(!log.contains("run-case:   dem    walls "), "{log}");
    assert!(!log.contains("run-case:   fluid "), "{log}");
    // On one thread as on two the walls go with the pairs, in one phase; the run is the same
    // (bitwise, docs/DEM.md), so it evaluates the same contacts.
    let one = threads(1);
    let (one, log) = run_with(&jkr_scene, d, "one", &["--dem", one.as_str()]);
    check_phases(&one, "dem");
    assert_eq!(
        one["timing"]["counters"]["dem"],
        jkr["timing"]["counters"]["dem"]
    );
    assert!(
        log.contains("run-case:   dem    contacts and walls "),
        "{log}"
    );
    assert!(!log.contains("run-case:   dem    walls "), "{log}");
}

/// Without charge (no `[dem.coulomb]`, or a charge of 0) no Coulomb pair is evaluated and no
/// Coulomb cell list is built; with a charge both are, the list once per refresh
/// (`refresh_every_steps`) and once at the start.
#[test]
fn coulomb_is_evaluated_only_with_a_charge() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let coulomb = |q: &str| {
        format!("[dem.coulomb]\ncharge_c = {q}\ncutoff_m = 2e-4\nrefresh_every_steps = 20\n")
    };
    let (none, _) = run(&dry_scene(d, "none", "", ""), d, "none");
    let (zero, _) = run(&dry_scene(d, "zero", "", &coulomb("0.0")), d, "zero");
    let (charged, log) = run(
        &dry_scene(d, "charged", "", &coulomb("1e-15")),
        d,
        "charged",
    );
    for r in [&none, &zero] {
        check_phases(r, "dem");
        assert_eq!(counter(r, "dem", "coulomb_pair_evaluations"), 0);
        assert_eq!(counter(r, "dem", "coulomb_list_builds"), 0);
    }
    check_phases(&charged, "dem");
    // 500 steps, refreshed every 20, and the forces of the start: 26 builds.
    assert_eq!(
        counter(&charged, "dem", "coulomb_list_builds"),
        500 / 20 + 1
    );
    // Three particles within the cutoff: 3 pairs per build.
    assert_eq!(
        counter(&charged, "dem", "coulomb_pair_evaluations"),
        3 * (500 / 20 + 1)
    );
    assert!(log.contains("run-case:   dem    coulomb"), "{log}");
}

/// One-way coupling maps no particle onto the grid, two-way maps them every coupling step; a
/// frozen flow takes no transient fluid step after its steady solve, a transient one takes
/// one per coupling step. Both engines report their phases, adding up to their loops.
#[test]
fn one_way_maps_nothing_and_a_frozen_flow_takes_no_fluid_step() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (two_way, log) = run(&coupled_scene(d, "two-way", ""), d, "two-way");
    let (one_way, _) = run(
        &coupled_scene(d, "one-way", "[coupling]\nmode = \"one-way\"\n"),
        d,
        "one-way",
    );
    let frozen = "[coupling]\nmode = \"one-way\"\n[fluid.finite_volume]\nmode = \"steady\"\n";
    let (frozen, _) = run(&coupled_scene(d, "frozen", frozen), d, "frozen");
    for r in [&two_way, &one_way, &frozen] {
        check_phases(r, "fluid");
        check_phases(r, "dem");
        // 3e-4 s of 1e-5 s coupling steps.
        assert_eq!(r["timing"]["fluid"]["steps"].as_u64(), Some(30));
    }
    assert_eq!(counter(&two_way, "fluid", "mapping_calls"), 30);
    assert_eq!(counter(&one_way, "fluid", "mapping_calls"), 0);
    assert_eq!(counter(&frozen, "fluid", "mapping_calls"), 0);
    assert_eq!(counter(&two_way, "fluid", "transient_steps"), 30);
    assert_eq!(counter(&one_way, "fluid", "transient_steps"), 30);
    assert_eq!(counter(&frozen, "fluid", "transient_steps"), 0);
    assert_eq!(counter(&frozen, "fluid", "fluid_substeps"), 0);
    // The particles are sampled every step all the same.
    assert!(counter(&frozen, "fluid", "samples") >= 30 * 8);
    for side in ["fluid", "dem"] {
        assert!(
            log.contains(&format!("run-case:   {side:<6} coupling wait")),
            "{log}"
        );
    }
    assert!(log.contains("run-case:   fluid  pressure solve"), "{log}");
}

/// An engine that writes no timing (the Python fluid engine) is shown as such: `null` in
/// run.json and a line in the table, not an error; the DEM's phases are there all the same.
#[test]
fn an_engine_without_phases_is_shown_as_such() {
    if let Some(why) = python_engine_unavailable() {
        assert!(!engines_required(), "{why}");
        print_skip("an_engine_without_phases_is_shown_as_such", &why);
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("python");
    let o = run_case(&[
        case("validation/settling-particles.toml").to_str().unwrap(),
        "--fluid",
        python_engine().to_str().unwrap(),
        "--duration",
        "2e-4",
        "--out",
        out.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    let run = json(&out.join("run.json"));
    assert_eq!(run["exit_status"], "finished");
    for key in ["fluid", "coupling_overhead_s"] {
        assert!(run["timing"][key].is_null(), "{key}: {}", run["timing"]);
    }
    assert!(run["timing"]["phases"]["fluid"].is_null());
    check_phases(&run, "dem");
    assert!(
        err.contains("run-case:   fluid  no phases: the engine writes no timing"),
        "{err}"
    );
}
