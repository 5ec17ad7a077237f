use clap::Parser;
use engine_kit::cli::{exit_code, init_logging, EngineArgs};
use std::process::ExitCode;

/// DEM engine of the nZVI CFD-DEM co-simulation.
///
/// Steps the scene's particles with velocity-Verlet (dt = coupling.dt_dem_s, coupling.substeps
/// steps per coupling step) under gravity, buoyancy and the fluid forces received from the
/// fluid engine over iceoryx2 shared memory. Normally started by scripts/run-case together
/// with a fluid engine; run it by hand with the same --case and --run-id as the fluid side. A
/// scene without [fluid] (a dry scene) it runs alone, with no peer and no shared memory.
/// Writes dem_timeseries.csv and particles.csv to --out. Logs go to stderr (RUST_LOG).
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    #[command(flatten)]
    engine: EngineArgs,

    /// Worker threads for the force passes. Default: one per core (or RAYON_NUM_THREADS).
    /// Results are bitwise the same for any count.
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
}

fn main() -> ExitCode {
    init_logging();
    let args = Args::parse();
    if let Some(n) = args.threads {
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
        {
            eprintln!("dem-solver: error: --threads {n}: {e}");
            return ExitCode::FAILURE;
        }
    }
    exit_code(
        dem_solver::run::ENGINE_NAME,
        dem_solver::run(&args.engine),
        |e| {
            matches!(
                e,
                dem_solver::run::DemError::Scene(_) | dem_solver::run::DemError::Alone { .. }
            )
        },
    )
}
