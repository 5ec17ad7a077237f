//! `trade-study` (called by `scripts/trade-study`): what each speed knob costs in accuracy on
//! a scene, measured (`cfddem_tools::trade`, docs/TRADEOFFS.md).

use cfddem_tools::schedule::{Job, Scheduler};
use cfddem_tools::trade::{self, Sweep};
use clap::Parser;
use std::num::NonZeroUsize;
use std::path::PathBuf;
use std::process::ExitCode;

/// Measure what each knob that buys speed costs in accuracy, on a scene of your own.
///
/// SWEEP is a TOML file naming the scene, the knobs (a scene key and its values, or settings of
/// several keys), the observables and their tolerances; cases/trade/ has examples and
/// docs/TRADEOFFS.md the format. Each knob is turned alone from the scene's settings; each
/// setting runs through the runner (cfddem-run) into OUT/points/HASH/ (points with the same
/// scene run once). Errors are measured against the knob's reference setting (the most
/// accurate, by default the first listed) or against the exact values the sweep gives.
///
/// Writes OUT/trade.csv (one row per point: settings, wall and engine CPU time, every
/// observable and its error), OUT/trade.png (the first observable's error against the engines'
/// CPU time, log-log, the Pareto front drawn) and OUT/trade.md (the tables and, per knob, the fastest
/// setting within every tolerance, by the engines' CPU time).
///
/// Runs two points at a time by default: one coupled run keeps about one core busy (the
/// engines take turns), so on two cores two side by side cost little more than one; the wall
/// times are then those of a run sharing the machine, the same for every point. Ctrl-C stops
/// every running point and exits 130; --resume keeps the finished points and continues the
/// checkpointed ones. Exits 1 when a point failed (it is a row with its status), 2 for bad
/// input.
#[derive(Parser, Debug)]
#[command(version, about, long_about, bin_name = "scripts/trade-study")]
struct Args {
    /// The sweep file (TOML), e.g. cases/trade/settling.toml.
    sweep: PathBuf,
    /// Output folder. Default: results/trade/<the sweep file's name>.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Points running at the same time.
    #[arg(long, value_name = "N", default_value = "2")]
    jobs: NonZeroUsize,
    /// Keep the points that finished in OUT (same duration), continue the checkpointed ones.
    #[arg(long)]
    resume: bool,
    /// Only write the tables and the figure from the points already in OUT.
    #[arg(long)]
    report_only: bool,
    /// The runner command (program and arguments). Default: this build's cfddem-run.
    #[arg(long, value_name = "CMD", hide = true)]
    runner: Option<String>,
}

fn main() -> ExitCode {
    engine_kit::cli::init_logging();
    let args = Args::parse();
    match run(&args) {
        Ok(code) => code,
        Err(message) => {
            eprintln!("trade-study: error: {message}");
            ExitCode::from(2)
        }
    }
}

fn run(args: &Args) -> Result<ExitCode, String> {
    let sweep = Sweep::load(&args.sweep).map_err(|e| e.to_string())?;
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = args.sweep.file_stem().unwrap_or_default();
        PathBuf::from("results/trade").join(stem)
    });
    let points = trade::write_points(&sweep, &out).map_err(|e| e.to_string())?;
    let scene = cfddem_scene::Scene::load(&sweep.scene).map_err(|e| e.to_string())?;
    let duration_s = sweep.duration_s.unwrap_or(scene.run.end_time_s);

    let mut failed = false;
    if !args.report_only {
        let scheduler = Scheduler::for_tool(
            "trade-study",
            args.runner.as_deref(),
            args.jobs,
            args.resume,
        )?;
        // One job per distinct scene, in the order the points first name it.
        let mut jobs: Vec<Job> = Vec::new();
        for p in &points {
            if jobs.iter().all(|j| j.out != p.dir) {
                let knob = &sweep.knob[p.knob].name;
                jobs.push(Job {
                    name: format!("{knob} = {}", p.label),
                    scene: p.scene.clone(),
                    duration_s: sweep.duration_s,
                    runner_args: Vec::new(),
                    out: p.dir.clone(),
                });
            }
        }
        eprintln!(
            "trade-study: {} knobs, {} points ({} distinct runs), {} s each, {} at a time, into {}",
            sweep.knob.len(),
            points.len(),
            jobs.len(),
            duration_s,
            args.jobs,
            out.display()
        );
        let report = scheduler.run_interruptible(&jobs);
        if report.stopped {
            eprintln!(
                "trade-study: interrupted; --resume continues in {}",
                out.display()
            );
            return Ok(ExitCode::from(130));
        }
        for (job, outcome) in jobs.iter().zip(&report.outcomes) {
            if !outcome.is_done() {
                failed = true;
                eprintln!(
                    "trade-study: point '{}' did not finish (see {}/run.log); it is a row with its status",
                    job.name,
                    job.out.display()
                );
            }
        }
    }

    let rows = trade::evaluate(&sweep, &points).map_err(|e| e.to_string())?;
    let write = |name: &str, text: String| {
        let path = out.join(name);
        std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))
    };
    write("trade.csv", trade::csv(&sweep, &rows))?;
    write("trade.md", trade::markdown(&sweep, &rows, duration_s))?;
    trade::figure(&sweep, &rows, &out.join("trade.png")).map_err(|e| e.to_string())?;
    eprintln!(
        "trade-study: trade.csv, trade.md and trade.png in {}",
        out.display()
    );
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}
