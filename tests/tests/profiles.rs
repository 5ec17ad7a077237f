//! The runner's `--profile` (tools/src/profile.rs, docs/TRADEOFFS.md "Profiles"): the engines
//! run the scene with the profile laid over it, and a bad profile stops the run before
//! anything starts.

use cfddem_scene::Scene;
use cfddem_tests::{case, run_case, stderr};

#[test]
fn the_fast_profile_runs_a_paper_case_at_its_own_steps() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fast");
    let scene = case("paper/case6.toml");
    let o = run_case(&[
        scene.to_str().unwrap(),
        "--profile",
        "fast",
        "--duration",
        "0.0005",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("profile fast from"), "{}", stderr(&o));
    let run: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run["exit_status"], "finished");
    assert!(
        run["profile"]
            .as_str()
            .unwrap()
            .ends_with("cases/profiles/fast.toml"),
        "{}",
        run["profile"]
    );
    // What the engines read: the profile's steps, the case's physics.
    let profiled = Scene::load(&out.join("scene-profiled.toml")).unwrap();
    let original = Scene::load(&scene).unwrap();
    assert_eq!(profiled.coupling.dt_fluid_s, 5e-5);
    assert_eq!(profiled.coupling.substeps, 500);
    assert_eq!(
        profiled.dem.coulomb.as_ref().unwrap().refresh_every_steps,
        100
    );
    assert_eq!(
        profiled.dem.coulomb.as_ref().unwrap().charge_c,
        original.dem.coulomb.as_ref().unwrap().charge_c
    );
    // 0.5 ms at 5e-5 s: fluid_flux.csv's time_s column has steps 5e-5 s apart (the paper's
    // 1e-5 s would give 51 rows).
    let flux = std::fs::read_to_string(out.join("fluid_flux.csv")).unwrap();
    let times: Vec<f64> = flux
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(1)?.parse().ok())
        .collect();
    assert!((9..=11).contains(&times.len()), "{times:?}");
    for w in times.windows(2) {
        assert!((w[1] - w[0] - 5e-5).abs() < 1e-12, "{times:?}");
    }
}

#[test]
fn an_unknown_profile_or_a_physics_key_stops_the_run_before_it_starts() {
    let dir = tempfile::tempdir().unwrap();
    let scene = case("paper/case1.toml");
    let out = dir.path().join("none");
    let o = run_case(&[
        scene.to_str().unwrap(),
        "--profile",
        "quick",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--profile quick: no profile of that name"),
        "{}",
        stderr(&o)
    );
    let bad = dir.path().join("charged.toml");
    std::fs::write(&bad, "[dem.coulomb]\ncharge_c = 1e-13\n").unwrap();
    let o = run_case(&[
        scene.to_str().unwrap(),
        "--profile",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("`dem.coulomb.charge_c` is not a speed knob"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists(), "nothing is written for a refused run");
}

#[test]
fn the_paper_parallel_profile_leaves_the_fluid_a_core_of_its_own() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("parallel");
    let scene = case("paper/case6.toml");
    let o = std::process::Command::new(cfddem_tests::root().join("scripts/run-case"))
        .args([
            scene.to_str().unwrap(),
            "--profile",
            "paper-parallel",
            "--duration",
            "0.0002",
            "--out",
            out.to_str().unwrap(),
        ])
        .env_remove("RAYON_NUM_THREADS")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let profiled = Scene::load(&out.join("scene-profiled.toml")).unwrap();
    assert_eq!(
        profiled.coupling.scheme,
        cfddem_scene::CouplingScheme::Parallel
    );
    assert_eq!(profiled.coupling.dt_fluid_s, 1e-5);
    // Every core but the fluid's, and at least one; the DEM says what it got.
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = cores.saturating_sub(1).max(1);
    let log = stderr(&o);
    assert!(
        log.contains(&format!("the DEM gets {threads} force-pass thread(s)")),
        "{log}"
    );
    assert!(
        log.lines()
            .any(|l| l.contains("[dem]") && l.contains(&format!("threads={threads}"))),
        "{log}"
    );
}
