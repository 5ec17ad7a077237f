//! Many coupled runs through the runner (`cfddem-run`), a few at a time: the paper's eight
//! cases (`reproduce-paper`), or any list of scenes.
//!
//! A [`Job`] is one run: a name, a scene, the runner's extra arguments and an output folder.
//! [`Scheduler::run`] starts them in order, never more than [`Scheduler::concurrency`] at
//! once, each as `RUNNER SCENE [--duration S] --out DIR --force ARGS...` (replacing what an
//! earlier run left in DIR) with its stdout and stderr in `DIR/run.log`; it shows one
//! progress line (redrawn on a terminal, a plain log line every [`Scheduler::log_every`]
//! otherwise) from the `DIR/progress` file the DEM engine writes (`engine_kit::progress`),
//! and ends with one [`Outcome`] per job.
//!
//! With [`Scheduler::resume`] a job whose `DIR/run.json` (written by the runner) says it
//! finished, with the same duration, is kept untouched; one with a valid checkpoint pair in
//! `DIR/checkpoint/` before the end of this run continues from it (`RUNNER SCENE --resume
//! DIR`, appending to its run.log; bitwise the same result as an uninterrupted run, README
//! "Checkpoints and resuming"), a finished one with a longer duration too (it is extended);
//! the others start afresh.
//!
//! A stop request (the `stop` flag, raised by [`crate::interrupt`] on Ctrl-C) sends SIGINT to
//! every running runner, which stops its engines, and starts nothing more.

use crate::display::{format_duration, Display};
use engine_kit::checkpoint::{latest_pair, read_bytes, CheckpointPair, CHECKPOINT_DIR};
use engine_kit::progress::RunProgress;
use serde::Deserialize;
use std::collections::VecDeque;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, IsTerminal};
use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// File name of a job's runner log inside its output folder.
pub const RUN_LOG: &str = "run.log";

/// File name of the runner's record of a run inside its output folder.
pub const RUN_RECORD: &str = "run.json";

/// Wall time between two redraws of the status line on a terminal.
const REDRAW_EVERY: Duration = Duration::from_secs(1);

/// Wall time between two looks at the running jobs.
const POLL_EVERY: Duration = Duration::from_millis(100);

/// Lines of a failed job's run.log shown with its failure.
const FAILURE_TAIL_LINES: usize = 5;

/// One coupled run.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// Shown in the progress line and the log ("case3").
    pub name: String,
    /// Scene file given to the runner.
    pub scene: PathBuf,
    /// Simulated duration, seconds (the runner's `--duration`); `None`: the scene's
    /// `run.end_time_s`. A resumed job is kept only when its run.json has the same.
    pub duration_s: Option<f64>,
    /// Further runner arguments, after the scene, duration and output folder
    /// (`--fluid CMD`, `--dem CMD`, ...).
    pub runner_args: Vec<String>,
    /// Output folder: the engines' files, run.json and run.log.
    pub out: PathBuf,
}

/// Runs [`Job`]s through the runner, [`Scheduler::concurrency`] at a time.
#[derive(Debug, Clone)]
pub struct Scheduler {
    /// The runner's command: program and leading arguments (`target/release/cfddem-run`).
    pub runner: Vec<String>,
    /// Jobs running at the same time.
    pub concurrency: NonZeroUsize,
    /// Keep finished jobs and continue checkpointed ones (see the module's doc).
    pub resume: bool,
    /// Variables set in every runner's environment (`RAYON_NUM_THREADS`).
    pub env: Vec<(String, String)>,
    /// Off a terminal: wall time between two progress log lines.
    pub log_every: Duration,
    /// Starts every line the scheduler logs ("reproduce-paper").
    pub label: String,
}

/// How one job ended.
#[derive(Debug)]
pub enum Outcome {
    /// Finished in an earlier run (resume); its folder was left untouched.
    Kept,
    /// The runner exited 0.
    Finished,
    /// It did not finish.
    Failed(JobError),
    /// Stopped by a stop request, or not started because of one.
    Stopped,
}

impl Outcome {
    /// Whether the job's output is complete (finished now or kept from before).
    pub fn is_done(&self) -> bool {
        matches!(self, Outcome::Kept | Outcome::Finished)
    }
}

/// Why a job did not finish.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error("{}: cannot create the output folder: {source}", path.display())]
    CreateDir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: cannot open the run log: {source}", path.display())]
    RunLog {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot start the runner '{program}': {source}")]
    Spawn {
        program: String,
        source: std::io::Error,
    },
    #[error("the runner command is empty")]
    NoRunner,
    #[error("the runner exited with code {0}")]
    Exit(i32),
    #[error("the runner was ended by signal {0}")]
    Signal(i32),
}

/// What [`Scheduler::run`] did.
#[derive(Debug)]
pub struct ScheduleReport {
    /// One per job, in the order of the jobs given.
    pub outcomes: Vec<Outcome>,
    /// A stop request arrived.
    pub stopped: bool,
    /// Wall time of the whole schedule.
    pub wall: Duration,
}

/// The part of the runner's `run.json` the scheduler reads.
#[derive(Debug, Deserialize)]
struct RunRecord {
    exit_status: String,
    duration_s: f64,
    #[serde(default)]
    wall_time_s: Option<f64>,
}

impl RunRecord {
    fn read(dir: &Path) -> Option<RunRecord> {
        let text = std::fs::read_to_string(dir.join(RUN_RECORD)).ok()?;
        serde_json::from_str(&text).ok()
    }
}

/// Whether the run whose output folder is `dir` finished, by its `run.json`, with the
/// simulated duration `duration_s` (any when `None`): what [`Scheduler::resume`] keeps.
pub fn finished(dir: &Path, duration_s: Option<f64>) -> bool {
    RunRecord::read(dir).is_some_and(|r| {
        r.exit_status == "finished" && duration_s.is_none_or(|d| d == r.duration_s)
    })
}

/// A binary of this build, next to the running one (the runner beside `reproduce-paper`).
pub fn sibling(name: &str) -> Result<String, String> {
    let exe = std::env::current_exe()
        .map_err(|e| format!("cannot locate this program to find {name} beside it: {e}"))?;
    let path = exe.with_file_name(name);
    if !path.is_file() {
        return Err(format!(
            "{}: the runner is missing (cargo build --release -p cfddem-tools)",
            path.display()
        ));
    }
    Ok(path.display().to_string())
}

/// The environment that gives each of `jobs` runs side by side cores / jobs DEM force-pass
/// threads (`RAYON_NUM_THREADS`), unless the caller's environment sets it: with two runs on
/// two cores a second DEM thread only takes the core from the other run's fluid. One job at a
/// time is left to the runner, which gives the DEM every core, or one fewer in the parallel
/// scheme (the fluid steps beside it). The results are bitwise the same for any thread count
/// (dem-solver/tests/determinism.rs).
pub fn thread_env(jobs: NonZeroUsize) -> Vec<(String, String)> {
    if jobs.get() == 1 {
        return Vec::new();
    }
    dem_threads(|cores| cores / jobs.get())
}

/// The environment of one run's DEM engine in the parallel scheme: the fluid engine steps
/// while the DEM does, so it keeps a core to itself and the DEM gets the others (at least
/// one), unless the caller's environment sets `RAYON_NUM_THREADS`. docs/BENCHMARKS.md, "Both
/// cores for one case", measures the choice.
pub fn parallel_scheme_thread_env() -> Vec<(String, String)> {
    dem_threads(|cores| cores.saturating_sub(1))
}

/// `RAYON_NUM_THREADS` = `threads(cores)` (at least 1), unless the caller's environment sets it.
fn dem_threads(threads: impl FnOnce(usize) -> usize) -> Vec<(String, String)> {
    if std::env::var_os("RAYON_NUM_THREADS").is_some() {
        return Vec::new();
    }
    let cores = std::thread::available_parallelism().map_or(1, NonZeroUsize::get);
    vec![(
        "RAYON_NUM_THREADS".to_owned(),
        threads(cores).max(1).to_string(),
    )]
}

/// A job whose runner is running.
struct Running {
    index: usize,
    child: Child,
}

/// How a job was started.
enum Start {
    Kept,
    Running(Child),
}

/// Off a terminal: wall time between two progress log lines of a tool's runs.
pub const TOOL_LOG_EVERY: Duration = Duration::from_secs(30);

impl Scheduler {
    /// The scheduler of a tool that runs many cases (`reproduce-paper`, `trade-study`,
    /// `screen-paper`), named `label` in its lines: the runner command given on its command
    /// line (program and arguments, split at whitespace), else this build's cfddem-run;
    /// `concurrency` jobs at a time, each DEM engine with its share of the cores
    /// ([`thread_env`]); a progress log line every [`TOOL_LOG_EVERY`] off a terminal.
    pub fn for_tool(
        label: &str,
        runner: Option<&str>,
        concurrency: NonZeroUsize,
        resume: bool,
    ) -> Result<Scheduler, String> {
        let runner: Vec<String> = match runner {
            Some(cmd) => cmd.split_whitespace().map(str::to_owned).collect(),
            None => vec![sibling("cfddem-run")?],
        };
        if runner.is_empty() {
            return Err("--runner is empty".to_owned());
        }
        Ok(Scheduler {
            runner,
            concurrency,
            resume,
            env: thread_env(concurrency),
            log_every: TOOL_LOG_EVERY,
            label: label.to_owned(),
        })
    }

    /// [`Self::run`] as a tool runs it: the progress on stderr (one line redrawn on a
    /// terminal), and Ctrl-C stopping every running job (`crate::interrupt`) for as long as
    /// the jobs run.
    pub fn run_interruptible(&self, jobs: &[Job]) -> ScheduleReport {
        crate::interrupt::install();
        let display = Display::new(std::io::stderr().is_terminal());
        let report = self.run(jobs, &display, crate::interrupt::flag());
        crate::interrupt::restore_default();
        report
    }

    /// Runs `jobs` until each has ended (or a stop request), showing progress on `display`.
    pub fn run(&self, jobs: &[Job], display: &Display, stop: &AtomicBool) -> ScheduleReport {
        let started = Instant::now();
        let mut outcomes: Vec<Option<Outcome>> = jobs.iter().map(|_| None).collect();
        let mut queue: VecDeque<usize> = (0..jobs.len()).collect();
        let mut running: Vec<Running> = Vec::new();
        let mut stopping = false;
        let mut last_log = started;
        let mut last_draw: Option<Instant> = None;
        loop {
            if stop.load(Ordering::SeqCst) && !stopping {
                stopping = true;
                let names: Vec<&str> = running
                    .iter()
                    .map(|r| jobs[r.index].name.as_str())
                    .collect();
                display.clear();
                display.log(&format!(
                    "{}: interrupted; stopping the running jobs ({})",
                    self.label,
                    names.join(" ")
                ));
                for r in &running {
                    // SAFETY: kill(2) on our own child's pid; the runner forwards the
                    // interrupt to its engines.
                    unsafe { libc::kill(r.child.id() as libc::pid_t, libc::SIGINT) };
                }
                for i in queue.drain(..) {
                    outcomes[i] = Some(Outcome::Stopped);
                }
            }
            while running.len() < self.concurrency.get() {
                let Some(index) = queue.pop_front() else {
                    break;
                };
                match self.start(&jobs[index], display) {
                    Ok(Start::Kept) => outcomes[index] = Some(Outcome::Kept),
                    Ok(Start::Running(child)) => running.push(Running { index, child }),
                    Err(e) => {
                        display.clear();
                        display.log(&format!("{}: {} FAILED: {e}", self.label, jobs[index].name));
                        outcomes[index] = Some(Outcome::Failed(e));
                    }
                }
            }
            let mut still = Vec::with_capacity(running.len());
            for mut r in running {
                match r.child.try_wait() {
                    Ok(None) => still.push(r),
                    Ok(Some(status)) => {
                        let outcome = if stopping {
                            Outcome::Stopped
                        } else {
                            self.ended(&jobs[r.index], status, display)
                        };
                        outcomes[r.index] = Some(outcome);
                    }
                    Err(e) => {
                        // The child cannot be asked: wait for it rather than lose it.
                        tracing::warn!("{}: cannot poll the runner: {e}", jobs[r.index].name);
                        let outcome = match r.child.wait() {
                            Ok(status) if !stopping => self.ended(&jobs[r.index], status, display),
                            _ => Outcome::Stopped,
                        };
                        outcomes[r.index] = Some(outcome);
                    }
                }
            }
            running = still;
            if queue.is_empty() && running.is_empty() {
                break;
            }
            if !stopping {
                if display.is_terminal() {
                    if last_draw.is_none_or(|t| t.elapsed() >= REDRAW_EVERY) {
                        last_draw = Some(Instant::now());
                        display.set_status(status_line(jobs, &outcomes, &running, started));
                    }
                } else if last_log.elapsed() >= self.log_every {
                    last_log = Instant::now();
                    display.log(&format!(
                        "{}: {}",
                        self.label,
                        status_line(jobs, &outcomes, &running, started)
                    ));
                }
            }
            std::thread::sleep(POLL_EVERY);
        }
        display.clear();
        ScheduleReport {
            outcomes: outcomes
                .into_iter()
                .map(|o| o.unwrap_or(Outcome::Stopped))
                .collect(),
            stopped: stopping,
            wall: started.elapsed(),
        }
    }

    /// Keeps a finished job (resume), or starts its runner: from its checkpoint (resume) or
    /// afresh.
    fn start(&self, job: &Job, display: &Display) -> Result<Start, JobError> {
        let (program, leading) = self.runner.split_first().ok_or(JobError::NoRunner)?;
        std::fs::create_dir_all(&job.out).map_err(|source| JobError::CreateDir {
            path: job.out.clone(),
            source,
        })?;
        let checkpoint = if self.resume {
            if finished(&job.out, job.duration_s) {
                display.log(&format!(
                    "{}: {} already finished in {}; kept",
                    self.label,
                    job.name,
                    job.out.display()
                ));
                return Ok(Start::Kept);
            }
            let dir = job.out.join(CHECKPOINT_DIR);
            // A dry scene's run has the DEM alone, whose checkpoint is a pair by itself; a
            // scene that does not load is the runner's to report.
            let alone = cfddem_scene::Scene::load(&job.scene).is_ok_and(|s| s.is_dry());
            match latest_pair(&dir, alone) {
                // A checkpoint at or after this run's end (a shorter --duration than the first
                // time) has nothing to continue: the runner would refuse it.
                Ok(Some(pair)) if !before_end(&pair, job.duration_s) => {
                    display.log(&format!(
                        "{}: {}: its checkpoint is not before the end of this run; starting it afresh",
                        self.label, job.name
                    ));
                    None
                }
                Ok(pair) => pair,
                Err(e) => {
                    display.log(&format!(
                        "{}: {}: {e}; starting it afresh",
                        self.label, job.name
                    ));
                    None
                }
            }
        } else {
            None
        };

        let log_path = job.out.join(RUN_LOG);
        let mut command = Command::new(program);
        command.args(leading).arg(&job.scene);
        if let Some(d) = job.duration_s {
            command.arg("--duration").arg(d.to_string());
        }
        let log = if let Some(pair) = &checkpoint {
            display.log(&format!(
                "{}: {} continues from its checkpoint in {} (coupling step {})",
                self.label,
                job.name,
                job.out.display(),
                pair.step
            ));
            command.arg("--resume").arg(&job.out);
            OpenOptions::new().create(true).append(true).open(&log_path)
        } else {
            // A fresh start replaces what an earlier run of the job left; the runner keeps the
            // run.log it writes into (tools/src/run_folder.rs).
            command.arg("--out").arg(&job.out).arg("--force");
            File::create(&log_path)
        }
        .map_err(|source| JobError::RunLog {
            path: log_path.clone(),
            source,
        })?;
        let log_err = log.try_clone().map_err(|source| JobError::RunLog {
            path: log_path.clone(),
            source,
        })?;
        command
            .args(&job.runner_args)
            .envs(self.env.iter().map(|(k, v)| (k, v)))
            .stdin(Stdio::null())
            .stdout(log)
            .stderr(log_err);
        tracing::debug!("{}: {command:?}", job.name);
        let child = command.spawn().map_err(|source| JobError::Spawn {
            program: program.clone(),
            source,
        })?;
        Ok(Start::Running(child))
    }

    /// Logs how a job's runner ended and turns it into its outcome.
    fn ended(&self, job: &Job, status: ExitStatus, display: &Display) -> Outcome {
        display.clear();
        if status.success() {
            let wall = RunRecord::read(&job.out)
                .and_then(|r| r.wall_time_s)
                .map_or(String::new(), |s| format!(" in {s:.1} s"));
            display.log(&format!("{}: {} finished{wall}", self.label, job.name));
            return Outcome::Finished;
        }
        let error = match status.code() {
            Some(code) => JobError::Exit(code),
            None => JobError::Signal(
                std::os::unix::process::ExitStatusExt::signal(&status).unwrap_or(0),
            ),
        };
        let log_path = job.out.join(RUN_LOG);
        let tail = last_lines(&log_path, FAILURE_TAIL_LINES);
        let (what, colon) = if tail.is_empty() {
            ("nothing in", "")
        } else {
            ("last lines of", ":")
        };
        display.log(&format!(
            "{}: {} FAILED: {error}; {what} {}{colon}",
            self.label,
            job.name,
            log_path.display(),
        ));
        for line in tail {
            display.log(&format!("    {line}"));
        }
        Outcome::Failed(error)
    }
}

/// Whether the checkpoint `pair` lies before the end of a run of `duration_s` (the scene's
/// own end when `None`, which the runner checks), by more than round-off.
fn before_end(pair: &CheckpointPair, duration_s: Option<f64>) -> bool {
    let Some(end_s) = duration_s else {
        return true;
    };
    read_bytes(&pair.dem).is_ok_and(|(header, _)| header.time_s < end_s * (1.0 - 1e-9))
}

/// The last `n` lines of a file (none when it cannot be read).
fn last_lines(path: &Path, n: usize) -> Vec<String> {
    let Ok(file) = File::open(path) else {
        return Vec::new();
    };
    let mut kept = VecDeque::with_capacity(n + 1);
    for line in BufReader::new(file).lines().map_while(Result::ok) {
        kept.push_back(line);
        if kept.len() > n {
            kept.pop_front();
        }
    }
    kept.into()
}

/// "3/8 done, 41 % in 12m05s, ~17m20s left | case4 12.5 % t=0.1250 s 412 particles | ...".
///
/// The share of the work counts each ended job as 1 and each running one as its step
/// fraction. The time left extrapolates this session's pace over the jobs it ran, so jobs kept
/// from an earlier session do not make it look faster than it is.
fn status_line(
    jobs: &[Job],
    outcomes: &[Option<Outcome>],
    running: &[Running],
    started: Instant,
) -> String {
    let kept = outcomes
        .iter()
        .filter(|o| matches!(o, Some(Outcome::Kept)))
        .count();
    let ended = outcomes.iter().filter(|o| o.is_some()).count();
    let progress: Vec<(usize, Option<RunProgress>)> = running
        .iter()
        .map(|r| (r.index, RunProgress::read(&jobs[r.index].out)))
        .collect();
    let running_share: f64 = progress
        .iter()
        .filter_map(|(_, p)| p.map(|p| p.fraction()))
        .sum();
    let session_jobs = jobs.len() - kept;
    let session_share = if session_jobs == 0 {
        1.0
    } else {
        ((ended - kept) as f64 + running_share) / session_jobs as f64
    };
    let share = if jobs.is_empty() {
        1.0
    } else {
        (ended as f64 + running_share) / jobs.len() as f64
    };
    let elapsed = started.elapsed().as_secs_f64();
    let left = if session_share > 0.0 {
        format_duration(elapsed * (1.0 - session_share) / session_share)
    } else {
        "?".to_owned()
    };
    let mut line = format!(
        "{ended}/{} done, {:.0} % in {}, ~{left} left",
        jobs.len(),
        100.0 * share,
        format_duration(elapsed)
    );
    for (index, p) in progress {
        let name = &jobs[index].name;
        match p {
            Some(p) => line.push_str(&format!(
                " | {name} {:.1} % t={:.4} s {} particles",
                100.0 * p.fraction(),
                p.time_s,
                p.particles
            )),
            None => line.push_str(&format!(" | {name} starting")),
        }
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in for the runner: logs "start NAME" and "end NAME" to $FAKE_LOG around a
    /// sleep of $FAKE_SLEEP (default 0.3 s), fails with exit code 3 for a scene named fail.toml, hangs for one named
    /// hang.toml, and otherwise writes the run.json the real runner writes on success.
    const FAKE_RUNNER: &str = r#"
scene=$1; shift
duration=1
while [ $# -gt 0 ]; do
  case "$1" in
    --duration) duration=$2; shift 2 ;;
    --out|--resume) dir=$2; how=$1; shift 2 ;;
    *) shift ;;
  esac
done
name=$(basename "$dir")
echo "start $name $how" >> "$FAKE_LOG"
case "$scene" in *hang.toml) exec sleep 30 ;; esac
sleep "${FAKE_SLEEP:-0.3}"
echo "end $name" >> "$FAKE_LOG"
case "$scene" in *fail.toml) echo "error: it failed" >&2; exit 3 ;; esac
echo "threads $RAYON_NUM_THREADS"
printf '{"exit_status": "finished", "duration_s": %s, "wall_time_s": 0.3}\n' "$duration" > "$dir/run.json"
"#;

    struct Fixture {
        dir: tempfile::TempDir,
    }

    impl Fixture {
        fn new() -> Self {
            let dir = tempfile::tempdir().unwrap();
            std::fs::write(dir.path().join("runner.sh"), FAKE_RUNNER).unwrap();
            Self { dir }
        }

        fn scheduler(&self, concurrency: usize, resume: bool) -> Scheduler {
            Scheduler {
                runner: vec![
                    "/bin/sh".to_owned(),
                    self.dir.path().join("runner.sh").display().to_string(),
                ],
                concurrency: NonZeroUsize::new(concurrency).unwrap(),
                resume,
                env: vec![
                    ("FAKE_LOG".to_owned(), self.log_path().display().to_string()),
                    ("RAYON_NUM_THREADS".to_owned(), "1".to_owned()),
                ],
                log_every: Duration::from_secs(30),
                label: "test".to_owned(),
            }
        }

        fn job(&self, name: &str, scene: &str) -> Job {
            Job {
                name: name.to_owned(),
                scene: PathBuf::from(scene),
                duration_s: Some(0.5),
                runner_args: Vec::new(),
                out: self.dir.path().join(name),
            }
        }

        fn log_path(&self) -> PathBuf {
            self.dir.path().join("fake.log")
        }

        fn log(&self) -> Vec<String> {
            std::fs::read_to_string(self.log_path())
                .unwrap_or_default()
                .lines()
                .map(str::to_owned)
                .collect()
        }

        fn run(&self, scheduler: &Scheduler, jobs: &[Job]) -> ScheduleReport {
            scheduler.run(jobs, &Display::new(false), &AtomicBool::new(false))
        }
    }

    /// Most runs alive at once according to the fake runner's start/end lines.
    fn most_at_once(log: &[String]) -> usize {
        let (mut now, mut most) = (0usize, 0usize);
        for line in log {
            if line.starts_with("start ") {
                now += 1;
                most = most.max(now);
            } else if line.starts_with("end ") {
                now -= 1;
            }
        }
        most
    }

    #[test]
    fn never_more_jobs_at_once_than_the_concurrency_limit() {
        let f = Fixture::new();
        let jobs: Vec<Job> = (1..=5)
            .map(|n| f.job(&format!("case{n}"), "ok.toml"))
            .collect();
        // Each run long enough that a slow start of the second on a busy machine still
        // overlaps the first.
        let mut scheduler = f.scheduler(2, false);
        scheduler
            .env
            .push(("FAKE_SLEEP".to_owned(), "1".to_owned()));
        let report = f.run(&scheduler, &jobs);
        assert!(
            report
                .outcomes
                .iter()
                .all(|o| matches!(o, Outcome::Finished)),
            "{report:?}"
        );
        let log = f.log();
        assert_eq!(log.iter().filter(|l| l.starts_with("start ")).count(), 5);
        assert_eq!(most_at_once(&log), 2, "{log:?}");
        // The first two jobs given start first (their runners race to log, so in either
        // order).
        let mut first: Vec<&str> = log
            .iter()
            .filter_map(|l| l.strip_prefix("start "))
            .take(2)
            .collect();
        first.sort();
        assert_eq!(first, ["case1 --out", "case2 --out"], "{log:?}");
        // The runner's output is in run.log, with the environment the scheduler sets.
        let run_log = std::fs::read_to_string(jobs[0].out.join(RUN_LOG)).unwrap();
        assert_eq!(run_log.trim(), "threads 1");
    }

    #[test]
    fn one_job_at_a_time_runs_them_one_after_the_other() {
        let f = Fixture::new();
        let jobs = [f.job("a", "ok.toml"), f.job("b", "ok.toml")];
        f.run(&f.scheduler(1, false), &jobs);
        assert_eq!(most_at_once(&f.log()), 1, "{:?}", f.log());
    }

    #[test]
    fn resume_keeps_a_finished_job_and_runs_the_rest() {
        let f = Fixture::new();
        let first = [f.job("case1", "ok.toml")];
        f.run(&f.scheduler(2, false), &first);
        let record = std::fs::read(first[0].out.join(RUN_RECORD)).unwrap();

        let jobs = [f.job("case1", "ok.toml"), f.job("case2", "ok.toml")];
        let report = f.run(&f.scheduler(2, true), &jobs);
        assert!(matches!(report.outcomes[0], Outcome::Kept), "{report:?}");
        assert!(
            matches!(report.outcomes[1], Outcome::Finished),
            "{report:?}"
        );
        let starts: Vec<String> = f
            .log()
            .into_iter()
            .filter(|l| l.starts_with("start "))
            .collect();
        assert_eq!(starts, ["start case1 --out", "start case2 --out"]);
        assert_eq!(
            std::fs::read(first[0].out.join(RUN_RECORD)).unwrap(),
            record
        );
    }

    #[test]
    fn resume_runs_again_a_job_that_finished_with_another_duration() {
        let f = Fixture::new();
        let mut job = f.job("case1", "ok.toml");
        f.run(&f.scheduler(1, false), std::slice::from_ref(&job));
        job.duration_s = Some(0.25);
        let report = f.run(&f.scheduler(1, true), &[job]);
        assert!(
            matches!(report.outcomes[0], Outcome::Finished),
            "{report:?}"
        );
        assert_eq!(
            f.log().iter().filter(|l| l.starts_with("start ")).count(),
            2
        );
    }

    /// A finished job's last checkpoint (here at 0.4 s): a longer duration continues from it
    /// (the runner extends the run), a duration that ends before it starts the job afresh.
    #[test]
    fn resume_continues_from_a_checkpoint_before_the_end_only() {
        let f = Fixture::new();
        let mut job = f.job("case1", "ok.toml");
        f.run(&f.scheduler(1, false), std::slice::from_ref(&job));
        let dir = job.out.join(CHECKPOINT_DIR);
        for role in [coupling_protocol::Role::Fluid, coupling_protocol::Role::Dem] {
            let header = engine_kit::checkpoint::CheckpointHeader {
                role,
                case_hash: 1,
                step: 40,
                time_s: 0.4,
            };
            engine_kit::checkpoint::write(&dir, &header, &0u8).unwrap();
        }
        job.duration_s = Some(0.3);
        f.run(&f.scheduler(1, true), std::slice::from_ref(&job));
        job.duration_s = Some(1.0);
        f.run(&f.scheduler(1, true), std::slice::from_ref(&job));
        let starts: Vec<String> = f
            .log()
            .into_iter()
            .filter(|l| l.starts_with("start "))
            .collect();
        assert_eq!(
            starts,
            [
                "start case1 --out",
                "start case1 --out",
                "start case1 --resume"
            ]
        );
    }

    #[test]
    fn without_resume_a_finished_job_runs_again() {
        let f = Fixture::new();
        let job = f.job("case1", "ok.toml");
        f.run(&f.scheduler(1, false), std::slice::from_ref(&job));
        let report = f.run(&f.scheduler(1, false), &[job]);
        assert!(
            matches!(report.outcomes[0], Outcome::Finished),
            "{report:?}"
        );
        assert_eq!(
            f.log().iter().filter(|l| l.starts_with("start ")).count(),
            2
        );
    }

    #[test]
    fn a_failed_job_is_reported_and_the_others_still_run() {
        let f = Fixture::new();
        let jobs = [
            f.job("a", "fail.toml"),
            f.job("b", "ok.toml"),
            f.job("c", "ok.toml"),
        ];
        let report = f.run(&f.scheduler(2, false), &jobs);
        assert!(
            matches!(report.outcomes[0], Outcome::Failed(JobError::Exit(3))),
            "{report:?}"
        );
        assert!(
            report.outcomes[1..].iter().all(Outcome::is_done),
            "{report:?}"
        );
        assert!(!report.stopped);
        assert_eq!(
            last_lines(&jobs[0].out.join(RUN_LOG), 5),
            ["error: it failed"]
        );
    }

    #[test]
    fn a_runner_that_cannot_start_fails_its_job_with_the_reason() {
        let f = Fixture::new();
        let mut scheduler = f.scheduler(2, false);
        scheduler.runner = vec![f.dir.path().join("no-such-runner").display().to_string()];
        let report = f.run(&scheduler, &[f.job("a", "ok.toml")]);
        assert!(
            matches!(report.outcomes[0], Outcome::Failed(JobError::Spawn { .. })),
            "{report:?}"
        );
    }

    #[test]
    fn a_stop_request_stops_the_running_jobs_and_starts_no_more() {
        let f = Fixture::new();
        let jobs = [
            f.job("a", "hang.toml"),
            f.job("b", "hang.toml"),
            f.job("c", "ok.toml"),
        ];
        let stop = AtomicBool::new(false);
        let report = std::thread::scope(|s| {
            s.spawn(|| {
                std::thread::sleep(Duration::from_millis(500));
                stop.store(true, Ordering::SeqCst);
            });
            f.scheduler(2, false)
                .run(&jobs, &Display::new(false), &stop)
        });
        assert!(report.stopped);
        assert!(
            report
                .outcomes
                .iter()
                .all(|o| matches!(o, Outcome::Stopped)),
            "{report:?}"
        );
        assert!(report.wall < Duration::from_secs(10), "{:?}", report.wall);
        // The third job never started (the first two may not have logged their start yet).
        assert!(!jobs[2].out.exists(), "{:?}", f.log());
    }

    #[test]
    fn the_failure_tail_is_the_last_lines_of_the_log() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.log");
        std::fs::write(&path, "1\n2\n3\n4\n5\n6\n7\n").unwrap();
        assert_eq!(last_lines(&path, 3), ["5", "6", "7"]);
        assert!(last_lines(&dir.path().join("missing"), 3).is_empty());
    }
}
