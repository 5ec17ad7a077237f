//! The conformance kit: checks that an engine speaks `PROTOCOL.md`, whatever its language.
//!
//! The kit plays the *other* role itself, through this crate's public API (and, for the
//! messages that API will not send, a raw iceoryx2 peer built from PROTOCOL.md section 2), and
//! runs every check against a freshly started engine with a fresh run id:
//!
//! | check | the engine must |
//! | --- | --- |
//! | `handshake` | accept a matching peer and finish a one-step run with exit 0 |
//! | `refuse-protocol-version`, `refuse-case-hash`, `refuse-capacity` | refuse a peer that differs, exit non-zero, name both values on stderr |
//! | `step-repeat`, `step-gap`, `step-future` | refuse a message with a wrong step: exit non-zero, say so on stderr, send `Abort` |
//! | `peer-abort` | end the run when the peer aborts: exit non-zero, print the peer's reason |
//! | `clean-shutdown` | finish a full run with exit 0, answer every message in order, leave no shared memory |
//! | `peer-loss-drop` | notice a peer that leaves without `Stop`: exit non-zero within 5 s naming it |
//! | `peer-loss-kill` | notice a peer process that is killed: exit non-zero within 5 s naming it |
//!
//! Every check also requires that no file of the run is left in `/dev/shm` or `/tmp/iceoryx2`
//! once both sides are gone (PROTOCOL.md section 7.6).

use cfddem_scene::Scene;
use coupling_protocol::endpoint::{run_config, DemEndpoint, EndpointConfig, FluidEndpoint};
use coupling_protocol::messages::{ControlKind, Record, PROTOCOL_VERSION};
use coupling_protocol::ports::{
    remove_domain_if_empty, remove_resource_files, resource_files, Ports,
};
use coupling_protocol::{
    CouplingError, FluidAtParticle, FluidSample, Handshake, ParticleState, Role, StepHeader,
};
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

type Ipc = ipc::Service;

/// Name the kit gives itself in its handshakes, so an engine's messages about its peer can be
/// recognised.
pub const KIT_ENGINE_NAME: &str = "conformance-kit";

/// The scene of the checks when none is given: three free particles in a uniform stream,
/// 20 coupling steps of the paper's 1e-5 s, short timeouts so that a hung engine fails fast.
pub const KIT_SCENE: &str = r#"# Conformance-kit scene (tools/src/conformance.rs): three free 20 um particles
# in a uniform stream, 20 coupling steps. Timeouts are short so that a hung engine fails fast.
[run]
name = "conformance"
end_time_s = 2e-4

[coupling]
dt_fluid_s = 1e-5
dt_dem_s = 1e-7
substeps = 100
timeout_s = 10
connect_timeout_s = 10

[fluid]
density_kg_m3 = 998.2
viscosity_pa_s = 0.001
flow = { kind = "uniform", velocity_m_s = [1e-3, 0.0, 0.0] }

[particles]
diameter_m = 20e-6
density_kg_m3 = 2600
capacity = 4
positions_m = [[0.0, 0.0, 1e-3], [1e-4, 0.0, 1e-3], [0.0, 1e-4, 1e-3]]
"#;

/// How fast an engine must notice a lost or aborting peer (coupling-protocol/PROTOCOL.md: a dead peer ends the run
/// with a clear error; the issue: within 5 s).
const NOTICE_LIMIT: Duration = Duration::from_secs(5);
/// Longest a whole check may take before the engine is killed and the check fails.
const RUN_LIMIT: Duration = Duration::from_secs(30);
/// Steps played before the kit aborts, drops or kills its side in the mid-run checks.
const MID_RUN_STEPS: u64 = 5;
/// End time of the mid-run checks: far more steps than are played, so the engine is mid-run.
const LONG_END_TIME_S: f64 = 1.0;

/// What to check and against which engine.
#[derive(Debug, Clone)]
pub struct KitConfig {
    /// Role of the engine under test; the kit plays the other one.
    pub role: Role,
    /// The engine's command (program and arguments); the kit appends
    /// `--case CASE --run-id ID --out DIR` (and `--end-time S` where a check needs it).
    pub command: Vec<String>,
    /// Scene file; `None` writes [`KIT_SCENE`] into `work_dir`.
    pub case: Option<PathBuf>,
    /// Command that runs [`run_peer_helper`] in a separate process (program and leading
    /// arguments; the kit appends `--role R --case C --run-id ID --end-time S`), needed by
    /// `peer-loss-kill`. `None` skips that check.
    pub helper: Option<Vec<String>>,
    /// Scratch folder: the scene copy and the engine's output folders.
    pub work_dir: PathBuf,
    /// Run only the checks whose name contains this.
    pub only: Option<String>,
}

/// The result of one check.
#[derive(Debug, Clone)]
pub struct CheckOutcome {
    pub name: &'static str,
    /// How the engine under test was named: its command, and its handshake when it sent one.
    pub engine: String,
    /// `Ok(what was verified)` or `Err(what failed)`.
    pub result: Result<String, String>,
}

impl CheckOutcome {
    pub fn passed(&self) -> bool {
        self.result.is_ok()
    }

    /// One line: `PASS name [engine]: detail` or `FAIL name [engine]: detail`.
    pub fn line(&self) -> String {
        match &self.result {
            Ok(detail) => format!("PASS {} [{}]: {detail}", self.name, self.engine),
            Err(detail) => format!("FAIL {} [{}]: {detail}", self.name, self.engine),
        }
    }
}

type CheckFn = fn(&Ctx) -> Result<String, String>;

/// Every check, in the order they run.
pub const CHECKS: &[&str] = &[
    "handshake",
    "refuse-protocol-version",
    "refuse-case-hash",
    "refuse-capacity",
    "step-repeat",
    "step-gap",
    "step-future",
    "peer-abort",
    "clean-shutdown",
    "peer-loss-drop",
    "peer-loss-kill",
];

fn check_fn(name: &str) -> CheckFn {
    match name {
        "handshake" => check_handshake,
        "refuse-protocol-version" => |c| check_refusal(c, Mismatch::ProtocolVersion),
        "refuse-case-hash" => |c| check_refusal(c, Mismatch::CaseHash),
        "refuse-capacity" => |c| check_refusal(c, Mismatch::Capacity),
        "step-repeat" => |c| check_wrong_step(c, WrongStep::Repeat),
        "step-gap" => |c| check_wrong_step(c, WrongStep::Gap),
        "step-future" => |c| check_wrong_step(c, WrongStep::Future),
        "peer-abort" => check_peer_abort,
        "clean-shutdown" => check_clean_shutdown,
        "peer-loss-drop" => check_peer_loss_drop,
        "peer-loss-kill" => check_peer_loss_kill,
        _ => unreachable!("unknown check {name}"),
    }
}

/// Runs the checks, calling `report` as each one finishes.
pub fn run(
    config: &KitConfig,
    mut report: impl FnMut(&CheckOutcome),
) -> Result<Vec<CheckOutcome>, String> {
    if config.command.is_empty() {
        return Err("the engine command is empty".into());
    }
    std::fs::create_dir_all(&config.work_dir)
        .map_err(|e| format!("{}: {e}", config.work_dir.display()))?;
    let case = match &config.case {
        Some(c) => c.clone(),
        None => {
            let path = config.work_dir.join("conformance.toml");
            std::fs::write(&path, KIT_SCENE).map_err(|e| format!("{}: {e}", path.display()))?;
            path
        }
    };
    let scene = Scene::load(&case).map_err(|e| e.to_string())?;
    if scene.is_dry() {
        return Err(format!(
            "{}: the scene has no [fluid] section: the conformance kit checks a coupled engine, and a dry scene runs the DEM alone",
            case.display()
        ));
    }
    let ctx = Ctx {
        config,
        case,
        scene,
        engine_label: Mutex::new(config.command.join(" ")),
    };
    let mut outcomes = Vec::new();
    for &name in CHECKS {
        if config.only.as_deref().is_some_and(|o| !name.contains(o)) {
            continue;
        }
        if name == "peer-loss-kill" && config.helper.is_none() {
            continue;
        }
        // Without a handshake no other check can tell anything: report them as not run
        // instead of waiting out a connect timeout for each.
        let handshake_failed = outcomes
            .iter()
            .any(|o: &CheckOutcome| o.name == "handshake" && !o.passed());
        let result = if handshake_failed {
            Err("not run: the engine failed the handshake check".to_owned())
        } else {
            check_fn(name)(&ctx)
        };
        let outcome = CheckOutcome {
            name,
            engine: ctx.engine_label.lock().unwrap().clone(),
            result,
        };
        report(&outcome);
        outcomes.push(outcome);
    }
    Ok(outcomes)
}

struct Ctx<'a> {
    config: &'a KitConfig,
    case: PathBuf,
    scene: Scene,
    engine_label: Mutex<String>,
}

static RUN_COUNTER: AtomicU32 = AtomicU32::new(0);

impl Ctx<'_> {
    fn kit_role(&self) -> Role {
        self.config.role.peer()
    }

    /// A run id no other check or process uses: `cf<pid>-<n>-<nanos>`.
    fn fresh_run_id(&self) -> String {
        let n = RUN_COUNTER.fetch_add(1, Ordering::SeqCst);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        format!("cf{}-{n}-{nanos:08x}", std::process::id())
    }

    fn scene_with_end(&self, end_time_s: Option<f64>) -> Result<Scene, String> {
        match end_time_s {
            Some(t) => self
                .scene
                .clone()
                .with_end_time(t, &self.case)
                .map_err(|e| e.to_string()),
            None => Ok(self.scene.clone()),
        }
    }

    fn start_engine(&self, run_id: &str, end_time_s: Option<f64>) -> Result<EngineProcess, String> {
        let out = self.config.work_dir.join(run_id);
        EngineProcess::start(&self.config.command, &self.case, run_id, &out, end_time_s)
    }

    fn endpoint_config(&self, run_id: &str, scene: &Scene, handshake: Handshake) -> EndpointConfig {
        EndpointConfig {
            run_id: run_id.to_owned(),
            handshake,
            timeout: Duration::from_secs_f64(scene.coupling.timeout_s),
            connect_timeout: Duration::from_secs_f64(scene.coupling.connect_timeout_s),
            slow_setup_advice: scene.slow_setup_advice(),
            record: None,
            replay: None,
        }
    }

    fn kit_handshake(&self, scene: &Scene) -> Handshake {
        Handshake::new(
            self.kit_role(),
            &scene.case_terms(),
            KIT_ENGINE_NAME,
            env!("CARGO_PKG_VERSION"),
        )
    }

    /// Connects the kit's side through the public endpoint API.
    fn connect(
        &self,
        run_id: &str,
        scene: &Scene,
        handshake: Handshake,
    ) -> Result<KitPeer, CouplingError> {
        let config = self.endpoint_config(run_id, scene, handshake);
        let peer = match self.kit_role() {
            Role::Dem => KitPeer::dem(DemEndpoint::initialize(config)?, scene),
            Role::Fluid => KitPeer::fluid(FluidEndpoint::initialize(config)?, scene),
        };
        *self.engine_label.lock().unwrap() = format!(
            "{} = {}",
            self.config.command.join(" "),
            peer.peer_description()
        );
        Ok(peer)
    }
}

// --- the engine under test as a child process --------------------------------------------

struct EngineProcess {
    child: Child,
    stderr: Arc<Mutex<String>>,
    reader: Option<std::thread::JoinHandle<()>>,
    status: Option<ExitStatus>,
}

impl EngineProcess {
    fn start(
        command: &[String],
        case: &Path,
        run_id: &str,
        out: &Path,
        end_time_s: Option<f64>,
    ) -> Result<Self, String> {
        let mut cmd = Command::new(&command[0]);
        cmd.args(&command[1..])
            .arg("--case")
            .arg(case)
            .args(["--run-id", run_id])
            .arg("--out")
            .arg(out);
        if let Some(t) = end_time_s {
            cmd.args(["--end-time", &t.to_string()]);
        }
        let mut child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start '{}': {e}", command[0]))?;
        let stderr = Arc::new(Mutex::new(String::new()));
        let mut pipe = child.stderr.take().expect("stderr is piped");
        let sink = stderr.clone();
        let reader = std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = pipe.read(&mut buf) {
                if n == 0 {
                    break;
                }
                sink.lock()
                    .unwrap()
                    .push_str(&String::from_utf8_lossy(&buf[..n]));
            }
        });
        Ok(Self {
            child,
            stderr,
            reader: Some(reader),
            status: None,
        })
    }

    /// Waits up to `limit` for the engine to exit; `None` if it is still running.
    fn wait(&mut self, limit: Duration) -> Option<ExitStatus> {
        let start = Instant::now();
        loop {
            if self.status.is_none() {
                self.status = self.child.try_wait().ok().flatten();
            }
            if self.status.is_some() || start.elapsed() >= limit {
                return self.status;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Waits for the exit; kills the engine if it overruns `limit`. Returns the status and
    /// everything it printed on stderr.
    fn finish(&mut self, limit: Duration) -> Result<(ExitStatus, String), String> {
        let status = self.wait(limit);
        if status.is_none() {
            self.kill();
        }
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
        let err = self.stderr.lock().unwrap().clone();
        match status {
            Some(s) => Ok((s, err)),
            None => Err(format!(
                "the engine did not exit within {limit:?} (killed); its stderr: {}",
                last_lines(&err)
            )),
        }
    }

    fn kill(&mut self) {
        if self.status.is_none() {
            let _ = self.child.kill();
            self.status = self.child.wait().ok();
        }
    }
}

impl Drop for EngineProcess {
    fn drop(&mut self) {
        self.kill();
    }
}

fn last_lines(text: &str) -> String {
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let tail = &lines[lines.len().saturating_sub(3)..];
    if tail.is_empty() {
        "(nothing)".to_owned()
    } else {
        tail.join(" | ")
    }
}

fn describe_status(s: &ExitStatus) -> String {
    match s.code() {
        Some(c) => format!("exit {c}"),
        None => "killed by a signal".to_owned(),
    }
}

/// Files of the run left in shared memory or iceoryx2's bookkeeping folder.
pub fn leftovers(run_id: &str) -> Vec<PathBuf> {
    resource_files(run_id)
}

fn no_leftovers(run_id: &str) -> Result<(), String> {
    let left = leftovers(run_id);
    if left.is_empty() {
        return Ok(());
    }
    // Whatever is left, remove it so that later runs start clean, then report it.
    remove_resource_files(run_id);
    let names: Vec<String> = left.iter().map(|p| p.display().to_string()).collect();
    Err(format!(
        "{} file(s) of the run were left behind: {}",
        left.len(),
        names.join(", ")
    ))
}

// --- the kit's side through the public endpoint API --------------------------------------

/// The role the kit plays, as a well-behaved peer: a DEM that moves its particles with the
/// drag it receives, or a fluid that answers with the scene's prescribed flow.
enum KitPeer {
    Dem {
        ep: DemEndpoint,
        particles: Vec<ParticleState>,
        mass_kg: f64,
        gravity: [f64; 3],
        dt: f64,
        steps: u64,
    },
    Fluid {
        ep: FluidEndpoint,
        particles: Vec<ParticleState>,
        scene: Box<Scene>,
        steps: u64,
    },
}

impl KitPeer {
    fn dem(ep: DemEndpoint, scene: &Scene) -> Self {
        let p = &scene.particles;
        let particles = Self::initial_particles(scene);
        let mass_kg = p.density_kg_m3 * std::f64::consts::PI * p.diameter_m.powi(3) / 6.0;
        // A dry scene is refused at the start of the kit.
        let rho_f = scene.fluid.as_ref().map_or(0.0, |f| f.density_kg_m3);
        let reduced = 1.0 - rho_f / p.density_kg_m3;
        let gravity = scene.run.gravity_m_s2.map(|g| g * reduced);
        KitPeer::Dem {
            ep,
            particles,
            mass_kg,
            gravity,
            dt: scene.coupling.dt_fluid_s,
            steps: scene.coupling_steps(),
        }
    }

    fn fluid(ep: FluidEndpoint, scene: &Scene) -> Self {
        KitPeer::Fluid {
            ep,
            particles: Vec::new(),
            scene: Box::new(scene.clone()),
            steps: scene.coupling_steps(),
        }
    }

    fn peer_description(&self) -> String {
        match self {
            KitPeer::Dem { ep, .. } => ep.peer().describe(),
            KitPeer::Fluid { ep, .. } => ep.peer().describe(),
        }
    }

    fn steps(&self) -> u64 {
        match self {
            KitPeer::Dem { steps, .. } | KitPeer::Fluid { steps, .. } => *steps,
        }
    }

    /// One coupling step n -> n + 1 as PROTOCOL.md section 6.2 says, checking what the engine
    /// sends beyond what the endpoint checks.
    fn step(&mut self, n: u64) -> Result<(), String> {
        match self {
            KitPeer::Dem {
                ep,
                particles,
                mass_kg,
                gravity,
                dt,
                ..
            } => {
                ep.send(n as f64 * *dt, particles.len(), |i| particles[i])
                    .map_err(|e| e.to_string())?;
                let answer = ep
                    .receive(|_, samples| samples.to_vec())
                    .map_err(|e| e.to_string())?;
                if answer.len() != particles.len()
                    || answer
                        .iter()
                        .zip(particles.iter())
                        .any(|(s, p)| s.id != p.id)
                {
                    let ids: Vec<u64> = answer.iter().map(|s| s.id).collect();
                    return Err(format!("Fluid step {} has samples for ids {ids:?}, not one per particle of Particles step {n} in order", n + 1));
                }
                // Explicit Euler with the drag held for the interval: enough to be a live peer.
                for (p, s) in particles.iter_mut().zip(&answer) {
                    for k in 0..3 {
                        let impulse = s.drag_force_n[k] * *dt;
                        p.velocity_m_s[k] += impulse / *mass_kg + gravity[k] * *dt;
                        p.position_m[k] += p.velocity_m_s[k] * *dt;
                        p.momentum_from_fluid_n_s[k] = impulse;
                    }
                }
                ep.advance();
            }
            KitPeer::Fluid {
                ep,
                particles,
                scene,
                ..
            } => {
                ep.receive(|_, records| {
                    particles.clear();
                    particles.extend_from_slice(records);
                })
                .map_err(|e| e.to_string())?;
                if particles.len() as u64 > scene.particles.capacity {
                    return Err(format!(
                        "Particles step {n} has {} records, more than the capacity {}",
                        particles.len(),
                        scene.particles.capacity
                    ));
                }
                let dt = scene.coupling.dt_fluid_s;
                ep.send((n + 1) as f64 * dt, particles.len(), |i| {
                    prescribed_sample(scene, &particles[i])
                })
                .map_err(|e| e.to_string())?;
                ep.advance();
            }
        }
        Ok(())
    }

    /// The end of the run: the DEM's last `Particles(N)` and its wait for `Stop`, or the
    /// fluid's receipt of `Particles(N)` and its `Stop`.
    fn finish(self) -> Result<(), String> {
        match self {
            KitPeer::Dem {
                mut ep,
                particles,
                dt,
                steps,
                ..
            } => {
                ep.send(steps as f64 * dt, particles.len(), |i| particles[i])
                    .map_err(|e| e.to_string())?;
                ep.finalize().map_err(|e| e.to_string())
            }
            KitPeer::Fluid { mut ep, .. } => {
                ep.receive(|_, _| ()).map_err(|e| e.to_string())?;
                ep.finalize().map_err(|e| e.to_string())
            }
        }
    }

    fn abort(self, reason: &str) {
        match self {
            KitPeer::Dem { ep, .. } => ep.abort(reason),
            KitPeer::Fluid { ep, .. } => ep.abort(reason),
        }
    }

    /// Plays the whole run.
    fn play(mut self) -> Result<(), String> {
        for n in 0..self.steps() {
            self.step(n)?;
        }
        self.finish()
    }
}

/// The fluid the kit's fluid side sends: the scene's prescribed flow and drag law.
fn prescribed_sample(scene: &Scene, p: &ParticleState) -> FluidSample {
    const WET: &str = "a dry scene is refused at the start of the kit";
    let at = FluidAtParticle {
        velocity_m_s: (scene.fluid.as_ref().expect(WET).flow).velocity_at(&p.position_m),
        fluid_fraction: 1.0,
        pressure_gradient_pa_m: [0.0; 3],
    };
    FluidSample::for_particle(p, at, &scene.medium().expect(WET))
}

/// A node in the run's domain that keeps the domain alive while an engine finishes on its
/// own, so that the global management segment is removed by the kit, deterministically, once
/// the engine has gone (no race between two last leavers). Named so that no engine takes it
/// for its peer.
struct DomainAnchor {
    config: Config,
    node: Option<Node<Ipc>>,
}

impl DomainAnchor {
    fn new(run_id: &str) -> Result<Self, String> {
        let config = run_config(run_id).map_err(|e| e.to_string())?;
        let node = NodeBuilder::new()
            .name(&NodeName::new("conformance-anchor").map_err(|e| format!("{e:?}"))?)
            .config(&config)
            .create::<Ipc>()
            .map_err(|e| format!("anchor node: {e:?}"))?;
        Ok(Self {
            config,
            node: Some(node),
        })
    }
}

impl Drop for DomainAnchor {
    fn drop(&mut self) {
        self.node.take();
        remove_domain_if_empty(&self.config);
    }
}

// --- the checks --------------------------------------------------------------------------

fn check_handshake(ctx: &Ctx) -> Result<String, String> {
    let run_id = ctx.fresh_run_id();
    let one_step = ctx.scene.coupling.dt_fluid_s;
    let scene = ctx.scene_with_end(Some(one_step))?;
    let mut engine = ctx.start_engine(&run_id, Some(one_step))?;
    let kit = ctx
        .connect(&run_id, &scene, ctx.kit_handshake(&scene))
        .map_err(|e| {
            let err = engine
                .finish(NOTICE_LIMIT)
                .map(|(_, e)| last_lines(&e))
                .unwrap_or_else(|e| e);
            format!("the kit's handshake failed: {e}; the engine said: {err}")
        })?;
    let peer = kit.peer_description();
    let played = kit.play();
    let (status, err) = engine.finish(RUN_LIMIT)?;
    played.map_err(|e| {
        format!(
            "the one-step run failed on the kit's side: {e}; the engine said: {}",
            last_lines(&err)
        )
    })?;
    if !status.success() {
        return Err(format!(
            "a one-step run with a matching peer ended with {}: {}",
            describe_status(&status),
            last_lines(&err)
        ));
    }
    no_leftovers(&run_id)?;
    Ok(format!(
        "accepted a matching peer as {peer}, one-step run ended with exit 0"
    ))
}

#[derive(Clone, Copy)]
enum Mismatch {
    ProtocolVersion,
    CaseHash,
    Capacity,
}

fn check_refusal(ctx: &Ctx, what: Mismatch) -> Result<String, String> {
    let run_id = ctx.fresh_run_id();
    let scene = ctx.scene.clone();
    let honest = ctx.kit_handshake(&scene);
    let mut wrong = honest;
    // (label, the engine's value, the kit's value), as section 4.3 prints them.
    let (label, theirs, ours) = match what {
        Mismatch::ProtocolVersion => {
            wrong.protocol_version = PROTOCOL_VERSION + 6;
            (
                "protocol version",
                honest.protocol_version.to_string(),
                wrong.protocol_version.to_string(),
            )
        }
        Mismatch::CaseHash => {
            wrong.case_hash ^= 0x5a5a_0000_0000_a5a5;
            (
                "case hash",
                format!("{:016x}", honest.case_hash),
                format!("{:016x}", wrong.case_hash),
            )
        }
        Mismatch::Capacity => {
            wrong.particle_capacity += 1;
            (
                "particle capacity",
                honest.particle_capacity.to_string(),
                wrong.particle_capacity.to_string(),
            )
        }
    };
    let anchor = DomainAnchor::new(&run_id)?;
    let mut engine = ctx.start_engine(&run_id, None)?;
    let kit = ctx.connect(&run_id, &scene, wrong);
    let (status, err) = engine.finish(RUN_LIMIT)?;
    drop(anchor);
    // What is under test is the engine's refusal. The kit's own handshake may not complete: an
    // engine that reads the kit's hello first may refuse and exit before the kit has connected
    // to its hello, and a sample of a publisher that is gone is lost. That is not a fault of the
    // engine as long as its exit and its stderr show the refusal.
    let kit_note = match kit {
        Ok(_) => {
            return Err(format!(
                "the kit accepted an engine that should differ in {label} (the kit's own check)"
            ))
        }
        Err(CouplingError::Refused(_)) => None,
        Err(e) => Some(e),
    };
    if status.success() {
        return Err(format!(
            "accepted a peer with {label} {ours} (its own: {theirs}) and exited 0{}",
            kit_note
                .map(|e| format!("; the kit's handshake did not complete: {e}"))
                .unwrap_or_default()
        ));
    }
    let line = err.lines().find(|l| l.contains(label)).unwrap_or("");
    if !(line.contains(&format!("has {theirs}")) && line.contains(&format!("has {ours}"))) {
        return Err(format!(
            "{} ({}) but no stderr line names {label} with both values {theirs} and {ours}: {}",
            match &kit_note {
                Some(e) => format!("the handshake did not complete: {e}; the engine exited"),
                None => "refused".to_owned(),
            },
            describe_status(&status),
            last_lines(&err)
        ));
    }
    no_leftovers(&run_id)?;
    Ok(format!(
        "refused {label} {ours} vs its {theirs} with {}, naming both{}",
        describe_status(&status),
        if kit_note.is_some() {
            " (it left before the kit read its hello)"
        } else {
            ""
        }
    ))
}

#[derive(Clone, Copy)]
enum WrongStep {
    Repeat,
    Gap,
    Future,
}

fn check_wrong_step(ctx: &Ctx, wrong: WrongStep) -> Result<String, String> {
    let run_id = ctx.fresh_run_id();
    let scene = ctx.scene.clone();
    let mut engine = ctx.start_engine(&run_id, None)?;
    let handshake = ctx.kit_handshake(&scene);
    let result = match ctx.kit_role() {
        Role::Dem => RawPeer::<ParticleState, FluidSample>::open(&run_id, Role::Dem, &scene)
            .and_then(|mut raw| {
                raw.shake_hands(&handshake, &scene)?;
                *ctx.engine_label.lock().unwrap() = format!(
                    "{} = {}",
                    ctx.config.command.join(" "),
                    raw.peer_description()
                );
                let particles = KitPeer::initial_particles(&scene);
                // Particles(0) as it should be, then the fluid's Fluid(1).
                raw.send(0, &scene, &particles)?;
                raw.receive(1)?;
                // The fluid now expects Particles(1).
                let (step, kind) = match wrong {
                    WrongStep::Repeat => (0, "repeat"),
                    WrongStep::Gap => (3, "gap"),
                    WrongStep::Future => (2, "future"),
                };
                // Connect the control subscriber to the engine's publisher before the engine can
                // answer with Abort and exit (a sample of a publisher that is already gone when the
                // subscriber first looks is lost).
                raw.poll_abort();
                raw.send(step, &scene, &particles)?;
                Ok((
                    raw.erase(),
                    format!("Particles step {step} where step 1 was due"),
                    kind,
                ))
            }),
        Role::Fluid => RawPeer::<FluidSample, ParticleState>::open(&run_id, Role::Fluid, &scene)
            .and_then(|mut raw| {
                raw.shake_hands(&handshake, &scene)?;
                *ctx.engine_label.lock().unwrap() = format!(
                    "{} = {}",
                    ctx.config.command.join(" "),
                    raw.peer_description()
                );
                let particles = raw.receive(0)?;
                let answer: Vec<FluidSample> = particles
                    .iter()
                    .map(|p| prescribed_sample(&scene, p))
                    .collect();
                raw.send(1, &scene, &answer)?;
                let particles = raw.receive(1)?;
                let answer: Vec<FluidSample> = particles
                    .iter()
                    .map(|p| prescribed_sample(&scene, p))
                    .collect();
                // The DEM now expects Fluid(2).
                let (step, kind) = match wrong {
                    WrongStep::Repeat => (1, "repeat"),
                    WrongStep::Gap => (4, "gap"),
                    WrongStep::Future => (3, "future"),
                };
                raw.poll_abort();
                raw.send(step, &scene, &answer)?;
                Ok((
                    raw.erase(),
                    format!("Fluid step {step} where step 2 was due"),
                    kind,
                ))
            }),
    };
    let (mut raw, sent, kind) = match result {
        Ok(v) => v,
        Err(e) => {
            let err = engine
                .finish(NOTICE_LIMIT)
                .map(|(_, e)| last_lines(&e))
                .unwrap_or_else(|e| e);
            return Err(format!(
                "the kit's raw peer failed before the wrong step: {e}; the engine said: {err}"
            ));
        }
    };
    let sent_at = Instant::now();
    // Hold the kit's side (and watch for the engine's Abort) until the engine has exited.
    let mut aborted = false;
    while engine.wait(Duration::from_millis(10)).is_none() && sent_at.elapsed() < NOTICE_LIMIT {
        aborted |= raw.poll_abort();
    }
    aborted |= raw.poll_abort();
    let (status, err) = engine
        .finish(Duration::ZERO)
        .map_err(|_| format!("sent {sent}; the engine did not exit within {NOTICE_LIMIT:?}"))?;
    drop(raw);
    if status.success() {
        return Err(format!("sent {sent}; the engine exited 0"));
    }
    let named = err.lines().any(|l| l.contains(kind) && l.contains("step"));
    if !named {
        return Err(format!(
            "sent {sent}; the engine exited ({}) without a stderr line naming the {kind}: {}",
            describe_status(&status),
            last_lines(&err)
        ));
    }
    if !aborted {
        return Err(format!("sent {sent}; the engine exited ({}) naming the {kind} but sent no Abort to its peer (PROTOCOL.md 7.2)", describe_status(&status)));
    }
    no_leftovers(&run_id)?;
    Ok(format!(
        "sent {sent}: {} within {:.2} s, named the {kind}, sent Abort",
        describe_status(&status),
        sent_at.elapsed().as_secs_f64()
    ))
}

fn check_peer_abort(ctx: &Ctx) -> Result<String, String> {
    let run_id = ctx.fresh_run_id();
    let scene = ctx.scene_with_end(Some(LONG_END_TIME_S))?;
    let mut engine = ctx.start_engine(&run_id, Some(LONG_END_TIME_S))?;
    let mut kit = ctx
        .connect(&run_id, &scene, ctx.kit_handshake(&scene))
        .map_err(|e| format!("handshake: {e}"))?;
    for n in 0..MID_RUN_STEPS {
        kit.step(n).map_err(|e| format!("step {n}: {e}"))?;
    }
    let reason = "conformance-kit gives up on purpose";
    kit.abort(reason);
    let t = Instant::now();
    let (status, err) = engine
        .finish(NOTICE_LIMIT)
        .map_err(|e| format!("after the kit's Abort at step {MID_RUN_STEPS}: {e}"))?;
    let waited = t.elapsed();
    if status.success() {
        return Err(format!(
            "the kit aborted at step {MID_RUN_STEPS}; the engine exited 0"
        ));
    }
    if !err.contains(reason) {
        return Err(format!(
            "the engine exited ({}) but did not print the peer's reason \"{reason}\": {}",
            describe_status(&status),
            last_lines(&err)
        ));
    }
    no_leftovers(&run_id)?;
    Ok(format!(
        "kit aborted at step {MID_RUN_STEPS}: {} within {:.2} s, printed the reason",
        describe_status(&status),
        waited.as_secs_f64()
    ))
}

fn check_clean_shutdown(ctx: &Ctx) -> Result<String, String> {
    let run_id = ctx.fresh_run_id();
    let scene = ctx.scene.clone();
    let mut engine = ctx.start_engine(&run_id, None)?;
    let kit = ctx
        .connect(&run_id, &scene, ctx.kit_handshake(&scene))
        .map_err(|e| format!("handshake: {e}"))?;
    let steps = kit.steps();
    let played = kit.play();
    let (status, err) = engine.finish(RUN_LIMIT)?;
    played.map_err(|e| {
        format!(
            "the run failed on the kit's side: {e}; the engine said: {}",
            last_lines(&err)
        )
    })?;
    if !status.success() {
        return Err(format!(
            "a full run of {steps} steps ended with {}: {}",
            describe_status(&status),
            last_lines(&err)
        ));
    }
    no_leftovers(&run_id)?;
    Ok(format!(
        "{steps} steps, every message answered in order, exit 0, no shared memory left"
    ))
}

/// The engine must fail within [`NOTICE_LIMIT`] of `gone`, naming the kit as its peer.
fn expect_peer_loss(
    engine: &mut EngineProcess,
    run_id: &str,
    gone: Instant,
    how: &str,
) -> Result<String, String> {
    let (status, err) = engine
        .finish(NOTICE_LIMIT + Duration::from_secs(1))
        .map_err(|e| format!("{how}: {e}"))?;
    let waited = gone.elapsed();
    if status.success() {
        return Err(format!("{how}; the engine exited 0"));
    }
    if waited > NOTICE_LIMIT {
        return Err(format!(
            "{how}; the engine took {:.2} s to exit (limit {NOTICE_LIMIT:?})",
            waited.as_secs_f64()
        ));
    }
    if !err
        .lines()
        .any(|l| l.contains("peer") && l.contains(KIT_ENGINE_NAME))
    {
        return Err(format!("{how}; the engine exited ({}) without a stderr line naming its peer {KIT_ENGINE_NAME}: {}", describe_status(&status), last_lines(&err)));
    }
    no_leftovers(run_id)?;
    Ok(format!(
        "{how}: {} within {:.2} s, naming its peer",
        describe_status(&status),
        waited.as_secs_f64()
    ))
}

fn check_peer_loss_drop(ctx: &Ctx) -> Result<String, String> {
    let run_id = ctx.fresh_run_id();
    let scene = ctx.scene_with_end(Some(LONG_END_TIME_S))?;
    let mut engine = ctx.start_engine(&run_id, Some(LONG_END_TIME_S))?;
    let mut kit = ctx
        .connect(&run_id, &scene, ctx.kit_handshake(&scene))
        .map_err(|e| format!("handshake: {e}"))?;
    for n in 0..MID_RUN_STEPS {
        kit.step(n).map_err(|e| format!("step {n}: {e}"))?;
    }
    drop(kit); // no Stop, no Abort: the node simply goes away
    expect_peer_loss(
        &mut engine,
        &run_id,
        Instant::now(),
        &format!("the kit dropped its endpoint at step {MID_RUN_STEPS} without a stop"),
    )
}

fn check_peer_loss_kill(ctx: &Ctx) -> Result<String, String> {
    let helper = ctx.config.helper.as_ref().expect("checked by run");
    let run_id = ctx.fresh_run_id();
    let mut engine = ctx.start_engine(&run_id, Some(LONG_END_TIME_S))?;
    let mut peer = Command::new(&helper[0])
        .args(&helper[1..])
        .args([
            "--role",
            ctx.kit_role().as_str(),
            "--run-id",
            &run_id,
            "--end-time",
            &LONG_END_TIME_S.to_string(),
        ])
        .arg("--case")
        .arg(&ctx.case)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start the kit's helper '{}': {e}", helper[0]))?;
    let mut lines = BufReader::new(peer.stdout.take().expect("piped")).lines();
    let mut reached = None;
    for line in lines.by_ref().map_while(Result::ok) {
        if let Some(rest) = line.strip_prefix("peer ") {
            *ctx.engine_label.lock().unwrap() =
                format!("{} = {rest}", ctx.config.command.join(" "));
        }
        if let Some(step) = line
            .strip_prefix("step ")
            .and_then(|s| s.parse::<u64>().ok())
        {
            if step >= MID_RUN_STEPS {
                reached = Some(step);
                break;
            }
        }
    }
    let _ = peer.kill(); // SIGKILL: the process ends without dropping anything
    let gone = Instant::now();
    let _ = peer.wait();
    let Some(step) = reached else {
        let mut err = String::new();
        let _ = peer.stderr.take().map(|mut s| s.read_to_string(&mut err));
        let engine_err = engine
            .finish(NOTICE_LIMIT)
            .map(|(_, e)| last_lines(&e))
            .unwrap_or_else(|e| e);
        return Err(format!(
            "the kit's helper ended before step {MID_RUN_STEPS}: {}; the engine said: {engine_err}",
            last_lines(&err)
        ));
    };
    expect_peer_loss(
        &mut engine,
        &run_id,
        gone,
        &format!("the kit's peer process was killed (SIGKILL) at step {step}"),
    )
}

impl KitPeer {
    fn initial_particles(scene: &Scene) -> Vec<ParticleState> {
        let p = &scene.particles;
        p.positions_m
            .iter()
            .enumerate()
            .map(|(i, x)| ParticleState {
                id: i as u64,
                position_m: *x,
                velocity_m_s: p.initial_velocity_of(i),
                radius_m: 0.5 * p.diameter_m,
                momentum_from_fluid_n_s: [0.0; 3],
            })
            .collect()
    }
}

// --- the peer-helper process (for peer-loss-kill) ----------------------------------------

/// Plays `role` through the public endpoint API in this process, printing `peer <engine>`
/// after the handshake and `step <n>` after each coupling step (stdout, flushed), a little
/// slowly (2 ms per step) so that it can be killed mid-run. The body of `conformance
/// --peer-helper`.
pub fn run_peer_helper(
    role: Role,
    case: &Path,
    run_id: &str,
    end_time_s: Option<f64>,
) -> Result<(), String> {
    use std::io::Write;
    let mut scene = Scene::load(case).map_err(|e| e.to_string())?;
    if scene.is_dry() {
        return Err(format!(
            "{}: the scene has no [fluid] section: the conformance kit checks a coupled engine, and a dry scene runs the DEM alone",
            case.display()
        ));
    }
    if let Some(t) = end_time_s {
        scene = scene.with_end_time(t, case).map_err(|e| e.to_string())?;
    }
    let handshake = Handshake::new(
        role,
        &scene.case_terms(),
        KIT_ENGINE_NAME,
        env!("CARGO_PKG_VERSION"),
    );
    let config = EndpointConfig {
        run_id: run_id.to_owned(),
        handshake,
        timeout: Duration::from_secs_f64(scene.coupling.timeout_s),
        connect_timeout: Duration::from_secs_f64(scene.coupling.connect_timeout_s),
        slow_setup_advice: scene.slow_setup_advice(),
        record: None,
        replay: None,
    };
    let mut peer = match role {
        Role::Dem => KitPeer::dem(
            DemEndpoint::initialize(config).map_err(|e| e.to_string())?,
            &scene,
        ),
        Role::Fluid => KitPeer::fluid(
            FluidEndpoint::initialize(config).map_err(|e| e.to_string())?,
            &scene,
        ),
    };
    let mut out = std::io::stdout();
    let _ = writeln!(out, "peer {}", peer.peer_description());
    for n in 0..peer.steps() {
        peer.step(n)?;
        let _ = writeln!(out, "step {}", n + 1);
        let _ = out.flush();
        std::thread::sleep(Duration::from_millis(2));
    }
    peer.finish()
}

// --- a raw peer: iceoryx2 directly, for messages the endpoint API will not send ----------

/// The kit's side on the protocol's own ports ([`Ports`], PROTOCOL.md section 2), driven
/// directly, so that it can send a data message with any step.
struct RawPeer<Tx: Record, Rx: Record> {
    ports: Ports<Tx, Rx>,
    peer: Option<Handshake>,
    timeout: Duration,
}

/// A raw peer whose record types no longer matter (only its abort watch and its drop).
trait AbortWatch {
    fn poll_abort(&mut self) -> bool;
}

impl<Tx: Record, Rx: Record> AbortWatch for RawPeer<Tx, Rx> {
    fn poll_abort(&mut self) -> bool {
        RawPeer::poll_abort(self)
    }
}

impl<Tx: Record, Rx: Record> RawPeer<Tx, Rx> {
    fn open(run_id: &str, role: Role, scene: &Scene) -> Result<Self, String> {
        let ports = Ports::open(run_id, role, scene.particles.capacity as usize)
            .map_err(|e| format!("raw peer: {e}"))?;
        Ok(Self {
            ports,
            peer: None,
            timeout: Duration::from_secs_f64(scene.coupling.timeout_s.min(10.0)),
        })
    }

    fn peer_description(&self) -> String {
        self.peer
            .map_or_else(|| "(no handshake)".to_owned(), |h| h.describe())
    }

    /// Section 4.2, and the check of 4.3 (the engine must agree with the kit's honest handshake).
    fn shake_hands(&mut self, own: &Handshake, scene: &Scene) -> Result<(), String> {
        self.ports
            .hs_pub
            .send_copy(*own)
            .map_err(|e| format!("raw peer: send the handshake: {e:?}"))?;
        let start = Instant::now();
        let limit = Duration::from_secs_f64(scene.coupling.connect_timeout_s);
        loop {
            let _ = self.ports.hs_pub.update_connections();
            if let Some(sample) = self
                .ports
                .hs_sub
                .receive()
                .map_err(|e| format!("raw peer: receive the handshake: {e:?}"))?
            {
                let peer = *sample.payload();
                let _ = self.ports.hs_pub.update_connections();
                let _ = self.ports.notifier.notify();
                self.peer = Some(peer);
                return own.check_peer(&peer).map_err(|r| format!("raw peer: {r}"));
            }
            if start.elapsed() > limit {
                return Err(format!(
                    "raw peer: no handshake from the engine within {limit:?}"
                ));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    fn send(&mut self, step: u64, scene: &Scene, records: &[Tx]) -> Result<(), String> {
        let header = StepHeader {
            step,
            time_s: step as f64 * scene.coupling.dt_fluid_s,
        };
        let mut sample = self
            .ports
            .data_pub
            .loan_slice_uninit(records.len())
            .map_err(|e| format!("raw peer: loan: {e:?}"))?;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_fn(|i| records[i]);
        sample
            .send()
            .map_err(|e| format!("raw peer: send: {e:?}"))?;
        let _ = self.ports.notifier.notify();
        Ok(())
    }

    /// Waits for the engine's data message of `step`.
    fn receive(&mut self, step: u64) -> Result<Vec<Rx>, String> {
        let start = Instant::now();
        loop {
            if let Some(sample) = self
                .ports
                .data_sub
                .receive()
                .map_err(|e| format!("raw peer: receive: {e:?}"))?
            {
                let got = sample.user_header().step;
                if got != step {
                    return Err(format!(
                        "the engine sent {} step {got}, step {step} was due",
                        Rx::MESSAGE
                    ));
                }
                return Ok(sample.payload().to_vec());
            }
            if let Some(msg) = self
                .ports
                .ctrl_sub
                .receive()
                .map_err(|e| format!("raw peer: control: {e:?}"))?
            {
                return Err(format!(
                    "the engine sent a control message (kind {}) while {} step {step} was due: {}",
                    msg.payload().kind,
                    Rx::MESSAGE,
                    msg.payload().reason()
                ));
            }
            if start.elapsed() > self.timeout {
                return Err(format!(
                    "the engine sent no {} step {step} within {:?}",
                    Rx::MESSAGE,
                    self.timeout
                ));
            }
            let _ = self
                .ports
                .listener
                .timed_wait(|_| {}, Duration::from_millis(50));
        }
    }

    /// Whether the engine has sent `Abort` (PROTOCOL.md 7.2).
    fn poll_abort(&mut self) -> bool {
        let mut seen = false;
        while let Ok(Some(msg)) = self.ports.ctrl_sub.receive() {
            seen |= msg.payload().kind() == Some(ControlKind::Abort);
        }
        seen
    }

    fn erase(self) -> Box<dyn AbortWatch>
    where
        Self: 'static,
    {
        Box::new(self)
    }
}
