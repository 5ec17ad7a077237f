//! liggghts-engine on several MPI ranks (docs/SCALING.md) through the runner, as
//! `scripts/run-case --dem-ranks N` starts it: cases/engines/settling-bed.toml on 1, 2 and 4
//! ranks (4 oversubscribed on a 2-core machine) gives the same bed, and the run's guarantees
//! hold with MPI: a killed rank, a killed fluid or a Ctrl-C ends the whole job within seconds,
//! with nothing of the run left in shared memory. Every test skips, printing why, when this
//! build has no libliggghts.so.

mod common;

use common::{engine, main_binaries, mpirun, root, run_with_dem, scratch, skip};
use liggghts_engine::compare::compare;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The runs go one at a time: the checks have time limits, and the machine has 2 cores.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Simulated time of the comparison, s: the bottom layer has landed on the floor (1.4 ms)
/// and the layers above are landing on it, 48 particle contacts at 4 ms
/// (cases/engines/settling-bed.toml).
const AGREE_DURATION_S: f64 = 4e-3;
/// Particle diameter of the scene, m.
const DIAMETER_M: f64 = 20e-6;
/// Largest distance allowed between one particle's positions on two rank counts: 1e-6 of a
/// diameter. The ranks compute the same forces, but on an atom near a sub-domain boundary
/// they are summed in another order (ghost atoms come last in its neighbour list), so the
/// rank counts may differ by round-off, which contacts then amplify (about tenfold per ms in
/// this bed, docs/ENGINES.md). Measured (docs/SCALING.md): 2 and 4 ranks bitwise equal to 1
/// rank up to 5 ms, 8.6e-18 m (4e-13 of a diameter) apart at 6 ms.
const POSITION_TOLERANCE_M: f64 = 1e-6 * DIAMETER_M;
/// Largest velocity difference allowed, as a fraction of the fastest particle's speed.
const VELOCITY_TOLERANCE: f64 = 1e-6;
/// Largest relative difference of the mean bed height and of the kinetic energy (while the
/// bed moves).
const BULK_TOLERANCE: f64 = 1e-6;
/// A killed rank, a killed fluid or a Ctrl-C ends the run within this time.
const STOP_LIMIT: Duration = Duration::from_secs(10);
/// How long a run may take to write its first output rows: generous, because on a loaded
/// machine LIGGGHTS' set-up on several ranks can take minutes.
const START_LIMIT: Duration = Duration::from_secs(300);

/// Runs the settling bed with the DEM command `dem` to `AGREE_DURATION_S`; returns the wall
/// time, s.
fn run_bed(bin: &Path, out: &Path, dem: &str) -> f64 {
    let started = Instant::now();
    let duration = AGREE_DURATION_S.to_string();
    run_with_dem(
        bin,
        &root().join("cases/engines/settling-bed.toml"),
        out,
        &["--duration", &duration],
        dem,
    );
    started.elapsed().as_secs_f64()
}

#[test]
fn the_settling_bed_agrees_on_1_2_and_4_ranks() {
    if skip() {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let bin = main_binaries();
    let dir = scratch("mpi-agree");
    let scene = cfddem_scene::Scene::load(&root().join("cases/engines/settling-bed.toml")).unwrap();
    let periods = scene.domain.as_ref().unwrap().periods();
    // One rank: the plain start, an MPI singleton, as before MPI.
    let wall_1 = run_bed(&bin, &dir.join("1"), &engine().display().to_string());
    for ranks in [2, 4] {
        let out = dir.join(ranks.to_string());
        let wall = run_bed(&bin, &out, &mpirun(ranks));
        // The run really was decomposed: LIGGGHTS ran on that many processes, on a grid that
        // cuts the bed (not the water above it).
        let log = std::fs::read_to_string(out.join("log.liggghts")).unwrap();
        assert!(log.contains(&format!("on {ranks} procs")), "{ranks} ranks");
        let grid = if ranks == 2 {
            "processors 2 1 1"
        } else {
            "processors 2 2 1"
        };
        assert!(log.contains(grid), "{ranks} ranks: no `{grid}` in the log");
        let rows = compare(&dir.join("1"), &out, periods).unwrap();
        assert_eq!(rows.len(), 41, "one row per 1e-4 s over 4 ms, and t = 0");
        let ke_max = rows
            .iter()
            .map(|r| r.kinetic_energy_j[0])
            .fold(0.0, f64::max);
        let (mut dx, mut dv) = (0.0f64, 0.0f64);
        for r in &rows {
            assert!(
                r.max_position_diff_m <= POSITION_TOLERANCE_M,
                "{ranks} ranks, t = {:e} s: a particle is {:e} m from its place on 1 rank (tolerance {POSITION_TOLERANCE_M:e} m)",
                r.time_s,
                r.max_position_diff_m
            );
            assert!(
                r.max_velocity_diff_m_s <= VELOCITY_TOLERANCE * r.max_speed_m_s.max(1e-12),
                "{ranks} ranks: {r:?}"
            );
            let [z1, zn] = r.mean_z_m;
            assert!(
                (z1 - zn).abs() <= BULK_TOLERANCE * z1,
                "{ranks} ranks: {r:?}"
            );
            let [k1, kn] = r.kinetic_energy_j;
            if k1 > 1e-3 * ke_max {
                assert!(
                    (k1 - kn).abs() <= BULK_TOLERANCE * k1,
                    "{ranks} ranks: {r:?}"
                );
            }
            assert_eq!(r.contacts[0], r.contacts[1], "{ranks} ranks: {r:?}");
            dx = dx.max(r.max_position_diff_m);
            dv = dv.max(r.max_velocity_diff_m_s);
        }
        // The bed did settle within the window (the mean height starts at 24.7 um) and its
        // particles touch: the decomposition had contacts to cut.
        let last = rows.last().unwrap();
        assert!(last.mean_z_m[0] < 2.40e-5, "{last:?}");
        assert!(last.contacts[0] > 20.0, "{last:?}");
        eprintln!(
            "settling bed, {AGREE_DURATION_S} s: {ranks} ranks {wall:.1} s wall (1 rank {wall_1:.1} s); \
             largest differences from 1 rank: position {dx:.2e} m, velocity {dv:.2e} m/s"
        );
    }
}

/// A coupled run under test: the runner, its fluid, `mpirun` and the ranks.
struct LiveRun {
    runner: Child,
    run_id: String,
    out: PathBuf,
    fluid: u32,
    mpirun: u32,
    /// (rank, pid).
    ranks: Vec<(usize, u32)>,
}

/// The pids whose parent is `parent` (from /proc).
fn children(parent: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // "pid (comm) state ppid ...": the name may hold spaces, so read after the last ')'.
        let rest = &stat[stat.rfind(')').map_or(0, |i| i + 1)..];
        if rest.split_whitespace().nth(1).and_then(|p| p.parse().ok()) == Some(parent) {
            out.push(pid);
        }
    }
    out
}

fn name(pid: u32) -> String {
    std::fs::read_to_string(format!("/proc/{pid}/comm"))
        .unwrap_or_default()
        .trim()
        .to_owned()
}

/// Whether the process still runs (a zombie, dead but not yet reaped, does not).
fn running(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        let rest = &stat[stat.rfind(')').map_or(0, |i| i + 1)..];
        !matches!(rest.split_whitespace().next(), Some("Z" | "X"))
    })
}

/// The MPI rank of a process `mpirun` started (OpenMPI puts it in the environment).
fn mpi_rank(pid: u32) -> Option<usize> {
    let env = std::fs::read(format!("/proc/{pid}/environ")).ok()?;
    env.split(|&b| b == 0)
        .find_map(|kv| kv.strip_prefix(b"OMPI_COMM_WORLD_RANK="))
        .and_then(|v| std::str::from_utf8(v).ok()?.parse().ok())
}

impl LiveRun {
    /// Starts a long settling bed with the DEM on `ranks` ranks and waits until it runs: the
    /// DEM has written a few output rows.
    fn start(bin: &Path, name_: &str, ranks: usize) -> Self {
        let dir = scratch(name_);
        let out = dir.join("out");
        let run_id = format!("mpi-{name_}-{}", std::process::id());
        let log = std::fs::File::create(dir.join("runner.log")).unwrap();
        let mut runner = Command::new(bin.join("cfddem-run"))
            .arg(root().join("cases/engines/settling-bed.toml"))
            .arg("--out")
            .arg(&out)
            .args([
                "--duration",
                "1",
                "--run-id",
                &run_id,
                "--dem",
                &mpirun(ranks),
            ])
            .stderr(Stdio::from(log))
            .spawn()
            .expect("the runner starts");
        let started = Instant::now();
        let rows = || {
            std::fs::read_to_string(out.join("dem_timeseries.csv")).map_or(0, |t| t.lines().count())
        };
        // The runner log, read after stopping the run, for a failed start.
        let failed = |runner: &mut Child, why: &str| -> ! {
            stop(runner);
            panic!(
                "{why}:\n{}",
                std::fs::read_to_string(dir.join("runner.log")).unwrap_or_default()
            )
        };
        while rows() < 4 {
            if started.elapsed() > START_LIMIT {
                failed(
                    &mut runner,
                    &format!("the run did not start within {START_LIMIT:?}"),
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let kids = children(runner.id());
        let find = |n: &str| kids.iter().copied().find(|&p| name(p) == n);
        let (Some(fluid), Some(mpirun)) = (find("fluid-solver"), find("mpirun")) else {
            failed(
                &mut runner,
                &format!("no fluid engine or mpirun among {kids:?}"),
            );
        };
        let mut ranks_: Vec<(usize, u32)> = children(mpirun)
            .into_iter()
            .filter_map(|p| Some((mpi_rank(p)?, p)))
            .collect();
        ranks_.sort();
        if ranks_.len() != ranks {
            failed(&mut runner, &format!("mpirun's ranks: {ranks_:?}"));
        }
        Self {
            runner,
            run_id,
            out,
            fluid,
            mpirun,
            ranks: ranks_,
        }
    }

    fn log(&self) -> String {
        std::fs::read_to_string(self.out.parent().unwrap().join("runner.log")).unwrap_or_default()
    }

    /// Waits for the runner to exit, at most `STOP_LIMIT` after `since`; returns its exit code
    /// and checks that nothing of the run is left: no process, no shared-memory file.
    fn ended(&mut self, since: Instant) -> Option<i32> {
        let status = loop {
            if let Some(s) = self.runner.try_wait().unwrap() {
                break s;
            }
            if since.elapsed() > STOP_LIMIT {
                let _ = self.runner.kill();
                for (_, p) in &self.ranks {
                    // SAFETY: kill(2) on a process this test started (through the runner).
                    unsafe { libc::kill(*p as libc::pid_t, libc::SIGKILL) };
                }
                panic!("the run did not end within {STOP_LIMIT:?}:\n{}", self.log());
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let took = since.elapsed();
        let mut pids = vec![("fluid", self.fluid), ("mpirun", self.mpirun)];
        pids.extend(self.ranks.iter().map(|&(_, p)| ("rank", p)));
        // The runner has reaped its children; a rank may take a moment more.
        let grace = Instant::now();
        while pids.iter().any(|&(_, p)| running(p)) && grace.elapsed() < Duration::from_secs(2) {
            std::thread::sleep(Duration::from_millis(20));
        }
        for (what, p) in pids {
            assert!(
                !running(p),
                "{what} (pid {p}) still runs after the runner ended"
            );
        }
        let left = coupling_protocol::ports::resource_files(&self.run_id);
        assert!(
            left.is_empty(),
            "left in shared memory: {left:?}\n{}",
            self.log()
        );
        eprintln!("{}: the runner ended after {took:?}", self.run_id);
        status.code()
    }
}

/// Stops a runner that still runs: SIGTERM (it stops its engines and mpirun, which ends the
/// ranks), then SIGKILL after STOP_LIMIT. So a failed test leaves no run behind.
fn stop(runner: &mut Child) {
    if runner.try_wait().ok().flatten().is_some() {
        return;
    }
    // SAFETY: kill(2) on the runner this test started.
    unsafe { libc::kill(runner.id() as libc::pid_t, libc::SIGTERM) };
    let sent = Instant::now();
    while sent.elapsed() < STOP_LIMIT {
        if runner.try_wait().ok().flatten().is_some() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = runner.kill();
    let _ = runner.wait();
}

impl Drop for LiveRun {
    /// A test that failed half-way leaves nothing running: the runner stopped, and the ranks,
    /// mpirun and the fluid killed if they outlived it.
    fn drop(&mut self) {
        stop(&mut self.runner);
        let mut pids = vec![self.fluid, self.mpirun];
        pids.extend(self.ranks.iter().map(|&(_, p)| p));
        for p in pids.into_iter().filter(|&p| running(p)) {
            // SAFETY: kill(2) on a process of this test's run.
            unsafe { libc::kill(p as libc::pid_t, libc::SIGKILL) };
        }
    }
}

#[test]
fn a_killed_rank_ends_the_run() {
    if skip() {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = LiveRun::start(&main_binaries(), "killed-rank", 2);
    let (rank, pid) = run.ranks[1];
    assert_eq!(rank, 1);
    let killed = Instant::now();
    // SAFETY: kill(2) on a rank of this test's run.
    unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
    let code = run.ended(killed);
    assert_eq!(code, Some(1), "{}", run.log());
    // mpirun ends the job; the fluid then reports its peer gone.
    let log = run.log();
    assert!(log.contains("the dem side (mpirun) failed"), "{log}");
}

#[test]
fn a_killed_fluid_ends_the_mpi_run() {
    if skip() {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = LiveRun::start(&main_binaries(), "killed-fluid", 2);
    let killed = Instant::now();
    // SAFETY: kill(2) on this test's fluid engine.
    unsafe { libc::kill(run.fluid as libc::pid_t, libc::SIGKILL) };
    let code = run.ended(killed);
    assert_eq!(code, Some(1), "{}", run.log());
    // Rank 0 saw the peer die and said so before the job ended.
    let log = run.log();
    assert!(
        log.contains("[dem] liggghts-engine: error: peer fluid-solver"),
        "{log}"
    );
}

#[test]
fn ctrl_c_stops_the_mpi_run() {
    if skip() {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = LiveRun::start(&main_binaries(), "ctrl-c", 2);
    let sent = Instant::now();
    // SAFETY: kill(2) on this test's runner.
    unsafe { libc::kill(run.runner.id() as libc::pid_t, libc::SIGINT) };
    let code = run.ended(sent);
    assert_eq!(code, Some(130), "{}", run.log());
}
