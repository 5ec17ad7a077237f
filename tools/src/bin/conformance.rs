//! `conformance`: the protocol conformance kit. Plays the peer of the engine under test and
//! runs every check of `cfddem_tools::conformance`, each with a fresh run id, printing
//! one PASS/FAIL line per check. Exits 0 when every check passed, 1 when any failed, 2 for bad
//! input.
//!
//! ```text
//! conformance --fluid "engines/python-prescribed-flow/prescribed-flow"
//! conformance --dem target/release/dem-solver [--case CASE.toml] [--only step-]
//! ```

use cfddem_tools::conformance::{self, KitConfig};
use clap::Parser;
use coupling_protocol::Role;
use std::path::PathBuf;
use std::process::ExitCode;

/// Protocol conformance kit: runs handshake, refusal, step-ordering, abort, clean-shutdown and
/// peer-loss checks against one engine, playing the other role itself.
///
/// The engine command gets `--case CASE --run-id ID --out DIR` (and `--end-time S` where a
/// check needs it) appended, as the runner does. Each check prints one line, PASS or FAIL,
/// naming the engine and what failed.
#[derive(Parser, Debug)]
#[command(version, about, long_about)]
struct Args {
    /// Command of a fluid engine to check (the kit plays the DEM).
    #[arg(long, value_name = "CMD", conflicts_with_all = ["dem", "peer_helper"], required_unless_present_any = ["dem", "peer_helper"])]
    fluid: Option<String>,
    /// Command of a DEM engine to check (the kit plays the fluid).
    #[arg(long, value_name = "CMD", conflicts_with = "peer_helper")]
    dem: Option<String>,
    /// Scene file shared by the kit and the engine. Default: the kit's own short scene.
    #[arg(long, value_name = "CASE.toml")]
    case: Option<PathBuf>,
    /// Run only the checks whose name contains this (e.g. `refuse`, `step-`).
    #[arg(long, value_name = "NAME")]
    only: Option<String>,
    /// Scratch folder for the scene copy and the engine outputs. Default: a fresh folder in
    /// the system temporary directory, removed afterwards.
    #[arg(long, value_name = "DIR")]
    work_dir: Option<PathBuf>,
    /// Internal: play the peer in this process for the peer-loss-kill check.
    #[arg(long, hide = true)]
    peer_helper: bool,
    #[arg(long, hide = true, value_name = "ROLE")]
    role: Option<String>,
    #[arg(long, hide = true, value_name = "ID")]
    run_id: Option<String>,
    #[arg(long, hide = true, value_name = "S")]
    end_time: Option<f64>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    if args.peer_helper {
        return peer_helper(&args);
    }
    let (role, command) = match (&args.fluid, &args.dem) {
        (Some(cmd), None) => (Role::Fluid, cmd),
        (None, Some(cmd)) => (Role::Dem, cmd),
        _ => unreachable!("clap requires exactly one of --fluid / --dem"),
    };
    let command: Vec<String> = command.split_whitespace().map(str::to_owned).collect();
    let (work_dir, temporary) = match &args.work_dir {
        Some(d) => (d.clone(), false),
        None => (
            std::env::temp_dir().join(format!("cfddem-conformance-{}", std::process::id())),
            true,
        ),
    };
    let helper = std::env::current_exe()
        .ok()
        .map(|exe| vec![exe.display().to_string(), "--peer-helper".to_owned()]);
    let config = KitConfig {
        role,
        command,
        case: args.case.clone(),
        helper,
        work_dir: work_dir.clone(),
        only: args.only.clone(),
    };
    eprintln!(
        "conformance: checking the {} engine `{}` (the kit plays the {})",
        role,
        config.command.join(" "),
        role.peer()
    );
    let outcomes = conformance::run(&config, |o| println!("{}", o.line()));
    if temporary {
        let _ = std::fs::remove_dir_all(&work_dir);
    }
    match outcomes {
        Ok(outcomes) => {
            let failed = outcomes.iter().filter(|o| !o.passed()).count();
            println!(
                "conformance: {} passed, {failed} failed",
                outcomes.len() - failed
            );
            if failed == 0 && !outcomes.is_empty() {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            }
        }
        Err(e) => {
            eprintln!("conformance: error: {e}");
            ExitCode::from(2)
        }
    }
}

fn peer_helper(args: &Args) -> ExitCode {
    let role = match args.role.as_deref() {
        Some("fluid") => Role::Fluid,
        Some("dem") => Role::Dem,
        other => {
            eprintln!("conformance: error: --peer-helper needs --role fluid|dem, got {other:?}");
            return ExitCode::from(2);
        }
    };
    let (Some(case), Some(run_id)) = (&args.case, &args.run_id) else {
        eprintln!("conformance: error: --peer-helper needs --case and --run-id");
        return ExitCode::from(2);
    };
    match conformance::run_peer_helper(role, case, run_id, args.end_time) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("conformance: error: {e}");
            ExitCode::FAILURE
        }
    }
}
