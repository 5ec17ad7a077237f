//! The coupled run loop of the fluid engine (time master).

use crate::prescribed::PrescribedFlowField;
use coupling_protocol::scene::SceneError;
use coupling_protocol::{cli::EngineArgs, CouplingError, FluidEndpoint, Handshake, ParticleState, Role};
use std::io::Write;

pub const ENGINE_NAME: &str = "fluid-solver";

#[derive(Debug, thiserror::Error)]
pub enum FluidError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Coupling(#[from] CouplingError),
    #[error("{path}: cannot write output: {source}")]
    Output { path: String, source: std::io::Error },
}

/// Runs the fluid side of a coupled run to the end time.
pub fn run(args: &EngineArgs) -> Result<(), FluidError> {
    let scene = args.load_scene()?;
    let out_err = |source| FluidError::Output { path: args.out.display().to_string(), source };
    std::fs::create_dir_all(&args.out).map_err(out_err)?;
    let path = args.out.join("fluid_timeseries.csv");
    let mut csv = std::io::BufWriter::new(std::fs::File::create(&path).map_err(out_err)?);
    writeln!(csv, "time_s,particles,momentum_to_particles_x_n_s,momentum_to_particles_y_n_s,momentum_to_particles_z_n_s")
        .map_err(out_err)?;

    let field = PrescribedFlowField::from_scene(&scene);
    let handshake = Handshake::new(Role::Fluid, &scene, ENGINE_NAME, env!("CARGO_PKG_VERSION"));
    let mut endpoint = FluidEndpoint::initialize(args.endpoint_config(&scene, handshake))?;
    let steps = scene.coupling_steps();
    let dt = scene.coupling.dt_fluid_s;
    tracing::info!(steps, dt_fluid_s = dt, "fluid run starts (prescribed flow)");

    let mut particles: Vec<ParticleState> = Vec::with_capacity(scene.particles.capacity as usize);
    let mut step_loop = || -> Result<(), FluidError> {
        for n in 0..=steps {
            endpoint.receive(|_, records| {
                particles.clear();
                particles.extend_from_slice(records);
            })?;
            // Momentum the particles took from the fluid during the interval that just ended:
            // in one-way coupling it is reported, not removed from the (prescribed) flow.
            let mut j = [0.0; 3];
            for p in &particles {
                for k in 0..3 {
                    j[k] += p.momentum_from_fluid_n_s[k];
                }
            }
            writeln!(csv, "{:e},{},{:e},{:e},{:e}", n as f64 * dt, particles.len(), j[0], j[1], j[2]).map_err(out_err)?;
            if n == steps {
                break;
            }
            endpoint.send((n + 1) as f64 * dt, particles.len(), |i| field.sample(&particles[i]))?;
            endpoint.advance();
        }
        csv.flush().map_err(out_err)
    };
    match step_loop() {
        Ok(()) => {
            endpoint.finalize()?;
            tracing::info!("fluid run finished");
            Ok(())
        }
        Err(e) => {
            endpoint.abort(&format!("{ENGINE_NAME}: {e}"));
            Err(e)
        }
    }
}
