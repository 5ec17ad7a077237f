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
    // The whole run on the pool: a parallel pass then starts on a worker, which takes its
    // share at once, instead of waking the pool from outside and sleeping until it is done.
    let pool = match rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
    {
        Ok(pool) => pool,
        Err(e) => {
            eprintln!("dem-solver: error: --threads: {e}");
            return ExitCode::FAILURE;
        }
    };
    tracing::info!(
        threads = pool.current_num_threads(),
        "force passes on the pool"
    );
    exit_code(
        dem_solver::run::ENGINE_NAME,
        pool.install(|| dem_solver::run(&args.engine)),
        |e| {
            matches!(
                e,
                dem_solver::run::DemError::Scene(_) | dem_solver::run::DemError::Alone { .. }
            )
        },
    )
}
