//! The Code_Saturne fluid engine (`engines/code-saturne-engine`, GPL, outside the cargo build:
//! a launcher script and the C user sources of a Code_Saturne 6.0 case, linked against
//! `libcfddem_coupling`). It must pass the conformance kit and, on the paper's settling
//! validation with dem-solver through the runner, bring every particle to the Stokes terminal
//! velocity. Without Code_Saturne (`scripts/install-code-saturne`) the tests skip, saying why,
//! or fail under `CFDDEM_REQUIRE_ENGINES` (which `.ci/run` sets).

use cfddem_tests::*;
use std::path::PathBuf;
use std::process::Command;

/// The engine's launcher, with `libcfddem_coupling` built into the target folder where the
/// launcher looks for it (`CARGO_TARGET_DIR`, as `target_dir` reads it); `None` after a skip.
fn code_saturne_engine(test: &str) -> Option<PathBuf> {
    if Command::new("code_saturne").arg("--help").output().is_err() {
        print_skip(
            test,
            "Code_Saturne is not installed (code_saturne is not on PATH): run scripts/install-code-saturne",
        );
        return None;
    }
    capi_library_dir();
    Some(root().join("engines/code-saturne-engine/code-saturne-engine"))
}

#[test]
fn the_code_saturne_engine_passes_the_conformance_kit() {
    let Some(engine) = code_saturne_engine("the_code_saturne_engine_passes_the_conformance_kit")
    else {
        return;
    };
    let passed = assert_passes_the_kit("--fluid", engine.to_str().unwrap());
    assert_eq!(passed, cfddem_tools::conformance::CHECKS.len());
}

/// The paper's settling validation with Code_Saturne carrying the (still) water and
/// dem-solver: every particle at the Stokes terminal velocity within 0.5 % (the tolerance of
/// the C and Python engines' tests), one time-series row per Particles message, and
/// fluid-solver's replay of the recording finding no divergence (the flow at rest is answered
/// bit for bit: zero velocity and pressure gradient, free fluid).
#[test]
fn the_code_saturne_engine_and_dem_solver_reach_the_stokes_terminal_velocity() {
    let Some(engine) = code_saturne_engine(
        "the_code_saturne_engine_and_dem_solver_reach_the_stokes_terminal_velocity",
    ) else {
        return;
    };
    // The runner's name for the engine (scripts/run-case), which is `engine`.
    let dir = assert_settling_through("code-saturne-engine", "settle-cs", "Code_Saturne");
    assert_one_fluid_row_per_message(dir.path());
    assert!(engine.exists());
}

/// A finite-volume flow computed by Code_Saturne: plane Poiseuille flow between the walls of
/// `cases/engines/poiseuille-channel.toml` (periodic along x and z, driven by the uniform
/// gradient `driving_pressure_gradient_pa_m`), which exercises the mesh, the face joining,
/// the walls, the driving source and the sampling; and the same channel walled by solid cells
/// (`poiseuille-obstacle.toml`: a box obstacle, one wall on its cells' faces and one on the
/// periodic side whose image cells are solid), which exercises the staircase mesh of the
/// solids. The neutrally buoyant particle on the centre line must move at the analytic
/// centre-line velocity u_max = -G H^2 / (8 mu) within 1 % (10 cells across the channel;
/// measured -0.07 % both ways, as fluid-solver's on the same grids).
#[test]
fn the_code_saturne_engine_carries_a_particle_at_the_poiseuille_centre_line_velocity() {
    let Some(engine) = code_saturne_engine(
        "the_code_saturne_engine_carries_a_particle_at_the_poiseuille_centre_line_velocity",
    ) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    for walls in ["channel", "obstacle"] {
        let out = dir.path().join(walls);
        let scene = case(&format!("engines/poiseuille-{walls}.toml"));
        let run_id = format!("poiseuille-cs-{walls}");
        let o = run_case(&[
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--run-id",
            &run_id,
            "--fluid",
            engine.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{walls}: {}", stderr(&o));
        let (g, h, mu) = (1000.0, 0.2e-3, 1e-3);
        let u_max = g * h * h / (8.0 * mu);
        let last = last_rows(&read_particles(&out.join("particles.csv")));
        assert_eq!(last.len(), 1);
        let rel = (last[0].velocity[0] - u_max).abs() / u_max;
        assert!(
            rel < 0.01,
            "{walls}: v_x = {} vs Poiseuille {u_max} ({:.3} %)",
            last[0].velocity[0],
            rel * 100.0
        );
        assert!(shm_leftovers(&run_id).is_empty());
    }
}

/// The engine on 2 MPI ranks (`CFDDEM_CS_RANKS=2`: Code_Saturne partitions the mesh, rank 0
/// alone speaks the protocol) agrees with 1 rank on the Poiseuille channel's first 1 ms: the
/// particle's velocity within 1e-6 relative (the linear solvers stop at 1e-8 of the residual
/// and the partitioned sums round differently; measured 2e-8 at 3 ms).
#[test]
fn the_code_saturne_engine_on_2_ranks_agrees_with_1_rank() {
    let Some(engine) = code_saturne_engine("the_code_saturne_engine_on_2_ranks_agrees_with_1_rank")
    else {
        return;
    };
    if Command::new("mpiexec").arg("--version").output().is_err() {
        print_skip(
            "the_code_saturne_engine_on_2_ranks_agrees_with_1_rank",
            "mpiexec is not installed (OpenMPI's openmpi-bin comes with code-saturne)",
        );
        return;
    }
    bin("cfddem-run");
    let dir = tempfile::tempdir().unwrap();
    let scene = case("engines/poiseuille-channel.toml");
    let run = |ranks: &str| {
        let out = dir.path().join(format!("ranks-{ranks}"));
        let run_id = format!("poiseuille-cs-{ranks}");
        let o = Command::new(root().join("scripts/run-case"))
            .args([scene.to_str().unwrap(), "--duration", "1e-3", "--out"])
            .arg(&out)
            .args(["--run-id", &run_id, "--fluid", engine.to_str().unwrap()])
            .env("CFDDEM_CS_RANKS", ranks)
            .output()
            .unwrap();
        assert!(o.status.success(), "{ranks} rank(s): {}", stderr(&o));
        assert!(shm_leftovers(&run_id).is_empty());
        let last = last_rows(&read_particles(&out.join("particles.csv")));
        (last[0], out)
    };
    let (one, _) = run("1");
    let (two, out) = run("2");
    // The second rank wrote its own log: the mesh was partitioned.
    assert!(out.join("code-saturne/run_solver_r1.log").exists());
    assert!(one.velocity[0] > 1e-4, "{one:?}");
    let rel = (two.velocity[0] - one.velocity[0]).abs() / one.velocity[0];
    assert!(
        rel < 1e-6,
        "v_x on 2 ranks {} vs 1 rank {} ({rel:e})",
        two.velocity[0],
        one.velocity[0]
    );
}

/// What the engine refuses with exit status 2 and one line naming it: an unknown flag, a
/// scene that is not valid (the library's scene error, naming the key), and scene keys
/// Code_Saturne cannot honour here (a shear prescribed flow, a steady finite-volume start,
/// cut-cell walls of the grains).
#[test]
fn the_code_saturne_engine_refuses_what_it_cannot_run() {
    let Some(engine) = code_saturne_engine("the_code_saturne_engine_refuses_what_it_cannot_run")
    else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let run = |args: &[&str]| run_engine(&engine, args);
    assert_refuses_unknown_flag(&engine);

    let text = std::fs::read_to_string(case("validation/settling-particles.toml")).unwrap();
    let scene = |name: &str, from: &str, to: &str| {
        assert!(text.contains(from), "{from}");
        let path = dir.path().join(name);
        std::fs::write(&path, text.replace(from, to)).unwrap();
        path
    };
    let bad = scene("bad.toml", "viscosity_pa_s = 0.001", "viscosity_pa_s = -1");
    let out = dir.path().join("out-bad");
    let (code, err) = run(&[
        "--case",
        bad.to_str().unwrap(),
        "--run-id",
        "cs-bad",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("error: ") && err.contains("`fluid.viscosity_pa_s` = -1"),
        "{err}"
    );

    let shear = scene(
        "shear.toml",
        "flow = { kind = \"uniform\", velocity_m_s = [0.0, 0.0, 0.0] }",
        "flow = { kind = \"shear\", rate_1_s = 10.0, z0_m = 0.0 }",
    );
    let (code, err) = run(&["--case", shear.to_str().unwrap(), "--run-id", "cs-shear"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("error: ") && err.contains("`fluid.flow.kind` = \"shear\""),
        "{err}"
    );

    let pack = case("paper/fluid-pack.toml");
    let (code, err) = run(&["--case", pack.to_str().unwrap(), "--run-id", "cs-pack"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("error: ") && err.contains("`fluid.finite_volume.initial` = \"steady\""),
        "{err}"
    );
    let rest = dir.path().join("pack-rest.toml");
    let text = std::fs::read_to_string(&pack).unwrap();
    assert!(text.contains("initial = \"steady\""));
    std::fs::write(
        &rest,
        text.replace("initial = \"steady\"", "initial = \"rest\""),
    )
    .unwrap();
    let (code, err) = run(&["--case", rest.to_str().unwrap(), "--run-id", "cs-cut"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("error: ")
            && err.contains("`fluid.finite_volume.wall_treatment` = \"cut-cell\""),
        "{err}"
    );
    for id in ["cs-bad", "cs-shear", "cs-pack", "cs-cut"] {
        assert!(shm_leftovers(id).is_empty(), "{id}");
    }
}

/// The processes whose parent is `pid`, with their command names (`/proc/PID/stat`).
fn children(pid: u32) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(child) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{child}/stat")) else {
            continue;
        };
        // pid (comm) state ppid ...: comm may hold spaces, so split after the last ')'.
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else {
            continue;
        };
        let ppid = stat[close + 1..].split_whitespace().nth(1);
        if ppid.and_then(|p| p.parse::<u32>().ok()) == Some(pid) {
            out.push((child, stat[open + 1..close].to_owned()));
        }
    }
    out
}

/// The processes below `pid` (children, grandchildren, ...), with their command names.
fn descendants(pid: u32) -> Vec<(u32, String)> {
    let mut all = children(pid);
    let mut k = 0;
    while k < all.len() {
        let below = children(all[k].0);
        all.extend(below);
        k += 1;
    }
    all
}

/// The MPI rank of process `pid` (OpenMPI's OMPI_COMM_WORLD_RANK), if it has one.
fn mpi_rank(pid: u32) -> Option<u32> {
    let env = std::fs::read(format!("/proc/{pid}/environ")).ok()?;
    env.split(|&b| b == 0).find_map(|v| {
        std::str::from_utf8(v)
            .ok()?
            .strip_prefix("OMPI_COMM_WORLD_RANK=")?
            .parse()
            .ok()
    })
}

/// A runner a test started, stopped with SIGTERM (it stops its engines) if the test fails
/// before the runner ends, so that a failed test leaves no run behind.
struct Runner(std::process::Child);

impl Drop for Runner {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            // SAFETY: a signal to the runner this test started, which has not been reaped.
            unsafe { libc::kill(self.0.id() as libc::pid_t, libc::SIGTERM) };
            let _ = self.0.wait();
        }
    }
}

/// A Code_Saturne solver killed mid-run (SIGKILL) stops the run as a killed fluid-solver does
/// (tests/tests/foundation.rs): the runner exits non-zero within 10 s, naming the fluid side,
/// the DEM says its peer died, nothing of the run outlives it, and it leaves no shared-memory
/// file. The same for the second of two MPI ranks, which does not speak the protocol (MPI ends
/// the job). The other way round, a killed DEM ends the Code_Saturne solver: the coupling
/// library reports the dead peer to the user sources, which stop the solver with that error.
#[test]
fn a_killed_code_saturne_solver_or_dem_stops_the_run_within_seconds() {
    let Some(engine) =
        code_saturne_engine("a_killed_code_saturne_solver_or_dem_stops_the_run_within_seconds")
    else {
        return;
    };
    bin("cfddem-run");
    let dir = tempfile::tempdir().unwrap();
    let scene = case("engines/poiseuille-channel.toml");
    for (victim, ranks) in [("fluid", "1"), ("dem", "1"), ("fluid", "2")] {
        let out = dir.path().join(format!("{victim}-{ranks}"));
        let run_id = format!("kill-cs-{victim}-{ranks}");
        let mut runner = Runner(
            Command::new(root().join("scripts/run-case"))
                .args([scene.to_str().unwrap(), "--duration", "100", "--out"])
                .arg(&out)
                .args(["--run-id", &run_id, "--fluid", engine.to_str().unwrap()])
                .env("CFDDEM_CS_RANKS", ranks)
                // A file, not a pipe: nobody reads the log before the runner ends.
                .stderr(std::fs::File::create(dir.path().join(format!("{run_id}.log"))).unwrap())
                .spawn()
                .unwrap(),
        );
        let log = || std::fs::read_to_string(dir.path().join(format!("{run_id}.log"))).unwrap();
        // Mid-run: the runner's progress file (rewritten as the DEM steps; the DEM's own CSV is
        // buffered) is past step 10, or on two ranks, whose steps are slow on a shared 2-core
        // machine, past step 1: both ranks are in the time loop.
        let progress = out.join("progress");
        let past = if ranks == "1" { 10 } else { 1 };
        let start = std::time::Instant::now();
        while std::fs::read_to_string(&progress)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["step"].as_u64())
            .is_none_or(|step| step <= past)
        {
            if let Some(status) = runner.0.try_wait().unwrap() {
                panic!("the run ended ({status}) before it was killed: {}", log());
            }
            assert!(
                start.elapsed() < std::time::Duration::from_secs(300),
                "the run did not start: {}",
                log()
            );
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        let engines = descendants(runner.0.id());
        let name = if victim == "fluid" {
            "cs_solver"
        } else {
            "dem-solver"
        };
        // On two ranks the second one, which does not speak the protocol.
        let rank = (ranks == "2").then_some(1);
        let Some(&(pid, _)) = engines
            .iter()
            .find(|(pid, comm)| comm.starts_with(name) && mpi_rank(*pid) == rank)
        else {
            panic!("no {name} (rank {rank:?}) below the runner: {engines:?}");
        };
        // SAFETY: SIGKILL to a child of the runner this test started.
        unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
        let t = std::time::Instant::now();
        let status = runner.0.wait().unwrap();
        let waited = t.elapsed();
        let err = log();
        assert!(!status.success(), "the run survived its {victim}: {err}");
        assert!(
            waited < std::time::Duration::from_secs(10),
            "the runner took {waited:?} after the {victim} was killed: {err}"
        );
        assert!(err.contains(&format!("the {victim} side")), "{err}");
        let peer = if victim == "fluid" {
            "peer code-saturne-engine"
        } else {
            "peer dem-solver"
        };
        if ranks == "1" {
            assert!(err.contains(peer) && err.contains("died"), "{err}");
        }
        for (pid, comm) in engines {
            assert!(
                !std::path::Path::new(&format!("/proc/{pid}")).exists()
                    || std::fs::read_to_string(format!("/proc/{pid}/stat"))
                        .is_ok_and(|s| s.contains(") Z ")),
                "{comm} ({pid}) outlived the run"
            );
        }
        let left = shm_leftovers(&run_id);
        assert!(left.is_empty(), "after killing the {victim}: {left:?}");
        println!("{victim} on {ranks} rank(s) killed: the runner stopped {waited:?} later; {err}");
    }
}
