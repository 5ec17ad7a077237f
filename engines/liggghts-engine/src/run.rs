//! The coupled run loop: the same step sequence as `dem-solver` (PROTOCOL.md 6.2), with
//! LIGGGHTS advancing the particles `coupling.substeps` steps per interval under the drag
//! received for that interval.

use crate::ffi::{self, Liggghts};
use crate::input::{self, SceneRefusal, FLUID_FORCE_FIX};
use crate::output::DemOutput;
use crate::state::ParticleArrays;
use coupling_protocol::cli::EngineArgs;
use coupling_protocol::scene::SceneError;
use coupling_protocol::{CouplingError, DemEndpoint, Handshake, ParticleState, Role};

pub const ENGINE_NAME: &str = "liggghts-engine";

#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Refused(#[from] SceneRefusal),
    #[error(transparent)]
    Coupling(#[from] CouplingError),
    #[error("{path}: cannot write output: {source}")]
    Output {
        path: String,
        source: std::io::Error,
    },
    #[error("fluid message of step {step} has {found} samples for {expected} particles, or ids out of order")]
    FluidMismatch {
        step: u64,
        expected: usize,
        found: usize,
    },
    #[error("{lost} particle(s) left the domain through a non-periodic side by t = {time_s:e} s (first: id {first}); check the walls, or reduce coupling.dt_dem_s")]
    LeftDomain {
        lost: usize,
        first: u64,
        time_s: f64,
    },
    #[error("particle {id} at {position:?} m lies outside the [domain] box, where LIGGGHTS creates no atom")]
    OutsideBox { id: u64, position: [f64; 3] },
    #[error("particle {id} has a non-finite {what} at t = {time_s:e} s; reduce coupling.dt_dem_s or check the fluid forces")]
    NonFinite {
        id: u64,
        what: &'static str,
        time_s: f64,
    },
    #[error("LIGGGHTS: {0}")]
    Liggghts(String),
}

/// Runs the DEM side of a coupled run to the end time, with LIGGGHTS doing the particle physics.
pub fn run(args: &EngineArgs) -> Result<(), EngineError> {
    let scene = args.load_scene()?;
    // Refuse what LIGGGHTS cannot do before anything starts, naming the key.
    let lig_input = input::build(&scene, &args.case)?;
    let out_err = |source| EngineError::Output {
        path: args.out.display().to_string(),
        source,
    };
    let mut output = DemOutput::create(&args.out).map_err(out_err)?;
    let log = args.out.join("log.liggghts");
    ffi::install_exit_report(&log);
    let mut lmp = Liggghts::open(&log).map_err(EngineError::Liggghts)?;
    for c in &lig_input.commands {
        lmp.command(c);
    }
    // Full set-up once (neighbour lists, forces at t = 0), before the handshake, so that a
    // LIGGGHTS failure comes before the peer waits; every interval then runs `pre no`.
    lmp.command("run 0 post no");
    let n_particles = scene.particles.positions_m.len();
    if let Err(EngineError::LeftDomain { first, .. }) = check_all_present(&lmp, n_particles, 0.0) {
        return Err(EngineError::OutsideBox {
            id: first,
            position: scene.particles.positions_m[first as usize],
        });
    }
    let mut p = ParticleArrays::default();
    p.read(&lmp);
    tracing::info!(
        particles = p.len(),
        reduced_gravity_m_s2 = ?lig_input.reduced_gravity_m_s2,
        "LIGGGHTS set up (log: {})",
        log.display()
    );

    let handshake = Handshake::new(Role::Dem, &scene, ENGINE_NAME, env!("CARGO_PKG_VERSION"));
    let mut endpoint = DemEndpoint::initialize(args.endpoint_config(&scene, handshake))?;
    let steps = scene.coupling_steps();
    let every = scene.output_every_steps();
    let dt_fluid = scene.coupling.dt_fluid_s;
    let periods = scene.domain.as_ref().map_or([None; 3], |d| d.periods());
    let run_interval = format!("run {} pre no post no", scene.coupling.substeps);
    tracing::info!(steps, "DEM run starts (LIGGGHTS)");
    let progress_every = (steps / 10).max(1);
    let started = std::time::Instant::now();
    let mut time_s = 0.0;

    let result = (|| -> Result<(), EngineError> {
        output
            .write(0.0, &p, n_particles as u64, &periods)
            .map_err(out_err)?;
        for n in 0..steps {
            send_particles(&mut endpoint, time_s, &p)?;
            let drag: Vec<[f64; 3]> = endpoint.receive(|header, samples| {
                if samples.len() != p.len() || samples.iter().zip(&p.id).any(|(s, id)| s.id != *id)
                {
                    return Err(EngineError::FluidMismatch {
                        step: header.step,
                        expected: p.len(),
                        found: samples.len(),
                    });
                }
                Ok(samples.iter().map(|s| s.drag_force_n).collect())
            })??;
            // The drag is held for the interval (coupling.drag_update = "interval"), so the
            // momentum the particle receives is exactly F dt_fluid.
            for (j, f) in p.momentum_from_fluid.iter_mut().zip(&drag) {
                *j = f.map(|fk| fk * dt_fluid);
            }
            lmp.set_fix_per_atom(FLUID_FORCE_FIX, 3, |id| drag[(id - 1) as usize])
                .map_err(EngineError::Liggghts)?;
            lmp.command(&run_interval);
            time_s = (n + 1) as f64 * dt_fluid;
            check_all_present(&lmp, n_particles, time_s)?;
            p.read(&lmp);
            if let Some((id, what)) = p.first_non_finite() {
                return Err(EngineError::NonFinite { id, what, time_s });
            }
            endpoint.advance();
            if (n + 1) % progress_every == 0 {
                let rate = (n + 1) as f64 / started.elapsed().as_secs_f64();
                let left_s = (steps - n - 1) as f64 / rate;
                tracing::info!(
                    "t = {time_s:.4e} s ({:.0} %), {rate:.0} coupling steps/s, about {left_s:.0} s left",
                    100.0 * (n + 1) as f64 / steps as f64
                );
            }
            if (n + 1) % every == 0 || n + 1 == steps {
                output
                    .write(time_s, &p, n_particles as u64, &periods)
                    .map_err(out_err)?;
            }
        }
        send_particles(&mut endpoint, time_s, &p)?;
        output.flush().map_err(out_err)?;
        Ok(())
    })();
    match result {
        Ok(()) => {
            endpoint.finalize()?;
            tracing::info!(
                time_s,
                wall_s = started.elapsed().as_secs_f64(),
                "DEM run finished (LIGGGHTS)"
            );
            Ok(())
        }
        Err(e) => {
            let _ = output.flush();
            endpoint.abort(&format!("{ENGINE_NAME}: {e}"));
            Err(e)
        }
    }
}

/// LIGGGHTS drops atoms that cross a non-periodic side (`thermo_modify lost ignore`); the
/// engine reports them instead, naming the first missing particle.
fn check_all_present(lmp: &Liggghts, expected: usize, time_s: f64) -> Result<(), EngineError> {
    let n = lmp.natoms();
    if n == expected {
        return Ok(());
    }
    let mut present = vec![false; expected];
    for id in lmp.local_ids() {
        if let Some(slot) = present.get_mut((id - 1) as usize) {
            *slot = true;
        }
    }
    let first = present.iter().position(|&here| !here).unwrap_or(0) as u64;
    Err(EngineError::LeftDomain {
        lost: expected.saturating_sub(n),
        first,
        time_s,
    })
}

fn send_particles(
    endpoint: &mut DemEndpoint,
    time_s: f64,
    p: &ParticleArrays,
) -> Result<(), CouplingError> {
    endpoint.send(time_s, p.len(), |i| ParticleState {
        id: p.id[i],
        position_m: p.position[i],
        velocity_m_s: p.velocity[i],
        radius_m: p.radius[i],
        momentum_from_fluid_n_s: p.momentum_from_fluid[i],
    })
}
