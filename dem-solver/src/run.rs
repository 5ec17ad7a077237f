//! The coupled run loop of the DEM engine.

use crate::checkpoint::DemCheckpoint;
use crate::observables::SceneObservables;
use crate::output::DemOutput;
use crate::simulation::{DemSimulation, NumericalError};
use cfddem_scene::SceneError;
use coupling_protocol::{CouplingError, DemEndpoint, Handshake, ParticleState, Role};
use engine_kit::checkpoint::{self as ckpt, CheckpointError, CHECKPOINT_DIR};
use engine_kit::cli::EngineArgs;
use engine_kit::progress::{RunProgress, PROGRESS_INTERVAL_S};

pub const ENGINE_NAME: &str = "dem-solver";

#[derive(Debug, thiserror::Error)]
pub enum DemError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// Boxed: the coupling's error is large, and every `Result` of the run loop carries it.
    #[error(transparent)]
    Coupling(Box<CouplingError>),
    #[error("{path}: cannot write output: {source}")]
    Output {
        path: String,
        source: std::io::Error,
    },
    #[error(transparent)]
    Numerical(#[from] NumericalError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error("{path}: the checkpoint does not fit this scene: {reason}")]
    Restore { path: String, reason: String },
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
    let out_err = |source| DemError::Output {
        path: args.out.display().to_string(),
        source,
    };
    // --resume: the state of step `start`, and where the outputs stood then.
    let (start, resumed) = match &args.resume {
        Some(path) => {
            let (step, state): (u64, DemCheckpoint) = ckpt::load(path, &scene, Role::Dem)?;
            (step, Some(state))
        }
        None => (0, None),
    };
    let observables = SceneObservables::from_scene(&scene);
    let mut output = match &resumed {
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
    let handshake = Handshake::new(
        Role::Dem,
        &scene.case_terms(),
        ENGINE_NAME,
        env!("CARGO_PKG_VERSION"),
    );
    let mut endpoint = DemEndpoint::initialize(args.endpoint_config(&scene, handshake))?;
    endpoint.resume_at(start);
    let checkpoint_dir = args.out.join(CHECKPOINT_DIR);
    if start > 0 {
        // What the stopped run wrote after this step is replaced as the run gets there again.
        ckpt::remove_others(&checkpoint_dir, Role::Dem, start, false);
    }
    let checkpoint_every = scene.checkpoint_every_steps();
    let steps = scene.coupling_steps();
    let every = scene.output_every_steps();
    tracing::info!(
        particles = sim.state.particles.len(),
        steps,
        "DEM run starts"
    );
    let progress_every = (steps / 10).max(1);
    // The runner's progress display reads this file (engine_kit::progress).
    let mut progress = ProgressFile::new(&args.out, scene.run.end_time_s, steps);
    let started = std::time::Instant::now();

    let result = (|| -> Result<(), DemError> {
        if start == 0 {
            output.write(&sim, true).map_err(out_err)?;
        }
        let snapshot_every = scene.snapshot_every_steps();
        // The step whose checkpoint pair becomes complete with the next receive.
        let mut completes = (start > 0).then_some(start);
        for n in start..steps {
            if n > start && checkpoint_every.is_some_and(|e| n % e == 0) {
                let state =
                    DemCheckpoint::new(sim.checkpoint().clone(), output.marks().map_err(out_err)?);
                ckpt::save(&args.out, &scene, Role::Dem, n, &state)?;
                completes = Some(n);
            }
            let sent = send_particles(&mut endpoint, &mut sim)?;
            endpoint.receive(|header, samples| {
                let p = &sim.state.particles;
                if samples.len() != sent || samples.iter().zip(&p.id).any(|(s, id)| s.id != *id) {
                    return Err(DemError::FluidMismatch {
                        step: header.step,
                        expected: p.len(),
                        found: samples.len(),
                    });
                }
                sim.set_fluid(samples);
                Ok(())
            })??;
            // The fluid answers step n only after writing its checkpoint of step n: the pair
            // is complete, the older ones can go.
            if let Some(c) = completes.take() {
                ckpt::remove_others(&checkpoint_dir, Role::Dem, c, true);
            }
            sim.advance_interval(n)?;
            endpoint.advance();
            progress.update(n + 1, &sim);
            if (n + 1) % progress_every == 0 {
                let rate = (n + 1 - start) as f64 / started.elapsed().as_secs_f64();
                let left_s = (steps - n - 1) as f64 / rate;
                tracing::info!(
                    "t = {:.4e} s ({:.0} %), {rate:.0} coupling steps/s, about {left_s:.0} s left",
                    sim.state.time_s,
                    100.0 * (n + 1) as f64 / steps as f64
                );
            }
            if (n + 1) % every == 0 || n + 1 == steps {
                output
                    .write(&sim, (n + 1) % snapshot_every == 0 || n + 1 == steps)
                    .map_err(out_err)?;
            }
        }
        send_particles(&mut endpoint, &mut sim)?;
        output.write_final(&sim).map_err(out_err)?;
        output.flush().map_err(out_err)?;
        progress.write(steps, &sim);
        Ok(())
    })();
    match result {
        Ok(()) => {
            endpoint.finalize()?;
            tracing::info!(time_s = sim.state.time_s, "DEM run finished");
            Ok(())
        }
        Err(e) => {
            let _ = output.flush();
            endpoint.abort(&format!("{ENGINE_NAME}: {e}"));
            Err(e)
        }
    }
}

/// Writes `OUT/progress` at most every `PROGRESS_INTERVAL_S` of wall time. A failed write is
/// logged once and otherwise ignored: the display is a convenience, never a reason to stop.
struct ProgressFile {
    dir: std::path::PathBuf,
    end_time_s: f64,
    steps: u64,
    started: std::time::Instant,
    last_write_s: f64,
    warned: bool,
}

impl ProgressFile {
    fn new(dir: &std::path::Path, end_time_s: f64, steps: u64) -> Self {
        Self {
            dir: dir.to_owned(),
            end_time_s,
            steps,
            started: std::time::Instant::now(),
            last_write_s: f64::NEG_INFINITY,
            warned: false,
        }
    }

    fn update(&mut self, step: u64, sim: &DemSimulation) {
        if self.started.elapsed().as_secs_f64() - self.last_write_s >= PROGRESS_INTERVAL_S {
            self.write(step, sim);
        }
    }

    fn write(&mut self, step: u64, sim: &DemSimulation) {
        let wall_s = self.started.elapsed().as_secs_f64();
        self.last_write_s = wall_s;
        let progress = RunProgress {
            time_s: sim.state.time_s,
            end_time_s: self.end_time_s,
            step,
            steps: self.steps,
            particles: sim.state.particles.len() as u64,
            wall_s,
        };
        if let Err(e) = progress.write(&self.dir) {
            if !std::mem::replace(&mut self.warned, true) {
                tracing::warn!(
                    "{}: cannot write the progress file: {e}",
                    self.dir.display()
                );
            }
        }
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
