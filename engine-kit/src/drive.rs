//! The coupled step loop every engine runs, behind the [`CoupledEngine`] trait.
//!
//! One loop for the fluid solver, the DEM solver and the LIGGGHTS engine: the handshake, the
//! step count, the checkpoint cadence and the order of a checkpoint against the messages
//! (module [`crate::checkpoint`]), the progress file and log, and ending the run, in order
//! (`Stop`) or not (`Abort` with the reason). An engine says only what its side does in a step:
//!
//! ```text
//! begin                       outputs of the start (after the handshake)
//! for n in start..steps:
//!     checkpoint              when one is due at the top of step n (not at the start step)
//!     exchange(n)             DEM: send Particles(n), receive Fluid(n+1); fluid: receive Particles(n)
//!     -- the previous checkpoint pair is complete: older files go --
//!     advance(n)              the rest of step n
//! finish                      the last message and the outputs' end
//! ```
//!
//! The message order (coupling-protocol/PROTOCOL.md, section 6.2) lies in what `exchange` and
//! `advance` do; the loop never sends or receives itself.
//!
//! A dry scene (no `[fluid]`) has no peer: [`drive_alone`] runs a [`SoloEngine`] through the
//! same loop without the messages (no handshake, no iceoryx2 node or service at all), with
//! the same checkpoints, progress, timing and outputs; it catches SIGINT and SIGTERM itself
//! ([`crate::interrupt`]) and ends as a coupled engine does when its node reports them.

use crate::checkpoint::{self as ckpt, CheckpointError, CHECKPOINT_DIR};
use crate::cli::EngineArgs;
use crate::interrupt;
use crate::progress::{RunProgress, PROGRESS_INTERVAL_S};
use crate::timing::{EngineCost, LoopClock};
use cfddem_scene::Scene;
use coupling_protocol::record::FramedRecord;
use coupling_protocol::{CouplingEndpoint, CouplingError, Handshake, OpenEndpoint, Role};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What every engine is, coupled ([`CoupledEngine`]) or alone ([`SoloEngine`]): its name, its
/// checkpoint state, the outputs of its start, its status and cost.
pub trait Engine {
    type Error: From<CouplingError> + From<CheckpointError> + std::fmt::Display;
    /// The state a checkpoint holds; `()` for an engine that writes none.
    type Checkpoint: Serialize;
    /// The engine's name, as its handshake, its log and its abort reason give it.
    const NAME: &'static str;
    const ROLE: Role;
    /// Whether the engine writes checkpoints (every `output.checkpoint_every_s`) and can resume.
    const CHECKPOINTS: bool;

    /// Writes the outputs of the start step (coupled: once the peer is connected).
    fn begin(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }

    /// The state at the top of the current step, for a checkpoint.
    fn checkpoint(&mut self) -> Result<Self::Checkpoint, Self::Error>;

    /// The run failed: keep what was written (flush the outputs) before the peer is told.
    fn salvage(&mut self) {}

    /// Simulated time, s, and particles in the domain.
    fn status(&self) -> (f64, u64);

    /// The engine's own phases and counters over the loop so far ([`crate::timing`]); `None`
    /// for an engine that times none (its `run.json` then shows no phases).
    fn cost(&self) -> Option<EngineCost> {
        None
    }
}

/// One engine's side of a coupled run, as [`drive`] runs it.
pub trait CoupledEngine: Engine {
    /// Records this engine sends.
    type Tx: FramedRecord;
    /// Records this engine receives.
    type Rx: FramedRecord;
    /// The engine's version, as its handshake gives it.
    const VERSION: &'static str;

    /// The messages of step `n` that come before this side's own work of the step.
    fn exchange(
        &mut self,
        n: u64,
        link: &mut CouplingEndpoint<Self::Tx, Self::Rx>,
    ) -> Result<(), Self::Error>;

    /// The rest of step `n`, after [`CoupledEngine::exchange`].
    fn advance(
        &mut self,
        n: u64,
        link: &mut CouplingEndpoint<Self::Tx, Self::Rx>,
    ) -> Result<(), Self::Error>;

    /// After the last step: the last message, and the outputs' end.
    fn finish(
        &mut self,
        link: &mut CouplingEndpoint<Self::Tx, Self::Rx>,
    ) -> Result<(), Self::Error>;
}

/// One engine's side of a run without a peer (a dry scene), as [`drive_alone`] runs it: a
/// [`CoupledEngine`] without the messages.
pub trait SoloEngine: Engine {
    /// Step `n`.
    fn advance(&mut self, n: u64) -> Result<(), Self::Error>;

    /// After the last step: the outputs' end.
    fn finish(&mut self) -> Result<(), Self::Error>;
}

/// Runs `engine` alone from step `start` (a resumed run's, else 0) to the scene's end: the
/// step loop of [`drive`] with no peer, no handshake and no shared memory. SIGINT or SIGTERM
/// stops it at the end of the step under way, with the outputs flushed, as
/// [`CouplingError::Interrupted`].
pub fn drive_alone<E: SoloEngine>(
    engine: &mut E,
    args: &EngineArgs,
    scene: &Scene,
    start: u64,
) -> Result<(), E::Error> {
    interrupt::install();
    tracing::info!(
        "{}: the scene has no fluid: running alone, with no peer",
        E::NAME
    );
    let result = steps(&mut Alone(&mut *engine), scene, &args.out, start);
    match result {
        Ok(()) => {
            let (time_s, _) = engine.status();
            tracing::info!(time_s, "{} run finished", E::NAME);
            Ok(())
        }
        Err(e) => {
            engine.salvage();
            Err(e)
        }
    }
}

/// Shakes hands with the peer as `E` and runs `engine` from coupling step `start` (a resumed
/// run's, else 0) to the scene's end, then ends the link in order; on an error, salvages the
/// outputs, sends `Abort` with the reason and returns the error.
pub fn drive<E: CoupledEngine>(
    engine: &mut E,
    args: &EngineArgs,
    scene: &Scene,
    start: u64,
) -> Result<(), E::Error> {
    let link = open::<E>(args, scene)?;
    drive_open(engine, link, args, scene, start)
}

/// Opens `E`'s ports without shaking hands. An engine with a long set-up (the fluid's grid)
/// opens them first, so that its peer sees it running meanwhile and, if its wait ends, says
/// the engine is still setting up ([`OpenEndpoint`]); it then runs with [`drive_open`].
pub fn open<E: CoupledEngine>(
    args: &EngineArgs,
    scene: &Scene,
) -> Result<OpenEndpoint<E::Tx, E::Rx>, CouplingError> {
    let handshake = Handshake::new(E::ROLE, &scene.case_terms(), E::NAME, E::VERSION);
    CouplingEndpoint::open(args.endpoint_config(scene, handshake))
}

/// [`drive`] on ports opened by [`open`].
pub fn drive_open<E: CoupledEngine>(
    engine: &mut E,
    link: OpenEndpoint<E::Tx, E::Rx>,
    args: &EngineArgs,
    scene: &Scene,
    start: u64,
) -> Result<(), E::Error> {
    let mut link = link.connect()?;
    link.resume_at(start);
    let result = steps(
        &mut Coupled {
            engine: &mut *engine,
            link: &mut link,
        },
        scene,
        &args.out,
        start,
    );
    match result {
        Ok(()) => {
            link.finalize()?;
            let (time_s, _) = engine.status();
            tracing::info!(time_s, "{} run finished", E::NAME);
            Ok(())
        }
        Err(e) => {
            engine.salvage();
            link.abort(&format!("{}: {e}", E::NAME));
            Err(e)
        }
    }
}

/// What the step loop asks of a side: an engine, with its link or alone.
trait StepLoop {
    type Engine: Engine;
    /// Whether the side has a peer (whose checkpoints complete a pair, whom it waits for).
    const PEER: bool;
    fn engine(&mut self) -> &mut Self::Engine;
    /// The messages of step `n` (none alone: there it only looks for a signal).
    fn exchange(&mut self, n: u64) -> Result<(), Failure<Self>>;
    fn advance(&mut self, n: u64) -> Result<(), Failure<Self>>;
    fn finish(&mut self) -> Result<(), Failure<Self>>;
}

/// The error of a side's engine.
type Failure<S> = <<S as StepLoop>::Engine as Engine>::Error;

struct Coupled<'a, E: CoupledEngine> {
    engine: &'a mut E,
    link: &'a mut CouplingEndpoint<E::Tx, E::Rx>,
}

impl<E: CoupledEngine> StepLoop for Coupled<'_, E> {
    type Engine = E;
    const PEER: bool = true;
    fn engine(&mut self) -> &mut E {
        self.engine
    }
    fn exchange(&mut self, n: u64) -> Result<(), E::Error> {
        self.engine.exchange(n, self.link)
    }
    fn advance(&mut self, n: u64) -> Result<(), E::Error> {
        self.engine.advance(n, self.link)?;
        self.link.advance();
        Ok(())
    }
    fn finish(&mut self) -> Result<(), E::Error> {
        self.engine.finish(self.link)
    }
}

struct Alone<'a, E: SoloEngine>(&'a mut E);

impl<E: SoloEngine> StepLoop for Alone<'_, E> {
    type Engine = E;
    const PEER: bool = false;
    fn engine(&mut self) -> &mut E {
        self.0
    }
    fn exchange(&mut self, _: u64) -> Result<(), E::Error> {
        if interrupt::requested() {
            return Err(CouplingError::Interrupted.into());
        }
        Ok(())
    }
    fn advance(&mut self, n: u64) -> Result<(), E::Error> {
        self.0.advance(n)
    }
    fn finish(&mut self) -> Result<(), E::Error> {
        self.0.finish()
    }
}

fn steps<S: StepLoop>(
    side: &mut S,
    scene: &Scene,
    out: &Path,
    start: u64,
) -> Result<(), Failure<S>> {
    let (name, role) = (S::Engine::NAME, S::Engine::ROLE);
    let steps = scene.coupling_steps();
    let checkpoint_every = S::Engine::CHECKPOINTS
        .then(|| scene.checkpoint_every_steps())
        .flatten();
    let checkpoint_dir = out.join(CHECKPOINT_DIR);
    if start > 0 {
        // What the stopped run wrote after this step is replaced as the run gets there again.
        ckpt::remove_others(&checkpoint_dir, role, start, false);
    }
    tracing::info!(
        start,
        steps,
        particles = side.engine().status().1,
        "{} run starts",
        name
    );
    let mut progress = Progress::new(out, scene.run.end_time_s, start, steps, role);
    side.engine().begin()?;
    // The step whose checkpoint pair becomes complete with the next exchange: each side sends
    // its first message of step n only after its own checkpoint of step n is on disk. Alone,
    // a checkpoint is complete once written.
    let mut completes = (start > 0).then_some(start);
    let mut clock = LoopClock::start();
    for n in start..steps {
        if n > start && checkpoint_every.is_some_and(|e| n % e == 0) {
            clock.checkpoint(|| -> Result<(), Failure<S>> {
                let state = side.engine().checkpoint()?;
                Ok(ckpt::save(out, scene, role, n, &state)?)
            })?;
            completes = Some(n);
        }
        clock.waiting(|| side.exchange(n))?;
        if let Some(c) = completes.take() {
            ckpt::remove_others(&checkpoint_dir, role, c, true);
        }
        side.advance(n)?;
        progress.update(n + 1, side.engine().status());
    }
    side.finish()?;
    progress.write(steps, side.engine().status());
    let timing = clock.finish(side.engine().cost(), S::PEER);
    let percent = |s: f64| 100.0 * s / timing.loop_s.max(f64::MIN_POSITIVE);
    if let Some(phases) = &timing.phases {
        let shares: Vec<String> = phases
            .iter()
            .map(|p| format!("{} {:.0} %", p.name, percent(p.seconds)))
            .collect();
        tracing::info!("{} cost breakdown: {}", name, shares.join(", "));
    }
    if S::PEER {
        tracing::info!(
            busy_s = timing.busy_s,
            waiting_s = timing.waiting_s,
            "{} step loop: {:.1} s, {:.0} % own work, {:.0} % waiting for the peer",
            name,
            timing.loop_s,
            percent(timing.busy_s),
            percent(timing.waiting_s)
        );
    } else {
        tracing::info!(
            busy_s = timing.busy_s,
            "{} step loop: {:.1} s, alone (no peer to wait for)",
            name,
            timing.loop_s
        );
    }
    if let Err(e) = timing.write(out, role) {
        tracing::warn!("{}: cannot write the timing file: {e}", out.display());
    }
    Ok(())
}

/// The progress log (a line every tenth of the run) and, on the DEM side, the progress file
/// the runner's display reads ([`RunProgress`]). Both engines of a run share its output folder;
/// the DEM side writes the file as the side that knows the particles.
struct Progress {
    /// Where the progress file goes, if this side writes it.
    dir: Option<PathBuf>,
    end_time_s: f64,
    start: u64,
    steps: u64,
    log_every: u64,
    started: Instant,
    last_write_s: f64,
    warned: bool,
}

impl Progress {
    fn new(out: &Path, end_time_s: f64, start: u64, steps: u64, role: Role) -> Self {
        Self {
            dir: (role == Role::Dem).then(|| out.to_owned()),
            end_time_s,
            start,
            steps,
            log_every: (steps / 10).max(1),
            started: Instant::now(),
            last_write_s: f64::NEG_INFINITY,
            warned: false,
        }
    }

    fn update(&mut self, step: u64, status: (f64, u64)) {
        let wall_s = self.started.elapsed().as_secs_f64();
        if step.is_multiple_of(self.log_every) {
            let rate = (step - self.start) as f64 / wall_s;
            let left_s = (self.steps - step) as f64 / rate;
            tracing::info!(
                "t = {:.4e} s ({:.0} %), {rate:.0} coupling steps/s, about {left_s:.0} s left",
                status.0,
                100.0 * step as f64 / self.steps as f64
            );
        }
        if wall_s - self.last_write_s >= PROGRESS_INTERVAL_S {
            self.write(step, status);
        }
    }

    /// Writes the progress file. A failed write is logged once and otherwise ignored: the
    /// display is a convenience, never a reason to stop.
    fn write(&mut self, step: u64, (time_s, particles): (f64, u64)) {
        let Some(dir) = &self.dir else { return };
        let wall_s = self.started.elapsed().as_secs_f64();
        self.last_write_s = wall_s;
        let progress = RunProgress {
            time_s,
            end_time_s: self.end_time_s,
            step,
            steps: self.steps,
            particles,
            wall_s,
        };
        if let Err(e) = progress.write(dir) {
            if !std::mem::replace(&mut self.warned, true) {
                tracing::warn!("{}: cannot write the progress file: {e}", dir.display());
            }
        }
    }
}
