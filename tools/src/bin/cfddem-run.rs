//! `cfddem-run` (called by `scripts/run-case`): starts a fluid and a DEM engine on one scene
//! with a fresh run id, forwards Ctrl-C, and when either side fails stops the other and exits
//! non-zero naming the side that failed.
//!
//! While the engines run it shows their progress (simulated time, coupling steps per second,
//! time left, particles in the domain) from the `OUT/progress` file an engine writes
//! (`engine_kit::progress`): one line redrawn in place when stderr is a terminal, a
//! plain log line every `--log-progress-every` seconds otherwise (CI logs, files). At the end
//! it writes `OUT/run.json`: scene, simulated duration, wall time and exit status, and for a
//! finished run its key numbers (`summary`), which it also prints, and the figures it draws
//! into OUT (`figures`; tools/src/run_summary.rs).
//!
//! A dry scene (no `[fluid]`) gets the DEM engine alone: no fluid process, no shared memory
//! (docs/DEM.md, "A dry run"); `run.json` says `"fluid": "none"`.
//!
//! A fresh run takes an empty output folder only; `--force` empties an earlier run's first
//! (tools/src/run_folder.rs). `--resume` continues a run in its folder, to a later end time
//! too (engine-kit/src/checkpoint.rs).

use cfddem_scene::Scene;
use cfddem_tools::display::{format_duration, Display};
use cfddem_tools::interrupt;
use cfddem_tools::profile::Profile;
use cfddem_tools::run_summary;
use cfddem_tools::time_left::{Reading, TimeLeft};
use clap::Parser;
use coupling_protocol::pace::WaitMode;
use coupling_protocol::CouplingError;
use engine_kit::cli::EXIT_BAD_INPUT;
use engine_kit::progress::RunProgress;
use engine_kit::timing::{coupling_overhead_s, LoopTiming};
use std::collections::VecDeque;
use std::io::{BufRead, BufReader, IsTerminal};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Run one coupled case: a fluid engine and a DEM engine on the same scene, coupled through
/// iceoryx2 shared memory. A scene without [fluid] (a dry scene) runs the DEM engine alone.
///
/// Both engines get `--case CASE --run-id ID --out DIR` (and `--end-time S` with --duration,
/// `--resume FILE` with --resume); their logs are shown with a [fluid] / [dem] prefix. Exits 0 when both engines finish, 1
/// when either fails (naming which), 2 for bad input, 130 after Ctrl-C.
///
/// Environment: CFDDEM_WAIT=block makes each engine sleep until woken whenever it waits for
/// the other; the default, paced, polls around the time the peer's message is expected, which
/// saves a wake-up per hand-off for some polling CPU time (docs/BENCHMARKS.md, "Waiting for the
/// peer"). RAYON_NUM_THREADS sets the DEM's force-pass threads.
///
/// This is the program behind `scripts/run-case`, which builds it first; its usage names the
/// script, the command users type.
#[derive(Parser, Debug)]
#[command(version, about, long_about, bin_name = "scripts/run-case")]
struct Args {
    /// Scene file (TOML), e.g. cases/validation/settling-particles.toml.
    case: PathBuf,
    /// Fluid engine command (program and arguments). Default: this build's fluid-solver. A
    /// scene without [fluid] (a dry scene) starts no fluid engine and refuses this option.
    #[arg(long, value_name = "CMD")]
    fluid: Option<String>,
    /// DEM engine command (program and arguments, split at whitespace). Default: this build's
    /// dem-solver. An MPI launcher runs the DEM on N ranks, e.g. "mpirun -np 2
    /// target/liggghts/release/liggghts-engine" (scripts/run-case --dem-ranks N builds that
    /// command; docs/SCALING.md); it runs in a process group of its own, so that a Ctrl-C
    /// reaches it once, through this runner.
    #[arg(long, value_name = "CMD")]
    dem: Option<String>,
    /// Output folder. Default: results/<run.name of the scene>. It must be empty (lock files
    /// aside), or missing; see --force.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Replace an earlier run's output folder: remove everything in it (files and folders, all
    /// of them, not only those a run writes) before the run starts. Only a folder a run wrote
    /// (it holds .runner.lock) is emptied; any other non-empty folder is refused.
    #[arg(long, conflicts_with = "resume")]
    force: bool,
    /// Simulated duration in seconds, overriding the scene's run.end_time_s.
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Run id (namespaces the shared memory): 1-40 characters from A-Z a-z 0-9 -. Default: a
    /// fresh unique id.
    #[arg(long, value_name = "ID", value_parser = run_id)]
    run_id: Option<String>,
    /// Record the exchange to DIR/exchange.rec even if the scene does not ask for it.
    #[arg(long)]
    record: bool,
    /// Seconds a surviving engine gets to notice its peer's failure and exit on its own before
    /// it is terminated.
    #[arg(long, value_name = "S", default_value_t = 10.0, value_parser = seconds)]
    grace: f64,
    /// When stderr is not a terminal: seconds between two progress log lines (0: none).
    #[arg(long, value_name = "S", default_value_t = 10.0, value_parser = seconds)]
    log_progress_every: f64,
    /// Continue the stopped or killed run whose output folder is DIR from the newest step for
    /// which both engines left a valid checkpoint (the scene's output.checkpoint_interval_s).
    /// Give the same CASE; --duration (or run.end_time_s) may differ: a later end extends a
    /// finished run, an end at or before the checkpoint is refused. The outputs are cut back to
    /// the checkpoint and continued; the exchange recording is not (it starts at step 0).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["record", "out"])]
    resume: Option<PathBuf>,
    /// Lay a speed-for-accuracy profile over the scene: `paper` (the study's own settings),
    /// `paper-parallel` (the same with both engines stepping at once), `fast` or `accurate`
    /// (cases/profiles/, docs/TRADEOFFS.md "Profiles"), or a profile file. The engines read
    /// the profiled scene, written to DIR/scene-profiled.toml; the default output folder
    /// becomes results/<run.name>-<profile>. --resume takes the same profile.
    #[arg(long, value_name = "NAME|FILE")]
    profile: Option<String>,
}

/// A span of seconds the runner waits: finite, from 0 to one day (it becomes a `Duration`).
fn seconds(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(s) if (0.0..=86_400.0).contains(&s) => Ok(s),
        _ => Err(format!("{text:?}: want seconds from 0 to 86400")),
    }
}

/// A run id the engines accept (coupling-protocol's rule), checked before anything starts.
fn run_id(text: &str) -> Result<String, String> {
    coupling_protocol::ports::run_config(text)
        .map(|_| text.to_owned())
        .map_err(|e| e.to_string())
}

fn main() -> ExitCode {
    let args = Args::parse();
    match run(&args) {
        Ok(code) => code,
        Err(message) => {
            eprintln!("run-case: error: {message}");
            ExitCode::from(2)
        }
    }
}

/// One engine process and what it printed last.
struct Engine {
    side: &'static str,
    program: String,
    child: Child,
    /// The engine leads a process group of its own (an MPI launcher and its ranks).
    own_group: bool,
    status: Option<ExitStatus>,
    last_lines: Arc<Mutex<Vec<String>>>,
    log_thread: Option<std::thread::JoinHandle<()>>,
}

impl Engine {
    fn start(
        side: &'static str,
        command: &[String],
        extra: &[String],
        env: &[(String, String)],
        display: &Arc<Display>,
    ) -> Result<Engine, String> {
        let own_group = is_mpi_launcher(&command[0]);
        let mut cmd = Command::new(&command[0]);
        cmd.args(&command[1..])
            .args(extra)
            .envs(env.iter().map(|(k, v)| (k, v)))
            .stdin(Stdio::null())
            .stderr(Stdio::piped());
        if own_group {
            // An MPI launcher ends its job in order on one SIGINT (SIGTERM to the ranks), but
            // exits at once on a second one, leaving its ranks behind: out of the terminal's
            // process group, a Ctrl-C reaches it once, forwarded by this runner
            // (docs/SCALING.md, "Stopping").
            std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        }
        let mut child = cmd
            .spawn()
            .map_err(|e| format!("cannot start the {side} engine '{}': {e}", command[0]))?;
        let last_lines = Arc::new(Mutex::new(Vec::new()));
        let stderr = child.stderr.take().expect("stderr is piped");
        let lines = last_lines.clone();
        let display = display.clone();
        let log_thread = std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                display.log(&format!("[{side}] {line}"));
                let mut kept = lines.lock().unwrap();
                kept.push(line);
                if kept.len() > 5 {
                    kept.remove(0);
                }
            }
        });
        Ok(Engine {
            side,
            program: command[0].clone(),
            child,
            own_group,
            status: None,
            last_lines,
            log_thread: Some(log_thread),
        })
    }

    fn poll(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            self.status = self.child.try_wait().ok().flatten();
        }
        self.status
    }

    fn signal(&self, signal: libc::c_int) {
        if self.status.is_none() {
            let pid = self.child.id() as libc::pid_t;
            // SIGKILL goes to the whole group of an engine that leads one (an MPI launcher's
            // ranks with it); any other signal to the engine itself, which forwards it.
            let target = if self.own_group && signal == libc::SIGKILL {
                -pid
            } else {
                pid
            };
            // SAFETY: kill(2) on our own child's pid, or on the process group it leads.
            unsafe { libc::kill(target, signal) };
        }
    }

    /// Waits up to `limit` for the engine to exit.
    fn wait_up_to(&mut self, limit: Duration) -> Option<ExitStatus> {
        let start = Instant::now();
        while start.elapsed() < limit {
            if let Some(s) = self.poll() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.poll()
    }

    /// Stops the engine: SIGTERM, then SIGKILL if it does not go within 3 s.
    fn stop(&mut self) {
        if self.poll().is_some() {
            return;
        }
        self.signal(libc::SIGTERM);
        if self.wait_up_to(Duration::from_secs(3)).is_none() {
            self.signal(libc::SIGKILL);
            self.status = self.child.wait().ok();
        }
    }

    fn finish_logs(&mut self) {
        if let Some(t) = self.log_thread.take() {
            let _ = t.join();
        }
    }

    /// The engine exited refusing its input (a scene it cannot run).
    fn refused_input(&self) -> bool {
        self.status
            .is_some_and(|s| s.code() == Some(i32::from(EXIT_BAD_INPUT)))
    }

    fn failure(&self) -> Option<String> {
        let status = self.status?;
        if status.success() {
            return None;
        }
        let how = match status.code() {
            Some(code) => format!("exit code {code}"),
            None => "a signal".to_owned(),
        };
        let last = self
            .last_lines
            .lock()
            .unwrap()
            .iter()
            .rev()
            .find(|l| l.contains("error"))
            // An engine's error may carry a peer's or a recording's text: shown cut, one line.
            .map(|l| coupling_protocol::shown_reason(l))
            .unwrap_or_default();
        Some(format!(
            "the {} side ({}) failed with {how}{}{last}",
            self.side,
            self.program,
            if last.is_empty() { "" } else { ": " }
        ))
    }
}

fn run(args: &Args) -> Result<ExitCode, String> {
    // The engines read it too; refused here, before anything starts.
    let wait = WaitMode::from_env().map_err(|v| CouplingError::BadWaitMode(v).to_string())?;
    let profile = match &args.profile {
        Some(name) => {
            let profile = Profile::find(name, &args.case).map_err(|e| e.to_string())?;
            let (text, skipped) = profile.apply(&args.case).map_err(|e| e.to_string())?;
            for key in skipped {
                eprintln!("run-case: profile {}: {key} left out", profile.name);
            }
            Some((profile, text))
        }
        None => None,
    };
    let mut scene = match &profile {
        Some((_, text)) => Scene::parse(text, &args.case),
        None => Scene::load(&args.case),
    }
    .map_err(|e| e.to_string())?;
    if let Some(d) = args.duration {
        scene = scene
            .with_end_time(d, &args.case)
            .map_err(|e| e.to_string())?;
    }
    // A dry scene: the DEM alone, no fluid engine and no exchange.
    let dry = scene.is_dry();
    if dry {
        let refused = [
            (args.fluid.is_some(), "--fluid", "starts no fluid engine"),
            (args.record, "--record", "has no exchange to record"),
        ];
        if let Some((_, flag, what)) = refused.iter().find(|r| r.0) {
            return Err(format!(
                "{flag}: {} has no [fluid] section: a dry scene runs the DEM engine alone and {what}; leave {flag} out",
                args.case.display()
            ));
        }
    }
    let out = args
        .resume
        .clone()
        .or_else(|| args.out.clone())
        .unwrap_or_else(|| {
            Path::new("results").join(match &profile {
                Some((p, _)) => format!("{}-{}", scene.run.name, p.name),
                None => scene.run.name.clone(),
            })
        });
    let resume = match &args.resume {
        Some(dir) => {
            let checkpoints = dir.join(engine_kit::checkpoint::CHECKPOINT_DIR);
            let search = engine_kit::checkpoint::find_pair(
                &checkpoints,
                Some(engine_kit::checkpoint::resume_hash(&scene)),
                dry,
            )
            .map_err(|e| e.to_string())?;
            match search.pair {
                Some(pair) => {
                    for reason in &search.skipped {
                        eprintln!("run-case: warning: {reason}; resuming from an older step");
                    }
                    engine_kit::checkpoint::check_end_time(&pair.dem, pair.step, &scene)
                        .map_err(|e| e.to_string())?;
                    Some(pair)
                }
                None if search.skipped.is_empty() => {
                    return Err(format!(
                        "{}: no checkpoint to resume from (does the scene set output.checkpoint_interval_s?)",
                        checkpoints.display()
                    ))
                }
                None => {
                    return Err(format!(
                        "{}: no step with a valid checkpoint of {} to resume from:\n  {}",
                        checkpoints.display(),
                        if dry { "the DEM engine" } else { "both engines" },
                        search.skipped.join("\n  ")
                    ))
                }
            }
        }
        None => None,
    };
    // A resumed run's wall time adds to what the earlier segments spent (their run.json), the
    // work redone since the checkpoint included: what the case cost on this machine.
    let earlier_record = match &resume {
        Some(_) => std::fs::read_to_string(out.join("run.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok()),
        None => None,
    };
    let earlier = |key: &str| {
        earlier_record
            .as_ref()
            .and_then(|v| v[key].as_f64())
            .unwrap_or(0.0)
    };
    let (earlier_wall_s, earlier_cpu_s) = (earlier("wall_time_s"), earlier("engine_cpu_s"));
    let fluid = match dry {
        true => None,
        false => Some(engine_command(
            "fluid",
            args.fluid.as_deref(),
            "fluid-solver",
        )?),
    };
    let dem = engine_command("dem", args.dem.as_deref(), "dem-solver")?;
    // Held to the end of the run: a second runner on this folder is refused before it starts
    // anything (the engines lock it too, against a stray engine). A fresh run takes an empty
    // folder only, or empties it with --force (tools/src/run_folder.rs).
    let _lock = if resume.is_some() {
        engine_kit::output::lock_folder(&out, "runner").map_err(|e| e.to_string())?
    } else {
        let claimed =
            cfddem_tools::run_folder::claim(&out, args.force).map_err(|e| e.to_string())?;
        if !claimed.removed.is_empty() {
            eprintln!(
                "run-case: --force: removed the {} entries an earlier run left in {}",
                claimed.removed.len(),
                out.display()
            );
        }
        claimed.lock
    };
    // What an earlier segment left must not pass for this one's (an engine that writes none).
    for role in [coupling_protocol::Role::Fluid, coupling_protocol::Role::Dem] {
        let _ = std::fs::remove_file(engine_kit::timing::timing_file(&out, role));
        let _ = std::fs::remove_file(engine_kit::timing::steps_file(&out, role));
    }
    // The engines read the profiled scene from the run folder (the same text on --resume, so
    // the case hash matches the checkpoints).
    let case = match &profile {
        Some((_, text)) => {
            let path = out.join(cfddem_tools::profile::PROFILED_SCENE);
            std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?;
            path
        }
        None => args.case.clone(),
    };
    let run_id = args
        .run_id
        .clone()
        .unwrap_or_else(|| fresh_run_id(&scene.run.name));
    refuse_live_run_id(&run_id)?;
    remove_dead_runs();

    let mut common = vec![
        "--case".to_owned(),
        case.display().to_string(),
        "--run-id".to_owned(),
        run_id.clone(),
    ];
    common.extend(["--out".to_owned(), out.display().to_string()]);
    if let Some(d) = args.duration {
        common.extend(["--end-time".to_owned(), d.to_string()]);
    }
    let mut fluid_extra = common.clone();
    let mut dem_extra = common.clone();
    if let Some(pair) = &resume {
        if let Some(f) = &pair.fluid {
            fluid_extra.extend(["--resume".to_owned(), f.display().to_string()]);
        }
        dem_extra.extend(["--resume".to_owned(), pair.dem.display().to_string()]);
        if scene.output.record_exchange {
            eprintln!("run-case: the exchange recording is not continued on --resume (a recording starts at step 0)");
        }
    } else if args.record || scene.output.record_exchange {
        fluid_extra.extend([
            "--record".to_owned(),
            out.join("exchange.rec").display().to_string(),
        ]);
    }

    interrupt::install();
    eprintln!(
        "run-case: {} ({}{}), run id {run_id}, output {}{}{}",
        scene.run.name,
        args.case.display(),
        profile.as_ref().map_or(String::new(), |(p, _)| format!(
            ", profile {} from {}",
            p.name,
            p.path.display()
        )),
        out.display(),
        if dry {
            ", fluid: none (the scene has no [fluid]: the DEM engine runs alone)"
        } else {
            ""
        },
        resume.as_ref().map_or(String::new(), |p| format!(
            ", resumed from coupling step {} (t = {:e} s)",
            p.step,
            p.step as f64 * scene.coupling.dt_fluid_s
        ))
    );
    let display = Arc::new(Display::new(std::io::stderr().is_terminal()));
    // A progress file left by an earlier run in the same folder is not this run's.
    let _ = std::fs::remove_file(out.join(engine_kit::progress::PROGRESS_FILE));
    let mut progress = ProgressMonitor::new(
        &scene.run.name,
        &out,
        args.log_progress_every,
        scene.particles.capacity,
    );
    let started = Instant::now();
    let mut engines = Vec::new();
    if let Some(fluid) = &fluid {
        engines.push(Engine::start("fluid", fluid, &fluid_extra, &[], &display)?);
    }
    // Otherwise the DEM takes every core while the fluid waits, as dem-solver does by default.
    let parallel = scene.coupling.scheme == cfddem_scene::CouplingScheme::Parallel;
    let dem_env = match !dry && parallel {
        true => cfddem_tools::schedule::parallel_scheme_thread_env(),
        false => Vec::new(),
    };
    if let Some((_, threads)) = dem_env.first() {
        eprintln!(
            "run-case: the parallel scheme keeps the fluid engine on a core of its own: the DEM gets {threads} force-pass thread(s) (set RAYON_NUM_THREADS to choose)"
        );
    }
    match Engine::start("dem", &dem, &dem_extra, &dem_env, &display) {
        Ok(e) => engines.push(e),
        Err(e) => {
            engines.iter_mut().for_each(Engine::stop);
            return Err(e);
        }
    }
    let count = engines.len();

    let grace = Duration::from_secs_f64(args.grace);
    let mut first_failure: Option<String> = None;
    let mut bad_input = false;
    let mut forwarded = false;
    loop {
        if interrupt::requested() && !forwarded {
            forwarded = true;
            display.log(match count {
                1 => "run-case: interrupted, stopping the engine",
                _ => "run-case: interrupted, stopping both engines",
            });
            engines.iter().for_each(|e| e.signal(libc::SIGINT));
        }
        let exited: Vec<usize> = (0..count)
            .filter(|&i| engines[i].poll().is_some())
            .collect();
        if exited.len() == count {
            // Alone, the engine's own refusal of its input is the run's.
            bad_input |= count == 1 && engines[0].refused_input();
            break;
        }
        if let Some(&i) = exited.first() {
            let other = 1 - i;
            if let Some(f) = engines[i].failure() {
                first_failure.get_or_insert(f);
                if engines[i].refused_input() {
                    // A scene the engine cannot run: there is nothing for its peer to report.
                    bad_input = true;
                    engines[other].stop();
                    break;
                }
                // The survivor notices the abort or the dead peer by itself; give it the
                // grace period to report, then stop it.
                if engines[other].wait_up_to(grace).is_none() {
                    display.log(&format!("run-case: the {} side did not exit within {:.0} s of its peer's failure; stopping it", engines[other].side, grace.as_secs_f64()));
                    engines[other].stop();
                }
                break;
            }
        }
        progress.poll(&display);
        std::thread::sleep(Duration::from_millis(20));
    }
    for e in engines.iter_mut() {
        e.finish_logs();
    }
    progress.finish(&display);
    display.clear();
    remove_leftovers(&run_id);
    let wall = started.elapsed().as_secs_f64();
    let failure = first_failure.or_else(|| engines.iter().find_map(Engine::failure));
    let (status, code): (&str, u8) = match (&failure, forwarded) {
        (_, true) => ("interrupted", 130),
        (Some(_), false) if bad_input => ("refused", EXIT_BAD_INPUT),
        (Some(_), false) => ("failed", 1),
        (None, false) => ("finished", 0),
    };
    let timing = match code {
        0 => loop_timing(&scene, &out, &display),
        _ => serde_json::Value::Null,
    };
    let summary = match code {
        0 => run_summary::summarize(&scene, &out, earlier_wall_s + wall)
            .map_err(|e| eprintln!("run-case: warning: no summary of the run: {e}"))
            .ok(),
        _ => None,
    };
    let figures = match summary {
        Some(_) => run_summary::figure_names(&scene),
        None => Vec::new(),
    };
    let record = serde_json::json!({
        "scene": std::fs::canonicalize(&args.case).unwrap_or_else(|_| args.case.clone()),
        "profile": profile.as_ref().map(|(p, _)| p.path.display().to_string()),
        "name": scene.run.name,
        "run_id": run_id,
        "duration_s": scene.run.end_time_s,
        "wall_time_s": earlier_wall_s + wall,
        "segment_wall_time_s": wall,
        "engine_cpu_s": earlier_cpu_s + children_cpu_s(),
        "exit_status": status,
        "exit_code": code,
        "failure": if forwarded { None } else { failure.clone() },
        "fluid": fluid.as_ref().map_or("none".to_owned(), |f| f.join(" ")),
        "dem": dem.join(" "),
        "progress": RunProgress::read(&out),
        "resumed_from_step": resume.as_ref().map(|p| p.step),
        "timing": timing,
        "wait": match wait {
            WaitMode::Paced => "paced",
            WaitMode::Block => "block",
        },
        "summary": summary,
        "figures": figures,
    });
    if let Err(e) = std::fs::write(
        out.join("run.json"),
        serde_json::to_string_pretty(&record).expect("plain JSON") + "\n",
    ) {
        eprintln!("run-case: {}: cannot write run.json: {e}", out.display());
    }
    if forwarded {
        eprintln!(
            "run-case: interrupted after {wall:.1} s; partial output in {}",
            out.display()
        );
        return Ok(ExitCode::from(130));
    }
    match failure {
        Some(f) => {
            eprintln!("run-case: {f}");
            Ok(ExitCode::from(code))
        }
        None => {
            if scene.output.settling_figure {
                cfddem_tools::figures::write_settling_figure_of_run(&scene, &out)
                    .map_err(|e| e.to_string())?;
            }
            if let Some(summary) = &summary {
                let written =
                    run_summary::write_figures(&scene, &out).map_err(|e| e.to_string())?;
                let mut lines = summary.lines(&scene.run.name);
                if !written.is_empty() {
                    let shown: Vec<String> =
                        written.iter().map(|p| p.display().to_string()).collect();
                    lines.push(format!("  {:<27} {}", "figures", shown.join(", ")));
                }
                for line in lines {
                    eprintln!("run-case: {line}");
                }
            }
            eprintln!(
                "run-case: finished in {wall:.2} s; output in {}",
                out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Polls `OUT/progress` and turns it into the status line or a log line.
struct ProgressMonitor {
    name: String,
    dir: PathBuf,
    log_every: Option<Duration>,
    last_poll: Instant,
    last_log: Instant,
    /// (wall s, step) of recent readings, for a rate over the last `RATE_WINDOW_S`.
    samples: VecDeque<(f64, u64)>,
    /// The time left, fitted over the whole run (the cost per step grows with the particles).
    time_left: TimeLeft,
}

/// The steps/s shown are measured over this much recent wall time (the time left comes from
/// [`TimeLeft`], fitted over the whole run).
const RATE_WINDOW_S: f64 = 30.0;

impl ProgressMonitor {
    fn new(name: &str, dir: &Path, log_every_s: f64, capacity: u64) -> Self {
        let now = Instant::now();
        Self {
            name: name.to_owned(),
            dir: dir.to_owned(),
            log_every: (log_every_s > 0.0).then(|| Duration::from_secs_f64(log_every_s)),
            last_poll: now,
            last_log: now,
            samples: VecDeque::new(),
            time_left: TimeLeft::new(capacity),
        }
    }

    /// Off a terminal, the last reading as a log line once the engines are done, so that
    /// every log ends with how far the run got.
    fn finish(&mut self, display: &Display) {
        if !display.is_terminal() && self.log_every.is_some() {
            self.read(display, true);
        }
    }

    fn poll(&mut self, display: &Display) {
        if self.last_poll.elapsed() >= Duration::from_millis(500) {
            self.read(display, false);
        }
    }

    /// Reads the progress file and shows it; `log_now` logs it off a terminal whatever the
    /// time since the last log line.
    fn read(&mut self, display: &Display, log_now: bool) {
        self.last_poll = Instant::now();
        let Some(p) = RunProgress::read(&self.dir) else {
            return;
        };
        if self.samples.back().is_none_or(|s| s.1 != p.step) {
            self.samples.push_back((p.wall_s, p.step));
        }
        while self.samples.len() > 2 && p.wall_s - self.samples[1].0 > RATE_WINDOW_S {
            self.samples.pop_front();
        }
        let rate = match (self.samples.front(), self.samples.back()) {
            (Some(a), Some(b)) if b.0 > a.0 => (b.1 - a.1) as f64 / (b.0 - a.0),
            _ if p.wall_s > 0.0 => p.step as f64 / p.wall_s,
            _ => 0.0,
        };
        self.time_left.add(Reading {
            wall_s: p.wall_s,
            step: p.step,
            particles: p.particles,
        });
        let left = self
            .time_left
            .estimate(p.steps)
            .map_or_else(|| "?".to_owned(), format_duration);
        let text = format!(
            "{}: t = {:.4} of {} s ({:.1} %), {rate:.0} coupling steps/s, {left} left, {} particles in domain",
            self.name,
            p.time_s,
            p.end_time_s,
            100.0 * p.fraction(),
            p.particles
        );
        if display.is_terminal() {
            display.set_status(text);
        } else if log_now
            || self
                .log_every
                .is_some_and(|every| self.last_log.elapsed() >= every)
        {
            self.last_log = Instant::now();
            display.log(&format!("run-case: {text}"));
        }
    }
}

/// Splits an engine command and checks that its program exists before anything starts.
fn engine_command(side: &str, given: Option<&str>, default: &str) -> Result<Vec<String>, String> {
    let words: Vec<String> = match given {
        Some(cmd) => cmd.split_whitespace().map(str::to_owned).collect(),
        None => {
            let dir = std::env::current_exe()
                .ok()
                .and_then(|p| p.parent().map(Path::to_path_buf));
            vec![dir
                .map_or(PathBuf::from(default), |d| d.join(default))
                .display()
                .to_string()]
        }
    };
    let program = words.first().ok_or_else(|| format!("--{side} is empty"))?;
    if find_program(program).is_none() {
        return Err(format!("the {side} engine binary '{program}' was not found (give a path, or a program on PATH, with --{side})"));
    }
    Ok(words)
}

/// Whether an engine command starts with an MPI launcher (`mpirun -np 2 liggghts-engine`).
fn is_mpi_launcher(program: &str) -> bool {
    let name = Path::new(program)
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or(program);
    matches!(name, "mpirun" | "mpiexec" | "orterun")
}

fn find_program(program: &str) -> Option<PathBuf> {
    let is_exe = |p: &Path| {
        p.is_file()
            && std::fs::metadata(p).is_ok_and(|m| {
                std::os::unix::fs::PermissionsExt::mode(&m.permissions()) & 0o111 != 0
            })
    };
    if program.contains('/') {
        let p = PathBuf::from(program);
        return is_exe(&p).then_some(p);
    }
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(program))
            .find(|p| is_exe(p))
    })
}

/// A run id no one can guess ahead of the run (so no other user can prepare its files): the
/// scene's name, the runner's pid and 32 random bits.
fn fresh_run_id(name: &str) -> String {
    use std::hash::BuildHasher;
    let stem: String = name
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '-')
        .take(20)
        .collect();
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    // RandomState is seeded from the operating system's random source.
    let random = std::collections::hash_map::RandomState::new().hash_one(nanos) as u32;
    format!("{stem}-{}-{random:08x}", std::process::id())
}

/// Both engines have exited: whatever still carries the run's prefix is stale (an engine was
/// killed before it could clean up). Remove it so a run never leaves shared memory behind, unless
/// a process of the run id is still alive (then the files are not this run's to remove).
fn remove_leftovers(run_id: &str) {
    match coupling_protocol::ports::remove_dead_run(run_id, Duration::ZERO) {
        Ok(0) => {}
        Ok(removed) => {
            eprintln!("run-case: removed {removed} stale shared-memory files of run {run_id}")
        }
        Err(nodes) => eprintln!(
            "run-case: left the shared-memory files of run {run_id}: a process of it may still be alive ({nodes:?})"
        ),
    }
}

/// A run id that a live run holds is refused before anything starts: the second run's engines
/// would be refused anyway, and nothing of the live run may be touched.
fn refuse_live_run_id(run_id: &str) -> Result<(), String> {
    coupling_protocol::ports::refuse_foreign_files(run_id).map_err(|e| e.to_string())?;
    match coupling_protocol::ports::run_nodes(run_id) {
        Ok(nodes) if nodes.maybe_alive() => {
            let who = if nodes.alive.is_empty() {
                "a process this user cannot inspect".to_owned()
            } else {
                let pids: Vec<String> = nodes.alive.iter().map(|p| p.to_string()).collect();
                format!("process {}", pids.join(", "))
            };
            Err(format!(
                "run id {run_id} belongs to a run that is still alive ({who}); give another --run-id, or leave it out for a fresh one"
            ))
        }
        _ => Ok(()),
    }
}

/// Removes the files of runs whose processes are all dead (killed together with their runner,
/// say), and only those: a run with a live process, or one that may be starting, keeps its files.
fn remove_dead_runs() {
    for id in coupling_protocol::ports::runs_with_files() {
        if let Ok(removed @ 1..) =
            coupling_protocol::ports::remove_dead_run(&id, coupling_protocol::ports::NODELESS_GRACE)
        {
            eprintln!("run-case: removed {removed} shared-memory files left by dead run {id}");
        }
    }
}

/// Both engines' step-loop timing of this segment (`OUT/timing-*.json`), the coupling
/// overhead and each engine's cost breakdown (`phases`, `counters`), for `run.json`; the loop
/// split printed as one line and the breakdown as one table. An engine that wrote no timing
/// (the Python engine) is `null`, with no overhead; one that reports no phases has `null`
/// phases, and the table says so. A dry run's is the DEM's alone, with no
/// coupling overhead. Null when neither engine wrote any.
fn loop_timing(scene: &Scene, out: &Path, display: &Display) -> serde_json::Value {
    let dem = LoopTiming::read(out, coupling_protocol::Role::Dem);
    let fluid = match scene.is_dry() {
        true => None,
        false => LoopTiming::read(out, coupling_protocol::Role::Fluid),
    };
    if dem.is_none() && fluid.is_none() {
        return serde_json::Value::Null;
    }
    let mut record = serde_json::json!({});
    match (&fluid, &dem) {
        (_, Some(dem)) if scene.is_dry() => display.log(&format!(
            "run-case: step loop {:.1} s: the DEM alone (no fluid)",
            dem.loop_s
        )),
        (Some(fluid), Some(dem)) => {
            let parallel = scene.coupling.scheme == cfddem_scene::CouplingScheme::Parallel;
            let overhead_s = coupling_overhead_s(fluid, dem, parallel);
            let loop_s = 0.5 * (fluid.loop_s + dem.loop_s);
            let percent = |s: f64| 100.0 * s / loop_s.max(f64::MIN_POSITIVE);
            display.log(&format!(
                "run-case: step loop {loop_s:.1} s: fluid busy {:.0} %, DEM busy {:.0} %, coupling overhead {:.1} % ({} scheme)",
                percent(fluid.busy_s),
                percent(dem.busy_s),
                percent(overhead_s),
                if parallel { "parallel" } else { "sequential" },
            ));
            record["coupling_overhead_s"] = overhead_s.into();
            record["coupling_overhead_fraction"] =
                (overhead_s / loop_s.max(f64::MIN_POSITIVE)).into();
        }
        (fluid, _) => display.log(&format!(
            "run-case: step loop: the {} engine wrote no timing, so there is no coupling overhead",
            if fluid.is_none() { "fluid" } else { "DEM" }
        )),
    }
    let sides = [("fluid", fluid), ("dem", dem)];
    let mut table = Vec::new();
    for (name, timing) in sides {
        let Some(t) = timing else {
            record[name] = serde_json::Value::Null;
            record["phases"][name] = serde_json::Value::Null;
            record["counters"][name] = serde_json::Value::Null;
            if !(scene.is_dry() && name == "fluid") {
                table.push(format!(
                    "  {name:<6} no phases: the engine writes no timing"
                ));
            }
            continue;
        };
        let loop_s = t.loop_s.max(f64::MIN_POSITIVE);
        match &t.phases {
            Some(phases) => {
                let listed: Vec<serde_json::Value> = phases
                    .iter()
                    .map(|p| {
                        let mut v = serde_json::to_value(p).expect("plain JSON");
                        v["fraction"] = (p.seconds / loop_s).into();
                        v
                    })
                    .collect();
                record["phases"][name] = listed.into();
                for p in phases {
                    let count = match (p.count, &p.counts) {
                        (Some(n), Some(what)) => format!("  {n} {what}"),
                        _ => String::new(),
                    };
                    table.push(format!(
                        "  {name:<6} {:<22} {:>5.1} % {:>9.3} s{count}",
                        p.name,
                        100.0 * p.seconds / loop_s,
                        p.seconds
                    ));
                }
            }
            None => {
                record["phases"][name] = serde_json::Value::Null;
                table.push(format!(
                    "  {name:<6} no phases: the engine reports none ({:.1} s of loop, {:.0} % waiting)",
                    t.loop_s,
                    100.0 * t.waiting_s / loop_s
                ));
            }
        }
        record["counters"][name] = serde_json::to_value(&t.counters).expect("plain JSON");
        let plain = LoopTiming {
            phases: None,
            counters: None,
            ..t
        };
        record[name] = serde_json::to_value(plain).expect("plain JSON");
    }
    display.log("run-case: cost breakdown (share of each engine's step loop, wall time):");
    for line in table {
        display.log(&format!("run-case: {line}"));
    }
    record
}

/// CPU time, user and system, of the engines this runner started and has waited for (every
/// child process it reaped, and theirs), s: what a run costs in core-seconds, beside its wall
/// time (`run.json`'s `engine_cpu_s`, summed over the segments of a resumed run).
fn children_cpu_s() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) } != 0 {
        return 0.0;
    }
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}
