//! A dry scene (no `[fluid]`) through the runner: the DEM engine runs alone, with no fluid
//! process and no shared memory, free fall is exact with gravity as given (no drag, no
//! buoyancy), a run is bitwise reproducible, and Ctrl-C and `--resume` work as for a coupled
//! run (docs/DEM.md, "A dry run").

use cfddem_tests::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Gravity of the dry scenes, m/s^2 (along -z).
const G: f64 = 9.81;
/// Start height of the falling particles, m.
const Z0: f64 = 1e-3;

/// Three particles falling freely, far apart, in a dry scene of `end_time_s`: DEM step 1e-6 s,
/// 10 steps per loop step, a row every 1e-4 s, a snapshot every 1e-3 s and, with
/// `checkpoint`, a checkpoint every 1e-3 s.
fn falling_scene(dir: &Path, end_time_s: f64, checkpoint: bool) -> PathBuf {
    let checkpoints = if checkpoint {
        "checkpoint_interval_s = 1e-3\n"
    } else {
        ""
    };
    let text = format!(
        "[run]\nname = \"dry-fall\"\nend_time_s = {end_time_s:e}\ngravity_m_s2 = [0.0, 0.0, -{G}]\n\
         [coupling]\ndt_dem_s = 1e-6\nsubsteps = 10\n\
         [particles]\ndiameter_m = 20e-6\ndensity_kg_m3 = 2600\ncapacity = 3\n\
         positions_m = [[0.0, 0.0, {Z0:e}], [1e-3, 0.0, {Z0:e}], [2e-3, 0.0, {Z0:e}]]\n\
         velocities_m_s = [[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.0, 0.02]]\n\
         [output]\ninterval_s = 1e-4\nsnapshot_interval_s = 1e-3\n{checkpoints}"
    );
    let path = dir.join(format!("dry-{end_time_s:e}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// The names (`/proc/PID/comm`) of the processes whose parent is `parent`.
fn children_names(parent: u32) -> Vec<String> {
    let mut names = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        if entry.file_name().to_string_lossy().parse::<u32>().is_err() {
            continue;
        }
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else {
            continue;
        };
        // pid (comm) state ppid ...: comm may hold spaces, so split after the last ')'.
        let after = &stat[stat.rfind(')').unwrap() + 2..];
        if after.split(' ').nth(1).and_then(|p| p.parse::<u32>().ok()) == Some(parent) {
            let comm = std::fs::read_to_string(entry.path().join("comm")).unwrap_or_default();
            names.push(comm.trim().to_owned());
        }
    }
    names
}

fn run_json(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap()
}

/// While a dry run goes on, the runner's only child is the DEM engine and no file of the run
/// is in shared memory (/dev/shm, /tmp/iceoryx2); at the end the runner's log and run.json say
/// `fluid: none`, no fluid output or lock exists, and the particles fell exactly as
/// z = z0 + v0 t - g t^2 / 2 (velocity Verlet is exact at constant acceleration; with a fluid
/// their buoyancy would slow them by rho_f / rho_p = 38 %), to 1e-10 m and 1e-9 m/s (the
/// round-off of 2e4 loop steps of 10 DEM steps: at most 4e-12 m and 4e-11 m/s).
#[test]
fn a_dry_run_starts_no_fluid_process_and_no_shared_memory() {
    let dir = tempfile::tempdir().unwrap();
    // 0.2 s: 20 000 loop steps, long enough to look at the run while it goes on.
    let scene = falling_scene(dir.path(), 0.2, false);
    let out = dir.path().join("run");
    let run_id = format!("dry-{}", std::process::id());
    let mut runner = Command::new(bin("cfddem-run"))
        .arg(&scene)
        .args(["--out", out.to_str().unwrap(), "--run-id", &run_id])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let mut looked = 0;
    while runner.try_wait().unwrap().is_none() {
        // A child still named like the runner is one forked but not yet turned into its
        // engine (between fork and exec): not yet a process to judge.
        let names = children_names(runner.id());
        if !names.is_empty() && !names.iter().any(|n| n == "cfddem-run") {
            assert_eq!(names, ["dem-solver"], "the runner's children");
            looked += 1;
        }
        let files = shm_leftovers(&run_id);
        assert!(files.is_empty(), "shared memory of a dry run: {files:?}");
        assert!(start.elapsed() < Duration::from_secs(120), "the run hangs");
        std::thread::sleep(Duration::from_millis(10));
    }
    let o = runner.wait_with_output().unwrap();
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(looked > 0, "the run ended before it was looked at: {err}");
    assert!(err.contains("fluid: none"), "{err}");
    assert!(
        !err.lines().any(|l| l.starts_with("[fluid]")),
        "a fluid engine logged: {err}"
    );
    assert!(shm_leftovers(&run_id).is_empty());
    let record = run_json(&out);
    assert_eq!(record["fluid"], "none", "{record}");
    assert_eq!(record["exit_status"], "finished", "{record}");
    assert!(
        record["timing"]["dem"]["loop_s"].as_f64().is_some(),
        "{record}"
    );
    assert!(record["summary"].is_object(), "{record}");
    for absent in ["fluid_timeseries.csv", ".fluid.lock", "timing-fluid.json"] {
        assert!(!out.join(absent).exists(), "{absent} in a dry run");
    }

    let rows = read_particles(&out.join("particles.csv"));
    let v0 = [[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.0, 0.0, 0.02]];
    let x0 = [0.0, 1e-3, 2e-3];
    let mut checked = 0;
    for r in &rows {
        let (t, i) = (r.time_s, r.id as usize);
        let z = Z0 + v0[i][2] * t - 0.5 * G * t * t;
        let x = x0[i] + v0[i][0] * t;
        assert!(
            (r.position[2] - z).abs() < 1e-10,
            "particle {i} at t = {t}: z {} vs {z}",
            r.position[2]
        );
        assert!(
            (r.position[0] - x).abs() < 1e-10,
            "particle {i} at t = {t}: x {} vs {x}",
            r.position[0]
        );
        assert!(
            (r.velocity[2] - (v0[i][2] - G * t)).abs() < 1e-9,
            "particle {i}: v_z"
        );
        checked += 1;
    }
    assert_eq!(checked, 3 * 2001, "rows at t = 0, 1e-4, ..., 0.2 s");
}

/// Two dry runs of the head-on impact end with the same bits, as two coupled runs do.
#[test]
fn a_dry_run_is_bitwise_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    let scene = case("validation/head-on-impact.toml");
    let mut finals = Vec::new();
    for name in ["a", "b"] {
        let out = dir.path().join(name);
        let o = run_case(&[scene.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        finals.push((
            std::fs::read(out.join("particles_final.csv")).unwrap(),
            std::fs::read(out.join("particles.csv")).unwrap(),
        ));
    }
    assert!(!finals[0].0.is_empty());
    assert!(finals[0] == finals[1], "the two dry runs differ");
}

/// A dry run stopped after its checkpoint at 2e-3 s and resumed (`--resume DIR --duration`)
/// ends with the bits of one uninterrupted run; a resume of a dry run has the DEM's file alone
/// to start from.
#[test]
fn a_dry_run_resumes_to_the_uninterrupted_bits() {
    let dir = tempfile::tempdir().unwrap();
    let scene = falling_scene(dir.path(), 4e-3, true);
    let whole = dir.path().join("whole");
    let o = run_case(&[scene.to_str().unwrap(), "--out", whole.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));

    let part = dir.path().join("part");
    let o = run_case(&[
        scene.to_str().unwrap(),
        "--out",
        part.to_str().unwrap(),
        "--duration",
        "2.5e-3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let checkpoints: Vec<String> = std::fs::read_dir(part.join("checkpoint"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(checkpoints, ["dem.0000000200.ckpt"], "the newest only");
    let o = run_case(&[
        scene.to_str().unwrap(),
        "--resume",
        part.to_str().unwrap(),
        "--duration",
        "4e-3",
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("resumed from coupling step 200"), "{err}");
    for name in ["dem_timeseries.csv", "particles.csv", "particles_final.csv"] {
        let (a, b) = (
            std::fs::read(whole.join(name)).unwrap(),
            std::fs::read(part.join(name)).unwrap(),
        );
        assert!(a == b, "{name} differs after the resume");
    }
    assert_eq!(run_json(&part)["resumed_from_step"], 200);
}

/// Ctrl-C stops a dry run within 5 s with exit 130, its outputs flushed up to the stop.
#[test]
fn ctrl_c_stops_a_dry_run() {
    let dir = tempfile::tempdir().unwrap();
    let scene = falling_scene(dir.path(), 50.0, false);
    let out = dir.path().join("run");
    let run_id = format!("dry-ctrl-c-{}", std::process::id());
    let mut runner = Command::new(bin("cfddem-run"))
        .arg(&scene)
        .args(["--out", out.to_str().unwrap(), "--run-id", &run_id])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let csv = out.join("dem_timeseries.csv");
    let start = Instant::now();
    while std::fs::read_to_string(&csv).map_or(0, |t| t.lines().count()) < 3 {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(runner.id() as libc::pid_t, libc::SIGINT) };
    let t = Instant::now();
    let status = runner.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
    assert_eq!(run_json(&out)["exit_status"], "interrupted");
    // The engine flushed what it wrote: every row is whole.
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.ends_with('\n') && text.lines().count() > 3, "{text}");
    assert!(shm_leftovers(&run_id).is_empty());
}

/// `--fluid` for a dry scene is refused before anything starts; the fluid engine given a dry
/// scene directly refuses it in one line (exit 2, bad input).
#[test]
fn a_fluid_engine_for_a_dry_scene_is_refused_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let scene = case("validation/head-on-impact.toml");
    let out = dir.path().join("run");
    let fluid = bin("fluid-solver");
    let o = run_case(&[
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--fluid",
        fluid.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--fluid: ")
            && err.contains("has no [fluid] section")
            && err.contains("leave --fluid out"),
        "{err}"
    );
    assert!(!out.join("particles.csv").exists());

    let o = Command::new(&fluid)
        .args(["--case", scene.to_str().unwrap(), "--run-id", "dry-fluid"])
        .args(["--out", dir.path().join("fluid").to_str().unwrap()])
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(
        lines[0].starts_with("fluid-solver: error: ") && lines[0].contains("no [fluid] section"),
        "{err}"
    );
    assert!(shm_leftovers("dry-fluid").is_empty());
}
