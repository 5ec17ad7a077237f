//! The coupling endpoint: what solver code calls, in the preCICE style
//! `initialize / send / receive / advance / finalize`. It hides iceoryx2, the recorder and the
//! replayer behind one type, and checks the step index of every message.
//!
//! One coupling step n -> n+1 (sequential scheme):
//! DEM sends `Particles(n)`; fluid receives it, advances and sends `Fluid(n+1)`; DEM receives
//! it, runs its substeps, and both `advance()` to n+1. After the last step the DEM sends
//! `Particles(N)`, the fluid receives it and sends `Stop`, which the DEM's `finalize` awaits.

use crate::handshake::{Handshake, HandshakeRefusal, Role};
use crate::messages::{ControlKind, ControlMessage, FluidSample, ParticleState, StepHeader};
use crate::pace::{Pace, WaitMode, CONTENDED_YIELD};
use crate::ports::{transport, Ipc, Ports};
use crate::record::{
    compare_records, Divergence, ExchangeRecorder, Frame, FramedRecord, Recording, RecordingError,
    Tolerance,
};
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2_bb_posix::file_descriptor_set::{
    FileDescriptorSet, FileDescriptorSetWaitError, FileEvent,
};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// How long one blocking wait lasts before the endpoint checks peer liveness and signals.
const LIVENESS_INTERVAL: Duration = Duration::from_millis(100);
/// The longest stretch a wait polls before it checks for the peer's stop, a signal and the
/// timeout again.
const POLLING_SLICE: Duration = Duration::from_millis(1);
/// Poll interval while waiting for the peer's handshake (before events are connected).
const HANDSHAKE_POLL: Duration = Duration::from_millis(10);

/// DEM side: sends particle states, receives fluid samples.
pub type DemEndpoint = CouplingEndpoint<ParticleState, FluidSample>;
/// Fluid side: sends fluid samples, receives particle states.
pub type FluidEndpoint = CouplingEndpoint<FluidSample, ParticleState>;

/// Everything the endpoint needs to start.
#[derive(Debug, Clone)]
pub struct EndpointConfig {
    /// Namespaces every iceoryx2 resource of the run: `[A-Za-z0-9-]`, 1-40 characters.
    pub run_id: String,
    /// This engine's handshake (its role is taken from it).
    pub handshake: Handshake,
    /// Longest wait for any one message from the peer.
    pub timeout: Duration,
    /// Longest wait for the peer's handshake.
    pub connect_timeout: Duration,
    /// What to change when the peer is running but has not shaken hands when
    /// `connect_timeout` ends (it is still setting up), e.g. "raise coupling.connect_timeout_s".
    pub slow_setup_advice: String,
    /// Record every exchanged message to this file.
    pub record: Option<PathBuf>,
    /// Run against a recording instead of a live peer.
    pub replay: Option<(PathBuf, Tolerance)>,
}

#[derive(Debug, thiserror::Error)]
pub enum CouplingError {
    #[error("invalid run id {0:?}: use 1-40 characters from A-Z a-z 0-9 -")]
    BadRunId(String),
    #[error("invalid {env} value {0:?}: use paced (the default) or block", env = crate::pace::WAIT_ENV)]
    BadWaitMode(String),
    #[error("run id {run_id}: {} belongs to another user (uid {owner}), who could stop or read this run; use another --run-id, and remove the file if it is stale", path.display())]
    ForeignFile {
        run_id: String,
        path: PathBuf,
        owner: u32,
    },
    #[error("shared-memory transport: {what}: {detail}")]
    Transport { what: String, detail: String },
    #[error(transparent)]
    Refused(#[from] HandshakeRefusal),
    #[error("peer {peer} did not shake hands within {waited_s:.1} s (is its engine running with the same --run-id?)")]
    NoPeer { peer: Role, waited_s: f64 },
    #[error("peer {peer} is running but still setting up: no handshake within {waited_s:.1} s; {advice}")]
    PeerSettingUp {
        peer: Role,
        waited_s: f64,
        advice: String,
    },
    #[error("peer {peer} sent nothing for {waited_s:.1} s while this engine waited for {waiting_for} (raise coupling.timeout_s if its steps are this slow)")]
    PeerTimeout {
        peer: String,
        waited_s: f64,
        waiting_for: String,
    },
    #[error("peer {peer} died (its process ended without shutting down); its shared memory was cleaned up")]
    PeerDied { peer: String },
    #[error("peer {peer} left the run without a stop message")]
    PeerGone { peer: String },
    #[error("peer {peer} aborted at step {step}: {reason}")]
    PeerAborted {
        peer: String,
        step: u64,
        reason: String,
    },
    #[error(
        "{message} from peer {peer} has step {found} but step {expected} was expected ({kind})"
    )]
    StepMismatch {
        peer: String,
        message: String,
        expected: u64,
        found: u64,
        kind: &'static str,
    },
    #[error("protocol violation: {0}")]
    Protocol(String),
    #[error("{len} records exceed the particle capacity {capacity} agreed in the handshake (raise particles.capacity)")]
    CapacityExceeded { len: usize, capacity: u64 },
    #[error("peer {peer} stopped the run while this engine waited for {waiting_for}")]
    UnexpectedStop { peer: String, waiting_for: String },
    #[error("interrupted by a termination signal")]
    Interrupted,
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error("replay diverged from the recording at {0}")]
    ReplayDiverged(Box<Divergence>),
    #[error("replay: {0}")]
    Replay(String),
}

/// Steps of the messages this role sends and receives, relative to the current step n.
fn step_offsets(role: Role) -> (u64, u64) {
    match role {
        Role::Dem => (0, 1),
        Role::Fluid => (1, 0),
    }
}

pub use crate::ports::{resource_prefix, run_config};

pub struct CouplingEndpoint<Tx: FramedRecord, Rx: FramedRecord> {
    role: Role,
    own: Handshake,
    peer: Handshake,
    step: u64,
    link: Link<Tx, Rx>,
    recorder: Option<ExchangeRecorder>,
    scratch: Vec<Tx>,
    /// Time spent waking the peer after each send ([`Self::notify_time`]).
    notifying: Duration,
}

enum Link<Tx: FramedRecord, Rx: FramedRecord> {
    Live(Box<LiveLink<Tx, Rx>>),
    Replay(ReplayLink),
}

impl<Tx: FramedRecord, Rx: FramedRecord> CouplingEndpoint<Tx, Rx> {
    /// Connects to the peer (or opens the recording), exchanges and checks handshakes.
    pub fn initialize(config: EndpointConfig) -> Result<Self, CouplingError> {
        Self::open(config)?.connect()
    }

    /// Opens this engine's ports without shaking hands, so that an engine with a long set-up
    /// is seen running by its peer meanwhile (see [`OpenEndpoint`]).
    pub fn open(config: EndpointConfig) -> Result<OpenEndpoint<Tx, Rx>, CouplingError> {
        let role = Role::from_u32(config.handshake.role).expect("handshakes are built from a Role");
        let live = match &config.replay {
            None => Some(LiveLink::<Tx, Rx>::open(&config, role)?),
            Some(_) => None,
        };
        Ok(OpenEndpoint { config, role, live })
    }
}

/// An endpoint whose ports (and iceoryx2 node) exist but which has not sent its handshake.
/// An engine opens it before a long set-up (the fluid's grid): a peer whose handshake wait ends
/// meanwhile sees this engine's node alive and says it is still setting up, not that it is
/// missing (`CouplingError::PeerSettingUp`).
pub struct OpenEndpoint<Tx: FramedRecord, Rx: FramedRecord> {
    config: EndpointConfig,
    role: Role,
    /// `None` for a replay: there is no peer to see it.
    live: Option<LiveLink<Tx, Rx>>,
}

impl<Tx: FramedRecord, Rx: FramedRecord> OpenEndpoint<Tx, Rx> {
    /// Exchanges and checks handshakes with the peer (or the recording).
    pub fn connect(self) -> Result<CouplingEndpoint<Tx, Rx>, CouplingError> {
        let Self { config, role, live } = self;
        let own = config.handshake;
        let (link, peer) = match (live, &config.replay) {
            (Some(mut live), _) => {
                let peer = live.shake_hands(&own, config.connect_timeout)?;
                (Link::Live(Box::new(live)), peer)
            }
            (None, None) => unreachable!("an endpoint without a replay is live"),
            (None, Some((path, tolerance))) => {
                let replay = ReplayLink::open(path, *tolerance)?;
                let recorded_own = replay.recording.handshake(role).copied().ok_or_else(|| {
                    CouplingError::Replay(format!("{} holds no {role} handshake", path.display()))
                })?;
                let peer = replay
                    .recording
                    .handshake(role.peer())
                    .copied()
                    .ok_or_else(|| {
                        CouplingError::Replay(format!(
                            "{} holds no {} handshake",
                            path.display(),
                            role.peer()
                        ))
                    })?;
                let differences = own.differences("this engine", &recorded_own, "the recording");
                if !differences.is_empty() {
                    return Err(CouplingError::Replay(format!(
                        "{} was recorded with another scene: {}",
                        path.display(),
                        differences.join("; ")
                    )));
                }
                (Link::Replay(replay), peer)
            }
        };
        let check = own.check_peer(&peer);
        if let (Err(refusal), Link::Live(live)) = (&check, &link) {
            live.send_control(ControlKind::Abort, 0, &refusal.to_string());
        }
        check?;
        let mut recorder = match &config.record {
            Some(path) => Some(ExchangeRecorder::create(path)?),
            None => None,
        };
        if let Some(rec) = recorder.as_mut() {
            let (fluid, dem) = if role == Role::Fluid {
                (own, peer)
            } else {
                (peer, own)
            };
            rec.write(&Frame::Handshake(fluid))?;
            rec.write(&Frame::Handshake(dem))?;
        }
        tracing::info!(peer = %peer.describe(), "coupled");
        Ok(CouplingEndpoint {
            role,
            own,
            peer,
            step: 0,
            link,
            recorder,
            scratch: Vec::new(),
            notifying: Duration::ZERO,
        })
    }

    /// The set-up failed before the handshake: tells a waiting peer why.
    pub fn abort(self, reason: &str) {
        if let Some(live) = &self.live {
            live.send_control(ControlKind::Abort, 0, reason);
        }
    }
}

impl<Tx: FramedRecord, Rx: FramedRecord> CouplingEndpoint<Tx, Rx> {
    pub fn peer(&self) -> &Handshake {
        &self.peer
    }

    /// The current coupling step n.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// Wall time spent so far in waking the peer after each send. The peer's wake-up can take
    /// this engine's core until the scheduler moves one of the two (docs/BENCHMARKS.md, "The
    /// fluid's send"), so this is time the sender waited for its peer, not its own work.
    pub fn notify_time(&self) -> Duration {
        self.notifying
    }

    /// Sends this role's message of the current step: `len` records, the i-th written in place
    /// by `fill(i)`.
    pub fn send(
        &mut self,
        time_s: f64,
        len: usize,
        fill: impl FnMut(usize) -> Tx,
    ) -> Result<(), CouplingError> {
        if len as u64 > self.own.particle_capacity {
            return Err(CouplingError::CapacityExceeded {
                len,
                capacity: self.own.particle_capacity,
            });
        }
        let header = StepHeader {
            step: self.step + step_offsets(self.role).0,
            time_s,
        };
        let keep = self.recorder.is_some() || matches!(self.link, Link::Replay(_));
        match &mut self.link {
            Link::Live(live) => {
                self.notifying +=
                    live.send_data(header, len, fill, keep.then_some(&mut self.scratch))?
            }
            Link::Replay(_) => {
                self.scratch.clear();
                self.scratch.extend((0..len).map(fill));
            }
        }
        if let Link::Replay(replay) = &mut self.link {
            replay.expect_sent(header, &self.scratch)?;
        }
        if let Some(rec) = self.recorder.as_mut() {
            rec.write(&Tx::frame(
                header.step,
                header.time_s,
                std::mem::take(&mut self.scratch),
            ))?;
        }
        Ok(())
    }

    /// Waits for the peer's message of the current step and hands it to `read` in place.
    pub fn receive<T>(
        &mut self,
        read: impl FnOnce(&StepHeader, &[Rx]) -> T,
    ) -> Result<T, CouplingError> {
        let expected = self.step + step_offsets(self.role).1;
        let peer = self.peer.describe();
        let dt = self.own.dt_fluid_s;
        let check_time = |header: &StepHeader| -> Result<(), CouplingError> {
            let t = header.step as f64 * dt;
            if (header.time_s - t).abs() <= 1e-9 * dt {
                Ok(())
            } else {
                Err(CouplingError::Protocol(format!(
                    "{:?} step {} from peer {peer} is stamped t = {:e} s, not step * dt_fluid_s = {t:e} s",
                    Rx::MESSAGE, header.step, header.time_s
                )))
            }
        };
        let check = |found: u64| -> Result<(), CouplingError> {
            if found == expected {
                return Ok(());
            }
            let kind = if found < expected {
                "a repeat of an old step"
            } else if found == expected + 1 {
                "a step from the future"
            } else {
                "a gap in the steps"
            };
            Err(CouplingError::StepMismatch {
                peer: peer.clone(),
                message: format!("{:?}", Rx::MESSAGE),
                expected,
                found,
                kind,
            })
        };
        let recorder = self.recorder.as_mut();
        match &mut self.link {
            Link::Live(live) => {
                let waiting_for = format!("{} step {expected}", Rx::MESSAGE);
                let sample = match live.wait_for(&peer, &waiting_for, |l| {
                    l.ports.data_sub.receive().map_err(transport("receive"))
                })? {
                    Waited::Got(sample) => sample,
                    Waited::Stopped => {
                        return Err(CouplingError::UnexpectedStop { peer, waiting_for })
                    }
                };
                let header = *sample.user_header();
                check(header.step)?;
                check_time(&header)?;
                if let Some(rec) = recorder {
                    rec.write(&Rx::frame(
                        header.step,
                        header.time_s,
                        sample.payload().to_vec(),
                    ))?;
                }
                Ok(read(&header, sample.payload()))
            }
            Link::Replay(replay) => {
                let (step, time_s, records) = replay.next_received::<Rx>()?;
                check(step)?;
                let header = StepHeader { step, time_s };
                check_time(&header)?;
                if let Some(rec) = recorder {
                    rec.write(&Rx::frame(step, time_s, records.to_vec()))?;
                }
                Ok(read(&header, records))
            }
        }
    }

    /// Continues a run from a checkpoint of coupling step `step` (`--resume`): the next messages
    /// are those of that step. The peer must resume from the same step; the step check of the
    /// first message catches one that does not.
    pub fn resume_at(&mut self, step: u64) {
        self.step = step;
    }

    /// Moves on to the next coupling step.
    pub fn advance(&mut self) {
        self.step += 1;
    }

    /// Ends the run in order: the fluid (time master) sends `Stop`, the DEM waits for it.
    pub fn finalize(mut self) -> Result<(), CouplingError> {
        let step = self.step;
        let peer = self.peer.describe();
        match (&mut self.link, self.role) {
            (Link::Live(live), Role::Fluid) => live.send_control(ControlKind::Stop, step, ""),
            (Link::Live(live), Role::Dem) => {
                match live.wait_for(&peer, "the stop message", |_| Ok(None::<()>))? {
                    Waited::Stopped => {}
                    Waited::Got(()) => unreachable!("the poll never yields"),
                }
            }
            (Link::Replay(replay), _) => replay.expect_stop()?,
        }
        if let Some(rec) = self.recorder.take() {
            rec_control(rec, Role::Fluid, step)?;
        }
        Ok(())
    }

    /// Tells the peer this engine gives up, and keeps what was recorded.
    pub fn abort(mut self, reason: &str) {
        if let Link::Live(live) = &self.link {
            live.send_control(ControlKind::Abort, self.step, reason);
        }
        if let Some(mut rec) = self.recorder.take() {
            let frame = Frame::Control {
                from: self.role,
                kind: ControlKind::Abort,
                step: self.step,
                reason: reason.to_owned(),
            };
            let _ = rec.write(&frame).and_then(|()| rec.finish());
        }
    }
}

fn rec_control(mut rec: ExchangeRecorder, from: Role, step: u64) -> Result<(), CouplingError> {
    rec.write(&Frame::Control {
        from,
        kind: ControlKind::Stop,
        step,
        reason: String::new(),
    })?;
    rec.finish()?;
    Ok(())
}

/// The live link over iceoryx2 shared memory.
struct LiveLink<Tx: FramedRecord, Rx: FramedRecord> {
    ports: Ports<Tx, Rx>,
    role: Role,
    timeout: Duration,
    slow_setup_advice: String,
    /// When a wait for the peer's data polls (pace.rs).
    pace: Pace,
}

impl<Tx: FramedRecord, Rx: FramedRecord> LiveLink<Tx, Rx> {
    fn open(config: &EndpointConfig, role: Role) -> Result<Self, CouplingError> {
        let capacity = config.handshake.particle_capacity as usize;
        let mode = WaitMode::from_env().map_err(CouplingError::BadWaitMode)?;
        Ok(Self {
            ports: Ports::open(&config.run_id, role, capacity)?,
            role,
            timeout: config.timeout,
            slow_setup_advice: config.slow_setup_advice.clone(),
            pace: Pace::new(mode),
        })
    }

    /// Publishes our handshake (kept as history for a late subscriber) and waits for the
    /// peer's. Every port exists before our handshake goes out, so once the peer has seen it,
    /// nothing it sends can be lost.
    fn shake_hands(
        &mut self,
        own: &Handshake,
        timeout: Duration,
    ) -> Result<Handshake, CouplingError> {
        self.ports
            .hs_pub
            .send_copy(*own)
            .map_err(transport("send the handshake"))?;
        let start = Instant::now();
        loop {
            // Our handshake (kept as history) reaches a subscriber that arrived after the send
            // only when our publisher looks for new connections.
            self.ports
                .hs_pub
                .update_connections()
                .map_err(transport("connect the handshake"))?;
            if let Some(sample) = self
                .ports
                .hs_sub
                .receive()
                .map_err(transport("receive the handshake"))?
            {
                let peer = *sample.payload();
                // The peer created all its ports before it sent this: one more look for new
                // connections is sure to find its handshake subscriber.
                self.ports
                    .hs_pub
                    .update_connections()
                    .map_err(transport("connect the handshake"))?;
                return Ok(peer);
            }
            self.check_control(&self.role.peer().to_string())?;
            self.check_interrupt()?;
            if start.elapsed() > timeout {
                let (peer, waited_s) = (self.role.peer(), start.elapsed().as_secs_f64());
                // A peer whose node is alive is running in this run, but not ready yet.
                return Err(if self.peer_node_alive()? {
                    CouplingError::PeerSettingUp {
                        peer,
                        waited_s,
                        advice: self.slow_setup_advice.clone(),
                    }
                } else {
                    CouplingError::NoPeer { peer, waited_s }
                });
            }
            std::thread::sleep(HANDSHAKE_POLL);
        }
    }

    fn send_data(
        &mut self,
        header: StepHeader,
        len: usize,
        fill: impl FnMut(usize) -> Tx,
        keep: Option<&mut Vec<Tx>>,
    ) -> Result<Duration, CouplingError> {
        let mut sample = self
            .ports
            .data_pub
            .loan_slice_uninit(len)
            .map_err(transport("loan a sample"))?;
        *sample.user_header_mut() = header;
        let sample = sample.write_from_fn(fill);
        if let Some(keep) = keep {
            keep.clear();
            keep.extend_from_slice(sample.payload());
        }
        sample.send().map_err(transport("send"))?;
        let t0 = Instant::now();
        self.ports
            .notifier
            .notify()
            .map_err(transport("notify the peer"))?;
        Ok(t0.elapsed())
    }

    fn send_control(&self, kind: ControlKind, step: u64, reason: &str) {
        if self
            .ports
            .ctrl_pub
            .send_copy(ControlMessage::new(kind, step, reason))
            .is_ok()
        {
            let _ = self.ports.notifier.notify();
        }
    }

    /// An abort from the peer ends the wait with its reason; a stop ends it cleanly.
    fn check_control(&self, peer: &str) -> Result<bool, CouplingError> {
        match self
            .ports
            .ctrl_sub
            .receive()
            .map_err(transport("receive control"))?
        {
            None => Ok(false),
            Some(msg) => match msg.payload().kind() {
                Some(ControlKind::Stop) => Ok(true),
                Some(ControlKind::Abort) => Err(CouplingError::PeerAborted {
                    peer: peer.to_owned(),
                    step: msg.payload().step,
                    reason: crate::messages::shown_reason(&msg.payload().reason()),
                }),
                None => Err(CouplingError::Protocol(format!(
                    "peer {peer} sent a control message of unknown kind {}",
                    msg.payload().kind
                ))),
            },
        }
    }

    fn check_interrupt(&self) -> Result<(), CouplingError> {
        self.ports
            .node
            .wait(Duration::ZERO)
            .map_err(|_| CouplingError::Interrupted)
    }

    /// Dead peer: its node is cleaned up and the run ends. Vanished peer: it dropped out
    /// without the stop message.
    fn check_peer_alive(&self, peer: &str) -> Result<(), CouplingError> {
        let cleaned = self.ports.node.try_cleanup_dead_nodes();
        if cleaned.cleanups > 0 || cleaned.failed_cleanups > 0 {
            return Err(CouplingError::PeerDied {
                peer: peer.to_owned(),
            });
        }
        if self.peer_node_alive()? {
            Ok(())
        } else {
            Err(CouplingError::PeerGone {
                peer: peer.to_owned(),
            })
        }
    }

    /// Whether a live node of the peer's role exists in this run.
    fn peer_node_alive(&self) -> Result<bool, CouplingError> {
        let mut peer_alive = false;
        let peer_name = self.role.peer().as_str();
        Node::<Ipc>::list(&self.ports.config, |state| {
            if let NodeState::Alive(view) = &state {
                if view
                    .details()
                    .as_ref()
                    .is_some_and(|d| d.name().as_str() == peer_name)
                {
                    peer_alive = true;
                    return CallbackProgression::Stop;
                }
            }
            CallbackProgression::Continue
        })
        .map_err(transport("list nodes"))?;
        Ok(peer_alive)
    }

    /// Waits until `poll` yields a value, the peer stops or fails, or the timeout passes.
    /// Between polls it sleeps in the event listener, except in the window around the
    /// expected message ([`Pace`]), where it polls and yields the core in between.
    fn wait_for<T>(
        &mut self,
        peer: &str,
        waiting_for: &str,
        mut poll: impl FnMut(&mut Self) -> Result<Option<T>, CouplingError>,
    ) -> Result<Waited<T>, CouplingError> {
        let start = Instant::now();
        let mut window = self.pace.polling_window();
        loop {
            if let Some(value) = poll(self)? {
                self.pace.record(start.elapsed());
                return Ok(Waited::Got(value));
            }
            if self.check_control(peer)? {
                return Ok(Waited::Stopped);
            }
            self.check_interrupt()?;
            let waited = start.elapsed();
            if waited > LIVENESS_INTERVAL {
                self.check_peer_alive(peer)?;
            }
            if waited > self.timeout {
                return Err(CouplingError::PeerTimeout {
                    peer: peer.to_owned(),
                    waited_s: waited.as_secs_f64(),
                    waiting_for: waiting_for.to_owned(),
                });
            }
            match window {
                Some((from, _)) if waited < from => {
                    self.sleep_until_woken((from - waited).min(LIVENESS_INTERVAL))?;
                    continue;
                }
                Some((_, until)) if waited < until => {
                    // Poll until the window closes (or a slice of it has passed, for the
                    // checks above), without a sleep that would end a wake-up late.
                    let end = start + until.min(waited + POLLING_SLICE);
                    while Instant::now() < end {
                        if let Some(value) = poll(self)? {
                            self.pace.record(start.elapsed());
                            self.pace.polled_freely();
                            return Ok(Waited::Got(value));
                        }
                        let yielded = Instant::now();
                        std::thread::yield_now();
                        if yielded.elapsed() > CONTENDED_YIELD {
                            // Other work wants this core: sleep from here on.
                            self.pace.contended();
                            window = None;
                            break;
                        }
                    }
                    continue;
                }
                _ => {}
            }
            match self.ports.listener.timed_wait(|_| {}, LIVENESS_INTERVAL) {
                // A signal cut the wait short: the next round reports the interruption.
                Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                Err(e) => return Err(transport("wait for the peer")(e)),
            }
        }
    }

    /// Sleeps until the peer's wake-up event or for `timeout`, to the timer's precision, then
    /// takes the events. The listener's own timed wait cannot be used for this: its socket's
    /// receive timeout counts in kernel ticks (4 ms at 250 Hz), so a wait of 0.5 ms lasts up to
    /// a tick. `select` keeps to the microsecond.
    fn sleep_until_woken(&self, timeout: Duration) -> Result<(), CouplingError> {
        let set = FileDescriptorSet::new();
        let _attached = set
            .add(&self.ports.listener)
            .map_err(transport("watch the wake-up event"))?;
        match set.timed_wait(timeout, FileEvent::Read, |_| {}) {
            // A signal cut the sleep short: the next round reports the interruption.
            Ok(_) | Err(FileDescriptorSetWaitError::Interrupt) => {}
            Err(e) => return Err(transport("wait for the peer")(e)),
        }
        match self.ports.listener.try_wait(|_| {}) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(transport("take the wake-up events")(e)),
        }
    }
}

/// How a wait for the peer ended, when it did not fail.
enum Waited<T> {
    Got(T),
    /// The peer sent its stop message.
    Stopped,
}

/// A recording standing in for the peer.
struct ReplayLink {
    recording: Recording,
    cursor: usize,
    tolerance: Tolerance,
}

impl ReplayLink {
    fn open(path: &std::path::Path, tolerance: Tolerance) -> Result<Self, CouplingError> {
        let recording = Recording::read(path)?;
        let cursor = recording
            .frames
            .iter()
            .take_while(|f| matches!(f, Frame::Handshake(_)))
            .count();
        Ok(Self {
            recording,
            cursor,
            tolerance,
        })
    }

    /// Index of the next frame, moving the cursor past it.
    fn next(&mut self, wanted: &str) -> Result<usize, CouplingError> {
        let index = self.cursor;
        if index >= self.recording.frames.len() {
            return Err(CouplingError::Replay(format!(
                "the recording ended after {index} frames, but the engine expected {wanted}"
            )));
        }
        self.cursor += 1;
        Ok(index)
    }

    fn expect_sent<Tx: FramedRecord>(
        &mut self,
        header: StepHeader,
        sent: &[Tx],
    ) -> Result<(), CouplingError> {
        let tolerance = self.tolerance;
        let wanted = format!("{} step {} sent by this engine", Tx::MESSAGE, header.step);
        let index = self.next(&wanted)?;
        let frame = &self.recording.frames[index];
        let Some((step, time_s, recorded)) = Tx::unframe(frame) else {
            return Err(CouplingError::Replay(format!(
                "frame {index} is {}, but the engine sent {wanted}",
                frame.summary()
            )));
        };
        let diverged = |field: &str, e: String, f: String| {
            CouplingError::ReplayDiverged(Box::new(Divergence {
                frame: index,
                message: Tx::MESSAGE.to_string(),
                step: Some(step),
                particle_id: None,
                field: field.to_owned(),
                expected: e,
                found: f,
            }))
        };
        if step != header.step {
            return Err(diverged("step", step.to_string(), header.step.to_string()));
        }
        if !tolerance.agrees(time_s, header.time_s) {
            return Err(diverged(
                "time_s",
                format!("{time_s:e}"),
                format!("{:e}", header.time_s),
            ));
        }
        match compare_records(index, step, recorded, sent, tolerance) {
            Some(d) => Err(CouplingError::ReplayDiverged(Box::new(d))),
            None => Ok(()),
        }
    }

    fn next_received<Rx: FramedRecord>(&mut self) -> Result<(u64, f64, &[Rx]), CouplingError> {
        let wanted = format!("{} from the peer", Rx::MESSAGE);
        let index = self.next(&wanted)?;
        let frame = &self.recording.frames[index];
        Rx::unframe(frame).ok_or_else(|| {
            CouplingError::Replay(format!(
                "frame {index} is {}, but the engine expected {wanted}",
                frame.summary()
            ))
        })
    }

    fn expect_stop(&mut self) -> Result<(), CouplingError> {
        let index = self.next("the stop message")?;
        match &self.recording.frames[index] {
            Frame::Control {
                kind: ControlKind::Stop,
                ..
            } if index + 1 == self.recording.frames.len() => Ok(()),
            Frame::Control {
                kind: ControlKind::Stop,
                ..
            } => Err(CouplingError::Replay(format!(
                "the run ended at frame {index}, but the recording goes on for {} more frames",
                self.recording.frames.len() - index - 1
            ))),
            other => Err(CouplingError::Replay(format!(
                "frame {index} is {}, but the run ended with a stop here",
                other.summary()
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids_are_checked_and_no_prefix_starts_another() {
        assert!(run_config("case1-42-0af3").is_ok());
        for bad in ["", "a b", "a_b", "a/b", &"x".repeat(41)] {
            assert!(
                matches!(run_config(bad), Err(CouplingError::BadRunId(_))),
                "{bad:?}"
            );
        }
        // Why '_' is refused: with it, run "a" would own the files of run "a_b".
        assert!(!resource_prefix("a-b").starts_with(&resource_prefix("a")));
    }
}
