//! The run loop of the DEM engine: coupled to a fluid engine, or alone for a dry scene (no
//! `[fluid]`: no peer, no drag, no buoyancy; docs/DEM.md, "A dry run").

use crate::checkpoint::DemCheckpoint;
use crate::observables::SceneObservables;
use crate::output::DemOutput;
use crate::simulation::{DemSimulation, NumericalError};
use cfddem_scene::SceneError;
use coupling_protocol::{CouplingError, DemEndpoint, FluidSample, ParticleState, Role};
use engine_kit::checkpoint::{self as ckpt, CheckpointError};
use engine_kit::cli::EngineArgs;
use engine_kit::drive::{drive, drive_alone, CoupledEngine, Engine, SoloEngine};
use engine_kit::output::{lock_folder, OutputError};
use engine_kit::timing::EngineCost;
use std::path::PathBuf;

pub const ENGINE_NAME: &str = "dem-solver";

#[derive(Debug, thiserror::Error)]
pub enum DemError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// Boxed: the coupling's error is large, and every `Result` of the run loop carries it.
    #[error(transparent)]
    Coupling(Box<CouplingError>),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error(transparent)]
    Numerical(#[from] NumericalError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("{path}: the checkpoint does not fit this scene: {reason}")]
    Restore { path: String, reason: String },
    #[error("{flag}: the scene has no [fluid] section, so the DEM runs alone and exchanges no messages to {what}")]
    Alone {
        flag: &'static str,
        what: &'static str,
    },
    #[error("fluid message of step {step} has {found} samples for {expected} particles, or ids out of order")]
    FluidMismatch {
        step: u64,
        expected: usize,
        found: usize,
    },
}

impl From<CouplingError> for DemError {
    fn from(e: CouplingError) -> Self {
        DemError::Coupling(Box::new(e))
    }
}

/// Runs the DEM side of a coupled run to the end time.
pub fn run(args: &EngineArgs) -> Result<(), DemError> {
    let scene = args.load_scene()?;
    if scene.is_dry() {
        if args.record.is_some() {
            return Err(DemError::Alone {
                flag: "--record",
                what: "record",
            });
        }
        if args.replay.is_some() {
            return Err(DemError::Alone {
                flag: "--replay",
                what: "replay",
            });
        }
    }
    // Held to the end of the run: a second DEM engine on this folder is refused.
    let _lock = lock_folder(&args.out, "dem")?;
    let out_err = OutputError::at(&args.out);
    // --resume: the state of step `start`, and where the outputs stood then.
    let (start, resumed) = match &args.resume {
        Some(path) => {
            let (step, state): (u64, DemCheckpoint) = ckpt::load(path, &scene, Role::Dem)?;
            (step, Some(state))
        }
        None => (0, None),
    };
    let observables = SceneObservables::from_scene(&scene);
    let output = match &resumed {
        Some(c) => DemOutput::resume(&args.out, &c.output, observables),
        None => DemOutput::create(&args.out, observables),
    }
    .map_err(out_err)?;
    let mut sim = DemSimulation::from_scene(&scene)?;
    if let Some(c) = resumed {
        sim.restore(c.state).map_err(|reason| DemError::Restore {
            path: args.resume.as_ref().expect("resumed").display().to_string(),
            reason,
        })?;
    }
    let mut engine = DemEngine {
        sim,
        output,
        out: args.out.clone(),
        start,
        steps: scene.coupling_steps(),
        output_every: scene.output_every_steps(),
        snapshot_every: scene.snapshot_every_steps(),
    };
    if scene.is_dry() {
        drive_alone(&mut engine, args, &scene, start)
    } else {
        drive(&mut engine, args, &scene, start)
    }
}

/// The DEM solver's side of the coupled step loop ([`engine_kit::drive`]).
struct DemEngine {
    sim: DemSimulation,
    output: DemOutput,
    /// The output folder, for error messages.
    out: PathBuf,
    start: u64,
    steps: u64,
    output_every: u64,
    snapshot_every: u64,
}

impl DemEngine {
    /// The interval of step `n`, and the outputs due at its end.
    fn step(&mut self, n: u64) -> Result<(), DemError> {
        self.sim.advance_interval(n)?;
        let done = n + 1;
        if done.is_multiple_of(self.output_every) || done == self.steps {
            let t0 = std::time::Instant::now();
            let snapshot = done.is_multiple_of(self.snapshot_every) || done == self.steps;
            self.output
                .write(&self.sim, snapshot)
                .map_err(OutputError::at(&self.out))?;
            self.sim.add_output_time(t0.elapsed());
        }
        Ok(())
    }

    fn write_end(&mut self) -> Result<(), DemError> {
        self.output
            .write_final(&self.sim)
            .map_err(OutputError::at(&self.out))?;
        Ok(self.output.flush().map_err(OutputError::at(&self.out))?)
    }
}

impl Engine for DemEngine {
    type Error = DemError;
    type Checkpoint = DemCheckpoint;
    const NAME: &'static str = ENGINE_NAME;
    const ROLE: Role = Role::Dem;
    const CHECKPOINTS: bool = true;

    /// The outputs of the start (not of a resumed run's: they are there).
    fn begin(&mut self) -> Result<(), DemError> {
        if self.start == 0 {
            self.output
                .write(&self.sim, true)
                .map_err(OutputError::at(&self.out))?;
        }
        Ok(())
    }

    fn checkpoint(&mut self) -> Result<DemCheckpoint, DemError> {
        let marks = self.output.marks().map_err(OutputError::at(&self.out))?;
        Ok(DemCheckpoint::new(self.sim.checkpoint().clone(), marks))
    }

    fn salvage(&mut self) {
        let _ = self.output.flush();
    }

    fn status(&self) -> (f64, u64) {
        (self.sim.state.time_s, self.sim.state.particles.len() as u64)
    }

    fn cost(&self) -> Option<EngineCost> {
        Some(self.sim.cost().report())
    }
}

impl CoupledEngine for DemEngine {
    type Tx = ParticleState;
    type Rx = FluidSample;
    const VERSION: &'static str = env!("CARGO_PKG_VERSION");

    fn exchange(&mut self, _: u64, link: &mut DemEndpoint) -> Result<(), DemError> {
        let sim = &mut self.sim;
        let sent = send_particles(link, sim)?;
        link.receive(|header, samples| {
            let p = &sim.state.particles;
            if samples.len() != sent || samples.iter().zip(&p.id).any(|(s, id)| s.id != *id) {
                return Err(DemError::FluidMismatch {
                    step: header.step,
                    expected: p.len(),
                    found: samples.len(),
                });
            }
            sim.set_fluid(samples);
            sim.check_drag_step()?;
            Ok(())
        })?
    }

    fn advance(&mut self, n: u64, _: &mut DemEndpoint) -> Result<(), DemError> {
        self.step(n)
    }

    fn finish(&mut self, link: &mut DemEndpoint) -> Result<(), DemError> {
        send_particles(link, &mut self.sim)?;
        self.write_end()
    }
}

/// The DEM alone (a dry scene): the same steps and outputs, no messages.
impl SoloEngine for DemEngine {
    fn advance(&mut self, n: u64) -> Result<(), DemError> {
        self.step(n)?;
        // The particles that left through the outlet are kept only to be reported to a fluid.
        self.sim.state.departed.clear();
        Ok(())
    }

    fn finish(&mut self) -> Result<(), DemError> {
        self.write_end()
    }
}

/// Sends the particles, then those that left through the outlet during the interval (radius 0:
/// they carry only the momentum they took from the fluid, for the fluid's balance). Returns
/// the number of records sent; the fluid answers each, and the answers beyond the particles
/// are dropped.
fn send_particles(endpoint: &mut DemEndpoint, sim: &mut DemSimulation) -> Result<usize, DemError> {
    let p = &sim.state.particles;
    let (live, departed) = (p.len(), &sim.state.departed);
    let sent = live + departed.len();
    endpoint.send(sim.state.time_s, sent, |i| match i.checked_sub(live) {
        Some(d) => ParticleState {
            id: departed[d].id,
            position_m: departed[d].position.into(),
            velocity_m_s: departed[d].velocity.into(),
            radius_m: 0.0,
            momentum_from_fluid_n_s: departed[d].momentum_from_fluid.into(),
        },
        None => live_record(p, i),
    })?;
    sim.state.departed.clear();
    Ok(sent)
}

fn live_record(p: &crate::particles::ParticleSet, i: usize) -> ParticleState {
    ParticleState {
        id: p.id[i],
        position_m: p.position[i].into(),
        velocity_m_s: p.velocity[i].into(),
        radius_m: p.radius[i],
        momentum_from_fluid_n_s: p.momentum_from_fluid[i].into(),
    }
}
