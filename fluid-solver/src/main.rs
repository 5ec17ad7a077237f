use clap::Parser;
use engine_kit::cli::{exit_code, init_logging, EngineArgs};
use std::process::ExitCode;

/// Fluid engine of the nZVI CFD-DEM co-simulation (time master of the coupling).
///
/// Receives the particle states from the DEM engine each coupling step over iceoryx2 shared
/// memory, advances the fluid by coupling.dt_fluid_s, samples it at every particle, evaluates
/// drag with coupling.drag_law and sends the samples back. The flow model is the scene's
/// fluid.solver: "prescribed-flow" (fluid.flow: uniform or shear) or "finite-volume"
/// (incompressible Navier-Stokes on a Cartesian cut-cell grid, [fluid.finite_volume]; see
/// docs/FLUID.md). Writes fluid_timeseries.csv to --out, and for finite volumes also
/// fluid_flux.csv and fluid/*.vti + fluid.pvd. Logs go to stderr (RUST_LOG).
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    #[command(flatten)]
    engine: EngineArgs,
}

fn main() -> ExitCode {
    init_logging();
    let args = Args::parse();
    exit_code(
        fluid_solver::run::ENGINE_NAME,
        fluid_solver::run(&args.engine),
        |e| {
            use fluid_solver::run::FluidError;
            matches!(
                e,
                FluidError::Scene(_) | FluidError::GridTooLarge(_) | FluidError::Dry { .. }
            )
        },
    )
}
