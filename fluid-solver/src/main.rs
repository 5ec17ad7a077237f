use clap::Parser;
use coupling_protocol::cli::{init_logging, EngineArgs};
use std::process::ExitCode;

/// Fluid engine of the nZVI CFD-DEM co-simulation (time master of the coupling).
///
/// Receives the particle states from the DEM engine each coupling step over iceoryx2 shared
/// memory, advances the fluid by coupling.dt_fluid_s, samples it at every particle, evaluates
/// drag with coupling.drag_law and sends the samples back. This build's flow is the scene's
/// prescribed field (fluid.flow: uniform or shear), unaffected by the particles. Writes
/// fluid_timeseries.csv to --out. Logs go to stderr (RUST_LOG).
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    #[command(flatten)]
    engine: EngineArgs,
}

fn main() -> ExitCode {
    init_logging();
    let args = Args::parse();
    match fluid_solver::run(&args.engine) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fluid-solver: error: {e}");
            ExitCode::FAILURE
        }
    }
}
