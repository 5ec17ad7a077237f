//! A run is not harmed by another, and leaves nothing behind: a second run with the same run id
//! or the same output folder is refused before it touches anything of the first, a stray engine
//! on a folder in use is refused, and the files of a run killed with its runner go with the next
//! run.

use cfddem_tests::{bin, case, long_run_scene, root, run_case, shm_leftovers, stderr};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Starts a long run through the runner in its own process group and waits until its DEM has
/// written a few rows.
fn start_long_run(scene: &Path, out: &Path, run_id: &str) -> Child {
    bin("cfddem-run");
    let runner = Command::new(root().join("scripts/run-case"))
        .args([
            scene.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--duration",
            "50",
            "--run-id",
            run_id,
        ])
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap();
    let start = Instant::now();
    while rows(out) < 3 {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "the run did not start"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    runner
}

fn rows(out: &Path) -> usize {
    std::fs::read_to_string(out.join("dem_timeseries.csv")).map_or(0, |t| t.lines().count())
}

/// The first run is still alive and still writing: a new row comes (within a minute, however
/// busy the machine) while the runner has not exited.
fn assert_still_running(runner: &mut Child, out: &Path) {
    let before = rows(out);
    let start = Instant::now();
    while rows(out) == before {
        assert!(
            runner.try_wait().unwrap().is_none(),
            "the first run died beside the second"
        );
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the first run stopped writing"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        runner.try_wait().unwrap().is_none(),
        "the first run died beside the second"
    );
}

/// Stops the first run with Ctrl-C, as a user would, and checks it ends as a stopped run does.
fn interrupt(mut runner: Child, run_id: &str) {
    // SAFETY: signalling our own child.
    unsafe { libc::kill(runner.id() as libc::pid_t, libc::SIGINT) };
    assert_eq!(runner.wait().unwrap().code(), Some(130));
    assert!(shm_leftovers(run_id).is_empty());
}

/// Issue item 3: a second runner given the id of a live run used to remove the live run's
/// shared memory as "stale", and the live run died. It is now refused up front (exit 2).
#[test]
fn a_live_run_id_is_refused_and_the_live_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let scene = long_run_scene(dir.path());
    let first = dir.path().join("first");
    let mut runner = start_long_run(&scene, &first, "live-id");
    let second = run_case(&[
        scene.to_str().unwrap(),
        "--out",
        dir.path().join("second").to_str().unwrap(),
        "--duration",
        "2e-3",
        "--run-id",
        "live-id",
    ]);
    assert_eq!(second.status.code(), Some(2), "{}", stderr(&second));
    assert!(
        stderr(&second).contains("run id live-id belongs to a run that is still alive"),
        "{}",
        stderr(&second)
    );
    assert_still_running(&mut runner, &first);
    interrupt(runner, "live-id");
}

/// Issue item 4: two runs, or a stray engine, on one output folder used to tear each other's
/// files and both report success. The folder is locked by the run that owns it; a second runner
/// and a stray engine are refused before they write anything, and the first run's CSV stays
/// whole.
#[test]
fn a_second_writer_of_an_output_folder_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let scene = long_run_scene(dir.path());
    let out = dir.path().join("shared");
    let mut runner = start_long_run(&scene, &out, "folder-owner");
    let second = run_case(&[
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--duration",
        "2e-3",
    ]);
    assert_eq!(second.status.code(), Some(2), "{}", stderr(&second));
    assert!(
        stderr(&second).contains("the folder is in use"),
        "{}",
        stderr(&second)
    );
    let stray = Command::new(bin("dem-solver"))
        .args([
            "--case",
            scene.to_str().unwrap(),
            "--run-id",
            "stray-engine",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!stray.status.success());
    assert!(
        stderr(&stray).contains("the folder is in use: another dem is writing it"),
        "{}",
        stderr(&stray)
    );
    assert_still_running(&mut runner, &out);
    interrupt(runner, "folder-owner");
    let text = std::fs::read_to_string(out.join("dem_timeseries.csv")).unwrap();
    assert!(!text.contains('\0'), "NUL bytes in the first run's CSV");
    let columns = text.lines().next().unwrap().split(',').count();
    for (i, line) in text.lines().enumerate() {
        assert_eq!(line.split(',').count(), columns, "line {}: {line}", i + 1);
    }
}

/// Issue item 10: a runner killed (SIGKILL) together with its engines leaves its shared-memory
/// files; the next run finds that every process of that run is dead and removes them.
#[test]
fn the_next_run_removes_the_files_of_a_run_killed_with_its_runner() {
    let dir = tempfile::tempdir().unwrap();
    let scene = long_run_scene(dir.path());
    let mut runner = start_long_run(&scene, &dir.path().join("killed"), "killed-group");
    // SAFETY: the runner leads its own process group; the engines are in it.
    unsafe { libc::kill(-(runner.id() as libc::pid_t), libc::SIGKILL) };
    runner.wait().unwrap();
    // The engines are gone with the group; give the kernel a moment to reap them.
    let start = Instant::now();
    while coupling_protocol::ports::run_nodes("killed-group").is_ok_and(|n| !n.alive.is_empty()) {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "engines still alive"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        !shm_leftovers("killed-group").is_empty(),
        "a killed run left nothing, so this test shows nothing"
    );
    let next = run_case(&[
        case("validation/settling-particles.toml").to_str().unwrap(),
        "--out",
        dir.path().join("next").to_str().unwrap(),
        "--duration",
        "2e-3",
    ]);
    assert!(next.status.success(), "{}", stderr(&next));
    assert!(
        stderr(&next).contains("left by dead run killed-group"),
        "{}",
        stderr(&next)
    );
    assert_eq!(shm_leftovers("killed-group"), Vec::<PathBuf>::new());
}

/// Issue item 5: iceoryx2 made the run's domain segment (`..._node.0_10_0.global_mgmt`) 0666,
/// so another local user could stop a run whose id is known. Every file of a running run is now
/// its user's only, and a run id for which another user has already made a file is refused.
#[test]
fn a_runs_shared_memory_is_private_and_a_foreign_file_is_refused() {
    use std::os::unix::fs::MetadataExt;
    let dir = tempfile::tempdir().unwrap();
    let scene = long_run_scene(dir.path());
    let runner = start_long_run(&scene, &dir.path().join("private"), "private-files");
    let files = shm_leftovers("private-files");
    assert!(
        files
            .iter()
            .any(|f| f.to_string_lossy().ends_with("global_mgmt")),
        "{files:?}"
    );
    for f in &files {
        let mode = std::fs::symlink_metadata(f).unwrap().mode();
        assert_eq!(mode & 0o077, 0, "{} has mode {mode:o}", f.display());
    }
    interrupt(runner, "private-files");

    // A file of the run id made beforehand by another user (here: nobody, uid 65534).
    let planted = PathBuf::from("/dev/shm/cfddem_foreign-id_planted");
    std::fs::write(&planted, b"").unwrap();
    let path = std::ffi::CString::new(planted.to_str().unwrap()).unwrap();
    // SAFETY: a valid C string; chown only changes the owner of the file made above.
    let chowned = unsafe { libc::chown(path.as_ptr(), 65534, 65534) } == 0;
    assert!(
        chowned,
        "making a file of another user needs root: {}",
        std::io::Error::last_os_error()
    );
    let o = run_case(&[
        case("validation/settling-particles.toml").to_str().unwrap(),
        "--out",
        dir.path().join("foreign").to_str().unwrap(),
        "--duration",
        "2e-3",
        "--run-id",
        "foreign-id",
    ]);
    std::fs::remove_file(&planted).unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("belongs to another user (uid 65534)"),
        "{}",
        stderr(&o)
    );
}

/// `cases/paper/fluid-pack.toml` with cell size `h` and `connect_timeout_s`, written into `dir`.
fn fluid_pack(dir: &Path, h: &str, connect_timeout_s: &str) -> PathBuf {
    let text = std::fs::read_to_string(case("paper/fluid-pack.toml")).unwrap();
    let line = text
        .lines()
        .find(|l| l.starts_with("cell_size_m = "))
        .unwrap();
    let text = text.replace(line, &format!("cell_size_m = {h}")).replacen(
        "[coupling]\n",
        &format!("[coupling]\nconnect_timeout_s = {connect_timeout_s}\n"),
        1,
    );
    let path = dir.join("grid.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Issue item 8, first half: a grid of 1.3e8 cells passes the scene's 2e8 cap but needs some
/// 500 GiB. The fluid refuses it before allocating anything, naming the key, the cells, its
/// estimate and what the machine has, and the run ends as a refused scene does (exit 2), at
/// once: it used to build the grid until the DEM gave up waiting.
#[test]
fn a_grid_larger_than_the_machines_memory_is_refused_at_start() {
    let dir = tempfile::tempdir().unwrap();
    let scene = fluid_pack(dir.path(), "1.2e-6", "30");
    let started = Instant::now();
    let o = run_case(&[
        scene.to_str().unwrap(),
        "--out",
        dir.path().join("out").to_str().unwrap(),
        "--run-id",
        "huge-grid",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    for part in [
        "fluid.finite_volume.cell_size_m gives a grid of 1.3",
        "e8 cells, which needs about",
        "GiB available (MemAvailable",
    ] {
        assert!(err.contains(part), "{part:?} in {err}");
    }
    assert!(started.elapsed() < Duration::from_secs(20), "{err}");
    assert!(shm_leftovers("huge-grid").is_empty());
}

/// Issue item 8, second half: a fluid still building its grid (about 8 s for these 2.2e5
/// cells with a steady start) when the DEM's handshake wait (1 s here) ends. The DEM used to
/// say the fluid "did not shake hands (is its engine running with the same --run-id?)"; the
/// fluid's node now exists while it sets up, so the DEM says it is still setting up, how
/// large its grid is and what to change.
#[test]
fn a_fluid_still_setting_up_is_said_to_be_setting_up_not_missing() {
    let dir = tempfile::tempdir().unwrap();
    let scene = fluid_pack(dir.path(), "10e-6", "1");
    let o = run_case(&[
        scene.to_str().unwrap(),
        "--out",
        dir.path().join("out").to_str().unwrap(),
        "--run-id",
        "slow-setup",
        "--grace",
        "1",
    ]);
    let err = stderr(&o);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("peer fluid is running but still setting up: no handshake within 1."),
        "{err}"
    );
    assert!(
        err.contains("the fluid sets up a grid of 2.244e5 cells: raise coupling.connect_timeout_s or use a coarser fluid.finite_volume.cell_size_m"),
        "{err}"
    );
    assert!(!err.contains("same --run-id"), "{err}");
    assert!(err.contains("setting up the grid: 224400 cells"), "{err}");
    assert!(shm_leftovers("slow-setup").is_empty());
}

/// Issue item 11: `particles.capacity` is a bound, not a reservation. A capacity of 1e10 with
/// the 8 particles of the settling scene used to abort the fluid ("memory allocation of
/// 880000000000 bytes failed": its particle buffer was reserved for the capacity); the run now
/// ends as with a capacity of 8. The shared-memory segments are still sized for the capacity
/// (iceoryx2 fixes a slice's largest length when the port is made), but tmpfs allocates only
/// the pages written, so they cost what the particles present fill.
#[test]
fn a_huge_particle_capacity_with_few_particles_runs() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(case("validation/settling-particles.toml")).unwrap();
    assert!(text.contains("\ncapacity = 8\n"));
    let scene = dir.path().join("capacity.toml");
    std::fs::write(
        &scene,
        text.replace("\ncapacity = 8\n", "\ncapacity = 10000000000\n"),
    )
    .unwrap();
    let o = run_case(&[
        scene.to_str().unwrap(),
        "--out",
        dir.path().join("out").to_str().unwrap(),
        "--duration",
        "1e-3",
        "--run-id",
        "huge-capacity",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(shm_leftovers("huge-capacity").is_empty());
}
