//! Command-line arguments and logging shared by every engine binary, so that all engines take
//! the same flags (the runner relies on it).

use cfddem_scene::{Scene, SceneError};
use coupling_protocol::EndpointConfig;
use coupling_protocol::Handshake;
use coupling_protocol::Tolerance;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Flags every engine accepts.
#[derive(clap::Args, Debug, Clone)]
pub struct EngineArgs {
    /// Scene file (TOML). Both engines of a run must read the same scene.
    #[arg(long, value_name = "CASE.toml")]
    pub case: PathBuf,

    /// Run id shared with the peer engine. Namespaces every shared-memory resource, so runs
    /// with different ids never see each other. 1-40 characters of A-Z a-z 0-9 _ -.
    #[arg(long, value_name = "ID", required_unless_present = "replay")]
    pub run_id: Option<String>,

    /// Output folder for time series and snapshots (created if missing).
    #[arg(long, value_name = "DIR", default_value = "out")]
    pub out: PathBuf,

    /// Record every exchanged message (both directions, framed and checksummed) to FILE.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,

    /// Run against the peer recorded in FILE instead of a live peer, and compare every message
    /// this engine sends with the recorded one. Exits non-zero at the first divergence.
    #[arg(long, value_name = "FILE")]
    pub replay: Option<PathBuf>,

    /// Relative tolerance for --replay comparisons. Default: bitwise equality.
    #[arg(long, value_name = "REL", requires = "replay")]
    pub replay_tolerance: Option<f64>,

    /// Override the scene's run.end_time_s, seconds (the runner's --duration).
    #[arg(long, value_name = "S")]
    pub end_time: Option<f64>,

    /// Continue a stopped run from a checkpoint: this engine's checkpoint file, or an output
    /// folder (the newest step for which both engines' checkpoints are valid, see
    /// `engine_kit::checkpoint`). The peer must resume from the same step. A recording
    /// starts at step 0, so neither --record nor --replay goes with it.
    #[arg(long, value_name = "DIR-or-FILE", conflicts_with_all = ["record", "replay"])]
    pub resume: Option<PathBuf>,
}

impl EngineArgs {
    /// Loads the scene with the command-line overrides applied.
    pub fn load_scene(&self) -> Result<Scene, SceneError> {
        let scene = Scene::load(&self.case)?;
        match self.end_time {
            Some(t) => scene.with_end_time(t, &self.case),
            None => Ok(scene),
        }
    }

    pub fn endpoint_config(&self, scene: &Scene, handshake: Handshake) -> EndpointConfig {
        let tolerance = self
            .replay_tolerance
            .map_or(Tolerance::Bitwise, Tolerance::Relative);
        EndpointConfig {
            run_id: self.run_id.clone().unwrap_or_else(|| "replay".to_owned()),
            handshake,
            timeout: Duration::from_secs_f64(scene.coupling.timeout_s),
            connect_timeout: Duration::from_secs_f64(scene.coupling.connect_timeout_s),
            slow_setup_advice: scene.slow_setup_advice(),
            record: self.record.clone(),
            replay: self.replay.clone().map(|p| (p, tolerance)),
        }
    }
}

/// Exit code of an engine refused bad input (a scene it cannot run), as the runner's own.
pub const EXIT_BAD_INPUT: u8 = 2;

/// An engine's exit status: success, or its error as one line on stderr
/// (`ENGINE: error: ...`) and a non-zero code: [`EXIT_BAD_INPUT`] when `bad_input` says the
/// error is the input's (the scene), else 1.
pub fn exit_code<E: std::fmt::Display>(
    engine: &str,
    result: Result<(), E>,
    bad_input: impl Fn(&E) -> bool,
) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{engine}: error: {e}");
            if bad_input(&e) {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// Logs to stderr through `tracing`; `RUST_LOG` selects the level (default `info`).
pub fn init_logging() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_target(false)
        .try_init();
}
