use clap::Parser;
use engine_kit::cli::{exit_code, init_logging, EngineArgs};
use liggghts_engine::mpi::{self, World};
use std::process::ExitCode;

/// DEM engine of the nZVI CFD-DEM co-simulation, backed by LIGGGHTS 3.8.
///
/// Builds the scene's particles, Hertz-Mindlin material (pair_style gran model hertz
/// tangential history, with cohesion sjkr for the paper's JKR and wall cohesion, mapped to the
/// same pull-off force), axis-aligned planes and z cylinders (fix wall/gran) and gravity less
/// buoyancy in LIGGGHTS, then runs coupling.substeps LIGGGHTS steps per coupling step under the drag
/// received from the fluid engine (held for the interval, or K_D (u - v) every step with
/// coupling.drag_update = "substep") and the Coulomb force computed on rank 0; inserts and
/// removes particles at the scene's insertion plane, outlet and inlet. Refuses, naming the
/// key, what it cannot map (see engines/liggghts-engine/README.md).
/// Writes dem_timeseries.csv, particles.csv and log.liggghts to --out. Logs go to stderr.
///
/// Runs on N MPI ranks under `mpirun -np N liggghts-engine ...` (docs/SCALING.md): rank 0
/// speaks the coupling protocol and writes the outputs, the others follow its LIGGGHTS calls.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    #[command(flatten)]
    engine: EngineArgs,
}

fn main() -> ExitCode {
    let world = match World::init() {
        Ok(w) => w,
        Err(e) => {
            eprintln!("liggghts-engine: error: {e}");
            return ExitCode::FAILURE;
        }
    };
    if !world.is_root() {
        // The followers take everything from rank 0: no arguments, no files, no logs.
        return ExitCode::from(mpi::follow(world) as u8);
    }
    init_logging();
    let args = match Args::try_parse() {
        Ok(a) => a,
        Err(e) => {
            world.stop();
            e.exit()
        }
    };
    let result = liggghts_engine::run(&args.engine, world);
    liggghts_engine::ffi::mark_finished();
    let code = exit_code(liggghts_engine::ENGINE_NAME, result, |e| {
        use liggghts_engine::run::EngineError;
        matches!(
            e,
            EngineError::Scene(_) | EngineError::Refused(_) | EngineError::CannotResume(_)
        )
    });
    world.stop();
    code
}
