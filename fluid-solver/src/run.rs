//! The coupled run loop of the fluid engine (time master). The flow model comes from the
//! scene's `fluid.solver`: the prescribed field, or the finite-volume solver.

use crate::fv::{FiniteVolumeFlow, FvError};
use crate::output::{flux_csv_row, VtkSeries, FLUX_CSV_HEADER};
use crate::prescribed::PrescribedFlowField;
use coupling_protocol::scene::{FluidSolverKind, SceneError};
use coupling_protocol::{
    cli::EngineArgs, CouplingError, FluidEndpoint, FluidSample, Handshake, ParticleState, Role,
};
use std::io::Write;

pub const ENGINE_NAME: &str = "fluid-solver";

#[derive(Debug, thiserror::Error)]
pub enum FluidError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Coupling(#[from] CouplingError),
    #[error(transparent)]
    FiniteVolume(#[from] FvError),
    #[error("{path}: cannot write output: {source}")]
    Output {
        path: String,
        source: std::io::Error,
    },
}

/// The flow model of a run, chosen once from the scene.
enum FlowModel {
    Prescribed(PrescribedFlowField),
    FiniteVolume(Box<FiniteVolumeFlow>),
}

impl FlowModel {
    fn sample(&self, p: &ParticleState) -> FluidSample {
        match self {
            FlowModel::Prescribed(f) => f.sample(p),
            FlowModel::FiniteVolume(f) => f.sample(p),
        }
    }
}

/// Runs the fluid side of a coupled run to the end time.
pub fn run(args: &EngineArgs) -> Result<(), FluidError> {
    let scene = args.load_scene()?;
    let out_err = |source| FluidError::Output {
        path: args.out.display().to_string(),
        source,
    };
    std::fs::create_dir_all(&args.out).map_err(out_err)?;
    let path = args.out.join("fluid_timeseries.csv");
    let mut csv = std::io::BufWriter::new(std::fs::File::create(&path).map_err(out_err)?);
    writeln!(
        csv,
        "time_s,particles,momentum_to_particles_x_n_s,momentum_to_particles_y_n_s,momentum_to_particles_z_n_s"
    )
    .map_err(out_err)?;

    // Built before the handshake: a steady start may take seconds, and the peer waits for it
    // (coupling.connect_timeout_s).
    let mut model = match scene.fluid.solver {
        FluidSolverKind::PrescribedFlow => {
            FlowModel::Prescribed(PrescribedFlowField::from_scene(&scene))
        }
        FluidSolverKind::FiniteVolume => {
            FlowModel::FiniteVolume(Box::new(FiniteVolumeFlow::from_scene(&scene)?))
        }
    };
    let fv_every = scene
        .fluid
        .finite_volume
        .as_ref()
        .map_or(0, |f| f.vtk_every_steps);
    let mut fv_out = match &mut model {
        FlowModel::FiniteVolume(flow) => {
            let mut series = VtkSeries::new(&args.out.join("fluid"), "fluid").map_err(out_err)?;
            series
                .write(0, 0.0, &flow.grid, &flow.state, &flow.params)
                .map_err(out_err)?;
            let mut flux = std::io::BufWriter::new(
                std::fs::File::create(args.out.join("fluid_flux.csv")).map_err(out_err)?,
            );
            writeln!(flux, "{FLUX_CSV_HEADER}").map_err(out_err)?;
            let div = flow.transient.relative_divergence(&flow.grid, &flow.state);
            writeln!(
                flux,
                "{}",
                flux_csv_row(0, 0.0, &Default::default(), &flow.balance(), div)
            )
            .map_err(out_err)?;
            Some((series, flux))
        }
        FlowModel::Prescribed(_) => None,
    };

    let handshake = Handshake::new(Role::Fluid, &scene, ENGINE_NAME, env!("CARGO_PKG_VERSION"));
    let mut endpoint = FluidEndpoint::initialize(args.endpoint_config(&scene, handshake))?;
    let steps = scene.coupling_steps();
    let dt = scene.coupling.dt_fluid_s;
    tracing::info!(steps, dt_fluid_s = dt, solver = ?scene.fluid.solver, "fluid run starts");

    let mut particles: Vec<ParticleState> = Vec::with_capacity(scene.particles.capacity as usize);
    let mut step_loop = || -> Result<(), FluidError> {
        let mut last_substeps = 1;
        for n in 0..=steps {
            endpoint.receive(|_, records| {
                particles.clear();
                particles.extend_from_slice(records);
            })?;
            // Momentum the particles took from the fluid during the interval that just ended.
            // NOTE: two-way coupling hook. Today it is reported, not removed from the flow:
            // mapping it (and the particle volume) onto the grid is a later issue; the
            // finite-volume state already carries `source` and `eps` for it.
            let mut j = [0.0; 3];
            for p in &particles {
                for k in 0..3 {
                    j[k] += p.momentum_from_fluid_n_s[k];
                }
            }
            writeln!(
                csv,
                "{:e},{},{:e},{:e},{:e}",
                n as f64 * dt,
                particles.len(),
                j[0],
                j[1],
                j[2]
            )
            .map_err(out_err)?;
            if n == steps {
                break;
            }
            if let FlowModel::FiniteVolume(flow) = &mut model {
                let report = flow.step(dt)?;
                if report.substeps != last_substeps && report.substeps > 0 {
                    tracing::info!(
                        step = n,
                        substeps = report.substeps,
                        cfl = report.cfl,
                        viscous_number = report.viscous_number,
                        "fluid step sub-cycled for stability"
                    );
                    last_substeps = report.substeps;
                }
                let div = flow.transient.relative_divergence(&flow.grid, &flow.state);
                tracing::debug!(
                    step = n,
                    cfl = report.cfl,
                    viscous_number = report.viscous_number,
                    divergence = div,
                    "fluid step"
                );
                let (series, flux) = fv_out.as_mut().expect("finite-volume output");
                let t = (n + 1) as f64 * dt;
                writeln!(
                    flux,
                    "{}",
                    flux_csv_row(n + 1, t, &report, &flow.balance(), div)
                )
                .map_err(out_err)?;
                if fv_every > 0 && (n + 1) % fv_every == 0 {
                    series
                        .write(n + 1, t, &flow.grid, &flow.state, &flow.params)
                        .map_err(out_err)?;
                }
            }
            endpoint.send((n + 1) as f64 * dt, particles.len(), |i| {
                model.sample(&particles[i])
            })?;
            endpoint.advance();
        }
        if let Some((_, flux)) = fv_out.as_mut() {
            flux.flush().map_err(out_err)?;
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
