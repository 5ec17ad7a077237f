//! `cfddem-run` (called by `scripts/run-case`): starts a fluid and a DEM engine on one scene
//! with a fresh run id, forwards Ctrl-C, and when either side fails stops the other and exits
//! non-zero naming the side that failed.

use clap::Parser;
use coupling_protocol::endpoint::resource_prefix;
use coupling_protocol::Scene;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Run one coupled case: a fluid engine and a DEM engine on the same scene, coupled through
/// iceoryx2 shared memory.
///
/// Both engines get `--case CASE --run-id ID --out DIR` (and `--end-time S` with --duration);
/// their logs are shown with a [fluid] / [dem] prefix. Exits 0 when both engines finish, 1
/// when either fails (naming which), 2 for bad input, 130 after Ctrl-C.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// Scene file (TOML), e.g. cases/validation/settling-particles.toml.
    case: PathBuf,
    /// Fluid engine command (program and arguments). Default: this build's fluid-solver.
    #[arg(long, value_name = "CMD")]
    fluid: Option<String>,
    /// DEM engine command (program and arguments). Default: this build's dem-solver.
    #[arg(long, value_name = "CMD")]
    dem: Option<String>,
    /// Output folder. Default: results/<run.name of the scene>.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Simulated duration in seconds, overriding the scene's run.end_time_s.
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Run id (namespaces the shared memory). Default: a fresh unique id.
    #[arg(long, value_name = "ID")]
    run_id: Option<String>,
    /// Record the exchange to DIR/exchange.rec even if the scene does not ask for it.
    #[arg(long)]
    record: bool,
    /// Seconds a surviving engine gets to notice its peer's failure and exit on its own before
    /// it is terminated.
    #[arg(long, value_name = "S", default_value_t = 10.0)]
    grace: f64,
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    INTERRUPTED.store(true, Ordering::SeqCst);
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
    status: Option<ExitStatus>,
    last_lines: Arc<Mutex<Vec<String>>>,
    log_thread: Option<std::thread::JoinHandle<()>>,
}

impl Engine {
    fn start(side: &'static str, command: &[String], extra: &[String]) -> Result<Engine, String> {
        let mut child = Command::new(&command[0])
            .args(&command[1..])
            .args(extra)
            .stdin(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start the {side} engine '{}': {e}", command[0]))?;
        let last_lines = Arc::new(Mutex::new(Vec::new()));
        let stderr = child.stderr.take().expect("stderr is piped");
        let lines = last_lines.clone();
        let log_thread = std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let _ = writeln!(std::io::stderr(), "[{side}] {line}");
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
            // SAFETY: kill(2) on our own child's pid.
            unsafe { libc::kill(self.child.id() as libc::pid_t, signal) };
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
            .cloned()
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
    let mut scene = Scene::load(&args.case).map_err(|e| e.to_string())?;
    if let Some(d) = args.duration {
        scene = scene
            .with_end_time(d, &args.case)
            .map_err(|e| e.to_string())?;
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("results").join(&scene.run.name));
    std::fs::create_dir_all(&out)
        .map_err(|e| format!("{}: cannot create the output folder: {e}", out.display()))?;
    let run_id = args
        .run_id
        .clone()
        .unwrap_or_else(|| fresh_run_id(&scene.run.name));
    let fluid = engine_command("fluid", args.fluid.as_deref(), "fluid-solver")?;
    let dem = engine_command("dem", args.dem.as_deref(), "dem-solver")?;

    let mut common = vec![
        "--case".to_owned(),
        args.case.display().to_string(),
        "--run-id".to_owned(),
        run_id.clone(),
    ];
    common.extend(["--out".to_owned(), out.display().to_string()]);
    if let Some(d) = args.duration {
        common.extend(["--end-time".to_owned(), d.to_string()]);
    }
    let mut fluid_extra = common.clone();
    if args.record || scene.output.record_exchange {
        fluid_extra.extend([
            "--record".to_owned(),
            out.join("exchange.rec").display().to_string(),
        ]);
    }

    // SAFETY: installs a handler that only stores to an atomic.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
    eprintln!(
        "run-case: {} ({}), run id {run_id}, output {}",
        scene.run.name,
        args.case.display(),
        out.display()
    );
    let started = Instant::now();
    let mut engines = vec![Engine::start("fluid", &fluid, &fluid_extra)?];
    match Engine::start("dem", &dem, &common) {
        Ok(e) => engines.push(e),
        Err(e) => {
            engines[0].stop();
            return Err(e);
        }
    }

    let grace = Duration::from_secs_f64(args.grace);
    let mut first_failure: Option<String> = None;
    let mut forwarded = false;
    loop {
        if INTERRUPTED.load(Ordering::SeqCst) && !forwarded {
            forwarded = true;
            eprintln!("run-case: interrupted, stopping both engines");
            engines.iter().for_each(|e| e.signal(libc::SIGINT));
        }
        let exited: Vec<usize> = (0..2).filter(|&i| engines[i].poll().is_some()).collect();
        if exited.len() == 2 {
            break;
        }
        if let Some(&i) = exited.first() {
            let other = 1 - i;
            if let Some(f) = engines[i].failure() {
                first_failure.get_or_insert(f);
                // The survivor notices the abort or the dead peer by itself; give it the
                // grace period to report, then stop it.
                if engines[other].wait_up_to(grace).is_none() {
                    eprintln!("run-case: the {} side did not exit within {:.0} s of its peer's failure; stopping it", engines[other].side, grace.as_secs_f64());
                    engines[other].stop();
                }
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    for e in engines.iter_mut() {
        e.finish_logs();
    }
    remove_leftovers(&run_id);
    let wall = started.elapsed().as_secs_f64();
    if forwarded {
        eprintln!(
            "run-case: interrupted after {wall:.1} s; partial output in {}",
            out.display()
        );
        return Ok(ExitCode::from(130));
    }
    let failure = first_failure.or_else(|| engines.iter().find_map(Engine::failure));
    match failure {
        Some(f) => {
            eprintln!("run-case: {f}");
            Ok(ExitCode::FAILURE)
        }
        None => {
            eprintln!(
                "run-case: finished in {wall:.2} s; output in {}",
                out.display()
            );
            Ok(ExitCode::SUCCESS)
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

fn fresh_run_id(name: &str) -> String {
    let stem: String = name
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '-')
        .take(20)
        .collect();
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    format!("{stem}-{}-{nanos:08x}", std::process::id())
}

/// Both engines have exited: whatever still carries the run's prefix is stale (an engine was
/// killed before it could clean up). Remove it so a run never leaves shared memory behind.
fn remove_leftovers(run_id: &str) {
    let prefix = resource_prefix(run_id);
    let mut removed = 0;
    for dir in [PathBuf::from("/dev/shm"), PathBuf::from("/tmp/iceoryx2")] {
        removed += remove_with_prefix(&dir, &prefix);
    }
    if removed > 0 {
        eprintln!("run-case: removed {removed} stale shared-memory files of run {run_id}");
    }
}

fn remove_with_prefix(dir: &Path, prefix: &str) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        if name.to_string_lossy().starts_with(prefix) {
            let ok = if path.is_dir() {
                std::fs::remove_dir_all(&path)
            } else {
                std::fs::remove_file(&path)
            };
            removed += ok.is_ok() as usize;
        } else if path.is_dir() {
            removed += remove_with_prefix(&path, prefix);
        }
    }
    removed
}
